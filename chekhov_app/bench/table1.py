"""Paper Table 1: one random cube appears in the workspace; how many edges change and how long the update takes.

Protocol (Hofmann et al. 2015, Table 1 and Figs. 5-6): for each cube edge length, 300 trials each add one
axis-aligned cube at a uniformly random point of the workspace box and then remove it. Each event is split into
detection (swept-volume index + confirmation), the active goal's exact path (single-pair search on the current
weights) and the all-pairs restore (dynamic APSP cleanup + fixup, run inside the call here so it can be timed;
the Workbench's default runs it on a background thread). The baseline, in the same run and on every trial, is a
scipy all-pairs Dijkstra recompute on the same weights. Every trial then removes the cube through the normal
update path and times that too (``remove_update_s``). Trials whose cube encloses the robot's base block every
edge; they are reported as their own row, not mixed into the percentiles. Lookup queries (no change in the
world) are timed too. Every target is printed with met or missed. Results: docs/benchmarks/table1.{csv,json,md,png}.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ._common import DEFAULT_OUT

PAPER = {  # Table 1 of the paper: avg/min/max updated edges, avg/min/max run time [s]
    0.2: (217, 0, 1056, 0.977, 0.000, 9.54),
    0.3: (372, 5, 1040, 1.37, 0.020, 7.56),
    0.4: (450, 81, 931, 1.976, 0.170, 8.06),
    0.5: (498, 198, 1031, 1.497, 0.340, 9.3),
    0.6: (742, 448, 947, 2.57, 1.200, 5.21),
}


def _pct(a, q):
    return float(np.percentile(np.asarray(a, float), q)) if len(a) else float("nan")


#: (label, measured key, bound, "<=" or ">="): the targets this table reports, each with met or missed.
TARGETS = (("event -> active path p50 (all sizes) [ms]", "event_p50_ms", 0.7, "<="),
           ("event -> active path p99 (all sizes) [ms]", "event_p99_ms", 3.0, "<="),
           ("lookup query p50 [us]", "lookup_p50_us", 20.0, "<="),
           ("restore speed vs scipy recompute, worst cube size (p50 ratio)", "restore_speedup_min", 1.0, ">="))


def verdicts(rows, info, summary) -> list[tuple[str, float, float, str, bool]]:
    allp = [x["event_to_path_s"] for x in rows if not x["all_blocked"]]
    got = {"event_p50_ms": _pct(allp, 50) * 1e3, "event_p99_ms": _pct(allp, 99) * 1e3,
           "lookup_p50_us": info["lookup_p50_us"],
           "restore_speedup_min": min((s["restore_speedup_p50"] for s in summary if isinstance(s["size_m"], float)),
                                      default=float("nan"))}
    return [(label, got[key], bound, op, bool(got[key] <= bound if op == "<=" else got[key] >= bound))
            for label, key, bound, op in TARGETS]


def run(scene, *, sizes, trials, seed, cache_dir, baseline_every=1, remove_every=1, active=("home", "above_bin"),
        progress=True):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from ..scene import Box
    from ..workbench import Workbench

    t0 = time.perf_counter()
    wb = Workbench(scene, cache_dir=cache_dir, progress=progress, restore="inline")  # the restore is timed in the call
    setup_s = time.perf_counter() - t0
    for name in list(wb.obstacles):
        wb.remove_obstacle(name)
    wb.restore_all_pairs()
    wb.set_active(*active)
    lo = np.asarray(scene.roadmap.workspace_lo, float)
    hi = np.asarray(scene.roadmap.workspace_hi, float)
    rng = np.random.default_rng(seed)
    n, m = len(wb.nodes), len(wb.edges)
    clean = wb.checkpoint()  # trials start from the obstacle-free roadmap, as in the paper
    rows = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(sizes) * trials, desc="table1", unit="trial")
    for size in sizes:
        for k in range(trials):
            c = rng.uniform(lo, hi)
            graph = wb.world._live.graph
            before = copy.deepcopy(graph._dense) if graph._dense is not None else None  # the table the event starts from
            add = wb.add_obstacle(Box("cube", (size, size, size), tuple(c)))
            old_s, old_equal = float("nan"), None
            if before is not None and graph._dense is not None:
                w_now = np.array(graph.weights())
                changed = np.flatnonzero(before.w != w_now)
                t = time.perf_counter()
                _old_restore(before, changed, w_now)
                old_s = time.perf_counter() - t
                old_equal = bool(np.array_equal(before.D, graph._dense.D))
            base_s = float("nan")
            if baseline_every and k % baseline_every == 0:
                w = wb.edge_weights()
                f = np.isfinite(w)
                t = time.perf_counter()
                dijkstra(csr_matrix((w[f], (wb.edges[f, 0], wb.edges[f, 1])), shape=(n, n)))
                base_s = time.perf_counter() - t
            old_rem_s = float("nan")
            if remove_every and k % remove_every == 0:
                before = copy.deepcopy(graph._dense) if graph._dense is not None else None
                rem = wb.remove_obstacle("cube")  # a real removal (restores the freed edges), timed
                rem_s = rem.total_s
                if before is not None and graph._dense is not None and rem.restore_s is not None:
                    w_now = np.array(graph.weights())
                    t = time.perf_counter()
                    _old_restore(before, np.flatnonzero(before.w != w_now), w_now)
                    old_rem_s = rem.total_s - rem.restore_s + time.perf_counter() - t  # the same call, old restore
                    old_equal = old_equal is not False and bool(np.array_equal(before.D, graph._dense.D))
            else:
                rem_s = float("nan")
                wb.rollback(clean)  # untimed reset: a removal's restore is measured on every remove_every-th trial
            rows.append({"size_m": size, "trial": k, "x": c[0], "y": c[1], "z": c[2], "candidates": add.candidates,
                         "all_blocked": bool(add.blocked.size == m),
                         "edges_updated": add.edges_changed, "detection_s": add.detection_s,
                         "active_path_s": add.active_path_s, "restore_s": add.restore_s,
                         "event_to_path_s": add.detection_s + add.active_path_s, "update_s": add.total_s,
                         "remove_update_s": rem_s, "scipy_recompute_s": base_s, "old_restore_s": old_s,
                         "old_remove_update_s": old_rem_s, "old_equal": old_equal})
            if bar:
                bar.update()
    if bar:
        bar.close()
    names = list(wb.node_names)
    ids = rng.integers(0, n, (2000, 2))
    lookups = []
    for a, b in ids:
        t = time.perf_counter()
        wb.path(int(a), int(b))
        lookups.append(time.perf_counter() - t)
    drags = _drags(wb, rng, lo, hi)
    info = {"nodes": n, "edges": m, "setup_s": setup_s, "roadmap": wb.roadmap_source, "active": list(active),
            "lookup_p50_us": _pct(lookups, 50) * 1e6, "lookup_p99_us": _pct(lookups, 99) * 1e6, "named_nodes": names,
            "load_avg": " / ".join(f"{x:.1f}" for x in os.getloadavg()), "drag_moves": len(drags), "drag_p50_ms": _pct(drags, 50) * 1e3, "drag_p99_ms": _pct(drags, 99) * 1e3}
    return rows, info


def _old_restore(table, ids: np.ndarray, w: np.ndarray) -> None:
    """The dense table's update before the row repair (commit 1d30d9a): find every row whose tree uses a blocked edge
    or that a freed edge shortens, and run a full Dijkstra for each. Timed on a copy of the same table and batch as
    the real restore, so the table reports old and new side by side."""
    from ..planner.dense import _affected, _rows

    hit = np.zeros(table.D.shape[0], np.bool_)
    _affected(table.D, table.P, table.tails, table.heads, ids, table.w, w, hit)
    table.w[ids] = w[ids]
    rows = np.flatnonzero(hit).astype(np.int64)
    if rows.size:
        g = table.graph
        _rows(g.indptr, g.heads, g.edge_ids, table.w, rows, table.D, table.P)


def _drags(wb, rng, lo, hi, drags: int = 30, steps: int = 20, step_m: float = 0.01, size_m: float = 0.3):
    """What the workbench sees while a user drags a box: consecutive 1 cm moves of one cube (event -> active path),
    with the all-pairs restore deferred to the end of the drag as ``chekhov serve`` does (it restores when idle).
    Unlike the table's independent random cubes, each query finds the index data of the last one in cache."""
    from ..scene import Box
    from ..workbench import RestoreMode

    out = []
    mode, wb.world.restore_mode = wb.restore_mode, RestoreMode.MANUAL
    for _ in range(drags):
        p = rng.uniform(lo, hi)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        wb.add_obstacle(Box("drag", (size_m,) * 3, tuple(p)))
        for i in range(steps):
            r = wb.move_obstacle("drag", tuple(p + d * step_m * (i + 1)))
            out.append(r.detection_s + r.active_path_s)
        wb.remove_obstacle("drag")
        wb.restore_all_pairs()
    wb.world.restore_mode = mode
    return out


