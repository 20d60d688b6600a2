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


def _check_path(path, edges, w, s, t, cost):
    v = s
    for e in path:
        assert edges[e, 0] == v
        v = edges[e, 1]
    assert v == t
    assert sum(w[e] for e in path) == cost or abs(sum(w[e] for e in path) - cost) < 1e-9


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 60), st.booleans())
def test_goal_directed_equals_dijkstra_and_scipy_when_weights_only_rise(seed, n, integer):
    """A* with the obstacle-free heuristic on base weights raised to inf at random (as obstacles do): same cost
    as the plain Dijkstra and scipy, and a valid shortest path. Integer weights make many ties."""
    rng = np.random.default_rng(seed)
    edges, base = _random_graph(rng, n, min(n * (n - 1), 4 * n))
    if integer:
        base = np.where(np.isfinite(base), np.ceil(base), np.inf)
    sp = SinglePair(CSRGraph.from_edges(n, edges), base)
    for _ in range(4):
        w = base.copy()
        w[rng.random(len(w)) < rng.uniform(0, 0.5)] = np.inf
        finite = np.isfinite(w)
        ref = dijkstra(csr_matrix((w[finite], (edges[finite, 0], edges[finite, 1])), shape=(n, n)), directed=True)
        for _ in range(5):
            s, t = (int(x) for x in rng.integers(0, n, 2))
            c_plain, p_plain = sp.search(w, edges[:, 0], s, t)
            c_astar, p_astar = sp.search(w, edges[:, 0], s, t, goal_directed=True)
            assert c_astar == c_plain or (np.isinf(c_astar) and np.isinf(c_plain))
            assert c_astar == ref[s, t] or abs(c_astar - ref[s, t]) < 1e-9
            if np.isfinite(c_astar):
                _check_path(p_astar, edges, w, s, t, c_astar)
            else:
                assert p_astar == []


def test_copies_share_the_graph_but_not_the_buffers():
    import copy

    rng = np.random.default_rng(0)
    edges, base = _random_graph(rng, 30, 90)
    sp = SinglePair(CSRGraph.from_edges(30, edges), base)
    sp.search(base, edges[:, 0], 0, 5, goal_directed=True)
    other = copy.deepcopy(sp)
    assert other.graph is sp.graph and other._dist is not sp._dist
    for t in range(30):
        assert other.search(base, edges[:, 0], 0, t, goal_directed=True) == sp.search(base, edges[:, 0], 0, t)


def test_bad_arguments_are_named():
    import pytest

    g = CSRGraph.from_edges(3, np.array([[0, 1], [1, 2]]))
    with pytest.raises(ValueError, match="source/target"):
        SinglePair(g).search(np.ones(2), np.array([0, 1]), 0, 3)
    with pytest.raises(ValueError, match="goal_directed"):
        SinglePair(g).search(np.ones(2), np.array([0, 1]), 0, 2, goal_directed=True)
    with pytest.raises(ValueError, match="base_weights"):
        SinglePair(g, np.ones(3))
    with pytest.raises(ValueError, match="edges"):
        CSRGraph.from_edges(2, np.array([[0, 2]]))
