"""Any 7-joint URDF arm (written here, so these run without the robots extra): conversion, scenes, errors."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from chekhov_app.errors import SceneError
from chekhov_app.robot import load_robot
from chekhov_app.robot.description import RobotModelError, describe
from chekhov_app.scene import load_scene
from chekhov_app.scene.model import RobotSpec
from chekhov_app.scene.save import save_scene

from .conftest import scene_with

_LINK = """  <link name="l{i}">
    <inertial><origin xyz="0.01 0.0 {half}" rpy="0.1 0.2 0.3"/><mass value="{mass}"/>
      <inertia ixx="0.02" iyy="0.025" izz="0.015" ixy="0.001" ixz="0.0" iyz="0.002"/></inertial>
    <collision><origin xyz="0 0 {half}" rpy="0 0 0"/>{geom}</collision>
  </link>
"""
_JOINT = """  <joint name="j{i}" type="revolute"><parent link="l{p}"/><child link="l{i}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>
    <limit lower="-2.5" upper="2.5" effort="{effort}" velocity="1.5"/><dynamics damping="0.1" friction="0.05"/>
  </joint>
"""


def write_arm(folder, *, n=7, extra="") -> str:
    """A 7-revolute URDF arm with cylinders, boxes and one mesh link, a fixed tool link and a locked finger."""
    trimesh.creation.cylinder(radius=0.05, height=0.2).export(folder / "link3.stl")
    parts = ['<?xml version="1.0"?>\n<robot name="toy">\n']
    parts.append(_LINK.format(i=0, half=0.05, mass=2.0, geom='<geometry><box size="0.2 0.2 0.1"/></geometry>'))
    axes = ["0 0 1", "0 1 0", "0 0 1", "0 1 0", "0 0 1", "0 1 0", "0 0 1"]
    for i in range(1, n + 1):
        geom = ('<geometry><mesh filename="link3.stl"/></geometry>' if i == 3
                else '<geometry><cylinder radius="0.04" length="0.2"/></geometry>')
        parts.append(_LINK.format(i=i, half=0.1, mass=1.0 + 0.1 * i, geom=geom))
        parts.append(_JOINT.format(i=i, p=i - 1, xyz="0 0 0.2" if i > 1 else "0 0 0.1",
                                   rpy=f"{0.1 * i} 0 {-0.2 * i}", axis=axes[(i - 1) % 7], effort=10.0 * i))
    parts.append('  <link name="tool_link"/>\n  <joint name="tool_fix" type="fixed"><parent link="l7"/>'
                 '<child link="tool_link"/><origin xyz="0 0 0.15" rpy="0 1.5707963267948966 0"/></joint>\n')
    parts.append(extra)
    parts.append("</robot>\n")
    path = folder / "toy.urdf"
    path.write_text("".join(parts))
    return str(path)


def test_generic_urdf_fk_matches_mujoco_and_pinocchios_urdf_reader(tmp_path, rng, capsule_cache):
    path = write_arm(tmp_path)
    robot = load_robot(scene_with(model=path, tool_frame="tool_link"), capsule_cache=capsule_cache)
    assert robot.joint_names == tuple(f"j{i}" for i in range(1, 8))
    ref = pin.buildModelFromUrdf(path)
    rd = ref.createData()
    m = robot.mujoco_model()
    d = mujoco.MjData(m)
    lim = robot.limits
    for q in rng.uniform(lim.position_lower, lim.position_upper, size=(200, 7)):
        pin.framesForwardKinematics(ref, rd, q)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for frame in ("l1", "l4", "l7", "tool_link"):
            np.testing.assert_allclose(robot.fk(q, frame), rd.oMf[ref.getFrameId(frame)].homogeneous, atol=1e-12)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = d.site("tool").xmat.reshape(3, 3), d.site("tool").xpos
        np.testing.assert_allclose(robot.fk(q, "tool"), T, atol=1e-9)
        M = pin.crba(ref, rd, q)
        np.testing.assert_allclose(robot.mass_matrix(q), np.triu(M) + np.triu(M, 1).T, atol=1e-10)
    np.testing.assert_array_equal(robot.limits.torque, [10.0 * i for i in range(1, 8)])
    names = [g.name for g in robot.geometry_model().geometryObjects]
    assert "l3_c0" in names and len(names) == 8  # the mesh became one capsule, the rest kept their shapes


def test_locked_finger_is_a_rigid_body(tmp_path, capsule_cache):
    finger = ('  <link name="finger"><inertial><mass value="0.1"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" '
              'ixy="0" ixz="0" iyz="0"/></inertial><collision><geometry><box size="0.02 0.02 0.05"/></geometry>'
              '</collision></link>\n  <joint name="grip" type="prismatic"><parent link="l7"/><child link="finger"/>'
              '<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="10" velocity="0.1"/>'
              '</joint>\n')
    path = write_arm(tmp_path, extra=finger)
    with pytest.raises(RobotModelError, match="'grip' is off the arm's chain and not locked"):
        describe(path)
    from chekhov_app.robot.description import from_urdf
    from chekhov_app.robot.model import Robot
    from chekhov_app.robot.urdf import urdf_xml

    desc = from_urdf(tmp_path / "toy.urdf", locked={"grip": 0.03})
    robot = Robot(urdf_xml(desc, desc.limits, cache_dir=capsule_cache), desc.limits, desc)
    q = np.full(7, 0.3)
    offset = np.linalg.inv(robot.fk(q, "l7")) @ robot.fk(q, "finger")
    np.testing.assert_allclose(offset[:3, 3], [0.0, 0.03, 0.1], atol=1e-12)
    assert robot.geom_links["finger_c0"] == 7


def test_scene_of_a_urdf_must_give_acceleration_and_jerk(tmp_path):
    write_arm(tmp_path)
    scene = tmp_path / "s.toml"
    scene.write_text('[scene]\nname = "toy"\n[robot]\nmodel = "toy.urdf"\n')
    with pytest.raises(SceneError, match=r"robot\.limits\.acceleration: robot 'toy.urdf' gives no acceleration or jerk"):
        load_scene(scene, resolve=False)
    scene.write_text('[scene]\nname = "toy"\n[robot]\nmodel = "toy.urdf"\ntool_frame = "tool_link"\n'
                     '[robot.limits]\nacceleration = [5, 5, 5, 5, 5, 5, 5]\njerk = [50, 50, 50, 50, 50, 50, 50]\n'
                     'velocity = [1, 1, 1, 1, 1, 1, 1.5]\n')
    loaded = load_scene(scene, resolve=False)
    assert loaded.robot.model == "toy.urdf" and loaded.robot.limits.acceleration[0] == 5
    robot = load_robot(loaded, capsule_cache=tmp_path / "caps")
    assert robot.limits == loaded.robot.limits
    out = tmp_path / "again.toml"
    save_scene(loaded, out)
    again = load_scene(out, resolve=False)
    assert again.robot == loaded.robot
    text = out.read_text()
    assert 'model = "toy.urdf"' in text and "acceleration" in text and "jerk" in text and "torque" not in text


def test_scene_limits_may_only_tighten_the_urdf(tmp_path):
    write_arm(tmp_path)
    scene = tmp_path / "s.toml"
    scene.write_text('[scene]\nname = "toy"\n[robot]\nmodel = "toy.urdf"\n[robot.limits]\n'
                     'acceleration = [5, 5, 5, 5, 5, 5, 5]\njerk = [50, 50, 50, 50, 50, 50, 50]\n'
                     'velocity = [2, 1, 1, 1, 1, 1, 1]\n')
    with pytest.raises(SceneError, match=r"robot\.limits\.velocity\[0\]: 2(\.0)? is above the hardware limit 1\.5"):
        load_scene(scene, resolve=False)


@pytest.mark.parametrize("model, message", [
    ("kuka", "expected a known robot (wam, panda, panda_mbm) or a .urdf file"),
    ("missing.urdf", "cannot read"),
])
def test_unknown_model_is_one_line(tmp_path, model, message):
    scene = tmp_path / "s.toml"
    scene.write_text(f'[scene]\nname = "x"\n[robot]\nmodel = "{model}"\n')
    with pytest.raises(SceneError, match=r"s\.toml: robot\.model: .*" + re.escape(message)) as err:
        load_scene(scene, resolve=False)
    assert "\n" not in str(err.value)


def test_bad_tool_frame_is_one_line(tmp_path):
    write_arm(tmp_path)
    with pytest.raises(SceneError, match=r"^tool_frame: 'nowhere' is not rigid on the last link"):
        RobotSpec(model="toy.urdf", tool_frame="nowhere", base_dir=tmp_path)
    with pytest.raises(SceneError, match=r"^tool_frame: the WAM's tool frame is its 'tool' site"):
        RobotSpec(tool_frame="hand")


def test_six_joints_are_refused_with_the_reason(tmp_path):
    path = write_arm(tmp_path, n=6).replace("toy.urdf", "toy.urdf")
    text = open(path).read().replace('<parent link="l7"/>', '<parent link="l6"/>')
    open(path, "w").write(text)
    with pytest.raises(RobotModelError, match="6 revolute joints in its chain; the executive, the UI and scene poses need 7"):
        describe(path)


def test_wam_spec_is_unchanged_by_the_new_fields():
    spec = RobotSpec()
    assert spec.model == "wam" and spec.tool_frame == "" and spec.hardware_limits == spec.limits
    assert RobotSpec(model="wam") == spec
    assert math.isclose(spec.mount_position[2], 0.75)


def test_a_scene_reads_no_urdf_or_mesh_outside_its_folder(tmp_path):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    write_arm(outside)
    folder = tmp_path / "scenes"
    folder.mkdir()
    scene = folder / "s.toml"
    scene.write_text('[scene]\nname = "x"\n[robot]\nmodel = "../elsewhere/toy.urdf"\n')
    with pytest.raises(SceneError, match=r"robot\.model: '\.\./elsewhere/toy\.urdf' resolves outside the scene file's folder"):
        load_scene(scene, resolve=False)
    # a URDF inside the folder whose mesh points out of it
    text = (outside / "toy.urdf").read_text().replace('filename="link3.stl"', 'filename="../elsewhere/link3.stl"')
    (folder / "toy.urdf").write_text(text)
    scene.write_text('[scene]\nname = "x"\n[robot]\nmodel = "toy.urdf"\n')
    with pytest.raises(SceneError, match=r"mesh '\.\./elsewhere/link3\.stl' of link 'l3' resolves outside"):
        load_scene(scene, resolve=False)
    # the same files given to the API directly (no scene folder) are read as given
    assert describe(str(folder / "toy.urdf")).joint_names[0] == "j1"


def test_a_world_root_link_becomes_the_mount(tmp_path, capsule_cache, rng):
    path = write_arm(tmp_path)
    text = open(path).read().replace('<robot name="toy">\n', '<robot name="toy">\n  <link name="world"/>\n'
                                     '  <joint name="fix" type="fixed"><parent link="world"/><child link="l0"/>'
                                     '<origin xyz="0.1 0.2 0.3" rpy="0 0 0.5"/></joint>\n')
    open(path, "w").write(text)
    robot = load_robot(scene_with(model=path), capsule_cache=capsule_cache)
    ref = pin.buildModelFromUrdf(path)
    rd = ref.createData()
    for q in rng.uniform(robot.limits.position_lower, robot.limits.position_upper, size=(20, 7)):
        pin.framesForwardKinematics(ref, rd, q)
        np.testing.assert_allclose(robot.fk(q, "l7"), rd.oMf[ref.getFrameId("l7")].homogeneous, atol=1e-12)
    assert robot.link_bodies[0] == "l0"
