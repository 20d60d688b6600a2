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
                           " return n && n['/arm/link4'] && n['/roadmap/edges/0'] && n['/movable/crate']; }",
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


# ------------------------------------------------------------------------- the real server and its GUI panel


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def chekhov_command() -> list[str]:
    """The ``chekhov`` console script of this environment (what a user types), or ``python -m`` as a fallback."""
    import os
    import sys

    exe = shutil.which("chekhov", path=os.path.dirname(sys.executable)) or shutil.which("chekhov")
    return [exe] if exe else [sys.executable, "-c", "import sys; from chekhov_app.cli import main; sys.exit(main())"]


class Served:
    """``chekhov serve <scene> --port <free>`` as its own process, started in ``cwd`` exactly as a user would (so a
    relative ``scene`` is what the command line gets); output goes to ``log``. Stopped with SIGTERM (its clean exit)."""

    def __init__(self, cwd, scene: str, log, *, timeout_s: float = 600.0):
        import re
        import subprocess

        self.port = free_port()
        self.log = log
        self._out = open(log, "w")
        self.proc = subprocess.Popen([*chekhov_command(), "serve", scene, "--port", str(self.port)], cwd=cwd,
                                     stdout=self._out, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + timeout_s  # the first start of a changed scene compiles its roadmap
        while True:
            m = re.search(r"chekhov serve: open (http://\S+)", self.output())
            if m:
                self.url = m.group(1)
                return
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise AssertionError(f"chekhov serve did not come up (exit {self.proc.returncode}):\n{self.output()[-3000:]}")
            time.sleep(0.2)

    def output(self) -> str:
        with open(self.log, errors="replace") as fh:
            return fh.read()

    def stop(self) -> None:
        import signal
        import subprocess

        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(30)
        self._out.close()


def wait_loaded(page, *, timeout_ms: int = 120000) -> None:
    """Until the page has the arm, the roadmap and the movable boxes (after a goto or a reload)."""
    page.wait_for_function("() => { const n = window.__viserMutable?.nodeRefFromName;"
                           " return n && n['/arm/link4'] && n['/roadmap/edges/0'] && n['/movable/crate']; }",
                           timeout=timeout_ms)
    dismiss_toasts(page)


def wait_until(fn, what: str, timeout_s: float = 90.0, every_s: float = 0.2):
    """Poll ``fn()`` until it returns something truthy; fail naming ``what`` and its last value."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = fn()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what} (last: {value!r})")
        time.sleep(every_s)


_TITLE = """(title) => [...document.querySelectorAll('body *')].find(e => e.tagName !== 'SCRIPT'
  && [...e.childNodes].some(n => n.nodeType === 3 && n.textContent.trim() === title))"""


def open_folder(page, title: str, inside: str, *, timeout_ms: int = 30000) -> None:
    """Expand the GUI folder ``title`` (a click on its title, as a user does) unless the text ``inside`` of it is
    visible already, then wait until it is."""
    shown = page.get_by_text(inside, exact=True).first
    if not shown.is_visible():
        page.get_by_text(title, exact=True).first.click()
    shown.wait_for(state="visible", timeout=timeout_ms)


def gui_input(page, label: str):
    """The input of the GUI row labelled ``label`` (viser's label is not tied to its input, so find it by row)."""
    return page.locator(f"xpath=//label[normalize-space()={_xpath_text(label)}]"
                        "/ancestor::div[contains(@class, 'mantine-Flex-root')][1]//input[not(@type='hidden')]").first


def gui_checkbox(page, label: str):
    return page.get_by_label(label, exact=True)


def gui_button(page, label: str):
    return page.get_by_role("button", name=label, exact=True)


def _xpath_text(text: str) -> str:
    return f"'{text}'" if "'" not in text else "concat('" + text.replace("'", "', \"'\", '") + "')"


def folder_text(page, title: str) -> str:
    """The first paragraph of GUI folder ``title`` as the page shows it (the Status folder: the status line)."""
    return page.evaluate(f"""(title) => {{
      const head = ({_TITLE})(title); if (!head) return '';
      const all = [...document.querySelectorAll('body *')];
      const p = all.slice(all.indexOf(head) + 1).find(e => e.tagName === 'P');
      return p ? p.textContent : '';
    }}""", title)


def status_line(page) -> str:
    return folder_text(page, "Status")


def event_list(page) -> list[str]:
    """The events list as the page shows it, newest first, without the time stamps."""
    return page.evaluate("""() => [...document.querySelectorAll('li')].map(e => e.textContent)
      .filter(t => /^\\d\\d:\\d\\d:\\d\\d /.test(t)).map(t => t.slice(9))""")


def paragraphs(page) -> list[str]:
    return page.evaluate("() => [...document.querySelectorAll('p')].map(e => e.textContent)")


def scene_node_prop(page, node: str, prop: str):
    """A property of scene node ``node`` as the page holds it (e.g. a mesh's ``color``), or None."""
    return page.evaluate("([n, p]) => { const s = window.__viserSceneTree.getState()[n];"
                         " return s ? (s.message.props[p] ?? null) : null; }", [node, prop])


def has_scene_node(page, node: str) -> bool:
    return bool(page.evaluate("(n) => !!window.__viserSceneTree.getState()[n]", node))
