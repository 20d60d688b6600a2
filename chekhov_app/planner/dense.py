"""The recompute side of the all-pairs restore: a dense distance / predecessor-edge table, kept row by row.

The dynamic APSP (Demetrescu-Italiano) is fast for the small batches of a box sliding through free space, but an
obstacle that appears near the arm changes thousands of the roadmap's edges at once, and on those batches a plain
recompute was 1.3-10x faster (docs/benchmarks/table1.md). Past a batch size the reactive graph therefore keeps
this table instead. Each row is repaired in place (``apsp.rows``: only the vertices below a blocked tree edge, or
that a freed edge can shorten, are settled again; rows in parallel, the GIL released), and a batch past a measured
size recomputes every row, so it is never slower than recomputing and usually much faster.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from ..apsp.rows import repair
from .search import _many


@nb.njit(cache=True, nogil=True, parallel=True)
def _rows(indptr, heads, edge_ids, weights, rows, D, P):
    """Dijkstra from every vertex in ``rows`` (in parallel): D[s] distances, P[s] the edge id into each vertex
    (-1: none). Each row is the planner's own multi-source search with one seed and no goal."""
    n = indptr.size - 1
    m = heads.size
    no_goal = np.full(n, np.inf)
    for r in prange(rows.size):
        s = rows[r]
        pred = np.empty(n, np.int64)
        _many(indptr, heads, edge_ids, weights, np.array([s]), np.zeros(1), no_goal, D[s], pred,
              np.empty(m + 1), np.empty(m + 1, np.int64))
        P[s] = pred


@nb.njit(cache=True, nogil=True)
def _affected(D, P, tails, heads, ids, old_w, new_w, out):
    """out[s] = True where row s may change: its tree uses an edge whose weight rose, or an edge whose weight fell
    now shortens a distance of s. The update rule before the row repair; ``bench table1`` times it as the old one."""
    n = D.shape[0]
    for k in range(ids.size):
        e = ids[k]
        a, b = tails[e], heads[e]
        if new_w[e] > old_w[e]:
            for s in range(n):
                if P[s, b] == e:
                    out[s] = True
        elif new_w[e] < old_w[e]:
            w = new_w[e]
            for s in range(n):
                if D[s, a] + w < D[s, b]:
                    out[s] = True


class DenseTable:
    """All-pairs distances ``D`` (n, n) and predecessor edges ``P`` on the weights ``w`` it was last brought to."""

    def __init__(self, graph, tails: np.ndarray, heads: np.ndarray, weights: np.ndarray):
        self.graph, self.tails, self.heads = graph, tails, heads
        n = graph.n
        self.D = np.empty((n, n))
        self.P = np.empty((n, n), np.int32)
        self.w = np.array(weights, float)
        self.rows_last = n
        _rows(graph.indptr, graph.heads, graph.edge_ids, self.w, np.arange(n, dtype=np.int64), self.D, self.P)

    def grow(self, graph, tails: np.ndarray, heads: np.ndarray) -> None:
        """Take the vertices and edges appended since (``graph`` with the new ``n``, per-edge ``tails`` / ``heads``)
        as absent: each new vertex reaches only itself and every new edge weighs inf here, so the table stays exact
        and the new edges come in as falls on the next ``update`` (the planner adds a vertex without a rebuild)."""
        n0, n = self.D.shape[0], graph.n
        if n > n0:
            D = np.full((n, n), np.inf)
            P = np.full((n, n), -1, np.int32)
            D[:n0, :n0] = self.D
            P[:n0, :n0] = self.P
            new = np.arange(n0, n)
            D[new, new] = 0.0
            self.D, self.P = D, P
        self.w = np.concatenate([self.w, np.full(len(tails) - self.w.size, np.inf)])
        self.graph, self.tails, self.heads = graph, tails, heads

    def update(self, ids: np.ndarray, weights: np.ndarray) -> int:
        """Bring the table to ``weights`` (full vector; only ``ids`` changed since the last call); returns the
        number of rows that changed. Each row is repaired, not recomputed (``apsp.rows``)."""
        self.rows_last = repair(self.graph, self.tails, self.heads, self.w, weights, ids, self.D, self.P)
        return self.rows_last

    def distance(self, s: int, t: int) -> float:
        return float(self.D[s, t])

    def path_edges(self, s: int, t: int) -> list[int]:
        out = []
        v = int(t)
        while v != s:
            e = int(self.P[s, v])
            if e < 0:
                return []
            out.append(e)
            v = int(self.tails[e])
        return out[::-1]


def _warm() -> None:
    from .search import CSRGraph

    g = CSRGraph.from_edges(2, np.array([[0, 1], [1, 0]]))
    t = DenseTable(g, np.array([0, 1]), np.array([1, 0]), np.array([1.0, 1.0]))
    t.update(np.array([0]), np.array([np.inf, 1.0]))
    t.update(np.array([0]), np.array([1.0, 1.0]))


_warm()
