"""Reading scene files: TOML text -> validated :class:`Scene`, every problem one SceneError line.

Keys are checked against the dataclass fields before anything is built, so an unknown or misspelt
key is reported as such (with a suggestion) instead of as a confusing type error further down.
"""

from __future__ import annotations

import difflib
import re
import tomllib
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any, Iterable

from ..errors import SceneError
from . import _check as c
from .disturbance import DISTURBANCE_KINDS, ObstacleAdd
from .mesh import read_mesh
from .model import Goal, Pose, RoadmapParams, RobotSpec, Scenario, Scene, Task, limits_from_overrides, robot_hardware
from .obstacle import Box, Mesh, OBSTACLE_TYPES

MAX_FILE_BYTES = 4 * 1024 * 1024
TABLES = ("scene", "robot", "roadmap")
ARRAYS = ("static", "movable", "pose", "task", "scenario")
_BOX_KEYS = ("name", "size", "position", "wxyz")
_AT_RE = re.compile(r"\s*\(at (line (\d+), column (\d+)|end of document)\)\s*$")


def _check_keys(table: dict, where: str | None, required: Iterable[str], optional: Iterable[str] = ()) -> None:
    required, optional = list(required), list(optional)
    allowed = required + optional
    for key in table:
        if key not in allowed:
            hint = difflib.get_close_matches(key, allowed, n=1, cutoff=0.75)
            why = f"did you mean '{hint[0]}'?" if hint else f"expected one of: {', '.join(allowed)}"
            c.fail(c.join_field(where, c.key_text(key)), f"unknown key ({why})")
    for key in required:
        if key not in table:
            c.fail(c.join_field(where, key), "missing (required)")


def _table(value: Any, where: str, hint: str) -> dict:
    if not isinstance(value, dict):
        c.fail(where, f"expected a table ({hint}), got {c.kind_of(value)}")
    return value


def _array_of_tables(doc: dict, key: str) -> list[dict]:
    value = doc.get(key, [])
    items = c.sequence(value, key, what=f"an array of tables ([[{key}]] sections)")
    for i, item in enumerate(items):
        _table(item, f"{key}[{i}]", f"a [[{key}]] section")
    return items


def _init_fields(cls: type, skip: Iterable[str] = ()) -> tuple[list[str], list[str]]:
    required: list[str] = []
    optional: list[str] = []
    for f in fields(cls):
        if not f.init or f.name in skip:
            continue
        (required if f.default is MISSING and f.default_factory is MISSING else optional).append(f.name)
    return required, optional


def _make(cls: type, table: dict, where: str, *, skip: Iterable[str] = (), extra: Iterable[str] = (), **given: Any) -> Any:
    """Check ``table``'s keys against ``cls``'s fields, then build ``cls`` with errors under ``where``."""
    required, optional = _init_fields(cls, skip)
    _check_keys(table, where, [r for r in required if r not in given], [*optional, *extra])
    with c.within(where):
        return cls(**{k: v for k, v in table.items() if k not in extra}, **given)


# --------------------------------------------------------------------------------------- sections


def _robot(value: Any, base_dir: Path | None = None) -> RobotSpec:
    table = _table(value, "robot", "[robot]")
    _check_keys(table, "robot", [], ["model", "tool_frame", "mount_position", "mount_yaw", "limits"])
    given: dict[str, Any] = {"base_dir": base_dir}
    if "limits" in table:
        limits = _table(table["limits"], "robot.limits", "[robot.limits]")
        with c.within("robot"):
            model = c.text(table.get("model", "wam"), "model")
            tool_frame = c.text(table.get("tool_frame", ""), "tool_frame")
            hardware, unknown = robot_hardware(model, tool_frame, base_dir)
            missing = [k for k in unknown if k not in limits]
            if missing:
                c.fail(f"limits.{missing[0]}", f"robot {model!r} gives no {' or '.join(unknown)} limits; "
                       "set them under [robot.limits]")
            given["limits"] = limits_from_overrides(limits, hardware)
    return _make(RobotSpec, {k: v for k, v in table.items() if k != "limits"}, "robot", skip=["limits", "base_dir"],
                 **given)


def _tagged(table: dict, where: str, key: str, registry: dict[str, type]) -> type:
    """The class that the ``type`` / ``kind`` tag of a table names."""
    tag = table.get(key)
    if tag is None:
        c.fail(f"{where}.{key}", f"missing (required: one of {', '.join(registry)})")
    with c.within(where):
        c.choice(tag, key, list(registry))
    return registry[tag]


def _obstacle(table: dict, where: str) -> Any:
    return _make(_tagged(table, where, "type", OBSTACLE_TYPES), table, where, extra=["type"])


def _task(table: dict, where: str) -> Task:
    given = {}
    if "goals" in table:
        raw = table["goals"]
        items = c.sequence(raw, f"{where}.goals", what="an array of goal tables ({ pose = ..., window = [a, b] })")
        goals = []
        for k, g in enumerate(items):
            gw = f"{where}.goals[{k}]"
            goals.append(_make(Goal, _table(g, gw, "{ pose = ..., window = [a, b] }"), gw))
        given["goals"] = tuple(goals)
    return _make(Task, {k: v for k, v in table.items() if k != "goals"}, where, skip=["goals"] if "goals" in table else [], **given)


def _disturbance(table: dict, where: str) -> Any:
    cls = _tagged(table, where, "kind", DISTURBANCE_KINDS)
    if cls is ObstacleAdd:
        _check_keys(table, where, ["kind", "at_s", "name", "size", "position"], ["wxyz"])
        box_table = {k: table[k] for k in _BOX_KEYS if k in table}
        with c.within(where):
            return ObstacleAdd(at_s=table["at_s"], box=Box(**box_table))
    return _make(cls, table, where, extra=["kind"])


