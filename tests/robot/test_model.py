"""Robot model: pinocchio against MuJoCo (same text) and against an independent DH-table FK."""

from __future__ import annotations

import math

import coal
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from chekhov_app.errors import SceneError
from chekhov_app.robot import HOME_Q, JOINT_NAMES, LINK_BODIES, Limits, load_robot

from .conftest import MOUNT_POSITION, MOUNT_YAW, random_q, scene_with

# ---------------------------------------------------------------------------- independent DH oracle
# Standard DH of the WAM (libbarrett wam7w.conf): (alpha, a, d); the flange adds the tool plate Rx(+pi/2).
DH_TABLE = [
    (-math.pi / 2, 0.0, 0.0),
    (math.pi / 2, 0.0, 0.0),
    (-math.pi / 2, 0.045, 0.55),
    (math.pi / 2, -0.045, 0.0),
    (-math.pi / 2, 0.0, 0.30),
    (math.pi / 2, 0.0, 0.0),
    (-math.pi / 2, 0.0, 0.0609),
]
BASE_TO_SHOULDER_M = 0.346
TOOL_OFFSET_M = 0.13
DEFAULT_MOUNT = (0.0, 0.0, 0.75)


def _rx(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x, y, z):
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def dh_frames(q, mount=DEFAULT_MOUNT, yaw=0.0):
    """World poses of DH frames 1..7 (frame 7 after the tool plate = flange) and of the tool point."""
    T = _trans(*mount) @ _rz(yaw) @ _trans(0, 0, BASE_TO_SHOULDER_M)
    frames = []
    for (alpha, a, d), theta in zip(DH_TABLE, q):
        T = T @ _rz(theta) @ _trans(0, 0, d) @ _trans(a, 0, 0) @ _rx(alpha)
        frames.append(T)
    frames[-1] = frames[-1] @ _rx(math.pi / 2)
    tool = frames[-1] @ _trans(0, 0, TOOL_OFFSET_M)
    return frames, tool


# ---------------------------------------------------------------------------- helpers
def _mj(robot):
    m = robot.mujoco_model()
    return m, mujoco.MjData(m)


def _site_pose(m, d, name):
    T = np.eye(4)
    T[:3, :3] = d.site(name).xmat.reshape(3, 3)
    T[:3, 3] = d.site(name).xpos
    return T


def _body_pose(m, d, name):
    T = np.eye(4)
    T[:3, :3] = d.body(name).xmat.reshape(3, 3)
    T[:3, 3] = d.body(name).xpos
    return T


# ---------------------------------------------------------------------------- FK vs MuJoCo
@pytest.mark.parametrize("which", ["robot", "mounted_robot"])
def test_fk_matches_mujoco_sites_and_bodies(which, request, rng):
    robot = request.getfixturevalue(which)
    m, d = _mj(robot)
    worst = 0.0
    for q in random_q(rng, 1000):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for site in ("flange", "tool"):
            worst = max(worst, np.abs(robot.fk(q, site) - _site_pose(m, d, site)).max())
    assert worst <= 1e-9
    # every body frame too (fewer samples: these are the frames the UI and collision module use)
    for q in random_q(rng, 50):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for body in (*LINK_BODIES, "hand"):
            np.testing.assert_allclose(robot.fk(q, body), _body_pose(m, d, body), atol=1e-9, rtol=0)


def test_mount_is_applied_exactly(mounted_robot):
    base = mounted_robot.fk(np.zeros(7), "wam_base")
    np.testing.assert_allclose(base[:3, 3], MOUNT_POSITION, atol=1e-12, rtol=0)
    np.testing.assert_allclose(base[:3, :3], _rz(MOUNT_YAW)[:3, :3], atol=1e-12, rtol=0)


