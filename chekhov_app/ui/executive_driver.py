"""The workbench's real driver: the MuJoCo WAM (``sim.Plant``) flown by the motion executive.

Unlike the kinematic preview, this driver *plans itself*: the UI hands it the task's remaining goals
(``start_task``) and every obstacle change (``obstacle_event``), and the executive plans, tracks, absorbs,
reschedules and replans on its own (paper §4). The UI draws whatever plan the executive currently flies
(``plan()``) and lists its escalations. Stepping runs the executive's 1 ms control cycles for the frame's
``dt`` of simulated time, so the arm moves in real time while the sim keeps up (~35 us per cycle).
"""

from __future__ import annotations

import threading

import numpy as np

from .driver import DriverEvent, DriverState

MAX_CYCLES_PER_STEP = 100  # a stalled frame loop catches up by at most 0.1 s of sim per frame


class ExecutiveDriver:
    """MuJoCo plant + Executive behind the UI's driver protocol (plus the task-level calls it needs)."""

    name = "executive (MuJoCo)"
    plans_itself = True

    def __init__(self, wb, *, seed: int = 0, shortcut: int | None = None):
        from ..sim.plant import Plant

        self.wb = wb
        self.shortcut = shortcut  # Executive(shortcut=...); None keeps the executive's default
        self.plant = Plant(wb.robot, wb.scene, seed=seed)
        self.plant.reset(np.asarray(wb.current_q, float))
        self.ex = None
        self._lock = threading.RLock()
        self._events: list[DriverEvent] = []
        self._seen_goals = 0
        self._seen_esc = 0
        self._seq = 0
        self._err = 0.0

    # ------------------------------------------------------------------ task level
    def start_task(self, goals, *, duration=None, windows=None, goal_names=None, seq: int = 0) -> None:
        """Plan and dispatch ``goals`` from the arm's state; PlanningError if no plan exists."""
        from ..executive.executive import Executive

        with self._lock:
            self.wb.current_q = self.plant.q.copy()
            ex = Executive(self.wb, self.plant, **({} if self.shortcut is None else {"shortcut": self.shortcut}))
            ex.start(list(goals), duration=duration, windows=windows, goal_names=goal_names)
            self.ex, self._seq = ex, seq
            self._seen_goals = self._seen_esc = 0

    def stop_task(self) -> None:
        with self._lock:
            self.ex = None

    def plan(self):
        with self._lock:
            return None if self.ex is None else self.ex.plan

    def obstacle_event(self, report) -> None:
        """Mirror a Workbench obstacle change into the physics and let the executive react to it."""
        with self._lock:
            box = self.wb.obstacles.get(report.name)
            if report.event == "remove":
                self.plant.remove_obstacle(report.name)
            elif report.event == "add":
                self.plant.add_obstacle(box)
            else:
                self.plant.move_obstacle(report.name, box.position, box.wxyz)
            if self.ex is not None:
                self.ex.obstacle_event(report, report.name)

    def change_goal(self, index: int, pose: str) -> None:
        with self._lock:
            if self.ex is not None:
                self.ex.change_goal(int(index), pose)

    # ------------------------------------------------------------------ driver protocol
    def set_plan(self, plan, *, seq: int = 0) -> None:
        """Plans come from the executive itself; None stops the task (the arm then holds still)."""
        if plan is None:
            self.stop_task()

    def step(self, dt_s: float) -> np.ndarray:
        with self._lock:
            n = min(int(round(max(float(dt_s), 0.0) / self.plant.dt_s)), MAX_CYCLES_PER_STEP)
            if self.ex is not None:
                for _ in range(n):
                    self.ex.step()
                self._collect()
            return self.plant.q.copy()

    def apply(self, disturbance) -> DriverEvent:
        kind = getattr(disturbance, "kind", type(disturbance).__name__)
        with self._lock:
            t = self.plant.t
            if kind == "push":
                self.plant.push(int(disturbance.link), disturbance.force_n, disturbance.torque_nm, disturbance.duration_s)
                ev = DriverEvent(t, "disturbance", f"push link {disturbance.link}: {list(disturbance.force_n)} N "
                                 f"for {disturbance.duration_s:g} s")
            elif kind in ("delay", "freeze") and self.ex is not None:
                getattr(self.ex, kind)(float(disturbance.duration_s))
                ev = DriverEvent(t, "disturbance", f"{kind} {disturbance.duration_s:g} s")
            elif kind == "freeze":
                self.plant.freeze(float(disturbance.duration_s))
                ev = DriverEvent(t, "disturbance", f"freeze {disturbance.duration_s:g} s")
            else:
                ev = DriverEvent(t, "info", f"{kind}: needs a running task")
            return ev

    def poll_events(self) -> list[DriverEvent]:
        with self._lock:
            out, self._events = self._events, []
            return out

    def state(self) -> DriverState:
        with self._lock:
            q = self.plant.q.copy()
            ex = self.ex
            plan = None if ex is None else ex.plan
            t = self.plant.t
            if plan is None or plan.n_segments == 0 or ex.done:
                return DriverState(q, t, -1, -1, 0.0, self._err, False, self._seq)
            seg = plan.segment_at(t)
            left = max(float(plan.schedule.times_s[seg + 1]) - t, 0.0)
            return DriverState(q, t, seg, int(plan.nodes[seg + 1]), left, self._err, True, self._seq)

    # ------------------------------------------------------------------ internals
    def _collect(self) -> None:
        log = self.ex.log
        if log.trace_q:
            self._err = float(np.max(np.abs(np.asarray(log.trace_q[-1]) - np.asarray(log.trace_ref[-1]))))
        while self._seen_esc < len(log.escalations):
            e = log.escalations[self._seen_esc]
            self._events.append(DriverEvent(e.t_s, "escalation", f"{e.level}: {e.reason}"))
            self._seen_esc += 1
        for i in range(self._seen_goals, len(log.goals)):
            g = log.goals[i]
            if not g.reached:
                break
            last = i == len(log.goals) - 1
            self._events.append(DriverEvent(self.plant.t, "goal", f"reached goal {i} ({g.name})", -1,
                                            None, g.arrival_s, i, self._seq))
            self._seen_goals = i + 1
            if last:
                self._events.append(DriverEvent(self.plant.t, "done", "task complete", -1, None, g.arrival_s, -1,
                                                self._seq))
        if len(log.trace_q) > 1000:  # the UI only needs the latest sample; keep the log from growing for hours
            del log.trace_t[:-10], log.trace_q[:-10], log.trace_ref[:-10]

