"""The tube-based roadmap: nodes, flow-tube edges and the swept-volume index, compiled once and cached.

Pipeline (``Roadmap.compile``): resolve and check the pre-grasp poses -> sample nodes near the work ->
symmetric kNN pairs -> check every pair's straight motion at ``edge_resolution_rad`` with the margin ->
a flow tube per directed edge -> voxel index of the checked configurations. Per-edge work goes through an
executor (local process pool by default, Dask with ``--dask``); the result does not depend on which.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .. import __version__
from ..collision.checker import MIN_SECURITY_MARGIN_M
from ..errors import CompileError
from . import cache
from .cache import _p
from .edges import edge_sample_table, knn_pairs, select_pairs
from .executor import Executor, SerialExecutor, local_pool, run_all
from .index import HIT, UNDECIDED, GeomTable, SweptIndex, fixed_geoms_collide
from .sampling import sample_nodes
from .worker import capsule_chunk, check_chunk, make_recipe, obstacle_to_dict, world

CODE_REVISION = 1  # bump when compile output changes for the same inputs


def code_digest() -> str:
    """sha256 of the source of every module whose code shapes the compiled roadmap, so edits invalidate caches."""
    import hashlib

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for sub in ("roadmap", "tubes", "collision", "robot"):
        for f in sorted((root / sub).glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()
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
    skipped_poses: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _progress(enabled: bool, total: int, desc: str):
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, unit="chunk")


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
        self._robot = None

    # ------------------------------------------------------------------------------------ compile

    @staticmethod
    def cache_key(scene, robot, tube_spec=None) -> str:
        from ..tubes import TubeSpec

        spec = tube_spec or TubeSpec()
        poses = {p.name: scene.pose_q(p.name).tolist() for p in scene.poses}
        rp = scene.roadmap
        return cache.digest({
            "code": [__version__, CODE_REVISION, cache.FORMAT_VERSION, code_digest()], "robot": robot.model_hash,
            "static": [obstacle_to_dict(o) for o in scene.static], "poses": poses,
            "roadmap": {k: getattr(rp, k) for k in rp.__dataclass_fields__}, "tubes": spec.to_dict(),
        })

    @classmethod
    def compile(cls, scene, robot, executor: Executor | str | None = None, *, skip_invalid: bool = False,
                progress: bool = False, tube_spec=None) -> "Roadmap":
        from ..collision import CollisionChecker
        from ..tubes import TubeSpec, build_tubes

        spec = tube_spec or TubeSpec()
        rp = scene.roadmap
        stats = CompileStats()
        own_pool = None
        if executor is None:
            executor = own_pool = local_pool()
        elif executor == "serial":
            executor = SerialExecutor()
        t_all = time.perf_counter()
        try:
            t = time.perf_counter()
            base_dir = scene.path.parent if getattr(scene, "path", None) is not None else None
            checker = CollisionChecker(robot, scene.static, (), margin_m=rp.margin_m, base_dir=base_dir)
            recipe = make_recipe(robot, scene.static, rp.margin_m, base_dir, checker.allowed_self_pairs)
            names, poses_q = [], []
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
                poses_q.append(q)
            poses_q = np.array(poses_q, float).reshape(-1, 7)
            sampled, _ = sample_nodes(robot, checker.is_valid, poses_q, rp, rp.samples, rp.seed)
            Q = np.vstack([poses_q, sampled])
            stats.nodes, stats.pregrasp = len(Q), len(poses_q)
            stats.seconds["sampling"] = time.perf_counter() - t

            t = time.perf_counter()
            pairs = knn_pairs(Q, rp.neighbors)
            samples, offsets = edge_sample_table(Q, pairs, rp.edge_resolution_rad)
            chunks = [{"recipe": recipe, "Q": samples[s:s + CHUNK_CONFIGS]} for s in range(0, len(samples), CHUNK_CONFIGS)]
            with _progress(progress, len(chunks), "edge checks") as bar:
                ok = np.concatenate(run_all(executor, check_chunk, chunks, bar)) if chunks else np.zeros(0, bool)
            pair_ok = np.logical_and.reduceat(ok, offsets[:-1]) if len(pairs) else np.zeros(0, bool)
            stats.pairs_considered = len(pairs)
            pairs = pairs[pair_ok]
            samples, offsets = select_pairs(samples, offsets, pair_ok)
            stats.pairs_valid = len(pairs)
            stats.seconds["edge_checks"] = time.perf_counter() - t

            t = time.perf_counter()
            directed = np.vstack([pairs, pairs[:, ::-1]]) if len(pairs) else np.zeros((0, 2), np.int64)
            edge_pair = np.concatenate([np.arange(len(pairs)), np.arange(len(pairs))])
            inv_dyn = RecipeInverseDynamics(recipe) if rp.objective == "energy" else None
            tubes = build_tubes(Q, directed, robot.limits, spec, seed=rp.seed, inverse_dynamics=inv_dyn, executor=executor)
            valid = np.asarray(tubes.valid, bool)
            stats.tubes_invalid = int((~valid).sum())
            weights = tubes.weights(rp.objective)
            weights = np.where(valid, weights, np.inf)
            # a pair stays only if both directions have a certified tube
            keep_pair = np.bincount(edge_pair[valid], minlength=len(pairs)) == 2
            new_id = np.cumsum(keep_pair) - 1
            keep_edge = keep_pair[edge_pair]
            directed, edge_pair, weights = directed[keep_edge], new_id[edge_pair[keep_edge]], weights[keep_edge]
            tube_cols = {k: v[keep_edge] for k, v in tubes.to_arrays().items()}
            pairs = pairs[keep_pair]
            stats.edges = len(directed)
            stats.seconds["tubes"] = time.perf_counter() - t

            t = time.perf_counter()
            samples, offsets = select_pairs(samples, offsets, keep_pair)
            chunks = [{"recipe": recipe, "Q": samples[s:s + CHUNK_CONFIGS]} for s in range(0, len(samples), CHUNK_CONFIGS)]
            table = GeomTable.of(robot)
            with _progress(progress, len(chunks), "swept index") as bar:
                caps = np.concatenate(run_all(executor, capsule_chunk, chunks, bar)) if chunks else np.zeros((0, len(table.names), 9))
            index = SweptIndex.build(caps, offsets, table, rp.margin_m)
            stats.check_configs = len(samples)
            stats.index_entries = len(index.voxel_segs)
            stats.seconds["index"] = time.perf_counter() - t
        finally:
            if own_pool is not None:
                own_pool.shutdown()
        stats.unconnected_poses = _unconnected(len(Q), pairs, names)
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
        arrays, meta = cache.load(stem, key)
        if arrays is None:
            raise CompileError(f"{_p(stem, '.npz')}: roadmap cache is {meta}")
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
            arrays, meta = cache.load(stem, key)
            if arrays is not None:
                try:
                    return cls(arrays, meta), "loaded"
                except (KeyError, ValueError, TypeError):
                    reason = "corrupt"
            else:
                reason = meta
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


def _unconnected(n: int, pairs: np.ndarray, names: list[str]) -> list[str]:
    """Pre-grasp poses (ids 0..len(names)-1) outside the component holding most of them."""
    if not names:
        return []
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) else coo_matrix((n, n))
    _, labels = connected_components(g, directed=False)
    pose_labels = labels[: len(names)]
    main = np.bincount(pose_labels).argmax()
    return [nm for nm, lab in zip(names, pose_labels) if lab != main]
