"""sim.KinematicPlant (the UI preview's plant): the arm takes the pose it is told to follow each step, a freeze
holds it, nothing pushes it, and its boxes move like the MuJoCo plant's (at once, or in a straight line)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chekhov_app.scene import Box, load_scene
from chekhov_app.sim.kinematic import KinematicPlant
from chekhov_app.robot import load_robot


@pytest.fixture(scope="module")
def plant_parts():
    scene = load_scene("scenes/wam_table.toml")
    return load_robot(scene), scene


def test_follows_the_reference_one_step_at_a_time_and_a_freeze_holds(plant_parts):
    robot, scene = plant_parts
    p = KinematicPlant(robot, scene)
    p.reset(np.zeros(7))
    assert p.kinematic and not p.pushable and p.held is None
    target = np.full(7, 0.1)
    p.follow(target, np.full(7, 0.5))
    p.step(np.zeros(7))
    np.testing.assert_array_equal(p.q, target)
    np.testing.assert_array_equal(p.encoders(), target)  # measured exactly
    assert p.t == pytest.approx(p.dt_s) and np.all(p.qd == 0.5)
    p.step(np.ones(7))  # nothing to follow: stays, at rest
    np.testing.assert_array_equal(p.q, target)
    assert np.all(p.qd == 0.0) and np.all(p.applied_tau == 1.0)
    p.freeze(0.0105)
    for _ in range(10):
        p.follow(np.zeros(7), np.zeros(7))
        p.step(np.zeros(7))
        np.testing.assert_array_equal(p.q, target)  # held where it was
    assert p.held == "brake"
    p.follow(np.zeros(7), np.zeros(7))
    p.step(np.zeros(7))
    np.testing.assert_array_equal(p.q, np.zeros(7))
    assert p.held is None and not p.in_contact and p.step_contacts() == [] and math.isinf(p.min_clearance_m(0.1))


def test_boxes_jump_or_glide(plant_parts):
    robot, scene = plant_parts
    p = KinematicPlant(robot, scene)
    p.add_obstacle(Box("b", (0.1, 0.1, 0.1), (0.0, 0.0, 1.0)))
    with pytest.raises(ValueError, match="already in the plant"):
        p.add_obstacle(Box("b", (0.1, 0.1, 0.1), (0.0, 0.0, 1.0)))
    p.move_obstacle("b", (0.2, 0.0, 1.0), duration_s=0.01)
    for _ in range(5):
        p.step(np.zeros(7))
    np.testing.assert_allclose(p.obstacle_pose("b")[0], (0.1, 0.0, 1.0), atol=1e-9)
    for _ in range(6):
        p.step(np.zeros(7))
    np.testing.assert_allclose(p.obstacle_pose("b")[0], (0.2, 0.0, 1.0), atol=1e-12)
    p.move_obstacle("b", (0.3, 0.0, 1.0))
    np.testing.assert_allclose(p.obstacle_pose("b")[0], (0.3, 0.0, 1.0))
    p.remove_obstacle("b")
    assert "b" not in p.obstacle_names and set(o.name for o in scene.static) <= set(p.obstacle_names)
