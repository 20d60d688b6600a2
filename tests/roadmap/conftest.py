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
