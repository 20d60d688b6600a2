"""OMPL baseline on the real checker: paths valid under an independent segment check, our motion test inside OMPL,
seeded reproducibility and clean failures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from chekhov_app.roadmap.sampling_planner import OmplPlanner, OmplResult, _check_order, plan_ompl
from chekhov_app.collision import CollisionChecker
from chekhov_app.robot import load_robot
from chekhov_app.scene import Box, load_scene

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "wam_table.toml"
RES = 0.05
READY = np.array([0.0, 0.42, 0.0, 2.2, 0.0, 0.52, 0.0])
LEFT_DROP = np.array([1.3, 0.78, 0.0, 1.99, 0.0, 0.37, 0.0])
WALL = Box("wall", (0.3, 0.06, 0.5), (0.47, 0.24, 1.15))  # stands across the tool's straight route READY -> LEFT_DROP


def dense(qa, qb, res: float = RES) -> np.ndarray:
    """Independent of the module: the fewest equal steps with no joint moving more than ``res``, both ends included."""
    qa, qb = np.asarray(qa, float), np.asarray(qb, float)
    n = 1
    while np.max(np.abs(qb - qa)) / n > res:
        n += 1
    return qa + np.linspace(0.0, 1.0, n + 1)[:, None] * (qb - qa)


def segment_ok(checker, qa, qb) -> bool:
    return bool(checker.is_valid_batch(dense(qa, qb)).all())


def assert_valid_path(checker, limits, res: OmplResult, qs, qg) -> None:
    assert res.success, res.status
    P = res.path
    assert P.ndim == 2 and P.shape[1] == 7 and len(P) >= 2
    np.testing.assert_array_equal(P[0], qs)
    np.testing.assert_array_equal(P[-1], qg)
    assert all(limits.within_position(q) for q in P)
    for a, b in zip(P[:-1], P[1:]):
        assert segment_ok(checker, a, b), "a returned segment collides at the check resolution"


class Recorder:
    """The real checker, recording every configuration it is asked about."""

    def __init__(self, checker):
        self.checker, self.seen = checker, []

    def is_valid(self, q) -> bool:
        self.seen.append(np.array(q, float))
        return self.checker.is_valid(q)

    def is_valid_batch(self, Q):
        self.seen.extend(np.array(Q, float))
        return self.checker.is_valid_batch(Q)


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCENE)


@pytest.fixture(scope="module")
def robot(scene):
    return load_robot(scene)


@pytest.fixture(scope="module")
def table(robot, scene):
    return CollisionChecker.from_scene(robot, scene)


@pytest.fixture(scope="module")
def walled(robot, scene):
    ck = CollisionChecker.from_scene(robot, scene)
    ck.add_obstacle(WALL)
    return ck


@pytest.fixture(scope="module")
def walled_planner(walled, robot):
    return OmplPlanner(walled, robot.limits, "RRTConnect", RES)


def test_free_space_simplifies_to_the_straight_segment(robot):
    free = CollisionChecker(robot, (), floor=False)  # nothing but the arm itself
    assert segment_ok(free, READY, LEFT_DROP)
    res = plan_ompl(free, robot.limits, READY, LEFT_DROP, seed=1)
    assert_valid_path(free, robot.limits, res, READY, LEFT_DROP)
    assert len(res.path) == 2
    assert res.raw_waypoints >= 2 and res.planner == "RRTConnect" and res.status == "exact solution"
    assert res.total_s >= res.solve_s + res.simplify_s and res.collision_checks > 0
    assert not res.path.flags.writeable


def test_plans_around_a_box(walled, robot, walled_planner):
    assert walled.is_valid(READY) and walled.is_valid(LEFT_DROP)
    assert not segment_ok(walled, READY, LEFT_DROP), "the wall must block the straight route"
    for seed in (0, 1):
        res = walled_planner.solve(READY, LEFT_DROP, time_limit_s=10.0, seed=seed)
        assert_valid_path(walled, robot.limits, res, READY, LEFT_DROP)
        assert len(res.path) >= 3
        raw_only = walled_planner.solve(READY, LEFT_DROP, time_limit_s=10.0, seed=seed, simplify=False)
        assert_valid_path(walled, robot.limits, raw_only, READY, LEFT_DROP)
        assert len(raw_only.path) == raw_only.raw_waypoints and raw_only.simplify_s == 0.0
        np.testing.assert_array_equal(raw_only.path[0], res.path[0])


@pytest.mark.parametrize("planner", ["RRT", "PRM"])
def test_other_planners_return_valid_paths(table, robot, planner):
    qg = np.array([0.32, 0.87, 0.0, 1.98, 0.0, 0.29, 0.32])  # near the scene's above_fixture pose
    assert table.is_valid(qg)
    res = plan_ompl(table, robot.limits, READY, qg, planner=planner, time_limit_s=10.0, seed=2, simplify_time_s=0.5)
    assert_valid_path(table, robot.limits, res, READY, qg)
    assert res.planner == planner


def test_invalid_start_and_goal_are_reported_not_raised(table, robot):
    rng = np.random.default_rng(4)
    lim = robot.limits
    bad = next(q for q in rng.uniform(lim.position_lower, lim.position_upper, (500, 7)) if not table.is_valid(q))
    outside = READY.copy()
    outside[3] = lim.position_upper[3] + 0.1
    planner = OmplPlanner(table, lim)
    cases = [(bad, READY, "invalid start: in collision"), (READY, bad, "invalid goal: in collision"),
             (outside, READY, "invalid start: outside the joint limits")]
    for qs, qg, status in cases:
        res = planner.solve(qs, qg, time_limit_s=1.0)
        assert not res.success and res.status == status
        assert res.path.shape == (0, 7) and res.raw_waypoints == 0
    good = planner.solve(READY, LEFT_DROP, time_limit_s=5.0)  # the planner still works afterwards
    assert good.success


def test_unsolved_query_fails_cleanly(walled, robot):
    res = plan_ompl(walled, robot.limits, READY, LEFT_DROP, planner="RRT", time_limit_s=1e-4, seed=0)
    assert not res.success and res.status in ("timeout", "approximate solution")
    assert res.path.shape == (0, 7)


def test_bad_arguments_name_themselves(table, robot):
    with pytest.raises(ValueError, match="planner"):
        OmplPlanner(table, robot.limits, "RRTstar")
    with pytest.raises(ValueError, match="resolution_rad"):
        OmplPlanner(table, robot.limits, resolution_rad=0.0)
    planner = OmplPlanner(table, robot.limits)
    with pytest.raises(ValueError, match="q_start"):
        planner.solve(READY[:6], LEFT_DROP)
    with pytest.raises(ValueError, match="q_goal"):
        planner.solve(READY, np.full(7, np.nan))
    with pytest.raises(ValueError, match="time_limit_s"):
        planner.solve(READY, LEFT_DROP, time_limit_s=0.0)
    with pytest.raises(ValueError, match="seed"):
        planner.solve(READY, LEFT_DROP, seed=-1)


@pytest.mark.parametrize("steps", list(range(0, 130)))
def test_check_order_visits_every_sample_once(steps):
    order = _check_order(steps)
    assert sorted(order.tolist()) == list(range(steps + 1))
    assert order[0] == steps


def test_motion_validator_agrees_with_a_dense_check(walled, robot):
    """Random segments around the wall, many of them with only a few colliding samples, judged three ways:
    the module's Python entry, OMPL's own SpaceInformation.checkMotion (through our C++-side override) and an
    independent all-samples check."""
    rec = Recorder(walled)
    planner = OmplPlanner(rec, robot.limits, "RRTConnect", RES)
    si = planner.space_information
    rng = np.random.default_rng(11)
    lim = robot.limits
    span = lim.position_upper - lim.position_lower
    verdicts, few_bad = [], 0
    for i in range(160):
        qa = np.clip(READY + (LEFT_DROP - READY) * rng.uniform() + rng.normal(0, 0.25, 7), lim.position_lower, lim.position_upper)
        qb = np.clip(qa + rng.normal(0, 0.06, 7) * span * rng.uniform(0.2, 1.0), lim.position_lower, lim.position_upper)
        bad = int((~walled.is_valid_batch(dense(qa, qb))).sum())
        truth = bad == 0
        few_bad += 0 < bad <= 2
        rec.seen.clear()
        assert planner.segment_valid(qa, qb) == truth
        if truth:  # a valid segment is checked at exactly the dense configurations
            seen = np.array(rec.seen)
            ref = dense(qa, qb)
            assert len(seen) == len(ref)
            np.testing.assert_allclose(seen[np.lexsort(seen.T[::-1])], ref[np.lexsort(ref.T[::-1])], atol=1e-12)
        sa, sb = si.allocState(), si.allocState()
        sa[0:7], sb[0:7] = qa.tolist(), qb.tolist()
        assert si.checkMotion(sa, sb) == truth
        verdicts.append(truth)
    assert 0.2 < np.mean(verdicts) < 0.8, "the segments must exercise both outcomes"
    assert few_bad >= 3, "some segments must be blocked by only one or two samples"


def test_same_seed_same_path(walled, robot, walled_planner):
    first = walled_planner.solve(READY, LEFT_DROP, time_limit_s=10.0, seed=5)
    others = [walled_planner.solve(READY, LEFT_DROP, time_limit_s=10.0, seed=s) for s in (6, 7, 8)]
    again = walled_planner.solve(READY, LEFT_DROP, time_limit_s=10.0, seed=5)
    fresh = OmplPlanner(walled, robot.limits, "RRTConnect", RES).solve(READY, LEFT_DROP, time_limit_s=10.0, seed=5)
    for r in (first, again, fresh, *others):
        assert r.success, r.status
    np.testing.assert_array_equal(first.path, again.path)
    np.testing.assert_array_equal(first.path, fresh.path)
    assert first.raw_waypoints == again.raw_waypoints == fresh.raw_waypoints
    assert first.collision_checks == again.collision_checks
    assert any(o.path.shape != first.path.shape or not np.array_equal(o.path, first.path) for o in others), \
        "different seeds never changing the path would mean the seed is not reaching OMPL"
