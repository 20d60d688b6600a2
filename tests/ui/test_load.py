"""Load: many browsers dragging the movable boxes at once while the executive flies a task in a loop.

The server runs in this process (a WorkbenchApp on the ExecutiveDriver with its real frame loop); the
clients run in a child process (``_load_clients.py``), each on its own websocket, so what this process
measures is the server. Checked: a probe user's action (Add box / Remove box) is answered within 2 s all
through the load, memory stays flat, nothing fails, every update reached the planner, and afterwards the
all-pairs distances equal a from-scratch Dijkstra and the blocked edges equal the index's answer for the
boxes' final poses. ``test_load_quick`` (5 clients, 10 s, small roadmap) runs with the suite, with smoke bounds
only; the full run (20 clients, 60 s, default scene) prints the figures against the targets (met / missed) and
runs only when asked for (it takes ~2 min of a 2-core machine)::

    CHEKHOV_FULL_LOAD=1 python -m pytest tests/ui/test_load.py -m slow -s
    python tests/ui/test_load.py [--clients 20] [--seconds 60]          # the same, as a script

Two probe latencies: click -> the status line of that action (the event processed and shown), and click -> a
status line whose plan is current (no "replanning": the plan drawn is the one for a world including the action).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import psutil
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from chekhov_app.ui import ExecutiveDriver, WorkbenchApp
from chekhov_app.workbench import Workbench

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
CLIENTS = HERE / "_load_clients.py"
BOXES = ("crate", "parcel")
WORKSPACE_LO, WORKSPACE_HI = (0.1, -0.7, 0.8), (0.9, 0.7, 1.4)
PROBE_BOUND_S = 2.0  # smoke bound (CI): every action answered within this
RSS_GROWTH_BOUND_MB = 150.0
#: Targets of the full run (issue 16), printed met / missed, not asserted (timing on a shared machine).
TARGET_PLAN_P95_MS = 150.0
TARGET_EVENTS_PER_S = 30.0
TARGET_FRAME_HZ = 30.0


@dataclass
class LoadResult:
    clients: int
    duration_s: float
    updates_sent: int
    drags: int
    probe_s: list[tuple[str, float]]  # click -> the action's status line
    plan_s: list[tuple[str, float]]  # click -> a status line with the plan current
    probe_failures: list[str]
    probe_sent: list[float]  # time.monotonic() of each probe click (one clock for both processes on Linux)
    rss_mb: list[tuple[float, float]]  # (seconds since the load started, RSS MB), one per second
    frame_hz: list[float]
    submitted: int  # worker jobs submitted during the load (every gizmo callback is one)
    coalesced: int
    obstacle_events: int  # obstacle events the planner processed during the load
    last_pose: dict[str, list] = field(default_factory=dict)  # box -> every client's last [position, wxyz]
    client_errors: list[str] = field(default_factory=list)
    server_errors: list[str] = field(default_factory=list)
    bytes_in_per_client: float = 0.0
    connect_s: float = 0.0
    sim_behind: int = 0  # times the sim thread fell behind real time during the load
    sim_dropped_s: float = 0.0
    sim_s: float = 0.0  # sim seconds simulated during the load
    replans: dict = field(default_factory=dict)

    def window_max(self, t0: float, t1: float) -> float:
        vals = [mb for t, mb in self.rss_mb if t0 <= t < t1]
        return max(vals) if vals else float("nan")

    def summary(self) -> str:
        lat = np.array([s for _, s in self.probe_s]) * 1e3
        plan = np.array([s for _, s in self.plan_s]) * 1e3  # inf: not current before the probe moved on
        censored = int(np.isinf(plan).sum())
        mb = np.array([m for _, m in self.rss_mb])
        w = self.duration_s / 3
        grow = self.window_max(2 * w, self.duration_s + 1) - self.window_max(0.0, w)
        fps = np.array(self.frame_hz[1:] or self.frame_hz)
        return (f"{self.clients} clients x {self.duration_s:.0f} s: {self.updates_sent} updates sent "
                f"({self.updates_sent / self.duration_s:.0f}/s) in {self.drags} drags; worker: {self.submitted} "
                f"submitted, {self.coalesced} coalesced, {self.obstacle_events} obstacle events "
                f"({self.events_per_s:.1f}/s); probe {len(lat)} actions: to status p50 "
                f"{np.percentile(lat, 50):.0f} / p95 {np.percentile(lat, 95):.0f} / max {lat.max():.0f} ms, to plan "
                f"current p50 {_pct(plan, 50):.0f} / p95 {_pct(plan, 95):.0f} / max "
                f"{plan.max():.0f} ms ({censored} not current before the probe's next action); "
                f"RSS {mb.min():.0f}..{mb.max():.0f} MB, last-third max minus first-third max "
                f"{grow:+.1f} MB; frame loop min {fps.min():.0f} / median {np.median(fps):.0f} Hz; sim "
                f"{self.sim_s:.1f} s in {self.duration_s:.1f} s, fell behind {self.sim_behind}x "
                f"({self.sim_dropped_s:.2f} s dropped); replans {self.replans}; "
                f"{self.bytes_in_per_client / 1e6 / self.duration_s:.2f} MB/s to each client; "
                f"connect {self.connect_s:.1f} s")

    @property
    def events_per_s(self) -> float:
        return self.obstacle_events / self.duration_s

    def targets(self) -> list[str]:
        """The issue's targets, each with the figure and met / missed."""
        p95 = _pct(np.array([s for _, s in self.plan_s]) * 1e3, 95)
        fps = min(self.frame_hz[1:] or self.frame_hz)
        rows = [("probe action -> plan current p95", f"{p95:.0f} ms", f"<= {TARGET_PLAN_P95_MS:.0f} ms",
                 p95 <= TARGET_PLAN_P95_MS),
                ("obstacle events processed", f"{self.events_per_s:.1f}/s", f">= {TARGET_EVENTS_PER_S:.0f}/s",
                 self.events_per_s >= TARGET_EVENTS_PER_S),
                ("frame loop (slowest second)", f"{fps:.0f} Hz", f">= {TARGET_FRAME_HZ:.0f} Hz", fps >= TARGET_FRAME_HZ)]
        return [f"target {name}: {got} ({want}): {'met' if ok else 'MISSED'}" for name, got, want, ok in rows]


