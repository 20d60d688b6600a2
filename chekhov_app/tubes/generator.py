"""Ruckig as the tube's reference generator, and the bridge from its profiles to ``profiles.py``.

One ``ReferenceGenerator`` owns the Ruckig objects for one set of limits, so hot loops set only
the start state per call (setting the limits costs as much as the solve). Sampling a trajectory
with ``Trajectory.at_time`` is one Python call per instant; the certificate needs thousands of
instants per edge, so ``profile_segments`` reads Ruckig's piecewise-constant-jerk profiles once and
the compiled kernels of ``profiles.py`` evaluate them.
"""

from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Synchronization, Trajectory

from chekhov_app.errors import PlanningError
from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes.profiles import N_SEGMENTS, Segments, segments_from_profiles

_NUDGE_RAD = 1e-9
"""Ruckig 0.19.4 can throw in step 1 exactly on a boundary between profile types (seen: a 0.06 rad
rest-to-rest move with a=3, j=30, where 2a³/j² = 0.06). Minimum time is continuous in the start
position, so retrying from 1 nrad away gives the same answer to ~1e-9 s."""


def solve(otg: Ruckig, inp: InputParameter, traj: Trajectory) -> None:
    """``otg.calculate`` with the boundary-case retry; PlanningError(reason="reference_failed") if it fails."""
    q0 = list(inp.current_position)
    try:
        try:
            result = otg.calculate(inp, traj)
        except RuckigError:
            inp.current_position = [x + _NUDGE_RAD for x in q0]
            try:
                result = otg.calculate(inp, traj)
            finally:
                inp.current_position = q0
    except RuckigError as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else "no message"
        raise PlanningError(f"ruckig failed from {q0}: {first}", reason="reference_failed") from None
    except ValueError as err:
        # the 0.19.4 binding cannot name some error codes (e.g. -101, a duration over Ruckig's cap)
        raise PlanningError(f"ruckig failed from {q0}: {err}", reason="reference_failed") from None
    if result != Result.Working:
        raise PlanningError(f"ruckig returned {result} from {q0}", reason="reference_failed")


def profile_rows(traj: Trajectory) -> list[tuple[list[float], list[float]]]:
    """Per DOF (9 segment lengths, 9 jerks): brake segments (zero unless present), then the 7 phases.

    A DOF's rows may end before ``traj.duration`` (unsynchronised solves); it is at rest after that.
    """
    rows = []
    for prof in traj.profiles[0]:
        if prof.accel.duration > 0.0:
            raise PlanningError("ruckig profile has a post-segment this evaluator does not model",
                                reason="unsupported_profile")
        b = prof.brake
        rows.append((b.t + prof.t, b.j + prof.j))
    return rows


