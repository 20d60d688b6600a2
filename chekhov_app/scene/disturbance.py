"""Scripted disturbances of a headless scenario, one frozen dataclass per kind.

Times are absolute seconds from the start of the scenario's task (``at_s``). Which layer acts on each
kind (plant, estimator, world, task) is fixed here so the simulator, the executive and the report agree:

=================  ==========  ===================================================================
kind               acts on     meaning
=================  ==========  ===================================================================
push               plant       wrench on link ``link`` (1..7) for ``duration_s`` (<= 2 s): ``force_n``
                               (world frame, at the link COM; |force| <= 1000 N) and ``torque_nm``
                               (world frame; |torque| <= twice joint ``link``'s motor torque of the
                               scene's robot, e.g. the WAM's 300, 250, 80, 120, 10, 10, 4 N m and
                               the Panda's 174 x4, 24 x3 N m for links 1..7)
delay              executive   the next dispatch (segment start) is withheld for ``duration_s``:
                               a temporal disturbance, the clock keeps running
freeze             plant       the arm is held in place (joints locked) for ``duration_s``
goal_change        task        goal ``goal`` (0-based index into the task's goals) becomes ``pose``
obstacle_move      world       a movable obstacle moves in a straight line to ``position`` (and
                               ``wxyz``, if given) over ``duration_s`` (0 = jumps)
obstacle_add       world       the box ``box`` appears
obstacle_remove    world       the obstacle ``name`` disappears
model_error        plant       the plant's link masses are scaled by ``mass_scale`` (7 factors); the
                               controller's model is not told
noise              estimator   Gaussian noise on measured q / qd (``q_std_rad`` / ``qd_std_rad``),
                               for ``duration_s`` (None = until the end), reproducible via ``seed``
=================  ==========  ===================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Union

import numpy as np

from . import _check as c
from .obstacle import Box

# Push bounds, from the scene's robot's motor torques (its torque limits: the MJCF ctrlrange, a URDF's effort, the
# Panda's datasheet): a torque on link k may be up to twice what joint k's own motor can oppose (more only spins the
# light links: on the WAM, 500 N m on the wrist spun it at ~2000 rad/s until the controller's torque went
# non-finite; 150 N m for 2 s threw J7 past its stop); a force up to 1000 N (8x what the WAM's shoulder motor, J2's
# 125 N m, holds at its 1 m reach), for up to 2 s (a shove; a longer hold is a freeze). Measured at those bounds on
# every link of the WAM: the run ends at rest inside the joint limits (docs/reliability.md). A Push alone (no scene:
# the UI, the benches) knows no robot, so it is held to MAX_TORQUE_NM; the scene checks it against its robot
# (``check_push``, called for every scenario's push by ``Scene``).
MOTOR_TORQUE_NM = (150.0, 125.0, 40.0, 60.0, 5.0, 5.0, 2.0)  # the WAM's J1..J7 (its default torque limits)
TORQUE_MOTOR_FACTOR = 2.0
MAX_TORQUE_NM = 1000.0
MAX_FORCE_N = 1000.0
MAX_PUSH_S = 2.0
MAX_HOLD_S = 60.0
MAX_SEED = 2**63 - 1
NUM_LINKS = 7


def _at(value: Any) -> float:
    return c.number(value, "at_s", lo=0.0, hi=c.MAX_TIME_S)


def _set(obj: object, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class Push:
    """A wrench on one arm link (1 = nearest the base, 7 = the wrist) for ``duration_s``."""

    kind: ClassVar[str] = "push"
    at_s: float
    link: int
    force_n: tuple[float, float, float]
    duration_s: float = 0.1
    torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _set(self, "at_s", _at(self.at_s))
        _set(self, "link", c.integer(self.link, "link", lo=1, hi=NUM_LINKS))
        _set(self, "force_n", c.vector(self.force_n, "force_n", 3, lo=-MAX_FORCE_N, hi=MAX_FORCE_N))
        _set(self, "duration_s", c.number(self.duration_s, "duration_s", lo=0.0, hi=MAX_PUSH_S, lo_open=True))
        _set(self, "torque_nm", c.vector(self.torque_nm, "torque_nm", 3, lo=-MAX_TORQUE_NM, hi=MAX_TORQUE_NM))
        force = float(np.linalg.norm(self.force_n))
        if force > MAX_FORCE_N:
            c.fail("force_n", f"|force| {force:.6g} N exceeds {MAX_FORCE_N:g} N (8x what the WAM's shoulder motor "
                              f"holds at its 1 m reach) ({c.show(self.force_n)})")
        check_push(self, (MAX_TORQUE_NM / TORQUE_MOTOR_FACTOR,) * NUM_LINKS, None)  # the format's ceiling


def check_push(push: "Push", motor_torque_nm, field: str | None) -> None:
    """Refuse a push whose torque exceeds twice the motor torque of its link's joint (``motor_torque_nm``: the
    robot's 7 torque limits [N m]); errors name ``field``.torque_nm (one line, the value shown)."""
    motor = float(motor_torque_nm[push.link - 1])
    bound = TORQUE_MOTOR_FACTOR * motor
    at = c.join_field(field, "torque_nm")
    c.vector(push.torque_nm, at, 3, lo=-bound, hi=bound)
    torque = float(np.linalg.norm(push.torque_nm))
    if torque > bound:
        c.fail(at, f"|torque| {torque:.6g} N m on link {push.link} exceeds {bound:g} N m (twice the "
                   f"J{push.link} motor's {motor:g} N m) ({c.show(push.torque_nm)})")


