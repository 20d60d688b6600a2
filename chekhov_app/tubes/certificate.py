"""Per-edge kinematic certificate, and the exact worst-case start of a box.

Two structural facts make most of it exhaustive rather than sampled:

1. Worst-case minimum time. For the integrator chain with box limits on jerk, acceleration and
velocity, the set of start states that can reach the rest target within time τ is convex (linear
dynamics, convex input and state constraints), and reaching within τ implies reaching at any
τ' > τ (arrive, then wait at rest). So T_min is quasi-convex and its maximum over a box is attained
at a vertex. for the integrator chain with box limits on jerk, acceleration and
velocity, the set of start states that can reach the rest target within time τ is convex (linear
dynamics, convex input and state constraints), and reaching within τ implies reaching at any
τ' > τ (arrive, then wait at rest). So T_min is quasi-convex and its maximum over a box is attained
at a vertex. The 7 joints are independent and the synchronised minimum time of a rest target is the
max of the per-joint ones, so the max over the 2^14 vertices is the max over each joint's 4 (q, q̇)
corners: 4 unsynchronised Ruckig solves, one per corner pattern, give all of them.

2. Vertex sweep. With a fixed feasible duration T, Ruckig's time synchronisation solves each joint
for exactly T on its own, so a joint's motion depends only on its own (q0, q̇0) (we checked: bit
for bit). The 4 corner-pattern solves at T therefore contain the motion of every one of the 2^14
vertices at T, and checking them checks all vertices. Across 9×9 grids of each joint's (q0, q̇0)
rectangle the position envelope at every instant was attained at the corners (to 1e-8 rad), so the
corridor is taken from the corner envelope; random interior samples test that claim each build.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from chekhov_app.errors import PlanningError
from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes.generator import ReferenceGenerator, profile_segments
from chekhov_app.tubes.profiles import corridor_ratio, envelope_radius, evaluate_segments, segment_extremes
from chekhov_app.tubes.regions import Region
from chekhov_app.tubes.spec import CertificateSpec
from chekhov_app.tubes.tube import Certificate, failure_bound

_LIMIT_RTOL = 1e-9


@dataclass(frozen=True, eq=False)
class WorstStart:
    """Largest per-joint minimum time over a start box and the vertex that attains it."""

    t_min_s: float
    per_joint_s: np.ndarray
    state: np.ndarray


def worst_start(gen: ReferenceGenerator, region: Region, q_target) -> WorstStart:
    """max over x0 ∈ region of Ruckig's T_min(x0 → (q_target, 0)); exact by quasi-convexity (module doc)."""
    cq, cv = region.joint_corners()
    times = np.stack([gen.independent_min_durations(cq[k], cv[k], q_target) for k in range(4)])
    arg = np.argmax(times, axis=0)
    cols = np.arange(NDOF)
    per_joint = times[arg, cols]
    state = np.concatenate([cq[arg, cols], cv[arg, cols]])
    return WorstStart(float(per_joint.max()), per_joint, state)


@dataclass(frozen=True, eq=False)
class CertificateResult:
    certificate: Certificate
    corridor_radius: np.ndarray
    failures: dict[str, int]
    first_failure: str


class _Checked:
    """Solve a list of (x0, T) pairs and run every per-trajectory check on the results."""

    def __init__(self, gen: ReferenceGenerator, pairs: list[tuple[np.ndarray, float]], q_b: np.ndarray):
        self.trajs, self.starts, self.requested, self.errors = [], [], [], []
        q_b_list = q_b.tolist()
        for i, (x0, t_req) in enumerate(pairs):
            try:
                self.trajs.append(gen.trajectory(x0[:NDOF], x0[NDOF:], q_b_list, t_req))
            except PlanningError as err:
                self.errors.append((i, str(err)))
                continue
            self.starts.append(x0)
            self.requested.append(t_req)
        self.seg = None
        if self.trajs:
            starts = np.array(self.starts)
            self.seg = profile_segments(self.trajs, starts[:, :NDOF], starts[:, NDOF:])
        self.requested = np.array(self.requested)

    def checks(self, q_b, goal_region: Region, limits: Limits, spec: CertificateSpec):
        """name -> bool per solved pair; the end state comes from integrating the jerk profile ourselves."""
        q_end, v_end, _ = evaluate_segments(self.seg, self.seg.duration[:, None])
        end = np.concatenate([q_end[:, 0], v_end[:, 0]], axis=1)
        target = np.concatenate([q_b, np.zeros(NDOF)])
        self.end_err = np.max(np.abs(end - target), axis=1)
        self.dur_err = np.abs(self.seg.duration - self.requested)
        ext = segment_extremes(self.seg)
        self.peak_velocity = ext["velocity"]
        return {
            "duration": self.dur_err <= spec.duration_tol_s,
            "end_state": (self.end_err <= spec.end_tol) & goal_region.contains(end),
            "velocity": np.all(ext["velocity"] <= limits.velocity * (1 + _LIMIT_RTOL), axis=1),
            "acceleration": np.all(ext["acceleration"] <= limits.acceleration * (1 + _LIMIT_RTOL), axis=1),
            "jerk": np.all(ext["jerk"] <= limits.jerk * (1 + _LIMIT_RTOL), axis=1),
            "position_limit": np.all((ext["position_min"] >= limits.position_lower)
                                     & (ext["position_max"] <= limits.position_upper), axis=1),
        }


