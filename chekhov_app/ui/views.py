"""Scene-graph views: the arm (live and ghosts), obstacles, the roadmap, the plan and its flow tube.

Each view owns its viser handles and turns planner values into property updates; none of them decides
anything. Views that the worker thread updates compute kinematics on their own objects (an MjData per
arm view, a Robot clone for the tool paths), so the frame loop and the worker never share scratch data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import mujoco
import numpy as np

from ..robot.limits import NDOF
from .geometry import body_meshes, obstacle_mesh, unit_sphere

if TYPE_CHECKING:
    from viser import LabelHandle, LineSegmentsHandle, MeshHandle, PointCloudHandle, TransformControlsHandle

RGB = tuple[int, int, int]
FREE_EDGE: RGB = (228, 233, 240)
BLOCKED_EDGE: RGB = (247, 208, 208)  # faint: a box may block thousands of edges, and the plan must stay readable
PLAN_PATH: RGB = (235, 85, 0)
TUBE: RGB = (255, 200, 130)
TUBE_ACTIVE: RGB = (255, 110, 0)
STATIC_OBSTACLE: RGB = (150, 125, 100)
TABLE: RGB = (190, 170, 140)
MOVABLE: RGB = (215, 65, 50)
GHOST_OK: RGB = (60, 200, 90)
GHOST_BAD: RGB = (230, 30, 30)
GHOST_TARGET: RGB = (90, 150, 255)
NODE: RGB = (150, 165, 190)
ARM: RGB = (85, 95, 112)
POSE_NODE: RGB = (20, 120, 60)

#: An arm pose closer than this (max over joints) to the one last sent is not sent again [rad]: ~0.1 mm at the tool,
#: invisible, while a plant holding still jitters by less every control cycle (16 messages a frame to every client).
ARM_SEND_TOL_RAD = 1e-4
#: Displayed flow-tube radius limits [m]: thin enough to see the path inside, thick enough to see at all.
TUBE_RADIUS_RANGE_M = (0.008, 0.08)


def _f32(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


class ArmView:
    """The WAM drawn from its MuJoCo model: one mesh per body, posed from MjData.xpos / xquat."""

    def __init__(self, scene, prefix: str, model: mujoco.MjModel, *, color: RGB | None = None,
                 opacity: float | None = None, visible: bool = True):
        self.model = model
        self.data = mujoco.MjData(model)
        self.prefix = prefix
        self._bodies = body_meshes(model)
        self._handles = []
        for bm in self._bodies:
            h = scene.add_mesh_simple(f"{prefix}/{bm.name}", bm.vertices, bm.faces, color=color or bm.rgb,
                                      opacity=opacity, flat_shading=False, cast_shadow=opacity is None,
                                      receive_shadow=opacity is None, visible=visible)
            self._handles.append(h)
        self._q: np.ndarray | None = None
        self._color = color
        self._visible = visible

    @property
    def body_names(self) -> list[str]:
        return [b.name for b in self._bodies]

    def body_poses(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(positions (B, 3), wxyz (B, 4)) of the drawn bodies at q, from mj_kinematics."""
        self.data.qpos[:NDOF] = np.asarray(q, float)
        mujoco.mj_kinematics(self.model, self.data)
        ids = [b.body_id for b in self._bodies]
        return self.data.xpos[ids].copy(), self.data.xquat[ids].copy()

    def set_q(self, q, *, force: bool = False) -> bool:
        """Pose the arm at q; returns False (and sends nothing) when q is within ARM_SEND_TOL_RAD of the pose
        last sent."""
        q = np.asarray(q, float).reshape(NDOF)
        if not force and self._q is not None and float(np.max(np.abs(q - self._q))) <= ARM_SEND_TOL_RAD:
            return False
        pos, quat = self.body_poses(q)
        for h, p, w in zip(self._handles, pos, quat):
            h.position = p
            h.wxyz = w
        self._q = q.copy()
        return True

    @property
    def q(self) -> np.ndarray | None:
        return None if self._q is None else self._q.copy()

    def set_color(self, color: RGB) -> None:
        if color != self._color:
            for h in self._handles:
                h.color = color
            self._color = color

    def set_visible(self, visible: bool) -> None:
        if visible != self._visible:
            for h in self._handles:
                h.visible = visible
            self._visible = visible


