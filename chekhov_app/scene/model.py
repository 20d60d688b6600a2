"""Scene value objects: robot mount, obstacles, pre-grasp poses, roadmap parameters, tasks, scenarios.

All objects are frozen dataclasses that validate and normalise on construction (tuples, floats,
unit quaternions), so an invalid ``Scene`` cannot exist and two scenes that mean the same compare
equal. Defaults of every optional field are the dataclass defaults below; ``docs`` of the TOML format
are in ``chekhov_app/scene/__init__.py``.

IK solutions of tool poses live in ``Scene.solved``, keyed by ``(Pose, RobotSpec)``: an edit of either
the pose or the robot mount silently invalidates the entry, and the mapping takes no part in equality
or in what ``save_scene`` writes.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar, Iterable, Mapping

import numpy as np

from ..robot.limits import FIELD_NAMES, NDOF, Limits
from . import _check as c
from .disturbance import (
    Disturbance,
    DISTURBANCE_KINDS,
    GoalChange,
    ObstacleAdd,
    ObstacleMove,
    ObstacleRemove,
    Push,
    check_push,
)
from .obstacle import Box, Obstacle, OBSTACLE_TYPES

OBJECTIVES = ("duration", "path_length", "energy")
PLANNERS = ("RRTConnect", "RRT", "PRM")
"""OMPL planners a scene may name; equal to ``roadmap.sampling_planner.PLANNERS`` (tested), kept here so that
loading a scene does not import OMPL."""
MAX_BUDGET_S = 3600.0
MAX_OBSTACLES = 256  # static + movable
MAX_POSES = 256
MAX_TASKS = 64
MAX_GOALS = 64
MAX_SCENARIOS = 256
MAX_DISTURBANCES = 256
MAX_SAMPLES = 5000
MAX_NEIGHBORS = 64
MAX_NODES = 5000  # sampled nodes + pre-grasp poses: bounds the O(n^2) all-pairs tables
MAX_SEED = 2**63 - 1
ACC_JERK_WIDEN = 10.0  # scene overrides may raise acceleration / jerk up to this factor of the defaults

_DEFAULT_LIMITS = Limits()
_UNSET_LIMITS = Limits()
"""The default of ``RobotSpec.limits``, told apart by identity: replaced by the named robot's hardware limits."""


