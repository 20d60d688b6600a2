"""The tube-based roadmap: nodes, flow-tube edges and the swept-volume index, compiled once and cached.

Pipeline (``Roadmap.compile``): resolve and check the pre-grasp poses -> sample nodes near the work ->
symmetric kNN pairs -> check every pair's straight motion at ``edge_resolution_rad`` with the margin ->
a flow tube per directed edge (a pair stays only if both tubes are valid) -> bridge the components that hold
pre-grasp poses with OMPL paths whose pairs go through the same checks and tubes (``bridge.py``) -> voxel
index of the checked configurations. Per-edge work goes through an executor (local process pool by default,
Dask with ``--dask``); the result does not depend on which.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from .. import __version__
from ..collision.checker import MIN_SECURITY_MARGIN_M
from ..errors import CompileError
from . import cache
from .cache import _p
from .bridge import BridgeParams, bridge_components
from .edges import edge_sample_table, knn_pairs, select_pairs
from .executor import Executor, SerialExecutor, local_pool, run_all
from .index import HIT, UNDECIDED, GeomTable, SweptIndex, fixed_geoms_collide, geom_capsules
from .sampling import sample_nodes
from .worker import check_chunk, make_recipe, obstacle_to_dict, world

if TYPE_CHECKING:
    from ..robot import Robot

CODE_REVISION = 2  # bump when compile output changes for the same inputs (2: bridging)


def code_digest() -> str:
    """sha256 of the source of every module whose code shapes the compiled roadmap, so edits invalidate caches."""
    import hashlib

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for sub in ("roadmap", "tubes", "collision", "robot"):
        for f in sorted((root / sub).glob("*.py")):
            if f"{sub}/{f.name}" in RUNTIME_ONLY:
                continue
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


#: Modules under the hashed folders that never shape what a compile writes (the CLI's printing, the run-time
#: learned-node store), so editing them keeps caches valid.
RUNTIME_ONLY = frozenset({"roadmap/cli.py", "roadmap/learned.py"})
CHUNK_CONFIGS = 4096


class RecipeInverseDynamics:
    """Picklable ``tau = f(q, v, a)`` for tube energy weights, rebuilt in each worker from the recipe."""

    def __init__(self, recipe: dict):
        self.recipe = recipe

    def __call__(self, q, v, a):
        robot, _ = world(self.recipe)
        return robot.inverse_dynamics(q, v, a)


@dataclass
class CompileStats:
    seconds: dict[str, float] = field(default_factory=dict)
    nodes: int = 0
    pregrasp: int = 0
    pairs_considered: int = 0
    pairs_valid: int = 0
    edges: int = 0
    tubes_invalid: int = 0
    check_configs: int = 0
    index_entries: int = 0
    unconnected_poses: list[str] = field(default_factory=list)
    unconnected_to: list[list[str]] = field(default_factory=list)
    """[pose, pose] pairs: the first cannot reach (or be reached from) the second, a pose of the main component."""
    skipped_poses: list[str] = field(default_factory=list)
    bridge_budget_s: float = 0.0
    bridge_planner: str = ""
    bridges: int = 0
    bridge_attempts: int = 0
    bridge_nodes: int = 0
    bridge_edges: int = 0
    bridge_pairs_refused: int = 0
    """Bridge candidate pairs (path segments, kNN links, bisection halves) the edge check or a tube refused."""
    bridge_ompl_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _progress(enabled: bool, total: int, desc: str):
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, unit="chunk")


def _ompl_version() -> str:
    """OMPL shapes the bridges (its planners and RNG), so its version is part of the cache key."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ompl")
    except PackageNotFoundError:  # pragma: no cover - ompl is a core dependency
        return "none"


@dataclass(frozen=True, eq=False)
class _Batch:
    """One ``_PairPipeline.link`` call: the pairs it kept, their check configurations and both tubes."""

    pairs: np.ndarray
    samples: np.ndarray
    counts: np.ndarray
    forward: dict[str, np.ndarray]
    backward: dict[str, np.ndarray]
    considered: int
    checked: int
    tubes_invalid: int
    check_s: float
    tube_s: float


