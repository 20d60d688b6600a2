"""Seeded randomized headless runs inside and outside the documented disturbance envelope (docs/reliability.md).

Each run: a random two-goal task from ``ready`` with windows sized from its own undisturbed plan (+3 s slack
per goal), plus a random mix of one push (0.1 s; <= 40 N on links 2-4, <= 10 N on the wrist links 5-6), a dispatch delay (<= 0.5 s), a goal
change to another pose, and a movable box carried somewhere away from the task's poses. Judged by MuJoCo: no
robot-obstacle contact in any run; windows met in >= 99 % of runs; every miss is explained by an escalation.
The quick variant runs 20 seeds; ``-m slow`` runs 200.

Outside the envelope (shoves of 150-600 N on the arm or 40-200 N on the wrist for up to 0.3 s, delays and freezes
of 3-10 s against 1 s of slack, the second goal buried under a box that may or may not be cleared later) the task
may fail, but the robot must stop safely: every run ends with the arm at rest inside its joint limits, without
torque saturation in its last second, never in a time-out while moving, with every missed window explained, and
with every contact beginning while a shove is carrying the arm (the executive itself never drives into an
obstacle; an arm thrown onto the table may rest there until it is planned off it).
Quick: 8 seeds; ``-m slow``: 60.
"""

from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from chekhov_app.executive.executive import SHORTCUT_TRIES
from chekhov_app.headless.runner import RunSpec, run
from chekhov_app.scene import Delay, Freeze, Goal, GoalChange, ObstacleMove, Push, Scenario, Task, load_scene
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


def _task(wb, clean, rng, name, slack_s):
    """A random two-goal task from ``ready`` with windows = its flown plan's arrivals + ``slack_s`` per goal."""
    wb.rollback(clean)
    g = [str(x) for x in rng.choice(POSES, 2, replace=False)]
    nominal = wb.plan_route(g, start="ready", shortcut=SHORTCUT_TRIES)  # what the executive will fly
    arrive = [float(nominal.schedule.times_s[k]) for k in nominal.goal_events]
    goals = tuple(Goal(p, (0.0, t + slack_s * (i + 1))) for i, (p, t) in enumerate(zip(g, arrive)))
    return g, nominal, arrive, Task(name, "ready", goals)


def _fly(scene, wb, task, disturbances, seed):
    sc = Scenario(task.name, task.name, "", tuple(sorted(disturbances, key=lambda d: d.at_s)))
    s2 = replace(scene, tasks=(*scene.tasks, task), scenarios=(sc,))
    return run(s2, RunSpec(scenario=sc.name, seed=seed, trace_every=0), workbench=wb)[0]


def _random_run(scene, wb, clean, seed):
    rng = np.random.default_rng(seed)
    g, nominal, arrive, task = _task(wb, clean, rng, f"rand{seed}", SLACK_S)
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
    return _fly(scene, wb, task, ds, seed), ds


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


# ------------------------------------------------------------------------------------- outside the envelope

AT_REST_RAD_S = 0.05  # a tube's goal box admits +-0.05 rad/s
# A contact may begin this long after a shove ends: the arm still carries its momentum (braking from the velocity
# limit at the acceleration limit takes up to 0.79 s on the WAM; a shove can leave it faster than that).
SHOVE_AFTERMATH_S = 1.0


def _outside_run(scene, wb, clean, seed):
    rng = np.random.default_rng(seed)
    g, _, arrive, task = _task(wb, clean, rng, f"out{seed}", 1.0)
    kind = ("shove", "delay", "freeze", "buried")[seed % 4]
    if kind == "shove":
        link = int(rng.integers(2, 7))
        f = rng.uniform(150.0, 600.0) if link <= 4 else rng.uniform(40.0, 200.0)
        ds = [Push(at_s=float(rng.uniform(0.3, arrive[0])), link=link, force_n=(0.0, float(f * rng.choice([-1, 1])), 0.0),
                   duration_s=float(rng.uniform(0.1, 0.3)))]
    elif kind == "delay":
        ds = [Delay(at_s=float(rng.uniform(0.2, arrive[0])), duration_s=float(rng.uniform(3.0, 10.0)))]
    elif kind == "freeze":
        ds = [Freeze(at_s=float(rng.uniform(0.3, arrive[0])), duration_s=float(rng.uniform(3.0, 8.0)))]
    else:  # the crate lands on the second goal while the arm is far from it; half the time it is taken away later
        tool = wb.robot.fk(wb.nodes[wb.node_names[g[1]]])[:3, 3]
        ds = [ObstacleMove(at_s=0.2, name="crate", position=tuple(float(x) for x in tool))]
        if rng.random() < 0.5:
            ds.append(ObstacleMove(at_s=float(arrive[0] + rng.uniform(1.0, 4.0)), name="crate", position=(0.6, -0.9, 0.2)))
    return kind, _fly(scene, wb, task, ds, seed), ds


