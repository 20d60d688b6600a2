"""Shipped scenarios on the real MuJoCo plant: what each rung of the disturbance ladder must do."""

import json
import subprocess
import sys

import pytest

from chekhov_app.headless.runner import RunSpec, run, write_report
from chekhov_app.scene import load_scene
from chekhov_app.workbench import Workbench

SCENE = "scenes/wam_table.toml"


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCENE)


@pytest.fixture(scope="module")
def roadmap(scene, tmp_path_factory):
    return Workbench(scene, cache_dir=tmp_path_factory.mktemp("cache")).roadmap


@pytest.fixture(scope="module")
def reports(scene, roadmap):
    out = {}
    for sc in scene.scenarios:
        out[sc.name] = run(scene, RunSpec(scenario=sc.name), workbench=Workbench(scene, roadmap=roadmap))[0]
    return out


def _windows_met(r):
    return all(g["reached"] and g["met"] for g in r["goals"])


def test_nominal_meets_its_windows_without_escalating_beyond_absorb(reports):
    r = reports["nominal"]
    assert r["outcome"] == "completed" and _windows_met(r)
    assert r["escalations"]["reschedule"] == 0 and r["escalations"]["replan"] == 0


def test_small_push_is_absorbed_without_rescheduling(reports):
    r = reports["push_small"]
    assert r["outcome"] == "completed" and _windows_met(r)
    assert r["escalations"]["reschedule"] == 0 and r["escalations"]["replan"] == 0
    assert r["max_tracking_error_rad"] > reports["nominal"]["max_tracking_error_rad"]  # the push was felt


def test_delay_is_rescheduled_and_windows_hold(reports):
    r = reports["delay"]
    assert r["outcome"] == "completed" and _windows_met(r)
    assert r["escalations"]["reschedule"] >= 1 and r["escalations"]["replan"] == 0


def test_obstacle_on_the_active_edge_causes_a_replan_and_no_contact(reports):
    for name in ("obstacle_cross", "box_drop"):
        r = reports[name]
        assert r["escalations"]["replan"] >= 1, name
        assert r["contact_count"] == 0, name
        assert r["outcome"] == "completed", name


def test_goal_change_replans_to_the_new_goal(reports):
    r = reports["goal_change"]
    assert r["outcome"] == "completed" and r["escalations"]["replan"] >= 1
    assert r["goals"][1]["name"] == "left_drop" and r["goals"][1]["reached"]


def test_infeasible_deadline_is_reported_with_its_reason(reports):
    r = reports["infeasible_deadline"]
    assert r["outcome"] == "infeasible" and r["reason"] == "deadline_too_short"
    assert "shortest achievable" in r["message"]


def test_no_contact_in_any_shipped_scenario_and_report_is_complete(reports, tmp_path):
    keys = {"goals", "escalations", "contacts", "min_clearance_m", "max_tracking_error_rad", "torque_saturation_s",
            "replan_latency_s", "real_time_factor"}
    for name, r in reports.items():
        assert keys <= set(r), name
        assert r["contacts"] == [], name
        write_report(r, tmp_path / f"{name}.json")
        assert json.loads((tmp_path / f"{name}.json").read_text())["scenario"] == name


def test_cli_writes_report_and_plots(tmp_path):
    out = tmp_path / "r.json"
    p = subprocess.run([sys.executable, "-m", "chekhov_app.cli", "run", SCENE, "--scenario", "nominal", "--headless",
                        "--report", str(out), "--plot", str(tmp_path / "plots")], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert json.loads(out.read_text())["outcome"] == "completed"
    assert (tmp_path / "plots" / "joints.png").stat().st_size > 10_000
    bad = subprocess.run([sys.executable, "-m", "chekhov_app.cli", "run", SCENE, "--scenario", "nope", "--headless"],
                         capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and "no scenario 'nope'" in bad.stderr and "Traceback" not in bad.stderr


def test_shortcut_plans_finish_sooner_than_roadmap_paths(scene, roadmap):
    short, ex_s = run(scene, RunSpec(scenario="nominal", trace_every=0), workbench=Workbench(scene, roadmap=roadmap))
    graph, ex_g = run(scene, RunSpec(scenario="nominal", trace_every=0, shortcut=False),
                      workbench=Workbench(scene, roadmap=roadmap))
    assert short["outcome"] == graph["outcome"] == "completed" and _windows_met(short) and _windows_met(graph)
    assert all(e >= 0 for e in ex_g.plan.edge_ids)  # roadmap edges only
    assert -1 in ex_s.plan.edge_ids and ex_s.plan.n_segments < ex_g.plan.n_segments
    last = lambda r: r["goals"][-1]["arrival_s"]  # noqa: E731
    assert last(short) < last(graph)
    assert short["contact_count"] == graph["contact_count"] == 0
