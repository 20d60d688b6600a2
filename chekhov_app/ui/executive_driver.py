"""The workbench's driver: one ``executive.Session`` (a plant flown by the motion executive) behind the UI's
driver protocol. The plant is the MuJoCo WAM (``sim.Plant``), or for the preview (``KinematicPreviewDriver``) the
kinematic one (``sim.KinematicPlant``: no dynamics, the arm is where the reference puts it) under the same
executive: there is no second planner in the UI.

The driver *plans itself*: the UI hands it the task's remaining goals
(``start_task``) and every obstacle change (``obstacle_event``), and the executive plans, tracks, absorbs,
reschedules and replans on its own (paper §4). The UI draws whatever plan the executive currently flies
(``plan()``) and lists its escalations. ``step(dt)`` runs the executive's 1 ms control cycles for ``dt`` of
simulated time under the driver lock (the UI's sim thread, ``ui/sim.py``, calls it in slices of <= 10 ms).

Replans in real time (``realtime = True``, set by the app while its sim thread runs). The executive plans
synchronously: in a sim whose clock only advances when stepped, that is free, but in real time a 50-400 ms
plan under the driver lock froze the arm. So the executive's plan calls from ``obstacle_event`` /
``start_task`` / ``change_goal`` go through ``_PlanDesk``, which stands in for the Workbench:

1. under the lock, the executive is asked (``DEFER``); its first plan call raises ``_Deferred`` carrying the call,
   which leaves the executive exactly as it was (it mutates nothing before planning) and still flying;
2. the replanner thread computes that call *without* the lock (and, when it fails, the executive's next call,
   found by asking it again with that failure: ``DISCOVER``), for a moment ``t_at`` in the near future and the
   configuration the arm will be in then: the node ending the segment being flown when that segment is clear and
   ends soon (the anytime order: splice at the next node), else the executive's reference at now + a horizon
   learnt from past plan times;
3. the sim thread, at the control cycle of ``t_at``, asks the executive again (``SERVE``): a call that matches
   the precomputed one (same goals, start within ``START_TOL_RAD`` of where the arm is, start time and windows
   within a few ms) gets the answer, so the lock is held only for the swap. A plan no longer clear in the world
   of that moment starts another round (for the world of now, which also covers the changes that arrived
   meanwhile: the newest world wins); a call not computed yet or a late answer too, and after ``MAX_ROUNDS`` of
   those the action is run under the lock (counted in ``stats["under_lock"]``, never silent).

Refusals computed ahead are handed out even if the world moved since (the executive retries on the next event
anyway); plans are handed out only if still clear. ``plan_world`` is the newest obstacle event the executive's
current decision accounts for (the page's "current at replan N"). Obstacle events reach the driver as messages
(``obstacle_event`` returns at once; the newest per box wins): the sim thread mirrors the box into the physics at
its next step and the replanner asks the executive.

This relies on one property of ``Executive`` (read, not changed here): it mutates nothing before the plan calls of
``obstacle_event`` / ``start`` / ``change_goal`` (``change_goal`` sets its goal first, which is idempotent, and logs
the change each time it is asked, so its log may hold the same goal change two or three times). A public two-phase API there (``plan_request() -> call`` / ``adopt(plan, at_s)``) would remove
the need for the desk. The executive's own replans inside ``step`` (escalations, retries while stopped) still run
under the lock, with the interactive fallback budget: they are counted as ``stats["in_step_plans"]`` /
``["in_step_s"]`` and show up as sim lag.

Lock order (the app's): driver lock -> Workbench lock, and here the Workbench lock is only try-locked while the
driver lock is held (``_with_world``, ``_try_serve``): a long plan or restore holding the Workbench lock never
stops the sim.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict, deque
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from ..errors import PlanningError
from ..scene.disturbance import GoalChange
from .driver import DriverEvent, DriverState

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ..executive.modes import Mode
    from ..planner import Plan
    from ..planner.world import UpdateReport

START_TOL_RAD = 0.02  # the arm may be this far (max over joints) from a precomputed plan's start to fly it
START_S_TOL = 0.003  # a precomputed plan's start time may differ this much from the swap's control cycle
WINDOW_TOL_S = 0.005
MAX_ROUNDS = 8
MAX_LATE = 6
SPLICE_MAX_S = 1.5  # splice at the end of the segment being flown only when that is this close
HORIZON_S = (0.04, 1.0)  # bounds of the lead given to an off-lock plan
#: The sampling fallback's budget per leg while the workbench runs in real time: the fallback holds the Workbench
#: lock, which every obstacle event needs, for its whole budget (the scene's default is 1 s).
INTERACTIVE_FALLBACK_S = 0.1

DIRECT, DEFER, SERVE, DISCOVER = "direct", "defer", "serve", "discover"
MAX_CHAIN = 12  # plan calls one executive decision may make (its fallback ladder: no windows, goal prefixes, retreat)


class _Deferred(Exception):
    """Raised at the executive's plan call to postpone it (deliberately not a PlanningError: nothing catches it)."""

    def __init__(self, call: "_Call", stale: bool = False, complete: bool = False):
        super().__init__(call.method)
        self.call = call
        self.stale = stale
        self.complete = complete  # DISCOVER: the executive reached a call that has a plan: its chain is known


