"""Motion benchmark (issue 15): how long the motion a user gets takes, against time-optimal timings.

Problems, per scene: every ordered pair of the scene's pre-grasp poses (``--pose-pairs`` caps them) and
``--random`` random pairs of roadmap nodes, in the scene's own world (its movable obstacles where the scene puts
them, no extra box). Three motions per problem, each flown in MuJoCo (the scene's plant) by the same estimator and
computed-torque controller, with the same velocity and acceleration limits (the robot's, which the tubes use):

- ``flown``: ``Executive.start`` with its defaults, i.e. ``Workbench.plan_route([goal], start, shortcut=30)`` and the
  default schedule, flown to completion by the executive (what ``chekhov run`` does). Its duration is the goal's
  arrival time in the executive's log.
- ``toppra``: the flown plan's own waypoints, a spline through them (toppra's ``SplineInterpolator``), timed by
  TOPP-RA under the joint velocity and acceleration limits. TOPP-RA does not limit jerk (the tubes do).
- ``rrtc``: OMPL RRTConnect + simplifyMax (``roadmap.sampling_planner``, the same collision checker, margin and
  segment test, the scene's movable obstacles included) then the same TOPP-RA timing: what a MoveIt user gets.

Beside each duration: the largest true tracking error (every 10th cycle, as the executive's report samples it),
whether the arm was inside the goal region R_g (the tubes' +-0.01 rad, +-0.05 rad/s box around the goal) at the
motion's planned end ("window"), MuJoCo robot-obstacle contacts, and for the TOPP-RA motions whether their
spline left the collision-checked geometry (sampled every 10 ms, checked with the roadmap's margin). The issue's
targets are printed with met / missed. Results: docs/benchmarks/motion.{csv,json,md,png}.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._common import DEFAULT_OUT, figure, machine_info, markdown_table, save_figure, write_csv, write_json, write_markdown

SCENES = ("scenes/wam_table.toml", "scenes/wam_shelf.toml")
TOPPRA_TARGET = 1.15  # flown <= 1.15 x TOPP-RA on the same waypoints (ratio of the means)
RRTC_TARGET = 1.0  # flown <= 1.0 x RRTConnect + simplify + TOPP-RA (ratio of the means)
ABSORB_N = 40.0  # the push envelope the schedules must keep (chekhov bench executive)
TRACK_EVERY = 10  # cycles between tracking-error samples (the executive's TRACKING_EVERY)
CHECK_DT_S = 0.01  # TOPP-RA samples checked against the world
SETTLE_PAD_S = 5.0  # a flight gives up this long after its planned end
KINDS = ("flown", "toppra", "rrtc")


@dataclass(frozen=True)
class Problem:
    kind: str  # "pose" or "random"
    start: str | int  # a pose name or a roadmap node
    goal: str | int


def problems(wb, n_random: int, pose_pairs: int | None, seed: int) -> list[Problem]:
    """Every ordered pose pair (the first ``pose_pairs``), then ``n_random`` random node pairs, both ends valid."""
    names = sorted(wb.node_names)
    out = [Problem("pose", a, b) for a, b in itertools.permutations(names, 2)][:pose_pairs]
    rng = np.random.default_rng(seed)
    n = len(wb.nodes)
    tries = 0
    while sum(p.kind == "random" for p in out) < n_random and tries < 100 * max(n_random, 1):
        tries += 1
        a, b = (int(x) for x in rng.choice(n, 2, replace=False))
        if wb.is_valid(wb.nodes[a]) and wb.is_valid(wb.nodes[b]):
            out.append(Problem("random", a, b))
    return out


def _q(wb, ref) -> np.ndarray:
    return np.asarray(wb.nodes[wb.node_names[ref] if isinstance(ref, str) else int(ref)], float)


def toppra_trajectory(waypoints: np.ndarray, limits):
    """TOPP-RA (velocity + acceleration limits, no jerk limit) along a spline through ``waypoints``, chord-length
    parametrised; None when TOPP-RA finds no parameterisation."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    W = np.asarray(waypoints, float)
    keep = np.concatenate([[True], np.abs(np.diff(W, axis=0)).max(axis=1) > 1e-9])
    W = W[keep]
    if len(W) < 2:
        return None
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
    path = ta.SplineInterpolator(s / s[-1], W)
    v = np.asarray(limits.velocity, float)
    a = np.asarray(limits.acceleration, float)
    inst = algo.TOPPRA([constraint.JointVelocityConstraint(np.stack([-v, v], 1)),
                        constraint.JointAccelerationConstraint(np.stack([-a, a], 1))],
                       path, parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0.0, 0.0)


