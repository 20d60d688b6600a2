"""OMPL sampling planners (pip ``ompl`` 2.x, nanobind bindings) on our collision checker.

One wrapper serves three users: the compile bridges roadmap components with it, the planner falls back to it
when the graph has no unblocked path, and Table 2 runs it as the baseline.

Fairness: OMPL sees the world only through our ``CollisionChecker`` (state validity) and ``SegmentValidator``
(motion validity), which checks a straight joint-space segment exactly as the roadmap checks an edge: at the
configurations of ``roadmap.edges.segment_samples`` (no joint moves more than ``resolution_rad`` between two
checks, both endpoints included). Only the order differs: endpoints first, then bisection, stopping at the first
collision, which changes the cost of a rejected motion, never the verdict. OMPL's own ``DiscreteMotionValidator``
is not used: it spaces checks by the Euclidean distance and skips the first endpoint, so it is not the same test.

Reproducibility: OMPL draws every RNG seed from one process-wide seed generator. ``solve`` re-seeds it and then
creates the planner and simplifier, whose RNGs are therefore fixed by ``seed`` (OMPL logs an error when the seed
is changed after the first RNG exists; it is silenced here, the re-seed still takes effect).

SpaceInformation (space, bounds, validators) is built once per ``OmplPlanner``; each ``solve`` makes a fresh
ProblemDefinition, planner and simplifier, which costs microseconds against milliseconds of planning.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from ..errors import choice, count, number
from .edges import segment_samples

PLANNERS = ("RRTConnect", "RRT", "PRM")
MAX_BUDGET_S = 3600.0  # a planning budget above an hour is a typo, not a wish
MAX_RESOLUTION_RAD = 0.5  # coarser motion checks would step over obstacles (a scene's edge_resolution_rad bound)
_SEED_MODULUS = 2**32 - 1  # OMPL seeds are uint32 and must be > 0


@dataclass(frozen=True, eq=False)
class OmplResult:
    """One OMPL query: the simplified path (start first, goal last; (0, 7) on failure) and where the time went.

    ``solve_s`` is the planner's solve call, ``simplify_s`` the PathSimplifier, ``total_s`` the whole query
    (setup, both, and the final independent path check; ``overhead_s`` is that setup and check alone). ``raw_waypoints`` counts the planner's path before
    simplification; ``collision_checks`` the configurations our checker tested inside OMPL (solve + simplify).
    """

    success: bool
    path: np.ndarray
    solve_s: float
    simplify_s: float
    total_s: float
    raw_waypoints: int
    planner: str
    status: str
    collision_checks: int = 0

    @property
    def overhead_s(self) -> float:
        return max(self.total_s - self.solve_s - self.simplify_s, 0.0)


def _check_order(steps: int) -> np.ndarray:
    """Sample indices 0..steps: the far end, the near end, then midpoints breadth-first (finds collisions early)."""
    order = [steps, 0]
    spans = [(0, steps)]
    while spans:
        nxt = []
        for lo, hi in spans:
            if hi - lo < 2:
                continue
            mid = (lo + hi) // 2
            order.append(mid)
            nxt += [(lo, mid), (mid, hi)]
        spans = nxt
    return np.asarray(order if steps > 0 else [0], dtype=np.int64)


def _as_array(state, ndof: int) -> np.ndarray:
    return np.array(state[0:ndof], dtype=float)  # open-ended slices do not work on OMPL states


class SegmentValidator(ob.MotionValidator):
    """OMPL motion validator with the roadmap's edge test (see the module docstring)."""

    def __init__(self, si: ob.SpaceInformation, checker, resolution_rad: float, ndof: int, motion_rule=None):
        super().__init__(si)
        self._checker = checker
        self._motion_rule = motion_rule
        self._resolution_rad = float(resolution_rad)
        self._ndof = ndof
        self._orders: dict[int, np.ndarray] = {}
        self.checks = 0

    def segment_valid(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        """True when every roadmap check configuration of the straight segment qa -> qb is valid (or what the
        ``motion_rule`` says, where it has a verdict)."""
        if self._motion_rule is not None:
            verdict = self._motion_rule(qa, qb)
            if verdict is not None:
                self.checks += 1
                return bool(verdict)
        segment_valid = getattr(self._checker, "segment_valid", None)
        if segment_valid is not None:  # the CollisionChecker: rows built and scanned far end first in compiled code
            ok, rows = segment_valid(qa, qb, self._resolution_rad)
            self.checks += rows
            return bool(ok)
        samples = segment_samples(qa, qb, self._resolution_rad)
        steps = len(samples) - 1
        order = self._orders.get(steps)
        if order is None:
            order = self._orders[steps] = _check_order(steps)
        all_valid = getattr(self._checker, "all_valid", None)
        if all_valid is not None:  # one batched call, in the same far-end-first order, stopping at the first hit
            self.checks += len(samples)
            return bool(all_valid(samples[order]))
        is_valid = self._checker.is_valid
        for i in order:
            self.checks += 1
            if not is_valid(samples[i]):
                return False
        return True

    def checkMotion(self, s1, s2) -> bool:  # noqa: N802 - OMPL's name
        return self.segment_valid(_as_array(s1, self._ndof), _as_array(s2, self._ndof))


class _StateValidity:
    """OMPL state validity callback: our checker, counting the configurations it tests."""

    def __init__(self, checker, ndof: int):
        self._checker = checker
        self._ndof = ndof
        self.checks = 0

    def __call__(self, state) -> bool:
        self.checks += 1
        return bool(self._checker.is_valid(_as_array(state, self._ndof)))


@contextmanager
def _ompl_log(level) -> Iterator[None]:
    previous = ou.getLogLevel()
    ou.setLogLevel(level)
    try:
        yield
    finally:
        ou.setLogLevel(previous)


def _seed_ompl(seed: int) -> None:
    with _ompl_log(ou.LogLevel.LOG_NONE):
        ou.RNG.setSeed(seed % _SEED_MODULUS + 1)


class OmplPlanner:
    """One OMPL world (our checker, joint limits, check resolution) and one planner type, for many queries.

    Not thread-safe (OMPL's seed generator and log level are process-wide; the checker is single-threaded).
    ``motion_rule(qa, qb) -> bool | None`` may decide some motions itself (None: the edge test decides); the
    planning fallback uses it for a start inside the margin, which may only be left by backing out.
    ``reuse``: keep one planner across queries (``clearQuery`` between them), as PRM users do in a static world:
    its roadmap grows over the queries. Only valid while the world does not change.
    """

    def __init__(self, checker, limits, planner: str = "RRTConnect", resolution_rad: float = 0.05, *,
                 motion_rule=None, reuse: bool = False):
        planner = choice("planner", planner, PLANNERS)
        resolution_rad = number("resolution_rad", resolution_rad, 0.0, MAX_RESOLUTION_RAD, lo_open=True)
        self.checker = checker
        self.limits = limits
        self.planner = planner
        self.resolution_rad = resolution_rad
        self.reuse = bool(reuse)
        self._kept: ob.Planner | None = None  # the planner kept across queries when ``reuse``
        lo = np.asarray(limits.position_lower, dtype=float)
        hi = np.asarray(limits.position_upper, dtype=float)
        self._ndof = ndof = len(lo)
        space = ob.RealVectorStateSpace(ndof)
        bounds = ob.RealVectorBounds(ndof)
        for j in range(ndof):
            bounds.setLow(j, float(lo[j]))
            bounds.setHigh(j, float(hi[j]))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        # Neither callback may refer back to this object: OMPL's C++ side holds them, a cycle through it is
        # invisible to Python's GC and nanobind reports it as a leak at exit.
        self._state_valid = _StateValidity(checker, ndof)
        si.setStateValidityChecker(self._state_valid)
        self._validator = SegmentValidator(si, checker, self.resolution_rad, ndof, motion_rule)
        si.setMotionValidator(self._validator)
        with _ompl_log(ou.LogLevel.LOG_WARN):
            si.setup()
        self._space, self._bounds, self._si = space, bounds, si

    # ------------------------------------------------------------------------------------------ checks

    def segment_valid(self, qa, qb) -> bool:
        """The motion test OMPL uses here, callable from Python (the tests compare it with a dense check)."""
        return self._validator.segment_valid(np.asarray(qa, dtype=float), np.asarray(qb, dtype=float))

    def path_valid(self, path) -> bool:
        """Every waypoint within the joint limits and every segment passing ``segment_valid``."""
        path = np.asarray(path, dtype=float).reshape(-1, self._ndof)
        if len(path) == 0 or not all(self.limits.within_position(q) for q in path):
            return False
        if len(path) == 1:
            return bool(self.checker.is_valid(path[0]))
        return all(self.segment_valid(a, b) for a, b in zip(path[:-1], path[1:]))

    @property
    def space_information(self) -> ob.SpaceInformation:
        """The OMPL world (bounds, our validators), for driving OMPL directly."""
        return self._si

    def _config(self, q, name: str) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self._ndof,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: expected {self._ndof} finite joint angles [rad], got {np.asarray(q).tolist()!r}")
        return arr

    def _why_invalid(self, q: np.ndarray) -> str | None:
        if np.any(q < self.limits.position_lower) or np.any(q > self.limits.position_upper):
            return "outside the joint limits"
        if not self.checker.is_valid(q):
            return "in collision"
        return None

    def _state(self, q: np.ndarray):
        s = self._si.allocState()
        s[0:self._ndof] = [float(v) for v in q]
        return s

    def _make_planner(self):
        if self.planner == "RRTConnect":
            return og.RRTConnect(self._si)
        if self.planner == "RRT":
            return og.RRT(self._si)
        return og.PRM(self._si)

    # ------------------------------------------------------------------------------------------ query

    def solve(self, q_start, q_goal, time_limit_s: float = 5.0, seed: int = 0, *, simplify: bool = True,
              simplify_time_s: float | None = None, max_checks: int | None = None) -> OmplResult:
        """Plan q_start -> q_goal within ``time_limit_s``; simplify for at most ``simplify_time_s`` (None: to
        convergence, OMPL's simplifyMax). Infeasible or unsolved queries come back with ``success`` False.

        ``max_checks`` also stops the planner once our checker has tested that many configurations: a cap that
        does not depend on the machine's speed, so a seeded query answers the same everywhere (compile bridging).
        """
        t0 = time.perf_counter()
        qs, qg = self._config(q_start, "q_start"), self._config(q_goal, "q_goal")
        time_limit_s = number("time_limit_s", time_limit_s, 0.0, MAX_BUDGET_S, lo_open=True)
        if simplify_time_s is not None:
            simplify_time_s = number("simplify_time_s", simplify_time_s, 0.0, MAX_BUDGET_S, lo_open=True)
        seed = count("seed", seed, 0, 2**63 - 1)
        if max_checks is not None:
            max_checks = count("max_checks", max_checks, 1, math.inf)
        self._state_valid.checks = 0
        self._validator.checks = 0

        def checks() -> int:
            return self._state_valid.checks + self._validator.checks

        def result(success: bool, path, solve_s: float, simplify_s: float, raw: int, status: str,
                   n_checks: int | None = None) -> OmplResult:
            arr = np.array(path, dtype=float).reshape(-1, self._ndof)
            arr.setflags(write=False)
            return OmplResult(success, arr, solve_s, simplify_s, time.perf_counter() - t0, raw, self.planner,
                              status, checks() if n_checks is None else n_checks)

        for q, which in ((qs, "start"), (qg, "goal")):
            why = self._why_invalid(q)
            if why is not None:
                return result(False, [], 0.0, 0.0, 0, f"invalid {which}: {why}")

        with _ompl_log(ou.LogLevel.LOG_ERROR):
            _seed_ompl(int(seed))
            pdef = ob.ProblemDefinition(self._si)
            pdef.setStartAndGoalStates(self._state(qs), self._state(qg))
            if self.reuse and self._kept is not None:
                planner = self._kept
                planner.clearQuery()
                planner.setProblemDefinition(pdef)
            else:
                planner = self._make_planner()
                planner.setProblemDefinition(pdef)
                planner.setup()
                if self.reuse:
                    self._kept = planner
            simplifier = og.PathSimplifier(self._si)
            t1 = time.perf_counter()
            if max_checks is None:
                status = planner.solve(float(time_limit_s))
            else:
                deadline = t1 + float(time_limit_s)
                status = planner.solve(ob.PlannerTerminationCondition(
                    lambda: checks() >= max_checks or time.perf_counter() >= deadline))
            solve_s = time.perf_counter() - t1
            code = status.getStatus()
            text = status.asString().lower()
            if code != ob.PlannerStatus.PlannerStatusType.EXACT_SOLUTION or not pdef.hasExactSolution():
                return result(False, [], solve_s, 0.0, 0, text)
            path = pdef.getSolutionPath()
            raw = np.array([_as_array(s, self._ndof) for s in path.getStates()])
            simplify_s = 0.0
            out = raw
            if simplify and len(raw) > 2:
                t2 = time.perf_counter()
                if simplify_time_s is None:
                    simplifier.simplifyMax(path)
                else:
                    simplifier.simplify(path, float(simplify_time_s))
                simplify_s = time.perf_counter() - t2
                out = np.array([_as_array(s, self._ndof) for s in path.getStates()])
        n_checks = checks()  # OMPL's own work; the final check below is ours
        # Independent of what OMPL reports: the returned path must pass our edge test end to end.
        if not self._endpoints_match(out, qs, qg) or not self.path_valid(out):
            if out is not raw and self._endpoints_match(raw, qs, qg) and self.path_valid(raw):
                return result(True, raw, solve_s, simplify_s, len(raw), f"{text} (simplified path rejected, raw kept)",
                              n_checks)
            return result(False, [], solve_s, simplify_s, len(raw), f"{text} but the path failed the segment check",
                          n_checks)
        return result(True, out, solve_s, simplify_s, len(raw), text, n_checks)

    @staticmethod
    def _endpoints_match(path: np.ndarray, qs: np.ndarray, qg: np.ndarray) -> bool:
        return len(path) >= 2 and np.allclose(path[0], qs, atol=1e-9) and np.allclose(path[-1], qg, atol=1e-9)


def plan_ompl(checker, limits, q_start, q_goal, *, planner: str = "RRTConnect", time_limit_s: float = 5.0,
              resolution_rad: float = 0.05, seed: int = 0, simplify: bool = True,
              simplify_time_s: float | None = None) -> OmplResult:
    """One-shot ``OmplPlanner(...).solve(...)``; build an ``OmplPlanner`` yourself to reuse it across queries."""
    return OmplPlanner(checker, limits, planner, resolution_rad).solve(
        q_start, q_goal, time_limit_s, seed, simplify=simplify, simplify_time_s=simplify_time_s)
