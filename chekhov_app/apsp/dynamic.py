"""Fully dynamic all-pairs shortest paths (Demetrescu-Italiano, batch variant) over a directed graph.

Why this exists: the planner asks for many (start, goal) distances and next hops between obstacle events, so every
query must be an O(1) lookup, and an obstacle event (a batch of edges blocked or restored) must cost far less than
recomputing all pairs.

Exact ties. Weights are stored as int64 fixed point, ``round(weight * scale)`` (default scale 10**6: a weight in
seconds is kept to the microsecond), and every edge carries a random tie-break h(e) in [1, 2**40) drawn from a
counter-based hash of (seed, edge id). Paths are ordered by (sum of fixed weights, sum of h); both sums are exact
integers and additive, so the order is strict with high probability (two distinct paths collide with probability
<= 2**-40) and consistent under extension: shortest paths are unique and every subpath of a shortest path is the
shortest path of its pair. A fresh build and any update sequence reaching the same weights give the same paths.
Distances are the fixed-point sums divided by ``scale``, which is at most ``MAX_SCALE`` (10**9, a nanosecond per
second): a weight may then still be up to 2**46 / 10**9 ~ 7.0e4, and the weight and tie-break sums of a path of up
to MAX_VERTICES edges (< 2**62 and < 2**56) both fit int64.

Edge ids are stable: ``add_vertex`` appends its out-edges, then its in-edges, in the order given (their ids are
``m_before, m_before + 1, ...``; ``edge_id(tail, head)`` looks any edge up), and ``remove_vertex`` sets the
vertex's edges to inf and marks it dead (it stays an isolated vertex; its edges can no longer be given a finite
weight).

Memory. Zombies (old shortest paths kept historical) beyond ``zombie_limit`` per pair are demoted after each update,
oldest first: the paths built on them are deleted and they stay stored as plain locally historical paths. No
shortest path contains a zombie, so a purge needs no fixup. See docs/apsp.md for the measured figures.
"""

from __future__ import annotations

import math
import operator
import time
from dataclasses import dataclass
from typing import Iterable, Sequence, SupportsFloat, SupportsIndex

import numpy as np

from ..errors import brief, real_floats
from ..errors import is_real as _is_real
from . import _kernels as K
from . import _store
from ._store import CREATED, NCAP, NHIST, NPATHS, NSP, R, SP, TOP, W, X, ZHEAD, ZTAIL
from .static import build, settle

DEFAULT_SCALE = 1_000_000
MAX_VERTICES = 1 << 16
# A finite fixed-point weight stays below 2**46 so a path of up to MAX_VERTICES edges sums below 2**62.
MAX_FIXED_WEIGHT = 1 << 46
# Fixed-point units per weight unit at most: 1 ns per second. A larger scale leaves no room for the weights (at
# 10**9 they may reach 2**46 / 10**9 ~ 7.0e4 s) and buys nothing a float64 weight resolves.
MAX_SCALE = 10**9
_TIE_BITS = 40
# Measured crossover (docs/apsp.md): an update predicted to delete and re-create more than this fraction of the
# stored paths costs more than a rebuild, so ``update`` rebuilds; a batch changing more than the edge fraction
# rebuilds without predicting.
DEFAULT_REBUILD_THRESHOLD = 0.5
DEFAULT_REBUILD_FRACTION = 0.5
_DELETE_DISCOUNT = 1.25
DEFAULT_ZOMBIE_LIMIT = 0.1
_PAIR_RESERVE = 16  # vertices that add_vertex can append before the pair table is laid out again
# Initial sizes: the arena and the build heap are reserved lazily (pages are committed when touched), so generous
# is cheap; tests shrink these to exercise growth.
_RESERVE_PER_PAIR = 4.0
_HEAP_PER_PAIR = 0.5
_SLACK = 4096


@dataclass(frozen=True)
class UpdateStats:
    """What one update (or the build) did; ``paths_per_pair`` is stored paths / n**2."""

    edges_changed: int
    paths_created: int
    paths_deleted: int
    affected_pairs: int
    predicted_paths: int
    stored_paths: int
    paths_per_pair: float
    zombies: int
    zombies_purged: int
    rebuilt: bool
    cleanup_s: float
    fixup_s: float
    purge_s: float
    total_s: float


