"""Push bounds of the scene format (chekhov_app/scene/disturbance.py): a scripted wrench the WAM could meet, from its
motor torques; everything past them is refused in one line naming file, field and value."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from chekhov_app import SceneError
from chekhov_app.robot.limits import Limits
from chekhov_app.scene import Push, scene_from_toml
from chekhov_app.scene.disturbance import MAX_FORCE_N, MAX_PUSH_S, MOTOR_TORQUE_NM, TORQUE_MOTOR_FACTOR

DOC = """
[scene]
name = "bounds"

[[pose]]
name = "a"
q = [0.0, 0.4, 0.0, 2.2, 0.0, 0.5, 0.0]

[[task]]
name = "t"
start = "a"
goals = [{ pose = "a" }]

[[scenario]]
name = "shove"
task = "t"

[[scenario.disturbance]]
kind = "push"
at_s = 0.5
"""


def _load(push: str):
    return scene_from_toml(DOC + push, file="s.toml")


def test_the_motor_torques_are_the_wams():
    """The bounds' source: the ctrlrange of every motor in assets/wam/wam.xml, which is also the robot's default."""
    motors = ET.parse("assets/wam/wam.xml").getroot().iter("motor")
    ctrl = [float(m.get("ctrlrange").split()[1]) for m in motors]
    assert tuple(ctrl) == MOTOR_TORQUE_NM == tuple(Limits().torque)


def test_the_500_nm_wrench_is_refused_in_one_line():
    with pytest.raises(SceneError) as info:
        _load("link = 7\nforce_n = [0.0, 0.0, 0.0]\ntorque_nm = [500.0, 500.0, 500.0]\n")
    assert str(info.value) == ('s.toml: scenario[0] "shove".disturbance[0].torque_nm[0]: 500.0 is outside [-4, 4]')


@pytest.mark.parametrize("link", range(1, 8))
def test_torque_up_to_twice_the_links_own_motor(link):
    bound = TORQUE_MOTOR_FACTOR * MOTOR_TORQUE_NM[link - 1]
    at = Push(at_s=0.0, link=link, force_n=(0.0, 0.0, 0.0), torque_nm=(0.0, 0.0, bound))
    assert at.torque_nm == (0.0, 0.0, bound)
    skew = float(bound / np.sqrt(2) * 1.001)  # each component inside, the magnitude past the bound
    with pytest.raises(SceneError) as info:
        _load(f"link = {link}\nforce_n = [0.0, 0.0, 0.0]\ntorque_nm = [{skew!r}, {skew!r}, 0.0]\n")
    msg = str(info.value)
    assert msg.startswith('s.toml: scenario[0] "shove".disturbance[0].torque_nm: |torque| ')
    assert f"on link {link} exceeds {bound:g} N m (twice the J{link} motor's {MOTOR_TORQUE_NM[link - 1]:g} N m)" in msg
    assert msg.endswith(f"([{skew!r}, {skew!r}, 0.0])") and "\n" not in msg


def test_force_magnitude_and_duration():
    assert Push(at_s=0.0, link=4, force_n=(0.0, MAX_FORCE_N, 0.0), duration_s=MAX_PUSH_S).duration_s == MAX_PUSH_S
    with pytest.raises(SceneError) as info:
        _load("link = 4\nforce_n = [800.0, 800.0, 0.0]\n")
    assert str(info.value) == ('s.toml: scenario[0] "shove".disturbance[0].force_n: |force| 1131.37 N exceeds 1000 N '
                               "(8x what the WAM's shoulder motor holds at its 1 m reach) ([800.0, 800.0, 0.0])")
    with pytest.raises(SceneError) as info:
        _load("link = 4\nforce_n = [0.0, 2000.0, 0.0]\n")
    assert str(info.value).endswith("force_n[1]: 2000.0 is outside [-1000, 1000]")
    with pytest.raises(SceneError) as info:
        _load("link = 4\nforce_n = [0.0, 60.0, 0.0]\nduration_s = 10.0\n")
    assert str(info.value) == 's.toml: scenario[0] "shove".disturbance[0].duration_s: 10.0 is outside (0, 2]'


def test_the_shipped_and_tested_shoves_stay_inside():
    """The largest shoves the headless tests script (600 N on links 2-4, 200 N on the wrist, 0.3 s) are valid."""
    for link, f in ((2, 600.0), (4, 600.0), (6, 200.0)):
        assert Push(at_s=0.0, link=link, force_n=(0.0, -f, 0.0), duration_s=0.3).force_n[1] == -f


def _has_robots_extra() -> bool:
    import importlib.metadata as md

    try:
        md.distribution("example-robot-data")
    except md.PackageNotFoundError:
        return False
    return True


PANDA = DOC.replace('name = "bounds"\n', 'name = "bounds"\n\n[robot]\nmodel = "panda"\n').replace(
    "q = [0.0, 0.4, 0.0, 2.2, 0.0, 0.5, 0.0]", "q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]")


@pytest.mark.skipif(not _has_robots_extra(), reason="needs the optional 'robots' extra (example-robot-data)")
def test_push_bounds_come_from_the_scenes_robot():
    """A Panda scene's pushes are bounded by the Panda's motors (87 x4, 12 x3 N m), not the WAM's (5 N m on J5)."""
    push = "link = 5\nforce_n = [0.0, 0.0, 0.0]\ntorque_nm = [0.0, 0.0, 20.0]\n"
    with pytest.raises(SceneError, match=r"torque_nm\[2\]: 20.0 is outside \[-10, 10\]"):
        _load(push)  # the WAM: twice its J5 motor's 5 N m
    scene = scene_from_toml(PANDA + push, file="p.toml")  # the Panda: twice 12 N m
    assert scene.robot.model == "panda" and scene.scenarios[0].disturbances[0].torque_nm == (0.0, 0.0, 20.0)
    with pytest.raises(SceneError) as info:
        scene_from_toml(PANDA + "link = 5\nforce_n = [0.0, 0.0, 0.0]\ntorque_nm = [0.0, 17.0, 17.0]\n", file="p.toml")
    assert str(info.value) == ('p.toml: scenario[0] "shove".disturbance[0].torque_nm: |torque| 24.0416 N m on link 5 '
                               "exceeds 24 N m (twice the J5 motor's 12 N m) ([0.0, 17.0, 17.0])")
    with pytest.raises(SceneError, match=r"torque_nm\[2\]: 200.0 is outside \[-174, 174\]"):
        scene_from_toml(PANDA + "link = 2\nforce_n = [0.0, 0.0, 0.0]\ntorque_nm = [0.0, 0.0, 200.0]\n", file="p.toml")
    # tightening the robot's torque limits (a controller setting) does not change how hard the world may shove it:
    # the bound is the motors' hardware torque (the hardening fuzz holds valid scenes to this)
    tight = PANDA.replace('model = "panda"\n', 'model = "panda"\n[robot.limits]\ntorque = [87.0, 87.0, 87.0, 87.0, 6.0, 12.0, 12.0]\n')
    assert scene_from_toml(tight + push, file="p.toml").scenarios[0].disturbances[0].torque_nm == (0.0, 0.0, 20.0)
    with pytest.raises(SceneError, match=r"torque_nm\[2\]: 30.0 is outside \[-24, 24\]"):
        scene_from_toml(tight + push.replace("20.0]", "30.0]"), file="p.toml")


def test_a_push_outside_a_scene_is_held_to_the_formats_ceiling():
    assert Push(at_s=0.0, link=5, force_n=(0.0, 0.0, 0.0), torque_nm=(0.0, 0.0, 20.0)).torque_nm[2] == 20.0
    with pytest.raises(SceneError, match=r"torque_nm\[0\]: 2000.0 is outside \[-1000, 1000\]"):
        Push(at_s=0.0, link=5, force_n=(0.0, 0.0, 0.0), torque_nm=(2000.0, 0.0, 0.0))
