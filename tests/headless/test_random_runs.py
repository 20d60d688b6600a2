"""Seeded randomized headless runs inside the documented disturbance envelope (docs/reliability.md).

Each run: a random two-goal task from ``ready`` with windows sized from its own undisturbed plan (+3 s slack
per goal), plus a random mix of one push (0.1 s; <= 40 N on links 2-4, <= 10 N on the wrist links 5-6), a dispatch delay (<= 0.5 s), a goal
change to another pose, and a movable box carried somewhere away from the task's poses. Judged by MuJoCo: no
robot-obstacle contact in any run; windows met in >= 99 % of runs; every miss is explained by an escalation.
The quick variant runs 20 seeds; ``-m slow`` runs 200.
"""

from dataclasses import replace

import numpy as np
import pytest

from chekhov_app.headless.runner import RunSpec, run
from chekhov_app.scene import Box, Delay, Goal, GoalChange, ObstacleMove, Push, Scenario, Task, load_scene
from chekhov_app.workbench import Workbench

POSES = ("above_fixture", "fixture_left", "above_bin", "left_drop", "handover")
SLACK_S = 3.0
# Sideways 0.1 s pushes the tube absorbs (bench executive: link 4 absorbs up to 40 N); the light wrist links move
# far more per newton, so their envelope is smaller.
PUSH_ENVELOPE_N = {2: 40.0, 3: 40.0, 4: 40.0, 5: 10.0, 6: 10.0}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    scene = load_scene("scenes/wam_table.toml")
    wb = Workbench(scene, cache_dir=tmp_path_factory.mktemp("cache"))
    return scene, wb, wb.checkpoint()


def _random_run(scene, wb, clean, seed):
    rng = np.random.default_rng(seed)
    wb.rollback(clean)
    g = [str(x) for x in rng.choice(POSES, 2, replace=False)]
    nominal = wb.plan_route(g, start="ready")
    arrive = [float(nominal.schedule.times_s[k]) for k in nominal.goal_events]
    goals = tuple(Goal(p, (0.0, t + SLACK_S * (i + 1))) for i, (p, t) in enumerate(zip(g, arrive)))
    task = Task(f"rand{seed}", "ready", goals)
    ds = []
    kinds = rng.random(4) < (0.7, 0.4, 0.3, 0.5)
    if kinds[0]:
        link = int(rng.integers(2, 7))
        f = rng.uniform(5.0, PUSH_ENVELOPE_N[link]) * rng.choice([-1.0, 1.0])
        ds.append(Push(at_s=float(rng.uniform(0.3, arrive[0])), link=link, force_n=(0.0, float(f), 0.0), duration_s=0.1))
    if kinds[1]:
        ds.append(Delay(at_s=float(rng.uniform(0.2, arrive[0])), duration_s=float(rng.uniform(0.1, 0.5))))
    if kinds[2]:
        other = [p for p in POSES if p not in g]
        ds.append(GoalChange(at_s=float(rng.uniform(0.5, arrive[0])), goal=1, pose=str(rng.choice(other))))
    if kinds[3]:
        # The box never sweeps through the arm: its path keeps 0.3 m from every link along the undisturbed
        # motion and from the task's poses (a box thrown onto the arm is a collision no planner can prevent).
        _, Q = nominal.sample(0.1)
        arm = np.concatenate([wb.robot.fk_batch(Q, f)[:, :3, 3] for f in ("link3", "link4", "link5", "link6", "tool")])
        keep = np.concatenate([arm, [wb.robot.fk(wb.nodes[wb.node_names[p]])[:3, 3] for p in (*POSES, "ready")]])
        start = np.asarray(wb.obstacles["crate"].position)
        for _ in range(200):
            pos = np.array([rng.uniform(0.2, 0.9), rng.uniform(-0.7, 0.7), rng.uniform(0.85, 1.4)])
            sweep = start + np.linspace(0, 1, 12)[:, None] * (pos - start)
            if np.linalg.norm(keep[None] - sweep[:, None], axis=2).min() > 0.3:
                ds.append(ObstacleMove(at_s=float(rng.uniform(0.3, arrive[-1])), name="crate", position=tuple(pos),
                                       duration_s=float(rng.uniform(0.0, 1.5))))
                break
    sc = Scenario(f"rand{seed}", task.name, "", tuple(sorted(ds, key=lambda d: d.at_s)))
    s2 = replace(scene, tasks=(*scene.tasks, task), scenarios=(sc,))
    report, _ = run(s2, RunSpec(scenario=sc.name, seed=seed, trace_every=0), workbench=wb)
    return report, ds


def _check(results):
    esc = {k: sum(r["escalations"][k] for _, r, _ in results) for k in ("absorb", "reschedule", "replan", "stop")}
    met = sum(all(g["met"] for g in r["goals"]) for _, r, _ in results)
    print(f"\n{len(results)} runs: windows met in {met}; escalations {esc}; "
          f"contacts {sum(r['contact_count'] for _, r, _ in results)}; "
          f"disturbances {sum(len(d) for _, _, d in results)}")
    contacts = [(s, r["contact_count"]) for s, r, _ in results if r["contact_count"]]
    assert not contacts, f"robot-obstacle contacts in runs {contacts}"
    missed = [(s, r) for s, r, _ in results if not all(g["met"] for g in r["goals"])]
    for s, r in missed:  # every miss is explained by the ladder
        e = r["escalations"]
        assert e["reschedule"] + e["replan"] + e["stop"] > 0 or r["outcome"] != "completed", (s, r["goals"])
    assert len(missed) <= 0.01 * len(results), [(s, r["goals"], r["escalations"]["events"][-3:]) for s, r in missed]


def test_randomized_runs_quick(world):
    scene, wb, clean = world
    _check([(s, *_random_run(scene, wb, clean, s)) for s in range(20)])


@pytest.mark.slow
def test_randomized_runs_200(world):
    scene, wb, clean = world
    _check([(s, *_random_run(scene, wb, clean, s)) for s in range(1000, 1200)])