@pytest.mark.parametrize("which,mount", [("robot", DEFAULT_MOUNT), ("mounted_robot", MOUNT_POSITION)])
def test_zero_pose_is_straight_up(which, mount, request):
    robot = request.getfixturevalue(which)
    flange = robot.fk(np.zeros(7), "flange")
    tool = robot.fk(np.zeros(7), "tool")
    shoulder = robot.fk(np.zeros(7), "link1")
    assert flange[2, 3] == pytest.approx(mount[2] + 0.346 + 0.55 + 0.30 + 0.0609, abs=1e-12)
    assert shoulder[2, 3] == pytest.approx(mount[2] + 0.346, abs=1e-12)
    np.testing.assert_allclose(flange[:2, 3], mount[:2], atol=1e-12)
    np.testing.assert_allclose(tool[:3, 3], flange[:3, 3] + [0, 0, TOOL_OFFSET_M], atol=1e-12)
    np.testing.assert_allclose(flange[:3, 2], [0, 0, 1], atol=1e-12)  # flange z points up


def test_default_mount_height():
    assert load_robot().fk(np.zeros(7), "flange")[2, 3] == pytest.approx(2.0069, abs=1e-12)


@pytest.mark.parametrize("which,mount,yaw", [("robot", DEFAULT_MOUNT, 0.0), ("mounted_robot", MOUNT_POSITION, MOUNT_YAW)])
def test_pinocchio_follows_the_dh_table(which, mount, yaw, request, rng):
    robot = request.getfixturevalue(which)
    for q in random_q(rng, 300):
        frames, tool = dh_frames(q, mount, yaw)
        for i, T in enumerate(frames[:-1], start=1):
            np.testing.assert_allclose(robot.fk(q, f"link{i}"), T, atol=1e-9, rtol=0)
        np.testing.assert_allclose(robot.fk(q, "flange"), frames[-1], atol=1e-9, rtol=0)
        np.testing.assert_allclose(robot.fk(q, "tool"), tool, atol=1e-9, rtol=0)


def test_fk_batch_equals_fk(robot, rng):
    Q = random_q(rng, 20)
    batch = robot.fk_batch(Q, "flange")
    assert batch.shape == (20, 4, 4)
    for q, T in zip(Q, batch):
        np.testing.assert_array_equal(T, robot.fk(q, "flange"))


def test_jacobian_matches_mujoco_site_jacobian(mounted_robot, rng):
    m, d = _mj(mounted_robot)
    jacp, jacr = np.zeros((3, 7)), np.zeros((3, 7))
    for q in random_q(rng, 50):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for site in ("tool", "flange"):
            mujoco.mj_jacSite(m, d, jacp, jacr, m.site(site).id)
            np.testing.assert_allclose(mounted_robot.jacobian(q, site), np.vstack([jacp, jacr]), atol=1e-9, rtol=0)


# ---------------------------------------------------------------------------- collision geometry
_COAL_TYPES = {
    mujoco.mjtGeom.mjGEOM_CAPSULE: coal.Capsule,
    mujoco.mjtGeom.mjGEOM_BOX: coal.Box,
    mujoco.mjtGeom.mjGEOM_CYLINDER: coal.Cylinder,
}


def _coal_size(shape):
    if isinstance(shape, coal.Box):
        return np.array(shape.halfSide)
    return np.array([shape.radius, shape.halfLength])


def test_geometry_model_matches_mjcf(mounted_robot, rng):
    robot = mounted_robot
    m, d = _mj(robot)
    gm = robot.geometry_model()
    gd = pin.GeometryData(gm)
    mj_names = [m.geom(i).name for i in range(m.ngeom)]
    assert sorted(g.name for g in gm.geometryObjects) == sorted(mj_names)
    for g in gm.geometryObjects:
        mg = m.geom(g.name)
        assert isinstance(g.geometry, _COAL_TYPES[mujoco.mjtGeom(int(mg.type[0]))]), g.name
        n = 3 if isinstance(g.geometry, coal.Box) else 2
        np.testing.assert_allclose(_coal_size(g.geometry), mg.size[:n], atol=1e-15, err_msg=g.name)
        body = m.body(mg.bodyid[0]).name
        assert g.name.startswith(body + "_")
        assert robot.model.frames[g.parentFrame].name == body
        assert robot.geom_links[g.name] == (7 if body == "hand" else LINK_BODIES.index(body))
        assert m.geom_contype[mg.id] == 1 and m.geom_conaffinity[mg.id] == 2
    for q in random_q(rng, 30):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pin.forwardKinematics(robot.model, robot.data, q)
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
        for i, g in enumerate(gm.geometryObjects):
            np.testing.assert_allclose(gd.oMg[i].translation, d.geom(g.name).xpos, atol=1e-9, rtol=0)
            # The shapes are symmetric, so compare the occupied set, not the frame: a box may flip
            # axis signs, a capsule/cylinder may flip or spin about its axis.
            rel = gd.oMg[i].rotation.T @ d.geom(g.name).xmat.reshape(3, 3)
            if isinstance(g.geometry, coal.Box):
                np.testing.assert_allclose(np.abs(rel), np.eye(3), atol=1e-9, err_msg=g.name)
            else:
                assert abs(abs(rel[2, 2]) - 1.0) <= 1e-9, g.name


