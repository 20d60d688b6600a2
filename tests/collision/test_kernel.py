"""The numba collision kernel against coal (the oracle) and MuJoCo (the judge), and its checker integration."""

from __future__ import annotations

import subprocess
import sys

import coal
import numpy as np
import pinocchio as pin
import pytest

from chekhov_app.collision import CollisionChecker, ObstacleProbe
from chekhov_app.collision.checker import MIN_SECURITY_MARGIN_M
from chekhov_app.collision.kernel import (BAND_M, INVALID, UNDECIDED, VALID, CollisionKernel, obstacle_row,
                                          random_clutter)
from chekhov_app.robot import load_robot
from chekhov_app.scene import Box, Mesh, load_scene

MARGIN = 0.02


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def cluttered(robot):
    static = random_clutter(14, 5)
    movable = [Box("m0", (0.2, 0.15, 0.1), (0.5, 0.2, 1.2)), Box("m1", (0.1, 0.1, 0.4), (-0.3, 0.5, 1.0))]
    return static, movable, CollisionChecker(robot, static, movable, margin_m=MARGIN)


def _random_q(robot, rng, n):
    return rng.uniform(robot.limits.position_lower, robot.limits.position_upper, (n, robot.model.nq))


def _placements(robot, q):
    gm = robot.geometry_model()
    gd = pin.GeometryData(gm)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, gm, gd)
    return gm, [gd.oMg[i].copy() for i in range(len(gm.geometryObjects))]


def test_forward_kinematics_matches_pinocchio(robot):
    kernel = CollisionKernel(robot, margin_m=MARGIN, self_margin_m=0.0)
    for q in _random_q(robot, np.random.default_rng(0), 200):
        _, oMg = _placements(robot, q)
        H = kernel.geom_poses(q)
        assert max(np.abs(H[g] - M.homogeneous).max() for g, M in enumerate(oMg)) < 1e-12


def test_decisions_equal_coal_on_100k_random_configurations_in_clutter(robot, cluttered):
    """Boxes, spheres, cylinders (static), two movable boxes, the floor and self pairs: every decided state is coal's."""
    _, _, checker = cluttered
    Q = _random_q(robot, np.random.default_rng(1), 100_000)
    states = checker.kernel.classify(Q)
    coal_ok = checker._coal_valid_batch(Q)
    decided = states != UNDECIDED
    assert 0.2 < coal_ok.mean() < 0.9, "the scene must be cluttered enough to exercise both outcomes"
    assert np.mean(~decided) < 1e-3
    for i in np.flatnonzero(decided & ((states == VALID) != coal_ok)):
        near_env = abs(checker.clearance(Q[i]) - MARGIN) < 1e-6
        near_self = abs(checker.self_clearance(Q[i]) - MIN_SECURITY_MARGIN_M) < 1e-6
        assert near_env or near_self, f"config {i}: kernel {states[i]}, coal valid {coal_ok[i]}"
    assert np.array_equal(checker.is_valid_batch(Q[:5000]), coal_ok[:5000])


def _random_shape(kind, rng):
    if kind == "box":
        return coal.Box(*rng.uniform(0.02, 0.4, 3))
    if kind == "sphere":
        return coal.Sphere(float(rng.uniform(0.01, 0.2)))
    return coal.Cylinder(float(rng.uniform(0.01, 0.15)), float(rng.uniform(0.01, 0.5)))


