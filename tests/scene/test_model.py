"""Scene value objects: normalisation, validation on construction, look-ups and edits."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import chekhov_app
from chekhov_app import SceneError
from chekhov_app.robot.limits import Limits
from chekhov_app.scene import (
    Box,
    Goal,
    GoalChange,
    ModelError,
    Pose,
    RobotSpec,
    Scenario,
    Scene,
    Task,
    scene_from_toml,
)


def test_public_box_normalises_and_validates():
    b = chekhov_app.Box("crate", [0.1, 0.2, 0.3], np.array([1, 0, 0.9]))
    assert b == Box("crate", (0.1, 0.2, 0.3), (1.0, 0.0, 0.9), (1.0, 0.0, 0.0, 0.0))
    assert type(b.size) is tuple and all(type(v) is float for v in (*b.size, *b.position, *b.wxyz))
    assert Box("r", (1, 1, 1), (0, 0, 0), wxyz=(2, 0, 0, 0)).wxyz == (1.0, 0.0, 0.0, 0.0)
    assert hash(b) == hash(Box("crate", (0.1, 0.2, 0.3), (1, 0, 0.9)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.size = (1.0, 1.0, 1.0)  # type: ignore[misc]
    with pytest.raises(SceneError, match=r"^size\[0\]: 0.0 is outside \(0, 5\]$"):
        Box("b", (0, 1, 1), (0, 0, 0))
    with pytest.raises(SceneError, match=r"^size\[2\]: 6.0 is outside"):
        Box("b", (1, 1, 6.0), (0, 0, 0))
    with pytest.raises(SceneError, match=r"^name: "):
        Box("", (1, 1, 1), (0, 0, 0))


def test_box_transform_matches_its_quaternion():
    half = math.sqrt(0.5)
    T = Box("b", (1, 1, 1), (1, 2, 3), (half, 0, 0, half)).transform()  # 90 deg about z
    assert T[:3, 3] == pytest.approx([1, 2, 3])
    assert T[:3, :3] @ np.array([1.0, 0, 0]) == pytest.approx([0, 1, 0])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=4, max_size=4).filter(lambda q: sum(x * x for x in q) > 1e-6))
def test_quaternion_normalisation_is_idempotent(q):
    once = Box("b", (1, 1, 1), (0, 0, 0), q).wxyz
    assert Box("b", (1, 1, 1), (0, 0, 0), once).wxyz == once  # bit-exact: save/load round trips stay equal
    assert math.isclose(sum(x * x for x in once), 1.0, rel_tol=0, abs_tol=1e-12)


def test_model_error_scalar_shorthand():
    assert ModelError(0.0, 1.2).mass_scale == (1.2,) * 7
    with pytest.raises(SceneError, match=r"^mass_scale\[1\]"):
        ModelError(0.0, [1, 20, 1, 1, 1, 1, 1])


def test_task_window_consistency():
    Task("t", "a", (Goal("b", (1, 2)), Goal("c", (1.5, 3))), duration=(0, 10))
    with pytest.raises(SceneError, match=r"^goals\[1\]\.window: \[0, 0.5\] ends before the earlier goals allow arrival \(1 s\)$"):
        Task("t", "a", (Goal("b", (1, 2)), Goal("c", (0, 0.5))))
    with pytest.raises(SceneError, match=r"^duration: .*starts after the last goal's window closes"):
        Task("t", "a", (Goal("b", (1, 2)),), duration=(5, 10))
    with pytest.raises(SceneError, match=r"^goals: a task needs at least one goal$"):
        Task("t", "a", ())


def _scene() -> Scene:
    return Scene(
        name="s",
        static=(Box("table", (1, 1, 0.05), (0.5, 0, 0.725)),),
        movable=(Box("crate", (0.1, 0.1, 0.1), (0.5, 0.3, 0.8)),),
        poses=(Pose.joints("home", [0, -1.9, 0, 3.1, 0, 0, 0]), Pose.tool("bin", (0.5, -0.3, 1.0), (0, 1, 0, 0)), Pose.joints("up", [0] * 7)),
        tasks=(Task("pick", "home", (Goal("bin", (0.5, 5)), Goal("up"))),),
        scenarios=(Scenario("swap", "pick", disturbances=(GoalChange(1.0, 0, "up"),)),),
    )


def test_lookups():
    s = _scene()
    assert s.pose("bin").is_tool_pose and not s.pose("home").is_tool_pose
    assert s.task("pick").start == "home" and s.scenario("swap").task == "pick"
    assert s.obstacle("crate") is s.movable[0]
    with pytest.raises(SceneError, match='no pose named "attic"'):
        s.pose("attic")
    assert s.pose_q("home").tolist() == [0, -1.9, 0, 3.1, 0, 0, 0]
    with pytest.raises(SceneError, match="has no IK solution yet"):
        s.pose_q("bin")
    assert not s.is_resolved


def test_equality_ignores_path_and_ik_solutions():
    s = _scene()
    t = dataclasses.replace(s, path=Path("/somewhere/else.toml")).with_pose(s.pose("bin"), q=[0.1] * 7)
    assert t == s and hash(t) == hash(s)
    assert t.is_resolved and t.pose_q("bin").tolist() == [0.1] * 7
    assert dataclasses.replace(s, name="other") != s


def test_ik_solutions_follow_pose_and_mount_edits():
    s = _scene().with_pose(Pose.tool("bin", (0.5, -0.3, 1.0), (0, 1, 0, 0)), q=[0.1] * 7)
    assert s.is_resolved
    assert s.with_movable(Box("crate", (0.1, 0.1, 0.1), (0.6, 0.3, 0.8))).is_resolved  # unrelated edit keeps it
    moved_pose = s.with_pose(Pose.tool("bin", (0.5, -0.2, 1.0), (0, 1, 0, 0)))
    assert not moved_pose.is_resolved  # the old answer belonged to the old target
    moved_robot = dataclasses.replace(s, robot=RobotSpec(mount_position=(0.1, 0, 0.75)))
    assert not moved_robot.is_resolved  # ... and to the old mount
    renamed = s.rename_pose("bin", "crate_bin")
    assert renamed.is_resolved and renamed.pose_q("crate_bin").tolist() == [0.1] * 7
    with pytest.raises(SceneError, match=r"IK solution\)\.q\[3\]: 3.5 is outside the joint limits"):
        s.with_pose(s.pose("bin"), q=[0, 0, 0, 3.5, 0, 0, 0])


def test_pose_edits():
    s = _scene()
    moved = s.with_pose(Pose.joints("up", [0.1] * 7))
    assert [p.name for p in moved.poses] == ["home", "bin", "up"] and moved.pose("up").q == (0.1,) * 7
    added = s.with_pose(Pose.joints("new", [0] * 7))
    assert added.poses[-1].name == "new"
    with pytest.raises(SceneError, match=r'task\[0\] "pick"\.goals\[0\]\.pose: "bin" is not a pose'):
        s.without_pose("bin")
    with pytest.raises(SceneError, match=r'scenario\[0\] "swap"\.disturbance\[0\]\.pose: "up" is not a pose'):
        dataclasses.replace(s, tasks=(Task("pick", "home", (Goal("bin", (0.5, 5)), Goal("home"))),)).without_pose("up")
    renamed = s.rename_pose("up", "top")
    assert renamed.task("pick").goals[1].pose == "top" and renamed.scenario("swap").disturbances[0].pose == "top"
    with pytest.raises(SceneError, match=r'pose\[2\] "home"\.name: "home" is already used'):
        s.rename_pose("up", "home")
    with pytest.raises(SceneError, match=r"joint limits"):
        s.with_pose(Pose.joints("bad", [0, 0, 0, -1.0, 0, 0, 0]))


def test_obstacle_edits():
    s = _scene()
    moved = s.with_movable(Box("crate", (0.1, 0.1, 0.1), (0.2, 0.3, 0.8)))
    assert moved.movable[0].position == (0.2, 0.3, 0.8) and len(moved.movable) == 1
    assert s.without_movable("crate").movable == ()
    with pytest.raises(SceneError, match='"table" is already used by static'):
        s.with_movable(Box("table", (0.1, 0.1, 0.1), (0, 0, 1)))
    assert s.without_static("table").static == ()
    with pytest.raises(SceneError, match="no movable obstacle"):
        s.without_movable("table")


def test_limits_may_only_tighten():
    hw = Limits()
    tight = dataclasses.replace(hw, velocity=hw.velocity * 0.5)
    assert RobotSpec(limits=tight).limits == tight
    with pytest.raises(SceneError, match=r"^limits\.torque\[0\]: 300.0 is above the hardware limit 150"):
        RobotSpec(limits=dataclasses.replace(hw, torque=np.r_[300.0, hw.torque[1:]]))
    with pytest.raises(SceneError, match=r"^limits\.position_lower\[3\]: -1.0 is below the hardware limit -0.9"):
        RobotSpec(limits=dataclasses.replace(hw, position_lower=np.r_[hw.position_lower[:3], -1.0, hw.position_lower[4:]]))


def test_counts_are_bounded():
    boxes = tuple(Box(f"b{i}", (0.1, 0.1, 0.1), (0, 0, 1)) for i in range(257))
    with pytest.raises(SceneError, match=r"^movable: 257 boxes is more than the limit of 256$"):
        Scene(name="s", movable=boxes)
    poses = tuple(Pose.joints(f"p{i}", [0] * 7) for i in range(100))
    assert scene_from_toml('[scene]\nname = "s"\n[roadmap]\nsamples = 4950\n').roadmap.samples == 4950
    with pytest.raises(SceneError, match=r"roadmap\.samples: 4950 samples \+ 100 poses is more than 5000"):
        Scene(name="s", poses=poses, roadmap=dataclasses.replace(Scene(name="s").roadmap, samples=4950))


def test_scene_rejects_wrong_member_types():
    with pytest.raises(SceneError, match=r"^pose\[0\]: expected poses, got a string"):
        Scene(name="s", poses=("home",))  # type: ignore[arg-type]
    with pytest.raises(SceneError, match=r"^movable\[0\]: expected boxes"):
        Scene(name="s", movable=(Pose.joints("p", [0] * 7),))  # type: ignore[arg-type]


def test_roadmap_planning_budgets_default_validate_and_load(tmp_path):
    from chekhov_app.roadmap.sampling_planner import PLANNERS
    from chekhov_app.scene import RoadmapParams
    from chekhov_app.scene.model import PLANNERS as SCENE_PLANNERS

    assert SCENE_PLANNERS == PLANNERS  # the scene's copy, kept so that loading a scene does not import OMPL
    rp = RoadmapParams()
    assert (rp.planner, rp.bridge_budget_s, rp.fallback_budget_s) == ("RRTConnect", 20.0, 1.0)
    assert RoadmapParams(bridge_budget_s=0).bridge_budget_s == 0.0  # 0 turns bridging off
    for kw, msg in (
        ({"planner": "RRTStar"}, r'^planner: "RRTStar" is not one of RRTConnect, RRT, PRM$'),
        ({"planner": 3}, r"^planner: expected a string, got an integer"),
        ({"bridge_budget_s": -1.0}, r"^bridge_budget_s: -1.0 is outside \[0, 3600\]$"),
        ({"bridge_budget_s": float("nan")}, r"^bridge_budget_s: nan is not a finite number$"),
        ({"fallback_budget_s": 0.0}, r"^fallback_budget_s: 0.0 is outside \(0, 3600\]$"),
        ({"fallback_budget_s": "1"}, r'^fallback_budget_s: expected a number, got a string "1"$'),
    ):
        with pytest.raises(SceneError, match=msg):
            RoadmapParams(**kw)
    text = '[scene]\nname = "s"\n[roadmap]\nplanner = "PRM"\nbridge_budget_s = 5\nfallback_budget_s = 0.25\n'
    rp = scene_from_toml(text).roadmap
    assert (rp.planner, rp.bridge_budget_s, rp.fallback_budget_s) == ("PRM", 5.0, 0.25)
    with pytest.raises(SceneError, match=r'^x.toml: roadmap.planner: "rrt" is not one of RRTConnect, RRT, PRM$'):
        scene_from_toml('[scene]\nname = "s"\n[roadmap]\nplanner = "rrt"\n', file="x.toml")