def test_geometry_model_is_a_fresh_copy(robot):
    a = robot.geometry_model()
    a.geometryObjects[0].placement = pin.SE3(np.eye(3), np.array([9.0, 9.0, 9.0]))
    a.addGeometryObject(pin.GeometryObject("box0", 0, pin.SE3.Identity(), coal.Box(0.1, 0.1, 0.1)))
    b = robot.geometry_model()
    assert b.ngeoms == a.ngeoms - 1
    assert not np.allclose(b.geometryObjects[0].placement.translation, 9.0)


def _link_distances(robot, q):
    """Signed distance of every geom pair two or more links apart (the pairs a self-check would test)."""
    gm = robot.geometry_model()
    names = [g.name for g in gm.geometryObjects]
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(robot.geom_links[names[i]] - robot.geom_links[names[j]]) >= 2:
                gm.addCollisionPair(pin.CollisionPair(i, j))
    gd = pin.GeometryData(gm)
    pin.computeDistances(robot.model, robot.data, gm, gd, q)
    return {
        (names[p.first], names[p.second]): r.min_distance for p, r in zip(gm.collisionPairs, gd.distanceResults)
    }


@pytest.mark.parametrize("q", [np.zeros(7), HOME_Q], ids=["zero", "home"])
def test_capsules_of_non_adjacent_links_are_apart(robot, q):
    distances = _link_distances(robot, q)
    assert len(distances) > 40
    closest = min(distances, key=distances.get)
    assert distances[closest] > 0.0, closest


def test_shoulder_pitch_range_is_free_of_self_contact(robot):
    """The upper arm must clear the shoulder housing over the whole J2 range (any J3)."""
    for q2 in np.linspace(-2.0, 2.0, 21):
        for q3 in np.linspace(-2.8, 2.8, 5):
            q = np.array([0.0, q2, q3, 0.0, 0.0, 0.0, 0.0])
            d = _link_distances(robot, q)
            assert min(v for k, v in d.items() if k[0].startswith("link1") or k[0].startswith("wam_base")) > 0


# ---------------------------------------------------------------------------- MuJoCo options, one text
def test_mujoco_model_options(robot):
    m = robot.mujoco_model()
    assert m.opt.timestep == 0.001
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_array_equal(m.opt.gravity, [0, 0, -9.81])
    assert tuple(m.joint(i).name for i in range(m.njnt)) == JOINT_NAMES
    assert tuple(m.actuator(i).name for i in range(m.nu)) == tuple(f"act_{j}" for j in JOINT_NAMES)
    for i in range(m.nu):
        assert m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.actuator_trnid[i, 0] == i
        assert m.actuator_gear[i, 0] == 1.0
        assert m.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_NONE  # a plain torque motor
    np.testing.assert_array_equal(m.dof_damping, robot.damping)
    np.testing.assert_array_equal(m.dof_armature, robot.armature)
    np.testing.assert_array_equal(m.dof_frictionloss, robot.frictionloss)


def test_mjspec_is_the_same_robot(robot, rng):
    spec = robot.mjspec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[1, 1, 0.01], contype=2, conaffinity=1)
    m = spec.compile()
    d = mujoco.MjData(m)
    q = random_q(rng, 1)[0]
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(robot.fk(q, "tool"), _site_pose(m, d, "tool"), atol=1e-9, rtol=0)


