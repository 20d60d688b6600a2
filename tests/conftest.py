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


def _mujoco_min_distance(wb, Q):
    """Smallest MuJoCo distance between robot and obstacle geoms over Q (contact margin 5 cm; +inf if none near)."""
    import mujoco

    model = wb.mujoco_model()
    model.geom_margin[:] = 0.05
    data = mujoco.MjData(model)
    names = [model.geom(i).name for i in range(model.ngeom)]
    robot = {i for i, nm in enumerate(names) if not nm.startswith("obstacle_") and nm != "floor" and model.geom_bodyid[i] != 0}
    base = {model.geom(n).id for n in ("wam_base_plate", "wam_base_housing")}
    best = float("inf")
    for q in Q:
        data.qpos[:7] = q
        mujoco.mj_forward(model, data)
        for c in data.contact[: data.ncon]:
            g = {int(c.geom1), int(c.geom2)}
            if len(g & robot) != 1 or g & base:
                continue
            best = min(best, float(c.dist))
    return best


@pytest.fixture(scope="session")
def mujoco_min_distance():
    """MuJoCo's judgement of a motion: ``f(wb, Q)`` -> smallest robot-obstacle distance [m] over configurations Q."""
    return _mujoco_min_distance