def _goal_box(q_goal: np.ndarray, region) -> tuple[np.ndarray, np.ndarray]:
    """R_g around ``q_goal`` with the tubes' sizes (RegionSpec), as (lo, hi) over (q, q̇)."""
    dq, dv = region.goal_q_rad, region.goal_v_rad_s
    z = np.zeros_like(q_goal)
    return np.concatenate([q_goal - dq, z - dv]), np.concatenate([q_goal + dq, z + dv])


def _inside(plant, lo, hi) -> bool:
    x = np.concatenate([plant.q, plant.qd])
    return bool(np.all((x >= lo) & (x <= hi)))


def fly_plan(wb, plant, prob: Problem) -> dict[str, Any]:
    """The executive with its defaults flies start -> goal (plan_route, shortcut=30, default schedule)."""
    from ..errors import PlanningError
    from ..executive.session import Session

    q0 = _q(wb, prob.start)
    plant.reset(q0)
    session = Session(wb, plant, trace_every=0)  # what `chekhov run` drives, with its defaults
    t0 = time.perf_counter()
    try:
        ex = session.start([prob.goal], start=prob.start)
    except PlanningError as err:
        return {"ok": False, "why": str(err.reason)}
    plan_s = time.perf_counter() - t0
    plan = ex.plan
    if plan is None:  # start() raises when it has no plan; this keeps the types honest
        return {"ok": False, "why": "no plan"}
    limit = plan.end_s + SETTLE_PAD_S
    while not ex.done and plant.t < limit:
        session.step()
    g = ex.log.goals[-1]
    tube = plan.tubes[-1] if plan.tubes else None
    window = bool(g.reached and tube is not None and tube.goal_region.contains(np.concatenate([plant.q, plant.qd])))
    counts = ex.log.counts()
    return {"ok": bool(g.reached), "duration_s": g.arrival_s if g.reached else math.nan, "plan_s": plan_s,
            "scheduled_s": plan.duration_s, "t_min_s": float(plan.durations.lower_s.sum()),
            "waypoints": plan.waypoints.copy(), "interior": len(plan.waypoints) - 2, "source": str(plan.source),
            "tracking_rad": ex.log.max_tracking_error_rad, "window": window, "contacts": ex.log.contact_count,
            "escalations": sum(counts.values())}


