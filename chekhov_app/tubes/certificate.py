"""Per-edge kinematic certificate of the segment-following reference, and the exact worst start of a box.

From a start x0 ∈ R_i (at rest reference acceleration) the reference is q_a + s_T(t)·d + r(t)
(follower.py): the line s_T depends on T only, and joint j's residual r_j on (q0_j, q̇0_j) only
(``Synchronization.No``: each joint is solved on its own; tested bit for bit). Three facts follow.

1. Worst-case minimum time. T_min(x0) = max(T_line, max_j τ_j(x0_j)), T_line the line's minimum
   (a constant) and τ_j the residual's time-optimal duration. For the integrator chain with box
   limits on jerk, acceleration and velocity, the start states that reach rest at 0 within τ form a
   convex set (linear dynamics, convex constraints), and reaching within τ implies reaching at any
   τ' > τ (arrive, then wait). So τ_j is quasi-convex and its maximum over the joint's (q, q̇)
   rectangle is at one of its 4 corners: 4 unsynchronised solves give the exact maximum over R_i.
   It is also the switch time τ of every start-mode reference, which is why τ_j <= τ must hold.

2. Vertex sweep. At a fixed T every vertex's reference is the common line plus, per joint, the
   residual of that joint's corner. The 4 corner-pattern references at T therefore contain, joint
   by joint, the motion of all 2^14 vertices at T; checking them checks all vertices.

3. Corridor. Up to T, |q_j(t) − (q_a + s(t)d)_j| = |r_j(t)| with s(t) ∈ [0, 1], so the corridor is
   r_j = max over R_i and t of |r_j|, independent of T. The peak of a time-optimal stop-and-return
   is the start offset plus the distance travelled while reversing: the profile brakes at full
   effort first, so that distance grows with the outward speed, and a start moving inwards
   overshoots by less than it would have travelled outwards. The maximum is therefore at the corner
   (offset, speed both outward), and the exact peaks of the 4 corner residuals give it (tests
   check it against dense grids of each rectangle, and each build's random interior samples must
   lie inside the corridor).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from chekhov_app.errors import PlanningError
from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes.follower import SegmentFollower
from chekhov_app.tubes.profiles import (N_SEGMENTS, compose_segments, corridor_ratio, evaluate_segments,
                                       line_range, segment_extremes, segments_from_profiles)
from chekhov_app.tubes.regions import Region
from chekhov_app.tubes.spec import CertificateSpec
from chekhov_app.tubes.tube import Certificate, failure_bound

_LIMIT_RTOL = 1e-9
_SEGMENT_TOL = 1e-9
_CORRIDOR_SLACK_RAD = 1e-9
_POSITION_TOL_RAD = 1e-9
"""How far past a joint limit (and past the goal region, which is clipped at the limits) a reference may end or
reach: a goal exactly on a limit (MotionBenchMaker's sit there) otherwise fails by float rounding alone (the composed
jerk profile lands ~1e-16 rad out). 1 nrad is far below any plant's resolution, like the 1e-9 of the other limits."""
"""Added to the exact corridor: the worst vertex attains it, so rounding alone could put a sample outside."""


@dataclass(frozen=True, eq=False)
class WorstStart:
    """The largest minimum time over a start box and what it is made of.

    ``t_min_s = max(line_time_s, residual_time_s)``; ``residual_time_s`` is the largest residual
    time over the box (the references' switch time), ``per_joint_s`` its per-joint maxima and
    ``state`` a vertex attaining them. ``corner_dt``/``corner_j`` (4, 7, 9) are the residuals of
    the 4 corner patterns, from ``corner_start`` (4, 7, 3).
    """

    t_min_s: float
    line_time_s: float
    residual_time_s: float
    per_joint_s: np.ndarray
    state: np.ndarray
    corner_dt: np.ndarray
    corner_j: np.ndarray
    corner_start: np.ndarray


def worst_start(follower: SegmentFollower, region: Region, q_a, q_b) -> WorstStart:
    """max over x0 ∈ region of the reference's minimum time, exact by quasi-convexity (module doc)."""
    q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
    cq, cv = region.joint_corners()
    dts, js, durs = [], [], []
    for k in range(4):
        dt, jerk, dur = follower.residual(cq[k] - q_a, cv[k])
        dts.append(dt)
        js.append(jerk)
        durs.append(dur)
    times = np.array(durs)
    arg = np.argmax(times, axis=0)
    cols = np.arange(NDOF)
    per_joint = times[arg, cols]
    residual_time = float(per_joint.max())
    shared_s, full_s = follower.line_limits(q_b - q_a)
    _, _, line_time = follower.line((0.0, 0.0, 0.0), shared_s, full_s, residual_time, 0.0)
    start = np.stack([cq - q_a, cv, np.zeros_like(cq)], axis=2)
    return WorstStart(max(line_time, residual_time), line_time, residual_time, per_joint,
                      np.concatenate([cq[arg, cols], cv[arg, cols]]),
                      np.array(dts).reshape(4, NDOF, N_SEGMENTS), np.array(js).reshape(4, NDOF, N_SEGMENTS), start)


