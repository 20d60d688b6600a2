"""``chekhov bench apsp``: dynamic APSP updates against a full scipy recompute on roadmap-like graphs.

Graphs are random points in [0, 1]^d joined to their k nearest neighbours in both directions (weight = Euclidean
length), like a sampled roadmap. An obstacle event blocks the k edges nearest to a random point (a ball) and is
then restored; each batch size is timed over many such events. In the same process and on the same blocked graphs
we time scipy's full all-pairs Dijkstra and a single-source Dijkstra from one goal, so the reported speed-ups are
ratios measured under the same (shared, noisy) machine load. Every (dimension, n) runs in its own process so its
peak RSS is its own.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import _common as C

SIZES = (250, 500, 1000, 2000, 3000)
DIMS = (2, 7)
BATCHES = (1, 10, 65, 300)
CALIBRATION_FRACTIONS = (0.02, 0.05, 0.1, 0.2)
TARGET_N = 1000
TARGETS = {10: 20.0, 65: 5.0}
STRUCTURE_BUDGET_MB = 250.0
RSS_BUDGET_GB = 4.0


def roadmap(n: int, dim: int, k: int, rng: np.random.Generator):
    """Symmetric k-nearest-neighbour graph over n random points; returns (points, tails, heads, weights)."""
    from scipy.spatial import cKDTree

    pts = rng.random((n, dim))
    _, found = cKDTree(pts).query(pts, min(k, n - 1) + 1)
    nb = np.asarray(found)  # (n, k + 1): k + 1 >= 2 neighbours asked, so one row per point
    a = np.repeat(np.arange(n), nb.shape[1] - 1)
    b = nb[:, 1:].ravel()
    und = np.unique(np.sort(np.stack([a, b], 1), axis=1), axis=0)
    und = und[und[:, 0] != und[:, 1]]
    t = np.concatenate([und[:, 0], und[:, 1]])
    h = np.concatenate([und[:, 1], und[:, 0]])
    return pts, t, h, np.linalg.norm(pts[t] - pts[h], axis=1)


def nearest_edges(pts: np.ndarray, t: np.ndarray, h: np.ndarray, centre: np.ndarray, k: int) -> np.ndarray:
    """The k edges whose segments pass closest to ``centre`` (a ball obstacle that blocks exactly k edges)."""
    a, b = pts[t], pts[h]
    ab = b - a
    u = np.clip(((centre - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300), 0.0, 1.0)
    d = np.linalg.norm(a + u[:, None] * ab - centre, axis=1)
    return np.argsort(d, kind="stable")[:k]


class _Scipy:
    """Baselines recomputed from the current weights: full APSP and one single-source Dijkstra to a goal."""

    def __init__(self, n: int, t: np.ndarray, h: np.ndarray) -> None:
        self.n, self.t, self.h = n, t, h

    def full(self, w: np.ndarray) -> float:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        t0 = time.perf_counter()
        f = np.isfinite(w)
        dijkstra(csr_matrix((w[f], (self.t[f], self.h[f])), shape=(self.n, self.n)), directed=True)
        return time.perf_counter() - t0

    def to_goal(self, w: np.ndarray, goal: int) -> float:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        t0 = time.perf_counter()
        f = np.isfinite(w)
        # scipy documents indices as "array_like or int"; scipy-stubs 1.17 lists only arrays and sequences
        dijkstra(csr_matrix((w[f], (self.h[f], self.t[f])), shape=(self.n, self.n)), directed=True,
                 indices=goal)  # type: ignore[call-overload]
        return time.perf_counter() - t0


def ticks_for(batches: tuple[int, ...], reps: int, calibrate: bool, soak: int) -> int:
    return 1 + len(batches) * reps + (2 * len(CALIBRATION_FRACTIONS) if calibrate else 0) + (soak // 10 if soak else 0)


def measure(
    tick: Callable[[int], None],
    dim: int,
    n: int,
    k: int,
    batches: tuple[int, ...],
    reps: int,
    scipy_reps: int,
    seed: int,
    calibrate: bool,
    soak: int,
) -> dict[str, Any]:
    """One (dimension, n) configuration; runs in its own process."""
    t_import = time.perf_counter()
    from chekhov_app.apsp import DynamicAPSP

    import_s = time.perf_counter() - t_import
    rng = np.random.default_rng(seed + 1000 * dim + n)
    pts, t, h, w = roadmap(n, dim, k, rng)
    m = len(t)
    rss_before = C.rss_bytes()
    g = DynamicAPSP(n, t, h, w)
    build = g.last_stats
    out: dict[str, Any] = {
        "dim": dim,
        "n": n,
        "m": m,
        "import_s": import_s,
        "build_s": g.build_s,
        "paths_per_pair_build": build.paths_per_pair,
        "structure_bytes_build": g.memory_bytes(),
        "rss_build_delta_bytes": C.rss_bytes() - rss_before,
        "batches": [],
    }
    tick(1)
    base = _Scipy(n, t, h)
    base.full(w)  # first-call overheads out of the way
    wcur = w.copy()
    for kb in batches:
        kb_eff = min(kb, m)
        ups: list[float] = []
        blocks: list[float] = []
        restores: list[float] = []
        full: list[float] = []
        goal: list[float] = []
        affected: list[int] = []
        rebuilt = 0
        for rep in range(reps):
            ids = nearest_edges(pts, t, h, rng.random(dim), kb_eff)
            st, dt = C.timed(lambda: g.update(ids, np.inf))
            blocks.append(dt)
            affected.append(st.affected_pairs)
            rebuilt += st.rebuilt
            wcur[ids] = np.inf
            if rep < scipy_reps:
                full.append(base.full(wcur))
            for _ in range(3):
                goal.append(base.to_goal(wcur, int(rng.integers(n))))
            st, dt = C.timed(lambda: g.update(ids, w[ids]))
            restores.append(dt)
            rebuilt += st.rebuilt
            wcur[ids] = w[ids]
            tick(1)
        ups = blocks + restores
        out["batches"].append(
            {
                "batch": kb_eff,
                "update": C.TimingStats.of(ups).as_dict(),
                "block": C.TimingStats.of(blocks).as_dict(),
                "restore": C.TimingStats.of(restores).as_dict(),
                "scipy_full": C.TimingStats.of(full).as_dict(),
                "scipy_to_goal": C.TimingStats.of(goal).as_dict(),
                "affected_pairs_mean": float(np.mean(affected)),
                "rebuilds": rebuilt,
            }
        )
    c = g.counts()
    out.update(
        paths_per_pair_end=c["stored_paths"] / n**2,
        zombies_per_pair_end=c["zombies"] / n**2,
        structure_bytes_end=g.memory_bytes(),
    )
    if soak:
        out["soak"] = _soak(tick, g, DynamicAPSP(n, t, h, w, zombie_limit=1e9, rebuild_threshold=1e9,
                                                  rebuild_fraction=1e9), pts, t, h, w, batches, soak, rng)
    if calibrate:
        out["calibration"] = _calibrate(tick, g, DynamicAPSP, n, t, h, w, rng)
    out["peak_rss_bytes"] = C.peak_rss_bytes()
    return out


def _soak(tick, g, g_nopurge, pts, t, h, w, batches, updates, rng) -> dict[str, Any]:
    """Long block/restore sequence: stored paths per pair with the default zombie limit and with none."""
    n = g.n
    series: dict[str, list[float]] = {"default": [], "no_purge": [], "default_mb": [], "no_purge_mb": []}
    times: list[float] = []
    for i in range(updates // 2):
        ids = nearest_edges(pts, t, h, rng.random(pts.shape[1]), batches[i % len(batches)])
        for new in (np.full(len(ids), np.inf), w[ids]):
            st, dt = C.timed(lambda: g.update(ids, new))
            times.append(dt)
            g_nopurge.update(ids, new)
            series["default"].append(st.paths_per_pair)
            series["no_purge"].append(g_nopurge.counts()["stored_paths"] / n**2)
            series["default_mb"].append(g.memory_bytes() / 1e6)
            series["no_purge_mb"].append(g_nopurge.memory_bytes() / 1e6)
        if (2 * i + 2) % 10 == 0:
            tick(1)
    return {**series, "update": C.TimingStats.of(times).as_dict()}


def _calibrate(tick, g, engine_cls, n, t, h, w, rng) -> dict[str, Any]:
    """Large random batches: the default policy (rebuilds past the threshold) against incremental-only updates
    and against a rebuild, to show where the switch sits."""
    inc = engine_cls(n, t, h, w, rebuild_threshold=1e9, rebuild_fraction=1e9)
    rebuild_s = min(C.timed(g.rebuild)[1] for _ in range(2))
    rows = []
    m = len(t)
    for frac in CALIBRATION_FRACTIONS:
        ids = rng.choice(m, max(1, int(frac * m)), replace=False)
        row: dict[str, Any] = {"fraction": frac, "edges": len(ids), "rebuild_s": rebuild_s}
        for label, new in (("block", np.full(len(ids), np.inf)), ("restore", w[ids])):
            stored = g.counts()["stored_paths"]
            st, dt = C.timed(lambda: g.update(ids, new))
            _, dt_inc = C.timed(lambda: inc.update(ids, new))
            row[f"{label}_default_s"] = dt
            row[f"{label}_rebuilt"] = bool(st.rebuilt)
            row[f"{label}_incremental_s"] = dt_inc
            row[f"{label}_predicted_over_stored"] = st.predicted_paths / max(1, stored)
            tick(1)
        rows.append(row)
    return {"rebuild_s": rebuild_s, "rows": rows}


# ---------------------------------------------------------------------------- report


def _rows(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for r in results:
        for b in r["batches"]:
            u, full, goal = b["update"], b["scipy_full"], b["scipy_to_goal"]
            rows.append(
                {
                    "dim": r["dim"],
                    "n": r["n"],
                    "m": r["m"],
                    "batch_edges": b["batch"],
                    "updates": u["count"],
                    "update_p50_ms": u["p50_ms"],
                    "update_p95_ms": u["p95_ms"],
                    "update_max_ms": u["max_ms"],
                    "block_p50_ms": b["block"]["p50_ms"],
                    "restore_p50_ms": b["restore"]["p50_ms"],
                    "scipy_full_p50_ms": full["p50_ms"],
                    "scipy_to_goal_p50_ms": goal["p50_ms"],
                    "speedup_p50": full["p50_ms"] / u["p50_ms"],
                    "speedup_p95": full["p50_ms"] / u["p95_ms"],
                    "affected_pairs_mean": b["affected_pairs_mean"],
                    "rebuilds": b["rebuilds"],
                    "build_s": r["build_s"],
                    "paths_per_pair_build": r["paths_per_pair_build"],
                    "paths_per_pair_end": r["paths_per_pair_end"],
                    "structure_mb": r["structure_bytes_end"] / 1e6,
                    "bytes_per_pair": r["structure_bytes_end"] / r["n"] ** 2,
                    "peak_rss_mb": r["peak_rss_bytes"] / 1e6,
                }
            )
    return rows


def _summary(results: list[dict[str, Any]], rows: list[dict[str, Any]], meta: dict[str, Any], stem: str) -> str:
    lines = [
        "# Dynamic APSP benchmark",
        "",
        f"Command: `{meta['command']}` ({meta['elapsed_s']:.0f} s, {meta['finished']}).",
        f"Machine: {meta['machine']['cpu']}, {meta['machine']['cpus']} CPUs, load average "
        f"{meta['machine']['load_avg_1m']:.2f} at start (shared; compare ratios, not absolute times).",
        f"Graphs: {meta['k']}-nearest-neighbour roadmaps, random points in [0,1]^d, both directions, Euclidean "
        f"weights. Each batch is an obstacle blocking the k edges nearest a random point, then restored; "
        f"update times cover both ({meta['reps']} events per batch size). scipy = `dijkstra(directed=True)` over "
        "all sources, recomputed from the current weights on the blocked graph; to-goal = one single-source "
        "Dijkstra on the reversed graph. Speed-up = scipy full p50 / update p50.",
        "",
        "## Targets",
        "",
    ]
    checks = []
    for r in rows:
        if r["n"] == TARGET_N and r["batch_edges"] in TARGETS:
            need = TARGETS[r["batch_edges"]]
            checks.append(
                (f"{r['dim']}-D n={TARGET_N}, {r['batch_edges']}-edge batches >= {need:g}x scipy",
                 f"{r['speedup_p50']:.1f}x (p95 {r['speedup_p95']:.1f}x)", r["speedup_p50"] >= need)
            )
    for r in results:
        if r["n"] == TARGET_N:
            mb = r["structure_bytes_end"] / 1e6
            checks.append((f"{r['dim']}-D n={TARGET_N} structure <= {STRUCTURE_BUDGET_MB:g} MB",
                           f"{mb:.0f} MB ({r['structure_bytes_end'] / r['n'] ** 2:.0f} B/pair)",
                           mb <= STRUCTURE_BUDGET_MB))
        if r["n"] == max(SIZES):
            gb = r["peak_rss_bytes"] / 1e9
            checks.append((f"{r['dim']}-D n={r['n']} builds and updates within {RSS_BUDGET_GB:g} GB",
                           f"peak RSS {gb:.2f} GB, build {r['build_s']:.1f} s", gb <= RSS_BUDGET_GB))
    if checks:
        lines.append(C.markdown_table(["target", "measured", "met"], [(a, b, "yes" if ok else "**no**")
                                                                     for a, b, ok in checks]))
    else:
        lines.append(f"(n={TARGET_N} not in this run.)")
    lines += ["", "## Update time per batch size", ""]
    lines.append(C.markdown_table(
        ["d", "n", "m", "edges", "p50 ms", "p95 ms", "max ms", "block p50", "restore p50", "scipy full ms",
         "to-goal ms", "speed-up p50", "rebuilds"],
        [(r["dim"], r["n"], r["m"], r["batch_edges"], r["update_p50_ms"], r["update_p95_ms"], r["update_max_ms"],
          r["block_p50_ms"], r["restore_p50_ms"], r["scipy_full_p50_ms"], r["scipy_to_goal_p50_ms"],
          f"{r['speedup_p50']:.1f}x", r["rebuilds"]) for r in rows],
    ))
    lines += ["", "## Build and memory", ""]
    lines.append(C.markdown_table(
        ["d", "n", "m", "build s", "paths/pair build", "paths/pair end", "structure MB", "B/pair", "peak RSS MB"],
        [(r["dim"], r["n"], r["m"], r["build_s"], r["paths_per_pair_build"], r["paths_per_pair_end"],
          r["structure_bytes_end"] / 1e6, r["structure_bytes_end"] / r["n"] ** 2, r["peak_rss_bytes"] / 1e6)
         for r in results],
    ))
    lines.append("")
    lines.append("Structure = resident bytes of the engine's arrays (path arena up to its high-water mark, pair "
                 "table, edges, scratch). Peak RSS is the whole worker process (Python, numpy, scipy, numba, the "
                 f"graph); at the n={special_n(results)} rows it also holds the two extra engines of the sections "
                 "below. Import of the package (numba kernels from cache plus warm-up) took "
                 + ", ".join(f"{r['import_s']:.2f}" for r in results) + " s in the worker processes.")
    soaks = [r for r in results if "soak" in r]
    if soaks:
        lines += ["", "## Memory over a long update sequence", ""]
        lines.append(C.markdown_table(
            ["d", "n", "updates", "paths/pair start", "end (default)", "max (default)", "end (no purge)",
             "max (no purge)", "MB max (default)", "MB max (no purge)", "update p50 / p95 / max ms"],
            [(r["dim"], r["n"], len(s["default"]), r["paths_per_pair_build"], s["default"][-1], max(s["default"]),
              s["no_purge"][-1], max(s["no_purge"]), max(s["default_mb"]), max(s["no_purge_mb"]),
              f"{s['update']['p50_ms']:.1f} / {s['update']['p95_ms']:.1f} / {s['update']['max_ms']:.0f}")
             for r in soaks for s in [r["soak"]]],
        ))
    cals = [r for r in results if "calibration" in r]
    if cals:
        lines += ["", "## Large random batches: the rebuild switch", "",
                  "Random (scattered) edges, the expensive kind. `default` is the shipped policy, `incremental` the "
                  "same batch on an engine that never rebuilds; `predicted` is the engine's estimate of deleted + "
                  "re-inserted paths over stored paths (it rebuilds when deleted/1.25 + inserted > 0.5 x stored).",
                  ""]
        lines.append(C.markdown_table(
            ["d", "n", "edges", "rebuild s", "block: default s", "incremental s", "rebuilt", "predicted",
             "restore: default s", "incremental s", "rebuilt", "predicted"],
            [(r["dim"], r["n"], row["edges"], row["rebuild_s"], row["block_default_s"], row["block_incremental_s"],
              row["block_rebuilt"], row["block_predicted_over_stored"], row["restore_default_s"],
              row["restore_incremental_s"], row["restore_rebuilt"], row["restore_predicted_over_stored"])
             for r in cals for row in r["calibration"]["rows"]],
        ))
    lines += ["", f"Files: `{stem}.csv` (one row per configuration), `{stem}.json` (everything), `{stem}.png`."]
    return "\n".join(lines)


def special_n(results: list[dict[str, Any]]) -> int | None:
    """The n at which the long sequence and the rebuild calibration ran."""
    return next((r["n"] for r in results if "soak" in r or "calibration" in r), None)


def _plot(results: list[dict[str, Any]], rows: list[dict[str, Any]], path: Path) -> None:
    fig, ax = C.figure(2, 2, (12, 9))
    styles = {2: "-", 7: "--"}
    colors = {b: c for b, c in zip(sorted({r["batch_edges"] for r in rows}), ["C0", "C1", "C2", "C3", "C4", "C5"])}
    for dim in sorted({r["dim"] for r in rows}):
        for b, col in colors.items():
            sel = [r for r in rows if r["dim"] == dim and r["batch_edges"] == b]
            if not sel:
                continue
            ns = [r["n"] for r in sel]
            p50 = np.array([r["update_p50_ms"] for r in sel])
            p95 = np.array([r["update_p95_ms"] for r in sel])
            ax[0, 0].errorbar(ns, p50, yerr=[np.zeros_like(p50), p95 - p50], color=col, ls=styles.get(dim, ":"),
                              marker="o", ms=3, capsize=2, label=f"{b} edges, {dim}-D")
            ax[0, 1].plot(ns, [r["speedup_p50"] for r in sel], color=col, ls=styles.get(dim, ":"), marker="o",
                          ms=3, label=f"{b} edges, {dim}-D")
        base = sorted({(r["n"], r["scipy_full_p50_ms"], r["scipy_to_goal_p50_ms"]) for r in rows if r["dim"] == dim
                       and r["batch_edges"] == min(colors)})
        ax[0, 0].plot([s[0] for s in base], [s[1] for s in base], color="k", ls=styles.get(dim, ":"), lw=2,
                      label=f"scipy full APSP, {dim}-D")
        ax[0, 0].plot([s[0] for s in base], [s[2] for s in base], color="grey", ls=styles.get(dim, ":"),
                      label=f"scipy one goal, {dim}-D")
        res = sorted((r for r in results if r["dim"] == dim), key=lambda r: r["n"])
        ax[1, 0].plot([r["n"] for r in res], [r["structure_bytes_end"] / 1e6 for r in res], ls=styles.get(dim, ":"),
                      marker="o", color="C0", label=f"structure, {dim}-D")
        ax[1, 0].plot([r["n"] for r in res], [r["peak_rss_bytes"] / 1e6 for r in res], ls=styles.get(dim, ":"),
                      marker="s", color="C3", label=f"peak RSS, {dim}-D")
        for r in res:
            if "soak" in r:
                ax[1, 1].plot(r["soak"]["default"], color="C0", ls=styles.get(dim, ":"),
                              label=f"default zombie limit, {dim}-D n={r['n']}")
                ax[1, 1].plot(r["soak"]["no_purge"], color="C3", ls=styles.get(dim, ":"),
                              label=f"no purge, {dim}-D n={r['n']}")
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("n (vertices)")
        a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel("update time, ms (p50, bar to p95)")
    ax[0, 0].set_title("Batch update vs recompute")
    for need in TARGETS.values():
        ax[0, 1].axhline(need, color="grey", lw=0.8, ls=":")
    ax[0, 1].set_ylabel("scipy full p50 / update p50")
    ax[0, 1].set_title("Speed-up over full recompute")
    ax[1, 0].set_ylabel("MB")
    ax[1, 0].set_title("Memory")
    ax[1, 1].set_xlabel("update")
    ax[1, 1].set_ylabel("stored paths per pair")
    ax[1, 1].set_title("Long update sequence")
    ax[1, 1].grid(True, alpha=0.3)
    for a in ax.ravel():
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    C.save_figure(fig, path)


def _int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="chekhov bench apsp", description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=_int_list, default=None, help=f"vertex counts (default {SIZES})")
    p.add_argument("--dims", type=_int_list, default=None, help=f"roadmap dimensions (default {DIMS})")
    p.add_argument("--batches", type=_int_list, default=None, help=f"edges per obstacle (default {BATCHES})")
    p.add_argument("--reps", type=int, default=None, help="obstacle events per batch size (default 20)")
    p.add_argument("--scipy-reps", type=int, default=None, help="scipy full recomputes per batch size (default 3)")
    p.add_argument("--k", type=int, default=10, help="nearest neighbours per roadmap vertex (default 10)")
    p.add_argument("--soak", type=int, default=None, help="updates in the long memory sequence (default 300)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="small smoke run (n=250, 500; writes apsp_quick.*)")
    p.add_argument("--out", type=Path, default=C.DEFAULT_OUT, help="output directory (default docs/benchmarks)")
    args = p.parse_args(argv)
    sizes = args.sizes or ((250, 500) if args.quick else SIZES)
    dims = args.dims or DIMS
    batches = args.batches or BATCHES
    reps = args.reps or (4 if args.quick else 20)
    scipy_reps = args.scipy_reps or (2 if args.quick else 3)
    soak = args.soak if args.soak is not None else (40 if args.quick else 300)
    if reps < 1 or scipy_reps < 1 or args.k < 1 or soak < 0:
        p.error("--reps, --scipy-reps and --k must be >= 1, --soak >= 0")
    stem = "apsp_quick" if args.quick else "apsp"
    special = TARGET_N if TARGET_N in sizes else max(s for s in sizes if s <= TARGET_N) if min(sizes) <= TARGET_N \
        else min(sizes)
    configs = [(d, n) for d in dims for n in sizes]
    total = sum(ticks_for(batches, reps, n == special, soak if n == special else 0) for d, n in configs)
    out = C.out_dir(args.out)
    started = time.perf_counter()
    machine = C.machine_info()
    results = []
    with C.progress(total, "bench apsp") as bar:
        for d, n in configs:
            bar.set_postfix_str(f"{d}-D n={n}")
            results.append(C.run_isolated(measure, dict(
                dim=d, n=n, k=args.k, batches=batches, reps=reps, scipy_reps=scipy_reps, seed=args.seed,
                calibrate=n == special, soak=soak if n == special else 0), bar.update))
    rows = _rows(results)
    meta = {
        "command": "chekhov bench apsp " + " ".join(argv),
        "elapsed_s": time.perf_counter() - started,
        "finished": time.strftime("%Y-%m-%d %H:%M"),
        "machine": machine,
        "k": args.k,
        "reps": reps,
    }
    C.write_csv(out / f"{stem}.csv", rows)
    C.write_json(out / f"{stem}.json", {"meta": meta, "results": results})
    _plot(results, rows, out / f"{stem}.png")
    C.write_markdown(out / f"{stem}.md", _summary(results, rows, meta, stem))
    print(f"wrote {out / stem}.{{csv,json,md,png}}")
    for r in rows:
        if r["n"] == special:
            print(f"{r['dim']}-D n={r['n']} {r['batch_edges']:>4} edges: update p50 {r['update_p50_ms']:.1f} ms, "
                  f"scipy {r['scipy_full_p50_ms']:.0f} ms, speed-up {r['speedup_p50']:.1f}x")
    return 0
