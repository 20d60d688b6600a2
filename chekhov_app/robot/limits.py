"""Plant limits of the WAM as one immutable value object.

Sources of the default numbers (see ``assets/wam/wam.xml`` header for the full table):
position  - Barrett WAM User Manual (official joint ranges); J7 pulled in to +-2.95 rad (JHU safety margin)
velocity  - OpenRAVE wam7 ``maxvel`` (pi/2, pi/3, 2pi/3, 2pi/3, 4pi/3, 4pi/3, pi/3) rad/s
torque    - TU Darmstadt IAS / SimuRLacra MAX_TORQUE, used as the simulated actuator ctrlrange
accel     - no public source; planning values sized below the torque-derived bound
            (see ``Robot.torque_acceleration_bound``) so the tube controller keeps feedback headroom.
            Evidence (``planning_scale`` over 20000 random states with gravity, Coriolis, damping and
            friction at speeds up to the velocity limits): on our model, which carries no hand mass,
            this box uses ~1/18 of the torque-feasible acceleration. With a 1.2 kg point mass at the
            tool (a BarrettHand-sized load) and speeds up to half the velocity limits it uses ~1/1.9;
            at full speed on every joint at once the 5 N m wrist joints then run out of torque in
            some states whatever the acceleration (a velocity, not an acceleration, limit).
jerk      - no public source; 10x the acceleration, a common smoothness choice

Units: rad, rad/s, rad/s^2, rad/s^3, N m.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Mapping

import numpy as np

NDOF = 7

_POS_LO = (-2.6, -2.0, -2.8, -0.9, -4.76, -1.57, -2.95)
_POS_HI = (2.6, 2.0, 2.8, 3.1, 1.24, 1.57, 2.95)
_VEL = (np.pi / 2, np.pi / 3, 2 * np.pi / 3, 2 * np.pi / 3, 4 * np.pi / 3, 4 * np.pi / 3, np.pi / 3)
_ACC = (2.0, 2.0, 3.0, 3.0, 6.0, 6.0, 6.0)
_JERK = tuple(10.0 * a for a in _ACC)
_TORQUE = (150.0, 125.0, 40.0, 60.0, 5.0, 5.0, 2.0)


def finite_vector(values, name: str, length: int = NDOF, what: str = "values") -> np.ndarray:
    """Read-only float array of exactly ``length`` finite entries, or a ValueError naming ``name``."""
    arr = np.array(values, dtype=float).reshape(-1)
    if arr.shape != (length,):
        raise ValueError(f"{name}: expected {length} {what}, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite ({arr.tolist()})")
    arr.setflags(write=False)
    return arr


def _vec(values, name: str) -> np.ndarray:
    return finite_vector(values, f"limits.{name}")


@dataclass(frozen=True, eq=False)
class Limits:
    """Joint position / velocity / acceleration / jerk / torque limits, one entry per joint."""

    position_lower: np.ndarray = field(default_factory=lambda: _vec(_POS_LO, "position_lower"))
    position_upper: np.ndarray = field(default_factory=lambda: _vec(_POS_HI, "position_upper"))
    velocity: np.ndarray = field(default_factory=lambda: _vec(_VEL, "velocity"))
    acceleration: np.ndarray = field(default_factory=lambda: _vec(_ACC, "acceleration"))
    jerk: np.ndarray = field(default_factory=lambda: _vec(_JERK, "jerk"))
    torque: np.ndarray = field(default_factory=lambda: _vec(_TORQUE, "torque"))

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _vec(getattr(self, f.name), f.name))
        if np.any(self.position_lower >= self.position_upper):
            raise ValueError("limits.position: every lower bound must be below its upper bound")
        for name in ("velocity", "acceleration", "jerk", "torque"):
            if np.any(getattr(self, name) <= 0):
                raise ValueError(f"limits.{name}: values must be > 0 ({getattr(self, name).tolist()})")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Limits):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    def __hash__(self) -> int:
        return hash(tuple(getattr(self, f.name).tobytes() for f in fields(self)))

    def with_overrides(self, overrides: Mapping[str, object]) -> "Limits":
        """Return a copy with some fields replaced (e.g. from a scene's ``[robot.limits]``)."""
        unknown = set(overrides) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"limits: unknown field {sorted(unknown)[0]!r}")
        return replace(self, **{k: _vec(v, k) for k, v in overrides.items()})

    def within_position(self, q: np.ndarray, tol: float = 0.0) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.position_lower - tol) and np.all(q <= self.position_upper + tol))

    def clip_position(self, q: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(q, dtype=float), self.position_lower, self.position_upper)

    def as_dict(self) -> dict[str, list[float]]:
        return {f.name: getattr(self, f.name).tolist() for f in fields(self)}


FIELD_NAMES = tuple(f.name for f in fields(Limits))