def _tally(checks: dict[str, np.ndarray], n_solved: int, failures: Counter, label: str,
           requested: np.ndarray, notes: list[str]) -> np.ndarray:
    ok = np.ones(n_solved, dtype=bool)
    for name, passed in checks.items():
        bad = np.flatnonzero(~passed)
        if bad.size:
            failures[f"{label}_{name}"] += int(bad.size)
            notes.append(f"{label} {name} at T={requested[bad[0]]:.6f}")
        ok &= passed
    return ok


def certify(q_a, q_b, start_region: Region, goal_region: Region, duration_bounds: tuple[float, float],
            limits: Limits, spec: CertificateSpec, rng: np.random.Generator, *,
            gen: ReferenceGenerator | None = None) -> CertificateResult:
    """Check the Ruckig references the executive would fly from R_i at durations in D.

    Vertex sweep: the 4 corner patterns at ``n_durations`` durations spread evenly over D (both
    ends included), which covers all 2^14 vertices at those durations. Random part: ``n_random``
    (x0, T) pairs, x0 half uniform in R_i and half random vertices, T uniform in D; these carry
    the rule-of-three bound. Every trajectory passes iff: Ruckig solves; the duration is T
    (± ``duration_tol_s``); integrating its jerk profile ourselves ends within ``end_tol`` of
    (q_b, 0) and inside R_g; peak |q̇|, |q̈|, |jerk| and the position range are within the limits
    (exact from the profiles; Ruckig does not enforce position limits). Random samples must also
    stay inside the corridor, which is computed from the vertex envelope (``envelope_radius``) plus
    a Lipschitz slack (peak speed × half the instant spacing) times ``corridor_safety``; with
    ``corridor_cap_rad`` set, a wider corridor fails the edge.
    """
    gen = ReferenceGenerator(limits) if gen is None else gen
    q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
    t_lo, t_hi = duration_bounds
    cq, cv = start_region.joint_corners()
    corners = np.concatenate([cq, cv], axis=1)
    sweep = [(x, t) for t in np.linspace(t_lo, t_hi, spec.n_durations) for x in corners]
    n_vert = spec.n_random // 2
    rand_x = np.vstack([start_region.sample_vertices(rng, n_vert), start_region.sample(rng, spec.n_random - n_vert)])
    rand_t = rng.uniform(t_lo, t_hi, size=spec.n_random)

    failures: Counter[str] = Counter()
    notes: list[str] = []
    vs = _Checked(gen, sweep, q_b)
    rs = _Checked(gen, list(zip(rand_x, rand_t)), q_b)
    for label, part in (("vertex", vs), ("random", rs)):
        if part.errors:
            failures[f"{label}_ruckig_error"] += len(part.errors)
            notes.append(f"{label} ruckig_error: {part.errors[0][1]}")

    corridor = np.full(NDOF, np.inf)
    max_dev = np.full(NDOF, np.inf)
    fail_vertex = spec.n_durations
    if not vs.errors:
        radius, spacing = envelope_radius(vs.seg, 4, q_a, q_b, spec.corridor_step_s)
        ok = _tally(vs.checks(q_b, goal_region, limits, spec), len(vs.trajs), failures, "vertex",
                    vs.requested, notes)
        fail_vertex = int(np.sum(~ok.reshape(spec.n_durations, 4).all(axis=1)))
        slack = 0.5 * spacing * vs.peak_velocity.max(axis=0)
        max_dev = radius
        corridor = spec.corridor_safety * (radius + slack)
    fail_kin = len(rs.errors)
    max_end, max_dur_err = 0.0, 0.0
    if rs.trajs:
        checks = rs.checks(q_b, goal_region, limits, spec)
        if np.all(np.isfinite(corridor)):
            ratio, _ = corridor_ratio(rs.seg, q_a, q_b, corridor, spec.random_time_samples)
            checks["corridor"] = ratio <= 1.0
        fail_kin += int(np.sum(~_tally(checks, len(rs.trajs), failures, "random", rs.requested, notes)))
        max_end, max_dur_err = float(rs.end_err.max()), float(rs.dur_err.max())
    if vs.trajs and not vs.errors:
        max_end = max(max_end, float(vs.end_err.max()))
        max_dur_err = max(max_dur_err, float(vs.dur_err.max()))
    if spec.corridor_cap_rad is not None and np.any(corridor > spec.corridor_cap_rad):
        failures["corridor_cap"] += 1
        notes.append(f"corridor {corridor.max():.4f} rad exceeds cap {spec.corridor_cap_rad}")

    cert = Certificate(
        n_kin=spec.n_random, fail_kin=fail_kin, n_vertex_dur=spec.n_durations, fail_vertex=fail_vertex,
        failure_bound=failure_bound(spec.n_random, fail_kin), max_end_error=max_end,
        max_duration_error_s=max_dur_err, max_deviation_rad=max_dev,
    )
    return CertificateResult(cert, corridor, dict(failures), notes[0] if notes else "")
