"""How much joint acceleration the torque limits leave once gravity, Coriolis and friction are paid.

Used to justify the planning acceleration defaults in ``limits.py``: flow tubes plan with 60-70 % of
what the torque allows (flow-tube constraint tightening), the rest is feedback headroom.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .limits import Limits


@dataclass(frozen=True, eq=False)
class TorqueAccelerationBound:
    """Monte-Carlo estimate over random states (q uniform in the position limits, v uniform in
    +-velocity_fraction * velocity limits). A state's torque need is tau = M(q) a + b(q, v), with
    b = Coriolis + gravity + damping v + frictionloss sign(v), all from the same MJCF.

    single_joint_rad_s2  per joint j, the worst sampled state's largest |a_j| with the other joints
                         at a = 0: min over states and rows i of (tau_i - |b_i|) / |M_ij|.
    box_rad_s2           largest box |a_j| <= A_j, shaped like single_joint_rad_s2, that is feasible
                         for every combination of signs in every sampled state (all joints at once):
                         row i needs |b_i| + sum_j |M_ij| A_j <= tau_i.
    planning_scale       the same box test for the shape ``limits.acceleration``: that box may grow by
                         this factor before some joint saturates in the worst sampled state. Planning
                         at 60-70 % of the torque-feasible acceleration means planning_scale >= 1.4-1.7.
    static_torque_fraction  per joint, max over states of |b_i| / tau_i (what holding costs).

    A sampled minimum is an estimate of the true worst case, not a bound: rarer states may be worse.
    """

    single_joint_rad_s2: np.ndarray
    box_rad_s2: np.ndarray
    planning_scale: float
    static_torque_fraction: np.ndarray
    torque_nm: np.ndarray
    n_samples: int
    seed: int
    velocity_fraction: float


def torque_acceleration_bound(
    model: pin.Model,
    data: pin.Data,
    limits: Limits,
    n_samples: int,
    seed: int,
    *,
    torque_nm: np.ndarray | None = None,
    velocity_fraction: float = 1.0,
    states: tuple[np.ndarray, np.ndarray] | None = None,
) -> TorqueAccelerationBound:
    """``states = (Q, V)`` replaces the random sampling (n_samples and seed are then only recorded)."""
    if not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ValueError(f"n_samples: expected a positive integer, got {n_samples!r}")
    if not (np.isfinite(velocity_fraction) and 0.0 <= velocity_fraction <= 1.0):
        raise ValueError(f"velocity_fraction: expected a value in [0, 1], got {velocity_fraction!r}")
    tau = limits.torque if torque_nm is None else np.asarray(torque_nm, dtype=float)
    if tau.shape != (model.nv,) or not np.all(np.isfinite(tau)) or np.any(tau <= 0):
        raise ValueError(f"torque_nm: expected {model.nv} positive finite values, got {tau!r}")
    if states is None:
        rng = np.random.default_rng(seed)
        Q = rng.uniform(limits.position_lower, limits.position_upper, size=(int(n_samples), model.nq))
        vmax = velocity_fraction * limits.velocity
        V = rng.uniform(-vmax, vmax, size=(int(n_samples), model.nv))
    else:
        Q, V = (np.asarray(x, dtype=float) for x in states)
        if Q.ndim != 2 or Q.shape[1] != model.nq or V.shape != Q.shape:
            raise ValueError(f"states: expected two (N, {model.nq}) arrays, got {Q.shape} and {V.shape}")
    n = Q.shape[0]
    zero = np.zeros(model.nv)
    absM = np.empty((n, model.nv, model.nv))
    B = np.empty((n, model.nv))
    for k in range(n):
        M = pin.crba(model, data, Q[k])
        M = np.triu(M) + np.triu(M, 1).T
        absM[k] = np.abs(M)
        B[k] = pin.rnea(model, data, Q[k], V[k], zero) + model.damping * V[k] + model.friction * np.sign(V[k])
    spare = tau[None, :] - np.abs(B)  # (n, rows i)
    with np.errstate(divide="ignore"):
        single = np.min(spare[:, :, None] / absM, axis=(0, 1))  # over states and rows -> per joint j

    def box_scale(shape: np.ndarray) -> float:
        need = absM @ shape  # (n, rows i): torque of the unit-scaled box, worst sign pattern
        return float(np.min(spare / need))

    shape = np.maximum(single, 0.0)
    box = box_scale(shape) * shape if np.all(shape > 0) else np.zeros_like(shape)
    return TorqueAccelerationBound(
        single_joint_rad_s2=_frozen(single),
        box_rad_s2=_frozen(box),
        planning_scale=box_scale(limits.acceleration),
        static_torque_fraction=_frozen(np.max(np.abs(B), axis=0) / tau),
        torque_nm=_frozen(tau),
        n_samples=n,
        seed=int(seed),
        velocity_fraction=float(velocity_fraction),
    )


def _frozen(arr: np.ndarray) -> np.ndarray:
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out
