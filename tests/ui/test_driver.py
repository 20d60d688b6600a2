"""The preview driver is the executive on a kinematic plant: the arm is exactly where the reference puts it, the
executive's goal events come out, a delay withholds a dispatch, a push is refused (no dynamics), None stops."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.executive.modes import Mode
from chekhov_app.scene import Delay, Push
from chekhov_app.ui.driver import Driver
from chekhov_app.ui.executive_driver import ExecutiveDriver, KinematicPreviewDriver


@pytest.fixture
def driver(wb):
    return KinematicPreviewDriver(wb, shortcut=0)


def _run(driver, seconds, dt=0.01):
    q = None
    for _ in range(int(round(seconds / dt))):
        q = driver.step(dt)
    return q


def test_is_a_driver(driver):
    assert isinstance(driver, Driver) and driver.plans_itself


def test_both_drivers_offer_every_call_the_app_makes(wb, driver):
    """The protocol names the task-level calls the app makes (start_task, plan, obstacle_event, change_goal, mode,
    on_error): a driver missing one is not a Driver."""
    mujoco_driver = ExecutiveDriver(wb, shortcut=0)
    for d in (driver, mujoco_driver):
        assert isinstance(d, Driver)
        assert d.mode is Mode.IDLE and d.plan() is None and d.on_error is None

    class NoTaskCalls:  # the old four-call protocol only
        name = "bare"
        step, set_plan, apply, poll_events, state = (driver.step, driver.set_plan, driver.apply,
                                                     driver.poll_events, driver.state)

    assert not isinstance(NoTaskCalls(), Driver)


def test_flies_the_reference_exactly_and_reports_the_goal(wb, driver):
    driver.start_task(["above_bin"], goal_names=["above_bin"])
    plan = driver.plan()
    assert plan is not None and driver.mode is Mode.FLYING
    _run(driver, 0.5 * plan.duration_s)
    ex = driver.ex
    # the arm takes each cycle's reference: it is one 1 ms cycle behind it (<= peak speed x 1 ms), never more
    peak = float(np.abs(np.diff(plan.at(np.linspace(plan.start_s, plan.end_s, 2001))[0], axis=0)).max()
                 / (plan.duration_s / 2000))
    assert ex.log.max_tracking_error_rad <= peak * 1e-3 * 1.05 and not ex.log.escalations
    _run(driver, plan.duration_s)
    np.testing.assert_allclose(driver.plant.q, wb.nodes[wb.node_names["above_bin"]], atol=1e-9)
    kinds = [e.kind for e in driver.poll_events()]
    assert kinds == ["goal", "done"] and driver.mode is Mode.DONE
    assert driver.state().running is False


def test_delay_withholds_the_next_dispatch(wb, driver):
    driver.start_task(["above_fixture", "above_bin"], goal_names=["above_fixture", "above_bin"])
    assert driver.plan().n_segments >= 2
    ev = driver.apply(Delay(at_s=0.0, duration_s=0.5))
    assert ev.kind == "disturbance" and ev.message == "delay 0.5 s"
    while driver.mode is not Mode.HOLD:
        driver.step(0.001)
        assert driver.plant.t < 20.0
    q = driver.plant.q
    np.testing.assert_array_equal(_run(driver, 0.4), q)  # at rest on the waypoint while the hold lasts
    _run(driver, 0.2)
    assert driver.mode is Mode.FLYING and not np.array_equal(driver.plant.q, q)


def test_push_is_refused_with_a_reason(driver):
    ev = driver.apply(Push(at_s=0.0, link=4, force_n=(0.0, 50.0, 0.0)))
    assert ev.kind == "info" and "no dynamics" in ev.message


def test_none_stops_the_task_and_the_arm_holds(wb, driver):
    driver.start_task(["above_bin"], goal_names=["above_bin"])
    _run(driver, 0.3)
    q = driver.step(0.0)
    driver.set_plan(None)
    np.testing.assert_array_equal(_run(driver, 0.3), q)
    assert driver.plan() is None and not driver.state().running
