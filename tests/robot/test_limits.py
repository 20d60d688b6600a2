"""Limits value object, and its agreement with the MJCF asset (one set of numbers)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from chekhov_app.robot import DEFAULT_MJCF_PATH, HOME_Q, JOINT_NAMES, Limits
from chekhov_app.robot.limits import FIELD_NAMES


@pytest.fixture(scope="module")
def asset():
    """The raw asset file, compiled by MuJoCo without any of our code in between."""
    return mujoco.MjModel.from_xml_path(str(DEFAULT_MJCF_PATH))


def test_mjcf_joint_ranges_equal_limits_defaults(asset):
    lim = Limits()
    assert tuple(asset.joint(i).name for i in range(asset.njnt)) == JOINT_NAMES
    assert np.all(asset.jnt_limited == 1)
    np.testing.assert_array_equal(asset.jnt_range[:, 0], lim.position_lower)
    np.testing.assert_array_equal(asset.jnt_range[:, 1], lim.position_upper)


def test_mjcf_ctrlrange_equals_torque_limits(asset):
    lim = Limits()
    assert np.all(asset.actuator_ctrllimited == 1)
    np.testing.assert_array_equal(asset.actuator_ctrlrange[:, 0], -lim.torque)
    np.testing.assert_array_equal(asset.actuator_ctrlrange[:, 1], lim.torque)


def test_defaults_are_the_documented_sources():
    lim = Limits()
    np.testing.assert_array_equal(lim.position_lower, [-2.6, -2.0, -2.8, -0.9, -4.76, -1.57, -2.95])
    np.testing.assert_array_equal(lim.position_upper, [2.6, 2.0, 2.8, 3.1, 1.24, 1.57, 2.95])
    np.testing.assert_allclose(lim.velocity, np.pi * np.array([1 / 2, 1 / 3, 2 / 3, 2 / 3, 4 / 3, 4 / 3, 1 / 3]))
    np.testing.assert_array_equal(lim.torque, [150, 125, 40, 60, 5, 5, 2])
    np.testing.assert_array_equal(lim.jerk, 10 * lim.acceleration)
    assert lim.within_position(HOME_Q)


def test_values_are_read_only_and_hashable():
    lim = Limits()
    with pytest.raises(ValueError):
        lim.velocity[0] = 9.0
    assert lim == Limits() and hash(lim) == hash(Limits())
    assert lim != lim.with_overrides({"velocity": [1.0] * 7})


def test_overrides_replace_only_named_fields():
    lim = Limits().with_overrides({"acceleration": [1, 1, 1, 1, 2, 2, 2]})
    np.testing.assert_array_equal(lim.acceleration, [1, 1, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(lim.velocity, Limits().velocity)
    with pytest.raises(ValueError, match="limits: unknown field 'speed'"):
        Limits().with_overrides({"speed": [1] * 7})


@pytest.mark.parametrize(
    "kwargs,msg",
    [
        ({"velocity": [1.0] * 6}, "limits.velocity: expected 7 values"),
        ({"torque": [1, 1, 1, 1, 1, 1, math.nan]}, "limits.torque: values must be finite"),
        ({"jerk": [1, 1, 1, 1, 1, 1, 0]}, "limits.jerk: values must be > 0"),
        ({"position_lower": [3.0] * 7}, "limits.position: every lower bound"),
    ],
)
def test_invalid_limits_name_the_field(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        Limits(**kwargs)


def test_within_and_clip():
    lim = Limits()
    q = np.array([3.0, 0, 0, -1.0, 0, 0, 0])
    assert not lim.within_position(q)
    assert lim.within_position(lim.clip_position(q))
    assert lim.within_position(q, tol=0.5)
    assert set(lim.as_dict()) == set(FIELD_NAMES)
