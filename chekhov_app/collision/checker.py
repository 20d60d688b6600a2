"""Collision checking with coal through a pinocchio GeometryModel.

Pairs checked: every arm geom against every static obstacle and the floor, every arm geom and the fixed base
against every movable box, and arm self-collision between links that are not adjacent and not always touching
(the allowed-collision matrix is computed once by sampling, as MoveIt's setup assistant does).

A configuration is valid when every robot-environment distance is at least ``margin_m`` and every self pair at
least ``self_margin_m``. ``is_valid``, ``is_valid_batch`` and ``all_valid`` go through the numba kernel
(``kernel.CollisionKernel``: forward kinematics and every pair in one loop, well under a microsecond per
configuration); the few configurations it leaves UNDECIDED (a distance within ``kernel.BAND_M`` of its margin, or
bounds that do not decide) are confirmed by coal with the margin inside its collision request, so every answer is
coal's. ``clearance`` and ``contacts`` are coal distance queries (not hot).

GJK warm start: pinocchio enables ``enable_cached_gjk_guess`` on every request, and after a far query a deep
overlap can come back collision-free (see docs/collision.md). Every (re)built GeometryData goes through
``_disable_warm_start``. A second miss needs no warm start: with a security margin of exactly 0, a box that
contains a capsule's core segment comes back free; requests therefore never go below ``MIN_SECURITY_MARGIN_M``.
``tests/collision/test_checker.py`` pins both regressions.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence, cast

import warnings

import coal
import numpy as np
import pinocchio as pin

from .kernel import INVALID, UNDECIDED, VALID, CollisionKernel, obstacle_row

if TYPE_CHECKING:
    from ..scene import Box, Obstacle, Scene

BASE_LINK = 0
DEFAULT_MARGIN_M = 0.02
MIN_SECURITY_MARGIN_M = 1e-5
"""coal's early-stopped GJK reports a box that swallows a capsule's core segment as free when the security
margin is exactly 0 (distance_upper_bound = 1e-6); any positive margin fixes it (docs/collision.md)."""
_SELF_SAMPLES = 2000
_ALWAYS_FRACTION = 0.95


def _se3(position, wxyz) -> pin.SE3:
    w, x, y, z = (float(v) for v in wxyz)
    quat = pin.Quaternion(w, x, y, z)
    quat.normalize()
    return pin.SE3(quat.matrix(), np.asarray(position, dtype=float))


def coal_shape(obstacle, base_dir: Path | None = None):
    """coal geometry of a scene obstacle; meshes become their convex hull (what MuJoCo collides)."""
    kind = obstacle.type
    if kind == "box":
        return coal.Box(*map(float, obstacle.size))
    if kind == "sphere":
        return coal.Sphere(float(obstacle.radius))
    if kind == "cylinder":
        return coal.Cylinder(float(obstacle.radius), float(obstacle.length))
    if kind == "mesh":
        from ..scene.mesh import read_mesh

        hull = read_mesh(base_dir or Path("."), obstacle).convex_hull
        verts = coal.StdVec_Vec3s()
        for v in np.asarray(hull.vertices, dtype=float):
            verts.append(v)
        tris = coal.StdVec_Triangle()
        for f in np.asarray(hull.faces, dtype=int):
            tris.append(coal.Triangle(int(f[0]), int(f[1]), int(f[2])))
        return coal.Convex(verts, tris)
    raise ValueError(f"obstacle {obstacle.name!r}: unknown type {kind!r}")


def _disable_warm_start(gd: pin.GeometryData) -> None:
    with warnings.catch_warnings():  # the flag is deprecated but still the switch pinocchio 4.1 reads
        warnings.simplefilter("ignore", DeprecationWarning)
        for req in list(gd.collisionRequests) + list(gd.distanceRequests):
            req.enable_cached_gjk_guess = False
            req.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess


@dataclass(frozen=True)
class Contact:
    """A pair closer than its margin: names of both geoms and their distance [m] (negative = penetration)."""

    a: str
    b: str
    distance_m: float


class CollisionChecker:
    """Validity and clearance of WAM configurations against a scene; movable boxes can be added and moved.

    Not thread-safe: one checker per thread (each owns its pinocchio Data and GeometryData).
    """

    def __init__(self, robot, static: Iterable[Obstacle] | Scene = (), movable: Iterable[Box] = (), *,
                 margin_m: float | None = None,
                 self_margin_m: float = 0.0, base_dir: Path | None = None, floor: bool = True,
                 self_collision: bool = True, allowed_self_pairs: Sequence[tuple[str, str]] | None = None):
        if hasattr(static, "roadmap") and hasattr(static, "static"):  # a Scene (as ``robot.checker(scene)`` passes)
            scene = cast("Scene", static)
            static, movable = scene.static, tuple(movable) or scene.movable
            margin_m = scene.roadmap.margin_m if margin_m is None else margin_m
            scene_path: Path | None = getattr(scene, "path", None)
            if base_dir is None and scene_path is not None:
                base_dir = scene_path.parent
        margin_m = DEFAULT_MARGIN_M if margin_m is None else margin_m
        if not (np.isfinite(margin_m) and margin_m >= 0):
            raise ValueError(f"margin_m: must be a finite value >= 0 (got {margin_m!r})")
        if not (np.isfinite(self_margin_m) and self_margin_m >= 0):
            raise ValueError(f"self_margin_m: must be a finite value >= 0 (got {self_margin_m!r})")
        self.robot = robot
        self.margin_m = float(margin_m)
        self.self_margin_m = float(self_margin_m)
        self._model = robot.model
        self._data = self._model.createData()
        arm = robot.geometry_model()
        self._arm_names: list[str] = [g.name for g in arm.geometryObjects]
        self._arm_link: dict[str, int] = {g.name: self._link_of(g) for g in arm.geometryObjects}
        self._static_objs: list[pin.GeometryObject] = []
        if floor:
            self._static_objs.append(pin.GeometryObject("floor", 0, pin.SE3.Identity(), coal.Halfspace(np.array([0.0, 0, 1]), 0.0)))
        for ob in static:
            self._static_objs.append(pin.GeometryObject(f"obstacle_{ob.name}", 0, _se3(ob.position, ob.wxyz), coal_shape(ob, base_dir)))
        self._arm = arm
        self._movable: dict[str, Box] = {}
        self._self_enabled = self_collision
        self._allowed = None if allowed_self_pairs is None else {frozenset(p) for p in allowed_self_pairs}
        self._kernel = CollisionKernel(robot, margin_m=self.margin_m, self_margin_m=self.self_margin_m,
                                       min_margin_m=MIN_SECURITY_MARGIN_M)
        self._static_rows = [obstacle_row(o.geometry, o.placement.rotation, o.placement.translation, False)
                             for o in self._static_objs]
        self._rebuild()
        for box in movable:
            self._movable[box.name] = box
        if self._movable:
            self._rebuild()
        if self._self_enabled and self._allowed is None:
            self._allowed = self._sample_always_colliding()
            self._rebuild()
        index = {name: i for i, name in enumerate(self._arm_names)}
        self._kernel.set_self_pairs([(index[a], index[b]) for a, b in self.self_pairs])

    # ----------------------------------------------------------------------------------- building

    @classmethod
    def from_scene(cls, robot, scene, **kw) -> "CollisionChecker":
        """Checker for the scene's static obstacles and movable boxes with its roadmap margin."""
        return cls(robot, scene, **kw)

    def _link_of(self, geom: pin.GeometryObject) -> int:
        return int(geom.parentJoint)  # joints 1..7 are the DH joints; 0 is the fixed base

    def _is_robot(self, name: str) -> bool:
        return name in self._arm_link

    def _rebuild(self) -> None:
        gm = pin.GeometryModel()
        for g in self._arm.geometryObjects:
            gm.addGeometryObject(g.copy())
        env_ids = [gm.addGeometryObject(o) for o in self._static_objs]
        mov_ids: dict[str, int] = {}
        for name, box in self._movable.items():
            mov_ids[name] = gm.addGeometryObject(pin.GeometryObject(f"obstacle_{name}", 0, _se3(box.position, box.wxyz), coal.Box(*map(float, box.size))))
        n_arm = len(self._arm_names)
        self._pair_kind: list[str] = []
        self._pair_names: list[tuple[str, str]] = []

        def add(i: int, j: int, kind: str) -> None:
            gm.addCollisionPair(pin.CollisionPair(i, j))
            self._pair_kind.append(kind)
            self._pair_names.append((gm.geometryObjects[i].name, gm.geometryObjects[j].name))

        for i in range(n_arm):
            li = self._arm_link[self._arm_names[i]]
            if li != BASE_LINK:
                for j in env_ids:
                    add(i, j, "env")
            for j in mov_ids.values():
                add(i, j, "env")
        if self._self_enabled:
            for i in range(n_arm):
                for j in range(i + 1, n_arm):
                    a, b = self._arm_names[i], self._arm_names[j]
                    if abs(self._arm_link[a] - self._arm_link[b]) <= 1:
                        continue
                    if self._allowed is not None and frozenset((a, b)) in self._allowed:
                        continue
                    add(i, j, "self")
        self._gm = gm
        self._mov_ids = mov_ids
        self._gd = pin.GeometryData(gm)
        _disable_warm_start(self._gd)
        kinds = np.array([k == "self" for k in self._pair_kind], dtype=bool)
        self._is_self_pair = kinds
        for k, req in enumerate(self._gd.collisionRequests):
            req.security_margin = max(MIN_SECURITY_MARGIN_M, self.self_margin_m if kinds[k] else self.margin_m)
        self._env_pairs = np.flatnonzero(~kinds)
        self._sync_kernel()

    def _sync_kernel(self) -> None:
        """Kernel obstacle table = static rows, then the movable boxes in insertion order (slots by name)."""
        rows = list(self._static_rows)
        self._mov_slot: dict[str, int] = {}
        for name, gid in self._mov_ids.items():
            obj = self._gm.geometryObjects[gid]
            self._mov_slot[name] = len(rows)
            rows.append(obstacle_row(obj.geometry, obj.placement.rotation, obj.placement.translation, True))
        self._kernel.set_obstacles(rows)

    def _sample_always_colliding(self) -> set[frozenset[str]]:
        """Self pairs in contact in >= 95 % of random configurations are structural, not motion, contacts."""
        rng = np.random.default_rng(12345)
        lim = self.robot.limits
        counts = np.zeros(len(self._pair_kind))
        for _ in range(_SELF_SAMPLES):
            q = rng.uniform(lim.position_lower, lim.position_upper)
            pin.computeCollisions(self._model, self._data, self._gm, self._gd, q, False)
            for k, res in enumerate(self._gd.collisionResults):
                if self._is_self_pair[k] and res.isCollision():
                    counts[k] += 1
        return {frozenset(self._pair_names[k]) for k in np.flatnonzero(self._is_self_pair & (counts >= _ALWAYS_FRACTION * _SELF_SAMPLES))}

    # ----------------------------------------------------------------------------------- obstacles

    @property
    def movable(self) -> Mapping[str, Box]:
        return dict(self._movable)

    @property
    def allowed_self_pairs(self) -> list[tuple[str, str]]:
        return sorted(cast("tuple[str, str]", tuple(sorted(p))) for p in (self._allowed or ()))  # pairs of 2 names

    def add_obstacle(self, box) -> None:
        if box.name in self._movable:
            raise ValueError(f"obstacle {box.name!r} already exists")
        self._movable[box.name] = box
        self._rebuild()

    def move_obstacle(self, name: str, position, wxyz=(1.0, 0.0, 0.0, 0.0)) -> None:
        if name not in self._movable:
            raise KeyError(f"no movable obstacle named {name!r}")
        box = self._movable[name]
        self._movable[name] = type(box)(box.name, box.size, tuple(position), tuple(wxyz))
        M = _se3(position, wxyz)
        self._gm.geometryObjects[self._mov_ids[name]].placement = M
        self._kernel.place(self._mov_slot[name], M.rotation, M.translation)  # O(1): no rebuild

    def remove_obstacle(self, name: str) -> None:
        if name not in self._movable:
            raise KeyError(f"no movable obstacle named {name!r}")
        del self._movable[name]
        self._rebuild()

    # ----------------------------------------------------------------------------------- queries

    def _q(self, q, name: str = "q") -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self._model.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{name}: expected {self._model.nq} finite joint angles, got shape {q.shape}")
        return q

    @property
    def kernel(self) -> CollisionKernel:
        """The numba kernel behind ``is_valid`` (its states before coal confirms the UNDECIDED ones)."""
        return self._kernel

    def _Q(self, Q) -> np.ndarray:
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        if Q.ndim != 2 or Q.shape[1] != self._model.nq:
            raise ValueError(f"Q: expected shape (N, {self._model.nq}), got {Q.shape}")
        return Q if Q.flags.writeable else Q.copy()  # the kernel's compiled signatures take writeable arrays

    def _coal_valid(self, q: np.ndarray) -> bool:
        return not pin.computeCollisions(self._model, self._data, self._gm, self._gd, q, True)

    def _coal_valid_batch(self, Q) -> np.ndarray:
        """The coal-only path (what ``is_valid_batch`` was before the kernel): the reference for benchmarks."""
        return np.array([self._coal_valid(q) for q in self._Q(Q)], dtype=bool)

    def is_valid(self, q) -> bool:
        """True when no pair is closer than its margin (``margin_m`` to the scene, ``self_margin_m`` to itself)."""
        q = np.asarray(q, dtype=np.float64)
        try:
            st = self._kernel.state(q)
        except ValueError:
            raise ValueError(f"q: expected {self._model.nq} finite joint angles, got shape {q.shape}") from None
        return self._coal_valid(q) if st == UNDECIDED else st == VALID

    def is_valid_batch(self, Q) -> np.ndarray:
        Q = self._Q(Q)
        states = self._kernel.classify(Q)
        out = states == VALID
        for i in np.flatnonzero(states == UNDECIDED):
            out[i] = self._coal_valid(Q[i])
        return out

    def all_valid(self, Q) -> bool:
        """``is_valid_batch(Q).all()`` with early exit: the motion check of a straight segment's samples.

        The kernel stops at the first INVALID row; only then are the UNDECIDED rows before it confirmed by coal.
        """
        Q = self._Q(Q)
        first, undecided = self._kernel.scan(Q)
        if first >= 0:
            return False
        return all(self._coal_valid(Q[i]) for i in undecided)

    def segment_valid(self, qa, qb, resolution_rad: float) -> tuple[bool, int]:
        """(``all_valid`` of the straight motion qa -> qb at ``resolution_rad``, its number of check configurations):
        the configurations of ``roadmap.edges.segment_samples``, tested far end first. OMPL's motion check, with no
        numpy work per segment (that work cost several times the check)."""
        qa, qb = self._q(qa, "qa"), self._q(qb, "qb")
        if not (resolution_rad > 0.0):
            raise ValueError(f"resolution_rad: expected a positive step, got {resolution_rad!r}")
        Q = self._kernel.segment_rows(qa, qb, resolution_rad)
        first, undecided = self._kernel.scan(Q)
        return first < 0 and all(self._coal_valid(Q[i]) for i in undecided), len(Q)

    def contacts(self, q) -> list[Contact]:
        """Every pair closer than its margin, with the distance coal reports."""
        pin.computeCollisions(self._model, self._data, self._gm, self._gd, self._q(q), False)
        out = []
        for k, res in enumerate(self._gd.collisionResults):
            if res.isCollision():
                out.append(Contact(*self._pair_names[k], float(res.distance_lower_bound)))
        return out

    def clearance(self, q) -> float:
        """Smallest robot-environment distance [m]; negative when penetrating; inf with no environment."""
        if len(self._env_pairs) == 0:
            return float("inf")
        pin.computeDistances(self._model, self._data, self._gm, self._gd, self._q(q))
        res = self._gd.distanceResults
        return float(min(res[int(k)].min_distance for k in self._env_pairs))

    def clearance_batch(self, Q) -> np.ndarray:
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self._model.nq:
            raise ValueError(f"Q: expected shape (N, {self._model.nq}), got {Q.shape}")
        return np.array([self.clearance(q) for q in Q])

    @property
    def self_pairs(self) -> list[tuple[str, str]]:
        """Geom name pairs tested for self-collision (non-adjacent links, not always touching)."""
        return [self._pair_names[k] for k in np.flatnonzero(self._is_self_pair)]

    def self_clearance(self, q) -> float:
        """Smallest distance [m] between self-collision pairs; inf when self-collision is off."""
        idx = np.flatnonzero(self._is_self_pair)
        if len(idx) == 0:
            return float("inf")
        pin.computeDistances(self._model, self._data, self._gm, self._gd, self._q(q))
        return float(min(self._gd.distanceResults[int(k)].min_distance for k in idx))

    def self_collision_free(self, q) -> bool:
        pin.computeCollisions(self._model, self._data, self._gm, self._gd, self._q(q), False)
        return not any(self._gd.collisionResults[int(k)].isCollision() for k in np.flatnonzero(self._is_self_pair))