def _scenario(table: dict, where: str) -> Scenario:
    given = {}
    if "disturbance" in table:
        items = c.sequence(table["disturbance"], f"{where}.disturbance", what="an array of tables ([[scenario.disturbance]])")
        given["disturbances"] = tuple(
            _disturbance(_table(d, f"{where}.disturbance[{j}]", "a [[scenario.disturbance]] section"), f"{where}.disturbance[{j}]")
            for j, d in enumerate(items)
        )
    return _make(Scenario, table, where, skip=["disturbances"], extra=["disturbance"], **given)


def scene_from_dict(doc: dict, *, base_dir: Path | None = None, path: Path | None = None) -> Scene:
    """Build a Scene from parsed TOML; mesh files are checked when ``base_dir`` is given."""
    _check_keys(doc, None, ["scene"], [k for k in (*TABLES, *ARRAYS) if k != "scene"])
    head = _table(doc["scene"], "scene", "[scene]")
    _check_keys(head, "scene", ["name"], ["description"])
    sections: dict[str, Any] = {"name": head["name"], "description": head.get("description", "")}
    if "robot" in doc:
        sections["robot"] = _robot(doc["robot"], base_dir)
    if "roadmap" in doc:
        sections["roadmap"] = _make(RoadmapParams, _table(doc["roadmap"], "roadmap", "[roadmap]"), "roadmap")
    builders = {
        "static": ("static", _obstacle),
        "movable": ("movable", lambda t, w: _make(Box, t, w)),
        "pose": ("poses", lambda t, w: _make(Pose, t, w)),
        "task": ("tasks", _task),
        "scenario": ("scenarios", _scenario),
    }
    for key, (attr, build) in builders.items():
        sections[attr] = tuple(build(t, c.label(key, i, t.get("name"))) for i, t in enumerate(_array_of_tables(doc, key)))
    scene = Scene(path=path, **sections)
    if base_dir is not None:
        for i, o in enumerate(scene.static):
            if isinstance(o, Mesh):
                with c.within(c.label("static", i, o.name)):
                    read_mesh(base_dir, o)
    return scene


def parse_toml(text: str, file: str | None = None) -> dict:
    """tomllib with its errors turned into one SceneError line (field = line and column)."""
    if not isinstance(text, str):
        raise c.error(f"expected TOML text (a str), got {c.kind_of(text)}", "text", file)
    if text.startswith("\ufeff"):
        text = text[1:]
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = str(err)
        m = _AT_RE.search(msg)
        where = None
        if m:
            msg = msg[: m.start()]
            where = f"line {m.group(2)}, column {m.group(3)}" if m.group(2) else "end of file"
        raise c.error(f"malformed TOML: {msg}", where, file) from None
    except RecursionError:
        raise c.error("malformed TOML: arrays or tables nested too deeply", None, file) from None


def scene_from_toml(text: str, *, file: str = "<string>", base_dir: Path | None = None, path: Path | None = None) -> Scene:
    """Parse and validate scene TOML text (no IK); errors name ``file``."""
    doc = parse_toml(text, file)
    try:
        return scene_from_dict(doc, base_dir=base_dir, path=path)
    except SceneError as err:
        raise c.rebase(err, None, file) from None


def _read_text(path: Path, file: str) -> str:
    if "\0" in file:
        raise c.error("cannot read: the path contains a NUL character", None, file)
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise c.error("cannot read: no such file", None, file) from None
    except IsADirectoryError:
        raise c.error("cannot read: it is a directory, not a scene file", None, file) from None
    except OSError as err:
        raise c.error(f"cannot read: {err.strerror or type(err).__name__}", None, file) from None
    if len(data) > MAX_FILE_BYTES:
        raise c.error(f"is larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB; not a scene file", None, file)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise c.error(f"is not UTF-8 text (invalid byte 0x{data[err.start]:02x} at offset {err.start})", None, file) from None


def as_path(path: Any) -> Path:
    """``path`` as a Path, or a SceneError for something that is not a file path at all."""
    if isinstance(path, (str, Path)) and str(path):
        return Path(path)
    raise c.error(f"expected a file path, got {c.kind_of(path)}", "path")


def load_scene(path: str | Path, *, resolve: bool = True) -> Scene:
    """Load and validate a scene file; with ``resolve`` also IK-solve its tool poses.

    Raises SceneError (one line: ``file: field: problem``) on any bad input. Never writes anything.
    """
    path = as_path(path)
    file = str(path)
    scene = scene_from_toml(_read_text(path, file), file=file, base_dir=path.parent, path=path)
    if resolve:
        from .resolve import resolve_poses

        scene = resolve_poses(scene)
    return scene


def check_scene(path: str | Path) -> str:
    """Load with IK and summarise in one line (used by ``chekhov scene check``)."""
    scene = load_scene(path, resolve=True)
    n_tool = sum(p.is_tool_pose for p in scene.poses)
    n_dist = sum(len(s.disturbances) for s in scene.scenarios)
    return (
        f'scene "{scene.name}": {len(scene.static)} static + {len(scene.movable)} movable obstacles, '
        f"{len(scene.poses)} poses ({n_tool} solved by IK), {len(scene.tasks)} tasks, "
        f"{len(scene.scenarios)} scenarios ({n_dist} disturbances), roadmap {scene.roadmap.samples} samples k={scene.roadmap.neighbors}"
    )
