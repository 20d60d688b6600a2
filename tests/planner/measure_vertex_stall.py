"""Measure how long a vertex add (the facade's ``add_pose``) takes right after a large obstacle batch, old vs new.

    nice -n 19 python tests/planner/measure_vertex_stall.py [SCENE] [--samples 1000] [--trials 5] [--old REV]

A default Workbench (background restore) on the scene with ``--samples`` roadmap nodes (table 1's 1000 by default);
a 0.3 m box is moved between spots near the arm that each block 5-40 % of the edges, so every batch goes to the
dense table; the background restore is let finish, then ``add_pose`` is timed. The old ``ReactiveGraph`` is
loaded from git revision ``--old`` (the code before the vertex add stopped syncing the DI store), the new one is
the working tree's; both run in this one process, alternating, so the load is shared. It also checks that the
all-pairs table after the run equals scipy's on the current weights.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).absolute().parents[2]
sys.path.insert(0, str(ROOT))


def _old_class(rev: str):
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:chekhov_app/planner/reactive.py"],
                         check=True, capture_output=True, text=True).stdout
    mod = types.ModuleType("chekhov_app.planner._reactive_old")
    mod.__package__ = "chekhov_app.planner"
    sys.modules[mod.__name__] = mod
    exec(compile(src, f"{rev}:reactive.py", "exec"), mod.__dict__)
    return mod.ReactiveGraph


def _settle(wb, timeout=60.0) -> None:
    t_end = time.monotonic() + timeout
    while wb.graph.pending and time.monotonic() < t_end:
        time.sleep(0.01)


def _exact(wb) -> float:
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    g = wb.graph
    w = np.asarray(g.weights())
    f = np.isfinite(w)
    ref = dijkstra(csr_matrix((w[f], (g.edges[f, 0], g.edges[f, 1])), shape=(g.n, g.n)), directed=True)
    D = g.distances()
    a = np.flatnonzero(g.alive)
    D, ref = D[np.ix_(a, a)], ref[np.ix_(a, a)]
    assert np.array_equal(np.isinf(D), np.isinf(ref))
    f = np.isfinite(ref)
    return float(np.abs(D[f] - ref[f]).max())  # the DI store rounds weights to 1/scale, the dense table is exact


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scene", nargs="?", default=str(ROOT / "scenes" / "wam_table.toml"))
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--old", default="6b89999")
    args = ap.parse_args()

    import chekhov_app.planner.live as live_mod
    from dataclasses import replace

    from chekhov_app.scene import Box, load_scene
    from chekhov_app.workbench import Workbench

    scene = load_scene(args.scene)
    scene = replace(scene, roadmap=replace(scene.roadmap, samples=args.samples))

    classes = {"old": _old_class(args.old), "new": live_mod.ReactiveGraph}
    benches = {}
    for name, cls in classes.items():
        live_mod.ReactiveGraph = cls  # type: ignore[misc]  # the class the next Workbench builds its graph with
        benches[name] = Workbench(scene, learn=False)
    live_mod.ReactiveGraph = classes["new"]  # type: ignore[misc]
    rng = np.random.default_rng(0)
    wb0 = benches["new"]
    live = wb0._live
    tool = wb0.robot.fk(wb0.home_q)[:3, 3]
    m = len(wb0.edges)
    spots: list[np.ndarray] = []
    while len(spots) < 2 * args.trials:
        c = tool + rng.uniform(-0.6, 0.6, 3)
        k = int(np.count_nonzero(live.roadmap.blocked_by(Box("probe", (0.3, 0.3, 0.3), tuple(c)), live.robot)))
        if 0.05 * m <= k <= 0.4 * m:
            spots.append(c)
    print(f"{len(wb0.nodes)} nodes, {m} edges")
    poses = []
    while len(poses) < args.trials:
        q = wb0.nodes[int(rng.integers(len(wb0.nodes)))] + rng.uniform(-0.05, 0.05, wb0.nodes.shape[1])
        if wb0.is_valid(q):
            poses.append(q)
    times: dict[str, list[float]] = {k: [] for k in benches}
    after: dict[str, list[float]] = {k: [] for k in benches}
    for k in range(args.trials):
        for name, wb in benches.items():
            if k == 0:
                rep = wb.add_obstacle(Box("big", (0.3, 0.3, 0.3), tuple(spots[0])))
            else:
                rep = wb.move_obstacle("big", tuple(spots[k]))
            _settle(wb)
            dense = wb.graph.dense
            t0 = time.perf_counter()
            wb.add_pose(f"p{k}", poses[k])
            dt = time.perf_counter() - t0
            times[name].append(dt)
            t0 = time.perf_counter()
            wb.restore_all_pairs()  # the new code takes the vertex into the table here; the old did in add_pose
            dr = time.perf_counter() - t0
            after[name].append(dr)
            busy = getattr(wb.graph, "dynamic_busy", False)
            print(f"trial {k} {name}: batch {len(rep.blocked) + len(rep.freed)} edges, dense before add {dense}, "
                  f"add_pose {dt * 1e3:.1f} ms, restore after it {dr * 1e3:.1f} ms, DI sync on its worker {busy}")
    for name, wb in benches.items():
        print(f"{name}: add_pose median {statistics.median(times[name]) * 1e3:.1f} ms "
              f"(max {max(times[name]) * 1e3:.1f}), restore after it median {statistics.median(after[name]) * 1e3:.1f} ms; "
              f"table vs scipy max |diff| {_exact(wb):.2g}")
    print("load:", open("/proc/loadavg").read().split()[:3])


if __name__ == "__main__":
    main()