def summarize(rows, sizes):
    """Per cube size over the trials that left some edge free; one more row of the trials that blocked all."""
    out = []
    groups = [(size, [x for x in rows if x["size_m"] == size and not x["all_blocked"]]) for size in sizes]
    groups.append(("all edges blocked (cube encloses the base)", [x for x in rows if x["all_blocked"]]))
    for size, r in groups:
        if not r:
            continue
        e = np.array([x["edges_updated"] for x in r])
        col = {k: np.array([x[k] for x in r], float) for k in ("detection_s", "active_path_s", "restore_s",
                                                               "event_to_path_s", "update_s", "scipy_recompute_s")}
        base = col["scipy_recompute_s"][np.isfinite(col["scipy_recompute_s"])]
        rem = np.array([x["remove_update_s"] for x in r], float)
        rem = rem[np.isfinite(rem)]
        old = np.array([x["old_restore_s"] for x in r], float)
        old = old[np.isfinite(old)]
        old_rem = np.array([x["old_remove_update_s"] for x in r], float)
        old_rem = old_rem[np.isfinite(old_rem)]
        out.append({"size_m": size, "trials": len(r), "edges_mean": e.mean(), "edges_min": int(e.min()), "edges_max": int(e.max()),
                    **{f"{k}_{s}": f(v) for k, v in col.items() if k != "scipy_recompute_s"
                       for s, f in (("mean", np.mean), ("min", np.min), ("max", np.max),
                                    ("p50", lambda a: _pct(a, 50)), ("p99", lambda a: _pct(a, 99)))},
                    "scipy_p50_s": _pct(base, 50), "remove_p50_s": _pct(rem, 50), "remove_max_s": float(rem.max()) if rem.size else float("nan"),
                    "restore_speedup_p50": _pct(base, 50) / max(_pct(col["restore_s"], 50), 1e-12),
                    "old_restore_p50_s": _pct(old, 50),
                    "old_speedup_p50": _pct(base, 50) / max(_pct(old, 50), 1e-12) if old.size else float("nan"),
                    "old_remove_p50_s": _pct(old_rem, 50),
                    "old_equal": sum(1 for x in r if x["old_equal"] is True),
                    "old_compared": sum(1 for x in r if x["old_equal"] is not None)})
    return out


