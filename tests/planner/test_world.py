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


# ---------------------------------------------------------------------------------------- plans off the lock
# A plan held the live roadmap's one lock for its whole run (its local tubes, shortcuts, the sampling fallback),
# so every obstacle event, and the UI worker behind it, waited for the slowest plan in flight (issue 16's load
# test: the worker waited 9 s of 40 on it). A plan now holds the lock only for its graph searches and a final
# check. The plan is stopped inside its first tube on purpose (no timing luck) while another thread changes the
# world.

def _off_graph_start(wb, name: str) -> np.ndarray:
    """A valid configuration next to pose ``name`` but not on the graph (a plan from it builds local tubes)."""
    q0 = wb.nodes[wb.node_names[name]]
    for step in (0.02, 0.04, -0.02, -0.04):
        q = q0 + step
        if wb.is_valid(q):
            return q
    raise AssertionError(f"no valid configuration next to {name!r}")


def _hold_inside_plan(wb):
    """Make the next tube build wait until released: (inside: set once a plan is there, release)."""
    live = wb._live
    inside, release = threading.Event(), threading.Event()
    build = live.build_tube

    def held(qa, qb):
        inside.set()
        assert release.wait(30), "the test never released the plan"
        return build(qa, qb)

    live.build_tube = held
    return inside, release


def _plan_in_thread(wb, goal: str, start) -> tuple[threading.Thread, list]:
    out: list = []

    def run():
        try:
            out.append(wb.plan(goal, start=start))
        except Exception as err:  # handed to the test's assertion
            out.append(err)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t, out


def test_an_obstacle_event_does_not_wait_for_a_plan_in_flight(wb):
    names = sorted(wb.node_names)
    start = _off_graph_start(wb, names[0])
    inside, release = _hold_inside_plan(wb)
    planner, out = _plan_in_thread(wb, names[1], start)
    try:
        assert inside.wait(30), "the plan never built a local tube"
        moved = threading.Thread(target=wb.add_obstacle, args=(Box("e", (0.1, 0.1, 0.1), (0.9, 0.9, 1.5)),),
                                 daemon=True)
        moved.start()
        moved.join(5.0)
        waited = moved.is_alive()  # the code before: blocked on the lock the plan held
    finally:
        release.set()
    planner.join(30)
    moved.join(30)
    assert not waited, "an obstacle event waited for the plan in flight"
    assert out and not isinstance(out[0], Exception), out


def test_a_plan_the_world_invalidated_while_it_was_computed_is_planned_again(wb):
    """The final check under the lock: a box put onto the plan while it was computed sends it round again, and
    the plan handed out is flyable in the world of its return."""
    from chekhov_app.roadmap.edges import segment_samples

    names = sorted(wb.node_names)
    start = _off_graph_start(wb, names[0])
    plans = {g: wb.plan(g, start=start) for g in names[1:]}  # the plans the empty world gives
    goal = max(plans, key=lambda g: sum(e >= 0 for e in plans[g].edge_ids))
    free = plans[goal]
    graph = [j for j, e in enumerate(free.edge_ids) if e >= 0]
    assert graph, "the test needs a plan with a roadmap edge"
    j = graph[len(graph) // 2]
    mid = 0.5 * (free.waypoints[j] + free.waypoints[j + 1])
    spot = wb.robot.fk(mid)[:3, 3]
    inside, release = _hold_inside_plan(wb)
    retries = wb.planner.off_lock_retries
    planner, out = _plan_in_thread(wb, goal, start)
    try:
        assert inside.wait(30)
        rep = wb.add_obstacle(Box("f", (0.08, 0.08, 0.08), tuple(spot)))  # the plan in flight crosses it
    finally:
        wb._live.build_tube = type(wb._live).build_tube.__get__(wb._live)
        release.set()
    planner.join(60)
    assert int(free.edge_ids[j]) in set(rep.blocked.tolist())
    plan = out[0]
    if isinstance(plan, PlanningError):  # nothing goes round the box: a refusal for the world of now is right
        assert wb.planner.off_lock_retries > retries
        return
    assert not isinstance(plan, Exception), plan
    assert wb.planner.off_lock_retries == retries + 1  # the first answer was refused by the final check
    w = wb.edge_weights()
    for k, e in enumerate(plan.edge_ids):
        if e >= 0:
            assert np.isfinite(w[e]), f"segment {k} uses blocked edge {e}"
        else:
            S = segment_samples(plan.waypoints[k], plan.waypoints[k + 1], wb.resolution_rad)
            assert wb.segment_clear(S, from_start=k == 0), f"local segment {k} is not clear"


def test_a_resized_box_is_checked_at_its_new_size(wb):
    """``move_obstacle(size=)`` (a moving box planned around as its sweep) must resize the validity checker's box
    too (the code before moved it and kept the old size: a configuration inside the sweep counted as valid)."""
    q = wb.home_q
    tool = wb.robot.fk(q)[:3, 3]
    wb.add_obstacle(Box("g", (0.04, 0.04, 0.04), tuple(tool + np.array([0.0, 0.0, 0.45]))))
    assert wb.is_valid(q)
    wb.move_obstacle("g", tuple(tool + np.array([0.0, 0.0, 0.45])), size=(1.2, 1.2, 1.2))  # now it holds the tool
    assert not wb.is_valid(q)
