"""The reactive graph: roadmap edges with live blocking counts, the dynamic APSP, and the anytime answer.

Obstacles change which edges are blocked; each edge counts the obstacles blocking it, so an obstacle that moves
changes only the edges entering or leaving its own blocked set. After such a delta the active goal's exact path
comes first from a single-pair Dijkstra on the current weights; the all-pairs structure is restored in one
cleanup + fixup batch, immediately or later (``restore``). Both answers are exact: they have the same cost.

The restore may run on another thread (``begin_restore`` / ``run_restore`` / ``finish_restore``) while events keep
arriving: it works on a snapshot of the changed edges, holding only the APSP's own lock, and afterwards clears
just the edges that did not change again since the snapshot (a per-edge change stamp). While anything is pending,
queries take the single-pair answer and never read the APSP, so no query sees a half-applied batch.
"""

from __future__ import annotations

import copy
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ..apsp import DynamicAPSP
from .dense import DenseTable
from .search import CSRGraph, SinglePair

#: A restore batch of at least this fraction of the edges goes to the dense recompute table instead of the dynamic
#: APSP (measured on the default roadmaps: past ~2 % of the edges the DI batch update is slower than recomputing
#: the affected rows; docs/planner.md). Once dense, the table stays dense until a vertex is added or removed.
DENSE_FRACTION = 0.02


@dataclass(frozen=True)
class Delta:
    """Edges whose blocked state changed: ``blocked`` went 0 -> blocked, ``freed`` went blocked -> 0."""

    blocked: np.ndarray
    freed: np.ndarray

    @property
    def size(self) -> int:
        return int(self.blocked.size + self.freed.size)


@dataclass(eq=False)
class RestoreJob:
    """A snapshot of the pending edges (ids, every edge's weight at the snapshot, its change generation)."""

    ids: np.ndarray
    weights: np.ndarray
    gen: int
    seconds: float = field(default=0.0)


