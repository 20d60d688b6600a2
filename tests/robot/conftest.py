from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from chekhov_app.robot import Limits, load_robot

#: A deliberately awkward mount: off-origin, yawed, with many significant digits.
MOUNT_POSITION = (0.4123456789, -0.2718281828, 0.8314159265)
MOUNT_YAW = 0.7853981634 + 0.3


def scene_with(**robot_fields) -> SimpleNamespace:
    """The duck-typed scene load_robot reads: only ``scene.robot.<field>``."""
    return SimpleNamespace(robot=SimpleNamespace(**robot_fields))


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session")
def mounted_robot():
    return load_robot(scene_with(mount_position=MOUNT_POSITION, mount_yaw=MOUNT_YAW, limits=Limits()))


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)


def random_q(rng: np.random.Generator, n: int, limits: Limits | None = None) -> np.ndarray:
    lim = limits or Limits()
    return rng.uniform(lim.position_lower, lim.position_upper, size=(n, 7))
