"""The browser workbench: a viser page over one ``Workbench`` and one arm ``Driver``.

Threads, each with one job:

* viser's callback threads only *submit* jobs (a gizmo drag, a button) to the worker; they never plan;
* the worker (``worker.Worker``) runs every state change in order, one at a time; drag and IK updates are
  coalesced per key, so the newest pose wins and a slow replan never builds a queue; between jobs it
  finishes the deferred all-pairs restore once the obstacles are still;
* the sim thread (``sim.SimLoop``) steps the driver in real time at a fixed rate and publishes immutable
  ``SimSnapshot`` values; when it falls behind it drops that time and counts it (shown on the page);
* the frame loop only draws: the latest snapshot's arm pose and active segment, and the newest plan drawing
  the worker computed; it hands the snapshot's new events and plan changes to the worker;
* a self-planning driver (the executive) plans its obstacle replans on its own replanner thread, off the sim
  lock, and swaps the new plan in at a control cycle (``executive_driver.py``).

Locks, in the one order any thread takes them: the driver lock (stepping, plant and executive state) -> the
Workbench lock. The executive driver never even waits for the Workbench lock while it holds its own (it
try-locks, see ``executive_driver.py``), and the frame loop takes neither (it reads snapshots). ``server.atomic()``
is not a lock, but while any thread is inside one viser holds back every message to every client, so an atomic
block only writes view handles: nothing in it computes, plans or takes a lock (the old code recoloured from
``wb.blocked_edges()`` and rebuilt the plan view under a ``_view_lock`` inside atomic blocks, and the frame loop
took that lock inside its own block: the opposite order). The plan view is touched only by the frame loop while
it runs (and by the worker otherwise), so it has no lock of its own.

Per obstacle event the page gets only what changed: the roadmap chunks whose edges flipped (from the report's
``blocked`` / ``freed``), the status line, and a new plan when there is one. Every update is a whole property
value, which viser coalesces per client: a slow client gets the newest state, not a queue.

The UI plans nothing itself: the driver is one ``executive.Session`` (the preview: the same executive on a
kinematic plant). The UI hands it the task's goals (with the task time already gone) and every obstacle event;
the executive replans when its plan is blocked (its one fallback ladder: untimed when the timing is refused, the
reachable head of the goals when a later one has no route) and the UI draws the plan it flies and lists its
escalations. An obstacle event also keeps the Workbench's *active* pair exact (the node the arm is heading to ->
the next goal); the all-pairs restore runs once the obstacles have been still for a moment.
"""

from __future__ import annotations

import ipaddress
import math
import sys
import threading
import time
import traceback
import warnings
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import viser
from viser import uplot

from ..errors import ChekhovError, PlanningError, SceneError
from ..robot.limits import NDOF
from ..scene import Box, Delay, Freeze, GoalChange, Pose, Push
from .bounds import InputBounds, check_bindable, one_line, save_target
from ..executive.modes import Mode
from ..planner.plan import Plan
from .driver import Driver, DriverEvent
from .executive_driver import KinematicPreviewDriver
from .sim import SimLoop, SimSnapshot
from .tasks import TaskRun
from .views import (ARM, EDGE_CHUNK, GHOST_BAD, GHOST_OK, GHOST_TARGET, ArmView, ObstacleView, PlanDrawing, PlanView,
                    RoadmapView)
from .worker import Worker

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
HISTORY = 200  # points kept per live figure
METRICS_KEPT = 5000  # recent updates kept for tests and figures (between 5000 and 10000 at any time)
NEW_BOX_SIZE_M = (0.12, 0.12, 0.12)
NEW_BOX_POSITION = (0.45, 0.0, 1.35)
RESTORE_QUIET_S = 0.3  # obstacle stillness before the deferred all-pairs restore runs
FIGURES_EVERY_S = 0.25  # the live figures are redrawn at most this often (they are not part of an event's answer)
#: A new pose whose joints are all within this of a roadmap node's [rad] is that node (a tube needs two configurations).
SAME_POSE_RAD = 1e-3
#: Why the tool gizmo's spot cannot be a pose, by IK failure (robot.ik.IKResult.reason) or bounds refusal.
_IK_WHY = {
    "unreachable": "out of reach: the arm cannot reach the tool gizmo there",
    "limits": "out of the joint limits: the arm reaches the gizmo there only beyond its joint limits",
    "collision": "in collision: the arm would hit something there",
    "workspace": "out of reach: the tool gizmo is outside the workspace",
}
#: Why Workbench.add_pose refused, by PlanningError.reason.
_ADD_WHY = {
    "collision": "the arm would be in collision there; drag the gizmo to a free spot",
    "disconnected": "no collision-free edge joins it to the roadmap; drag it closer to the other poses",
    "duplicate": "a roadmap node is already here; drag the tool gizmo to a new spot first",
}


class _Refused(Exception):
    """An authoring request the page turns down; the text says why in the user's words."""


def _quoted(name) -> str:
    return '"' + one_line(str(name), 64) + '"'


@dataclass
class Metrics:
    """What the live figures plot and the tests read (plain lists, appended by the worker, bounded)."""

    seq: list[int] = field(default_factory=list)
    update_ms: list[float] = field(default_factory=list)  # detection + active path (UpdateReport.summary)
    ui_ms: list[float] = field(default_factory=list)  # whole job: event -> plan and views sent
    edges_changed: list[int] = field(default_factory=list)
    track_t: deque = field(default_factory=lambda: deque(maxlen=HISTORY))
    track_err: deque = field(default_factory=lambda: deque(maxlen=HISTORY))
    arrivals: list[tuple[int, float, float]] = field(default_factory=list)  # (goal #, scheduled, actual)
    arrival_count: int = 0

    def record_update(self, seq: int, update_ms: float, ui_ms: float, edges_changed: int) -> None:
        self.seq.append(seq)
        self.update_ms.append(update_ms)
        self.ui_ms.append(ui_ms)
        self.edges_changed.append(edges_changed)
        if len(self.seq) > 2 * METRICS_KEPT:  # a server dragged for days must not grow without bound
            for values in (self.seq, self.update_ms, self.ui_ms, self.edges_changed):
                del values[:-METRICS_KEPT]

    def record_arrival(self, scheduled_s: float, actual_s: float) -> None:
        self.arrival_count += 1
        self.arrivals.append((self.arrival_count, scheduled_s, actual_s))
        if len(self.arrivals) > 2 * METRICS_KEPT:
            del self.arrivals[:-METRICS_KEPT]


