"""Independent oracles: scipy all-pairs distances and a plain-Python lexicographic Dijkstra for the tie rule."""

from __future__ import annotations

import heapq

import numpy as np
from scipy.sparse.csgraph import csgraph_from_dense, dijkstra

from chekhov_app.apsp import DynamicAPSP


def scipy_distances(n: int, tails: np.ndarray, heads: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """All-pairs distances; zero weights stay edges (csgraph_from_dense with inf as the null value)."""
    dense = np.full((n, n), np.inf)
    f = np.isfinite(weights)
    dense[tails[f], heads[f]] = weights[f]
    return dijkstra(csgraph_from_dense(dense, null_value=np.inf), directed=True)


def engine_oracle_distances(g: DynamicAPSP) -> np.ndarray:
    """scipy on the engine's own (fixed-point rounded) weights: what ``distances()`` must equal."""
    fixed = g.fixed_weights()
    w = np.where(fixed >= 0, fixed / g.scale, np.inf)
    return scipy_distances(g.n, np.asarray(g.tails), np.asarray(g.heads), w)


def lexicographic_paths(g: DynamicAPSP) -> dict[tuple[int, int], list[int]]:
    """For every reachable pair, the path minimizing (sum of fixed weights, sum of tie-breaks), by Dijkstra."""
    n = g.n
    fixed = g.fixed_weights().tolist()
    tb = np.asarray(g.tie_breaks).tolist()
    adj: list[list[tuple[int, int, int]]] = [[] for _ in range(n)]
    for e, (a, b) in enumerate(zip(np.asarray(g.tails).tolist(), np.asarray(g.heads).tolist())):
        if fixed[e] >= 0:
            adj[a].append((b, fixed[e], tb[e]))
    out: dict[tuple[int, int], list[int]] = {}
    for x in range(n):
        best = {x: (0, 0)}
        pred = {x: -1}
        heap = [(0, 0, x)]
        done = set()
        while heap:
            w, h, v = heapq.heappop(heap)
            if v in done:
                continue
            done.add(v)
            for b, we, he in adj[v]:
                key = (w + we, h + he)
                if b not in best or key < best[b]:
                    best[b] = key
                    pred[b] = v
                    heapq.heappush(heap, (key[0], key[1], b))
        for y in done:
            seq = [y]
            while seq[-1] != x:
                seq.append(pred[seq[-1]])
            out[(x, y)] = seq[::-1]
    return out


def check_paths(g: DynamicAPSP, dist: np.ndarray) -> None:
    """path(), path_edges() and next_hop() agree with ``dist`` and with each other for every pair."""
    fixed = g.fixed_weights()
    for x in range(g.n):
        for y in range(g.n):
            p = g.path(x, y)
            if not np.isfinite(dist[x, y]):
                assert p == [] and g.next_hop(x, y) == -1 and g.path_edges(x, y) == []
                continue
            assert p[0] == x and p[-1] == y
            edges = g.path_edges(x, y)
            assert len(edges) == len(p) - 1 and all(fixed[e] >= 0 for e in edges)
            assert [int(g.tails[e]) for e in edges] == p[:-1] and [int(g.heads[e]) for e in edges] == p[1:]
            assert int(sum(int(fixed[e]) for e in edges)) == round(g.distance(x, y) * g.scale)
            assert g.next_hop(x, y) == (p[1] if len(p) > 1 else x)