@dataclass
class _Call:
    method: str  # "plan_route" | "plan"
    args: tuple
    kwargs: dict
    t_s: float  # plant time when the executive made it
    start_q: np.ndarray | None  # the configuration it starts from (None: a named / node start)


@dataclass
class _Answer:
    call: _Call  # the call as computed (start, start time, windows moved to the swap moment)
    plan: Plan | None
    error: BaseException | None
    world: tuple  # _world_key() when it was computed
    used: bool = False


def _close(a, b, tol: float) -> bool:
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, dict) or isinstance(b, dict):
        if not (isinstance(a, dict) and isinstance(b, dict)) or set(a) != set(b):
            return False
        return all(_close(a[k], b[k], tol) for k in a)
    if isinstance(a, (tuple, list, np.ndarray)) or isinstance(b, (tuple, list, np.ndarray)):
        a, b = np.asarray(a, float), np.asarray(b, float)
        return a.shape == b.shape and bool(np.all(np.abs(a - b) <= tol))
    return abs(float(a) - float(b)) <= tol


class _PlanDesk:
    """What the executive sees as its Workbench: everything is the Workbench's, except that the two planning
    calls are answered according to ``mode`` (see the module docstring)."""

    def __init__(self, wb, plant):
        self._wb = wb
        self._plant = plant
        self.mode: str = DIRECT
        self.answers: list[_Answer] = []
        self.asked: list[_Call] = []
        self.stats: dict[str, float] = {"in_step_plans": 0, "in_step_s": 0.0, "stale": 0, "new_call": 0}
        self.fallback_s: float | None = None  # cap on the sampling fallback's budget (None: the scene's)
        #: The newest obstacle event (UpdateReport.seq) the executive's current decision accounts for.
        self.plan_world: int = 0
        self.refusal_worlds: list[int] = []  # SERVE: worlds of the precomputed refusals handed out

    def __getattr__(self, name):  # what the executive reads of its planner besides the two planning calls
        return getattr(self._wb, name)

    def plan_route(self, goals, start=None, duration=None, windows=None, **kw):
        return self._ask("plan_route", (list(goals),), dict(start=start, duration=duration, windows=windows, **kw))

    def plan(self, goal, start=None, duration=None, windows=None, **kw):
        return self._ask("plan", (goal,), dict(start=start, duration=duration, windows=windows, **kw))

    def _ask(self, method: str, args: tuple, kwargs: dict):
        if self.mode == DIRECT:
            t0 = time.perf_counter()
            if self.fallback_s is not None:
                kwargs.setdefault("fallback_s", self.fallback_s)
            world = _world_key(self._wb)[0]
            try:
                plan = getattr(self._wb, method)(*args, **kwargs)
                return plan
            finally:
                self.plan_world = max(self.plan_world, world)
                self.stats["in_step_plans"] += 1
                self.stats["in_step_s"] += time.perf_counter() - t0
        start = kwargs.get("start")
        if start is None:  # the executive always names its start; a bare call starts where the plant's arm is
            start_q = np.array(self._plant.q, float)
        elif isinstance(start, (str, int, np.integer)):
            start_q = None
        else:
            start_q = np.array(start, float)
        call = _Call(method, args, dict(kwargs), float(self._plant.t), start_q)
        self.asked.append(call)
        if self.mode == DISCOVER:  # which call follows the failures computed so far? (nothing is adopted)
            for ans in self.answers:
                if not ans.used and _same_question(ans.call, call):
                    ans.used = True
                    if ans.error is not None:
                        raise ans.error
                    raise _Deferred(call, complete=True)
            raise _Deferred(call)
        if self.mode == SERVE:
            for ans in self.answers:
                if not ans.used and _matches(ans.call, call):
                    ans.used = True
                    if ans.error is not None:
                        # A refusal from a moment ago stands (the executive retries on the next obstacle event
                        # anyway); planning every failure again for the newest world would never end in a drag.
                        self.refusal_worlds.append(ans.world[0])
                        raise ans.error
                    if ans.world != _world_key(self._wb) and not _still_good(self._wb, ans):
                        self.stats["stale"] += 1
                        raise _Deferred(call, stale=True)  # the world changed under the plan: plan again
                    return ans.plan
            self.stats["new_call"] += 1
        raise _Deferred(call)


def _world_key(wb) -> tuple:
    rep = wb.last_report
    return (rep.seq if rep is not None else 0, len(wb.nodes))