@dataclass(frozen=True, eq=False)
class CertificateResult:
    certificate: Certificate
    corridor_radius: np.ndarray
    failures: dict[str, int]
    first_failure: str


def _checks(seg, requested, q_b, goal_region: Region, limits: Limits, spec: CertificateSpec):
    """name -> bool per reference, plus end and duration errors; the end state comes from integrating
    the composed jerk profile ourselves, an independent check that both parts land on target."""
    q_end, v_end, _ = evaluate_segments(seg, seg.duration[:, None])
    end = np.concatenate([q_end[:, 0], v_end[:, 0]], axis=1)
    end_err = np.max(np.abs(end - np.concatenate([q_b, np.zeros(NDOF)])), axis=1)
    dur_err = np.abs(seg.duration - requested)
    ext = segment_extremes(seg)
    checks = {
        "duration": dur_err <= spec.duration_tol_s,
        "end_state": (end_err <= spec.end_tol) & goal_region.contains(end, tol=_POSITION_TOL_RAD),
        "velocity": np.all(ext["velocity"] <= limits.velocity * (1 + _LIMIT_RTOL), axis=1),
        "acceleration": np.all(ext["acceleration"] <= limits.acceleration * (1 + _LIMIT_RTOL), axis=1),
        "jerk": np.all(ext["jerk"] <= limits.jerk * (1 + _LIMIT_RTOL), axis=1),
        "position_limit": np.all((ext["position_min"] >= limits.position_lower - _POSITION_TOL_RAD)
                                 & (ext["position_max"] <= limits.position_upper + _POSITION_TOL_RAD), axis=1),
    }
    return checks, end_err, dur_err


def _line_checks(line_dt, line_j, line_start) -> tuple[np.ndarray, np.ndarray]:
    """Exact s-range per line: (on the segment, excess beyond [0, 1])."""
    lo, hi = line_range(line_dt, line_j, line_start)
    excess = np.maximum(np.maximum(hi - 1.0, -lo), 0.0)
    return excess <= _SEGMENT_TOL, excess


def _tally(checks: dict[str, np.ndarray], failures: Counter, label: str, requested: np.ndarray,
           notes: list[str]) -> np.ndarray:
    ok = np.ones(len(requested), dtype=bool)
    for name, passed in checks.items():
        bad = np.flatnonzero(~passed)
        if bad.size:
            failures[f"{label}_{name}"] += int(bad.size)
            notes.append(f"{label} {name} at T={requested[bad[0]]:.6f}")
        ok &= passed
    return ok


