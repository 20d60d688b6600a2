"""A third arm through the generic URDF path: example-robot-data's xArm7 (its root link is called ``world``,
MuJoCo's own body name, so the loader mounts the base it holds). Same oracles as the Panda's."""

from __future__ import annotations

import importlib.metadata as md
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from chekhov_app.collision import CollisionChecker
from chekhov_app.robot import load_robot

from .conftest import requires_robots, scene_with

pytestmark = requires_robots


def test_xarm7_matches_pinocchios_urdf_reader_mujoco_and_coal(capsule_cache, rng):
    path = Path(str(md.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots/xarm_description/urdf/xarm7.urdf")))
    robot = load_robot(scene_with(model=str(path), tool_frame="link_eef"), capsule_cache=capsule_cache)
    assert robot.joint_names == tuple(f"joint{i}" for i in range(1, 8))
    ref = pin.buildModelFromUrdf(str(path))
    rd = ref.createData()
    m = robot.mujoco_model()
    d = mujoco.MjData(m)
    lim = robot.limits
    Q = rng.uniform(lim.position_lower, lim.position_upper, size=(200, 7))
    for q in Q:
        pin.framesForwardKinematics(ref, rd, q)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for frame in ("link1", "link4", "link7", "link_eef"):
            np.testing.assert_allclose(robot.fk(q, frame), rd.oMf[ref.getFrameId(frame)].homogeneous, atol=1e-12)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = d.site("tool").xmat.reshape(3, 3), d.site("tool").xpos
        np.testing.assert_allclose(robot.fk(q, "tool"), T, atol=1e-9)
        M = pin.crba(ref, rd, q)
        np.testing.assert_allclose(robot.mass_matrix(q), np.triu(M) + np.triu(M, 1).T, atol=1e-10)
    checker = CollisionChecker(robot, (), (), margin_m=0.02)
    np.testing.assert_array_equal(checker.is_valid_batch(Q), checker._coal_valid_batch(Q))
