"""What moves the arm in the workbench: a pluggable driver with ``step(dt) -> q``.

The UI owns no dynamics. It hands plans to a driver, steps it from its frame loop and draws the q it
returns. ``KinematicPreviewDriver`` is the stand-in until the executive is wired in: it *plays the plan's
certified reference* into MuJoCo (qpos + mj_forward), so it shows the planned motion exactly, tracks it
with zero error by construction, and cannot be pushed. The executive's driver (a MuJoCo plant under the
tube controller) implements the same protocol and reports real tracking errors and escalations.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from ..robot.limits import NDOF


@dataclass(frozen=True)
class DriverEvent:
    """Something the driver did or saw. ``kind``: arrival | done | goal | escalation | disturbance | info.

    ``scheduled_s`` / ``actual_s`` (plan clock, seconds after the plan's start) are set for arrivals.
    """

    t_s: float
    kind: str
    message: str
    node: int = -1
    scheduled_s: float | None = None
    actual_s: float | None = None
    event: int = -1  # index of the plan event (waypoint) reached; for ``goal`` events the goal index
    plan_seq: int = 0  # the ``seq`` the plan was given with


@dataclass(frozen=True)
class DriverState:
    """A snapshot for the view: plan time, active segment, the waypoint being approached."""

    q: np.ndarray
    t_s: float
    segment: int
    upcoming_node: int
    segment_left_s: float
    tracking_error_rad: float
    running: bool
    plan_seq: int
    planning: bool = False  # a replan is in flight (drivers that plan off the sim lock; see executive_driver.py)


@runtime_checkable
class Driver(Protocol):
    """The UI's view of whatever moves the arm. All methods may be called from different threads.

    A driver that plans by itself (``plans_itself = True``, e.g. ``ExecutiveDriver``) also offers
    ``start_task(goals, duration=, windows=, goal_names=, seq=)``, ``plan()``, ``obstacle_event(report)`` and
    ``change_goal(index, pose)``; the UI then hands it tasks and obstacle changes instead of plans, and
    reports goals from its ``goal`` events.

    The UI's sim thread (``ui/sim.py``) is the only caller of ``step`` while it runs; ``state``, ``plan`` and
    ``poll_events`` feed its snapshots, and the other calls come from the UI worker.
    """

    name: str

    def step(self, dt_s: float) -> np.ndarray:
        """Advance by ``dt_s`` seconds of task time (0 = paused) and return the arm's q (7,)."""

    def set_plan(self, plan, *, seq: int = 0) -> None:
        """Fly ``plan`` (None = stop and hold). A plan starting at the node the arm is heading to is
        spliced in at that node; any other plan starts now from where the arm is."""

    def apply(self, disturbance) -> DriverEvent:
        """Act on a scene disturbance value object (Push, Delay, Freeze, ...) or say why not (the event is
        returned, not also queued for ``poll_events``)."""

    def poll_events(self) -> list[DriverEvent]:
        """Events since the last poll, oldest first."""

    def state(self) -> DriverState: ...


class KinematicPreviewDriver:
    """Plays the plan's reference into MuJoCo qpos (+ mj_forward): a preview, not a simulation.

    Delay and freeze hold the clock (the schedule slips, arrivals come late); pushes are refused, since
    there are no dynamics to push. ``model`` is any MjModel whose first 7 qpos are the arm joints.
    """

    name = "kinematic preview"

    def __init__(self, model: mujoco.MjModel, q0):
        self.model = model
        self.data = mujoco.MjData(model)
        self._lock = threading.Lock()
        self._q = np.array(q0, float).reshape(NDOF)
        self._plan = None
        self._next = None  # (plan, seq) to splice in at the end of the current segment
        self._seq = 0
        self._t = 0.0
        self._held = 0.0  # seconds the clock was held since the current plan started
        self._hold_s = 0.0
        self._arrived = 0  # events of the current plan already reported
        self._events: list[DriverEvent] = []
        self._clock = 0.0
        self._forward()

    # ------------------------------------------------------------------ protocol
    def set_plan(self, plan, *, seq: int = 0) -> None:
        with self._lock:
            if plan is None:
                self._plan, self._next = None, None
                self._seq = seq
                return
            if self._plan is not None and self._splices(plan):
                self._next = (plan, seq)
                return
            self._start(plan, seq)

    def step(self, dt_s: float) -> np.ndarray:
        with self._lock:
            dt = max(float(dt_s), 0.0)
            self._clock += dt
            if self._plan is None or dt == 0.0:
                return self._q.copy()
            if self._hold_s > 0.0:
                used = min(self._hold_s, dt)
                self._hold_s -= used
                self._held += used
                dt -= used
            if dt > 0.0:
                self._advance(dt)
            return self._q.copy()

    def apply(self, disturbance) -> DriverEvent:
        kind = getattr(disturbance, "kind", type(disturbance).__name__)
        with self._lock:
            if kind in ("delay", "freeze"):
                self._hold_s += float(disturbance.duration_s)
                ev = DriverEvent(self._clock, "disturbance", f"{kind} {disturbance.duration_s:g} s: the preview holds its clock")
            else:
                ev = DriverEvent(self._clock, "info", f"{kind}: ignored by the {self.name} (no dynamics); "
                                 "the executive driver acts on it")
            return ev

    def poll_events(self) -> list[DriverEvent]:
        with self._lock:
            out, self._events = self._events, []
            return out

    def state(self) -> DriverState:
        with self._lock:
            p = self._plan
            moving = p is not None and self._t < p.end_s
            seg = p.segment_at(self._t) if p is not None else -1
            left = float(p.schedule.times_s[seg + 1]) - self._t if moving else 0.0
            return DriverState(self._q.copy(), self._t, seg, self._upcoming(), left, 0.0, moving, self._seq)

    # ------------------------------------------------------------------ internals
    def _forward(self) -> None:
        self.data.qpos[:NDOF] = self._q
        mujoco.mj_forward(self.model, self.data)

    def _upcoming(self) -> int:
        p = self._plan
        if p is None or self._t >= p.end_s:
            return -1
        return int(p.nodes[p.segment_at(self._t) + 1])

    def _splices(self, plan) -> bool:
        up = self._upcoming()
        return up >= 0 and len(plan.nodes) > 0 and int(plan.nodes[0]) == up

    def _start(self, plan, seq: int) -> None:
        self._plan, self._next, self._seq = plan, None, seq
        self._t = plan.start_s
        self._held = 0.0
        self._arrived = 0
        plan.references()  # build the Ruckig references now, not on the frame loop's first step

    def _advance(self, dt: float) -> None:
        p = self._plan
        t_new = self._t + dt
        if self._next is not None:
            seg_end = float(p.schedule.times_s[p.segment_at(self._t) + 1])
            if t_new >= seg_end:
                self._move_to(p, seg_end)
                plan, seq = self._next
                self._start(plan, seq)
                self._advance(t_new - seg_end)
                return
        self._move_to(p, min(t_new, p.end_s))

    def _move_to(self, p, t: float) -> None:
        self._t = t
        self._q = np.asarray(p.at([t])[0][0], float)
        self._forward()
        times = p.schedule.times_s
        while self._arrived + 1 < len(times) and times[self._arrived + 1] <= t + 1e-12:
            k = self._arrived + 1
            sched = float(times[k] - times[0])
            last = k == len(times) - 1
            node = int(p.nodes[k])
            self._events.append(DriverEvent(self._clock, "done" if last else "arrival",
                                            f"{'reached the goal' if last else 'passed'} node {node}",
                                            node, sched, sched + self._held, k, self._seq))
            self._arrived = k
