"""Writing scenes: the user's own text kept where nothing changed, a canonical layout otherwise, atomic replace.

A save over an existing scene file edits that file's text through tomlkit instead of rewriting it: the old file is
loaded as a scene too, both scenes are turned into the same plain documents (``scene_document``), and only the
values that differ are written back, into the items that hold them. A moved box changes its ``position`` line, an
added pose adds its ``[[pose]]`` lines, a renamed pose changes its ``name`` line (and the goals that name it), a
deleted pose loses its lines; comments, blank lines, order and number spellings (``0.30``) stay byte-identical.
Fields the file leaves out stay out unless their value changes, so a field added to a dataclass with a default never
shows up in files that did not write it.

A new file (or one that is not a readable scene) gets the canonical layout: one section per object, vectors on one
line, goals as inline tables. If the text of an existing file has a shape this editor does not handle, the canonical
layout is written instead and a warning says that the comments were not kept. Either way, before anything touches
the disk the text is parsed back with tomllib and validated; only a text that loads back equal to the scene is
written, through ``write_atomic``.
"""

from __future__ import annotations

import math
import os
import secrets
import warnings
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import tomlkit
from tomlkit.items import AoT, Array, Comment, InlineTable, Null, Table, Whitespace

from ..errors import SceneError
from . import _check as c
from .disturbance import ObstacleAdd
from .load import MAX_FILE_BYTES, as_path, scene_from_toml
from .model import Scene, limit_overrides

HEADER = (
    "# Chekhov scene (format: chekhov_app/scene/__init__.py). Written by save_scene;\n"
    "# hand edits and comments are welcome: a save keeps them and rewrites only what changed.\n"
)
#: Headers earlier versions wrote; a save replaces them with ``HEADER`` (they said comments would be lost).
OLD_HEADERS = (
    "# Chekhov scene (format: chekhov_app/scene/__init__.py). Written by save_scene;\n"
    "# hand edits are welcome, comments are not kept on the next save.\n",
)

#: How the top-level keys of a scene document nest: "table" = a mapping, "named" = an array of tables matched
#: by ``name``, "list" = an array of tables matched by position; the dict holds the keys of child sections.
_SCHEMA: dict[str, tuple[str, dict]] = {
    "scene": ("table", {}),
    "robot": ("table", {"limits": ("table", {})}),
    "static": ("named", {}),
    "movable": ("named", {}),
    "pose": ("named", {}),
    "roadmap": ("table", {}),
    "task": ("named", {}),
    "scenario": ("named", {"disturbance": ("list", {})}),
}


class LayoutError(ValueError):
    """The text of an existing file cannot be edited in place (the caller writes the canonical layout)."""


# ------------------------------------------------------------------------------------------ values


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _string(value: str) -> str:
    """A TOML basic string on one line: control characters, DEL, C1 and the Unicode line separators escaped."""
    out = []
    for ch in value:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ch < " " or "\x7f" <= ch <= "\x9f" or ch in "\u2028\u2029":
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _literal(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise c.error(f"{value!r} cannot be written", "value")
        return repr(value + 0.0)  # -0.0 is written as 0.0
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_literal(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__}")


def _value_text(key: str, value: Any) -> str:
    """The right-hand side of ``key = ...``: task goals one per line, everything else on one line."""
    if key == "goals" and isinstance(value, list):
        return "[\n" + "".join(f"    {_literal(g)},\n" for g in value) + "]"
    return _literal(value)


def _plain(value: Any) -> Any:
    """Tuples as lists, recursively: documents compare and print the same whatever built them."""
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


# -------------------------------------------------------------------------------------- documents


def _fields(obj: Any) -> dict[str, Any]:
    """Every init field of a dataclass in declaration order, None left out (TOML has no null)."""
    return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj) if f.init and getattr(obj, f.name) is not None}


def _named(obj: Any, tag: str, value: str) -> dict[str, Any]:
    """``name`` first, then the type/kind tag, then the remaining fields in declaration order."""
    items = _fields(obj)
    return {"name": items.pop("name"), tag: value, **items}


def _disturbance(d: Any) -> dict[str, Any]:
    if isinstance(d, ObstacleAdd):
        return {"kind": d.kind, "at_s": d.at_s, **_fields(d.box)}
    return {"kind": d.kind, **_fields(d)}