def _pct(values: np.ndarray, q: float) -> float:
    """Percentile without interpolating (values may hold inf: a probe whose plan was not current in time)."""
    return float(np.percentile(values, q, method="higher")) if len(values) else float("nan")


def _uuid(handle) -> str:
    return handle._impl.uuid  # viser 1.1.1 keeps a widget's wire id here (the protocol is pinned anyway)


def record_errors(app: WorkbenchApp) -> list[str]:
    """Every failure of a UI job or frame, as the app reports it (recorded, then passed on unchanged)."""
    seen: list[str] = []
    report = app._job_failed

    def recording(err: BaseException) -> None:
        seen.append(f"{type(err).__name__}: {err}")
        report(err)

    app.worker._on_error = recording
    app._job_failed = recording
    return seen


def run_load(app: WorkbenchApp, *, clients: int, duration_s: float, rate_hz: float = 20.0, probe_every_s: float,
             seed: int = 0) -> LoadResult:
    """Drive ``app`` with ``clients`` dragging websockets plus one probe for ``duration_s``; sample RSS each second."""
    spec = dict(port=app.port, boxes=list(BOXES), clients=clients, duration_s=duration_s, rate_hz=rate_hz, seed=seed,
                lo=list(WORKSPACE_LO), hi=list(WORKSPACE_HI), probe_every_s=probe_every_s, probe_first_s=1.0,
                probe_wait_s=10.0, plan_wait_s=min(3.0, probe_every_s), status=_uuid(app.status_md), add=_uuid(app.add_box_btn),
                remove=_uuid(app.remove_box_btn), box_dd=_uuid(app.box_dd))
    errors = record_errors(app)
    me = psutil.Process()
    rss: list[tuple[float, float]] = []
    fps: list[float] = []
    started = threading.Event()
    t_start = [0.0]
    stop = threading.Event()

    def sample() -> None:
        started.wait()
        while not stop.wait(max(t_start[0] + len(rss) + 1.0 - time.monotonic(), 0.0)):
            rss.append((time.monotonic() - t_start[0], me.memory_info().rss / 1e6))
            fps.append(app.frame_rate_hz)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    proc = subprocess.Popen([sys.executable, str(CLIENTS), json.dumps(spec)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    stderr: list[str] = []
    drain = threading.Thread(target=lambda: stderr.extend(proc.stderr), daemon=True)
    drain.start()
    w0 = app.worker
    sub0, coal0, ev0 = w0.submitted, w0.coalesced, len(app.metrics.seq)
    snap0 = app.sim.snapshot
    out = None
    try:
        for line in proc.stdout:
            msg = json.loads(line)
            if msg.get("event") == "started":
                t_start[0] = time.monotonic()
                sub0, coal0, ev0 = w0.submitted, w0.coalesced, len(app.metrics.seq)
                snap0 = app.sim.snapshot
                started.set()
            elif msg.get("event") == "done":
                out = msg
        proc.wait(timeout=60)
        snap1 = app.sim.snapshot
    finally:
        stop.set()
        started.set()
        if proc.poll() is None:
            proc.kill()
        sampler.join(5)
        drain.join(5)
    assert out is not None, "the client process did not finish:\n" + "".join(stderr[-30:])
    assert app.wait_idle(30), "the UI worker did not drain after the load"
    last: dict[str, list] = {}
    for d in out["draggers"]:
        for box, pose in d["last"].items():
            last.setdefault(box, []).append(pose)
    client_errors = list(out["errors"]) + [ln for ln in stderr if ln.strip()]
    return LoadResult(clients=clients, duration_s=out["load_s"], updates_sent=sum(d["sent"] for d in out["draggers"]),
                      drags=sum(d["drags"] for d in out["draggers"]),
                      probe_s=[(a, s) for a, s, _, _ in out["probe"]["latencies"]],
                      plan_s=[(a, p) for a, _, _, p in out["probe"]["latencies"]],
                      probe_sent=[t for _, _, t, _ in out["probe"]["latencies"]],
                      probe_failures=out["probe"]["failures"], rss_mb=rss, frame_hz=fps or [app.frame_rate_hz],
                      submitted=w0.submitted - sub0, coalesced=w0.coalesced - coal0,
                      obstacle_events=len(app.metrics.seq) - ev0, last_pose=last, client_errors=client_errors,
                      server_errors=errors,
                      bytes_in_per_client=float(np.mean([d["bytes_in"] for d in out["draggers"]] or [0])),
                      connect_s=out["connect_s"], sim_behind=snap1.behind - snap0.behind,
                      sim_dropped_s=snap1.dropped_s - snap0.dropped_s, sim_s=snap1.sim_s - snap0.sim_s,
                      replans=dict(getattr(app.driver, "replan_stats", dict)()))


def apsp_matches_dijkstra(wb: Workbench) -> float:
    """Max |APSP - Dijkstra| over finite pairs after a restore (asserts the inf pattern is the same)."""
    wb.restore_all_pairs()
    got = wb.graph.distances()
    w = wb.edge_weights()
    e = wb.edges
    ok = np.isfinite(w)
    u, v, ww = e[ok, 0], e[ok, 1], w[ok]
    order = np.lexsort((ww, v, u))  # parallel edges: a sparse matrix would add them, keep the cheapest
    u, v, ww = u[order], v[order], ww[order]
    first = np.ones(len(u), bool)
    first[1:] = (u[1:] != u[:-1]) | (v[1:] != v[:-1])
    assert (ww[first] > 0).all(), "zero-weight edges would vanish from the sparse oracle"
    n = wb.graph.n
    want = dijkstra(csr_matrix((ww[first], (u[first], v[first])), shape=(n, n)), directed=True)
    alive = np.asarray(wb.graph.alive)
    got, want = got[np.ix_(alive, alive)], want[np.ix_(alive, alive)]
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
    fin = np.isfinite(want)
    np.testing.assert_allclose(got[fin], want[fin], rtol=0, atol=1e-4)
    return float(np.abs(got[fin] - want[fin]).max()) if fin.any() else 0.0


def check_after_load(app: WorkbenchApp, res: LoadResult, *, min_probes: int) -> dict:
    """The assertions, on a stopped app (nothing changes the workbench any more)."""
    wb = app.wb
    print("\nload:", res.summary())
    for line in res.targets():
        print("load:", line)
    assert not res.client_errors, res.client_errors[:5]
    assert not res.server_errors, res.server_errors[:5]
    # responsiveness: every probe action answered, each within the bound
    assert not res.probe_failures, res.probe_failures
    assert len(res.probe_s) >= min_probes
    slow = [(a, round(s, 3)) for a, s in res.probe_s if s > PROBE_BOUND_S]
    assert not slow, f"probe actions slower than {PROBE_BOUND_S} s: {slow}"
    # every update reached the planner's queue (each drag also fires start and end)
    assert res.submitted >= res.updates_sent, (res.submitted, res.updates_sent)
    assert res.obstacle_events >= res.duration_s, "the planner processed fewer than one event per second"
    # memory: the last third of the run is not above the first third by more than the bound
    w = res.duration_s / 3
    first, last = res.window_max(0.0, w), res.window_max(2 * w, res.duration_s + 1)
    assert last - first <= RSS_GROWTH_BOUND_MB, f"RSS grew {last - first:.0f} MB ({first:.0f} -> {last:.0f} MB)"
    # newest pose wins: each box ends where one of the clients last put it, and its gizmo agrees
    assert set(wb.obstacles) == set(BOXES), sorted(wb.obstacles)  # the probe removed every box it added
    for name in BOXES:
        box = wb.obstacles[name]
        cands = res.last_pose[name]
        assert any(np.allclose(box.position, p, atol=1e-9) and np.allclose(box.wxyz, q, atol=1e-9) for p, q in cands), \
            f"{name} ended at {box.position}, not at any client's last pose"
        np.testing.assert_allclose(app.obstacles.gizmos[name].position, box.position, atol=1e-9)
    # the all-pairs structure after thousands of deltas equals a fresh recompute
    err = apsp_matches_dijkstra(wb)
    # blocked edges = the index's answer for the final poses, box by box
    # (compiled edges: nodes the fallback learned during the run have edges the index does not hold)
    want = np.unique(np.concatenate([wb.roadmap.blocked_by(b, wb.robot) for b in wb.obstacles.values()]))
    got = np.sort(wb.blocked_edges())
    np.testing.assert_array_equal(got[got < len(wb.roadmap.edges)], want)
    print(f"load: APSP vs Dijkstra max |diff| {err:.2e} over {len(wb.nodes)} nodes; blocked edges {len(want)} "
          f"= union of blocked_by for {sorted(wb.obstacles)}; apsp counts {wb.graph.apsp.counts()}")
    return {"apsp_max_abs_diff": err, "blocked": len(want)}


def assert_clean_log(capfd) -> None:
    """Nothing in this process's stdout/stderr (viser's threads, asyncio, the app) reported a failure."""
    out, err = capfd.readouterr()
    bad = [ln for ln in (out + err).splitlines()
           if any(w in ln for w in ("Traceback", "Exception", "Error", "internal error", "Warning", "warning"))]
    assert not bad, bad[:10]


def serve(wb: Workbench) -> WorkbenchApp:
    """The app as ``chekhov serve`` runs it: executive driver, real frame loop, the task flown in a loop."""
    app = WorkbenchApp(wb, port=0, driver=ExecutiveDriver(wb)).start()
    app.set_loop(True)
    app.request_run(wb.scene.tasks[0].name)
    assert app.wait_idle(30)
    return app


def _load_and_check(wb, capfd, *, clients, duration_s, probe_every_s, min_probes):
    app = serve(wb)
    try:
        res = run_load(app, clients=clients, duration_s=duration_s, probe_every_s=probe_every_s)
    finally:
        app.stop()
    assert_clean_log(capfd)
    with capfd.disabled():
        check_after_load(app, res, min_probes=min_probes)


def test_load_quick(ui_scene_path, capfd):
    wb = Workbench.from_scene(ui_scene_path, defer_restore=True, executor="serial", keep_learned=False)
    _load_and_check(wb, capfd, clients=5, duration_s=10.0, probe_every_s=1.5, min_probes=4)


FULL = os.environ.get("CHEKHOV_FULL_LOAD") == "1"


@pytest.mark.slow
@pytest.mark.skipif(not FULL, reason="the full load run takes ~2 min: CHEKHOV_FULL_LOAD=1 (or run this file)")
def test_load_twenty_clients_one_minute(capfd):
    full_run(capfd, clients=20, duration_s=60.0)


def full_run(capfd=None, *, clients: int = 20, duration_s: float = 60.0) -> LoadResult:
    # keep_learned=False: nodes the fallback learns under the load stay out of the shared cache next to the scene
    wb = Workbench.from_scene(ROOT / "scenes" / "wam_table.toml", defer_restore=True, keep_learned=False)
    if capfd is not None:
        _load_and_check(wb, capfd, clients=clients, duration_s=duration_s, probe_every_s=2.5, min_probes=15)
        return None
    app = serve(wb)
    try:
        res = run_load(app, clients=clients, duration_s=duration_s, probe_every_s=2.5)
    finally:
        app.stop()
    check_after_load(app, res, min_probes=max(2, int(duration_s / 4)))
    return res


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="the workbench load run (prints the figures and the targets)")
    ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=60.0)
    a = ap.parse_args()
    full_run(clients=a.clients, duration_s=a.seconds)
