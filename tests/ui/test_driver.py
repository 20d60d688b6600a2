"""The kinematic preview driver plays a plan's reference exactly, holds its clock on delays, splices a
plan that starts at the node the arm heads to, and refuses pushes (it has no dynamics)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from chekhov_app.scene import Delay, Push
from chekhov_app.ui.driver import Driver, KinematicPreviewDriver


@pytest.fixture
def driver(wb):
    return KinematicPreviewDriver(wb.robot.mujoco_model(), wb.nodes[wb.node_names["home"]])


def _run(driver, seconds, dt=0.01):
    q = None
    for _ in range(int(round(seconds / dt))):
        q = driver.step(dt)
    return q


def test_is_a_driver(driver):
    assert isinstance(driver, Driver)


def test_plays_the_reference_into_mujoco_and_arrives(wb, driver):
    plan = wb.plan("above_bin", start="home")
    driver.set_plan(plan)
    t_half = 0.5 * plan.duration_s
    q = _run(driver, t_half)
    np.testing.assert_allclose(q, plan.at([plan.start_s + driver.state().t_s - plan.start_s])[0][0], atol=1e-12)
    # the MuJoCo state is the pose (qpos + mj_forward): the tool site agrees with pinocchio FK of q
    site = mujoco.mj_name2id(driver.model, mujoco.mjtObj.mjOBJ_SITE, "tool")
    np.testing.assert_allclose(driver.data.site_xpos[site], wb.robot.fk(q)[:3, 3], atol=1e-9)
    q = _run(driver, plan.duration_s)
    np.testing.assert_allclose(q, wb.nodes[wb.node_names["above_bin"]], atol=1e-9)
    events = driver.poll_events()
    kinds = [e.kind for e in events]
    assert kinds.count("done") == 1 and kinds[-1] == "done"
    assert kinds.count("arrival") == len(plan.nodes) - 2
    assert events[-1].node == wb.node_names["above_bin"]
    assert events[-1].actual_s == pytest.approx(events[-1].scheduled_s)
    assert not driver.state().running


def test_delay_holds_the_clock_and_arrives_late_by_the_delay(wb, driver):
    plan = wb.plan("ready", start="home")
    driver.set_plan(plan)
    _run(driver, 0.2)
    q_before = driver.step(0.0)
    ev = driver.apply(Delay(at_s=0.0, duration_s=0.5))
    assert ev.kind == "disturbance"
    np.testing.assert_array_equal(_run(driver, 0.4), q_before)  # held
    _run(driver, plan.duration_s + 0.5)
    done = [e for e in driver.poll_events() if e.kind == "done"][0]
    assert done.actual_s - done.scheduled_s == pytest.approx(0.5, abs=0.011)


def test_push_is_refused_with_a_reason(driver):
    ev = driver.apply(Push(at_s=0.0, link=4, force_n=(0.0, 50.0, 0.0)))
    assert ev.kind == "info" and "no dynamics" in ev.message


def test_a_plan_from_the_upcoming_node_is_spliced_there(wb, driver):
    plan = wb.plan("above_bin", start="home")
    assert len(plan.nodes) >= 3, "the test scene should route home -> above_bin through a sampled node"
    driver.set_plan(plan, seq=1)
    _run(driver, 0.3 * (plan.schedule.times_s[1] - plan.start_s))
    up = driver.state().upcoming_node
    assert up == plan.nodes[1]
    detour = wb.plan("ready", start=int(up))
    driver.set_plan(detour, seq=2)
    assert driver.state().plan_seq == 1  # still flying the first segment of the old plan
    _run(driver, plan.schedule.times_s[1] - plan.start_s)
    assert driver.state().plan_seq == 2
    _run(driver, detour.duration_s + 0.1)
    np.testing.assert_allclose(driver.step(0.0), wb.nodes[wb.node_names["ready"]], atol=1e-9)


def test_an_unrelated_plan_starts_now_and_none_holds(wb, driver):
    driver.set_plan(wb.plan("above_bin", start="home"))
    _run(driver, 0.3)
    q = driver.step(0.0)
    driver.set_plan(None)
    np.testing.assert_array_equal(_run(driver, 0.3), q)
    assert not driver.state().running
