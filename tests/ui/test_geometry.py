"""The drawn arm and obstacles are the collision geometry: checked against MuJoCo's own geom poses and
pinocchio's kinematics, which the view code does not use."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh

from chekhov_app.robot import load_robot
from chekhov_app.scene import Box, Cylinder, Sphere, load_scene
from chekhov_app.sim.world import build_world
from chekhov_app.ui.geometry import body_meshes, obstacle_mesh, primitive_mesh


@pytest.fixture(scope="module")
def robot():
    return load_robot(load_scene("scenes/wam_table.toml", resolve=False))


def _world(vertices, pos, wxyz):
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(wxyz, float))
    return vertices @ R.reshape(3, 3).T + pos


def _segment_distance(P, a, b):
    d = b - a
    s = np.clip(((P - a) @ d) / max(d @ d, 1e-300), 0.0, 1.0)
    return np.linalg.norm(P - (a + s[:, None] * d), axis=1)


def test_capsules_in_body_meshes_sit_where_mujoco_puts_the_geoms(robot):
    model = robot.mujoco_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    meshes = {bm.body_id: bm for bm in body_meshes(model)}
    assert {model.body(b).name for b in meshes} >= {"link1", "link4", "link7", "hand"}
    for _ in range(3):
        data.qpos[:7] = rng.uniform(lo, hi)
        mujoco.mj_forward(model, data)
        for g in range(model.ngeom):
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
                continue
            b = int(model.geom_bodyid[g])
            V = _world(meshes[b].vertices.astype(float), data.xpos[b], data.xquat[b])
            r, half = model.geom_size[g][:2]
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
            a, c = data.geom_xpos[g] - half * axis, data.geom_xpos[g] + half * axis
            dist = _segment_distance(V, a, c)
            on_surface = np.abs(dist - r) < 1e-4
            # this capsule's own vertices: every body vertex within r of the axis must be on its surface
            assert on_surface.sum() >= 100, model.geom(g).name
            assert np.all(dist[on_surface] <= r + 1e-4)


def test_link_frames_match_pinocchio(robot):
    from chekhov_app.ui.views import ArmView

    class _Scene:  # ArmView only needs add_mesh_simple for its handles
        def add_mesh_simple(self, *a, **k):
            return type("H", (), {})()

    view = ArmView(_Scene(), "/arm", robot.mujoco_model())
    q = np.array([0.3, 0.8, -0.4, 1.9, 0.2, 0.6, -0.5])
    pos, quat = view.body_poses(q)
    names = view.body_names
    for link in ("link2", "link4", "link7"):
        T = robot.fk(q, link)
        np.testing.assert_allclose(pos[names.index(link)], T[:3, 3], atol=1e-9)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, quat[names.index(link)])
        np.testing.assert_allclose(R.reshape(3, 3), T[:3, :3], atol=1e-9)


def test_world_body_meshes_cover_movable_boxes_when_asked(robot):
    scene = load_scene("scenes/wam_table.toml", resolve=False)
    model = build_world(robot, scene)
    plain = {bm.name for bm in body_meshes(model)}
    with_mocap = {bm.name for bm in body_meshes(model, include_mocap=True)}
    assert not any(n.startswith("movable_") for n in plain)
    assert {f"movable_{b.name}" for b in scene.movable} <= with_mocap


@pytest.mark.parametrize("ob, extents", [
    (Box("b", (0.3, 0.1, 0.05), (0, 0, 0)), (0.3, 0.1, 0.05)),
    (Sphere("s", 0.07, (0, 0, 0)), (0.14, 0.14, 0.14)),
    (Cylinder("c", 0.05, 0.4, (0, 0, 0)), (0.1, 0.1, 0.4)),
])
def test_obstacle_meshes_have_the_value_objects_extents(ob, extents):
    tm = obstacle_mesh(ob)
    np.testing.assert_allclose(tm.extents, extents, rtol=0.02)
    assert tm.is_watertight


def test_primitive_rejects_unknown_kind():
    with pytest.raises(ValueError, match="kind"):
        primitive_mesh("torus", (1, 1))


def test_mesh_geoms_are_drawn_from_mujoco_vertices(robot, tmp_path):
    box = trimesh.creation.box(extents=(0.2, 0.1, 0.3))
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.add_mesh(name="m", uservert=np.asarray(box.vertices).ravel().tolist(),
                  userface=np.asarray(box.faces).ravel().tolist())
    b = spec.worldbody.add_body(name="holder", pos=[1.0, 2.0, 3.0])
    b.add_joint(type=mujoco.mjtJoint.mjJNT_FREE)
    b.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="m", pos=[0.1, 0, 0])
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    (bm,) = body_meshes(model)
    V = _world(bm.vertices.astype(float), data.xpos[bm.body_id], data.xquat[bm.body_id])
    np.testing.assert_allclose(V.min(0), [1.0, 1.95, 2.85], atol=1e-6)
    np.testing.assert_allclose(V.max(0), [1.2, 2.05, 3.15], atol=1e-6)
