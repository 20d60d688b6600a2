"""The Franka Panda from example-robot-data: one generated MJCF text read by MuJoCo and pinocchio.

pinocchio against MuJoCo on the same text (forward kinematics, mass matrix, gravity), the text against
pinocchio's own URDF reader (so the URDF -> MJCF conversion is checked against an independent parser), the
fitted capsules against the meshes, the collision kernel against coal, IK, and the MuJoCo plant.
"""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from chekhov_app.collision import CollisionChecker
from chekhov_app.robot.capsules import CONTAINMENT_TOLERANCE_M, MAX_PIECES, mesh_vertices, set_slack, tightness
from chekhov_app.robot.description import describe, panda_urdf_path
from chekhov_app.scene.obstacle import Box

from chekhov_app.robot import load_robot

from .conftest import requires_robots, scene_with

pytestmark = requires_robots

PANDA_VEL = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
PANDA_ACC = (15, 7.5, 10, 12.5, 15, 20, 20)
PANDA_JERK = (7500, 3750, 5000, 6250, 7500, 10000, 10000)
PANDA_TORQUE = (87, 87, 87, 87, 12, 12, 12)
URDF_FRAMES = ("panda_link1", "panda_link2", "panda_link3", "panda_link4", "panda_link5", "panda_link6",
               "panda_link7", "panda_link8", "panda_hand", "panda_hand_tcp", "panda_leftfinger", "panda_rightfinger")


def _q(robot, rng, n):
    lim = robot.limits
    return rng.uniform(lim.position_lower, lim.position_upper, size=(n, 7))


