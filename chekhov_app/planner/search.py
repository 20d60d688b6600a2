"""Single-pair shortest path on the current weights: the anytime answer for the active goal.

After an obstacle event the planner needs the exact shortest path for the *active* goal at once, while the
dynamic APSP restore (which keeps every pair exact) may be deferred. Obstacles only ever raise weights (an edge
is its base weight or +inf), so the obstacle-free distance to the target is a consistent A* heuristic for any
current weights: it is computed once per target (a reverse Dijkstra on the base weights) and kept. The search
then settles little more than the detour around the new obstacle, instead of most of the graph.

Exactness: the heuristic is shrunk by ``HEURISTIC_SLACK`` so float rounding can never make it overestimate,
stale heap entries are skipped and a node whose distance improves is expanded again, and the search stops
only when the target leaves the heap: the cost is the exact shortest-path cost (the same float sum along the
path as a plain Dijkstra's), and the path is a shortest one (with ties, any of them).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..apsp.heap import push, sift_down

HEURISTIC_SLACK = 1e-9
"""Relative shrink of the heuristic; far above float rounding of a path sum (~n * 1e-16), far below any detour."""
MAX_TARGETS = 32
"""Per-target heuristics kept (8 bytes per node each); the oldest is dropped beyond this."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class CSRGraph:
    """Out- and in-edge adjacency, immutable (copies share it).

    Out-edges of vertex v are ``edge_ids[indptr[v]:indptr[v+1]]`` with heads ``heads[...]``; in-edges are
    ``in_edge_ids[in_indptr[v]:in_indptr[v+1]]`` with tails ``in_tails[...]``.
    """

    n: int
    indptr: np.ndarray
    heads: np.ndarray
    edge_ids: np.ndarray
    in_indptr: np.ndarray
    in_tails: np.ndarray
    in_edge_ids: np.ndarray

    @classmethod
    def from_edges(cls, n: int, edges: np.ndarray) -> "CSRGraph":
        edges = np.asarray(edges, np.int64).reshape(-1, 2)
        if len(edges) and (edges.min() < 0 or edges.max() >= n):
            raise ValueError(f"edges: vertex ids must lie in [0, {n}), got [{edges.min()}, {edges.max()}]")

        def side(by: int, other: int):
            order = np.argsort(edges[:, by], kind="stable")
            indptr = np.zeros(n + 1, np.int64)
            np.cumsum(np.bincount(edges[:, by], minlength=n), out=indptr[1:])
            return (_frozen(indptr), _frozen(np.ascontiguousarray(edges[order, other])),
                    _frozen(order.astype(np.int64)))

        return cls(n, *side(0, 1), *side(1, 0))

    def __deepcopy__(self, memo) -> "CSRGraph":
        return self  # immutable: a checkpoint need not copy it


@nb.njit(cache=True, nogil=True)
def _astar(indptr, heads, edge_ids, weights, h, source, target, dist, pred, heap_d, heap_v):
    """A* (Dijkstra when h is all zero) with an admissible h; inf h prunes. Returns the cost, +inf if none.

    The heap holds one entry per improvement: at most (number of edges + 1) with a consistent h. Should rounding
    make h inconsistent enough to re-expand nodes past that, -1.0 is returned and the caller runs Dijkstra.
    """
    n = indptr.size - 1
    for v in range(n):
        dist[v] = np.inf
        pred[v] = -1
    if not h[source] < np.inf:
        return np.inf
    dist[source] = 0.0
    heap_d[0] = h[source]
    heap_v[0] = source
    size = 1
    while size > 0:
        f = heap_d[0]
        u = heap_v[0]
        size -= 1
        if size > 0:
            sift_down(heap_d, heap_v, size)
        d = dist[u]
        if f > d + h[u]:
            continue  # stale: u was reached more cheaply since
        if u == target:
            return d
        for k in range(indptr[u], indptr[u + 1]):
            w = weights[edge_ids[k]]
            if not w < np.inf:
                continue
            v = heads[k]
            nd = d + w
            if nd < dist[v]:
                hv = h[v]
                if not hv < np.inf:
                    continue  # v cannot reach the target even without obstacles
                dist[v] = nd
                pred[v] = edge_ids[k]
                if size == heap_d.size:
                    return -1.0
                push(heap_d, heap_v, size, nd + hv, v)
                size += 1
    return np.inf