def fly_trajectory(wb, plant, traj, q0: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> dict[str, Any]:
    """Track ``traj`` (toppra: ``traj(t, order)``) from rest at q0 with the executive's estimator and controller
    (default gains = the tubes'), in MuJoCo, until its end; then judge the state against ``box``."""
    from ..executive.controller import TubeController
    from ..executive.estimator import StateEstimator

    robot = wb.robot
    ctl, est = TubeController(robot), StateEstimator(robot)
    plant.reset(q0)
    est.reset(plant.t - plant.dt_s, plant.q, plant.qd)
    T = float(traj.duration)
    n = int(math.ceil(T / plant.dt_s))
    times = np.minimum(np.arange(n + 1) * plant.dt_s, T)
    Q, QD, QDD = traj(times, 0), traj(times, 1), traj(times, 2)
    last, worst, contacts = None, 0.0, 0
    for k in range(n + 1):
        e = est.update(plant.t, plant.encoders(), plant.applied_tau, None if last is None else last.friction_tau)
        if k % TRACK_EVERY == 0:
            worst = max(worst, float(np.abs(plant.q - Q[k]).max()))
        last = ctl.command(e, Q[k], QD[k], QDD[k])
        plant.step(last.tau)
        contacts += len(plant.step_contacts()) if plant.in_contact else 0
    t_check = np.arange(0.0, T, CHECK_DT_S)
    clear = bool(wb.is_valid_batch(traj(np.append(t_check, T), 0)).all())
    return {"ok": True, "duration_s": T, "tracking_rad": worst, "window": _inside(plant, *box), "contacts": contacts,
            "clear": clear}


def run_scene(scene_path: Path, *, n_random: int, pose_pairs: int | None, seed: int, time_limit_s: float,
              cache_dir: Path | None = None, progress: bool = True) -> tuple[list[dict], dict]:
    from ..collision import CollisionChecker
    from ..roadmap.sampling_planner import OmplPlanner
    from ..scene import load_scene
    from ..sim import Plant
    from ..workbench import Workbench

    scene = load_scene(scene_path)
    wb = Workbench(scene, cache_dir=cache_dir, keep_learned=False)
    plant = Plant(wb.robot, wb.scene)
    limits = wb.robot.limits
    checker = CollisionChecker(wb.robot, scene.static, (), margin_m=wb.margin_m,
                               base_dir=scene.path.parent if scene.path else None,
                               allowed_self_pairs=wb.roadmap.meta.get("allowed_self_pairs"))
    for box in wb.obstacles.values():  # the same world as the workbench's: the movable obstacles where they are
        checker.add_obstacle(box)
    rrtc = OmplPlanner(checker, limits, "RRTConnect", resolution_rad=wb.resolution_rad)
    region = wb.tube_spec().regions  # the goal box the tubes were built for
    probs = problems(wb, n_random, pose_pairs, seed)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(probs), desc=scene.name, unit="problem")
    rows = []
    for k, p in enumerate(probs):
        q0, qg = _q(wb, p.start), _q(wb, p.goal)
        box = _goal_box(qg, region)
        head = {"scene": scene.name, "problem": k, "kind": p.kind, "start": p.start, "goal": p.goal}
        f = fly_plan(wb, plant, p)
        rows.append({**head, "motion": "flown", **{k2: v for k2, v in f.items() if k2 != "waypoints"}})
        if f["ok"]:
            traj = toppra_trajectory(f["waypoints"], limits)
            rows.append({**head, "motion": "toppra", "interior": f["interior"],
                         **(fly_trajectory(wb, plant, traj, q0, box) if traj is not None else {"ok": False})})
        res = rrtc.solve(q0, qg, time_limit_s=time_limit_s, seed=k)
        if res.success:
            traj = toppra_trajectory(res.path, limits)
            rows.append({**head, "motion": "rrtc", "interior": len(res.path) - 2, "plan_s": res.solve_s + res.simplify_s,
                         **(fly_trajectory(wb, plant, traj, q0, box) if traj is not None else {"ok": False})})
        else:
            rows.append({**head, "motion": "rrtc", "ok": False, "why": res.status})
        if bar:
            bar.update()
    if bar:
        bar.close()
    info = {"scene": scene.name, "nodes": int(len(wb.nodes)), "problems": len(probs),
            "pose_problems": sum(p.kind == "pose" for p in probs), "random_problems": sum(p.kind == "random" for p in probs),
            "time_limit_s": time_limit_s, "limits": {"velocity": limits.velocity.tolist(),
                                                     "acceleration": limits.acceleration.tolist(),
                                                     "jerk (tubes only)": limits.jerk.tolist()}}
    return rows, info