def tie_breaks(seed: int, edge_ids: np.ndarray) -> np.ndarray:
    """h(e) in [1, 2**40): splitmix64 of (seed, edge id), so an edge's tie-break never depends on the others."""
    golden = np.uint64(0x9E3779B97F4A7C15)
    with np.errstate(over="ignore"):
        z = np.uint64(seed & 0xFFFFFFFFFFFFFFFF) * golden + (edge_ids.astype(np.uint64) + np.uint64(1)) * golden
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(64 - _TIE_BITS)) % np.uint64((1 << _TIE_BITS) - 1) + np.uint64(1)).astype(np.int64)


def _as_index(name: str, value: object, n: int) -> int:
    try:
        i = _integer(value)
    except TypeError:
        raise ValueError(f"{name}: expected an integer vertex id, got {brief(value)}") from None
    if not 0 <= i < n:
        raise ValueError(f"{name}: vertex {brief(i)} out of range [0, {n})")
    return i


def _int_array(name: str, value: object, length: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(value)
    except (TypeError, ValueError, OverflowError):  # ragged nests, str and bytes mixed, ...
        raise ValueError(f"{name}: expected a 1-D array of integers, got {brief(value)}") from None
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {a.shape}")
    if a.dtype.kind == "c" or a.size and a.dtype.kind not in "iu":
        raise ValueError(f"{name}: expected integers, got dtype {a.dtype}")
    if length is not None and len(a) != length:
        raise ValueError(f"{name}: expected length {length}, got {len(a)}")
    return a.astype(np.int64)


class DynamicAPSP:
    """All-pairs shortest paths kept exact under batches of edge-weight changes.

    ``tails``, ``heads``, ``weights`` list the directed edges (edge id = position); weights are floats >= 0 with
    ``inf`` for an absent (blocked) edge; parallel edges and self-loops are rejected. Queries are O(1)
    (``distance``, ``next_hop``) or O(path length) (``path``).
    """

    def __init__(
        self,
        n: int,
        tails: Sequence[int] | np.ndarray,
        heads: Sequence[int] | np.ndarray,
        weights: Sequence[float] | np.ndarray,
        *,
        seed: int = 0,
        scale: int = DEFAULT_SCALE,
        rebuild_fraction: float = DEFAULT_REBUILD_FRACTION,
        rebuild_threshold: float = DEFAULT_REBUILD_THRESHOLD,
        zombie_limit: float = DEFAULT_ZOMBIE_LIMIT,
    ) -> None:
        t0 = time.perf_counter()
        try:
            n = _integer(n)
        except TypeError:
            raise ValueError(f"n: expected an integer vertex count, got {brief(n)}") from None
        if not 0 <= n <= MAX_VERTICES:
            raise ValueError(f"n: vertex count {brief(n)} outside [0, {MAX_VERTICES}]")
        try:
            scale = _integer(scale)
        except TypeError:
            raise ValueError(f"scale: expected an integer, got {brief(scale)}") from None
        if scale < 1:
            raise ValueError(f"scale: must be >= 1, got {brief(scale)}")
        if scale > MAX_SCALE:
            raise ValueError(f"scale: must be <= MAX_SCALE = {MAX_SCALE} units per weight unit, got {brief(scale)}")
        if not (_is_real(rebuild_fraction) and 0.0 < rebuild_fraction):  # inf: never rebuild by batch size
            raise ValueError(f"rebuild_fraction: must be a number > 0, got {brief(rebuild_fraction)}")
        if not (_is_real(rebuild_threshold) and 0.0 < rebuild_threshold):  # inf: never rebuild by prediction
            raise ValueError(f"rebuild_threshold: must be a number > 0, got {brief(rebuild_threshold)}")
        if not (_is_real(zombie_limit) and 0.0 <= zombie_limit < math.inf):  # it sizes an int count of zombies
            raise ValueError(f"zombie_limit: must be a finite number >= 0, got {brief(zombie_limit)}")
        if isinstance(seed, (bool, np.bool_)):
            raise ValueError(f"seed: expected an integer, got {seed}")
        try:
            seed = operator.index(seed)
        except TypeError:
            raise ValueError(f"seed: expected an integer, got {brief(seed)}") from None
        if not 0 <= seed < 1 << 64:
            raise ValueError(f"seed: must be in [0, 2**64), got {brief(seed)}")
        self._scale = scale
        self._seed = seed
        self._rebuild_fraction = float(rebuild_fraction)
        self._rebuild_threshold = float(rebuild_threshold)
        self._zombie_limit = float(zombie_limit)
        t = _int_array("tails", tails)
        m = len(t)
        h = _int_array("heads", heads, m)
        for name, a in (("tails", t), ("heads", h)):
            bad = np.flatnonzero((a < 0) | (a >= n))
            if bad.size:
                raise ValueError(f"{name}: vertex {a[bad[0]]} of edge {bad[0]} out of range [0, {n})")
        loops = np.flatnonzero(t == h)
        if loops.size:
            raise ValueError(f"tails/heads: edge {loops[0]} is a self-loop at vertex {t[loops[0]]}")
        w, fixed = self._weights_checked("weights", weights, m)
        ncap = n + _PAIR_RESERVE
        keys = t * ncap + h
        order = np.argsort(keys, kind="stable")
        dup = np.flatnonzero(keys[order][1:] == keys[order][:-1])
        if dup.size:
            i, j = sorted((int(order[dup[0]]), int(order[dup[0] + 1])))
            raise ValueError(f"tails/heads: parallel edges {i} and {j} ({t[i]}->{h[i]})")

        self._n = n
        self._m = m
        self._alive = np.ones(n, bool)
        self._wfloat = w.copy()
        self._load = np.full(m, -1, np.int64)  # paths each edge carried when last deleted (-1: never measured)
        self._mean_load = -1.0
        self._pair_edge = np.full(ncap * ncap, -1, np.int32)
        self._pair_edge[keys] = np.arange(m, dtype=np.int32)
        self._outdeg = np.bincount(t, minlength=n).astype(np.int64)
        self._indeg = np.bincount(h, minlength=n).astype(np.int64)
        finite = np.flatnonzero(fixed >= 0)
        # Reserve (not commit) room for 4 paths per pair; 2-D roadmaps use 1.1-1.6, 7-D ones 2-3 (docs/apsp.md).
        reserve = int(min(m * n + n, _RESERVE_PER_PAIR * n * n)) + n + m + _SLACK
        heap = max(4 * n + _SLACK, len(finite) + _SLACK, int(_HEAP_PER_PAIR * n * n))
        s = _store.allocate(reserve, ncap, max(m, 16), heap, zlog_cap=max(16, _SLACK // 4))
        s.etail[:m] = t
        s.ehead[:m] = h
        s.ew[:m] = fixed
        s.eh[:m] = tie_breaks(self._seed, np.arange(m))
        s.epath[:m] = -1
        self._s = build(s, n, finite, self._max_ext())
        self._s = _store.shrink_heap(self._s, 4 * n + _SLACK)
        self._build_s = time.perf_counter() - t0
        self._last = self._stats(0, int(self._s.st[CREATED]), 0, 0, 0, 0, True, 0.0, self._build_s, 0.0, t0)
        self._s.st[CREATED] = 0

    # ------------------------------------------------------------------ queries

    @property
    def n(self) -> int:
        """Vertex count, removed vertices included (ids are stable)."""
        return self._n

    @property
    def m(self) -> int:
        """Edge count, blocked edges included (ids are stable)."""
        return self._m

    @property
    def scale(self) -> int:
        """Fixed-point units per weight unit."""
        return self._scale

    @property
    def tails(self) -> np.ndarray:
        return _readonly(self._s.etail[: self._m])

    @property
    def heads(self) -> np.ndarray:
        return _readonly(self._s.ehead[: self._m])

    @property
    def alive(self) -> np.ndarray:
        return _readonly(self._alive)

    @property
    def tie_breaks(self) -> np.ndarray:
        """The per-edge tie-break h(e) (int64), for checking the tie resolution independently."""
        return _readonly(self._s.eh[: self._m])

    @property
    def build_s(self) -> float:
        """Seconds the constructor spent (validation and static build)."""
        return self._build_s

    @property
    def last_stats(self) -> UpdateStats:
        """Stats of the last build, update, add_vertex or remove_vertex."""
        return self._last

    def weights(self) -> np.ndarray:
        """Current weights per edge id as given (inf = absent); distances use them rounded to 1/scale."""
        return self._wfloat[: self._m].copy()

    def fixed_weights(self) -> np.ndarray:
        """Current fixed-point weights per edge id (int64, -1 = absent)."""
        return self._s.ew[: self._m].copy()

    def edge_id(self, tail: int, head: int) -> int:
        """Id of the edge tail->head, or -1 when there is none."""
        x = _as_index("tail", tail, self._n)
        y = _as_index("head", head, self._n)
        return int(self._pair_edge[x * int(self._s.st[NCAP]) + y])

    def distance(self, x: int, y: int) -> float:
        x = _as_index("x", x, self._n)
        y = _as_index("y", y, self._n)
        s = self._s
        p = s.pairs[x * int(s.st[NCAP]) + y, SP]
        return float(s.p64[p, W]) / self._scale if p >= 0 else float("inf")

    def next_hop(self, x: int, y: int) -> int:
        """Second vertex of path(x, y); x when x == y; -1 when y is unreachable from x."""
        x = _as_index("x", x, self._n)
        y = _as_index("y", y, self._n)
        s = self._s
        p = s.pairs[x * int(s.st[NCAP]) + y, SP]
        if p < 0:
            return -1
        if x == y:
            return x
        return int(s.p32[s.p32[p, R], X])

    def path(self, x: int, y: int) -> list[int]:
        """Vertex sequence of the unique shortest path; [] when unreachable, [x] when x == y."""
        x = _as_index("x", x, self._n)
        y = _as_index("y", y, self._n)
        return K.path_vertices(self._s, x * int(self._s.st[NCAP]) + y).tolist()

    def path_edges(self, x: int, y: int) -> list[int]:
        """Edge ids along path(x, y)."""
        v = np.asarray(self.path(x, y), np.int64)
        if len(v) < 2:
            return []
        return self._pair_edge[v[:-1] * int(self._s.st[NCAP]) + v[1:]].astype(np.int64).tolist()

    def distances(self) -> np.ndarray:
        """(n, n) float distances, inf where unreachable."""
        d = K.distances_fixed(self._s, self._n)
        out = d / self._scale
        out[d < 0] = np.inf
        return out

    def memory_bytes(self) -> int:
        """Resident bytes of the engine's arrays (the arena counted up to its high-water mark)."""
        extra = (self._pair_edge, self._wfloat, self._load, self._outdeg, self._indeg, self._alive)
        return _store.nbytes(self._s) + sum(a.nbytes for a in extra)

    def counts(self) -> dict[str, int]:
        """Stored paths, historical paths, finite pairs, zombies, arena slots used and reserved."""
        st = self._s.st
        return {
            "stored_paths": int(st[NPATHS]),
            "historical": int(st[NHIST]),
            "finite_pairs": int(st[NSP]),
            "zombies": int(st[NHIST] - st[NSP]),
            "arena_used": int(st[TOP]),
            "arena_reserved": _store.path_capacity(self._s),
        }

    # ------------------------------------------------------------------ updates

    def update(self, edge_ids: Sequence[int] | np.ndarray, new_weights: float | Sequence[float] | np.ndarray) -> UpdateStats:
        """Set the weights of a batch of edges (inf blocks, finite restores or changes), as one cleanup + fixup.

        ``new_weights`` may be a scalar applied to every edge of the batch. Edges whose weight does not change are
        skipped. The update rebuilds the store instead when the batch changes more than ``rebuild_fraction`` of the
        finite edges, or when it is predicted to cost more than a rebuild: deleted paths / 1.25 + the paths the
        new edges carried when last deleted > ``rebuild_threshold`` x stored paths (measured, docs/apsp.md).
        """
        ids = _int_array("edge_ids", edge_ids)
        bad = np.flatnonzero((ids < 0) | (ids >= self._m))
        if bad.size:
            raise ValueError(f"edge_ids: edge id {ids[bad[0]]} out of range [0, {self._m})")
        # one number for the whole batch (checked first: the ndim of a ragged nest raises)
        if ((_is_real(new_weights) or _is_real_array(new_weights)) and np.ndim(new_weights) == 0
                and isinstance(new_weights, SupportsFloat)):  # (every real number and 0-d real array is)
            new_weights = np.full(len(ids), float(new_weights))
        w, fixed = self._weights_checked("new_weights", new_weights, len(ids))
        if len(np.unique(ids)) != len(ids):
            u, c = np.unique(ids, return_counts=True)
            raise ValueError(f"edge_ids: duplicate edge id {u[c > 1][0]}")
        s = self._s
        dead = ~(self._alive[s.etail[ids]] & self._alive[s.ehead[ids]]) & (fixed >= 0)
        if dead.any():
            e = int(ids[np.flatnonzero(dead)[0]])
            raise ValueError(f"new_weights: edge {e} touches a removed vertex and must stay inf")
        return self._apply(ids, w, fixed)

    def add_vertex(
        self,
        out_edges: Iterable[tuple[int, float]] = (),
        in_edges: Iterable[tuple[int, float]] = (),
    ) -> int:
        """Add a vertex with edges to (head, weight) and from (tail, weight); returns its id.

        The new edges get ids m, m+1, ... (out-edges first, then in-edges, in the order given).
        """
        if self._n >= MAX_VERTICES:
            raise ValueError(f"add_vertex: vertex limit {MAX_VERTICES} reached")
        outs = _pairs("out_edges", out_edges)
        ins = _pairs("in_edges", in_edges)
        ends = []
        for name, items in (("out_edges", outs), ("in_edges", ins)):
            for i, item in enumerate(items):
                pair = (isinstance(item, (tuple, list)) and len(item) == 2
                        or isinstance(item, np.ndarray) and item.shape == (2,))
                if not pair:
                    raise ValueError(f"{name}[{i}]: expected a (vertex, weight) pair, got {brief(item)}")
                u = _as_index(f"{name}[{i}]", item[0], self._n)
                if not self._alive[u]:
                    raise ValueError(f"{name}[{i}]: vertex {u} was removed")
                ends.append(u)
            k = len(ends) - len(items)
            if len(set(ends[k:])) != len(items):
                raise ValueError(f"{name}: duplicate vertex (parallel edges)")
        w_out, f_out = self._weights_checked("out_edges weights", _pair_weights(outs), len(outs))
        w_in, f_in = self._weights_checked("in_edges weights", _pair_weights(ins), len(ins))
        w, fixed = np.concatenate([w_out, w_in]), np.concatenate([f_out, f_in])
        v = self._n
        n_new = v + 1
        s = self._s
        ncap = int(s.st[NCAP])
        if n_new > ncap:
            new_ncap = int(ncap * 1.25) + _PAIR_RESERVE
            s = _store.relayout_pairs(s, v, new_ncap)
            pe = np.full((new_ncap, new_ncap), -1, np.int32)
            pe[:v, :v] = self._pair_edge.reshape(ncap, ncap)[:v, :v]
            self._pair_edge = pe.reshape(-1)
            ncap = new_ncap
        k = len(outs) + len(ins)
        m0 = self._m
        tails = np.array([v] * len(outs) + ends[len(outs):], np.int64)
        heads = np.array(ends[: len(outs)] + [v] * len(ins), np.int64)
        s = _store.grow_edges(s, m0 + k)
        s = _store.grow_paths(s, 1)
        ids = np.arange(m0, m0 + k)
        s.etail[ids] = tails
        s.ehead[ids] = heads
        s.ew[ids] = -1
        s.eh[ids] = tie_breaks(self._seed, ids)
        s.epath[ids] = -1
        K.init_trivial(s, v, n_new)
        self._s = s
        self._n = n_new
        self._m = m0 + k
        self._alive = np.append(self._alive, True)
        self._outdeg = np.append(self._outdeg, 0)
        self._indeg = np.append(self._indeg, 0)
        np.add.at(self._outdeg, tails, 1)
        np.add.at(self._indeg, heads, 1)
        self._load = np.append(self._load, np.full(k, -1, np.int64))
        wf = np.full(self._m, np.inf)
        wf[:m0] = self._wfloat[:m0]
        self._wfloat = wf
        self._pair_edge[tails * ncap + heads] = ids
        self._apply(ids, w, fixed)
        return v

    def remove_vertex(self, v: int) -> UpdateStats:
        """Block every edge of v (one batch) and mark v dead; its id and its edges' ids stay reserved."""
        v = _as_index("v", v, self._n)
        if not self._alive[v]:
            raise ValueError(f"v: vertex {v} was already removed")
        s = self._s
        ids = np.flatnonzero((s.etail[: self._m] == v) | (s.ehead[: self._m] == v))
        stats = self._apply(ids, np.full(len(ids), np.inf), np.full(len(ids), -1, np.int64))
        self._alive[v] = False
        return stats

    def rebuild(self) -> UpdateStats:
        """Rebuild the store from the current weights (drops every zombie; the paths do not change)."""
        t0 = time.perf_counter()
        self._rebuild()
        t1 = time.perf_counter()
        return self._finish(0, 0, 0, 0, True, 0.0, t1 - t0, 0.0, t0)

    def purge_zombies(self) -> int:
        """Turn every zombie back into a plain stored path now (e.g. while idle); returns how many there were."""
        zombies = K.find_zombies(self._s)
        self._s.st[ZHEAD] = self._s.st[ZTAIL] = 0
        return self._purge(zombies)

    # ------------------------------------------------------------------ internals

    def _weights_checked(self, name: str, value: object, length: int) -> tuple[np.ndarray, np.ndarray]:
        try:
            w = real_floats(value)
        except (TypeError, ValueError, OverflowError):  # ragged nests, str and bytes mixed, complex, ...
            raise ValueError(f"{name}: expected real numbers, got {brief(value)}") from None
        if w.ndim != 1 or len(w) != length:
            raise ValueError(f"{name}: expected shape ({length},), got {w.shape}")
        bad = np.flatnonzero(np.isnan(w) | (w < 0))
        if bad.size:
            raise ValueError(f"{name}: weight {w[bad[0]]} at position {bad[0]} is not >= 0")
        finite = np.isfinite(w)
        with np.errstate(over="ignore", invalid="ignore"):
            fx = np.where(finite, np.rint(w * self._scale), -1.0)
        big = np.flatnonzero(fx >= MAX_FIXED_WEIGHT)
        if big.size:
            limit = MAX_FIXED_WEIGHT / self._scale
            raise ValueError(f"{name}: weight {w[big[0]]} at position {big[0]} exceeds {limit:g}")
        return w, fx.astype(np.int64)

    def _max_ext(self) -> int:
        if self._n == 0:
            return 2
        return int(self._outdeg.max() + self._indeg.max() + 2)

    def _apply(self, ids: np.ndarray, w: np.ndarray, fixed: np.ndarray) -> UpdateStats:
        t0 = time.perf_counter()
        s = self._s
        s.st[CREATED] = 0
        changed = fixed != s.ew[ids]
        self._wfloat[ids] = w
        ids = ids[changed]
        fixed = fixed[changed]
        k = len(ids)
        if k == 0:
            return self._finish(0, 0, 0, 0, False, 0.0, 0.0, 0.0, t0)
        stored = int(s.st[NPATHS])
        finite_edges = max(1, int(np.count_nonzero(s.ew[: self._m] >= 0)))
        was_finite = s.ew[ids] >= 0
        starts = s.epath[ids[was_finite]].astype(np.int32)
        s.ew[ids] = fixed
        s.epath[ids] = -1
        if k > self._rebuild_fraction * finite_edges:
            self._rebuild()
            return self._finish(k, 0, 0, 0, True, 0.0, time.perf_counter() - t0, 0.0, t0)
        affected, ndel, _, per_start = K.cleanup(s, starts)
        self._load[ids[was_finite]] = per_start
        new_edges = ids[fixed >= 0]
        inserted = self._predicted_load(new_edges)
        predicted = int(ndel) + inserted
        t1 = time.perf_counter()
        # Deleted paths are cheaper than inserted ones (a block re-creates only part of what it deleted).
        if ndel / _DELETE_DISCOUNT + inserted > self._rebuild_threshold * stored:
            self._rebuild()
            return self._finish(k, int(ndel), len(affected), predicted, True, t1 - t0, time.perf_counter() - t1, 0.0, t0)
        s = _store.grow_paths(s, len(new_edges))
        s = _store.grow_heap(s, len(new_edges) + len(affected))
        K.insert_edges(s, new_edges)
        K.seed_pairs(s, affected)
        s = settle(s, self._max_ext())
        self._s = s
        t2 = time.perf_counter()
        purged = 0
        excess = int(s.st[NHIST] - s.st[NSP]) - int(self._zombie_limit * self._n**2)
        if excess > 0:
            purged = self._purge(K.oldest_zombies(s, excess))
        t3 = time.perf_counter()
        return self._finish(k, int(ndel), len(affected), predicted, False, t1 - t0, t2 - t1, t3 - t2, t0, purged)

    def _predicted_load(self, edges: np.ndarray) -> int:
        """Paths the (re)inserted edges are expected to carry: what each carried when last deleted, else the mean
        load of an edge (stored paths x mean hops / finite edges)."""
        if len(edges) == 0:
            return 0
        load = self._load[edges]
        unknown = load < 0
        if unknown.any():
            if self._mean_load < 0:
                self._mean_load = self._estimate_mean_load()
            load = np.where(unknown, self._mean_load, load)
        return int(load.sum())

    def _estimate_mean_load(self) -> float:
        s = self._s
        n = self._n
        finite = max(1, int(np.count_nonzero(s.ew[: self._m] >= 0)))
        if n < 2:
            return 0.0
        rng = np.random.default_rng(self._seed)
        ncap = int(s.st[NCAP])
        hops = [len(K.path_vertices(s, int(x) * ncap + int(y))) - 1 for x, y in rng.integers(0, n, (64, 2))]
        reach = [h for h in hops if h > 0]
        mean_hops = float(np.mean(reach)) if reach else 1.0
        return float(s.st[NPATHS]) * mean_hops / finite

    def _purge(self, zombies: np.ndarray) -> int:
        """Demote ``zombies``: each stays stored while its l and r are historical (it is still locally historical),
        and every path built on one is deleted with its own extensions. No shortest path contains a zombie, so no
        fixup follows."""
        if len(zombies) == 0:
            return 0
        affected, _, nz, _ = K.cleanup(self._s, K.extensions_of(self._s, zombies))
        assert len(affected) == 0, "a purge never deletes a shortest path"
        return int(nz) + int(K.demote(self._s, zombies))

    def _rebuild(self) -> None:
        s = self._s
        finite = np.flatnonzero(s.ew[: self._m] >= 0)
        self._s = _store.shrink_heap(build(s, self._n, finite, self._max_ext()), 4 * self._n + _SLACK)
        self._mean_load = -1.0

    def _finish(
        self,
        k: int,
        ndel: int,
        naff: int,
        predicted: int,
        rebuilt: bool,
        c_s: float,
        f_s: float,
        p_s: float,
        t0: float,
        purged: int = 0,
    ) -> UpdateStats:
        created = int(self._s.st[CREATED])
        self._s.st[CREATED] = 0
        self._last = self._stats(k, created, ndel, naff, predicted, purged, rebuilt, c_s, f_s, p_s, t0)
        return self._last

    def _stats(
        self,
        k: int,
        created: int,
        ndel: int,
        naff: int,
        predicted: int,
        purged: int,
        rebuilt: bool,
        c_s: float,
        f_s: float,
        p_s: float,
        t0: float,
    ) -> UpdateStats:
        st = self._s.st
        npaths = int(st[NPATHS])
        return UpdateStats(
            edges_changed=k,
            paths_created=created,
            paths_deleted=ndel,
            affected_pairs=naff,
            predicted_paths=predicted,
            stored_paths=npaths,
            paths_per_pair=npaths / max(1, self._n) ** 2,
            zombies=int(st[NHIST] - st[NSP]),
            zombies_purged=purged,
            rebuilt=rebuilt,
            cleanup_s=c_s,
            fixup_s=f_s,
            purge_s=p_s,
            total_s=time.perf_counter() - t0,
        )


def _pairs(name: str, value: object) -> list:
    if isinstance(value, (str, bytes)):  # iterable, but of characters, not pairs ("" would be no edges)
        raise ValueError(f"{name}: expected an iterable of (vertex, weight) pairs, got {brief(value)}")
    if not isinstance(value, Iterable):
        raise ValueError(f"{name}: expected an iterable of (vertex, weight) pairs, got {brief(value)}")
    try:
        return list(value)
    except TypeError:  # a 0-d array
        raise ValueError(f"{name}: expected an iterable of (vertex, weight) pairs, got {brief(value)}") from None


def _pair_weights(pairs: list) -> np.ndarray:
    """The weights of checked pairs as a 1-D object array (``np.array`` of the list would broadcast nested ones)."""
    out = np.empty(len(pairs), object)
    for i, item in enumerate(pairs):
        out[i] = item[1]
    return out


def _is_real_array(x: object) -> bool:
    return isinstance(x, np.ndarray) and x.dtype.kind in "iuf"


def _integer(x: object) -> int:
    """``operator.index`` without bools (True is not vertex 1); TypeError otherwise."""
    if isinstance(x, (bool, np.bool_)):
        raise TypeError("a bool is not an integer")
    if not isinstance(x, SupportsIndex):
        raise TypeError(f"{type(x).__name__!r} object cannot be interpreted as an integer")
    return operator.index(x)


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.setflags(write=False)
    return v
