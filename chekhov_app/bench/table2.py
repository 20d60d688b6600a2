"""Paper Table 2: planning on random queries and on every pose pair, Chekhov against OMPL.

Problems, the same for every planner: ``--problems`` (200) random start/goal pairs of roadmap nodes, each with one
random cube in the workspace (start and goal kept valid), then every ordered pair of the scene's pre-grasp poses
with no movable obstacle (what a user asks most). A refusal counts as a failure.

Rows, the equal-quality comparison first:
- ``Chekhov as flown``: the facade as the README shows it (a default ``Workbench``: the all-pairs restore runs on
  its background thread), ``add_obstacle`` then ``plan_route(..., shortcut=30)``, the plan the executive flies, with the
  sampling fallback at the same budget OMPL gets. Where the fallback answered, the same query is asked again at
  once: the roadmap has learned it, and that repeat is timed on its own.
- ``RRTConnect + simplify`` (and RRT, PRM fresh per query): OMPL with the same CollisionChecker, margin and 0.05 rad
  segment test; time = solve + simplifyMax; setup and our final path check are reported apart (``overhead``).
- ``PRM (reused)``: one PRM kept across the pose-pair problems, as PRM users run it in a static world (random-box
  problems change the world, where a kept PRM roadmap would be invalid, so it does not run them).
- ``Chekhov graph (paper protocol)``: obstacle update to the active goal's exact path + QCP, restore deferred, no
  shortcut, no fallback: the paper's Table 2 measurement.
The facade timing (``--facade`` problems, apart from the rows): one box dragged by ``move_obstacle`` then
``plan_route(shortcut=30)``, on the scene's own roadmap (what ``Workbench.from_scene`` gives a user; Table 2's
``--samples`` roadmap only with ``--facade-samples``), against RRTConnect + simplify on the same problems.
Executed duration: Chekhov's own schedule; OMPL paths get the same tubes per simplified segment, rest to rest at
1.5 x each tube's minimum time (the schedule's default preference). Results go to
docs/benchmarks/table2_<scene>.{csv,json,md,png}.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np

from ._common import DEFAULT_OUT

if TYPE_CHECKING:
    from ..scene import Box

PAPER = {"Chekhov graph (paper protocol)": (0.0425, 0.0213, 0.0191, 0.138), "RRT": (0.188, 0.12, 0.01, 5.0),
         "RRTConnect + simplify": (0.042, 0.04, 0.014, 0.45), "PRM": (0.12, 0.08, 0.07, 0.2)}
PLANNERS = ("RRTConnect", "RRT", "PRM")
FLOWN = "Chekhov as flown"
GRAPH = "Chekhov graph (paper protocol)"
REUSED = "PRM (reused)"
ALPHA = 1.5
#: VAMP's published MotionBenchMaker figures (Ryzen 9 7950X, one core; other robots, problems and hardware).
VAMP = ("VAMP (Thomason, Kingston, Kavraki), published MotionBenchMaker figures on a Ryzen 9 7950X, one core: "
        "Panda RRTConnect p50 35 us, p95 343 us, with simplification p50 99 us, 699/699 solved; UR5 p50 39 us; "
        "Fetch p50 828 us, p95 16 ms, 668/679 solved. A different-hardware, different-problem reference only.")


def _row_name(planner: str) -> str:
    return "RRTConnect + simplify" if planner == "RRTConnect" else planner


def _path_length(P: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()) if len(P) > 1 else 0.0


def _executed_duration(P: np.ndarray, limits, spec) -> float:
    from ..tubes import build_tube

    return float(sum(ALPHA * build_tube(a, b, limits, spec).duration_bounds[0] for a, b in zip(P[:-1], P[1:])
                     if np.abs(b - a).max() > 1e-9))


def _problems(wb, rng, count, size_lo, size_hi, lo, hi):
    from ..scene import Box

    n = len(wb.nodes)
    out: list[tuple[str, int, int, Box]] = []
    while len(out) < count:
        a, b = (int(x) for x in rng.choice(n, 2, replace=False))
        s = float(rng.uniform(size_lo, size_hi))
        box = Box("obstacle", (s, s, s), tuple(rng.uniform(lo, hi)))
        wb.add_obstacle(box)
        ok = wb.is_valid(wb.nodes[a]) and wb.is_valid(wb.nodes[b])
        wb.remove_obstacle("obstacle")
        if ok:
            out.append(("random", a, b, box))
    return out


def _pose_problems(wb):
    names = sorted(wb.node_names)
    return [("pose", wb.node_names[a], wb.node_names[b], None) for a, b in itertools.permutations(names, 2)]


def _plan_row(kind, k, a, b, box, planner, ok, time_s, **extra):
    return {"kind": kind, "problem": k, "start": a, "goal": b, "box_m": box.size[0] if box else 0.0,
            "planner": planner, "success": bool(ok), "time_s": time_s, **extra}


def _flown(wb, kind, k, a, b, box, tries, budget_s):
    """The README facade with its defaults, the plan the executive flies; a fallback answer is asked again."""
    from ..errors import PlanningError

    t0 = time.perf_counter()
    if box is not None:
        wb.add_obstacle(box)
    why = ""  # the refusal's reason when there is no plan
    try:
        plan = wb.plan_route([b], start=a, shortcut=tries, fallback_s=budget_s)
    except PlanningError as err:
        plan, why = None, err.reason
    t = time.perf_counter() - t0
    row = _plan_row(kind, k, a, b, box, FLOWN, plan is not None, t, solve_s=t, simplify_s=0.0,
                    source=str(plan.source) if plan else why)
    if plan is not None:
        row.update(waypoints=len(plan.waypoints), path_length_rad=_path_length(plan.waypoints),
                   executed_s=plan.duration_s)
        if plan.source == "fallback":
            t1 = time.perf_counter()
            again = wb.plan_route([b], start=a, shortcut=tries, fallback_s=budget_s)
            row.update(repeat_s=time.perf_counter() - t1, repeat_source=str(again.source))
    return row


def _graph(wb, kind, k, a, b, box):
    """The paper's measurement: update to the active goal's exact path (restore deferred) + the QCP."""
    from ..errors import PlanningError

    wb.set_active(a, b)
    t0 = time.perf_counter()
    rep = wb.add_obstacle(box) if box is not None else None
    try:
        plan = wb.plan(b, start=a, fallback_s=0)
    except PlanningError:
        plan = None
    t = time.perf_counter() - t0
    row = _plan_row(kind, k, a, b, box, GRAPH, plan is not None, t, solve_s=t, simplify_s=0.0,
                    update_s=(rep.detection_s + rep.active_path_s) if rep else 0.0,
                    edges_changed=rep.edges_changed if rep else 0)
    if plan is not None:
        row.update(waypoints=len(plan.waypoints), path_length_rad=_path_length(plan.waypoints),
                   executed_s=plan.duration_s)
    wb.set_active(None, None)
    return row


def _ompl_row(res, kind, k, a, b, box, name, limits, spec):
    r = _plan_row(kind, k, a, b, box, name, res.success, res.solve_s + res.simplify_s, solve_s=res.solve_s,
                  simplify_s=res.simplify_s, overhead_s=res.overhead_s)
    if res.success:
        r.update(waypoints=len(res.path), path_length_rad=_path_length(res.path),
                 executed_s=_executed_duration(res.path, limits, spec))
    return r


#: The speed targets at the facade (issue 14): (label, key, bound, op).
FACADE_TARGETS = (("facade move + plan p50 [ms]", "p50_ms", 1.5, "<="),
                  ("facade move + plan p99 [ms]", "p99_ms", 6.0, "<="),
                  ("facade / (RRTConnect + simplify) at p50", "ratio_p50", 0.1, "<="),
                  ("facade / (RRTConnect + simplify) at p99", "ratio_p99", 0.15, "<="),
                  ("first move + plan after construction [ms]", "first_ms", 50.0, "<="))


class _FacadeRow(TypedDict):
    facade_s: float
    facade_ok: bool
    source: str
    rrtc_s: float
    rrtc_ok: bool


def facade(scene, *, problems, seed, cache_dir, time_limit_s, size_m=0.3):
    """The call a user makes, timed as made: a default ``Workbench`` (README), one 0.3 m box dragged to random
    places (``move_obstacle``), then ``plan_route(..., shortcut=30)`` between random roadmap nodes, the plan the
    executive flies; RRTConnect + simplify with the same checker on the same problems. The first move + plan after
    construction is timed on its own."""
    from ..collision import CollisionChecker
    from ..errors import PlanningError
    from ..executive.executive import SHORTCUT_TRIES
    from ..roadmap.sampling_planner import OmplPlanner
    from ..scene import Box
    from ..workbench import Workbench

    if problems < 1:
        raise ValueError(f"problems: the facade timing needs at least 1 problem (got {problems})")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rng = np.random.default_rng(seed + 1)
    lo = np.asarray(scene.roadmap.workspace_lo, float)
    hi = np.asarray(scene.roadmap.workspace_hi, float)
    t0 = time.perf_counter()
    wb = Workbench(scene, cache_dir=cache_dir, keep_learned=False)
    build_s = time.perf_counter() - t0
    wb.add_obstacle(Box("dragged", (size_m,) * 3, tuple(rng.uniform(lo, hi))))
    checker = CollisionChecker(wb.robot, scene.static, (), margin_m=wb.margin_m,
                               base_dir=scene.path.parent if scene.path else None,
                               allowed_self_pairs=wb.roadmap.meta.get("allowed_self_pairs"))
    checker.add_obstacle(wb.obstacles["dragged"])
    rrtc = OmplPlanner(checker, wb.robot.limits, "RRTConnect", resolution_rad=wb.resolution_rad)
    n = len(wb.nodes)
    rows: list[_FacadeRow] = []
    first_s: float | None = None
    while len(rows) < problems:
        p = tuple(rng.uniform(lo, hi))
        a, b = (int(x) for x in rng.choice(n, 2, replace=False))
        t = time.perf_counter()
        wb.move_obstacle("dragged", p)
        try:
            plan = wb.plan_route([b], start=a, shortcut=SHORTCUT_TRIES)
            ok, src = True, str(plan.source)
        except PlanningError as err:
            ok, src = False, err.reason
        dt = time.perf_counter() - t
        if first_s is None:
            first_s = dt
            continue  # the first call is its own figure
        if not (wb.is_valid(wb.nodes[a]) and wb.is_valid(wb.nodes[b])):
            continue  # the box covers an end: no planner can answer; not a problem of this table
        checker.move_obstacle("dragged", p)
        res = rrtc.solve(wb.nodes[a], wb.nodes[b], time_limit_s=time_limit_s, seed=len(rows))
        rows.append({"facade_s": dt, "facade_ok": ok, "source": src, "rrtc_s": res.solve_s + res.simplify_s,
                     "rrtc_ok": bool(res.success)})
    if first_s is None:  # problems >= 1: the loop's first pass set it
        raise AssertionError("facade: no first call timed")
    f = np.array([r["facade_s"] for r in rows])
    o = np.array([r["rrtc_s"] for r in rows])
    out: dict[str, Any] = {"problems": len(rows), "load": load, "nodes": n, "samples": scene.roadmap.samples, "build_s": build_s, "first_ms": first_s * 1e3,
           "p50_ms": float(np.percentile(f, 50)) * 1e3, "p99_ms": float(np.percentile(f, 99)) * 1e3,
           "rrtc_p50_ms": float(np.percentile(o, 50)) * 1e3, "rrtc_p99_ms": float(np.percentile(o, 99)) * 1e3,
           "facade_solved": sum(r["facade_ok"] for r in rows), "rrtc_solved": sum(r["rrtc_ok"] for r in rows),
           "sources": {k: sum(r["source"] == k for r in rows) for k in {r["source"] for r in rows}}}
    out["ratio_p50"] = out["p50_ms"] / out["rrtc_p50_ms"]
    out["ratio_p99"] = out["p99_ms"] / out["rrtc_p99_ms"]
    # the targets count every problem (a problem with no free path costs either planner its whole budget);
    # apart, the problems both answered, where the time is planning rather than the budget running out
    both = np.array([r["facade_ok"] and r["rrtc_ok"] for r in rows])
    if both.any():
        out.update(both_solved=int(both.sum()), both_p50_ms=float(np.percentile(f[both], 50)) * 1e3,
                   both_p99_ms=float(np.percentile(f[both], 99)) * 1e3,
                   both_rrtc_p50_ms=float(np.percentile(o[both], 50)) * 1e3,
                   both_rrtc_p99_ms=float(np.percentile(o[both], 99)) * 1e3)
    out["targets"] = [(label, out[key], bound, op, bool(out[key] <= bound if op == "<=" else out[key] >= bound))
                      for label, key, bound, op in FACADE_TARGETS]
    return out


def run(scene, *, problems, repeats, seed, cache_dir, time_limit_s, planners=PLANNERS, progress=True,
        pose_pairs: int | None = None):
    from ..collision import CollisionChecker
    from ..executive.executive import SHORTCUT_TRIES
    from ..roadmap.sampling_planner import OmplPlanner
    from ..workbench import Workbench

    wb = Workbench(scene, cache_dir=cache_dir, progress=progress, keep_learned=False)  # README defaults, as flown
    # the paper protocol's graph: restore deferred (untimed), never taught by a fallback
    wg = Workbench(scene, cache_dir=cache_dir, learn=False, restore="manual")
    for w in (wb, wg):
        for name in list(w.obstacles):
            w.remove_obstacle(name)
        w.restore_all_pairs()
    rng = np.random.default_rng(seed)
    lo = np.asarray(scene.roadmap.workspace_lo, float)
    hi = np.asarray(scene.roadmap.workspace_hi, float)
    probs = _problems(wb, rng, problems, 0.1, 0.3, lo, hi) + _pose_problems(wb)[:pose_pairs]
    clean, clean_g = wb.checkpoint(), wg.checkpoint()
    spec = wb.tube_spec()
    limits = wb.robot.limits
    checker = CollisionChecker(wb.robot, scene.static, (), margin_m=wb.margin_m,
                               base_dir=scene.path.parent if scene.path else None,
                               allowed_self_pairs=wb.roadmap.meta.get("allowed_self_pairs"))
    omplers = {p: OmplPlanner(checker, limits, p, resolution_rad=wb.resolution_rad) for p in planners}
    kept_prm = OmplPlanner(checker, limits, "PRM", resolution_rad=wb.resolution_rad, reuse=True)
    rows = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(probs), desc="table2", unit="problem")
    for k, (kind, a, b, box) in enumerate(probs):
        rows.append(_flown(wb, kind, k, a, b, box, SHORTCUT_TRIES, time_limit_s))
        rows.append(_graph(wg, kind, k, a, b, box))
        if box is not None:  # the box goes, and what the fallback learned with it (untimed); pose problems keep it
            wb.rollback(clean)
            wg.rollback(clean_g)
            checker.add_obstacle(box)
        for p, op in omplers.items():
            res = op.solve(wb.nodes[a], wb.nodes[b], time_limit_s=time_limit_s, seed=k)
            rows.append(_ompl_row(res, kind, k, a, b, box, _row_name(p), limits, spec))
        if box is None:
            res = kept_prm.solve(wb.nodes[a], wb.nodes[b], time_limit_s=time_limit_s, seed=k)
            rows.append(_ompl_row(res, kind, k, a, b, box, REUSED, limits, spec))
        else:
            checker.remove_obstacle("obstacle")
        if bar:
            bar.update()
    if bar:
        bar.close()
    randoms = [p for p in probs if p[0] == "random"]
    pred = _predictability(wg, omplers.get("RRTConnect"), checker, [p[1:] for p in randoms], repeats, time_limit_s)
    info = {"scene": scene.name, "nodes": int(len(wb.nodes)), "edges": int(len(wb.edges)), "problems": len(probs),
            "random_problems": len(randoms), "pose_problems": len(probs) - len(randoms),
            "time_limit_s": time_limit_s, "roadmap": wb.roadmap_source}
    return rows, pred, info


def _predictability(wb, rrtc, checker, probs, repeats, time_limit_s):
    """One query (the first problem whose straight segment is blocked) repeated: spread of the tool paths."""
    if rrtc is None or not probs:
        return {}
    a, b, box = probs[0]
    for cand in probs:
        if not rrtc.segment_valid(wb.nodes[cand[0]], wb.nodes[cand[1]]):
            a, b, box = cand
            break
    wb.add_obstacle(box)
    checker.add_obstacle(box)
    ch, om = [], []
    for r in range(repeats):
        _, Q = wb.plan(b, start=a, fallback_s=0).sample(0.02)
        ch.append(_tool_path(wb, Q))
        res = rrtc.solve(wb.nodes[a], wb.nodes[b], time_limit_s=time_limit_s, seed=1000 + r)
        if res.success:
            om.append(_tool_path(wb, _densify(res.path, 0.02)))
    wb.remove_obstacle("obstacle")
    checker.remove_obstacle("obstacle")
    return {"start": int(a), "goal": int(b), "chekhov": ch, "rrtconnect": om,
            "chekhov_spread_m": _spread(ch), "rrtconnect_spread_m": _spread(om)}


def _densify(P, step):
    out = [P[0]]
    for x, y in zip(P[:-1], P[1:]):
        n = max(1, int(np.ceil(np.abs(y - x).max() / step)))
        out += [x + (y - x) * s for s in np.linspace(0, 1, n + 1)[1:]]
    return np.array(out)


def _tool_path(wb, Q, n=100):
    P = wb.robot.fk_batch(Q, "tool")[:, :3, 3]
    d = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    s = np.linspace(0, d[-1], n) if d[-1] > 0 else np.zeros(n)
    return np.stack([np.interp(s, d, P[:, i]) for i in range(3)], 1)


def _spread(paths) -> float:
    """Largest distance of any arc-length-resampled tool path from the mean path [m]."""
    if len(paths) < 2:
        return 0.0
    A = np.array(paths)
    return float(np.linalg.norm(A - A.mean(0), axis=2).max())


ORDER = (FLOWN, "RRTConnect + simplify", GRAPH, "RRT", "PRM", REUSED)


def summarize(rows):
    """Per (problem kind, planner): success over the same problems, times, and quality on problems both it and
    Chekhov as flown solved."""
    out = []
    for kind in ("all", "random", "pose"):
        sel = [r for r in rows if kind == "all" or r["kind"] == kind]
        flown = {r["problem"]: r for r in sel if r["planner"] == FLOWN}
        for p in ORDER:
            rs = [r for r in sel if r["planner"] == p]
            if not rs:
                continue
            t = np.array([r["time_s"] for r in rs])
            solve = np.array([r["solve_s"] for r in rs])
            over = [r["overhead_s"] for r in rs if "overhead_s" in r]
            both = [r for r in rs if r["success"] and flown.get(r["problem"], {}).get("success")]
            s = {"kind": kind, "planner": p, "problems": len(rs), "solved": int(sum(r["success"] for r in rs)),
                 "success_rate": float(np.mean([r["success"] for r in rs])),
                 "mean_s": t.mean(), "std_s": t.std(), "min_s": t.min(), "max_s": t.max(),
                 "p50_s": float(np.percentile(t, 50)), "p99_s": float(np.percentile(t, 99)),
                 "solve_p50_s": float(np.percentile(solve, 50)), "solve_p99_s": float(np.percentile(solve, 99)),
                 "overhead_p50_s": float(np.percentile(over, 50)) if over else 0.0,
                 "path_length_rad_mean": float(np.mean([r["path_length_rad"] for r in both])) if both else float("nan"),
                 "executed_s_mean": float(np.mean([r["executed_s"] for r in both])) if both else float("nan"),
                 "both_solved": len(both)}
            if p == FLOWN:
                for src in ("graph", "graph+shortcut", "learned", "fallback"):
                    s[f"source_{src}"] = sum(r.get("source") == src for r in rs)
            out.append(s)
        base = next((s for s in out if s["planner"] == FLOWN and s["kind"] == kind), None)
        for s in out:
            if s["kind"] == kind:
                s["p50_ratio_flown_over"] = base["p50_s"] / s["p50_s"] if base and s["p50_s"] > 0 else float("nan")
                s["p99_ratio_flown_over"] = base["p99_s"] / s["p99_s"] if base and s["p99_s"] > 0 else float("nan")
    return out


def targets(rows, info) -> list[tuple[str, str, bool | None]]:
    """(target, measured, met) of the complete-planning issue, from this run; met None = not applicable."""
    out = []
    solved = {p: sum(r["success"] for r in rows if r["planner"] == p) for p in (FLOWN, "RRTConnect + simplify")}
    n = sum(r["planner"] == FLOWN for r in rows)
    out.append((f"success >= RRTConnect's at a {info['time_limit_s']:g} s budget",
                f"{solved[FLOWN]}/{n} vs {solved['RRTConnect + simplify']}/{n}",
                solved[FLOWN] >= solved["RRTConnect + simplify"]))
    poses = [r for r in rows if r["planner"] == FLOWN and r["kind"] == "pose"]
    ok = sum(r["success"] for r in poses)
    out.append(("every ordered pose pair plans with no obstacles", f"{ok}/{len(poses)}", ok == len(poses)))
    fb = {r["problem"]: r for r in rows if r["planner"] == FLOWN and r.get("source") == "fallback"}
    rc = {r["problem"]: r for r in rows if r["planner"] == "RRTConnect + simplify" and r["problem"] in fb}
    if fb:
        mine = float(np.percentile([r["time_s"] for r in fb.values()], 50))
        both = [p for p in fb if p in rc and rc[p]["success"]]  # RRTConnect's time where it answered too
        theirs = float(np.percentile([rc[p]["time_s"] for p in both], 50)) if both else float("nan")
        if theirs > 0:
            out.append(("fallback answers at p50 <= 1.5x RRTConnect's own time (same problems)",
                        f"{mine * 1e3:.1f} ms vs {theirs * 1e3:.1f} ms over {len(fb)} problems ({len(both)} that "
                        f"RRTConnect also solved) = {mine / theirs:.2f}x", bool(mine <= 1.5 * theirs)))
        else:
            out.append(("fallback answers at p50 <= 1.5x RRTConnect's own time (same problems)",
                        f"{mine * 1e3:.1f} ms over {len(fb)} problems; RRTConnect solved none of them", None))
        rep = [r for r in fb.values() if "repeat_s" in r]
        graph = sum(r["repeat_source"] != "fallback" for r in rep)
        p50 = float(np.percentile([r["repeat_s"] for r in rep], 50)) if rep else float("nan")
        out.append(("a repeated query after learning is a graph answer, <= 2 ms p50",
                    f"{graph}/{len(rep)} graph answers, p50 {p50 * 1e3:.2f} ms", bool(graph == len(rep) and p50 <= 2e-3)))
    else:
        out.append(("fallback answers at p50 <= 1.5x RRTConnect's own time", "no problem needed the fallback", None))
        out.append(("a repeated query after learning is a graph answer, <= 2 ms p50", "no fallback answer to repeat", None))
    return out


def verdict(met: bool | None) -> str:
    return "n/a" if met is None else "met" if met else "missed"


def plot(rows, pred, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    names = list(ORDER)
    data = [np.array([r["time_s"] for r in rows if r["planner"] == p]) * 1e3 for p in names]
    keep = [(n, d) for n, d in zip(names, data) if len(d)]
    ax[0].boxplot([d for _, d in keep], whis=(1, 99))
    ax[0].set_xticks(range(1, len(keep) + 1), [n for n, _ in keep])
    ax[0].set_yscale("log")
    ax[0].set_ylabel("planning time [ms] (whiskers p1-p99)")
    ax[0].set_xticklabels([n.replace(" ", "\n", 1) for n, _ in keep], fontsize=7)
    ax[0].set_title("time per query (update + query for Chekhov)")
    for p in names:
        e = [r["executed_s"] for r in rows if r["planner"] == p and r["success"] and "executed_s" in r]
        if e:
            ax[1].hist(e, bins=30, alpha=0.5, label=p)
    ax[1].set_xlabel("executed duration [s] (same time parameterization)")
    ax[1].legend(fontsize=7)
    if pred:
        for P in pred["rrtconnect"]:
            ax[2].plot(P[:, 0], P[:, 1], color="#dd8452", lw=0.8, alpha=0.7)
        for P in pred["chekhov"]:
            ax[2].plot(P[:, 0], P[:, 1], color="#4c72b0", lw=2)
        ax[2].set_title(f"20 repeats: tool paths (x-y); spread Chekhov {pred['chekhov_spread_m'] * 100:.1f} cm, "
                        f"RRTConnect {pred['rrtconnect_spread_m'] * 100:.1f} cm", fontsize=8)
        ax[2].set_aspect("equal")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(rows, pred, info, summary, out: Path, stem: str, fac: dict | None = None) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in rows for k in r}, key=lambda k: list(rows[0]).index(k) if k in rows[0] else 99)
    with open(out / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    goals = targets(rows, info)
    pj = {k: v for k, v in pred.items() if k not in ("chekhov", "rrtconnect")}
    (out / f"{stem}.json").write_text(json.dumps({"info": info, "summary": summary, "predictability": pj, "facade": fac,
                                                  "targets": [{"target": t, "measured": m, "verdict": verdict(v)}
                                                              for t, m, v in goals], "rows": rows},
                                                 indent=1, default=float))
    plot(rows, pred, out / f"{stem}.png", f"Table 2 protocol on {info['scene']} ({info['nodes']} nodes)")
    lines = [f"# Table 2 protocol ({info['scene']}: {info['nodes']} nodes, {info['edges']} directed edges; "
             f"{info['random_problems']} random problems with a box + {info['pose_problems']} ordered pose pairs)", "",
             f"Rerun: `chekhov bench table2 scenes/{info['scene']}.toml`. Wall clock on this shared 2-core machine, one "
             f"run; every planner gets the same problems and a {info['time_limit_s']:g} s budget; a refusal is a failure.",
             f"*{FLOWN}*: a default `Workbench` (the all-pairs restore on its background thread), `add_obstacle` + "
             "`plan_route(shortcut=30)` with the sampling fallback at the same budget. OMPL time = solve + simplifyMax; "
             "its setup and our final path check are the *overhead* column. Executed duration and path length are means "
             f"over problems both that planner and {FLOWN} solved.", "", "## Targets", "",
             "| target | measured | verdict |", "|---|---|---|"]
    lines += [f"| {t} | {m} | **{verdict(v)}** |" for t, m, v in goals]
    if fac:
        lines += _facade_lines(fac)
    for kind, title in (("all", "All problems"), ("random", "Random node pairs with a box"),
                        ("pose", "Every ordered pose pair, no obstacles")):
        part = [x for x in summary if x["kind"] == kind]
        if not part:
            continue
        lines += ["", f"## {title}", "",
                  "| planner | solved | p50 ms | p99 ms | mean ms | max ms | solve-only p50 / p99 ms | overhead p50 ms | "
                  "path rad | executed s | flown/this p50 | flown/this p99 | paper mean / std / min / max s |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for x in part:
            p = PAPER.get(x["planner"]) if kind == "random" else None
            lines.append(
                f"| {x['planner']} | {x['solved']}/{x['problems']} | {x['p50_s'] * 1e3:.2f} | {x['p99_s'] * 1e3:.1f} | "
                f"{x['mean_s'] * 1e3:.2f} | {x['max_s'] * 1e3:.1f} | {x['solve_p50_s'] * 1e3:.2f} / "
                f"{x['solve_p99_s'] * 1e3:.1f} | {x['overhead_p50_s'] * 1e3:.2f} | {x['path_length_rad_mean']:.2f} | "
                f"{x['executed_s_mean']:.2f} | {x['p50_ratio_flown_over']:.3f} | {x['p99_ratio_flown_over']:.3f} | "
                + (f"{p[0]} / {p[1]} / {p[2]} / {p[3]} |" if p else "- |"))
        fl = next(x for x in part if x["planner"] == FLOWN)
        lines += ["", f"{FLOWN} answers by source: " + ", ".join(
            f"{src} {fl[f'source_{src}']}" for src in ("graph", "graph+shortcut", "learned", "fallback")) + "."]
    if pred:
        lines += ["", f"Predictability (one query with a blocked straight line, {len(pred['chekhov'])} repeats): largest tool-path "
                      f"deviation from the mean path, Chekhov {pred['chekhov_spread_m'] * 100:.2f} cm, RRTConnect "
                      f"{pred['rrtconnect_spread_m'] * 100:.2f} cm."]
    lines += ["", "The paper's figures (MoveIt + OpenRAVE, 2015 laptop) include MoveIt's request overhead; the authors say",
              "the bare APSP lookup was about three orders of magnitude faster than their table.", "", VAMP]
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    return out / f"{stem}.md"


def _facade_lines(fac: dict) -> list[str]:
    """The facade's target rows (``| target | measured | verdict |``) and its paragraphs."""
    lines: list[str] = []
    lines += [f"| {label} | {got:.3g} | **{verdict(ok)}** (bound {op} {bound:g}) |"
              for label, got, bound, op, ok in fac["targets"]]
    lines += ["", f"Facade ({fac['problems']} problems, README defaults: the scene's own roadmap, "
                  f"{fac['samples']} samples, {fac['nodes']} nodes; a 0.3 m box moved then "
                  f"`plan_route(shortcut=30)`): p50 {fac['p50_ms']:.2f} ms, p99 {fac['p99_ms']:.2f} ms, "
                  f"solved {fac['facade_solved']}/{fac['problems']}; RRTConnect + simplify, same checker and "
                  f"problems: p50 {fac['rrtc_p50_ms']:.2f} ms, p99 {fac['rrtc_p99_ms']:.2f} ms, solved "
                  f"{fac['rrtc_solved']}/{fac['problems']}. Sources: "
                  + ", ".join(f"{k} {v}" for k, v in sorted(fac["sources"].items()))
                  + f". Workbench construction (cache load + warm-up) {fac['build_s']:.2f} s; first move + plan "
                    f"after it {fac['first_ms']:.1f} ms."]
    if "both_solved" in fac:
        lines += ["", f"Over the {fac['both_solved']} problems both solved (no budget spent on a problem without a "
                      f"free path): facade p50 {fac['both_p50_ms']:.2f} ms, p99 {fac['both_p99_ms']:.2f} ms; "
                      f"RRTConnect + simplify p50 {fac['both_rrtc_p50_ms']:.2f} ms, p99 "
                      f"{fac['both_rrtc_p99_ms']:.2f} ms (ratios {fac['both_p50_ms'] / fac['both_rrtc_p50_ms']:.2f}"
                      f"x / {fac['both_p99_ms'] / fac['both_rrtc_p99_ms']:.2f}x)."]
    return lines


