"""The Workbench facade: one object the browser UI, the headless runner and the benchmarks all drive.

Data flows one way: scene -> compiled roadmap (cached) -> reactive graph (blocking counts + dynamic APSP) ->
plans. Movable obstacles live here; every add / move / remove turns into the delta of edges entering or
leaving that obstacle's blocked set, then the active goal's exact path, then (now or deferred) the all-pairs
restore, each timed in the returned ``UpdateReport``. Off-graph starts and goals (a configuration, a tool pose,
the robot's current state) are joined to the graph by checked local tubes. When the graph has no unblocked path,
a sampling planner (OMPL, ``planner/fallback.py``) answers in the current world, and its states join the graph
as learned nodes (``roadmap/learned.py``), kept across restarts, so the same query is a lookup the next time.
"""

from __future__ import annotations

import math
import operator
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from .errors import PlanningError
from .planner import Plan, PlanSource, ReactiveGraph, make_plan
from .robot.limits import NDOF

Goal = str | int | np.ndarray | Any
#: A start may penetrate an obstacle this deep [m] and still be planned from, backing out (a shove left the arm
#: resting on the table: refusing it would strand the arm there; MuJoCo's resting contacts are < 1 mm deep).
START_TOUCH_M = 0.005
#: The sampling fallback's time budget when the scene sets none [s] (a replan should not hold the arm longer).
FALLBACK_BUDGET_S = 1.0


class RestoreMode(StrEnum):
    """When the all-pairs table catches up with an obstacle event. ``background`` (default): on a worker thread,
    so an obstacle call returns after detection and the active path; ``inline``: inside the obstacle call (the
    call's ``UpdateReport.restore_s`` times it); ``manual``: only when ``restore_all_pairs`` is called. Until it
    has caught up, plans take the single-pair answer on the current weights (exact, never waiting)."""

    BACKGROUND = "background"
    INLINE = "inline"
    MANUAL = "manual"


#: The background restore starts once obstacles have been still this long [s]: during a drag (an event every
#: frame) the events keep the CPU, and one restore then covers the whole burst.
RESTORE_QUIET_S = 0.02


@dataclass(frozen=True, eq=False)
class UpdateReport:
    """What one obstacle event did, with the seconds of each stage (``restore_s`` None when deferred)."""

    seq: int
    event: str
    name: str
    blocked: np.ndarray
    freed: np.ndarray
    detection_s: float
    active_path_s: float
    restore_s: float | None
    active_path: list[int] | None = None
    active_cost: float | None = None
    candidates: int = 0

    @property
    def edges_changed(self) -> int:
        return int(self.blocked.size + self.freed.size)

    @property
    def total_s(self) -> float:
        return self.detection_s + self.active_path_s + (self.restore_s or 0.0)

    def summary(self) -> str:
        """``replan 12: 143 edges, 2.1 ms`` (event to active-goal path; what the UI's status line shows)."""
        ms = (self.detection_s + self.active_path_s) * 1e3
        return f"replan {self.seq}: {self.edges_changed} edges, {ms:.1f} ms"


@dataclass(frozen=True)
class PoseReport:
    """A pre-grasp pose inserted into the live graph without a recompile."""

    name: str
    node: int
    edges: np.ndarray
    neighbours: tuple[int, ...]
    seconds: float


@dataclass
class _Extra:
    """Edges added after compile (authored poses, learned nodes): their check configurations and tubes, and for
    the learned ones a world box around the robot's bounding capsules over those configurations, so an obstacle
    event probes (coal, exact) only the edges whose box it overlaps instead of every added edge."""

    samples: dict[int, np.ndarray] = field(default_factory=dict)
    tubes: dict[int, Any] = field(default_factory=dict)
    bounds: dict[int, np.ndarray] = field(default_factory=dict)  # edge id -> (2, 3) [lo, hi] in metres
    _table: tuple | None = field(default=None, repr=False)

    def add(self, e: int, S: np.ndarray, tube, bounds: np.ndarray | None = None) -> None:
        self.samples[int(e)], self.tubes[int(e)] = S, tube
        if bounds is not None:
            self.bounds[int(e)] = bounds
        self._table = None

    def drop(self, e: int) -> None:
        """An edge of a removed vertex: it can never be used again, so events need not check it."""
        self.samples.pop(e, None)
        self.bounds.pop(e, None)
        self._table = None

    def candidates(self, lo: np.ndarray, hi: np.ndarray) -> list[int]:
        """Added edges an obstacle with world box [lo, hi] may touch (every edge without a bounds box)."""
        if self._table is None or self._table[4] != len(self.samples):  # add_pose writes ``samples`` directly
            ids = np.fromiter(self.bounds, np.int64, len(self.bounds))
            B = np.array([self.bounds[int(e)] for e in ids]).reshape(-1, 2, 3)
            self._table = (ids, B[:, 0], B[:, 1], [e for e in self.samples if e not in self.bounds], len(self.samples))
        ids, blo, bhi, unbounded, _ = self._table
        near = ids[np.all((blo <= hi) & (bhi >= lo), axis=1)]
        return unbounded + near.tolist()


