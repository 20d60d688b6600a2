"""executive.Session: one run for every front. The same scenario headless and through the UI's driver logs the same
escalations and arrivals; every disturbance dataclass is dispatched by its type; nothing reads or writes the
Workbench's arm configuration (the race of seven writers of ``wb.current_q`` without its lock cannot come back)."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.executive.modes import Mode
from chekhov_app.executive.session import Session
from chekhov_app.headless.runner import RunSpec, run
from chekhov_app.scene import (Box, Delay, Freeze, GoalChange, ModelError, Noise, ObstacleAdd, ObstacleMove,
                               ObstacleRemove, Push, load_scene)
from chekhov_app.ui.executive_driver import ExecutiveDriver
from chekhov_app.workbench import Workbench

SCENE = "scenes/wam_table.toml"


class GuardedWorkbench(Workbench):
    """A real Workbench that fails any read or write of ``current_q`` once armed (construction may set it)."""

    armed = False

    def __setattr__(self, name, value):
        if name == "current_q" and self.armed:
            raise AssertionError("wb.current_q written: the arm's configuration is the plant's, not the planner's")
        super().__setattr__(name, value)

    def __getattribute__(self, name):
        if name == "current_q" and object.__getattribute__(self, "armed"):
            raise AssertionError("wb.current_q read: every plan call must name its start")
        return super().__getattribute__(name)


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCENE)


@pytest.fixture(scope="module")
def roadmap(scene, tmp_path_factory):
    return Workbench(scene, cache_dir=tmp_path_factory.mktemp("cache")).roadmap


def _ui_run(scene, roadmap, name: str, sim_s: float) -> ExecutiveDriver:
    """The scenario through the UI's driver (its session), stepped cycle by cycle as the sim thread would, with the
    disturbances handed over the way the page hands them (goal changes via change_goal, the rest via apply)."""
    sc = next(s for s in scene.scenarios if s.name == name)
    task = scene.task(sc.task)
    wb = Workbench(scene, roadmap=roadmap)
    drv = ExecutiveDriver(wb, q0=wb.nodes[wb.node_names[task.start]])
    goals = [g.pose for g in task.goals]
    drv.start_task(goals, duration=task.duration, windows={i: g.window for i, g in enumerate(task.goals) if g.window},
                   goal_names=goals)
    pending = sorted(sc.disturbances, key=lambda d: d.at_s)
    while drv.plant.t < sim_s - 1e-9:
        while pending and pending[0].at_s <= drv.plant.t + 1e-9:
            d = pending.pop(0)
            if isinstance(d, GoalChange):
                drv.change_goal(d.goal, d.pose)
            else:
                drv.apply(d)
        drv.step(drv.plant.dt_s)
    return drv


@pytest.mark.parametrize("name", ["push_medium", "delay", "goal_change", "obstacle_cross"])
def test_the_same_scenario_headless_and_through_the_ui_session_logs_the_same(scene, roadmap, name):
    report, ex = run(scene, RunSpec(scenario=name, trace_every=0), workbench=Workbench(scene, roadmap=roadmap))
    assert report["outcome"] == "completed"
    drv = _ui_run(scene, roadmap, name, report["sim_s"])
    ui = drv.ex.log
    assert [e.to_dict() | {"latency_s": 0} for e in ui.escalations] == [
        e | {"latency_s": 0} for e in report["escalations"]["events"]]
    assert [g.to_dict() for g in ui.goals] == report["goals"]
    assert [p["nodes"] for p in ui.plans] == [p["nodes"] for p in report["plans"]]
    assert drv.mode is Mode.DONE and np.allclose(drv.plant.q, report["final_state"]["q_rad"], atol=1e-9)


def _started(scene, roadmap, wb_cls=Workbench) -> Session:
    wb = wb_cls(scene, roadmap=roadmap)
    task = scene.task("pick_and_place")
    s = Session.mujoco(wb, wb.nodes[wb.node_names[task.start]], spare_slots=1, trace_every=0)
    s.start_task(task)
    s.step(200)
    return s


def test_every_disturbance_dataclass_is_dispatched_by_its_type(scene, roadmap):
    s = _started(scene, roadmap)
    wb, plant = s.wb, s.plant
    mass0 = plant.mj_model.body_mass.copy()
    box = Box("dropped", (0.1, 0.1, 0.1), (0.6, -0.6, 1.4))
    parcel = tuple(np.asarray(wb.obstacles["parcel"].position) + (0.0, 0.0, 0.05))
    events = [Push(at_s=0.2, link=4, force_n=(0.0, 10.0, 0.0)), Delay(at_s=0.2, duration_s=0.1),
              Freeze(at_s=0.2, duration_s=0.05), GoalChange(at_s=0.2, goal=1, pose="left_drop"),
              ObstacleMove(at_s=0.2, name="crate", position=(0.6, 0.6, 1.5)),
              ObstacleMove(at_s=0.2, name="parcel", position=parcel, duration_s=0.1),
              ObstacleAdd(at_s=0.2, box=box), ObstacleRemove(at_s=0.2, name="dropped"),
              ModelError(at_s=0.2, mass_scale=1.1), Noise(at_s=0.2, q_std_rad=1e-4)]
    done = [s.handle(e) for e in events]
    assert all(h.acted for h in done)
    log = s.ex.log.events
    assert [e["event"] for e in log if e["event"].startswith("scenario:")] == [f"scenario:{e.kind}" for e in events]
    assert any(e["event"] == "push" and e["link"] == 4 for e in log) and any(e["event"] == "delay" for e in log)
    assert plant.held == "brake"  # the freeze holds the arm now
    assert s.ex.log.goals[1].name == "left_drop"
    np.testing.assert_allclose(plant.obstacle_pose("crate")[0], wb.obstacles["crate"].position)  # forwarded once
    assert "dropped" not in plant.obstacle_names and "dropped" not in wb.obstacles
    heavier = plant.mj_model.body_mass > mass0 * 1.05
    assert heavier.sum() == 7  # the seven links, 10 % heavier
    assert plant.noise_rad == 1e-4
    assert s.moving  # the parcel glides in the plant; the planner hears where it is at the perception rate
    s.step(150)
    assert not s.moving
    # the planner has the pose of the last perception sample (the runner's rule: at most one cycle of motion short)
    np.testing.assert_allclose(wb.obstacles["parcel"].position, parcel, atol=1e-3)
    with pytest.raises(TypeError, match="not a disturbance: str"):
        s.handle("push")


def test_the_session_never_touches_the_workbench_arm_configuration(scene, roadmap):
    """Regression (issue 16): wb.current_q was written from seven places (executive, drivers, runner, bench) with no
    lock. Headless and in the UI's driver the executive plans from the plant's state, naming every start."""
    wb = GuardedWorkbench(scene, roadmap=roadmap)
    wb.armed = True
    report, _ = run(scene, RunSpec(scenario="push_large", trace_every=0), workbench=wb)
    assert report["outcome"] == "completed" and report["escalations"]["replan"] >= 1, report.get("error")
    drv = ExecutiveDriver(wb, q0=wb.nodes[wb.node_names["ready"]])
    drv.start_task(["above_bin"], goal_names=["above_bin"])
    plan = drv.plan()
    t = 0.5 * (plan.schedule.times_s[0] + plan.schedule.times_s[-1])
    drv.obstacle_event(wb.move_obstacle("crate", tuple(wb.robot.fk(plan.at([t])[0][0])[:3, 3])))
    for _ in range(3000):
        drv.step(0.001)
    assert drv.ex.log.escalations and drv.ex.log.escalations[0].level in ("replan", "stop")


def test_a_model_error_on_the_kinematic_preview_is_refused_like_a_push(scene, roadmap):
    """The preview's plant has no dynamics (no ``set_model_error``, no ``push``): a ModelError event raised
    AttributeError out of ``Session.handle`` (mypy found it once the plant was typed); it is refused with a line."""
    wb = Workbench(scene, roadmap=roadmap)
    s = Session.kinematic(wb, wb.nodes[wb.node_names[scene.task("pick_and_place").start]])
    for event, kind in ((ModelError(at_s=0.0, mass_scale=1.1), "model_error"),
                        (Push(at_s=0.0, link=4, force_n=(0.0, 10.0, 0.0)), "push")):
        done = s.handle(event)
        assert not done.acted and done.message.startswith(f"{kind}: ignored by the kinematic preview (no dynamics)")
    assert s.handle(Noise(at_s=0.0, q_std_rad=1e-4)).acted  # accepted (the preview measures exactly)


def test_a_moving_box_is_planned_around_as_the_volume_it_sweeps(scene, roadmap):
    """While the plant glides a box, the planner holds the box swept over PREDICT_S at its perceived velocity (a
    retreat made against where it is now ran into where it went next: obstacle_cross's 1373 contacts with the
    faster schedule); when the glide ends the box is itself again, where it stopped."""
    from chekhov_app.executive.session import OBSTACLE_EVERY, PREDICT_S

    wb = Workbench(scene, roadmap=roadmap, restore="inline")
    s = Session.mujoco(wb, wb.home_q)
    s.start(["ready"])
    true = wb.obstacles["parcel"]
    target = (true.position[0], true.position[1] + 0.5, true.position[2])
    s.handle(ObstacleMove(0.0, "parcel", target, None, 1.0))
    s.step(5 * OBSTACLE_EVERY)  # 0.1 s into the glide: 0.5 m/s along +y
    seen = wb.obstacles["parcel"]
    ahead = 0.5 * PREDICT_S
    assert seen.size[1] == pytest.approx(true.size[1] + ahead, abs=0.02)
    assert seen.size[0] == pytest.approx(true.size[0], abs=1e-6) and seen.size[2] == pytest.approx(true.size[2], abs=1e-6)
    pos, _ = s.plant.obstacle_pose("parcel")
    assert seen.position[1] == pytest.approx(pos[1] + ahead / 2, abs=0.02)  # centred half the sweep ahead
    s.step(1000)  # past the glide's end
    end = wb.obstacles["parcel"]
    assert end.size == true.size and np.allclose(end.position, target, atol=1e-6)
