"""The certified reference motion of a tube, for the planner (preview, sweeps) and the executive.

It is the same computation the certificate checked: the segment-following reference of follower.py
(a 1-DOF profile along q_a → q_b plus a residual from the start offset, to rest at q_b, the goal
region centre unless that box is clipped at a joint limit) under the tube's limits and split.
"""

from __future__ import annotations

import numpy as np
from ruckig import Trajectory

from chekhov_app.robot.limits import NDOF
from chekhov_app.tubes.follower import Reference, SegmentFollower
from chekhov_app.tubes.generator import profile_segments
from chekhov_app.tubes.profiles import evaluate_segments
from chekhov_app.tubes.regions import STATE_DIM
from chekhov_app.tubes.tube import FlowTube


def tube_generator(tube: FlowTube) -> SegmentFollower:
    """A generator bound to the tube's limits and split (keep one per tube, or per limits, in hot loops:
    building one costs about as much as a ``reference`` call)."""
    return SegmentFollower.from_arrays(tube.max_velocity, tube.max_acceleration, tube.max_jerk,
                                       tube.residual_velocity, tube.residual_acceleration, tube.residual_jerk)


def reference(tube: FlowTube, x0, duration_s: float, *, a0=None,
              generator: SegmentFollower | None = None) -> Reference:
    """Reference from state ``x0`` (14,) to rest at the tube's goal, lasting ``duration_s`` if feasible.

    Certified for x0 ∈ R_i, a0 = 0 and duration_s ∈ D: it stays within ``tube.corridor_radius`` of
    the segment and ends in R_g at duration_s. From any other state (a re-seed; ``a0`` is the
    *reference* acceleration to start from) it follows the segment from the state's projection on it
    and is still within the limits; ``ref.duration > duration_s`` then means the schedule cannot be
    met from x0 (absorb fails), and ``ref.duration`` is the fastest this reference can do.
    ``duration_s = 0`` asks for the fastest. ``ref.mode == "direct"`` flags the rare re-seed state
    that no split fits, answered by plain 7-DOF Ruckig, which leaves the segment.
    Raises PlanningError(reason="reference_failed") if Ruckig cannot solve at all.
    """
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (STATE_DIM,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0: expected {STATE_DIM} finite values (q then q̇), got {x0.size}")
    duration_s = float(duration_s)
    if not np.isfinite(duration_s) or duration_s < 0:
        raise ValueError(f"duration_s: must be a finite number >= 0 ({duration_s})")
    if a0 is not None:
        a0 = np.asarray(a0, dtype=float).reshape(-1)
        if a0.shape != (NDOF,) or not np.all(np.isfinite(a0)):
            raise ValueError(f"a0: expected {NDOF} finite values, got {a0.size}")
    gen = tube_generator(tube) if generator is None else generator
    return gen.reference(tube.q_a, tube.q_b, tube.start_region, tube.residual_time_s, x0, duration_s, a0)


def sample_reference(traj: Reference | Trajectory, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q̇, q̈) of a reference (or a Ruckig trajectory) at ``times`` (m,) s, each (m, 7); vectorised,
    times clamped to [0, duration]."""
    times = np.asarray(times, dtype=float).reshape(-1)
    if not np.all(np.isfinite(times)):
        raise ValueError("times: values must be finite")
    seg = traj.segments if isinstance(traj, Reference) else profile_segments([traj])
    q, qd, qdd = evaluate_segments(seg, times[None, :])
    return q[0], qd[0], qdd[0]
