"""Shared fixtures: a small copy of the default scene (60 samples, compiled once per session into a temp
cache), a fresh Workbench per test, and a running WorkbenchApp on a free port."""

from __future__ import annotations

from pathlib import Path

import pytest

from chekhov_app.scene import load_scene
from chekhov_app.workbench import Workbench

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = 60


@pytest.fixture(scope="session")
def ui_scene_path(tmp_path_factory) -> Path:
    text = (ROOT / "scenes" / "wam_table.toml").read_text()
    marker = "samples = 300"
    assert marker in text, "the default scene changed its [roadmap] samples line; update tests/ui/conftest.py"
    folder = tmp_path_factory.mktemp("ui_scene")
    path = folder / "ui_table.toml"
    path.write_text(text.replace(marker, f"samples = {SAMPLES}", 1))
    Workbench(load_scene(path), executor="serial")  # compile once into <folder>/.cache
    return path


@pytest.fixture
def make_wb(ui_scene_path):
    def make(**kw) -> Workbench:
        kw.setdefault("defer_restore", True)
        return Workbench(load_scene(ui_scene_path), executor="serial", **kw)

    return make


@pytest.fixture
def wb(make_wb):
    return make_wb()


@pytest.fixture
def app(wb):
    from chekhov_app.ui import WorkbenchApp

    a = WorkbenchApp(wb, port=0).start()
    yield a
    a.stop()


@pytest.fixture
def ui(wb):
    """A started WorkbenchApp without its frame loop (tests drive it), stopped afterwards."""
    from chekhov_app.ui import WorkbenchApp

    a = WorkbenchApp(wb, port=0, frame_loop=False).start()
    yield a
    a.stop()
