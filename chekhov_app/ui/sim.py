"""The arm's clock: one fixed-rate thread steps the driver in real time and publishes immutable snapshots.

The frame loop used to step the driver itself (up to 0.1 s of sim per frame, under the driver lock), so a
stalled frame silently slowed the arm and a slow replan stalled both. Now the sim has its own thread
(``SimLoop.start``): every ``1 / rate_hz`` it steps the driver by the wall time that passed, in slices of at most
``max_slice_s`` (the driver lock is released between slices, so a plan swap or an obstacle mirror waits at most
one slice). When it falls further behind real time than ``max_lag_s`` (the process was starved, or a driver step
itself blocked) it does not race to catch up: it drops that time, counts it (``behind``, ``dropped_s``) and
says so in every snapshot, so the page can report it instead of hiding it.

Readers never lock: ``snapshot`` is replaced whole (a reference assignment) after every step. Events are kept
in the snapshot as the latest ``EVENTS_KEPT`` numbered events, so a reader that skipped snapshots still sees
every event it has not consumed (``events_after``); a reader slower than that is told how many it lost.

``advance(dt)`` is the same step run by the caller (tests and scripted runs: ``WorkbenchApp(frame_loop=False)``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from .driver import DriverEvent

if TYPE_CHECKING:
    from ..planner.plan import Plan

EVENTS_KEPT = 256
RATE_HZ = 100.0  # sim thread wake-ups per second: a 10 ms step (10 control cycles under the executive); more
# wake-ups only cost GIL hand-overs (each may wait a switch interval) and the page draws at 60 Hz anyway
MAX_SLICE_S = 0.01  # longest single driver step: the most any other thread waits for the driver lock
MAX_LAG_S = 0.1  # behind real time by more than this: drop the excess (counted) instead of catching up


def _frozen(q) -> np.ndarray:
    a = np.array(q, float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class SimSnapshot:
    """What the sim looked like after one step. Immutable: ``q`` is a read-only copy, ``events`` a tuple."""

    seq: int  # snapshots published so far
    sim_s: float  # seconds simulated by this loop (task time: it stops while paused)
    t_s: float  # the driver's own clock (plant time under the executive)
    q: np.ndarray
    plan: Plan | None  # the plan being flown (Plan values; never mutated by readers)
    plan_id: int  # +1 whenever ``plan`` is a different object than in the previous snapshot
    plan_seq: int
    segment: int
    upcoming_node: int
    segment_left_s: float
    tracking_error_rad: float
    running: bool
    planning: bool  # the driver has a replan in flight (the plan drawn is the one still flown)
    events: tuple[tuple[int, float, DriverEvent], ...] = ()  # the latest EVENTS_KEPT (number, sim_s, event)
    event_count: int = 0  # events published so far; event numbers are 1..event_count
    paused: bool = False
    behind: int = 0  # times the loop fell more than max_lag_s behind real time
    dropped_s: float = 0.0  # wall seconds not simulated because of that
    lag_s: float = 0.0  # how far behind real time the last step ended
    steps: int = 0
    wall_s: float = field(default=0.0)  # time.perf_counter() when published

    def events_after(self, n: int) -> tuple[list[tuple[int, float, DriverEvent]], int]:
        """(events numbered > n, how many of those are no longer kept)."""
        out = [e for e in self.events if e[0] > n]
        first = out[0][0] if out else self.event_count + 1
        return out, max(first - n - 1, 0)


class SimLoop:
    """Steps ``driver`` at ``rate_hz`` in real time (``start()``) or when told (``advance``); see the module."""

    def __init__(self, driver, *, rate_hz: float = RATE_HZ, max_slice_s: float = MAX_SLICE_S,
                 max_lag_s: float = MAX_LAG_S, on_publish: Callable[[SimSnapshot], None] | None = None,
                 name: str = "chekhov-sim"):
        self.driver = driver
        self.period_s = 1.0 / float(rate_hz)
        self.max_slice_s = float(max_slice_s)
        self.max_lag_s = float(max_lag_s)
        self.on_publish = on_publish
        #: Told of an exception a step raised in the thread (the clock keeps running); None: not reported.
        self.on_error: Callable[[BaseException], None] | None = None
        self.paused = False
        self._step_lock = threading.Lock()  # advance() from a test and the thread never interleave
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._sim_s = 0.0
        self._plan = None
        self._plan_id = 0
        self._events: tuple = ()
        self._event_count = 0
        self.behind = 0
        self.dropped_s = 0.0
        self.max_lag_s_seen = 0.0
        self._steps = 0
        self.snapshot: SimSnapshot = self._publish(0.0)

    # ------------------------------------------------------------------ control
    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def start(self) -> "SimLoop":
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    def advance(self, dt_s: float) -> SimSnapshot:
        """Step by ``dt_s`` of sim time now, in this thread (0 while paused), and publish."""
        with self._step_lock:
            dt = 0.0 if self.paused else max(float(dt_s), 0.0)
            left = dt
            while True:
                part = min(left, self.max_slice_s)
                self.driver.step(part)
                left -= part
                if left <= 1e-12:
                    break
            self._sim_s += dt
            self._steps += 1
            return self._publish(0.0)

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        period = self.period_s
        anchor_wall = time.perf_counter()
        anchor_sim = self._sim_s
        next_t = anchor_wall + period
        while not self._stop.is_set():
            wait = next_t - time.perf_counter()
            if wait > 0:
                self._stop.wait(wait)
            now = time.perf_counter()
            next_t = max(next_t + period, now)  # after a long stall: no burst of back-to-back wake-ups
            try:
                with self._step_lock:
                    if self.paused:
                        self.driver.step(0.0)
                        anchor_wall, anchor_sim = now, self._sim_s
                        self._publish(0.0, now)
                        continue
                    target = anchor_sim + (now - anchor_wall)
                    lag = target - self._sim_s
                    if lag > self.max_lag_s:  # starved: say so, and go on from here
                        self.behind += 1
                        self.dropped_s += lag - period
                        anchor_wall, anchor_sim = now - period, self._sim_s
                        lag = period
                    self.max_lag_s_seen = max(self.max_lag_s_seen, lag)
                    left = lag
                    while left > 1e-9:
                        part = min(left, self.max_slice_s)
                        self.driver.step(part)
                        self._sim_s += part
                        left -= part
                    self._steps += 1
                    done = time.perf_counter()
                    self._publish(max(anchor_sim + (done - anchor_wall) - self._sim_s, 0.0), done)
            except Exception as err:  # keep the clock running; the app reports the failure
                report = self.on_error
                if report is not None:
                    report(err)
                self._stop.wait(0.05)

    # ------------------------------------------------------------------ publishing
    def _publish(self, lag_s: float, wall: float | None = None) -> SimSnapshot:
        d = self.driver
        new = d.poll_events()
        if new:
            numbered = tuple((self._event_count + 1 + i, self._sim_s, ev) for i, ev in enumerate(new))
            self._event_count += len(new)
            self._events = (self._events + numbered)[-EVENTS_KEPT:]
        st = d.state()
        plan = d.plan() if hasattr(d, "plan") and callable(d.plan) else None
        if plan is not self._plan:
            self._plan = plan
            self._plan_id += 1
        snap = SimSnapshot(seq=self._steps, sim_s=self._sim_s, t_s=float(st.t_s), q=_frozen(st.q), plan=plan,
                           plan_id=self._plan_id, plan_seq=st.plan_seq, segment=st.segment,
                           upcoming_node=st.upcoming_node, segment_left_s=st.segment_left_s,
                           tracking_error_rad=st.tracking_error_rad, running=st.running,
                           planning=bool(getattr(st, "planning", False)), events=self._events,
                           event_count=self._event_count, paused=self.paused, behind=self.behind,
                           dropped_s=self.dropped_s, lag_s=lag_s, steps=self._steps,
                           wall_s=time.perf_counter() if wall is None else wall)
        self.snapshot = snap
        if self.on_publish is not None:
            self.on_publish(snap)
        return snap