class ReactiveGraph:
    """Directed graph over ``n`` vertices with base weights (inf = never usable, e.g. an invalid tube)."""

    def __init__(self, n: int, edges: np.ndarray, base_weights: np.ndarray, *, seed: int = 0,
                 dense_fraction: float = DENSE_FRACTION):
        self.edges = np.asarray(edges, np.int64).reshape(-1, 2)
        self.base = np.asarray(base_weights, float).copy()
        self.count = np.zeros(len(self.edges), np.int32)
        self.alive = np.ones(n, bool)
        self._w = self.base.copy()
        self.apsp = DynamicAPSP(n, self.edges[:, 0], self.edges[:, 1], self.base, seed=seed)
        self._pending = np.zeros(len(self.edges), bool)  # edges changed since the last restore (a mask: an event
        self._n_pending = 0  # blocks thousands of edges, and a set of ints cost 0.1-0.4 ms to update)
        self._tails = np.ascontiguousarray(self.edges[:, 0])
        self._stamp = np.zeros(len(self.edges), np.int64)  # change generation of each edge's last weight change
        self._gen = 0
        self._apsp_lock = threading.RLock()  # held while the APSP is updated (possibly on a restore thread)
        self._job_open = False  # a begin_restore whose run_restore has not ended
        self._dense: DenseTable | None = None  # answers lookups instead of the APSP after a large batch
        self.dense_fraction = float(dense_fraction)  # inf: always the APSP; 0: the dense table from the first batch
        self._di_stale = np.zeros(len(self.edges), bool)  # edges whose weight the APSP has not caught up with
        # built now, so checkpoints (deep copies) share the immutable CSR and the per-target heuristics
        self._search = SinglePair(CSRGraph.from_edges(n, self.edges), self.base)
        self._csr_dirty = False

    # ------------------------------------------------------------------------------------- state

    @property
    def n(self) -> int:
        return int(self.alive.size)

    @property
    def pending(self) -> bool:
        """True while the APSP lags the current weights (a deferred restore)."""
        return self._n_pending > 0

    def weights(self) -> np.ndarray:
        """Current weights: base, or inf where blocked or the edge touches a removed vertex (read-only view)."""
        v = self._w.view()
        v.flags.writeable = False
        return v

    def blocked(self) -> np.ndarray:
        return np.flatnonzero(self.count > 0)

    # ------------------------------------------------------------------------------------- events

    def change(self, entering: np.ndarray, leaving: np.ndarray) -> Delta:
        """One obstacle's blocked set gained ``entering`` and lost ``leaving`` (edge ids, unique each)."""
        entering = np.asarray(entering, np.int64)
        leaving = np.asarray(leaving, np.int64)
        before_e = self.count[entering] == 0
        self.count[entering] += 1
        self.count[leaving] -= 1
        after_l = self.count[leaving] == 0
        newly_blocked = entering[before_e]
        newly_freed = leaving[after_l]
        self._w[newly_blocked] = np.inf
        self._w[newly_freed] = self.base[newly_freed]
        dead = ~(self.alive[self.edges[newly_freed, 0]] & self.alive[self.edges[newly_freed, 1]])
        self._w[newly_freed[dead]] = np.inf
        if newly_blocked.size or newly_freed.size:
            self._gen += 1
            self._stamp[newly_blocked] = self._gen
            self._stamp[newly_freed] = self._gen
            self._pending[newly_blocked] = True
            self._pending[newly_freed] = True
            self._n_pending += newly_blocked.size + newly_freed.size  # an upper bound; only "> 0" is read
        return Delta(np.sort(newly_blocked), np.sort(newly_freed))

    def restore(self) -> float:
        """Bring the APSP up to the current weights (one batch), waiting for a restore running on another
        thread first; returns the seconds it took."""
        with self._apsp_lock:
            if not self._n_pending:
                return 0.0
            t0 = time.perf_counter()
            ids = np.flatnonzero(self._pending)
            self._apply(ids, self._w.copy())
            self._pending[ids] = False
            self._n_pending = 0
            return time.perf_counter() - t0

    def _apply(self, ids: np.ndarray, weights: np.ndarray) -> None:
        """Bring the lookup table to ``weights`` (only ``ids`` changed): the dynamic APSP for small batches, the
        dense table (affected rows recomputed) for large ones. Holds the APSP lock."""
        if self._dense is None and len(ids) < self.dense_fraction * max(len(self.edges), 1):
            self.apsp.update(ids, weights[ids])
            return
        if self._dense is None:
            self._dense = DenseTable(self._searcher().graph, self.edges[:, 0].copy(), self.edges[:, 1].copy(), weights)
        else:
            self._dense.update(ids, weights)
        self._di_stale[ids] = True

    def _catch_up(self) -> None:
        """Before a vertex change: the APSP takes every edge it missed while the dense table answered."""
        with self._apsp_lock:
            self.restore()
            if self._dense is not None:
                ids = np.flatnonzero(self._di_stale)
                self.apsp.update(ids, self._w[ids])
                self._di_stale[:] = False
                self._dense = None

    def _table(self):
        """What answers lookups while nothing is pending: the dense table when it is current, else the APSP."""
        return self._dense if self._dense is not None else self.apsp

    # The caller serialises begin/finish with its own lock (the one that guards ``change``); run needs none.

    def begin_restore(self) -> RestoreJob | None:
        """Snapshot the pending edges and take the APSP for ``run_restore`` (None: nothing pending, or a restore
        already holds the APSP)."""
        if not self._n_pending or self._job_open or not self._apsp_lock.acquire(blocking=False):
            return None
        self._job_open = True
        ids = np.flatnonzero(self._pending)
        return RestoreJob(ids, self._w.copy(), self._gen)

    def run_restore(self, job: RestoreJob) -> None:
        """Apply the snapshot to the APSP and release it; same thread as ``begin_restore``."""
        try:
            t0 = time.perf_counter()
            self._apply(job.ids, job.weights)
            job.seconds = time.perf_counter() - t0
        finally:
            self._job_open = False
            self._apsp_lock.release()

    def finish_restore(self, job: RestoreJob) -> None:
        """Clear the snapshot's edges that did not change after it (the others stay pending for the next one)."""
        done = job.ids[self._stamp[job.ids] <= job.gen]
        self._pending[done] = False
        self._n_pending = int(np.count_nonzero(self._pending))

    def __deepcopy__(self, memo) -> "ReactiveGraph":
        with self._apsp_lock:  # never copy an APSP in the middle of an update
            other = self.__class__.__new__(self.__class__)
            memo[id(self)] = other
            for k, v in self.__dict__.items():
                setattr(other, k, threading.RLock() if k == "_apsp_lock" else copy.deepcopy(v, memo))
            return other

    # ------------------------------------------------------------------------------------ queries

    def shortest(self, source: int, target: int) -> tuple[float, list[int]]:
        """(cost, edge ids) on the current weights: APSP lookup when restored, else single-pair Dijkstra."""
        if not self._n_pending:
            table = self._table()
            d = table.distance(source, target)
            if not np.isfinite(d):
                return np.inf, []
            return d, table.path_edges(source, target)
        return self.single_pair(source, target)

    def single_pair(self, source: int, target: int, weights: np.ndarray | None = None) -> tuple[float, list[int]]:
        """Goal-directed (A*) on the current weights, which never fall below the base; plain Dijkstra on ``weights``."""
        search = self._searcher()
        if weights is None:
            return search.search(self._w, self._tails, source, target, goal_directed=True)
        return search.search(weights, self._tails, source, target)

    def _searcher(self) -> SinglePair:
        """The single-pair search on the current CSR (rebuilt after vertex edits)."""
        if self._csr_dirty or self._search is None:
            self._search = SinglePair(CSRGraph.from_edges(self.n, self.edges), self.base)
            self._tails = np.ascontiguousarray(self.edges[:, 0])
            self._csr_dirty = False
        return self._search

    def best_between(self, sources, goals) -> tuple[float, int, int, list[int]]:
        """Cheapest (cost, source, goal, edge ids) from any (vertex, extra cost) in ``sources`` to any in ``goals``,
        on the current weights: APSP lookups when restored, else one multi-source Dijkstra (never waits)."""
        if not self._n_pending:
            table = self._table()
            best = (np.inf, -1, -1)
            for a, wa in sources:
                for b, wb in goals:
                    c = wa + wb + (0.0 if a == b else table.distance(a, b))
                    if c < best[0]:
                        best = (c, a, b)
            if not np.isfinite(best[0]):
                return np.inf, -1, -1, []
            a, b = best[1], best[2]
            return best[0], a, b, ([] if a == b else table.path_edges(a, b))
        return self._searcher().search_many(self._w, self._tails, sources, goals)

    def distances(self) -> np.ndarray:
        """The whole (n, n) distance table on the current weights (restores first): what lookups read."""
        if self._n_pending:
            self.restore()
        return self._dense.D.copy() if self._dense is not None else self.apsp.distances()

    @property
    def dense(self) -> bool:
        """True while the dense recompute table answers lookups (after a large batch)."""
        return self._dense is not None

    def distance(self, source: int, target: int) -> float:
        if self._n_pending:
            self.restore()
        return self._table().distance(source, target)

    def reachable_ignoring_obstacles(self, source: int, target: int) -> bool:
        w = np.where(self.alive[self.edges[:, 0]] & self.alive[self.edges[:, 1]], self.base, np.inf)
        return bool(np.isfinite(self.single_pair(source, target, w)[0]))

    # ---------------------------------------------------------------------------------- structure

    def add_vertex(self, out_edges: list[tuple[int, float, int]], in_edges: list[tuple[int, float, int]]) -> tuple[int, np.ndarray]:
        """Append a vertex; edges as (other vertex, base weight, obstacles blocking it now). Returns (id, edge ids)."""
        with self._apsp_lock:
            self._catch_up()
            cur_out = [(u, np.inf if c else w) for u, w, c in out_edges]
            cur_in = [(u, np.inf if c else w) for u, w, c in in_edges]
            v = self.apsp.add_vertex(cur_out, cur_in)
        m0 = len(self.edges)
        new = np.array([[v, u] for u, _, _ in out_edges] + [[u, v] for u, _, _ in in_edges], np.int64).reshape(-1, 2)
        base = np.array([w for _, w, _ in out_edges] + [w for _, w, _ in in_edges], float)
        counts = np.array([c for _, _, c in out_edges] + [c for _, _, c in in_edges], np.int32)
        self.edges = np.vstack([self.edges, new])
        self.base = np.concatenate([self.base, base])
        self.count = np.concatenate([self.count, counts])
        self._w = np.concatenate([self._w, np.where(counts > 0, np.inf, base)])
        self.alive = np.append(self.alive, True)
        self._pending = np.concatenate([self._pending, np.zeros(len(new), bool)])
        self._stamp = np.concatenate([self._stamp, np.zeros(len(new), np.int64)])
        self._di_stale = np.concatenate([self._di_stale, np.zeros(len(new), bool)])
        self._csr_dirty = True
        return v, np.arange(m0, m0 + len(new))

    def remove_vertex(self, v: int) -> None:
        with self._apsp_lock:
            self._catch_up()
            self.apsp.remove_vertex(v)
        self.alive[v] = False
        touch = (self.edges[:, 0] == v) | (self.edges[:, 1] == v)
        self._w[touch] = np.inf
