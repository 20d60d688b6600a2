"""The roadmap as it is now: what the World, the RoutePlanner and the PoseAuthoring share.

The compiled roadmap is immutable; the live one grows (authored poses, learned nodes) and shrinks (removed poses,
evicted learned nodes), and carries the reactive graph whose weights the World's obstacles change. One re-entrant
lock guards all of it: obstacle events and pose edits hold it; a plan holds it only for its graph searches, its
learning and the final check that the world of then still admits it (``RoutePlanner.plan_route``).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import PlanningError
from .reactive import ReactiveGraph

#: Local tubes between two live nodes kept across plans. A tube depends on its two ends alone (collision is checked
#: apart, against the world of the moment), and replans while a box is dragged shortcut between the same nodes
#: again and again; 4096 tubes are ~20 MB at most.
PAIR_TUBES = 4096


@dataclass
class ExtraEdges:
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
        if self._table is None or self._table[4] != len(self.samples):
            ids = np.fromiter(self.bounds, np.int64, len(self.bounds))
            B = np.array([self.bounds[int(e)] for e in ids]).reshape(-1, 2, 3)
            self._table = (ids, B[:, 0], B[:, 1], [e for e in self.samples if e not in self.bounds], len(self.samples))
        ids, blo, bhi, unbounded, _ = self._table
        near = ids[np.all((blo <= hi) & (bhi >= lo), axis=1)]
        return unbounded + near.tolist()


class LiveRoadmap:
    """Nodes, names, the reactive graph, the added edges and the tube lookup of one Workbench, under ``lock``."""

    def __init__(self, scene, robot, roadmap):
        self.lock = threading.RLock()
        self.scene = scene  # the scene the roadmap was compiled from (its roadmap settings)
        self.robot = robot
        self.roadmap = roadmap
        self.margin_m = float(roadmap.margin_m)
        self.resolution_rad = float(roadmap.resolution_rad)
        self.objective = roadmap.objective
        self.nodes = np.array(roadmap.nodes, float)
        self.names: dict[str, int] = dict(roadmap.node_names)
        self.graph = ReactiveGraph(len(self.nodes), roadmap.edges, roadmap.weights, seed=scene.roadmap.seed)
        self.m_compiled = len(roadmap.edges)
        self.extra = ExtraEdges()
        self._tubes: dict[int, Any] = {}
        self._pair_tubes: OrderedDict[tuple[int, int], Any] = OrderedDict()
        self._pair_lock = threading.Lock()  # the tube cache alone: plans run without ``lock``
        self._spec = None

    def tube(self, e: int):
        e = int(e)
        if e >= self.m_compiled:
            return self.extra.tubes[e]
        t = self._tubes.get(e)
        if t is None:  # FlowTube objects are built from the table's columns on first use and kept
            t = self._tubes[e] = self.roadmap.tubes[e]
        return t

    def tube_spec(self):
        """The roadmap's tube settings, parsed once (a parse costs a sixth of a tube)."""
        if self._spec is None:
            from ..tubes import TubeSpec

            d = self.roadmap.meta.get("tube_spec")
            self._spec = TubeSpec.from_dict(d) if d else TubeSpec()
        return self._spec

    def build_tube(self, qa, qb):
        """The flow tube of the straight motion qa -> qb under the robot's limits and the roadmap's settings."""
        from ..tubes import build_tube

        return build_tube(qa, qb, self.robot.limits, self.tube_spec())

    def pair_tube(self, u: int, v: int, qa: np.ndarray, qb: np.ndarray):
        """``build_tube(qa, qb)`` for live nodes u -> v at qa, qb, kept (bounded, least recently used out). A hit is
        checked against both configurations, so a node id given to another configuration (after a rollback) never
        returns a stale tube. Thread-safe (a plan calls it without ``lock``); the tube is built outside any lock."""
        key = (int(u), int(v))
        with self._pair_lock:
            hit = self._pair_tubes.get(key)
            if hit is not None and np.array_equal(hit.q_a, qa) and np.array_equal(hit.q_b, qb):
                self._pair_tubes.move_to_end(key)
                return hit
        tube = self.build_tube(qa, qb)
        with self._pair_lock:
            self._pair_tubes[key] = tube
            if len(self._pair_tubes) > PAIR_TUBES:
                self._pair_tubes.popitem(last=False)
        return tube

    def samples(self, qa, qb) -> np.ndarray:
        """The check configurations of the straight motion qa -> qb at the roadmap's resolution."""
        from ..roadmap.edges import segment_samples

        return segment_samples(qa, qb, self.resolution_rad)

    def node_id(self, ref, field_name: str) -> int:
        if isinstance(ref, str):
            if ref not in self.names:
                raise PlanningError(f"{field_name}: no pose named {ref!r} (have: {', '.join(sorted(self.names))})",
                                    reason="unknown_pose")
            return self.names[ref]
        if isinstance(ref, (int, np.integer)) and not isinstance(ref, bool):
            v = int(ref)
            if not (0 <= v < self.graph.n and self.graph.alive[v]):
                raise PlanningError(f"{field_name}: node {v} is not in the roadmap", reason="unknown_pose")
            return v
        raise PlanningError(f"{field_name}: expected a pose name or node id, got {type(ref).__name__}", reason="bad_input")

    def path_nodes(self, source: int, edges: list[int]) -> list[int]:
        return [int(source)] + [int(self.graph.edges[e, 1]) for e in edges]

    def distances(self, q: np.ndarray, metric: str = "l2") -> np.ndarray:
        """Joint-space distance from q to every node (inf for removed ones)."""
        diff = self.nodes - q
        d = np.abs(diff).max(axis=1) if metric == "max" else np.linalg.norm(diff, axis=1)
        d[~self.graph.alive] = np.inf
        return d

    @property
    def home_q(self) -> np.ndarray:
        """The configuration of pose ``home`` (node 0 without one): where a fresh arm rests."""
        return self.nodes[self.names.get("home", 0)].copy()

    def add_vertex(self, qv: np.ndarray, outs, ins) -> tuple[int, np.ndarray]:
        """Append vertex ``qv`` with the given out- and in-edges (``ReactiveGraph.add_vertex``)."""
        v, ids = self.graph.add_vertex(outs, ins)
        self.nodes = np.vstack([self.nodes, qv])
        return v, ids
