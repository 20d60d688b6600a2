"""The World: movable obstacles, what each one blocks, validity, and the reports of its changes.

Every add / move / remove turns into the delta of edges entering or leaving that obstacle's blocked set, then the
active goal's exact path, then (on a background thread by default) the all-pairs restore, each timed in the
returned ``UpdateReport``. Subscribers (the plant, the views) hear of each change once it is applied. The World
owns the obstacles; planners read them through it and never keep a copy (OMPL's split: a planner never owns the
world).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from .live import LiveRoadmap

if TYPE_CHECKING:
    from ..collision import BoxProbe

#: A start may penetrate an obstacle this deep [m] and still be planned from, backing out (a shove left the arm
#: resting on the table: refusing it would strand the arm there; MuJoCo's resting contacts are < 1 mm deep).
START_TOUCH_M = 0.005
#: The background restore starts once obstacles have been still this long [s]: during a drag (an event every
#: frame) the events keep the CPU, and one restore then covers the whole burst.
RESTORE_QUIET_S = 0.02


class RestoreMode(StrEnum):
    """When the all-pairs table catches up with an obstacle event. ``background`` (default): on a worker thread,
    so an obstacle call returns after detection and the active path; ``inline``: inside the obstacle call (the
    call's ``UpdateReport.restore_s`` times it); ``manual``: only when ``restore_all_pairs`` is called. Until it
    has caught up, plans take the single-pair answer on the current weights (exact, never waiting)."""

    BACKGROUND = "background"
    INLINE = "inline"
    MANUAL = "manual"


class ObstacleEvent(StrEnum):
    ADD = "add"
    MOVE = "move"
    REMOVE = "remove"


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


Subscriber = Callable[[UpdateReport], None]


@dataclass(frozen=True, eq=False)
class WorldView:
    """The movable obstacles at one obstacle event (``seq``), taken under the lock: what a plan computed without
    the lock is checked against (``World.checker_for``)."""

    seq: int
    obstacles: dict[str, Any]


def world_bounds(box, margin_m: float) -> tuple[np.ndarray, np.ndarray]:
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


class World:
    """The movable obstacles over one live roadmap, and validity against them plus the static scene."""

    def __init__(self, live: LiveRoadmap, restore: RestoreMode = RestoreMode.BACKGROUND):
        from ..collision import CollisionChecker

        self._live = live
        scene, roadmap = live.scene, live.roadmap
        self.restore_mode = RestoreMode(restore)

        def checker():
            return CollisionChecker(live.robot, scene.static, (), margin_m=live.margin_m,
                                    base_dir=scene.path.parent if scene.path else None,
                                    allowed_self_pairs=roadmap.meta.get("allowed_self_pairs"))

        self.static = checker()  # compiled edges and authored poses: the static scene only
        self._checker = checker()  # plans and is_valid: plus the movable obstacles (synced lazily)
        self._obstacles: dict[str, Any] = {}
        self._dirty: set[str] = set()  # obstacles the validity checker has not caught up with (synced on use)
        self._mark = np.zeros(0, bool)  # scratch for _difference (all False between calls)
        self.blocked_by: dict[str, np.ndarray] = {}
        self._seq = 0
        self.active: tuple[int, int] | None = None
        self.last_report: UpdateReport | None = None
        self._restoring = False  # a restore thread is running (read and written under the lock)
        self._last_event_t = 0.0
        self.last_restore_s: float | None = None  # seconds of the last background restore
        self._box_probe: BoxProbe | None = None  # built on the first collides()
        self._subscribers: list[Subscriber] = []
        self._make_checker = checker
        self._local = threading.local()  # per planning thread: its own checker (coal data is not thread-safe)

    # ------------------------------------------------------------------ read access

    @property
    def obstacles(self) -> dict[str, Any]:
        return dict(self._obstacles)

    def subscribe(self, fn: Subscriber) -> Callable[[], None]:
        """Call ``fn(report)`` after every obstacle change, outside the lock, in event order; returns the
        unsubscribe function. The plant mirrors boxes this way, the views redraw the delta."""
        with self._live.lock:
            self._subscribers.append(fn)

        def unsubscribe() -> None:
            with self._live.lock:
                if fn in self._subscribers:
                    self._subscribers.remove(fn)
        return unsubscribe

    def synced(self):
        """The validity checker with the current obstacles (updated lazily: an obstacle event does not wait for it).
        Call under the lock."""
        if self._dirty:
            have = self._checker.movable
            for name in sorted(self._dirty):
                box = self._obstacles.get(name)
                if box is None:
                    if name in have:
                        self._checker.remove_obstacle(name)
                elif name in have and tuple(have[name].size) == tuple(box.size):
                    self._checker.move_obstacle(name, box.position, box.wxyz)
                elif name in have:  # resized (a moving box's sweep): the checker's shape must change with it
                    self._checker.remove_obstacle(name)
                    self._checker.add_obstacle(box)
                else:
                    self._checker.add_obstacle(box)
            self._dirty.clear()
        return self._checker

    @property
    def seq(self) -> int:
        """The number of obstacle events applied so far."""
        return self._seq

    def view(self) -> WorldView:
        """The obstacles of now, for a plan computed without the lock. Call under the lock."""
        return WorldView(self._seq, dict(self._obstacles))

    def checker_for(self, view: WorldView):
        """This thread's own validity checker, synced to ``view``'s obstacles (no lock needed: nobody else uses
        it). Built once per thread; a sync moves only the boxes that differ (O(1) each, a rebuild per add/remove)."""
        local = self._local
        chk = getattr(local, "checker", None)
        if chk is None:
            chk = local.checker = self._make_checker()
        have = chk.movable
        for name in [n for n in have if n not in view.obstacles]:
            chk.remove_obstacle(name)
        for name, box in view.obstacles.items():
            old = have.get(name)
            if old is None:
                chk.add_obstacle(box)
            elif old is not box and old != box:
                if tuple(old.size) != tuple(box.size):
                    chk.remove_obstacle(name)
                    chk.add_obstacle(box)
                else:
                    chk.move_obstacle(name, box.position, box.wxyz)
        return chk

    def is_valid(self, q) -> bool:
        """Collision-free with the margin against the static scene and the current obstacles."""
        with self._live.lock:
            return bool(self.synced().is_valid(q))

    def is_valid_batch(self, Q) -> np.ndarray:
        with self._live.lock:
            return self.synced().is_valid_batch(Q)

    def clearance(self, q) -> float:
        with self._live.lock:
            return float(self.synced().clearance(q))

    def segment_ok(self, S: np.ndarray, relax_start: bool = False, checker=None) -> bool:
        """All check configurations valid with the margin; with ``relax_start`` a leading run inside the margin
        band is accepted while its clearance is positive and does not shrink (the motion backs out of the band).
        Call under the lock, after ``synced`` (or give a ``checker_for`` checker: no lock needed)."""
        checker = self._checker if checker is None else checker
        if not relax_start:
            return checker.all_valid(S)  # one kernel call, stopping at the first invalid configuration
        ok = checker.is_valid_batch(S)
        if ok.all():
            return True
        if ok[0]:
            return False
        lead = int(np.argmax(ok)) if ok.any() else len(ok)
        if not ok[lead:].all():
            return False
        c = checker.clearance_batch(S[:lead])
        if not (np.all(c > -START_TOUCH_M) and np.all(np.diff(c) >= -1e-6)):
            return False
        return all(checker.self_collision_free(q) for q in S[:lead])  # the relaxation is for obstacles only

    def segment_clear(self, S: np.ndarray, *, from_start: bool = False) -> bool:
        """Are the check configurations ``S`` of a local tube clear of the current world (with the margin)?
        ``from_start``: ``S[0]`` is where the arm is, and the motion may back out of the margin band (the rule
        off-graph starts are planned by)."""
        with self._live.lock:
            self.synced()
            return self.segment_ok(np.asarray(S, float), relax_start=from_start)

    def collides(self, box, Q) -> np.ndarray:
        """Which configurations of Q come within the margin of ``box``: one kept kernel probe per World (an
        ObstacleProbe costs ~5 ms to build), coal for what it leaves undecided."""
        if self._box_probe is None:
            from ..collision import BoxProbe

            self._box_probe = BoxProbe(self._live.robot, self._live.margin_m)
        return self._box_probe.collides(box, Q)

    def blockers(self, S: np.ndarray) -> int:
        """How many current obstacles touch the check configurations S (a new edge's blocking count)."""
        return sum(bool(self.collides(b, S).any()) for b in self._obstacles.values())

    def note_new_edges(self, ids, samples_of: Callable[[int], np.ndarray]) -> None:
        """Record which current obstacles block freshly added edges (so their removal frees them)."""
        for name, box in self._obstacles.items():
            hit = [int(e) for e in ids if self.collides(box, samples_of(int(e))).any()]
            if hit:
                self.blocked_by[name] = np.union1d(self.blocked_by[name], hit)
        self.schedule_restore()  # the new vertex's edges are pending

    # ------------------------------------------------------------------ changes

    def add_obstacle(self, box) -> UpdateReport:
        with self._live.lock:
            if box.name in self._obstacles:
                raise ValueError(f"name: a movable obstacle {box.name!r} already exists")
            report = self._place(box, ObstacleEvent.ADD)
        self._notify(report)
        return report

    def move_obstacle(self, name: str, position, wxyz=(1.0, 0.0, 0.0, 0.0), *, size=None) -> UpdateReport:
        """Move box ``name`` (and resize it when ``size`` is given: a moving box is planned around as the volume
        it will sweep, ``executive.session``)."""
        with self._live.lock:
            old = self._get(name)
            new = replace(old, position=tuple(position), wxyz=tuple(wxyz))
            if size is not None:
                new = replace(new, size=tuple(size))
            report = self._place(new, ObstacleEvent.MOVE)
        self._notify(report)
        return report

    def remove_obstacle(self, name: str) -> UpdateReport:
        with self._live.lock:
            self._get(name)
            t0 = time.perf_counter()
            before = self.blocked_by.pop(name)
            del self._obstacles[name]
            self._dirty.add(name)
            delta = self._live.graph.change(np.zeros(0, np.int64), before)
            report = self._after(t0, ObstacleEvent.REMOVE, name, delta, 0)
        self._notify(report)
        return report

    def _notify(self, report: UpdateReport) -> None:
        for fn in list(self._subscribers):
            fn(report)

    def _get(self, name: str):
        if name not in self._obstacles:
            have = ", ".join(sorted(self._obstacles)) or "none"
            raise ValueError(f"name: no movable obstacle {name!r} (have: {have})")
        return self._obstacles[name]

    def _place(self, box, event: ObstacleEvent) -> UpdateReport:
        t0 = time.perf_counter()
        now = self.detect(box)
        before = self.blocked_by.get(box.name, np.zeros(0, np.int64))
        entering, leaving = self._difference(now, before)
        self.blocked_by[box.name] = now
        self._obstacles[box.name] = box
        self._dirty.add(box.name)
        delta = self._live.graph.change(entering, leaving)
        return self._after(t0, event, box.name, delta, len(now))

    def _difference(self, now: np.ndarray, before: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(now - before, before - now) for unique edge-id arrays, by marking a scratch mask: O(|now| + |before|),
        where two np.setdiff1d (sorts) cost 0.12-0.15 ms on the thousands of edges a cube blocks."""
        m = len(self._live.graph.edges)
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

    def detect(self, box) -> np.ndarray:
        """Directed edge ids ``box`` blocks: the swept-volume index for compiled edges, the kernel probe (coal where
        it is undecided) for added ones near the box, all of them in one probe call."""
        live = self._live
        ids = live.roadmap.blocked_by(box, live.robot)
        if live.extra.samples:
            from ..collision.checker import MIN_SECURITY_MARGIN_M

            lo, hi = world_bounds(box, max(live.margin_m, MIN_SECURITY_MARGIN_M))
            near = live.extra.candidates(lo, hi)
            if near:
                S = [live.extra.samples[e] for e in near]  # every edge has >= 2 check configurations
                hit = self.collides(box, np.concatenate(S))
                per_edge = np.logical_or.reduceat(hit, np.r_[0, np.cumsum([len(s) for s in S])[:-1]])
                extra = [e for e, h in zip(near, per_edge) if h]
                if extra:
                    ids = np.union1d(ids, np.array(extra, np.int64))
        return np.asarray(ids, np.int64)

    def _after(self, t0: float, event: ObstacleEvent, name: str, delta, candidates: int) -> UpdateReport:
        graph = self._live.graph
        t1 = time.perf_counter()
        path = cost = None
        if self.active is not None:
            cost, edges = graph.shortest(*self.active)
            path = self._live.path_nodes(self.active[0], edges) if math.isfinite(cost) else []
        t2 = time.perf_counter()
        self._last_event_t = time.perf_counter()
        restore = self.schedule_restore()
        self._seq += 1
        self.last_report = UpdateReport(self._seq, str(event), name, delta.blocked, delta.freed, t1 - t0, t2 - t1,
                                        restore, path, cost, candidates)
        return self.last_report

    def set_active(self, start, goal) -> None:
        """The start/goal pair whose exact path every obstacle event recomputes first (None clears it)."""
        with self._live.lock:
            if goal is None:
                self.active = None
                return
            self.active = (self._live.node_id(start, "start"), self._live.node_id(goal, "goal"))

    def forget_node(self, v: int) -> None:
        """A removed vertex is no longer the active pair's end; the all-pairs table takes its removal in."""
        if self.active is not None and v in self.active:
            self.active = None
        self.schedule_restore()

    def schedule_restore(self) -> float | None:
        """After a change of the graph (an obstacle event, a vertex added or removed): the all-pairs restore, in the
        call (``RestoreMode.INLINE``, its seconds) or on the background worker. A vertex change only marks its edges
        pending, so without this the lookups would stay on the single-pair search until the next obstacle event.
        Call under the lock."""
        graph = self._live.graph
        if self.restore_mode == RestoreMode.INLINE:
            return graph.restore()
        if self.restore_mode == RestoreMode.BACKGROUND and graph.pending and not self._restoring:
            self._restoring = True
            threading.Thread(target=self._restore_loop, name="chekhov-restore", daemon=True).start()
        return None

    def restore_all_pairs(self) -> float:
        """Bring the all-pairs table up to date now (waiting for a background restore first); returns the seconds of
        the part done here (0 when nothing was pending)."""
        with self._live.lock:
            return self._live.graph.restore()

    def _restore_loop(self) -> None:
        """The background restorer: snapshot the pending edges under the lock, update the APSP without it (events
        go on meanwhile), then clear what did not change again; until nothing is pending."""
        lock = self._live.lock
        while True:
            wait = self._last_event_t + RESTORE_QUIET_S - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
                continue
            with lock:
                graph = self._live.graph
                job = graph.begin_restore()
                if job is None and not graph.pending:
                    self._restoring = False
                    return
            if job is None:  # a caller is restoring synchronously right now: let it finish
                time.sleep(0.001)
                continue
            graph.run_restore(job)
            with lock:
                graph.finish_restore(job)
                self.last_restore_s = job.seconds

    # ------------------------------------------------------------------ undo points

    def state(self) -> dict[str, Any]:
        return {"obstacles": self._obstacles, "blocked_by": self.blocked_by, "active": self.active}

    def set_state(self, state: dict[str, Any]) -> None:
        self._dirty |= set(self._obstacles) | set(state["obstacles"])
        self._obstacles, self.blocked_by, self.active = state["obstacles"], state["blocked_by"], state["active"]
