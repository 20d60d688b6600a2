"""Regions: box algebra, the node sizing rule and the vectorised vertex-invariant check."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from chekhov_app.tubes import Region, RegionSpec, vertex_invariant_violations


def brute_force_violations(edges, g_lo, g_hi, s_lo, s_hi):
    """Oracle: compare every (incoming, outgoing) pair at every vertex."""
    bad = set()
    for (e_in, (_, head)), (e_out, (tail, _)) in itertools.product(enumerate(edges), repeat=2):
        if head == tail and not (np.all(g_lo[e_in] >= s_lo[e_out]) and np.all(g_hi[e_in] <= s_hi[e_out])):
            bad.add(head)
    return sorted(bad)


def test_region_rejects_bad_input():
    with pytest.raises(ValueError, match="region.lo: expected 14"):
        Region(np.zeros(13), np.ones(14))
    with pytest.raises(ValueError, match=r"lo\[3\]=2.0 is above hi\[3\]"):
        Region(np.where(np.arange(14) == 3, 2.0, 0.0), np.ones(14))
    with pytest.raises(ValueError, match="finite"):
        Region(np.full(14, np.nan), np.ones(14))


def test_contains_and_containment():
    outer = Region.around(np.zeros(7), 0.03, 0.15)
    inner = Region.around(np.full(7, 0.01), 0.01, 0.05)
    assert outer.contains_region(inner) and not inner.contains_region(outer)
    x = np.zeros((3, 14))
    x[1, 2] = 0.031
    x[2, 9] = -0.15
    assert outer.contains(x).tolist() == [True, False, True]
    assert outer.contains(x[1], tol=0.002)
    with pytest.raises(ValueError, match="must end in 14"):
        outer.contains(np.zeros(7))


def test_vertices_and_joint_corners():
    r = Region.around(np.arange(7) * 0.1, 0.03, 0.15)
    v = r.vertices()
    assert v.shape == (2**14, 14) and len(np.unique(v, axis=0)) == 2**14
    assert r.contains(v).all()
    cq, cv = r.joint_corners()
    # every joint's 4 corners appear, and any per-joint choice of pattern rows is a vertex
    pick = np.random.default_rng(0).integers(0, 4, (50, 7))
    combos = np.concatenate([cq[pick, np.arange(7)], cv[pick, np.arange(7)]], axis=1)
    assert (np.isin(combos, v).all()) and r.contains(combos).all()
    assert np.all(np.isclose(np.abs(combos - r.center), r.half_width))


def test_region_spec_rules(limits):
    with pytest.raises(ValueError, match="start_q_rad: must be >= goal_q_rad"):
        RegionSpec(goal_q_rad=0.05, start_q_rad=0.03)
    with pytest.raises(ValueError, match="goal_v_rad_s: half-widths must be finite and > 0"):
        RegionSpec(goal_v_rad_s=0.0)
    with pytest.raises(ValueError, match="joint 2 half-width"):
        RegionSpec(start_v_rad_s=[0.1, 1.2, 0.1, 0.1, 0.1, 0.1, 0.1]).check_limits(limits)
    spec = RegionSpec()
    q = limits.position_upper - 0.005  # near the upper limits: boxes are clipped, still nested
    goal, start = spec.goal_region(q, limits), spec.start_region(q, limits)
    assert start.contains_region(goal)
    assert np.all(start.hi[:7] == limits.position_upper)
    assert RegionSpec.from_dict(spec.to_dict()) == spec


def test_node_rule_satisfies_invariant_on_random_graph(limits):
    rng = np.random.default_rng(1)
    Q = rng.uniform(limits.position_lower, limits.position_upper, (40, 7))
    Q[:5] = limits.position_lower + rng.uniform(0, 0.01, (5, 7))  # some clipped boxes
    edges = rng.integers(0, 40, (300, 2))
    edges = edges[edges[:, 0] != edges[:, 1]]
    g_lo, g_hi, s_lo, s_hi = RegionSpec().node_boxes(Q, limits)
    per_edge = (g_lo[edges[:, 1]], g_hi[edges[:, 1]], s_lo[edges[:, 0]], s_hi[edges[:, 0]])
    assert vertex_invariant_violations(edges, *per_edge).size == 0
    # break one incoming goal region: exactly its head vertex is reported
    broken = per_edge[1].copy()
    e = int(np.flatnonzero(np.isin(edges[:, 1], edges[:, 0]))[0])
    broken[e, 3] += 0.05
    assert vertex_invariant_violations(edges, per_edge[0], broken, *per_edge[2:]).tolist() == [edges[e, 1]]


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_vectorised_invariant_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 7)), int(rng.integers(1, 15))
    edges = rng.integers(0, n, (m, 2))
    c = rng.normal(size=(m, 14)) * 0.01
    g_lo, g_hi = c - rng.uniform(0, 0.02, (m, 14)), c + rng.uniform(0, 0.02, (m, 14))
    s_lo, s_hi = c - rng.uniform(0, 0.05, (m, 14)), c + rng.uniform(0, 0.05, (m, 14))
    got = vertex_invariant_violations(edges, g_lo, g_hi, s_lo, s_hi).tolist()
    assert got == brute_force_violations(edges, g_lo, g_hi, s_lo, s_hi)


def test_invariant_checker_bad_shapes():
    with pytest.raises(ValueError, match=r"edges: expected shape \(m, 2\)"):
        vertex_invariant_violations(np.zeros((3, 3), int), *(np.zeros((3, 14)),) * 4)
    with pytest.raises(ValueError, match="goal_hi: expected shape"):
        vertex_invariant_violations(np.zeros((3, 2), int), np.zeros((3, 14)), np.zeros((2, 14)),
                                    np.zeros((3, 14)), np.zeros((3, 14)))
