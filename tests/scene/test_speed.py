"""``[roadmap] speed``: the velocity scaling of scheduled motions. One-line errors naming file, field and value;
saves round-trip it and leave it unwritten at its default; it is not part of the roadmap cache key."""

from __future__ import annotations

from dataclasses import replace

import pytest

from chekhov_app.errors import ChekhovError
from chekhov_app.headless.cli import with_speed
from chekhov_app.planner.schedule import MIN_SPEED as SCHEDULE_MIN_SPEED
from chekhov_app.scene import load_scene, save_scene, scene_to_toml
from chekhov_app.scene.model import MIN_SPEED, RoadmapParams

SCENE = "scenes/wam_table.toml"


def test_min_speed_is_the_schedulers():
    assert MIN_SPEED == SCHEDULE_MIN_SPEED


@pytest.mark.parametrize("text, why", [("1.5", "1.5 is outside [0.05, 1]"), ("0.0", "0.0 is outside [0.05, 1]"),
                                        ('"fast"', 'expected a number, got a string "fast"'),
                                        ("nan", "nan is not a finite number")])
def test_bad_speed_is_one_line_naming_file_field_and_value(tmp_path, text, why):
    p = tmp_path / "s.toml"
    p.write_text(f'[scene]\nname = "s"\n\n[roadmap]\nspeed = {text}\n')
    with pytest.raises(ChekhovError) as e:
        load_scene(p)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and f"roadmap.speed: {why}" in msg


def test_speed_round_trips_and_the_default_stays_unwritten(tmp_path):
    scene = load_scene(SCENE)
    assert scene.roadmap.speed == 1.0 and "speed" not in scene_to_toml(scene)
    slow = replace(scene, roadmap=replace(scene.roadmap, speed=0.4))
    out = tmp_path / "slow.toml"
    save_scene(slow, out)
    assert load_scene(out).roadmap.speed == 0.4 and "speed = 0.4" in out.read_text()
    save_scene(replace(slow, roadmap=replace(slow.roadmap, speed=1.0)), out)
    assert load_scene(out).roadmap.speed == 1.0


def test_speed_is_a_runtime_field_and_the_cli_override_checks_its_range():
    assert "speed" in RoadmapParams.RUNTIME_FIELDS  # a new speed never recompiles the roadmap
    scene = load_scene(SCENE)
    assert with_speed(scene, None) is scene and with_speed(scene, 0.5).roadmap.speed == 0.5
    for bad in (0.0, 1.2, float("nan")):
        with pytest.raises(ChekhovError, match=r"^--speed: "):
            with_speed(scene, bad)