def scene_document(scene: Scene) -> dict[str, Any]:
    """``scene`` as the plain TOML document a save writes (all fields, None left out; empty sections left out).

    Both the canonical writer and the in-place editor work from this one description, so they cannot disagree
    about what a field is called or where it goes; fields come from the dataclasses, never from a list here.
    """
    r = scene.robot
    robot: dict[str, Any] = {"mount_position": _plain(r.mount_position), "mount_yaw": r.mount_yaw}
    if r.model != "wam":  # the default robot stays unwritten, so WAM saves are as before
        robot = {"model": r.model, **({"tool_frame": r.tool_frame} if r.tool_frame else {}), **robot}
    elif r.tool_frame:
        robot["tool_frame"] = r.tool_frame
    overrides = limit_overrides(r.limits, r.hardware_limits, r.unknown_limits)
    if overrides:
        robot["limits"] = _plain(overrides)
    doc: dict[str, Any] = {"scene": {"name": scene.name, "description": scene.description}, "robot": robot}
    arrays = {
        "static": [_named(o, "type", o.type) for o in scene.static],
        "movable": [_fields(b) for b in scene.movable],
        "pose": [_fields(p) for p in scene.poses],
    }
    doc.update({k: v for k, v in arrays.items() if v})
    doc["roadmap"] = _fields(scene.roadmap)
    if scene.roadmap.speed == 1.0:  # the default stays unwritten, so saves of scenes without it are as before
        del doc["roadmap"]["speed"]
    tasks = []
    for t in scene.tasks:
        task: dict[str, Any] = {"name": t.name, "start": t.start}
        if t.duration is not None:
            task["duration"] = _plain(t.duration)
        task["goals"] = [_fields(g) for g in t.goals]
        tasks.append(task)
    if tasks:
        doc["task"] = tasks
    scenarios = []
    for s in scene.scenarios:
        entry: dict[str, Any] = {"name": s.name, "task": s.task, "description": s.description}
        if s.disturbances:
            entry["disturbance"] = [_disturbance(d) for d in s.disturbances]
        scenarios.append(entry)
    if scenarios:
        doc["scenario"] = scenarios
    return doc


def _section_text(header: str, table: dict, schema: dict) -> list[str]:
    """Canonical text of one section and its child sections, one string per section."""
    lines = [header]
    lines += [f"{k} = {_value_text(k, v)}" for k, v in table.items() if k not in schema]
    parts = ["\n".join(lines) + "\n"]
    name = header.strip("[]")
    for key, (kind, sub) in schema.items():
        value = table.get(key)
        if value is None:
            continue
        if kind == "table":
            parts += _section_text(f"[{name}.{key}]", value, sub)
        else:
            for entry in value:
                parts += _section_text(f"[[{name}.{key}]]", entry, sub)
    return parts


def _render(doc: dict) -> str:
    """Canonical text of a document (or of a part of one), sections separated by one blank line."""
    parts = []
    for key, value in doc.items():
        kind, sub = _SCHEMA[key]
        if kind == "table":
            parts += _section_text(f"[{key}]", value, sub)
        else:
            for entry in value:
                parts += _section_text(f"[[{key}]]", entry, sub)
    return "\n".join(parts)


def scene_to_toml(scene: Scene) -> str:
    """The canonical TOML text of ``scene`` (what ``save_scene`` writes to a new file)."""
    return HEADER + "\n" + _render(scene_document(scene))


# ------------------------------------------------------------------ editing an existing text in place
# tomlkit keeps the comment lines in front of a section header at the end of the table *before* it (its "tail").
# Deleting or inserting a table therefore moves tails along, so that a comment stays in front of the header it
# was in front of; everything else is left exactly as tomlkit parsed it.


def _live(body: list) -> list[int]:
    return [i for i, (_, item) in enumerate(body) if not isinstance(item, Null)]


def _end(item: Any) -> Table:
    """The table whose body is rendered last within ``item`` (a Table or AoT): where its trailing lines live."""
    while True:
        if isinstance(item, AoT):
            if not len(item):
                raise LayoutError("an empty array of tables")
            item = item[-1]
            continue
        if not isinstance(item, Table):
            raise LayoutError(f"expected a table, found {type(item).__name__}")
        body = item.value.body
        live = _live(body)
        if live and isinstance(body[live[-1]][1], (Table, AoT)):
            item = body[live[-1]][1]
            continue
        return item


