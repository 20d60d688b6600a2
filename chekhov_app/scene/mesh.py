"""Mesh obstacles on disk: confinement to the scene folder and safe reading via trimesh.

The file is read as bytes and parsed from memory, so a mesh format that references other files
(OBJ materials and the like) can never make trimesh open anything outside the scene folder.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import _check as c
from .obstacle import Mesh

if TYPE_CHECKING:
    import trimesh

MAX_MESH_BYTES = 32 * 1024 * 1024
MAX_MESH_FACES = 200_000


def mesh_file(base_dir: Path, mesh: Mesh) -> Path:
    """The mesh's file, resolved (symlinks followed), after checking it stays inside ``base_dir``."""
    root = Path(base_dir).resolve()
    target = (root / mesh.file).resolve()
    if target != root and root not in target.parents:
        c.fail("file", f"{c.show(mesh.file)} resolves outside the scene file's folder")
    if not target.is_file():
        c.fail("file", f"{c.show(mesh.file)} is not a readable file next to the scene")
    return target


def read_mesh(base_dir: Path, mesh: Mesh) -> "trimesh.Trimesh":
    """The mesh as a trimesh, scaled by ``mesh.scale`` (in the obstacle's own frame, not posed)."""
    path = mesh_file(base_dir, mesh)
    import trimesh

    try:
        size = path.stat().st_size
        if size > MAX_MESH_BYTES:
            c.fail("file", f"{c.show(mesh.file)} is {size} bytes, more than the limit of {MAX_MESH_BYTES}")
        data = path.read_bytes()
    except OSError as err:
        c.fail("file", f"{c.show(mesh.file)} cannot be read ({err.strerror or type(err).__name__})")
    try:
        tm = trimesh.load(io.BytesIO(data), file_type=path.suffix.lower().lstrip("."), force="mesh", process=False)
    except Exception as err:  # trimesh raises many types for corrupt files; all mean "unreadable"
        c.fail("file", f"{c.show(mesh.file)} is not a readable mesh ({type(err).__name__}: {c.show(str(err))})")
    if not isinstance(tm, trimesh.Trimesh) or len(tm.faces) == 0:
        c.fail("file", f"{c.show(mesh.file)} holds no triangles")
    if len(tm.faces) > MAX_MESH_FACES:
        c.fail("file", f"{c.show(mesh.file)} has {len(tm.faces)} faces, more than the limit of {MAX_MESH_FACES}")
    if not np.all(np.isfinite(tm.vertices)):
        c.fail("file", f"{c.show(mesh.file)} has non-finite vertex coordinates")
    tm.apply_scale(mesh.scale)
    extent = float(np.max(tm.extents))
    if extent > c.MAX_SIZE_M:
        c.fail("scale", f"{mesh.scale:g} makes {c.show(mesh.file)} {extent:g} m across, more than {c.MAX_SIZE_M:g} m")
    return tm
