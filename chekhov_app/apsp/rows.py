"""Row repair of a dense all-pairs table (distance ``D`` and predecessor edge ``P`` per source), in parallel.

Why: an obstacle near the arm changes thousands of roadmap edges at once, where the Demetrescu-Italiano batch
update costs more than recomputing, so the planner keeps a dense table for such batches. Recomputing every row
whose tree uses a blocked edge (nearly all of them for a large cube) was slower than scipy's all-pairs Dijkstra on
a loaded 2-core machine (docs/benchmarks/table1.md). A row needs far less: after weights rise, only the vertices
below a changed tree edge can change; after weights fall, only those a cheaper edge now reaches. So each row is
repaired (dynamic single-source shortest paths, both directions) and recomputed from scratch only when most of it
is affected, which costs the same as a fresh Dijkstra there.

Exactness: with weights >= 0, float addition is monotone, so the distance every row converges to is the minimum
over paths of the left-to-right float sum, whatever the order of relaxations: a repaired row equals a fresh
Dijkstra bit for bit. Its predecessor edges may differ from a fresh row's only between two paths whose float sums
are exactly equal; each still gives a path whose sum is the distance.

Rows are split into chunks, one scratch set per chunk, run with ``prange`` and the GIL released.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
from numba import prange

from .heap import pop, push

#: A row whose weight rises affect more than this fraction of its vertices is recomputed from scratch: the repair
#: then scans the in-edges of almost every vertex and runs a Dijkstra over them anyway.
FULL_FRACTION = 0.8
#: A batch changing more than this fraction of the finite edges (before or after it) recomputes every row: the
#: graph left is sparse and a fresh row is cheaper than finding what to repair. Measured on the 1007-node table
#: roadmap, one thread: repair and recompute cost the same at 45-50 % of the edges blocked.
FRESH_FRACTION = 0.45
#: The same for a batch of falls (an obstacle removed): a large freed region improves most of every row, and the
#: repair then costs 10-15 % more than a fresh row from about 30 % of the edges on (same roadmap, one thread).
FALL_FRESH_FRACTION = 0.3


@nb.njit(cache=True, nogil=True)
def _settle(indptr, heads, eids, w, D, P, hd, hv, size):
    """Dijkstra from the entries already in the heap over the row ``D`` / ``P`` (strict improvements only), on a
    CSR that holds the finite edges of ``w`` only."""
    while size > 0:
        d, u = pop(hd, hv, size)
        size -= 1
        if d > D[u]:
            continue
        for k in range(indptr[u], indptr[u + 1]):
            e = eids[k]
            v = heads[k]
            nd = d + w[e]
            if nd < D[v]:
                D[v] = nd
                P[v] = e
                push(hd, hv, size, nd, v)
                size += 1


@nb.njit(cache=True, nogil=True)
def _fresh(indptr, heads, eids, w, s, D, P, hd, hv):
    D[:] = np.inf
    P[:] = -1
    D[s] = 0.0
    hd[0] = 0.0
    hv[0] = s
    _settle(indptr, heads, eids, w, D, P, hd, hv, 1)


@nb.njit(cache=True, nogil=True)
def _repair_row(mid_ptr, mid_heads, mid_eids, in_ptr, in_tails, in_eids, new_ptr, new_heads, new_eids, tails, ehead,
                risen, w_mid, w_new, down, s, D, P, full_fraction, state, stack, aff, hd, hv):
    """Bring row s from the old weights to ``w_new``: rises first (on ``w_mid``), then falls. Returns 0 when the
    row did not change, 1 when it was repaired, 2 when it was recomputed."""
    n = D.size
    done = 0
    # state: 0 unknown, 1 below a risen tree edge (affected), 2 unaffected; one pass up the tree, memoised: O(n)
    state[:] = 0
    na = 0
    for v in range(n):
        if state[v]:
            continue
        k = 0
        u = v
        while state[u] == 0:
            e = P[u]
            if e < 0:  # the source, or unreachable (stays unreachable: weights only rose)
                state[u] = 2
                break
            if risen[e]:
                state[u] = 1
                break
            stack[k] = u
            k += 1
            u = tails[e]
        lab = state[u]
        for j in range(k):
            state[stack[j]] = lab
    for v in range(n):
        if state[v] == 1:
            aff[na] = v
            na += 1
    if na > full_fraction * n:
        _fresh(new_ptr, new_heads, new_eids, w_new, s, D, P, hd, hv)
        return 2
    if na:
        for i in range(na):
            v = aff[i]
            D[v] = np.inf
            P[v] = -1
        size = 0
        for i in range(na):
            v = aff[i]
            best = np.inf
            pe = -1
            for k in range(in_ptr[v], in_ptr[v + 1]):
                u = in_tails[k]
                if state[u] == 1:
                    continue
                nd = D[u] + w_mid[in_eids[k]]
                if nd < best:
                    best = nd
                    pe = in_eids[k]
            if pe >= 0:
                D[v] = best
                P[v] = pe
                push(hd, hv, size, best, v)
                size += 1
        _settle(mid_ptr, mid_heads, mid_eids, w_mid, D, P, hd, hv, size)
        done = 1
    if down.size == 0:
        return done
    reach = 0
    for v in range(n):
        if D[v] < np.inf:
            reach += 1
    if reach < 0.5 * n:  # most of the row was cut off: a fresh row costs no more than growing it
        _fresh(new_ptr, new_heads, new_eids, w_new, s, D, P, hd, hv)
        return 2
    size = 0
    for i in range(down.size):
        e = down[i]
        a = tails[e]
        if not D[a] < np.inf:
            continue
        b = ehead[e]
        nd = D[a] + w_new[e]
        if nd < D[b]:
            D[b] = nd
            P[b] = e
            push(hd, hv, size, nd, b)
            size += 1
    if size:
        _settle(new_ptr, new_heads, new_eids, w_new, D, P, hd, hv, size)
        done = 1
    return done


@nb.njit(cache=True, nogil=True, parallel=True)
def _repair_rows(mid_ptr, mid_heads, mid_eids, in_ptr, in_tails, in_eids, new_ptr, new_heads, new_eids, tails, ehead,
                 risen, w_mid, w_new, down, D, P, full_fraction, chunks, out):
    n = D.shape[0]
    m = tails.size
    for c in prange(chunks):
        state = np.empty(n, np.int8)
        stack = np.empty(n, np.int64)
        aff = np.empty(n, np.int64)
        hd = np.empty(m + n + 1)
        hv = np.empty(m + n + 1, np.int64)
        for s in range(c, n, chunks):
            out[s] = _repair_row(mid_ptr, mid_heads, mid_eids, in_ptr, in_tails, in_eids, new_ptr, new_heads, new_eids,
                                 tails, ehead, risen, w_mid, w_new, down, s, D[s], P[s], full_fraction, state, stack,
                                 aff, hd, hv)


@nb.njit(cache=True, nogil=True, parallel=True)
def _fresh_rows(indptr, heads, eids, w, D, P, chunks):
    n = D.shape[0]
    m = heads.size
    for c in prange(chunks):
        hd = np.empty(m + n + 1)
        hv = np.empty(m + n + 1, np.int64)
        for s in range(c, n, chunks):
            _fresh(indptr, heads, eids, w, s, D[s], P[s], hd, hv)


#: Below this many row-edge visits (n * m) a table runs on one thread: a parallel region waits for its workers to be
#: scheduled, which on a loaded machine took 15-20 ms against 1 ms of work on one thread (87 nodes, 982 edges).
PARALLEL_WORK = 2_000_000


class _Threads:
    """Run the kernels on one thread for small tables, on numba's threads otherwise (the setting is per thread)."""

    def __init__(self, n: int, m: int):
        self.k = 1 if n * max(m, 1) < PARALLEL_WORK else nb.get_num_threads()
        self.chunks = max(1, min(n, 4 * self.k))  # a few chunks per thread, so one slow chunk holds no one up

    def __enter__(self) -> "_Threads":
        self.prev = nb.get_num_threads()
        nb.set_num_threads(self.k)
        return self

    def __exit__(self, *exc: object) -> None:
        nb.set_num_threads(self.prev)


