"""ReactiveGraph with the DI store behind the dense table: vertex changes that wait for nothing, the DI store's
catch-up on its own worker, and random interleavings from two threads, all against scipy."""

import copy
import threading
import time

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from chekhov_app.planner import ReactiveGraph


def _oracle(n, edges, w):
    f = np.isfinite(w)
    return dijkstra(csr_matrix((w[f], (edges[f, 0], edges[f, 1])), shape=(n, n)), directed=True)


def _graph(seed, n=30):
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    edges = sorted({e for i in range(n) for j in np.argsort(d[i])[1:5] for e in ((i, int(j)), (int(j), i))})
    edges = np.array(edges, np.int64)
    return rng, pts, edges, d[edges[:, 0], edges[:, 1]]


def _returns(fn, *args, timeout=30.0):
    """Run fn on a thread and say whether it returned within ``timeout`` (a generous bound: what is asserted is
    that it does not wait on a lock held elsewhere, not how fast it is)."""
    out: list = []
    t = threading.Thread(target=lambda: out.append(fn(*args)), daemon=True)
    t.start()
    t.join(timeout)
    return not t.is_alive(), (out[0] if out else None)


def _wait_dynamic(g, timeout=30.0):
    t_end = time.monotonic() + timeout
    while g.dynamic_busy and time.monotonic() < t_end:
        time.sleep(0.002)
    assert not g.dynamic_busy


def _links(rng, pts, alive, q, k=3):
    near = [int(v) for v in np.argsort(np.linalg.norm(pts - q, axis=1)) if alive[v]][:k]
    return [(u, float(np.linalg.norm(pts[u] - q)), 0) for u in near]


