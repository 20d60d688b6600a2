"""CollisionChecker against MuJoCo's own contact detection, plus the GJK warm-start regression."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.collision import CollisionChecker, ObstacleProbe
from chekhov_app.robot import load_robot
from chekhov_app.scene import Box, Cylinder, Sphere

MARGIN = 0.02
BAND = 2e-3  # coal and MuJoCo may disagree only when the true distance is this close to the margin


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _clutter(seed: int):
    rng = np.random.default_rng(seed)
    static = []
    for i in range(14):
        centre = np.array([0.0, 0.0, 1.1]) + rng.uniform([-0.9, -0.9, -0.5], [0.9, 0.9, 0.7])
        if np.linalg.norm(centre[:2]) < 0.2:
            centre[:2] += 0.3
        kind = i % 3
        wxyz = rng.normal(size=4)
        wxyz /= np.linalg.norm(wxyz)
        if kind == 0:
            static.append(Box(f"b{i}", tuple(rng.uniform(0.05, 0.3, 3)), tuple(centre), tuple(wxyz)))
        elif kind == 1:
            static.append(Sphere(f"s{i}", float(rng.uniform(0.04, 0.15)), tuple(centre)))
        else:
            static.append(Cylinder(f"c{i}", float(rng.uniform(0.03, 0.12)), float(rng.uniform(0.1, 0.4)), tuple(centre), tuple(wxyz)))
    movable = [Box("m0", (0.2, 0.15, 0.1), (0.5, 0.2, 1.2)), Box("m1", (0.1, 0.1, 0.4), (-0.3, 0.5, 1.0))]
    return static, movable


def test_agrees_with_mujoco_contacts_in_a_cluttered_scene(robot, mujoco_judge):
    static, movable = _clutter(1)
    checker = CollisionChecker(robot, static, movable, margin_m=MARGIN)
    judge = mujoco_judge(robot, checker, static, movable, MARGIN)
    rng = np.random.default_rng(7)
    lim = robot.limits
    Q = rng.uniform(lim.position_lower, lim.position_upper, (2500, 7))
    ours = checker.is_valid_batch(Q)
    theirs = np.array([judge(q) for q in Q])
    assert 0.2 < ours.mean() < 0.9, "the scene must be cluttered enough to exercise both outcomes"
    bad = np.flatnonzero(ours != theirs)
    for i in bad:
        # a disagreement is only acceptable at the margin boundary
        d_env = checker.clearance(Q[i])
        d_self = checker.self_clearance(Q[i])
        near = abs(d_env - MARGIN) < BAND or abs(d_self - checker.self_margin_m) < BAND
        assert near, f"config {i}: coal valid={ours[i]}, mujoco valid={theirs[i]}, clearance {d_env:.4f} m, self {d_self:.4f} m"
    assert len(bad) <= 0.01 * len(Q)


def test_deep_overlap_after_a_far_query_collides(robot):
    """GJK warm start regression: far query first, then a box dropped on the forearm's core."""
    far = Box("drop", (0.08, 0.08, 0.08), (3.0, 3.0, 3.0))
    checker = CollisionChecker(robot, (), [far], margin_m=0.0, self_collision=False, floor=False)
    q = np.array([0.3, 0.6, -0.2, 1.4, 0.1, 0.2, 0.0])
    assert checker.is_valid(q)
    # centre of the forearm capsule (link4) in the world
    T4 = robot.fk(q, frame="link4")
    centre = T4[:3, :3] @ np.array([0.0, 0.0, 0.135]) + T4[:3, 3]
    checker.move_obstacle("drop", centre)
    assert not checker.is_valid(q)
    probe = ObstacleProbe(robot, Box("drop", (0.08, 0.08, 0.08), tuple(centre)), 0.0)
    assert probe.collides(np.array([np.zeros(7), q]))[1]


def test_margin_is_respected(robot):
    q = np.zeros(7)
    tip = robot.fk(q, frame="tool")[:3, 3]
    checker = CollisionChecker(robot, (), [Box("b", (0.1, 0.1, 0.1), tuple(tip + [0, 0, 0.3]))], margin_m=0.05)
    d = checker.clearance(q)
    assert d > 0
    checker.move_obstacle("b", tip + [0, 0, 0.3 - (d - 0.04)])  # now 0.04 m away: inside the 0.05 margin
    assert not checker.is_valid(q)
    assert checker.clearance(q) == pytest.approx(0.04, abs=1e-6)
    checker.move_obstacle("b", tip + [0, 0, 0.3 - (d - 0.06)])
    assert checker.is_valid(q)


def test_add_remove_obstacles_and_bad_input(robot):
    checker = CollisionChecker(robot, margin_m=0.02)
    q = robot.home_q if hasattr(robot, "home_q") else np.zeros(7)
    q = np.asarray(q)
    tip = robot.fk(q, frame="tool")[:3, 3]
    assert checker.is_valid(q)
    checker.add_obstacle(Box("b", (0.1, 0.1, 0.1), tuple(tip)))
    assert not checker.is_valid(q)
    checker.remove_obstacle("b")
    assert checker.is_valid(q)
    with pytest.raises(ValueError, match="q"):
        checker.is_valid(np.zeros(6))
    with pytest.raises(ValueError, match="q"):
        checker.is_valid(np.full(7, np.nan))
    with pytest.raises(KeyError):
        checker.move_obstacle("nope", (0, 0, 0))
    with pytest.raises(ValueError, match="margin_m"):
        CollisionChecker(robot, margin_m=-1.0)


def test_self_collision_detected(robot):
    checker = CollisionChecker(robot, margin_m=0.0, floor=False)
    rng = np.random.default_rng(3)
    lim = robot.limits
    Q = rng.uniform(lim.position_lower, lim.position_upper, (400, 7))
    free = np.array([checker.self_collision_free(q) for q in Q])
    assert 0.0 < free.mean() < 1.0  # random folding poses hit the arm itself sometimes


@pytest.mark.parametrize("margin", [0.0, 0.02])
def test_box_dropped_on_any_link_centre_collides(robot, margin):
    """Drop boxes of many sizes exactly on each collision geom's centre, after a far query each time."""
    import pinocchio as pin

    gm = robot.geometry_model()
    gd = pin.GeometryData(gm)
    data = robot.model.createData()
    rng = np.random.default_rng(11)
    checker = CollisionChecker(robot, (), [Box("drop", (0.05, 0.05, 0.05), (3.0, 3.0, 3.0))], margin_m=margin,
                               self_collision=False, floor=False)
    misses = []
    for trial in range(300):
        size = float(rng.uniform(0.02, 0.3))
        checker.remove_obstacle("drop")
        checker.add_obstacle(Box("drop", (size,) * 3, tuple(rng.uniform(-3, 3, 3) + [0, 0, 6])))
        q = rng.uniform(robot.limits.position_lower, robot.limits.position_upper)
        assert checker.is_valid(q)  # far query first: this is what used to poison the next one
        pin.forwardKinematics(robot.model, data, q)
        pin.updateGeometryPlacements(robot.model, data, gm, gd)
        gi = int(rng.integers(2, len(gm.geometryObjects)))
        checker.move_obstacle("drop", gd.oMg[gi].translation.copy())
        if checker.is_valid(q):
            misses.append((gm.geometryObjects[gi].name, size))
    assert misses == []
