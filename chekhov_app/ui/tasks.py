"""A running task as the UI sees it: which goals are left and what their windows mean *now*.

Scene windows and the task duration are seconds from the task start. Whenever the UI (re)plans the rest of the
task at task time ``now_s``, the remaining goals keep their absolute windows, shifted into the new plan's
clock; a window that has already closed is dropped and reported, so the arm still finishes the task and the
escalation is visible instead of the plan silently failing.

The task clock is the sim's (``SimSnapshot.sim_s``, which stops while paused): a run keeps only the sim time
at which its clock started, so the sim thread never writes to it and the worker reads one consistent value.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Route:
    """What to hand ``Workbench.plan_route``: goals, windows by goal index, duration; plus what was dropped."""

    goals: tuple[str, ...]
    windows: dict[int, tuple[float, float]] | None
    duration: tuple[float, float] | None
    dropped: tuple[str, ...] = ()


@dataclass
class TaskRun:
    """``phase``: "approach" (untimed, to the start pose) then "task" (the clock runs from 0)."""

    name: str
    start: str | None
    goals: list[str]
    windows: dict[int, tuple[float, float]] = field(default_factory=dict)
    duration: tuple[float, float] | None = None
    phase: str = "task"
    reached: int = 0  # goals reached so far in this pass
    clock0_s: float = 0.0  # sim seconds at which the task clock started
    loops: int = 0

    @classmethod
    def from_task(cls, task) -> "TaskRun":
        windows = {i: tuple(g.window) for i, g in enumerate(task.goals) if g.window is not None}
        return cls(task.name, task.start, [g.pose for g in task.goals], windows,
                   tuple(task.duration) if task.duration else None, phase="approach")

    @classmethod
    def go_to(cls, pose: str) -> "TaskRun":
        return cls(f"go to {pose}", None, [pose])

    def clock(self, sim_s: float) -> float:
        """Task time at sim time ``sim_s`` (0 during the untimed approach)."""
        return sim_s - self.clock0_s if self.timed else 0.0

    @property
    def timed(self) -> bool:
        return self.phase == "task"

    @property
    def finished(self) -> bool:
        return self.phase == "task" and self.reached >= len(self.goals)

    @property
    def next_goal(self) -> str | None:
        if self.phase == "approach":
            return self.start
        return self.goals[self.reached] if self.reached < len(self.goals) else None

    def route(self, now_s: float) -> Route:
        """The rest of the task planned at task time ``now_s`` (s from the task start)."""
        if self.phase == "approach":
            return Route((self.start,), None, None)
        left = tuple(self.goals[self.reached:])
        windows: dict[int, tuple[float, float]] = {}
        dropped = []
        for i, pose in enumerate(left):
            win = self.windows.get(self.reached + i)
            if win is None:
                continue
            lo, hi = win[0] - now_s, win[1] - now_s
            if hi < 0.0:
                dropped.append(f"the window of goal {self.reached + i} ({pose!r}) closed {-hi:.2f} s ago")
                continue
            windows[i] = (max(lo, 0.0), hi)
        duration = None
        if self.duration is not None:
            lo, hi = self.duration[0] - now_s, self.duration[1] - now_s
            if hi < 0.0:
                dropped.append(f"the task deadline passed {-hi:.2f} s ago")
            else:
                duration = (max(lo, 0.0), hi)
        return Route(left, windows or None, duration, tuple(dropped))

    def goal_reached(self, sim_s: float = 0.0) -> None:
        """Advance past the goal just reached at sim time ``sim_s`` (the start pose ends the approach and starts
        the clock)."""
        if self.phase == "approach":
            self.phase, self.clock0_s, self.reached = "task", sim_s, 0
        else:
            self.reached += 1

    def restart(self, sim_s: float = 0.0) -> None:
        self.loops += 1
        self.reached, self.clock0_s = 0, sim_s
        self.phase = "approach" if self.start is not None else "task"

    def rename(self, old: str, new: str) -> None:
        self.goals = [new if g == old else g for g in self.goals]
        if self.start == old:
            self.start = new
