"""What moves the arm in the workbench: a pluggable driver with ``step(dt) -> q``.

The UI owns no dynamics and no planner. It hands the task to a driver, steps it from its sim thread and draws
the q it returns. Both drivers (``executive_driver.py``) are one ``executive.Session``: the executive plans, flies
and replans; ``ExecutiveDriver`` on the MuJoCo plant, ``KinematicPreviewDriver`` on a kinematic one (the arm is
exactly where the reference puts it; it cannot be pushed).
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Sequence
from typing import TYPE_CHECKING, Callable, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from ..executive.modes import Mode
    from ..planner.plan import Plan
    from ..planner.world import UpdateReport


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

    Every driver plans by itself (``plans_itself = True``): it also offers ``start_task(goals, duration=,
    windows=, goal_names=, seq=, elapsed_s=)``, ``plan()``, ``obstacle_event(report)`` and ``change_goal(index,
    pose)``; the UI hands it tasks and obstacle changes, and reports goals from its ``goal`` events.

    The UI's sim thread (``ui/sim.py``) is the only caller of ``step`` while it runs; ``state``, ``plan`` and
    ``poll_events`` feed its snapshots, and the other calls come from the UI worker.
    """

    name: str

    def step(self, dt_s: float) -> np.ndarray:
        """Advance by ``dt_s`` seconds of task time (0 = paused) and return the arm's q (7,)."""

    def set_plan(self, plan, *, seq: int = 0) -> None:
        """None stops the task (the arm holds still); plans come from the driver's own executive."""

    def apply(self, disturbance) -> DriverEvent:
        """Act on a scene disturbance value object (Push, Delay, Freeze, ...) or say why not (the event is
        returned, not also queued for ``poll_events``)."""

    def poll_events(self) -> list[DriverEvent]:
        """Events since the last poll, oldest first."""

    def state(self) -> DriverState: ...

    #: Called with an error the driver's own replanner thread caught (None: not reported).
    on_error: Callable[[BaseException], None] | None

    @property
    def mode(self) -> Mode:
        """The executive's mode (``Mode.IDLE`` without a task)."""

    def start_task(self, goals: Sequence[str], *, duration: tuple[float, float] | None = None,
                   windows: dict[int, tuple[float, float]] | None = None, goal_names: list[str] | None = None,
                   seq: int = 0, elapsed_s: float = 0.0) -> None:
        """Plan and fly ``goals`` from where the arm is, the task clock started ``elapsed_s`` ago (PlanningError:
        no plan)."""

    def plan(self) -> Plan | None:
        """The plan being flown (None: no task, or stopped without one)."""

    def obstacle_event(self, report: UpdateReport) -> None:
        """Let the executive react to a Workbench obstacle change."""

    def change_goal(self, index: int, pose: str) -> None:
        """Retarget goal ``index`` of the running task to pose ``pose``."""
