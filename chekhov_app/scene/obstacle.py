"""Obstacle value objects: box, sphere, cylinder (local z axis) and triangle mesh.

Positions are world-frame metres of the shape's centre (mesh: of its file's origin); ``wxyz`` is a unit
quaternion, normalised on construction. Every extent is bounded by ``MAX_SIZE_M`` (5 m) so a typo such
as a size in millimetres is caught instead of swallowing the whole workspace.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import PurePosixPath, PureWindowsPath
from typing import Any, ClassVar, Union

import numpy as np

from . import _check as c

IDENTITY_WXYZ = (1.0, 0.0, 0.0, 0.0)
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off")
MAX_MESH_PATH_LEN = 255


def _set(obj: object, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def _extent(value: Any, field: str) -> float:
    return c.number(value, field, lo=0.0, hi=c.MAX_SIZE_M, lo_open=True)


class _Posed:
    position: tuple[float, float, float]

    @property
    def wxyz(self) -> tuple[float, float, float, float]:
        """Orientation (w, x, y, z): a field of each shape that has one; a sphere is unrotated."""
        return IDENTITY_WXYZ

    def transform(self) -> np.ndarray:
        """World-from-shape 4x4 homogeneous transform."""
        return c.transform(self.position, self.wxyz)


@dataclass(frozen=True)
class Box(_Posed):
    """An axis-aligned (in its own frame) box; ``size`` is the full extent along x, y, z in metres."""

    type: ClassVar[str] = "box"
    name: str
    size: tuple[float, float, float]
    position: tuple[float, float, float]
    wxyz: tuple[float, float, float, float] = IDENTITY_WXYZ

    def __post_init__(self) -> None:
        _set(self, "name", c.name(self.name, "name"))
        _set(self, "size", c.vector(self.size, "size", 3, lo=0.0, hi=c.MAX_SIZE_M, lo_open=True))
        _set(self, "position", c.position(self.position, "position"))
        _set(self, "wxyz", c.quaternion(self.wxyz, "wxyz"))


@dataclass(frozen=True)
class Sphere(_Posed):
    type: ClassVar[str] = "sphere"
    name: str
    radius: float
    position: tuple[float, float, float]

    def __post_init__(self) -> None:
        _set(self, "name", c.name(self.name, "name"))
        _set(self, "radius", _extent(self.radius, "radius"))
        _set(self, "position", c.position(self.position, "position"))


@dataclass(frozen=True)
class Cylinder(_Posed):
    """A solid cylinder of ``length`` along its local z axis, centred on ``position``."""

    type: ClassVar[str] = "cylinder"
    name: str
    radius: float
    length: float
    position: tuple[float, float, float]
    wxyz: tuple[float, float, float, float] = IDENTITY_WXYZ

    def __post_init__(self) -> None:
        _set(self, "name", c.name(self.name, "name"))
        _set(self, "radius", _extent(self.radius, "radius"))
        _set(self, "length", _extent(self.length, "length"))
        _set(self, "position", c.position(self.position, "position"))
        _set(self, "wxyz", c.quaternion(self.wxyz, "wxyz"))


def check_mesh_file(value: Any, field: str) -> str:
    """Lexical checks of a mesh path: relative, forward slashes, no '..', a known suffix.

    Whether it exists and stays inside the scene folder after symlinks is checked by the loader,
    which knows the folder.
    """
    s = c.text(value, field, max_len=MAX_MESH_PATH_LEN)
    if not s or c.CTRL_RE.search(s) or "\\" in s:
        c.fail(field, f"{c.show(s)} is not a usable relative path (use forward slashes, no control characters)")
    posix, win = PurePosixPath(s), PureWindowsPath(s)
    if posix.is_absolute() or win.is_absolute() or win.drive:
        c.fail(field, f"{c.show(s)} is absolute; mesh files must be given relative to the scene file's folder")
    if ".." in posix.parts:
        c.fail(field, f"{c.show(s)} leaves the scene file's folder ('..' is not allowed)")
    if posix.suffix.lower() not in MESH_SUFFIXES:
        c.fail(field, f"{c.show(s)} has an unsupported suffix (use one of {', '.join(MESH_SUFFIXES)})")
    return s


@dataclass(frozen=True)
class Mesh(_Posed):
    """A triangle mesh read from ``file`` (relative to the scene file's folder), scaled uniformly."""

    type: ClassVar[str] = "mesh"
    name: str
    file: str
    position: tuple[float, float, float]
    wxyz: tuple[float, float, float, float] = IDENTITY_WXYZ
    scale: float = 1.0

    def __post_init__(self) -> None:
        _set(self, "name", c.name(self.name, "name"))
        _set(self, "file", check_mesh_file(self.file, "file"))
        _set(self, "position", c.position(self.position, "position"))
        _set(self, "wxyz", c.quaternion(self.wxyz, "wxyz"))
        _set(self, "scale", c.number(self.scale, "scale", lo=1e-4, hi=100.0))


Obstacle = Union[Box, Sphere, Cylinder, Mesh]
OBSTACLE_TYPES: dict[str, type] = {cls.type: cls for cls in (Box, Sphere, Cylinder, Mesh)}