def _trailing(table: Table) -> tuple[int, int]:
    """Indices into ``table``'s body: where its trailing run of blank and comment lines starts, and where the
    comment part of that run (the tail: lines in front of the next header) starts."""
    body = table.value.body
    start = len(body)
    while start > 0 and body[start - 1][0] is None and isinstance(body[start - 1][1], (Whitespace, Comment, Null)):
        start -= 1
    tail = start
    while tail < len(body) and not isinstance(body[tail][1], Comment):
        tail += 1
    return start, tail


def _take_tail(table: Table) -> tuple[list[str], list[tuple]]:
    """Remove and return the tail of ``table`` (and the blank lines before it, as text, left in place)."""
    body = table.value.body
    start, tail = _trailing(table)
    gap = [item.as_string() for _, item in body[start:tail] if isinstance(item, Whitespace)]
    taken = body[tail:]
    del body[tail:]  # only unkeyed items: the key index of the container is untouched
    return gap, taken


def _give(table: Table, items: list[tuple]) -> None:
    for key, item in items:
        table.value.append(key, item)


def _ensure_gap(table: Table) -> None:
    """A blank line at the end of ``table`` (so a header that follows is set off the way the canonical layout is)."""
    body = table.value.body
    live = _live(body)
    if live and isinstance(body[live[-1]][1], Whitespace):
        return
    if live:
        last = body[live[-1]][1]
        if isinstance(last, (Table, AoT)):  # the table ends in a child section: the gap goes at that section's end
            _ensure_gap(_end(last))
            return
        if isinstance(last, Comment):
            if not last.trivia.trail.endswith("\n"):
                last.trivia.trail += "\n"
        elif "\n" not in last.trivia.trail:  # the file's last line has no line break
            last.trivia.trail += "\n"
    table.value.append(None, Whitespace("\n"))


def _parse_tables(key: str, entries: list[dict], schema: dict, prefix: str = "") -> list[Table]:
    """New tables in canonical layout, parsed by tomlkit so they can join the edited document."""
    header = f"{prefix}{key}"
    text = "\n".join(part for e in entries for part in _section_text(f"[[{header}]]", e, schema))
    doc = tomlkit.parse(text)
    node: Any = doc
    for part in header.split("."):
        node = node[part]
        if isinstance(node, AoT) and part != key:
            node = node[-1]
    return list(node)


def _parse_table(key: str, table: dict, schema: dict, prefix: str) -> Table:
    doc = tomlkit.parse("\n".join(_section_text(f"[{prefix}{key}]", table, schema)))
    node: Any = doc
    for part in f"{prefix}{key}".split("."):
        node = node[part]
    return node


def _insert(aot: AoT, index: int, table: Table) -> None:
    """Put ``table`` at ``index`` of ``aot``; the comments in front of the next header stay in front of it."""
    n = len(aot)
    if index > 0:
        before = _end(aot[index - 1])
        gap, tail = _take_tail(before)
        had_gap = bool(gap)
        if not gap:
            _ensure_gap(before)
            gap = ["\n"]
        after = _end(table)
        if had_gap or tail or index < n:
            for text in gap:
                after.value.append(None, Whitespace(text))
        _give(after, tail)
    elif n:
        after = _end(table)
        after.value.append(None, Whitespace("\n"))
    following = aot[index] if index < n else None
    kept = following.trivia.indent if following is not None else ""  # only read back when following exists
    aot.insert(index, table)  # tomlkit may add cosmetic blank lines around the new table: undo them
    table.trivia.indent = ""
    if following is not None:
        following.trivia.indent = kept


def _previous_end(parent: Any, item: Any, *, going: bool) -> Table:
    """The table rendered just before ``item`` (a child of ``parent``), for a tail that must move there.
    ``going``: the whole of ``item`` is about to be removed (then the end of ``parent`` itself may do)."""
    body = parent.body if not isinstance(parent, Table) else parent.value.body
    idx = next(i for i, (_, v) in enumerate(body) if v is item)
    for j in range(idx - 1, -1, -1):
        k, v = body[j]
        if isinstance(v, Null):
            continue
        if isinstance(v, (Table, AoT)):
            return _end(v)
        break
    if going and isinstance(parent, Table) and all(isinstance(v, Null) for _, v in body[idx + 1:]):
        return parent
    raise LayoutError("comments in front of a section that has no section before it")