def _still_good(wb, ans: _Answer) -> bool:
    """A precomputed plan is still flyable in the current world: its roadmap edges unblocked, its local tubes clear
    (the executive's own test, ``Executive._local_blocked``)."""
    if ans.plan is None:
        return False
    from ..roadmap.edges import segment_samples

    plan = ans.plan
    w = wb.edge_weights()
    for j, e in enumerate(plan.edge_ids):
        if e >= 0:
            if e >= len(w) or not math.isfinite(w[e]):
                return False
        else:
            S = segment_samples(plan.waypoints[j], plan.waypoints[j + 1], wb.resolution_rad)
            if not wb.segment_clear(S, from_start=j == 0 and plan.nodes[0] < 0):
                return False
    return True


def _same_question(done: _Call, asked: _Call) -> bool:
    """The same call up to its timing and start (DISCOVER mode runs before the swap moment)."""
    if done.method != asked.method or len(done.args) != len(asked.args):
        return False
    if any(list(a) != list(b) if isinstance(a, list) else a != b for a, b in zip(done.args, asked.args)):
        return False
    ka, kb = done.kwargs, asked.kwargs
    if set(ka) - {"fallback_s"} != set(kb) - {"fallback_s"} or ka.get("shortcut") != kb.get("shortcut"):
        return False
    return set(ka.get("windows") or {}) == set(kb.get("windows") or {}) and (ka.get("duration") is None) == (
        kb.get("duration") is None)


def _matches(done: _Call, asked: _Call) -> bool:
    """Is ``asked`` (made at the swap) the call ``done`` computed ahead for this moment?"""
    if done.method != asked.method or len(done.args) != len(asked.args):
        return False
    if any(list(a) != list(b) if isinstance(a, list) else a != b for a, b in zip(done.args, asked.args)):
        return False
    ka, kb = done.kwargs, asked.kwargs
    for key in set(ka) | set(kb):
        if key in ("start", "fallback_s"):
            continue
        va, vb = ka.get(key), kb.get(key)
        if key == "start_s":
            if not _close(va or 0.0, vb or 0.0, START_S_TOL):
                return False
        elif key in ("windows", "duration"):
            if not _close(va or None, vb or None, WINDOW_TOL_S):
                return False
        elif va != vb:
            return False
    if asked.start_q is None or done.start_q is None:
        return asked.start_q is None and done.start_q is None and ka.get("start") == kb.get("start")
    return bool(np.max(np.abs(asked.start_q - done.start_q)) <= START_TOL_RAD)


@dataclass
class _Request:
    """One deferred executive action: ``act`` runs under the lock, first to find its plan calls, then to swap."""

    kind: str  # "obstacle" | "start" | "goal"
    act: Callable[[], None]
    shift_windows: bool  # its windows count from the plan's start (a replan) or from the task start (start)
    calls: list = field(default_factory=list)
    rounds: int = 0
    tries: int = 1  # rounds that failed for another reason than a world that moved (bounded by MAX_ROUNDS)
    lates: int = 0  # answers that came after their moment (each doubles the lead; bounded by MAX_LATE)
    done: threading.Event = field(default_factory=threading.Event)
    error: BaseException | None = None


@dataclass
class _Swap:
    t_at: float
    req: _Request
    answers: list
    served: threading.Event = field(default_factory=threading.Event)
    outcome: str = ""
    why: str = ""
    stale: bool = False


