"""IK: fk -> ik -> fk round trips with independently measured errors, and the failure reasons."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pinocchio as pin
import pytest

from chekhov_app.robot import POSITION_TOLERANCE_M, ROTATION_TOLERANCE_RAD, IKResult

from .conftest import random_q


def _errors(T, target):
    """Position [m] and rotation angle [rad] between two 4x4 poses, computed with numpy only."""
    pos = float(np.linalg.norm(T[:3, 3] - target[:3, 3]))
    cos = (np.trace(T[:3, :3].T @ target[:3, :3]) - 1.0) / 2.0
    return pos, float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _round_trip(robot, rng, n, *, warm, frame="tool"):
    lim = robot.limits
    successes, times = 0, []
    for q in random_q(rng, n):
        target = robot.fk(q, frame)
        seed = np.clip(q + rng.uniform(-0.3, 0.3, 7), lim.position_lower, lim.position_upper) if warm else None
        t0 = time.perf_counter()
        res = robot.ik(target, seed, frame=frame)
        times.append(time.perf_counter() - t0)
        if not res.success:
            continue
        successes += 1
        assert res.reason is None and res.q.shape == (7,)
        assert lim.within_position(res.q)
        pos, rot = _errors(robot.fk(res.q, frame), target)
        assert pos <= POSITION_TOLERANCE_M and rot <= ROTATION_TOLERANCE_RAD
        assert res.position_error_m == pytest.approx(pos, abs=1e-9)
        assert res.rotation_error_rad == pytest.approx(rot, abs=1e-6)
    return successes / n, float(np.median(times))


def test_cold_round_trip(robot, rng):
    rate, _ = _round_trip(robot, rng, 250, warm=False)
    assert rate >= 0.98


def test_warm_seeded_round_trip(robot, rng):
    rate, median_s = _round_trip(robot, rng, 250, warm=True)
    assert rate >= 0.98
    assert median_s < 0.02  # smoke bound only; measured ~0.2 ms


def test_round_trip_with_mount_and_other_frame(mounted_robot, rng):
    assert _round_trip(mounted_robot, rng, 60, warm=False, frame="flange")[0] >= 0.98
    assert _round_trip(mounted_robot, rng, 60, warm=True, frame="tool")[0] >= 0.98


def test_far_pose_is_unreachable(robot, rng):
    target = robot.fk(random_q(rng, 1)[0])
    target[:3, 3] += (3.0, 0.0, 0.0)
    res = robot.ik(target)
    assert (res.success, res.q, res.reason) == (False, None, "unreachable")
    assert res.position_error_m > 1.0


def test_just_beyond_straight_up_is_unreachable(robot):
    target = robot.fk(np.zeros(7))
    target[2, 3] += 0.01
    res = robot.ik(target)
    assert res.reason == "unreachable" and not res.success


def test_rejecting_check_gives_collision(robot, rng):
    seen = []

    def reject(q):
        seen.append(q)
        return False

    target = robot.fk(random_q(rng, 1)[0])
    res = robot.ik(target, restarts=5, check=reject)
    assert (res.success, res.q, res.reason) == (False, None, "collision")
    assert seen, "the check was never called"
    for q in seen:
        assert not q.flags.writeable and robot.limits.within_position(q)
        pos, rot = _errors(robot.fk(q), target)
        assert pos <= POSITION_TOLERANCE_M and rot <= ROTATION_TOLERANCE_RAD


def test_check_steers_to_an_acceptable_solution(robot):
    """The WAM is redundant: ask for the same pose with J3 forced positive, then negative."""
    target = robot.fk(np.array([0.2, 0.6, 0.8, 1.4, 0.3, 0.7, 0.1]))
    for accept in (lambda q: q[2] > 0.3, lambda q: q[2] < -0.3):
        res = robot.ik(target, check=accept)
        assert res.success and accept(res.q)
        assert _errors(robot.fk(res.q), target)[0] <= POSITION_TOLERANCE_M


def test_pose_reachable_only_past_a_joint_limit(robot):
    """The shoulder-wrist distance depends on J4 alone; J4 = 3.13 folds past the 3.1 rad limit."""
    q = np.array([0.1, 0.4, 0.2, 3.13, 0.3, 0.5, 0.2])
    pin.framesForwardKinematics(robot.model, robot.data, q)
    target = robot.data.oMf[robot.frame_id("tool")].homogeneous
    res = robot.ik(target, restarts=5)
    assert (res.success, res.reason) == (False, "limits")


def test_ik_is_reproducible(robot, rng):
    target = robot.fk(random_q(rng, 1)[0])
    a, b = robot.ik(target), robot.ik(target)
    np.testing.assert_array_equal(a.q, b.q)
    c = robot.ik(target, rng=np.random.default_rng(99))
    assert c.success


def test_result_is_frozen(robot):
    res = robot.ik(robot.fk(np.array([0.1, 0.5, 0.0, 1.2, 0.0, 0.4, 0.0])))
    assert isinstance(res, IKResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.success = False
    with pytest.raises(ValueError):
        res.q[0] = 1.0


def test_pinocchio_se3_pose_is_accepted(robot):
    q = np.array([0.1, 0.5, 0.0, 1.2, 0.0, 0.4, 0.0])
    res = robot.ik(pin.SE3(robot.fk(q)))
    assert res.success


@pytest.mark.parametrize(
    "kwargs,msg",
    [
        ({"pose": np.eye(3)}, "pose: expected shape"),
        ({"pose": np.full((4, 4), np.nan)}, "pose: values must be finite"),
        ({"pose": np.diag([2.0, 1.0, 1.0, 1.0])}, "pose: the 3x3 block is not a rotation"),
        ({"pose": np.diag([-1.0, 1.0, 1.0, 1.0])}, "pose: the 3x3 block is not a rotation"),
        ({"seed": np.zeros(5)}, "seed: expected shape"),
        ({"frame": "nose"}, "frame: unknown frame"),
        ({"restarts": -1}, "restarts"),
        ({"check": 3}, "check"),
        ({"rng": 42}, "rng"),
        ({"position_tolerance_m": 0.0}, "position_tolerance_m"),
    ],
)
def test_bad_ik_input_names_the_argument(robot, kwargs, msg):
    args = {"pose": robot.fk(np.zeros(7))} | kwargs
    with pytest.raises(ValueError, match=msg):
        robot.ik(**args)


def test_tolerances_are_the_documented_defaults():
    assert (POSITION_TOLERANCE_M, ROTATION_TOLERANCE_RAD) == (1e-4, 1e-3)