def summarize(rows: list[dict], scene: str) -> dict[str, Any]:
    """Per motion over the problems all three solved: mean duration, ratios flown / baseline, quality columns."""
    by: dict[int, dict[str, dict]] = {}
    for r in rows:
        if r["scene"] == scene:
            by.setdefault(r["problem"], {})[r["motion"]] = r
    both = [d for d in by.values() if all(d.get(m, {}).get("ok") for m in KINDS)]
    out: dict[str, Any] = {"scene": scene, "problems": len(by), "all_three": len(both),
                           "solved": {m: sum(bool(d.get(m, {}).get("ok")) for d in by.values()) for m in KINDS}}
    for m in KINDS:
        rs = [d[m] for d in both]
        out[m] = {"duration_s": _mean(r["duration_s"] for r in rs),
                  "tracking_rad_max": max((r["tracking_rad"] for r in rs), default=math.nan),
                  "tracking_rad_mean": _mean(r["tracking_rad"] for r in rs),
                  "window": sum(bool(r["window"]) for r in rs), "contacts": sum(int(r["contacts"]) > 0 for r in rs),
                  "interior": _mean(r.get("interior", 0) for r in rs),
                  "clear": sum(bool(r.get("clear", True)) for r in rs)}
    out["flown"]["t_min_s"] = _mean(d["flown"]["t_min_s"] for d in both)
    out["flown"]["escalations"] = sum(d["flown"]["escalations"] for d in both)
    for m in ("toppra", "rrtc"):
        base = out[m]["duration_s"]
        out[f"flown_over_{m}"] = out["flown"]["duration_s"] / base if base else math.nan
        out[f"flown_over_{m}_per_problem_mean"] = _mean(d["flown"]["duration_s"] / d[m]["duration_s"] for d in both)
    return out


def _mean(xs) -> float:
    a = np.asarray(list(xs), float)
    return float(a.mean()) if a.size else math.nan


def targets(summaries: list[dict], extra: list[dict] | None = None) -> list[dict]:
    """The issue's targets, one per scene, with the measured value and met / missed; ``extra``: envelope checks."""
    out = []
    for s in summaries:
        for key, bound, label in (("flown_over_toppra", TOPPRA_TARGET, "TOPP-RA on the same waypoints"),
                                  ("flown_over_rrtc", RRTC_TARGET, "RRTConnect + simplify + TOPP-RA (mean)")):
            v = s[key]
            out.append({"target": f"{s['scene']}: flown <= {bound:g}x {label}", "value": f"{v:.3f}x",
                        "status": "met" if v <= bound else "missed"})
    return out + list(extra or ())


def envelope(scene_path: Path, cache_dir: Path | None = None) -> list[dict]:
    """The issue's side conditions on one scene, through ``chekhov run``'s in-process path: every shipped
    scenario's windows met (an infeasible-by-design scenario must be flagged infeasible), and a 40 N push on link
    4 at 0.8 s for 0.1 s absorbed (no replan, no stop, windows met) on the scene's first scenario's task."""
    from dataclasses import replace

    from ..scene import Push, Scenario, load_scene
    from .executive import _cli_run

    scene = load_scene(scene_path)
    failed, checked = [], 0
    for sc in scene.scenarios:
        r, _ = _cli_run(scene_path, sc.name, scene=scene)
        checked += 1
        if r.get("outcome") == "infeasible":
            continue  # flagged before anything moved, as such scenarios must be
        if r.get("error") or not all(g["met"] for g in r["goals"]) or (r.get("deadline") and not r["deadline"]["met"]):
            failed.append(sc.name)
    task = scene.scenarios[0].task if scene.scenarios else scene.tasks[0].name
    push = Scenario("push_40", task, "", (Push(at_s=0.8, link=4, force_n=(0.0, ABSORB_N, 0.0), duration_s=0.1),))
    r, _ = _cli_run(scene_path, push.name, scene=replace(scene, scenarios=(*scene.scenarios, push)))
    e = r.get("escalations", {})
    absorbed = not r.get("error") and e.get("replan", 1) == 0 and e.get("stop", 1) == 0 and all(g["met"] for g in r["goals"])
    return [{"target": f"{scene.name}: every shipped scenario's windows met", "value":
             f"{checked - len(failed)}/{checked}" + (f" (missed: {', '.join(failed)})" if failed else ""),
             "status": "met" if not failed else "missed"},
            {"target": f"{scene.name}: {ABSORB_N:g} N push on link 4 absorbed (no replan or stop, windows met)",
             "value": f"absorb {e.get('absorb', 0)}, reschedule {e.get('reschedule', 0)}, replan {e.get('replan', 0)}",
             "status": "met" if absorbed else "missed"}]


