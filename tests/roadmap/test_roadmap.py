"""Compiled roadmap: nodes, edges, tube containment, certificate, cache and executors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from chekhov_app.collision import CollisionChecker
from chekhov_app.errors import CompileError
from chekhov_app.roadmap import Roadmap
from chekhov_app.roadmap.cache import _p
from chekhov_app.scene import Pose


def test_nodes_include_poses_and_are_valid(roadmap, scene, robot):
    for name, i in roadmap.node_names.items():
        assert np.allclose(roadmap.nodes[i], scene.pose_q(name))
    checker = CollisionChecker(robot, scene.static, (), margin_m=scene.roadmap.margin_m)
    assert checker.is_valid_batch(roadmap.nodes).all()
    assert len(roadmap.nodes) == len(scene.poses) + scene.roadmap.samples


def test_edges_are_directed_both_ways_and_collision_free(roadmap, scene, robot):
    E = {tuple(e) for e in roadmap.edges.tolist()}
    assert all((b, a) in E for a, b in E)
    checker = CollisionChecker(robot, scene.static, (), margin_m=scene.roadmap.margin_m)
    assert checker.is_valid_batch(roadmap.sample_q).all()
    # every checked motion respects the stated resolution and runs between its pair's nodes
    for p in range(0, len(roadmap.pairs), 7):
        qs = roadmap.pair_samples(p)
        a, b = roadmap.pairs[p]
        assert np.allclose(qs[0], roadmap.nodes[a]) and np.allclose(qs[-1], roadmap.nodes[b])
        assert np.max(np.abs(np.diff(qs, axis=0))) <= roadmap.resolution_rad + 1e-12


def test_vertex_invariant_goal_regions_inside_start_regions(roadmap):
    t = roadmap.tubes.to_arrays()
    for v in range(len(roadmap.nodes)):
        incoming = np.flatnonzero(roadmap.edges[:, 1] == v)
        outgoing = np.flatnonzero(roadmap.edges[:, 0] == v)
        for i in incoming:
            for o in outgoing:
                assert np.all(t["goal_lo"][i] >= t["start_lo"][o]) and np.all(t["goal_hi"][i] <= t["start_hi"][o])


def test_tubes_are_certified_and_weights_follow_the_objective(roadmap):
    t = roadmap.tubes.to_arrays()
    assert t["valid"].all()
    assert (t["cert_fail_kin"] == 0).all() and (t["cert_n_kin"] > 0).all()
    lo, hi = t["duration_bounds"][:, 0], t["duration_bounds"][:, 1]
    assert np.all(lo > 0) and np.all(hi > lo)
    assert np.allclose(roadmap.weights, t["weight_duration_s"])
    assert np.all(np.isfinite(roadmap.weights))


def test_cache_round_trip_stale_and_corrupt(tmp_path, roadmap, scene, robot):
    stem = tmp_path / "small.roadmap"
    roadmap.save(stem)
    again = Roadmap.load(stem, roadmap.key)
    assert np.array_equal(again.nodes, roadmap.nodes) and np.array_equal(again.edges, roadmap.edges)
    assert np.array_equal(again.weights, roadmap.weights)
    tube = again.tubes[0]
    assert len(tube.start_region.lo) == 14 and len(tube.goal_region.hi) == 14
    lo, hi = tube.duration_bounds
    assert 0 < lo < hi
    from chekhov_app.scene import Box

    box = Box("probe", (0.3, 0.3, 0.3), tuple(roadmap.robot().fk(roadmap.nodes[0], "tool")[:3, 3]))
    assert np.array_equal(again.blocked_by(box), roadmap.blocked_by(box))  # robot rebuilt from the cache
    assert len(again.blocked_by(box)) > 0
    with pytest.raises(CompileError, match="stale"):
        Roadmap.load(stem, "0" * 64)
    blob = bytearray(_p(stem, ".npz").read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    _p(stem, ".npz").write_bytes(bytes(blob))
    with pytest.raises(CompileError, match="corrupt"):
        Roadmap.load(stem, roadmap.key)
    _p(stem, ".npz").write_bytes(bytes(blob[:100]))
    with pytest.raises(CompileError):
        Roadmap.load(stem, roadmap.key)


def test_load_or_compile_rebuilds_when_stale(tmp_path, make_scene, robot):
    sc = make_scene(samples=12)
    rm, how = Roadmap.load_or_compile(sc, robot, cache_dir=tmp_path, executor="serial")
    assert how.startswith("compiled")
    rm2, how2 = Roadmap.load_or_compile(sc, robot, cache_dir=tmp_path, executor="serial")
    assert how2 == "loaded" and np.array_equal(rm2.edges, rm.edges)
    meta = json.loads((tmp_path / "small.roadmap.json").read_text())
    meta["key"] = "stale"
    (tmp_path / "small.roadmap.json").write_text(json.dumps(meta))
    _, how3 = Roadmap.load_or_compile(sc, robot, cache_dir=tmp_path, executor="serial")
    assert how3 == "compiled (stale)"


def test_pose_in_collision_is_named(robot, make_scene):
    sc = make_scene(samples=5)
    bad = sc.with_pose(Pose.joints("into_table", (0.0, 1.9, 0.0, 0.3, 0.0, 0.0, 0.0)))
    with pytest.raises(CompileError, match="into_table"):
        Roadmap.compile(bad, robot, executor="serial")
    rm = Roadmap.compile(bad, robot, executor="serial", skip_invalid=True)
    assert "into_table" not in rm.node_names and rm.meta["stats"]["skipped_poses"] == ["into_table"]


def test_unknown_executor_name_is_refused_in_one_line(robot, make_scene):
    # found by mypy: any string other than "serial" used to reach run_all and fail there with an AttributeError
    with pytest.raises(ValueError, match=r"^executor: expected an executor, None or 'serial', got 'Serial'$"):
        Roadmap.compile(make_scene(samples=5), robot, executor="Serial")


def test_process_pool_and_dask_give_identical_roadmaps(robot, make_scene):
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client, LocalCluster

    sc = make_scene(samples=15, seed=9)
    ref = Roadmap.compile(sc, robot, executor="serial")
    pooled = Roadmap.compile(sc, robot)  # default: local process pool
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, Client(cluster) as client:
        dasked = Roadmap.compile(sc, robot, executor=client)
    for other in (pooled, dasked):
        for name in ("nodes", "edges", "weights", "sample_q"):
            assert np.array_equal(getattr(other, name), getattr(ref, name)), name
        for k, v in ref.tubes.to_arrays().items():
            assert np.array_equal(other.tubes.to_arrays()[k], v, equal_nan=v.dtype.kind == "f"), k


def test_unconnected_poses_are_reported_by_name():
    from chekhov_app.roadmap.roadmap import _unconnected

    # poses 0, 1, 2; node 1 and 2 linked both ways through samples 3-4, pose 0 alone with sample 5
    pairs = np.array([[1, 3], [3, 4], [4, 2], [0, 5]])
    both = np.vstack([pairs, pairs[:, ::-1]])
    assert _unconnected(6, both, ["a", "b", "c"]) == [("a", "b")]
    assert _unconnected(6, np.zeros((0, 2), np.int64), ["a"]) == []
    # reachable one way only is not connected: the roadmap must take the arm there and back
    assert _unconnected(6, np.vstack([both, [[5, 1]]]), ["a", "b", "c"]) == [("a", "b")]
    assert _unconnected(6, np.vstack([both, [[5, 1], [2, 0]]]), ["a", "b", "c"]) == []


def test_a_zero_margin_roadmap_answers_obstacle_queries_as_coal_does(robot, make_scene):
    """margin_m = 0 is a valid scene value; coal then tests at its 1e-5 m floor (collision.checker), and so must the
    swept-volume index: blocked pairs equal coal's verdict on every check configuration."""
    from dataclasses import replace

    from chekhov_app.scene import Box

    sc = make_scene(samples=12)
    sc = replace(sc, roadmap=replace(sc.roadmap, margin_m=0.0))
    rm = Roadmap.compile(sc, robot, executor="serial").attach_robot(robot)
    assert rm.margin_m == 0.0
    rng = np.random.default_rng(7)
    hits = 0
    for k in range(6):
        q = rm.sample_q[rng.integers(len(rm.sample_q))]
        box = Box(f"b{k}", (0.12, 0.12, 0.12), tuple(robot.fk(q, "tool")[:3, 3] + rng.normal(scale=0.08, size=3)))
        checker = CollisionChecker(robot, (box,), (), margin_m=0.0, floor=False, self_collision=False)
        bad = ~checker.is_valid_batch(rm.sample_q)
        expect = np.unique(np.searchsorted(rm.sample_offsets, np.flatnonzero(bad), side="right") - 1)
        np.testing.assert_array_equal(rm.blocked_pairs(box), expect)
        hits += len(expect)
    assert hits > 0  # some boxes block: the comparison can fail
