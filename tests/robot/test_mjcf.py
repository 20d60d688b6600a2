"""MJCF text generation: the mount and limits are written exactly, and bad assets are refused."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from chekhov_app.robot import DEFAULT_MJCF_PATH, Limits
from chekhov_app.robot.mjcf import robot_xml


def test_mount_survives_with_full_precision():
    pos = (1.2345678901234, -0.000123456789, 0.7512345678)
    yaw = 2.123456789012
    m = mujoco.MjModel.from_xml_string(robot_xml(DEFAULT_MJCF_PATH, Limits(), np.array(pos), yaw))
    np.testing.assert_array_equal(m.body("wam_base").pos, pos)
    np.testing.assert_allclose(m.body("wam_base").quat, [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)], atol=1e-16)


def test_defaults_keep_the_asset_pose():
    m = mujoco.MjModel.from_xml_string(robot_xml(DEFAULT_MJCF_PATH, Limits()))
    np.testing.assert_array_equal(m.body("wam_base").pos, [0, 0, 0.75])
    np.testing.assert_array_equal(m.body("wam_base").quat, [1, 0, 0, 0])


def test_irrational_limits_are_exact():
    lim = Limits().with_overrides({"position_upper": [math.pi / 2, 1.9, math.e, 3.0, 1.2, 1.5, 2.0]})
    m = mujoco.MjModel.from_xml_string(robot_xml(DEFAULT_MJCF_PATH, lim))
    np.testing.assert_array_equal(m.jnt_range[:, 1], lim.position_upper)


def test_inertials_keep_the_source_numbers():
    """The text keeps LB's fullinertia verbatim (MjSpec.to_xml would round it to 6 digits)."""
    xml = robot_xml(DEFAULT_MJCF_PATH, Limits())
    assert 'mass="2.17266212"' in xml
    assert 'fullinertia="0.01067491 0.01058659 0.00282036 0.00004503 -0.00135557 -0.00011002"' in xml


@pytest.mark.parametrize(
    "edit,msg",
    [
        (lambda s: s.replace('angle="radian"', 'angle="degree"'), 'angle="radian"'),
        (lambda s: s.replace('name="tool"', 'name="tcp"'), 'no <site name="tool">'),
        (lambda s: s.replace('name="act_j3"', 'name="act3"'), 'no <motor name="act_j3">'),
        (lambda s: s.replace('name="wam_base"', 'name="base"'), 'no <body name="wam_base">'),
        (lambda s: s[:-30], "is not valid XML"),
    ],
)
def test_broken_assets_are_refused(tmp_path, edit, msg):
    bad = tmp_path / "wam.xml"
    bad.write_text(edit(DEFAULT_MJCF_PATH.read_text()))
    with pytest.raises(ValueError, match="mjcf_path: .*" + msg):
        robot_xml(bad, Limits())