def plot(rows: list[dict], summaries: list[dict], path: Path) -> None:
    fig, ax = figure(1, len(summaries) + 1, (5.5 * (len(summaries) + 1), 4.2))
    colors = {"toppra": "#4c72b0", "rrtc": "#dd8452"}
    for i, s in enumerate(summaries):
        by: dict[int, dict[str, dict]] = {}
        for r in rows:
            if r["scene"] == s["scene"]:
                by.setdefault(r["problem"], {})[r["motion"]] = r
        a = ax[0, i]
        for m in ("toppra", "rrtc"):
            pts = [(d[m]["duration_s"], d["flown"]["duration_s"]) for d in by.values()
                   if all(d.get(k, {}).get("ok") for k in KINDS)]
            if pts:
                x, y = np.array(pts).T
                a.scatter(x, y, s=12, color=colors[m], label=f"vs {m} (mean ratio {s[f'flown_over_{m}']:.2f}x)")
        hi = max([r["duration_s"] for r in rows if r["scene"] == s["scene"] and r.get("ok")] + [1.0])
        a.plot([0, hi], [0, hi], "k-", lw=0.8)
        a.plot([0, hi], [0, TOPPRA_TARGET * hi], "k--", lw=0.8, label=f"{TOPPRA_TARGET:g}x")
        a.set_xlabel("baseline duration [s]")
        a.set_ylabel("flown duration [s]")
        a.set_title(f"{s['scene']}: {s['all_three']} problems")
        a.legend(fontsize=7)
    a = ax[0, -1]
    names = [s["scene"] for s in summaries]
    x = np.arange(len(names))
    for j, m in enumerate(KINDS):
        a.bar(x + (j - 1) * 0.27, [s[m]["duration_s"] for s in summaries], 0.27, label=m)
    a.bar(x - 0.27, [s["flown"]["t_min_s"] for s in summaries], 0.27, fill=False, hatch="//", label="flown plan's T_min")
    a.set_xticks(x, names)
    a.set_ylabel("mean duration [s]")
    a.legend(fontsize=7)
    save_figure(fig, path)


