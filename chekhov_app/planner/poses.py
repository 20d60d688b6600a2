"""PoseAuthoring: named pre-grasp poses added to, renamed in and removed from the live roadmap, and the scene
saved with them — the workbench's authoring side, without a recompile."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PlanningError
from .live import LiveRoadmap
from .world import World


@dataclass(frozen=True)
class PoseReport:
    """A pre-grasp pose inserted into the live graph without a recompile."""

    name: str
    node: int
    edges: np.ndarray
    neighbours: tuple[int, ...]
    seconds: float


class PoseAuthoring:
    """The scene's poses over ``live``: the authoring half of the scene (the World holds the obstacles)."""

    def __init__(self, live: LiveRoadmap, world: World, scene):
        self._live = live
        self._world = world
        self.base_scene = scene
        self.poses: dict[str, Any] = {p.name: p for p in scene.poses}

    def scene(self):
        """The current scene: authored poses and the movable obstacles where they are now."""
        with self._live.lock:
            return replace(self.base_scene, poses=tuple(self.poses.values()),
                           movable=tuple(self._world.obstacles.values()), solved=self._solved())

    def _solved(self):
        live = self._live
        solved = dict(self.base_scene.solved)
        for name, p in self.poses.items():
            if p.q is None and name in live.names:
                solved[(p, self.base_scene.robot)] = tuple(live.nodes[live.names[name]])
        return solved

    def ik(self, position, wxyz=None, seed_q=None):
        """IK (``robot.ik.IKResult``) for the tool at a world position (and orientation), rejecting collisions
        with the margin; without ``wxyz`` the tool keeps the orientation it has at ``seed_q`` (default: the home
        pose)."""
        live = self._live
        seed = live.home_q if seed_q is None else np.asarray(seed_q, float)
        T = np.eye(4)
        T[:3, 3] = np.asarray(position, float).reshape(3)
        if wxyz is not None:
            import pinocchio as pin

            w, x, y, z = (float(v) for v in wxyz)
            T[:3, :3] = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
        else:
            T[:3, :3] = live.robot.fk(seed)[:3, :3]
        with live.lock:
            return live.robot.ik(T, seed, check=self._world.synced().is_valid, restarts=5)

    def add_pose(self, name: str, q, *, same_rad: float = 1e-3) -> PoseReport:
        """Insert a named pre-grasp pose as a node with checked edges and tubes to its nearest nodes.

        A ``q`` within ``same_rad`` (every joint) of a live node is refused (PlanningError "duplicate", naming the
        pose there): that node already is the pose, and a tube needs two distinct configurations.
        """
        from ..scene import Pose

        if isinstance(same_rad, bool) or not isinstance(same_rad, (int, float)) or not 0.0 <= same_rad < 1.0:
            raise PlanningError(f"same_rad: expected a tolerance in [0, 1) rad, got {same_rad!r}", reason="bad_input")
        live, world = self._live, self._world
        with live.lock:
            t0 = time.perf_counter()
            pose = Pose(name=name, q=tuple(float(v) for v in np.asarray(q, float).reshape(-1)))
            if name in live.names or name in self.poses:
                raise ValueError(f"name: a pose named {name!r} already exists")
            qv = np.asarray(pose.q, float)
            if not world.static.is_valid(qv):
                raise PlanningError(f"{name}: the pose is in collision with the static scene", reason="collision")
            k = live.scene.roadmap.neighbors
            d = live.distances(qv)
            same = live.distances(qv, "max")
            if same.size and same.min() <= same_rad:
                i = int(np.argmin(same))
                there = next((f"pose {n!r}" for n, v in live.names.items() if v == i), f"roadmap node {i}")
                raise PlanningError(f"{name}: {there} is already at this configuration", reason="duplicate")
            outs, ins, samples, tubes = [], [], [], []
            neigh: list[int] = []
            for v in np.argsort(d)[: 2 * k]:
                if len(neigh) >= k or not np.isfinite(d[v]):
                    break
                S = live.samples(qv, live.nodes[v])
                if not world.static.is_valid_batch(S).all():
                    continue
                t_out, t_in = live.build_tube(qv, live.nodes[v]), live.build_tube(live.nodes[v], qv)
                blockers = world.blockers(S)
                outs.append((int(v), t_out.weight(live.objective), blockers))
                ins.append((int(v), t_in.weight(live.objective), blockers))
                samples.append(S)
                tubes.append((t_out, t_in))
                neigh.append(int(v))
            if not neigh:
                raise PlanningError(f"{name}: no collision-free edge joins the pose to the roadmap", reason="disconnected")
            v, ids = live.add_vertex(qv, outs, ins)
            n_out = len(outs)
            for i, e in enumerate(ids):
                j = i if i < n_out else i - n_out
                live.extra.add(int(e), samples[j], tubes[j][0 if i < n_out else 1])
            world.note_new_edges(ids, lambda e: live.extra.samples[e])
            live.names[name] = v
            self.poses[name] = pose
            return PoseReport(name, v, ids, tuple(neigh), time.perf_counter() - t0)

    def remove_pose(self, name: str) -> None:
        live = self._live
        with live.lock:
            if name not in self.poses:
                raise ValueError(f"name: no pose named {name!r}")
            self.scene().without_pose(name)  # raises SceneError while a task or scenario still uses it
            v = live.names.pop(name, None)
            del self.poses[name]
            if v is not None:
                live.graph.remove_vertex(v)
                self._world.forget_node(v)

    def rename_pose(self, old: str, new: str) -> None:
        live = self._live
        with live.lock:
            if old not in self.poses:
                raise ValueError(f"name: no pose named {old!r}")
            if new in self.poses:
                raise ValueError(f"name: a pose named {new!r} already exists")
            scene = self.scene().rename_pose(old, new)
            self.poses = {p.name: p for p in scene.poses}
            if old in live.names:
                live.names[new] = live.names.pop(old)
            self.base_scene = replace(self.base_scene, tasks=scene.tasks, scenarios=scene.scenarios)

    def save_scene(self, path: str | Path | None = None):
        """Write the current scene atomically (poses, obstacles where they are now); returns the saved Scene.

        A file already at the target keeps its comments and layout: only the lines of what changed are rewritten.
        """
        from ..scene import save_scene

        with self._live.lock:
            target = path or self.base_scene.path
            if target is None:
                raise ValueError("path: the scene has no file yet; pass path=")
            saved = save_scene(self.scene(), target, keep_layout=True)
            self.base_scene = replace(self.base_scene, path=saved.path)
            return saved
