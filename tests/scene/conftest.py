"""Shared fixtures of the scene tests: a small valid scene text that every broken snippet starts from."""

from __future__ import annotations

from pathlib import Path

import pytest

BASE = """\
[scene]
name = "base"
description = "small valid scene for the loader tests"

[robot]
mount_position = [0.0, 0.0, 0.75]
mount_yaw = 0.0

[[static]]
name = "table"
type = "box"
size = [1.2, 1.6, 0.05]
position = [0.45, 0.0, 0.725]

[[static]]
name = "post"
type = "cylinder"
radius = 0.03
length = 0.4
position = [0.9, 0.6, 0.95]

[[static]]
name = "ball"
type = "sphere"
radius = 0.05
position = [0.9, -0.6, 0.8]

[[movable]]
name = "crate"
size = [0.12, 0.12, 0.12]
position = [0.55, 0.3, 0.81]

[[pose]]
name = "home"
q = [0.0, -1.9, 0.0, 3.1, 0.0, 0.0, 0.0]

[[pose]]
name = "bin"
q = [0.3, 0.8, 0.0, 1.6, 0.0, 0.7, 0.0]

[roadmap]
samples = 50
neighbors = 6

[[task]]
name = "pick"
start = "home"
duration = [1.0, 20.0]
goals = [
    { pose = "bin", window = [0.5, 8.0] },
    { pose = "home" },
]

[[scenario]]
name = "push"
task = "pick"

[[scenario.disturbance]]
kind = "push"
at_s = 1.0
link = 4
force_n = [20.0, 0.0, 0.0]

[[scenario.disturbance]]
kind = "obstacle_add"
at_s = 1.5
name = "dropped"
size = [0.2, 0.2, 0.2]
position = [0.5, 0.0, 1.0]

[[scenario.disturbance]]
kind = "obstacle_move"
at_s = 2.0
name = "dropped"
position = [0.5, 0.2, 1.0]
duration_s = 0.5
"""


@pytest.fixture
def base() -> str:
    """The text of a small valid scene (no tool poses, so no IK is needed)."""
    return BASE


@pytest.fixture
def write(tmp_path: Path):
    """write(text, name="s.toml") -> Path of a scene file in a fresh folder."""

    def _write(text: str, name: str = "s.toml") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return _write
