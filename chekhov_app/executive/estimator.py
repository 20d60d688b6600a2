"""Joint state from noisy encoders: a steady-state Kalman filter per joint with a disturbance state.

Why this filter. The executive needs q̇ (tube membership, Kd feedback, Ruckig re-seeds) but the WAM
only measures q. Differencing encoders multiplies the noise by 1/dt (1 mrad at 1 kHz gives 1.4 rad/s);
a plain constant-velocity (alpha-beta) filter lags by a/ω² under the reference accelerations of
several rad/s². So each joint is modelled as

    q' = q̇,   q̇' = u + d,   d' = w (white),   z = q + v (white)

where ``u`` is the acceleration the pinocchio model predicts from the applied torque (ABA, including
the MJCF's viscous damping) and ``d`` is what the model does not explain: dry friction, mass error,
pushes, contact. Because ``u`` carries the commanded motion the filter needs no bandwidth to follow
it, and ``d`` comes out as a disturbance estimate the controller can cancel (a disturbance observer).

For this triple integrator the steady-state Kalman filter has Butterworth poles of radius
ω = (S_w / S_v)^(1/6) (S_w, S_v: spectral densities of w and of the measurement noise), so one
number, ``bandwidth_rad_s``, sets the gain; the noise level only scales the output noise, not the
gain. The joints are filtered independently (the coupling lives in ``u``); the gain is solved once per
time step length with scipy's discrete Riccati solver.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import pinocchio as pin
from scipy.linalg import solve_discrete_are

from ..robot.limits import NDOF, finite_vector

BANDWIDTH_RAD_S = 40.0
"""Observer bandwidth: 4x the 10 rad/s tracking loop, so d̂ follows a 20 % mass error along a motion
(12 mrad worst tracking error, 4 mrad at t_f, measured home -> ready), while 1 mrad encoder noise is
cut to 0.22-0.25 mrad and ~0.008 rad/s rms at rest. At 20 rad/s the mass-error run tracked 2.5x
worse; at 80 rad/s the estimate noise roughly doubled (tests/executive/test_estimator.py)."""


class Estimate(NamedTuple):
    """Filtered joint state at time ``t`` [s]; ``disturbance`` [rad/s²] is the acceleration the
    rigid-body model does not explain (friction, model error, pushes)."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    disturbance: np.ndarray


def steady_state_gain(dt_s: float, bandwidth_rad_s: float) -> np.ndarray:
    """Kalman gain (3,) of the (q, q̇, d) triple integrator for a step of ``dt_s``."""
    dt = dt_s
    A = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    H = np.array([[1.0, 0.0, 0.0]])
    # white w of density S_w integrated over one step (Van Loan closed form), with S_v = 1 -> r = 1 / dt
    s_w = bandwidth_rad_s**6
    Q = s_w * np.array([
        [dt**5 / 20.0, dt**4 / 8.0, dt**3 / 6.0],
        [dt**4 / 8.0, dt**3 / 3.0, dt**2 / 2.0],
        [dt**3 / 6.0, dt**2 / 2.0, dt],
    ])
    R = np.array([[1.0 / dt]])
    P = solve_discrete_are(A.T, H.T, Q, R)  # a-priori covariance
    return (P @ H.T / (H @ P @ H.T + R)).ravel()


@numba.njit(cache=True)
def _model_torque(tau, friction_tau, use_friction, damping, v, out):
    """Torque the rigid-body model must explain: applied minus viscous damping minus friction feed-forward."""
    for j in range(out.shape[0]):
        out[j] = tau[j] - damping[j] * v[j] - (friction_tau[j] if use_friction else 0.0)


@numba.njit(cache=True)
def _filter_step(F, G, K, x, u, z, out):
    """out = F x + G u + K z for the (q, q̇, d) rows of every joint; False if anything is not finite."""
    total = 0.0
    for j in range(x.shape[1]):
        q, v, d = x[0, j], x[1, j], x[2, j]
        for r in range(3):
            y = F[r, 0] * q + F[r, 1] * v + F[r, 2] * d + G[r] * u[j] + K[r] * z[j]
            out[r, j] = y
            total += y
    return math.isfinite(total)


