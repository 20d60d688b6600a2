"""Fixtures shared by every test folder: the default scene and its robot (folders with other scenes override them)."""

import pytest

from chekhov_app.robot import load_robot
from chekhov_app.scene import load_scene

DEFAULT_SCENE = "scenes/wam_table.toml"


@pytest.fixture(scope="module")
def scene():
    return load_scene(DEFAULT_SCENE)


@pytest.fixture(scope="module")
def robot(scene):
    return load_robot(scene)
