"""The view-side race of issue 16: locks and ``server.atomic()`` blocks.

While any thread is inside ``server.atomic()`` viser holds back every message to every client, so the app's rule
(``ui/app.py``) is that an atomic block only writes view handles: no thread takes a lock inside one or enters one
holding a lock. The old code broke it both ways: the worker rebuilt the plan view holding ``_view_lock`` and then
entered an atomic block, while the frame loop, inside its own atomic block, took the same lock (the opposite order:
deadlock-prone, and with the try-lock it used, frames silently skipped the active-segment highlight); and the obstacle
event's block waited for the Workbench lock (``wb.blocked_edges()``) while every websocket stood still.

Checked without changing behaviour: every threading lock of the app, its Workbench, driver, sim loop and worker (and
of their own parts, two levels down) is replaced by a recorder that delegates to the real lock, and ``server.atomic``
by one that delegates to viser's. The app then runs as ``chekhov serve`` runs it (real threads, a websocket client
attached) through a goto, a drag onto the plan, a box added and removed and the tool gizmo's live IK. No timing is
asserted.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
import traceback

import numpy as np
import pytest

from chekhov_app.ui import ExecutiveDriver, WorkbenchApp

from ._wsclient import ViserWsClient

_LOCK_TYPES = (type(threading.Lock()), type(threading.RLock()))


class LockWatch:
    """Records every lock taken inside an atomic block and every atomic block entered holding a watched lock."""

    def __init__(self):
        self._tls = threading.local()
        self._mu = threading.Lock()  # guards the lists below (not watched itself)
        self.violations: dict[str, int] = {}  # "thread: what at where" -> how often
        self.atomic_blocks: dict[str, int] = {}  # thread name -> atomic blocks entered
        self.acquired: dict[str, int] = {}  # watched lock name -> acquisitions (by any thread)
        self.watched: list[str] = []

    def _state(self):
        tls = self._tls
        if not hasattr(tls, "depth"):
            tls.depth, tls.held = 0, {}
        return tls

    @staticmethod
    def _where() -> str:
        frames = [f for f in traceback.extract_stack()[:-3] if "chekhov_app" in f.filename]
        return " <- ".join(f"{f.filename.rsplit('chekhov_app/', 1)[-1]}:{f.lineno} {f.name}" for f in frames[::-1][:4])

    def _record(self, text: str) -> None:
        key = f"{threading.current_thread().name}: {text} at {self._where()}"
        with self._mu:
            self.violations[key] = self.violations.get(key, 0) + 1

    # -- hooks called by the wrappers
    def acquiring(self, name: str) -> None:
        if self._state().depth > 0:
            self._record(f"took {name} inside server.atomic()")

    def acquired_lock(self, name: str) -> None:
        st = self._state()
        st.held[name] = st.held.get(name, 0) + 1
        with self._mu:
            self.acquired[name] = self.acquired.get(name, 0) + 1

    def released(self, name: str) -> None:
        st = self._state()
        st.held[name] -= 1
        if not st.held[name]:
            del st.held[name]

    @contextlib.contextmanager
    def atomic(self, real):
        st = self._state()
        if st.held:
            self._record(f"entered server.atomic() holding {sorted(st.held)}")
        with self._mu:
            name = threading.current_thread().name
            self.atomic_blocks[name] = self.atomic_blocks.get(name, 0) + 1
        st.depth += 1
        try:
            with real():
                yield
        finally:
            st.depth -= 1

    # -- installation
    def install(self, app: WorkbenchApp) -> None:
        real_atomic = app.server.atomic
        app.server.atomic = lambda: self.atomic(real_atomic)
        proxies: dict[int, WatchedLock] = {}
        roots = {"wb": app.wb, "driver": app.driver, "worker": app.worker, "sim": getattr(app, "sim", None),
                 "app": app}  # the app last: its parts are named by their own root
        seen: set[int] = set()
        for label, obj in roots.items():
            self._wrap_attrs(label, obj, proxies, seen, depth=3)
        self.watched = sorted({p.name for p in proxies.values()})

    def _wrap_attrs(self, label, obj, proxies, seen, depth) -> None:
        if id(obj) in seen or not hasattr(obj, "__dict__"):
            return
        seen.add(id(obj))
        for attr, value in list(vars(obj).items()):
            if isinstance(value, _LOCK_TYPES):
                proxy = proxies.get(id(value))
                if proxy is None:
                    proxy = proxies[id(value)] = WatchedLock(value, f"{label}.{attr}", self)
                object.__setattr__(obj, attr, proxy)
            elif depth > 1 and type(value).__module__.startswith("chekhov_app"):
                self._wrap_attrs(f"{label}.{attr}", value, proxies, seen, depth - 1)


class WatchedLock:
    """A real Lock / RLock with its acquisitions reported to a LockWatch (same semantics, same object underneath)."""

    def __init__(self, real, name: str, watch: LockWatch):
        self._real, self.name, self._watch = real, name, watch

    def acquire(self, blocking: bool = True, timeout: float = -1) -> bool:
        self._watch.acquiring(self.name)
        ok = self._real.acquire(blocking, timeout)
        if ok:
            self._watch.acquired_lock(self.name)
        return ok

    def release(self) -> None:
        self._watch.released(self.name)
        self._real.release()

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def locked(self) -> bool:
        return self._real.locked()


def wait_for(cond, what: str, timeout_s: float = 90.0):
    deadline = time.monotonic() + timeout_s
    while not (value := cond()):
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)
    return value


@pytest.mark.parametrize("driver", ["preview", "executive"])
def test_no_lock_is_taken_inside_an_atomic_block_and_none_is_held_entering_one(wb, driver):
    drv = ExecutiveDriver(wb, shortcut=0) if driver == "executive" else None
    app = WorkbenchApp(wb, port=0, driver=drv)
    watch = LockWatch()
    watch.install(app)  # before any thread of the app runs
    app.start()
    try:
        async def scenario() -> int:
            async with ViserWsClient(app.port) as c:
                app.request_goto("above_bin")
                assert app.wait_idle(60)
                plan = wait_for(lambda: app.plan, "a plan")
                if plan.n_segments >= 2:  # the crate onto a segment ahead: a replan, a new plan drawing
                    t = 0.5 * (plan.schedule.times_s[1] + plan.schedule.times_s[2])
                    spot = wb.robot.fk(plan.at([t])[0][0])[:3, 3]
                    app.request_move("crate", spot)
                app.request_add_box()
                assert app.wait_idle(60)
                app.request_remove_box(sorted(set(app.wb.obstacles) - {"crate", "parcel"})[0])
                app.request_authoring(True)
                app.request_ik(np.array(app.tool_gizmo.position) + (0.0, 0.02, -0.02), app.tool_gizmo.wxyz)
                assert app.wait_idle(60)
                wait_for(lambda: app.task is None, "the goto to end", 180)
                await asyncio.sleep(0.3)  # a few more frames
                return len(c.messages)

        received = asyncio.run(asyncio.wait_for(scenario(), 300))
    finally:
        app.stop()
    # the watch saw the app at work (so an empty violation list means something)
    assert received > 0
    assert any(n > 0 for k, n in watch.acquired.items() if k.startswith("wb.")), (watch.watched, watch.acquired)
    blocks = watch.atomic_blocks
    assert blocks.get("chekhov-ui-worker", 0) > 0 and blocks.get("chekhov-ui-frames", 0) > 10, blocks
    assert not watch.violations, "\n".join(f"{n}x {v}" for v, n in watch.violations.items())