@pytest.mark.parametrize("kind", ["box", "sphere", "cylinder"])
def test_decisions_at_the_margin_equal_coal_for_every_shape_pair(robot, kind):
    """An obstacle placed within 1e-7..1e-2 m of the margin from one random geom (base geoms too), every other geom
    clear of it: the kernel decides as coal does, and leaves few undecided outside the band."""
    rng = np.random.default_rng({"box": 2, "sphere": 3, "cylinder": 4}[kind])
    kernel = CollisionKernel(robot, margin_m=MARGIN, self_margin_m=0.0, min_margin_m=MIN_SECURITY_MARGIN_M)
    req = coal.CollisionRequest()
    req.security_margin = MARGIN
    dreq = coal.DistanceRequest()

    def dist(s, m, shape, tf):
        return coal.distance(s, m, shape, tf, dreq, coal.DistanceResult())

    cases = near = und_far = 0
    while cases < 300:
        q = _random_q(robot, rng, 1)[0]
        gm, oMg = _placements(robot, q)
        geoms = [(o.geometry, coal.Transform3s(M.rotation, M.translation)) for o, M in zip(gm.geometryObjects, oMg)]
        g = int(rng.integers(len(geoms)))
        shape = _random_shape(kind, rng)
        R = pin.Quaternion(*rng.normal(size=4)).normalized().matrix()
        direction = rng.normal(size=3)
        t = oMg[g].translation + 0.8 * direction / np.linalg.norm(direction)
        res = coal.DistanceResult()
        d = coal.distance(geoms[g][0], geoms[g][1], shape, coal.Transform3s(R, t), dreq, res)
        normal = res.getNearestPoint2() - res.getNearestPoint1()
        delta = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-7, -2)
        t = t + (MARGIN + delta - d) * normal / np.linalg.norm(normal)
        tf = coal.Transform3s(R, t)
        if min(dist(s, m, shape, tf) for k, (s, m) in enumerate(geoms) if k != g) < MARGIN + 1e-3:
            continue  # another geom decides: not a test of this pair at the margin
        cases += 1
        gap = dist(*geoms[g], shape, tf) - MARGIN
        near += abs(gap) < 1e-5
        truth = not any(coal.collide(s, m, shape, tf, req, coal.CollisionResult()) for s, m in geoms)
        kernel.set_obstacles([obstacle_row(shape, R, t, True)])
        st = kernel.state(q)
        if st == UNDECIDED:
            und_far += abs(gap) > 1e-4
            continue
        assert (st == VALID) == truth, f"{kind} vs {gm.geometryObjects[g].name}: kernel {st}, coal valid {truth}, gap {gap:.2e}"
    assert near > 0.2 * cases and und_far <= 0.05 * cases


def test_half_space_decisions_at_the_margin_equal_coal(robot):
    """A tilted half-space moved so the arm's lowest point along its normal is 1e-7..1e-2 m from the margin."""
    rng = np.random.default_rng(14)
    kernel = CollisionKernel(robot, margin_m=MARGIN, self_margin_m=0.0, min_margin_m=MIN_SECURITY_MARGIN_M)
    req = coal.CollisionRequest()
    req.security_margin = MARGIN
    dreq = coal.DistanceRequest()
    undecided = 0
    for _ in range(300):
        q = _random_q(robot, rng, 1)[0]
        gm, oMg = _placements(robot, q)
        geoms = [(o.geometry, coal.Transform3s(M.rotation, M.translation)) for o, M in zip(gm.geometryObjects, oMg)]
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        plane = coal.Halfspace(n, 0.0)
        d0 = min(coal.distance(s, m, plane, coal.Transform3s(), dreq, coal.DistanceResult()) for s, m in geoms)
        delta = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-7, -2)
        t = -(MARGIN + delta - d0) * n  # moving the plane by -s n moves every distance by +s
        tf = coal.Transform3s(np.eye(3), t)
        truth = not any(coal.collide(s, m, plane, tf, req, coal.CollisionResult()) for s, m in geoms)
        kernel.set_obstacles([obstacle_row(plane, np.eye(3), t, True)])
        st = kernel.state(q)
        if st == UNDECIDED:  # exact: only inside the band
            undecided += 1
            assert abs(delta) < 2 * BAND_M
            continue
        assert (st == VALID) == truth, f"kernel {st}, coal valid {truth}, delta {delta:.2e}"
    assert undecided < 300 * 0.3


def test_self_decisions_at_the_self_margin_equal_coal(robot):
    """Self margin set within 1e-6..1e-3 m of coal's self clearance: the kernel decides the side correctly."""
    checker = CollisionChecker(robot, margin_m=MARGIN, floor=False)
    index = {a: i for i, a in enumerate(checker._arm_names)}
    pairs = [(index[a], index[b]) for a, b in checker.self_pairs]
    rng = np.random.default_rng(6)
    tested = undecided = 0
    for q in _random_q(robot, rng, 3000):
        d = checker.self_clearance(q)
        if not 2e-3 < d < 0.1:
            continue
        delta = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-5.5, -3)
        kernel = CollisionKernel(robot, pairs, margin_m=MARGIN, self_margin_m=d + delta)
        st = kernel.state(q)
        tested += 1
        if st == UNDECIDED:
            undecided += 1
            continue
        assert st == (INVALID if delta > 0 else VALID), f"self clearance {d:.6f}, delta {delta:.2e}, state {st}"
        if tested == 150:
            break
    assert tested >= 100 and undecided <= 0.05 * tested


