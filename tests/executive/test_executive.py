"""The executive's last rungs on the real plant: going as far as it can, waiting, resuming, yielding.

The shipped scenarios (tests/headless/test_runner.py) cover absorb, reschedule and replan; these cover what
happens when no plan reaches every goal, and a stopped arm that is pushed.
"""

from dataclasses import replace

import numpy as np
import pytest

from chekhov_app.executive.modes import Mode
from chekhov_app.headless.runner import RunSpec, run
from chekhov_app.scene import Box, Freeze, Goal, ObstacleAdd, ObstacleMove, Push, Scenario, Task, load_scene
from chekhov_app.workbench import Workbench

GOALS = ("above_bin", "handover")


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    scene = load_scene("scenes/wam_table.toml")
    wb = Workbench(scene, cache_dir=tmp_path_factory.mktemp("cache"))
    return scene, wb, wb.checkpoint()


def _run(world, disturbances, name):
    scene, wb, clean = world
    wb.rollback(clean)
    task = Task(name, "ready", tuple(Goal(g) for g in GOALS))
    sc = Scenario(name, name, "", tuple(disturbances))
    report, ex = run(replace(scene, tasks=(*scene.tasks, task), scenarios=(sc,)), RunSpec(scenario=name, trace_every=0),
                     workbench=wb)
    return report, ex, wb


def _buried(wb):
    tool = wb.robot.fk(wb.nodes[wb.node_names[GOALS[1]]])[:3, 3]
    return ObstacleMove(at_s=0.2, name="crate", position=tuple(float(x) for x in tool))


def test_a_blocked_later_goal_does_not_stop_the_earlier_one(world):
    scene, wb, _ = world
    r, ex, wb = _run(world, [_buried(wb)], "buried")
    assert [g["reached"] for g in r["goals"]] == [True, False]
    assert r["outcome"] == "stopped" and r["contact_count"] == 0
    assert any(e["event"] == "partial_plan" for e in r["events"])
    waits = [e for e in r["escalations"]["events"] if e["level"] == "stop"]
    assert waits and GOALS[1] in waits[-1]["reason"]
    # Parked at the first goal, at rest, and the retries back off instead of planning 4 times a second.
    assert np.abs(ex.plant.q - wb.nodes[wb.node_names[GOALS[0]]]).max() < 0.02
    assert r["final_state"]["max_speed_rad_s"] < 0.01
    assert ex._retry_period > 1.0


def test_clearing_the_goal_resumes_the_task(world):
    scene, wb, _ = world
    r, ex, _ = _run(world, [_buried(wb), ObstacleMove(at_s=9.0, name="crate", position=(0.6, -0.9, 0.2))], "cleared")
    assert r["outcome"] == "completed" and all(g["reached"] for g in r["goals"])
    assert r["goals"][1]["arrival_s"] > 9.0 and r["contact_count"] == 0
    assert any(e["level"] == "resume" for e in r["escalations"]["events"])


def test_a_stopped_arm_that_is_pushed_yields_and_rests_where_it_was_left(world):
    scene, wb, _ = world
    r, ex, _ = _run(world, [_buried(wb), Push(at_s=12.0, link=4, force_n=(0.0, 60.0, 0.0), duration_s=0.3)], "shoved")
    assert r["outcome"] == "stopped"
    assert any(e["event"] == "stop_yield" for e in r["events"])
    assert r["final_state"]["max_speed_rad_s"] < 0.01 and r["final_state"]["inside_limits"]
    assert r["last_saturated_s"] is None or r["last_saturated_s"] < 13.0


def _flying(world, start="ready"):
    from chekhov_app.executive.executive import Executive
    from chekhov_app.sim import Plant

    scene, wb, clean = world
    wb.rollback(clean)
    plant = Plant(wb.robot, wb.scene, seed=0)
    q0 = np.asarray(wb.nodes[wb.node_names[start]], float)
    plant.reset(q0)  # the executive plans from the plant's arm (it never reads the Workbench's current_q)
    return wb, plant, Executive(wb, plant, trace_every=0)


def test_a_shove_after_arrival_is_held_off_and_the_arm_returns_to_its_goal(world):
    wb, plant, ex = _flying(world)
    ex.start(["above_fixture"], goal_names=["above_fixture"])
    while not ex.done and plant.t < 20:
        ex.step()
    ex.push(4, (0.0, 400.0, 0.0), duration_s=1.0)  # saturates the motors for the whole second
    t_end = plant.t + 5.0
    while plant.t < t_end:
        ex.step()
    goal = wb.nodes[wb.node_names["above_fixture"]]
    assert ex.log.outcome == "completed" and ex.mode is Mode.DONE  # a finished task is not "held": it holds its goal
    # back at the goal (it was left 2.2 rad away before the fix); dry wrist friction holds J7 ~0.02 rad off at rest
    assert np.abs(plant.q - goal).max() < 0.05 and np.abs(plant.qd).max() < 0.05


