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


def _has_robots_extra() -> bool:
    import importlib.metadata as md

    try:
        md.distribution("example-robot-data")
    except md.PackageNotFoundError:
        return False
    return True


HAS_ROBOTS_EXTRA = _has_robots_extra()
#: Tests of the Panda need example-robot-data, the optional ``robots`` extra (~131 MB): they skip without it.
requires_robots = pytest.mark.skipif(
    not HAS_ROBOTS_EXTRA, reason="needs the optional 'robots' extra (example-robot-data): pip install -e '.[robots]'")


@pytest.fixture(scope="session")
def capsule_cache(tmp_path_factory):
    """A capsule-fit cache of this test session only (never the user's ~/.cache)."""
    return tmp_path_factory.mktemp("capsules")


@pytest.fixture(scope="session")
def panda(capsule_cache):
    if not HAS_ROBOTS_EXTRA:
        pytest.skip("needs the optional 'robots' extra (example-robot-data): pip install -e '.[robots]'")
    return load_robot(scene_with(model="panda"), capsule_cache=capsule_cache)


@pytest.fixture(scope="session")
def mounted_panda(capsule_cache):
    if not HAS_ROBOTS_EXTRA:
        pytest.skip("needs the optional 'robots' extra (example-robot-data): pip install -e '.[robots]'")
    return load_robot(scene_with(model="panda", mount_position=MOUNT_POSITION, mount_yaw=MOUNT_YAW),
                      capsule_cache=capsule_cache)
