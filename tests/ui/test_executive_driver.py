"""The workbench on the real driver: the MuJoCo plant flown by the motion executive (it plans and replans
itself). The UI hands it the task and the obstacle events and draws and lists what it does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chekhov_app.ui import ExecutiveDriver, WorkbenchApp


@pytest.fixture
def ex_ui(wb):
    a = WorkbenchApp(wb, port=0, driver=ExecutiveDriver(wb), frame_loop=False).start()
    yield a
    a.stop()


def settle(app):
    assert app.wait_idle(30)


def run_until(app, cond, max_s=40.0, dt=0.05, at=None):
    t = 0.0
    while not cond():
        assert t < max_s, "condition not reached in simulated time"
        if at is not None and at[0] <= t < at[0] + dt:
            at[1]()
        app.tick(dt)
        settle(app)
        t += dt
    return t


def fly_for(app, seconds, dt=0.05):
    for _ in range(int(round(seconds / dt))):
        app.tick(dt)
        settle(app)


def test_the_executive_flies_the_task_and_reports_arrivals(ex_ui, wb):
    ex_ui.request_run("pick_and_place")
    settle(ex_ui)
    assert ex_ui.plan is not None and ex_ui.plan is ex_ui.driver.plan()
    run_until(ex_ui, lambda: ex_ui.task is None)
    goals = wb.scene.task("pick_and_place").goals
    assert len(ex_ui.metrics.arrivals) == len(goals)
    for (_, scheduled, actual), g in zip(ex_ui.metrics.arrivals, goals):
        assert abs(actual - scheduled) < 0.2  # tracked in real physics, not replayed
        if g.window:
            assert g.window[0] - 0.05 <= actual <= g.window[1] + 0.05
    q_goal = wb.nodes[wb.node_names[goals[-1].pose]]
    assert np.abs(ex_ui.driver.plant.q - q_goal).max() < 0.05


def test_a_push_is_applied_to_the_plant_and_escalations_are_listed(ex_ui, wb):
    ex_ui.request_run("pick_and_place")
    settle(ex_ui)
    run_until(ex_ui, lambda: ex_ui.task.phase == "task")
    fly_for(ex_ui, 0.5)
    ex_ui.request_push(4, (0.0, 150.0, 0.0), 0.15)
    settle(ex_ui)
    assert any("disturbance: push link 4" in e for e in ex_ui.events)
    run_until(ex_ui, lambda: ex_ui.task is None)
    assert max(ex_ui.metrics.track_err) > 0.0
    assert any(e.split(" ", 1)[1].startswith("escalation:") for e in ex_ui.events)


def test_dragging_a_box_onto_the_executives_plan_moves_it_in_the_physics_and_replans(wb):
    # Roadmap paths, not shortcuts: on this 60-sample roadmap the straight goto passes over the base, where the
    # crate cuts every path; segment 1 of the roadmap path is a spot with a way around.
    ex_ui = WorkbenchApp(wb, port=0, driver=ExecutiveDriver(wb, shortcut=0), frame_loop=False).start()
    try:
        _drag_onto_plan(ex_ui, wb)
    finally:
        ex_ui.stop()


def _drag_onto_plan(ex_ui, wb):
    ex_ui.request_goto("above_bin")
    settle(ex_ui)
    plan0 = ex_ui.plan
    assert plan0 is not None and plan0.n_segments >= 2
    t = 0.5 * (plan0.schedule.times_s[1] + plan0.schedule.times_s[2])
    spot = wb.robot.fk(plan0.at([t])[0][0])[:3, 3]
    ex_ui.request_move("crate", spot)
    settle(ex_ui)
    pos, _ = ex_ui.driver.plant.obstacle_pose("crate")
    np.testing.assert_allclose(pos, spot, atol=1e-9)
    # segment 1 of the plan is blocked now: the executive replanned, and the UI draws its new plan
    assert ex_ui.plan is ex_ui.driver.plan() and ex_ui.plan is not plan0
    w = wb.edge_weights()
    assert all(e < 0 or math.isfinite(w[e]) for e in ex_ui.plan.edge_ids)
    assert ex_ui.status_text.startswith(wb.last_report.summary())
    run_until(ex_ui, lambda: ex_ui.task is None)
    assert len(ex_ui.driver.plant.robot_obstacle_contacts()) == 0
