"""Single-pair Dijkstra against scipy's on random digraphs with blocked edges."""

import numpy as np
from hypothesis import given, settings, strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from chekhov_app.planner.search import CSRGraph, SinglePair


def _random_graph(rng, n, m):
    pairs = set()
    while len(pairs) < m:
        a, b = rng.integers(0, n, 2)
        if a != b:
            pairs.add((int(a), int(b)))
    edges = np.array(sorted(pairs), np.int64)
    w = rng.uniform(0.1, 3.0, len(edges))
    w[rng.random(len(edges)) < 0.2] = np.inf
    return edges, w


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 40))
def test_cost_and_path_match_scipy(seed, n):
    rng = np.random.default_rng(seed)
    edges, w = _random_graph(rng, n, min(n * (n - 1), 3 * n))
    finite = np.isfinite(w)
    ref = dijkstra(csr_matrix((w[finite], (edges[finite, 0], edges[finite, 1])), shape=(n, n)), directed=True)
    sp = SinglePair(CSRGraph.from_edges(n, edges))
    for _ in range(5):
        s, t = (int(x) for x in rng.integers(0, n, 2))
        cost, path = sp.search(w, edges[:, 0], s, t)
        assert cost == ref[s, t] or abs(cost - ref[s, t]) < 1e-9
        if np.isfinite(cost):
            assert sum(w[e] for e in path) == cost or abs(sum(w[e] for e in path) - cost) < 1e-9
            v = s
            for e in path:
                assert edges[e, 0] == v
                v = edges[e, 1]
            assert v == t
        else:
            assert path == []
