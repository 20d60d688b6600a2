"""The motion executive (paper §4): dispatch the QCP's tubes, track, monitor, and climb the disturbance ladder.

Every 1 ms cycle: state estimate -> reference of the active tube at the scheduled time -> computed-torque command ->
plant step. The monitor compares the estimate with the reference; when the error leaves the tube's re-seed
threshold it escalates, with hysteresis:

1. **absorb**: re-seed the tube's reference from the current state to the *same* target time; accepted when Ruckig
   reaches the goal region by then and a forward simulation of the controller on the robot model (pinocchio) lands
   inside R_g.
2. **reschedule**: keep the path, move the remaining targets (chain STN, elapsed events fixed) so that the current
   segment gets at least its minimum time from the current state; accepted when all windows and the task duration
   still hold.
3. **replan**: a new QCP from the current state through the planner (also at once when an obstacle blocks an edge
   of the remaining plan, or the goal changes). When no plan exists the arm stops within its limits and the
   executive retries until one does.

The executive owns no world model of its own: obstacles and plans come from the Workbench, physics from the Plant.
It never reads or writes the Workbench's arm configuration: every plan call names its start. What it is doing is
one ``Mode`` (``modes.py``: the allowed transitions in one place); the fallback ladder of a plan is ``ladder.py``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numba as nb
import numpy as np

from ..errors import PlanningError, brief
from ..planner import SegmentBounds, Windows, reschedule
from ..planner.schedule import WindowStatus, remaining_window
from ..protocols import PlanningWorld, Plant
from ..robot.limits import NDOF
from ..tubes import ReferenceGenerator, reference, sample_reference
from .ladder import climb
from .modes import Mode

if TYPE_CHECKING:
    from ruckig import Trajectory

    from ..planner.plan import Plan
    from ..planner.route import Goal
    from ..planner.world import UpdateReport
    from ..robot.model import Robot
    from ..scene.model import Scene
    from ..sim.plant import Contact
    from ..tubes import FlowTube, Reference
    from .controller import Command, TubeController
    from .estimator import Estimate, StateEstimator

    Duration = float | tuple[float, float]  # a task's d_max, or its [d_min, d_max] window [s]
    RefRow = tuple[np.ndarray, np.ndarray, np.ndarray]  # (q, q̇, q̈) of the reference at one instant

CONTROL_DT_S = 0.001
SHORTCUT_TRIES = 30  # per plan: ~3 ms on the default scene, motions 1.5-3.5x faster than rest at every node
MONITOR_HOLDOFF_S = 0.05  # hysteresis: at most one escalation per 50 ms
RETRY_S = 0.25  # retry period while stopped without a plan (first, and the least between two tries)
_RETRYING = (Mode.STOPPED, Mode.RETREATING)  # the modes whose ``step`` retries planning at its retry time
THRASH_COUNT = 10  # this many escalations within THRASH_WINDOW_S: the arm is held, stop instead of fighting
THRASH_WINDOW_S = 1.0
HELD_SATURATED_CYCLES = 300  # 0.3 s of unbroken torque saturation: held or pinned as well
RETRY_MAX_S = 2.0  # the period backs off to this while the world stays the same
BRAKE_TORQUE_SHARE = 0.5  # of each motor's torque limit an emergency stop may spend decelerating its joint
STOP_YIELD_RAD = 0.05  # stopped arm forced this far off its brake reference: re-brake from where it is
TRACKING_EVERY = 10  # cycles between samples of the true (unestimated) tracking error for the report
CONTACT_UNBROKEN_S = 0.025  # contacts this close in time, whatever the pairs, are one episode
CLEARANCE_EVERY = 50  # cycles between clearance samples (20 Hz; a distance query costs ~30-350 us)
CLEARANCE_CAP_M = 0.1  # the report's min_clearance_m is capped here ("at least 0.1 m")
CLEARANCE_FLOOR_M = 1e-4  # the smallest query margin (the plant wants one > 0; below it the running min decides)
RESEED_CHECK_S = 1.0  # > the residual's decay time (0.754 s, docs/tubes.md)
RESEED_CHECK_DT_S = 0.02
MAX_CONTACTS_KEPT = 1000
CONTACT_EPISODE_GAP_S = 1.0
REF_CHUNK = 200  # reference instants sampled per batch (200 ms)
_CAN_BE_HELD = frozenset({Mode.FLYING, Mode.PARTIAL, Mode.HOLD, Mode.RETREATING})  # torque saturation stops these


@nb.njit(cache=True)
def _abs_max_diff(a, b):
    m = 0.0
    for i in range(a.size):
        d = abs(a[i] - b[i])
        if d > m:
            m = d
    return m


@nb.njit(cache=True)
def _same(a, b):
    for i in range(a.size):
        if a[i] != b[i]:
            return False
    return True


class ExecutiveWorld(PlanningWorld, Protocol):
    """What the executive needs of its Workbench (or the UI's plan desk): plans and the world's checks
    (``protocols.PlanningWorld``), plus the arm it plans for and the scene it reads the fallback budget from."""

    @property
    def robot(self) -> Robot: ...

    @property
    def scene(self) -> Scene: ...


@runtime_checkable
class Dynamics(Protocol):
    """What only a plant with dynamics answers (``sim.plant.Plant``; the kinematic preview has neither call):
    an ``isinstance`` test tells the two apart before a push or a model error is handed to it."""

    def push(self, body: str | int, force_xyz: Any, torque_xyz: Any = ..., duration_s: float = ...) -> None: ...

    def set_model_error(self, model_error: Mapping[str, float] | Sequence[float] | None) -> None: ...


@dataclass
class Escalation:
    t_s: float
    level: str  # absorb | reschedule | replan | stop | resume
    reason: str
    latency_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"t_s": round(self.t_s, 4), "level": self.level, "reason": self.reason, "latency_s": self.latency_s}


@dataclass
class GoalRecord:
    name: str
    window: tuple[float, float] | None
    reached: bool = False
    arrival_s: float | None = None

    @property
    def met(self) -> bool:
        if not self.reached:
            return False
        if self.window is None:
            return True
        if self.arrival_s is None:  # reached with no arrival time (the executive sets both): no window is met
            return False
        return self.window[0] - 1e-3 <= self.arrival_s <= self.window[1] + 1e-3

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "reached": self.reached, "arrival_s": self.arrival_s,
                "window": list(self.window) if self.window else None, "met": self.met}


@dataclass
class RunLog:
    """Everything the headless report and the UI's live figures need, collected during a run."""

    goals: list[GoalRecord] = field(default_factory=list)
    escalations: list[Escalation] = field(default_factory=list)
    contacts: list[dict[str, Any]] = field(default_factory=list)
    min_clearance_m: float = math.inf
    max_tracking_error_rad: float = 0.0
    saturated_cycles: int = 0
    last_saturated_s: float | None = None
    last_contact_s: float | None = None
    contact_count: int = 0
    contact_episodes: list[dict[str, Any]] = field(default_factory=list)
    cycles: int = 0
    wall_s: float = 0.0
    sim_s: float = 0.0
    events: list[dict[str, Any]] = field(default_factory=list)
    trace_t: list[float] = field(default_factory=list)
    trace_q: list[np.ndarray] = field(default_factory=list)
    trace_ref: list[np.ndarray] = field(default_factory=list)
    plans: list[dict[str, Any]] = field(default_factory=list)
    outcome: str = ""
    deadline_missed_s: float | None = None  # when the task's d_max was seen to have passed (seconds from start)

    def plan_sources(self) -> dict[str, int]:
        """How many of the plans flown came from the graph, a shortcut, the sampling fallback, learned nodes."""
        c = {"graph": 0, "graph+shortcut": 0, "fallback": 0, "learned": 0}
        for p in self.plans:
            if p.get("source") in c:
                c[p["source"]] += 1
        return c

    def counts(self) -> dict[str, int]:
        c = {"absorb": 0, "reschedule": 0, "replan": 0, "stop": 0}
        for e in self.escalations:
            if e.level in c:
                c[e.level] += 1
        return c


class Executive:
    """Flies a task's plan on a plant. ``workbench`` plans and tracks obstacles; ``plant`` is the MuJoCo WAM."""

    def __init__(self, workbench: ExecutiveWorld, plant: Plant, *, controller: TubeController | None = None,
                 estimator: StateEstimator | None = None, trace_every: int = 10, predict: bool = True,
                 shortcut: int = SHORTCUT_TRIES):
        from .controller import TubeController
        from .estimator import StateEstimator

        self.wb = workbench
        #: The sampling fallback's cap per plan [s] (the scene's roadmap.fallback_budget_s); see _fallback_s.
        self._fallback_cap = float(getattr(workbench.scene.roadmap, "fallback_budget_s", 1.0))
        self.plant = plant
        self.robot = workbench.robot
        self.controller = controller or TubeController(self.robot)
        self.estimator = estimator or StateEstimator(self.robot)
        self._reject = self.controller.reject_disturbance
        self._zero = np.zeros(NDOF)
        # the 1 kHz loop calls the unchecked entry points when the estimator / controller have them (~3 us a cycle)
        upd = getattr(self.estimator, "update_arrays", None)
        self._update = upd if upd is not None else (lambda t, z, tau, ff, accel: self.estimator.update(t, z, tau, ff))
        self._command_arrays = getattr(self.controller, "command_arrays", None)
        self._tau_max = np.asarray(self.robot.limits.torque, float)
        self._follow = getattr(plant, "follow", None)  # sim.KinematicPlant: the arm is where the reference is
        self.trace_every = int(trace_every)
        self.predict = predict
        if isinstance(shortcut, bool) or not isinstance(shortcut, (int, np.integer)) or shortcut < 0:
            raise ValueError(f"shortcut: expected a number of tries >= 0, got {brief(shortcut)}")
        self.shortcut = int(shortcut)  # local-tube tries per plan that skip roadmap nodes (0: graph plans only)
        self.log = RunLog()
        self.plan: Plan | None = None  # None until start() adopts the first plan; never None again after it
        self._goals: list[Goal] = []
        self._windows: dict[int, tuple[float, float]] = {}
        self._duration: Duration | None = None
        self._next_goal = 0
        self._seg = 0
        self._ref: Reference | Trajectory | None = None  # the reference being tracked (a tube's, or a brake)
        self._ref_t0 = 0.0
        self._ref_end = 0.0  # _ref_t0 + the reference's duration (kept by _sample_ref)
        self._ref_n = 0  # 1 ms instants of the reference
        self._chunk0 = -1  # the first instant of the loaded chunk
        self._ref_rows: list[RefRow] = []
        self._threshold = math.inf  # the active tube's re-seed threshold (set with its segment)
        self._ref_q: np.ndarray | None = None  # the loaded chunk, (k, 7) each
        self._ref_qd: np.ndarray | None = None
        self._ref_qdd: np.ndarray | None = None
        self._executed: list[float] = []
        self._holdoff_until = -math.inf
        self._mode = Mode.IDLE
        self._hold_then = Mode.FLYING  # the mode a HOLD returns to when it ends
        self._retry_at = math.inf
        self._retry_period = RETRY_S
        self._last_retry_s = -math.inf
        self._dispatch_hold_until = -math.inf
        self._pending_delay = 0.0
        self._t_start = 0.0
        self._last_cmd: Command | None = None
        self._held_prev = False
        self._brake_gen: ReferenceGenerator | None = None
        self._recent: deque[float] = deque(maxlen=THRASH_COUNT)  # times of the latest escalations
        self._thrash_wait = RETRY_S  # doubles while the arm stays held; reset when a segment completes
        self._sat_cycles = 0  # consecutive cycles with a saturated joint
        self._missed: set[str] = set()  # deadline / goal windows already reported as missed
        self._warmed = False
        _abs_max_diff(self._zero, self._zero)  # numba: load the loop's kernels now, not in its first cycle
        _same(self._zero, self._zero)

    # ------------------------------------------------------------------------------------ setup

    def start(self, goals: list[Goal], *, start: Goal | None = None, duration: Duration | None = None,
              windows: dict[int, tuple[float, float]] | None = None,
              goal_names: list[str] | None = None, relax_timing: bool = False, elapsed_s: float = 0.0) -> None:
        """Plan the task (goals in order, windows keyed by goal index, seconds from the task start) and dispatch it.

        ``start``: a pose name, node or configuration (default: where the plant's arm is). ``relax_timing``: a first
        plan refused for its timing is flown untimed (the ladder's second rung; the UI wants that, a headless run
        reports the task infeasible instead). ``elapsed_s``: the task's clock started this long ago (the UI starts
        the executive a frame after the arm reached the start pose, or later when no plan existed then): the
        windows are shifted by it like a replan's, and those already closed are reported and left out."""
        self._goals = list(goals)
        self._windows = dict(windows or {})
        self._duration = duration
        now = self.plant.t
        self._t_start = now - float(elapsed_s)
        names = goal_names or [g if isinstance(g, str) else f"goal{i}" for i, g in enumerate(self._goals)]
        self.log.goals = [GoalRecord(n, self._windows.get(i)) for i, n in enumerate(names)]
        self.estimator.reset(self.plant.t - self.plant.dt_s, self.plant.q, self.plant.qd)
        self._last_cmd = None  # commanded from another estimate than the one just reset
        start = self.plant.q.copy() if start is None else start
        t0 = time.perf_counter()
        windows = self._windows
        if elapsed_s > 0.0:  # the windows and the deadline as seconds from now (the one shifting rule, as a replan's)
            windows, duration = self._goal_windows(elapsed_s, now), self._task_total(elapsed_s, now)
        fallback_s = self._fallback_s(duration)
        if relax_timing:
            rung = climb(self.wb, self._goals, start=start, duration=duration, windows=windows, start_s=now,
                         shortcut=self.shortcut, fallback_s=fallback_s, partial=False)
            plan = rung.plan
            if rung.untimed:
                self.log.events.append({"t_s": self.plant.t, "event": "windows_dropped", "reason": str(rung.refused)})
        else:
            plan = self.wb.plan_route(self._goals, start=start, duration=duration, windows=windows, start_s=now,
                                      shortcut=self.shortcut, fallback_s=fallback_s)
        self.log.events.append({"t_s": self.plant.t, "event": "plan", "latency_s": time.perf_counter() - t0})
        self._warm(plan)
        self._adopt(plan, self.plant.t)

    def _warm(self, plan: Plan) -> None:
        """Once per executive, before anything moves: run the escalation path (an off-segment re-seed, the
        rollout, a brake) on the first plan without keeping anything. numba loads each kernel of it from its
        cache on first use, ~70 ms apiece and ~0.35 s in all, and that stalled the 1 kHz loop at the first push."""
        if self._warmed or plan.n_segments == 0:
            return
        self._warmed = True
        t0 = time.perf_counter()
        tube = plan.tubes[0]
        # off the start region and accelerating: the re-seed mode a push leads to (splits, leftover shares)
        lim = self.robot.limits
        q = np.clip(plan.waypoints[0] + 0.03, lim.position_lower + 0.05, lim.position_upper - 0.05)
        x = np.concatenate([q, np.full(NDOF, 0.1)])
        a0 = np.full(NDOF, 0.1)
        traj = reference(tube, x, float(tube.duration_bounds[0]) * 1.5, a0=a0)
        sample_reference(traj, np.arange(0.0, min(traj.duration, 0.05), CONTROL_DT_S))
        reference(tube, x, 0.0, a0=a0)
        if self.predict:
            from .predict import rollout_end_state

            rollout_end_state(self.robot, self.controller, x, traj, dt_s=max(traj.duration / 4, 1e-3))
        if self._brake_gen is None:
            self._brake_gen = ReferenceGenerator(self.robot.limits)
        self._brake_gen.brake(x[:NDOF], x[NDOF:], acceleration=self._tau_max)
        self.log.events.append({"t_s": self.plant.t, "event": "warm_up", "latency_s": time.perf_counter() - t0})

    @property
    def mode(self) -> Mode:
        return self._mode

    def _set(self, mode: Mode) -> None:
        """Change mode through the state machine (``Mode.to`` raises on a transition it does not allow)."""
        self._mode = self._mode.to(mode)

    def _adopt(self, plan: Plan, now: float) -> None:
        self.plan = plan
        self._seg = 0
        self._executed = [float(plan.schedule.times_s[0])]
        self.log.plans.append({"t_s": now, "nodes": list(plan.nodes), "times_s": plan.schedule.times_s.tolist(),
                               "goal_events": list(plan.goal_events), "source": str(plan.source)})
        self._set(Mode.FLYING)
        if plan.n_segments == 0:
            self._arrive_all(now)
            return
        self._reach(now, 0)
        self._seed_segment(now)

    def _reach(self, now: float, event: int) -> None:
        """The plan's goals at ``event`` are reached now (event 0: where the arm starts, before anything moves)."""
        for idx, ev in enumerate(self._flown.goal_events):
            g = self._next_goal + idx
            if ev == event and g < len(self.log.goals) and not self.log.goals[g].reached:
                self.log.goals[g].reached = True
                self.log.goals[g].arrival_s = now - self._t_start

    @property
    def _flown(self) -> Plan:
        """The plan being flown, for the paths that only run with one: ``start`` adopts the first plan (or raises,
        leaving the executive idle), and nothing sets ``plan`` back to None."""
        plan = self.plan
        assert plan is not None, "executive: no plan (start() adopts the first)"
        return plan

    def _target(self, j: int) -> float:
        return float(self._flown.schedule.times_s[j + 1])

    def _seed_segment(self, now: float, x0: np.ndarray | None = None, a0: np.ndarray | None = None) -> None:
        """(Re)build the active segment's reference from ``x0`` (default: rest at its waypoint) to its target time."""
        j = self._seg
        plan = self._flown
        tube = plan.tubes[j]
        if x0 is None:
            x0 = np.concatenate([plan.waypoints[j], np.zeros(NDOF)])
        remaining = max(self._target(j) - now, 0.0)
        self.controller.use_tube(tube)
        self._ref = reference(tube, x0, remaining, a0=a0)
        self._ref_t0 = now
        self._sample_ref()

    def _sample_ref(self) -> None:
        """Sample the reference lazily, one REF_CHUNK of 1 ms instants at a time (a re-seed stays cheap)."""
        ref = self._ref
        assert ref is not None, "executive: _sample_ref before a reference"  # every caller has just set one
        self._ref_n = int(math.ceil(ref.duration / CONTROL_DT_S)) + 1
        self._ref_end = self._ref_t0 + ref.duration
        if self.plan is not None and self._seg < self.plan.n_segments:  # the monitor's bound for this reference
            self._threshold = self.plan.tubes[self._seg].reseed_threshold_rad
        self._chunk0 = -1
        self._load_chunk(0)

    def _load_chunk(self, k0: int) -> None:
        k1 = min(k0 + REF_CHUNK, self._ref_n)
        t = np.arange(k0, k1) * CONTROL_DT_S
        assert self._ref is not None, "executive: a reference chunk before a reference"  # _sample_ref set it
        self._ref_q, self._ref_qd, self._ref_qdd = sample_reference(self._ref, t)
        # (q, q̇, q̈) row views per instant, made once per chunk: the 1 kHz loop then indexes a list
        self._ref_rows = list(zip(self._ref_q, self._ref_qd, self._ref_qdd))
        self._chunk0 = k0

    def _ref_at(self, now: float) -> RefRow:
        k = round((now - self._ref_t0) / CONTROL_DT_S)
        i = k - self._chunk0
        if 0 <= i < len(self._ref_rows) and k < self._ref_n:  # within the loaded chunk: the 1 kHz case
            return self._ref_rows[i]
        k = min(max(k, 0), self._ref_n - 1)
        i = k - self._chunk0
        if not 0 <= i < len(self._ref_rows):
            self._load_chunk(k)
            i = 0
        return self._ref_rows[i]

    # ------------------------------------------------------------------------------------ loop

    def step(self) -> None:
        """One control cycle (~25-45 us: MuJoCo's step is ~13, RNEA ~2; the rest is this loop's Python)."""
        p = self.plant
        log = self.log
        now = p.t
        last = self._last_cmd
        applied = p.applied_tau
        if last is None:
            est = self._update(now, p.encoders(), applied, None, None)
        else:
            # the last command went to the motors as computed: the estimator may take its acceleration for ABA's
            accel = last.accel if last.n_saturated == 0 and last.accel is not None and _same(applied, last.tau) else None
            est = self._update(now, p.encoders(), applied, last.friction_tau, accel)
        held = p.held is not None
        if held is not self._held_prev:
            if not held:
                self.estimator.reset_disturbance()  # the brake held the arm: its reaction is not a disturbance
            self._held_prev = held
        mode = self._mode
        if mode is Mode.HOLD and now >= self._dispatch_hold_until:  # the withheld dispatch goes now
            self._set(self._hold_then)
            mode = self._mode
        if not mode.flying:  # idle, held (the arm rests on its waypoint), stopped, done
            ref = (self._ref_at(now) if self._ref_q is not None else (est.q, self._zero, self._zero))
            if mode.stopped and now >= self._holdoff_until and _abs_max_diff(est.q, ref[0]) > STOP_YIELD_RAD:
                # Stopped and forced away from the stop (a push, a collision, a joint stop): yield and
                # brake again from where the arm is instead of fighting its way back at full torque.
                self._holdoff_until = now + MONITOR_HOLDOFF_S
                self._brake(now, est)
                log.events.append({"t_s": now, "event": "stop_yield"})
                ref = self._ref_at(now)
            if mode is Mode.STOPPED and now >= self._retry_at:  # yielded after the task: nothing left to plan for
                self._try_resume(now, est)
        else:
            if mode is Mode.RETREATING and now >= self._retry_at:
                self._try_resume(now, est)
            ref = self._ref_at(now)
            err = _abs_max_diff(est.q, ref[0])
            if log.cycles % TRACKING_EVERY == 0:
                true_err = _abs_max_diff(p.q, ref[0])
                if true_err > log.max_tracking_error_rad:
                    log.max_tracking_error_rad = true_err
            if err > self._threshold and now >= self._holdoff_until:
                self._escalate(now, est, ref, f"tracking error {err:.3f} rad > {self._threshold:.3f}")
                ref = self._ref_at(now)
            elif now >= self._ref_end - 1e-9:
                self._segment_end(now, est)
                ref = self._ref_at(now)
        # A stopped arm does not cancel disturbances: against a hand or a table holding it, d̂ would wind up
        # until the motors saturate (measured: 1-5 s at full torque per held run); PD + model holds it instead.
        reject = self._reject and not self._mode.stopped
        if reject is not self.controller.reject_disturbance:
            self.controller.reject_disturbance = reject
        if self._command_arrays is not None:
            cmd = self._command_arrays(est.q, est.qd, est.disturbance if reject else self._zero, *ref)
        else:
            cmd = self.controller.command(est, *ref)
        self._last_cmd = cmd
        if cmd.any_saturated:
            log.saturated_cycles += 1
            log.last_saturated_s = now
            self._sat_cycles += 1
            if self._sat_cycles >= HELD_SATURATED_CYCLES and self._mode in _CAN_BE_HELD:
                self._held(now, est, f"torque saturated for {self._sat_cycles * CONTROL_DT_S:.2f} s")
        elif self._sat_cycles:
            self._sat_cycles = 0
        if self._follow is not None:  # a kinematic plant (the UI's preview) takes the reference itself
            self._follow(ref[0], ref[1])
        p.step(cmd.tau)
        log.cycles += 1
        if p.in_contact:  # every cycle: MuJoCo's contact list of the step just taken (at its start, now), free
            self._record_contacts(p.step_contacts(), now)
        if log.cycles % CLEARANCE_EVERY == 0:
            # Only a distance below the running minimum can change it: querying with that margin (the plant's
            # bound-sphere test then skips most pairs) gives the same minimum as the 0.1 m cap at a fraction of
            # the cost near obstacles (measured ~350 us a query by the bin, 0.35 ms every 50 cycles).
            margin = max(min(CLEARANCE_CAP_M, log.min_clearance_m), CLEARANCE_FLOOR_M)
            log.min_clearance_m = min(log.min_clearance_m, float(p.min_clearance_m(margin)))
        if self.trace_every and log.cycles % self.trace_every == 0:
            log.trace_t.append(now)
            log.trace_q.append(p.q)
            log.trace_ref.append(ref[0].copy())

    def _record_contacts(self, found: list[Contact], t: float) -> None:
        """Contacts found in the state at time ``t``, into the log and its episodes."""
        log = self.log
        for c in found:
            log.contact_count += 1
            if len(log.contacts) < MAX_CONTACTS_KEPT:  # a long run against a wall must not grow without bound
                log.contacts.append({"t_s": t, "robot": c[0], "obstacle": c[1], "distance_m": float(c[2])})
        if found:
            # Episodes: when each contact began is what tells a shove that threw the arm onto the table from the
            # executive driving into it. An arm resting on a surface flickers in and out of contact at 0.1 mm, so
            # touching again one of the same pairs within CONTACT_EPISODE_GAP_S continues the episode.
            pairs = {f"{c[0]}/{c[1]}" for c in found}
            last = log.contact_episodes[-1] if log.contact_episodes else None
            if last is not None:
                gap = t - last["end_s"]
                unbroken = gap <= CONTACT_UNBROKEN_S
                again = gap <= CONTACT_EPISODE_GAP_S and bool(pairs & set(last["pairs"]))
            # a new episode, unless this one goes on (or the kept ones are full: the last one then takes it)
            if last is None or (not (unbroken or again) and len(log.contact_episodes) < MAX_CONTACTS_KEPT):
                ep: dict[str, Any] = {"start_s": t, "end_s": t, "pairs": [], "min_distance_m": math.inf}
                log.contact_episodes.append(ep)
            else:
                ep = last
            ep["end_s"] = t
            ep["pairs"].extend(sorted(pairs - set(ep["pairs"])))
            ep["min_distance_m"] = min(ep["min_distance_m"], *(float(c[2]) for c in found))
            log.last_contact_s = t

    @property
    def done(self) -> bool:
        return self._mode.done

    @property
    def stopped(self) -> bool:
        """Braked at rest with no plan to the remaining goals (retrying), or yielded after the task."""
        return self._mode.stopped

    # ------------------------------------------------------------------------------------ events

    def _segment_end(self, now: float, est: Estimate) -> None:
        """The reference reached its target time: record arrival, dispatch the next segment."""
        j = self._seg
        self._executed.append(now)
        self._thrash_wait = RETRY_S
        k = j + 1
        n_segments = self._flown.n_segments
        if self._mode is Mode.RETREATING:
            if k >= n_segments:  # parked at the retreat node: wait there for a plan
                self._set(Mode.STOPPED)
                self._retry_at = now
                return
            self._seg = k
            self._seed_segment(now)
            return
        self._reach(now, k)
        if k >= n_segments:
            self._plan_finished(now)
            return
        self._seg = k
        if self._pending_delay > 0:
            self._dispatch_hold_until = now + self._pending_delay
            self.log.events.append({"t_s": now, "event": "dispatch_withheld", "duration_s": self._pending_delay})
            self._pending_delay = 0.0
            start = self._dispatch_hold_until
            if self._reschedule_from(start, "dispatch delayed", fixed_now=start, remaining_min=None):
                self._hold(self._mode)
            else:
                self._replan(now, est, "dispatch delayed; reschedule infeasible", start_s=start)
            return
        self._seed_segment(now)

    def _arrive_all(self, now: float) -> None:
        """A plan with no motion: its goals are where the arm already is (all at event 0)."""
        self._reach(now, 0)
        self._plan_finished(now)

    def _hold(self, then: Mode) -> None:
        """The dispatch is withheld until ``_dispatch_hold_until``; then the arm flies on in mode ``then``."""
        self._hold_then = Mode.FLYING if then is Mode.HOLD else then
        self._set(Mode.HOLD)

    def _plan_finished(self, now: float) -> None:
        if self._mode is not Mode.PARTIAL:
            self._set(Mode.DONE)
            self.log.outcome = "completed"
            return
        # A partial plan ends at the last goal it could reach: wait there, retrying for the rest.
        self._set(Mode.STOPPED)
        self._retry_at = now
        nxt = self.log.goals[min(self._next_goal + len(self._flown.goal_events), len(self.log.goals) - 1)].name
        self.log.escalations.append(Escalation(now, "stop", f"waiting for a plan to {nxt}"))
        self._brake(now, self.estimator.estimate)

    def _escalate(self, now: float, est: Estimate, ref: RefRow, reason: str) -> None:
        self._holdoff_until = now + MONITOR_HOLDOFF_S
        self._recent.append(now)
        if len(self._recent) == THRASH_COUNT and now - self._recent[0] <= THRASH_WINDOW_S:
            # Every re-seed is lost again at once: the arm is held or pinned.
            self._held(now, est, f"{reason}; {THRASH_COUNT} escalations in {THRASH_WINDOW_S:.0f} s")
            return
        x = np.concatenate([est.q, est.qd])
        tube = self._flown.tubes[self._seg]
        t0 = time.perf_counter()
        remaining = self._target(self._seg) - now
        if remaining > 0:
            traj = reference(tube, x, remaining, a0=ref[2])
            if (traj.duration <= remaining + 1e-6 and getattr(traj, "mode", "") != "direct"
                    and self._clear(traj) and self._predict_ok(tube, x, traj)):
                self._ref, self._ref_t0 = traj, now
                self._sample_ref()
                self.log.escalations.append(Escalation(now, "absorb", reason, time.perf_counter() - t0))
                return
        t_min = reference(tube, x, 0.0, a0=ref[2]).duration
        if self._reschedule_from(now, reason, x=x, a0=ref[2], remaining_min=t_min, t0=t0):
            return
        self._replan(now, est, reason + "; reschedule infeasible")

    def _held(self, now: float, est: Estimate, why: str) -> None:
        """The arm does not follow its reference: stop and yield rather than push at full torque against
        whatever holds it; the retries resume when it is let go, waiting twice as long each time it is not."""
        self._recent.clear()
        self._sat_cycles = 0
        self._stop(now, est, f"{why}: the arm does not follow (held or pinned)")
        self._retry_at = now + self._thrash_wait
        self._thrash_wait = min(2.0 * self._thrash_wait, RETRY_MAX_S)

    def _clear(self, traj: Reference) -> bool:
        """A re-seeded reference leaves the checked segment while its residual decays (<= the tube's corridor,
        at most the residual time): check that part against the current world before flying it."""
        t = np.arange(0.0, min(traj.duration, RESEED_CHECK_S), RESEED_CHECK_DT_S)
        q = sample_reference(traj, t)[0]
        return bool(self.wb.is_valid_batch(q).all())

    def _predict_ok(self, tube: FlowTube, x: np.ndarray, traj: Reference) -> bool:
        """Forward-simulate the controller on the robot model (no disturbance) and test the end state against R_g."""
        if not self.predict:
            return True
        from .predict import rollout_end_state

        end = rollout_end_state(self.robot, self.controller, x, traj, dt_s=0.004)
        return tube.goal_region.contains(end)

    def _reschedule_from(self, now: float, reason: str, *, x: np.ndarray | None = None, a0: np.ndarray | None = None,
                         remaining_min: float | None = None, fixed_now: float | None = None,
                         t0: float | None = None) -> bool:
        t0 = time.perf_counter() if t0 is None else t0
        plan = self._flown
        j = self._seg
        lo = np.array([t.duration_bounds[0] for t in plan.tubes])
        hi = np.array([t.duration_bounds[1] for t in plan.tubes])
        executed = self._executed[: j + 1]
        windows = None
        if self._windows:  # absolute times; a window already missed is reported and left out, not rescheduled for
            live = self._goal_windows(now - self._t_start, now)
            w = {plan.goal_events[i - self._next_goal]: (self._t_start + a, self._t_start + b)
                 for i, (a, b) in self._windows.items()
                 if i in live and 0 <= i - self._next_goal < len(plan.goal_events)}
            windows = Windows.from_mapping(plan.n_segments + 1, w) if w else None
        # the task total bounds t_n - t_0 of this chain, whose t_0 came after the task start
        total = self._task_total(float(executed[0]) - self._t_start, now)
        rem_min = float(lo[j]) if remaining_min is None else float(remaining_min)
        try:
            sched = reschedule(SegmentBounds(lo, hi), executed, now, rem_min, windows=windows, total_s=total,
                               remaining_max_s=max(rem_min, float(hi[j])), speed=plan.schedule.speed)
        except PlanningError as err:
            self.log.events.append({"t_s": now, "event": "reschedule_failed", "reason": str(err)})
            return False
        self.plan = plan.with_schedule(sched)
        if x is not None:
            traj = reference(plan.tubes[j], x, self._target(j) - now, a0=a0)
            if getattr(traj, "mode", "") == "direct" or not self._clear(traj):
                self.plan = plan
                self.log.events.append({"t_s": now, "event": "reschedule_rejected", "reason": "re-seeded reference not clear"})
                return False
            self._ref = traj
            self._ref_t0 = now
            self._sample_ref()
        else:
            self.controller.use_tube(plan.tubes[j])  # a delayed dispatch of segment j: its tube's gains
            self._ref = reference(plan.tubes[j], np.concatenate([plan.waypoints[j], np.zeros(NDOF)]),
                                  self._target(j) - (fixed_now or now))
            self._ref_t0 = fixed_now or now
            self._sample_ref()
        self.log.escalations.append(Escalation(now, "reschedule", reason, time.perf_counter() - t0))
        return True

    def _fallback_s(self, duration: Duration | None) -> float:
        """What a replan's sampling fallback may spend: the task's remaining slack, capped by the scene's budget.
        With a deadline, at most half of the time left before it (the motion needs the rest), never under 50 ms."""
        if duration is None:
            return self._fallback_cap
        d_max = float(duration) if isinstance(duration, (int, float)) else float(duration[1])
        return max(min(self._fallback_cap, 0.5 * d_max), 0.05)

    def _task_total(self, elapsed_s: float, now: float) -> tuple[float, float] | None:
        """The task's duration window left ``elapsed_s`` after its start, or None (no deadline, or one already
        missed: reported once, then the goals are still flown, late, rather than stopping the arm)."""
        if self._duration is None:
            return None
        d = self._duration if not isinstance(self._duration, (int, float)) else (0.0, float(self._duration))
        left = remaining_window(d, elapsed_s, "duration")
        if left.status is WindowStatus.MISSED:
            self._note_missed(now, "deadline", f"task duration [{d[0]:g}, {d[1]:g}] s")
            return None
        return left.lo_s, left.hi_s

    def _goal_windows(self, elapsed_s: float, now: float) -> dict[int, tuple[float, float]]:
        """Windows of the goals not reached yet, as seconds after ``elapsed_s``; missed ones reported and left out."""
        out = {}
        for i, w in self._windows.items():
            if i < len(self.log.goals) and self.log.goals[i].reached:
                continue
            left = remaining_window(w, elapsed_s, f"windows[{i}]")
            if left.status is WindowStatus.MISSED:
                self._note_missed(now, f"window{i}", f"goal {i} ({self.log.goals[i].name}) window "
                                                      f"[{w[0]:g}, {w[1]:g}] s")
                continue
            out[i] = (w[0] - elapsed_s, w[1] - elapsed_s)
        return out

    def _note_missed(self, now: float, key: str, what: str) -> None:
        if key in self._missed:
            return
        self._missed.add(key)
        if key == "deadline":
            self.log.deadline_missed_s = now - self._t_start
        self.log.events.append({"t_s": now, "event": "deadline_missed" if key == "deadline" else "window_missed",
                                "reason": f"{what} has passed at {now - self._t_start:.3f} s; flying on without it"})

    def _replan(self, now: float, est: Estimate, reason: str, start_s: float | None = None) -> bool:
        t0 = time.perf_counter()
        # a withheld dispatch (delay) stays withheld: the new plan starts when the hold ends
        start_s = max(now, self._dispatch_hold_until) if start_s is None else start_s
        was_stopped = self._mode is Mode.STOPPED
        x = np.concatenate([est.q, est.qd])
        remaining = self._remaining_goals()
        # windows and the total count from the task start; the new plan's times count from start_s
        el = start_s - self._t_start
        windows = {i - self._next_goal: w for i, w in self._goal_windows(el, now).items() if i >= self._next_goal}
        duration = self._task_total(el, now)
        try:  # the one fallback ladder (ladder.py): timed, untimed, the reachable head of the goals
            rung = climb(self.wb, remaining, start=est.q, duration=duration, windows=windows, start_s=start_s,
                         shortcut=self.shortcut, fallback_s=self._fallback_s(duration))
        except PlanningError as err:
            return self._no_plan(now, est, f"{reason}; no plan: {err}")
        plan, refused = rung.plan, rung.refused
        if rung.untimed:
            self.log.events.append({"t_s": now, "event": "windows_dropped", "reason": str(refused)})
        elif rung.goals is not None:
            assert refused is not None, "ladder: a partial rung without its refusal"  # climb's rung 3 keeps it
            k = len(plan.goal_events)
            self.log.events.append({"t_s": now, "event": "partial_plan", "goals": k, "reason": str(refused)})
            reason = (f"{reason}; goals after {self.log.goals[self._next_goal + k - 1].name} unreachable "
                      f"({refused.reason}): going that far")
        self.log.escalations.append(Escalation(now, "replan", reason, time.perf_counter() - t0))
        if was_stopped:  # resumed (a retry, a goal change or an obstacle event found a plan)
            self.log.escalations.append(Escalation(now, "resume", "a plan exists again"))
            self.estimator.reset_disturbance()  # whatever held the arm while it was stopped is not a disturbance
            self._retry_period = RETRY_S
        flying = Mode.PARTIAL if rung.goals is not None else Mode.FLYING
        self.plan = plan
        self._seg = 0
        self._executed = [start_s]
        self.log.plans.append({"t_s": now, "nodes": list(plan.nodes), "times_s": plan.schedule.times_s.tolist(),
                               "goal_events": list(plan.goal_events), "source": str(plan.source)})
        if plan.n_segments == 0:
            self._set(flying)
            self._arrive_all(now)
            return True
        self._reach(now, 0)
        if start_s > now:  # dispatch withheld until start_s: the arm waits at rest where it is
            self._hold(flying)
            self._seed_segment(start_s)
        else:
            self._set(flying)
            self._seed_segment(now, x)
        return True

    def _remaining_goals(self) -> list[Goal]:
        done = sum(1 for g in self.log.goals if g.reached)
        self._next_goal = done
        return self._goals[done:]

    def _no_plan(self, now: float, est: Estimate, reason: str) -> bool:
        """No plan to the goals: back off to a node the arm came through (away from what blocked it), else stop."""
        if self._mode in (Mode.STOPPED, Mode.RETREATING, Mode.YIELDED):
            self._retry_at = now + RETRY_S
            return False
        flown = self.plan
        back = [v for v in reversed(flown.nodes[: self._seg + 1]) if v >= 0] if flown is not None else []
        for v in back[:3]:
            try:
                plan = self.wb.plan(int(v), start=est.q, start_s=now)
            except PlanningError:
                continue
            self.log.escalations.append(Escalation(now, "stop", f"{reason}; retreating to node {v}"))
            self.plan, self._seg, self._executed = plan, 0, [now]
            self._set(Mode.RETREATING)
            self._retry_at = now + RETRY_S
            if plan.n_segments == 0:
                return self._stop(now, est, reason)
            self._seed_segment(now, np.concatenate([est.q, est.qd]))
            return False
        return self._stop(now, est, reason)

    def _stop(self, now: float, est: Estimate, reason: str) -> bool:
        """No plan: brake to rest within the limits where the arm is, and retry periodically."""
        self._brake(now, est)
        if not self._mode.stopped:
            self.log.escalations.append(Escalation(now, "stop", reason))
        if self._mode is not Mode.YIELDED:
            self._set(Mode.YIELDED if self._mode is Mode.DONE else Mode.STOPPED)
        self._retry_at = now + RETRY_S
        return False

    def _brake(self, now: float, est: Estimate) -> None:
        if self._brake_gen is None:
            self._brake_gen = ReferenceGenerator(self.robot.limits)
        # An emergency stop brakes with what the motors can do (half the torque limit over the joint's own
        # inertia), not the planning limits: a shoved wrist at 7 rad/s would otherwise need 4 rad to stop.
        inertia = np.diag(self.robot.mass_matrix(est.q))
        self._ref = self._brake_gen.brake(est.q, est.qd, acceleration=BRAKE_TORQUE_SHARE * self._tau_max / inertia)
        self._ref_t0 = now
        self._sample_ref()

    # ------------------------------------------------------------------------------- retries taken by the caller
    # A front that plans on another thread (the UI's replanner) takes the stopped executive's retries out of
    # ``step``, which runs on the sim thread under its lock (``Session.defer_retries``).

    def retry_due(self, now: float) -> bool:
        """Stopped or retreating, with a retry due at ``now``: ``step`` would plan here."""
        return self._mode in _RETRYING and self._retry_at <= now

    def take_retry(self) -> None:
        """The caller plans this retry itself (``retry``): ``step`` will not, until ``retry_settled``."""
        self._retry_at = math.inf

    def retry(self, now: float, est: Estimate) -> None:
        """The retry ``step`` would have made: plan from ``est``; a plan resumes the task, none backs the period off."""
        if self._mode in _RETRYING:
            self._try_resume(now, est)

    def retry_settled(self, now: float) -> None:
        """A taken retry ended without deciding (dropped, superseded): ``step`` retries again, RETRY_S from now."""
        if self._mode in _RETRYING and self._retry_at == math.inf:
            self._retry_at = now + RETRY_S

    def _try_resume(self, now: float, est: Estimate) -> None:
        """Retry while stopped: every RETRY_S at first, backing off to RETRY_MAX_S while nothing changes
        (a stopped arm far from the roadmap costs ~20 local tubes per try); obstacle events retry at once."""
        self._last_retry_s = now
        if not self._replan(now, est, "resume after stop"):
            self._retry_period = min(2.0 * self._retry_period, RETRY_MAX_S)
            self._retry_at = now + self._retry_period

    # ------------------------------------------------------------------------------- world events

    def push(self, link: int, force_n, torque_nm=(0.0, 0.0, 0.0), duration_s: float = 0.1) -> None:
        plant = self.plant
        if not isinstance(plant, Dynamics):
            raise TypeError(f"push: {type(plant).__name__} has no dynamics to push (the kinematic preview)")
        plant.push(int(link), force_n, torque_nm, duration_s)
        self.log.events.append({"t_s": self.plant.t, "event": "push", "link": int(link), "force_n": list(force_n)})

    def delay(self, duration_s: float) -> None:
        """Withhold the next dispatch by ``duration_s`` (the paper's late start)."""
        self._pending_delay += float(duration_s)
        self.log.events.append({"t_s": self.plant.t, "event": "delay", "duration_s": float(duration_s)})

    def freeze(self, duration_s: float) -> None:
        self.plant.freeze(duration_s)
        self.log.events.append({"t_s": self.plant.t, "event": "freeze", "duration_s": float(duration_s)})

    def change_goal(self, index: int, pose: str) -> None:
        now = self.plant.t
        self._goals[index] = pose
        self.log.goals[index].name = pose
        self.log.events.append({"t_s": now, "event": "goal_change", "goal": index, "pose": pose})
        if not self.log.goals[index].reached and not self._mode.done:
            est = self.estimator.estimate
            self._replan(now, est, f"goal {index} changed to {pose}")

    def obstacle_event(self, report: UpdateReport, moved_box_name: str) -> None:
        """After the Workbench applied an obstacle change: replan at once if the remaining plan is blocked.

        After the task the arm holds its last goal (a shove is fought off), unless the change put an obstacle
        onto the arm itself: holding the goal inside a box would push against it at full torque, so the arm
        yields and brakes where the box leaves it (a stop; there is nothing left to plan for)."""
        if self.plan is None:
            return
        if self._mode.done:
            if self._mode is Mode.DONE:
                est = self.estimator.estimate
                if self.wb.clearance(est.q) <= 0.0:
                    self._stop(self.plant.t, est, f"obstacle {moved_box_name} is on the arm after the task")
            return
        w = self.wb.edge_weights()
        remaining = [e for e in self.plan.edge_ids[self._seg:] if e >= 0]
        blocked = [e for e in remaining if not np.isfinite(w[e])]
        local_blocked = self._local_blocked()
        now = self.plant.t
        if blocked or local_blocked:
            est = self.estimator.estimate
            what = f"edge {blocked[0]}" if blocked else "a local tube"
            if self._mode is Mode.RETREATING:  # the retreat itself is blocked: stop where we are
                self._stop(now, est, f"obstacle {moved_box_name} blocks the retreat")
                return
            self._replan(now, est, f"obstacle {moved_box_name} blocks {what} of the plan")
        elif self._mode is Mode.STOPPED:
            if now >= self._last_retry_s + RETRY_S:
                self._try_resume(now, self.estimator.estimate)
            else:  # the world changed: do not wait out a long back-off
                self._retry_at = min(self._retry_at, self._last_retry_s + RETRY_S)

    def _local_blocked(self) -> bool:
        from ..roadmap.edges import segment_samples

        plan = self._flown
        for j in range(self._seg, plan.n_segments):
            if plan.edge_ids[j] < 0:
                S = segment_samples(plan.waypoints[j], plan.waypoints[j + 1], self.wb.resolution_rad)
                # the rule the planner accepted it by: a start inside the margin may back out of it
                if not self.wb.segment_clear(S, from_start=j == 0 and plan.nodes[0] < 0):
                    return True
        return False
