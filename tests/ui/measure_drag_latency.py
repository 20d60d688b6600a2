"""Measure, through headless Chromium, how long a gizmo drag event takes to show up as a new plan on screen.

    python tests/ui/measure_drag_latency.py [SCENE] [--moves 40] [--screenshot docs/workbench.png]

Protocol: the arm is paused at the start of a plan with >= 2 segments (``_scenario.prepare_toggle``); the
mouse presses the box gizmo's translation arrow and then jumps between A (plan free) and B (segment 1
blocked), one move at a time. For each move the page records performance.now() at the pointermove event
and at the first animation frame in which both the status line and the plan geometry held the new event's
values; the difference is the drag-to-new-plan-visible latency. It also reports the server's frame-loop
rate and how many arm poses per second the page renders while a task runs. Software WebGL (SwiftShader) is
much slower than a GPU, so the browser-side numbers are an upper bound for a real desktop.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).absolute().parent
ROOT = HERE.parents[1]
sys.path[:0] = [str(ROOT), str(HERE)]  # a script next to the tests: the package and the harness

import _browser as br  # noqa: E402
from _scenario import prepare_toggle  # noqa: E402


def measure(scene: Path, moves: int, screenshot: Path | None, settle_s: float = 1.0, driver: str = "preview") -> dict:
    from playwright.sync_api import sync_playwright

    from chekhov_app.workbench import Workbench

    t0 = time.perf_counter()
    wb = Workbench.from_scene(scene, defer_restore=True, progress=False)
    print(f"{scene}: roadmap {wb.roadmap_source}, {len(wb.nodes)} nodes, {len(wb.edges)} edges "
          f"({time.perf_counter() - t0:.1f} s)")
    app = _app(wb, driver)
    out: dict = {}
    try:
        with sync_playwright() as p:
            browser = br.launch(p)
            # 1. streaming: a task runs, the page renders the arm as poses arrive
            app.set_loop(True)
            app.request_run(wb.scene.tasks[0].name)
            app.wait_idle(30)
            page = br.open_workbench(browser, app.url)
            time.sleep(settle_s)
            out["browser_arm_fps"] = br.arm_frame_rate(page, 3.0)
            if screenshot is not None:  # a moment of the task with the plan, its tube and a blocked box in view
                _stage_screenshot(app)
                time.sleep(2.0)
            out["server_frame_hz"] = app.frame_rate_hz
            if screenshot is not None:
                screenshot.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(screenshot))
                print(f"screenshot: {screenshot}")
            page.close()
            app.stop()
            # 2. drag latency, on a fresh workbench with the arm at rest at home
            wb = Workbench.from_scene(scene, defer_restore=True, progress=False)
            app = _app(wb, driver)
            toggle = prepare_toggle(app)
            page = br.open_workbench(browser, app.url)
            time.sleep(settle_s)
            br.install_probe(page)
            drag = br.GizmoDrag(page, f"/movable/{toggle.box}", float(app.obstacles.gizmos[toggle.box].scale),
                                axis=toggle.axis)
            drag.precompute([0.0, toggle.distance_m])
            drag.press()
            lat, lat_plan, missed = [], [], 0
            server_ms = []
            for k in range(moves):
                target = toggle.distance_m if k % 2 == 0 else 0.0
                n0 = len(br.probe(page)["changes"])
                seq0 = app.wb.last_report.seq if app.wb.last_report else 0
                drag.move_to(target)
                deadline = time.monotonic() + 3.0
                hit = None
                while time.monotonic() < deadline:
                    ch = br.probe(page)["changes"][n0:]
                    rep = app.wb.last_report
                    if rep is not None and rep.seq > seq0 and app.worker.pending == 0:
                        want = app.status_text
                        hit = next((c for c in ch if c["status"] == want), None)
                        if hit is not None:
                            break
                    time.sleep(0.01)
                if hit is None:
                    missed += 1
                    continue
                ms = hit["t"] - hit["pointer"]
                lat.append(ms)
                server_ms.append(app.metrics.ui_ms[-1])
                if any(c["planChanged"] for c in br.probe(page)["changes"][n0:] if c["t"] <= hit["t"]):
                    lat_plan.append(ms)
                time.sleep(0.12)  # let viser's 50 ms client-side drag throttle reopen
            drag.release()
            page.close()
            browser.close()
        out["ws_ms"] = _ws_latencies(app, toggle, moves)
        out.update(moves=moves, measured=len(lat), missed=missed, plan_changed=len(lat_plan),
                   p50_ms=br.percentile(lat, 50), p95_ms=br.percentile(lat, 95), max_ms=max(lat) if lat else float("nan"),
                   plan_p95_ms=br.percentile(lat_plan, 95), server_p50_ms=br.percentile(server_ms, 50),
                   server_p95_ms=br.percentile(server_ms, 95))
    finally:
        app.stop()
    return out


def _app(wb, driver: str):
    from chekhov_app.ui import ExecutiveDriver, KinematicPreviewDriver, WorkbenchApp

    arm = ExecutiveDriver(wb) if driver == "executive" else KinematicPreviewDriver(wb.mujoco_model(), wb.home_q)
    return WorkbenchApp(wb, port=0, driver=arm).start()


def _stage_screenshot(app) -> None:
    """Put the crate into the fixture-to-bin route so the picture shows blocked (red) edges and a detour."""
    app.request_move("crate", (0.5, -0.1, 0.95))  # between the fixture and the bin, like the box_drop scenario
    app.wait_idle(30)


def _ws_latencies(app, toggle, moves: int) -> list[float]:
    """The same toggle from a bare websocket client: event sent -> status update received (no rendering)."""
    import asyncio

    from _wsclient import ViserWsClient

    async def run() -> list[float]:
        out = []
        async with ViserWsClient(app.port) as c:
            uuid = next(m["uuid"] for m in c.messages if m.get("type") == "GuiMarkdownMessage"
                        and m["props"]["_markdown"].startswith(("replan", "ready")))
            for k in range(moves):
                n0 = len(c.messages)
                pos = toggle.a if k % 2 else toggle.b
                t0 = time.perf_counter()
                await c.send("TransformControlsUpdateMessage", name=f"/movable/{toggle.box}", owner="",
                             position=tuple(map(float, pos)), wxyz=(1.0, 0.0, 0.0, 0.0))
                await c.wait_for(lambda m: m.get("uuid") == uuid and "_markdown" in m.get("updates", {}), start=n0)
                out.append((time.perf_counter() - t0) * 1e3)
                await asyncio.sleep(0.12)
        return out

    return asyncio.run(run())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", type=Path, nargs="?", default=ROOT / "scenes" / "wam_table.toml")
    ap.add_argument("--moves", type=int, default=40)
    ap.add_argument("--screenshot", type=Path, default=None, help="save a screenshot of the running task here")
    ap.add_argument("--driver", choices=("preview", "executive"), default="preview")
    args = ap.parse_args(argv)
    if br.missing():
        print(f"cannot measure: {br.missing()}", file=sys.stderr)
        return 2
    r = measure(args.scene, args.moves, args.screenshot, driver=args.driver)
    print(f"driver: {args.driver}")
    print(f"server frame loop: {r['server_frame_hz']:.1f} Hz; arm poses rendered by headless Chromium: "
          f"{r['browser_arm_fps']:.1f} /s")
    print(f"drag event -> new status + plan visible: p50 {r['p50_ms']:.1f} ms, p95 {r['p95_ms']:.1f} ms, "
          f"max {r['max_ms']:.1f} ms over {r['measured']} of {r['moves']} moves ({r['missed']} missed); "
          f"plan changed on {r['plan_changed']} (p95 {r['plan_p95_ms']:.1f} ms)")
    print(f"server side (event received -> plan and views sent): p50 {r['server_p50_ms']:.1f} ms, "
          f"p95 {r['server_p95_ms']:.1f} ms")
    ws = r["ws_ms"]
    print(f"websocket client (event sent -> new status received, no rendering): p50 {br.percentile(ws, 50):.1f} ms, "
          f"p95 {br.percentile(ws, 95):.1f} ms, max {max(ws):.1f} ms over {len(ws)} moves")
    return 0


if __name__ == "__main__":
    sys.exit(main())