class ReferenceGenerator:
    """7-DOF Ruckig bound to one set of velocity / acceleration / jerk limits (rest-to-rest targets).

    Time-synchronised, so the joints do not stay on the straight segment from off-centre starts; the
    tube reference is ``SegmentFollower`` (follower.py), which falls back to this only when a
    re-seed state cannot be split within the limits.
    """

    def __init__(self, limits: Limits):
        self.limits = limits
        self._otg = Ruckig(NDOF)
        self._traj = Trajectory(NDOF)
        self._sync = self._input(Synchronization.Time)
        self._free = self._input(Synchronization.No)

    def _input(self, sync) -> InputParameter:
        inp = InputParameter(NDOF)
        inp.max_velocity = self.limits.velocity
        inp.max_acceleration = self.limits.acceleration
        inp.max_jerk = self.limits.jerk
        inp.current_acceleration = [0.0] * NDOF
        inp.target_velocity = [0.0] * NDOF
        inp.target_acceleration = [0.0] * NDOF
        inp.synchronization = sync
        return inp

    def _solve(self, inp: InputParameter, q0, v0, traj: Trajectory) -> None:
        inp.current_position = np.asarray(q0, dtype=float).tolist()  # pybind converts floats faster than numpy
        inp.current_velocity = np.asarray(v0, dtype=float).tolist()
        solve(self._otg, inp, traj)

    def independent_min_durations(self, q0, v0, q_target) -> np.ndarray:
        """Each joint's own minimum time to rest at ``q_target`` (s), from one unsynchronised solve."""
        self._free.target_position = np.asarray(q_target, dtype=float).tolist()
        self._solve(self._free, q0, v0, self._traj)
        return np.array(self._traj.independent_min_durations)

    def brake(self, q0, v0, a0=None, inset_rad: float = 0.05, acceleration=None) -> Trajectory:
        """Each joint to rest as fast as its limits allow, never aiming past its position limits.

        Unsynchronised (a stop should not wait for the slowest joint). The target is the joint's
        braking point clipped to ``inset_rad`` inside its range, so an arm pushed past a limit is
        brought back within it instead of being held against the joint stop. The default inset
        exceeds a tube's start box (0.03 rad), so a local tube can start where the arm came to rest.
        ``acceleration`` (per joint, >= the planning limits) lets an emergency stop use what the motors
        can do rather than the planning limits; jerk is scaled with it, keeping the ramp times.
        """
        v = np.asarray(v0, dtype=float)
        a_plan = np.asarray(self.limits.acceleration, float)
        a_max = a_plan if acceleration is None else np.maximum(np.asarray(acceleration, float), a_plan)
        j_max = np.asarray(self.limits.jerk, float) * (a_max / a_plan)
        reach = v * np.abs(v) / (2 * a_max) + v * a_max / (2 * j_max)  # distance to rest, jerk ramp included
        lo = self.limits.position_lower + inset_rad
        hi = self.limits.position_upper - inset_rad
        target = np.clip(np.asarray(q0, float) + reach, lo, hi)
        inp = self._free
        inp.target_position = target.tolist()
        if a0 is not None:
            inp.current_acceleration = np.asarray(a0, dtype=float).tolist()
        if acceleration is not None:
            inp.max_acceleration, inp.max_jerk = a_max.tolist(), j_max.tolist()
        traj = Trajectory(NDOF)
        try:
            self._solve(inp, q0, v, traj)
        finally:
            if a0 is not None:
                inp.current_acceleration = [0.0] * NDOF
            if acceleration is not None:
                inp.max_acceleration, inp.max_jerk = self.limits.acceleration, self.limits.jerk
        return traj

    def trajectory(self, q0, v0, q_target, duration_s: float | None = None, a0=None,
                   out: Trajectory | None = None) -> Trajectory:
        """Time-synchronised jerk-limited motion to rest at ``q_target``.

        With ``duration_s`` Ruckig returns exactly that duration when it is feasible and its own
        minimum otherwise, so ``traj.duration > duration_s`` is the "cannot make it" signal.
        ``a0`` defaults to zero (tubes start from rest references; the executive re-seeds with the
        reference acceleration). Pass ``out`` to reuse a Trajectory in hot loops.
        """
        inp = self._sync
        inp.target_position = np.asarray(q_target, dtype=float).tolist()
        inp.minimum_duration = None if duration_s is None else float(duration_s)
        if a0 is not None:
            inp.current_acceleration = np.asarray(a0, dtype=float).tolist()
        traj = Trajectory(NDOF) if out is None else out
        try:
            self._solve(inp, q0, v0, traj)
        finally:
            if a0 is not None:
                inp.current_acceleration = [0.0] * NDOF
        return traj


def profile_segments(trajs: list[Trajectory], q0=None, v0=None, a0=None) -> Segments:
    """Segments of Ruckig trajectories; only lengths and jerks are read, start states are integrated.

    Reading Ruckig's per-phase states costs 3× more, and integrating from the start state makes the
    end state an independent check that Ruckig's profile really lands on the target. Each row gets a
    rest tail to the trajectory's duration (a DOF of an unsynchronised solve may finish early).
    ``q0``/``v0``/``a0`` are (k, 7) start states; by default they are read from each trajectory at
    t = 0 (v0 and a0 default to 0 when only q0 is given).
    """
    k = len(trajs)
    width = N_SEGMENTS + 1
    dt = np.zeros((k, NDOF, width))
    jerk = np.zeros((k, NDOF, width))
    duration = np.array([traj.duration for traj in trajs], dtype=float)
    for n, traj in enumerate(trajs):
        rows = profile_rows(traj)
        dt[n, :, :N_SEGMENTS] = [r[0] for r in rows]
        jerk[n, :, :N_SEGMENTS] = [r[1] for r in rows]
    dt[:, :, N_SEGMENTS] = np.maximum(duration[:, None] - dt[:, :, :N_SEGMENTS].sum(axis=2), 0.0)
    if q0 is None:
        starts = np.array([traj.at_time(0.0) for traj in trajs], dtype=float).reshape(k, 3, NDOF)
        q0, v0, a0 = starts[:, 0], starts[:, 1], starts[:, 2]
    v0 = 0.0 if v0 is None else v0
    a0 = 0.0 if a0 is None else a0
    return segments_from_profiles(dt, jerk, q0, v0, a0, duration)
