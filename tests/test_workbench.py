"""The Workbench facade: obstacle deltas against brute force, plans against scipy and MuJoCo, pose authoring."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from chekhov_app import Box, PlanningError, Workbench
from chekhov_app.collision import ObstacleProbe
from chekhov_app.planner import PlanSource
from chekhov_app.scene import load_scene

SCENE = "scenes/wam_table.toml"


@pytest.fixture(scope="module")
def small_table(tmp_path_factory):
    scene = load_scene(SCENE)
    return replace(scene, roadmap=replace(scene.roadmap, samples=120, seed=5))


@pytest.fixture(scope="module")
def compiled(small_table, tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    wb = Workbench(small_table, cache_dir=cache)
    return small_table, cache, wb.roadmap


@pytest.fixture()
def wb(compiled):
    scene, cache, rm = compiled
    return Workbench(scene, roadmap=rm)


def _brute_blocked(wb, boxes):
    rm = wb.roadmap
    out = set()
    for box in boxes:
        probe = ObstacleProbe(wb.robot, box, wb.margin_m)
        for p in range(len(rm.pairs)):
            if probe.collides(rm.pair_samples(p)).any():
                out.update(int(e) for e in np.flatnonzero(rm.edge_pair == p))
    return np.array(sorted(out), np.int64)


def _random_box(rng, name, size=None):
    s = float(rng.uniform(0.1, 0.35)) if size is None else size
    pos = (float(rng.uniform(0.1, 0.9)), float(rng.uniform(-0.6, 0.6)), float(rng.uniform(0.8, 1.5)))
    q = rng.normal(size=4)
    return Box(name, (s, s, s), pos, tuple(q / np.linalg.norm(q)))


def _scipy_cost(wb, s, t):
    w = wb.edge_weights()
    f = np.isfinite(w)
    e = wb.edges
    n = len(wb.nodes)
    return dijkstra(csr_matrix((w[f], (e[f, 0], e[f, 1])), shape=(n, n)), indices=s)[t]


def test_scene_obstacles_are_loaded(wb, compiled):
    scene = compiled[0]
    assert set(wb.obstacles) == {b.name for b in scene.movable}
    assert np.array_equal(wb.blocked_edges(), _brute_blocked(wb, scene.movable))


@pytest.mark.parametrize("defer", [False, True])
def test_moves_update_only_the_delta_and_match_brute_force(compiled, defer):
    scene, _, rm = compiled
    wb = Workbench(scene, roadmap=rm, restore="manual" if defer else "inline")
    rng = np.random.default_rng(11)
    wb.set_active("home", "above_bin")
    wb.add_obstacle(_random_box(rng, "probe"))
    for _ in range(6):
        before = set(wb.blocked_edges().tolist())
        box = _random_box(rng, "probe", size=float(wb.obstacles["probe"].size[0]))
        r = wb.move_obstacle("probe", box.position, box.wxyz)
        after = set(wb.blocked_edges().tolist())
        assert set(r.blocked.tolist()) == after - before and set(r.freed.tolist()) == before - after
        assert np.array_equal(wb.blocked_edges(), _brute_blocked(wb, wb.obstacles.values()))
        s, t = wb.node_names["home"], wb.node_names["above_bin"]
        ref = _scipy_cost(wb, s, t)
        assert (r.active_cost == ref) if not np.isfinite(ref) else r.active_cost == pytest.approx(ref, abs=1e-5)
        assert (r.restore_s is None) == defer
        if np.isfinite(ref):
            w = wb.edge_weights()
            path = r.active_path
            assert path[0] == s and path[-1] == t
            assert sum(w[wb.roadmap.edges.tolist().index([a, b])] for a, b in zip(path, path[1:])) == pytest.approx(ref, abs=1e-5)
        assert r.summary().startswith(f"replan {r.seq}: {r.edges_changed} edges, ")
    wb.restore_all_pairs()
    D = wb.graph.distances()
    w = wb.edge_weights()
    f = np.isfinite(w)
    n = len(wb.nodes)
    ref = dijkstra(csr_matrix((w[f], (wb.edges[f, 0], wb.edges[f, 1])), shape=(n, n)))
    np.testing.assert_allclose(D, ref, atol=1e-4)
    wb.remove_obstacle("probe")
    assert np.array_equal(wb.blocked_edges(), _brute_blocked(wb, wb.obstacles.values()))


def test_plans_are_optimal_and_their_references_collision_free(compiled, mujoco_min_distance):
    """Each box sits on the free plan's tool path, so the replan must go around it; MuJoCo judges the result."""
    scene, _, rm = compiled
    wb = Workbench(scene, roadmap=rm)
    rng = np.random.default_rng(3)
    names = list(wb.node_names)
    checked = fallbacks = 0
    for k in range(14):
        a, b = (str(x) for x in rng.choice(names, 2, replace=False))
        _, Q0 = wb.plan(b, start=a).sample(0.05)
        mid = wb.robot.fk(Q0[len(Q0) // 2])[:3, 3]
        s = float(rng.uniform(0.08, 0.2))
        wb.add_obstacle(Box(f"b{k}", (s, s, s), tuple(mid + rng.uniform(-0.05, 0.05, 3))))
        graph_cost = _scipy_cost(wb, wb.node_names[a], wb.node_names[b])
        try:
            plan = wb.plan(b, start=a)
        except PlanningError as err:  # the graph is cut and the sampling fallback found no way either
            assert err.reason in ("blocked", "no_path_found") and not np.isfinite(graph_cost)
            wb.remove_obstacle(f"b{k}")
            continue
        if np.isfinite(graph_cost):
            assert plan.source in (PlanSource.GRAPH, PlanSource.LEARNED)
            assert plan.cost == pytest.approx(graph_cost, abs=1e-5)
        else:  # cut graph: the fallback's local tubes, judged by MuJoCo below like any plan
            assert plan.source == PlanSource.FALLBACK and set(plan.edge_ids) == {-1}
            fallbacks += 1
        t, Q = plan.sample(0.01)
        assert np.all(np.diff(t) > 0) and np.allclose(Q[0], wb.nodes[wb.node_names[a]], atol=1e-9)
        assert np.allclose(Q[-1], wb.nodes[wb.node_names[b]], atol=1e-6)
        d = mujoco_min_distance(wb, Q)
        assert d >= 0.5 * wb.margin_m, f"plan {a} -> {b} comes {d:.4f} m from an obstacle in MuJoCo"
        checked += 1
        wb.remove_obstacle(f"b{k}")
    assert checked >= 6
    print(f"{checked} plans judged by MuJoCo, {fallbacks} of them fallback plans on a cut graph")


def test_shortcut_plans_are_faster_keep_every_goal_and_stay_collision_free(compiled, mujoco_min_distance):
    """Shortcuts skip nodes only with checked straight tubes: never slower than the graph plan, never past a goal,
    and (boxes on the free plan's path, as above) MuJoCo finds the executed reference clear of every obstacle."""
    scene, _, rm = compiled
    wb = Workbench(scene, roadmap=rm)
    rng = np.random.default_rng(11)
    names = list(wb.node_names)
    faster = checked = 0
    for k in range(10):
        a, b, c = (str(x) for x in rng.choice(names, 3, replace=False))
        _, Q0 = wb.plan_route([b], start=a, shortcut=30).sample(0.05)
        mid = wb.robot.fk(Q0[len(Q0) // 2])[:3, 3]
        s = float(rng.uniform(0.08, 0.2))
        wb.add_obstacle(Box(f"s{k}", (s, s, s), tuple(mid + rng.uniform(-0.05, 0.05, 3))))
        try:
            graph = wb.plan_route([b, c], start=a)
        except PlanningError:
            wb.remove_obstacle(f"s{k}")
            continue
        short = wb.plan_route([b, c], start=a, shortcut=30)
        assert short.cost <= graph.cost + 1e-9 and short.end_s <= graph.end_s + 1e-6
        assert short.cost == pytest.approx(sum(t.weight(wb.objective) for t in short.tubes))
        faster += short.end_s < graph.end_s - 0.1
        for i, goal in enumerate((b, c)):  # every goal is still visited, in order
            np.testing.assert_allclose(short.waypoints[short.goal_events[i]], wb.nodes[wb.node_names[goal]])
        assert set(short.edge_ids) - set(graph.edge_ids) <= {-1}  # new segments are local tubes
        _, Q = short.sample(0.01)
        d = mujoco_min_distance(wb, Q)
        assert d >= 0.5 * wb.margin_m, f"shortcut plan {a} -> {b} -> {c} comes {d:.4f} m from an obstacle"
        checked += 1
        wb.remove_obstacle(f"s{k}")
    assert checked >= 5 and faster >= 3


def test_off_graph_start_and_goal_are_joined_by_checked_tubes(wb):
    q0 = wb.nodes[wb.node_names["home"]] + 0.02
    qg = wb.nodes[wb.node_names["above_bin"]] - 0.02
    plan = wb.plan(qg, start=q0)
    assert plan.nodes[0] == -1 and plan.nodes[-1] == -1 and plan.edge_ids[0] == -1 and plan.edge_ids[-1] == -1
    np.testing.assert_allclose(plan.waypoints[0], q0)
    np.testing.assert_allclose(plan.waypoints[-1], qg)
    _, Q = plan.sample(0.02)
    assert all(wb.is_valid(q) for q in Q[::5])
    # a tool pose goal goes through IK
    T = wb.robot.fk(wb.nodes[wb.node_names["ready"]])
    p2 = wb.plan(T, start="home")
    np.testing.assert_allclose(wb.robot.fk(p2.waypoints[-1])[:3, 3], T[:3, 3], atol=1e-3)


def test_infeasible_requests_name_their_reason(wb):
    with pytest.raises(PlanningError) as e:
        wb.plan("above_bin", start="home", duration=0.2)
    assert e.value.reason == "deadline_too_short" and "shortest achievable" in str(e.value)
    with pytest.raises(PlanningError) as e:
        wb.plan("nowhere", start="home")
    assert e.value.reason == "unknown_pose"
    goal = wb.nodes[wb.node_names["above_bin"]]
    tool = wb.robot.fk(goal)[:3, 3]
    wb.add_obstacle(Box("cage", (0.5, 0.5, 0.5), tuple(tool)))
    with pytest.raises(PlanningError) as e:
        wb.plan("above_bin", start="home")
    assert e.value.reason in ("blocked",)
    wb.remove_obstacle("cage")
    with pytest.raises(ValueError, match="no movable obstacle 'cage'"):
        wb.remove_obstacle("cage")


def test_windows_and_duration_are_met(wb):
    plan = wb.plan("above_bin", start="home")
    total = plan.duration_s
    p2 = wb.plan("above_bin", start="home", duration=(total + 2.0, total + 3.0))
    assert total + 2.0 - 1e-9 <= p2.duration_s <= total + 3.0 + 1e-9
    for j, tube in enumerate(p2.tubes):
        lo, hi = tube.duration_bounds
        assert lo - 1e-9 <= p2.schedule.durations_s[j] <= hi + 1e-9


def test_authored_pose_joins_graph_and_survives_save(compiled, tmp_path):
    scene, _, rm = compiled
    wb = Workbench(replace(scene, path=tmp_path / "s.toml"), roadmap=rm)
    q = wb.nodes[wb.node_names["ready"]] + np.array([0.05, -0.05, 0.05, 0.0, 0.05, 0.0, 0.05])
    rep = wb.add_pose("new_pose", q)
    assert rep.node == len(wb.nodes) - 1 and len(rep.neighbours) > 0
    plan = wb.plan("new_pose", start="home")
    assert plan.nodes[-1] == rep.node
    assert plan.cost == pytest.approx(_scipy_cost(wb, wb.node_names["home"], rep.node), abs=1e-5)
    # an obstacle on the new edges blocks them too
    blocked = wb.add_obstacle(Box("near", (0.2, 0.2, 0.2), tuple(wb.robot.fk(q)[:3, 3]))).blocked
    assert set(rep.edges.tolist()) & set(blocked.tolist())
    wb.remove_obstacle("near")
    wb.rename_pose("new_pose", "authored")
    assert wb.plan("authored", start="home").nodes[-1] == rep.node
    wb.save_scene()
    again = load_scene(tmp_path / "s.toml")
    np.testing.assert_allclose(again.pose_q("authored"), q)
    wb.remove_pose("authored")
    with pytest.raises(PlanningError):
        wb.plan("authored", start="home")


def test_bad_shortcut_counts_are_one_line_errors(wb):
    for bad in (-1, "3", 2.5, None):
        with pytest.raises(PlanningError) as e:
            wb.plan_route(["above_bin"], start="home", shortcut=bad)
        assert e.value.reason == "bad_input" and str(e.value).startswith("bad_input: shortcut:")


def test_background_restore_under_events_and_plans_from_two_threads(compiled):
    """The default restore runs on a worker thread: obstacle events (one thread) and plans (another) interleave;
    every plan equals scipy on the weights it saw, no call sees a half-applied table, and the final table is exact."""
    import threading
    import time

    scene, _, rm = compiled
    wb = Workbench(scene, roadmap=rm)
    assert wb.restore_mode == "background"
    rng = np.random.default_rng(21)
    names = sorted(wb.node_names)
    wb.add_obstacle(_random_box(rng, "mover", size=0.3))
    errors: list[str] = []
    done = threading.Event()

    def events():
        r = np.random.default_rng(5)
        try:
            for _ in range(60):
                box = _random_box(r, "mover", size=0.3)
                wb.move_obstacle("mover", box.position, box.wxyz)
        except Exception as err:
            errors.append(f"events thread: {type(err).__name__}: {err}")
        finally:
            done.set()

    checked = [0]

    def plans():
        r = np.random.default_rng(6)
        try:
            while not done.is_set():
                a, b = (str(x) for x in r.choice(names, 2, replace=False))
                with wb.lock:  # the weights the plan saw
                    try:
                        cost = wb.plan(b, start=a, fallback_s=0).cost
                    except PlanningError:
                        cost = np.inf
                    ref = _scipy_cost(wb, wb.node_names[a], wb.node_names[b])
                if not (cost == pytest.approx(ref, abs=1e-5) if np.isfinite(ref) else not np.isfinite(cost)):
                    errors.append(f"{a}->{b}: plan {cost} vs scipy {ref}")
                checked[0] += 1
        except Exception as err:  # a crash in the thread must fail the test, not only warn
            errors.append(f"plans thread: {type(err).__name__}: {err}")

    threads = [threading.Thread(target=events), threading.Thread(target=plans)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors[:3]
    assert checked[0] > 0  # plans did interleave with the events
    deadline = time.monotonic() + 60  # once the events stop, the worker catches up by itself
    while wb.graph.pending and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not wb.graph.pending and wb.last_restore_s is not None  # the worker did restore
    wb.restore_all_pairs()
    D = wb.graph.distances()
    w = wb.edge_weights()
    f = np.isfinite(w)
    n = len(wb.nodes)
    np.testing.assert_allclose(D, dijkstra(csr_matrix((w[f], (wb.edges[f, 0], wb.edges[f, 1])), shape=(n, n))),
                               atol=1e-4)


def test_a_pose_added_or_removed_is_taken_into_the_all_pairs_table_without_an_obstacle_event(compiled, tmp_path):
    # a vertex change only marks its edges pending; before World.schedule_restore nothing started the background
    # restore after it, so lookups stayed on the single-pair search until the next obstacle event
    import time

    scene, _, rm = compiled
    wb = Workbench(replace(scene, path=tmp_path / "s.toml"), roadmap=rm)  # the default: background restore
    q = wb.nodes[wb.node_names["ready"]] + np.array([0.05, -0.05, 0.05, 0.0, 0.05, 0.0, 0.05])
    for change in (lambda: wb.add_pose("new_pose", q), lambda: wb.remove_pose("new_pose")):
        change()
        deadline = time.monotonic() + 30.0  # a generous smoke bound: the restore of one vertex takes milliseconds
        while wb.graph.pending and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not wb.graph.pending
