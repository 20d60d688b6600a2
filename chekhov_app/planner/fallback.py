"""The sampling-planner fallback: a path in the current world when the graph has none.

The roadmap answers most queries in a lookup, but a box can cut every path it holds while the free space
still has a way through (the paper's Table 1 discussion: "switch to a different planning algorithm"), and
off-graph starts or goals may join no node. Then OMPL (RRTConnect by default) plans in the current world
under a time budget, with the planner's own validity rule: the margin everywhere, and a start inside the
margin band may only back out of it. The simplified path becomes a chain of checked, rest-to-rest local
tubes (a segment whose tube cannot be certified is split in half, up to ``MAX_SPLITS`` times), which the
planner schedules and the executive flies like any plan.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import PlanningError, choice, number
from ..roadmap.sampling_planner import MAX_BUDGET_S, PLANNERS, OmplPlanner

MAX_SPLITS = 3  # halvings of one segment whose tube fails to certify (a 1/8 piece is short enough in practice)


@dataclass(frozen=True, eq=False)
class FallbackPath:
    """A fallback answer: waypoints (start first, goal last), one certified tube per segment, and its cost."""

    waypoints: np.ndarray
    tubes: tuple
    planner: str
    seconds: float

    @property
    def n_segments(self) -> int:
        return len(self.tubes)


class _StartAccepted:
    """State validity for OMPL with the planner's start rule: ``start`` itself is accepted as it is (it may lie
    inside the margin: the arm is where it is), every other configuration must be valid with the margin."""

    def __init__(self, checker, start: np.ndarray):
        self._checker, self._start = checker, start

    def is_valid(self, q) -> bool:
        q = np.asarray(q, float)
        return bool(np.array_equal(q, self._start) or self._checker.is_valid(q))


def sample_path(checker, limits, q_start, q_goal, *, budget_s: float, planner: str = "RRTConnect",
                resolution_rad: float, seed: int = 0, start_ok: bool = True,
                backs_out: Callable[[np.ndarray, np.ndarray], bool] | None = None,
                tube_for: Callable[[np.ndarray, np.ndarray], object]) -> FallbackPath:
    """Plan ``q_start`` -> ``q_goal`` with OMPL in the world of ``checker`` within ``budget_s`` seconds.

    ``start_ok`` False: the start lies inside the margin band; the first motion is then judged by
    ``backs_out(qa, qb)`` (the planner's relaxed start rule) instead of the edge test. ``tube_for(qa, qb)``
    builds a segment's flow tube. Raises ``PlanningError(reason="no_path_found")`` naming the budget used, and
    ValueError for a bad planner name or budget.
    """
    planner = choice("planner", planner, PLANNERS)
    budget_s = number("budget_s", budget_s, 0.0, MAX_BUDGET_S, lo_open=True)
    t0 = time.perf_counter()
    qs, qg = np.asarray(q_start, float), np.asarray(q_goal, float)
    rule = None
    if not start_ok:
        if backs_out is None:
            raise PlanningError("start: inside the margin and no rule to leave it", reason="bad_input")
        world = _StartAccepted(checker, qs)

        def rule(qa, qb):
            return backs_out(qa, qb) if np.array_equal(qa, qs) else None
    else:
        world = checker
    omp = OmplPlanner(world, limits, planner, resolution_rad, motion_rule=rule)
    res = omp.solve(qs, qg, time_limit_s=float(budget_s), seed=int(seed) % (2**31))
    if not res.success:
        used = time.perf_counter() - t0
        raise PlanningError(f"goal: no path in the current world: the graph has none and {planner} found none "
                            f"within its {budget_s:g} s budget ({used:.2f} s used; {res.status})",
                            reason="no_path_found")
    wps, tubes = _tubes_along(res.path, tube_for)
    return FallbackPath(wps, tuple(tubes), planner, time.perf_counter() - t0)


def _tubes_along(path: np.ndarray, tube_for) -> tuple[np.ndarray, list]:
    """Waypoints and one valid tube per segment; a segment whose tube fails is halved (its midpoint lies on the
    checked straight segment, so the pieces need no new collision check)."""
    out_w, out_t = [np.asarray(path[0], float)], []
    for qa, qb in zip(path[:-1], path[1:]):
        pieces = [(np.asarray(qa, float), np.asarray(qb, float), 0)]
        while pieces:
            a, b, depth = pieces.pop(0)
            tube = tube_for(a, b)
            if tube.valid:
                out_w.append(b)
                out_t.append(tube)
                continue
            if depth >= MAX_SPLITS:
                raise PlanningError(f"goal: the fallback path's segment could not be certified as a flow tube "
                                    f"({tube.reason})", reason="no_path_found")
            mid = 0.5 * (a + b)
            pieces[:0] = [(a, mid, depth + 1), (mid, b, depth + 1)]
    return np.array(out_w), out_t