class ExecutiveDriver:
    """One Session (plant + executive) behind the UI's driver protocol (plus the task-level calls it needs).

    ``q0``: where the arm starts (default: the Workbench's home pose); ``kinematic``: the preview's plant."""

    name = "executive (MuJoCo)"
    plans_itself = True

    def __init__(self, wb, *, seed: int = 0, shortcut: int | None = None, q0=None, kinematic: bool = False):
        from ..executive.session import Session

        self.wb = wb
        self.shortcut = shortcut  # Executive(shortcut=...); None keeps the executive's default
        q0 = np.asarray(wb.home_q if q0 is None else q0, float)
        self.session = (Session.kinematic(wb, q0, shortcut=shortcut) if kinematic
                        else Session.mujoco(wb, q0, seed=seed, shortcut=shortcut))
        self.plant = self.session.plant
        self._desk = _PlanDesk(wb, self.plant)
        self.session.planner = self._desk  # the executive plans through the desk (off the sim lock in real time)
        self._seen_events = 0
        self._lock = threading.RLock()  # the sim lock: stepping, and every read or change of plant / executive
        # The Workbench's own lock (``Workbench.lock``), only ever try-acquired here (see _with_world).
        self._world_lock = wb.lock
        self._events: list[DriverEvent] = []
        self._events_lock = threading.Lock()  # the events alone: the UI worker takes them without the sim lock
        self._seen_goals = 0
        self._seen_esc = 0
        self._seq = 0
        self._err = 0.0
        self._owed_s = 0.0  # sim time asked for but not yet a whole control cycle
        self._frozen = True  # the last step advanced nothing (no executive, or paused): time stands still
        self._swap: _Swap | None = None
        #: Replans computed off the lock: set by the app while its sim thread runs (False: plan in place).
        self.realtime = False
        self._cv = threading.Condition()
        self._pending: list[_Request] = []  # task starts and goal changes for the replanner, in order
        self._inbox: OrderedDict = OrderedDict()  # box name -> its newest UpdateReport, not yet seen by the executive
        self._to_mirror: set[str] = set()  # boxes the plant has not caught up with (mirrored at the next step)
        self._busy = False
        self._retry_posted = False  # a retry of the stopped executive waits for (or is in) the replanner
        self._stop = False
        self._thread: threading.Thread | None = None
        self._plan_s = 0.08  # running estimate of an off-lock plan's seconds (before any was timed)
        self._plan_times: deque = deque(maxlen=20)  # the latest off-lock plan times (set the horizon)
        self.on_error: Callable[[BaseException], None] | None = None
        self.log: deque = deque(maxlen=64)  # (request kind, round, outcome) of the latest rounds, for reports
        self.stats = {"deferred": 0, "served": 0, "rounds": 0, "late": 0, "spliced": 0, "under_lock": 0,
                      "superseded": 0, "plan_s_max": 0.0, "retries_yielded": 0}

    @contextmanager
    def _with_world(self):
        """The driver lock, then the Workbench's, without ever waiting for the Workbench's while holding ours (the
        lock order is driver -> Workbench; a long plan or restore holding the Workbench lock must not stop the sim)."""
        wl = self._world_lock
        while True:
            self._lock.acquire()
            if wl is None or wl.acquire(blocking=False):
                break
            self._lock.release()
            time.sleep(0.002)
        try:
            yield
        finally:
            if wl is not None:
                wl.release()
            self._lock.release()

    # ------------------------------------------------------------------ lifecycle of the replanner
    def start_replanner(self) -> None:
        self._desk.fallback_s = INTERACTIVE_FALLBACK_S
        self.session.defer_retries = True  # a stopped executive's retries are planned on the replanner thread
        with self._cv:
            if self._thread is None:
                self._stop = False
                self._thread = threading.Thread(target=self._replanner, name="chekhov-replan", daemon=True)
                self._thread.start()
        self.realtime = True

    def stop_replanner(self) -> None:
        self.realtime = False
        with self._lock:
            self.session.defer_retries = False
            self.session.retry_due = False
            self.session.retry_settled()
            self._retry_posted = False
        with self._cv:
            self._stop = True
            self._inbox.clear()
        with self._lock:  # whatever was posted reaches the physics before the replanner goes
            for name in sorted(self._to_mirror):
                self._mirror(name)
            self._to_mirror = set()
        with self._cv:
            pending, self._pending = self._pending, []
            self._cv.notify_all()
        for req in pending:
            req.done.set()
        sw = self._swap
        if sw is not None:
            sw.served.set()
        if self._thread is not None and threading.current_thread() is not self._thread:
            self._thread.join(5.0)
        self._thread = None

    @property
    def planning(self) -> bool:
        """An obstacle change is waiting for the executive, or a deferred replan is computed or waits for its swap.

        Read under the replanner's condition: the replanner takes a change out of the inbox and marks itself busy
        in one step under it, and a read between the two saw nothing planned (the page then said the plan was
        current while the replan had just begun)."""
        with self._cv:
            return bool(self._pending) or bool(self._inbox) or self._busy

    @property
    def plan_world(self) -> int:
        """The newest obstacle event (``UpdateReport.seq``) the executive's current decision accounts for (its plan,
        or having none): what the page's "current at replan N" says."""
        return self._desk.plan_world

    def replan_stats(self) -> dict:
        planner = getattr(self.wb, "planner", None)
        world = {"off_lock_retries": getattr(planner, "off_lock_retries", 0),
                 "locked_plans": getattr(planner, "locked_plans", 0)}
        return {**self.stats, **self._desk.stats, **world, "horizon_s": round(self._horizon(), 3)}

    # ------------------------------------------------------------------ task level
    @property
    def ex(self):
        """The executive of the session's task (None: no task)."""
        return self.session.ex

    @property
    def mode(self) -> Mode:
        return self.session.mode

    def start_task(self, goals: Sequence[str], *, duration: tuple[float, float] | None = None,
                   windows: dict[int, tuple[float, float]] | None = None, goal_names: list[str] | None = None,
                   seq: int = 0, elapsed_s: float = 0.0) -> None:
        """Plan and dispatch ``goals`` from the arm's state, the task clock started ``elapsed_s`` ago; PlanningError
        if no plan exists. A first plan refused for its timing is flown untimed (the executive's ladder; the events
        list says so)."""
        goals = list(goals)

        def act() -> None:
            self.session.start(goals, duration=duration, windows=windows, goal_names=goal_names, relax_timing=True,
                               elapsed_s=elapsed_s)
            self._seq = seq
            self._seen_goals = self._seen_esc = self._seen_events = 0
            self._collect()  # goals the arm is already at are reached by the start itself

        self._run(_Request("start", act, shift_windows=False), wait=True)

    def stop_task(self) -> None:
        with self._lock:
            self.session.stop()

    def plan(self) -> Plan | None:
        """The plan the executive flies (None: no task, or stopped without a plan to the goals)."""
        with self._lock:
            return self.session.plan

    def obstacle_event(self, report: UpdateReport) -> None:
        """Mirror a Workbench obstacle change into the physics and let the executive react to it.

        In real time this only posts the change: the sim thread mirrors it at its next step (the plant takes the box
        where the Workbench has it then: the newest pose wins) and the replanner thread asks the executive, so the
        caller (the UI worker) never waits for the sim lock."""
        if self.realtime:
            with self._cv:
                self._to_mirror.add(report.name)  # the sim thread puts it into the physics at its next step
                if report.name in self._inbox:
                    self.stats["superseded"] += 1
                self._inbox[report.name] = report
                self._inbox.move_to_end(report.name)
                self._cv.notify_all()
            return
        with self._lock:
            self.session.world_changed(report)
            if self.ex is not None:
                self._collect()  # what it did (a replan, a stop) is listed now, not at the next step

    def _mirror(self, name: str) -> None:
        """Put box ``name`` in the plant where the Workbench has it (or take it out), under the lock."""
        self.session.mirror(name)

    def _obstacle_request(self, report) -> _Request:
        with self._lock:
            ex = self.ex
        name = report.name

        def act() -> None:
            if ex is not None and self.ex is ex:  # a task started since: the new executive saw the world then
                self.session.react(report)

        return _Request("obstacle", act, shift_windows=True)

    def change_goal(self, index: int, pose: str) -> None:
        with self._lock:
            ex = self.ex
        if ex is None:
            return

        change = GoalChange(at_s=0.0, goal=int(index), pose=pose)

        def act() -> None:
            if self.ex is ex:
                self.session.handle(change, origin="ui")
                self._collect()

        self._run(_Request("goal", act, shift_windows=True), wait=True)

    # ------------------------------------------------------------------ driver protocol
    def set_plan(self, plan, *, seq: int = 0) -> None:
        """Plans come from the executive itself; None stops the task (the arm then holds still)."""
        if plan is None:
            self.stop_task()

    def step(self, dt_s: float) -> np.ndarray:
        with self._lock:
            if self._to_mirror:
                with self._cv:
                    names, self._to_mirror = self._to_mirror, set()
                for name in sorted(names):
                    self._mirror(name)
            self._owed_s += max(float(dt_s), 0.0)
            dt = self.plant.dt_s
            n = int(self._owed_s / dt + 1e-9)
            self._owed_s -= n * dt
            self._frozen = self.ex is None or dt_s <= 0.0  # paused (or nothing to fly): the plant clock stands
            sw = self._swap
            if sw is not None and self._frozen and abs(self.plant.t - sw.t_at) <= START_S_TOL:
                self._try_serve(sw)
            if self.ex is not None:
                for _ in range(n):
                    sw = self._swap
                    if sw is not None and self.plant.t >= sw.t_at - 0.5 * dt:
                        self._try_serve(sw)
                    self.session.step()
                if self.session.retry_due:
                    self._post_retry()
                self._collect()
            return self.plant.q.copy()

    def _post_retry(self) -> None:
        """The stopped executive's periodic retry, for the replanner (under the sim lock, from ``step``)."""
        self.session.retry_due = False
        if self._retry_posted or not self.realtime:
            self.session.retry_settled()
            return
        self._retry_posted = True
        ex = self.ex

        def act() -> None:
            if self.ex is ex:
                self.session.retry()

        with self._cv:
            self._pending.append(_Request("retry", act, shift_windows=True))
            self._cv.notify_all()

    def _try_serve(self, sw: _Swap) -> None:
        """Swap now if the Workbench is free; else try again next cycle, up to START_S_TOL late, then give the
        request another round (the sim never waits for the Workbench lock here)."""
        wl = self._world_lock
        if wl is None or wl.acquire(blocking=False):
            try:
                self._serve(sw)
            finally:
                if wl is not None:
                    wl.release()
        elif self.plant.t > sw.t_at + START_S_TOL:
            self._swap = None
            self.stats["late"] += 1
            sw.outcome, sw.why = "again", "the Workbench was busy at the swap"
            sw.served.set()

    def apply(self, disturbance) -> DriverEvent:
        """The session acts on it (typed dispatch, ``Session.handle``); the event says what it did or why not."""
        with self._lock:
            t = self.plant.t
            done = self.session.handle(disturbance, origin="ui")
            return DriverEvent(t, "disturbance" if done.acted else "info", done.message)

    def poll_events(self) -> list[DriverEvent]:
        """The events since the last call. Never waits for the sim lock (an in-step plan may hold it for a while
        and the UI worker, which every click needs, calls this after each obstacle event)."""
        with self._events_lock:
            out, self._events = self._events, []
            return out

    def _emit(self, ev: DriverEvent) -> None:
        with self._events_lock:
            self._events.append(ev)

    def state(self) -> DriverState:
        with self._lock:
            q = self.plant.q.copy()
            ex = self.ex
            plan = None if ex is None else ex.plan
            t = self.plant.t
            planning = self.planning
            if plan is None or plan.n_segments == 0 or ex.done:
                return DriverState(q, t, -1, -1, 0.0, self._err, False, self._seq, planning)
            seg = plan.segment_at(t)
            left = max(float(plan.schedule.times_s[seg + 1]) - t, 0.0)
            return DriverState(q, t, seg, int(plan.nodes[seg + 1]), left, self._err, True, self._seq, planning)

    # ------------------------------------------------------------------ deferred replans
    def _run(self, req: _Request, *, wait: bool) -> None:
        """Do ``req.act``: in place when not real time, else through the replanner (module docstring)."""
        if not self.realtime:
            with self._lock:
                req.act()
            return
        with self._cv:
            self._pending.append(req)
            self._cv.notify_all()
        if wait:  # the replanner asks the executive first (it may want no plan) and answers when it has swapped
            req.done.wait()
            if req.error is not None:
                raise req.error

    def _ask(self, req: _Request) -> bool:
        """Run ``req.act`` in DEFER mode (under the lock); True when it wants a plan (``req.calls``)."""
        desk = self._desk
        desk.mode, desk.asked, desk.answers = DEFER, [], []
        try:
            req.act()
            return False
        except _Deferred:
            req.calls = list(desk.asked)
            self.stats["deferred"] += 1
            return True
        finally:
            desk.mode = DIRECT

    def _replanner(self) -> None:
        """The replanner thread: task starts and goal changes first, else the newest obstacle change (mirrored,
        then the executive asked; a plan it wants is computed here, off the lock). A stopped executive's periodic
        retry yields to a waiting obstacle change: the executive retries when it hears of one anyway, and a retry
        round (a plan and its lead) ahead of it only delayed the reaction to what changed."""
        while True:
            skipped: list[_Request] = []
            with self._cv:
                while not self._pending and not self._inbox and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                req = None
                while self._pending and req is None:
                    req = self._pending.pop(0)
                    if req.kind == "retry" and self._inbox:
                        skipped.append(req)
                        req = None
                changed = [] if req is not None else list(self._inbox.values())
                if req is None:
                    self._inbox.clear()
                self._busy = True
            if skipped:
                self.stats["retries_yielded"] += len(skipped)
                with self._lock:
                    self._retry_posted = False
                    self.session.retry_settled()
                for r in skipped:
                    r.done.set()
            try:
                if req is None:
                    req = self._obstacle_request(changed[-1])
                    with self._with_world():
                        if not self._ask(req):  # it keeps what it flies: that decision is for the world of now
                            self._desk.plan_world = max(self._desk.plan_world, _world_key(self.wb)[0])
                            continue
                elif not req.calls:
                    with self._with_world():
                        if not self._ask(req):
                            continue
                self._solve(req)
            except Exception as err:  # a bug must not kill the thread that every replan needs
                if req is not None:
                    req.error = err
                if self.on_error is not None:
                    self.on_error(err)
            finally:
                if req is not None and req.kind == "retry":
                    with self._lock:
                        self._retry_posted = False
                        self.session.retry_settled()
                with self._cv:
                    self._busy = False
                if req is not None:
                    req.done.set()

    def _horizon(self) -> float:
        """The lead an off-lock plan gets: 1.25 x the 90th percentile of the recent plan times + 20 ms (a late
        answer costs a whole round, a long lead only that much more staleness)."""
        recent = sorted(self._plan_times) or [self._plan_s]
        p90 = recent[min(int(0.9 * len(recent)), len(recent) - 1)]
        return min(max(1.25 * p90 + 0.02, HORIZON_S[0]), HORIZON_S[1])

    def _solve(self, req: _Request) -> None:
        boost = 1.0
        while not self._stop:
            req.rounds += 1
            self.stats["rounds"] += 1
            if req.tries > MAX_ROUNDS:
                self.stats["under_lock"] += 1
                with self._with_world():
                    try:
                        req.act()
                    except Exception as err:
                        req.error = err
                return
            weights = self.wb.edge_weights()
            with self._lock:
                t_at, q_at, node = self._when(req, boost, weights)
            t0 = time.perf_counter()
            answers = [self._compute(c, t_at, q_at, node, req.shift_windows) for c in req.calls]
            if self._retry_yields(req):
                return
            while len(answers) < MAX_CHAIN and any(a.error is not None for a in answers[-1:]):
                # The last answer is a failure: find the executive's next call now (DISCOVER), so the whole
                # ladder is ready at the swap instead of costing a round per rung.
                with self._with_world():
                    more = self._discover(req, answers)
                if more is None:
                    break
                req.calls.append(more)
                answers.append(self._compute(more, t_at, q_at, node, req.shift_windows))
                if self._retry_yields(req):
                    return
            took = time.perf_counter() - t0
            self._plan_s = 0.7 * self._plan_s + 0.3 * took
            self._plan_times.append(took)
            self.stats["plan_s_max"] = max(self.stats["plan_s_max"], took)
            sw = _Swap(t_at, req, answers)
            with self._with_world():
                if self._frozen and abs(self.plant.t - t_at) <= START_S_TOL:
                    self._serve(sw)  # nothing moves: swap now
                elif self.plant.t > t_at - 0.5 * self.plant.dt_s:
                    self.stats["late"] += 1  # the arm is past the moment planned for: again, with more lead
                    self.log.append((req.kind, req.rounds, f"late: planned {took:.3f} s for a lead of "
                                                           f"{t_at - (self.plant.t - took):.3f} s"))
                    boost *= 2.0
                    req.lates += 1
                    if req.lates > MAX_LATE:
                        req.tries = MAX_ROUNDS + 1
                    continue
                else:
                    if node is not None:
                        self.stats["spliced"] += 1
                    self._swap = sw
            while not sw.served.wait(0.05):
                if self._stop_asked():
                    return
                with self._lock:  # stopped stepping (paused, task stopped) before the moment came
                    if self._swap is sw and self._frozen and self.plant.t < t_at - START_S_TOL:
                        self._swap = None
                        sw.outcome, sw.why = "again", "the sim stopped before the swap"
                        sw.served.set()
                    elif self._swap is sw and req.kind == "retry" and self._inbox:
                        # an obstacle change came: the executive retries on hearing of it, for the world of now
                        self._swap = None
                        self.stats["retries_yielded"] += 1
                        sw.outcome, sw.why = "yielded", "an obstacle change came before the swap"
                        sw.served.set()
            self.log.append((req.kind, req.rounds, sw.outcome + (f" ({sw.why})" if sw.why else "")))
            if sw.outcome == "yielded":
                return
            if sw.outcome == "again":
                if sw.stale:
                    # The world moved under the plan (a drag): plan again for the world of now. That round also
                    # covers the changes waiting meanwhile (the executive is asked against the current world), and
                    # it is no reason to fall back to planning under the lock.
                    with self._cv:
                        self._inbox.clear()
                        if self._pending:  # a task start or goal change waits: it plans for this world anyway
                            return
                else:
                    req.tries += 1  # a call not computed yet (the executive's fallback ladder), or a late swap
                continue
            if sw.outcome == "error":
                return
            self.stats["served"] += 1
            return

    def _retry_yields(self, req: _Request) -> bool:
        """A retry being planned gives way to an obstacle change that came meanwhile (between its plan calls): the
        executive retries on hearing of it, for the world of now."""
        if req.kind == "retry" and self._inbox:
            self.stats["retries_yielded"] += 1
            return True
        return False

    def _when(self, req: _Request, boost: float, weights: np.ndarray) -> tuple[float, np.ndarray, int | None]:
        """(t_at, the arm's configuration then, the node it is at then or None), under the driver lock."""
        now = float(self.plant.t)
        ex = self.ex
        if self._frozen or ex is None:
            return now, self.plant.q.copy(), None
        h = min(self._horizon() * boost, HORIZON_S[1] * boost)
        plan = ex.plan
        if (req.kind == "obstacle" and plan is not None and plan.n_segments and not ex.done
                and not getattr(ex, "stopped", False)):
            seg = plan.segment_at(now)
            end = float(plan.schedule.times_s[seg + 1])
            v, e = int(plan.nodes[seg + 1]), int(plan.edge_ids[seg])
            if v >= 0 and 0 <= e < len(weights) and now + h <= end <= now + SPLICE_MAX_S and math.isfinite(weights[e]):
                return end, np.array(self.wb.nodes[v], float), v
        t_at = now + h
        return t_at, self._predict(ex, t_at), None

    def _predict(self, ex, t: float) -> np.ndarray:
        """Where the executive's reference puts the arm at plant time ``t`` (the arm tracks it to ~mrad)."""
        if ex.plan is None or ex.done or getattr(ex, "stopped", False):
            return self.plant.q.copy()
        ref, t0, end = getattr(ex, "_ref", None), getattr(ex, "_ref_t0", None), getattr(ex, "_ref_end", None)
        if ref is not None and t0 is not None and end is not None and t <= end:
            from ..tubes import sample_reference

            return np.array(sample_reference(ref, [t - t0])[0][0], float)
        return np.array(ex.plan.at([t])[0][0], float)

    def _compute(self, call: _Call, t_at: float, q_at: np.ndarray, node: int | None, shift_windows: bool) -> _Answer:
        """``call`` moved to the swap moment and planned without the driver lock."""
        kw = dict(call.kwargs)
        start_q = call.start_q
        if start_q is not None:
            kw["start"] = node if node is not None else q_at
            start_q = np.array(self.wb.nodes[node], float) if node is not None else np.array(q_at, float)
        rec = float(kw.get("start_s", 0.0) or 0.0)
        held = rec > call.t_s + 1e-9  # a withheld dispatch: the plan starts when the hold ends
        new = max(t_at, rec) if held else t_at
        shift = new - rec
        kw["start_s"] = new
        if shift_windows:
            if kw.get("windows"):
                kw["windows"] = {k: (lo - shift, hi - shift) for k, (lo, hi) in kw["windows"].items()}
            d = kw.get("duration")
            if isinstance(d, (tuple, list)):
                kw["duration"] = (max(d[0] - shift, 0.0), d[1] - shift)
        done = _Call(call.method, call.args, dict(kw), t_at, start_q)
        world = _world_key(self.wb)
        kw.setdefault("fallback_s", INTERACTIVE_FALLBACK_S)
        kw["current"] = False  # checked again at the swap (``_still_good``): a plan computed again here only costs
        try:
            plan = getattr(self.wb, call.method)(*call.args, **kw)
            return _Answer(done, plan, None, world)
        except PlanningError as err:
            return _Answer(done, None, err, world)

    def _discover(self, req: _Request, answers: list) -> _Call | None:
        """Under both locks: run ``req.act`` answering the computed calls' failures (a success or a call not
        computed aborts it, leaving the executive as it was); the call that follows them, or None."""
        desk = self._desk
        for a in answers:
            a.used = False
        desk.mode, desk.asked, desk.answers = DISCOVER, [], answers
        try:
            req.act()
            return None  # it decided without another plan (e.g. stopped: nothing is reachable)
        except _Deferred as d:
            return None if d.complete else d.call
        except PlanningError:
            return None
        finally:
            desk.mode = DIRECT
            for a in answers:
                a.used = False

    def _stop_asked(self) -> bool:
        """``close`` sets ``_stop`` from another thread: read it afresh (a loop's own test of it says nothing)."""
        return self._stop

    def _serve(self, sw: _Swap) -> None:
        """At the swap moment, under the lock: ask the executive again, answering from ``sw.answers``."""
        self._swap = None
        desk, req = self._desk, sw.req
        desk.mode, desk.asked, desk.answers, desk.refusal_worlds = SERVE, [], sw.answers, []
        try:
            req.act()
            sw.outcome = "served"
            # the executive decided against the world of now, except where it was handed an older refusal
            now = _world_key(self.wb)[0]
            desk.plan_world = max(desk.plan_world, min([now, *desk.refusal_worlds]))
        except _Deferred as d:
            req.calls = list(desk.asked)
            sw.outcome = "again"
            sw.why = "stale: the world changed under the plan" if d.stale else f"{d.call.method} not precomputed"
            sw.stale = d.stale
        except Exception as err:  # a PlanningError of a start, or a bug: the requester reports it
            req.error = err
            sw.outcome = "error"
        finally:
            desk.mode = DIRECT
            sw.served.set()

    # ------------------------------------------------------------------ internals
    def _collect(self) -> None:
        log = self.ex.log
        if log.trace_q:
            self._err = float(np.max(np.abs(np.asarray(log.trace_q[-1]) - np.asarray(log.trace_ref[-1]))))
        while self._seen_esc < len(log.escalations):
            e = log.escalations[self._seen_esc]
            self._emit(DriverEvent(e.t_s, "escalation", f"{e.level}: {e.reason}"))
            self._seen_esc += 1
        while self._seen_events < len(log.events):  # what the ladder gave up on the way (timing, windows)
            e = log.events[self._seen_events]
            self._seen_events += 1
            if e["event"] == "windows_dropped":
                self._emit(DriverEvent(e["t_s"], "escalation", f"{e['reason']}; flying the route untimed"))
            elif e["event"] in ("window_missed", "deadline_missed"):
                self._emit(DriverEvent(e["t_s"], "escalation", e["reason"]))
        for i in range(self._seen_goals, len(log.goals)):
            g = log.goals[i]
            if not g.reached:
                break
            last = i == len(log.goals) - 1
            self._emit(DriverEvent(self.plant.t, "goal", f"reached goal {i} ({g.name})", -1,
                                            None, g.arrival_s, i, self._seq))
            self._seen_goals = i + 1
            if last:
                self._emit(DriverEvent(self.plant.t, "done", "task complete", -1, None, g.arrival_s, -1,
                                                self._seq))
        if len(log.trace_q) > 1000:  # the UI only needs the latest sample; keep the log from growing for hours
            del log.trace_t[:-10], log.trace_q[:-10], log.trace_ref[:-10]


class KinematicPreviewDriver(ExecutiveDriver):
    """The preview: the same session and executive on a plant without dynamics (``sim.KinematicPlant``).

    The arm follows the executive's reference exactly (zero tracking error by construction) and cannot be pushed;
    a delay withholds the next dispatch and a freeze holds the arm, and the executive handles both as on the real
    plant. Deterministic and cheap: what most UI tests run on, and ``chekhov serve --driver preview``.
    """

    name = "kinematic preview"

    def __init__(self, wb, *, q0=None, shortcut: int | None = None):
        super().__init__(wb, q0=q0, shortcut=shortcut, kinematic=True)