class ObstacleProbe:
    """Does the robot come within ``margin_m`` of one box at each of many configurations?

    Confirms swept-volume index candidates: only the arm-vs-this-box pairs (base geoms included) are tested, by
    the kernel first and coal for the configurations it leaves undecided.
    """

    def __init__(self, robot, box, margin_m: float):
        self._model = robot.model
        self._data = self._model.createData()
        gm = robot.geometry_model()
        n_arm = len(gm.geometryObjects)
        ib = gm.addGeometryObject(pin.GeometryObject("probe", 0, _se3(box.position, box.wxyz), coal.Box(*map(float, box.size))))
        for i in range(n_arm):
            gm.addCollisionPair(pin.CollisionPair(i, ib))
        self._gm = gm
        self._gd = pin.GeometryData(gm)
        _disable_warm_start(self._gd)
        for req in self._gd.collisionRequests:
            req.security_margin = max(MIN_SECURITY_MARGIN_M, float(margin_m))
        self._kernel = CollisionKernel(robot, margin_m=float(margin_m), self_margin_m=0.0,
                                       min_margin_m=MIN_SECURITY_MARGIN_M)
        obj = gm.geometryObjects[ib]
        self._kernel.set_obstacles([obstacle_row(obj.geometry, obj.placement.rotation, obj.placement.translation,
                                                 True)])

    def collides(self, Q) -> np.ndarray:
        Q = np.ascontiguousarray(Q, dtype=np.float64).reshape(-1, self._model.nq)
        states = self._kernel.classify(Q)
        out = states == INVALID
        for i in np.flatnonzero(states == UNDECIDED):
            out[i] = pin.computeCollisions(self._model, self._data, self._gm, self._gd, Q[i], True)
        return out


