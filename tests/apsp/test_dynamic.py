"""DynamicAPSP against independent oracles after every update: scipy distances, a lexicographic Dijkstra for the
tie rule, the store invariants, and a fresh build for history independence."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from chekhov_app.apsp import DynamicAPSP, UpdateStats
from chekhov_app.apsp import _kernels

from ._invariants import check_invariants
from ._oracles import check_paths, engine_oracle_distances, lexicographic_paths, scipy_distances

OPS = ("batch", "batch", "batch", "vertex", "add", "remove", "large")


def _weights(rng: np.random.Generator, kind: str, k: int, p_inf: float) -> np.ndarray:
    if kind == "int":
        w = rng.integers(0, 4, k).astype(float)
    elif kind == "zero-one":
        w = rng.integers(0, 2, k).astype(float)
    else:
        w = rng.random(k) * 3.0
    w[rng.random(k) < p_inf] = np.inf
    return w


def _random_graph(rng: np.random.Generator, n: int, density: float, kind: str):
    pairs = np.flatnonzero(rng.random(n * n) < density)
    t, h = pairs // n, pairs % n
    keep = t != h
    t, h = t[keep], h[keep]
    return t, h, _weights(rng, kind, len(t), 0.15)


def _check(g: DynamicAPSP, full: bool) -> None:
    d = g.distances()
    want = engine_oracle_distances(g)
    assert np.array_equal(np.isinf(d), np.isinf(want))
    np.testing.assert_allclose(d[np.isfinite(d)], want[np.isfinite(want)], rtol=1e-12, atol=1e-12)
    # against the raw float weights too: rounding to 1/scale moves a path by at most 0.5/scale per edge
    raw = scipy_distances(g.n, np.asarray(g.tails), np.asarray(g.heads), g.weights())
    assert np.array_equal(np.isinf(d), np.isinf(raw))
    np.testing.assert_allclose(d[np.isfinite(d)], raw[np.isfinite(raw)], rtol=0, atol=g.n * 0.5 / g.scale + 1e-12)
    for x, y in ((0, g.n - 1), (g.n - 1, 0)):
        assert g.distance(x, y) == d[x, y]
    if full:
        check_invariants(g)
        check_paths(g, d)
        lex = lexicographic_paths(g)
        for x in range(g.n):
            for y in range(g.n):
                assert g.path(x, y) == lex.get((x, y), []), f"path {x}->{y} is not the lexicographic minimum"


def _run_op(g: DynamicAPSP, op: str, rng: np.random.Generator, kind: str) -> UpdateStats | int:
    alive = np.flatnonzero(np.asarray(g.alive))
    tails, heads = np.asarray(g.tails), np.asarray(g.heads)
    usable = np.flatnonzero(np.asarray(g.alive)[tails] & np.asarray(g.alive)[heads])
    if op == "add":
        k_out, k_in = (int(rng.integers(0, 4)) for _ in range(2))
        outs = [(int(v), float(w)) for v, w in zip(rng.permutation(alive)[:k_out], _weights(rng, kind, k_out, 0.2))]
        ins = [(int(v), float(w)) for v, w in zip(rng.permutation(alive)[:k_in], _weights(rng, kind, k_in, 0.2))]
        m0 = g.m
        v = g.add_vertex(outs, ins)
        assert v == g.n - 1 and g.m == m0 + len(outs) + len(ins)
        for i, (u, w) in enumerate(outs):
            assert g.edge_id(v, u) == m0 + i and g.weights()[m0 + i] == w
        for i, (u, w) in enumerate(ins):
            assert g.edge_id(u, v) == m0 + len(outs) + i
        return v
    if op == "remove":
        if len(alive) <= 1:
            return 0
        v = int(rng.choice(alive))
        stats = g.remove_vertex(v)
        assert not g.alive[v]
        incident = (tails == v) | (heads == v)
        assert np.all(np.isinf(g.weights()[incident]))
        return stats
    if len(usable) == 0:
        return 0
    if op == "vertex":
        v = int(rng.choice(alive))
        ids = usable[(tails[usable] == v) | (heads[usable] == v)]
        block = rng.random() < 0.5
        w = np.full(len(ids), np.inf) if block else _weights(rng, kind, len(ids), 0.0)
        return g.update(ids, w)
    k = int(rng.integers(1, min(len(usable), 12) + 1))
    if op == "large":
        k = max(1, int(len(usable) * rng.uniform(0.3, 0.7)))
    ids = rng.choice(usable, k, replace=False)
    return g.update(ids, _weights(rng, kind, k, 0.4))


@st.composite
def scenarios(draw, max_n: int):
    low = draw(st.sampled_from([2, max_n // 3, 2 * max_n // 3]))  # hypothesis alone favours tiny graphs
    return dict(
        n=draw(st.integers(low, max_n)),
        density=draw(st.sampled_from([0.05, 0.12, 0.3, 0.6])),
        kind=draw(st.sampled_from(["int", "zero-one", "float"])),
        seed=draw(st.integers(0, 2**32 - 1)),
        ops=draw(st.lists(st.sampled_from(OPS), min_size=1, max_size=10)),
        rebuild=draw(st.sampled_from(["default", "never"])),
        zombie_limit=draw(st.sampled_from([0.0, 0.1, 1e9])),
    )


def _engine(sc: dict, rng: np.random.Generator) -> DynamicAPSP:
    t, h, w = _random_graph(rng, sc["n"], sc["density"], sc["kind"])
    never = sc["rebuild"] == "never"
    return DynamicAPSP(
        sc["n"], t, h, w,
        seed=sc["seed"] % 1000,
        rebuild_fraction=1e9 if never else 0.5,
        rebuild_threshold=1e9 if never else 0.5,
        zombie_limit=sc["zombie_limit"],
    )


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_n=24))
def test_small_graphs_every_oracle_after_every_update(sc):
    rng = np.random.default_rng(sc["seed"])
    g = _engine(sc, rng)
    event(f"n {10 * (g.n // 10)}-{10 * (g.n // 10) + 9}")
    _check(g, full=True)
    for op in sc["ops"]:
        _run_op(g, op, rng, sc["kind"])
        _check(g, full=True)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_n=60))
def test_larger_graphs_match_scipy_after_every_update(sc):
    rng = np.random.default_rng(sc["seed"])
    g = _engine(sc, rng)
    _check(g, full=False)
    for op in sc["ops"]:
        _run_op(g, op, rng, sc["kind"])
        _check(g, full=sc["n"] <= 32)
        if sc["zombie_limit"] < 1e9:
            assert g.counts()["zombies"] <= sc["zombie_limit"] * g.n**2


@settings(max_examples=40, deadline=None)
@given(scenarios(max_n=30))
def test_history_does_not_change_the_paths(sc):
    """Unique shortest paths: after any update sequence the engine equals a fresh build on the same weights."""
    rng = np.random.default_rng(sc["seed"])
    g = _engine(sc, rng)
    for op in sc["ops"]:
        _run_op(g, op, rng, sc["kind"])
    fresh = DynamicAPSP(g.n, np.asarray(g.tails), np.asarray(g.heads), g.weights(), seed=sc["seed"] % 1000)
    assert all(g.path(x, y) == fresh.path(x, y) for x in range(g.n) for y in range(g.n))
    g.rebuild()
    check_invariants(g)
    assert g.counts()["zombies"] == 0
    assert all(g.path(x, y) == fresh.path(x, y) for x in range(g.n) for y in range(g.n))


def bottleneck_graph(n: int, p: float, rng: np.random.Generator):
    """Layers L0..L3 of (n-2)/4 vertices plus a, b: random L0->L1 and L2->L3, all L1->a, a->b, all b->L2."""
    q = (n - 2) // 4
    layers = [np.arange(i * q, (i + 1) * q) for i in range(4)]
    a, b = 4 * q, 4 * q + 1
    edges = [(int(u), int(v)) for u in layers[0] for v in layers[1] if rng.random() < p]
    edges += [(int(u), int(v)) for u in layers[2] for v in layers[3] if rng.random() < p]
    edges += [(int(u), a) for u in layers[1]] + [(a, b)] + [(b, int(v)) for v in layers[2]]
    t, h = np.array(edges).T
    return 4 * q + 2, t, h, rng.integers(1, 4, len(t)).astype(float), len(edges) - q - 1


def test_bottleneck_edge_changes_quadratically_many_distances():
    rng = np.random.default_rng(7)
    n, t, h, w, ab = bottleneck_graph(42, 0.3, rng)
    g = DynamicAPSP(n, t, h, w, rebuild_threshold=1e9, rebuild_fraction=1e9)
    _check(g, full=True)
    q = (n - 2) // 4
    before = g.distances()
    stats = g.update([ab], [np.inf])
    after = g.distances()
    changed = np.count_nonzero(before != after)
    assert changed >= q * q  # every L1 -> L2 pair at least
    assert stats.affected_pairs == changed and stats.paths_deleted >= changed
    _check(g, full=True)
    for new in (5.0, 0.0, 2.0, np.inf, 1.0):
        g.update([ab], [new])
        _check(g, full=True)
    g.update([ab], [w[ab]])
    assert np.array_equal(g.distances(), before)


def test_vertex_add_remove_and_dead_edges():
    g = DynamicAPSP(3, [0, 1], [1, 2], [1.0, 1.0])
    assert g.distance(0, 2) == 2.0 and g.path(0, 2) == [0, 1, 2] and g.next_hop(0, 2) == 1
    v = g.add_vertex(out_edges=[(2, 0.25)], in_edges=[(0, 0.5)])
    assert v == 3 and g.m == 4 and g.edge_id(3, 2) == 2 and g.edge_id(0, 3) == 3
    assert g.distance(0, 2) == 0.75 and g.path(0, 2) == [0, 3, 2] and g.path_edges(0, 2) == [3, 2]
    _check(g, full=True)
    stats = g.remove_vertex(v)
    assert stats.edges_changed == 2 and not g.alive[v]
    assert g.path(0, 2) == [0, 1, 2] and g.distance(0, v) == np.inf and g.path(v, v) == [v]
    with pytest.raises(ValueError, match="new_weights"):
        g.update([2], [1.0])
    with pytest.raises(ValueError, match="out_edges"):
        g.add_vertex(out_edges=[(v, 1.0)])
    with pytest.raises(ValueError, match="v: vertex 3 was already removed"):
        g.remove_vertex(v)
    # many additions: the pair table outgrows its reserve and is laid out again
    for i in range(40):
        g.add_vertex([(i % 3, 1.0)], [((i + 1) % 3, 1.0)])
    _check(g, full=True)


def test_update_stats_and_rebuild_switch():
    rng = np.random.default_rng(3)
    n = 30
    t, h, w = _random_graph(rng, n, 0.2, "int")
    w[np.isinf(w)] = 2.0
    g = DynamicAPSP(n, t, h, w, rebuild_fraction=1e9, rebuild_threshold=1e9)
    x, y = 0, n - 1
    e = g.path_edges(x, y)[0]
    stats = g.update([e], [np.inf])
    assert stats.edges_changed == 1 and not stats.rebuilt
    assert stats.paths_deleted > 0 and stats.affected_pairs > 0 and stats.cleanup_s >= 0 and stats.fixup_s >= 0
    assert stats.stored_paths == g.counts()["stored_paths"] and stats.paths_per_pair == stats.stored_paths / n**2
    stats = g.update([e], [w[e]])
    assert stats.paths_created > 0 and stats.paths_deleted == 0 and stats.predicted_paths > 0
    assert g.update([e], [w[e]]).edges_changed == 0  # unchanged weights are skipped
    # defaults: a batch touching most of the graph rebuilds instead, with the same result
    d = DynamicAPSP(n, t, h, w)
    ids = rng.choice(len(t), int(0.8 * len(t)), replace=False)
    stats = d.update(ids, np.inf)
    assert stats.rebuilt
    g.update(ids, np.inf)
    assert np.array_equal(g.distances(), d.distances())
    _check(d, full=True)
    stats = d.update(ids[:1], w[ids[:1]])
    assert not stats.rebuilt
    _check(d, full=True)


def test_zombies_are_purged_to_the_limit():
    rng = np.random.default_rng(5)
    n = 40
    t, h, w = _random_graph(rng, n, 0.15, "int")
    w[np.isinf(w)] = 1.0
    for limit in (0.0, 0.02):
        g = DynamicAPSP(n, t, h, w, zombie_limit=limit, rebuild_fraction=1e9, rebuild_threshold=1e9)
        for _ in range(30):
            ids = rng.choice(len(t), 6, replace=False)
            g.update(ids, np.inf)
            stats = g.update(ids, w[ids])
            assert stats.zombies <= limit * n**2
        check_invariants(g)
    g = DynamicAPSP(n, t, h, w, zombie_limit=1e9)
    for _ in range(10):
        ids = rng.choice(len(t), 6, replace=False)
        g.update(ids, np.inf)
        g.update(ids, w[ids])
    assert g.counts()["zombies"] > 0
    before = g.distances()
    assert g.purge_zombies() > 0 and g.counts()["zombies"] == 0
    check_invariants(g)
    assert np.array_equal(g.distances(), before)


def test_every_kernel_is_compiled_at_import():
    """The package warm-up leaves no kernel for the JIT to compile during an interactive call."""
    kernels = [
        getattr(_kernels, name)
        for name in dir(_kernels)
        if not name.startswith("_") and hasattr(getattr(_kernels, name), "signatures")  # helpers are inlined
    ]
    assert len(kernels) >= 12
    missing = [k.py_func.__name__ for k in kernels if not k.signatures]
    assert not missing, f"not warmed up: {missing}"


def test_growth_of_every_array_keeps_results(monkeypatch):
    """Arena, heap, zombie log, edge arrays and pair table all outgrow tiny initial sizes."""
    from chekhov_app.apsp import dynamic

    monkeypatch.setattr(dynamic, "_RESERVE_PER_PAIR", 0.05)
    monkeypatch.setattr(dynamic, "_HEAP_PER_PAIR", 0.0)
    monkeypatch.setattr(dynamic, "_SLACK", 0)
    rng = np.random.default_rng(9)
    n = 40
    t, h, w = _random_graph(rng, n, 0.2, "int")
    g = DynamicAPSP(n, t, h, w, zombie_limit=1e9, rebuild_fraction=1e9, rebuild_threshold=1e9)
    reserved = g.counts()["arena_reserved"]
    assert g.counts()["arena_used"] > 0.05 * n * n
    _check(g, full=True)
    for step in range(40):
        _run_op(g, ("batch", "vertex", "add", "batch")[step % 4], rng, "int")
        if step % 8 == 0:
            _check(g, full=True)
    _check(g, full=True)
    assert g.counts()["arena_reserved"] > reserved and len(g._s.zlog) > 16
    g.purge_zombies()
    g.rebuild()
    _check(g, full=True)


WORKLOAD = """
import numpy as np
from chekhov_app.apsp import DynamicAPSP, _kernels, dynamic
kernels = [getattr(_kernels, k) for k in dir(_kernels) if hasattr(getattr(_kernels, k), "signatures")]
before = {k.py_func.__name__: len(k.signatures) for k in kernels}
dynamic._RESERVE_PER_PAIR, dynamic._HEAP_PER_PAIR, dynamic._SLACK = 0.05, 0.0, 0
rng = np.random.default_rng(1)
n = 300
pts = rng.random((n, 2))
d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
t, h = np.nonzero((d < 0.12) & (d > 0))
g = DynamicAPSP(n, t, h, d[t, h], zombie_limit=0.01)
for i in range(30):
    ids = rng.choice(len(t), 40, replace=False)
    g.update(ids, np.inf)
    g.update(ids, d[t[ids], h[ids]])
g.update(rng.choice(len(t), len(t) // 2, replace=False), 1.0)
v = g.add_vertex([(0, 0.1)], [(1, 0.1)])
g.path(v, 5), g.path_edges(v, 5), g.next_hop(v, 5), g.distance(v, 5), g.distances()
g.remove_vertex(v)
g.purge_zombies()
g.rebuild()
after = {k.py_func.__name__: len(k.signatures) for k in kernels}
print({k: (before[k], after[k]) for k in before if before[k] != after[k]})
"""


def test_no_kernel_compiles_after_the_import_warm_up():
    """A fresh process: a realistic workload (growth, rebuilds, purges, vertex edits) adds no JIT signature."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", WORKLOAD], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.strip() == "{}", f"compiled after warm-up: {out.stdout}"
