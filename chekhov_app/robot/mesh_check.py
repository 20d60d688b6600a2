"""Contacts of a URDF arm judged on its own collision meshes (their convex hulls), not on the fitted capsules.

The reference the capsules are measured against: a configuration the meshes find free but the capsules do not
is free space the capsules cost; the reverse cannot happen for obstacle contacts (the capsules contain the
meshes) and is reported when it does. Same pairs as ``CollisionChecker``: every arm shape but the base's against
every obstacle, and self pairs of links more than one joint apart. coal on the exact shapes, one pair at a
time: a reference, not a fast path.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .description import RobotModelError, rpy_matrix


@dataclass(frozen=True)
class _Part:
    name: str  # <link>_c<k>, as the URDF's collision k of the link
    link: str
    index: int  # 0 = base, i = moved by chain joint i (the hand and fingers: 7)
    shape: Any  # coal geometry in the link frame's placement below
    placement: np.ndarray  # 4x4 in the link frame


class MeshChecker:
    """First contact of a configuration, on the URDF's collision meshes and primitives, with given obstacles."""

    def __init__(self, robot, obstacles: Iterable = (), *, margin_m: float = 0.0, base_dir: Path | None = None):
        import coal

        from ..collision.checker import coal_shape

        desc = robot.description
        if desc is None or desc.urdf is None:
            raise RobotModelError("robot.model: the mesh check needs a URDF arm")
        self._coal = coal
        self.robot = robot
        self.margin_m = float(margin_m)
        index = {name: i for i, name in enumerate(desc.link_bodies)}
        index.update({name: len(desc.link_bodies) - 1 for name in desc.hand_bodies})
        self._parts: list[_Part] = []
        for link in desc.urdf.links.values():
            if link.name not in index:
                continue
            for k, col in enumerate(link.collisions):
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = rpy_matrix(col.rpy), col.xyz
                self._parts.append(_Part(f"{link.name}_c{k}", link.name, index[link.name], _shape(coal, col), T))
        self._obstacles = [(f"obstacle_{o.name}", coal_shape(o, base_dir), _pose(o.position, getattr(o, "wxyz", (1, 0, 0, 0))))
                           for o in obstacles]

    def first_contact(self, q) -> tuple[str, str] | None:
        """(arm part, other) of the first pair in contact at ``q``, or None when every pair is apart."""
        coal = self._coal
        links = {p.link for p in self._parts}
        T = {link: self.robot.fk(q, link) for link in links}
        placed = [(p, _transform(coal, T[p.link] @ p.placement)) for p in self._parts]
        req = coal.CollisionRequest()
        req.security_margin = self.margin_m
        for p, X in placed:
            if p.index == 0:
                continue
            for name, shape, M in self._obstacles:
                if coal.collide(p.shape, X, shape, _transform(coal, M), req, coal.CollisionResult()):
                    return p.name, name
        for i, (p, X) in enumerate(placed):
            for r, Y in placed[i + 1:]:
                if abs(p.index - r.index) > 1 and coal.collide(p.shape, X, r.shape, Y, req, coal.CollisionResult()):
                    return p.name, r.name
        return None


def _shape(coal, col):
    if col.kind == "mesh":
        import trimesh

        from .capsules import mesh_vertices

        hull = trimesh.convex.convex_hull(mesh_vertices(col.mesh, col.params))
        verts, tris = coal.StdVec_Vec3s(), coal.StdVec_Triangle()
        for v in np.asarray(hull.vertices, float):
            verts.append(v)
        for f in np.asarray(hull.faces, int):
            tris.append(coal.Triangle(int(f[0]), int(f[1]), int(f[2])))
        return coal.Convex(verts, tris)
    if col.kind == "box":
        return coal.Box(*map(float, col.params))
    if col.kind == "cylinder":
        return coal.Cylinder(float(col.params[0]), float(col.params[1]))
    return coal.Sphere(float(col.params[0]))


def _pose(position, wxyz) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz)
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                 [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                 [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = position
    return T


def _transform(coal, T: np.ndarray):
    return coal.Transform3s(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))