@nb.njit(cache=True, nogil=True)
def _to_target(in_indptr, in_tails, in_edge_ids, weights, target, slack, out, heap_d, heap_v):
    """out[v] = (1 - slack) * (shortest v -> target distance under ``weights``), +inf where unreachable."""
    n = in_indptr.size - 1
    for v in range(n):
        out[v] = np.inf
    out[target] = 0.0
    heap_d[0] = 0.0
    heap_v[0] = target
    size = 1
    while size > 0:
        d = heap_d[0]
        u = heap_v[0]
        size -= 1
        if size > 0:
            sift_down(heap_d, heap_v, size)
        if d > out[u]:
            continue
        for k in range(in_indptr[u], in_indptr[u + 1]):
            w = weights[in_edge_ids[k]]
            if not w < np.inf:
                continue
            v = in_tails[k]
            nd = d + w
            if nd < out[v]:
                out[v] = nd
                push(heap_d, heap_v, size, nd, v)
                size += 1
    for v in range(n):
        out[v] *= 1.0 - slack
    return out


@nb.njit(cache=True, nogil=True)
def _many(indptr, heads, edge_ids, weights, src, src_cost, exit_cost, dist, pred, heap_d, heap_v):
    """Dijkstra seeded at every ``src[i]`` with cost ``src_cost[i]``, ending where ``d(v) + exit_cost[v]`` is least
    (exit_cost inf where v is no goal). Returns (cost, end vertex), (inf, -1) if none; pred[v] = -1 at a seed."""
    n = indptr.size - 1
    for v in range(n):
        dist[v] = np.inf
        pred[v] = -1
    size = 0
    for i in range(src.size):
        v = src[i]
        if src_cost[i] < dist[v]:
            dist[v] = src_cost[i]
            push(heap_d, heap_v, size, src_cost[i], v)
            size += 1
    best, end = np.inf, -1
    while size > 0:
        d = heap_d[0]
        u = heap_v[0]
        size -= 1
        if size > 0:
            sift_down(heap_d, heap_v, size)
        if d > dist[u]:
            continue
        if d >= best:
            break
        t = d + exit_cost[u]
        if t < best:
            best, end = t, u
        for k in range(indptr[u], indptr[u + 1]):
            w = weights[edge_ids[k]]
            if not w < np.inf:
                continue
            v = heads[k]
            nd = d + w
            if nd < dist[v]:
                dist[v] = nd
                pred[v] = edge_ids[k]
                if size == heap_d.size:
                    return -1.0, -1
                push(heap_d, heap_v, size, nd, v)
                size += 1
    return best, end


