"""The arm's clock on its own thread (issue 16): the real Workbench, the MuJoCo plant under the executive and a real
viser server, with the sim thread, the replanner and the frame loop all running (``frame_loop=True``).

The races of the old code, each provoked deterministically (a lock held on purpose, not a lucky interleaving):

* an obstacle replan ran inside the driver lock, so a replan waiting on the Workbench froze the arm: here the
  Workbench is held busy for a second while an event that blocks the plan arrives, and the published sim time
  must keep advancing (old code: the plant clock stood still for the whole second);
* the frame loop stepped the sim under the driver lock, so anything holding that lock stopped the drawing: here
  the driver lock is held and the frame loop must keep drawing, and the sim thread must report that it fell
  behind instead of silently running slow.

Timing is asserted only as generous smoke bounds (a starved 2-core machine simulates well under real time);
every wait polls with a long timeout.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
import threading
import time

import numpy as np
import pytest

from chekhov_app.ui import ExecutiveDriver, WorkbenchApp
from chekhov_app.ui.sim import SimLoop

from ._wsclient import ViserWsClient


def wait_for(cond, what: str, timeout_s: float = 60.0, every_s: float = 0.02):
    deadline = time.monotonic() + timeout_s
    while True:
        value = cond()
        if value:
            return value
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(every_s)


@pytest.fixture
def rt(wb):
    """The app as ``chekhov serve`` runs it (real threads) on the executive flying roadmap paths."""
    app = WorkbenchApp(wb, port=0, driver=ExecutiveDriver(wb, shortcut=0)).start()
    yield app
    app.stop()


def fly_to(app, goal: str = "above_bin"):
    """Start a goto and wait until the executive flies a plan of >= 2 segments."""
    app.request_goto(goal)
    assert app.wait_idle(60)
    snap = wait_for(lambda: (s := app.sim.snapshot).running and s.plan is not None and s, "the arm to fly")
    assert snap.plan.n_segments >= 2
    return snap.plan


def spot_on(plan, robot, j: int) -> np.ndarray:
    t = 0.5 * (plan.schedule.times_s[j] + plan.schedule.times_s[j + 1])
    return robot.fk(plan.at([t])[0][0])[:3, 3]


def test_a_replan_waiting_for_the_workbench_does_not_freeze_the_sim(rt, wb):
    plan0 = fly_to(rt)
    rep = wb.move_obstacle("crate", spot_on(plan0, wb.robot, plan0.n_segments - 1))  # blocks a later segment
    assert rep.blocked.size > 0
    t0 = rt.sim.snapshot.t_s
    with wb.lock:  # the Workbench busy (as a long plan or restore keeps it): the replan cannot even start
        poster = threading.Thread(target=rt.driver.obstacle_event, args=(rep,))  # as the UI worker hands it over
        poster.start()
        time.sleep(1.0)
        moved = rt.sim.snapshot.t_s - t0
        poster.join(0.5)
        posted = not poster.is_alive()
    assert posted, "handing the event to the driver waited for the Workbench"
    assert moved > 0.2, f"the sim advanced {moved:.3f} s in 1 s of wall time while a replan waited"
    # once the Workbench is free the executive replans off the sim lock and flies around the box
    wait_for(lambda: rt.sim.snapshot.plan is not plan0, "the executive's new plan", 60)
    w = wb.edge_weights()
    assert all(e < 0 or math.isfinite(w[e]) for e in rt.sim.snapshot.plan.edge_ids)
    assert rt.driver.stats["under_lock"] == 0, rt.driver.replan_stats()
    pos, _ = rt.driver.plant.obstacle_pose("crate")  # the physics has the box where the planner has it
    np.testing.assert_allclose(pos, wb.obstacles["crate"].position, atol=1e-9)


def test_the_frame_loop_draws_while_the_sim_is_held_and_the_sim_reports_falling_behind(rt):
    fly_to(rt)
    behind0 = rt.sim.snapshot.behind
    with rt.driver._lock:  # the sim thread cannot step (as under a long in-step plan)
        seq0, frames0 = rt.sim.snapshot.seq, rt.frame_count
        time.sleep(0.6)
        frames, seq = rt.frame_count - frames0, rt.sim.snapshot.seq - seq0
    assert frames >= 3, f"the frame loop drew {frames} frames in 0.6 s while the sim was held"
    assert seq <= 1  # nothing was simulated meanwhile (at most the step that had already begun)
    snap = wait_for(lambda: (s := rt.sim.snapshot).behind > behind0 and s, "the sim to report it fell behind", 10)
    assert snap.dropped_s > 0.3
    wait_for(lambda: "fell behind" in rt._perf_text(), "the page to say so", 10)


def test_real_time_flight_reaches_the_goal_with_the_task_started_off_the_lock(rt, wb):
    fly_to(rt, "above_bin")
    wait_for(lambda: rt.task is None, "the goto to finish", 120)
    q_goal = wb.nodes[wb.node_names["above_bin"]]
    assert np.abs(rt.driver.plant.q - q_goal).max() < 0.05
    assert any("done" in e for e in rt.events)
    assert rt.driver.stats["under_lock"] == 0 and rt.driver.stats["served"] >= 1, rt.driver.replan_stats()


def test_dragging_onto_the_plan_in_real_time_replans_without_contact(rt, wb):
    plan0 = fly_to(rt)
    rt.request_move("crate", spot_on(plan0, wb.robot, 1))
    assert rt.wait_idle(30)
    wait_for(lambda: rt.sim.snapshot.plan is not plan0 or rt.task is None, "a replan", 60)
    wait_for(lambda: rt.task is None or rt.sim.snapshot.plan is None, "the goto to end", 120)
    assert len(rt.driver.plant.robot_obstacle_contacts()) == 0


def test_snapshots_are_immutable_values_and_keep_every_event(wb):
    from chekhov_app.ui import KinematicPreviewDriver

    driver = KinematicPreviewDriver(wb)
    sim = SimLoop(driver)
    driver.start_task(["above_bin"], goal_names=["above_bin"])
    snaps = [sim.advance(0.05) for _ in range(200)]
    last = snaps[-1]
    with pytest.raises(dataclasses.FrozenInstanceError):
        last.t_s = 0.0
    with pytest.raises(ValueError):
        last.q[0] = 1.0  # read-only copy
    assert not snaps[0].q is last.q and snaps[0].sim_s < last.sim_s
    events, lost = snaps[-1].events_after(0)
    assert lost == 0 and [n for n, _, _ in events] == list(range(1, last.event_count + 1))
    assert events[-1][2].kind == "done"
    sim.paused = True
    assert sim.advance(1.0).sim_s == last.sim_s  # paused: the clock stands


def test_an_obstacle_event_sends_only_the_changed_roadmap_chunks(wb):
    app = WorkbenchApp(wb, port=0, frame_loop=False, edge_chunk=16).start()
    try:
        rm = app.roadmap
        assert len(rm.chunks) > 8

        async def scenario():
            async with ViserWsClient(app.port) as c:
                n0 = len(c.messages)
                blocked0 = rm.blocked_pairs.copy()
                app.request_move("crate", np.array(wb.obstacles["crate"].position) + (0.0, -0.08, 0.06))
                assert app.wait_idle(20)
                await asyncio.sleep(0.5)
                return c.messages[n0:], blocked0

        msgs, blocked0 = asyncio.run(asyncio.wait_for(scenario(), 60))
        flipped = np.flatnonzero(rm.blocked_pairs != blocked0)
        assert len(flipped), "the move should change some edges"
        want = {f"/roadmap/edges/{k}" for k in np.unique(flipped // 16)}
        sent = {m["name"] for m in msgs if str(m.get("name", "")).startswith("/roadmap/")}
        assert sent == want, (sorted(sent), sorted(want))
        assert len(sent) < len(rm.chunks)
        rep = wb.last_report
        assert rep.blocked.size + rep.freed.size > 0
        np.testing.assert_array_equal(rm.blocked_pairs, np.isin(np.arange(len(rm.pairs)),
                                                                rm.edge_pair[wb.blocked_edges()]))
    finally:
        app.stop()


# ------------------------------------------------------------------------------------------ the races of the load
# Found by the load test (issue 16), each provoked here by holding a lock on purpose.

def test_planning_is_read_in_one_piece_with_the_replanners_hand_over():
    """The replanner takes an obstacle change out of its inbox and marks itself busy in one step under its
    condition; ``planning`` read without it could fall between the two and tell the page that the plan was current
    while the replan had just begun (the code before: False here)."""
    from chekhov_app.ui.executive_driver import ExecutiveDriver as Driver

    drv = Driver.__new__(Driver)  # only the replanner's hand-over state: no plant is needed to provoke the race
    drv._cv, drv._pending, drv._busy = threading.Condition(), [], False
    drv._inbox = {"crate": object()}
    halfway = threading.Event()
    seen: list[bool] = []

    def hand_over():  # what ``_replanner`` does under the condition, slowed down between its two steps
        with drv._cv:
            drv._inbox.clear()
            halfway.set()
            time.sleep(0.3)
            drv._busy = True

    t = threading.Thread(target=hand_over)
    t.start()
    assert halfway.wait(5)
    seen.append(drv.planning)
    t.join(5)
    assert seen == [True], "planning was read between the inbox hand-over and the busy mark"


def test_the_worker_takes_driver_events_without_waiting_for_the_sim_lock(wb):
    """The UI worker polls the driver's events after every obstacle event; it waited for the sim lock, which the
    executive's in-step plans held for up to a second under load (the code before: blocked the whole hold)."""
    drv = ExecutiveDriver(wb)
    held, release = threading.Event(), threading.Event()

    def hold():
        with drv._lock:
            held.set()
            release.wait(10)

    holder = threading.Thread(target=hold)
    holder.start()
    assert held.wait(5)
    got: list = []
    poller = threading.Thread(target=lambda: got.append(drv.poll_events()), daemon=True)
    poller.start()
    poller.join(2.0)
    blocked = poller.is_alive()
    release.set()
    holder.join(5)
    poller.join(5)
    assert not blocked, "poll_events waited for the sim lock"
    assert got == [[]]


def test_retries_while_stopped_are_planned_on_the_replanner_not_in_the_sim_step(rt, wb):
    """A stopped executive retries planning every 0.25-2 s; inside ``step`` each retry's plans (the whole fallback
    ladder, 0.1-1 s under load) held the sim lock (the code before: every retry counted as an in-step plan)."""
    from chekhov_app.executive.modes import Mode

    plan0 = fly_to(rt)
    goal_q = wb.nodes[plan0.nodes[-1]]
    wb.move_obstacle("crate", wb.robot.fk(goal_q)[:3, 3])  # onto the goal: no plan reaches it any more
    rt.driver.obstacle_event(wb.last_report)
    wait_for(lambda: rt.driver.mode is Mode.STOPPED, "the executive to stop (no plan to its goal)", 90)
    ex = rt.driver.ex
    in_step0 = rt.driver.replan_stats()["in_step_plans"]
    tries = {ex._last_retry_s}
    wait_for(lambda: (tries.add(ex._last_retry_s), len(tries) >= 3)[1], "two retries while stopped", 90)
    assert rt.driver.mode is Mode.STOPPED
    assert rt.driver.replan_stats()["in_step_plans"] == in_step0, rt.driver.replan_stats()