def plot(rows, sizes, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, len(sizes), figsize=(3.2 * len(sizes), 6), squeeze=False)
    for i, size in enumerate(sizes):
        r = [x for x in rows if x["size_m"] == size]
        ax[0, i].hist([x["edges_updated"] for x in r], bins=30, color="#4c72b0")
        ax[0, i].set_title(f"cube {size} m")
        ax[0, i].set_xlabel("edges updated")
        ax[1, i].hist([x["update_s"] * 1e3 for x in r], bins=30, color="#dd8452", label="total")
        ax[1, i].hist([x["event_to_path_s"] * 1e3 for x in r], bins=30, color="#55a868", alpha=0.7, label="to active path")
        ax[1, i].set_xlabel("update time [ms]")
    ax[1, 0].legend(fontsize=7)
    fig.suptitle("Table 1 protocol: edges updated (top, cf. paper Fig. 5) and update time (bottom, cf. Fig. 6)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(rows, info, summary, out: Path, scene_name: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "table1.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    goals = [{"target": t, "measured": g, "bound": f"{op} {b:g}", "verdict": "met" if ok else "missed"}
             for t, g, b, op, ok in verdicts(rows, info, summary)]
    (out / "table1.json").write_text(json.dumps({"info": info, "summary": summary, "targets": goals, "rows": rows},
                                                indent=1, default=float))
    plot(rows, [s["size_m"] for s in summary if isinstance(s["size_m"], float)], out / "table1.png")
    allp = [x["event_to_path_s"] for x in rows if not x["all_blocked"]]
    lines = [f"# Table 1 protocol ({scene_name}: {info['nodes']} nodes, {info['edges']} directed edges)", "",
             f"Rerun: `chekhov bench table1` (defaults: samples=1000, 300 trials per size; this run: "
             f"{len(rows) // max(len(summary), 1)} per size). One axis-aligned cube at a random",
             "point of the roadmap workspace box per trial, added then removed. Times in ms, wall clock, this machine.",
             f"Active goal {info['active'][0]} -> {info['active'][1]}.", "",
             "| cube m | edges mean | min | max | detection p50 / p99 / max | active path p50 / p99 | restore mean / p50 / max | "
             "event->path p50 / p99 | scipy APSP p50 | restore speed-up | old restore p50 | old speed-up | removal p50 / max | "
             "old removal p50 | "
             "paper edges avg/min/max | paper time avg/min/max s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        p = PAPER.get(round(s["size_m"], 2)) if isinstance(s["size_m"], float) else None
        paper = (f"{p[0]} / {p[1]} / {p[2]} | {p[3]} / {p[4]} / {p[5]}" if p else "- | -")
        lines.append(
            f"| {s['size_m']} ({s['trials']} trials) | {s['edges_mean']:.0f} | {s['edges_min']} | {s['edges_max']} | "
            f"{s['detection_s_p50'] * 1e3:.2f} / {s['detection_s_p99'] * 1e3:.2f} / {s['detection_s_max'] * 1e3:.1f} | "
            f"{s['active_path_s_p50'] * 1e3:.3f} / {s['active_path_s_p99'] * 1e3:.3f} | "
            f"{s['restore_s_mean'] * 1e3:.1f} / {s['restore_s_p50'] * 1e3:.1f} / {s['restore_s_max'] * 1e3:.0f} | "
            f"{s['event_to_path_s_p50'] * 1e3:.2f} / {s['event_to_path_s_p99'] * 1e3:.2f} | {s['scipy_p50_s'] * 1e3:.0f} | "
            f"{s['restore_speedup_p50']:.2f}x | {s['old_restore_p50_s'] * 1e3:.0f} | {s['old_speedup_p50']:.2f}x | "
            f"{s['remove_p50_s'] * 1e3:.0f} / {s['remove_max_s'] * 1e3:.0f} | {s['old_remove_p50_s'] * 1e3:.0f} | {paper} |")
    lines += ["", f"All sizes (trials with an edge left free), obstacle event to the active goal's exact path: p50 "
                  f"{_pct(allp, 50) * 1e3:.2f} ms, p99 {_pct(allp, 99) * 1e3:.2f} ms.",
              f"Lookup query (no change in the world, APSP path of a random pair): p50 {info['lookup_p50_us']:.1f} us, "
              f"p99 {info['lookup_p99_us']:.1f} us.",
              f"Dragging (a 0.3 m cube moved in 1 cm steps, restore deferred as in `chekhov serve`, {info['drag_moves']} "
              f"moves): event to the active goal's path "
              f"p50 {info['drag_p50_ms']:.2f} ms, p99 {info['drag_p99_ms']:.2f} ms.",
              "The paper's roadmap size is not published; its times are for the whole update on a 2015 laptop.",
              "Restore = the all-pairs table brought to the blocked weights inside the add call (the dense table once a "
              "batch passes 2 % of the edges: every pair's distance and predecessor edge, so every pair is queryable "
              "at once); scipy = `dijkstra` over all sources on the same weights, distances only, CSR build included. "
              "Old = the previous dense update (every affected row recomputed) on a copy of the same table and batch, "
              "same trial (old removal = the same removal call with the old restore in place of the new one); its "
              f"distances equal the new restore's (add and removal) in {sum(s['old_equal'] for s in summary)} of "
              f"{sum(s['old_compared'] for s in summary)} compared trials. Load average at the end: {info['load_avg']}.",
              "", "## Targets", "", "| target | measured | bound | verdict |", "|---|---|---|---|"]
    lines += [f"| {label} | {got:.2f} | {op} {bound:g} | **{'met' if ok else 'missed'}** |"
              for label, got, bound, op, ok in verdicts(rows, info, summary)]
    (out / "table1.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str]) -> int:
    from ..cli import DEFAULT_SCENE
    from ..scene import load_scene

    ap = argparse.ArgumentParser(prog="chekhov bench table1", description=__doc__)
    ap.add_argument("scene", nargs="?", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--samples", type=int, default=1000, help="sampled roadmap nodes (paper-scale default 1000)")
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--sizes", default="0.2,0.3,0.4,0.5,0.6")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--baseline-every", type=int, default=1, help="time the scipy recompute every k-th trial")
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--quick", action="store_true", help="small roadmap, 10 trials per size (smoke run)")
    a = ap.parse_args(argv)
    scene = load_scene(a.scene)
    samples, trials = (80, 10) if a.quick else (a.samples, a.trials)
    scene = replace(scene, roadmap=replace(scene.roadmap, samples=samples))
    sizes = [float(s) for s in a.sizes.split(",")]
    rows, info = run(scene, sizes=sizes, trials=trials, seed=a.seed, cache_dir=a.cache_dir, baseline_every=a.baseline_every)
    summary = summarize(rows, sizes)
    write(rows, info, summary, a.out, a.scene.name)
    print((a.out / "table1.md").read_text())
    return 0
