"""``chekhov bench compile``: roadmap compile time per stage, memory, cache size and load, index queries.

The index query (``blocked_by`` on random cubes of 0.2-0.6 m) is compared in the same run against the brute-force
coal check of every edge configuration (the baseline it replaces, and the oracle its result must equal), so the
ratio holds on a shared, noisy machine.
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
    from ..robot import load_robot
    from ..roadmap import Roadmap
    from ..roadmap.executor import local_pool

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
    st = rm.stats
    return {
        "samples": samples, "nodes": len(rm.nodes), "directed_edges": len(rm.edges), "check_configs": st["check_configs"],
        "index_entries": st["index_entries"], "tubes_invalid": st["tubes_invalid"], "compile_s": total,
        **{f"stage_{k}_s": v for k, v in st["seconds"].items() if k != "total"},
        "peak_rss_mb": _peak_rss_mb(), "cache_mb": size_mb, "cache_load_s_median": float(np.median(loads)),
        **index_queries(rm, robot, sc, n_boxes, seed),
    }


EDGES_M = (0.2, 0.3, 0.4, 0.5, 0.6)
BRUTE_BOXES = 4  # per edge length: the first 4 cubes of each size are also checked by brute force
COMPILE_TARGET_S = 5.0  # the default scene (its own samples) compiles within this on 2 cores


def index_queries(rm, robot, scene, n_per_edge: int, seed: int) -> dict:
    """Wall time of ``blocked_by`` (end to end, box in -> sorted edge ids out) on random cubes.

    ``n_per_edge`` cubes per edge length in ``EDGES_M``, uniformly placed in the scene's workspace box (the
    sampler's region of interest) with uniformly random orientation. A few are also checked by brute-force coal
    over every check configuration: the sets must be equal, and the time is the baseline the index replaces.
    """
    from ..collision import ObstacleProbe
    from ..scene import Box

    rp = scene.roadmap
    if rp.workspace_lo is not None:
        lo, hi = np.asarray(rp.workspace_lo, float), np.asarray(rp.workspace_hi, float)
    else:
        tips = robot.fk_batch(rm.nodes, "tool")[:, :3, 3]
        lo, hi = tips.min(axis=0), tips.max(axis=0)
    rng = np.random.default_rng(seed)
    pair_of = np.searchsorted(rm.sample_offsets, np.arange(len(rm.sample_q)), side="right") - 1
    rm.blocked_by(Box("warm", (0.3,) * 3, tuple((lo + hi) / 2)), robot)  # numba dispatch, first-call costs
    times: dict[float, list[float]] = {}
    blocked, brute, mismatches, coal_queries = [], [], 0, 0
    for edge in EDGES_M:
        times[edge] = []
        for i in range(n_per_edge):
            w = rng.normal(size=4)
            box = Box("b", (edge,) * 3, tuple(rng.uniform(lo, hi)), tuple(w / np.linalg.norm(w)))
            t = time.perf_counter()
            edges = rm.blocked_by(box, robot)
            times[edge].append(time.perf_counter() - t)
            blocked.append(len(edges))
            res = rm.index.query(box.position, box.wxyz, box.size, rm.margin_m)
            coal_queries += bool(len(res.undecided)) or res.fixed == 2
            if i < BRUTE_BOXES:
                t = time.perf_counter()
                hit = ObstacleProbe(robot, box, rm.margin_m).collides(rm.sample_q)
                brute.append(time.perf_counter() - t)
                mismatches += not np.array_equal(np.unique(pair_of[hit]), rm.blocked_pairs(box, robot))
    every = np.concatenate([np.asarray(v) for v in times.values()])
    ms = lambda a, q: 1e3 * float(np.percentile(a, q))  # noqa: E731
    out = {"query_p50_ms": ms(every, 50), "query_p95_ms": ms(every, 95), "query_p99_ms": ms(every, 99),
           "query_max_ms": 1e3 * float(every.max()), "queries": len(every),
           "queries_needing_coal": coal_queries, "brute_force_boxes": len(brute),
           "brute_force_ms_median": 1e3 * float(np.median(brute)),
           "brute_force_mismatches": mismatches, "speedup_vs_brute_p50": float(np.median(brute) / np.percentile(every, 50)),
           "edges_blocked_mean": float(np.mean(blocked))}
    for edge, v in times.items():
        out[f"query_{edge:.1f}m_p50_ms"] = ms(v, 50)
        out[f"query_{edge:.1f}m_p99_ms"] = ms(v, 99)
    return out


def main(argv: list[str]) -> int:
    from ..cli import DEFAULT_SCENE
    from ..scene import load_scene

    ap = argparse.ArgumentParser(prog="chekhov bench compile", description=__doc__)
    ap.add_argument("scene", nargs="?", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--samples", default=None, help="comma-separated sampled-node counts (default: the scene's, and 1000)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--boxes", type=int, default=300, help="random cubes per edge length (0.2-0.6 m) for the index query timing")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--quick", action="store_true", help="one small roadmap, few boxes (smoke run)")
    a = ap.parse_args(argv)
    scene = load_scene(a.scene)
    sizes = [int(s) for s in a.samples.split(",")] if a.samples else ([60] if a.quick else [scene.roadmap.samples, 1000])
    import os

    load_before = os.getloadavg()
    rows = [run_one(scene, n, a.workers, 10 if a.quick else a.boxes, seed=1) for n in sizes]
    load_after = os.getloadavg()
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "compile.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (a.out / "compile.json").write_text(json.dumps({"scene": str(a.scene), "rows": rows}, indent=1))
    lines = [f"# Roadmap compile benchmark ({a.scene.name})", "",
             "Rerun: `chekhov bench compile` (2 local workers by default). Times are wall-clock on the machine it ran on; "
             f"1-minute load average {load_before[0]:.1f} before the run and {load_after[0]:.1f} after it "
             f"({os.cpu_count()} CPUs): other jobs on the machine inflate every time.", "",
             "| sampled | nodes | directed edges | configs | compile s | sampling | edge checks | tubes | index | peak RSS MB | cache MB | cache load s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['samples']} | {r['nodes']} | {r['directed_edges']} | {r['check_configs']} | {r['compile_s']:.1f} | "
                     f"{r['stage_sampling_s']:.1f} | {r['stage_edge_checks_s']:.1f} | {r['stage_tubes_s']:.1f} | {r['stage_index_s']:.1f} | "
                     f"{r['peak_rss_mb']:.0f} | {r['cache_mb']:.1f} | {r['cache_load_s_median']:.2f} |")
    first = rows[0]
    ok = first["compile_s"] <= COMPILE_TARGET_S
    lines += ["", f"Target: the scene's own roadmap ({first['samples']} samples) compiles in <= {COMPILE_TARGET_S:g} s: "
                  f"{first['compile_s']:.1f} s, **{'met' if ok else 'missed'}**."]
    lines += ["", f"`Roadmap.blocked_by(box)` end to end, {rows[0]['queries']} random cubes per roadmap (edge "
              f"{', '.join(f'{e:g}' for e in EDGES_M)} m, random orientation, in the workspace box). Brute force = "
              f"coal on every check configuration, which the result must equal (mismatches): the first "
              f"{BRUTE_BOXES} cubes of each edge length, {rows[0]['brute_force_boxes']} cubes per roadmap; the "
              "index result of every other cube is not compared here (tests/roadmap/test_index.py compares "
              "random boxes against brute force).", "",
              "| sampled | p50 ms | p95 ms | p99 ms | max ms | " + " | ".join(f"{e:g} m p50/p99" for e in EDGES_M)
              + " | needing coal | brute-force cubes | brute force ms | mismatches | speedup p50 |",
              "|---|---|---|---|---|" + "---|" * len(EDGES_M) + "---|---|---|---|---|"]
    for r in rows:
        per = " | ".join(f"{r[f'query_{e:.1f}m_p50_ms']:.2f}/{r[f'query_{e:.1f}m_p99_ms']:.2f}" for e in EDGES_M)
        lines.append(f"| {r['samples']} | {r['query_p50_ms']:.2f} | {r['query_p95_ms']:.2f} | {r['query_p99_ms']:.2f} | "
                     f"{r['query_max_ms']:.1f} | {per} | {r['queries_needing_coal']} | {r['brute_force_boxes']} | "
                     f"{r['brute_force_ms_median']:.0f} | "
                     f"{r['brute_force_mismatches']} | {r['speedup_vs_brute_p50']:.0f}x |")
    (a.out / "compile.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0
