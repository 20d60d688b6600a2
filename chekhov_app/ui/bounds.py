"""What the page accepts from a browser, and where it may write.

Anyone who can reach the page can send any message viser understands, with any values in it (the page has no
authentication; ``chekhov serve`` binds 127.0.0.1 unless told otherwise). So every value a handler takes from
the browser is checked here before it reaches the planner: box sizes and positions, how many boxes and poses
exist, name lengths, and the folder a scene may be saved to. A refusal is a ``ChekhovError`` with one line
that names the field and the value; the UI shows it in the status line and changes nothing.
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ..errors import ChekhovError
from ..errors import one_line as escaped_line

_SHOW_MAX = 40


def one_line(text: str, max_len: int = 300) -> str:
    """``errors.one_line`` shortened to what the status line shows."""
    return escaped_line(text, max_len)


def _show(value) -> str:
    return one_line(repr(value), _SHOW_MAX)


@dataclass(frozen=True)
class InputBounds:
    """Limits on what the browser may create or move. ``workspace_*_m``: world box that box centres must stay
    in (the default is ``around`` the robot mount); sizes are full box extents."""

    box_size_m: tuple[float, float] = (0.02, 1.0)
    workspace_lo_m: tuple[float, float, float] = (-1.5, -1.5, 0.0)
    workspace_hi_m: tuple[float, float, float] = (1.5, 1.5, 2.5)
    max_boxes: int = 32
    max_poses: int = 256
    max_name_len: int = 64

    def __post_init__(self) -> None:
        lo, hi = self.box_size_m
        if not (0.0 < lo <= hi and math.isfinite(hi)):
            raise ValueError(f"box_size_m: expected 0 < lo <= hi, got {self.box_size_m!r}")
        if any(not (a < b) for a, b in zip(self.workspace_lo_m, self.workspace_hi_m)):
            raise ValueError(f"workspace: expected lo < hi per axis, got {self.workspace_lo_m!r}..{self.workspace_hi_m!r}")
        for name in ("max_boxes", "max_poses", "max_name_len"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name}: expected a count >= 0, got {v!r}")

    @classmethod
    def around(cls, mount_position: Sequence[float], reach_m: float = 1.5, **kw) -> "InputBounds":
        """Workspace = a cube of half-side ``reach_m`` about the robot mount (the WAM reaches ~1 m), z >= 0."""
        m = [float(v) for v in mount_position]
        lo = (m[0] - reach_m, m[1] - reach_m, max(m[2] - reach_m, 0.0))
        hi = (m[0] + reach_m, m[1] + reach_m, m[2] + reach_m)
        return cls(workspace_lo_m=lo, workspace_hi_m=hi, **kw)

    # ------------------------------------------------------------------ checks (raise ChekhovError)

    def check_position(self, what: str, position) -> tuple[float, float, float]:
        p = _numbers(what, "position", position, 3)
        for i, (v, lo, hi) in enumerate(zip(p, self.workspace_lo_m, self.workspace_hi_m)):
            if not lo <= v <= hi:
                raise ChekhovError(f"{what}: position[{i}] = {_show(v)} m is outside the workspace {lo:g}..{hi:g} m")
        x, y, z = p  # _numbers gave exactly 3
        return x, y, z

    def check_wxyz(self, what: str, wxyz) -> tuple[float, float, float, float]:
        q = _numbers(what, "wxyz", wxyz, 4)
        norm = math.sqrt(sum(v * v for v in q))
        if not 1e-6 < norm < 1e6:
            raise ChekhovError(f"{what}: wxyz = {_show(list(q))} is not a rotation (needs a nonzero quaternion)")
        w, x, y, z = q  # _numbers gave exactly 4
        return w, x, y, z

    def check_size(self, what: str, size) -> tuple[float, float, float]:
        s = _numbers(what, "size", size, 3)
        lo, hi = self.box_size_m
        for i, v in enumerate(s):
            if not lo <= v <= hi:
                raise ChekhovError(f"{what}: size[{i}] = {_show(v)} m is outside {lo:g}..{hi:g} m")
        sx, sy, sz = s  # _numbers gave exactly 3
        return sx, sy, sz

    def check_box_count(self, have: int) -> None:
        if have >= self.max_boxes:
            raise ChekhovError(f"add box: already {have} movable boxes (at most {self.max_boxes}); remove one first")

    def check_pose_count(self, have: int, what: str = "add pose") -> None:
        if have >= self.max_poses:
            raise ChekhovError(f"{what}: already {have} named poses (at most {self.max_poses}); delete one first")

    def check_name(self, what: str, name) -> str:
        if not isinstance(name, str):
            raise ChekhovError(f"{what}: expected text, got {type(name).__name__}")
        s = name.strip()
        if not s:
            raise ChekhovError(f"{what}: the name is empty")
        if len(s) > self.max_name_len:
            raise ChekhovError(f"{what}: name {_show(s)} is {len(s)} characters long (at most {self.max_name_len})")
        return s


def _numbers(what: str, field: str, value, n: int) -> tuple[float, ...]:
    try:
        items = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ChekhovError(f"{what}: {field} = {_show(value)} is not {n} numbers") from None
    if len(items) != n:
        raise ChekhovError(f"{what}: {field} has {len(items)} numbers, expected {n}")
    for i, v in enumerate(items):
        if not math.isfinite(v):
            raise ChekhovError(f"{what}: {field}[{i}] = {v!r} is not a finite number")
    return tuple(items)


def save_target(path, folder: Path | None, default: Path | None) -> Path:
    """Where ``save scene`` may write: a ``<name>.toml`` file directly in ``folder`` (the loaded scene's folder).

    ``path`` None means ``default``, the scene's own file: absolute, or relative to the working directory (it is
    the path the command line was given, so it is *not* joined to ``folder``). A relative ``path`` from the page
    is taken relative to ``folder``, never to the server's working directory. Symlinks and ``..`` are resolved
    before the check, so neither can lead out of the folder. Refusals are one line starting ``save: ``.
    """
    if folder is None:
        raise ChekhovError("save: the scene was not loaded from a file, so there is no scenes folder to save into")
    folder = Path(folder).resolve()
    raw = default if path is None else path
    if raw is None:
        raise ChekhovError("save: no file name given and the scene has no file yet")
    text = str(raw)
    if not text.strip() or "\x00" in text or len(text) > 4096:
        raise ChekhovError(f"save: {_show(text)} is not a file name")
    p = Path(text)
    try:
        if path is None:
            target = p.resolve()  # the scene's own file, as the process was given it
        else:
            target = (p if p.is_absolute() else folder / p).resolve()
    except (OSError, RuntimeError) as err:  # a symlink loop, a name the file system refuses
        raise ChekhovError(f"save: {_show(text)} cannot be resolved ({type(err).__name__})") from None
    if target.parent != folder or target.suffix != ".toml" or target.name.startswith("."):
        raise ChekhovError(f"save: {_show(text)} is outside the scenes folder; only <name>.toml directly in "
                           f"{one_line(str(folder), 120)} may be written")
    return target


def check_bindable(host: str) -> None:
    """Raise OSError unless ``host`` is an address of this machine (viser itself waits forever on one that is
    not: it retries 1000 ports and never reports back)."""
    infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    last: OSError | None = None
    for family, kind, proto, _, addr in infos:
        try:
            with socket.socket(family, kind, proto) as s:
                s.bind(addr)
            return
        except OSError as err:
            last = err
    raise last or OSError(f"no address for {host!r}")
