"""The flow tube of one directed edge, and a column table of many.

``FlowTube`` is the value the planner and executive read (``start_region``, ``goal_region``,
``duration_bounds``, controller data, certificate). ``TubeTable`` stores a roadmap's tubes as one
numpy array per field, which is what process pools ship, what ``np.savez(..., allow_pickle=False)``
stores and what APSP weights come from; indexing it builds a ``FlowTube``. One schema (``COLUMNS``)
defines both the columns and the plain-dict form of a single tube, so the two cannot drift.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Mapping, NamedTuple

import numpy as np

from chekhov_app.robot.limits import NDOF
from chekhov_app.tubes.regions import STATE_DIM, Region
from chekhov_app.tubes.spec import OBJECTIVES

REASON_CHARS = 160
_NO_ENERGY = "objective 'energy': tubes were built without inverse_dynamics, so energy is unknown"

COLUMNS: dict[str, tuple[tuple[int, ...], str]] = {
    "q_a": ((NDOF,), "f8"),
    "q_b": ((NDOF,), "f8"),
    "start_lo": ((STATE_DIM,), "f8"),
    "start_hi": ((STATE_DIM,), "f8"),
    "goal_lo": ((STATE_DIM,), "f8"),
    "goal_hi": ((STATE_DIM,), "f8"),
    "duration_bounds": ((2,), "f8"),
    "nominal_duration_s": ((), "f8"),
    "t_min_centre_s": ((), "f8"),
    "max_velocity": ((NDOF,), "f8"),
    "max_acceleration": ((NDOF,), "f8"),
    "max_jerk": ((NDOF,), "f8"),
    "kp": ((NDOF,), "f8"),
    "kd": ((NDOF,), "f8"),
    "reseed_threshold_rad": ((), "f8"),
    "residual_velocity": ((NDOF,), "f8"),
    "residual_acceleration": ((NDOF,), "f8"),
    "residual_jerk": ((NDOF,), "f8"),
    "residual_time_s": ((), "f8"),
    "corridor_radius": ((NDOF,), "f8"),
    "cert_n_kin": ((), "i8"),
    "cert_fail_kin": ((), "i8"),
    "cert_n_vertex_dur": ((), "i8"),
    "cert_fail_vertex": ((), "i8"),
    "cert_failure_bound": ((), "f8"),
    "cert_max_end_error": ((), "f8"),
    "cert_max_duration_error_s": ((), "f8"),
    "cert_max_deviation_rad": ((NDOF,), "f8"),
    "weight_duration_s": ((), "f8"),
    "weight_path_length_rad": ((), "f8"),
    "weight_energy": ((), "f8"),
    "valid": ((), "?"),
    "reason": ((), f"<U{REASON_CHARS}"),
}


class Weights(NamedTuple):
    """Edge cost per scene objective: s, rad (joint-space L2), N²·m²·s (∫‖τ‖² dt; NaN if not computed)."""

    duration_s: float
    path_length_rad: float
    energy: float

    def of(self, objective: str) -> float:
        return getattr(self, _objective_field(objective))


def _objective_field(objective: str) -> str:
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: expected one of {list(OBJECTIVES)}, got {objective!r}")
    return {"duration": "duration_s", "path_length": "path_length_rad", "energy": "energy"}[objective]


@dataclass(frozen=True, eq=False)
class Certificate:
    """Kinematic certificate of one edge (see certificate.py).

    ``n_kin`` random (x0, T) ∈ R_i × D pairs were solved as ``reference`` solves them and ``fail_kin``
    missed a requirement (exact duration, end in R_g, v/a/j and position limits, on the segment
    once the residual is at rest, inside the corridor);
    ``failure_bound`` is the 95 % upper confidence bound on the failure probability of a random
    pair (rule of three, 3/n, when nothing failed). Separately, all 2^14 vertices of R_i were
    checked exactly at ``n_vertex_dur`` durations spread over D; ``fail_vertex`` of those failed.
    ``max_deviation_rad`` is the largest distance from the straight segment per joint over R_i (the
    residual's exact peak over the box corners; the corridor before its safety factor).
    """

    n_kin: int
    fail_kin: int
    n_vertex_dur: int
    fail_vertex: int
    failure_bound: float
    max_end_error: float
    max_duration_error_s: float
    max_deviation_rad: np.ndarray


@dataclass(frozen=True, eq=False)
class FlowTube:
    """F(R_i, R_g, D) for the edge q_a → q_b plus what the executive needs to fly it.

    The control policy: the segment-following reference (follower.py: a 1-DOF profile along q_a → q_b
    plus a residual from the start offset that is at rest after ``residual_time_s`` within
    ``residual_velocity/acceleration/jerk``, all within ``max_velocity/acceleration/jerk``, lasting
    the scheduled t_f ∈ D) tracked by computed torque with gains ``kp``/``kd``, re-seeded when the
    error exceeds ``reseed_threshold_rad``.
    Every certified motion stays in the corridor C(r) = {q_a + s(q_b − q_a) + δ : s ∈ [0, 1], |δ_i| <= r_i}
    with r = ``corridor_radius`` (rad per joint): the set the collision layer must keep clear.
    """

    q_a: np.ndarray
    q_b: np.ndarray
    start_region: Region
    goal_region: Region
    duration_bounds: tuple[float, float]
    nominal_duration_s: float
    t_min_centre_s: float
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    reseed_threshold_rad: float
    residual_velocity: np.ndarray
    residual_acceleration: np.ndarray
    residual_jerk: np.ndarray
    residual_time_s: float
    corridor_radius: np.ndarray
    certificate: Certificate
    weights: Weights
    valid: bool
    reason: str = ""

    def weight(self, objective: str) -> float:
        """Edge weight under ``objective``; +inf for an invalid tube, so shortest paths avoid it."""
        w = self.weights.of(objective)
        if objective == "energy" and np.isnan(w):
            raise ValueError(_NO_ENERGY)
        return w if self.valid else float("inf")

    def row(self) -> dict[str, object]:
        """The tube as one row of ``COLUMNS`` (numpy values)."""
        c = self.certificate
        return {
            "q_a": self.q_a, "q_b": self.q_b,
            "start_lo": self.start_region.lo, "start_hi": self.start_region.hi,
            "goal_lo": self.goal_region.lo, "goal_hi": self.goal_region.hi,
            "duration_bounds": np.array(self.duration_bounds, dtype=float),
            "nominal_duration_s": self.nominal_duration_s, "t_min_centre_s": self.t_min_centre_s,
            "max_velocity": self.max_velocity, "max_acceleration": self.max_acceleration,
            "max_jerk": self.max_jerk, "kp": self.kp, "kd": self.kd,
            "reseed_threshold_rad": self.reseed_threshold_rad,
            "residual_velocity": self.residual_velocity, "residual_acceleration": self.residual_acceleration,
            "residual_jerk": self.residual_jerk, "residual_time_s": self.residual_time_s,
            "corridor_radius": self.corridor_radius,
            "cert_n_kin": c.n_kin, "cert_fail_kin": c.fail_kin, "cert_n_vertex_dur": c.n_vertex_dur,
            "cert_fail_vertex": c.fail_vertex, "cert_failure_bound": c.failure_bound,
            "cert_max_end_error": c.max_end_error, "cert_max_duration_error_s": c.max_duration_error_s,
            "cert_max_deviation_rad": c.max_deviation_rad,
            "weight_duration_s": self.weights.duration_s,
            "weight_path_length_rad": self.weights.path_length_rad,
            "weight_energy": self.weights.energy,
            "valid": self.valid, "reason": self.reason[:REASON_CHARS],
        }

    @classmethod
    def from_row(cls, row: Mapping[str, object]) -> "FlowTube":
        r = {name: _checked(name, row, shape, dtype) for name, (shape, dtype) in COLUMNS.items()}
        return cls(
            q_a=r["q_a"], q_b=r["q_b"],
            start_region=Region(r["start_lo"], r["start_hi"]),
            goal_region=Region(r["goal_lo"], r["goal_hi"]),
            duration_bounds=(float(r["duration_bounds"][0]), float(r["duration_bounds"][1])),
            nominal_duration_s=float(r["nominal_duration_s"]), t_min_centre_s=float(r["t_min_centre_s"]),
            max_velocity=r["max_velocity"], max_acceleration=r["max_acceleration"], max_jerk=r["max_jerk"],
            kp=r["kp"], kd=r["kd"], reseed_threshold_rad=float(r["reseed_threshold_rad"]),
            residual_velocity=r["residual_velocity"], residual_acceleration=r["residual_acceleration"],
            residual_jerk=r["residual_jerk"], residual_time_s=float(r["residual_time_s"]),
            corridor_radius=r["corridor_radius"],
            certificate=Certificate(
                n_kin=int(r["cert_n_kin"]), fail_kin=int(r["cert_fail_kin"]),
                n_vertex_dur=int(r["cert_n_vertex_dur"]), fail_vertex=int(r["cert_fail_vertex"]),
                failure_bound=float(r["cert_failure_bound"]), max_end_error=float(r["cert_max_end_error"]),
                max_duration_error_s=float(r["cert_max_duration_error_s"]),
                max_deviation_rad=r["cert_max_deviation_rad"],
            ),
            weights=Weights(float(r["weight_duration_s"]), float(r["weight_path_length_rad"]),
                            float(r["weight_energy"])),
            valid=bool(r["valid"]), reason=str(r["reason"]),
        )

    def to_dict(self) -> dict[str, object]:
        """Plain JSON-able dict (lists, floats, ints, bools, str); inverse of ``from_dict``."""
        return {k: (v.tolist() if isinstance(v, np.ndarray) else _plain(v)) for k, v in self.row().items()}

    @classmethod
    def from_dict(cls, d: Mapping[str, object]) -> "FlowTube":
        return cls.from_row(d)


def _plain(v):
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer, int)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v)
    return v


def _checked(name: str, row: Mapping[str, object], shape: tuple[int, ...], dtype: str) -> np.ndarray:
    if name not in row:
        raise ValueError(f"tube: missing field {name!r}")
    try:
        arr = np.array(row[name], dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"tube.{name}: cannot read {row[name]!r} as {dtype}") from None
    if arr.shape != shape:
        raise ValueError(f"tube.{name}: expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


class TubeTable:
    """All tubes of a roadmap as columns ``name -> (m, ...)`` arrays; ``table[e]`` is edge e's FlowTube."""

    def __init__(self, columns: Mapping[str, np.ndarray]):
        missing = [k for k in COLUMNS if k not in columns]
        if missing:
            raise ValueError(f"tube table: missing column {missing[0]!r}")
        extra = [k for k in columns if k not in COLUMNS]
        if extra:
            raise ValueError(f"tube table: unknown column {extra[0]!r}")
        m = len(np.asarray(columns["valid"]))
        cols = {}
        for name, (shape, dtype) in COLUMNS.items():
            arr = np.array(columns[name], dtype=dtype)
            if arr.shape != (m, *shape):
                raise ValueError(f"tube table.{name}: expected shape {(m, *shape)}, got {arr.shape}")
            arr.setflags(write=False)
            cols[name] = arr
        self._cols = cols

    @classmethod
    def from_tubes(cls, tubes: list[FlowTube]) -> "TubeTable":
        rows = [t.row() for t in tubes]
        return cls({name: np.array([r[name] for r in rows], dtype=dtype).reshape(len(rows), *shape)
                    for name, (shape, dtype) in COLUMNS.items()})

    @classmethod
    def concat(cls, tables: list["TubeTable"]) -> "TubeTable":
        if not tables:
            return cls.from_tubes([])
        return cls({name: np.concatenate([t._cols[name] for t in tables]) for name in COLUMNS})

    def __len__(self) -> int:
        return len(self._cols["valid"])

    def __getitem__(self, e: int) -> FlowTube:
        e = int(e)
        if not -len(self) <= e < len(self):
            raise IndexError(f"tube table: edge {e} out of range for {len(self)} tubes")
        return _tube_at(self._cols, e)

    def __iter__(self) -> Iterator[FlowTube]:
        return (self[e] for e in range(len(self)))

    def column(self, name: str) -> np.ndarray:
        if name not in self._cols:
            raise ValueError(f"tube table: unknown column {name!r}")
        return self._cols[name]

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Column dict; safe for ``np.savez(..., **arrays)`` and ``np.load(..., allow_pickle=False)``."""
        return dict(self._cols)

    @property
    def valid(self) -> np.ndarray:
        return self._cols["valid"]

    @property
    def duration_bounds(self) -> np.ndarray:
        return self._cols["duration_bounds"]

    def weights(self, objective: str) -> np.ndarray:
        """Per-edge weights under ``objective`` with +inf for invalid tubes."""
        w = np.where(self.valid, self._cols["weight_" + _objective_field(objective)], np.inf)
        if objective == "energy" and np.any(np.isnan(w)):
            raise ValueError(_NO_ENERGY)
        return w

    def pooled_failure_bound(self) -> float:
        """95 % bound on the failure rate of a random (valid edge, start, duration) draw, pooled over edges."""
        n = int(np.sum(self._cols["cert_n_kin"][self.valid]))
        fails = int(np.sum(self._cols["cert_fail_kin"][self.valid]))
        return failure_bound(n, fails)


def trusted_region(lo: np.ndarray, hi: np.ndarray) -> Region:
    """A Region from read-only (14,) float boxes known to be valid (lo <= hi, finite), without re-validating."""
    region = object.__new__(Region)
    object.__setattr__(region, "lo", lo)
    object.__setattr__(region, "hi", hi)
    return region


def _tube_at(cols: Mapping[str, np.ndarray], e: int) -> FlowTube:
    """``FlowTube.from_row`` of row ``e`` of a table's columns, without re-validating them.

    ``TubeTable.__init__`` already checked every column's dtype and shape and made it read-only, so
    each array field is a read-only view of its column and each scalar is converted as ``from_row``
    converts it: the same values, ≈10× faster than ``from_row`` (a planner reads roadmap tubes per
    plan). ``from_row`` keeps validating rows from anywhere else (dicts, JSON, user code).
    """
    bounds = cols["duration_bounds"][e]
    return FlowTube(
        q_a=cols["q_a"][e], q_b=cols["q_b"][e],
        start_region=trusted_region(cols["start_lo"][e], cols["start_hi"][e]),
        goal_region=trusted_region(cols["goal_lo"][e], cols["goal_hi"][e]),
        duration_bounds=(float(bounds[0]), float(bounds[1])),
        nominal_duration_s=float(cols["nominal_duration_s"][e]), t_min_centre_s=float(cols["t_min_centre_s"][e]),
        max_velocity=cols["max_velocity"][e], max_acceleration=cols["max_acceleration"][e],
        max_jerk=cols["max_jerk"][e], kp=cols["kp"][e], kd=cols["kd"][e],
        reseed_threshold_rad=float(cols["reseed_threshold_rad"][e]),
        residual_velocity=cols["residual_velocity"][e], residual_acceleration=cols["residual_acceleration"][e],
        residual_jerk=cols["residual_jerk"][e], residual_time_s=float(cols["residual_time_s"][e]),
        corridor_radius=cols["corridor_radius"][e],
        certificate=Certificate(
            n_kin=int(cols["cert_n_kin"][e]), fail_kin=int(cols["cert_fail_kin"][e]),
            n_vertex_dur=int(cols["cert_n_vertex_dur"][e]), fail_vertex=int(cols["cert_fail_vertex"][e]),
            failure_bound=float(cols["cert_failure_bound"][e]), max_end_error=float(cols["cert_max_end_error"][e]),
            max_duration_error_s=float(cols["cert_max_duration_error_s"][e]),
            max_deviation_rad=cols["cert_max_deviation_rad"][e],
        ),
        weights=Weights(float(cols["weight_duration_s"][e]), float(cols["weight_path_length_rad"][e]),
                        float(cols["weight_energy"][e])),
        valid=bool(cols["valid"][e]), reason=str(cols["reason"][e]),
    )


def failure_bound(n: int, fails: int) -> float:
    """One-sided 95 % upper bound on a failure probability from ``fails`` failures in ``n`` trials.

    0 failures: the rule of three, 3/n. Otherwise the exact Clopper–Pearson bound.
    """
    if n <= 0:
        return 1.0
    if fails == 0:
        return min(1.0, 3.0 / n)
    if fails >= n:
        return 1.0
    from scipy.special import betaincinv

    return float(betaincinv(fails + 1, n - fails, 0.95))
