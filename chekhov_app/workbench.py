"""The Workbench facade: one object the browser UI, the headless runner and the benchmarks all drive.

Data flows one way: scene -> compiled roadmap (cached) -> live roadmap (``planner/live.py``) -> plans. Behind the
facade sit three parts with one owner each, sharing the live roadmap under one lock:

- ``World`` (``planner/world.py``): the movable obstacles, what each blocks, validity, update reports and change
  notifications (``wb.world.subscribe``);
- ``RoutePlanner`` (``planner/route.py``): routes, QCP, shortcuts and the sampling fallback that learns; the start
  is always an argument (the facade keeps no arm state);
- ``PoseAuthoring`` (``planner/poses.py``): named poses added, renamed, removed, and the scene saved.

The facade only builds them and forwards the README's API.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .planner import Plan
from .planner.live import LiveRoadmap
from .planner.poses import PoseAuthoring, PoseReport
from .planner.route import FALLBACK_BUDGET_S, Goal, RoutePlanner
from .planner.world import RESTORE_QUIET_S, START_TOUCH_M, RestoreMode, UpdateReport, World

__all__ = ["FALLBACK_BUDGET_S", "Goal", "PoseReport", "RESTORE_QUIET_S", "RestoreMode", "START_TOUCH_M",
           "UpdateReport", "Workbench"]


class Workbench:
    """Live planning state over one scene. Thread-safe: every public method holds the live roadmap's lock."""

    def __init__(self, scene, *, robot=None, roadmap=None, cache_dir: Path | None = None, executor=None,
                 progress: bool = False, defer_restore: bool = False, skip_invalid: bool = False, learn: bool = True,
                 keep_learned: bool = True, restore: str | RestoreMode = RestoreMode.BACKGROUND):
        from .robot import load_robot
        from .roadmap import Roadmap, cache_stem
        from .roadmap.learned import LearnedStore, learned_stem

        robot = robot or load_robot(scene)
        if roadmap is None:
            roadmap, self.roadmap_source = Roadmap.load_or_compile(scene, robot, cache_dir=cache_dir, executor=executor,
                                                                   progress=progress, skip_invalid=skip_invalid)
        else:
            self.roadmap_source = "given"
        try:
            #: ``defer_restore=True`` is the older spelling of ``restore="manual"``.
            mode = RestoreMode.MANUAL if defer_restore else RestoreMode(restore)
        except ValueError:
            raise ValueError(f"restore: expected one of {', '.join(m.value for m in RestoreMode)}, got {restore!r}") from None
        self._live = live = LiveRoadmap(scene, robot, roadmap.attach_robot(robot))
        self.world = World(live, mode)
        #: Learn fallback paths into the graph; with ``keep_learned`` they are loaded from and saved next to the
        #: roadmap cache (not when the roadmap was given; benchmarks start from the compiled roadmap alone).
        keep = learn and keep_learned and self.roadmap_source != "given"
        self.planner = RoutePlanner(live, self.world, LearnedStore(n_compiled=len(live.nodes)), learn=learn,
                                    learned_stem=learned_stem(cache_stem(scene, cache_dir)) if keep else None)
        self.authoring = PoseAuthoring(live, self.world, scene)
        for box in scene.movable:
            self.world.add_obstacle(box)
        self._warm()

    def _warm(self) -> None:
        """Run every compiled kernel an obstacle event or a plan uses once, on this roadmap's arrays, without
        changing any state: numba loads a kernel from its cache on first call (~10 ms each), and that belongs
        here, not in the user's first drag or plan."""
        from .scene import Box

        live = self._live
        lo, hi = np.asarray(live.scene.roadmap.workspace_lo), np.asarray(live.scene.roadmap.workspace_hi)
        live.roadmap.blocked_by(Box("warm-up", (0.05, 0.05, 0.05), tuple(0.5 * (lo + hi))), live.robot)
        graph = live.graph
        if graph.n >= 2:
            graph.single_pair(0, graph.n - 1)
            graph._searcher().search_many(np.asarray(graph.weights()), graph._tails, [(0, 0.0)], [(graph.n - 1, 0.0)])

    @classmethod
    def from_scene(cls, path: str | Path, **kw) -> "Workbench":
        from .scene import load_scene

        return cls(load_scene(path), **kw)

    # ------------------------------------------------------------------ read access

    @property
    def lock(self):
        """The live roadmap's re-entrant lock: every call holds it; hold it to read a consistent state across
        several calls (the weights a plan saw, say)."""
        return self._live.lock

    @property
    def robot(self):
        return self._live.robot

    @property
    def roadmap(self):
        return self._live.roadmap

    @property
    def graph(self):
        return self._live.graph

    @property
    def margin_m(self) -> float:
        return self._live.margin_m

    @property
    def resolution_rad(self) -> float:
        return self._live.resolution_rad

    @property
    def objective(self) -> str:
        return self._live.objective

    @property
    def scene(self):
        """The current scene: authored poses and the movable obstacles where they are now."""
        return self.authoring.scene()

    @property
    def nodes(self) -> np.ndarray:
        return self._live.nodes

    @property
    def edges(self) -> np.ndarray:
        return self._live.graph.edges

    @property
    def node_names(self) -> dict[str, int]:
        return dict(self._live.names)

    @property
    def home_q(self) -> np.ndarray:
        """The configuration of pose ``home`` (node 0 without one): where a fresh arm rests."""
        return self._live.home_q

    @property
    def obstacles(self) -> dict[str, Any]:
        return self.world.obstacles

    @property
    def last_report(self) -> UpdateReport | None:
        return self.world.last_report

    @property
    def restore_mode(self) -> RestoreMode:
        return self.world.restore_mode

    @property
    def defer_restore(self) -> bool:
        return self.world.restore_mode == RestoreMode.MANUAL

    @property
    def last_restore_s(self) -> float | None:
        return self.world.last_restore_s

    @property
    def learn(self) -> bool:
        return self.planner.learn

    @property
    def learned_nodes(self) -> int:
        """How many learned vertices the live graph holds."""
        return len(self.planner.learned)

    @property
    def learned_status(self) -> str:
        return self.planner.learned_status

    def edge_weights(self) -> np.ndarray:
        """Current edge weights (inf where blocked, invalid, or touching a removed pose)."""
        with self._live.lock:
            return np.array(self._live.graph.weights())

    def blocked_edges(self) -> np.ndarray:
        with self._live.lock:
            return self._live.graph.blocked()

    def tube(self, e: int):
        return self._live.tube(e)

    def tube_spec(self):
        """The roadmap's tube settings (``TubeSpec``): what every online tube is built with."""
        return self._live.tube_spec()

    def tool_positions(self, Q: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) world tool positions of the nodes (or of Q): how the UI draws the roadmap."""
        Q = self._live.nodes if Q is None else Q
        return self._live.robot.fk_batch(Q, "tool")[:, :3, 3]

    def is_valid(self, q) -> bool:
        """Collision-free with the margin against the static scene and the current obstacles."""
        return self.world.is_valid(q)

    def is_valid_batch(self, Q) -> np.ndarray:
        return self.world.is_valid_batch(Q)

    def clearance(self, q) -> float:
        return self.world.clearance(q)

    def segment_clear(self, S: np.ndarray, *, from_start: bool = False) -> bool:
        """Are the check configurations ``S`` of a local tube clear of the current world (``World.segment_clear``)?"""
        return self.world.segment_clear(S, from_start=from_start)

    def mujoco_model(self):
        """MjModel of robot, scene and the current obstacles (movable ones as mocap bodies)."""
        from .sim.world import build_world

        with self._live.lock:
            return build_world(self._live.robot, self._live.scene, list(self.world.obstacles.values()))

    # ------------------------------------------------------------------ obstacles (World)

    def add_obstacle(self, box) -> UpdateReport:
        return self.world.add_obstacle(box)

    def move_obstacle(self, name: str, position, wxyz=(1.0, 0.0, 0.0, 0.0), *, size=None) -> UpdateReport:
        return self.world.move_obstacle(name, position, wxyz, size=size)

    def remove_obstacle(self, name: str) -> UpdateReport:
        return self.world.remove_obstacle(name)

    def set_active(self, start, goal) -> None:
        """The start/goal pair whose exact path every obstacle event recomputes first (None clears it)."""
        self.world.set_active(start, goal)

    def restore_all_pairs(self) -> float:
        """Bring the all-pairs table up to date now (waiting for a background restore first); returns the seconds of
        the part done here (0 when nothing was pending)."""
        return self.world.restore_all_pairs()

    def checkpoint(self) -> dict[str, Any]:
        """A copy of the live state (graph, APSP, obstacles, poses) that ``rollback`` returns to (an undo point)."""
        live = self._live
        with live.lock:
            if live.graph.pending:
                live.graph.restore()
            return copy.deepcopy({"graph": live.graph, "nodes": live.nodes, "names": live.names, "extra": live.extra,
                                  "world": self.world.state(), "poses": self.authoring.poses,
                                  "learned": self.planner.learned})

    def rollback(self, cp: dict[str, Any]) -> None:
        live = self._live
        with live.lock:
            cp = copy.deepcopy(cp)
            live.graph, live.nodes, live.names, live.extra = cp["graph"], cp["nodes"], cp["names"], cp["extra"]
            self.world.set_state(cp["world"])
            self.authoring.poses, self.planner.learned = cp["poses"], cp["learned"]

    # ------------------------------------------------------------------ planning (RoutePlanner)

    def path(self, start, goal) -> tuple[float, list[int]]:
        """(cost, node ids) between two graph nodes on the current weights: the lookup query."""
        return self.planner.path(start, goal)

    def plan(self, goal: Goal, start: Goal, duration=None, windows: Mapping | None = None, *,
             start_s: float = 0.0, fallback_s: float | None = None, current: bool = True) -> Plan:
        """The QCP from ``start`` to ``goal``; PlanningError(reason=...) if infeasible.

        ``goal`` / ``start``: a pose name, a node id, a (7,) configuration, or a 4x4 world tool pose (IK). The start
        is where the arm is: the caller says it (the facade keeps no arm state).
        ``duration``: d_max seconds or (d_min, d_max). ``windows``: {pose name or event index: (lo, hi)} seconds
        after ``start_s``. ``fallback_s``, ``current``: as in ``plan_route``.
        """
        return self.planner.plan_route([goal], start, duration, windows, start_s=start_s, windows_by="event",
                                       fallback_s=fallback_s, current=current)

    def plan_route(self, goals: Sequence[Goal], start: Goal, duration=None, windows: Mapping | None = None, *,
                   start_s: float = 0.0, windows_by: str = "goal", shortcut: int = 0,
                   fallback_s: float | None = None, current: bool = True) -> Plan:
        """One QCP from ``start`` visiting ``goals`` in order (a task), scheduled as one chain.

        ``windows`` maps a goal's index in ``goals`` (``windows_by="goal"``) or an event index / waypoint name
        (``"event"``) to (earliest, latest) seconds after ``start_s``. ``Plan.goal_events[i]`` is goal i's event.
        ``shortcut`` > 0 then tries up to that many straight local tubes that skip roadmap nodes: a faster motion
        than the graph's, at ~0.1-1 ms per try; 0 keeps the graph-optimal plan (cost == graph cost).
        ``fallback_s``: seconds the sampling fallback may spend on a leg the graph cannot answer (None: the scene's
        ``roadmap.fallback_budget_s``; 0: no fallback, the graph's refusal is raised). ``Plan.source`` says
        where the answer came from. The plan is flyable in the world of its return; ``current=False`` skips that
        last check (the plan is then for the world of the moment it began: for a caller that checks it again before
        flying it, as the UI's replanner does at its swap, and would only lose time to a plan computed again).
        """
        return self.planner.plan_route(goals, start, duration, windows, start_s=start_s, windows_by=windows_by,
                                       shortcut=shortcut, fallback_s=fallback_s, current=current)

    # ------------------------------------------------------------------ poses (PoseAuthoring)

    def ik(self, position, wxyz=None, seed_q=None):
        """IK for the tool at a world position (and orientation), rejecting collisions (``PoseAuthoring.ik``)."""
        return self.authoring.ik(position, wxyz, seed_q)

    def add_pose(self, name: str, q, *, same_rad: float = 1e-3) -> PoseReport:
        """Insert a named pre-grasp pose as a node with checked edges and tubes (``PoseAuthoring.add_pose``)."""
        return self.authoring.add_pose(name, q, same_rad=same_rad)

    def remove_pose(self, name: str) -> None:
        self.authoring.remove_pose(name)

    def rename_pose(self, old: str, new: str) -> None:
        self.authoring.rename_pose(old, new)

    def save_scene(self, path: str | Path | None = None):
        """Write the current scene atomically; a file already at the target keeps its comments and layout."""
        return self.authoring.save_scene(path)
