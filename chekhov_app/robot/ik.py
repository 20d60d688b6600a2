"""Inverse kinematics by damped least squares on the 6-D pose error, with seeded random restarts.

Every iterate is clipped into the joint limits, so a returned q is always within them. An optional
``check(q) -> bool`` (True = acceptable, e.g. collision-free) vets each converged solution; rejected
ones send the search on to the next restart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal, TypedDict

import numpy as np
import pinocchio as pin

IKFailure = Literal["unreachable", "limits", "collision"]

POSITION_TOLERANCE_M = 1e-4
ROTATION_TOLERANCE_RAD = 1e-3
#: Upper bounds of the tolerances ``Robot.ik`` takes: a position tolerance past a metre accepts a tool anywhere in
#: the arm's reach, so its "solution" answers nothing; a rotation error is at most pi (pi: any orientation).
MAX_POSITION_TOLERANCE_M = 1.0
MAX_ROTATION_TOLERANCE_RAD = np.pi
#: Most random restarts one ``Robot.ik`` call makes: each is a full attempt (milliseconds), so a larger count is
#: minutes of search on a pose that has no solution within the limits, where the answer comes after the last one.
MAX_RESTARTS = 10_000


class _Tolerances(TypedDict):
    """The stopping rule every descent of one solve shares."""

    max_iterations: int
    position_tolerance_m: float
    rotation_tolerance_rad: float


@dataclass(frozen=True, eq=False)
class IKResult:
    """success => q is a read-only (7,) array within the joint limits and reason is None.

    On failure q is None and reason says why: "unreachable" (no attempt converged, even with the
    joint limits lifted; always the answer beyond the arm's reach), "limits" (the only solution found
    lies outside the joint limits), "collision" (every solution found was rejected by ``check``).
    These are the solver's findings from its restarts, not proofs. The errors are those of the returned q, or of the best attempt on failure.
    ``iterations`` counts DLS iterations over all restarts.
    """

    success: bool
    q: np.ndarray | None
    reason: IKFailure | None
    position_error_m: float
    rotation_error_rad: float
    iterations: int


@dataclass(frozen=True)
class _Attempt:
    q: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    converged: bool


class IKSolver:
    """Scratch state for one pinocchio model/data pair; owned by a Robot (not thread-safe)."""

    #: DLS damping: lambda^2 = DAMPING_FLOOR + DAMPING_GAIN * |err|^2 (LM-style: large steps far away,
    #: undamped Gauss-Newton near the solution so the tight tolerances converge quadratically).
    DAMPING_FLOOR = 1e-10
    DAMPING_GAIN = 1e-2
    MAX_STEP_RAD = 0.4  # largest joint change per iteration
    STALL_WINDOW = 12  # iterations without a 5 % error improvement end an attempt

    def __init__(self, model: pin.Model, data: pin.Data, lower: np.ndarray, upper: np.ndarray):
        self.model = model
        self.data = data
        self.lower = np.array(lower, dtype=float)
        self.upper = np.array(upper, dtype=float)
        self._eye6 = np.eye(6)
        self._wide_lower = np.full(model.nq, -1e3)
        self._wide_upper = np.full(model.nq, 1e3)

    def descend(
        self,
        frame_id: int,
        target: pin.SE3,
        q0: np.ndarray,
        *,
        max_iterations: int,
        position_tolerance_m: float,
        rotation_tolerance_rad: float,
        bounded: bool = True,
    ) -> _Attempt:
        model, data = self.model, self.data
        lo, hi = (self.lower, self.upper) if bounded else (self._wide_lower, self._wide_upper)
        q = np.clip(q0, lo, hi)
        best = np.inf
        best_it = 0
        pos_err = rot_err = np.inf
        for it in range(1, max_iterations + 1):
            pin.computeJointJacobians(model, data, q)
            oMf = pin.updateFramePlacement(model, data, frame_id)
            iMd = oMf.actInv(target)
            err = pin.log6(iMd).vector
            pos_err = float(np.linalg.norm(iMd.translation))
            rot_err = float(np.linalg.norm(err[3:]))
            if pos_err <= position_tolerance_m and rot_err <= rotation_tolerance_rad:
                return _Attempt(q, pos_err, rot_err, it, True)
            size = float(err @ err)
            if size < 0.95 * best:
                best, best_it = size, it
            elif it - best_it >= self.STALL_WINDOW:
                break
            J = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL)
            J = -pin.Jlog6(iMd.inverse()) @ J
            lam2 = self.DAMPING_FLOOR + self.DAMPING_GAIN * size
            dq = -J.T @ np.linalg.solve(J @ J.T + lam2 * self._eye6, err)
            peak = float(np.max(np.abs(dq)))
            if peak > self.MAX_STEP_RAD:
                dq *= self.MAX_STEP_RAD / peak
            q = np.clip(q + dq, lo, hi)
        return _Attempt(q, pos_err, rot_err, it, False)

    def wrap_into_limits(self, q: np.ndarray) -> np.ndarray | None:
        """The same pose with each joint shifted by a multiple of 2 pi into the limits, or None."""
        k = np.ceil((self.lower - q) / (2 * np.pi))
        shifted = q + 2 * np.pi * k
        if np.all(shifted <= self.upper + 1e-12):
            return np.clip(shifted, self.lower, self.upper)
        return None

    def solve(
        self,
        frame_id: int,
        target: pin.SE3,
        seeds: list[np.ndarray],
        restarts: int,
        rng: np.random.Generator,
        check: Callable[[np.ndarray], bool] | None,
        *,
        max_iterations: int,
        position_tolerance_m: float,
        rotation_tolerance_rad: float,
    ) -> IKResult:
        tol = _Tolerances(
            max_iterations=max_iterations,
            position_tolerance_m=position_tolerance_m,
            rotation_tolerance_rad=rotation_tolerance_rad,
        )
        total = 0
        rejected: _Attempt | None = None
        best: _Attempt | None = None
        n_attempts = len(seeds) + restarts
        for k in range(n_attempts):
            q0 = seeds[k] if k < len(seeds) else rng.uniform(self.lower, self.upper)
            att = self.descend(frame_id, target, q0, **tol)
            total += att.iterations
            if att.converged:
                if check is None or check(_readonly(att.q)):
                    return _success(att, total)
                rejected = att
            elif best is None or _score(att) < _score(best):
                best = att
        if rejected is not None:
            return _failure(rejected, "collision", total)
        # Nothing converged inside the limits: is the pose reachable with the limits lifted?
        for q0 in ([best.q] if best is not None else []) + [rng.uniform(self.lower, self.upper) for _ in range(2)]:
            att = self.descend(frame_id, target, q0, bounded=False, **tol)
            total += att.iterations
            if not att.converged:
                continue
            wrapped = self.wrap_into_limits(att.q)
            if wrapped is None:
                return _failure(att, "limits", total)
            if check is None or check(_readonly(wrapped)):
                return _success(_Attempt(wrapped, att.position_error_m, att.rotation_error_rad, 0, True), total)
            return _failure(att, "collision", total)
        pos, rot = (best.position_error_m, best.rotation_error_rad) if best is not None else (np.inf, np.inf)
        return IKResult(False, None, "unreachable", pos, rot, total)


def _score(att: _Attempt) -> float:
    return att.position_error_m + 0.1 * att.rotation_error_rad


def _readonly(q: np.ndarray) -> np.ndarray:
    out = np.array(q, dtype=float)
    out.setflags(write=False)
    return out


def _failure(att: _Attempt, reason: IKFailure, iterations: int) -> IKResult:
    return IKResult(False, None, reason, att.position_error_m, att.rotation_error_rad, iterations)


def _success(att: _Attempt, iterations: int) -> IKResult:
    return IKResult(True, _readonly(att.q), None, att.position_error_m, att.rotation_error_rad, iterations)
