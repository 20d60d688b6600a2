from pathlib import Path

import numpy as np
import pytest

from chekhov_app.robot import load_robot
from chekhov_app.roadmap import Roadmap
from chekhov_app.scene import Box, Pose, RoadmapParams, Scene


def small_scene(samples: int = 40, seed: int = 3) -> Scene:
    table = Box("table", (1.2, 1.6, 0.05), (0.4, 0.0, 0.725))
    post = Box("post", (0.1, 0.1, 0.5), (0.55, 0.45, 1.0))
    poses = (
        Pose.joints("home", (0.0, -0.6, 0.0, 1.8, 0.0, 0.4, 0.0)),
        Pose.joints("left", (0.5, 0.6, 0.0, 1.5, 0.0, 0.8, 0.0)),
        Pose.joints("right", (-0.5, 0.7, 0.0, 1.4, 0.0, 0.7, 0.0)),
    )
    return Scene("small", static=(table, post), poses=poses,
                 roadmap=RoadmapParams(samples=samples, neighbors=6, seed=seed, edge_resolution_rad=0.05))


@pytest.fixture(scope="session")
def make_scene():
    return small_scene


@pytest.fixture(scope="session")
def scene():
    return small_scene()


@pytest.fixture(scope="session")
def robot(scene):
    return load_robot(scene)


@pytest.fixture(scope="session")
def roadmap(scene, robot):
    return Roadmap.compile(scene, robot, executor="serial").attach_robot(robot)


REPO = Path(__file__).resolve().parents[2]
# the WAM's scenes; scenes/panda_*.toml need the robots extra and are compiled in tests/robot/test_panda_scene.py
SHIPPED = sorted((REPO / "scenes").glob("wam_*.toml"))

WALL_TOML = """\
[scene]
name = "wall"
description = "a wall between two poses, a window above it, and too few samples to find the way round"

[[static]]
name = "table"
type = "box"
size = [1.2, 1.6, 0.05]
position = [0.4, 0.0, 0.725]

[[static]]
name = "wall_low"
type = "box"
size = [0.7, 0.02, 0.45]
position = [0.65, 0.0, 0.975]

[[static]]
name = "wall_high"
type = "box"
size = [0.7, 0.02, 0.3]
position = [0.65, 0.0, 1.65]

[[pose]]
name = "left"
q = [0.6, 0.9, 0.0, 1.3, 0.0, 0.6, 0.0]

[[pose]]
name = "right"
q = [-0.6, 0.9, 0.0, 1.3, 0.0, 0.6, 0.0]

[[pose]]
name = "home"
q = [0.0, -0.6, 0.0, 1.8, 0.0, 0.4, 0.0]

[roadmap]
samples = 12
neighbors = 2
seed = 2
"""
"""Without bridging, 'right' and 'home' are cut off from 'left' (seed 2: the 12 samples leave them apart)."""


@pytest.fixture(scope="session")
def wall_text():
    return WALL_TOML


@pytest.fixture(scope="session")
def wall_scene():
    from chekhov_app.scene import scene_from_toml

    return scene_from_toml(WALL_TOML)


@pytest.fixture(scope="session")
def wall_roadmap(wall_scene, robot):
    """The wall scene compiled with bridging (in-process: the bridge pairs go through the same executor API)."""
    return Roadmap.compile(wall_scene, robot, executor="serial").attach_robot(robot)


@pytest.fixture(scope="session")
def shipped_roadmap():
    """shipped_roadmap(path) -> (scene, robot, roadmap), loaded from (or compiled into) the scene's own cache,
    so the whole session -- and the next one -- compiles each shipped scene at most once."""
    from chekhov_app.scene import load_scene

    done = {}

    def get(path):
        if path not in done:
            sc = load_scene(path)
            rb = load_robot(sc)
            done[path] = (sc, rb, Roadmap.load_or_compile(sc, rb)[0].attach_robot(rb))
        return done[path]

    return get