def certify(q_a, q_b, start_region: Region, goal_region: Region, duration_bounds: tuple[float, float],
            limits: Limits, spec: CertificateSpec, rng: np.random.Generator, *, follower: SegmentFollower,
            worst: WorstStart | None = None) -> CertificateResult:
    """Check the references the executive would fly from R_i at durations in D.

    ``follower`` carries the split; its limits are the ones the references are built with, and
    ``limits`` the ones they are checked against (they differ only in tests that must fail).
    ``worst`` is ``worst_start(follower, start_region, q_a, q_b)`` if already computed.

    Vertex sweep: the 4 corner patterns at ``n_durations`` durations spread evenly over D (both
    ends included), which covers all 2^14 vertices at those durations. Random part: ``n_random``
    (x0, T) pairs, x0 half random vertices and half uniform in R_i, T uniform in D, solved through
    ``SegmentFollower.plan`` like ``reference``; these carry the rule-of-three bound. Every reference
    passes iff: it solves in start mode with its residual done by the switch time; its duration is
    T (± ``duration_tol_s``); integrating its jerk profile ourselves ends within ``end_tol`` of
    (q_b, 0) and inside R_g; peak |q̇|, |q̈|, |jerk| and the position range are within ``limits``
    (exact from the profiles; Ruckig does not enforce position limits); the line stays in s ∈ [0, 1].
    Random references must also lie in the corridor (``corridor_ratio``, exact at each instant);
    with ``corridor_cap_rad`` set, a wider corridor fails the edge.
    """
    q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
    t_lo, t_hi = duration_bounds
    failures: Counter[str] = Counter()
    notes: list[str] = []
    worst = worst_start(follower, start_region, q_a, q_b) if worst is None else worst
    tau = worst.residual_time_s
    shared_s, full_s = follower.line_limits(q_b - q_a)
    durations = np.linspace(t_lo, t_hi, spec.n_durations)

    # vertex sweep: one line per duration, the 4 corner residuals shared by all of them
    corner_time = np.sum(worst.corner_dt, axis=2).max(axis=1)
    fail_vertex, max_end, max_dur_err, excess = spec.n_durations, 0.0, 0.0, np.zeros(1)
    try:
        lines = [follower.line((0.0, 0.0, 0.0), shared_s, full_s, tau, float(t)) for t in durations]
    except PlanningError as err:
        failures["vertex_ruckig_error"] += 1
        notes.append(f"vertex ruckig_error: {err}")
        lines = None
    if lines is not None:
        line_dt = np.repeat(np.array([x[0] for x in lines]), 4, axis=0)
        line_j = np.repeat(np.array([x[1] for x in lines]), 4, axis=0)
        line_start = np.zeros((len(line_dt), 3))
        total = np.maximum(np.repeat([x[2] for x in lines], 4), np.tile(corner_time, spec.n_durations))
        tile = (spec.n_durations, 1, 1)
        seg = compose_segments(line_dt, line_j, line_start, np.tile(worst.corner_dt, tile),
                               np.tile(worst.corner_j, tile), np.tile(worst.corner_start, tile), q_a, q_b, total)
        sweep_req = np.repeat(durations, 4)
        checks, end_err, dur_err = _checks(seg, sweep_req, q_b, goal_region, limits, spec)
        checks["on_segment"], excess = _line_checks(line_dt, line_j, line_start)
        ok = _tally(checks, failures, "vertex", sweep_req, notes)
        fail_vertex = int(np.sum(~ok.reshape(spec.n_durations, 4).all(axis=1)))
        max_end, max_dur_err = float(end_err.max()), float(dur_err.max())

    # corridor: the residual's exact peak over the corners (it does not depend on T)
    res_seg = segments_from_profiles(worst.corner_dt, worst.corner_j, worst.corner_start[:, :, 0],
                                     worst.corner_start[:, :, 1], 0.0, corner_time)
    ext = segment_extremes(res_seg)
    peak = np.maximum(np.abs(ext["position_min"]), np.abs(ext["position_max"])).max(axis=0)
    max_dev = peak + excess.max() * np.abs(q_b - q_a)
    corridor = spec.corridor_safety * max_dev + _CORRIDOR_SLACK_RAD

    # random part, through the reference's own code path
    n_vert = spec.n_random // 2
    rand_x = np.vstack([start_region.sample_vertices(rng, n_vert), start_region.sample(rng, spec.n_random - n_vert)])
    rand_t = rng.uniform(t_lo, t_hi, size=spec.n_random)
    plans, requested, fail_kin = [], [], 0
    for x0, t_req in zip(rand_x, rand_t):
        try:
            plan = follower.plan(q_a, q_b, start_region, tau, x0, float(t_req))
        except PlanningError as err:
            failures["random_ruckig_error"] += 1
            notes.append(f"random ruckig_error: {err}")
            fail_kin += 1
            continue
        if plan is None:  # only a start outside R_i can leave no candidate; the samples are inside
            failures["random_no_plan"] += 1
            notes.append(f"random no_plan: no reference from {x0.tolist()} fits the limits")
            fail_kin += 1
            continue
        plans.append(plan)
        requested.append(float(t_req))
    if plans:
        req = np.array(requested)
        seg = follower.compose(plans, q_a, q_b)
        checks, end_err, dur_err = _checks(seg, req, q_b, goal_region, limits, spec)
        checks["mode"] = np.array([p.mode == "start" and p.residual_s <= tau for p in plans])
        checks["on_segment"], _ = _line_checks(np.array([p.line_dt for p in plans]),
                                               np.array([p.line_j for p in plans]),
                                               np.array([p.line_start for p in plans]))
        ratio, _ = corridor_ratio(seg, q_a, q_b, corridor, spec.random_time_samples)
        checks["corridor"] = ratio <= 1.0
        fail_kin += int(np.sum(~_tally(checks, failures, "random", req, notes)))
        max_end, max_dur_err = max(max_end, float(end_err.max())), max(max_dur_err, float(dur_err.max()))
    if spec.corridor_cap_rad is not None and np.any(corridor > spec.corridor_cap_rad):
        failures["corridor_cap"] += 1
        notes.append(f"corridor {corridor.max():.4f} rad exceeds cap {spec.corridor_cap_rad}")

    cert = Certificate(
        n_kin=spec.n_random, fail_kin=fail_kin, n_vertex_dur=spec.n_durations, fail_vertex=fail_vertex,
        failure_bound=failure_bound(spec.n_random, fail_kin), max_end_error=max_end,
        max_duration_error_s=max_dur_err, max_deviation_rad=max_dev,
    )
    return CertificateResult(cert, corridor, dict(failures), notes[0] if notes else "")