@dataclass(frozen=True)
class _Hold:
    at_s: float
    duration_s: float

    def __post_init__(self) -> None:
        _set(self, "at_s", _at(self.at_s))
        _set(self, "duration_s", c.number(self.duration_s, "duration_s", lo=0.0, hi=MAX_HOLD_S, lo_open=True))


@dataclass(frozen=True)
class Delay(_Hold):
    """The executive's next dispatch is withheld for ``duration_s`` (a late start event)."""

    kind: ClassVar[str] = "delay"


@dataclass(frozen=True)
class Freeze(_Hold):
    """The plant's joints are held where they are for ``duration_s`` (someone holds the arm)."""

    kind: ClassVar[str] = "freeze"


@dataclass(frozen=True)
class GoalChange:
    """Goal number ``goal`` (0-based) of the running task is replaced by the pose ``pose``."""

    kind: ClassVar[str] = "goal_change"
    at_s: float
    goal: int
    pose: str

    def __post_init__(self) -> None:
        _set(self, "at_s", _at(self.at_s))
        _set(self, "goal", c.integer(self.goal, "goal", lo=0, hi=10_000))
        _set(self, "pose", c.name(self.pose, "pose"))


@dataclass(frozen=True)
class ObstacleMove:
    """Obstacle ``name`` moves on a straight line to ``position`` (``wxyz``: None keeps the rotation)."""

    kind: ClassVar[str] = "obstacle_move"
    at_s: float
    name: str
    position: tuple[float, float, float]
    wxyz: tuple[float, float, float, float] | None = None
    duration_s: float = 0.0

    def __post_init__(self) -> None:
        _set(self, "at_s", _at(self.at_s))
        _set(self, "name", c.name(self.name, "name"))
        _set(self, "position", c.position(self.position, "position"))
        if self.wxyz is not None:
            _set(self, "wxyz", c.quaternion(self.wxyz, "wxyz"))
        _set(self, "duration_s", c.number(self.duration_s, "duration_s", lo=0.0, hi=MAX_HOLD_S))


@dataclass(frozen=True)
class ObstacleAdd:
    """The box ``box`` appears (written flat in TOML: name, size, position, wxyz)."""

    kind: ClassVar[str] = "obstacle_add"
    at_s: float
    box: Box

    def __post_init__(self) -> None:
        _set(self, "at_s", _at(self.at_s))
        if not isinstance(self.box, Box):
            c.fail("box", f"expected a Box, got {c.kind_of(self.box)}")


@dataclass(frozen=True)
class ObstacleRemove:
    """Obstacle ``name`` disappears."""

    kind: ClassVar[str] = "obstacle_remove"
    at_s: float
    name: str

    def __post_init__(self) -> None:
        _set(self, "at_s", _at(self.at_s))
        _set(self, "name", c.name(self.name, "name"))


@dataclass(frozen=True)
class ModelError:
    """From ``at_s`` on, the plant's link masses are ``mass_scale`` times the model's (plant only).

    A single number is accepted and applied to all seven links.
    """

    kind: ClassVar[str] = "model_error"
    at_s: float
    mass_scale: tuple[float, ...]

    def __post_init__(self) -> None:
        _set(self, "at_s", _at(self.at_s))
        scale: object = self.mass_scale  # what the caller gave, a number or a sequence: normalised below
        if isinstance(scale, np.ndarray) and scale.ndim == 0 or isinstance(scale, np.generic):
            scale = scale.item()  # a numpy scalar or 0-d array is one number, like a float
        if not isinstance(scale, (list, tuple, np.ndarray)):
            scale = [c.number(scale, "mass_scale", lo=0.1, hi=10.0)] * NUM_LINKS
        _set(self, "mass_scale", c.vector(scale, "mass_scale", NUM_LINKS, lo=0.1, hi=10.0))


@dataclass(frozen=True)
class Noise:
    """Gaussian measurement noise on q and qd from ``at_s`` for ``duration_s`` (None = to the end)."""

    kind: ClassVar[str] = "noise"
    at_s: float
    q_std_rad: float
    qd_std_rad: float = 0.0
    duration_s: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        _set(self, "at_s", _at(self.at_s))
        _set(self, "q_std_rad", c.number(self.q_std_rad, "q_std_rad", lo=0.0, hi=0.5))
        _set(self, "qd_std_rad", c.number(self.qd_std_rad, "qd_std_rad", lo=0.0, hi=5.0))
        if self.duration_s is not None:
            _set(self, "duration_s", c.number(self.duration_s, "duration_s", lo=0.0, hi=c.MAX_TIME_S, lo_open=True))
        _set(self, "seed", c.integer(self.seed, "seed", lo=0, hi=MAX_SEED))


Disturbance = Union[Push, Delay, Freeze, GoalChange, ObstacleMove, ObstacleAdd, ObstacleRemove, ModelError, Noise]
DISTURBANCE_KINDS: dict[str, type] = {
    cls.kind: cls
    for cls in (Push, Delay, Freeze, GoalChange, ObstacleMove, ObstacleAdd, ObstacleRemove, ModelError, Noise)
}
