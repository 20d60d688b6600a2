"""The tube reference: a 1-DOF profile along the edge's straight segment plus a decaying residual.

    q_ref(t) = q_a + s(t)·d + r(t),   d = q_b − q_a

- **Line** s(t): a jerk-limited 1-DOF Ruckig profile to rest at s = 1 with exact duration T. Up to
  the switch time τ it runs under the *shared* limits S = F − R, as scalar limits
  min_j S_j / |d_j|; from its state at τ a second 1-DOF solve finishes under the full limits F.
- **Residual** r(t): per joint, Ruckig's time-optimal motion (``Synchronization.No``) from the
  off-segment part of the start state to rest at 0 under the residual limits R. It is done by τ.

While both parts move (t < τ) each joint's |q̇|, |q̈| and |jerk| are at most S_j + R_j = F_j
(triangle inequality); after τ the residual is at rest and the line alone is within F. So every
reference respects the limits by construction (``reference`` still checks the exact peaks). The
line stays in s ∈ [0, 1], so the distance from the segment is at most |r_j(t)|, and r ≡ 0 after τ.

How a start state is split (``SegmentFollower.plan``):
- *start*: x0 in the tube's start box R_i with zero start acceleration. The line starts at rest at
  s = 0 and the residual takes all of (q0 − q_a, q̇0): each joint's residual depends on that joint's
  own start only, and the line on nothing but T, which makes the certificate exhaustive over the
  2^14 box vertices. τ is the tube's ``residual_time_s``, the largest residual time over R_i.
- *reseed*: any other state (mid-edge, after a push or a hold; the executive passes the reference
  acceleration). (s, ṡ, s̈) are the L2 projections of (q0 − q_a, q̇0, q̈0) on d, s clipped to
  [0, 1], and the residual takes the rest. Its limits R are raised where its start needs more
  (|ṙ| plus the unavoidable overshoot ṙ·r̈ > 0, |r̈|) and S shrinks by the same amount; τ is the
  residual's own duration. If that misses the remaining time, other splits are tried
  (``RESEED_CANDIDATES``): one through the joint that binds the line, whose residual is then zero,
  with the residual getting what the line alone leaves unused (a re-seed late in an edge, while the
  line decelerates at its limit), and larger residual shares.
- *direct*: if no such split fits the limits (a re-seed state far off the segment), the 7-DOF
  time-synchronised Ruckig reference to q_b under F. It leaves the segment; ``mode`` says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, NamedTuple

import numba
import numpy as np
from ruckig import InputParameter, Ruckig, Synchronization, Trajectory

from chekhov_app.errors import PlanningError
from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes.generator import ReferenceGenerator, profile_rows, profile_segments, solve
from chekhov_app.tubes.profiles import (N_SEGMENTS, Segments, compose_segments, evaluate_segments,
                                       line_extremes, within_limits)
from chekhov_app.tubes.regions import Region

_LIMIT_RTOL = 1e-9
_ZERO_ROW = [0.0] * N_SEGMENTS
MODES = ("start", "reseed", "direct")
RESEED_CANDIDATES = (("l2", 0.0), ("bottleneck", "leftover"), ("l2", 0.3), ("l2", 0.5))
"""Re-seed splits tried in order (``SegmentFollower.plans``): the projection of the state on the segment,
and the residual's share: a fraction of the full limits on top of the tube's R, or "leftover", what the
line alone would not use. Each is also raised to what the residual's start needs."""


