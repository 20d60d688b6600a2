"""``chekhov bench compile``: roadmap compile time per stage, memory, cache size and load, index queries.

The index query is compared in the same run against the brute-force coal check of every edge configuration
(the baseline it replaces), so the ratio holds on a shared, noisy machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path("docs/benchmarks")


def _peak_rss_mb() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, kids) / 1024.0


def run_one(scene, samples: int, workers: int | None, n_boxes: int, seed: int) -> dict:
    from ..collision import ObstacleProbe
    from ..robot import load_robot
    from ..roadmap import Roadmap
    from ..roadmap.executor import local_pool
    from ..scene import Box

    sc = replace(scene, roadmap=replace(scene.roadmap, samples=samples))
    robot = load_robot(sc)
    pool = local_pool(workers)
    try:
        t = time.perf_counter()
        rm = Roadmap.compile(sc, robot, executor=pool, progress=True)
        total = time.perf_counter() - t
    finally:
        pool.shutdown()
    with tempfile.TemporaryDirectory() as tmp:
        stem = Path(tmp) / "bench.roadmap"
        rm.save(stem)
        size_mb = sum(p.stat().st_size for p in Path(tmp).iterdir()) / 1e6
        loads = []
        for _ in range(5):
            t = time.perf_counter()
            Roadmap.load(stem, rm.key)
            loads.append(time.perf_counter() - t)
    rm.attach_robot(robot)
    rng = np.random.default_rng(seed)
    tips = robot.fk_batch(rm.nodes, "tool")[:, :3, 3]
    lo, hi = tips.min(axis=0), tips.max(axis=0)
    fast, brute, blocked = [], [], []
    for i in range(n_boxes):
        box = Box("b", (float(rng.uniform(0.2, 0.6)),) * 3, tuple(rng.uniform(lo, hi)))
        t = time.perf_counter()
        pairs = rm.blocked_pairs(box, robot)
        fast.append(time.perf_counter() - t)
        if i < max(3, n_boxes // 10):
            t = time.perf_counter()
            ObstacleProbe(robot, box, rm.margin_m).collides(rm.sample_q)
            brute.append(time.perf_counter() - t)
        blocked.append(len(pairs))
    st = rm.stats
    return {
        "samples": samples, "nodes": len(rm.nodes), "directed_edges": len(rm.edges), "check_configs": st["check_configs"],
        "index_entries": st["index_entries"], "tubes_invalid": st["tubes_invalid"], "compile_s": total,
        **{f"stage_{k}_s": v for k, v in st["seconds"].items() if k != "total"},
        "peak_rss_mb": _peak_rss_mb(), "cache_mb": size_mb, "cache_load_s_median": float(np.median(loads)),
        "query_p50_ms": 1e3 * float(np.percentile(fast, 50)), "query_p95_ms": 1e3 * float(np.percentile(fast, 95)),
        "brute_force_ms_median": 1e3 * float(np.median(brute)),
        "speedup_vs_brute_p50": float(np.median(brute) / np.percentile(fast, 50)),
        "pairs_blocked_mean": float(np.mean(blocked)),
    }


def main(argv: list[str]) -> int:
    from ..cli import DEFAULT_SCENE
    from ..scene import load_scene

    ap = argparse.ArgumentParser(prog="chekhov bench compile", description=__doc__)
    ap.add_argument("scene", nargs="?", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--samples", default=None, help="comma-separated sampled-node counts (default: the scene's, and 1000)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--boxes", type=int, default=100, help="random boxes for the index query timing")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--quick", action="store_true", help="one small roadmap, few boxes (smoke run)")
    a = ap.parse_args(argv)
    scene = load_scene(a.scene)
    sizes = [int(s) for s in a.samples.split(",")] if a.samples else ([60] if a.quick else [scene.roadmap.samples, 1000])
    rows = [run_one(scene, n, a.workers, 10 if a.quick else a.boxes, seed=1) for n in sizes]
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "compile.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (a.out / "compile.json").write_text(json.dumps({"scene": str(a.scene), "rows": rows}, indent=1))
    lines = [f"# Roadmap compile benchmark ({a.scene.name})", "",
             "Rerun: `chekhov bench compile` (2 local workers by default). Times are wall-clock on the machine it ran on.", "",
             "| sampled | nodes | directed edges | configs | compile s | sampling | edge checks | tubes | index | peak RSS MB | cache MB | cache load s | query p50 ms | p95 ms | brute force ms | speedup |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['samples']} | {r['nodes']} | {r['directed_edges']} | {r['check_configs']} | {r['compile_s']:.1f} | "
                     f"{r['stage_sampling_s']:.1f} | {r['stage_edge_checks_s']:.1f} | {r['stage_tubes_s']:.1f} | {r['stage_index_s']:.1f} | "
                     f"{r['peak_rss_mb']:.0f} | {r['cache_mb']:.1f} | {r['cache_load_s_median']:.2f} | {r['query_p50_ms']:.1f} | "
                     f"{r['query_p95_ms']:.1f} | {r['brute_force_ms_median']:.0f} | {r['speedup_vs_brute_p50']:.1f}x |")
    (a.out / "compile.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0
