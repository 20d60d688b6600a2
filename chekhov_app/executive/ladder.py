"""The one fallback ladder of a (re)plan: what to ask the planner next when a request is refused.

1. the remaining goals with their windows and the task duration;
2. when the refusal is about timing (``err.reason.is_timing``): the same route untimed (the windows are dropped and
   reported; the arm still flies the task, late, instead of standing still);
3. when the world has no route to a later goal (``err.reason.no_route``, goal side): the longest reachable head of
   the goals, windows kept where they still hold, else untimed (the arm goes as far as it can and waits there).

Every front (headless, UI, benches) gets this ladder through the executive; there is no other copy. The planner is
anything with the Workbench's ``plan_route`` (the UI's plan desk stands in for it while it plans off the sim lock:
the ladder's calls come in the same order whoever answers them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import PlanningError

if TYPE_CHECKING:
    from ..planner.plan import Plan
    from ..planner.route import Goal
    from ..protocols import Planner


@dataclass(frozen=True)
class Rung:
    """The plan a ladder found and how far down it had to go. ``refused``: the first refusal (None at rung 1)."""

    plan: Plan
    untimed: bool = False  # rung 2: the windows and the duration were dropped
    goals: int | None = None  # rung 3: only this many goals (the reachable head)
    refused: PlanningError | None = None


def goal_side(err: PlanningError) -> bool:
    """The refusal concerns a goal, not the start: only then can leaving later goals out help (a start-side
    failure - limits, collision, no tube out - fails every head)."""
    return err.reason.no_route and not err.start_side


def climb(planner: Planner, goals: Sequence[Goal], *, start: Goal, duration: Any,
          windows: dict[int, tuple[float, float]], start_s: float, shortcut: int, fallback_s: float,
          partial: bool = True) -> Rung:
    """The first plan down the ladder (module docstring), or the last PlanningError."""
    try:
        return Rung(planner.plan_route(goals, start=start, duration=duration, windows=windows, start_s=start_s,
                                       shortcut=shortcut, fallback_s=fallback_s))
    except PlanningError as err:
        if err.reason.is_timing:
            plan = planner.plan_route(goals, start=start, start_s=start_s, shortcut=shortcut, fallback_s=fallback_s)
            return Rung(plan, untimed=True, refused=err)
        if not (partial and goal_side(err)):
            raise
        head = _head(planner, goals, start, windows, start_s, shortcut)
        if head is None:
            raise
        return Rung(head[1], goals=head[0], refused=err)


def _head(planner: Planner, goals: Sequence[Goal], start: Goal, windows: dict[int, tuple[float, float]],
          start_s: float, shortcut: int) -> tuple[int, Plan] | None:
    """(k, plan) for the longest reachable head ``goals[:k]`` (windows kept where they still hold), or None."""
    for k in range(len(goals) - 1, 0, -1):
        head = {i: w for i, w in windows.items() if i < k}
        for win in (head, {}):
            try:
                return k, planner.plan_route(goals[:k], start=start, windows=win, start_s=start_s, shortcut=shortcut)
            except PlanningError:
                continue
    return None
