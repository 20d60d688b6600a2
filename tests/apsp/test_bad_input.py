"""Rejected input: a ValueError naming the argument, and the structure unchanged afterwards."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.apsp import DynamicAPSP

from ._invariants import check_invariants

T = [0, 1, 2, 0]
H = [1, 2, 0, 2]
W = [1.0, 2.0, 0.0, np.inf]


@pytest.mark.parametrize(
    "args, match",
    [
        ((3, T, H, W[:3]), "weights: expected shape"),
        ((3, np.array([T]), H, W), "tails: expected a 1-D array"),
        ((3, T, H[:3], W), "heads: expected length 4"),
        ((3, [0, 1, 2, 5], H, W), "tails: vertex 5 of edge 3 out of range"),
        ((3, T, [1, 2, 0, -1], W), "heads: vertex -1 of edge 3 out of range"),
        ((3, [0.5, 1, 2, 0], H, W), "tails: expected integers"),
        ((3, T, H, [1.0, -1.0, 0.0, 1.0]), "weights: weight -1.0 at position 1"),
        ((3, T, H, [1.0, np.nan, 0.0, 1.0]), "weights: weight nan at position 1"),
        ((3, T, H, [1.0, -np.inf, 0.0, 1.0]), "weights: weight -inf"),
        ((3, T, H, [1.0, 1e300, 0.0, 1.0]), "weights: weight 1e.300 at position 1 exceeds"),
        ((3, T, H, ["a", 1.0, 0.0, 1.0]), "weights: expected real numbers"),
        ((3, [0, 1, 2, 0], [1, 2, 0, 1], W), r"tails/heads: parallel edges 0 and 3 \(0->1\)"),
        ((3, [0, 1], [0, 2], [1.0, 1.0]), "tails/heads: edge 0 is a self-loop"),
        ((-1, T, H, W), "n: vertex count -1"),
        (("3", T, H, W), "n: expected an integer"),
    ],
)
def test_constructor_rejects(args, match):
    with pytest.raises(ValueError, match=match):
        DynamicAPSP(*args)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(scale=0), "scale: must be >= 1"),
        (dict(scale=1.5), "scale: expected an integer"),
        (dict(rebuild_fraction=0), "rebuild_fraction"),
        (dict(rebuild_threshold=-1), "rebuild_threshold"),
        (dict(zombie_limit=-0.1), "zombie_limit"),
    ],
)
def test_constructor_rejects_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DynamicAPSP(3, T, H, W, **kwargs)


def _snapshot(g: DynamicAPSP):
    return g.distances(), g.weights(), g.counts(), g.n, g.m, [g.path(x, y) for x in range(g.n) for y in range(g.n)]


def _same(a, b) -> bool:
    return all(
        np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b, strict=True)
    )


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda g: g.update([0, 1], [1.0]), "new_weights: expected shape"),
        (lambda g: g.update([[0, 1]], [1.0, 1.0]), "edge_ids: expected a 1-D array"),
        (lambda g: g.update([0, 9], [1.0, 1.0]), "edge_ids: edge id 9 out of range"),
        (lambda g: g.update([0, -1], [1.0, 1.0]), "edge_ids: edge id -1 out of range"),
        (lambda g: g.update([0, 0], [1.0, 2.0]), "edge_ids: duplicate edge id 0"),
        (lambda g: g.update([0, 1], [1.0, -2.0]), "new_weights: weight -2.0 at position 1"),
        (lambda g: g.update([0, 1], [np.nan, 1.0]), "new_weights: weight nan at position 0"),
        (lambda g: g.update([0.5], [1.0]), "edge_ids: expected integers"),
        (lambda g: g.update([0], "x"), "new_weights: expected real numbers"),
        (lambda g: g.distance(0, 3), "y: vertex 3 out of range"),
        (lambda g: g.path(-1, 0), "x: vertex -1 out of range"),
        (lambda g: g.next_hop(0, "a"), "y: expected an integer vertex id"),
        (lambda g: g.edge_id(0, 7), "head: vertex 7 out of range"),
        (lambda g: g.add_vertex(out_edges=[(5, 1.0)]), r"out_edges\[0\]: vertex 5 out of range"),
        (lambda g: g.add_vertex(out_edges=[(1, 1.0), (1, 2.0)]), "out_edges: duplicate vertex"),
        (lambda g: g.add_vertex(in_edges=[(1, -1.0)]), "in_edges weights: weight -1.0"),
        (lambda g: g.add_vertex(out_edges=[(1, "x")]), "out_edges weights: expected real numbers"),
        (lambda g: g.update([0, 1], np.array(np.nan)), "new_weights: weight nan"),
        (lambda g: g.update(np.array([True, False]), [1.0, 1.0]), "edge_ids: expected integers"),
        (lambda g: g.add_vertex(in_edges=[1]), r"in_edges\[0\]: expected a \(vertex, weight\) pair"),
        (lambda g: g.remove_vertex(3), "v: vertex 3 out of range"),
    ],
)
def test_rejected_calls_leave_the_structure_unchanged(call, match):
    g = DynamicAPSP(3, T, H, W)
    g.update([1], [0.5])
    before = _snapshot(g)
    with pytest.raises(ValueError, match=match):
        call(g)
    assert _same(before, _snapshot(g))
    check_invariants(g)


def test_scalar_weight_broadcasts_and_empty_batch_is_a_no_op():
    g = DynamicAPSP(3, T, H, W)
    assert g.update([0, 1], np.inf).edges_changed == 2
    assert g.distance(0, 1) == np.inf and g.distance(0, 2) == np.inf
    assert g.update([], []).edges_changed == 0
    check_invariants(g)
