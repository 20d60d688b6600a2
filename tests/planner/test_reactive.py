"""ReactiveGraph: blocking counts, deferred and immediate restores, vertex changes, all against scipy."""

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from chekhov_app.planner import ReactiveGraph


def _oracle(n, edges, w):
    f = np.isfinite(w)
    return dijkstra(csr_matrix((w[f], (edges[f, 0], edges[f, 1])), shape=(n, n)), directed=True)


def _graph(seed=0, n=30):
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    edges = []
    for i in range(n):
        for j in np.argsort(d[i])[1:5]:
            edges += [(i, int(j)), (int(j), i)]
    edges = np.array(sorted(set(edges)), np.int64)
    w = d[edges[:, 0], edges[:, 1]]
    return rng, n, edges, w


@pytest.mark.parametrize("table", ["apsp", "dense", "switch"])
@pytest.mark.parametrize("defer", [False, True])
def test_random_obstacle_sequences_stay_exact(defer, table):
    """Every lookup table: the dynamic APSP only, the dense recompute only, and the default switch between them."""
    rng, n, edges, w = _graph(1)
    g = ReactiveGraph(n, edges, w, dense_fraction={"apsp": np.inf, "dense": 0.0, "switch": 0.05}[table])
    sets = {k: np.zeros(0, np.int64) for k in range(3)}
    used = set()
    for step in range(60):
        k = int(rng.integers(3))
        now = np.unique(rng.choice(len(edges), int(rng.integers(0, 25)), replace=False))
        before = sets[k]
        delta = g.change(np.setdiff1d(now, before), np.setdiff1d(before, now))
        sets[k] = now
        union = np.unique(np.concatenate(list(sets.values())))
        assert np.array_equal(g.blocked(), union)
        expect_w = w.copy()
        expect_w[union] = np.inf
        assert np.array_equal(g.weights(), expect_w)
        assert set(delta.blocked) <= set(union) and not set(delta.freed) & set(union)
        ref = _oracle(n, edges, expect_w)
        s, t = (int(x) for x in rng.integers(0, n, 2))
        cost, path = g.shortest(s, t)  # single-pair while pending, APSP otherwise
        assert cost == pytest.approx(ref[s, t], abs=1e-5) or cost == ref[s, t]
        if np.isfinite(cost):
            assert sum(expect_w[e] for e in path) == pytest.approx(cost, abs=1e-5)
        if not defer or step % 7 == 0:
            g.restore()
            assert not g.pending
            D = g.distances()
            np.testing.assert_allclose(D, ref, atol=1e-5)
            cost, path = g.shortest(s, t)  # the table's lookup
            assert cost == pytest.approx(ref[s, t], abs=1e-5) or cost == ref[s, t]
            if np.isfinite(cost):
                assert sum(expect_w[e] for e in path) == pytest.approx(cost, abs=1e-5)
                assert (not path and s == t) or (edges[path[0], 0] == s and edges[path[-1], 1] == t)
            used.add(g.dense)
    assert used == {"apsp": {False}, "dense": {True}, "switch": {False, True}}[table]


@pytest.mark.parametrize("dense_fraction", [np.inf, 0.0])
def test_vertex_add_and_remove(dense_fraction):
    """A vertex change is pending until the next restore takes it into the answering table (APSP or dense)."""
    rng, n, edges, w = _graph(2, 20)
    g = ReactiveGraph(n, edges, w, dense_fraction=dense_fraction)
    g.change(np.array([0, 1]), np.zeros(0, np.int64))
    v, ids = g.add_vertex([(3, 0.5, 0), (4, 0.2, 1)], [(3, 0.5, 0), (4, 0.2, 1)])
    assert v == n and len(ids) == 4 and g.pending
    with pytest.raises(ValueError, match="parallel edges"):
        g.add_vertex([(3, 0.5, 0), (3, 0.4, 0)], [])
    with pytest.raises(ValueError, match="not in the graph"):
        g.add_vertex([(n + 5, 0.5, 0)], [])
    cur = np.array(g.weights())
    assert np.isinf(cur[ids[1]]) and cur[ids[0]] == 0.5
    np.testing.assert_allclose(g.distances(), _oracle(n + 1, g.edges, cur), atol=1e-5)
    g.remove_vertex(3)
    cur = np.array(g.weights())
    assert np.all(np.isinf(cur[(g.edges[:, 0] == 3) | (g.edges[:, 1] == 3)]))
    D = g.distances()
    ref = _oracle(n + 1, g.edges, cur)
    alive = np.flatnonzero(g.alive)
    np.testing.assert_allclose(D[np.ix_(alive, alive)], ref[np.ix_(alive, alive)], atol=1e-5)


