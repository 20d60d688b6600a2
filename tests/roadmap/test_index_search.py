"""The goal-directed single-pair search on a real compiled roadmap (tube-duration weights), blocked by real boxes
through the swept-volume index, against scipy; and the packed scan entries against the stored ones."""

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from chekhov_app.planner import ReactiveGraph
from chekhov_app.roadmap.index import _DIST_SHIFT, _OCT_SHIFT, _SEG_FIELD, SUB3
from chekhov_app.scene import Box


def test_active_path_on_the_roadmap_under_random_boxes(roadmap, robot):
    rng = np.random.default_rng(8)
    n, edges, base = len(roadmap.nodes), roadmap.edges, roadmap.weights
    g = ReactiveGraph(n, edges, base)
    f0 = np.isfinite(base)
    free = dijkstra(csr_matrix((base[f0], (edges[f0, 0], edges[f0, 1])), shape=(n, n)), directed=True)
    tip = robot.fk_batch(roadmap.nodes, "tool")[:, :3, 3]
    lo, hi = tip.min(axis=0) - 0.2, tip.max(axis=0) + 0.2
    blocked = np.zeros(0, np.int64)
    detours = 0
    for trial in range(40):
        box = Box("cube", tuple(rng.uniform(0.1, 0.5, 3)), tuple(rng.uniform(lo, hi)))
        now = roadmap.blocked_by(box, robot)
        g.change(np.setdiff1d(now, blocked), np.setdiff1d(blocked, now))
        blocked = now
        w = base.copy()
        w[now] = np.inf
        f = np.isfinite(w)
        ref = dijkstra(csr_matrix((w[f], (edges[f, 0], edges[f, 1])), shape=(n, n)), directed=True)
        for s, t in rng.integers(0, n, (6, 2)):
            s, t = int(s), int(t)
            cost, path = g.single_pair(s, t)  # goal-directed on the current weights
            assert cost == ref[s, t] or abs(cost - ref[s, t]) < 1e-9, (trial, s, t)
            plain = g.single_pair(s, t, weights=np.array(g.weights()))[0]  # plain Dijkstra
            assert cost == plain or (np.isinf(cost) and np.isinf(plain))
            if np.isfinite(cost):
                v = s
                for e in path:
                    assert edges[e, 0] == v and np.isfinite(w[e])
                    v = int(edges[e, 1])
                assert v == t and abs(sum(w[e] for e in path) - cost) < 1e-9
            detours += bool(cost > free[s, t] + 1e-9)
        g.restore()
    assert detours > 10  # the boxes really lengthen or cut many of the queried paths


def test_packed_entries_hold_the_stored_ones_sorted_by_distance(roadmap):
    ix = roadmap.index
    key, bm = ix._ent_key, ix._ent_bm
    off = ix.voxel_offsets
    assert SUB3 <= _DIST_SHIFT - _OCT_SHIFT
    seg, octs, dist = key & _SEG_FIELD, (key >> _OCT_SHIFT) & ((1 << SUB3) - 1), key >> _DIST_SHIFT
    for v in np.flatnonzero(np.diff(off))[:: 7]:
        a, b = off[v], off[v + 1]
        assert np.all(np.diff(dist[a:b]) >= 0)
        stored = sorted(zip(ix.voxel_segs[a:b].tolist(), ix.voxel_octs[a:b].tolist(), ix.voxel_dist[a:b].tolist(),
                            ix.voxel_bits[a:b].tolist(), ix.voxel_masks[a:b].tolist()))
        packed = sorted(zip(seg[a:b].tolist(), octs[a:b].tolist(), dist[a:b].tolist(), bm[a:b, 0].tolist(),
                            bm[a:b, 1].tolist()))
        assert stored == packed
