"""The reactive graph: roadmap edges with live blocking counts, the dynamic APSP, and the anytime answer.

Obstacles change which edges are blocked; each edge counts the obstacles blocking it, so an obstacle that moves
changes only the edges entering or leaving its own blocked set. After such a delta the active goal's exact path
comes first from a single-pair Dijkstra on the current weights; the all-pairs structure is restored in one
cleanup + fixup batch, immediately or later (``restore``). Both answers are exact: they have the same cost.

The restore may run on another thread (``begin_restore`` / ``run_restore`` / ``finish_restore``) while events keep
arriving: it works on a snapshot of the changed edges, holding only the APSP's own lock, and afterwards clears
just the edges that did not change again since the snapshot (a per-edge change stamp). While anything is pending,
queries take the single-pair answer and never read the APSP, so no query sees a half-applied batch.

Vertex changes never wait: ``add_vertex`` / ``remove_vertex`` only append to the graph and mark the vertex's
edges pending, and the next restore applies them to whichever table answers (the new vertex first isolated, its
edges then as an ordinary batch). While the dense table answers, the DI store is left behind and is brought up to
date lazily, on its own worker thread, once small batches come back (the DI store's case); the next small batch
after that hands lookups back to it. Nothing public waits for that sync except ``sync_dynamic``.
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

#: A structural change in the order it happened: ("add", v, first edge, first in-edge, end edge) or
#: ("remove", v, 0, 0, 0). Tables replay the ones they have not seen (the DI store needs them in order).
Op = tuple[str, int, int, int, int]

#: A restore batch of at least this fraction of the edges goes to the dense recompute table instead of the dynamic
#: APSP (measured on the default roadmaps: past ~2 % of the edges the DI batch update is slower than recomputing
#: the affected rows; docs/planner.md). The table stays dense until a small batch finds the DI store caught up.
DENSE_FRACTION = 0.02
#: The DI store's catch-up starts once no restore has run for this long [s]: while a box is dragged the dense table
#: serves, and a 0.5-2.5 s DI update on the same two cores would only slow its repairs down.
DI_QUIET_S = 0.1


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
    """A snapshot of the pending edges (ids, every edge's weight at the snapshot, its change generation) and of the
    graph's shape then (vertex count, edge array, structural changes so far)."""

    ids: np.ndarray
    weights: np.ndarray
    gen: int
    n: int
    edges: np.ndarray
    ops: int
    seconds: float = field(default=0.0)


class ReactiveGraph:
    """Directed graph over ``n`` vertices with base weights (inf = never usable, e.g. an invalid tube)."""

    def __init__(self, n: int, edges: np.ndarray, base_weights: np.ndarray, *, seed: int = 0,
                 dense_fraction: float = DENSE_FRACTION, di_quiet_s: float = DI_QUIET_S):
        self.edges = np.asarray(edges, np.int64).reshape(-1, 2)
        self.base = np.asarray(base_weights, float).copy()
        self.count = np.zeros(len(self.edges), np.int32)
        self.alive = np.ones(n, bool)
        self._w = self.base.copy()
        self._seed = int(seed)
        #: the DI store; None only in a copy taken while its sync ran (rebuilt from scratch when next wanted)
        self.apsp: DynamicAPSP | None = DynamicAPSP(n, self.edges[:, 0], self.edges[:, 1], self.base, seed=seed)
        self._pending = np.zeros(len(self.edges), bool)  # edges changed since the last restore (a mask: an event
        self._n_pending = 0  # blocks thousands of edges, and a set of ints cost 0.1-0.4 ms to update)
        self._tails = np.ascontiguousarray(self.edges[:, 0])
        self._stamp = np.zeros(len(self.edges), np.int64)  # change generation of each edge's last weight change
        self._gen = 0
        self._apsp_lock = threading.RLock()  # held while the APSP is updated (possibly on a restore thread)
        self._job_open = False  # a begin_restore whose run_restore has not ended
        self._dense: DenseTable | None = None  # answers lookups instead of the APSP after a large batch
        self.dense_fraction = float(dense_fraction)  # inf: always the APSP; 0: the dense table from the first batch
        self._ops: list[Op] = []  # every vertex add / remove, in order
        self._table_ops = 0  # how many of them the answering table has applied (set last, after the table changed)
        self._di_ops = 0  # how many the DI store has applied (it lags while the dense table answers)
        self._di_lock = threading.Lock()  # held by whoever updates the DI store while the dense table answers
        self._di_worker: threading.Thread | None = None  # the DI store's sync, from its start to its very end
        self._last_apply_t = 0.0  # perf_counter at the end of the last restore
        self.di_quiet_s = float(di_quiet_s)
        self.di_synced_on: str | None = None  # the thread the DI store last caught up on (None: never needed to)
        # built now, so checkpoints (deep copies) share the immutable CSR and the per-target heuristics
        self._search = SinglePair(CSRGraph.from_edges(n, self.edges), self.base)
        self._csr_dirty = False

    # ------------------------------------------------------------------------------------- state

    @property
    def n(self) -> int:
        return int(self.alive.size)

    @property
    def pending(self) -> bool:
        """True while the lookup table lags the current weights or vertices (a deferred restore)."""
        return self._n_pending > 0 or self._table_ops < len(self._ops)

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
        """Bring the lookup table up to the current weights and vertices (one batch), waiting for a restore running
        on another thread first; returns the seconds it took. Never waits for the DI store's sync."""
        with self._apsp_lock:
            if not self.pending:
                return 0.0
            t0 = time.perf_counter()
            ids = np.flatnonzero(self._pending)
            self._apply(ids, self._w.copy(), self.n, self.edges, len(self._ops))
            self._pending[ids] = False
            self._n_pending = 0
            return time.perf_counter() - t0

    def _apply(self, ids: np.ndarray, weights: np.ndarray, n: int, edges: np.ndarray, n_ops: int) -> None:
        """Bring the lookup table to the snapshot (``weights`` over ``edges``, only ``ids`` changed, the first
        ``n_ops`` vertex changes): the dynamic APSP for small batches, the dense table (rows repaired) for large ones.
        Holds the APSP lock."""
        m = max(len(edges), 1)
        small = len(ids) < self.dense_fraction * m
        if self._dense is None:
            if small:
                assert self.apsp is not None  # only a dense copy lacks it
                self._di_replay(edges, n_ops)
                self.apsp.update(ids, weights[ids])
            else:  # the DI store keeps its state and catches up later (``_di_sync``)
                self._dense = DenseTable(CSRGraph.from_edges(n, edges), edges[:, 0].copy(), edges[:, 1].copy(), weights)
        elif not (small and self._hand_back(weights, n, edges, n_ops)):
            if n_ops > self._table_ops:
                self._dense.grow(CSRGraph.from_edges(n, edges), edges[:, 0].copy(), edges[:, 1].copy())
            self._dense.update(ids, weights)
            if small:  # small batches are back: the DI store catches up off this thread, for the next one
                self._start_di_sync(weights.copy(), n, edges, n_ops)
        self._table_ops = n_ops
        self._last_apply_t = time.perf_counter()

    # ------------------------------------------------------------------------------ the DI store's sync

    def _hand_back(self, weights: np.ndarray, n: int, edges: np.ndarray, n_ops: int) -> bool:
        """If the DI store is free and lags the snapshot by a small batch only, bring it there here and let it
        answer again (drop the dense table). Holds the APSP lock."""
        if self.dynamic_busy or not self._di_lock.acquire(blocking=False):
            return False
        try:
            if self.apsp is None:
                return False
            held = self.apsp.weights()
            lag = int(np.count_nonzero(held != weights[: held.size])) + int(np.count_nonzero(weights[held.size:] < np.inf))
            if lag >= self.dense_fraction * max(len(edges), 1):
                return False
            self._di_sync(weights, n, edges, n_ops)
            self._dense = None
            return True
        finally:
            self._di_lock.release()

    def _start_di_sync(self, weights: np.ndarray, n: int, edges: np.ndarray, n_ops: int) -> None:
        """Start the DI store's catch-up to the snapshot on a worker thread, to run once restores have been quiet
        for ``di_quiet_s`` (nothing if one is scheduled). Holds the APSP lock, as every start and hand-back does, so
        a hand-back never races a scheduled sync to an older snapshot."""
        if self.dynamic_busy:
            return

        def run() -> None:
            try:
                while (wait := self._last_apply_t + self.di_quiet_s - time.perf_counter()) > 0:
                    time.sleep(wait)
                with self._di_lock:
                    try:
                        self._di_sync(weights, n, edges, n_ops)
                    except Exception:  # a failed sync leaves no half-updated store: the next one rebuilds it
                        self.apsp = None
            finally:
                self._di_worker = None

        self._di_worker = threading.Thread(target=run, name="chekhov-di-sync", daemon=True)
        self._di_worker.start()

    def _di_sync(self, weights: np.ndarray, n: int, edges: np.ndarray, n_ops: int) -> None:
        """Bring the DI store to the snapshot: replay the vertex changes it missed, then one batch of the edges
        whose weight it holds differently (a rebuild from scratch when there is no store). Holds the DI lock."""
        if self.apsp is None:
            apsp = DynamicAPSP(n, edges[:, 0], edges[:, 1], weights, seed=self._seed)
            for op in self._ops[:n_ops]:
                if op[0] == "remove":
                    apsp.remove_vertex(op[1])
            self.apsp, self._di_ops = apsp, n_ops
        else:
            self._di_replay(edges, n_ops)
            held = self.apsp.weights()
            ids = np.flatnonzero(held != weights[: held.size])
            self.apsp.update(ids, weights[ids])
        self.di_synced_on = threading.current_thread().name

    def _di_replay(self, edges: np.ndarray, n_ops: int) -> None:
        """Apply to the DI store the vertex changes it has not seen, in order; new edges come in at inf (the weight
        batch that follows sets them)."""
        assert self.apsp is not None
        for kind, v, e0, e1, e2 in self._ops[self._di_ops:n_ops]:
            if kind == "add":
                got = self.apsp.add_vertex([(int(u), np.inf) for u in edges[e0:e1, 1]],
                                           [(int(u), np.inf) for u in edges[e1:e2, 0]])
                assert got == v, (got, v)
            else:
                self.apsp.remove_vertex(v)
        self._di_ops = max(self._di_ops, n_ops)

    def sync_dynamic(self) -> None:
        """Wait for the DI store's sync, then bring the DI store up to date here and let it answer (the one call
        that waits for it; the planner never needs it)."""
        with self._apsp_lock:
            self.restore()
            worker = self._di_worker
            if worker is not None:
                worker.join()
            if self._dense is None:
                return
            with self._di_lock:
                self._di_sync(self._w.copy(), self.n, self.edges, len(self._ops))
                self._dense = None

    @property
    def dynamic_busy(self) -> bool:
        """True from the start of the DI store's sync on its worker (its quiet wait included) to its end."""
        return self._di_worker is not None

    def _table(self):
        """What answers lookups while nothing is pending: the dense table when it is current, else the APSP."""
        return self._dense if self._dense is not None else self.apsp

    # The caller serialises begin/finish with its own lock (the one that guards ``change``); run needs none.

    def begin_restore(self) -> RestoreJob | None:
        """Snapshot the pending edges and take the APSP for ``run_restore`` (None: nothing pending, or a restore
        already holds the APSP)."""
        if not self.pending or self._job_open or not self._apsp_lock.acquire(blocking=False):
            return None
        self._job_open = True
        ids = np.flatnonzero(self._pending)
        return RestoreJob(ids, self._w.copy(), self._gen, self.n, self.edges, len(self._ops))

    def run_restore(self, job: RestoreJob) -> None:
        """Apply the snapshot to the APSP and release it; same thread as ``begin_restore``."""
        try:
            t0 = time.perf_counter()
            self._apply(job.ids, job.weights, job.n, job.edges, job.ops)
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
        with self._apsp_lock:  # never copy a table in the middle of an update
            other = self.__class__.__new__(self.__class__)
            memo[id(self)] = other
            di_free = self._di_lock.acquire(blocking=False)  # never wait for the DI store's sync either
            try:
                for k, v in self.__dict__.items():
                    if k == "_apsp_lock":
                        v = threading.RLock()
                    elif k == "_di_lock":
                        v = threading.Lock()
                    elif k == "_di_worker":  # a copy has no thread of its own until it starts one
                        v = None
                    elif k == "apsp" and not di_free:  # mid-sync: the copy rebuilds its own when it needs one
                        v = None
                    else:
                        v = copy.deepcopy(v, memo)
                    setattr(other, k, v)
            finally:
                if di_free:
                    self._di_lock.release()
            return other

    # ------------------------------------------------------------------------------------ queries

    def shortest(self, source: int, target: int) -> tuple[float, list[int]]:
        """(cost, edge ids) on the current weights: APSP lookup when restored, else single-pair Dijkstra."""
        if not self.pending:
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
        if not self.pending:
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
        if self.pending:
            self.restore()
        if self._dense is not None:
            return self._dense.D.copy()
        assert self.apsp is not None
        return self.apsp.distances()

    @property
    def dense(self) -> bool:
        """True while the dense recompute table answers lookups (after a large batch)."""
        return self._dense is not None

    def distance(self, source: int, target: int) -> float:
        if self.pending:
            self.restore()
        return self._table().distance(source, target)

    def reachable_ignoring_obstacles(self, source: int, target: int) -> bool:
        w = np.where(self.alive[self.edges[:, 0]] & self.alive[self.edges[:, 1]], self.base, np.inf)
        return bool(np.isfinite(self.single_pair(source, target, w)[0]))

    # ---------------------------------------------------------------------------------- structure

    def add_vertex(self, out_edges: list[tuple[int, float, int]], in_edges: list[tuple[int, float, int]]) -> tuple[int, np.ndarray]:
        """Append a vertex; edges as (other vertex, base weight, obstacles blocking it now). Returns (id, edge ids).
        Waits for nothing: the tables take the vertex at the next restore, queries meanwhile search the graph."""
        v, m0 = self.n, len(self.edges)
        # checked here, not when a table replays the vertex later on another thread
        for side in (out_edges, in_edges):
            ends = [int(u) for u, _, _ in side]
            if len(set(ends)) != len(ends):
                raise ValueError("add_vertex: duplicate vertex (parallel edges)")
            for u, w, _ in side:
                if not (0 <= int(u) < v and self.alive[int(u)]):
                    raise ValueError(f"add_vertex: vertex {u} is not in the graph")
                if not float(w) >= 0.0:
                    raise ValueError(f"add_vertex: edge weight must be >= 0, got {w}")
        new = np.array([[v, u] for u, _, _ in out_edges] + [[u, v] for u, _, _ in in_edges], np.int64).reshape(-1, 2)
        base = np.array([w for _, w, _ in out_edges] + [w for _, w, _ in in_edges], float)
        counts = np.array([c for _, _, c in out_edges] + [c for _, _, c in in_edges], np.int32)
        self._gen += 1
        self.base = np.concatenate([self.base, base])
        self.count = np.concatenate([self.count, counts])
        self._w = np.concatenate([self._w, np.where(counts > 0, np.inf, base)])
        self._pending = np.concatenate([self._pending, np.ones(len(new), bool)])
        self._stamp = np.concatenate([self._stamp, np.full(len(new), self._gen, np.int64)])
        self._n_pending += len(new)
        self.alive = np.append(self.alive, True)
        self.edges = np.vstack([self.edges, new])  # a new array: snapshots keep the one they took
        self._ops.append(("add", v, m0, m0 + len(out_edges), m0 + len(new)))
        self._csr_dirty = True
        return v, np.arange(m0, m0 + len(new))

    def remove_vertex(self, v: int) -> None:
        """Remove vertex ``v``: its edges become inf now (pending for the tables), its id stays reserved."""
        if not (0 <= int(v) < self.n and self.alive[int(v)]):
            raise ValueError(f"v: vertex {v} is not in the graph")
        v = int(v)
        touch = np.flatnonzero((self.edges[:, 0] == v) | (self.edges[:, 1] == v))
        self._gen += 1
        self.alive[v] = False
        self._w[touch] = np.inf
        self._stamp[touch] = self._gen
        self._pending[touch] = True
        self._n_pending += len(touch)
        self._ops.append(("remove", v, 0, 0, 0))