def test_scene_limits_reach_mujoco_and_pinocchio():
    tight = Limits().with_overrides({"position_upper": [2.0, 1.5, 2.0, 2.5, 1.0, 1.0, math.pi / 2], "torque": [100, 100, 30, 30, 4, 4, 1.5]})
    robot = load_robot(scene_with(limits=tight))
    m = robot.mujoco_model()
    np.testing.assert_array_equal(m.jnt_range[:, 1], tight.position_upper)
    np.testing.assert_array_equal(m.actuator_ctrlrange[:, 1], tight.torque)
    np.testing.assert_array_equal(robot.model.upperPositionLimit, tight.position_upper)
    np.testing.assert_array_equal(robot.model.velocityLimit, tight.velocity)
    assert robot.limits == tight
    assert robot.model_hash != load_robot().model_hash


def test_model_hash_is_deterministic_and_tracks_the_mount():
    a = load_robot(scene_with(mount_position=MOUNT_POSITION, mount_yaw=MOUNT_YAW))
    b = load_robot(scene_with(mount_position=MOUNT_POSITION, mount_yaw=MOUNT_YAW))
    c = load_robot(scene_with(mount_position=(0.0, 0.0, 0.76)))
    assert a.mjcf_xml == b.mjcf_xml and a.model_hash == b.model_hash
    assert c.model_hash != a.model_hash
    assert len(a.model_hash) == 64


def test_scene_without_robot_section_uses_defaults(robot):
    r = load_robot(object())
    assert r.mjcf_xml == robot.mjcf_xml


def test_clone_is_independent(robot, rng):
    twin = robot.clone()
    assert twin.data is not robot.data and twin.model_hash == robot.model_hash
    q = random_q(rng, 1)[0]
    np.testing.assert_array_equal(twin.fk(q), robot.fk(q))


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "q,msg",
    [(np.zeros(6), "q: expected shape"), ([0, 0, 0, np.nan, 0, 0, 0], "q: values must be finite"), ("abc", "q:")],
)
def test_bad_q_names_the_argument(robot, q, msg):
    for call in (robot.fk, robot.jacobian, robot.gravity, robot.mass_matrix):
        with pytest.raises(ValueError, match=msg):
            call(q)


def test_bad_arguments_name_themselves(robot):
    with pytest.raises(ValueError, match="frame: unknown frame 'elbow'"):
        robot.fk(np.zeros(7), "elbow")
    with pytest.raises(ValueError, match="Q: expected shape"):
        robot.fk_batch(np.zeros((3, 6)))
    with pytest.raises(ValueError, match="v: values must be finite"):
        robot.inverse_dynamics(np.zeros(7), [np.inf] * 7, np.zeros(7))
    with pytest.raises(ValueError, match="a: expected shape"):
        robot.inverse_dynamics(np.zeros(7), np.zeros(7), np.zeros(8))


@pytest.mark.parametrize(
    "fields,field",
    [
        ({"mount_position": (0, 0)}, "robot.mount_position"),
        ({"mount_position": (0, float("nan"), 1)}, "robot.mount_position"),
        ({"mount_position": "here"}, "robot.mount_position"),
        ({"mount_yaw": "north"}, "robot.mount_yaw"),
        ({"mount_yaw": float("inf")}, "robot.mount_yaw"),
        ({"limits": {"velocity": 1}}, "robot.limits"),
    ],
)
def test_bad_scene_fields_raise_scene_error(fields, field):
    with pytest.raises(SceneError, match=field.replace(".", r"\.")):
        load_robot(scene_with(**fields))


def test_bad_mjcf_path(tmp_path):
    with pytest.raises(ValueError, match="mjcf_path: cannot read"):
        load_robot(mjcf_path=tmp_path / "missing.xml")
    bad = tmp_path / "degrees.xml"
    bad.write_text("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match="mjcf_path: .*angle=\"radian\""):
        load_robot(mjcf_path=bad)
