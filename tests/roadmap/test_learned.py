"""Learned nodes (roadmap/learned.py through the Workbench): they survive a restart (hash-checked, atomic), the
obstacle detection on their edges equals coal brute force, the vertex invariant holds, and the cap evicts the
least recently used."""

from dataclasses import replace

import numpy as np
import pytest

from chekhov_app import Box, Workbench
from chekhov_app.collision import ObstacleProbe
from chekhov_app.planner import PlanSource
from chekhov_app.roadmap import cache_stem, learned
from chekhov_app.roadmap.learned import learned_stem
from chekhov_app.scene import load_scene
from chekhov_app.tubes import vertex_invariant_violations

# A box on the tool path between two poses of the 120-sample table that cuts every graph path (found by
# tests/planner/test_fallback.py's search; fixed here so these tests need no search). If the compile changes,
# the first test says so.
PAIR = ("fixture_left", "handover")
CUT = Box("cutter", (0.18, 0.18, 0.18), (0.423, -0.174, 1.211))


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scene")
    text = open("scenes/wam_table.toml").read().replace("samples = 300", "samples = 120").replace("seed = 1", "seed = 5", 1)
    (folder / "t.toml").write_text(text)
    return load_scene(folder / "t.toml")


def _taught(scene, **kw):
    wb = Workbench(scene, **kw)
    wb.add_obstacle(CUT)
    plan = wb.plan(PAIR[1], start=PAIR[0], fallback_s=2.0)
    return wb, plan


def test_learned_nodes_survive_a_restart_and_answer_from_the_graph(scene):
    wb, plan = _taught(scene)
    if plan.source != PlanSource.FALLBACK:
        pytest.fail(f"the fixed box no longer cuts the compiled graph (source {plan.source}); pick a new CUT")
    n = wb.learned_nodes
    assert n >= 1 and "saved" in wb.learned_status
    stem = learned_stem(cache_stem(scene))
    again = Workbench(scene)
    assert again.learned_nodes == n and again.learned_status.endswith("loaded")
    np.testing.assert_array_equal(again.nodes[-n:], wb.nodes[-n:])
    again.add_obstacle(CUT)
    p = again.plan(PAIR[1], start=PAIR[0], fallback_s=0)  # no fallback allowed: the graph must know the way
    assert p.source == PlanSource.LEARNED
    # A flipped byte anywhere is caught by the digest: the learned nodes are dropped, never half-used.
    npz = stem.parent / (stem.name + ".npz")
    blob = bytearray(npz.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    npz.write_bytes(bytes(blob))
    broken = Workbench(scene)
    assert broken.learned_nodes == 0 and broken.learned_status.startswith("corrupt")
    assert learned.forget(stem) and not learned.forget(stem)
    assert Workbench(scene).learned_status == "missing"


def test_detection_on_learned_edges_equals_coal_and_the_vertex_invariant_holds(scene):
    wb, _ = _taught(scene, keep_learned=False)
    extra = np.array(sorted(wb._live.extra.samples), np.int64)
    assert extra.size >= 2
    rng = np.random.default_rng(0)
    lo, hi = np.array(scene.roadmap.workspace_lo), np.array(scene.roadmap.workspace_hi)
    checked = 0
    for k in range(40):
        s = rng.uniform(0.05, 0.3, 3)
        w = rng.normal(size=4)
        box = Box(f"p{k}", tuple(s), tuple(rng.uniform(lo, hi)), tuple(w / np.linalg.norm(w)))
        got = set(wb.world.detect(box).tolist()) & set(extra.tolist())
        probe = ObstacleProbe(wb.robot, box, wb.margin_m)
        want = {int(e) for e in extra if probe.collides(wb._live.extra.samples[int(e)]).any()}
        assert got == want, f"box {k}: detection differs from coal on learned edges"
        checked += bool(want)
    assert checked >= 3  # some boxes did touch learned edges
    # Vertex invariant over the whole live graph: compiled tubes from the table, added ones from their objects.
    cols = {c: np.asarray(wb.roadmap.tubes.column(c)) for c in ("goal_lo", "goal_hi", "start_lo", "start_hi")}
    m0 = len(wb.roadmap.edges)
    tubes = [wb.tube(e) for e in range(m0, len(wb.edges))]
    per = [np.vstack([cols[c], np.array([getattr(t.goal_region if c.startswith("goal") else t.start_region,
                                                 c.split("_")[1]) for t in tubes])]) for c in cols]
    alive = np.isfinite(wb.edge_weights()) | (np.arange(len(wb.edges)) < m0)
    assert vertex_invariant_violations(wb.edges[alive], *(a[alive] for a in per)).size == 0


def test_the_cap_evicts_the_least_recently_used(scene):
    wb, _ = _taught(scene, keep_learned=False)
    n = wb.learned_nodes
    order = sorted(wb.planner.learned.nodes, key=lambda v: wb.planner.learned.nodes[v].last_used)
    wb.planner.learned.cap = max(n - 1, 0)
    for v in wb.planner.learned.over_cap():
        wb.planner.forget_vertex(v)
    assert wb.learned_nodes == n - 1 and not wb.graph.alive[order[0]]
    gone = np.flatnonzero((wb.edges[:, 0] == order[0]) | (wb.edges[:, 1] == order[0]))
    assert gone.size and not set(gone.tolist()) & set(wb._live.extra.samples)  # events no longer check its edges
    assert not np.isfinite(wb.edge_weights()[gone]).any()
    with pytest.raises(ValueError, match="cap: expected an integer"):
        learned.LearnedStore(n_compiled=3, cap=-1)
    arrays = wb.planner.learned.to_arrays()
    assert all(a.dtype != object for a in arrays.values())  # plain arrays: nothing to unpickle


def test_compile_forget_learned_drops_them(scene):
    import subprocess
    import sys

    wb, plan = _taught(scene)
    assert wb.learned_nodes >= 1
    run = lambda *a: subprocess.run([sys.executable, "-m", "chekhov_app.cli", "compile", str(scene.path), *a],  # noqa: E731
                                    capture_output=True, text=True, timeout=300)
    out = run()
    assert out.returncode == 0 and f"learned: {wb.learned_nodes} nodes" in out.stdout
    out = run("--forget-learned")
    assert out.returncode == 0 and "learned nodes dropped" in out.stdout
    assert Workbench(scene).learned_status == "missing"
