"""The Qualitative Control Plan (paper §3): a node path, one flow tube per segment, and a schedule.

The plan is a value: the executive flies it segment by segment, the UI draws it, tests sample it. Targets
t_1..t_K lie inside each tube's duration set D_j and meet the task's [d_min, d_max] and any absolute
windows; ``sample`` evaluates the certified references (from rest at each waypoint) at those durations.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from enum import StrEnum

import numpy as np

from ..errors import PlanningError
from ..robot.limits import NDOF
from ..tubes import FlowTube, reference, sample_reference
from .schedule import Schedule, SegmentBounds, Windows, schedule

Duration = float | tuple[float, float] | None


class PlanSource(StrEnum):
    """Where a plan's motion came from, shown to the user (status line, run report): a graph answer, one with
    shortcut local tubes, a sampling-planner fallback (the graph had no unblocked path), or a graph answer that
    uses nodes learned from an earlier fallback."""

    GRAPH = "graph"
    GRAPH_SHORTCUT = "graph+shortcut"
    FALLBACK = "fallback"
    LEARNED = "learned"


@dataclass(frozen=True, eq=False)
class Plan:
    """``nodes[k]`` is the roadmap node of waypoint k (-1 off the graph); ``edge_ids[j]`` is -1 for a local tube."""

    nodes: tuple[int, ...]
    waypoints: np.ndarray
    tubes: tuple[FlowTube, ...]
    edge_ids: tuple[int, ...]
    durations: SegmentBounds
    schedule: Schedule
    cost: float
    objective: str = "duration"
    goal: str = ""
    goal_events: tuple[int, ...] = ()
    source: PlanSource = PlanSource.GRAPH

    @property
    def n_segments(self) -> int:
        return len(self.tubes)

    @property
    def start_s(self) -> float:
        return float(self.schedule.times_s[0])

    @property
    def end_s(self) -> float:
        return float(self.schedule.times_s[-1])

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def references(self) -> tuple:
        """One reference per segment, from rest at waypoint j to rest at j+1, lasting the scheduled duration."""
        return self._references

    @cached_property
    def _references(self) -> tuple:
        # derived from the fields alone, built on first use (the facade never pays for it); a frozen dataclass
        # keeps it in the instance dict, so a Plan made by ``with_schedule`` or ``replace`` starts without it
        d = self.schedule.durations_s
        return tuple(reference(tube, np.concatenate([self.waypoints[j], np.zeros(NDOF)]), float(d[j]))
                     for j, tube in enumerate(self.tubes))

    def with_schedule(self, schedule: Schedule) -> Plan:
        """The same path flown at another schedule (a reschedule): a new value, the references rebuilt."""
        if len(schedule.durations_s) != self.n_segments:
            raise ValueError(f"schedule: {len(schedule.durations_s)} segments for a plan of {self.n_segments}")
        return replace(self, schedule=schedule)

    def segment_at(self, t_s: float) -> int:
        """Index of the segment active at absolute time t (clamped to the first / last)."""
        if not self.tubes:
            return 0
        j = int(np.searchsorted(self.schedule.times_s, t_s, side="right")) - 1
        return min(max(j, 0), self.n_segments - 1)

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(times (m,), q (m, 7)) of the reference every ``dt`` seconds from start to end, end included."""
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a positive number of seconds (got {dt!r})")
        times = np.arange(self.start_s, self.end_s, dt)
        times = np.append(times, self.end_s)
        return times, self.at(times)[0]

    def at(self, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) of the reference at absolute ``times``; before the start / after the end it rests."""
        times = np.asarray(times, float).reshape(-1)
        q = np.repeat(self.waypoints[-1][None], len(times), 0)
        qd, qdd = np.zeros_like(q), np.zeros_like(q)
        if not self.tubes:
            return q, qd, qdd
        ev = self.schedule.times_s
        seg = np.clip(np.searchsorted(ev, times, side="right") - 1, 0, self.n_segments - 1)
        refs = self.references()
        for j in np.unique(seg):
            m = seg == j
            q[m], qd[m], qdd[m] = sample_reference(refs[j], times[m] - ev[j])
        return q, qd, qdd


def total_window(duration: Duration) -> tuple[float, float] | None:
    """``duration``: None, d_max (seconds), or (d_min, d_max)."""
    if duration is None:
        return None
    if isinstance(duration, bool):  # an int to Python, not a duration
        raise ValueError(f"duration: expected seconds or (d_min, d_max), got {duration!r}")
    if isinstance(duration, (int, float)):
        lo, hi = 0.0, float(duration)
    else:
        try:
            lo, hi = (float(x) for x in duration)
        except (TypeError, ValueError):
            raise ValueError(f"duration: expected seconds or (d_min, d_max), got {duration!r}") from None
    if not (math.isfinite(lo) and lo >= 0 and hi >= lo):
        raise ValueError(f"duration: need 0 <= d_min <= d_max (got {lo}, {hi})")
    return lo, hi


def event_windows(n_events: int, windows: Mapping | None, names: Sequence[str], start_s: float) -> Windows | None:
    """Absolute windows keyed by event index or waypoint name (its first visit), offsets from ``start_s``."""
    if not windows:
        return None
    by_index: dict[int, tuple[float, float]] = {}
    labels: dict[int, str] = {}
    for key, win in windows.items():
        if isinstance(key, str):
            if key not in names:
                raise PlanningError(f"windows: {key!r} is not on the plan's path ({', '.join(n for n in names if n)})",
                                    reason="window_infeasible")
            k = names.index(key)
        else:
            k = int(key)
        try:
            lo, hi = (float(x) for x in win)
        except (TypeError, ValueError):
            raise ValueError(f"windows[{key!r}]: expected (earliest_s, latest_s), got {win!r}") from None
        by_index[k] = (start_s + lo, start_s + hi)
        labels[k] = names[k] if k < len(names) else ""
    return Windows.from_mapping(n_events, by_index, labels)


def make_plan(nodes: Sequence[int], waypoints: np.ndarray, tubes: Sequence[FlowTube], edge_ids: Sequence[int],
              cost: float, *, objective: str = "duration", goal: str = "", names: Sequence[str] = (),
              duration: Duration = None, windows: Mapping | None = None, start_s: float = 0.0,
              preferred_s: Sequence[float] | None = None, source: PlanSource = PlanSource.GRAPH,
              goal_events: Sequence[int] = (), speed: float = 1.0) -> Plan:
    """Schedule the segments' duration sets against the task constraints (PlanningError when infeasible);
    ``speed`` scales the default preferences (``schedule.preferred_durations``) as a velocity scaling."""
    lo = np.array([t.duration_bounds[0] for t in tubes], float)
    hi = np.array([t.duration_bounds[1] for t in tubes], float)
    bounds = SegmentBounds(lo, hi)
    names = list(names) or [""] * len(waypoints)
    total = total_window(duration)
    sched = schedule(bounds, start_s=start_s, windows=event_windows(len(waypoints), windows, names, start_s),
                     total_s=total, preferred_s=preferred_s, speed=speed)
    return Plan(tuple(int(v) for v in nodes), np.asarray(waypoints, float), tuple(tubes), tuple(int(e) for e in edge_ids),
                bounds, sched, float(cost), objective, goal, tuple(int(k) for k in goal_events), PlanSource(source))