def _check_safe(results):
    bad = []
    for seed, (kind, r, ds) in results:
        final = r["final_state"]
        why = []
        if r["outcome"] not in ("completed", "stopped"):
            why.append(f"outcome {r['outcome']}")
        if final["max_speed_rad_s"] > AT_REST_RAD_S:
            why.append(f"still moving at {final['max_speed_rad_s']:.3f} rad/s")
        if not final["inside_limits"]:
            why.append(f"outside the joint limits at {final['q_rad']}")
        if r["last_saturated_s"] is not None and r["last_saturated_s"] > r["sim_s"] - 1.0:
            why.append(f"torque saturated at {r['last_saturated_s']:.2f} s of {r['sim_s']:.2f}")
        shoves = [(d.at_s, d.at_s + d.duration_s + SHOVE_AFTERMATH_S) for d in ds if isinstance(d, Push)]
        stray = [ep for ep in r["contact_episodes"] if not any(a <= ep["start_s"] <= b for a, b in shoves)]
        if stray:
            why.append(f"a contact began outside a shove: {stray[0]}")
        if len(r["contact_episodes"]) > 20:
            why.append(f"{len(r['contact_episodes'])} separate contacts (chattering against an obstacle)")
        e = r["escalations"]
        explained = e["reschedule"] + e["replan"] + e["stop"] > 0 or r["outcome"] != "completed" or any(
            ev["event"] == "windows_dropped" for ev in r["events"])
        if not all(g["met"] for g in r["goals"]) and not explained:
            why.append("a missed window with no escalation")
        if why:
            bad.append((seed, kind, why, [(ev["level"], ev["reason"][:80]) for ev in e["events"][-3:]]))
    kinds = Counter(k for _, (k, _, _) in results)
    outcomes = Counter(r["outcome"] for _, (_, r, _) in results)
    met = sum(all(g["met"] for g in r["goals"]) for _, (_, r, _) in results)
    print(f"\n{len(results)} runs outside the envelope {dict(kinds)}: outcomes {dict(outcomes)}, all windows met in {met}, "
          f"contacts {sum(r['contact_count'] for _, (_, r, _) in results)}")
    for kind in kinds:  # the per-kind table of docs/reliability.md
        rs = [r for _, (k, r, _) in results if k == kind]
        ev = lambda name: sum(e["event"] == name for r in rs for e in r["events"])  # noqa: E731
        print(f"  {kind}: {len(rs)} runs, outcomes {dict(Counter(r['outcome'] for r in rs))}, all windows met "
              f"{sum(all(g['met'] for g in r['goals']) for r in rs)}, goals reached "
              f"{sum(g['reached'] for r in rs for g in r['goals'])}/{sum(len(r['goals']) for r in rs)}, contacts "
              f"{sum(r['contact_count'] > 0 for r in rs)} runs / {sum(len(r['contact_episodes']) for r in rs)} episodes, "
              f"stops {sum(r['escalations']['stop'] for r in rs)} / yields {ev('stop_yield')} / partial plans "
              f"{ev('partial_plan')}, saturation {sum(r['torque_saturation_s'] for r in rs):.2f} s, largest final speed "
              f"{max(r['final_state']['max_speed_rad_s'] for r in rs):.3f} rad/s, sim {sum(r['sim_s'] for r in rs):.0f} s, "
              f"wall {sum(r['wall_s'] for r in rs):.0f} s")
    assert not bad, bad
    assert set(kinds) == {"shove", "delay", "freeze", "buried"}


def test_outside_the_envelope_stops_safely_quick(world):
    scene, wb, clean = world
    _check_safe([(s, _outside_run(scene, wb, clean, s)) for s in range(8)])


@pytest.mark.slow
def test_outside_the_envelope_stops_safely_60(world):
    scene, wb, clean = world
    _check_safe([(s, _outside_run(scene, wb, clean, s)) for s in range(2000, 2060)])
