"""Single-pair Dijkstra on the current weights: the anytime answer for the active goal.

After an obstacle event the planner needs the exact shortest path for the *active* goal at once, while the
dynamic APSP restore (which keeps every pair exact) may be deferred. A goal-directed Dijkstra with early exit
over a CSR graph answers in tens of microseconds at n ~ 1000; the APSP answer, when restored, has the same cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class CSRGraph:
    """Out-edge adjacency: edges of vertex v are ``edge_ids[indptr[v]:indptr[v+1]]`` with heads ``heads[...]``."""

    n: int
    indptr: np.ndarray
    heads: np.ndarray
    edge_ids: np.ndarray

    @classmethod
    def from_edges(cls, n: int, edges: np.ndarray) -> "CSRGraph":
        edges = np.asarray(edges, np.int64).reshape(-1, 2)
        order = np.argsort(edges[:, 0], kind="stable")
        indptr = np.zeros(n + 1, np.int64)
        np.add.at(indptr, edges[:, 0] + 1, 1)
        return cls(n, np.cumsum(indptr), edges[order, 1].copy(), order.astype(np.int64))


@nb.njit(cache=True)
def _dijkstra(indptr, heads, edge_ids, weights, source, target, dist, pred):
    n = indptr.size - 1
    for v in range(n):
        dist[v] = np.inf
        pred[v] = -1
    done = np.zeros(n, np.bool_)
    heap_d = np.empty(heads.size + 1)
    heap_v = np.empty(heads.size + 1, np.int64)
    size = 0
    dist[source] = 0.0
    heap_d[0] = 0.0
    heap_v[0] = source
    size = 1
    while size > 0:
        d = heap_d[0]
        u = heap_v[0]
        size -= 1
        if size > 0:  # sift the last element down from the root
            ld, lv = heap_d[size], heap_v[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and heap_d[c + 1] < heap_d[c]:
                    c += 1
                if heap_d[c] >= ld:
                    break
                heap_d[i], heap_v[i] = heap_d[c], heap_v[c]
                i = c
            heap_d[i], heap_v[i] = ld, lv
        if done[u] or d > dist[u]:
            continue
        done[u] = True
        if u == target:
            break
        for k in range(indptr[u], indptr[u + 1]):
            e = edge_ids[k]
            w = weights[e]
            if not w < np.inf:
                continue
            v = heads[k]
            nd = d + w
            if nd < dist[v]:
                dist[v] = nd
                pred[v] = e
                i = size  # sift up
                size += 1
                while i > 0:
                    p = (i - 1) // 2
                    if heap_d[p] <= nd:
                        break
                    heap_d[i], heap_v[i] = heap_d[p], heap_v[p]
                    i = p
                heap_d[i], heap_v[i] = nd, v
    return dist[target]


class SinglePair:
    """Reusable buffers for repeated single-pair searches on one graph (not thread-safe)."""

    def __init__(self, graph: CSRGraph):
        self.graph = graph
        self._dist = np.empty(graph.n)
        self._pred = np.empty(graph.n, np.int64)

    def search(self, weights: np.ndarray, tails: np.ndarray, source: int, target: int) -> tuple[float, list[int]]:
        """(cost, edge ids source -> target); (inf, []) when unreachable."""
        g = self.graph
        cost = float(_dijkstra(g.indptr, g.heads, g.edge_ids, weights, int(source), int(target), self._dist, self._pred))
        if not np.isfinite(cost):
            return np.inf, []
        path = []
        v = int(target)
        while v != source:
            e = int(self._pred[v])
            path.append(e)
            v = int(tails[e])
        path.reverse()
        return cost, path


def _warm() -> None:
    g = CSRGraph.from_edges(2, np.array([[0, 1]]))
    SinglePair(g).search(np.array([1.0]), np.array([0]), 0, 1)


_warm()