class BoxProbe:
    """``ObstacleProbe(robot, box, margin).collides(Q)`` for any box, with one kernel kept across boxes.

    An ObstacleProbe costs ~5 ms to build (a pinocchio GeometryModel and GeometryData of its own); the planner
    asks one question per obstacle event and per new edge, each time about another box. Here a box is one row
    written into the kept kernel, and only the configurations the kernel leaves undecided build a coal probe.
    """

    def __init__(self, robot, margin_m: float):
        self._robot, self._margin_m = robot, float(margin_m)
        self._kernel = CollisionKernel(robot, margin_m=self._margin_m, self_margin_m=0.0,
                                       min_margin_m=MIN_SECURITY_MARGIN_M)

    def collides(self, box, Q) -> np.ndarray:
        Q = np.ascontiguousarray(Q, dtype=np.float64).reshape(-1, self._robot.model.nq)
        M = _se3(box.position, box.wxyz)
        self._kernel.set_obstacles([obstacle_row(coal.Box(*map(float, box.size)), M.rotation, M.translation, True)])
        states = self._kernel.classify(Q)
        out = states == INVALID
        und = np.flatnonzero(states == UNDECIDED)
        if und.size:
            out[und] = ObstacleProbe(self._robot, box, self._margin_m).collides(Q[und])
        return out