@dataclass(frozen=True, eq=False)
class Reference:
    """One reference motion: piecewise-constant-jerk joint rows (``segments``, one trajectory).

    ``duration`` (s) equals the requested duration when that is feasible and is the reference's
    own minimum otherwise, so ``duration > duration_s`` is the "cannot make it" signal. ``mode`` is
    how the start state was split (module doc); ``switch_time_s`` is where the line leaves the
    shared limits and ``residual_time_s`` when the residual is at rest (on the segment after it).
    """

    segments: Segments
    duration: float
    mode: str
    switch_time_s: float
    residual_time_s: float

    def at_time(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at ``t`` s, each (7,); t is clamped to [0, duration]."""
        q, qd, qdd = evaluate_segments(self.segments, np.array([[float(t)]]))
        return q[0, 0], qd[0, 0], qdd[0, 0]


class Plan(NamedTuple):
    """A reference before composition: line rows (``profiles.LINE_WIDTH``) and residual rows (7 × 9) with starts."""

    line_dt: list[float]
    line_j: list[float]
    line_start: tuple[float, float, float]
    res_dt: list[float]
    res_j: list[float]
    res_start: np.ndarray
    duration: float
    mode: str
    switch_s: float
    residual_s: float


@numba.njit(cache=True)
def _scalar_limits(shared, full, d, out) -> bool:
    """out[0] / out[1] = min over moving joints of shared / full limits over |d_j|; False if none moves."""
    out[:, :] = np.inf
    moving = False
    for i in range(d.shape[0]):
        ad = abs(d[i])
        if ad == 0.0:
            continue
        moving = True
        for row in range(3):
            out[0, row] = min(out[0, row], shared[row, i] / ad)
            out[1, row] = min(out[1, row], full[row, i] / ad)
    return moving


@numba.njit(cache=True)
def _reseed_split(full, res_tube, share, rv, ra, line_v0, line_a0, line_outward, moving, res) -> bool:
    """Residual limits R for a re-seed (into ``res``, (3, 7)); False if S = F − R is not positive.

    R starts at max(``res_tube``, share·F), ``res_tube`` being the tube's R or what the line leaves
    unused. Per joint, velocity and acceleration are raised to what the residual's start needs (|ṙ|, plus the overshoot ṙ r̈ > 0 forces; |r̈|) and capped at F minus what
    the line's start needs, so neither part starts outside its own limits (a part that did would
    brake, and the sum could exceed F). Where both cannot fit, the line starts above its share and
    brakes, shedding acceleration at its jerk share while the residual builds it at its own; the
    residual's jerk is then capped at half of F so that it is the slower of the two, and the
    caller's exact peak check must still clear the result.
    """
    ok = True
    for i in range(full.shape[1]):
        rj = max(res_tube[2, i], share * full[2, i])
        need_v = abs(rv[i])
        if rv[i] * ra[i] > 0.0:
            need_v += ra[i] * ra[i] / min(2.0 * rj, full[2, i])
        line_need_v = line_v0[i]
        if line_outward and line_a0[i] > 0.0:
            line_need_v += line_a0[i] * line_a0[i] / (2.0 * max(full[2, i] - rj, 1e-12 * full[2, i]))
        need_v *= 1.0 + 1e-9
        need_a = abs(ra[i]) * (1.0 + 1e-9)
        cap_v = full[0, i] - line_need_v * (1.0 + 1e-9)
        cap_a = full[1, i] - line_a0[i] * (1.0 + 1e-9)
        rv_i = max(res_tube[0, i], share * full[0, i], need_v)
        ra_i = max(res_tube[1, i], share * full[1, i], need_a)
        if cap_v >= need_v:
            rv_i = min(rv_i, cap_v)
        else:
            rj = min(rj, 0.5 * full[2, i])
        if cap_a >= need_a:
            ra_i = min(ra_i, cap_a)
        else:
            rj = min(rj, 0.5 * full[2, i])
        res[0, i], res[1, i], res[2, i] = rv_i, ra_i, rj
        for row in range(3):
            if res[row, i] <= 0.0 or (moving[i] and full[row, i] - res[row, i] <= 0.0):
                ok = False
    return ok


def _truncate(dt: list[float], t_end: float) -> list[float]:
    out, t = [], 0.0
    for h in dt:
        h = min(h, max(t_end - t, 0.0))
        out.append(h)
        t += h
    return out


class SegmentFollower:
    """Ruckig objects and limit split for segment-following references (one per set of limits).

    ``residual_velocity/acceleration/jerk`` (rad/s, rad/s², rad/s³; scalars or per joint) are R,
    the residual's share of the limits; each must be below the joint's limit. ``limits_full``,
    ``limits_residual`` and ``limits_shared`` are the (3, 7) rows (v, a, j) of F, R and S = F − R.
    """

    _limits: Limits | None
    _line_key: bytes | None  # direction of the memoised line_limits, and its value
    _line_limits: tuple[list[float], list[float]] | None
    _direct: ReferenceGenerator | None

    def __init__(self, limits: Limits, residual_velocity, residual_acceleration, residual_jerk):
        if not isinstance(limits, Limits):
            raise ValueError(f"limits: expected a Limits, got {type(limits).__name__}")
        self._limits = limits
        self._setup(limits.velocity, limits.acceleration, limits.jerk,
                    (residual_velocity, residual_acceleration, residual_jerk))

    @classmethod
    def from_arrays(cls, velocity, acceleration, jerk, residual_velocity, residual_acceleration,
                    residual_jerk) -> "SegmentFollower":
        """Same, from the (7,) limit arrays a tube stores; skips building a ``Limits`` (≈50 µs) until needed."""
        self = cls.__new__(cls)
        self._limits = None
        v, a, j = (np.asarray(x, dtype=float) for x in (velocity, acceleration, jerk))
        self._setup(v, a, j, (residual_velocity, residual_acceleration, residual_jerk))
        return self

    @property
    def limits(self) -> Limits:
        """The full limits F (position and torque limits are the defaults when built ``from_arrays``)."""
        if self._limits is None:
            self._limits = Limits(velocity=self.limits_full[0], acceleration=self.limits_full[1],
                                  jerk=self.limits_full[2])
        return self._limits

    def _setup(self, velocity, acceleration, jerk, residual) -> None:
        self.limits_full = np.stack([velocity, acceleration, jerk])
        res = []
        for name, value, lim in zip(("residual_velocity", "residual_acceleration", "residual_jerk"), residual,
                                    self.limits_full):
            arr = np.array(np.broadcast_to(np.asarray(value, dtype=float), (NDOF,)))
            bad = np.flatnonzero(~np.isfinite(arr) | (arr <= 0) | (arr >= lim))
            if bad.size:
                k = int(bad[0])
                raise ValueError(f"{name}: joint {k + 1} value {arr[k]} must be > 0 and below its limit {lim[k]}")
            res.append(arr)
        self.limits_residual = np.stack(res)
        self.limits_shared = self.limits_full - self.limits_residual
        self._line_otg = Ruckig(1)
        self._line_inp = InputParameter(1)
        self._line_inp.target_position = [1.0]
        self._p1, self._p2 = Trajectory(1), Trajectory(1)
        self._res_otg = Ruckig(NDOF)
        self._res_traj = Trajectory(NDOF)
        inp = InputParameter(NDOF)
        inp.synchronization = Synchronization.No
        inp.target_position = [0.0] * NDOF
        self._res_inp = inp
        self._set_residual_limits(self.limits_residual)
        self._line_key = None
        self._line_limits = None
        self._direct = None

    def _set_residual_limits(self, res: np.ndarray) -> None:
        self._res_inp.max_velocity = res[0].tolist()
        self._res_inp.max_acceleration = res[1].tolist()
        self._res_inp.max_jerk = res[2].tolist()

    # ------------------------------------------------------------------ parts

    def line_limits(self, d, shared: np.ndarray | None = None) -> tuple[list[float], list[float]]:
        """Scalar (v, a, j) limits of s under the shared and the full joint limits, for direction ``d``."""
        d = np.asarray(d, dtype=float)
        key = d.tobytes() if shared is None else None
        if key is not None and key == self._line_key and self._line_limits is not None:
            return self._line_limits
        out = np.empty((2, 3))
        if not _scalar_limits(self.limits_shared if shared is None else shared, self.limits_full, d, out):
            raise ValueError("q_b: equals q_a; a segment needs two distinct configurations")
        limits = (out[0].tolist(), out[1].tolist())
        if key is not None:
            self._line_key, self._line_limits = key, limits
        return limits

    def line(self, start, shared_s, full_s, switch_s: float,
             duration_s: float) -> tuple[list[float], list[float], float]:
        """s(t) from ``start`` (s, ṡ, s̈) to rest at 1: shared limits up to ``switch_s``, then full.

        Returns ``profiles.LINE_WIDTH`` segment lengths and jerks and the duration: ``duration_s`` when
        feasible (0 asks for the fastest), else the minimum. Rest targets have no blocked
        durations, and the shared-limit profile's own continuation is feasible under the full
        limits, so every duration above the minimum is met exactly.
        """
        inp = self._line_inp
        inp.current_position = [float(start[0])]
        inp.current_velocity = [float(start[1])]
        inp.current_acceleration = [float(start[2])]
        if switch_s > 0.0:
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = ([x] for x in shared_s)
            inp.minimum_duration = duration_s if duration_s > 0.0 else None
            solve(self._line_otg, inp, self._p1)
            (dt1, j1), = profile_rows(self._p1)
            d1 = self._p1.duration
            if d1 <= switch_s:
                return dt1 + _ZERO_ROW, j1 + _ZERO_ROW, d1
            p, v, a = self._p1.at_time(switch_s)
            inp.current_position, inp.current_velocity, inp.current_acceleration = p, v, a
            dt1 = _truncate(dt1, switch_s)
        else:
            switch_s = 0.0
            dt1, j1 = _ZERO_ROW, _ZERO_ROW
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = ([x] for x in full_s)
        rest = duration_s - switch_s
        inp.minimum_duration = rest if rest > 0.0 else None
        solve(self._line_otg, inp, self._p2)
        (dt2, j2), = profile_rows(self._p2)
        return dt1 + dt2, j1 + j2, switch_s + self._p2.duration

    def residual(self, e, v, a=None, limits: np.ndarray | None = None) -> tuple[list[float], list[float], list[float]]:
        """Per-joint time-optimal motion from (e, v, a) to rest at 0: flat 7×9 lengths and jerks, and
        each joint's duration. ``limits`` (3, 7) overrides R for this call."""
        e = np.asarray(e, dtype=float).tolist()
        v = np.asarray(v, dtype=float).tolist()
        a = None if a is None else np.asarray(a, dtype=float).tolist()
        if not (any(e) or any(v) or (a is not None and any(a))):
            return [0.0] * (NDOF * N_SEGMENTS), [0.0] * (NDOF * N_SEGMENTS), [0.0] * NDOF
        inp = self._res_inp
        inp.current_position = e
        inp.current_velocity = v
        inp.current_acceleration = [0.0] * NDOF if a is None else a
        if limits is not None:
            self._set_residual_limits(limits)
        try:
            solve(self._res_otg, inp, self._res_traj)
        finally:
            if limits is not None:
                self._set_residual_limits(self.limits_residual)
        dt, jerk, dur = [], [], []
        for row_t, row_j in profile_rows(self._res_traj):
            dt += row_t
            jerk += row_j
            dur.append(sum(row_t))
        return dt, jerk, dur

    # ------------------------------------------------------------------ references

    def plans(self, q_a, q_b, start_region: Region, residual_time_s: float, x0, duration_s: float,
              a0=None) -> Iterator[Plan]:
        """Candidate references for ``x0`` (module doc), in order of preference.

        Start mode yields one plan, with the tube's split. Re-seed mode yields one per entry of
        ``RESEED_CANDIDATES`` (skipping splits that do not fit the limits): a larger share decays
        the residual faster at the cost of the line's first part; the leftover shares keep the
        line as fast as it would be alone, which a re-seed late in an edge, while the line
        decelerates at its limit, needs.
        """
        q_a = np.asarray(q_a, dtype=float)
        q_b = np.asarray(q_b, dtype=float)
        x0 = np.asarray(x0, dtype=float)
        q0, v0 = x0[:NDOF], x0[NDOF:]
        d = q_b - q_a
        duration_s = float(duration_s)
        if (a0 is None or not np.any(a0)) and bool(((x0 >= start_region.lo) & (x0 <= start_region.hi)).all()):
            e, rv = q0 - q_a, v0
            res_dt, res_j, res_dur = self.residual(e, rv)
            tau = max(res_dur)
            switch = max(float(residual_time_s), tau)
            shared_s, full_s = self.line_limits(d)
            line_dt, line_j, line_dur = self.line((0.0, 0.0, 0.0), shared_s, full_s, switch, duration_s)
            res_start = np.zeros((NDOF, 3))
            res_start[:, 0], res_start[:, 1] = e, rv
            yield Plan(line_dt, line_j, (0.0, 0.0, 0.0), res_dt, res_j, res_start, max(line_dur, tau), "start",
                       switch, tau)
            return
        a0 = np.zeros(NDOF) if a0 is None else np.asarray(a0, dtype=float)
        moving = d != 0
        _, full_s = self.line_limits(d)
        split, leftover = {}, {}
        for projection, share in RESEED_CANDIDATES:
            if projection not in split:
                split[projection] = self._split(q0, v0, a0, q_a, d, projection)
            line_start, res_start = split[projection]
            if share == "leftover":
                if projection not in leftover:
                    leftover[projection] = self._leftover(line_start, d, full_s, duration_s)
                base = leftover[projection]
                if base is None:
                    continue
            else:
                base = self.limits_residual
            res = np.empty((3, NDOF))
            if not _reseed_split(self.limits_full, base, 0.0 if share == "leftover" else share,
                                 res_start[:, 1].copy(), res_start[:, 2].copy(), np.abs(line_start[1] * d),
                                 np.abs(line_start[2] * d), line_start[1] * line_start[2] > 0.0, moving, res):
                continue
            try:
                res_dt, res_j, res_dur = self.residual(res_start[:, 0], res_start[:, 1], res_start[:, 2], res)
                tau = max(res_dur)
                shared_s, _ = self.line_limits(d, self.limits_full - res)
                line_dt, line_j, line_dur = self.line(line_start, shared_s, full_s, tau, duration_s)
            except PlanningError:  # this split only; the next one, or the direct reference, may solve
                continue
            yield Plan(line_dt, line_j, line_start, res_dt, res_j, res_start, max(line_dur, tau), "reseed",
                       tau, tau)

    def _split(self, q0, v0, a0, q_a, d, projection: str):
        """(line start (s, ṡ, s̈), residual start (7, 3)) of a re-seed state.

        "l2" projects the state on d; "bottleneck" reads it off the joint that binds the line's
        acceleration (its residual is then zero, and it needs no share of the limits).
        """
        b: int | None = None  # the binding joint ("bottleneck")
        if projection == "l2":
            w = d
            dd = float(d @ d)
        else:
            b = int(np.argmax(np.abs(d) / self.limits_full[1]))
            w = np.zeros(NDOF)
            w[b] = d[b]
            dd = float(d[b] * d[b])
        s0 = min(max(float((q0 - q_a) @ w) / dd, 0.0), 1.0)
        line_start = (s0, float(v0 @ w) / dd, float(a0 @ w) / dd)
        res_start = np.empty((NDOF, 3))
        res_start[:, 0] = q0 - q_a - s0 * d
        res_start[:, 1] = v0 - line_start[1] * d
        res_start[:, 2] = a0 - line_start[2] * d
        if b is not None:
            res_start[b] = 0.0
        return line_start, res_start

    def _leftover(self, line_start, d, full_s, duration_s: float) -> np.ndarray | None:
        """What the line alone, under the full limits from ``line_start``, leaves of F per joint (3, 7)."""
        try:
            alone = self.line(line_start, full_s, full_s, 0.0, duration_s)
        except PlanningError:
            return None
        used = line_extremes(np.array([alone[0]]), np.array([alone[1]]), line_start)[0, :3]
        return np.maximum(self.limits_full - np.abs(d) * used[:, None] * (1 + 1e-9), 1e-9 * self.limits_full)

    def plan(self, q_a, q_b, start_region: Region, residual_time_s: float, x0, duration_s: float,
             a0=None) -> Plan | None:
        """The first candidate of ``plans`` (the certified one in start mode); None if none fits the limits."""
        return next(self.plans(q_a, q_b, start_region, residual_time_s, x0, duration_s, a0), None)

    def compose(self, plans: list[Plan], q_a, q_b) -> Segments:
        """Joint-space segments of ``plans`` (same edge), one trajectory each."""
        k = len(plans)
        return compose_segments(
            np.array([p.line_dt for p in plans]), np.array([p.line_j for p in plans]),
            np.array([p.line_start for p in plans]),
            np.array([p.res_dt for p in plans]).reshape(k, NDOF, N_SEGMENTS),
            np.array([p.res_j for p in plans]).reshape(k, NDOF, N_SEGMENTS),
            np.array([p.res_start for p in plans]), q_a, q_b, np.array([p.duration for p in plans]))

    def within_limits(self, seg: Segments) -> bool:
        """Whether every joint's exact peak |q̇|, |q̈|, |jerk| is within the full limits."""
        return within_limits(seg, self.limits_full, _LIMIT_RTOL)

    def reference(self, q_a, q_b, start_region: Region, residual_time_s: float, x0, duration_s: float,
                  a0=None) -> Reference:
        """The reference from ``x0`` to rest at ``q_b`` lasting ``duration_s`` if feasible (module doc).

        The first candidate within the limits that meets ``duration_s``; otherwise (or for
        ``duration_s = 0``) the fastest candidate within the limits, so any duration at or above a
        reported minimum is then met. ``direct`` only if no candidate is within the limits.
        """
        tried = []
        for plan in self.plans(q_a, q_b, start_region, residual_time_s, x0, duration_s, a0):
            if 0.0 < duration_s and plan.duration <= duration_s + 1e-9:
                seg = self.compose([plan], q_a, q_b)
                if self.within_limits(seg):
                    return Reference(seg, float(plan.duration), plan.mode, plan.switch_s, plan.residual_s)
            else:
                tried.append(plan)
        for plan in sorted(tried, key=lambda p: p.duration):  # none meets duration_s: the fastest within limits
            seg = self.compose([plan], q_a, q_b)
            if self.within_limits(seg):
                return Reference(seg, float(plan.duration), plan.mode, plan.switch_s, plan.residual_s)
        return self.direct(x0, q_b, duration_s, a0)

    def direct(self, x0, q_b, duration_s: float, a0=None) -> Reference:
        """7-DOF time-synchronised Ruckig reference under the full limits (leaves the segment)."""
        if self._direct is None:
            self._direct = ReferenceGenerator(self.limits)
        x0 = np.asarray(x0, dtype=float)
        a0 = np.zeros(NDOF) if a0 is None else np.asarray(a0, dtype=float)
        traj = self._direct.trajectory(x0[:NDOF], x0[NDOF:], q_b, duration_s if duration_s > 0 else None, a0=a0)
        seg = profile_segments([traj], x0[None, :NDOF], x0[None, NDOF:], a0[None])
        return Reference(seg, float(traj.duration), "direct", 0.0, 0.0)
