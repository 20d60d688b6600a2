"""`chekhov run --headless --report` always writes its report: the issue 17 repro, a failure inside a run, bad input.

The scene is a copy of the shipped one with test scenarios appended, next to a copy of its compiled roadmap (the
cache key leaves scenarios out), so each run starts from the cache as a user's second run would.
"""

import argparse
import copy
import json
import shutil
from dataclasses import replace

import pytest

from chekhov_app.cli import main
from chekhov_app.headless.cli import RunExit, execute
from chekhov_app.headless.runner import Outcome, RunSpec, run
from chekhov_app.roadmap.roadmap import cache_stem
from chekhov_app.scene import Push, Scenario, load_scene
from chekhov_app.workbench import Workbench

SCENE = "scenes/wam_table.toml"
REPRO = """
[[scenario]]
name = "late_cube"
task = "pick_and_place"
description = "issue 17: a 0.146 m cube on the fixture-to-bin route at 5.065 s"

[[scenario.disturbance]]
kind = "obstacle_add"
at_s = 5.065
name = "cube"
size = [0.146, 0.146, 0.146]
position = [0.499, -0.180, 1.094]
"""
# Far outside anything the arm survives: the wrist spins at ~2000 rad/s and the controller's torque stops being
# finite. The scene format accepted it until its push bounds (chekhov_app/scene/disturbance.py); now it is refused
# as bad input, and the run that fails inside is given this push past the format's check (a fault injected).
WRENCH = """
[[scenario]]
name = "wrench"
task = "pick_and_place"

[[scenario.disturbance]]
kind = "push"
at_s = 0.5
link = 7
force_n = [2000.0, 2000.0, 2000.0]
torque_nm = [500.0, 500.0, 500.0]
duration_s = 10.0
"""


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    shipped = load_scene(SCENE)
    Workbench(shipped)  # loads (or compiles) the shipped scene's cache
    (d / ".cache").mkdir()
    stem = cache_stem(shipped)
    for suffix in (".npz", ".json"):
        shutil.copy(stem.parent / (stem.name + suffix), d / ".cache" / (stem.name + suffix))
    path = d / "wam_table.toml"
    path.write_text(open(SCENE).read() + REPRO)
    return path


def _run(scene_file, tmp_path, scenario, *extra):
    out = tmp_path / "r.json"
    code = main(["run", str(scene_file), "--scenario", scenario, "--headless", "--report", str(out), *extra])
    return code, json.loads(out.read_text())


def test_the_issue_repro_through_the_cli_completes_with_its_report(scene_file, tmp_path, capsys):
    """It ended in `ValueError: total_s: need finite 0 <= d_min <= d_max (got [-0.065, 12.935])` and no report."""
    code, r = _run(scene_file, tmp_path, "late_cube", "--trace")
    assert code == RunExit.OK, r.get("error")
    assert r["outcome"] == "completed" and "error" not in r
    assert r["escalations"]["replan"] >= 1  # the cube blocked the plan at 5.065 s
    assert r["final_state"]["inside_limits"] and r["final_state"]["max_speed_rad_s"] < 0.05
    assert r["deadline"]["window_s"] == [5.0, 18.0] and r["deadline"]["met"] == (r["deadline"]["total_s"] <= 18.0)
    assert len(r["trace"]["t_s"]) == len(r["trace"]["q_rad"]) > 100  # --trace keeps the joint traces
    assert "Traceback" not in capsys.readouterr().err


def test_a_wrench_past_the_push_bounds_is_refused_as_bad_input(tmp_path, capsys):
    path = tmp_path / "wrench.toml"
    path.write_text(open(SCENE).read() + WRENCH)
    code, r = _run(path, tmp_path, "wrench")
    assert code == RunExit.BAD_INPUT and r["outcome"] == "error"
    assert r["error"] == (f'{path}: scenario[{len(load_scene(SCENE).scenarios)}] "wrench".disturbance[0]'
                          ".force_n[0]: 2000.0 is outside [-1000, 1000]")
    assert "Traceback" not in capsys.readouterr().err


def _injected_wrench():
    """The shipped scene plus a scenario with WRENCH's push, which the format refuses, set past its check."""
    push = Push(at_s=0.5, link=7, force_n=(0.0, 0.0, 0.0))
    for name, value in (("force_n", (2000.0,) * 3), ("torque_nm", (500.0,) * 3), ("duration_s", 10.0)):
        object.__setattr__(push, name, value)
    scene = copy.copy(load_scene(SCENE))  # not ``replace``: the scene's own check refuses the push too (its motors)
    object.__setattr__(scene, "scenarios", (*scene.scenarios, Scenario("wrench", "pick_and_place", "", (push,))))
    return scene


def test_a_failure_inside_a_run_still_writes_the_report_and_exits_non_zero(monkeypatch):
    """Through the CLI's run path (``execute``, given the scene: no scene file can hold this push any more, and the
    scene's own check of a push against the robot's motors is switched off so the run meets it)."""
    import chekhov_app.scene.model as scene_model

    monkeypatch.setattr(scene_model, "check_push", lambda *args: None)
    args = argparse.Namespace(scene=SCENE, scenario="wrench", headless=True, trace=False, plot=None, report=None)
    r, _, code = execute(args, scene=_injected_wrench())
    assert code == RunExit.ERROR
    assert r["outcome"] == "error" and r["scenario"] == "wrench"
    # one line: the exception, the innermost frame of the package (function, file:line), the message
    assert r["error"].startswith("ValueError in ") and "(chekhov_app/" in r["error"] and "not finite" in r["error"]
    assert "\n" not in r["error"] and r["error_trace"]
    assert r["sim_s"] > 0.5 and r["goals"] and r["escalations"]["events"] is not None  # what was collected so far


def test_an_unknown_scenario_writes_an_error_report(scene_file, tmp_path, capsys):
    code, r = _run(scene_file, tmp_path, "nope")
    assert code == RunExit.BAD_INPUT
    assert r["outcome"] == "error" and "no scenario 'nope'" in r["error"] and r["reason"] == "bad_input"
    assert "Traceback" not in capsys.readouterr().err


def test_the_runner_reports_what_failed_inside_a_run(scene_file):
    r, ex = run(load_scene(scene_file), RunSpec(scenario="late_cube", seed=-1))
    assert r["outcome"] == Outcome.ERROR and ex is None
    assert r["error"].startswith("ValueError in __init__ (chekhov_app/sim/plant.py:") and "seed" in r["error"]
    assert r["goals"][0]["reached"] is False and r["escalations"]["replan"] == 0
