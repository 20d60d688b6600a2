"""Tube cross-sections: axis-aligned boxes in joint state (q, q̇), and the per-node sizing rule.

A state is the length-14 vector ``x = (q_1..q_7, q̇_1..q̇_7)`` in rad and rad/s. Boxes keep every test
the roadmap needs component-wise: membership, containment (the vertex invariant, paper eq. 2) and the
worst case of Ruckig's minimum time, which for a box sits on a corner (see ``build.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from chekhov_app.robot.limits import NDOF, Limits, finite_vector

STATE_DIM = 2 * NDOF


def _state_vector(values, name: str) -> np.ndarray:
    return finite_vector(values, name, STATE_DIM, "values (q then q̇)")


@dataclass(frozen=True, eq=False)
class Region:
    """Box ``{x : lo <= x <= hi}`` in (q, q̇); ``lo``/``hi`` are read-only length-14 arrays."""

    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self) -> None:
        lo = _state_vector(self.lo, "region.lo")
        hi = _state_vector(self.hi, "region.hi")
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"region: lo[{k}]={lo[k]} is above hi[{k}]={hi[k]}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def around(cls, q, half_width_q, half_width_v, v=None) -> "Region":
        """Box B(q, δq, δv) centred on (q, v) (v defaults to rest)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        v = np.zeros(NDOF) if v is None else np.asarray(v, dtype=float).reshape(-1)
        c = np.concatenate([q, v])
        h = np.concatenate([np.broadcast_to(half_width_q, (NDOF,)), np.broadcast_to(half_width_v, (NDOF,))])
        return cls(c - h, c + h)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Region):
            return NotImplemented
        return bool(np.array_equal(self.lo, other.lo) and np.array_equal(self.hi, other.hi))

    def __hash__(self) -> int:
        return hash((self.lo.tobytes(), self.hi.tobytes()))

    def __repr__(self) -> str:
        return (f"Region(center={np.round(self.center, 4).tolist()}, "
                f"half_width={np.round(self.half_width, 4).tolist()})")

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)

    @property
    def half_width(self) -> np.ndarray:
        return 0.5 * (self.hi - self.lo)

    def contains(self, x, tol: float = 0.0):
        """True where ``x`` (shape (14,) or (n, 14)) lies in the box widened by ``tol``."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != STATE_DIM:
            raise ValueError(f"region.contains: x must end in {STATE_DIM} values, got shape {x.shape}")
        inside = np.all((x >= self.lo - tol) & (x <= self.hi + tol), axis=-1)
        return bool(inside) if inside.ndim == 0 else inside

    def contains_region(self, other: "Region", tol: float = 0.0) -> bool:
        return bool(np.all(other.lo >= self.lo - tol) and np.all(other.hi <= self.hi + tol))

    def joint_corners(self) -> tuple[np.ndarray, np.ndarray]:
        """The 4 corners of every joint's (q, q̇) rectangle: ``(q, v)`` arrays of shape (4, 7).

        Row k picks the same corner for all joints; any of the 4^7 = 2^14 box vertices is a choice
        of one row per joint, which is what makes per-joint worst cases cheap.
        """
        qlo, qhi = self.lo[:NDOF], self.hi[:NDOF]
        vlo, vhi = self.lo[NDOF:], self.hi[NDOF:]
        return np.stack([qlo, qlo, qhi, qhi]), np.stack([vlo, vhi, vlo, vhi])

    def vertices(self) -> np.ndarray:
        """All 2^14 vertices, shape (16384, 14); for tests and offline checks, not the hot path."""
        bits = (np.arange(2**STATE_DIM)[:, None] >> np.arange(STATE_DIM)) & 1
        return np.where(bits == 1, self.hi, self.lo)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` states drawn uniformly from the box, shape (n, 14)."""
        return rng.uniform(self.lo, self.hi, size=(n, STATE_DIM))

    def sample_vertices(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` vertices drawn uniformly (with replacement), shape (n, 14)."""
        return np.where(rng.integers(0, 2, size=(n, STATE_DIM)) == 1, self.hi, self.lo)

    def to_dict(self) -> dict[str, list[float]]:
        return {"lo": self.lo.tolist(), "hi": self.hi.tolist()}

    @classmethod
    def from_dict(cls, d) -> "Region":
        return cls(d["lo"], d["hi"])


#: A node whose start box comes within this of a joint limit has no velocity toward the limit in R_i or R_g. From a
#: start corner moving outward the residual needs its stopping distance (±0.15 rad/s: ≈ 0.019 rad under the WAM's
#: residual limits, more under the Panda's) plus the line's own way to the limit, and no duration helps: on the
#: Panda's limits the last 0.1 rad into a MotionBenchMaker goal on a limit certified 7 of 40, 40 with it (docs/robots.md).
#: The compiled roadmaps keep their samples 0.12 rad inside the limits (0.09 rad for the start box's edge), so
#: their regions do not change; learned and bridge nodes, off-graph ends and fallback pieces near a limit do.
NEAR_LIMIT_RAD = 0.05


def _half_widths(value, name: str) -> np.ndarray:
    arr = np.array(np.broadcast_to(np.asarray(value, dtype=float), (NDOF,)))
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"region_spec.{name}: half-widths must be finite and > 0 ({arr.tolist()})")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False, init=False)
class RegionSpec:
    """Per-node region sizes: R_g(v) = B(q_v, δq_g, δv_g) ⊂ R_i(v) = B(q_v, δq_i, δv_i), rest-to-rest.

    Every edge into v ends in R_g(v) and every edge out of v starts in R_i(v), so the vertex
    invariant R_g(in) ⊂ R_i(out) holds by construction once δ_i >= δ_g (checked here).

    Defaults (flow-tubes.md §2, §5):
    - goal ±0.01 rad / ±0.05 rad/s: computed-torque PD tracking left 6 mrad and 0.03 rad/s at t_f
      in our simulations, and the push test used exactly this R_g; the box leaves ~40 % margin.
    - start ±0.03 rad / ±0.15 rad/s: three times the goal box, the disturbance an edge should
      absorb at its start (a node reached late or slightly pushed); this is the size whose T_min
      spread (≈ ±5 % on a 1.9 rad edge) was measured, so the duration margin stays small.
    Scalars apply to every joint; length-7 sequences size joints individually.
    """

    goal_q_rad: np.ndarray
    goal_v_rad_s: np.ndarray
    start_q_rad: np.ndarray
    start_v_rad_s: np.ndarray
    _key: tuple[bytes, ...] = field(repr=False)

    def __init__(self, goal_q_rad: ArrayLike = 0.01, goal_v_rad_s: ArrayLike = 0.05,
                 start_q_rad: ArrayLike = 0.03, start_v_rad_s: ArrayLike = 0.15) -> None:
        # the fields hold read-only length-7 arrays; a scalar or sequence is accepted and broadcast here
        for name, value in (("goal_q_rad", goal_q_rad), ("goal_v_rad_s", goal_v_rad_s),
                            ("start_q_rad", start_q_rad), ("start_v_rad_s", start_v_rad_s)):
            object.__setattr__(self, name, _half_widths(value, name))
        for g, i in (("goal_q_rad", "start_q_rad"), ("goal_v_rad_s", "start_v_rad_s")):
            if np.any(getattr(self, i) < getattr(self, g)):
                raise ValueError(f"region_spec.{i}: must be >= {g} in every joint so R_g lies in R_i")
        # the value as bytes, once: equality and hashing are what the tube builder memo asks of a spec
        object.__setattr__(self, "_key", tuple(a.tobytes() for a in self._arrays()))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RegionSpec):
            return NotImplemented
        return self._key == other._key

    def __hash__(self) -> int:
        return hash(self._key)

    def _arrays(self) -> tuple[np.ndarray, ...]:
        return (self.goal_q_rad, self.goal_v_rad_s, self.start_q_rad, self.start_v_rad_s)

    def check_limits(self, limits: Limits) -> None:
        """Start velocities must stay strictly below the velocity limits (else Ruckig brakes first)."""
        bad = np.flatnonzero(self.start_v_rad_s >= limits.velocity)
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"region_spec.start_v_rad_s: joint {k + 1} half-width {self.start_v_rad_s[k]} "
                f"is not below its velocity limit {limits.velocity[k]}"
            )

    def node_boxes(self, Q, limits: Limits) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised regions of nodes ``Q`` (n, 7): ``(goal_lo, goal_hi, start_lo, start_hi)``, each (n, 14).

        Positions are clipped to the joint limits: the clipped box is still a box, states outside
        the limits cannot occur, and clipping both boxes the same way keeps R_g ⊂ R_i. Where the start box
        reaches within ``NEAR_LIMIT_RAD`` of a limit, neither box holds velocities toward that limit: from such a
        corner the residual cannot stop inside the limit (``kernels.edge_setup`` applies the same rule).
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if Q.shape[1:] != (NDOF,):
            raise ValueError(f"nodes: expected shape (n, {NDOF}), got {Q.shape}")
        up = limits.position_upper - np.minimum(Q + self.start_q_rad, limits.position_upper) < NEAR_LIMIT_RAD
        down = np.maximum(Q - self.start_q_rad, limits.position_lower) - limits.position_lower < NEAR_LIMIT_RAD
        out = []
        for dq, dv in ((self.goal_q_rad, self.goal_v_rad_s), (self.start_q_rad, self.start_v_rad_s)):
            lo = np.concatenate([np.maximum(Q - dq, limits.position_lower), np.where(down, 0.0, -dv)], 1)
            hi = np.concatenate([np.minimum(Q + dq, limits.position_upper), np.where(up, 0.0, dv)], 1)
            out += [lo, hi]
        return out[0], out[1], out[2], out[3]

    def goal_region(self, q, limits: Limits) -> Region:
        g_lo, g_hi, _, _ = self.node_boxes(q, limits)
        return Region(g_lo[0], g_hi[0])

    def start_region(self, q, limits: Limits) -> Region:
        _, _, s_lo, s_hi = self.node_boxes(q, limits)
        return Region(s_lo[0], s_hi[0])

    def to_dict(self) -> dict[str, list[float]]:
        return {name: a.tolist() for name, a in zip(
            ("goal_q_rad", "goal_v_rad_s", "start_q_rad", "start_v_rad_s"), self._arrays())}

    @classmethod
    def from_dict(cls, d) -> "RegionSpec":
        return cls(**{k: d[k] for k in ("goal_q_rad", "goal_v_rad_s", "start_q_rad", "start_v_rad_s")})


def vertex_invariant_violations(edges, goal_lo, goal_hi, start_lo, start_hi, tol: float = 0.0) -> np.ndarray:
    """Vertices where some incoming goal region is not inside some outgoing start region.

    ``edges`` is (m, 2) of (tail, head) node ids; the four region arrays are per edge, (m, 14).
    Per vertex, all incoming goals fit in all outgoing starts iff the bounding box of the goals
    fits in the intersection of the starts, so the check is two scatter reductions and a compare:
    O(m) instead of O(sum in·out). Returns the sorted ids of violating vertices (empty if none).
    """
    edges = np.asarray(edges)
    if edges.ndim != 2 or edges.shape[1] != 2:
        raise ValueError(f"edges: expected shape (m, 2), got {edges.shape}")
    arrays = [np.asarray(a, dtype=float) for a in (goal_lo, goal_hi, start_lo, start_hi)]
    for name, a in zip(("goal_lo", "goal_hi", "start_lo", "start_hi"), arrays):
        if a.shape != (len(edges), STATE_DIM):
            raise ValueError(f"{name}: expected shape ({len(edges)}, {STATE_DIM}), got {a.shape}")
    g_lo, g_hi, s_lo, s_hi = arrays
    if len(edges) == 0:
        return np.zeros(0, dtype=np.int64)
    n = int(edges.max()) + 1
    env_lo = np.full((n, STATE_DIM), np.inf)
    env_hi = np.full((n, STATE_DIM), -np.inf)
    cap_lo = np.full((n, STATE_DIM), -np.inf)
    cap_hi = np.full((n, STATE_DIM), np.inf)
    heads, tails = edges[:, 1], edges[:, 0]
    np.minimum.at(env_lo, heads, g_lo)
    np.maximum.at(env_hi, heads, g_hi)
    np.maximum.at(cap_lo, tails, s_lo)
    np.minimum.at(cap_hi, tails, s_hi)
    bad = np.any((env_lo < cap_lo - tol) | (env_hi > cap_hi + tol), axis=1)
    return np.flatnonzero(bad)
