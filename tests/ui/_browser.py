"""Headless Chromium harness for the workbench page (Debian chromium + playwright, no GPU).

Used by the browser tests and by ``measure_drag_latency.py``. Projection of scene points to the screen goes
through the page's own three.js objects (``window.__viserMutable``), so it includes viser's z-up root
rotation and the live camera; the drag is a real mouse drag on the gizmo's translation arrow.
"""

from __future__ import annotations

import importlib.util
import shutil
import time

FLAGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1280, "height": 800}


def missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    if shutil.which("chromium") is None:
        return "chromium is not installed (apt-get install chromium)"
    if importlib.util.find_spec("playwright") is None:
        return "playwright is not installed (pip install playwright)"
    return None


def launch(p):
    return p.chromium.launch(executable_path=shutil.which("chromium"), headless=True, args=FLAGS)


def open_workbench(browser, url: str, *, timeout_ms: int = 30000):
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(url)
    page.wait_for_function("() => { const n = window.__viserMutable?.nodeRefFromName;"
                           " return n && n['/arm/link4'] && n['/roadmap/edges'] && n['/movable/crate']; }",
                           timeout=timeout_ms)
    dismiss_toasts(page)
    return page


def dismiss_toasts(page) -> None:
    """Hide the "Software WebGL rendering detected" notification (it covers the top-left of the canvas)."""
    page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")


# JS: world (viser, z-up) point in the frame of node `name`, offset `local`, to page pixels.
_PROJECT = """([name, local]) => {
  const m = window.__viserMutable, node = m.nodeRefFromName[name], cam = m.camera;
  const V = cam.position.constructor;
  node.updateWorldMatrix(true, false);
  const p = node.localToWorld(new V(local[0], local[1], local[2])).project(cam);
  const r = m.canvas.getBoundingClientRect();
  return [r.left + (p.x + 1) / 2 * r.width, r.top + (1 - p.y) / 2 * r.height, p.z];
}"""

# JS: position of node `name` in viser's world frame (undo the root's z-up rotation).
_WORLD = """(name) => {
  const m = window.__viserMutable, node = m.nodeRefFromName[name], root = m.nodeRefFromName[''];
  node.updateWorldMatrix(true, false);
  const V = m.camera.position.constructor;
  const p = node.localToWorld(new V(0, 0, 0));
  return root.worldToLocal(p).toArray();
}"""


def screen_point(page, node: str, local=(0.0, 0.0, 0.0)) -> tuple[float, float]:
    x, y, _ = page.evaluate(_PROJECT, [node, list(map(float, local))])
    return x, y


def node_world_position(page, node: str) -> list[float]:
    return page.evaluate(_WORLD, node)


def status_text(page) -> str:
    return page.evaluate("() => [...document.querySelectorAll('p')].map(p => p.textContent)"
                         ".find(t => t.startsWith('replan') || t.startsWith('ready')) || ''")


def plan_signature(page) -> float:
    """A checksum of the plan path points as the page holds them (changes when the drawn plan changes)."""
    return page.evaluate("""() => {
      const e = window.__viserSceneTree.getState()['/plan/path'];
      const pts = e?.message?.props?.points; if (!pts) return -1;
      let s = 0; for (let i = 0; i < pts.length; i++) s += pts[i] * ((i % 97) + 1); return s + pts.length;
    }""")


INSTALL_PROBE = """() => {
  // Per animation frame: record when the status text and the plan geometry first show something new,
  // and when the last pointer event was dispatched. Times are performance.now() ms.
  const w = window; if (w.__probe) return;
  const probe = w.__probe = {pointer: 0, changes: [], status: null, plan: null, armMoves: 0, armLast: null};
  addEventListener('pointermove', () => { probe.pointer = performance.now(); }, true);
  const statusNow = () => [...document.querySelectorAll('p')].map(p => p.textContent)
      .find(t => t.startsWith('replan') || t.startsWith('ready')) || '';
  const planNow = () => { const pts = w.__viserSceneTree.getState()['/plan/path']?.message?.props?.points;
    if (!pts) return -1; let s = 0; for (let i = 0; i < pts.length; i++) s += pts[i] * ((i % 97) + 1); return s + pts.length; };
  const armNow = () => { const n = w.__viserMutable.nodeRefFromName['/arm/link4']; n.updateWorldMatrix(true, false);
                         return n.matrixWorld.elements.slice(12, 15).join(','); };
  probe.status = statusNow(); probe.plan = planNow(); probe.armLast = armNow();
  const tick = (t) => {
    const s = statusNow(), pl = planNow(), a = armNow();
    if (a !== probe.armLast) { probe.armMoves++; probe.armLast = a; }
    if (s !== probe.status || pl !== probe.plan) {
      probe.changes.push({t, pointer: probe.pointer, status: s, planChanged: pl !== probe.plan});
      probe.status = s; probe.plan = pl;
    }
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}"""


def install_probe(page) -> None:
    page.evaluate(INSTALL_PROBE)


def probe(page) -> dict:
    return page.evaluate("() => ({changes: window.__probe.changes.slice(), armMoves: window.__probe.armMoves})")


def arm_frame_rate(page, seconds: float = 2.0) -> float:
    """Distinct arm poses the page rendered per second (server pose stream as seen on screen)."""
    install_probe(page)
    a0 = probe(page)["armMoves"]
    time.sleep(seconds)
    return (probe(page)["armMoves"] - a0) / seconds


class GizmoDrag:
    """A mouse drag on a translation arrow of a transform gizmo: press at 0.9 * scale along local ``axis``,
    then ``move_to(d)`` puts the mouse where the arrow point would be after translating by d metres."""

    def __init__(self, page, gizmo: str, scale: float, axis: int = 0):
        self.page, self.gizmo, self.axis = page, gizmo, axis
        self.grab = [0.0, 0.0, 0.0]
        self.grab[axis] = 0.9 * scale
        self._screen = {}

    def _point(self, d: float) -> tuple[float, float]:
        if d not in self._screen:  # project once, before the gizmo starts moving
            local = list(self.grab)
            local[self.axis] += d
            self._screen[d] = screen_point(self.page, self.gizmo, local)
        return self._screen[d]

    def precompute(self, distances) -> None:
        for d in distances:
            self._point(float(d))

    def press(self) -> None:
        x, y = self._point(0.0)
        self.page.mouse.move(x, y)
        self.page.mouse.down()

    def move_to(self, d: float, steps: int = 1) -> None:
        x, y = self._point(float(d))
        self.page.mouse.move(x, y, steps=steps)

    def release(self) -> None:
        self.page.mouse.up()


def percentile(values, q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(values, float), q)) if len(values) else float("nan")