class ObstacleView:
    """Static obstacles (drawn once) and movable boxes, each under its own transform gizmo."""

    def __init__(self, scene, static, base_dir: Path | None, on_drag: Callable[[str, object], object]):
        self._scene = scene
        self._on_drag = on_drag
        self.static_handles = {}
        for ob in static:
            tm = obstacle_mesh(ob, base_dir)
            color = TABLE if ob.name == "table" else STATIC_OBSTACLE
            self.static_handles[ob.name] = scene.add_mesh_simple(
                f"/static/{ob.name}", _f32(tm.vertices), np.asarray(tm.faces, np.uint32), color=color,
                position=ob.position, wxyz=ob.wxyz, flat_shading=True)
        self.gizmos: dict[str, TransformControlsHandle] = {}
        self._meshes: dict[str, MeshHandle] = {}

    @staticmethod
    def gizmo_name(box_name: str) -> str:
        return f"/movable/{box_name}"

    def add(self, box) -> None:
        if box.name in self.gizmos:
            self.remove(box.name)
        scale = float(max(0.18, 1.6 * max(box.size)))
        tc = self._scene.add_transform_controls(self.gizmo_name(box.name), scale=scale, position=box.position,
                                                wxyz=box.wxyz, depth_test=False, line_width=3.0)
        tm = obstacle_mesh(box)
        mesh = self._scene.add_mesh_simple(f"{self.gizmo_name(box.name)}/box", _f32(tm.vertices),
                                           np.asarray(tm.faces, np.uint32), color=MOVABLE, opacity=0.85,
                                           flat_shading=True)
        name = box.name

        async def _update(event) -> None:  # async: runs on viser's event loop, in arrival order
            self._on_drag(name, event)

        tc.on_update(_update)
        self.gizmos[name] = tc
        self._meshes[name] = mesh

    def set_pose(self, box) -> None:
        """Put a gizmo where the planner has the box (after a rejected or scripted move)."""
        tc = self.gizmos.get(box.name)
        if tc is not None:
            tc.position = box.position
            tc.wxyz = box.wxyz

    def remove(self, name: str) -> None:
        mesh = self._meshes.pop(name, None)
        if mesh is not None:
            mesh.remove()
        tc = self.gizmos.pop(name, None)
        if tc is not None:
            tc.remove()


#: Above this many undirected edges the free ones start hidden (they would bury the arm and the plan).
FREE_EDGES_SHOWN_UP_TO = 1000
#: Undirected edges per scene node of the roadmap: an obstacle event resends only the chunks it changed.
EDGE_CHUNK = 256