def _finite(indptr: np.ndarray, nbr: np.ndarray, eids: np.ndarray,
            w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CSR restricted to the edges finite in ``w``: rows then skip blocked edges without reading them."""
    keep = w[eids] < np.inf
    at = np.zeros(keep.size + 1, np.int64)
    np.cumsum(keep, out=at[1:])
    return (np.ascontiguousarray(at[indptr]), np.ascontiguousarray(nbr[keep], np.int64),
            np.ascontiguousarray(eids[keep], np.int64))


def fresh(graph, w: np.ndarray, D: np.ndarray, P: np.ndarray) -> None:
    """Dijkstra from every source into ``D`` (n, n) float and ``P`` (n, n) int32 (the edge into each vertex, -1 at
    the source and where unreachable), in parallel. ``graph`` has the CSR fields of ``planner.search.CSRGraph``."""
    ptr, nbr, eids = _finite(graph.indptr, graph.heads, graph.edge_ids, np.asarray(w, float))
    with _Threads(D.shape[0], nbr.size) as t:
        _fresh_rows(ptr, nbr, eids, np.array(w, float), D, P, t.chunks)


def repair(graph, tails: np.ndarray, heads: np.ndarray, w: np.ndarray, new: np.ndarray, ids: np.ndarray,
           D: np.ndarray, P: np.ndarray, full_fraction: float = FULL_FRACTION,
           fresh_fraction: float = FRESH_FRACTION, fall_fresh_fraction: float = FALL_FRESH_FRACTION) -> int:
    """Bring ``D`` / ``P``, exact for the weights ``w``, to ``new`` (full vector; only ``ids`` may differ), and set
    ``w[ids] = new[ids]``. ``tails`` / ``heads`` are per edge id. Returns the rows that changed (all of them when
    the batch is past ``fresh_fraction`` of the finite edges, or its falls past ``fall_fresh_fraction``)."""
    ids = np.asarray(ids, np.int64)
    new = np.asarray(new, float)
    old = w[ids]
    nw = new[ids]
    up = ids[nw > old]
    down = ids[nw < old]
    w_mid = w.copy()
    w_mid[up] = new[up]
    w[ids] = nw
    if up.size == 0 and down.size == 0:
        return 0
    n = D.shape[0]
    finite = max(int(np.count_nonzero(w_mid < np.inf)) + down.size, 1)  # finite before or after, the larger
    if up.size + down.size > fresh_fraction * finite or down.size > fall_fresh_fraction * finite:
        fresh(graph, w, D, P)
        return n
    risen = np.zeros(w.size, np.bool_)
    risen[up] = True
    mid = _finite(graph.indptr, graph.heads, graph.edge_ids, w_mid)
    inn = _finite(graph.in_indptr, graph.in_tails, graph.in_edge_ids, w_mid)
    cur = _finite(graph.indptr, graph.heads, graph.edge_ids, w)
    out = np.zeros(n, np.int8)
    with _Threads(n, mid[1].size + cur[1].size) as t:
        _repair_rows(*mid, *inn, *cur, np.array(tails, np.int64), np.array(heads, np.int64), risen, w_mid,
                     np.array(w, float), down, D, P, float(full_fraction), t.chunks, out)
    return int(np.count_nonzero(out))


class CSR(NamedTuple):
    """Out- and in-edge adjacency by edge id (the fields ``repair`` and ``fresh`` read)."""

    indptr: np.ndarray
    heads: np.ndarray
    edge_ids: np.ndarray
    in_indptr: np.ndarray
    in_tails: np.ndarray
    in_edge_ids: np.ndarray

    @classmethod
    def of(cls, n: int, tails: np.ndarray, heads: np.ndarray) -> "CSR":
        tails = np.asarray(tails, np.int64)
        heads = np.asarray(heads, np.int64)

        def side(by: np.ndarray, other: np.ndarray):
            order = np.argsort(by, kind="stable").astype(np.int64)
            ptr = np.zeros(n + 1, np.int64)
            np.cumsum(np.bincount(by, minlength=n), out=ptr[1:])
            return ptr, other[order], order

        return cls(*side(tails, heads), *side(heads, tails))


def warm_up() -> None:
    """Load both kernels (repair and the full recompute) with the argument types real calls use."""
    tails = np.array([0, 1, 2, 1, 2, 0], np.int64)
    heads = np.array([1, 2, 0, 0, 1, 2], np.int64)
    g = CSR.of(3, tails, heads)
    w = np.array([1.0, 1.0, 1.0, 3.0, 3.0, 3.0])
    D = np.empty((3, 3))
    P = np.empty((3, 3), np.int32)
    fresh(g, w, D, P)
    new = w.copy()
    new[0] = np.inf
    repair(g, tails, heads, w, new, np.array([0]), D, P)  # a rise, repaired
    repair(g, tails, heads, w, np.ones(6), np.arange(6), D, P)  # a large batch: recomputed
    repair(g, tails, heads, w, np.array([1.0, 1.0, 1.0, 3.0, 3.0, 2.0]), np.array([5]), D, P)  # a fall, repaired


warm_up()