def _delete(parent: Any, key: str, aot: AoT, index: int) -> None:
    """Remove table ``index`` of ``aot`` (child ``key`` of ``parent``), keeping the comments that were in front
    of the header after it."""
    table = aot[index]
    _, tail = _take_tail(_end(table))
    if tail:
        if index > 0:
            target = _end(aot[index - 1])
        else:
            target = _previous_end(parent, aot, going=len(aot) == 1)
        start, tail_start = _trailing(target)
        if tail_start < len(target.value.body):  # it has comments of its own: keep a blank line between
            target.value.append(None, Whitespace("\n"))
        elif start == len(target.value.body):
            _ensure_gap(target)
    del aot[index]
    if not len(aot):
        _remove(parent, key)
    if tail:
        _give(target, tail)


def _remove(container: Any, key: str) -> None:
    del container[key]


def _add_child(parent: Any, key: str, item: Any) -> None:
    """Add a new section (Table or AoT) ``key`` at the end of ``parent`` (the document or a table)."""
    body = parent.value.body if isinstance(parent, Table) else parent.body
    live = _live(body)
    if isinstance(parent, Table):
        before = _end(parent)
        gap, tail = _take_tail(before)
        had_gap = bool(gap)
        if not gap and _live(before.value.body):
            _ensure_gap(before)
        parent.append(key, item)
        after = _end(item)
        if had_gap or tail:
            for text in gap or ["\n"]:
                after.value.append(None, Whitespace(text))
            _give(after, tail)
        return
    if live and isinstance(body[live[-1]][1], (Table, AoT)):
        _ensure_gap(_end(body[live[-1]][1]))
    elif live and not isinstance(body[live[-1]][1], Whitespace):
        parent.append(None, Whitespace("\n"))
    parent.append(key, item)
    first = item if isinstance(item, Table) else item[0]
    first.trivia.indent = ""


def _raw_text(item: Any) -> str:
    try:
        return item.as_string()
    except Exception:  # noqa: BLE001 -- only used to keep a comment's column
        return ""


def _set_value(container: Any, key: str, old: Any, new: Any) -> None:
    """Give ``container[key]`` the value ``new`` (was ``old``), rewriting as little of its text as possible."""
    item = container[key]
    if isinstance(item, Array) and isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for i, (a, b) in enumerate(zip(old, new)):
            if a == b:
                continue
            element = item[i]
            if isinstance(a, dict) and isinstance(b, dict) and isinstance(element, (InlineTable, Table)):
                _patch_mapping(element, a, b, {})
            else:
                item[i] = tomlkit.value(_literal(b))
        return
    if isinstance(item, (InlineTable, Table)) and isinstance(old, dict) and isinstance(new, dict):
        _patch_mapping(item, old, new, {})
        return
    value = tomlkit.value(_value_text(key, new))
    trivia = getattr(item, "trivia", None)
    if trivia is not None and trivia.comment and trivia.comment_ws.strip(" ") == "" and trivia.comment_ws:
        width = len(trivia.comment_ws) + len(_raw_text(item)) - len(value.as_string())
        value.trivia.comment_ws = " " * max(1, width)  # the comment keeps its column where it can
    container[key] = value


def _insert_key(container: Any, key: str, value: Any) -> None:
    """Add ``key = value`` after the last value line of ``container`` (before its tail and child sections)."""
    new = tomlkit.value(_value_text(key, value))
    if isinstance(container, InlineTable):
        container[key] = new
        return
    inner = container.value if isinstance(container, Table) else container
    body = inner.body
    keyed = [i for i, (k, v) in enumerate(body) if k is not None and not isinstance(v, (Table, AoT, Null))]
    if not keyed:
        raise LayoutError(f"a section without values gets a new key {key!r}")
    at = keyed[-1] + 1
    if at >= len(body):
        inner.append(key, new)
    else:
        inner._insert_at(at, key, new)  # tomlkit's own insertion, at the place a person would type the line


