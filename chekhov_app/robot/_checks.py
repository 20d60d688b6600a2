"""Input checks shared by the robot modules: one-line ValueErrors that name the argument."""

from __future__ import annotations

import numpy as np

from ..errors import brief, real_floats

NDOF = 7
#: Largest magnitude of any number the robot API takes (rad, rad/s, rad/s^2, N m, m): no WAM quantity comes within a
#: thousandth of it, so a value past it is a unit slip or garbage. Below it an angle still resolves 1e-10 rad (at
#: 1e17 rad consecutive floats are more than a turn apart) and inverse dynamics stays finite (v = 1e200 gave NaN
#: torques).
MAX_ABS = 1e6


def _bounded(arr: np.ndarray, name: str, shown: object) -> np.ndarray:
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite, got {brief(shown)}")
    if arr.size and np.abs(arr).max() > MAX_ABS:
        raise ValueError(f"{name}: values must be finite and at most {MAX_ABS:g} in magnitude, got {brief(shown)}")
    return arr


def joint_vector(value: object, name: str) -> np.ndarray:
    """A finite float vector of length 7 within MAX_ABS (a fresh array; the caller may keep it)."""
    try:
        arr = real_floats(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {NDOF} numbers, got {brief(value)}") from None
    if arr.shape != (NDOF,):
        raise ValueError(f"{name}: expected shape ({NDOF},), got {arr.shape}")
    return _bounded(arr, name, arr.tolist())


def joint_matrix(value: object, name: str) -> np.ndarray:
    """A finite (N, 7) float array within MAX_ABS."""
    try:
        arr = real_floats(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an (N, {NDOF}) array of numbers") from None
    if arr.ndim != 2 or arr.shape[1] != NDOF:
        raise ValueError(f"{name}: expected shape (N, {NDOF}), got {arr.shape}")
    return _bounded(arr, name, arr.shape)


def pose_matrix(value: object, name: str) -> np.ndarray:
    """A homogeneous 4x4 transform with a proper rotation (pinocchio SE3 accepted too)."""
    homogeneous = getattr(value, "homogeneous", None)
    if homogeneous is not None and not callable(homogeneous):
        value = homogeneous
    try:
        arr = real_floats(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a 4x4 homogeneous transform, got {brief(value)}") from None
    if arr.shape != (4, 4):
        raise ValueError(f"{name}: expected shape (4, 4), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite")
    rot = arr[:3, :3]
    if not np.allclose(arr[3], (0.0, 0.0, 0.0, 1.0), atol=1e-9):
        raise ValueError(f"{name}: last row must be (0, 0, 0, 1), got {arr[3].tolist()}")
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise ValueError(f"{name}: the 3x3 block is not a rotation matrix")
    return arr