class RoadmapView:
    """Nodes as points (tool positions), every undirected edge as one segment, in chunks of ``EDGE_CHUNK``
    segments, each chunk its own line-segments node.

    An obstacle event changes only the chunks holding a pair whose state flipped (``apply_delta``, from the
    report's ``blocked`` / ``freed`` edge ids): each such chunk is resent whole (its colours, or its points when
    free or blocked edges are hidden). Whole chunks, not per-edge deltas, because viser keeps only the newest
    message per node and property for a client that has not read the older one yet: a slow client then gets the
    newest state of every chunk instead of a backlog (or a lost delta). Blocked edges are drawn faint, thin and
    light (the plan and its tube stay readable when a box blocks thousands of edges); free ones (``show_free``) and
    blocked ones (``show_blocked``) can be hidden, which collapses their segments to zero length in place, so
    counts and ids stay fixed. With both hidden an event sends nothing; showing either resends every chunk.
    """

    def __init__(self, scene, *, point_size_m: float = 0.009, thickness_px: float = 1.0, chunk: int = EDGE_CHUNK):
        self._scene = scene
        self._point_size = point_size_m
        self._thickness = thickness_px
        self._chunk = int(chunk)
        self.points: PointCloudHandle | None = None
        self.pose_points: PointCloudHandle | None = None
        self.chunks: list[LineSegmentsHandle] = []
        self.labels: dict[str, LabelHandle] = {}
        self.pairs = np.zeros((0, 2), np.int64)
        self.edge_pair = np.zeros(0, np.int64)
        self.blocked_count = np.zeros(0, np.int32)  # blocked directed edges per pair
        self.tool_xyz = np.zeros((0, 3))
        self.show_free: bool | None = None  # None: decide from the roadmap's size at the first rebuild
        self.show_blocked = True
        self.visible = True
        self.sent_chunks = 0  # chunk updates sent since the last rebuild (tests and the load report read it)

    @property
    def blocked_pairs(self) -> np.ndarray:
        return self.blocked_count > 0

    def rebuild(self, tool_xyz: np.ndarray, edges: np.ndarray, alive: np.ndarray, names: dict[str, int],
                blocked_edges: np.ndarray) -> None:
        """Redraw from scratch (after poses were added / removed); obstacle events only recolour."""
        self.tool_xyz = np.asarray(tool_xyz, float)
        edges = np.asarray(edges, np.int64).reshape(-1, 2)
        live = alive[edges[:, 0]] & alive[edges[:, 1]]
        key = np.sort(edges, axis=1)
        pairs, inverse = np.unique(key, axis=0, return_inverse=True)
        inverse = np.asarray(inverse).reshape(-1)
        pair_live = np.zeros(len(pairs), bool)
        pair_live[inverse[live]] = True
        keep = np.flatnonzero(pair_live)
        remap = np.full(len(pairs), -1, np.int64)
        remap[keep] = np.arange(len(keep))
        self.pairs = pairs[keep]
        self.edge_pair = remap[inverse]
        if self.show_free is None:
            self.show_free = len(self.pairs) <= FREE_EDGES_SHOWN_UP_TO
        named = set(names.values())
        other = np.array([v for v in np.flatnonzero(alive) if v not in named], np.int64)
        posed = np.array(sorted(v for v in named if v < len(alive) and alive[v]), np.int64)
        for h in (self.points, self.pose_points, *self.chunks, *self.labels.values()):
            if h is not None:
                h.remove()
        self.points = self._scene.add_point_cloud("/roadmap/nodes", _f32(self.tool_xyz[other].reshape(-1, 3)),
                                                  NODE, point_size=self._point_size, point_shape="circle",
                                                  precision="float32", visible=self.visible)
        self.pose_points = self._scene.add_point_cloud("/roadmap/poses", _f32(self.tool_xyz[posed].reshape(-1, 3)),
                                                       POSE_NODE, point_size=3.0 * self._point_size,
                                                       point_shape="circle", precision="float32", visible=self.visible)
        self.blocked_count = self._count(blocked_edges)
        self.chunks = []
        for k in range(max(1, -(-len(self.pairs) // self._chunk))):
            self.chunks.append(self._scene.add_line_segments(
                f"/roadmap/edges/{k}", self._points(k), self._colors(k), thickness=self._thickness,
                thickness_units="screen", visible=self.visible))
        self.labels = {}
        for name, v in sorted(names.items()):
            if v < len(alive) and alive[v]:
                self.labels[name] = self._scene.add_label(f"/roadmap/labels/{name}", name,
                                                          position=self.tool_xyz[v] + np.array([0.0, 0.0, 0.03]),
                                                          font_screen_scale=0.8, anchor="bottom-center",
                                                          visible=self.visible)
        self.sent_chunks = 0

    def _count(self, blocked_edges) -> np.ndarray:
        count = np.zeros(len(self.pairs), np.int32)
        p = self._pairs_of(blocked_edges)
        np.add.at(count, p, 1)
        return count

    def _pairs_of(self, edge_ids) -> np.ndarray:
        ids = np.asarray(edge_ids, np.int64).reshape(-1)
        ids = ids[(ids >= 0) & (ids < len(self.edge_pair))]  # edges added after the last rebuild are not drawn
        p = self.edge_pair[ids]
        return p[p >= 0]

    def _span(self, k: int) -> slice:
        return slice(k * self._chunk, min((k + 1) * self._chunk, len(self.pairs)))

    def _colors(self, k: int) -> np.ndarray:
        blocked = self.blocked_pairs[self._span(k)]
        c = np.empty((max(len(blocked), 1), 2, 3), np.uint8)
        c[:] = FREE_EDGE
        if len(blocked):
            c[blocked] = BLOCKED_EDGE
        return c

    def _points(self, k: int) -> np.ndarray:
        span = self._span(k)
        if span.stop <= span.start:
            return np.zeros((1, 2, 3), np.float32)
        pts = self.tool_xyz[self.pairs[span]]
        hidden = np.where(self.blocked_pairs[span], not self.show_blocked, not self.show_free)
        pts[hidden, 1] = pts[hidden, 0]
        return _f32(pts)

    def segment_points(self) -> np.ndarray:
        """Every segment as drawn, in pair order (the chunks' points concatenated)."""
        if not len(self.pairs):
            return np.zeros((0, 2, 3), np.float32)
        return np.concatenate([np.asarray(h.points) for h in self.chunks])[: len(self.pairs)]

    def segment_colors(self) -> np.ndarray:
        if not len(self.pairs):
            return np.zeros((0, 2, 3), np.uint8)
        return np.concatenate([np.asarray(h.colors) for h in self.chunks])[: len(self.pairs)]

    def _send(self, chunks) -> None:
        if not self.show_free and not self.show_blocked:
            return  # nothing of the edges is drawn: showing them again resends every chunk
        for k in chunks:
            h = self.chunks[int(k)]
            if not (self.show_free and self.show_blocked):
                h.points = self._points(int(k))
            h.colors = self._colors(int(k))
            self.sent_chunks += 1

    def set_show_free(self, show: bool) -> None:
        if bool(show) != self.show_free:
            self.show_free = bool(show)
            self._resend_all()

    def set_show_blocked(self, show: bool) -> None:
        if bool(show) != self.show_blocked:
            self.show_blocked = bool(show)
            self._resend_all()

    def _resend_all(self) -> None:
        for k, h in enumerate(self.chunks):
            h.points = self._points(k)
            h.colors = self._colors(k)

    def set_visible(self, visible: bool) -> None:
        self.visible = bool(visible)
        for h in (self.points, self.pose_points, *self.chunks, *self.labels.values()):
            if h is not None:
                h.visible = self.visible

    def apply_delta(self, blocked, freed) -> int:
        """Apply one obstacle event's ``blocked`` / ``freed`` directed edge ids; resend only the chunks whose
        pairs changed state. Returns how many segments changed colour."""
        pb, pf = self._pairs_of(blocked), self._pairs_of(freed)
        if not len(pb) and not len(pf):
            return 0
        touched = np.unique(np.concatenate([pb, pf]))
        before = self.blocked_count[touched] > 0
        np.add.at(self.blocked_count, pb, 1)
        np.add.at(self.blocked_count, pf, -1)
        np.maximum(self.blocked_count, 0, out=self.blocked_count)
        flipped = touched[(self.blocked_count[touched] > 0) != before]
        if len(flipped):
            self._send(np.unique(flipped // self._chunk))
        return int(len(flipped))

    def recolor(self, blocked_edges: np.ndarray) -> int:
        """Set the blocked state from the full list (a resync); resends only the chunks that differ."""
        count = self._count(blocked_edges)
        flipped = np.flatnonzero((count > 0) != self.blocked_pairs)
        self.blocked_count = count
        if len(flipped):
            self._send(np.unique(flipped // self._chunk))
        return int(len(flipped))


def tube_radii_m(robot, Q: np.ndarray, corridor_rad: np.ndarray) -> np.ndarray:
    """Workspace radius of each sample's flow-tube corridor, to first order: Σ_i |J_pos,i(q)| r_i.

    ``corridor_rad`` (m, 7) is the per-joint corridor radius of the segment each sample belongs to; the tool
    stays within this distance of the reference for small joint deviations inside the corridor.
    """
    out = np.empty(len(Q))
    for k, (q, r) in enumerate(zip(Q, corridor_rad)):
        J = robot.jacobian(q, "tool")[:3]
        out[k] = float(np.linalg.norm(J, axis=0) @ r)
    return np.clip(out, *TUBE_RADIUS_RANGE_M)


@dataclass(frozen=True)
class PlanDrawing:
    """Everything the page shows of one plan, computed off the frame thread (FK, tube radii) and applied by it."""

    path: np.ndarray  # (n, 2, 3) float32 tool-path segments (n may be 0)
    glyph_xyz: np.ndarray  # (G, 3) float32
    glyph_scale: np.ndarray  # (G,) float32
    segment_of_glyph: np.ndarray  # (G,) int64
    tool_path: np.ndarray  # (m, 3) the sampled tool positions


class PlanView:
    """The plan's tool path (highlighted), its flow tubes as translucent glyphs, and the active segment.

    The glyph node is created once with a fixed instance count and only its per-instance props change, so a
    replan sends a few kB of arrays and never makes the browser build (and compile) a new mesh. ``drawing``
    computes a plan's arrays on any thread; ``apply`` / ``clear`` / ``set_active`` touch the handles and are called
    from one thread only (the frame loop while it runs), so nothing here needs a lock.
    """

    def __init__(self, scene, *, glyphs: int = 40):
        self._scene = scene
        self._n = int(glyphs)
        sphere = unit_sphere()
        # Screen-unit lines: world-unit ones get a second, blended antialiasing pass that costs a lot of frame
        # time under software WebGL.
        self.path = scene.add_line_segments("/plan/path", np.zeros((1, 2, 3), np.float32), PLAN_PATH,
                                            thickness=6.0, thickness_units="screen", visible=False)
        self.tube = scene.add_batched_meshes_simple(
            "/plan/tube", _f32(sphere.vertices), np.asarray(sphere.faces, np.uint32),
            batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (self._n, 1)),
            batched_positions=np.zeros((self._n, 3), np.float32), batched_scales=np.full(self._n, 0.01, np.float32),
            batched_colors=np.tile(np.array(TUBE, np.uint8), (self._n, 1)), opacity=0.12, lod="off",
            cast_shadow=False, receive_shadow=False, visible=False)
        self.segment_of_glyph = np.zeros(self._n, np.int64)
        self.active_segment = -1
        self.tool_path = np.zeros((0, 3))
        self.shown = False
        self.tube_wanted = True

    def drawing(self, plan, robot, *, dt_s: float = 0.04) -> PlanDrawing:
        """The arrays for ``plan`` (``robot``: a Robot the caller's thread owns; FK uses its scratch data)."""
        times, Q = plan.sample(dt_s)
        X = robot.fk_batch(Q, "tool")[:, :3, 3]
        path = _f32(np.stack([X[:-1], X[1:]], axis=1)) if len(X) >= 2 else np.zeros((0, 2, 3), np.float32)
        tg = np.linspace(plan.start_s, plan.end_s, self._n)
        Qg = plan.at(tg)[0]
        seg = np.array([plan.segment_at(t) for t in tg], np.int64)
        corridor = np.array([plan.tubes[j].corridor_radius for j in seg], float) if plan.tubes else np.zeros((self._n, 7))
        return PlanDrawing(path, _f32(robot.fk_batch(Qg, "tool")[:, :3, 3]), _f32(tube_radii_m(robot, Qg, corridor)),
                           seg, np.asarray(X, float))

    def show(self, plan, robot, *, dt_s: float = 0.04) -> None:
        self.apply(self.drawing(plan, robot, dt_s=dt_s))

    def apply(self, d: PlanDrawing) -> None:
        self.tool_path = d.tool_path
        if len(d.path):
            self.path.points = d.path
            self.path.colors = np.broadcast_to(np.array(PLAN_PATH, np.uint8), (len(d.path), 2, 3)).copy()
        self.path.visible = len(d.path) > 0
        self.segment_of_glyph = d.segment_of_glyph
        self.active_segment = -1
        self.tube.batched_positions = d.glyph_xyz
        self.tube.batched_scales = d.glyph_scale
        self.tube.batched_colors = self._glyph_colors(-1)
        self.shown = True
        self.tube.visible = self.tube_wanted

    def _glyph_colors(self, active: int) -> np.ndarray:
        c = np.empty((self._n, 3), np.uint8)
        c[:] = TUBE
        c[self.segment_of_glyph == active] = TUBE_ACTIVE
        return c

    def set_active(self, segment: int) -> None:
        if self.shown and segment != self.active_segment:
            self.tube.batched_colors = self._glyph_colors(segment)
            self.active_segment = segment

    def set_tube_visible(self, visible: bool) -> None:
        self.tube_wanted = bool(visible)
        self.tube.visible = self.tube_wanted and self.shown

    def clear(self) -> None:
        self.path.visible = False
        self.tube.visible = False
        self.shown = False
        self.tool_path = np.zeros((0, 3))
        self.active_segment = -1