@nb.njit(cache=True, nogil=True)
def _seed_path(pred, tails, target, out):
    """Edge ids from the seed the search reached ``target`` from, written to the front of ``out``; returns
    (count, seed vertex)."""
    m = 0
    v = target
    while pred[v] >= 0:
        e = pred[v]
        out[m] = e
        m += 1
        v = tails[e]
    for i in range(m // 2):
        out[i], out[m - 1 - i] = out[m - 1 - i], out[i]
    return m, v


@nb.njit(cache=True, nogil=True)
def _path_edges(pred, tails, source, target, out):
    """Edge ids source -> target from the predecessor edges, written to the front of ``out``; returns the count."""
    m = 0
    v = target
    while v != source:
        e = pred[v]
        out[m] = e
        m += 1
        v = tails[e]
    for i in range(m // 2):
        out[i], out[m - 1 - i] = out[m - 1 - i], out[i]
    return m


class _Heuristics:
    """Per-target obstacle-free distances on one graph and one base-weight snapshot (pure, so copies share it)."""

    def __init__(self, graph: CSRGraph, base: np.ndarray):
        self.graph = graph
        self.base = _frozen(np.array(base, float, copy=True))
        self.by_target: dict[int, np.ndarray] = {}

    def get(self, target: int, heap_d: np.ndarray, heap_v: np.ndarray) -> np.ndarray:
        h = self.by_target.get(target)
        if h is None:
            g = self.graph
            h = _to_target(g.in_indptr, g.in_tails, g.in_edge_ids, self.base, target, HEURISTIC_SLACK,
                           np.empty(g.n), heap_d, heap_v)
            if len(self.by_target) >= MAX_TARGETS:
                self.by_target.pop(next(iter(self.by_target)))
            self.by_target[target] = _frozen(h)
        return h

    def __deepcopy__(self, memo) -> "_Heuristics":
        return self


class SinglePair:
    """Reusable buffers for repeated single-pair searches on one graph (not thread-safe; copies are independent).

    ``base_weights``: lower bounds of every weight vector later passed with ``goal_directed=True`` (in the
    reactive graph, the obstacle-free weights); they make the search goal-directed.
    """

    def __init__(self, graph: CSRGraph, base_weights: np.ndarray | None = None):
        self.graph = graph
        m = graph.heads.size
        if base_weights is not None and np.shape(base_weights) != (m,):
            raise ValueError(f"base_weights: shape {np.shape(base_weights)} != ({m},) (one per edge)")
        self._heur = None if base_weights is None else _Heuristics(graph, base_weights)
        self._alloc()

    def _alloc(self) -> None:
        n, m = self.graph.n, self.graph.heads.size
        self._dist = np.empty(n)
        self._pred = np.empty(n, np.int64)
        self._heap_d = np.empty(m + 1)
        self._heap_v = np.empty(m + 1, np.int64)
        self._path = np.empty(max(1, n), np.int64)
        self._zero = _frozen(np.zeros(n))

    def __deepcopy__(self, memo) -> "SinglePair":
        other = copy.copy(self)  # shares the immutable graph and heuristics, gets its own buffers
        other._alloc()
        return other

    def search(self, weights: np.ndarray, tails: np.ndarray, source: int, target: int, *,
               goal_directed: bool = False) -> tuple[float, list[int]]:
        """(cost, edge ids source -> target); (inf, []) when unreachable.

        ``goal_directed``: A* with the obstacle-free heuristic; the caller promises weights >= base_weights
        elementwise (blocking only raises weights), else the answer may not be shortest.
        """
        g = self.graph
        source, target = int(source), int(target)
        if not (0 <= source < g.n and 0 <= target < g.n):
            raise ValueError(f"source/target: {source}, {target} must lie in [0, {g.n})")
        if goal_directed:
            if self._heur is None:
                raise ValueError("goal_directed: this SinglePair was built without base_weights")
            h = self._heur.get(target, self._heap_d, self._heap_v)
        else:
            h = self._zero
        cost = _astar(g.indptr, g.heads, g.edge_ids, weights, h, source, target, self._dist, self._pred,
                      self._heap_d, self._heap_v)
        if cost < 0.0:  # heap full (an inconsistent h): plain Dijkstra never pushes more than once per edge
            cost = _astar(g.indptr, g.heads, g.edge_ids, weights, self._zero, source, target, self._dist,
                          self._pred, self._heap_d, self._heap_v)
        if not cost < np.inf:
            return np.inf, []
        m = _path_edges(self._pred, tails, source, target, self._path)
        return float(cost), self._path[:m].tolist()

    def search_many(self, weights: np.ndarray, tails: np.ndarray, sources, goals) -> tuple[float, int, int, list[int]]:
        """The cheapest way from any of ``sources`` to any of ``goals`` (each a list of (vertex, extra cost)):
        (cost including both extras, source vertex, goal vertex, edge ids); (inf, -1, -1, []) when none.

        One Dijkstra instead of one search per pair: how off-graph ends (k local tubes each side) are joined
        while the all-pairs table is being restored."""
        g = self.graph
        src = np.array([int(v) for v, _ in sources], np.int64)
        cost = np.array([float(c) for _, c in sources], float)
        exit_cost = np.full(g.n, np.inf)
        for v, c in goals:
            exit_cost[int(v)] = min(exit_cost[int(v)], float(c))
        if not src.size or not np.isfinite(exit_cost).any():
            return np.inf, -1, -1, []
        if src.min() < 0 or src.max() >= g.n:
            raise ValueError(f"sources: vertex ids must lie in [0, {g.n})")
        # the heap may hold the seeds on top of one entry per edge
        if self._heap_d.size < g.heads.size + 1 + src.size:
            self._heap_d = np.empty(g.heads.size + 1 + src.size)
            self._heap_v = np.empty(g.heads.size + 1 + src.size, np.int64)
        best, end = _many(g.indptr, g.heads, g.edge_ids, weights, src, cost, exit_cost, self._dist, self._pred,
                          self._heap_d, self._heap_v)
        if not best < np.inf:
            return np.inf, -1, -1, []
        m, start = _seed_path(self._pred, tails, end, self._path)
        return float(best), int(start), int(end), self._path[:m].tolist()


def _warm() -> None:
    g = CSRGraph.from_edges(2, np.array([[0, 1]]))
    sp = SinglePair(g, np.array([1.0]))
    sp.search(np.array([1.0]), np.array([0]), 0, 1)
    sp.search(np.array([1.0]), np.array([0]), 0, 1, goal_directed=True)
    sp.search_many(np.array([1.0]), np.array([0]), [(0, 0.0)], [(1, 0.0)])


_warm()