def _patch_mapping(container: Any, old: dict, new: dict, schema: dict, path: str = "") -> None:
    """Make ``container`` (a tomlkit table or the document; ``path`` its dotted name) say ``new`` where it said
    ``old``; keys whose value did not change keep their text, whether the file wrote them or not."""
    for key in old:
        if key not in new and key in container:
            kind = schema.get(key, (None,))[0]
            if kind in ("named", "list"):
                aot = container[key]
                for i in range(len(aot) - 1, -1, -1):
                    _delete(container, key, aot, i)
            elif isinstance(container[key], Table):
                _delete_table(container, key)
            else:
                _remove(container, key)
    for key, value in new.items():
        before = old.get(key)
        if before == value:
            continue
        if key in schema:
            kind, sub = schema[key]
            prefix = f"{path}." if path else ""
            if key not in container:
                if kind == "table":
                    _add_child(container, key, _parse_table(key, _changed(before, value), sub, prefix))
                else:
                    tables = _parse_tables(key, value, sub, prefix)
                    aot = AoT(tables, name=key)
                    _add_child(container, key, aot)
                continue
            item = container[key]
            if kind == "table":
                if not isinstance(item, (Table, InlineTable)):
                    raise LayoutError(f"{key} is not a table")
                _patch_mapping(item, before or {}, value, sub, prefix + key)
            else:
                if not isinstance(item, AoT):
                    raise LayoutError(f"{key} is not written as [[{key}]] sections")
                _patch_array(container, key, item, before or [], value, sub, prefix, named=kind == "named")
        elif key in container:
            _set_value(container, key, before, value)
        else:
            _insert_key(container, key, value)


def _changed(old: dict | None, new: dict) -> dict:
    """The keys of a new section whose value differs from what the file meant by leaving it out."""
    if old is None:
        return new
    return {k: v for k, v in new.items() if old.get(k) != v}


def _delete_table(container: Any, key: str) -> None:
    table = container[key]
    _, tail = _take_tail(_end(table))
    if tail:
        target = _previous_end(container, table, going=True)
    _remove(container, key)
    if tail:
        _ensure_gap(target)
        _give(target, tail)


def _without_name(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "name"}


def _patch_array(parent: Any, key: str, aot: AoT, old: list, new: list, schema: dict, prefix: str, *,
                 named: bool) -> None:
    """Edit the ``[[key]]`` tables of ``aot`` from ``old`` to ``new``: matched tables are patched in place, the
    others deleted or inserted where they belong. Named tables match by name, then (a rename) by equal content."""
    if len(aot) != len(old):
        raise LayoutError(f"[[{key}]] sections do not match the loaded scene")
    pairs: dict[int, int] = {}
    if named:
        where = {d["name"]: i for i, d in enumerate(old)}
        pairs = {j: where[d["name"]] for j, d in enumerate(new) if d["name"] in where}
        used = set(pairs.values())
        for j, d in enumerate(new):
            if j in pairs:
                continue
            for i, o in enumerate(old):
                if i not in used and _without_name(o) == _without_name(d):
                    pairs[j] = i
                    used.add(i)
                    break
    else:
        pairs = {j: j for j in range(min(len(old), len(new)))}
    order = [pairs[j] for j in sorted(pairs)]
    if order != sorted(order):
        raise LayoutError(f"[[{key}]] sections were reordered")
    tables = list(aot)
    for j, i in pairs.items():
        _patch_mapping(tables[i], old[i], new[j], schema, prefix + key)
    for i in sorted(set(range(len(old))) - set(pairs.values()), reverse=True):
        _delete(parent, key, aot, i)
    if not (set(range(len(new))) - set(pairs)):
        return
    if key not in parent:  # every old table went: the new ones form a fresh array
        fresh = [j for j in range(len(new)) if j not in pairs]
        _add_child(parent, key, AoT(_parse_tables(key, [new[j] for j in fresh], schema, prefix), name=key))
        return
    aot = parent[key]
    for j in range(len(new)):
        if j in pairs:
            continue
        table = _parse_tables(key, [new[j]], schema, prefix)[0]
        _insert(aot, j, table)