def _world_bounds(box, margin_m: float) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned box around an oriented box grown by the margin: (lo, hi) in metres."""
    w, x, y, z = (float(v) for v in box.wxyz)
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    half = np.abs(R) @ (0.5 * np.asarray(box.size, float)) + float(margin_m) + 1e-6
    c = np.asarray(box.position, float)
    return c - half, c + half


class Workbench:
    """Live planning state over one scene. Thread-safe: every public method holds one re-entrant lock."""

    def __init__(self, scene, *, robot=None, roadmap=None, cache_dir: Path | None = None, executor=None,
                 progress: bool = False, defer_restore: bool = False, skip_invalid: bool = False, learn: bool = True,
                 keep_learned: bool = True, restore: str | RestoreMode = RestoreMode.BACKGROUND):
        from .collision import CollisionChecker
        from .robot import load_robot
        from .roadmap import Roadmap, cache_stem
        from .roadmap.learned import LearnedStore, learned_stem

        self._lock = threading.RLock()
        self._base_scene = scene
        self.robot = robot or load_robot(scene)
        if roadmap is None:
            roadmap, self.roadmap_source = Roadmap.load_or_compile(scene, self.robot, cache_dir=cache_dir, executor=executor,
                                                                   progress=progress, skip_invalid=skip_invalid)
        else:
            self.roadmap_source = "given"
        self.roadmap = roadmap.attach_robot(self.robot)
        self.margin_m = float(roadmap.margin_m)
        self.resolution_rad = float(roadmap.resolution_rad)
        self.objective = roadmap.objective
        try:
            #: ``defer_restore=True`` is the older spelling of ``restore="manual"``.
            self.restore_mode = RestoreMode.MANUAL if defer_restore else RestoreMode(restore)
        except ValueError:
            raise ValueError(f"restore: expected one of {', '.join(m.value for m in RestoreMode)}, got {restore!r}") from None
        self._spec = None
        self._box_probe = None
        self._restoring = False  # a restore thread is running (read and written under the lock)
        self._last_event_t = 0.0
        self.last_restore_s: float | None = None  # seconds of the last background restore
        self._nodes = np.array(roadmap.nodes, float)
        self._names: dict[str, int] = dict(roadmap.node_names)
        self._poses: dict[str, Any] = {p.name: p for p in scene.poses}
        self.graph = ReactiveGraph(len(self._nodes), roadmap.edges, roadmap.weights, seed=scene.roadmap.seed)
        self._m_compiled = len(roadmap.edges)
        self._extra = _Extra()
        self._tubes: dict[int, Any] = {}
        def static_checker():
            return CollisionChecker(self.robot, scene.static, (), margin_m=self.margin_m,
                                    base_dir=scene.path.parent if scene.path else None,
                                    allowed_self_pairs=roadmap.meta.get("allowed_self_pairs"))

        self._static = static_checker()  # compiled edges and authored poses: the static scene only
        self._checker = static_checker()  # plans and is_valid: plus the movable obstacles (synced lazily)
        self._obstacles: dict[str, Any] = {}
        self._dirty: set[str] = set()  # obstacles the validity checker has not caught up with (synced on use)
        self._mark = np.zeros(0, bool)  # scratch for _difference (all False between calls)
        self._blocked_by: dict[str, np.ndarray] = {}
        self._seq = 0
        self._active: tuple[int, int] | None = None
        #: Learn fallback paths into the graph; with ``keep_learned`` they are loaded from and saved next to the
        #: roadmap cache (not when the roadmap was given; benchmarks start from the compiled roadmap alone).
        self.learn = bool(learn)
        self._learned = LearnedStore(n_compiled=len(self._nodes))
        keep = self.learn and keep_learned and self.roadmap_source != "given"
        self._learned_stem = learned_stem(cache_stem(scene, cache_dir)) if keep else None
        self._fallbacks = 0
        self.learned_status = self._replay_learned()
        home = self._names.get("home", 0)
        self.current_q = self._nodes[home].copy()
        self.last_report: UpdateReport | None = None
        for box in scene.movable:
            self.add_obstacle(box)
        self._warm()

    def _warm(self) -> None:
        """Run every compiled kernel an obstacle event or a plan uses once, on this roadmap's arrays, without
        changing any state: numba loads a kernel from its cache on first call (~10 ms each), and that belongs
        here, not in the user's first drag or plan."""
        from .scene import Box

        lo, hi = np.asarray(self._base_scene.roadmap.workspace_lo), np.asarray(self._base_scene.roadmap.workspace_hi)
        self.roadmap.blocked_by(Box("warm-up", (0.05, 0.05, 0.05), tuple(0.5 * (lo + hi))), self.robot)
        n = self.graph.n
        if n >= 2:
            self.graph.single_pair(0, n - 1)
            self.graph._searcher().search_many(np.asarray(self.graph.weights()), self.graph._tails, [(0, 0.0)],
                                               [(n - 1, 0.0)])

    @classmethod
    def from_scene(cls, path: str | Path, **kw) -> "Workbench":
        from .scene import load_scene

        return cls(load_scene(path), **kw)

    # -------------------------------------------------------------------------------- read access

    @property
    def scene(self):
        """The current scene: authored poses and the movable obstacles where they are now."""
        with self._lock:
            return replace(self._base_scene, poses=tuple(self._poses.values()),
                           movable=tuple(self._obstacles.values()), solved=self._solved())

    def _solved(self):
        solved = dict(self._base_scene.solved)
        for name, p in self._poses.items():
            if p.q is None and name in self._names:
                solved[(p, self._base_scene.robot)] = tuple(self._nodes[self._names[name]])
        return solved

    @property
    def nodes(self) -> np.ndarray:
        return self._nodes

    @property
    def edges(self) -> np.ndarray:
        return self.graph.edges

    @property
    def node_names(self) -> dict[str, int]:
        return dict(self._names)

    @property
    def obstacles(self) -> dict[str, Any]:
        return dict(self._obstacles)

    def edge_weights(self) -> np.ndarray:
        """Current edge weights (inf where blocked, invalid, or touching a removed pose)."""
        with self._lock:
            return np.array(self.graph.weights())

    def blocked_edges(self) -> np.ndarray:
        with self._lock:
            return self.graph.blocked()

    def tube(self, e: int):
        e = int(e)
        if e >= self._m_compiled:
            return self._extra.tubes[e]
        t = self._tubes.get(e)
        if t is None:  # FlowTube objects are built from the table's columns on first use and kept
            t = self._tubes[e] = self.roadmap.tubes[e]
        return t

    def tool_positions(self, Q: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) world tool positions of the nodes (or of Q): how the UI draws the roadmap."""
        Q = self._nodes if Q is None else Q
        return self.robot.fk_batch(Q, "tool")[:, :3, 3]

    def _synced(self):
        """The validity checker with the current obstacles (updated lazily: an obstacle event does not wait for it)."""
        if self._dirty:
            have = set(self._checker.movable)
            for name in sorted(self._dirty):
                box = self._obstacles.get(name)
                if box is None:
                    if name in have:
                        self._checker.remove_obstacle(name)
                elif name in have:
                    self._checker.move_obstacle(name, box.position, box.wxyz)
                else:
                    self._checker.add_obstacle(box)
            self._dirty.clear()
        return self._checker

    def is_valid(self, q) -> bool:
        """Collision-free with the margin against the static scene and the current obstacles."""
        with self._lock:
            return bool(self._synced().is_valid(q))

    def is_valid_batch(self, Q) -> np.ndarray:
        with self._lock:
            return self._synced().is_valid_batch(Q)

    def clearance(self, q) -> float:
        with self._lock:
            return float(self._synced().clearance(q))

    def mujoco_model(self):
        """MjModel of robot, scene and the current obstacles (movable ones as mocap bodies)."""
        from .sim.world import build_world

        with self._lock:
            return build_world(self.robot, self._base_scene, list(self._obstacles.values()))

    # -------------------------------------------------------------------------------- obstacles

    def add_obstacle(self, box) -> UpdateReport:
        with self._lock:
            if box.name in self._obstacles:
                raise ValueError(f"name: a movable obstacle {box.name!r} already exists")
            return self._place(box, "add")

    def move_obstacle(self, name: str, position, wxyz=(1.0, 0.0, 0.0, 0.0)) -> UpdateReport:
        with self._lock:
            old = self._get(name)
            return self._place(replace(old, position=tuple(position), wxyz=tuple(wxyz)), "move")

    def remove_obstacle(self, name: str) -> UpdateReport:
        with self._lock:
            self._get(name)
            t0 = time.perf_counter()
            before = self._blocked_by.pop(name)
            del self._obstacles[name]
            self._dirty.add(name)
            delta = self.graph.change(np.zeros(0, np.int64), before)
            return self._after(t0, "remove", name, delta, 0)

    def _get(self, name: str):
        if name not in self._obstacles:
            have = ", ".join(sorted(self._obstacles)) or "none"
            raise ValueError(f"name: no movable obstacle {name!r} (have: {have})")
        return self._obstacles[name]

    def _place(self, box, event: str) -> UpdateReport:
        t0 = time.perf_counter()
        now = self._detect(box)
        before = self._blocked_by.get(box.name, np.zeros(0, np.int64))
        entering, leaving = self._difference(now, before)
        self._blocked_by[box.name] = now
        self._obstacles[box.name] = box
        self._dirty.add(box.name)
        delta = self.graph.change(entering, leaving)
        return self._after(t0, event, box.name, delta, len(now))

    def _difference(self, now: np.ndarray, before: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(now - before, before - now) for unique edge-id arrays, by marking a scratch mask: O(|now| + |before|),
        where two np.setdiff1d (sorts) cost 0.12-0.15 ms on the thousands of edges a cube blocks."""
        m = len(self.graph.edges)
        if self._mark.size < m:
            self._mark = np.zeros(m, bool)
        mark = self._mark
        mark[before] = True
        entering = now[~mark[now]]
        mark[before] = False
        mark[now] = True
        leaving = before[~mark[before]]
        mark[now] = False
        return entering, leaving

    def _detect(self, box) -> np.ndarray:
        """Directed edge ids ``box`` blocks: the swept-volume index for compiled edges, the kernel probe (coal where
        it is undecided) for added ones near the box."""
        ids = self.roadmap.blocked_by(box, self.robot)
        if self._extra.samples:
            from .collision.checker import MIN_SECURITY_MARGIN_M

            lo, hi = _world_bounds(box, max(self.margin_m, MIN_SECURITY_MARGIN_M))
            near = self._extra.candidates(lo, hi)
            extra = [e for e in near if self._collides(box, self._extra.samples[e]).any()]
            if extra:
                ids = np.union1d(ids, np.array(extra, np.int64))
        return np.asarray(ids, np.int64)

    def _after(self, t0: float, event: str, name: str, delta, candidates: int) -> UpdateReport:
        t1 = time.perf_counter()
        path = cost = None
        if self._active is not None:
            cost, edges = self.graph.shortest(*self._active)
            path = self._edge_path_nodes(self._active[0], edges) if math.isfinite(cost) else []
        t2 = time.perf_counter()
        restore = None
        self._last_event_t = time.perf_counter()
        if self.restore_mode == RestoreMode.INLINE:
            restore = self.graph.restore()
        elif self.restore_mode == RestoreMode.BACKGROUND and self.graph.pending and not self._restoring:
            self._restoring = True
            threading.Thread(target=self._restore_loop, name="chekhov-restore", daemon=True).start()
        self._seq += 1
        self.last_report = UpdateReport(self._seq, event, name, delta.blocked, delta.freed, t1 - t0, t2 - t1, restore,
                                        path, cost, candidates)
        return self.last_report

    def _edge_path_nodes(self, source: int, edges: list[int]) -> list[int]:
        return [int(source)] + [int(self.graph.edges[e, 1]) for e in edges]

    def checkpoint(self) -> dict[str, Any]:
        """A copy of the live state (graph, APSP, obstacles, poses) that ``rollback`` returns to (an undo point)."""
        import copy

        with self._lock:
            if self.graph.pending:
                self.graph.restore()
            return copy.deepcopy({"graph": self.graph, "obstacles": self._obstacles, "blocked_by": self._blocked_by,
                                  "nodes": self._nodes, "names": self._names, "poses": self._poses,
                                  "extra": self._extra, "active": self._active, "learned": self._learned})

    def rollback(self, cp: dict[str, Any]) -> None:
        import copy

        with self._lock:
            cp = copy.deepcopy(cp)
            self._dirty |= set(self._obstacles) | set(cp["obstacles"])
            self.graph, self._obstacles, self._blocked_by = cp["graph"], cp["obstacles"], cp["blocked_by"]
            self._nodes, self._names, self._poses = cp["nodes"], cp["names"], cp["poses"]
            self._extra, self._active, self._learned = cp["extra"], cp["active"], cp["learned"]

    def set_active(self, start, goal) -> None:
        """The start/goal pair whose exact path every obstacle event recomputes first (None clears it)."""
        with self._lock:
            if goal is None:
                self._active = None
                return
            self._active = (self._node_id(start, "start"), self._node_id(goal, "goal"))

    def restore_all_pairs(self) -> float:
        """Bring the all-pairs table up to date now (waiting for a background restore first); returns the seconds of
        the part done here (0 when nothing was pending)."""
        with self._lock:
            return self.graph.restore()

    @property
    def defer_restore(self) -> bool:
        return self.restore_mode == RestoreMode.MANUAL

    def _restore_loop(self) -> None:
        """The background restorer: snapshot the pending edges under the lock, update the APSP without it (events
        go on meanwhile), then clear what did not change again; until nothing is pending."""
        while True:
            wait = self._last_event_t + RESTORE_QUIET_S - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
                continue
            with self._lock:
                graph = self.graph
                job = graph.begin_restore()
                if job is None and not graph.pending:
                    self._restoring = False
                    return
            if job is None:  # a caller is restoring synchronously right now: let it finish
                time.sleep(0.001)
                continue
            graph.run_restore(job)
            with self._lock:
                graph.finish_restore(job)
                self.last_restore_s = job.seconds

    # -------------------------------------------------------------------------------- planning

    def _node_id(self, ref, field_name: str) -> int:
        if isinstance(ref, str):
            if ref not in self._names:
                raise PlanningError(f"{field_name}: no pose named {ref!r} (have: {', '.join(sorted(self._names))})",
                                    reason="unknown_pose")
            return self._names[ref]
        if isinstance(ref, (int, np.integer)) and not isinstance(ref, bool):
            v = int(ref)
            if not (0 <= v < self.graph.n and self.graph.alive[v]):
                raise PlanningError(f"{field_name}: node {v} is not in the roadmap", reason="unknown_pose")
            return v
        raise PlanningError(f"{field_name}: expected a pose name or node id, got {type(ref).__name__}", reason="bad_input")

    def path(self, start, goal) -> tuple[float, list[int]]:
        """(cost, node ids) between two graph nodes on the current weights: the lookup query."""
        with self._lock:
            s, g = self._node_id(start, "start"), self._node_id(goal, "goal")
            cost, edges = self.graph.shortest(s, g)
            return cost, (self._edge_path_nodes(s, edges) if math.isfinite(cost) else [])

    def plan(self, goal: Goal, start: Goal | None = None, duration=None, windows: Mapping | None = None, *,
             start_s: float = 0.0, fallback_s: float | None = None) -> Plan:
        """The QCP from ``start`` (default: ``current_q``) to ``goal``; PlanningError(reason=...) if infeasible.

        ``goal`` / ``start``: a pose name, a node id, a (7,) configuration, or a 4x4 world tool pose (IK).
        ``duration``: d_max seconds or (d_min, d_max). ``windows``: {pose name or event index: (lo, hi)} seconds
        after ``start_s``. ``fallback_s``: as in ``plan_route``.
        """
        return self.plan_route([goal], start, duration, windows, start_s=start_s, windows_by="event",
                               fallback_s=fallback_s)

    def plan_route(self, goals, start: Goal | None = None, duration=None, windows: Mapping | None = None, *,
                   start_s: float = 0.0, windows_by: str = "goal", shortcut: int = 0,
                   fallback_s: float | None = None) -> Plan:
        """One QCP visiting ``goals`` in order (a task), scheduled as one chain.

        ``windows`` maps a goal's index in ``goals`` (``windows_by="goal"``) or an event index / waypoint name
        (``"event"``) to (earliest, latest) seconds after ``start_s``. ``Plan.goal_events[i]`` is goal i's event.
        ``shortcut`` > 0 then tries up to that many straight local tubes that skip roadmap nodes (``_shortcut``):
        a faster motion than the graph's, at ~0.1-3.5 ms per try; 0 keeps the graph-optimal plan (cost == graph cost).
        ``fallback_s``: seconds the sampling fallback may spend on a leg the graph cannot answer (None: the scene's
        ``roadmap.fallback_budget_s``; 0: no fallback, the graph's refusal is raised). ``Plan.source`` says
        where the answer came from.
        """
        goals = list(goals)
        if not goals:
            raise PlanningError("goals: a route needs at least one goal", reason="bad_input")
        try:
            shortcut = operator.index(shortcut)
        except TypeError:
            shortcut = -1
        if shortcut < 0:
            raise PlanningError("shortcut: expected a number of tries >= 0", reason="bad_input")
        budget = self._fallback_budget(fallback_s)
        with self._lock:
            self._synced()
            cur_node, cur_q = self._endpoint(self.current_q if start is None else start, "start", is_start=True)
            cost, nodes, wps, tubes, eids, goal_events = 0.0, [cur_node], [cur_q], [], [], []
            fell_back = False
            for i, goal in enumerate(goals):
                g_node, g_q = self._endpoint(goal, f"goals[{i}]" if len(goals) > 1 else "goal")
                if g_node >= 0 and g_node == cur_node or (g_node < 0 and np.abs(g_q - cur_q).max() <= 1e-9):
                    goal_events.append(len(nodes) - 1)
                    continue
                c, n_i, w_i, t_i, e_i, fb = self._connect(cur_node, cur_q, g_node, g_q, budget)
                fell_back |= fb
                cost += c
                nodes += n_i[1:]
                wps += list(w_i[1:])
                tubes += t_i
                eids += e_i
                goal_events.append(len(nodes) - 1)
                cur_node, cur_q = g_node, g_q
            n_before = len(nodes)
            if shortcut:
                cost, nodes, wps, tubes, eids, goal_events = self._shortcut(nodes, wps, tubes, eids, goal_events,
                                                                            shortcut)
            learned = self._learned.touch(v for v in nodes if v >= 0)
            source = (PlanSource.FALLBACK if fell_back else PlanSource.LEARNED if learned
                      else PlanSource.GRAPH_SHORTCUT if len(nodes) < n_before else PlanSource.GRAPH)
            by_id = {i: k for k, i in self._names.items()}
            names = [by_id.get(v, "") for v in nodes]
            if windows and windows_by == "goal":
                windows = {goal_events[int(k)] if not isinstance(k, str) else k: v for k, v in windows.items()}
            last = goals[-1]
            goal_name = last if isinstance(last, str) else (names[-1] or "")
            plan = make_plan(nodes, np.array(wps), tubes, eids, cost, objective=self.objective, goal=goal_name,
                             names=names, duration=duration, windows=windows, start_s=start_s, source=source)
            return replace(plan, goal_events=tuple(goal_events))

    def _endpoint(self, ref, field_name: str, is_start: bool = False) -> tuple[int, np.ndarray]:
        """(node id, configuration); node id -1 for an off-graph configuration.

        A start may lie inside the margin (the robot is where it is, e.g. after a push), even touching an obstacle
        by up to START_TOUCH_M (a shove left it on the table); its local tube must then leave the margin band
        monotonically (``_segment_ok``), i.e. back away from what it touches.
        """
        if isinstance(ref, (str, int, np.integer)) and not isinstance(ref, bool):
            v = self._node_id(ref, field_name)
            return v, self._nodes[v]
        arr = np.asarray(ref, float)
        if arr.shape == (4, 4):
            res = self.robot.ik(arr, self.current_q, check=self._checker.is_valid)
            if not res.success:
                raise PlanningError(f"{field_name}: tool pose has no valid IK solution ({res.reason})", reason=f"ik_{res.reason}")
            arr = np.asarray(res.q, float)
        if arr.shape != (NDOF,) or not np.all(np.isfinite(arr)):
            raise PlanningError(f"{field_name}: expected a pose name, node id, 7 joint angles or a 4x4 tool pose "
                                f"(got shape {arr.shape})", reason="bad_input")
        lim = self.robot.limits
        if np.any(arr < lim.position_lower) or np.any(arr > lim.position_upper):
            j = int(np.flatnonzero((arr < lim.position_lower) | (arr > lim.position_upper))[0])
            raise PlanningError(f"{field_name}: joint {j + 1} = {arr[j]:.4f} rad is outside its limits", reason="limits")
        d = np.abs(self._nodes - arr).max(axis=1)
        d[~self.graph.alive] = np.inf
        near = int(np.argmin(d))
        if d[near] <= 1e-9:
            return near, self._nodes[near]
        if not self._checker.is_valid(arr) and not (is_start and self._checker.clearance(arr) > -START_TOUCH_M
                                                     and self._checker.self_collision_free(arr)):
            raise PlanningError(f"{field_name}: configuration is in collision (or within the {self.margin_m} m margin)",
                                reason="collision")
        return -1, arr

    def _local_tubes(self, q: np.ndarray, outgoing: bool, k: int) -> list[tuple[int, float, Any]]:
        """Checked local tubes between off-graph q and its k nearest nodes: (node, weight, tube)."""
        from .roadmap.edges import segment_samples
        from .tubes import build_tube

        d = np.linalg.norm(self._nodes - q, axis=1)
        d[~self.graph.alive] = np.inf
        out = []
        for v in np.argsort(d)[:k]:
            if not np.isfinite(d[v]):
                break
            qa, qb = (q, self._nodes[v]) if outgoing else (self._nodes[v], q)
            if not self._segment_ok(segment_samples(qa, qb, self.resolution_rad), relax_start=outgoing):
                continue
            tube = build_tube(qa, qb, self.robot.limits, self._tube_spec())
            if tube.valid:
                out.append((int(v), tube.weight(self.objective), tube))
        return out

    def segment_clear(self, S: np.ndarray, *, from_start: bool = False) -> bool:
        """Are the check configurations ``S`` of a local tube clear of the current world (with the margin)?
        ``from_start``: ``S[0]`` is where the arm is, and the motion may back out of the margin band (the rule
        off-graph starts are planned by)."""
        with self._lock:
            self._synced()
            return self._segment_ok(np.asarray(S, float), relax_start=from_start)

    def _segment_ok(self, S: np.ndarray, relax_start: bool = False) -> bool:
        """All check configurations valid with the margin; with ``relax_start`` a leading run inside the margin
        band is accepted while its clearance is positive and does not shrink (the motion backs out of the band)."""
        if not relax_start:
            return self._checker.all_valid(S)  # one kernel call, stopping at the first invalid configuration
        ok = self._checker.is_valid_batch(S)
        if ok.all():
            return True
        if ok[0]:
            return False
        lead = int(np.argmax(ok)) if ok.any() else len(ok)
        if not ok[lead:].all():
            return False
        c = self._checker.clearance_batch(S[:lead])
        if not (np.all(c > -START_TOUCH_M) and np.all(np.diff(c) >= -1e-6)):
            return False
        return all(self._checker.self_collision_free(q) for q in S[:lead])  # the relaxation is for obstacles only

    def _tube_spec(self):
        """The roadmap's tube settings, parsed once (a parse costs a sixth of a tube)."""
        if self._spec is None:
            from .tubes import TubeSpec

            d = self.roadmap.meta.get("tube_spec")
            self._spec = TubeSpec.from_dict(d) if d else TubeSpec()
        return self._spec

    def _connect(self, s_node, s_q, g_node, g_q, budget_s: float = 0.0):
        """One leg: (cost, nodes, waypoints, tubes, edge ids, came from the fallback)."""
        k = 2 * self._base_scene.roadmap.neighbors
        starts = [(s_node, 0.0, None)] if s_node >= 0 else self._local_tubes(s_q, True, k)
        goals = [(g_node, 0.0, None)] if g_node >= 0 else self._local_tubes(g_q, False, k)
        # APSP lookups when restored, else one search on the current weights: never waits for a restore
        if len(starts) == 1 and len(goals) == 1:
            (a, wa, _), (b, wb, _) = starts[0], goals[0]
            c, edges = (0.0, []) if a == b else self.graph.shortest(a, b)
            found = (wa + wb + c, a, b, edges)
        else:
            found = self.graph.best_between([(v, w) for v, w, _ in starts], [(v, w) for v, w, _ in goals])
        best = (found[0], found[1], found[2]) if math.isfinite(found[0]) else (math.inf, None, None)
        direct = None
        if s_node < 0 or g_node < 0:
            direct = self._direct(s_q, g_q)
            if direct is not None and direct[0] < best[0]:
                best = (direct[0], None, None)
        if not math.isfinite(best[0]):
            if budget_s <= 0:
                self._raise_unreachable(s_node, g_node, starts, goals)
            return *self._fallback(s_node, s_q, g_node, g_q, starts, goals, budget_s), True
        cost, a, b = best
        if a is None:
            tube = direct[1]
            return cost, [s_node, g_node], np.array([s_q, g_q]), [tube], [-1], False
        edges = found[3]
        nodes = [a] + [int(self.graph.edges[e, 1]) for e in edges]
        tubes = [self.tube(e) for e in edges]
        eids = list(edges)
        if s_node < 0:
            t = next(t for v, _, t in starts if v == a)
            nodes, tubes, eids = [-1] + nodes, [t] + tubes, [-1] + eids
        if g_node < 0:
            t = next(t for v, _, t in goals if v == b)
            nodes, tubes, eids = nodes + [-1], tubes + [t], eids + [-1]
        wps = np.array([s_q if v < 0 and i == 0 else g_q if v < 0 else self._nodes[v] for i, v in enumerate(nodes)])
        return cost, nodes, wps, tubes, eids, False

    # ----------------------------------------------------------------------------- fallback and learning

    def _fallback_budget(self, fallback_s) -> float:
        from .errors import number
        from .roadmap.sampling_planner import MAX_BUDGET_S

        if fallback_s is None:
            return float(getattr(self._base_scene.roadmap, "fallback_budget_s", FALLBACK_BUDGET_S))
        try:
            return number("fallback_s", fallback_s, 0.0, MAX_BUDGET_S)
        except ValueError as err:
            raise PlanningError(str(err), reason="bad_input") from None

    def _fallback(self, s_node, s_q, g_node, g_q, starts, goals, budget_s: float):
        """The sampling planner's answer for a leg the graph cannot give (see ``planner/fallback.py``); its interior
        states are learned. Raises the graph's refusal when the goal itself is blocked (no planner can help, and
        the executive's partial plans key on it), else ``no_path_found`` with the budget used."""
        from .planner.fallback import sample_path
        from .roadmap.edges import segment_samples
        from .tubes import build_tube

        try:
            self._raise_unreachable(s_node, g_node, starts, goals)
        except PlanningError as err:
            refusal = err
        why = str(refusal).split(": ", 1)[1]
        if not self._checker.is_valid(g_q):
            raise PlanningError(f"{why}; the goal itself is inside the margin of an obstacle", reason=refusal.reason)
        start_ok = bool(self._checker.is_valid(s_q))
        if not start_ok and not (self._checker.clearance(s_q) > -START_TOUCH_M and self._checker.self_collision_free(s_q)):
            raise PlanningError(f"{why}; the start itself is inside an obstacle", reason=refusal.reason)
        spec = self._tube_spec()
        self._fallbacks += 1
        fb = sample_path(
            self._checker, self.robot.limits, s_q, g_q, budget_s=budget_s,
            planner=getattr(self._base_scene.roadmap, "planner", "RRTConnect"), resolution_rad=self.resolution_rad,
            seed=self._base_scene.roadmap.seed * 7919 + self._fallbacks, start_ok=start_ok,
            backs_out=lambda qa, qb: self._segment_ok(segment_samples(qa, qb, self.resolution_rad), relax_start=True),
            tube_for=lambda qa, qb: build_tube(qa, qb, self.robot.limits, spec))
        wps, tubes = fb.waypoints, list(fb.tubes)
        nodes = [s_node] + [-1] * (len(wps) - 2) + [g_node]
        cost = float(sum(t.weight(self.objective) for t in tubes))
        if self.learn:
            self._learn(wps, s_node, g_node, tubes)
        return cost, nodes, wps, tubes, [-1] * len(tubes)

    def _learn(self, wps: np.ndarray, s_node: int, g_node: int, tubes: list) -> None:
        """Add a fallback path's interior states as graph vertices, linked along the path (the tubes just built)
        and to their nearest nodes by checked edges; evict past the cap; persist."""
        from .tubes import build_tube

        interior = list(range(1, len(wps) - 1))
        if not interior:
            if s_node < 0 or g_node < 0:
                return  # one straight local tube between off-graph ends: nothing a node would add
            wps = np.array([wps[0], 0.5 * (wps[0] + wps[-1]), wps[-1]])
            interior, tubes = [1], [None, None]
        spec = self._tube_spec()
        lim = self.robot.limits

        def tube(qa, qb):
            return build_tube(qa, qb, lim, spec)

        prev = s_node
        for i in interior:
            q = wps[i]
            links: dict[int, tuple] = {}
            if prev >= 0:
                back = tubes[i - 1] if tubes[i - 1] is not None else tube(self._nodes[prev], q)
                links[prev] = (tube(q, self._nodes[prev]), back)
            if i == interior[-1] and g_node >= 0:
                fwd = tubes[i] if tubes[i] is not None else tube(q, self._nodes[g_node])
                links[g_node] = (fwd, tube(self._nodes[g_node], q))
            links = {u: t for u, t in links.items() if t[0].valid and t[1].valid}
            links |= self._nearest_links(q, self._base_scene.roadmap.neighbors // 2, skip=set(links), tube=tube)
            if not links:
                prev = -1
                continue
            v, _ = self._insert_vertex(q, links)
            self._learned.add(v, q, links)
            prev = v
        for v in self._learned.over_cap():
            self._forget_vertex(v)
        self._persist_learned()

    def _forget_vertex(self, v: int) -> None:
        """Evict a learned vertex: out of the graph, and its edges out of the per-event obstacle checks."""
        self.graph.remove_vertex(v)
        self._learned.remove(v)
        for e in np.flatnonzero((self.graph.edges[:, 0] == v) | (self.graph.edges[:, 1] == v)):
            self._extra.drop(int(e))

    def _nearest_links(self, q: np.ndarray, k: int, *, skip: set, tube) -> dict[int, tuple]:
        """Links to up to ``k`` nearest live nodes whose straight motion is free in the static scene and whose
        tubes certify both ways (the rule compiled edges follow)."""
        from .roadmap.edges import segment_samples

        d = np.linalg.norm(self._nodes - q, axis=1)
        d[~self.graph.alive] = np.inf
        out: dict[int, tuple] = {}
        for u in np.argsort(d)[: 3 * k]:
            u = int(u)
            if len(out) >= k or not np.isfinite(d[u]):
                break
            if u in skip or d[u] <= 1e-9:
                continue
            if not self._static.all_valid(segment_samples(q, self._nodes[u], self.resolution_rad)):
                continue
            t_out, t_in = tube(q, self._nodes[u]), tube(self._nodes[u], q)
            if t_out.valid and t_in.valid:
                out[u] = (t_out, t_in)
        return out

    def _insert_vertex(self, qv: np.ndarray, links: dict[int, tuple]) -> tuple[int, np.ndarray]:
        """Append vertex ``qv`` with edges both ways to each linked node (tubes given), blocked where a current
        obstacle touches the edge's check configurations. Returns (vertex id, new edge ids: outs then ins)."""
        from .roadmap.edges import segment_samples

        from .roadmap.index import GeomTable, geom_capsules

        radius = GeomTable.of(self.robot).radius[None, :, None]
        outs, ins, samples, bounds = [], [], [], []
        for u, (t_out, t_in) in links.items():
            S = segment_samples(qv, self._nodes[u], self.resolution_rad)
            blockers = sum(bool(self._collides(b, S).any()) for b in self._obstacles.values())
            outs.append((u, t_out.weight(self.objective), blockers))
            ins.append((u, t_in.weight(self.objective), blockers))
            samples.append(S)
            caps = geom_capsules(self.robot, S)
            ends = np.concatenate([caps[:, :, 0:3], caps[:, :, 3:6]], axis=1)
            r = np.concatenate([radius, radius], axis=1)
            bounds.append(np.stack([(ends - r).min(axis=(0, 1)), (ends + r).max(axis=(0, 1))]))
        v, ids = self.graph.add_vertex(outs, ins)
        tubes = [t for t, _ in links.values()] + [t for _, t in links.values()]
        for i, e in enumerate(ids):
            self._extra.add(int(e), samples[i % len(samples)], tubes[i], bounds[i % len(samples)])
        for bname, box in self._obstacles.items():
            hit = [int(e) for e in ids if self._collides(box, self._extra.samples[int(e)]).any()]
            if hit:
                self._blocked_by[bname] = np.union1d(self._blocked_by[bname], hit)
        self._nodes = np.vstack([self._nodes, qv])
        return v, ids

    @property
    def learned_nodes(self) -> int:
        """How many learned vertices the live graph holds."""
        return len(self._learned)

    def _persist_learned(self) -> None:
        from .roadmap import learned

        if self._learned_stem is None:
            return
        try:
            learned.save(self._learned_stem, self.roadmap.key, self._learned)
            self.learned_status = f"{len(self._learned)} learned nodes saved"
        except OSError as err:  # a read-only cache folder must not fail the plan that was just found
            self.learned_status = f"learned nodes not saved: {err.strerror or type(err).__name__}"

    def _replay_learned(self) -> str:
        """Put the learned nodes of an earlier session back into the graph (same roadmap key, hash-checked)."""
        from .roadmap import learned

        if self._learned_stem is None:
            return "off"
        records, how = learned.load(self._learned_stem, self.roadmap.key)
        placed: list[int] = []
        for rec in records:
            links = {}
            for target, is_learned, t_out, t_in in rec.links:
                u = placed[target] if is_learned else target
                if u >= 0 and u < len(self._nodes) and self.graph.alive[u]:
                    links[u] = (t_out, t_in)
            if not links:
                placed.append(-1)
                continue
            v, _ = self._insert_vertex(rec.q, links)
            self._learned.add(v, rec.q, links)
            self._learned.nodes[v].last_used = rec.last_used
            placed.append(v)
        self._learned.clock = max([self._learned.clock] + [r.last_used for r in records])
        return f"{len(self._learned)} learned nodes {how}" if records else how

    def _shortcut(self, nodes, wps, tubes, eids, goal_events, tries: int):
        """Greedy farthest-first shortcutting: from each kept waypoint, the farthest later waypoint (never past the
        next goal) that a straight, collision-free (current world, with the margin), valid local tube reaches in
        less time than the roadmap path between them. Rest-to-rest tubes stop at every node, so skipping nodes is
        what shortens the motion; the new segments are local tubes (edge id -1), checked again by the executive
        on every obstacle event like any other local tube."""
        from .roadmap.edges import segment_samples
        from .tubes import build_tube

        weights = [t.weight(self.objective) for t in tubes]
        keep = sorted(set(goal_events) | {len(wps) - 1})
        spec = self._tube_spec()
        out_n, out_w, out_t, out_e, out_c = [nodes[0]], [wps[0]], [], [], []
        landed = {0: 0}  # original waypoint index -> new index (every goal's waypoint is landed on)
        i = 0
        while i < len(wps) - 1:
            stop = next(k for k in keep if k > i)
            jump = None
            for j in range(stop, i + 1, -1):
                if tries <= 0:
                    break
                tries -= 1
                if not self._segment_ok(segment_samples(wps[i], wps[j], self.resolution_rad),
                                        relax_start=i == 0 and nodes[0] < 0):
                    continue
                tube = build_tube(wps[i], wps[j], self.robot.limits, spec)
                if tube.valid and tube.weight(self.objective) < sum(weights[i:j]) - 1e-9:
                    jump = (j, tube)
                    break
            if jump is None:
                j, seg = i + 1, (tubes[i], eids[i], weights[i])
            else:
                j, seg = jump[0], (jump[1], -1, jump[1].weight(self.objective))
            out_n.append(nodes[j])
            out_w.append(wps[j])
            out_t.append(seg[0])
            out_e.append(seg[1])
            out_c.append(seg[2])
            landed[j] = len(out_n) - 1
            i = j
        return float(sum(out_c)), out_n, out_w, out_t, out_e, [landed[g] for g in goal_events]

    def _direct(self, qa, qb):
        from .roadmap.edges import segment_samples
        from .tubes import build_tube

        if np.abs(qa - qb).max() <= 1e-9:
            return None
        if np.abs(qa - qb).max() > 4 * self._base_scene.roadmap.edge_resolution_rad * 10:
            return None
        if not self._segment_ok(segment_samples(qa, qb, self.resolution_rad), relax_start=True):
            return None
        tube = build_tube(qa, qb, self.robot.limits, self._tube_spec())
        return (tube.weight(self.objective), tube) if tube.valid else None

    def _raise_unreachable(self, s_node, g_node, starts, goals):
        if not starts:
            raise PlanningError("start: no collision-free local tube joins the start to the roadmap", reason="disconnected")
        if not goals:
            raise PlanningError("goal: no collision-free local tube joins the goal to the roadmap", reason="disconnected")
        free = any(self.graph.reachable_ignoring_obstacles(a, b) or a == b for a, _, _ in starts for b, _, _ in goals)
        if free and self._obstacles:
            blockers = sorted(self._obstacles)
            raise PlanningError(f"goal: every path is blocked by movable obstacles ({', '.join(blockers)})", reason="blocked")
        raise PlanningError("goal: not connected to the start in the roadmap", reason="disconnected")

    # ----------------------------------------------------------------------------------- poses

    def ik(self, position, wxyz=None, seed_q=None):
        """IK (``robot.ik.IKResult``) for the tool at a world position (and orientation), rejecting collisions
        with the margin; without ``wxyz`` the tool keeps its current orientation."""
        T = np.eye(4)
        T[:3, 3] = np.asarray(position, float).reshape(3)
        if wxyz is not None:
            import pinocchio as pin

            w, x, y, z = (float(v) for v in wxyz)
            T[:3, :3] = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
        else:
            T[:3, :3] = self.robot.fk(self.current_q if seed_q is None else seed_q)[:3, :3]
        with self._lock:
            return self.robot.ik(T, self.current_q if seed_q is None else seed_q, check=self._synced().is_valid, restarts=5)

    def add_pose(self, name: str, q, *, same_rad: float = 1e-3) -> PoseReport:
        """Insert a named pre-grasp pose as a node with checked edges and tubes to its nearest nodes.

        A ``q`` within ``same_rad`` (every joint) of a live node is refused (PlanningError "duplicate", naming the
        pose there): that node already is the pose, and a tube needs two distinct configurations.
        """
        from .roadmap.edges import segment_samples
        from .scene import Pose
        from .tubes import build_tube

        if isinstance(same_rad, bool) or not isinstance(same_rad, (int, float)) or not 0.0 <= same_rad < 1.0:
            raise PlanningError(f"same_rad: expected a tolerance in [0, 1) rad, got {same_rad!r}", reason="bad_input")
        with self._lock:
            t0 = time.perf_counter()
            pose = Pose(name=name, q=tuple(float(v) for v in np.asarray(q, float).reshape(-1)))
            if name in self._names or name in self._poses:
                raise ValueError(f"name: a pose named {name!r} already exists")
            qv = np.asarray(pose.q, float)
            if not self._static.is_valid(qv):
                raise PlanningError(f"{name}: the pose is in collision with the static scene", reason="collision")
            k = self._base_scene.roadmap.neighbors
            d = np.linalg.norm(self._nodes - qv, axis=1)
            d[~self.graph.alive] = np.inf
            same = np.abs(self._nodes - qv).max(axis=1)
            same[~self.graph.alive] = np.inf
            if same.size and same.min() <= same_rad:
                i = int(np.argmin(same))
                there = next((f"pose {n!r}" for n, v in self._names.items() if v == i), f"roadmap node {i}")
                raise PlanningError(f"{name}: {there} is already at this configuration", reason="duplicate")
            outs, ins, samples, tubes, neigh = [], [], [], [], []
            spec = self._tube_spec()
            for v in np.argsort(d)[: 2 * k]:
                if len(neigh) >= k or not np.isfinite(d[v]):
                    break
                S = segment_samples(qv, self._nodes[v], self.resolution_rad)
                if not self._static.is_valid_batch(S).all():
                    continue
                t_out = build_tube(qv, self._nodes[v], self.robot.limits, spec)
                t_in = build_tube(self._nodes[v], qv, self.robot.limits, spec)
                blockers = sum(self._collides(b, S).any() for b in self._obstacles.values())
                outs.append((int(v), t_out.weight(self.objective), blockers))
                ins.append((int(v), t_in.weight(self.objective), blockers))
                samples.append(S)
                tubes.append((t_out, t_in))
                neigh.append(int(v))
            if not neigh:
                raise PlanningError(f"{name}: no collision-free edge joins the pose to the roadmap", reason="disconnected")
            v, ids = self.graph.add_vertex(outs, ins)
            n_out = len(outs)
            for i, e in enumerate(ids):
                j = i if i < n_out else i - n_out
                self._extra.samples[int(e)] = samples[j]
                self._extra.tubes[int(e)] = tubes[j][0 if i < n_out else 1]
            for bname, box in self._obstacles.items():
                hit = [int(e) for e in ids if self._collides(box, self._extra.samples[int(e)]).any()]
                if hit:
                    self._blocked_by[bname] = np.union1d(self._blocked_by[bname], hit)
            self._nodes = np.vstack([self._nodes, qv])
            self._names[name] = v
            self._poses[name] = pose
            return PoseReport(name, v, ids, tuple(neigh), time.perf_counter() - t0)

    def _collides(self, box, Q) -> np.ndarray:
        """Which configurations of Q come within the margin of ``box``: one kept kernel probe per Workbench (an
        ObstacleProbe costs ~5 ms to build), coal for what it leaves undecided."""
        if self._box_probe is None:
            from .collision import BoxProbe

            self._box_probe = BoxProbe(self.robot, self.margin_m)
        return self._box_probe.collides(box, Q)

    def remove_pose(self, name: str) -> None:
        with self._lock:
            if name not in self._poses:
                raise ValueError(f"name: no pose named {name!r}")
            self.scene.without_pose(name)  # raises SceneError while a task or scenario still uses it
            v = self._names.pop(name, None)
            del self._poses[name]
            if v is not None:
                self.graph.remove_vertex(v)
                if self._active is not None and v in self._active:
                    self._active = None

    def rename_pose(self, old: str, new: str) -> None:
        with self._lock:
            if old not in self._poses:
                raise ValueError(f"name: no pose named {old!r}")
            if new in self._poses:
                raise ValueError(f"name: a pose named {new!r} already exists")
            scene = self.scene.rename_pose(old, new)
            self._poses = {p.name: p for p in scene.poses}
            if old in self._names:
                self._names[new] = self._names.pop(old)
            self._base_scene = replace(self._base_scene, tasks=scene.tasks, scenarios=scene.scenarios)

    def save_scene(self, path: str | Path | None = None):
        """Write the current scene atomically (poses, obstacles where they are now); returns the saved Scene.

        A file already at the target keeps its comments and layout: only the lines of what changed are rewritten.
        """
        from .scene import save_scene

        with self._lock:
            target = path or self._base_scene.path
            if target is None:
                raise ValueError("path: the scene has no file yet; pass path=")
            saved = save_scene(self.scene, target, keep_layout=True)
            self._base_scene = replace(self._base_scene, path=saved.path)
            return saved
