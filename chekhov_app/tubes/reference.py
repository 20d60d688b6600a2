"""The certified reference motion of a tube, for the planner (preview, sweeps) and the executive.

It is the same Ruckig call the certificate checked: time-synchronised, to rest at q_b (the goal-region
centre unless that box is clipped at a joint limit), under the tube's own v/a/j limits, with
``minimum_duration`` = the scheduled duration.
"""

from __future__ import annotations

import numpy as np
from ruckig import Trajectory

from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes.generator import ReferenceGenerator, profile_segments
from chekhov_app.tubes.profiles import evaluate_segments
from chekhov_app.tubes.regions import STATE_DIM
from chekhov_app.tubes.tube import FlowTube


def tube_generator(tube: FlowTube) -> ReferenceGenerator:
    """A generator bound to the tube's limits (keep one per tube, or per limits, in hot loops)."""
    limits = Limits(velocity=tube.max_velocity, acceleration=tube.max_acceleration, jerk=tube.max_jerk)
    return ReferenceGenerator(limits)


def reference(tube: FlowTube, x0, duration_s: float, *, a0=None,
              generator: ReferenceGenerator | None = None) -> Trajectory:
    """Ruckig reference from state ``x0`` (14,) to the tube's goal, lasting ``duration_s`` if feasible.

    Certified for x0 ∈ R_i, a0 = 0 and duration_s ∈ D. Outside that it is still Ruckig's answer, and
    ``traj.duration > duration_s`` then means the schedule cannot be met from x0 (absorb fails).
    ``a0`` is the acceleration to start from (the *reference* acceleration when re-seeding).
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
    return gen.trajectory(x0[:NDOF], x0[NDOF:], tube.q_b, duration_s, a0=a0)


def sample_reference(traj: Trajectory, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q̇, q̈) of a Ruckig trajectory at ``times`` (m,) s, each (m, 7); vectorised, times clamped to [0, T]."""
    times = np.asarray(times, dtype=float).reshape(-1)
    if not np.all(np.isfinite(times)):
        raise ValueError("times: values must be finite")
    q, qd, qdd = evaluate_segments(profile_segments([traj]), times[None, :])
    return q[0], qd[0], qdd[0]