def edit_toml(text: str, scene: Scene, *, file: str = "<string>") -> str:
    """``text`` (a scene file) edited to say ``scene``, touching only the lines of what differs.

    Raises LayoutError when ``text`` is not a scene, or when the edit would not load back equal to ``scene``.
    """
    try:
        old = scene_from_toml(text, file=file)
    except SceneError as err:
        raise LayoutError(f"the file is not a valid scene ({err})") from None
    try:
        doc = tomlkit.parse(text)
    except Exception as err:  # noqa: BLE001 -- tomlkit is stricter than tomllib in places
        raise LayoutError(f"tomlkit cannot read it ({type(err).__name__}: {err})") from None
    before, after = scene_document(old), scene_document(scene)
    _patch_mapping(doc, before, after, _SCHEMA)
    out = doc.as_string()
    for header in OLD_HEADERS:
        if out.startswith(header):
            out = HEADER + out[len(header):]
    try:
        back = scene_from_toml(out, file=file)
    except SceneError as err:
        raise LayoutError(f"the edited text does not load ({err})") from None
    if back != scene:
        raise LayoutError(f"the edited text does not load back equal ({_first_difference(back, scene)})")
    return out


# ------------------------------------------------------------------------------------------ writing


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


def _existing_text(path: Path) -> str | None:
    """The text of the file a save replaces; None when there is none. LayoutError when there is one but it cannot
    be read as a scene text (unreadable, too large, not UTF-8): it is replaced, but nothing of it can be kept."""
    if not path.exists():
        return None
    if not path.is_file():
        raise LayoutError("it is not a regular file")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise LayoutError(f"cannot read it: {err.strerror or type(err).__name__}") from None
    if len(data) > MAX_FILE_BYTES:
        raise LayoutError("it is too large to be a scene")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise LayoutError("it is not UTF-8 text") from None
    return text[1:] if text.startswith("\ufeff") else text


def scene_text(scene: Scene, original: str | None, *, file: str = "<string>") -> str:
    """What a save of ``scene`` writes over a file holding ``original`` (None: a new file): ``original`` edited in
    place, or the canonical layout when there is none or it cannot be edited (with a warning: comments are lost)."""
    if original is None or not original.strip():
        return scene_to_toml(scene)
    try:
        return edit_toml(original, scene, file=file)
    except LayoutError as err:
        _layout_lost(file, str(err))
    except Exception as err:  # noqa: BLE001 -- a failure to keep the layout must never stop a save
        _layout_lost(file, f"internal error: {type(err).__name__}: {err}")
    return scene_to_toml(scene)


def _layout_lost(file: str, why: str) -> None:
    warnings.warn(f"{c.one_line(file)}: comments and layout not kept, wrote the canonical layout ({c.one_line(why)})",
                  RuntimeWarning, stacklevel=3)


def _same_file(a: Path | None, b: Path) -> bool:
    if a is None:
        return False
    try:
        return os.path.realpath(a) == os.path.realpath(b)
    except (OSError, ValueError):
        return False


def save_scene(scene: Scene, path: str | Path, *, keep_layout: bool | None = None) -> Scene:
    """Write ``scene`` to ``path`` atomically; returns the scene with ``path`` set.

    ``keep_layout``: edit the file already at ``path`` in place, so its comments and layout survive and only the
    lines of what changed are rewritten (True), or write the canonical layout (False). None (the default) keeps the
    layout when ``path`` is the scene's own file (``scene.path``, links resolved): a scene written over some other
    scene's file does not inherit that file's comments. A file that cannot be edited in place gets the canonical
    layout and a RuntimeWarning. The text is validated by loading it back (mesh files included, relative to the
    new folder) before the disk is touched, so a failed save leaves any existing file byte-identical.
    """
    if not isinstance(scene, Scene):
        raise c.error(f"expected a Scene, got {c.kind_of(scene)}", None, str(path))
    path = as_path(path)
    file = str(path)
    if "\0" in file:
        raise c.error("cannot write: the path contains a NUL character", None, file)
    if path.is_dir():
        raise c.error("cannot write: it is a directory", None, file)
    if keep_layout not in (None, True, False):
        raise c.error(f"expected True, False or None, got {c.kind_of(keep_layout)}", "keep_layout", file)
    original = None
    if keep_layout or (keep_layout is None and _same_file(scene.path, path)):
        try:
            original = _existing_text(path)
        except LayoutError as err:
            _layout_lost(file, str(err))
    text = scene_text(scene, original, file=file)
    back = scene_from_toml(text, file=file, base_dir=path.parent)
    if back != scene:
        raise c.error("internal error: the written text would not load back equal; nothing was written", _first_difference(back, scene), file)
    write_atomic(path, text.encode("utf-8"))
    return replace(scene, path=path)