def _mj_pose(xpos, xmat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(xmat).reshape(3, 3)
    T[:3, 3] = xpos
    return T


@pytest.mark.parametrize("which", ["panda", "mounted_panda"])
def test_fk_matches_mujoco_on_1000_configurations(which, request, rng):
    robot = request.getfixturevalue(which)
    m = robot.mujoco_model()
    d = mujoco.MjData(m)
    bodies = [f for f in robot.frame_names if f not in ("tool", "flange")]
    worst = 0.0
    for k, q in enumerate(_q(robot, rng, 1000)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for site in ("tool", "flange"):
            worst = max(worst, np.abs(robot.fk(q, site) - _mj_pose(d.site(site).xpos, d.site(site).xmat)).max())
        for body in bodies if k % 10 == 0 else ():  # every body frame on 100 of them
            worst = max(worst, np.abs(robot.fk(q, body) - _mj_pose(d.body(body).xpos, d.body(body).xmat)).max())
    assert worst <= 1e-9, worst


def test_generated_model_matches_pinocchios_urdf_reader(panda, rng):
    """pinocchio's URDF parser on the package's file (fingers locked at the same width) is an independent oracle
    of the conversion: every URDF link frame, the mass matrix less our armature, and gravity agree."""
    full = pin.buildModelFromUrdf(str(panda_urdf_path()))
    q_lock = pin.neutral(full)
    locked = []
    for name, value in panda.description.locked.items():
        jid = full.getJointId(name)
        q_lock[full.joints[jid].idx_q] = value
        locked.append(jid)
    ref = pin.buildReducedModel(full, locked, q_lock)
    rd = ref.createData()
    armature = np.diag(panda.armature)
    for q in _q(panda, rng, 200):
        pin.framesForwardKinematics(ref, rd, q)
        for frame in URDF_FRAMES:
            np.testing.assert_allclose(panda.fk(q, frame), rd.oMf[ref.getFrameId(frame)].homogeneous, atol=1e-12)
        np.testing.assert_allclose(panda.fk(q, "tool"), rd.oMf[ref.getFrameId("panda_hand_tcp")].homogeneous,
                                   atol=1e-12)
        M = pin.crba(ref, rd, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(panda.mass_matrix(q) - armature, M, atol=1e-10)
        np.testing.assert_allclose(panda.gravity(q), pin.computeGeneralizedGravity(ref, rd, q), atol=1e-9)


def test_mass_matrix_and_gravity_match_mujoco(panda, rng):
    m = panda.mujoco_model()
    d = mujoco.MjData(m)
    M = np.zeros((7, 7))
    for q in _q(panda, rng, 100):
        d.qpos[:] = q
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        np.testing.assert_allclose(panda.mass_matrix(q), M, atol=1e-9)
        np.testing.assert_allclose(panda.gravity(q), d.qfrc_bias, atol=1e-8)


def test_limits_are_the_datasheet_and_the_urdf(panda):
    lim = panda.limits
    np.testing.assert_array_equal(lim.velocity, PANDA_VEL)
    np.testing.assert_array_equal(lim.acceleration, PANDA_ACC)
    np.testing.assert_array_equal(lim.jerk, PANDA_JERK)
    np.testing.assert_array_equal(lim.torque, PANDA_TORQUE)
    urdf = describe("panda").urdf
    assert urdf is not None
    np.testing.assert_array_equal(lim.position_lower, [j.lower for j in urdf.chain])
    np.testing.assert_array_equal(lim.position_upper, [j.upper for j in urdf.chain])
    np.testing.assert_array_equal(panda.model.lowerPositionLimit, lim.position_lower)
    np.testing.assert_array_equal(panda.model.effortLimit, PANDA_TORQUE)
    m = panda.mujoco_model()
    for i, j in enumerate(panda.joint_names):
        np.testing.assert_array_equal(m.joint(j).range, [lim.position_lower[i], lim.position_upper[i]])
        np.testing.assert_array_equal(m.actuator(f"act_{j}").ctrlrange, [-PANDA_TORQUE[i], PANDA_TORQUE[i]])
    assert lim.within_position(panda.home_q)


def _mesh_collisions(robot):
    urdf = robot.description.urdf
    for link in urdf.links.values():
        for k, col in enumerate(link.collisions):
            if col.kind == "mesh":
                yield link.name, k, col


def _placed_capsules(panda, link: str, k: int):
    """(pinocchio's capsules as segment ends + radius in the link's joint frame, MuJoCo's in the body frame) of
    mesh collision k of ``link``: one geom named <link>_c<k>, or several named <link>_c<k>_<i>."""
    gm = panda.geometry_model()
    m = panda.mujoco_model()
    base = f"{link}_c{k}"
    names = [g.name for g in gm.geometryObjects if g.name == base or g.name.startswith(base + "_")]
    pin_caps, mj_caps = [], []
    for name in names:
        g = gm.geometryObjects[gm.getGeometryId(name)]
        assert panda.model.frames[g.parentFrame].name == link
        h, r = float(g.geometry.halfLength), float(g.geometry.radius)
        pin_caps.append(SimpleNamespace(a=g.placement.act(np.array([0, 0, -h])), b=g.placement.act(np.array([0, 0, h])),
                                        radius=r))
        gid = m.geom(name).id
        Rm = np.zeros(9)
        mujoco.mju_quat2Mat(Rm, m.geom_quat[gid])
        axis = Rm.reshape(3, 3)[:, 2]
        ra, hm = m.geom_size[gid][0], m.geom_size[gid][1]
        c = m.geom_pos[gid]
        mj_caps.append(SimpleNamespace(a=c - hm * axis, b=c + hm * axis, radius=ra))
    return pin_caps, mj_caps


def test_fitted_capsules_contain_every_mesh_vertex(panda):
    """Conservative fit, end to end: the capsules pinocchio (the kernel's source) and MuJoCo hold, in their own
    numbers, contain every vertex of the collision mesh they replace within CONTAINMENT_TOLERANCE_M, and, where
    a mesh got several capsules, points sampled over and inside its convex hull too (the union holds the hull)."""
    from scipy.spatial import Delaunay

    n = pieces = 0
    for link, k, col in _mesh_collisions(panda):
        V = mesh_vertices(col.mesh, col.params)
        R = pin.rpy.rpyToMatrix(np.array(col.rpy))
        V = V @ R.T + np.array(col.xyz)  # in the link frame
        pin_caps, mj_caps = _placed_capsules(panda, link, k)
        assert 1 <= len(pin_caps) <= MAX_PIECES
        body = panda.model.frames[panda.model.getFrameId(link)]
        Vj = V @ body.placement.rotation.T + body.placement.translation  # the geoms sit in their joint's frame
        assert set_slack(Vj, pin_caps) <= CONTAINMENT_TOLERANCE_M
        assert set_slack(V, mj_caps) <= CONTAINMENT_TOLERANCE_M
        if len(mj_caps) > 1:
            hull = trimesh.convex.convex_hull(V)
            X = np.random.default_rng(3).uniform(V.min(axis=0), V.max(axis=0), size=(30000, 3))
            X = np.concatenate([X[Delaunay(hull.vertices).find_simplex(X) >= 0],
                                trimesh.sample.sample_surface(hull, 10000, seed=4)[0]])
            assert set_slack(X, mj_caps) <= CONTAINMENT_TOLERANCE_M
        n += 1
        pieces += len(mj_caps)
    assert n == 9  # link0..link7 and the hand are meshes; the fingers are the URDF's boxes
    assert pieces > n  # one capsule was too coarse somewhere (the hand, link 6): it got several


def test_fitted_capsules_are_tight_enough_to_plan_with(panda, capsule_cache):
    """The fit error, stated: each mesh's convex hull against the union of its capsules. A bounding-box capsule
    (radius to a corner) would be far looser; the numbers here are what docs/robots.md quotes."""
    from chekhov_app.robot.urdf import link_capsules

    caps = link_capsules(panda.description, capsule_cache)
    tight = {link: tightness(cs) for (link, _), cs in caps.items()}
    assert min(tight.values()) >= 0.4, tight
    assert tight["panda_hand"] >= 0.6, tight  # one capsule held it at 0.45
    assert all(c.max_slack_m <= 0 for cs in caps.values() for c in cs)


def test_kernel_agrees_with_coal_on_the_panda(panda, rng):
    boxes = [Box(f"b{i}", (0.15, 0.2, 0.1), tuple(rng.uniform([-0.6, -0.6, 0.05], [0.6, 0.6, 0.9])))
             for i in range(6)]
    checker = CollisionChecker(panda, boxes[:3], boxes[3:], margin_m=0.01)
    Q = _q(panda, rng, 1500)
    kernel = checker.is_valid_batch(Q)
    coal_only = checker._coal_valid_batch(Q)
    np.testing.assert_array_equal(kernel, coal_only)
    assert 0.05 < kernel.mean() < 0.95  # both answers occur: the comparison can fail
    assert checker.is_valid(panda.home_q)


def test_ik_round_trip(panda, rng):
    for q in _q(panda, rng, 10):
        res = panda.ik(panda.fk(q), seed=panda.home_q, restarts=30)
        assert res.success, res
        np.testing.assert_allclose(panda.fk(res.q)[:3, 3], panda.fk(q)[:3, 3], atol=2e-4)
    far = np.eye(4)
    far[:3, 3] = (3.0, 0.0, 0.5)
    assert panda.ik(far).reason == "unreachable"


def test_plant_holds_the_panda_against_gravity(panda):
    from chekhov_app.sim.plant import Plant

    plant = Plant(panda)
    q0 = np.array(panda.home_q)
    for _ in range(200):
        plant.step(panda.gravity(plant.encoders()))
    assert np.abs(plant.encoders() - q0).max() < 1e-2
    plant.push(7, (0.0, 0.0, 5.0))


def test_clone_and_hash(panda):
    twin = panda.clone()
    assert twin.model_hash == panda.model_hash and twin.description is panda.description
    assert panda.name == "panda" and panda.joint_names[0] == "panda_joint1"


@requires_robots
def test_panda_mbm_holds_the_fingers_at_mbms_state(capsule_cache, rng):
    """``panda_mbm``: the same Panda, fingers at the 0.065 m MotionBenchMaker's problems record; rebuilt from its
    own MJCF text (as a worker process does) it is the same arm."""
    from chekhov_app.robot import Robot
    from chekhov_app.robot.description import MBM_FINGER_M, PANDA_MBM

    desc = describe(PANDA_MBM)
    assert desc.name == PANDA_MBM and set(desc.locked.values()) == {MBM_FINGER_M}
    panda = load_robot(scene_with(model=PANDA_MBM), capsule_cache=capsule_cache)
    q = _q(panda, rng, 1)[0]
    hand = np.linalg.inv(panda.fk(q, "panda_hand"))
    for finger, side in (("panda_leftfinger", 1.0), ("panda_rightfinger", -1.0)):
        np.testing.assert_allclose((hand @ panda.fk(q, finger))[:3, 3], [0.0, side * MBM_FINGER_M, 0.0584], atol=1e-12)
    again = Robot(panda.mjcf_xml, panda.limits)
    assert again.description.name == PANDA_MBM
    np.testing.assert_allclose(again.fk(q, "panda_leftfinger"), panda.fk(q, "panda_leftfinger"), atol=1e-12)
