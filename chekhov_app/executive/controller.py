"""Computed-torque tracking of a tube's reference, with disturbance cancellation.

    τ = M(q)(q̈_ref + Kp e + Kd ė − d̂) + C(q, q̇) q̇ + g(q) + D q̇,   e = q_ref − q

makes every joint the decoupled error system ë + Kd ė + Kp e = d − d̂ (flow-tubes.md §2), the one the
tubes' duration sets and goal boxes were sized for. The whole rigid-body part is one RNEA call with the
commanded acceleration (RNEA(q, q̇, a) = M a + C q̇ + g, armature included), D q̇ is the MJCF's viscous
damping. ``d̂`` is the estimator's disturbance (``Estimate.disturbance``): cancelling it keeps the goal
box under a 20 % mass error, which leaves plain PD 27-83 mrad off (measured, home -> ready);
``reject_disturbance=False`` gives the plain law. Torques are clipped to ``limits.torque`` and the
clipped joints reported.

Dry friction (the MJCF's frictionloss f = 0.1 N m, which holds a wrist joint 0.4 rad back under plain
PD) is paid by a feed-forward on the *reference* velocity, F = f·tanh(q̇_ref / v_s). It cannot be left
to d̂: MuJoCo's friction is a soft constraint that acts like a stiff viscous damper below ~0.06 rad/s
(~1.6 N m s/rad on J6, c/M ~ 900 1/s), far faster than an observer that must also filter encoder
noise; a d̂-only loop left J6 44 mrad behind. With v_s = 0.03 rad/s the feed-forward is 96 % on where
MuJoCo's friction saturates (0.01 rad/s ended at 1.7 mrad, 0.03 at 1.1 mrad). Friction compensation
from the *estimated* velocity needs no wiring but passed only at v_s = 0.06 and failed at 0.03 and
0.1. The feed-forward is returned as ``Command.friction_tau``: the estimator must take it out of the
model acceleration, or d̂ learns to cancel friction a second time.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np
import pinocchio as pin

from ..robot.limits import NDOF, finite_vector
from .estimator import Estimate, joint_array

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..robot.model import Robot
    from ..tubes import FlowTube

KP_DEFAULT = 100.0  # ω = 10 rad/s, ζ = 1: tubes.ControllerSpec's defaults
KD_DEFAULT = 20.0
FRICTION_KNEE_RAD_S = 0.03


class Command(NamedTuple):
    """Motor torques [N m] (already clipped to the limits), which joints were clipped, and the part
    of the torque that is dry-friction feed-forward (pass it to ``StateEstimator.update``).
    ``n_saturated``: how many joints were clipped, counted while clipping (-1: not counted). ``accel``: the
    commanded acceleration; while no joint is clipped it is what the model makes of ``tau`` at the estimate
    (``StateEstimator.update_arrays(model_accel=...)``)."""

    tau: np.ndarray
    saturated: np.ndarray
    friction_tau: np.ndarray
    n_saturated: int = -1
    accel: np.ndarray | None = None

    @property
    def any_saturated(self) -> bool:
        # the count comes free from the clipping kernel; numpy's any() cost ~2 us of a ~40 us control cycle
        return self.n_saturated > 0 if self.n_saturated >= 0 else bool(self.saturated.any())


# The kernels take their per-joint constants as one stacked array: numba types every array argument on each
# call (~0.15 us apiece), and these run every 1 ms cycle.
GAIN_KP, GAIN_KD = 0, 1  # rows of the (2, 7) gains
CONST_DAMPING, CONST_FRICTION, CONST_LIMIT = 0, 1, 2  # rows of the (3, 7) joint constants


@numba.njit(cache=True)
def _acceleration(gains, ref_q, q, ref_qd, v, ref_qdd, dist, out):
    for j in range(out.shape[0]):
        out[j] = ref_qdd[j] + gains[0, j] * (ref_q[j] - q[j]) + gains[1, j] * (ref_qd[j] - v[j]) - dist[j]


@numba.njit(cache=True)
def _finish(tau, const, v, inv_knee, ref_qd, friction_out, saturated):
    """Add damping and friction feed-forward, clip in place; the number of clipped joints, -1 if any torque
    is not finite."""
    finite = True
    n = 0
    for j in range(tau.shape[0]):
        f = const[1, j] * math.tanh(ref_qd[j] * inv_knee) if inv_knee > 0.0 else 0.0
        friction_out[j] = f
        t = tau[j] + const[0, j] * v[j] + f
        if not math.isfinite(t):
            finite = False
        lim = const[2, j]
        s = abs(t) > lim
        saturated[j] = s
        n += s
        tau[j] = min(max(t, -lim), lim)
    return n if finite else -1


class TubeController:
    """One per control loop (it reuses pinocchio data and buffers; not thread-safe)."""

    def __init__(self, robot: Robot, *, kp: ArrayLike = KP_DEFAULT, kd: ArrayLike = KD_DEFAULT,
                 reject_disturbance: bool = True,
                 friction_knee_rad_s: float | None = FRICTION_KNEE_RAD_S):
        self._model = robot.model
        self._data = robot.model.createData()
        self._damping = np.array(robot.model.damping, dtype=float)
        self._friction = np.array(robot.model.friction, dtype=float)
        if friction_knee_rad_s is not None and not (isinstance(friction_knee_rad_s, (int, float))
                                                    and not isinstance(friction_knee_rad_s, bool)
                                                    and math.isfinite(friction_knee_rad_s) and friction_knee_rad_s > 0):
            raise ValueError(f"friction_knee_rad_s: expected a positive number or None, got {friction_knee_rad_s!r}")
        self._inv_knee = 0.0 if friction_knee_rad_s is None else 1.0 / float(friction_knee_rad_s)
        self._limit = np.array(robot.limits.torque, dtype=float)
        self._const = np.stack([self._damping, self._friction, self._limit])
        self.reject_disturbance = bool(reject_disturbance)
        self._gains = np.empty((2, NDOF))
        self._kp, self._kd = self._gains[GAIN_KP], self._gains[GAIN_KD]  # views: set_gains writes through
        self.set_gains(kp, kd)
        self._zero = np.zeros(NDOF)
        rest = Estimate(0.0, np.array(robot.home_q, dtype=float), self._zero, self._zero)
        self.command(rest, rest.q, self._zero, self._zero)  # numba: load (or compile) the kernels now

    @property
    def kp(self) -> np.ndarray:
        return self._kp.copy()

    @property
    def kd(self) -> np.ndarray:
        return self._kd.copy()

    def set_gains(self, kp: ArrayLike, kd: ArrayLike) -> None:
        """Per-joint (or scalar) gains [1/s², 1/s]; both must be > 0 for a stable error system."""
        gains = []
        for name, g in (("kp", kp), ("kd", kd)):
            try:
                g = np.broadcast_to(np.asarray(g, dtype=float), (NDOF,))
            except (TypeError, ValueError):
                raise ValueError(f"{name}: expected a number or {NDOF} numbers, got {g!r}") from None
            g = finite_vector(g, name)
            if np.any(g <= 0):
                raise ValueError(f"{name}: gains must be > 0 ({g.tolist()})")
            gains.append(g)
        self._kp[:], self._kd[:] = gains

    def use_tube(self, tube: FlowTube) -> None:
        """Take the gains the tube was certified with (``FlowTube.kp`` / ``kd``)."""
        self.set_gains(tube.kp, tube.kd)

    def command(self, estimate, ref_q, ref_qd, ref_qdd) -> Command:
        """Torque for the current estimate and the reference sample (q, q̇, q̈) at the estimate's time."""
        q = joint_array(estimate.q, "estimate.q")
        v = joint_array(estimate.qd, "estimate.qd")
        ref_q = joint_array(ref_q, "ref_q")
        ref_qd = joint_array(ref_qd, "ref_qd")
        ref_qdd = joint_array(ref_qdd, "ref_qdd")
        dist = getattr(estimate, "disturbance", None) if self.reject_disturbance else None
        dist = self._zero if dist is None else joint_array(dist, "estimate.disturbance")
        return self.command_arrays(q, v, dist, ref_q, ref_qd, ref_qdd)

    def command_arrays(self, q: np.ndarray, v: np.ndarray, dist: np.ndarray, ref_q: np.ndarray, ref_qd: np.ndarray,
                       ref_qdd: np.ndarray) -> Command:
        """``command`` without its argument checks, for the executive's 1 kHz loop (~2 us of its cycle): every
        argument must be a float64 7-vector (the kernels index without bounds checks); ``dist`` is used as given,
        whatever ``reject_disturbance`` says."""
        a = np.empty(NDOF)  # the Command keeps it
        _acceleration(self._gains, ref_q, q, ref_qd, v, ref_qdd, dist, a)
        tau = pin.rnea(self._model, self._data, q, v, a)  # a fresh array
        friction = np.empty(NDOF)
        saturated = np.empty(NDOF, dtype=np.bool_)
        n = _finish(tau, self._const, v, self._inv_knee, ref_qd, friction, saturated)
        if n < 0:
            raise ValueError(_which_bad(q, v, dist, ref_q, ref_qd, ref_qdd))
        return Command(tau, saturated, friction, n, a)


def _which_bad(q, v, dist, ref_q, ref_qd, ref_qdd) -> str:
    for name, x in (("estimate.q", q), ("estimate.qd", v), ("estimate.disturbance", dist),
                    ("ref_q", ref_q), ("ref_qd", ref_qd), ("ref_qdd", ref_qdd)):
        if not np.all(np.isfinite(x)):
            return f"{name}: values must be finite ({np.asarray(x).tolist()})"
    return "command: torque is not finite"