def test_a_goal_change_during_a_withheld_dispatch_waits_for_the_hold(world):
    wb, plant, ex = _flying(world)
    ex.start(["above_fixture", "above_bin"], goal_names=["above_fixture", "above_bin"])
    ex.delay(3.0)
    while plant.t < 20 and not any(e["event"] == "dispatch_withheld" for e in ex.log.events):
        ex.step()
    hold_end = ex._dispatch_hold_until
    for _ in range(100):
        ex.step()
    q_before = plant.q.copy()
    ex.change_goal(1, "left_drop")
    while plant.t < hold_end - 0.01:
        ex.step()
    assert np.abs(plant.q - q_before).max() < 0.01  # the new plan waits out the delay, it does not fly unmonitored
    while not ex.done and plant.t < 30:
        ex.step()
    assert ex.done and all(g.reached for g in ex.log.goals) and ex.log.goals[1].name == "left_drop"


def test_a_goal_the_arm_starts_at_is_reached_at_once(world):
    wb, plant, ex = _flying(world)
    ex.start(["ready", "above_bin"], start="ready", goal_names=["ready", "above_bin"])
    assert ex.plan.goal_events[0] == 0 and ex.log.goals[0].reached and ex.log.goals[0].arrival_s == 0.0
    while not ex.done and plant.t < 20:
        ex.step()
    assert ex.done and all(g.reached for g in ex.log.goals)