def test_vertex_changes_after_a_large_batch_never_wait_for_the_dynamic_store():
    """A large batch goes to the dense table and the DI store is left behind. A vertex add and remove then return
    without touching it, even while its sync holds it (the lock is held here to stand for a long rebuild); the
    restore that takes the vertex in runs on the dense table, the DI store catches up on its own worker, and the
    next small batch hands lookups back to it. Every answer on the way equals scipy."""
    rng, pts, edges, w = _graph(5)
    n = len(pts)
    g = ReactiveGraph(n, edges, w, dense_fraction=0.1)  # 14.8 of the 148 edges: a vertex's 6-8 are a small batch
    big = rng.choice(len(edges), len(edges) // 4, replace=False)
    g.change(big, np.zeros(0, np.int64))
    g.restore()
    assert g.dense and g.di_synced_on is None
    di_n, di_w = g.apsp.n, g.apsp.weights()

    g._di_lock.acquire()  # as if the DI store's sync were running now, for as long as it likes
    try:
        q = rng.random(2)
        done, (v, ids) = _returns(g.add_vertex, _links(rng, pts, g.alive, q), _links(rng, pts, g.alive, q))
        assert done and v == n and g.pending
        pts = np.vstack([pts, q])
        assert g.apsp.n == di_n and np.array_equal(g.apsp.weights(), di_w)  # the DI store was not touched
        cur = np.asarray(g.weights())
        ref = _oracle(g.n, g.edges, cur)
        for s, t in [(v, 0), (3, v), (1, 2)]:  # pending: single-pair searches
            done, (c, _) = _returns(g.shortest, s, t)
            assert done and c == pytest.approx(ref[s, t], abs=1e-9)
        done, _ = _returns(g.restore)  # the vertex goes into the dense table; the sync cannot start (lock held)
        assert done and g.dense and not g.pending and g.dynamic_busy  # the sync is scheduled, to this snapshot
        assert np.array_equal(g.distances(), ref)  # the dense table is exact: equal to scipy, not just close
        ref_sync = ref
        assert g.apsp.n == di_n
        done, cp = _returns(copy.deepcopy, g)  # a checkpoint does not wait for the sync either
        assert done and cp.apsp is None and np.array_equal(cp.distances(), ref)
        done, _ = _returns(g.remove_vertex, 4)
        assert done and g.pending and g.apsp.n == di_n
    finally:
        g._di_lock.release()

    g.restore()  # a small batch (vertex 4's edges): repaired in the dense table (the sync is already scheduled)
    cur = np.asarray(g.weights())
    ref = _oracle(g.n, g.edges, cur)
    alive = np.flatnonzero(g.alive)
    assert g.dense and np.array_equal(g.distances()[np.ix_(alive, alive)], ref[np.ix_(alive, alive)])
    _wait_dynamic(g)
    assert g.di_synced_on == "chekhov-di-sync"  # caught up on the worker, not on this thread
    assert g.apsp.n == n + 1 and g.apsp.alive[4]  # at the snapshot it was given, before the removal
    np.testing.assert_allclose(g.apsp.distances(), ref_sync, atol=1e-5)
    e = int(np.flatnonzero(np.isfinite(cur))[0])
    g.change(np.array([e]), np.zeros(0, np.int64))
    g.restore()  # small, and the DI store is only 9 edges behind (the removal, this one): it takes them and answers
    assert not g.dense and not g.apsp.alive[4]
    cur = np.asarray(g.weights())
    ref = _oracle(g.n, g.edges, cur)
    np.testing.assert_allclose(g.distances()[np.ix_(alive, alive)], ref[np.ix_(alive, alive)], atol=1e-5)
    cp.restore()  # the copy without a DI store rebuilds one when it wants it
    cp.sync_dynamic()
    assert not cp.dense and cp.apsp is not None


@pytest.mark.parametrize("seed", [0, 1])
def test_random_interleavings_from_two_threads_stay_exact(seed):
    """One thread sends obstacle batches (small and large), vertex adds and removes, copies and queries, under the
    caller's lock; a second restores in the background as the World does (begin / finish under the lock, run
    without it); the DI store syncs on a third. Every query equals scipy on the weights of its moment, and at the
    end both tables equal it on the final weights."""
    rng, pts, edges, w = _graph(10 + seed)
    n0 = len(pts)
    g = ReactiveGraph(n0, edges, w, dense_fraction=0.05, di_quiet_s=0.0 if seed == 0 else 0.002)
    lock = threading.Lock()
    stop = threading.Event()
    errors: list[BaseException] = []
    sets = {k: np.zeros(0, np.int64) for k in range(3)}
    base = list(w)
    dead: set[int] = set()
    seen = set()

    def restorer():
        try:
            while not stop.is_set():
                with lock:
                    job = g.begin_restore()
                if job is None:
                    time.sleep(0.0005)
                    continue
                g.run_restore(job)
                with lock:
                    g.finish_restore(job)
        except BaseException as err:  # reported by the main thread
            errors.append(err)

    worker = threading.Thread(target=restorer, daemon=True)
    worker.start()
    try:
        for step in range(160):
            with lock:
                r = rng.random()
                m = len(g.edges)
                if r < 0.1 and g.n < n0 + 12:
                    q = rng.random(2)
                    links = _links(rng, pts, g.alive, q)
                    ins = [(u, wt, int(rng.random() < 0.2)) for u, wt, _ in links]
                    g.add_vertex(links, ins)
                    base += [wt for _, wt, _ in links] + [wt for _, wt, _ in ins]
                    perm = [c for _, _, c in links] + [c for _, _, c in ins]
                    if any(perm):  # a new edge blocked "now" by a fourth obstacle that never moves
                        sets.setdefault(3, np.zeros(0, np.int64))
                        sets[3] = np.union1d(sets[3], m + np.flatnonzero(perm))
                    pts = np.vstack([pts, q])
                elif r < 0.15:
                    cand = [v for v in np.flatnonzero(g.alive) if v >= 3]
                    v = int(rng.choice(cand))
                    g.remove_vertex(v)
                    dead.add(v)
                else:
                    k = int(rng.integers(3))
                    size = int(rng.choice([2, 5, len(edges) // 5]))  # below and past 5 % of the edges
                    now = np.unique(rng.choice(m, size, replace=False))
                    g.change(np.setdiff1d(now, sets[k]), np.setdiff1d(sets[k], now))
                    sets[k] = now
                expect = np.array(base)
                expect[np.unique(np.concatenate(list(sets.values())))] = np.inf
                touch = np.isin(g.edges[:, 0], list(dead)) | np.isin(g.edges[:, 1], list(dead))
                expect[touch] = np.inf
                assert np.array_equal(np.asarray(g.weights()), expect)
                ref = _oracle(g.n, g.edges, expect)
                alive = np.flatnonzero(g.alive)
                for _ in range(3):
                    s, t = (int(x) for x in rng.choice(alive, 2))
                    c, path = g.shortest(s, t)
                    assert c == pytest.approx(ref[s, t], abs=1e-5) if np.isfinite(ref[s, t]) else c == np.inf
                    if path:
                        assert sum(expect[e] for e in path) == pytest.approx(c, abs=1e-5)
                        assert g.edges[path[0], 0] == s and g.edges[path[-1], 1] == t
                    c2 = g.best_between([(s, 0.0)], [(t, 0.0)])[0]
                    assert c2 == pytest.approx(ref[s, t], abs=1e-5) if np.isfinite(ref[s, t]) else c2 == np.inf
                seen.add((g.dense, g.pending))
                if step % 40 == 39:  # a checkpoint, possibly mid-sync, stays exact on its own
                    cp = copy.deepcopy(g)
                    D = cp.distances()
                    np.testing.assert_allclose(D[np.ix_(alive, alive)], ref[np.ix_(alive, alive)], atol=1e-5)
            if rng.random() < 0.5:
                time.sleep(0.001)  # let the restorer in
            assert not errors, errors
    finally:
        stop.set()
        worker.join(30)
    assert not errors, errors
    with lock:
        g.restore()
        ref = _oracle(g.n, g.edges, np.asarray(g.weights()))
        alive = np.flatnonzero(g.alive)
        D = g.distances()[np.ix_(alive, alive)]
        np.testing.assert_allclose(D, ref[np.ix_(alive, alive)], atol=1e-5)
        g.sync_dynamic()  # the one call that waits for the DI store: afterwards it answers, equal to scipy
        assert not g.dense and not g.dynamic_busy
        np.testing.assert_allclose(g.distances()[np.ix_(alive, alive)], ref[np.ix_(alive, alive)], atol=1e-5)
    assert {d for d, _ in seen} == {False, True}  # both tables answered during the run
    assert g.di_synced_on is not None