class _PairPipeline:
    """What every roadmap pair goes through, sampled or bridge, so the two are indistinguishable afterwards:
    its straight motion checked at ``edge_resolution_rad`` with the margin, then a flow tube each way; the pair
    stays only if both tubes are valid. Kept pairs accumulate per call until ``assemble``."""

    def __init__(self, recipe: dict, executor: Executor, limits, spec, rp, progress: bool):
        self.recipe, self.executor, self.limits, self.spec, self.rp = recipe, executor, limits, spec, rp
        self.progress = progress
        self.inv_dyn = RecipeInverseDynamics(recipe) if rp.objective == "energy" else None
        self.batches: list[_Batch] = []

    def link(self, Q: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """Keep mask over ``pairs`` (m, 2) of nodes ``Q``; the kept ones join the roadmap."""
        from ..tubes import build_tubes

        b = len(self.batches)
        pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
        t = time.perf_counter()
        samples, offsets = edge_sample_table(Q, pairs, self.rp.edge_resolution_rad)
        chunks = [{"recipe": self.recipe, "Q": samples[s:s + CHUNK_CONFIGS]} for s in range(0, len(samples), CHUNK_CONFIGS)]
        with _progress(self.progress and b == 0, len(chunks), "edge checks") as bar:
            ok = np.concatenate(run_all(self.executor, check_chunk, chunks, bar)) if chunks else np.zeros(0, bool)
        pair_ok = np.logical_and.reduceat(ok, offsets[:-1]) if len(pairs) else np.zeros(0, bool)
        checked = pairs[pair_ok]
        samples, offsets = select_pairs(samples, offsets, pair_ok)
        check_s = time.perf_counter() - t

        t = time.perf_counter()
        n = len(checked)
        directed = np.vstack([checked, checked[:, ::-1]])
        # the sampled pairs (batch 0) keep the seed they always had; bridge batches draw their own streams
        seed = self.rp.seed if b == 0 else int(np.random.SeedSequence([self.rp.seed, b]).generate_state(1)[0])
        tubes = build_tubes(Q, directed, self.limits, self.spec, seed=seed, inverse_dynamics=self.inv_dyn,
                            executor=self.executor)
        valid = np.asarray(tubes.valid, bool)
        both = valid[:n] & valid[n:]
        cols = tubes.to_arrays()
        samples, offsets = select_pairs(samples, offsets, both)
        self.batches.append(_Batch(
            checked[both], samples, np.diff(offsets), {k: v[:n][both] for k, v in cols.items()},
            {k: v[n:][both] for k, v in cols.items()}, len(pairs), n, int((~valid).sum()), check_s,
            time.perf_counter() - t))
        keep = np.zeros(len(pairs), bool)
        keep[np.flatnonzero(pair_ok)[both]] = True
        return keep

    def assemble(self, Q: np.ndarray, n_fixed: int):
        """(nodes, pairs, check configurations, CSR offsets, tubes of [pairs, reversed pairs]) of all batches.

        Nodes past ``n_fixed`` (bridge nodes) that no kept pair touches are dropped and the ids renumbered.
        """
        from ..tubes import TubeTable

        pairs = np.concatenate([b.pairs for b in self.batches]).reshape(-1, 2)
        used = np.bincount(pairs.ravel(), minlength=len(Q)) > 0
        keep = used | (np.arange(len(Q)) < n_fixed)
        pairs = (np.cumsum(keep) - 1)[pairs]
        counts = np.concatenate([b.counts for b in self.batches])
        offsets = np.zeros(len(counts) + 1, np.int64)
        np.cumsum(counts, out=offsets[1:])
        samples = np.concatenate([b.samples for b in self.batches]).reshape(-1, Q.shape[1])
        halves = [b.forward for b in self.batches] + [b.backward for b in self.batches]
        tubes = TubeTable({k: np.concatenate([h[k] for h in halves]) for k in halves[0]})
        return Q[keep], pairs.astype(np.int64), samples, offsets, tubes


class Roadmap:
    """Compiled roadmap: ``nodes`` (N, 7), directed ``edges`` (E, 2), ``weights`` (E,), ``tubes[e]``."""

    def __init__(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]):
        from ..tubes import TubeTable

        self.nodes = np.asarray(arrays["nodes"], float)
        self.edges = np.asarray(arrays["edges"], np.int64)
        self.weights = np.asarray(arrays["weights"], float)
        self.pairs = np.asarray(arrays["pairs"], np.int64)
        self.edge_pair = np.asarray(arrays["edge_pair"], np.int64)
        self.sample_q = np.asarray(arrays["sample_q"], float)
        self.sample_offsets = np.asarray(arrays["sample_offsets"], np.int64)
        self.index = SweptIndex.from_arrays(arrays)
        self.tubes = TubeTable({k[5:]: v for k, v in arrays.items() if k.startswith("tube_")})
        self.meta = meta
        self.node_names: dict[str, int] = {str(k): int(v) for k, v in meta["node_names"].items()}
        self.margin_m = float(meta["margin_m"])
        self.resolution_rad = float(meta["edge_resolution_rad"])
        self.objective = str(meta["objective"])
        self.key = str(meta["key"])
        self.stats = meta.get("stats", {})
        self._arrays = arrays
        self._pair_edges = np.full((len(self.pairs), 2), -1, np.int64)
        for e, p in enumerate(self.edge_pair):
            self._pair_edges[p, 0 if self._pair_edges[p, 0] < 0 else 1] = e
        n_p = len(self.pairs)
        # compile lays edges out as [pairs, reversed pairs]: then pair p's edges are p and p + P, already sorted
        self._edges_split = bool(len(self.edges) == 2 * n_p and np.array_equal(
            self._pair_edges, np.stack([np.arange(n_p), np.arange(n_p) + n_p], axis=1)))
        self._robot: Robot | None = None

    # ------------------------------------------------------------------------------------ compile

    @staticmethod
    def cache_key(scene, robot, tube_spec=None) -> str:
        from ..tubes import TubeSpec

        spec = tube_spec or TubeSpec()
        poses = {p.name: scene.pose_q(p.name).tolist() for p in scene.poses}
        rp = scene.roadmap
        return cache.digest({
            "code": [__version__, CODE_REVISION, cache.FORMAT_VERSION, code_digest(), _ompl_version()],
            "robot": robot.model_hash, "static": [obstacle_to_dict(o) for o in scene.static], "poses": poses,
            "roadmap": {k: getattr(rp, k) for k in rp.__dataclass_fields__ if k not in rp.RUNTIME_FIELDS},
            "tubes": spec.to_dict(),
        })

    @classmethod
    def compile(cls, scene, robot, executor: Executor | str | None = None, *, skip_invalid: bool = False,
                progress: bool = False, tube_spec=None) -> "Roadmap":
        from ..collision import CollisionChecker
        from ..tubes import TubeSpec

        spec = tube_spec or TubeSpec()
        rp = scene.roadmap
        stats = CompileStats()
        own_pool = None
        if executor is None:
            executor = own_pool = local_pool()
        elif isinstance(executor, str):
            if executor != "serial":
                raise ValueError(f"executor: expected an executor, None or 'serial', got {executor!r}")
            executor = SerialExecutor()
        t_all = time.perf_counter()
        try:
            t = time.perf_counter()
            base_dir = scene.path.parent if getattr(scene, "path", None) is not None else None
            checker = CollisionChecker(robot, scene.static, (), margin_m=rp.margin_m, base_dir=base_dir)
            recipe = make_recipe(robot, scene.static, rp.margin_m, base_dir, checker.allowed_self_pairs)
            names, pose_rows = [], []
            for p in scene.poses:
                q = np.asarray(scene.pose_q(p.name), float)
                contacts = checker.contacts(q)
                if contacts:
                    if not skip_invalid:
                        c0 = contacts[0]
                        raise CompileError(f"{scene.path or scene.name}: pose {p.name!r} is in collision "
                                           f"({c0.a} vs {c0.b}, {c0.distance_m:.3f} m < margin); "
                                           "move it or compile with --skip-invalid")
                    stats.skipped_poses.append(p.name)
                    continue
                names.append(p.name)
                pose_rows.append(q)
            poses_q = np.array(pose_rows, float).reshape(-1, 7)
            sampled, _ = sample_nodes(robot, checker.is_valid, poses_q, rp, rp.samples, rp.seed)
            Q = np.vstack([poses_q, sampled])
            stats.pregrasp = len(poses_q)
            stats.seconds["sampling"] = time.perf_counter() - t

            pipe = _PairPipeline(recipe, executor, robot.limits, spec, rp, progress)
            pipe.link(Q, knn_pairs(Q, rp.neighbors))
            first = pipe.batches[0]
            stats.pairs_considered, stats.pairs_valid = first.considered, first.checked
            stats.tubes_invalid = first.tubes_invalid
            stats.seconds["edge_checks"], stats.seconds["tubes"] = first.check_s, first.tube_s

            t = time.perf_counter()
            stats.bridge_budget_s, stats.bridge_planner = rp.bridge_budget_s, rp.planner
            if rp.bridge_budget_s > 0 and len(names) > 1:
                bridged = bridge_components(Q, first.pairs, range(len(names)), checker, robot.limits,
                                            BridgeParams.of(rp), pipe.link)
                Q = np.vstack([Q, bridged.nodes])
                stats.bridges, stats.bridge_attempts = bridged.bridges, bridged.attempts
                stats.bridge_ompl_s = bridged.ompl_s
            n_fixed = len(poses_q) + len(sampled)
            Q, pairs, samples, offsets, tubes = pipe.assemble(Q, n_fixed)
            stats.bridge_nodes = len(Q) - n_fixed
            stats.bridge_edges = 2 * (len(pairs) - len(first.pairs))
            stats.bridge_pairs_refused = sum(b.considered - len(b.pairs) for b in pipe.batches[1:])
            stats.seconds["bridging"] = time.perf_counter() - t
            stats.nodes = len(Q)
            directed = np.vstack([pairs, pairs[:, ::-1]]) if len(pairs) else np.zeros((0, 2), np.int64)
            edge_pair = np.concatenate([np.arange(len(pairs)), np.arange(len(pairs))])
            weights = tubes.weights(rp.objective)
            tube_cols = tubes.to_arrays()
            stats.edges = len(directed)

            t = time.perf_counter()
            # the kernel's compiled FK places every check configuration's capsules in ~1 us each: here, not in
            # workers, whose pickling of the (S, G, 9) result would cost more than the work
            table = GeomTable.of(robot)
            caps = geom_capsules(robot, samples) if len(samples) else np.zeros((0, len(table.names), 9))
            # the index covers what coal tests: never below its MIN_SECURITY_MARGIN_M floor, as blocked_pairs queries
            index = SweptIndex.build(caps, offsets, table, max(rp.margin_m, MIN_SECURITY_MARGIN_M))
            stats.check_configs = len(samples)
            stats.index_entries = len(index.voxel_segs)
            stats.seconds["index"] = time.perf_counter() - t
        finally:
            if own_pool is not None:
                own_pool.shutdown()
        apart = _unconnected(len(Q), directed, names)
        stats.unconnected_poses = [a for a, _ in apart]
        stats.unconnected_to = [[a, b] for a, b in apart]
        stats.seconds["total"] = time.perf_counter() - t_all
        arrays = {"nodes": Q, "edges": directed, "weights": weights, "pairs": pairs, "edge_pair": edge_pair,
                  "sample_q": samples, "sample_offsets": offsets, **index.arrays(),
                  **{f"tube_{k}": v for k, v in tube_cols.items()}}
        meta = {"key": cls.cache_key(scene, robot, spec), "scene": scene.name, "node_names": {n: i for i, n in enumerate(names)},
                "margin_m": rp.margin_m, "edge_resolution_rad": rp.edge_resolution_rad, "objective": rp.objective,
                "stats": stats.to_dict(), "allowed_self_pairs": checker.allowed_self_pairs, "tube_spec": spec.to_dict(),
                "robot": {"mjcf_xml": robot.mjcf_xml, "limits": robot.limits.as_dict()}}
        return cls(arrays, meta)

    # ------------------------------------------------------------------------------------ persistence

    def save(self, stem: Path) -> None:
        cache.save(Path(stem), self.key, self._arrays, self.meta)

    @classmethod
    def load(cls, stem: Path, key: str | None = None) -> "Roadmap":
        """Load a cache; with ``key``, raise CompileError when it is stale or corrupt."""
        stem = Path(stem)
        if key is None:
            import json

            try:
                key = json.loads(_p(stem, ".json").read_text()).get("key", "")
            except (OSError, ValueError) as err:
                raise CompileError(f"{_p(stem, '.json')}: unreadable roadmap cache ({type(err).__name__})") from None
        loaded = cache.load(stem, key)
        if loaded[0] is None:
            raise CompileError(f"{_p(stem, '.npz')}: roadmap cache is {loaded[1]}")
        arrays, meta = loaded
        try:
            return cls(arrays, meta)
        except (KeyError, ValueError, TypeError) as err:
            raise CompileError(f"{_p(stem, '.npz')}: roadmap cache is corrupt ({type(err).__name__}: {err})") from None

    @classmethod
    def load_or_compile(cls, scene, robot, *, cache_dir: Path | None = None, executor=None, force: bool = False,
                        skip_invalid: bool = False, progress: bool = False, tube_spec=None) -> tuple["Roadmap", str]:
        """(roadmap, how) where how is 'loaded' or 'compiled (<reason>)'; the cache is rewritten after compiling."""
        stem = cache_stem(scene, cache_dir)
        key = cls.cache_key(scene, robot, tube_spec)
        reason = "forced"
        if not force:
            loaded = cache.load(stem, key)
            if loaded[0] is not None:
                arrays, meta = loaded
                try:
                    return cls(arrays, meta), "loaded"
                except (KeyError, ValueError, TypeError):
                    reason = "corrupt"
            else:
                reason = loaded[1]
        rm = cls.compile(scene, robot, executor, skip_invalid=skip_invalid, progress=progress, tube_spec=tube_spec)
        rm.save(stem)
        return rm, f"compiled ({reason})"

    # ------------------------------------------------------------------------------------ queries

    def pair_samples(self, p: int) -> np.ndarray:
        return self.sample_q[self.sample_offsets[p]:self.sample_offsets[p + 1]]

    def blocked_pairs(self, box, robot=None, margin_m: float | None = None) -> np.ndarray:
        """Undirected pair ids (ascending) whose checked motion comes within the margin of ``box``.

        Equal to coal on every check configuration; the index decides almost all of them, coal only the few
        it leaves undecided (robot: rebuilt from the cache when omitted and needed).
        """
        margin = self.margin_m if margin_m is None else float(margin_m)
        if not (0.0 <= margin <= self.index.margin_m):
            raise ValueError(f"margin_m: {margin} must be >= 0 and at most the index's margin {self.index.margin_m}")
        # coal never tests below MIN_SECURITY_MARGIN_M (see collision.checker); the index covers margin + BAND_M
        res = self.index.query(box.position, box.wxyz, box.size, max(margin, MIN_SECURITY_MARGIN_M))
        if res.fixed == HIT:
            return res.blocked
        if res.fixed == UNDECIDED or len(res.undecided):
            from ..collision import ObstacleProbe

            robot = robot or self.robot()
            if res.fixed == UNDECIDED and fixed_geoms_collide(robot, self.index.fixed_ids, box, margin):
                return np.arange(len(self.pairs), dtype=np.int64)
            if len(res.undecided):
                und = res.undecided
                hit = ObstacleProbe(robot, box, margin).collides(self.sample_q[und])
                if hit.any():
                    extra = np.searchsorted(self.sample_offsets, und[hit], side="right") - 1
                    return np.union1d(res.blocked, extra)
        return res.blocked

    def blocked_by(self, box, robot=None, margin_m: float | None = None) -> np.ndarray:
        """Directed edge ids (ascending) blocked by ``box``: cheap enough to call on every obstacle move."""
        pairs = self.blocked_pairs(box, robot, margin_m)
        if self._edges_split:
            return np.concatenate((pairs, pairs + len(self.pairs)))
        pe = self._pair_edges[pairs].ravel()
        return np.sort(pe[pe >= 0])

    def robot(self):
        """The robot the roadmap was compiled for, rebuilt from the MJCF text stored in the cache."""
        if self._robot is None:
            from ..robot import Robot
            from ..robot.limits import Limits

            rec = self.meta.get("robot")
            if not rec:
                raise CompileError("this roadmap has no robot attached: pass robot= or call attach_robot(robot)")
            self._robot = Robot(rec["mjcf_xml"], Limits(**rec["limits"]))
        return self._robot

    def attach_robot(self, robot) -> "Roadmap":
        self._robot = robot
        return self


def cache_stem(scene, cache_dir: Path | None = None) -> Path:
    """Where a scene's roadmap cache lives: ``<scene folder>/.cache/<scene stem>.roadmap.{npz,json}``."""
    if cache_dir is None:
        cache_dir = (scene.path.parent if getattr(scene, "path", None) else Path.cwd()) / ".cache"
    stem = scene.path.stem if getattr(scene, "path", None) else scene.name
    return Path(cache_dir) / f"{stem}.roadmap"


def _unconnected(n: int, edges: np.ndarray, names: list[str]) -> list[tuple[str, str]]:
    """(pose, pose of the main component) for each pre-grasp pose (ids 0..len(names)-1) outside the strongly
    connected component of the directed ``edges`` that holds most poses: no path one way or the other."""
    if not names:
        return []
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    g = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=True, connection="strong")
    pose_labels = labels[: len(names)]
    main = np.bincount(pose_labels).argmax()
    rep = names[int(np.flatnonzero(pose_labels == main)[0])]
    return [(nm, rep) for nm, lab in zip(names, pose_labels) if lab != main]
