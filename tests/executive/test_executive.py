"""The executive's last rungs on the real plant: going as far as it can, waiting, resuming, yielding.

The shipped scenarios (tests/headless/test_runner.py) cover absorb, reschedule and replan; these cover what
happens when no plan reaches every goal, and a stopped arm that is pushed.
"""

from dataclasses import replace

import numpy as np
import pytest

from chekhov_app.headless.runner import RunSpec, run
from chekhov_app.scene import Goal, ObstacleMove, Push, Scenario, Task, load_scene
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
