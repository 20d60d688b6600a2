"""Triangle meshes for the browser view, built from the same geometry the checker and MuJoCo use.

The arm is drawn from its MuJoCo model (one mesh per body, the body's geoms merged in the body frame), so
what the user sees is exactly what collides; scene obstacles come from the Scene value objects. Every
shape goes through one ``add_mesh_simple`` path in the views, which keeps axis conventions in one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import trimesh

#: Tessellation: enough to look round in a 1280 px view, small enough to send each client in a few kB.
SECTIONS = 20


def _quat_matrix(wxyz) -> np.ndarray:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(wxyz, float))
    return m.reshape(3, 3)


def _posed(mesh: trimesh.Trimesh, position, wxyz) -> trimesh.Trimesh:
    T = np.eye(4)
    T[:3, :3] = _quat_matrix(wxyz)
    T[:3, 3] = position
    out = mesh.copy()
    out.apply_transform(T)
    return out


def primitive_mesh(kind: str, size) -> trimesh.Trimesh:
    """Mesh of a MuJoCo-convention primitive centred at the origin, axis z.

    ``size`` is MuJoCo's: box half-extents; sphere (r,); capsule and cylinder (r, half-length).
    """
    s = np.asarray(size, float)
    if kind == "box":
        return trimesh.creation.box(extents=2.0 * s[:3])
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=float(s[0]))
    if kind == "capsule":
        return trimesh.creation.capsule(height=2.0 * float(s[1]), radius=float(s[0]), count=[SECTIONS, SECTIONS])
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=float(s[0]), height=2.0 * float(s[1]), sections=SECTIONS)
    raise ValueError(f"kind: unsupported primitive {kind!r}")


_GEOM_KIND = {
    mujoco.mjtGeom.mjGEOM_BOX: "box",
    mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
    mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
    mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
}


def geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """Geom ``g`` in its body's frame, or None for geoms we do not draw (planes)."""
    gtype = mujoco.mjtGeom(int(model.geom_type[g]))
    if gtype == mujoco.mjtGeom.mjGEOM_MESH:
        mid = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        f0, nf = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
        # MuJoCo stores mesh vertices re-centred in the mesh frame; geom_pos/quat put that frame in the body.
        mesh = trimesh.Trimesh(model.mesh_vert[v0:v0 + nv].copy(), model.mesh_face[f0:f0 + nf].copy(), process=False)
    elif gtype in _GEOM_KIND:
        mesh = primitive_mesh(_GEOM_KIND[gtype], model.geom_size[g])
    else:
        return None
    return _posed(mesh, model.geom_pos[g], model.geom_quat[g])


@dataclass(frozen=True)
class BodyMesh:
    """The drawn shape of one MuJoCo body, in the body frame; ``rgb`` 0..255 from its first geom."""

    body_id: int
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgb: tuple[int, int, int]


def body_meshes(model: mujoco.MjModel, *, include_world: bool = False, include_mocap: bool = False) -> list[BodyMesh]:
    """One merged mesh per body that has drawable geoms (by default the robot's moving and base bodies)."""
    by_body: dict[int, list[int]] = {}
    for g in range(model.ngeom):
        by_body.setdefault(int(model.geom_bodyid[g]), []).append(g)
    out = []
    for b in sorted(by_body):
        if b == 0 and not include_world:
            continue
        if int(model.body_mocapid[b]) >= 0 and not include_mocap:
            continue
        parts = [m for m in (geom_mesh(model, g) for g in by_body[b]) if m is not None]
        if not parts:
            continue
        merged = trimesh.util.concatenate(parts)
        # concatenate is typed as returning any Geometry; Trimesh parts always merge into one Trimesh
        assert isinstance(merged, trimesh.Trimesh)
        r, g, b_ = (int(round(255 * x)) for x in model.geom_rgba[by_body[b][0]][:3])
        out.append(BodyMesh(b, model.body(b).name, np.asarray(merged.vertices, np.float32),
                            np.asarray(merged.faces, np.uint32), (r, g, b_)))
    return out


def obstacle_mesh(obstacle, base_dir: Path | None = None) -> trimesh.Trimesh:
    """A Scene obstacle (Box / Sphere / Cylinder / Mesh value object) in its own frame (not posed)."""
    kind = obstacle.type
    if kind == "box":
        return primitive_mesh("box", np.asarray(obstacle.size, float) / 2.0)
    if kind == "sphere":
        return primitive_mesh("sphere", (obstacle.radius,))
    if kind == "cylinder":
        return primitive_mesh("cylinder", (obstacle.radius, obstacle.length / 2.0))
    if kind == "mesh":
        from ..scene.mesh import read_mesh

        return read_mesh(base_dir or Path("."), obstacle)
    raise ValueError(f"obstacle: unknown type {kind!r}")


def unit_sphere() -> trimesh.Trimesh:
    """Instanced glyph for tube cross-sections (scaled per instance)."""
    return trimesh.creation.icosphere(subdivisions=1, radius=1.0)
