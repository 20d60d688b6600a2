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

Boxes on the arm's path (issue 17): per seed a random task and its twin (the same run without the box, traced), then a
box dropped where a link of the arm will be 0.05-2.5 s later, and the crate carried onto the path ahead or across the
sweep (never through the base and shoulder, which cannot get out of the way). Each run's time to react is computed
from the twin: from when the box has covered the configuration the arm arrives in until the arm, not reacting, would
touch it. With at least the reaction time (detection + replan + braking at the scene's limits, ``reaction_s``) the run
must have no contact with the box at rest (one beginning while the box is carried is counted apart: the box ran into
the arm) and reach every goal that stays free; every run must end with its report, at rest inside the joint limits.
Quick: 12 seeds (24 runs); ``-m slow``: 100 (200 runs).
"""

from collections import Counter
from dataclasses import replace
from typing import NamedTuple

import numpy as np
import pytest

from chekhov_app.collision import BoxProbe
from chekhov_app.executive.executive import SHORTCUT_TRIES
from chekhov_app.headless.runner import RunSpec, run
from chekhov_app.scene import (Box, Delay, Freeze, Goal, GoalChange, ObstacleAdd, ObstacleMove, Push, Scenario, Task,
                               load_scene)
from chekhov_app.tubes import ReferenceGenerator, sample_reference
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


def _fly(scene, wb, task, disturbances, seed, trace_every=0, executive=False):
    sc = Scenario(task.name, task.name, "", tuple(sorted(disturbances, key=lambda d: d.at_s)))
    s2 = replace(scene, tasks=(*scene.tasks, task), scenarios=(sc,))
    report, ex = run(s2, RunSpec(scenario=sc.name, seed=seed, trace_every=trace_every), workbench=wb)
    return (report, ex) if executive else report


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


# ------------------------------------------------------------- boxes on the arm's path: across it and dropped ahead
#
# The executive learns of a box at once when it is dropped and every 20 control cycles (50 Hz) while one is carried
# (the runner's perception rate); it then replans, and the new motion starts from the arm's state, so it can turn
# away no faster than the scene's acceleration limits allow. The reaction time assumed is the sum:
DETECT_S = 0.02  # a carried box's pose reaches the planner every 20 cycles of 1 ms
REPLAN_S = 0.25  # an obstacle replan's wall time; the headless sim waits for the planner, a real arm would not
TRACE_EVERY = 10  # the twin run's trace: 100 Hz
PATH_LINKS = ("link4", "link5", "link6", "tool")  # where a box is dropped ahead of the arm, by turns


def brake_s(limits) -> float:
    """Braking, as time at full speed: the longest braking distance of a joint from its velocity limit at the
    scene's acceleration and jerk limits (Ruckig, as the replanned reference brakes), over that velocity."""
    q0 = np.asarray(limits.position_lower) + 0.06  # room to brake in on every joint: no target is clipped
    v = np.asarray(limits.velocity)
    traj = ReferenceGenerator(limits).brake(q0, v)
    q_end = sample_reference(traj, np.array([traj.duration]))[0][0]
    return float(np.max(np.abs(q_end - q0) / v))


def reaction_s(limits) -> float:
    return DETECT_S + REPLAN_S + brake_s(limits)


def _box_at(ds, t: float, crate):
    """Where the test's box is at time t (None: not there yet), from the scripted disturbances alone (an
    ``obstacle_move`` moves ``crate``, the scene's movable box, from where the previous one left it)."""
    pos, size, name = None, None, None
    for d in sorted(ds, key=lambda d: d.at_s):
        if d.at_s > t:
            break
        if isinstance(d, ObstacleAdd):
            pos, size, name = np.asarray(d.box.position), d.box.size, d.box.name
        elif isinstance(d, ObstacleMove):
            start = pos if pos is not None else np.asarray(crate.position)
            size, name = crate.size, d.name
            a = 1.0 if d.duration_s == 0 else min((t - d.at_s) / d.duration_s, 1.0)
            pos = start + a * (np.asarray(d.position) - start)
    return None if pos is None else Box(name, size, tuple(float(x) for x in pos))


def arrival(probe, trace, ds, t_from: float, crate) -> tuple[float | None, float | None]:
    """(event, arrival) of a run, from the run's twin (the same run without the box, traced): arrival is the first
    time the arm, not reacting, would touch the box where the box is then; the event is since when the box has been
    covering the configuration the arm arrives in (a box dropped there: the drop; one carried into the arm: the
    arrival itself). (None, None): the arm would never touch it."""
    T, Q = trace
    for k in np.flatnonzero(T >= t_from):
        box = _box_at(ds, T[k], crate)
        if box is not None and probe.collides(box, Q[k][None])[0]:
            e = k
            while e > 0 and T[e - 1] >= t_from and (b := _box_at(ds, T[e - 1], crate)) is not None \
                    and probe.collides(b, Q[k][None])[0]:
                e -= 1
            return float(T[e]), float(T[k])
    return None, None


def _from_column(points, shoulder) -> np.ndarray:
    """Distance of each point from the arm's base column (the vertical segment from the table up to the shoulder)."""
    z = np.clip(points[:, 2], shoulder[2] - 0.35, shoulder[2])
    return np.linalg.norm(points - np.column_stack([np.full(len(z), shoulder[0]), np.full(len(z), shoulder[1]), z]),
                          axis=1)


def _twin_trace(ex, end_s: float):
    """The twin's joint trace at 100 Hz, held at its last sample (the arm at rest on its goal) until ``end_s``."""
    T, Q = np.array(ex.log.trace_t), np.array(ex.log.trace_q)
    extra = np.arange(T[-1] + TRACE_EVERY * 1e-3, end_s, TRACE_EVERY * 1e-3)
    return np.concatenate([T, extra]), np.concatenate([Q, np.repeat(Q[-1:], len(extra), 0)])


def _path_runs(scene, wb, clean, probes, seed):
    """One random two-goal task, its twin without a box, and two runs: a box dropped on the path ahead of the arm,
    and the crate carried onto the path or across the arm's sweep. [(kind, report, ds, event_s, arrival_s, free)]."""
    touch, near, margin = probes  # contact, 5 cm clear, the planner's margin
    rng = np.random.default_rng(seed)
    g, _, arrive, task = _task(wb, clean, rng, f"path{seed}", SLACK_S)
    wb.rollback(clean)
    crate = wb.obstacles["crate"]
    twin, ex = _fly(scene, wb, task, [], seed, trace_every=TRACE_EVERY, executive=True)
    assert twin["outcome"] == "completed" and twin["contact_count"] == 0, twin.get("error")
    trace = _twin_trace(ex, twin["sim_s"] + 12.0)
    T, Q = trace
    at = lambda t: Q[min(int(np.searchsorted(T, t)), len(T) - 1)]  # noqa: E731
    end = arrive[-1]
    out = []
    # dropped ahead: a cube appears where a link of the arm will be 0.05-2.5 s later, clear of the arm as it is now
    for _ in range(200):
        t_e = round(float(rng.uniform(0.2, end - 0.2)), 3)
        t_f = min(t_e + float(rng.uniform(0.05, 2.5)), end)
        size = round(float(rng.uniform(0.08, 0.15)), 3)
        p = wb.robot.fk(at(t_f), PATH_LINKS[int(rng.integers(len(PATH_LINKS)))])[:3, 3]
        box = Box("dropped", (size,) * 3, tuple(round(float(x), 4) for x in p))
        if not near.collides(box, at(t_e)[None])[0]:
            break
    out.append(("ahead", [ObstacleAdd(t_e, box)], t_e))
    # carried: the crate jumps (at 0 s, clear of the whole motion) to a start beside the arm's sweep and is carried
    # at 0.15-0.8 m/s on a straight line to a point of the sweep, where it stays ("onto": it arrives there up to 2.5 s
    # before the arm does, or up to 0.5 s after), or through it to as far beyond ("across": it crosses up to 2 s before
    # the arm passes there, or up to 0.5 s after)
    kind = ("onto", "across")[seed % 2]
    # never through the base and shoulder (links 1-2 stand still: a box driven into them pins the arm for good)
    shoulder = wb.robot.fk(Q[0], "link2")[:3, 3]
    t_f = float(rng.uniform(0.3, end))
    p = wb.robot.fk(at(t_f), PATH_LINKS[int(rng.integers(len(PATH_LINKS)))])[:3, 3]
    for _ in range(200):
        u = rng.normal(size=3)
        u[2] *= 0.3
        u /= np.linalg.norm(u)
        half = float(rng.uniform(0.35, 0.7))
        start = p - half * u
        line = start + np.linspace(0.0, 2.0, 21)[:, None] * (half * u)
        if (start[2] > 0.85 and not near.collides(replace(crate, position=tuple(start)), Q[::5]).any()
                and _from_column(line, shoulder).min() > 0.25):
            break
    speed = float(rng.uniform(0.15, 0.8))
    if kind == "onto":
        dur = round(half / speed, 3)
        t0 = round(max(0.1, t_f - float(rng.uniform(-0.5, 2.5)) - dur), 3)
        goal = p
    else:
        dur = round(2 * half / speed, 3)
        t0 = round(max(0.1, t_f + float(rng.uniform(-2.0, 0.5)) - dur / 2), 3)
        goal = p + half * u
    ds = [ObstacleMove(0.0, "crate", tuple(round(float(x), 4) for x in start)),
          ObstacleMove(t0, "crate", tuple(round(float(x), 4) for x in goal), duration_s=dur)]
    out.append((kind, ds, t0))
    runs = []
    for kind, ds, t_from in out:
        event, arr = arrival(touch, trace, ds, t_from, crate)
        # a goal stays free when no pose of the box from its first change on comes within the planner's margin
        boxes = [b for t in (*T[T >= t_from][::5], T[-1]) if (b := _box_at(ds, t, crate)) is not None]
        free = [not any(margin.collides(b, wb.nodes[wb.node_names[name]][None])[0] for b in boxes) for name in g]
        wb.rollback(clean)
        runs.append((kind, _fly(scene, wb, task, ds, seed), ds, event, arr, free))
    return runs


class _Row(NamedTuple):
    kind: str
    had_time: bool
    never: bool  # the arm, not reacting, would never have touched the box
    contact: bool
    by_box: bool  # every contact began while the box was carried
    free: int  # goals whose pose stays free
    reached: int
    replans: list
    time_s: float | None  # from the event to the arrival
    missed: int  # free goals (up to the first blocked one) not reached


def _check_path(results, limits):
    """Where the arm had time to react: no contact with the box at rest (contacts that begin while it is carried are
    counted apart: the box ran into the arm) and every free goal reached (up to the first blocked one: goals are
    flown in order). Every run ends with its report, at rest inside the joint limits."""
    t_r = reaction_s(limits)
    bad, rows = [], []
    for seed, (kind, r, ds, event, arr, free) in results:
        had_time = arr is None or arr - event >= t_r
        fs = r.get("final_state") or {}
        why = []
        if r["outcome"] not in ("completed", "stopped"):
            why.append(f"outcome {r['outcome']}: {r.get('error', '')}")
        if fs.get("max_speed_rad_s", np.inf) > AT_REST_RAD_S or not fs.get("inside_limits", False):
            why.append(f"not at rest inside the limits: {fs}")
        n_free = free.index(False) if False in free else len(free)
        missed = [x["name"] for x in r["goals"][:n_free] if not x["reached"]]
        # who moved into whom: a contact that begins while the box is being carried is the box's (the executive sees
        # it at 50 Hz and can only guess where it goes next; it may have stopped for it in its way)
        carried = [(d.at_s, d.at_s + d.duration_s) for d in ds if isinstance(d, ObstacleMove) and d.duration_s > 0]
        eps = r["contact_episodes"]
        by_box = [ep for ep in eps if any(a <= ep["start_s"] <= b for a, b in carried)]
        by_arm = [ep for ep in eps if ep not in by_box]
        if had_time:
            if by_arm:
                why.append(f"{r['contact_count']} contacts, {len(by_arm)} episodes with the box at rest: {by_arm[0]}")
            if missed:
                why.append(f"free goals not reached: {missed}")
        if why:
            bad.append((seed, kind, None if arr is None else round(arr - event, 3), why,
                        [(round(e["t_s"], 3), e["level"], e["reason"][:90]) for e in r["escalations"]["events"][:4]]))
        rows.append(_Row(kind, had_time, arr is None, r["contact_count"] > 0, bool(by_box) and not by_arm, sum(free),
                         sum(x["reached"] for x in r["goals"]),
                         [e["latency_s"] for e in r["escalations"]["events"] if e["level"] == "replan"],
                         None if arr is None else arr - event, len(missed)))
    lat = np.array([x for row in rows for x in row.replans] or [0.0])
    print(f"\nreaction time {t_r:.3f} s (detection {DETECT_S} + replan {REPLAN_S} + braking {brake_s(limits):.3f}); "
          f"obstacle-run replans: {lat.size}, wall p50 {np.percentile(lat, 50):.3f} / p90 {np.percentile(lat, 90):.3f} / "
          f"max {lat.max():.3f} s")
    for kind in ("ahead", "onto", "across"):
        rs = [row for row in rows if row.kind == kind]
        had = [row for row in rs if row.had_time]
        late = [row for row in rs if not row.had_time]
        print(f"  {kind}: {len(rs)} runs, had time {len(had)} ({sum(row.never for row in had)} never reached the box), "
              f"contacts in {sum(row.contact for row in had)} of them ({sum(row.by_box for row in had)} only while the "
              f"box was carried into the arm); no time {len(late)}, contacts in "
              f"{sum(row.contact for row in late)}; goals free {sum(row.free for row in rs)}, reached "
              f"{sum(row.reached for row in rs)} of {2 * len(rs)}; free goals (up to the first blocked) not reached: "
              f"{sum(row.missed for row in had)} with time, {sum(row.missed for row in late)} without")
    hit = [row.time_s for row in rows if row.contact and row.time_s is not None]
    print(f"  the most time any run with a contact had: {max(hit, default=float('nan')):.3f} s; runs that had "
          f"{t_r:.3f} s or more: {sum(row.had_time for row in rows)} of {len(rows)}")
    assert not bad, bad
    for kind in ("ahead", "onto"):  # the rule splits these families: neither class may be empty
        assert {row.had_time for row in rows if row.kind == kind} == {True, False}, kind


@pytest.fixture(scope="module")
def probes(world):
    scene, wb, _ = world
    return BoxProbe(wb.robot, 0.0), BoxProbe(wb.robot, 0.05), BoxProbe(wb.robot, scene.roadmap.margin_m)


def test_boxes_on_the_path_quick(world, probes):
    scene, wb, clean = world
    _check_path([(s, run) for s in range(12) for run in _path_runs(scene, wb, clean, probes, s)], wb.robot.limits)


@pytest.mark.slow
def test_boxes_on_the_path_100(world, probes):
    scene, wb, clean = world
    _check_path([(s, run) for s in range(3000, 3100) for run in _path_runs(scene, wb, clean, probes, s)],
                wb.robot.limits)