def test_kernel_decisions_agree_with_mujoco_contacts(robot, cluttered, mujoco_judge):
    static, movable, checker = cluttered
    judge = mujoco_judge(robot, checker, static, movable, MARGIN)
    Q = _random_q(robot, np.random.default_rng(8), 2000)
    states = checker.kernel.classify(Q)
    bad = 0
    for q, st in zip(Q, states):
        if st == UNDECIDED or (st == VALID) == judge(q):
            continue
        bad += 1
        near = abs(checker.clearance(q) - MARGIN) < 2e-3 or abs(checker.self_clearance(q)) < 2e-3
        assert near, f"kernel state {st} disagrees with MuJoCo away from the margin"
    assert bad <= 0.01 * len(Q)


@pytest.mark.parametrize("margin", [0.0, 0.02])
def test_box_dropped_on_each_geom_centre_is_a_kernel_hit(robot, margin):
    """The coal pitfall (docs/collision.md) case: the kernel itself decides these, and the checker says invalid."""
    rng = np.random.default_rng(12)
    checker = CollisionChecker(robot, (), [Box("drop", (0.05, 0.05, 0.05), (3.0, 3.0, 6.0))], margin_m=margin,
                               self_collision=False, floor=False)
    for trial in range(200):
        size = float(rng.uniform(0.02, 0.3))
        checker.remove_obstacle("drop")
        checker.add_obstacle(Box("drop", (size,) * 3, tuple(rng.uniform(-3, 3, 3) + [0, 0, 6])))
        q = _random_q(robot, rng, 1)[0]
        assert checker.is_valid(q)
        _, oMg = _placements(robot, q)
        g = trial % len(oMg)
        checker.move_obstacle("drop", oMg[g].translation)
        assert checker.kernel.state(q) == INVALID
        assert not checker.is_valid(q) and not checker._coal_valid(q)


def test_all_valid_equals_all_of_is_valid_on_random_segments(robot):
    scene = load_scene("scenes/wam_table.toml")
    checker = CollisionChecker(robot, scene)
    rng = np.random.default_rng(9)
    outcomes = []
    for _ in range(300):
        a, b = _random_q(robot, rng, 2)
        b = a + (b - a) * rng.uniform(0.05, 1.0)
        steps = max(2, int(np.ceil(np.abs(b - a).max() / 0.05)) + 1)
        S = np.linspace(a, b, steps)
        expected = all(checker.is_valid(s) for s in S)
        assert checker.all_valid(S) == expected
        outcomes.append(expected)
    assert 0.05 < np.mean(outcomes) < 0.95
    assert checker.all_valid(np.zeros((0, 7)))


def test_moving_adding_removing_boxes_updates_answers(robot):
    scene = load_scene("scenes/wam_table.toml")
    checker = CollisionChecker(robot, scene)
    table = checker.kernel._obs  # the array a move writes into (a move is O(1): no new table)
    rng = np.random.default_rng(10)
    Q = _random_q(robot, rng, 400)
    for _ in range(20):
        name = str(rng.choice(["crate", "parcel"]))
        position = rng.uniform([-0.6, -0.6, 0.8], [0.8, 0.6, 1.8])
        wxyz = rng.normal(size=4)
        checker.move_obstacle(name, position, wxyz / np.linalg.norm(wxyz))
        assert checker.kernel._obs is table
        fresh = CollisionChecker(robot, scene.static, list(checker.movable.values()), margin_m=checker.margin_m,
                                 allowed_self_pairs=checker.allowed_self_pairs)
        ours = checker.is_valid_batch(Q)
        assert np.array_equal(ours, fresh._coal_valid_batch(Q))
    before = checker.is_valid_batch(Q)
    checker.add_obstacle(Box("wall", (0.05, 2.0, 2.0), (0.45, 0.0, 1.2)))
    with_wall = checker.is_valid_batch(Q)
    assert np.array_equal(with_wall, checker._coal_valid_batch(Q)) and with_wall.sum() < before.sum()
    checker.remove_obstacle("wall")
    assert np.array_equal(checker.is_valid_batch(Q), before)