def _set(obj: object, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def _items(value: Any, field_name: str, cls: type | tuple[type, ...], max_n: int, what: str) -> tuple:
    items = tuple(c.sequence(value, field_name, what=f"a list of {what}"))
    if len(items) > max_n:
        c.fail(field_name, f"{len(items)} {what} is more than the limit of {max_n}")
    for i, item in enumerate(items):
        if not isinstance(item, cls):
            c.fail(f"{field_name}[{i}]", f"expected {what}, got {c.kind_of(item)}")
    return items


def _as_tuple(value: Any) -> Any:
    """An array or other iterable of numbers as a tuple; anything else unchanged, for the checks to reject."""
    if isinstance(value, np.ndarray):
        return tuple(value.tolist()) if value.ndim == 1 else value
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
        return value
    return tuple(value)


def _known(names: Iterable[str]) -> str:
    names = list(names)
    if not names:
        return "none defined"
    return ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")


# --------------------------------------------------------------------------------------------- robot


def _unset_limits() -> Limits:
    return _UNSET_LIMITS


@dataclass(frozen=True)
class RobotSpec:
    """Which arm, where it stands and the limits it is planned with.

    ``model``: ``"wam"`` (the default: assets/wam/wam.xml), ``"panda"`` (example-robot-data, the ``robots``
    extra) or a URDF path (relative to the scene's folder, ``base_dir``); ``tool_frame``: the model frame the
    tool poses are of ("" = the robot's own: the WAM's ``tool`` site, the Panda's ``panda_hand_tcp``).
    ``mount_position``: world position of the base plate [m]; ``mount_yaw``: rotation about world z
    [rad] (0 = arm's zero-yaw direction along +x). ``limits`` (default: the robot's hardware limits) may
    tighten the hardware position, velocity and torque limits and change acceleration / jerk up to 10x the
    hardware values; a URDF without them must set acceleration and jerk.
    """

    mount_position: tuple[float, float, float] = (0.0, 0.0, 0.75)
    mount_yaw: float = 0.0
    limits: Limits = field(default_factory=_unset_limits)
    model: str = "wam"
    tool_frame: str = ""
    base_dir: Path | None = field(default=None, compare=False, repr=False)
    # set in __post_init__ from the model: its hardware limits and the limit fields it does not give
    _hardware: Limits = field(init=False, compare=False, repr=False)
    _unknown: tuple[str, ...] = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        _set(self, "mount_position", c.position(self.mount_position, "mount_position"))
        _set(self, "mount_yaw", c.number(self.mount_yaw, "mount_yaw", lo=-math.pi, hi=math.pi))
        _set(self, "model", c.text(self.model, "model"))
        _set(self, "tool_frame", c.text(self.tool_frame, "tool_frame"))
        if self.base_dir is not None and not isinstance(self.base_dir, Path):
            c.fail("base_dir", f"expected a folder path, got {c.kind_of(self.base_dir)}")
        if not isinstance(self.limits, Limits):
            c.fail("limits", f"expected a Limits object, got {c.kind_of(self.limits)}")
        hardware, unknown = robot_hardware(self.model, self.tool_frame, self.base_dir)
        object.__setattr__(self, "_hardware", hardware)
        object.__setattr__(self, "_unknown", unknown)
        if self.limits is _UNSET_LIMITS:
            if unknown:
                c.fail(f"limits.{unknown[0]}", f"robot {self.model!r} gives no {' or '.join(unknown)} limits; "
                       f"set them under [robot.limits]")
            _set(self, "limits", hardware)
        check_limits(self.limits, hardware, unknown)

    @property
    def hardware_limits(self) -> Limits:
        """The named robot's own limits: what ``limits`` may only tighten."""
        return self._hardware

    @property
    def unknown_limits(self) -> tuple[str, ...]:
        """Limit fields the model file does not give (a generic URDF: acceleration, jerk): the scene's own."""
        return self._unknown

    def mount_transform(self) -> np.ndarray:
        """World-from-base-plate 4x4 transform."""
        cy, sy = math.cos(self.mount_yaw), math.sin(self.mount_yaw)
        T = np.eye(4)
        T[:2, :2] = [[cy, -sy], [sy, cy]]
        T[:3, 3] = self.mount_position
        return T


def robot_hardware(model: str, tool_frame: str = "", base_dir: Path | None = None) -> tuple[Limits, tuple[str, ...]]:
    """The hardware limits of a scene's robot and the limit fields its model does not give (SceneError when the
    model cannot be found or read). The WAM needs no file; other models are read as XML only."""
    if model == "wam" and not tool_frame:
        return _DEFAULT_LIMITS, ()
    from ..robot.description import RobotModelError, describe

    try:
        d = describe(model, tool_frame or None, base_dir=base_dir)
    except RobotModelError as err:
        text = str(err)
        key = "tool_frame" if text.startswith("robot.tool_frame") else "model"
        c.fail(key, text.split(": ", 1)[1] if ": " in text else text)
    return d.limits, d.unknown_limits


def check_limits(limits: Limits, hardware: Limits = _DEFAULT_LIMITS, unknown: tuple[str, ...] = ()) -> None:
    """Scene limits may only tighten what the hardware model allows (see RobotSpec); fields the model does not
    give (``unknown``) are the scene's own."""
    d = hardware
    rules = (
        ("position_lower", d.position_lower, None),
        ("position_upper", None, d.position_upper),
        ("velocity", None, d.velocity),
        ("torque", None, d.torque),
        ("acceleration", None, ACC_JERK_WIDEN * d.acceleration),
        ("jerk", None, ACC_JERK_WIDEN * d.jerk),
    )
    for name, lo, hi in rules:
        if name in unknown:
            continue
        values = getattr(limits, name)
        for i, v in enumerate(values):
            f = f"limits.{name}[{i}]"
            if lo is not None and v < lo[i]:
                c.fail(f, f"{c.show(float(v))} is below the hardware limit {lo[i]:g} (a scene may only tighten it)")
            if hi is not None and v > hi[i]:
                c.fail(f, f"{c.show(float(v))} is above the {'hardware' if name in ('position_upper', 'velocity', 'torque') else 'allowed'} limit {hi[i]:g}")


def limits_from_overrides(overrides: Mapping[str, Any], base: Limits = _DEFAULT_LIMITS) -> Limits:
    """Build scene limits from a ``[robot.limits]`` table over ``base`` (the robot's hardware limits) with
    field-level errors."""
    values: dict[str, tuple[float, ...]] = {}
    for key, value in overrides.items():
        if key not in FIELD_NAMES:
            c.fail(f"limits.{c.key_text(key)}", f"unknown key (expected one of: {', '.join(FIELD_NAMES)})")
        positive = key not in ("position_lower", "position_upper")
        values[key] = c.vector(value, f"limits.{key}", NDOF, lo=0.0 if positive else -c.JOINT_ABS_MAX_RAD,
                               hi=1e9 if positive else c.JOINT_ABS_MAX_RAD, lo_open=positive)
    lower = values.get("position_lower", tuple(base.position_lower))
    upper = values.get("position_upper", tuple(base.position_upper))
    for i, (lo, hi) in enumerate(zip(lower, upper)):
        if lo >= hi:
            key = "position_lower" if "position_lower" in values else "position_upper"
            c.fail(f"limits.{key}[{i}]", f"lower bound {lo:g} is not below upper bound {hi:g}")
    try:
        return base.with_overrides(values)
    except ValueError as err:  # every rule Limits enforces is checked above; keep one line if it grows
        c.fail("limits", str(err))


def limit_overrides(limits: Limits, base: Limits = _DEFAULT_LIMITS,
                    unknown: tuple[str, ...] = ()) -> dict[str, list[float]]:
    """The fields of ``limits`` that differ from ``base`` (the robot's hardware limits; ``unknown`` fields
    always): what ``[robot.limits]`` must say."""
    out = {}
    for key, values in limits.as_dict().items():
        if key in unknown or not np.array_equal(getattr(limits, key), getattr(base, key)):
            out[key] = values
    return out


# --------------------------------------------------------------------------------------------- poses


@dataclass(frozen=True)
class Pose:
    """A named pre-grasp pose: a joint vector ``q`` [rad], or a world tool pose solved by IK.

    Tool poses give ``tool_position`` [m] and ``tool_wxyz`` of the robot's ``tool`` frame in the world,
    and optionally an IK ``seed`` joint vector (which picks the arm's redundancy branch).
    """

    name: str
    q: tuple[float, ...] | None = None
    tool_position: tuple[float, float, float] | None = None
    tool_wxyz: tuple[float, float, float, float] | None = None
    seed: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        _set(self, "name", c.name(self.name, "name"))
        jmax = c.JOINT_ABS_MAX_RAD
        if self.q is not None:
            if self.tool_position is not None or self.tool_wxyz is not None:
                c.fail("q", "give either q or tool_position + tool_wxyz, not both")
            if self.seed is not None:
                c.fail("seed", "an IK seed only makes sense for a tool pose (this pose gives q)")
            _set(self, "q", c.vector(self.q, "q", NDOF, lo=-jmax, hi=jmax))
            return
        if self.tool_position is None:
            c.fail("q", "missing: give q (7 joint angles) or tool_position + tool_wxyz")
        if self.tool_wxyz is None:
            c.fail("tool_wxyz", "missing: a tool pose needs tool_wxyz next to tool_position")
        _set(self, "tool_position", c.position(self.tool_position, "tool_position"))
        _set(self, "tool_wxyz", c.quaternion(self.tool_wxyz, "tool_wxyz"))
        if self.seed is not None:
            _set(self, "seed", c.vector(self.seed, "seed", NDOF, lo=-jmax, hi=jmax))

    @classmethod
    def joints(cls, name: str, q: Iterable[float]) -> "Pose":
        return cls(name, q=_as_tuple(q))

    @classmethod
    def tool(cls, name: str, position: Iterable[float], wxyz: Iterable[float], seed: Iterable[float] | None = None) -> "Pose":
        return cls(name, tool_position=_as_tuple(position), tool_wxyz=_as_tuple(wxyz), seed=None if seed is None else _as_tuple(seed))

    @property
    def is_tool_pose(self) -> bool:
        return self.q is None

    def tool_transform(self) -> np.ndarray:
        """World-from-tool 4x4 target of a tool pose."""
        if self.tool_position is None or self.tool_wxyz is None:
            raise c.error("is a joint pose; it has no tool target", f"pose {self.name!r}")
        return c.transform(self.tool_position, self.tool_wxyz)


# ------------------------------------------------------------------------------------------- roadmap


#: Slowest ``[roadmap] speed`` (the scheduler's ``MIN_SPEED``; kept here so that loading a scene imports no planner).
MIN_SPEED = 0.05


@dataclass(frozen=True)
class RoadmapParams:
    """How the tube roadmap is sampled and weighted.

    ``samples``: random nodes besides the pre-grasp poses; ``neighbors``: k of the k-nearest
    connection; ``seed``: sampler seed; ``margin_m``: collision clearance required along edges;
    ``objective``: edge weight (duration | path_length | energy); ``edge_resolution_rad``: max joint
    step between collision checks; ``workspace_lo``/``workspace_hi``: optional world box [m] the tool
    of sampled nodes must lie in (None = anywhere reachable).

    ``planner``: the OMPL planner that bridges unconnected poses at compile time and plans the run-time
    fallback; ``bridge_budget_s``: total compile seconds for bridging (0 = no bridging);
    ``fallback_budget_s``: default cap of one run-time fallback query (not part of the roadmap cache key).
    ``speed``: velocity scaling of every scheduled motion, in [0.05, 1] (1 = the fastest schedule that keeps the
    push reserve, ``planner.schedule.RESERVE_S``; 0.5 takes about twice as long); like ``chekhov run/serve
    --speed``. A run-time setting, not part of the cache key.
    """

    samples: int = 300
    neighbors: int = 8
    seed: int = 0
    margin_m: float = 0.02
    objective: str = "duration"
    edge_resolution_rad: float = 0.05
    workspace_lo: tuple[float, float, float] | None = None
    workspace_hi: tuple[float, float, float] | None = None
    planner: str = "RRTConnect"
    bridge_budget_s: float = 20.0
    fallback_budget_s: float = 1.0
    speed: float = 1.0

    RUNTIME_FIELDS: ClassVar[tuple[str, ...]] = ("fallback_budget_s", "speed")
    """Fields the compiled roadmap does not depend on (left out of its cache key)."""

    def __post_init__(self) -> None:
        _set(self, "samples", c.integer(self.samples, "samples", lo=0, hi=MAX_SAMPLES))
        _set(self, "neighbors", c.integer(self.neighbors, "neighbors", lo=1, hi=MAX_NEIGHBORS))
        _set(self, "seed", c.integer(self.seed, "seed", lo=0, hi=MAX_SEED))
        _set(self, "margin_m", c.number(self.margin_m, "margin_m", lo=0.0, hi=0.2))
        _set(self, "objective", c.choice(self.objective, "objective", OBJECTIVES))
        _set(self, "edge_resolution_rad", c.number(self.edge_resolution_rad, "edge_resolution_rad", lo=0.0, hi=0.5, lo_open=True))
        lo, hi = self.workspace_lo, self.workspace_hi
        if (lo is None) != (hi is None):
            c.fail("workspace_lo" if lo is None else "workspace_hi", "missing: give both workspace_lo and workspace_hi, or neither")
        if lo is not None:
            lo = c.position(lo, "workspace_lo")
            hi = c.position(hi, "workspace_hi")
            for i in range(3):
                if lo[i] >= hi[i]:
                    c.fail(f"workspace_hi[{i}]", f"{hi[i]:g} is not above workspace_lo[{i}] = {lo[i]:g}")
            _set(self, "workspace_lo", lo)
            _set(self, "workspace_hi", hi)
        _set(self, "planner", c.choice(self.planner, "planner", PLANNERS))
        _set(self, "bridge_budget_s", c.number(self.bridge_budget_s, "bridge_budget_s", lo=0.0, hi=MAX_BUDGET_S))
        _set(self, "fallback_budget_s", c.number(self.fallback_budget_s, "fallback_budget_s", lo=0.0, hi=MAX_BUDGET_S,
                                                 lo_open=True))
        _set(self, "speed", c.number(self.speed, "speed", lo=MIN_SPEED, hi=1.0))


# ------------------------------------------------------------------------------------------- tasks


def _interval(value: Any, field_name: str) -> tuple[float, float]:
    a, b = c.vector(value, field_name, 2, lo=0.0, hi=c.MAX_TIME_S)
    if a > b:
        c.fail(field_name, f"[{a:g}, {b:g}] is empty: the start is after the end")
    return a, b


@dataclass(frozen=True)
class Goal:
    """Reach pose ``pose``; ``window`` = [earliest, latest] arrival in seconds from the task start."""

    pose: str
    window: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        _set(self, "pose", c.name(self.pose, "pose"))
        if self.window is not None:
            _set(self, "window", _interval(self.window, "window"))


@dataclass(frozen=True)
class Task:
    """Start at pose ``start``, visit ``goals`` in order; ``duration`` = [d_min, d_max] of the whole
    task in seconds (None = unbounded). Windows must be mutually consistent for an instantaneous
    robot (checked here); whether the real arm is fast enough is the planner's question."""

    name: str
    start: str
    goals: tuple[Goal, ...]
    duration: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        _set(self, "name", c.name(self.name, "name"))
        _set(self, "start", c.name(self.start, "start"))
        goals = _items(self.goals, "goals", Goal, MAX_GOALS, "goals")
        if not goals:
            c.fail("goals", "a task needs at least one goal")
        _set(self, "goals", goals)
        if self.duration is not None:
            _set(self, "duration", _interval(self.duration, "duration"))
            if self.duration[1] <= 0.0:
                c.fail("duration", f"[{self.duration[0]:g}, {self.duration[1]:g}] leaves no time for the task")
        earliest = 0.0
        for i, g in enumerate(goals):
            if g.window is None:
                continue
            a, b = g.window
            if earliest > b:
                c.fail(f"goals[{i}].window", f"[{a:g}, {b:g}] ends before the earlier goals allow arrival ({earliest:g} s)")
            earliest = max(earliest, a)
        if self.duration is not None:
            d_min, d_max = self.duration
            if earliest > d_max:
                c.fail("duration", f"[{d_min:g}, {d_max:g}] ends before the goal windows allow the last arrival ({earliest:g} s)")
            last = goals[-1].window
            if last is not None and last[1] < d_min:
                c.fail("duration", f"[{d_min:g}, {d_max:g}] starts after the last goal's window closes ({last[1]:g} s)")


# --------------------------------------------------------------------------------------- scenarios


@dataclass(frozen=True)
class Scenario:
    """A headless run: task ``task`` under ``disturbances`` (in time order)."""

    name: str
    task: str
    description: str = ""
    disturbances: tuple[Disturbance, ...] = ()

    def __post_init__(self) -> None:
        _set(self, "name", c.name(self.name, "name"))
        _set(self, "task", c.name(self.task, "task"))
        _set(self, "description", c.text(self.description, "description"))
        ds = _items(self.disturbances, "disturbance", tuple(DISTURBANCE_KINDS.values()), MAX_DISTURBANCES, "disturbances")
        for i in range(1, len(ds)):
            if ds[i].at_s < ds[i - 1].at_s:
                c.fail(f"disturbance[{i}].at_s", f"{ds[i].at_s:g} is before the previous disturbance ({ds[i - 1].at_s:g}); list them in time order")
        _set(self, "disturbances", ds)


# ------------------------------------------------------------------------------------------- scene


def _solved_entries(value: Any) -> dict:
    if not isinstance(value, Mapping):
        c.fail("solved", f"expected a mapping, got {c.kind_of(value)}")
    return dict(value)


@dataclass(frozen=True)
class Scene:
    """A complete, validated scene. ``path`` (where it was loaded from or saved to) and ``solved``
    (IK solutions of tool poses) are not part of equality."""

    name: str
    description: str = ""
    robot: RobotSpec = field(default_factory=RobotSpec)
    static: tuple[Obstacle, ...] = ()
    movable: tuple[Box, ...] = ()
    poses: tuple[Pose, ...] = ()
    roadmap: RoadmapParams = field(default_factory=RoadmapParams)
    tasks: tuple[Task, ...] = ()
    scenarios: tuple[Scenario, ...] = ()
    path: Path | None = field(default=None, compare=False)
    solved: Mapping[tuple[Pose, RobotSpec], tuple[float, ...]] = field(default_factory=dict, compare=False, repr=False)

    _SECTIONS: ClassVar[dict[str, str]] = {"static": "static", "movable": "movable", "poses": "pose", "tasks": "task", "scenarios": "scenario"}

    def __post_init__(self) -> None:
        _set(self, "name", c.name(self.name, "scene.name"))
        _set(self, "description", c.text(self.description, "scene.description"))
        if not isinstance(self.robot, RobotSpec):
            c.fail("robot", f"expected a RobotSpec, got {c.kind_of(self.robot)}")
        if not isinstance(self.roadmap, RoadmapParams):
            c.fail("roadmap", f"expected RoadmapParams, got {c.kind_of(self.roadmap)}")
        _set(self, "static", _items(self.static, "static", tuple(OBSTACLE_TYPES.values()), MAX_OBSTACLES, "obstacles"))
        _set(self, "movable", _items(self.movable, "movable", Box, MAX_OBSTACLES, "boxes"))
        _set(self, "poses", _items(self.poses, "pose", Pose, MAX_POSES, "poses"))
        _set(self, "tasks", _items(self.tasks, "task", Task, MAX_TASKS, "tasks"))
        _set(self, "scenarios", _items(self.scenarios, "scenario", Scenario, MAX_SCENARIOS, "scenarios"))
        path: object = self.path  # as given: a str or os.PathLike is accepted and stored as a Path
        if path is not None and not isinstance(path, Path):
            if not isinstance(path, (str, os.PathLike)):
                c.fail("path", f"expected a file path, got {c.kind_of(path)}")
            if not os.fspath(path):
                c.fail("path", "is empty (Path('') would be the working folder, not a scene file)")
            _set(self, "path", Path(path))
        self._check_references()
        current = {(p, self.robot) for p in self.poses if p.is_tool_pose}
        solved = {}
        for key, q in _solved_entries(self.solved).items():
            if key in current:
                solved[key] = self._checked_q(key[0], q)
        _set(self, "solved", MappingProxyType(solved))

    # ----------------------------------------------------------------------------- validation

    def _field(self, attr: str, i: int) -> str:
        return c.label(self._SECTIONS[attr], i, getattr(self, attr)[i].name)

    def _checked_q(self, pose: Pose, q: Any) -> tuple[float, ...]:
        i = self.poses.index(pose)
        with c.within(f"{self._field('poses', i)} (IK solution)"):
            q = c.vector(q, "q", NDOF, lo=-c.JOINT_ABS_MAX_RAD, hi=c.JOINT_ABS_MAX_RAD)
            self._check_joint_limits(q, "q")
        return q

    def _check_joint_limits(self, q: tuple[float, ...], field_name: str) -> None:
        lim = self.robot.limits
        for j, v in enumerate(q):
            lo, hi = float(lim.position_lower[j]), float(lim.position_upper[j])
            if not lo <= v <= hi:
                c.fail(f"{field_name}[{j}]", f"{c.show(v)} is outside the joint limits [{lo:g}, {hi:g}]")

    def _check_references(self) -> None:
        n_obst = len(self.static) + len(self.movable)
        if n_obst > MAX_OBSTACLES:
            c.fail("movable", f"{n_obst} obstacles (static + movable) is more than the limit of {MAX_OBSTACLES}")
        if len(self.poses) + self.roadmap.samples > MAX_NODES:
            c.fail("roadmap.samples", f"{self.roadmap.samples} samples + {len(self.poses)} poses is more than {MAX_NODES} roadmap nodes")
        obstacle_fields = [self._field("static", i) for i in range(len(self.static))]
        obstacle_fields += [self._field("movable", i) for i in range(len(self.movable))]
        c.unique([o.name for o in (*self.static, *self.movable)], obstacle_fields.__getitem__, "obstacles")
        c.unique([p.name for p in self.poses], lambda i: self._field("poses", i), "poses")
        c.unique([t.name for t in self.tasks], lambda i: self._field("tasks", i), "tasks")
        c.unique([s.name for s in self.scenarios], lambda i: self._field("scenarios", i), "scenarios")
        for i, p in enumerate(self.poses):
            with c.within(self._field("poses", i)):
                self._check_joint_limits(p.q if p.q is not None else (), "q")
                if p.seed is not None:
                    self._check_joint_limits(p.seed, "seed")
        pose_names = {p.name for p in self.poses}

        def need_pose(name: str, where: str) -> None:
            if name not in pose_names:
                c.fail(where, f'"{name}" is not a pose of this scene (poses: {_known(p.name for p in self.poses)})')

        for i, t in enumerate(self.tasks):
            at = self._field("tasks", i)
            need_pose(t.start, f"{at}.start")
            for k, g in enumerate(t.goals):
                need_pose(g.pose, f"{at}.goals[{k}].pose")
        tasks = {t.name: t for t in self.tasks}
        static_names = {o.name for o in self.static}
        for i, s in enumerate(self.scenarios):
            at = self._field("scenarios", i)
            task = tasks.get(s.task)
            if task is None:
                c.fail(f"{at}.task", f'"{s.task}" is not a task of this scene (tasks: {_known(tasks)})')
            present = {b.name for b in self.movable}
            for j, d in enumerate(s.disturbances):
                dat = f"{at}.disturbance[{j}]"
                if isinstance(d, Push):  # bounds from this scene's robot: its motors, not a tightened setting
                    robot = self.robot
                    motors = robot.limits if "torque" in robot.unknown_limits else robot.hardware_limits
                    check_push(d, motors.torque, dat)
                elif isinstance(d, GoalChange):
                    if d.goal >= len(task.goals):
                        c.fail(f"{dat}.goal", f"{d.goal} is not a goal index of task \"{task.name}\" (0..{len(task.goals) - 1})")
                    need_pose(d.pose, f"{dat}.pose")
                elif isinstance(d, (ObstacleMove, ObstacleRemove)):
                    if d.name not in present:
                        why = ("is a static obstacle; only [[movable]] obstacles and ones added by obstacle_add can change"
                               if d.name in static_names else f"is not a movable obstacle at that time (present: {_known(sorted(present))})")
                        c.fail(f"{dat}.name", f'"{d.name}" {why}')
                    if isinstance(d, ObstacleRemove):
                        present.discard(d.name)
                elif isinstance(d, ObstacleAdd):
                    if d.box.name in present or d.box.name in static_names:
                        c.fail(f"{dat}.name", f'"{d.box.name}" is already an obstacle at that time; pick a new name')
                    present.add(d.box.name)

    # ----------------------------------------------------------------------------- look-ups

    def _name_arg(self, name: Any, field_name: str) -> str:
        if not isinstance(name, str):
            raise c.error(f"expected a name, got {c.kind_of(name)}", field_name, str(self.path) if self.path else None)
        return name

    def _lookup(self, attr: str, name: str, what: str) -> Any:
        self._name_arg(name, self._SECTIONS[attr])
        for item in getattr(self, attr):
            if item.name == name:
                return item
        raise c.error(f"no {what} named {c.show(name)} (have: {_known(i.name for i in getattr(self, attr))})",
                      self._SECTIONS[attr], str(self.path) if self.path else None)

    def pose(self, name: str) -> Pose:
        return self._lookup("poses", name, "pose")

    def task(self, name: str) -> Task:
        return self._lookup("tasks", name, "task")

    def scenario(self, name: str) -> Scenario:
        return self._lookup("scenarios", name, "scenario")

    def obstacle(self, name: str) -> Obstacle:
        self._name_arg(name, "obstacle")
        for o in (*self.static, *self.movable):
            if o.name == name:
                return o
        raise c.error(f"no obstacle named {c.show(name)}", "obstacle", str(self.path) if self.path else None)

    def pose_q(self, name: str) -> np.ndarray:
        """Joint vector of a pose: its ``q``, or the IK solution of a tool pose (read-only array)."""
        p = self.pose(name)
        q = p.q if p.q is not None else self.solved.get((p, self.robot))
        if q is None:
            raise c.error(f"tool pose {c.show(name)} has no IK solution yet; load with resolve=True or call resolve_poses()",
                          "pose", str(self.path) if self.path else None)
        arr = np.array(q, dtype=float)
        arr.setflags(write=False)
        return arr

    @property
    def is_resolved(self) -> bool:
        """Every tool pose has an IK solution for the current robot spec."""
        return all((p, self.robot) in self.solved for p in self.poses if p.is_tool_pose)

    # ----------------------------------------------------------------------------- edits

    def _edited(self, **changes: Any) -> "Scene":
        return replace(self, **changes)

    def with_pose(self, pose: Pose, *, q: Iterable[float] | None = None) -> "Scene":
        """Add ``pose``, or replace the pose of the same name in place. For a tool pose, ``q`` may give
        its already-known IK solution (e.g. from the UI's live IK); it is checked against the limits."""
        if not isinstance(pose, Pose):
            raise c.error(f"expected a Pose, got {c.kind_of(pose)}", "pose")
        poses = list(self.poses)
        names = [p.name for p in poses]
        if pose.name in names:
            poses[names.index(pose.name)] = pose
        else:
            poses.append(pose)
        solved = dict(self.solved)
        if q is not None:
            if not pose.is_tool_pose:
                raise c.error("q is only for tool poses; a joint pose carries its own q", f"pose {pose.name!r}")
            solved[(pose, self.robot)] = _as_tuple(q)  # checked (7 finite numbers within the limits) on construction
        return self._edited(poses=tuple(poses), solved=solved)

    def without_pose(self, name: str) -> "Scene":
        """Remove a pose; fails (SceneError naming the task) while a task or scenario still uses it."""
        self.pose(name)
        return self._edited(poses=tuple(p for p in self.poses if p.name != name))

    def rename_pose(self, old: str, new: str) -> "Scene":
        """Rename a pose and every task goal / goal_change that refers to it."""
        p = self.pose(old)
        renamed = replace(p, name=new)
        poses = tuple(renamed if x.name == old else x for x in self.poses)

        def ren(n: str) -> str:
            return new if n == old else n

        tasks = tuple(replace(t, start=ren(t.start), goals=tuple(replace(g, pose=ren(g.pose)) for g in t.goals)) for t in self.tasks)
        scenarios = tuple(
            replace(s, disturbances=tuple(replace(d, pose=ren(d.pose)) if isinstance(d, GoalChange) else d for d in s.disturbances))
            for s in self.scenarios
        )
        solved = dict(self.solved)
        if (p, self.robot) in solved:
            solved[(renamed, self.robot)] = solved.pop((p, self.robot))
        return self._edited(poses=poses, tasks=tasks, scenarios=scenarios, solved=solved)

    def _with_obstacle(self, attr: str, obstacle: Obstacle) -> "Scene":
        allowed = Box if attr == "movable" else tuple(OBSTACLE_TYPES.values())
        if not isinstance(obstacle, allowed):
            raise c.error(f"expected {'a Box' if attr == 'movable' else 'an obstacle'}, got {c.kind_of(obstacle)}", attr)
        items = list(getattr(self, attr))
        names = [o.name for o in items]
        if obstacle.name in names:
            items[names.index(obstacle.name)] = obstacle
        else:
            items.append(obstacle)
        return self._edited(**{attr: tuple(items)})

    def with_movable(self, box: Box) -> "Scene":
        """Add a movable box, or replace (e.g. move) the one of the same name."""
        return self._with_obstacle("movable", box)

    def without_movable(self, name: str) -> "Scene":
        if self._name_arg(name, "movable") not in {b.name for b in self.movable}:
            raise c.error(f"no movable obstacle named {c.show(name)}", "movable")
        return self._edited(movable=tuple(b for b in self.movable if b.name != name))

    def with_static(self, obstacle: Obstacle) -> "Scene":
        return self._with_obstacle("static", obstacle)

    def without_static(self, name: str) -> "Scene":
        if self._name_arg(name, "static") not in {o.name for o in self.static}:
            raise c.error(f"no static obstacle named {c.show(name)}", "static")
        return self._edited(static=tuple(o for o in self.static if o.name != name))
