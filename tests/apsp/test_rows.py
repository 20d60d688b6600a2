"""Row repair of the dense all-pairs table: equal to a fresh build (distances bit for bit, predecessor edges too when
no two paths tie), and to scipy, after random sequences of rises, falls, blocks and restores."""

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from chekhov_app.apsp import rows as R


def _graph(seed, n=40, k=4, zero=False):
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    e = {(i, int(j)) for i in range(n) for j in np.argsort(d[i])[1:k + 1]}
    e |= {(b, a) for a, b in e if rng.random() < 0.8}  # mostly both directions, some one-way
    edges = np.array(sorted(e), np.int64)
    w = d[edges[:, 0], edges[:, 1]] * rng.uniform(0.5, 1.5, len(edges))
    if zero:
        w[rng.random(len(w)) < 0.1] = 0.0
    return rng, n, edges, w


def _fresh(g, n, w):
    D = np.empty((n, n))
    P = np.empty((n, n), np.int32)
    R.fresh(g, w, D, P)
    return D, P


def _path_sums(D, P, tails, w):
    """For every reachable pair, the left-to-right float sum along the predecessor edges equals D."""
    n = D.shape[0]
    for s in range(n):
        for t in range(n):
            if not np.isfinite(D[s, t]):
                assert P[s, t] == -1
                continue
            edges = []
            v = t
            while v != s:
                e = int(P[s, v])
                assert e >= 0 and len(edges) <= n
                edges.append(e)
                v = int(tails[e])
            total = 0.0
            for e in reversed(edges):
                total += w[e]
            assert total == D[s, t]


@pytest.mark.parametrize("full_fraction, fresh_fraction, fall_fraction", [
    (np.inf, np.inf, np.inf), (0.0, np.inf, np.inf), (R.FULL_FRACTION, 0.0, 0.0),
    (R.FULL_FRACTION, R.FRESH_FRACTION, R.FALL_FRESH_FRACTION)])
def test_random_batches_equal_a_fresh_build(full_fraction, fresh_fraction, fall_fraction):
    """Pure repair, every affected row recomputed, every batch recomputed, and the shipped switch points."""
    rng, n, edges, base = _graph(3)
    tails, heads = edges[:, 0].copy(), edges[:, 1].copy()
    g = R.CSR.of(n, tails, heads)
    w = base.copy()
    D, P = _fresh(g, n, w)
    changed_rows = []
    for step in range(80):
        new = w.copy()
        kind = step % 4
        ids = rng.choice(len(edges), int(rng.integers(1, 40 if step % 9 else len(edges))), replace=False)
        if kind == 0:
            new[ids] = np.inf  # an obstacle appears
        elif kind == 1:
            new[ids] = base[ids]  # and goes
        elif kind == 2:
            new[ids] = base[ids] * rng.uniform(0.3, 3.0, len(ids))  # any change, rises and falls in one batch
        else:
            new[ids] = np.where(rng.random(len(ids)) < 0.5, np.inf, base[ids])
        changed_rows.append(R.repair(g, tails, heads, w, new, ids, D, P, full_fraction, fresh_fraction, fall_fraction))
        assert np.array_equal(w, new)
        F, Q = _fresh(g, n, w)
        assert np.array_equal(D, F), step
        assert np.array_equal(P, Q), step  # random real weights: no two paths tie
        f = np.isfinite(w)
        ref = dijkstra(csr_matrix((w[f], (tails[f], heads[f])), shape=(n, n)))
        assert np.array_equal(D, ref), step
    assert 0 < min(changed_rows) and max(changed_rows) == n  # small batches leave rows alone, large ones reach all
    _path_sums(D, P, tails, w)


def test_zero_weights_and_ties_keep_exact_distances():
    """Zero-weight edges make ties: the distances still equal a fresh build bit for bit and every predecessor
    path sums to its distance (the tie may resolve to another path of the same sum)."""
    rng, n, edges, base = _graph(5, zero=True)
    tails, heads = edges[:, 0].copy(), edges[:, 1].copy()
    g = R.CSR.of(n, tails, heads)
    w = base.copy()
    D, P = _fresh(g, n, w)
    for step in range(40):
        new = w.copy()
        ids = rng.choice(len(edges), int(rng.integers(1, 30)), replace=False)
        new[ids] = np.where(rng.random(len(ids)) < 0.5, np.inf, base[ids])
        R.repair(g, tails, heads, w, new, ids, D, P)
        assert np.array_equal(D, _fresh(g, n, w)[0]), step
    _path_sums(D, P, tails, w)


def test_no_change_and_no_new_compilation():
    """A batch that changes nothing touches no row; real calls use the warmed-up signatures only."""
    rng, n, edges, base = _graph(7)
    tails, heads = edges[:, 0].copy(), edges[:, 1].copy()
    g = R.CSR.of(n, tails, heads)
    w = base.copy()
    D, P = _fresh(g, n, w)
    before = D.copy()
    assert R.repair(g, tails, heads, w, base.copy(), np.arange(5), D, P) == 0
    assert np.array_equal(D, before)
    new = w.copy()
    new[:3] = np.inf
    R.repair(g, tails, heads, w, new, np.arange(3), D, P)
    R.repair(g, tails, heads, w, base.copy(), np.arange(len(base)), D, P)
    for kernel in (R._repair_rows, R._fresh_rows):
        assert len(kernel.signatures) == 1, kernel.py_func.__name__
