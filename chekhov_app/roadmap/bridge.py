"""Bridging: join the roadmap components that hold pre-grasp poses with OMPL paths, at compile time.

Why: the paper's roadmap "covers all the poses in the workspace of interest", but sampling leaves narrow
passages (the shelf's compartments) unconnected, and density does not fix it (1500 samples still leave two
shelf poses out) while RRTConnect finds each passage in well under a second. A bridge path's states become
ordinary roadmap nodes.

What stays with the caller is the verdict on every pair: ``link(Q, pairs) -> keep`` runs the compile's own
pipeline (edge check at the roadmap's resolution, a flow tube each way, kept only when both are valid), so a
bridge edge is indistinguishable from a sampled one. This module decides which components to join and toward
which node, asks OMPL, cuts the path into roadmap-sized steps, links the new nodes to their k nearest nodes,
and bisects a bridge segment the pipeline refused (a failed tube certificate, or a check configuration of a
cut piece that OMPL's own segment check never tested).

Determinism: OMPL is seeded from the roadmap seed, the source pose and the attempt number, and each attempt is
capped by a count of checked configurations, not by time, so the bridges are the same on any machine. Only the
total budget is wall-clock: a machine too slow to finish within it reports the pose as unconnected.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

Link = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``link(Q, pairs) -> keep``: the roadmap pipeline's verdict on undirected ``pairs`` (m, 2) of nodes ``Q``;
pairs it keeps are in the roadmap from then on."""

STEP_RAD = 1.0
"""Bridge paths are cut so no joint moves more than this between nodes (about the median sampled edge, so
bridge nodes are as dense as the roadmap's and their kNN links are as short)."""
FIRST_ATTEMPT_CHECKS = 50_000
"""OMPL cap of a pose's first attempt in configurations checked (not seconds, so that a seeded attempt ends the
same way on any machine); each retry doubles it. The shelf's 28 pose pairs need at most 15k with RRTConnect."""
MAX_BISECTIONS = 4


@dataclass(frozen=True)
class BridgeParams:
    """How to bridge: OMPL planner, total budget [s], seed, check resolution [rad] and kNN links per new node."""

    planner: str = "RRTConnect"
    budget_s: float = 20.0
    seed: int = 0
    resolution_rad: float = 0.05
    neighbors: int = 8
    step_rad: float = STEP_RAD

    @classmethod
    def of(cls, rp) -> "BridgeParams":
        """The bridge settings of a scene's ``RoadmapParams``."""
        return cls(rp.planner, rp.bridge_budget_s, rp.seed, rp.edge_resolution_rad, rp.neighbors)


@dataclass(frozen=True, eq=False)
class BridgeResult:
    """What bridging added and what it could not join.

    ``nodes``: configurations appended after the input nodes (ids ``len(Q)`` on, in order); ``pairs``: the kept
    pairs ``link`` accepted, all touching a new node; ``unjoined``: (pose id, pose id of the main component) for
    each pose left outside the component holding most poses; ``ompl_s``: time inside OMPL, ``seconds``: all of it.
    """

    nodes: np.ndarray
    pairs: np.ndarray
    bridges: int
    attempts: int
    ompl_s: float
    seconds: float
    unjoined: tuple[tuple[int, int], ...]


class _Components:
    """Union-find over node ids (grows as nodes are added)."""

    def __init__(self, n: int):
        self.parent = list(range(n))

    def grow(self, n: int) -> None:
        self.parent.extend(range(len(self.parent), n))

    def find(self, i: int) -> int:
        root = i
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[i] != root:
            self.parent[i], i = root, self.parent[i]
        return root

    def join(self, pairs: np.ndarray) -> None:
        for a, b in np.asarray(pairs, np.int64).reshape(-1, 2).tolist():
            ra, rb = self.find(a), self.find(b)
            if ra != rb:
                self.parent[max(ra, rb)] = min(ra, rb)

    def groups(self, ids) -> list[list[int]]:
        """``ids`` grouped by component, most members first (ties: lowest id first)."""
        by: dict[int, list[int]] = {}
        for i in ids:
            by.setdefault(self.find(int(i)), []).append(int(i))
        return sorted(by.values(), key=lambda g: (-len(g), min(g)))


def _seed(seed: int, pose: int, attempt: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(pose), int(attempt)]).generate_state(1)[0])


