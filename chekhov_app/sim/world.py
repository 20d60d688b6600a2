"""Build the MuJoCo world (robot + static scene + movable boxes) from the same objects the checker uses.

The robot's MJCF stays the single source of truth; the scene's static obstacles become world geoms and its
movable boxes mocap bodies, so MuJoCo's contacts can judge our coal checks on exactly the same geometry.
Obstacle geoms use contype=2 / conaffinity=1 (the arm uses 1 / 2): the arm touches obstacles, never itself.
Mesh obstacles are collided as their convex hull, as MuJoCo does; the checker does the same.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import mujoco
import numpy as np

FLOOR_NAME = "floor"
OBSTACLE_RGBA = (0.55, 0.45, 0.35, 1.0)
MOVABLE_RGBA = (0.85, 0.25, 0.2, 0.9)


def mocap_body_name(box_name: str) -> str:
    return f"movable_{box_name}"


def _add_obstacle_geom(spec: mujoco.MjSpec, parent, obstacle, base_dir: Path | None, margin_m: float, rgba) -> None:
    kind = obstacle.type
    common = dict(name=f"obstacle_{obstacle.name}", contype=2, conaffinity=1, rgba=list(rgba), margin=margin_m)
    pos = list(obstacle.position)
    quat = list(obstacle.wxyz)
    if kind == "box":
        parent.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2 for s in obstacle.size], pos=pos, quat=quat, **common)
    elif kind == "sphere":
        parent.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[obstacle.radius, 0, 0], pos=pos, **common)
    elif kind == "cylinder":
        parent.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[obstacle.radius, obstacle.length / 2, 0], pos=pos, quat=quat, **common)
    elif kind == "mesh":
        from ..scene.mesh import read_mesh

        tm = read_mesh(base_dir or Path("."), obstacle)
        hull = tm.convex_hull
        mesh_name = f"mesh_{obstacle.name}"
        spec.add_mesh(name=mesh_name, uservert=np.asarray(hull.vertices, float).ravel().tolist(),
                      userface=np.asarray(hull.faces, int).ravel().tolist())
        parent.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name, pos=pos, quat=quat, **common)
    else:  # pragma: no cover - the scene validates types
        raise ValueError(f"unknown obstacle type {kind!r}")


def build_world_spec(robot, static: Iterable = (), movable: Sequence = (), *, base_dir: Path | None = None,
                     margin_m: float = 0.0, floor: bool = True) -> mujoco.MjSpec:
    """MjSpec of the robot plus obstacles. ``margin_m`` sets the contact margin of obstacle geoms."""
    spec = robot.mjspec()
    world = spec.worldbody
    if floor:
        world.add_geom(name=FLOOR_NAME, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1], contype=2, conaffinity=1,
                       rgba=[0.9, 0.9, 0.9, 1], margin=margin_m)
    for ob in static:
        _add_obstacle_geom(spec, world, ob, base_dir, margin_m, OBSTACLE_RGBA)
    for box in movable:
        body = world.add_body(name=mocap_body_name(box.name), mocap=True, pos=list(box.position), quat=list(box.wxyz))
        body.add_geom(name=f"obstacle_{box.name}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2 for s in box.size],
                      contype=2, conaffinity=1, rgba=list(MOVABLE_RGBA), margin=margin_m)
    return spec


def build_world(robot, scene=None, movable: Sequence | None = None, *, margin_m: float = 0.0) -> mujoco.MjModel:
    """Compiled MjModel of robot, the scene's static obstacles and ``movable`` (default: the scene's boxes)."""
    static = scene.static if scene is not None else ()
    if movable is None:
        movable = scene.movable if scene is not None else ()
    base_dir = scene.path.parent if scene is not None and scene.path is not None else None
    return build_world_spec(robot, static, movable, base_dir=base_dir, margin_m=margin_m).compile()
