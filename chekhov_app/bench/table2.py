"""Paper Table 2: planning time on random queries, Chekhov against OMPL RRT, RRTConnect and PRM.

Protocol: ``--problems`` (200) random start/goal pairs of roadmap nodes, each with one random cube placed in the
workspace (start and goal kept valid). Chekhov's time is the obstacle update up to the active goal's exact path
(detection + single-pair search) plus building the QCP (tubes + schedule); the all-pairs restore is deferred, as in
the workbench. OMPL (pip ``ompl``) solves the same problem with the same CollisionChecker, margin and 0.05 rad
segment resolution, then ``simplifyMax``. Both paths are time-parameterized the same way: every segment rest to
rest at 1.5 x its flow tube's minimum time (the schedule's default preference), so executed durations compare.
Predictability: one query repeated ``--repeats`` times (OMPL with a new seed each time). Results go to
docs/benchmarks/table2_<scene>.{csv,json,md,png}.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ._common import DEFAULT_OUT

PAPER = {"Chekhov": (0.0425, 0.0213, 0.0191, 0.138), "RRT": (0.188, 0.12, 0.01, 5.0),
         "RRTConnect": (0.042, 0.04, 0.014, 0.45), "PRM": (0.12, 0.08, 0.07, 0.2)}
PLANNERS = ("RRTConnect", "RRT", "PRM")
SHORTCUT = "Chekhov+shortcut"  # the executive's plans (Executive.shortcut tries per plan)
ALPHA = 1.5


def _path_length(P: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()) if len(P) > 1 else 0.0


def _executed_duration(P: np.ndarray, limits, spec) -> float:
    from ..tubes import build_tube

    return float(sum(ALPHA * build_tube(a, b, limits, spec).duration_bounds[0] for a, b in zip(P[:-1], P[1:])
                     if np.abs(b - a).max() > 1e-9))


def _problems(wb, rng, count, size_lo, size_hi, lo, hi):
    from ..scene import Box

    n = len(wb.nodes)
    out = []
    while len(out) < count:
        a, b = (int(x) for x in rng.choice(n, 2, replace=False))
        s = float(rng.uniform(size_lo, size_hi))
        box = Box("obstacle", (s, s, s), tuple(rng.uniform(lo, hi)))
        wb.add_obstacle(box)
        ok = wb.is_valid(wb.nodes[a]) and wb.is_valid(wb.nodes[b])
        wb.remove_obstacle("obstacle")
        if ok:
            out.append((a, b, box))
    return out


def run(scene, *, problems, repeats, seed, cache_dir, time_limit_s, planners=PLANNERS, progress=True):
    from ..collision import CollisionChecker
    from ..errors import PlanningError
    from ..executive.executive import SHORTCUT_TRIES
    from ..workbench import Workbench
    from ..roadmap.sampling_planner import OmplPlanner

    wb = Workbench(scene, cache_dir=cache_dir, progress=progress, defer_restore=True)
    for name in list(wb.obstacles):
        wb.remove_obstacle(name)
    wb.restore_all_pairs()
    rng = np.random.default_rng(seed)
    lo = np.asarray(scene.roadmap.workspace_lo, float)
    hi = np.asarray(scene.roadmap.workspace_hi, float)
    probs = _problems(wb, rng, problems, 0.1, 0.3, lo, hi)
    clean = wb.checkpoint()
    spec = wb._tube_spec()
    limits = wb.robot.limits
    checker = CollisionChecker(wb.robot, scene.static, (), margin_m=wb.margin_m,
                               base_dir=scene.path.parent if scene.path else None,
                               allowed_self_pairs=wb.roadmap.meta.get("allowed_self_pairs"))
    omplers = {p: OmplPlanner(checker, limits, p, resolution_rad=wb.resolution_rad) for p in planners}
    rows = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(probs), desc="table2", unit="problem")
    for k, (a, b, box) in enumerate(probs):
        wb.set_active(a, b)
        t0 = time.perf_counter()
        rep = wb.add_obstacle(box)
        try:
            plan = wb.plan(b, start=a)
            ok = True
        except PlanningError:
            plan, ok = None, False
        t_total = time.perf_counter() - t0
        row = {"problem": k, "start": a, "goal": b, "box_m": box.size[0], "planner": "Chekhov", "success": ok,
               "time_s": t_total, "update_s": rep.detection_s + rep.active_path_s, "solve_s": t_total,
               "simplify_s": 0.0, "edges_changed": rep.edges_changed}
        if ok:
            row.update(waypoints=len(plan.waypoints), path_length_rad=_path_length(plan.waypoints),
                       executed_s=plan.duration_s)
        rows.append(row)
        # The same update, then the plan the executive flies: roadmap nodes skipped by checked straight tubes.
        t1 = time.perf_counter()
        try:
            sc = wb.plan_route([b], start=a, shortcut=SHORTCUT_TRIES) if ok else None
        except PlanningError:
            sc = None
        t_sc = rep.detection_s + rep.active_path_s + (time.perf_counter() - t1)
        r = {**row, "planner": SHORTCUT, "success": sc is not None, "time_s": t_sc, "solve_s": t_sc,
             "simplify_s": time.perf_counter() - t1}
        if sc is not None:
            r.update(waypoints=len(sc.waypoints), path_length_rad=_path_length(sc.waypoints), executed_s=sc.duration_s)
        rows.append(r)
        checker.add_obstacle(box)
        for p, op in omplers.items():
            res = op.solve(wb.nodes[a], wb.nodes[b], time_limit_s=time_limit_s, seed=k)
            r = {"problem": k, "start": a, "goal": b, "box_m": box.size[0], "planner": p, "success": bool(res.success),
                 "time_s": res.total_s, "update_s": 0.0, "solve_s": res.solve_s, "simplify_s": res.simplify_s,
                 "edges_changed": 0}
            if res.success:
                r.update(waypoints=len(res.path), path_length_rad=_path_length(res.path),
                         executed_s=_executed_duration(res.path, limits, spec))
            rows.append(r)
        checker.remove_obstacle("obstacle")
        wb.rollback(clean)  # back to the obstacle-free roadmap (untimed; the restore is table 1's subject)
        if bar:
            bar.update()
    if bar:
        bar.close()
    pred = _predictability(wb, omplers.get("RRTConnect"), checker, probs, repeats, time_limit_s)
    info = {"scene": scene.name, "nodes": int(len(wb.nodes)), "edges": int(len(wb.edges)), "problems": len(probs),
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
        _, Q = wb.plan(b, start=a).sample(0.02)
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


def summarize(rows):
    out = []
    ch = {r["problem"]: r for r in rows if r["planner"] == "Chekhov"}
    for p in ["Chekhov", SHORTCUT, *PLANNERS]:
        rs = [r for r in rows if r["planner"] == p]
        if not rs:
            continue
        t = np.array([r["time_s"] for r in rs])
        solve = np.array([r["solve_s"] for r in rs])
        both = [r for r in rs if r["success"] and ch.get(r["problem"], {}).get("success")]
        s = {"planner": p, "problems": len(rs), "success_rate": float(np.mean([r["success"] for r in rs])),
             "mean_s": t.mean(), "std_s": t.std(), "min_s": t.min(), "max_s": t.max(),
             "p50_s": float(np.percentile(t, 50)), "p99_s": float(np.percentile(t, 99)),
             "solve_p50_s": float(np.percentile(solve, 50)), "solve_p99_s": float(np.percentile(solve, 99)),
             "path_length_rad_mean": float(np.mean([r["path_length_rad"] for r in both])) if both else float("nan"),
             "executed_s_mean": float(np.mean([r["executed_s"] for r in both])) if both else float("nan"),
             "both_solved": len(both)}
        out.append(s)
    base = next((s for s in out if s["planner"] == "Chekhov"), None)
    for s in out:
        s["p50_ratio_chekhov_over"] = base["p50_s"] / s["p50_s"] if base else float("nan")
        s["p99_ratio_chekhov_over"] = base["p99_s"] / s["p99_s"] if base else float("nan")
    return out


def plot(rows, pred, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    names = ["Chekhov", SHORTCUT, *PLANNERS]
    data = [np.array([r["time_s"] for r in rows if r["planner"] == p]) * 1e3 for p in names]
    keep = [(n, d) for n, d in zip(names, data) if len(d)]
    ax[0].boxplot([d for _, d in keep], whis=(1, 99))
    ax[0].set_xticks(range(1, len(keep) + 1), [n for n, _ in keep])
    ax[0].set_yscale("log")
    ax[0].set_ylabel("planning time [ms] (whiskers p1-p99)")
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


def write(rows, pred, info, summary, out: Path, stem: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in rows for k in r}, key=lambda k: list(rows[0]).index(k) if k in rows[0] else 99)
    with open(out / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    pj = {k: v for k, v in pred.items() if k not in ("chekhov", "rrtconnect")}
    (out / f"{stem}.json").write_text(json.dumps({"info": info, "summary": summary, "predictability": pj, "rows": rows},
                                                 indent=1, default=float))
    plot(rows, pred, out / f"{stem}.png", f"Table 2 protocol on {info['scene']} ({info['nodes']} nodes)")
    lines = [f"# Table 2 protocol ({info['scene']}: {info['nodes']} nodes, {info['edges']} directed edges, "
             f"{info['problems']} problems)", "",
             f"Rerun: `chekhov bench table2 scenes/{info['scene']}.toml`. Times in ms, wall clock on this machine, same run. OMPL time = solve",
             f"+ simplifyMax (time limit {info['time_limit_s']} s); Chekhov time = obstacle update to the exact path + QCP build.",
             f"{SHORTCUT}: the same update, then the plan the executive flies (roadmap nodes skipped by checked straight",
             "local tubes; simplify column = the shortcut pass). Executed duration: Chekhov's own schedule (rest at every",
             "waypoint); OMPL paths get the same tubes per simplified segment.",
             "Path length and executed duration are means over problems both Chekhov and that planner solved.", "",
             "| planner | success | mean | std | min | max | p50 | p99 | solve-only p50 / p99 | path length rad | executed s | "
             "Chekhov/this p50 | Chekhov/this p99 | paper mean / std / min / max s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        p = PAPER.get(s["planner"])
        lines.append(
            f"| {s['planner']} | {s['success_rate'] * 100:.1f} % | {s['mean_s'] * 1e3:.2f} | {s['std_s'] * 1e3:.2f} | "
            f"{s['min_s'] * 1e3:.2f} | {s['max_s'] * 1e3:.1f} | {s['p50_s'] * 1e3:.2f} | {s['p99_s'] * 1e3:.1f} | "
            f"{s['solve_p50_s'] * 1e3:.2f} / {s['solve_p99_s'] * 1e3:.1f} | {s['path_length_rad_mean']:.2f} | "
            f"{s['executed_s_mean']:.2f} | {s['p50_ratio_chekhov_over']:.3f} | {s['p99_ratio_chekhov_over']:.3f} | "
            + (f"{p[0]} / {p[1]} / {p[2]} / {p[3]} |" if p else "- |"))
    if pred:
        lines += ["", f"Predictability (one query with a blocked straight line, {len(pred['chekhov'])} repeats): largest tool-path "
                      f"deviation from the mean path, Chekhov {pred['chekhov_spread_m'] * 100:.2f} cm, RRTConnect "
                      f"{pred['rrtconnect_spread_m'] * 100:.2f} cm."]
    lines += ["", "The paper's figures (MoveIt + OpenRAVE, 2015 laptop) include MoveIt's request overhead; the authors say",
              "the bare APSP lookup was about three orders of magnitude faster than their table."]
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
    a = ap.parse_args(argv)
    scene = load_scene(a.scene)
    samples, problems, repeats = (80, 8, 3) if a.quick else (a.samples, a.problems, a.repeats)
    scene = replace(scene, roadmap=replace(scene.roadmap, samples=samples))
    rows, pred, info = run(scene, problems=problems, repeats=repeats, seed=a.seed, cache_dir=a.cache_dir,
                           time_limit_s=a.time_limit)
    summary = summarize(rows)
    md = write(rows, pred, info, summary, a.out, f"table2_{scene.name}")
    print(md.read_text())
    return 0
