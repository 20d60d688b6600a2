"""The compiled motion check equals the numpy one it replaces: same configurations, same order, same verdicts."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.collision import CollisionChecker
from chekhov_app.roadmap.edges import segment_samples
from chekhov_app.roadmap.sampling_planner import _check_order
from chekhov_app.scene import Box


@pytest.fixture(scope="module")
def checker(robot):
    c = CollisionChecker(robot, (Box("table", (1.2, 0.8, 0.05), (0.6, 0.0, 0.72)),), (), margin_m=0.02)
    c.add_obstacle(Box("b", (0.3, 0.3, 0.3), (0.5, 0.2, 1.1)))
    return c


def test_rows_equal_segment_samples_in_check_order(checker, robot):
    rng = np.random.default_rng(5)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    for k in range(400):
        qa = rng.uniform(lo, hi)
        qb = qa + rng.normal(0, 10.0 ** rng.uniform(-4, 0.5), 7)  # from sub-step to many-step segments
        res = (0.05, 0.04, 0.013)[k % 3]
        S = segment_samples(qa, qb, res)
        rows = checker.kernel.segment_rows(qa, qb, res)
        np.testing.assert_array_equal(rows, S[_check_order(len(S) - 1)])  # bit for bit


def test_verdicts_equal_all_valid(checker, robot):
    rng = np.random.default_rng(6)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    verdicts = []
    for _ in range(300):
        qa, qb = rng.uniform(lo, hi), rng.uniform(lo, hi)
        qb = qa + (qb - qa) * rng.uniform(0.02, 1.0)
        S = segment_samples(qa, qb, 0.05)
        ok, rows = checker.segment_valid(qa, qb, 0.05)
        assert rows == len(S)
        assert ok == checker.all_valid(S) == bool(checker.is_valid_batch(S).all())
        verdicts.append(ok)
    assert 0.1 < np.mean(verdicts) < 0.9  # both kinds of segment were tested


def test_bad_input_names_the_argument(checker):
    q = np.zeros(7)
    with pytest.raises(ValueError, match="^qb: expected 7 finite joint angles"):
        checker.segment_valid(q, np.full(7, np.nan), 0.05)
    with pytest.raises(ValueError, match="^resolution_rad: expected a positive step"):
        checker.segment_valid(q, q + 0.1, 0.0)
