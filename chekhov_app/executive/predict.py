"""Forward prediction for the execution monitor: roll the controller out on the robot model.

The monitor asks "from this state, with this reference, does the closed loop end inside R_g at t_f?". Ruckig
answers the kinematic half (the reference reaches the goal in time); this rollout answers the dynamic half with
the same computed-torque law, torque limits included, on pinocchio's forward dynamics (ABA), semi-implicit Euler.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from ..robot.limits import NDOF
from ..tubes import sample_reference

if TYPE_CHECKING:
    from ruckig import Trajectory

    from ..robot.model import Robot
    from ..tubes import Reference
    from .controller import TubeController


class _State(NamedTuple):
    t: float
    q: np.ndarray
    qd: np.ndarray


def rollout_end_state(robot: Robot, controller: TubeController, x0: np.ndarray, traj: Reference | Trajectory, *,
                      dt_s: float = 0.004) -> np.ndarray:
    """(14,) model state at the end of ``traj`` when ``controller`` tracks it from ``x0``."""
    model = robot.model
    data = model.createData()
    damping = np.asarray(model.damping, float)
    q = np.array(x0[:NDOF], float)
    v = np.array(x0[NDOF:], float)
    n = max(1, int(np.ceil(traj.duration / dt_s)))
    times = np.arange(1, n + 1) * (traj.duration / n)
    rq, rqd, rqdd = sample_reference(traj, np.concatenate([[0.0], times[:-1]]))
    h = traj.duration / n
    fast = getattr(controller, "command_arrays", None)  # unchecked: q, v and the sample rows are float64 7-vectors
    zero = np.zeros(NDOF)
    rq, rqd, rqdd = (np.ascontiguousarray(x, dtype=float) for x in (rq, rqd, rqdd))
    for k in range(n):
        if fast is not None:
            cmd = fast(q, v, zero, rq[k], rqd[k], rqdd[k])
        else:
            cmd = controller.command(_State(k * h, q, v), rq[k], rqd[k], rqdd[k])
        a = pin.aba(model, data, q, v, cmd.tau - damping * v - cmd.friction_tau)
        v = v + h * a
        q = q + h * v
    return np.concatenate([q, v])
