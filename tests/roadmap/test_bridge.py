"""Compile-time bridging: poses the sampled roadmap leaves apart are joined by OMPL paths whose pairs pass the
same edge checks, tubes and index as every other pair; what cannot be joined fails ``compile`` and ``scene check``."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from chekhov_app.collision import CollisionChecker, ObstacleProbe
from chekhov_app.roadmap import Roadmap
from chekhov_app.roadmap.bridge import BridgeParams, bridge_components, cut
from chekhov_app.roadmap.edges import segment_samples
from chekhov_app.scene import Box
from chekhov_app.tubes.regions import vertex_invariant_violations

REPO = Path(__file__).resolve().parents[2]
SHELF = REPO / "scenes" / "wam_shelf.toml"


def pose_costs(rm) -> np.ndarray:
    """Shortest directed path cost between every ordered pair of pre-grasp poses (inf: no path)."""
    n = len(rm.nodes)
    g = coo_matrix((rm.weights, (rm.edges[:, 0], rm.edges[:, 1])), shape=(n, n)).tocsr()
    ids = list(rm.node_names.values())
    return dijkstra(g, directed=True, indices=ids)[:, ids]


def bridge_pairs(rm) -> np.ndarray:
    """Ids of the pairs bridging added: compile appends them after the sampled pairs."""
    n = rm.stats["bridge_edges"] // 2
    return np.arange(len(rm.pairs) - n, len(rm.pairs))


def _cli(*args: str, cwd=REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "chekhov_app.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


# ------------------------------------------------------------------------------------------ the wall scene


def test_wall_scene_is_cut_apart_without_bridging_and_whole_with_it(wall_scene, wall_roadmap, robot):
    plain = Roadmap.compile(replace(wall_scene, roadmap=replace(wall_scene.roadmap, bridge_budget_s=0.0)), robot,
                            executor="serial")
    assert plain.stats["unconnected_poses"] == ["right", "home"]
    assert np.isinf(pose_costs(plain)).sum() == 6  # no pose reaches another
    st = wall_roadmap.stats
    assert st["unconnected_poses"] == [] and st["unconnected_to"] == []
    assert np.all(np.isfinite(pose_costs(wall_roadmap)))
    assert st["bridges"] >= 1 and st["bridge_nodes"] > 0 and st["bridge_edges"] > 0
    assert len(wall_roadmap.nodes) == 3 + 12 + st["bridge_nodes"]
    assert st["seconds"]["bridging"] < wall_scene.roadmap.bridge_budget_s
    # the sampled part is untouched: same nodes, same pairs, in front of the bridge's
    assert np.array_equal(wall_roadmap.nodes[:15], plain.nodes)
    assert np.array_equal(wall_roadmap.pairs[:len(plain.pairs)], plain.pairs)


def test_bridge_pairs_pass_every_check_of_a_sampled_pair(wall_roadmap, wall_scene, robot):
    rm = wall_roadmap
    checker = CollisionChecker(robot, wall_scene.static, (), margin_m=wall_scene.roadmap.margin_m)
    assert checker.is_valid_batch(rm.nodes).all() and checker.is_valid_batch(rm.sample_q).all()
    assert all(robot.limits.within_position(q) for q in rm.nodes)
    for p in bridge_pairs(rm):
        a, b = rm.pairs[p]
        assert np.allclose(rm.pair_samples(p), segment_samples(rm.nodes[a], rm.nodes[b], rm.resolution_rad))
    # both directions, laid out [pairs, reversed pairs], each with a valid, certified tube
    P = len(rm.pairs)
    assert np.array_equal(rm.edges, np.vstack([rm.pairs, rm.pairs[:, ::-1]])) and rm._edges_split
    t = rm.tubes.to_arrays()
    assert t["valid"].all() and (t["cert_fail_kin"] == 0).all() and (t["cert_n_kin"] > 0).all()
    assert np.allclose(t["q_a"], rm.nodes[rm.edges[:, 0]]) and np.allclose(t["q_b"], rm.nodes[rm.edges[:, 1]])
    assert np.all(np.isfinite(rm.weights)) and len(rm.weights) == 2 * P
    assert len(vertex_invariant_violations(rm.edges, t["goal_lo"], t["goal_hi"], t["start_lo"], t["start_hi"])) == 0
    # every bridge node is used (nodes no kept pair touches are dropped)
    assert np.all(np.bincount(rm.pairs.ravel(), minlength=len(rm.nodes))[15:] > 0)


def test_bridging_is_reproducible_and_executor_independent(wall_scene, wall_roadmap, robot):
    pooled = Roadmap.compile(wall_scene, robot)  # the default local process pool
    for name in ("nodes", "edges", "weights", "sample_q", "sample_offsets"):
        assert np.array_equal(getattr(pooled, name), getattr(wall_roadmap, name)), name
    for k, v in wall_roadmap.tubes.to_arrays().items():
        assert np.array_equal(pooled.tubes.to_arrays()[k], v, equal_nan=v.dtype.kind == "f"), k


def test_index_equals_brute_force_on_the_wall_bridge(wall_roadmap, robot):
    rm = wall_roadmap
    pair_of_sample = np.searchsorted(rm.sample_offsets, np.arange(len(rm.sample_q)), side="right") - 1
    bridge = set(bridge_pairs(rm).tolist())
    rng = np.random.default_rng(4)
    tips = robot.fk_batch(rm.nodes[15:], "tool")[:, :3, 3]
    hit_bridge = 0
    for trial in range(120):
        box = Box("probe", tuple(rng.uniform(0.05, 0.4, 3)), tuple(rng.choice(tips) + rng.normal(0, 0.15, 3)),
                  tuple(rng.normal(size=4)))
        want = np.unique(pair_of_sample[ObstacleProbe(robot, box, rm.margin_m).collides(rm.sample_q)])
        got = rm.blocked_pairs(box, robot)
        assert np.array_equal(got, want), f"trial {trial}: {box}"
        hit_bridge += bool(bridge & set(want.tolist())) and not bridge <= set(want.tolist())
    assert hit_bridge > 20  # the boxes cut the bridge partially, not only all or nothing


# ------------------------------------------------------------------------------------------ the bridge alone


def _wall_problem(wall_scene, robot):
    Q = np.array([wall_scene.pose_q(p.name) for p in wall_scene.poses])
    checker = CollisionChecker(robot, wall_scene.static, (), margin_m=wall_scene.roadmap.margin_m)
    return Q, checker


def test_refused_segments_are_bisected(wall_scene, robot):
    """A stricter pipeline (straight motion free and no joint moving more than 0.3 rad) still gets a bridge:
    the 1 rad pieces it refuses are halved until it accepts them."""
    Q, checker = _wall_problem(wall_scene, robot)
    step = 0.3

    def link(Qn, pairs):
        return np.array([np.max(np.abs(Qn[b] - Qn[a])) <= step
                         and checker.is_valid_batch(segment_samples(Qn[a], Qn[b], 0.05)).all() for a, b in pairs], bool)

    res = bridge_components(Q, np.zeros((0, 2), np.int64), range(3), checker, robot.limits,
                            BridgeParams(seed=2, resolution_rad=0.05, neighbors=2), link)
    assert res.unjoined == () and res.bridges == 2 and len(res.nodes) > 0
    Qn = np.vstack([Q, res.nodes])
    assert np.all(np.abs(Qn[res.pairs[:, 1]] - Qn[res.pairs[:, 0]]).max(axis=1) <= step)


def test_an_exhausted_budget_leaves_the_poses_unjoined(wall_scene, robot):
    Q, checker = _wall_problem(wall_scene, robot)
    offered = []

    def link(Qn, pairs):
        offered.append(len(pairs))
        return np.ones(len(pairs), bool)

    res = bridge_components(Q, np.zeros((0, 2), np.int64), range(3), checker, robot.limits,
                            BridgeParams(budget_s=1e-3, seed=2), link)
    assert res.unjoined == ((1, 0), (2, 0)) and res.bridges == 0 and not offered and len(res.nodes) == 0


def test_cut_keeps_the_path_and_bounds_every_step():
    rng = np.random.default_rng(0)
    path = rng.uniform(-2, 2, (5, 7))
    out = cut(path, 0.4)
    assert np.array_equal(out[0], path[0]) and np.allclose(out[-1], path[-1])
    assert np.all(np.abs(np.diff(out, axis=0)).max(axis=1) <= 0.4 + 1e-12)
    for q in path:  # every original waypoint is kept
        assert np.min(np.abs(out - q).max(axis=1)) < 1e-12


def test_cache_key_covers_the_bridge_settings_but_not_the_runtime_fallback(wall_scene, robot):
    key = Roadmap.cache_key(wall_scene, robot)

    def with_(**kw):
        return Roadmap.cache_key(replace(wall_scene, roadmap=replace(wall_scene.roadmap, **kw)), robot)

    assert with_(fallback_budget_s=3.0) == key
    assert with_(bridge_budget_s=5.0) != key and with_(planner="RRT") != key


# ------------------------------------------------------------------------------------------ shipped scenes


def test_index_equals_brute_force_on_the_shelf_bridges(shipped_roadmap):
    """The shelf's bridges run into the compartments: boxes around them, brute force over the bridge pairs'
    own check configurations (the whole roadmap's 80k would make this the slowest test in the folder)."""
    _, robot, rm = shipped_roadmap(SHELF)
    bridge = bridge_pairs(rm)
    assert len(bridge) > 0
    rows = np.concatenate([np.arange(rm.sample_offsets[p], rm.sample_offsets[p + 1]) for p in bridge])
    owner = np.repeat(bridge, np.diff(rm.sample_offsets)[bridge])
    tips = robot.fk_batch(rm.sample_q[rows[::5]], "tool")[:, :3, 3]
    rng = np.random.default_rng(7)
    partial = 0
    for trial in range(60):
        box = Box("probe", tuple(rng.uniform(0.05, 0.3, 3)), tuple(rng.choice(tips) + rng.normal(0, 0.1, 3)),
                  tuple(rng.normal(size=4)))
        want = np.unique(owner[ObstacleProbe(robot, box, rm.margin_m).collides(rm.sample_q[rows])])
        got = np.intersect1d(rm.blocked_pairs(box, robot), bridge)
        assert np.array_equal(got, want), f"trial {trial}: {box}"
        partial += 0 < len(want) < len(bridge)
    assert partial > 20


# ------------------------------------------------------------------------------------------ command line


def test_unconnected_pose_fails_compile_and_scene_check_in_one_line(tmp_path, wall_text):
    path = tmp_path / "wall.toml"
    path.write_text(wall_text.replace("seed = 2\n", "seed = 2\nbridge_budget_s = 0.001\n"))
    line = (f"FAIL {path}: roadmap: pose 'right' is not connected to 'left' within 0.001 s of bridging "
            "(also unconnected: home)\n")
    done = _cli("compile", str(path))
    assert done.returncode == 2 and done.stderr == line, done.stderr
    assert "unconnected pre-grasp poses: right, home" in done.stdout
    allowed = _cli("compile", str(path), "--allow-unconnected")
    assert allowed.returncode == 0 and allowed.stderr == "" and allowed.stdout.startswith("loaded ")
    check = _cli("scene", "check", str(path))
    assert check.returncode == 2 and check.stderr == line and check.stdout == ""
    check = _cli("scene", "check", "--allow-unconnected", str(path))
    assert check.returncode == 0 and check.stderr == ""
    assert check.stdout.startswith(f"ok   {path}: ") and check.stdout.endswith("2 of 3 poses unconnected (allowed)\n")


def test_scene_check_compiles_only_when_asked(tmp_path, wall_text):
    path = tmp_path / "wall.toml"
    path.write_text(wall_text)
    cold = _cli("scene", "check", str(path))
    assert cold.returncode == 0 and cold.stdout.endswith("roadmap cache missing, connectivity not checked "
                                                         "(chekhov compile, or scene check --compile)\n")
    assert not (tmp_path / ".cache").exists()
    built = _cli("scene", "check", "--compile", str(path))
    assert built.returncode == 0 and built.stderr == "" and built.stdout.endswith("roadmap (compiled): all 3 poses connected\n")
    warm = _cli("scene", "check", str(path))
    assert warm.returncode == 0 and warm.stdout.endswith("roadmap (cache): all 3 poses connected\n")


def test_compile_summary_reports_the_bridge(tmp_path, wall_text):
    path = tmp_path / "wall.toml"
    path.write_text(wall_text)
    done = _cli("compile", str(path))
    assert done.returncode == 0 and done.stderr == "", done.stderr
    bridging = [l for l in done.stdout.splitlines() if l.startswith("  bridging: ")]
    assert len(bridging) == 1 and "RRTConnect queries" in bridging[0] and " nodes, +" in bridging[0]
    assert "bridging" in next(l for l in done.stdout.splitlines() if l.startswith("  stages: "))


def test_a_check_count_cap_stops_ompl_the_same_way_on_any_machine(wall_scene, robot):
    from chekhov_app.roadmap.sampling_planner import OmplPlanner

    Q, checker = _wall_problem(wall_scene, robot)
    planner = OmplPlanner(checker, robot.limits, "RRTConnect", 0.05)
    starved = planner.solve(Q[1], Q[0], 60.0, 5, max_checks=20)
    assert not starved.success and starved.collision_checks < 200  # stopped at the first iteration past 20
    a, b = (planner.solve(Q[1], Q[0], 60.0, 5, max_checks=50_000) for _ in range(2))
    assert a.success and np.array_equal(a.path, b.path) and a.collision_checks == b.collision_checks
    with pytest.raises(ValueError, match=r"^max_checks: expected an integer in \[1, inf\], got 0$"):
        planner.solve(Q[1], Q[0], 1.0, 5, max_checks=0)