def test_a_start_inside_the_margin_is_not_replanned_by_every_far_obstacle_event(world):
    """The local tube out of the margin band is re-checked by the rule it was planned by (backing out is fine)."""
    wb, plant, ex = _flying(world)
    rng = np.random.default_rng(1)
    q = None
    for _ in range(400):  # a configuration inside the margin band, touching nothing, near a node
        a = wb.nodes[wb.node_names[str(rng.choice(list(wb.node_names)))]]
        d = rng.normal(size=7)
        d /= np.abs(d).max()
        for s in np.linspace(0.0, 1.5, 151)[1:]:
            c = a + s * d
            if not wb.robot.limits.within_position(c):
                break
            if not wb.is_valid(c):
                if 0.0 < wb.clearance(c) < wb.margin_m:
                    q = c
                break
        if q is not None:
            break
    assert q is not None
    plant.reset(q)
    ex.start(["above_bin"], goal_names=["above_bin"])
    assert ex.plan.edge_ids[0] == -1
    parcel = np.asarray(wb.obstacles["parcel"].position)
    k = 0
    while not ex.done and plant.t < 15:
        ex.step()
        k += 1
        if k % 20 == 0:  # a far obstacle nudged every 20 ms
            wb.move_obstacle("parcel", tuple(parcel + [0.0, 0.0, 0.0005 * (k // 20 % 2)]))
            ex.obstacle_event(wb.last_report, "parcel")
    assert ex.done, [e.reason for e in ex.log.escalations[-3:]]
    assert sum("parcel" in e.reason for e in ex.log.escalations) == 0


def test_bad_shortcut_count_is_a_one_line_error(world):
    from chekhov_app.executive.executive import Executive
    from chekhov_app.sim import Plant

    scene, wb, _ = world
    for bad in (-1, "30", 1.5, True):
        with pytest.raises(ValueError, match=r"^shortcut: expected a number of tries >= 0, got "):
            Executive(wb, Plant(wb.robot, wb.scene), shortcut=bad)


# ------------------------------------------------------------------------- the task's deadline after elapsed time


def _task_run(world, disturbances, name):
    """The shipped pick-and-place task (duration [5, 18] s, goal windows) under ``disturbances``."""
    scene, wb, clean = world
    wb.rollback(clean)
    sc = Scenario(name, "pick_and_place", "", tuple(disturbances))
    return run(replace(scene, scenarios=(sc,)), RunSpec(scenario=name, trace_every=0), workbench=wb)


def test_a_replan_after_the_tasks_minimum_duration_keeps_rescheduling(world):
    """Issue 17: after a replan at 5.065 s the task's [5, 18] s became [-0.065, 12.935] s for the next reschedule,
    which raised ValueError. The window left is [0, 12.935] s; the ladder goes on and the deadline holds."""
    report, ex = _task_run(world, [ObstacleAdd(5.065, Box("cube", (0.146, 0.146, 0.146), (0.499, -0.180, 1.094)))],
                           "issue17")
    assert report["outcome"] == "completed" and "error" not in report
    after = [e for e in ex.log.escalations if e.t_s >= 5.065]
    # the cube lands on the path: the arm replans at once, or stops and replans (which one depends on where the
    # schedule has the arm at 5.065 s); either way a plan is made after the minimum duration and the ladder goes on
    assert after[0].level in ("replan", "stop") and any(e.level == "replan" for e in after) and len(after) > 1
    assert report["deadline"]["met"] and report["deadline"]["missed_at_s"] is None
    assert not any(e["event"] == "deadline_missed" for e in report["events"])


def test_a_missed_deadline_is_reported_and_the_goals_are_still_flown(world):
    """Held past the task's 18 s deadline: reported once (event, report), never a negative window; the arm
    goes on to its goals late instead of stopping or raising."""
    report, ex = _task_run(world, [Freeze(at_s=2.5, duration_s=16.0)], "held_past_deadline")
    assert report["outcome"] == "completed" and "error" not in report
    assert all(g["reached"] for g in report["goals"])
    missed = [e for e in report["events"] if e["event"] == "deadline_missed"]
    assert len(missed) == 1 and missed[0]["t_s"] > 18.0 and "task duration [5, 18] s" in missed[0]["reason"]
    dl = report["deadline"]
    assert dl["met"] is False and dl["total_s"] > 18.0 and dl["missed_at_s"] == pytest.approx(missed[0]["t_s"])
    assert any(e["event"] == "window_missed" for e in report["events"])  # the bin's [3.5, 12] s went too
    assert report["final_state"]["inside_limits"] and report["final_state"]["max_speed_rad_s"] < 0.05


def test_a_contact_lasting_one_control_cycle_is_recorded(world):
    """Contacts are read every cycle from MuJoCo's own list (they were sampled every 10th cycle): a box that
    touches the arm for one step, at a cycle that is no multiple of 10, is in the log with its time."""
    wb, plant, ex = _flying(world)
    ex.start(["above_fixture"], goal_names=["above_fixture"])
    for _ in range(123):
        ex.step()
    elbow = plant.mj_data.xpos[plant.mj_model.body("link4").id].copy()
    plant.add_obstacle(Box("blip", (0.2, 0.2, 0.2), tuple(elbow)))  # the plant only: the planner never hears of it
    t_touch = plant.t
    ex.step()
    plant.remove_obstacle("blip")
    for _ in range(20):
        ex.step()
    assert ex.log.contact_count >= 1 and {c["obstacle"] for c in ex.log.contacts} == {"obstacle_blip"}
    assert {round(c["t_s"], 9) for c in ex.log.contacts} == {round(t_touch, 9)}  # the state the step began from
    assert len(ex.log.contact_episodes) == 1


# ------------------------------------------------------------------------- what mypy found (typed executive)


def test_a_goal_reached_without_an_arrival_time_meets_no_window():
    """``GoalRecord.arrival_s`` is optional: a record marked reached without a time (built by hand; the executive
    sets both) judged its window by comparing None and raised TypeError in the report's ``to_dict``."""
    from chekhov_app.executive.executive import GoalRecord

    g = GoalRecord("above_bin", (1.0, 4.0), reached=True)
    assert g.met is False and g.to_dict()["met"] is False
    assert GoalRecord("above_bin", None, reached=True).met is True  # no window: reached is enough
    assert GoalRecord("above_bin", (1.0, 4.0), reached=True, arrival_s=2.0).met is True


def test_a_push_on_a_plant_without_dynamics_is_a_one_line_error(world):
    """The kinematic preview has no ``push`` (``protocols.Plant`` leaves it out): Executive.push on it raised
    AttributeError from inside; it now says what it cannot do (Session.handle refuses such a push before this)."""
    from chekhov_app.executive.executive import Executive
    from chekhov_app.sim.kinematic import KinematicPlant

    _, wb, _ = world
    ex = Executive(wb, KinematicPlant(wb.robot, wb.scene), trace_every=0)
    with pytest.raises(TypeError, match=r"^push: KinematicPlant has no dynamics to push"):
        ex.push(4, (0.0, 10.0, 0.0))
    assert not any(e["event"] == "push" for e in ex.log.events)
