"""The sampling fallback (planner/fallback.py through Workbench.plan_route): a box that cuts every graph path while
free space still has a way gets a plan of checked local tubes, MuJoCo finds it clear, the executive flies it, and
what it found is learned; a fallback that finds nothing says why in one line."""

from dataclasses import replace

import numpy as np
import pytest

from chekhov_app import Box, PlanningError, Workbench
from chekhov_app.headless.runner import RunSpec, run
from chekhov_app.planner import PlanSource
from chekhov_app.scene import Goal, Scenario, Task, load_scene


@pytest.fixture(scope="module")
def small_table(tmp_path_factory):
    """120 samples: sparse enough that a 0.2-0.35 m box cuts some pose pairs apart."""
    scene = load_scene("scenes/wam_table.toml")
    scene = replace(scene, roadmap=replace(scene.roadmap, samples=120, seed=5))
    cache = tmp_path_factory.mktemp("cache")
    return scene, Workbench(scene, cache_dir=cache, keep_learned=False).roadmap


def _cut(wb, rng, tries=400):
    """A (start, goal, box) whose box cuts the graph while both poses stay free and the fallback finds a way."""
    names = sorted(wb.node_names)
    for _ in range(tries):
        a, b = (str(x) for x in rng.choice(names, 2, replace=False))
        _, Q = wb.plan(b, start=a, fallback_s=0).sample(0.05)
        P = wb.robot.fk_batch(Q, "tool")[:, :3, 3]
        s = float(rng.uniform(0.15, 0.35))
        box = Box("cutter", (s, s, s), tuple(float(v) for v in P[len(P) // 2] + rng.uniform(-0.05, 0.05, 3)))
        wb.add_obstacle(box)
        try:
            if wb.is_valid(wb.nodes[wb.node_names[a]]) and wb.is_valid(wb.nodes[wb.node_names[b]]):
                try:
                    wb.plan(b, start=a, fallback_s=0)
                except PlanningError as err:
                    assert err.reason == "blocked"
                    plan = wb.plan(b, start=a, fallback_s=2.0)
                    return a, b, box, plan
        except PlanningError:
            pass
        wb.remove_obstacle("cutter")
    pytest.fail("no box among the candidates cut the graph with a way around it")


def test_a_box_that_cuts_the_graph_gets_a_fallback_plan_mujoco_finds_clear(small_table, mujoco_min_distance):
    scene, rm = small_table
    wb = Workbench(scene, roadmap=rm)
    a, b, box, plan = _cut(wb, np.random.default_rng(4))
    assert plan.source == PlanSource.FALLBACK and set(plan.edge_ids) == {-1}
    np.testing.assert_allclose(plan.waypoints[0], wb.nodes[wb.node_names[a]], atol=1e-12)
    np.testing.assert_allclose(plan.waypoints[-1], wb.nodes[wb.node_names[b]], atol=1e-12)
    assert all(t.valid for t in plan.tubes)
    _, Q = plan.sample(0.01)
    assert all(wb.segment_clear(np.array([q])) for q in Q[::5])  # the flown reference, not just the waypoints
    assert mujoco_min_distance(wb, Q) >= 0.5 * wb.margin_m
    # Learned: the same query is now a graph answer over the learned nodes, and cheaper than the first.
    assert wb.learned_nodes >= 1
    again = wb.plan(b, start=a)
    assert again.source == PlanSource.LEARNED and -1 not in again.edge_ids


def test_the_executive_flies_a_fallback_plan_without_contact(small_table):
    """The box stands there from the start, so the executive's first plan must come from the fallback; MuJoCo
    (contacts checked every control cycle) finds the flight clean, and the report counts the plan's source."""
    scene, rm = small_table
    probe = Workbench(scene, roadmap=rm)
    a, b, box, _ = _cut(probe, np.random.default_rng(4))
    task = Task("cut", a, (Goal(b),))
    sc = Scenario("cut", "cut", "a box cuts every roadmap path", ())
    world = replace(scene, movable=(*scene.movable, box), tasks=(*scene.tasks, task), scenarios=(sc,))
    report, _ = run(world, RunSpec(scenario="cut", trace_every=0), workbench=Workbench(world, roadmap=rm))
    assert report["outcome"] == "completed" and all(g["reached"] for g in report["goals"])
    assert report["contact_count"] == 0
    assert report["plan_sources"]["fallback"] >= 1, report["plan_sources"]


def test_a_fallback_that_finds_nothing_says_why_in_one_line(small_table):
    scene, rm = small_table
    wb = Workbench(scene, roadmap=rm)
    a, b, box, _ = _cut(wb, np.random.default_rng(4))
    fresh = Workbench(scene, roadmap=rm, learn=False)
    fresh.add_obstacle(box)
    with pytest.raises(PlanningError) as e:
        fresh.plan(b, start=a, fallback_s=1e-9)
    msg = str(e.value)
    assert e.value.reason == "no_path_found" and "\n" not in msg
    assert "RRTConnect" in msg and "1e-09 s budget" in msg
    with pytest.raises(PlanningError, match=r"fallback_s: expected a number in \[0, 3600\]"):
        fresh.plan(b, start=a, fallback_s=-1)
