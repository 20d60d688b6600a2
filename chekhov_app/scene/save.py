"""Writing scenes: canonical, human-readable TOML and an atomic file replace.

The layout (one section per object, vectors on one line, goals as inline tables) is emitted here;
string literals are escaped by tomli_w. tomli_w's own layout puts every array element on its own
line, which turns a scene into hundreds of lines a person would not want to edit. Before anything
touches the disk, the text is parsed back with tomllib and validated; only a text that loads back
equal to the scene is written. Comments of a hand-written file are not preserved.
"""

from __future__ import annotations

import math
import os
import secrets
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, Iterable

import tomli_w

from . import _check as c
from .disturbance import ObstacleAdd
from .load import as_path, scene_from_toml
from .model import Scene, limit_overrides

HEADER = (
    "# Chekhov scene (format: chekhov_app/scene/__init__.py). Written by save_scene;\n"
    "# hand edits are welcome, comments are not kept on the next save.\n"
)


def _literal(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise c.error(f"{value!r} cannot be written", "value")
        return repr(value + 0.0)
    if isinstance(value, str):
        return tomli_w.dumps({"s": value})[4:-1]
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_literal(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__}")


def _section(header: str, items: Iterable[tuple[str, Any]]) -> str:
    lines = [header]
    for key, value in items:
        if value is None:
            continue
        if key == "goals":
            lines.append("goals = [")
            lines += [f"    {_literal(g)}," for g in value]
            lines.append("]")
        else:
            lines.append(f"{key} = {_literal(value)}")
    return "\n".join(lines) + "\n"


def _fields(obj: Any, skip: Iterable[str] = ()) -> list[tuple[str, Any]]:
    return [(f.name, getattr(obj, f.name)) for f in fields(obj) if f.init and f.name not in skip]


def _named(obj: Any, tag: str, value: str) -> list[tuple[str, Any]]:
    """``name`` first, then the type/kind tag, then the remaining fields in declaration order."""
    items = _fields(obj)
    head = [kv for kv in items if kv[0] == "name"]
    return head + [(tag, value)] + [kv for kv in items if kv[0] != "name"]


def scene_to_toml(scene: Scene) -> str:
    """The canonical TOML text of ``scene`` (what ``save_scene`` writes)."""
    parts = [HEADER, _section("[scene]", [("name", scene.name), ("description", scene.description)])]
    r = scene.robot
    parts.append(_section("[robot]", [("mount_position", r.mount_position), ("mount_yaw", r.mount_yaw)]))
    overrides = limit_overrides(r.limits)
    if overrides:
        parts.append(_section("[robot.limits]", overrides.items()))
    for o in scene.static:
        parts.append(_section("[[static]]", _named(o, "type", o.type)))
    for b in scene.movable:
        parts.append(_section("[[movable]]", _fields(b)))
    for p in scene.poses:
        parts.append(_section("[[pose]]", _fields(p)))
    parts.append(_section("[roadmap]", _fields(scene.roadmap)))
    for t in scene.tasks:
        goals = [{k: v for k, v in _fields(g) if v is not None} for g in t.goals]
        parts.append(_section("[[task]]", [("name", t.name), ("start", t.start), ("duration", t.duration), ("goals", goals)]))
    for s in scene.scenarios:
        parts.append(_section("[[scenario]]", [("name", s.name), ("task", s.task), ("description", s.description)]))
        for d in s.disturbances:
            if isinstance(d, ObstacleAdd):
                items = [("kind", d.kind), ("at_s", d.at_s), *_fields(d.box)]
            else:
                items = [("kind", d.kind), *_fields(d)]
            parts.append(_section("[[scenario.disturbance]]", items))
    return "\n".join(parts)


def _first_difference(a: Scene, b: Scene) -> str:
    for f in fields(Scene):
        if f.compare and getattr(a, f.name) != getattr(b, f.name):
            return f.name
    return "scene"


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot sync a directory; the replace itself is still atomic
    finally:
        os.close(fd)


def temp_path(target: Path) -> Path:
    """Where a writer stages a new ``target``: hidden, in the same folder, tagged with the writer's pid."""
    return target.parent / f".{target.name}.{os.getpid()}-{secrets.token_hex(6)}.tmp"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):  # another user's process (EPERM), or not a pid at all: keep its file
        return True
    return True


def remove_stale_temps(target: Path) -> int:
    """Delete the temp files of ``target`` whose writer is gone (SIGKILL, power loss); returns how many.

    A killed writer cannot clean up after itself, so each writer sweeps before it stages its own file.
    Temp files of live processes (a concurrent writer) and of other naming schemes are left alone.
    """
    prefix, removed = f".{target.name}.", 0
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return 0
    for entry in entries:
        name = entry.name
        if not (name.startswith(prefix) and name.endswith(".tmp")):
            continue
        pid, _, token = name[len(prefix):-4].partition("-")
        if not (pid.isascii() and pid.isdigit() and token) or int(pid) == os.getpid() or _alive(int(pid)):
            continue
        try:
            os.unlink(entry.path)
            removed += 1
        except OSError:
            pass
    return removed


def write_atomic(path: Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` all at once: temp file in the same folder, fsync, os.replace.

    On any failure the old file is untouched and the temp file removed; temp files of writers that were
    killed before they could remove theirs are swept first. A symlinked target keeps its link (the file
    it points to is replaced). New files get the usual 0666 & ~umask permissions; an existing file keeps
    its mode.
    """
    target = Path(os.path.realpath(path))
    directory = target.parent
    remove_stale_temps(target)
    tmp = temp_path(target)
    file = str(path)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as err:
        raise c.error(f"cannot write: {err.strerror or type(err).__name__} (creating a temporary file in {directory})", None, file) from None
    try:
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            try:
                os.fchmod(fd, os.stat(target).st_mode & 0o7777)
            except FileNotFoundError:
                pass
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException as err:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(err, OSError):
            raise c.error(f"cannot write: {err.strerror or type(err).__name__}", None, file) from None
        raise
    _fsync_dir(directory)


def save_scene(scene: Scene, path: str | Path) -> Scene:
    """Write ``scene`` to ``path`` atomically; returns the scene with ``path`` set.

    The text is validated by loading it back (mesh files included, relative to the new folder) before
    the disk is touched, so a failed save leaves any existing file byte-identical.
    """
    if not isinstance(scene, Scene):
        raise c.error(f"expected a Scene, got {c.kind_of(scene)}", None, str(path))
    path = as_path(path)
    file = str(path)
    if "\0" in file:
        raise c.error("cannot write: the path contains a NUL character", None, file)
    if path.is_dir():
        raise c.error("cannot write: it is a directory", None, file)
    text = scene_to_toml(scene)
    back = scene_from_toml(text, file=file, base_dir=path.parent)
    if back != scene:
        raise c.error("internal error: the written text would not load back equal; nothing was written", _first_difference(back, scene), file)
    write_atomic(path, text.encode("utf-8"))
    return replace(scene, path=path)