def joint_array(x, name: str) -> np.ndarray:
    """x itself when it already is a float64 7-vector (the hot path, no copy), else a checked copy.

    Shapes are checked because the numba kernels index without bounds checks; finiteness is left to
    the kernels, which report it."""
    if type(x) is np.ndarray and x.shape == (NDOF,) and x.dtype == np.float64:
        return x
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {NDOF} numbers, got {type(x).__name__}") from None
    if arr.shape != (NDOF,):
        raise ValueError(f"{name}: expected {NDOF} values, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


class StateEstimator:
    """(q, q̇) from encoder q and applied torque; call ``update`` once per control cycle.

    ``tau`` passed to ``update`` is the torque the motors applied since the previous update (the
    plant's ``applied_tau``), so saturation and holds are seen as they happened. A loop reads::

        cmd = controller.command(est, *reference(t))
        plant.step(cmd.tau)
        est = estimator.update(plant.t, plant.encoders(), plant.applied_tau, cmd.friction_tau)
    """

    def __init__(self, robot, *, bandwidth_rad_s: float = BANDWIDTH_RAD_S, q0=None, qd0=None, t0: float = 0.0):
        bw = float(bandwidth_rad_s) if isinstance(bandwidth_rad_s, (int, float)) and not isinstance(bandwidth_rad_s, bool) else math.nan
        if not (math.isfinite(bw) and bw > 0):
            raise ValueError(f"bandwidth_rad_s: expected a positive number, got {bandwidth_rad_s!r}")
        self.bandwidth_rad_s = bw
        self._model = robot.model
        self._data = robot.model.createData()
        self._damping = np.array(robot.model.damping, dtype=float)
        self._filters: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._last_key: int | None = None  # the filter of the last step length (a fixed-rate loop hits it)
        self._last_filter: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._x = np.zeros((3, NDOF))  # rows: q, q̇, d
        self._tau = np.zeros(NDOF)
        self.reset(t0, robot.home_q if q0 is None else q0, qd0)
        F, G, K = self._filter(1e-3)  # numba: load (or compile) the kernels now, not in the first cycle
        _model_torque(self._tau, self._tau, True, self._damping, self._x[1], np.empty(NDOF))
        _filter_step(F, G, K, self._x, self._tau, self._x[0], np.empty((3, NDOF)))

    def reset(self, t: float, q, qd=None) -> Estimate:
        """Start from a known state (e.g. the plant's at reset); the disturbance estimate is zeroed."""
        t = _time(t, "t")
        q = finite_vector(q, "q")
        qd = np.zeros(NDOF) if qd is None else finite_vector(qd, "qd")
        self._t = t
        self._x = np.stack([q, qd, np.zeros(NDOF)])
        return self.estimate

    def reset_disturbance(self) -> Estimate:
        """Zero d̂, keeping q and q̇. Call it when an external hold ends (``Plant.freeze``/``delay``):
        the brake's torque was learnt as disturbance, and cancelling it after the release kicked the
        arm 0.12 rad (1.4 mrad with this reset; tests/executive/test_estimator.py)."""
        self._x = self._x.copy()
        self._x[2] = 0.0
        return self.estimate

    @property
    def estimate(self) -> Estimate:
        x = self._x.copy()
        return Estimate(self._t, x[0], x[1], x[2])

    def _filter(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One-step update x+ = F x + G u + K z of the steady-state filter, per step length."""
        key = round(dt * 1e9)  # ns: a fixed-rate loop hits one entry
        if key == self._last_key and self._last_filter is not None:
            return self._last_filter
        f = self._filters.get(key)
        if f is None:
            if len(self._filters) > 64:
                self._filters.clear()
            k = steady_state_gain(dt, self.bandwidth_rad_s)
            A = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
            B = np.array([0.5 * dt * dt, dt, 0.0])
            IKH = np.eye(3) - np.outer(k, [1.0, 0.0, 0.0])
            f = self._filters[key] = (IKH @ A, IKH @ B, k)
        self._last_key, self._last_filter = key, f
        return f

    def update(self, t: float, q_meas, tau, friction_tau) -> Estimate:
        """Predict over [t_prev, t] with the model acceleration of ``tau``, then correct with ``q_meas``.

        ``friction_tau`` (required, None = none was applied): the dry-friction feed-forward inside
        ``tau``, i.e. ``Command.friction_tau`` of the command that produced it. The model has no dry
        friction, so that part is taken out before ABA and the friction it paid never reaches
        ``disturbance``. Leaving it out while the controller adds it makes the controller cancel
        friction twice (measured: 0.6 rad off at t_f), hence no default.
        """
        tau = joint_array(tau, "tau")
        z = joint_array(q_meas, "q_meas")
        ff = joint_array(friction_tau, "friction_tau") if friction_tau is not None else None
        return self.update_arrays(t, z, tau, ff)

    def update_arrays(self, t: float, z: np.ndarray, tau: np.ndarray, friction_tau: np.ndarray | None,
                      model_accel: np.ndarray | None = None) -> Estimate:
        """``update`` without its array checks, for the executive's 1 kHz loop: ``z``, ``tau`` and
        ``friction_tau`` (or None) must be float64 7-vectors (the kernels index without bounds checks).

        ``model_accel``: the acceleration the model gives ``tau`` at the current estimate, when the caller
        already knows it; ABA (~4-6 us, the filter's main cost) is skipped. A computed-torque command applied
        unclipped is that case: RNEA(q̂, q̇̂, a) + D q̇̂ + friction, minus what ``update`` takes out, leaves
        RNEA(q̂, q̇̂, a), whose forward dynamics is a itself (``TubeController.command_arrays`` returns it)."""
        try:
            dt = float(t) - self._t
        except (TypeError, ValueError):
            raise ValueError(f"t: expected a time in s, got {t!r}") from None
        if not dt > 0.0 or not math.isfinite(dt):
            raise ValueError(f"t: must be a finite time after the previous update at {self._t!r} s, got {t!r}")
        F, G, K = self._filter(dt)
        use_friction = friction_tau is not None
        ff = friction_tau if use_friction else tau
        x, buf = self._x, self._tau
        if model_accel is None:
            _model_torque(tau, ff, use_friction, self._damping, x[1], buf)
            u = pin.aba(self._model, self._data, x[0], x[1], buf)
        else:
            u = model_accel
        new = np.empty((3, NDOF))
        if not _filter_step(F, G, K, x, u, z, new):
            raise ValueError("q_meas, tau, friction_tau: values must be finite (the estimate is kept)")
        self._x = new
        self._t = float(t)
        out = new.copy()
        return Estimate(self._t, out[0], out[1], out[2])


def _time(t, name: str) -> float:
    if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)) or not math.isfinite(t):
        raise ValueError(f"{name}: expected a finite time in s, got {t!r}")
    return float(t)