def test_a_restore_on_a_snapshot_keeps_later_changes_pending_and_stays_exact():
    """begin/run/finish with events in between (what the background restorer does, here in one thread so every
    interleaving is chosen): edges changed after the snapshot stay pending, and the final table is exact."""
    rng, n, edges, w = _graph(2)
    g = ReactiveGraph(n, edges, w)
    sets = {k: np.zeros(0, np.int64) for k in range(3)}

    def event():
        k = int(rng.integers(3))
        now = np.unique(rng.choice(len(edges), int(rng.integers(0, 25)), replace=False))
        g.change(np.setdiff1d(now, sets[k]), np.setdiff1d(sets[k], now))
        sets[k] = now

    for step in range(40):
        event()
        job = g.begin_restore()
        assert job is not None and g.begin_restore() is None  # one restore holds the APSP at a time
        later = [event() for _ in range(int(rng.integers(0, 3)))]
        g.run_restore(job)
        g.finish_restore(job)
        cur = np.asarray(g.weights())
        if not later:
            assert not g.pending
        if not g.pending:  # queries read the table only when nothing is pending
            np.testing.assert_allclose(g.distances(), _oracle(n, edges, cur), atol=1e-5)
        s, t = (int(x) for x in rng.integers(0, n, 2))
        c, path = g.best_between([(s, 0.0)], [(t, 0.0)])[::3]
        ref = _oracle(n, edges, cur)[s, t]
        assert c == pytest.approx(ref, abs=1e-5) if np.isfinite(ref) else not np.isfinite(c)
    g.restore()
    np.testing.assert_allclose(g.distances(), _oracle(n, edges, np.asarray(g.weights())), atol=1e-5)


def test_best_between_many_ends_equals_the_best_pair():
    rng, n, edges, w = _graph(3)
    g = ReactiveGraph(n, edges, w)
    g.change(rng.choice(len(edges), 30, replace=False), np.zeros(0, np.int64))
    D = _oracle(n, edges, np.asarray(g.weights()))
    for _ in range(20):
        S = [(int(v), float(rng.uniform(0, 0.3))) for v in rng.choice(n, 4, replace=False)]
        G = [(int(v), float(rng.uniform(0, 0.3))) for v in rng.choice(n, 4, replace=False)]
        ref = min(ws + wg + (0.0 if a == b else D[a, b]) for a, ws in S for b, wg in G)
        assert g.pending
        c, a, b, path = g.best_between(S, G)  # pending: one multi-source search
        assert c == pytest.approx(ref, abs=1e-9) if np.isfinite(ref) else not np.isfinite(c)
        if np.isfinite(c):
            wts = np.asarray(g.weights())
            assert (path == [] and a == b) or (edges[path[0], 0] == a and edges[path[-1], 1] == b)
            assert dict(S)[a] + dict(G)[b] + sum(wts[e] for e in path) == pytest.approx(c, abs=1e-9)
    g.restore()
    S, G = [(0, 0.1), (1, 0.0)], [(n - 1, 0.0), (n - 2, 0.2)]
    ref = min(ws + wg + D[a, b] for a, ws in S for b, wg in G)
    assert g.best_between(S, G)[0] == pytest.approx(ref, abs=1e-5)  # restored: the table's answer
