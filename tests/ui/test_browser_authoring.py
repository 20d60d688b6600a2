"""Pose authoring as a user does it (issue 19), in real headless Chromium against the real ``chekhov serve``.

The server is started the way the README says, from a folder that holds ``scenes/`` and with a *relative* scene
path, on a copy of the test scene in a temporary folder (60 samples, its compiled roadmap copied along, so the
first start loads rather than compiles). Everything is done through the page: the checkbox, a mouse drag of the
tool gizmo, the buttons and text fields; what is checked is what the page shows, the file the save wrote, and
what a restarted server and ``chekhov scene check`` make of it.

Screenshots go to tests/ui/artifacts/ (or $CHEKHOV_UI_ARTIFACTS).
"""

from __future__ import annotations

import difflib
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from chekhov_app.ui.views import GHOST_BAD, GHOST_OK

from . import _browser as br

pytestmark = [pytest.mark.browser, pytest.mark.skipif(br.missing() is not None, reason=br.missing() or "")]
ARTIFACTS = Path(os.environ.get("CHEKHOV_UI_ARTIFACTS", Path(__file__).parent / "artifacts"))
SCENE = "scenes/ui_table.toml"  # relative, as a user types it
GIZMO, GIZMO_SCALE = "/author/tool", 0.2
GHOST = "/ghost/ik/link4"
#: Drags of the tool gizmo along its local y axis (world y at "home", where the arm starts) [m]: within reach
#: (a few tens of cm sideways keep the folded arm's orientation reachable) and beyond it (inside the workspace).
REACHABLE_M = (0.2, -0.2, 0.15, -0.15)
OUT_OF_REACH_M = (-0.9, 0.9, -1.0, 1.0)
HOME_HERE = "tool gizmo on at the arm's tool, where pose \"home\" is; drag it to where the new pose should go"


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = br.launch(p)
        yield b
        b.close()


@pytest.fixture
def workdir(tmp_path, ui_scene_path):
    """``<tmp>/work/scenes/ui_table.toml``: a copy of the test scene and its roadmap cache; the server's cwd."""
    root = tmp_path / "work"
    (root / "scenes").mkdir(parents=True)
    shutil.copy(ui_scene_path, root / SCENE)
    shutil.copytree(ui_scene_path.parent / ".cache", root / "scenes" / ".cache")
    return root


@pytest.fixture
def serve(workdir, tmp_path):
    """start() -> a running ``chekhov serve scenes/ui_table.toml --port <free>`` with cwd = the work folder."""
    running: list[br.Served] = []

    def start() -> br.Served:
        s = br.Served(workdir, SCENE, tmp_path / f"serve-{len(running)}.log")
        running.append(s)
        return s

    yield start
    for s in running:
        s.stop()
        print(f"--- {s.log.name}\n{s.output()[-2000:]}")


def _shot(page, name: str) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / name))


def _said(page, text: str, what: str) -> None:
    """The page's status line and its newest event both say ``text`` (an action's own outcome)."""
    br.wait_until(lambda: br.status_line(page) == text, f"{what}: status line {text!r}")
    br.wait_until(lambda: (br.event_list(page) or [""])[0] == text, f"{what}: newest event {text!r}")


def _gizmo_on(page) -> None:
    br.open_folder(page, "Poses", inside="tool gizmo (live IK)")
    br.gui_checkbox(page, "tool gizmo (live IK)").check()
    _said(page, HOME_HERE, "enabling the tool gizmo")
    br.wait_until(lambda: page.evaluate(f"() => window.__viserMutable.nodeRefFromName['{GIZMO}']?.visible"),
                  "the tool gizmo to show")


def _drag_gizmo(page, candidates) -> float:
    """Drag the tool gizmo's y arrow with the mouse by the first distance in ``candidates`` whose start and end
    points are on the 3D canvas (not under the control panel, not off the page); returns it."""
    drag = br.GizmoDrag(page, GIZMO, GIZMO_SCALE, axis=1)
    drag.precompute([0.0, *candidates])
    on_canvas = "([x, y]) => document.elementFromPoint(x, y)?.tagName === 'CANVAS'"
    if not page.evaluate(on_canvas, list(drag._point(0.0))):
        raise AssertionError("the tool gizmo's arrow is not on the canvas")
    for d in candidates:
        if page.evaluate(on_canvas, list(drag._point(d))):
            drag.press()
            drag.move_to(d, steps=12)
            drag.release()
            return d
    raise AssertionError(f"none of the drags {candidates} ends on the canvas")


def _ik_text(page) -> str:
    """The Poses folder's line about the tool gizmo's spot."""
    return next((t for t in br.paragraphs(page) if t.startswith(("reachable", "out of", "in collision"))), "")


