"""A running task as the UI sees it: an approach to its start pose, then its goals, and the task clock.

Scene windows and the task duration are seconds from the task start. The UI hands the goals left to the driver's
session together with how long ago the task clock started (``elapsed_s``); shifting the windows into a plan's
clock, and reporting those already closed, is the executive's (one rule for every front, not a copy here).

The task clock is the sim's (``SimSnapshot.sim_s``, which stops while paused): a run keeps only the sim time
at which its clock started, so the sim thread never writes to it and the worker reads one consistent value.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Route:
    """What to hand the session: goals left, their windows by index into ``goals`` and the task duration, both as
    seconds from the task start (None: untimed)."""

    goals: tuple[str, ...]
    windows: dict[int, tuple[float, float]] | None
    duration: tuple[float, float] | None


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

    def route(self) -> Route:
        """The rest of the task: the untimed approach, or the goals not reached yet with their windows."""
        if self.phase == "approach":
            assert self.start is not None  # an approach is made only to a named start
            return Route((self.start,), None, None)
        left = tuple(self.goals[self.reached:])
        windows = {i: self.windows[self.reached + i] for i in range(len(left)) if self.reached + i in self.windows}
        return Route(left, windows or None, self.duration)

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