def markdown(summaries: list[dict], tgts: list[dict], infos: list[dict], cmd: str, machine: dict) -> str:
    lines = ["# Motion benchmark: flown duration against TOPP-RA and RRTConnect + TOPP-RA", "",
             f"Rerun: `{cmd}`. One run on this shared 2-core machine (load average {machine['load_avg_1m']:.1f} at the "
             "start); durations are simulated seconds (MuJoCo), not wall clock, so the load does not change them.", "",
             "*flown*: `Executive.start` with its defaults (`plan_route([goal], start, shortcut=30)`, the default "
             "schedule) flown in MuJoCo; duration = the goal's arrival in the executive's log. *toppra*: the flown "
             "plan's waypoints, a spline through them timed by TOPP-RA. *rrtc*: OMPL RRTConnect + simplifyMax, same "
             "checker, then TOPP-RA. TOPP-RA gets the same joint velocity and acceleration limits as the tubes and "
             "**ignores jerk** (the tubes are jerk-limited); its motions are flown by the same estimator and "
             "computed-torque controller. Means over the problems all three solved.", "",
             "## Targets", "", "| target | measured | status |", "|---|---|---|"]
    lines += [f"| {t['target']} | {t['value']} | **{t['status']}** |" for t in tgts]
    for s, info in zip(summaries, infos):
        lines += ["", f"## {s['scene']} ({info['nodes']} nodes; {info['pose_problems']} ordered pose pairs + "
                      f"{info['random_problems']} random node pairs; solved: "
                      + ", ".join(f"{m} {s['solved'][m]}/{s['problems']}" for m in KINDS) + ")", ""]
        rows = []
        for m in KINDS:
            d = s[m]
            rows.append([m, d["duration_s"], d["duration_s"] / s["flown"]["duration_s"], d["interior"],
                         d["tracking_rad_mean"], d["tracking_rad_max"], f"{d['window']}/{s['all_three']}",
                         d["contacts"], f"{d['clear']}/{s['all_three']}" if m != "flown" else "checked tubes"])
        lines.append(markdown_table(["motion", "mean duration s", "/ flown", "interior waypoints",
                                     "tracking error mean rad", "max rad", "in R_g at planned end", "runs with contacts",
                                     "spline clear of the margin"], rows))
        lines += ["", f"Flown plans: mean scheduled T_min {s['flown']['t_min_s']:.2f} s (sum of the tubes' T_lo), "
                      f"flown {s['flown']['duration_s']:.2f} s = {s['flown']['duration_s'] / s['flown']['t_min_s']:.2f}x "
                      f"T_min; {s['flown']['escalations']} escalations in all nominal flights. Per-problem mean ratios: "
                      f"flown / toppra {s['flown_over_toppra_per_problem_mean']:.3f}, flown / rrtc "
                      f"{s['flown_over_rrtc_per_problem_mean']:.3f}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="chekhov bench motion", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="*", type=Path, default=[Path(s) for s in SCENES])
    ap.add_argument("--random", type=int, default=20, help="random node pairs per scene")
    ap.add_argument("--pose-pairs", type=int, default=None, help="only the first N ordered pose pairs (default: all)")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--time-limit", type=float, default=5.0, help="RRTConnect budget per problem [s]")
    ap.add_argument("--no-envelope", action="store_true",
                    help="skip the scenario-window and 40 N push checks (they run every shipped scenario)")
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--stem", default="motion", help="output file names (default: motion.{csv,json,md,png})")
    a = ap.parse_args(argv)
    if a.random < 0 or (a.pose_pairs is not None and a.pose_pairs < 0):
        ap.error("--random / --pose-pairs: expected counts >= 0")
    machine = machine_info()
    rows, infos, summaries, extra = [], [], [], []
    t0 = time.perf_counter()
    for path in a.scenes:
        r, info = run_scene(path, n_random=a.random, pose_pairs=a.pose_pairs, seed=a.seed, time_limit_s=a.time_limit,
                            cache_dir=a.cache_dir, progress=os.isatty(2))
        rows += r
        infos.append(info)
        summaries.append(summarize(r, info["scene"]))
        if not a.no_envelope:
            extra += envelope(path, a.cache_dir)
    tgts = targets(summaries, extra)
    a.out.mkdir(parents=True, exist_ok=True)
    write_csv(a.out / f"{a.stem}.csv", rows)
    cmd = "chekhov bench motion " + " ".join(argv)
    write_json(a.out / f"{a.stem}.json", {"machine": machine, "command": cmd.strip(), "wall_s": time.perf_counter() - t0,
                                          "infos": infos, "summaries": summaries, "targets": tgts, "rows": rows})
    plot(rows, summaries, a.out / f"{a.stem}.png")
    write_markdown(a.out / f"{a.stem}.md", markdown(summaries, tgts, infos, cmd.strip(), machine))
    print((a.out / f"{a.stem}.md").read_text())
    for t in tgts:
        print(f"{t['status']:>6}  {t['target']}: {t['value']}")
    return 0
