"""Randomized soak: more than 10k mixed updates on small graphs, each followed by a scipy comparison."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.apsp import DynamicAPSP

from ._invariants import check_invariants
from ._oracles import engine_oracle_distances

UPDATES = 12_000


@pytest.mark.slow
def test_soak_ten_thousand_updates():
    rng = np.random.default_rng(2024)
    done = 0
    graphs = 0
    max_paths_per_pair = 0.0
    while done < UPDATES:
        n = int(rng.integers(6, 30))
        pairs = np.flatnonzero(rng.random(n * n) < rng.uniform(0.1, 0.4))
        t, h = pairs // n, pairs % n
        keep = t != h
        t, h = t[keep], h[keep]
        if len(t) == 0:
            continue
        w = rng.integers(0, 4, len(t)).astype(float)
        g = DynamicAPSP(n, t, h, w, seed=graphs, zombie_limit=float(rng.choice([0.0, 0.1, 0.5])))
        graphs += 1
        for step in range(int(rng.integers(200, 600))):
            r = rng.random()
            alive = np.flatnonzero(np.asarray(g.alive))
            if r < 0.01 and len(alive) > 2:
                g.remove_vertex(int(rng.choice(alive)))
            elif r < 0.02:
                k = min(len(alive), 3)
                g.add_vertex([(int(v), float(rng.integers(0, 4))) for v in rng.choice(alive, k, replace=False)],
                             [(int(v), float(rng.integers(0, 4))) for v in rng.choice(alive, k, replace=False)])
            else:
                usable = np.flatnonzero(np.asarray(g.alive)[np.asarray(g.tails)] & np.asarray(g.alive)[np.asarray(g.heads)])
                if len(usable) == 0:
                    break
                k = int(rng.integers(1, min(len(usable), 8) + 1))
                ids = rng.choice(usable, k, replace=False)
                nw = rng.integers(0, 4, k).astype(float)
                nw[rng.random(k) < 0.5] = np.inf
                g.update(ids, nw)
            done += 1
            assert np.array_equal(g.distances(), engine_oracle_distances(g)), f"graph {graphs} step {step}"
            max_paths_per_pair = max(max_paths_per_pair, g.last_stats.paths_per_pair)
            if step % 97 == 0:
                check_invariants(g)
        check_invariants(g)
    assert done >= 10_000
    assert max_paths_per_pair < 8  # stored paths per pair stay bounded over the whole soak