def test_obstacle_probe_equals_coal(robot):
    rng = np.random.default_rng(11)
    Q = _random_q(robot, rng, 300)
    hits = 0
    for _ in range(10):
        wxyz = rng.normal(size=4)
        box = Box("p", tuple(rng.uniform(0.05, 0.5, 3)), tuple(rng.uniform([-0.6, -0.6, 0.6], [0.8, 0.6, 1.8])),
                  tuple(wxyz / np.linalg.norm(wxyz)))
        probe = ObstacleProbe(robot, box, MARGIN)
        coal_only = CollisionChecker(robot, (), [box], margin_m=MARGIN, self_collision=False, floor=False)
        got = probe.collides(Q)
        assert np.array_equal(got, ~coal_only._coal_valid_batch(Q))
        hits += int(got.sum())
    assert hits > 0


def test_mesh_obstacles_are_left_to_coal_near_their_hull(robot, tmp_path):
    import trimesh

    trimesh.creation.icosphere(subdivisions=1, radius=0.15).export(tmp_path / "ball.stl")
    mesh = Mesh("ball", "ball.stl", (0.4, 0.1, 1.3))
    checker = CollisionChecker(robot, [mesh], margin_m=MARGIN, base_dir=tmp_path)
    Q = _random_q(robot, np.random.default_rng(13), 3000)
    states = checker.kernel.classify(Q)
    assert np.mean(states == UNDECIDED) > 0.01  # near the hull's bounding box: coal decides
    assert np.array_equal(checker.is_valid_batch(Q), checker._coal_valid_batch(Q))


def test_band_and_bad_input(robot):
    kernel = CollisionKernel(robot, margin_m=MARGIN, self_margin_m=0.0)
    assert kernel.band_m == BAND_M
    with pytest.raises(ValueError, match="q"):
        kernel.state(np.zeros(6))
    with pytest.raises(ValueError, match="q"):
        kernel.state(np.full(7, np.inf))
    with pytest.raises(ValueError, match="Q"):
        kernel.classify(np.zeros((3, 6)))
    with pytest.raises(ValueError, match="band_m"):
        CollisionKernel(robot, margin_m=MARGIN, self_margin_m=0.0, band_m=0.0)


def test_first_call_after_construction_does_not_compile():
    """Kernels are compiled (or loaded from numba's cache) at import: a fresh process's first check is fast."""
    code = ("import time, numpy as np\n"
            "from chekhov_app.collision import CollisionChecker\n"
            "from chekhov_app.robot import load_robot\n"
            "from chekhov_app.scene import load_scene\n"
            "scene = load_scene('scenes/wam_table.toml'); checker = CollisionChecker(load_robot(scene), scene)\n"
            "t = time.perf_counter(); checker.is_valid(np.zeros(7)); t1 = time.perf_counter() - t\n"
            "t = time.perf_counter(); checker.is_valid_batch(np.zeros((4, 7))); t2 = time.perf_counter() - t\n"
            "print(t1, t2)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    first, batch = map(float, out.stdout.split())
    assert first < 0.2 and batch < 0.2, out.stdout


def test_box_probe_equals_obstacle_probe_for_any_box():
    """BoxProbe (one kernel kept across boxes, what the planner uses per event) decides as ObstacleProbe does."""
    from chekhov_app.collision import BoxProbe, ObstacleProbe
    from chekhov_app.robot import load_robot
    from chekhov_app.scene import Box, load_scene

    robot = load_robot(load_scene("scenes/wam_table.toml"))
    rng = np.random.default_rng(7)
    probe = BoxProbe(robot, 0.02)
    Q = rng.uniform(robot.limits.position_lower, robot.limits.position_upper, (400, 7))
    hits = 0
    for k in range(12):
        w = rng.normal(size=4)
        box = Box(f"b{k}", tuple(rng.uniform(0.05, 0.5, 3)), tuple(rng.uniform((-0.5, -0.8, 0.8), (1.0, 0.8, 1.8))),
                  tuple(w / np.linalg.norm(w)))
        got = probe.collides(box, Q)
        np.testing.assert_array_equal(got, ObstacleProbe(robot, box, 0.02).collides(Q))
        hits += int(got.sum())
    assert hits > 0