def cut(path: np.ndarray, step_rad: float) -> np.ndarray:
    """``path`` with every segment split evenly so no joint moves more than ``step_rad`` between states."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step_rad - 1e-12)))
        out += [a + (b - a) * (k / n) for k in range(1, n + 1)]
    return np.array(out)


def _knn_links(Q: np.ndarray, new: range, k: int) -> np.ndarray:
    """Pairs (i < j) from each new node to its ``k`` nearest nodes (Euclidean in joint space)."""
    if len(Q) < 2 or not len(new):
        return np.zeros((0, 2), np.int64)
    kk = min(k + 1, len(Q))
    _, idx = cKDTree(Q).query(Q[new.start:new.stop], k=kk)
    idx = np.asarray(idx).reshape(len(new), kk)
    rows = np.repeat(np.arange(new.start, new.stop), kk)
    cols = idx.reshape(-1)
    pairs = np.stack([np.minimum(rows, cols), np.maximum(rows, cols)], axis=1)
    return np.unique(pairs[pairs[:, 0] != pairs[:, 1]], axis=0)


def _merge(first: np.ndarray, more: np.ndarray) -> np.ndarray:
    """``first`` then the pairs of ``more`` not already in it (order kept: the verdicts are per pair anyway)."""
    seen = {tuple(p) for p in first.tolist()}
    extra = [p for p in more.tolist() if tuple(p) not in seen]
    return np.array(first.tolist() + extra, np.int64).reshape(-1, 2)


def bridge_components(Q: np.ndarray, pairs: np.ndarray, pose_ids, checker, limits, params: BridgeParams,
                      link: Link) -> BridgeResult:
    """Join every component holding a pre-grasp pose to the one holding most of them, within ``params.budget_s``.

    ``Q`` (n, 7): the roadmap's nodes; ``pairs``: its kept undirected pairs; ``pose_ids``: node ids of the poses;
    ``checker``: the compile's static-scene collision checker (with the margin). Each round picks the unjoined pose
    with the fewest attempts, plans from it to the main component's node of rank ``attempt`` in joint distance,
    and offers the cut path (plus kNN links of its new nodes) to ``link``; segments ``link`` refuses are bisected.
    """
    t0 = time.perf_counter()
    Q = np.asarray(Q, float)
    n0 = len(Q)
    all_q = [Q]
    kept: list[np.ndarray] = []
    comps = _Components(n0)
    comps.join(pairs)
    tries: dict[int, int] = {}
    bridges = attempts = 0
    ompl_s = 0.0
    planner = None

    def nodes() -> np.ndarray:
        if len(all_q) > 1:
            all_q[:] = [np.vstack(all_q)]
        return all_q[0]

    def offer(cand: np.ndarray) -> np.ndarray:
        Qn = nodes()
        keep = np.asarray(link(Qn, cand), bool)
        comps.grow(len(Qn))
        comps.join(cand[keep])
        kept.append(cand[keep])
        return keep

    def left() -> float:
        return params.budget_s - (time.perf_counter() - t0)

    while True:
        groups = comps.groups(pose_ids)
        if len(groups) < 2 or left() <= 0:
            break
        main = groups[0]
        src = min((p for g in groups[1:] for p in g), key=lambda p: (tries.get(p, 0), p))
        k = tries.get(src, 0)
        tries[src] = k + 1
        Qn = nodes()
        root = comps.find(main[0])
        members = np.array([i for i in range(len(Qn)) if comps.find(i) == root])
        order = members[np.argsort(np.linalg.norm(Qn[members] - Qn[src], axis=1), kind="stable")]
        target = int(order[k % len(order)])
        if planner is None:
            from .sampling_planner import OmplPlanner

            planner = OmplPlanner(checker, limits, params.planner, params.resolution_rad)
        cap = left()
        if cap <= 0:
            break
        res = planner.solve(Qn[src], Qn[target], cap, _seed(params.seed, src, k),
                            max_checks=FIRST_ATTEMPT_CHECKS * 2 ** min(k, 20))
        attempts += 1
        ompl_s += res.total_s
        if not res.success or left() <= 0:
            continue
        path = cut(np.asarray(res.path, float), params.step_rad)
        first = len(Qn)
        all_q.append(path[1:-1])
        ids = [src, *range(first, first + len(path) - 2), target]
        chain = np.array([[min(a, b), max(a, b)] for a, b in zip(ids[:-1], ids[1:])], np.int64)
        cand = _merge(chain, _knn_links(nodes(), range(first, first + len(path) - 2), params.neighbors))
        keep = offer(cand)
        refused = chain[~keep[:len(chain)]]
        for _ in range(MAX_BISECTIONS):
            if comps.find(src) == comps.find(target) or not len(refused) or left() <= 0:
                break
            Qn = nodes()
            mid = 0.5 * (Qn[refused[:, 0]] + Qn[refused[:, 1]])
            m = np.arange(len(Qn), len(Qn) + len(refused))
            all_q.append(mid)
            halves = np.concatenate([np.stack([refused[:, 0], m], 1), np.stack([m, refused[:, 1]], 1)])
            halves = np.sort(halves, axis=1)
            refused = halves[~offer(halves)]
        bridges += comps.find(src) == comps.find(target)

    groups = comps.groups(pose_ids)
    unjoined = tuple((p, groups[0][0]) for g in groups[1:] for p in g)
    new = nodes()[n0:]
    got = np.concatenate(kept) if kept else np.zeros((0, 2), np.int64)
    return BridgeResult(new, got.reshape(-1, 2), bridges, attempts, ompl_s, time.perf_counter() - t0, unjoined)
