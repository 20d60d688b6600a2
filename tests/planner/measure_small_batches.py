"""Time one small obstacle batch (block then free, the mean of the two) on the dense table and on the DI store.

    nice -n 19 python tests/planner/measure_small_batches.py

Where the two cross says when handing lookups back to the DI store pays (``ReactiveGraph._hand_back``) and where
``DENSE_FRACTION`` should sit. Same batches, same process, on the scene's roadmap at 1000 samples; 0.05-0.15 m cubes
near the arm that block 1-220 edges.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).absolute().parents[2]))

import time, numpy as np
from dataclasses import replace
from chekhov_app.scene import Box, load_scene
from chekhov_app.workbench import Workbench
from chekhov_app.planner import ReactiveGraph
scene = load_scene("scenes/wam_table.toml"); scene = replace(scene, roadmap=replace(scene.roadmap, samples=1000))
wb = Workbench(scene, learn=False, restore="manual"); live = wb._live
E, W = np.asarray(live.roadmap.edges), np.asarray(live.roadmap.weights)
n = len(live.nodes)
gd = ReactiveGraph(n, E, W, dense_fraction=0.0); gi = ReactiveGraph(n, E, W, dense_fraction=np.inf)
rng = np.random.default_rng(1); tool = wb.robot.fk(wb.home_q)[:3, 3]
res = {}
prev = None
for t in range(400):
    c = tool + rng.uniform(-0.9, 0.9, 3); s = rng.uniform(0.05, 0.15)
    b = live.roadmap.blocked_by(Box("p", (s, s, s), tuple(c)), live.robot)
    if not (1 <= b.size <= 220): continue
    for g, key in ((gd, "dense"), (gi, "di")):
        g.change(b, np.zeros(0, np.int64)); t0 = time.perf_counter(); g.restore(); dt = time.perf_counter() - t0
        g.change(np.zeros(0, np.int64), b); t1 = time.perf_counter(); g.restore(); dt2 = time.perf_counter() - t1
        bucket = "1-10" if b.size <= 10 else "11-60" if b.size <= 60 else "61-220"
        res.setdefault((bucket, key), []).append((dt + dt2) / 2)
for k in sorted(res): print(k, len(res[k]), f"median {np.median(res[k])*1e3:.2f} ms")
print(open("/proc/loadavg").read())