def write_facade(fac: dict, scene_name: str, out: Path) -> Path:
    """``--facade-only``: the facade timing alone, to ``facade_<scene>.{json,md}`` (minutes, not Table 2's hour)."""
    out.mkdir(parents=True, exist_ok=True)
    stem = f"facade_{scene_name}"
    (out / f"{stem}.json").write_text(json.dumps(fac, indent=1, default=float))
    lines = [f"# Facade move + plan on {scene_name} ({fac['nodes']} nodes, {fac['samples']} samples: the shipped roadmap)",
             "", f"Rerun: `chekhov bench table2 scenes/{scene_name}.toml --facade-only`. Wall clock on this shared "
             f"2-core machine, one run (load average {fac.get('load', float('nan')):.1f} at the start); the ratios "
             "are taken in the same run.", "", "| target | measured | verdict |", "|---|---|---|"]
    lines += _facade_lines(fac)
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    return out / f"{stem}.md"


def main(argv: list[str]) -> int:
    from ..cli import DEFAULT_SCENE
    from ..scene import load_scene

    ap = argparse.ArgumentParser(prog="chekhov bench table2", description=__doc__)
    ap.add_argument("scene", nargs="?", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--problems", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--time-limit", type=float, default=5.0)
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--quick", action="store_true", help="small roadmap, 8 problems (smoke run)")
    ap.add_argument("--planners", default=",".join(PLANNERS), help="OMPL planners to compare (comma-separated)")
    ap.add_argument("--pose-pairs", type=int, default=None, help="only the first N ordered pose pairs (default: all)")
    ap.add_argument("--facade", type=int, default=200, help="problems of the facade timing (0: skip it)")
    ap.add_argument("--facade-only", action="store_true",
                    help="only the facade timing, to facade_<scene>.{json,md} (skips Table 2's planner rows)")
    ap.add_argument("--facade-samples", type=int, default=None,
                    help="roadmap samples of the facade timing (default: the scene's own, as Workbench.from_scene "
                         "builds it)")
    a = ap.parse_args(argv)
    if a.facade < 0:
        ap.error(f"--facade: expected a number of problems >= 0, or 0 to skip it (got {a.facade})")
    shipped = load_scene(a.scene)
    if a.facade_samples is not None and a.facade_samples < 1:
        ap.error(f"--facade-samples: expected a number of samples >= 1 (got {a.facade_samples})")
    if a.facade_only:
        if a.facade < 1:
            ap.error(f"--facade-only: needs --facade >= 1 problems (got {a.facade})")
        fac_scene = shipped if a.facade_samples is None else replace(
            shipped, roadmap=replace(shipped.roadmap, samples=a.facade_samples))
        fac = facade(fac_scene, problems=a.facade, seed=a.seed, cache_dir=a.cache_dir, time_limit_s=a.time_limit)
        print(write_facade(fac, shipped.name, a.out).read_text())
        return 0
    samples, problems, repeats = (80, 8, 3) if a.quick else (a.samples, a.problems, a.repeats)
    scene = replace(shipped, roadmap=replace(shipped.roadmap, samples=samples))
    planners = tuple(p for p in a.planners.split(",") if p)
    bad = [p for p in planners if p not in PLANNERS]
    if bad or "RRTConnect" not in planners:
        ap.error(f"--planners: expected a list of {', '.join(PLANNERS)} including RRTConnect (got {a.planners!r})")
    rows, pred, info = run(scene, problems=problems, repeats=repeats, seed=a.seed, cache_dir=a.cache_dir,
                           time_limit_s=a.time_limit, planners=planners, progress=not a.quick,
                           pose_pairs=a.pose_pairs)
    summary = summarize(rows)
    # the facade is timed on the roadmap a user gets from the README (the scene's own samples), not Table 2's
    fac_scene = shipped if a.facade_samples is None else replace(
        shipped, roadmap=replace(shipped.roadmap, samples=a.facade_samples))
    fac = facade(fac_scene, problems=a.facade, seed=a.seed, cache_dir=a.cache_dir, time_limit_s=a.time_limit) if a.facade else None
    md = write(rows, pred, info, summary, a.out, f"table2_{scene.name}", fac)
    print(md.read_text())
    return 0  # a missed target is printed as missed; the run itself succeeded