class WorkbenchApp:
    """Serve the workbench for ``wb`` on ``host:port`` (port 0 = any free port). Call ``start()``/``stop()``."""

    def __init__(self, wb, *, host: str = "127.0.0.1", port: int = 8080, driver: Driver | None = None,
                 frame_hz: float = 60.0, frame_loop: bool = True, verbose: bool = False,
                 bounds: InputBounds | None = None, edge_chunk: int = EDGE_CHUNK):
        if not (isinstance(frame_hz, (int, float)) and 1.0 <= frame_hz <= 240.0):
            raise ValueError(f"frame_hz: expected 1..240, got {frame_hz!r}")
        self.wb = wb
        #: What the browser may create, move and name (the page has no authentication; see bounds.py).
        self.bounds = bounds or InputBounds.around(wb.scene.robot.mount_position)
        path = wb.scene.path
        # Absolute now: the path the command line gave is relative to the working directory at start (issue 19).
        self.scene_file = Path(path).resolve() if path is not None else None
        self.scene_dir = self.scene_file.parent if self.scene_file is not None else None  # the only folder saves go to
        self.frame_hz = float(frame_hz)
        # The driver is one executive.Session (the preview: on a kinematic plant): it plans, flies and replans; the
        # UI hands it the task and the obstacle changes and draws what it flies (no planner of its own).
        self.driver: Driver = driver or KinematicPreviewDriver(wb)
        self._exec_offset = 0  # task goals reached before the executive's current task started
        self._exec_t0 = self._exec_clock0 = 0.0  # sim time and task clock at that start
        self._scheduled: dict[int, float] = {}  # executive goal index -> scheduled task-time arrival
        self._robot = wb.robot.clone()  # FK / Jacobians for the views, off the Workbench's own scratch data
        self.sim = SimLoop(self.driver)
        self.sim.on_error = self._job_failed
        self._drawing: tuple[int, PlanDrawing | None] = (0, None)  # (number, drawing) the worker posted
        self._drawn = 0  # the number of the drawing the frame loop applied
        self._events_seen = 0  # SimSnapshot event numbers the worker has handled
        self._plan_id_seen = self.sim.snapshot.plan_id
        self._planning_seen = False
        self._figures_dirty = False
        self._figures_t = 0.0
        self._lost_events = 0
        self._tube_on = True
        self.metrics = Metrics()
        self.events: deque[str] = deque(maxlen=12)
        self.status_text = ""
        self.frame_count = 0
        self.frame_rate_hz = 0.0
        self.plan: Plan | None = None
        self.plan_seq = 0
        self.task: TaskRun | None = None
        self.loop = False
        self._rest_node = self._node_at(wb.home_q)
        self._ik_q: np.ndarray | None = None
        self._ik_ok = False
        self._ik_why: str | None = None  # key of _IK_WHY while the gizmo's spot cannot be a pose
        self._ik_detail = ""
        self._gizmo_on = False
        self._last_internal: tuple | None = None  # the last internal error whose traceback went to stderr
        self._box_counter = 0
        self._stop = threading.Event()
        self._track_t = -math.inf
        self._last_event_t = 0.0
        self._frame_loop_on = bool(frame_loop)
        self._edge_chunk = int(edge_chunk)
        check_bindable(host)  # OSError now: viser would wait forever on an address this machine does not have
        self.server = viser.ViserServer(host=host, port=port, verbose=verbose, label="Chekhov workbench")
        self.worker = Worker(on_error=self._job_failed, idle=self._idle)
        self._frame_thread = threading.Thread(target=self._frame_loop, name="chekhov-ui-frames", daemon=True)
        self._build()

    # ================================================================================ lifecycle

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        host = self.server.get_host()
        return f"http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{self.port}/"

    @property
    def paused(self) -> bool:
        return self.sim.paused

    def start(self) -> "WorkbenchApp":
        """Start the worker; with ``frame_loop`` also the sim thread (real time), the replanner and the frame loop."""
        self.worker.start()
        if self._frame_loop_on:
            if hasattr(self.driver, "start_replanner"):
                self.driver.on_error = self._job_failed
                self.driver.start_replanner()
            self.sim.start()
            self._frame_thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._frame_thread.is_alive():
            self._frame_thread.join(2.0)
        self.sim.stop()
        if hasattr(self.driver, "stop_replanner"):
            self.driver.stop_replanner()
        self.worker.stop()
        self.server.stop()

    def wait_idle(self, timeout_s: float = 10.0) -> bool:
        return self.worker.wait_idle(timeout_s)

    # ================================================================================ page

    def _build(self) -> None:
        wb, s = self.wb, self.server
        s.scene.set_up_direction("+z")
        s.scene.configure_fog(10.0, 30.0, enabled=False)  # viser's default fog washes out a 2 m scene
        # No image-based lighting: under software WebGL (headless Chromium, no GPU) it made every frame several
        # times slower; a hemisphere light plus viser's default directional lights look much the same.
        s.scene.configure_environment_map(None)
        s.scene.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255), ground_color=(120, 110, 100), intensity=1.2)
        # Looking at the table from the front left, aimed right of the arm so the control panel does not cover it.
        s.initial_camera.position = (1.45, 1.25, 2.0)
        s.initial_camera.look_at = (0.2, 0.15, 0.95)
        # No floor: viser's grid washes the canvas out under software WebGL, and a floor slab filling the view
        # doubled the frame time there (the table already grounds the scene).
        scene = wb.scene
        base_dir = scene.path.parent if scene.path is not None else None
        self.arm = ArmView(s.scene, "/arm", wb.robot.mujoco_model(), color=ARM)
        self.ghost_target = ArmView(s.scene, "/ghost/target", wb.robot.mujoco_model(), color=GHOST_TARGET,
                                    opacity=0.25, visible=False)
        self.ghost_ik = ArmView(s.scene, "/ghost/ik", wb.robot.mujoco_model(), color=GHOST_OK, opacity=0.45,
                                visible=False)
        self.obstacles = ObstacleView(s.scene, scene.static, base_dir, self._on_gizmo)
        for box in wb.obstacles.values():
            self.obstacles.add(box)
        self.roadmap = RoadmapView(s.scene, chunk=self._edge_chunk)
        self._rebuild_roadmap()
        self.plan_view = PlanView(s.scene)
        self.arm.set_q(wb.home_q, force=True)
        tool = self._robot.fk(wb.home_q)
        self.tool_gizmo = s.scene.add_transform_controls("/author/tool", scale=0.2, position=tool[:3, 3],
                                                         wxyz=_wxyz(tool[:3, :3]), visible=False)

        async def _tool_update(event) -> None:
            t = event.target
            self.request_ik(t.position, t.wxyz)

        self.tool_gizmo.on_update(_tool_update)
        self._build_gui()
        self._set_status(f"ready: {int(wb.graph.alive.sum())} nodes, {len(wb.edges)} edges "
                         "(drag a red box, or press Run)")

    def _build_gui(self) -> None:
        g = self.server.gui
        scene = self.wb.scene
        g.configure_theme(control_width="large")
        with g.add_folder("Status"):
            self.status_md = g.add_markdown("…")
            self.perf_md = g.add_markdown("")
        with g.add_folder("Task"):
            tasks = [t.name for t in scene.tasks] or ["(none)"]
            self.task_dd = g.add_dropdown("task", tasks, initial_value=tasks[0])
            self.task_md = g.add_markdown(self._task_text(tasks[0]))
            self.run_btn = g.add_button("Run task", color="green")
            self.pause_btn = g.add_button("Pause / resume")
            self.loop_cb = g.add_checkbox("Loop", False)
            poses = self._pose_names()
            self.goto_dd = g.add_dropdown("go to pose", poses, initial_value=poses[0] if poses else None)
            self.goto_btn = g.add_button("Go")
        with g.add_folder("Disturbances", expand_by_default=False):
            self.push_link = g.add_slider("push link", 1, NDOF, 1, 4)
            self.push_force = g.add_number("force y [N]", 60.0, min=-500.0, max=500.0, step=5.0)
            self.push_btn = g.add_button("Push")
            self.delay_s = g.add_slider("delay [s]", 0.1, 3.0, 0.1, 1.0)
            self.delay_btn = g.add_button("Delay dispatch")
            poses = self._pose_names()
            self.change_dd = g.add_dropdown("new goal", poses, initial_value=poses[0] if poses else None)
            self.change_btn = g.add_button("Change current goal")
            self.events_md = g.add_markdown("_no events yet_")
        with g.add_folder("Obstacles"):
            self.add_box_btn = g.add_button("Add box")
            names = sorted(self.wb.obstacles) or ["(none)"]
            self.box_dd = g.add_dropdown("box", names, initial_value=names[0])
            self.remove_box_btn = g.add_button("Remove box")
        with g.add_folder("Poses", expand_by_default=False):
            self.author_cb = g.add_checkbox("tool gizmo (live IK)", False)
            self.ik_md = g.add_markdown("_enable the tool gizmo and drag it_")
            self.pose_name = g.add_text("new pose name", "pose1")
            self.add_pose_btn = g.add_button("Add pre-grasp pose")
            poses = self._pose_names()
            self.pose_dd = g.add_dropdown("pose", poses, initial_value=poses[0] if poses else None)
            self.rename_txt = g.add_text("rename to", "")
            self.rename_btn = g.add_button("Rename")
            self.delete_btn = g.add_button("Delete")
            self.save_btn = g.add_button("Save scene")
            self.save_md = g.add_markdown("")
        with g.add_folder("Figures"):
            xs: dict[str, uplot.Scale] = {"x": {"time": False, "auto": True}}
            self.fig_latency = g.add_uplot((np.zeros(0), np.zeros(0), np.zeros(0)),
                                           ({"label": "event"}, {"label": "update ms", "stroke": "#d62728", "width": 2},
                                            {"label": "to plan ms", "stroke": "#1f77b4", "width": 2}),
                                           title="update latency per event [ms]", scales=xs, aspect=2.0)
            self.fig_edges = g.add_uplot((np.zeros(0), np.zeros(0)),
                                         ({"label": "event"}, {"label": "edges changed", "stroke": "#9467bd", "width": 2}),
                                         title="edges changed per event", scales=xs, aspect=2.0)
            self.fig_track = g.add_uplot((np.zeros(0), np.zeros(0)),
                                         ({"label": "t s"}, {"label": "error rad", "stroke": "#2ca02c", "width": 2}),
                                         title=f"tracking error ({self.driver.name})", scales=xs, aspect=2.0)
            self.fig_arrival = g.add_uplot((np.zeros(0), np.zeros(0), np.zeros(0)),
                                           ({"label": "goal #"}, {"label": "scheduled s", "stroke": "#ff7f0e", "width": 2},
                                            {"label": "actual s", "stroke": "#17becf", "width": 2}),
                                           title="arrival: scheduled vs actual [s]", scales=xs, aspect=2.0)
        with g.add_folder("View", expand_by_default=False):
            self.show_roadmap = g.add_checkbox("roadmap", True)
            self.show_free = g.add_checkbox("all edges", bool(self.roadmap.show_free),
                                            hint="the full roadmap; off: only the blocked edges (faint) and the plan")
            self.show_blocked = g.add_checkbox("blocked edges", self.roadmap.show_blocked,
                                               hint="the edges the boxes block, faint; off: nodes, poses and the plan")
            self.show_tube = g.add_checkbox("flow tube", True)

        self.task_dd.on_update(lambda _: self._refresh_task_text())
        self.run_btn.on_click(lambda _: self.request_run(self.task_dd.value))
        self.pause_btn.on_click(lambda _: self.request_pause())
        self.loop_cb.on_update(lambda _: self.set_loop(bool(self.loop_cb.value)))
        self.goto_btn.on_click(lambda _: self.request_goto(self.goto_dd.value))
        self.push_btn.on_click(lambda _: self.request_push(int(self.push_link.value), (0.0, float(self.push_force.value), 0.0)))
        self.delay_btn.on_click(lambda _: self.request_delay(float(self.delay_s.value)))
        self.change_btn.on_click(lambda _: self.request_goal_change(self.change_dd.value))
        self.add_box_btn.on_click(lambda _: self.request_add_box())
        self.remove_box_btn.on_click(lambda _: self.request_remove_box(self.box_dd.value))
        self.author_cb.on_update(lambda _: self.request_authoring(bool(self.author_cb.value)))
        for text in (self.pose_name, self.rename_txt):
            self._bound_text(text)
        self.add_pose_btn.on_click(lambda _: self.request_add_pose(self.pose_name.value))
        self.rename_btn.on_click(lambda _: self.request_rename_pose(self.pose_dd.value, self.rename_txt.value))
        self.delete_btn.on_click(lambda _: self.request_delete_pose(self.pose_dd.value))
        self.save_btn.on_click(lambda _: self.request_save())
        self.show_roadmap.on_update(lambda _: self.worker.submit(self._apply_visibility, key="visibility"))
        self.show_tube.on_update(lambda _: self.worker.submit(self._apply_visibility, key="visibility"))
        self.show_free.on_update(lambda _: self.worker.submit(
            lambda: self.roadmap.set_show_free(bool(self.show_free.value)), key="free-edges"))
        self.show_blocked.on_update(lambda _: self.worker.submit(
            lambda: self.roadmap.set_show_blocked(bool(self.show_blocked.value)), key="blocked-edges"))

    def _bound_text(self, handle) -> None:
        """Clear a text field as soon as a browser sets it longer than a name may be: viser keeps a field's value
        and replays it to every client that connects, so an unbounded value would be served to all of them.
        (Cleared, not cut: a silently shortened name is not the name the user meant.)"""
        limit = self.bounds.max_name_len

        async def _clamp(_) -> None:  # async: on viser's event loop, in order with the field's own updates
            value = handle.value
            if len(value) > limit:
                handle.value = ""
                self._set_status(f"error: {handle.label}: at most {limit} characters (got {len(value)}); cleared")

        handle.on_update(_clamp)

    # ================================================================================ requests
    # Thread-safe and non-blocking: each one submits a worker job. Tests call these directly.

    def request_move(self, name: str, position, wxyz=(1.0, 0.0, 0.0, 0.0), *, from_gizmo: bool = False) -> None:
        """Move a movable box; coalesced per box, behind the jobs submitted meanwhile (a drag never holds up a
        click). Programmatic moves also put its gizmo there."""
        p, w = tuple(float(v) for v in position), tuple(float(v) for v in wxyz)
        t0 = time.perf_counter()
        self.worker.submit(lambda: self._move(name, p, w, t0, not from_gizmo), key=("move", name), requeue=True)

    def request_add_box(self, size=NEW_BOX_SIZE_M, position=NEW_BOX_POSITION) -> None:
        self.worker.submit(lambda: self._add_box(size, position))

    def request_remove_box(self, name: str) -> None:
        self.worker.submit(lambda: self._remove_box(name))

    def request_ik(self, position, wxyz) -> None:
        p, w = tuple(float(v) for v in position), tuple(float(v) for v in wxyz)
        self.worker.submit(lambda: self._ik(p, w), key="ik")

    def request_authoring(self, on: bool) -> None:
        self.worker.submit(lambda: self._authoring(on), key="authoring")

    def request_add_pose(self, name: str) -> None:
        self.worker.submit(lambda: self._add_pose(name))

    def request_rename_pose(self, old: str, new: str) -> None:
        self.worker.submit(lambda: self._rename_pose(str(old), new))

    def request_delete_pose(self, name: str) -> None:
        self.worker.submit(lambda: self._delete_pose(str(name)))

    def request_save(self, path=None) -> None:
        self.worker.submit(lambda: self._save(path))

    def request_run(self, task_name: str) -> None:
        self.worker.submit(lambda: self._run(task_name))

    def request_goto(self, pose: str) -> None:
        self.worker.submit(lambda: self._goto(pose))

    def request_pause(self, paused: bool | None = None) -> None:
        self.worker.submit(lambda: self._pause(paused))

    def set_loop(self, loop: bool) -> None:
        self.loop = bool(loop)

    def request_push(self, link: int, force_n, duration_s: float = 0.1) -> None:
        self.worker.submit(lambda: self._disturb(Push(at_s=0.0, link=int(link), force_n=tuple(force_n),
                                                      duration_s=duration_s)))

    def request_delay(self, duration_s: float) -> None:
        self.worker.submit(lambda: self._disturb(Delay(at_s=0.0, duration_s=float(duration_s))))

    def request_freeze(self, duration_s: float) -> None:
        self.worker.submit(lambda: self._disturb(Freeze(at_s=0.0, duration_s=float(duration_s))))

    def request_goal_change(self, pose: str) -> None:
        self.worker.submit(lambda: self._goal_change(str(pose)))

    # ================================================================================ worker jobs

    def _on_gizmo(self, name: str, event) -> None:
        t = event.target
        self.request_move(name, t.position, t.wxyz, from_gizmo=True)

    def _move(self, name: str, position, wxyz, t_submit: float, sync_gizmo: bool) -> None:
        box = self.wb.obstacles.get(name)
        if box is None:
            return  # removed while the drag was in flight
        try:
            position = self.bounds.check_position(f"move {name}", position)
            wxyz = self.bounds.check_wxyz(f"move {name}", wxyz)
        except ChekhovError:
            self.obstacles.set_pose(box)  # the gizmo goes back to where the planner has the box
            raise
        if np.allclose(box.position, position, rtol=0, atol=1e-9) and np.allclose(box.wxyz, wxyz, rtol=0, atol=1e-12):
            return  # a repeated pose (e.g. the last drag update echoed at drag end): no event
        self._set_active_pair()
        report = self.wb.move_obstacle(name, position, wxyz)
        if sync_gizmo:
            self.obstacles.set_pose(self.wb.obstacles[name])
        self._after_obstacle_event(report, t_submit)

    def _add_box(self, size, position) -> None:
        self.bounds.check_box_count(len(self.wb.obstacles))
        size = self.bounds.check_size("add box", size)
        position = self.bounds.check_position("add box", position)
        taken = set(self.wb.obstacles) | {o.name for o in self.wb.scene.static}
        while True:
            self._box_counter += 1
            name = f"box{self._box_counter}"
            if name not in taken:
                break
        box = Box(name, size, position)
        t0 = time.perf_counter()
        self._set_active_pair()
        report = self.wb.add_obstacle(box)
        self.obstacles.add(box)
        self._refresh_box_dropdown(select=name)
        self._after_obstacle_event(report, t0)

    def _remove_box(self, name: str) -> None:
        if name not in self.wb.obstacles:
            self._event(f"remove: no movable box named {name!r}")
            return
        t0 = time.perf_counter()
        self._set_active_pair()
        report = self.wb.remove_obstacle(name)
        self.obstacles.remove(name)
        self._refresh_box_dropdown()
        self._after_obstacle_event(report, t0)

    def _after_obstacle_event(self, report, t_submit: float) -> None:
        self._last_event_t = time.perf_counter()
        # Replanning runs outside the atomic block: while a block is open viser sends nothing to any client,
        # and with the executive a replan takes ~0.1 s, so back-to-back drag events starved every websocket.
        # The new plan is drawn in its own batch (_show_plan); recolour, status and figures go as one batch.
        # Only the delta goes out: the roadmap chunks whose edges flipped, the status line, and a plan if it
        # changed; the figures follow at most every FIGURES_EVERY_S (the frame loop asks for them).
        changed_plan = self._obstacle_to_driver(report)
        with self.server.atomic():
            self.roadmap.apply_delta(report.blocked, report.freed)
            ui_ms = (time.perf_counter() - t_submit) * 1e3
            self.metrics.record_update(report.seq, (report.detection_s + report.active_path_s) * 1e3, ui_ms,
                                       report.edges_changed)
            self._set_status(report.summary() + self._plan_suffix(changed_plan))
        self._figures_dirty = True
        if not self._frame_thread.is_alive():
            self._refresh_figures()
        self.server.flush()

    def _idle(self) -> bool:
        """Between jobs: finish the deferred all-pairs restore (the anytime replanner's second half), once the
        obstacles have been still for RESTORE_QUIET_S, so a restore never delays the next event of a drag."""
        if self._stop.is_set() or not self.wb.graph.pending:
            return False
        if time.perf_counter() - self._last_event_t < RESTORE_QUIET_S:
            return False
        self.wb.restore_all_pairs()
        return True

    def _job_failed(self, err: BaseException) -> None:
        """A job raised. A ChekhovError is a refused request: its one line says why (the state did not change).
        Anything else is a bug: the page says so, the detail goes to stderr (internal texts mean nothing to a user)."""
        if isinstance(err, ChekhovError):
            self._report(f"error: {one_line(str(err))}")
            return
        print(f"chekhov serve: internal error in a UI job: {type(err).__name__}: {err}", file=sys.stderr)
        seen = (type(err), str(err))
        if seen != self._last_internal:  # the frame loop may hit the same bug 60 times a second: one traceback
            self._last_internal = seen
            traceback.print_exception(err, file=sys.stderr)
        self._report("error: could not finish that request: internal error, see the server log")

    # ------------------------------------------------------------------------------ planning

    def _arm_state(self):
        """What the arm does now. With the executive in real time: the latest snapshot (no wait for the sim lock,
        which an in-step plan may hold; the executive plans from its own state anyway); else the driver's own
        answer (the preview's state changes with every plan handed to it, between two snapshots)."""
        if self.sim.running:
            return self.sim.snapshot
        return self.driver.state()

    def _replan_start(self) -> int | None:
        """Node the next plan starts from: the one the arm is heading to, or the one it rests at."""
        st = self._arm_state()
        if st.running and st.upcoming_node >= 0:
            return st.upcoming_node
        if not st.running:
            return self._rest_node
        return None

    def _set_active_pair(self) -> None:
        """Make the anytime replanner keep (replan start -> next goal) exact after the coming event."""
        goal = self.task.next_goal if self.task is not None else None
        start = self._replan_start()
        names = self.wb.node_names
        if goal is None or start is None or goal not in names:
            self.wb.set_active(None, None)
        else:
            self.wb.set_active(start, names[goal])

    def _obstacle_to_driver(self, report) -> bool:
        """Hand an obstacle event to the driver (its session mirrors the box into the plant and tells the
        executive, which replans when its plan is blocked); True when the drawn plan changed."""
        self.driver.obstacle_event(report)
        run = self.task
        if run is not None and run.next_goal is not None and self.driver.mode is Mode.IDLE:
            return self._start_executive()  # no plan existed when the task started: try again now
        changed = self._sync_executive_plan()
        self._take_driver_events()
        return changed

    def _take_driver_events(self) -> None:
        """Handle what the driver did in the call just made (a stop, goals reached at once) now, not a frame later
        (in real time these come with the next snapshot instead; each event reaches the UI once either way)."""
        events = self.driver.poll_events()
        if events:
            self._on_driver_events([(0, self._now(), ev) for ev in events])

    def _show_plan(self, plan: Plan) -> None:
        self.plan = plan
        goal = self.task.next_goal if self.task is not None else plan.goal
        self._post_drawing(self.plan_view.drawing(plan, self._robot))
        with self.server.atomic():
            if goal in self.wb.node_names:
                self.ghost_target.set_q(self.wb.nodes[self.wb.node_names[goal]])
                self.ghost_target.set_visible(True)

    # ------------------------------------------------------------------------------ executive driver

    def _start_executive(self) -> bool:
        """Hand the rest of the task to the driver's session: its executive plans, flies and replans (the fallback
        ladder, the windows shifted by the task time already gone, is the executive's). False: nothing to fly."""
        run = self.task
        if run is None or run.next_goal is None:
            return False
        route = run.route()
        self.plan_seq += 1
        try:
            self.driver.start_task(route.goals, duration=route.duration, windows=route.windows,
                                   goal_names=list(route.goals), seq=self.plan_seq, elapsed_s=self._task_time())
        except PlanningError as err:
            self._hold(str(err))
            return True
        self._exec_offset = run.reached if run.timed else 0
        self._exec_t0, self._exec_clock0 = self.driver.state().t_s, self._task_time()
        self._scheduled = {}
        self._rest_node = None
        self._sync_executive_plan(fresh=True)
        self._take_driver_events()  # goals the arm is already at were reached in the start itself
        return True

    def _sync_executive_plan_job(self) -> None:
        if self._sync_executive_plan():
            self._status_plan()

    def _status_after_replan(self) -> None:
        """The driver's replan finished (with or without a new plan): the status line stops saying replanning."""
        if self.wb.last_report is not None:
            self._sync_executive_plan()
            self._status_plan(changed=False)

    def _sync_executive_plan(self, fresh: bool = False) -> bool:
        """Draw the executive's current plan if it changed (it replans on its own); True when it did. ``fresh``
        asks the driver (waiting for the sim lock) instead of reading the latest snapshot (right after a start)."""
        plan = self.sim.snapshot.plan if self.sim.running and not fresh else self.driver.plan()
        if plan is self.plan:
            return False
        if plan is None:  # stopped without a plan to the goals (the executive retries): nothing is drawn
            if self.task is None:
                return False
            self.plan = None
            self._post_drawing(None)
            return True
        if self.task is not None:
            n = len(self.task.goals) - self._exec_offset if self.task.timed else 1
            first = n - len(plan.goal_events)  # the executive plans the goals it has not reached yet
            for j, k in enumerate(plan.goal_events):
                self._scheduled[first + j] = self._exec_clock0 + float(plan.schedule.times_s[k]) - self._exec_t0
        self._show_plan(plan)
        return True

    def _executive_goal(self, ev: DriverEvent, at_s: float) -> None:
        run = self.task
        if run is None or ev.plan_seq != self.plan_seq or run.next_goal is None:
            return
        self._goal_reached(run, lambda: self._scheduled.get(ev.event, run.clock(at_s)), self._start_executive, at_s)

    def _goal_reached(self, run: TaskRun, scheduled_s: Callable[[], float], after_approach: Callable[[], object],
                      at_s: float) -> None:
        """Log the arrival at ``run.next_goal`` at sim time ``at_s`` (against ``scheduled_s()`` when timed) and
        advance the task; ``after_approach`` starts the task proper once the arm is at its start pose."""
        goal = run.next_goal
        if run.timed:
            scheduled, actual = scheduled_s(), run.clock(at_s)
            self.metrics.record_arrival(scheduled, actual)
            self._event(f"arrived at {goal!r}: scheduled {scheduled:.2f} s, actual {actual:.2f} s")
            self._figures_dirty = True
        was_approach = run.phase == "approach"
        run.goal_reached(at_s)
        if was_approach:
            self._event(f"task {run.name!r}: at the start pose; the task clock starts")
            after_approach()
        elif run.finished:
            self._finish_task(run)
            return
        elif run.next_goal in self.wb.node_names:
            self.ghost_target.set_q(self.wb.nodes[self.wb.node_names[run.next_goal]])
        self._status_plan()

    def _finish_task(self, run: TaskRun) -> None:
        if self.loop and run.start is not None:
            run.restart(self._now())
            self._event(f"task {run.name!r}: loop {run.loops}")
            self._begin(run)
            return
        self._event(f"task {run.name!r}: done")
        self.task = None
        self.plan = None
        self._rest_node = self._node_at(self._arm_state().q)  # the node it rests at (a kinematic arm: exactly)
        self.driver.set_plan(None, seq=self.plan_seq)
        self._post_drawing(None)
        with self.server.atomic():
            self.ghost_target.set_visible(False)
        self._status_plan()

    def _hold(self, why: str) -> None:
        self.driver.set_plan(None, seq=self.plan_seq)
        self.plan = None
        self._rest_node = self._node_at(self._arm_state().q)
        self._event(f"escalation: {why}; holding")
        self._post_drawing(None)

    def _plan_suffix(self, changed: bool) -> str:
        """`` · plan 9 nodes, 3.20 s from graph (new)``, `` · no plan``; with a self-planning driver also
        `` · current at replan 41`` (the newest obstacle event its plan, or having none, accounts for) and
        `` · replanning`` while it works on a newer one (the drawn plan is then the one still flown)."""
        if self.plan is None:
            text = " · no plan" if self.task is not None else ""
        else:
            text = (f" · plan {len(self.plan.nodes)} nodes, {self.plan.duration_s:.2f} s from {self.plan.source}"
                    f"{' (new)' if changed else ''}")
        if self.task is not None:
            world = getattr(self.driver, "plan_world", 0)
            text += f" · current at replan {world}" if world else ""
            if getattr(self.driver, "planning", False):
                text += " · replanning"
        return text

    # ------------------------------------------------------------------------------ task

    def _task_text(self, name: str) -> str:
        try:
            t = self.wb.scene.task(name)
        except ChekhovError:
            return "_no task_"
        goals = " → ".join(f"{g.pose}" + (f" [{g.window[0]:g}, {g.window[1]:g}] s" if g.window else "") for g in t.goals)
        dur = f"[{t.duration[0]:g}, {t.duration[1]:g}] s" if t.duration else "unbounded"
        return f"start **{t.start}** → {goals}  \nduration {dur}"

    def _refresh_task_text(self) -> None:
        self.task_md.content = self._task_text(self.task_dd.value)

    def _run(self, name: str) -> None:
        self.task = run = TaskRun.from_task(self.wb.scene.task(name))
        run.clock0_s = self._now()
        if self.paused:
            self._event("paused: press Pause / resume to start moving")
        self._begin(run)

    def _goto(self, pose: str) -> None:
        self.task = run = TaskRun.go_to(pose)
        run.clock0_s = self._now()
        self._begin(run)

    def _begin(self, run: TaskRun) -> None:
        """Start ``run`` (the current ``self.task``): approach its start pose, or fly its goals from here."""
        if run.phase == "approach" and self._rest_node is not None and self._rest_node == self.wb.node_names.get(run.start):
            run.goal_reached(self._now())  # already at the start pose: the clock starts now
        else:
            self._event(f"task {run.name!r}: " + (f"approaching the start pose {run.start!r}" if run.phase == "approach"
                                                  else f"to {run.next_goal!r}"))
        self._start_executive()
        self._status_plan()

    def _pause(self, paused: bool | None) -> None:
        self.sim.paused = (not self.sim.paused) if paused is None else bool(paused)
        if self.sim.paused and self.sim.running:  # when this job ends the arm stands still on the page too
            deadline = time.monotonic() + 2.0
            while not self.sim.snapshot.paused and time.monotonic() < deadline:
                time.sleep(0.005)
            drawn = self.frame_count
            while self._frame_thread.is_alive() and self.frame_count < drawn + 2 and time.monotonic() < deadline:
                time.sleep(0.005)
        self._event("paused" if self.sim.paused else "resumed")

    def _status_plan(self, changed: bool = True) -> None:
        rep = self.wb.last_report
        head = rep.summary() if rep is not None else "no obstacle events yet"
        self._set_status(head + self._plan_suffix(changed))

    def _on_driver_events(self, events: list[tuple[int, float, DriverEvent]]) -> None:
        for _, at_s, ev in events:
            if ev.kind == "goal":
                self._executive_goal(ev, at_s)
            elif ev.kind == "escalation":
                self._event(f"escalation: {ev.message}")
                self._sync_executive_plan()
            elif ev.kind in ("disturbance", "info"):
                self._event(f"{ev.kind}: {ev.message}")

    def _disturb(self, d) -> None:
        ev = self.driver.apply(d)  # returned, not queued: listed once, here
        self._event(f"{ev.kind}: {ev.message}")

    def _goal_change(self, pose: str) -> None:
        run = self.task
        if run is None or run.next_goal is None or run.phase != "task":
            self._event("goal change: no task goal is being flown to")
            return
        if pose not in self.wb.node_names:
            self._event(f"goal change: no pose named {pose!r}")
            return
        old = run.goals[run.reached]
        run.goals[run.reached] = pose
        self._event(f"goal change: goal {run.reached} {old!r} → {pose!r}")
        self.driver.change_goal(run.reached - self._exec_offset, pose)
        self._sync_executive_plan()
        self._take_driver_events()
        self._status_plan()

    # ------------------------------------------------------------------------------ poses
    # Every authoring action reports its own outcome, on the status line and in the events list: what it did, or
    # why not, in the user's words. Known refusals are worded here (_Refused); any other exception is a bug, so
    # the page says "internal error" and the detail goes to the server's stderr, never to the page.

    def _outcome(self, action: str, job: Callable[[], str]) -> None:
        try:
            text = job()
        except _Refused as why:
            text = f"error: {why}"
        except Exception as err:  # noqa: BLE001 -- reported, with the traceback on stderr
            print(f"chekhov serve: could not {action}: {type(err).__name__}: {err}", file=sys.stderr)
            traceback.print_exc(file=sys.stderr)
            text = f"error: could not {action}: internal error, see the server log"
        self._report(text)

    def _report(self, text: str) -> None:
        text = one_line(text)
        self._set_status(text)
        self._event(text)

    def _authoring(self, on: bool) -> None:
        self._outcome(f"turn the tool gizmo {'on' if on else 'off'}", lambda: self._toggle_gizmo(on))

    def _toggle_gizmo(self, on: bool) -> str:
        self._gizmo_on = bool(on)
        if not on:
            self.tool_gizmo.visible = False
            self.ghost_ik.set_visible(False)
            return "tool gizmo off"
        q = np.array(self._arm_state().q, float)
        tool = self._robot.fk(q)
        self.tool_gizmo.position = tool[:3, 3]
        self.tool_gizmo.wxyz = _wxyz(tool[:3, :3])
        self._ik_q = q
        self._ik_ok = self.wb.is_valid(q)
        self._ik_why, self._ik_detail = (None if self._ik_ok else "collision"), ""
        self.ghost_ik.set_q(q)
        self.ghost_ik.set_color(GHOST_OK if self._ik_ok else GHOST_BAD)
        self.tool_gizmo.visible = True
        self.ghost_ik.set_visible(True)
        self.ik_md.content = self._ik_text()
        if not self._ik_ok:
            return "tool gizmo on: the arm is in collision where it stands; drag the gizmo to a free spot"
        here = self._pose_here(q)
        if here is not None:
            return f"tool gizmo on at the arm's tool, where {here} is; drag it to where the new pose should go"
        return "tool gizmo on: drag it to where the new pose should go, then press Add pre-grasp pose"

    def _ik(self, position, wxyz) -> None:
        try:
            position = self.bounds.check_position("tool gizmo", position)
            wxyz = self.bounds.check_wxyz("tool gizmo", wxyz)
        except ChekhovError as err:  # dragged off the workspace (or junk from a browser): nothing to solve
            why: str | None = "workspace"
            solved, detail = None, one_line(str(err).removeprefix("tool gizmo: "), 120)
        else:
            res = self.wb.ik(position, wxyz, seed_q=self._ik_q if self._ik_q is not None else np.array(self.sim.snapshot.q))
            why = None if res.success else res.reason
            solved = np.array(res.q) if why is None else None
            detail = f"{res.position_error_m * 1e3:.0f} mm short" if why == "unreachable" else ""
        self._ik_ok, self._ik_why, self._ik_detail = why is None, why, detail
        with self.server.atomic():
            if solved is not None:
                self._ik_q = solved
                self.ghost_ik.set_q(self._ik_q)
                self.ghost_ik.set_color(GHOST_OK)
            else:
                self.ghost_ik.set_color(GHOST_BAD)
            self.ik_md.content = self._ik_text()
        self.server.flush()

    def _ik_text(self) -> str:
        """What the Poses folder says about where the tool gizmo is."""
        if self._ik_why is not None:
            detail = f" ({self._ik_detail})" if self._ik_detail else ""
            return f"**{_IK_WHY[self._ik_why]}**{detail}; the ghost shows the last reachable pose"
        q = self._ik_q
        assert q is not None  # no reason recorded: _ik or _toggle_gizmo solved a q
        here = self._pose_here(q)
        if here is not None:
            return f"reachable, but {here} is already here: drag the gizmo to a new spot"
        return f"reachable: q = [{', '.join(f'{v:.2f}' for v in q)}]"

    def _pose_here(self, q) -> str | None:
        """``pose "home"`` (or ``a roadmap node``) when a node sits within SAME_POSE_RAD of ``q``, else None."""
        d = np.abs(self.wb.nodes - np.asarray(q, float)).max(axis=1)
        alive = np.asarray(self.wb.graph.alive)
        d[~alive[: len(d)]] = np.inf
        i = int(np.argmin(d))
        if d[i] > SAME_POSE_RAD:
            return None
        name = next((n for n, v in self.wb.node_names.items() if v == i), None)
        return f'pose "{name}"' if name is not None else "a roadmap node"

    def _scene_pose_names(self) -> set[str]:
        return {p.name for p in self.wb.scene.poses} | set(self.wb.node_names)

    def _new_name(self, what: str, raw) -> str:
        """``raw`` as a pose name, or _Refused saying what is wrong with it."""
        try:
            name = self.bounds.check_name(what, raw)
        except ChekhovError as err:
            raise _Refused(str(err)) from None
        try:
            Pose(name, q=(0.0,) * NDOF)  # the scene's own rule for names
        except SceneError as err:
            raise _Refused(f"{what}: {getattr(err, 'problem', err)}") from None
        return name

    def _add_pose(self, name: str) -> None:
        self._outcome("add pose", lambda: self._try_add_pose(name))

    def _try_add_pose(self, raw) -> str:
        name = self._new_name("cannot add pose", raw)
        what = f'cannot add pose "{name}"'
        if name in self._scene_pose_names():
            raise _Refused(f"{what}: that name is taken; pick another")
        try:
            self.bounds.check_pose_count(len(self.wb.node_names), what)
        except ChekhovError as err:
            raise _Refused(str(err)) from None
        if not self._gizmo_on or self._ik_q is None:
            raise _Refused(f"{what}: turn on the tool gizmo and drag it to where the pose should be")
        if not self._ik_ok:
            assert self._ik_why is not None  # every path that clears _ik_ok records why
            raise _Refused(f"{what}: {_IK_WHY[self._ik_why]}; drag the gizmo back until the ghost is green")
        here = self._pose_here(self._ik_q)
        if here is not None:
            raise _Refused(f"{what}: {here} is already here; drag the tool gizmo to a new spot first")
        try:
            rep = self.wb.add_pose(name, self._ik_q, same_rad=SAME_POSE_RAD)
        except PlanningError as err:
            if err.reason in _ADD_WHY:
                raise _Refused(f"{what}: {_ADD_WHY[err.reason]}") from None
            raise
        self._poses_changed(select=name)
        self.pose_name.value = self._free_pose_name()  # type: ignore[misc]  # viser puts a method between value getter and setter
        return f'added pose "{name}" ({len(rep.edges)} edges to the roadmap, {rep.seconds * 1e3:.0f} ms)'

    def _free_pose_name(self) -> str:
        taken, k = self._scene_pose_names(), 1
        while f"pose{k}" in taken:
            k += 1
        return f"pose{k}"

    def _rename_pose(self, old: str, new: str) -> None:
        self._outcome("rename pose", lambda: self._try_rename_pose(old, new))

    def _try_rename_pose(self, old: str, raw) -> str:
        if old not in self._scene_pose_names():
            raise _Refused(f"cannot rename: there is no pose {_quoted(old)}")
        what = f'cannot rename pose "{old}"'
        new = self._new_name(what, raw)
        if new == old:
            raise _Refused(f"{what}: it already has that name")
        if new in self._scene_pose_names():
            raise _Refused(f'{what} to "{new}": that name is taken; pick another')
        self.wb.rename_pose(old, new)
        if self.task is not None:
            self.task.rename(old, new)
        self._poses_changed(select=new)
        return f'renamed pose "{old}" to "{new}"'

    def _delete_pose(self, name: str) -> None:
        self._outcome("delete pose", lambda: self._try_delete_pose(name))

    def _try_delete_pose(self, name: str) -> str:
        if name not in self._scene_pose_names():
            raise _Refused(f"cannot delete: there is no pose {_quoted(name)}")
        what = f'cannot delete pose "{name}"'
        if self.task is not None and (name in self.task.goals or name == self.task.start):
            raise _Refused(f"{what}: the running task goes there; let it finish first")
        users = self._pose_users(name)
        if users:
            more = f" and {len(users) - 3} more" if len(users) > 3 else ""
            raise _Refused(f"{what}: it is used by {', '.join(users[:3])}{more}")
        self.wb.remove_pose(name)
        self._poses_changed()
        return f'deleted pose "{name}"'

    def _pose_users(self, name: str) -> list[str]:
        scene = self.wb.scene
        users = [f'task "{t.name}"' for t in scene.tasks if t.start == name or any(g.pose == name for g in t.goals)]
        users += [f'scenario "{s.name}"' for s in scene.scenarios
                  if any(isinstance(d, GoalChange) and d.pose == name for d in s.disturbances)]
        return users

    def _save(self, path) -> None:
        self._outcome("save the scene", lambda: self._try_save(path))

    def _try_save(self, path) -> str:
        try:
            target = save_target(path, self.scene_dir, self.scene_file)
        except ChekhovError as err:
            raise _Refused(f"cannot save: {str(err).removeprefix('save: ')}") from None
        # save_scene warns when it could not keep the file's comments; the user should hear of it here. (The worker
        # is the only thread that saves; a warning another thread raises meanwhile is passed on below as well.)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            try:
                saved = self.wb.save_scene(target)
            except SceneError as err:
                problem = getattr(err, "problem", str(err))
                if problem.startswith("internal error"):
                    raise
                field = f"{err.field}: " if err.field else ""
                raise _Refused(f"cannot save {target.name}: {field}{problem}") from None
        lost = [w for w in caught if "comments and layout not kept" in str(w.message)]
        for w in caught:
            print(f"chekhov serve: {w.category.__name__}: {w.message}", file=sys.stderr)
        self.save_md.content = f"saved {saved.path}"
        note = " (its comments could not be kept, see the server log)" if lost else ""
        return f"saved the scene to {target.name}{note}"

    def _poses_changed(self, select: str | None = None) -> None:
        poses = self._pose_names()
        state = self._roadmap_state()  # computed before the atomic block, which holds back every send
        tasks = [t.name for t in self.wb.scene.tasks] or ["(none)"]
        task_text = self._task_text(self.task_dd.value)
        with self.server.atomic():
            self.roadmap.rebuild(*state)
            for dd in (self.goto_dd, self.change_dd, self.pose_dd):
                dd.options = poses or ["(none)"]
            if select in poses:
                self.pose_dd.value = select  # type: ignore[misc]  # viser puts a method between value getter and setter
            self.task_dd.options = tasks
            self.task_md.content = task_text

    def _pose_names(self) -> list[str]:
        return sorted(self.wb.node_names)

    def _roadmap_state(self) -> tuple:
        wb = self.wb
        xyz = self._robot.fk_batch(wb.nodes, "tool")[:, :3, 3]
        return xyz, wb.edges, np.asarray(wb.graph.alive), wb.node_names, wb.blocked_edges()

    def _rebuild_roadmap(self) -> None:
        self.roadmap.rebuild(*self._roadmap_state())

    def _refresh_box_dropdown(self, select: str | None = None) -> None:
        names = sorted(self.wb.obstacles) or ["(none)"]
        self.box_dd.options = names
        if select in names:
            self.box_dd.value = select  # type: ignore[misc]  # viser puts a method between value getter and setter

    def _apply_visibility(self) -> None:
        self.roadmap.set_visible(bool(self.show_roadmap.value))
        self._tube_on = bool(self.show_tube.value)  # the plan view belongs to the frame loop: it applies this
        if not self._frame_thread.is_alive():
            self.plan_view.set_tube_visible(self._tube_on)

    # ------------------------------------------------------------------------------ text and figures

    def _set_status(self, text: str) -> None:
        self.status_text = text
        self.status_md.content = text

    def _event(self, text: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        self.events.appendleft(f"{stamp} {text}")
        if hasattr(self, "events_md"):
            self.events_md.content = "\n".join(f"- {e}" for e in self.events)

    def _refresh_figures(self) -> None:
        m = self.metrics
        seq = np.asarray(m.seq[-HISTORY:], float)
        self.fig_latency.data = (seq, np.asarray(m.update_ms[-HISTORY:]), np.asarray(m.ui_ms[-HISTORY:]))
        self.fig_edges.data = (seq, np.asarray(m.edges_changed[-HISTORY:], float))
        if m.arrivals:
            a = np.asarray(m.arrivals[-HISTORY:], float)
            self.fig_arrival.data = (a[:, 0], a[:, 1], a[:, 2])

    # ================================================================================ frame loop

    def _frame_loop(self) -> None:
        period = 1.0 / self.frame_hz
        next_t = time.perf_counter()
        window_t, window_n = next_t, 0
        while not self._stop.is_set():
            now = time.perf_counter()
            try:
                self._draw(self.sim.snapshot)
            except Exception as err:  # keep drawing; the failure is listed with the events
                self._job_failed(err)
            window_n += 1
            if now - window_t >= 1.0:
                self.frame_rate_hz = window_n / (now - window_t)
                window_t, window_n = now, 0
                self.perf_md.content = self._perf_text()
            next_t += period
            sleep = next_t - time.perf_counter()
            if sleep > 0:
                self._stop.wait(sleep)
            else:
                next_t = time.perf_counter()

    def _perf_text(self) -> str:
        snap = self.sim.snapshot
        behind = (f"sim fell behind {snap.behind}× ({snap.dropped_s:.2f} s not simulated)" if snap.behind
                  else "sim in real time")
        text = (f"{self.frame_rate_hz:.0f} frames/s · {behind} · driver: {self.driver.name} · "
                f"clients: {len(self.server.get_clients())}")
        stats = getattr(self.driver, "replan_stats", None)
        if stats is not None:
            st = stats()
            text += (f" · replans off the sim lock {st['served']}, under it {st['under_lock'] + st['in_step_plans']}"
                     f" ({st['in_step_s']:.2f} s)")
        return text

    def tick(self, dt_s: float) -> np.ndarray:
        """One frame with the sim stepped by the caller: advance the sim by ``dt_s`` (0 while paused) in this
        thread, then draw it as the frame loop would. With ``frame_loop=False`` tests and scripts call this; with
        the frame loop running the sim thread owns the clock and this must not be called."""
        if self.sim.running:
            raise RuntimeError("tick: the sim thread is running (frame_loop=True); it steps the driver itself")
        snap = self.sim.advance(dt_s)
        self._draw(snap)
        return np.array(snap.q)

    def _draw(self, snap: SimSnapshot) -> None:
        """Draw one snapshot (arm, active segment, the newest plan drawing, tracking figure) and hand its new
        events and plan changes to the worker. Runs on the frame loop (or in ``tick``)."""
        run = self.task
        number, drawing = self._drawing
        with self.server.atomic():
            self.arm.set_q(snap.q)
            if number != self._drawn:
                self._drawn = number
                if drawing is None:
                    self.plan_view.clear()
                else:
                    self.plan_view.apply(drawing)
            self.plan_view.set_active(snap.segment if snap.running else -1)
            if self.plan_view.tube_wanted != self._tube_on:
                self.plan_view.set_tube_visible(self._tube_on)
            if run is not None and snap.running and not snap.paused and snap.sim_s - self._track_t >= 0.2:
                self._track_t = snap.sim_s
                m = self.metrics
                m.track_t.append(run.clock(snap.sim_s))
                m.track_err.append(snap.tracking_error_rad)
                self.fig_track.data = (np.asarray(m.track_t, float), np.asarray(m.track_err, float))
        self.frame_count += 1
        if snap.event_count > self._events_seen:
            self.worker.submit(self._consume_events, key="driver-events")
        if snap.plan_id != self._plan_id_seen:
            self._plan_id_seen = snap.plan_id
            self.worker.submit(self._sync_executive_plan_job, key="sync-plan")  # the executive replanned
        if snap.planning != self._planning_seen:
            self._planning_seen = snap.planning
            if not snap.planning:
                self.worker.submit(self._status_after_replan, key="status")
        if self._figures_dirty and time.perf_counter() - self._figures_t >= FIGURES_EVERY_S:
            self._figures_dirty = False
            self._figures_t = time.perf_counter()
            self.worker.submit(self._refresh_figures, key="figures")

    def _post_drawing(self, drawing: PlanDrawing | None) -> None:
        """Hand a plan drawing (None: no plan) to the frame loop, which applies the newest one it finds; without
        a frame loop apply it here (the worker is then the only thread drawing the plan)."""
        self._drawing = (self._drawing[0] + 1, drawing)
        if not self._frame_thread.is_alive():
            with self.server.atomic():
                self._drawn = self._drawing[0]
                if drawing is None:
                    self.plan_view.clear()
                else:
                    self.plan_view.apply(drawing)

    def _consume_events(self) -> None:
        """Worker: the driver events of the latest snapshot that were not handled yet, in order."""
        snap = self.sim.snapshot
        new, lost = snap.events_after(self._events_seen)
        if lost:
            self._lost_events += lost
            self._event(f"internal: {lost} driver events were not kept long enough to be listed")
        if new:
            self._events_seen = new[-1][0]
            self._on_driver_events(new)

    def _now(self) -> float:
        """Sim seconds now (the task clock's time base)."""
        return self.sim.snapshot.sim_s

    def _task_time(self) -> float:
        return self.task.clock(self._now()) if self.task is not None else 0.0

    # ================================================================================ helpers

    def _node_at(self, q, tol_rad: float = 1e-6) -> int | None:
        d = np.abs(self.wb.nodes - np.asarray(q, float)).max(axis=1)
        alive = np.asarray(self.wb.graph.alive)
        d[~alive[: len(d)]] = np.inf
        i = int(np.argmin(d))
        return i if d[i] <= tol_rad else None


def _wxyz(R: np.ndarray) -> tuple[float, float, float, float]:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, float).reshape(9))
    w, x, y, z = (float(v) for v in q)
    return w, x, y, z


def host_warning(host: str) -> str | None:
    """One line to print when the page is reachable beyond this machine (it has no authentication)."""
    if host in LOCAL_HOSTS:
        return None
    try:
        if ipaddress.ip_address(host).is_loopback:  # 127.0.0.0/8, ::1
            return None
    except ValueError:  # a host name other than localhost: it may resolve to any interface
        pass
    return (f"warning: --host {host} exposes the workbench to the network; anyone who can reach it can move "
            "obstacles and save the scene (no authentication)")
