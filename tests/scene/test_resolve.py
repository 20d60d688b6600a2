"""resolve_poses / load_scene(resolve=True): tool poses are IK-solved, unreachable ones are one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app import SceneError
from chekhov_app.robot import POSITION_TOLERANCE_M, ROTATION_TOLERANCE_RAD, load_robot
from chekhov_app.scene import Pose, load_scene, resolve_poses

TOOL_POSE = '\n[[pose]]\nname = "{name}"\ntool_position = {position}\ntool_wxyz = [0.0, 0.0, 1.0, 0.0]\n'


def _rotation_error(a: np.ndarray, b: np.ndarray) -> float:
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_tool_pose_is_solved_and_reaches_its_target(write, base):
    path = write(base + TOOL_POSE.format(name="over_table", position="[0.5, 0.1, 1.0]"))
    scene = load_scene(path)
    assert scene.is_resolved
    q = scene.pose_q("over_table")
    robot = load_robot(scene)
    assert robot.limits.within_position(q)
    target, reached = scene.pose("over_table").tool_transform(), robot.fk(q)
    assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) <= POSITION_TOLERANCE_M
    assert _rotation_error(reached[:3, :3], target[:3, :3]) <= ROTATION_TOLERANCE_RAD
    assert reached[:3, 2] == pytest.approx([0, 0, -1], abs=1e-3)  # pointing down, as asked


def test_resolve_false_leaves_tool_poses_unsolved_and_equal(write, base):
    path = write(base + TOOL_POSE.format(name="over_table", position="[0.5, 0.1, 1.0]"))
    lazy, eager = load_scene(path, resolve=False), load_scene(path)
    assert not lazy.is_resolved and eager.is_resolved and lazy == eager
    with pytest.raises(SceneError, match="no IK solution yet"):
        lazy.pose_q("over_table")
    robot = load_robot(lazy)
    solved = resolve_poses(lazy, robot)
    assert solved.pose_q("over_table").tolist() == eager.pose_q("over_table").tolist()  # IK is reproducible
    assert resolve_poses(solved, robot) is solved  # nothing left to do


@pytest.mark.parametrize("position", ["[2.5, 0.0, 1.0]", "[0.0, 0.0, 3.5]"], ids=["too far out", "too high"])
def test_unreachable_tool_pose_names_file_pose_and_reason(write, base, position):
    path = write(base + TOOL_POSE.format(name="far", position=position))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f'{path}: pose[2] "far": tool pose is unreachable: unreachable (position error ')


def test_seed_selects_the_redundancy_branch(write, base):
    """Two seeds for the same target give two different arms; both reach it."""
    robot = load_robot()
    target = Pose.tool("t", (0.5, 0.2, 1.0), (0.0, 0.0, 1.0, 0.0))
    up = Pose.tool("t", target.tool_position, target.tool_wxyz, seed=(0.4, 0.9, 0.0, 1.9, 0.0, 0.3, 0.4))
    twisted = Pose.tool("t", target.tool_position, target.tool_wxyz, seed=(0.4, 0.9, 1.2, 1.9, -1.2, 0.3, 0.4))
    from chekhov_app.scene import Scene

    qa = resolve_poses(Scene(name="a", poses=(up,)), robot).pose_q("t")
    qb = resolve_poses(Scene(name="b", poses=(twisted,)), robot).pose_q("t")
    assert np.max(np.abs(qa - qb)) > 0.3
    for q in (qa, qb):
        assert np.linalg.norm(robot.fk(q)[:3, 3] - np.array(target.tool_position)) <= POSITION_TOLERANCE_M
