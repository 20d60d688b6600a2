"""Real headless Chromium on the live page: it loads and renders the arm where the server poses it, the arm
streams at frame rate, and a mouse drag of an obstacle gizmo changes the status line and the drawn plan.

Screenshots go to tests/ui/artifacts/ (or $CHEKHOV_UI_ARTIFACTS)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from . import _browser as br
from ._scenario import prepare_toggle, settle

pytestmark = [pytest.mark.browser, pytest.mark.skipif(br.missing() is not None, reason=br.missing() or "")]
ARTIFACTS = Path(os.environ.get("CHEKHOV_UI_ARTIFACTS", Path(__file__).parent / "artifacts"))


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = br.launch(p)
        yield b
        b.close()


def _shot(page, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / name
    page.screenshot(path=str(path))
    print(f"screenshot: {path}")
    return path


def _not_blank(path: Path) -> None:
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB"), float)
    canvas = img[100:700, 100:850]  # the 3D view, left of the control panel
    assert canvas.std() > 20, "the canvas looks blank"


@pytest.fixture
def graph_app(wb):
    """The preview flying roadmap paths (no shortcut): the drag scenario needs a plan of two or more segments."""
    from chekhov_app.ui import KinematicPreviewDriver, WorkbenchApp

    a = WorkbenchApp(wb, port=0, driver=KinematicPreviewDriver(wb, shortcut=0)).start()
    yield a
    a.stop()


def test_page_renders_the_arm_where_the_server_poses_it(app, browser):
    app.set_loop(True)  # the arm keeps moving however long the page takes to load (a held arm sends nothing)
    app.request_run("pick_and_place")
    assert app.wait_idle(20)
    page = br.open_workbench(browser, app.url)
    try:
        time.sleep(0.5)
        rate = br.arm_frame_rate(page, 1.5)
        print(f"arm poses rendered per second in the browser: {rate:.1f} (server frame loop {app.frame_rate_hz:.1f} Hz)")
        # smoke bounds only: the server streams at 60 Hz; software WebGL on a shared 2-core box renders a few fps
        assert app.frame_rate_hz > 20 and rate > 1
        app.request_pause(True)
        assert app.wait_idle(10)
        q = app.arm.q  # the pose the server last sent (the arm may have moved until the pause took effect)
        pos, _ = app.arm.body_poses(q)
        want = pos[app.arm.body_names.index("link4")]
        deadline = time.monotonic() + 5.0  # software WebGL renders a few frames per second under load
        while True:
            got = br.node_world_position(page, "/arm/link4")
            if np.allclose(got, want, atol=1e-4) or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        np.testing.assert_allclose(got, want, atol=1e-4)
        triangles = page.evaluate("() => window.__viserTestpoints.rendererInfo.render.triangles")
        assert triangles > 5000
        _not_blank(_shot(page, "workbench_loaded.png"))
    finally:
        page.close()


def test_mouse_drag_of_a_gizmo_replans_and_redraws(graph_app, browser):
    app = graph_app
    toggle = prepare_toggle(app)
    page = br.open_workbench(browser, app.url)
    try:
        time.sleep(0.3)
        status0, plan0 = br.status_text(page), br.plan_signature(page)
        seq0 = app.wb.last_report.seq
        scale = float(app.obstacles.gizmos[toggle.box].scale)
        drag = br.GizmoDrag(page, f"/movable/{toggle.box}", scale, axis=toggle.axis)
        drag.precompute([0.0, toggle.distance_m])
        drag.press()
        drag.move_to(toggle.distance_m, steps=8)
        drag.release()
        settle(app)  # the executive replans on its own thread: wait until its new plan is drawn
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and (br.status_text(page) == status0 or br.plan_signature(page) == plan0):
            time.sleep(0.05)
        status1, plan1 = br.status_text(page), br.plan_signature(page)
        box = np.array(app.wb.obstacles[toggle.box].position)
        assert abs(box[toggle.axis] - toggle.b[toggle.axis]) < 0.03, "the drag did not carry the box to B"
        assert app.wb.last_report.seq > seq0 and status1 != status0 and status1 == app.status_text
        assert plan1 != plan0 and tuple(app.plan.nodes) != toggle.plan_nodes
        _not_blank(_shot(page, "workbench_after_drag.png"))
    finally:
        page.close()


def _replan_seq(text: str) -> int:
    import re

    m = re.match(r"replan (\d+):", text)
    return int(m.group(1)) if m else -1


def test_a_box_added_in_one_page_shows_as_a_new_replan_line_in_the_other(app, browser):
    """Two browsers share one world: Add box clicked in page A is a new replan line (and a new box) in page B."""
    app.request_run("pick_and_place")
    assert app.wait_idle(30)
    a = br.open_workbench(browser, app.url, timeout_ms=120000)
    b = br.open_workbench(browser, app.url, timeout_ms=120000)
    try:
        line0 = br.wait_until(lambda: br.status_line(b), "page B's status line", 60)
        seq0 = _replan_seq(line0)
        boxes0 = set(app.wb.obstacles)
        add = br.gui_button(a, "Add box")
        add.wait_for(state="visible", timeout=60000)
        add.click()
        line = br.wait_until(lambda: (t := br.status_line(b)) and _replan_seq(t) > seq0 and t,
                             "a new replan line in page B", 90)
        (new,) = br.wait_until(lambda: set(app.wb.obstacles) - boxes0, "the box in the workbench", 30)
        br.wait_until(lambda: br.has_scene_node(b, f"/movable/{new}"), "the new box in page B's scene", 90)
        assert app.wb.last_report.event in ("add", "move", "remove") and _replan_seq(line) <= app.wb.last_report.seq
        assert line.startswith("replan ") and " edges, " in line
        _not_blank(_shot(b, "workbench_second_client.png"))
    finally:
        a.close()
        b.close()
