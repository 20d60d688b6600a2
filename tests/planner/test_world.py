"""The World (planner/world.py): one owner of the obstacles, change notifications in event order, and the
facade's split (no arm state on the Workbench)."""

import threading
from dataclasses import replace

import numpy as np
import pytest

from chekhov_app import Box, Workbench
from chekhov_app.errors import PlanningError
from chekhov_app.planner.world import ObstacleEvent, UpdateReport


@pytest.fixture(scope="module")
def roadmap(scene, tmp_path_factory):
    small = replace(scene, roadmap=replace(scene.roadmap, samples=120, seed=5))
    return small, Workbench(small, cache_dir=tmp_path_factory.mktemp("cache")).roadmap


@pytest.fixture()
def wb(roadmap):
    scene, rm = roadmap
    return Workbench(scene, roadmap=rm, restore="inline")


def test_subscribers_hear_every_change_once_in_order_and_can_leave(wb):
    heard: list[UpdateReport] = []
    leave = wb.world.subscribe(heard.append)
    a = wb.add_obstacle(Box("a", (0.2, 0.2, 0.2), (0.5, 0.1, 1.0)))
    m = wb.move_obstacle("a", (0.5, -0.2, 1.0))
    r = wb.remove_obstacle("a")
    assert heard == [a, m, r]
    assert [h.event for h in heard] == [ObstacleEvent.ADD, ObstacleEvent.MOVE, ObstacleEvent.REMOVE]
    assert [h.seq for h in heard] == sorted(h.seq for h in heard)
    leave()
    wb.add_obstacle(Box("b", (0.2, 0.2, 0.2), (0.5, 0.1, 1.0)))
    assert len(heard) == 3


def test_a_subscriber_runs_outside_the_lock(wb):
    """A subscriber that plans (as a plant or a view would) from another thread must not deadlock."""
    results = []

    def replan(report):
        t = threading.Thread(target=lambda: results.append(wb.is_valid(wb.home_q)))
        t.start()
        t.join(10)
        assert not t.is_alive(), "the subscriber ran under the World's lock"

    wb.world.subscribe(replan)
    wb.add_obstacle(Box("c", (0.1, 0.1, 0.1), (0.9, 0.9, 1.5)))
    assert results == [True]


def test_a_failed_change_notifies_no_one(wb):
    heard = []
    wb.world.subscribe(heard.append)
    with pytest.raises(ValueError, match="no movable obstacle 'ghost'"):
        wb.move_obstacle("ghost", (0, 0, 0))
    assert heard == []


def test_the_facade_keeps_no_arm_state(wb):
    """``current_q`` (written from seven places without the lock) is gone: a plan names its start."""
    assert not hasattr(wb, "current_q")
    with pytest.raises(PlanningError) as err:
        wb.plan_route(["ready"], start=None)
    assert err.value.reason == "bad_input" and "start" in str(err.value)
    names = sorted(wb.node_names)
    plan = wb.plan(names[1], start=names[0])
    np.testing.assert_array_equal(plan.waypoints[0], wb.nodes[wb.node_names[names[0]]])


def test_world_owns_the_obstacles_the_planner_reads(wb):
    box = Box("d", (0.3, 0.3, 0.3), (0.5, 0.0, 1.0))
    before = wb.obstacles  # the scene's own movable boxes
    wb.add_obstacle(box)
    assert wb.obstacles == wb.world.obstacles == {**before, "d": box}
    wb.world.obstacles.clear()  # a copy: the World keeps its own
    assert "d" in wb.obstacles
    assert wb.scene.movable[-1] == box  # the scene view composes the authoring side and the World
