"""The static uniform-paths build: distances, the exact set of locally shortest paths, and reuse by rebuild."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from chekhov_app.apsp import DynamicAPSP

from ._invariants import check_invariants
from ._oracles import engine_oracle_distances, lexicographic_paths


def _graph(seed: int, n: int, density: float, zero_share: float):
    rng = np.random.default_rng(seed)
    pairs = np.flatnonzero(rng.random(n * n) < density)
    t, h = pairs // n, pairs % n
    keep = t != h
    t, h = t[keep], h[keep]
    w = rng.integers(1, 4, len(t)).astype(float)
    w[rng.random(len(t)) < zero_share] = 0.0
    w[rng.random(len(t)) < 0.1] = np.inf
    return t, h, w


def _count_locally_shortest(g: DynamicAPSP) -> int:
    """Paths whose l and r are shortest paths, counted from the lexicographic oracle's shortest paths alone."""
    sp = lexicographic_paths(g)
    fixed = g.fixed_weights()
    count = g.n  # the trivial paths
    for e in range(g.m):
        if fixed[e] < 0:
            continue
        b, y = int(g.tails[e]), int(g.heads[e])
        for x in range(g.n):
            left = sp.get((x, b))
            if left is None or y in left:
                continue
            candidate = left + [y]
            if sp.get((candidate[1], y)) == candidate[1:]:
                count += 1
    return count


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 40),
    density=st.sampled_from([0.03, 0.1, 0.3, 0.7]),
    zero_share=st.sampled_from([0.0, 0.3, 1.0]),
)
def test_build_stores_exactly_the_locally_shortest_paths(seed, n, density, zero_share):
    t, h, w = _graph(seed, n, density, zero_share)
    g = DynamicAPSP(n, t, h, w)
    np.testing.assert_array_equal(g.distances(), engine_oracle_distances(g))
    check_invariants(g)
    counts = g.counts()
    assert counts["zombies"] == 0 and counts["historical"] == counts["finite_pairs"]
    assert counts["stored_paths"] == _count_locally_shortest(g)
    assert g.last_stats.rebuilt and g.last_stats.paths_created == counts["stored_paths"]


def test_rebuild_reuses_the_arena_and_matches_a_fresh_build():
    t, h, w = _graph(11, 35, 0.15, 0.2)
    g = DynamicAPSP(35, t, h, w, rebuild_fraction=1e9, rebuild_threshold=1e9, zombie_limit=1e9)
    rng = np.random.default_rng(0)
    for _ in range(20):
        ids = rng.choice(len(t), 5, replace=False)
        g.update(ids, np.inf)
        g.update(ids, rng.integers(0, 4, 5).astype(float))
    reserved = g.counts()["arena_reserved"]
    stats = g.rebuild()
    assert stats.rebuilt and stats.zombies == 0 and g.counts()["arena_reserved"] == reserved
    fresh = DynamicAPSP(35, t, h, g.weights())
    assert g.counts()["stored_paths"] == fresh.counts()["stored_paths"]
    np.testing.assert_array_equal(g.distances(), fresh.distances())
    check_invariants(g)


def test_empty_and_edgeless_graphs():
    g = DynamicAPSP(0, [], [], [])
    assert g.distances().shape == (0, 0)
    g = DynamicAPSP(4, [], [], [])
    assert g.path(2, 2) == [2] and g.path(0, 1) == [] and g.next_hop(0, 1) == -1 and g.next_hop(1, 1) == 1
    assert np.array_equal(g.distances(), np.where(np.eye(4) > 0, 0.0, np.inf))
    v = g.add_vertex([(0, 1.0)], [(1, 2.0)])
    assert g.distance(1, 0) == 3.0 and g.path(1, 0) == [1, v, 0]
    check_invariants(g)
