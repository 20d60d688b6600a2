"""A reproducible drag scenario: the arm paused at the start of a plan of >= 2 segments and a box at a spot
A that leaves the plan free, next to a spot B (mid segment j >= 1, late in the plan) that blocks it. Dragging A <-> B toggles the
plan between the shortest route and a detour, so every drag event produces a new plan to draw."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

GOALS = ("above_bin", "left_drop", "handover", "above_fixture", "fixture_left")


@dataclass(frozen=True)
class Toggle:
    box: str
    axis: int
    a: np.ndarray  # box position that leaves the plan free
    b: np.ndarray  # box position that blocks segment j >= 1
    plan_nodes: tuple[int, ...]

    @property
    def distance_m(self) -> float:
        return float(self.b[self.axis] - self.a[self.axis])


def settle(app, timeout_s: float = 60.0) -> None:
    """The worker done, and the executive's own replanning (its thread) swapped in and drawn: the UI's plan is the
    one the sim flies, with nothing left to replan."""
    deadline = time.monotonic() + timeout_s
    while True:
        assert app.wait_idle(30), "the UI worker did not finish"
        if not getattr(app.driver, "planning", False) and app.plan is app.sim.snapshot.plan:
            return
        assert time.monotonic() < deadline, "the executive's replan was not drawn"
        time.sleep(0.02)


def prepare_toggle(app, box: str = "crate", offsets=(0.3, -0.3, 0.4, -0.4)) -> Toggle:
    """The first goal (of GOALS) whose plan of >= 2 roadmap segments has such an A/B pair. Each goal is asked from
    the same start (the arm paused); a goal whose plan has no free A next to B is passed over for the next one."""
    app.request_pause(True)
    settle(app)
    tried = 0
    for _ in range(2):  # a second pass: settle() can return while a replan is being handed over (ui/executive_driver)
        for goal in GOALS:
            if goal not in app.wb.node_names:
                continue
            app.request_goto(goal)
            settle(app)
            plan = app.plan
            if plan is None or len(plan.nodes) < 3 or min(plan.nodes[1:3]) < 0:
                continue
            tried += 1
            found = _toggle_for(app, goal, plan, box, offsets)
            if found is not None:
                return found
        time.sleep(0.5)
    assert tried, "no goal with a plan of two or more roadmap segments"
    raise AssertionError(f"no free spot next to the plan for the toggle scenario ({tried} goals tried)")


def _toggle_for(app, goal: str, plan, box: str, offsets) -> Toggle | None:
    times = plan.schedule.times_s
    j = max(1, plan.n_segments - 2)  # away from the start, where the arm rests: a box there blocks everything
    q_mid = plan.at([0.5 * (times[j] + times[j + 1])])[0][0]
    b = app.wb.robot.fk(q_mid)[:3, 3].copy()
    for axis in (0, 1):
        for off in offsets:
            a = b.copy()
            a[axis] += off
            app.request_move(box, a)
            settle(app)
            free = app.plan is plan or (app.plan is not None and tuple(app.plan.nodes) == tuple(plan.nodes))
            if not free:
                continue
            app.request_move(box, b)  # check that B really changes the plan, then go back to A
            settle(app)
            changed = app.plan is not None and app.plan is not plan and tuple(app.plan.nodes) != tuple(plan.nodes)
            app.request_move(box, a)
            settle(app)
            # The executive keeps a detour that is still clear (it replans only what a box blocks): ask again for
            # the goal, so the plan is the shortest route, which B blocks.
            app.request_goto(goal)
            settle(app)
            if changed and app.plan is not None and tuple(app.plan.nodes) == tuple(plan.nodes):
                return Toggle(box, axis, a, b, tuple(app.plan.nodes))
    return None