def test_author_a_pose_with_the_mouse_save_it_and_find_it_after_a_restart(browser, serve, workdir):
    original = (workdir / SCENE).read_text()
    server = serve()
    page = br.open_workbench(browser, server.url, timeout_ms=120000)
    try:
        _gizmo_on(page)
        # Adding right away: the gizmo starts on pose "home" (bug 2 of the issue leaked "q_b: equals q_a" here).
        br.gui_button(page, "Add pre-grasp pose").click()
        _said(page, 'error: cannot add pose "pose1": pose "home" is already here; drag the tool gizmo to a new spot '
                    "first", "adding on top of home")

        d = _drag_gizmo(page, REACHABLE_M)
        text = br.wait_until(lambda: (t := _ik_text(page)).startswith("reachable: q = [") and t,
                             f"IK after dragging the gizmo {d:+.2f} m")
        assert br.scene_node_prop(page, GHOST, "color") == list(GHOST_OK), text
        _shot(page, "authoring_dragged.png")

        br.gui_button(page, "Add pre-grasp pose").click()
        added = br.wait_until(lambda: (s := br.status_line(page)).startswith('added pose "pose1" (') and s,
                              "the pose to be added")
        assert re.fullmatch(r'added pose "pose1" \(\d+ edges to the roadmap, \d+ ms\)', added), added
        _said(page, added, "adding pose1")
        br.wait_until(lambda: br.has_scene_node(page, "/roadmap/labels/pose1"), "pose1's label in the 3D view")
        br.wait_until(lambda: br.gui_input(page, "pose").input_value() == "pose1", "pose1 selected in the list")

        br.gui_input(page, "rename to").fill("approach")
        br.gui_button(page, "Rename").click()
        _said(page, 'renamed pose "pose1" to "approach"', "renaming")
        br.wait_until(lambda: br.has_scene_node(page, "/roadmap/labels/approach"), "the renamed label")

        br.gui_button(page, "Save scene").click()
        _said(page, "saved the scene to ui_table.toml", "saving")  # bug 1: was refused as outside the folder
        _shot(page, "authoring_saved.png")

        page.reload()
        br.wait_loaded(page)
        br.wait_until(lambda: br.has_scene_node(page, "/roadmap/labels/approach"), "the pose after a reload")
    finally:
        page.close()

    saved = (workdir / SCENE).read_text()
    a, b = original.splitlines(), saved.splitlines()
    ops = [op for op in difflib.SequenceMatcher(a=a, b=b, autojunk=False).get_opcodes() if op[0] != "equal"]
    assert [op[0] for op in ops] == ["insert"], ops  # bug 3: comments and layout of the rest are untouched
    new = b[ops[0][3]:ops[0][4]]  # the new pose's lines and the blank line that sets them off, nothing else
    lines = [line for line in new if line]
    assert len(new) == 4 and lines[:2] == ["[[pose]]", 'name = "approach"'], new
    assert re.fullmatch(r"q = \[(-?\d+\.\d+(e-?\d+)?, ){6}-?\d+\.\d+(e-?\d+)?\]", lines[2]), new

    server.stop()
    server = serve()  # a fresh process on the saved file (the changed scene compiles its roadmap once)
    page = br.open_workbench(browser, server.url, timeout_ms=120000)
    try:
        br.wait_until(lambda: br.has_scene_node(page, "/roadmap/labels/approach"), "the pose after a restart")
    finally:
        page.close()
    check = subprocess.run([*br.chekhov_command(), "scene", "check", SCENE], cwd=workdir, capture_output=True,
                           text=True, timeout=300)
    assert check.returncode == 0, check.stdout + check.stderr
    assert "8 poses" in check.stdout, check.stdout


def test_dragging_the_gizmo_out_of_reach_turns_the_ghost_red_and_says_why(browser, serve, workdir):
    before = (workdir / SCENE).read_bytes()
    server = serve()
    page = br.open_workbench(browser, server.url, timeout_ms=120000)
    try:
        _gizmo_on(page)
        assert br.scene_node_prop(page, GHOST, "color") == list(GHOST_OK)
        d = _drag_gizmo(page, OUT_OF_REACH_M)
        why = "out of reach: the arm cannot reach the tool gizmo there"
        text = br.wait_until(lambda: (t := _ik_text(page)).startswith(why) and t, f"the reason after dragging {d:+.2f} m")
        assert re.fullmatch(re.escape(why) + r" \(\d+ mm short\); the ghost shows the last reachable pose", text), text
        br.wait_until(lambda: br.scene_node_prop(page, GHOST, "color") == list(GHOST_BAD), "the ghost to turn red")
        _shot(page, "authoring_out_of_reach.png")
        br.gui_button(page, "Add pre-grasp pose").click()
        _said(page, f'error: cannot add pose "pose1": {why}; drag the gizmo back until the ghost is green',
              "adding out of reach")
    finally:
        page.close()
    assert (workdir / SCENE).read_bytes() == before
