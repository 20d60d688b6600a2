"""Chain STN scheduler: minimal event windows, dispatch by preference, rescheduling.

A plan is a chain of n tube segments between events t_0..t_n. Segment j (1-based, stored at
index j-1) takes t_j - t_{j-1} in D_j = [l_j, u_j], the tube's controllable durations. An event
may carry an absolute window t_k in [a_k, b_k], and the task total d_min <= t_n - t_0 <= d_max is
a window on t_n. A chain with unary windows is a tree, so one forward and one backward
arc-consistency pass give the *minimal* windows: every time inside a window extends to a full
schedule, hence dispatching event by event never backtracks. ``minimal_network`` is the general
distance-graph form (Floyd-Warshall) for small DAGs; tests use it as the independent oracle.

The planner calls ``schedule``; the executive calls ``reschedule`` with the events already reached
fixed and the state-dependent bound now + T_min(x_now) on the current segment. Infeasibility
raises ``PlanningError`` with reason ``deadline_too_short``, ``deadline_too_long`` or
``window_infeasible`` (``minimal_network``: ``stn_inconsistent``). Malformed arguments raise
``ValueError`` naming the argument. Units: seconds throughout.
"""

from __future__ import annotations

import math
import numbers
import operator
from dataclasses import dataclass
from enum import StrEnum
from typing import Callable, Iterable, Mapping, NamedTuple, Sequence, SupportsIndex

import numpy as np

from chekhov_app.errors import PlanningError, brief, real_floats

#: Default preference of segment j: (T_min,j + RESERVE_S) / speed, inside D_j. T_min,j (the tube's T_lo) already
#: covers the worst start in R_i with 2 % + 4 ms; the reserve is the time the ladder's first rung needs to absorb the
#: envelope's pushes (40 N for 0.1 s on link 4, ``chekhov bench executive``) by re-seeding to the *same* target
#: time. A re-seed runs the segment's line under the shared limits F - R while its residual decays (<= 0.754 s,
#: docs/tubes.md), so what a push costs is a fixed amount of time, not a share of the segment: an absolute
#: reserve, not a factor on T_min (the former blanket 1.5 x T_min gave a 3 s segment 1.5 s it never needed).
#: How it was sized, and what a push late in a segment costs instead: docs/planner.md, "Schedules near T_min".
RESERVE_S = 0.4
#: ``speed`` (velocity scaling, as MoveIt's): preferred durations are divided by it; 1 is the fastest default.
MIN_SPEED = 0.05
#: Windows narrower than this (from float rounding) count as a single point, not as empty.
TOL_S = 1e-9
#: Most events ``minimal_network`` takes: its n x n table is 8 MiB there and Floyd-Warshall about a second. It is
#: the oracle for small DAGs (tests use a few dozen events); chain plans go through ``propagate``, which is O(n).
MAX_EVENTS = 1024
#: Most events ``Windows.from_mapping`` / ``unconstrained`` lay out: far above any plan (a scene's task has at most
#: 64 goals on a roadmap of at most 5000 nodes), low enough that a mistaken count cannot allocate gigabytes.
MAX_CHAIN_EVENTS = 1 << 20
#: Largest finite time or duration an argument may hold (1e9 s, 31.7 years): far past any task, and float64 still
#: resolves 0.12 us there; past it event times a microsecond apart merge and a schedule silently loses its
#: durations (start_s = 1e226 gave every event the same time). No bound is written as inf.
MAX_TIME_S = 1e9


def _readonly(values: object, name: str, n: int | None = None) -> np.ndarray:
    """A read-only 1-D float copy of times or durations: no NaN, finite ones within MAX_TIME_S."""
    try:
        arr = real_floats(values)
    except (TypeError, ValueError, OverflowError):  # ragged nests, dicts, complex, text, bools
        raise ValueError(f"{name}: expected real numbers, got {brief(values)}") from None
    if arr.ndim != 1:  # a column or a scalar is not silently flattened into a vector
        raise ValueError(f"{name}: expected a 1-D sequence of numbers, got shape {arr.shape}")
    if n is not None and arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} values, got {arr.size}")
    if not (np.abs(arr) <= MAX_TIME_S).all():  # one pass in the common case; NaN and inf fail it too
        if np.isnan(arr).any():
            raise ValueError(f"{name}: values must not be NaN ({brief(arr.tolist())})")
        if (np.isfinite(arr) & (np.abs(arr) > MAX_TIME_S)).any():
            raise ValueError(f"{name}: finite values must be within {MAX_TIME_S:g} s; use inf for no bound "
                             f"({brief(arr.tolist())})")
    arr.setflags(write=False)
    return arr


def _real(value: object, name: str) -> float:
    """A real number (Python or numpy scalar, or a 0-d array; not a bool) as a float."""
    if type(value) is float:  # the common case, on the executive's reschedule path
        return value
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: expected a real number, got {brief(value)}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):  # e.g. an int beyond the float range
        raise ValueError(f"{name}: {brief(value)} is not representable as a float") from None


def _time(value: object, name: str) -> float:
    """A real number (see ``_real``) that, when finite, is within MAX_TIME_S."""
    t = _real(value, name)
    if math.isfinite(t) and abs(t) > MAX_TIME_S:
        raise ValueError(f"{name}: must be within {MAX_TIME_S:g} s (got {brief(value)})")
    return t


def _pair(value: object, name: str) -> tuple[float, float]:
    """A (lower, upper) pair of real numbers, as a tuple, list or 2-vector."""
    if not (isinstance(value, (tuple, list)) and len(value) == 2
            or isinstance(value, np.ndarray) and value.shape == (2,)):
        raise ValueError(f"{name}: expected a pair (lower, upper), got {brief(value)}")
    return _real(value[0], f"{name}[0]"), _real(value[1], f"{name}[1]")


def _index(value: object, name: str) -> int:
    if type(value) is int:  # the common case; the SupportsIndex protocol check below costs ~10 us
        return value
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: expected an integer, got {value}")
    if not isinstance(value, SupportsIndex):
        raise ValueError(f"{name}: expected an integer, got {brief(value)}")
    try:
        return operator.index(value)
    except TypeError:
        raise ValueError(f"{name}: expected an integer, got {brief(value)}") from None


def _event_count(value: object, name: str) -> int:
    n = _index(value, name)
    if not 0 <= n <= MAX_CHAIN_EVENTS:
        raise ValueError(f"{name}: must be in [0, {MAX_CHAIN_EVENTS}], got {brief(n)}")
    return n


def _fmt(x: float) -> str:
    return f"{x:.3f}"


class WindowStatus(StrEnum):
    """Where a window stands once time has passed: still reachable, or its upper bound already gone."""

    OPEN = "open"
    MISSED = "missed"


class Remaining(NamedTuple):
    """What is left of a window [lo, hi] (seconds from a reference) ``elapsed_s`` after that reference."""

    lo_s: float
    hi_s: float
    status: WindowStatus


def remaining_window(window: object, elapsed_s: float, name: str = "window") -> Remaining:
    """[lo, hi] seen ``elapsed_s`` later: [max(lo - t, 0), hi - t].

    A lower bound already passed binds no more (a remaining duration is never negative, so clamping at 0 is
    exact), while hi - t < 0 means the deadline is gone: ``MISSED``, with (0, 0), for the caller to report and
    drop; never a negative window for ``schedule`` / ``reschedule`` to reject. ``name`` labels bad input.
    """
    lo, hi = _pair(window, name)
    t = _real(elapsed_s, "elapsed_s")
    if not lo <= hi or lo == math.inf:  # NaN fails the comparison
        raise ValueError(f"{name}: need lower <= upper, lower < inf (got [{lo}, {hi}])")
    if not math.isfinite(t):
        raise ValueError(f"elapsed_s: must be finite (got {t})")
    if hi - t < 0.0:
        return Remaining(0.0, 0.0, WindowStatus.MISSED)
    return Remaining(max(lo - t, 0.0), hi - t, WindowStatus.OPEN)


@dataclass(frozen=True, eq=False)
class SegmentBounds:
    """Controllable duration set D_j = [lower_s[j-1], upper_s[j-1]] of segment j (event j-1 -> j).

    ``lower_s`` is the tube's minimum time T_min,j (finite, >= 0); ``upper_s`` may be inf.
    """

    lower_s: np.ndarray
    upper_s: np.ndarray

    def __post_init__(self) -> None:
        lo = _readonly(self.lower_s, "durations.lower_s")
        hi = _readonly(self.upper_s, "durations.upper_s", lo.size)
        for j in range(lo.size):
            if not (math.isfinite(lo[j]) and lo[j] >= 0.0):
                raise ValueError(f"durations.lower_s: segment {j + 1} must be finite and >= 0 (got {lo[j]})")
            if not hi[j] >= lo[j]:
                raise ValueError(f"durations: segment {j + 1} upper {hi[j]} s is below lower {lo[j]} s")
        object.__setattr__(self, "lower_s", lo)
        object.__setattr__(self, "upper_s", hi)

    @property
    def n_segments(self) -> int:
        return int(self.lower_s.size)


@dataclass(frozen=True, eq=False)
class Windows:
    """Absolute event windows t_k in [lower_s[k], upper_s[k]]; -inf / inf where an event has none.

    ``names`` optionally gives each event a goal name (``""`` for unnamed) for error messages.
    """

    lower_s: np.ndarray
    upper_s: np.ndarray
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        lo = _readonly(self.lower_s, "windows.lower_s")
        hi = _readonly(self.upper_s, "windows.upper_s", lo.size)
        names = _names(self.names)
        if names and len(names) != lo.size:
            raise ValueError(f"windows.names: expected {lo.size} names, got {len(names)}")
        bad = (lo == math.inf) | (hi == -math.inf) | ~(lo <= hi)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"windows: event {k} window [{lo[k]}, {hi[k]}] s is empty")
        object.__setattr__(self, "lower_s", lo)
        object.__setattr__(self, "upper_s", hi)
        object.__setattr__(self, "names", names)

    @classmethod
    def unconstrained(cls, n_events: int) -> "Windows":
        n_events = _event_count(n_events, "n_events")
        return cls(np.full(n_events, -np.inf), np.full(n_events, np.inf))

    @classmethod
    def from_mapping(
        cls,
        n_events: int,
        windows: Mapping[int, tuple[float, float]],
        names: Mapping[int, str] | None = None,
    ) -> "Windows":
        """Windows on a few events, e.g. ``{1: (2.0, 4.0)}`` with ``names={1: "pregrasp"}``."""
        n_events = _event_count(n_events, "n_events")
        if not isinstance(windows, (dict, Mapping)):
            raise ValueError(f"windows: expected a mapping event index -> (lower_s, upper_s), got {brief(windows)}")
        if names is not None and not isinstance(names, (dict, Mapping)):
            raise ValueError(f"windows.names: expected a mapping event index -> name, got {brief(names)}")
        lo, hi = np.full(n_events, -np.inf), np.full(n_events, np.inf)
        for key, window in windows.items():
            k = _index(key, "windows")
            if not 0 <= k < n_events:
                raise ValueError(f"windows: event index {brief(k)} is outside 0..{n_events - 1}")
            lo[k], hi[k] = _pair(window, f"windows[{k}]")
        label = [""] * n_events
        for key, s in (names or {}).items():
            k = _index(key, "windows.names")
            if not 0 <= k < n_events:
                raise ValueError(f"windows.names: event index {brief(k)} is outside 0..{n_events - 1}")
            label[k] = s
        return cls(lo, hi, tuple(label) if names else ())

    @property
    def n_events(self) -> int:
        return int(self.lower_s.size)

    def label(self, k: int) -> str:
        """``event 1 ('pregrasp')`` or ``event 1``: how messages name event k."""
        name = self.names[k] if self.names else ""
        return f"event {k} ({brief(name)})" if name else f"event {k}"


def _names(value: object) -> tuple[str, ...]:
    if type(value) is tuple and not value:  # the common case (no names); an array must not be compared to ()
        return ()
    if isinstance(value, (str, bytes, Mapping)):  # iterable, but of characters or keys ({} would be no names)
        raise ValueError(f"windows.names: expected a sequence of names (Windows.from_mapping takes a mapping), "
                         f"got {brief(value)}")
    if not isinstance(value, Iterable):
        raise ValueError(f"windows.names: expected a sequence of names, got {brief(value)}")
    try:
        items = tuple(value)
    except TypeError:  # a 0-d array
        raise ValueError(f"windows.names: expected a sequence of names, got {brief(value)}") from None
    for k, s in enumerate(items):
        if not isinstance(s, str):
            raise ValueError(f"windows.names[{k}]: expected a str, got {brief(s)}")
    return tuple(s if type(s) is str else str(s) for s in items)  # np.str_ and other str subclasses: plain str


@dataclass(frozen=True, eq=False)
class Schedule:
    """A dispatched schedule and the flexibility it was chosen from.

    ``times_s``: event times t_0..t_n. ``minimal``: minimal windows after propagation, before
    dispatch (how far each event may move). ``slack_s[j-1]``: time segment j was given above its
    fastest achievable duration (T_min,j; for the current segment of a reschedule, above
    now + T_min(x_now)); NaN for segments already executed. ``binding[k]``: what fixed t_k, one
    of ``start``, ``executed``, ``preferred``, or ``earliest:<c>`` / ``latest:<c>`` when the
    preference was clamped by constraint <c> in ``window@k``, ``d_min``, ``d_max``,
    ``segment_min@j``, ``segment_max@j``, ``state_min``, ``state_max``, ``start``, ``executed@k``.
    ``speed``: the velocity scaling the preferences were divided by.
    """

    times_s: np.ndarray
    minimal: Windows
    slack_s: np.ndarray
    binding: tuple[str, ...]
    speed: float = 1.0  # the velocity scaling it was dispatched at (``schedule(speed=...)``): reschedules keep it

    @property
    def durations_s(self) -> np.ndarray:
        return np.diff(self.times_s)


class _Src(NamedTuple):
    """Origin of one side of a window: the unary constraint it was propagated from."""

    kind: str  # start | executed | window | d_min | d_max | state_min | state_max | segment_max | none
    event: int
    value_s: float

    def tag(self) -> str:
        return f"{self.kind}@{self.event}" if self.kind in ("window", "executed", "segment_min", "segment_max") else self.kind


@dataclass
class _Chain:
    """Working form: per-event unary bounds with their origins, and relative segment bounds."""

    lo: list[float]
    hi: list[float]
    lo_src: list[_Src]
    hi_src: list[_Src]
    seg_lo: list[float]
    seg_hi: list[float]
    windows: Windows
    start_s: float

    def tighten(self, k: int, lo: float, hi: float, lo_src: _Src, hi_src: _Src) -> None:
        if lo > self.lo[k]:
            self.lo[k], self.lo_src[k] = lo, lo_src
        if hi < self.hi[k]:
            self.hi[k], self.hi_src[k] = hi, hi_src


def _check_durations(durations: object) -> None:
    if not isinstance(durations, SegmentBounds):
        raise ValueError(f"durations: expected SegmentBounds, got {type(durations).__name__}")


def _build(
    durations: SegmentBounds,
    start_s: float,
    windows: Windows | None,
    total_s: tuple[float, float] | None,
    skip_windows_before: int = 0,
) -> _Chain:
    _check_durations(durations)
    n_ev = durations.n_segments + 1
    start_s = _time(start_s, "start_s")
    if not math.isfinite(start_s):
        raise ValueError(f"start_s: must be finite (got {start_s})")
    if windows is None:
        windows = Windows.unconstrained(n_ev)
    elif not isinstance(windows, Windows):
        raise ValueError(f"windows: expected Windows or None, got {type(windows).__name__}")
    elif windows.n_events != n_ev:
        raise ValueError(f"windows: expected {n_ev} events for {n_ev - 1} segments, got {windows.n_events}")
    if total_s is not None:
        d_min, d_max = _pair(total_s, "total_s")
        if not (math.isfinite(d_min) and 0.0 <= d_min <= d_max):
            raise ValueError(f"total_s: need finite 0 <= d_min <= d_max (got [{d_min}, {d_max}])")
        _time(d_max, "total_s[1]")
        _time(d_min, "total_s[0]")
        total_s = (d_min, d_max)
    none = _Src("none", -1, math.nan)
    ch = _Chain([-math.inf] * n_ev, [math.inf] * n_ev, [none] * n_ev, [none] * n_ev,
                durations.lower_s.tolist(), durations.upper_s.tolist(), windows, float(start_s))
    ch.tighten(0, start_s, start_s, _Src("start", 0, start_s), _Src("start", 0, start_s))
    for k in range(skip_windows_before, n_ev):
        a, b = float(windows.lower_s[k]), float(windows.upper_s[k])
        ch.tighten(k, a, b, _Src("window", k, a), _Src("window", k, b))
    if total_s is not None:
        n = n_ev - 1
        ch.tighten(n, start_s + total_s[0], start_s + total_s[1],
                   _Src("d_min", n, total_s[0]), _Src("d_max", n, total_s[1]))
    return ch


def _describe(ch: _Chain, s: _Src, at: int) -> str:
    k = s.event
    if s.kind == "start":
        text = f"start at {_fmt(s.value_s)} s"
    elif s.kind == "executed":
        text = f"event {k} executed at {_fmt(s.value_s)} s"
    elif s.kind == "window":
        text = f"{ch.windows.label(k)} window [{_fmt(ch.windows.lower_s[k])}, {_fmt(ch.windows.upper_s[k])}] s"
    elif s.kind in ("d_min", "d_max"):
        text = f"task {s.kind} {_fmt(s.value_s)} s"
    elif s.kind == "state_min":
        text = f"current segment needs now + T_min(x) = {_fmt(s.value_s)} s"
    elif s.kind == "state_max":
        text = f"current segment allows now + T_hi(x) = {_fmt(s.value_s)} s"
    elif s.kind == "segment_max":
        text = f"segment {k} longest tube duration ends at {_fmt(s.value_s)} s"
    else:
        text = "no bound"
    return text if k == at else f"{text}, through the segment durations"


def _infeasible(ch: _Chain, j: int, lo: float, ls: _Src, hi: float, hs: _Src) -> PlanningError:
    """Blame the user constraint in the conflict: the task total first, then a window."""
    if hs.kind == "d_max":
        shortest = lo - ch.start_s
        return PlanningError(
            f"task d_max {_fmt(hs.value_s)} s is below the shortest achievable total {_fmt(shortest)} s "
            f"({_describe(ch, ls, j)}); raise d_max to at least {_fmt(shortest)} s",
            reason="deadline_too_short")
    if ls.kind == "d_min":
        longest = hi - ch.start_s
        return PlanningError(
            f"task d_min {_fmt(ls.value_s)} s exceeds the longest achievable total {_fmt(longest)} s "
            f"({_describe(ch, hs, j)}); lower d_min to at most {_fmt(longest)} s",
            reason="deadline_too_long")
    w = ch.windows
    for src, bound, other, other_src, word in ((hs, hi, lo, ls, "earliest"), (ls, lo, hi, hs, "latest")):
        if src.kind == "window":
            k = src.event
            window = f"{w.label(k)} window [{_fmt(w.lower_s[k])}, {_fmt(w.upper_s[k])}] s"
            if k == j:
                body = f"{window} cannot be met: {word} achievable time is {_fmt(other)} s"
            else:
                side, need = ("later", "earlier") if word == "earliest" else ("earlier", "later")
                body = (f"{window} is infeasible: it lets event {j} be no {side} than {_fmt(bound)} s "
                        f"but event {j} can be no {need} than {_fmt(other)} s")
            return PlanningError(f"{body} ({_describe(ch, other_src, j)}); widen the window or replan",
                                 reason="window_infeasible")
    return PlanningError(
        f"{w.label(j)} cannot be scheduled: earliest achievable {_fmt(lo)} s ({_describe(ch, ls, j)}) "
        f"is after latest allowed {_fmt(hi)} s ({_describe(ch, hs, j)}); replan",
        reason="window_infeasible")


def _propagate(ch: _Chain) -> _Chain:
    """Forward then backward arc consistency, in place. Only the forward pass can fail."""
    n_ev = len(ch.lo)
    for j in range(n_ev):
        if j > 0:
            ch.tighten(j, ch.lo[j - 1] + ch.seg_lo[j - 1], ch.hi[j - 1] + ch.seg_hi[j - 1],
                       ch.lo_src[j - 1], ch.hi_src[j - 1])
        if ch.lo[j] > ch.hi[j] + TOL_S:
            raise _infeasible(ch, j, ch.lo[j], ch.lo_src[j], ch.hi[j], ch.hi_src[j])
        ch.lo[j] = min(ch.lo[j], ch.hi[j])
    for j in range(n_ev - 1, 0, -1):
        # Every value of W_j has support in W_{j-1} after the forward pass, so this never empties.
        ch.tighten(j - 1, ch.lo[j] - ch.seg_hi[j - 1], ch.hi[j] - ch.seg_lo[j - 1], ch.lo_src[j], ch.hi_src[j])
        ch.lo[j - 1] = min(ch.lo[j - 1], ch.hi[j - 1])
    return ch


def _minimal(ch: _Chain) -> Windows:
    return Windows(np.array(ch.lo), np.array(ch.hi), ch.windows.names)


def _dispatch(ch: _Chain, n_fixed: int, target_of: Callable[[int, list[float]], float],
              fixed_tag: str) -> tuple[list[float], list[str]]:
    """Fix events in order at ``target_of(j, times_so_far)``, clamped to what the fixed ones leave.

    Events 0..n_fixed-1 are points already. Fixing t_{j-1} inside its minimal window and
    re-propagating narrows W_j to W_j cap (t_{j-1} + D_j), non-empty because minimal windows are
    exact, and every later window keeps support; so this one clamp per event is the whole
    re-propagation, no constraint can end up violated, and dispatch never backtracks.
    """
    times: list[float] = []
    binding: list[str] = []
    for j in range(len(ch.lo)):
        if j < n_fixed:
            times.append(ch.lo[j])
            binding.append("start" if j == 0 else fixed_tag)
            continue
        lo, ls, hi, hs = ch.lo[j], ch.lo_src[j], ch.hi[j], ch.hi_src[j]
        prev = times[j - 1]
        if prev + ch.seg_lo[j - 1] >= lo:  # on a tie the fixed predecessor is the direct cause
            lo, ls = prev + ch.seg_lo[j - 1], _Src("segment_min", j, ch.seg_lo[j - 1])
        if prev + ch.seg_hi[j - 1] <= hi:
            hi, hs = prev + ch.seg_hi[j - 1], _Src("segment_max", j, ch.seg_hi[j - 1])
        target = target_of(j, times)
        if target < lo:
            t, tag = lo, f"earliest:{ls.tag()}"
        elif target > hi:
            t, tag = hi, f"latest:{hs.tag()}"
        else:
            t, tag = target, "preferred"
        times.append(min(t, hi))  # lo > hi only by float rounding (< TOL_S): stay below the upper
        binding.append(tag)
    return times, binding


class _Policy(StrEnum):
    """The default preference (``RESERVE_S`` and ``speed``), as opposed to an explicit ``alpha``."""

    RESERVE = "reserve"


def check_speed(speed: object, name: str = "speed") -> float:
    """A velocity scaling in [MIN_SPEED, 1] as a float, or a ValueError naming ``name``."""
    v = _real(speed, name)
    if not (MIN_SPEED <= v <= 1.0):  # NaN fails too
        raise ValueError(f"{name}: must be in [{MIN_SPEED:g}, 1] (a fraction of full speed), got {brief(speed)}")
    return v


def preferred_durations(durations: SegmentBounds, speed: float = 1.0) -> np.ndarray:
    """The default preferred duration of every segment: (T_min,j + RESERVE_S) / speed, clamped into D_j.

    Non-increasing in ``speed`` for every segment (the speed setting can only slow a motion down as it falls), and
    never below T_min,j: the reserve is kept at any speed.
    """
    _check_durations(durations)
    v = check_speed(speed)
    return np.minimum(np.maximum((durations.lower_s + RESERVE_S) / v, durations.lower_s), durations.upper_s)


def _preferences(durations: SegmentBounds, preferred_s: object, alpha: object, speed: object = 1.0) -> list[float]:
    _check_durations(durations)
    if alpha is _Policy.RESERVE:
        if preferred_s is None:
            return preferred_durations(durations, check_speed(speed)).tolist()
        alpha = 1.0  # unused: explicit preferences
    alpha = _real(alpha, "alpha")
    if not (math.isfinite(alpha) and alpha >= 1.0):
        raise ValueError(f"alpha: must be finite and >= 1 (a preference below T_min is unreachable), got {alpha}")
    if preferred_s is None:
        pref = alpha * durations.lower_s
        if pref.size and pref.max() > MAX_TIME_S:
            raise ValueError(f"alpha: alpha * T_min reaches {pref.max():g} s, past {MAX_TIME_S:g} s (got {brief(alpha)})")
        return pref.tolist()
    pref = _readonly(preferred_s, "preferred_s", durations.n_segments)
    if not np.all(np.isfinite(pref)) or np.any(pref < 0):
        raise ValueError(f"preferred_s: durations must be finite and >= 0 ({brief(pref.tolist())})")
    return pref.tolist()


def propagate(
    durations: SegmentBounds,
    *,
    start_s: float = 0.0,
    windows: Windows | None = None,
    total_s: tuple[float, float] | None = None,
) -> Windows:
    """Minimal windows of events t_0..t_n (t_0 = start_s), exact for a chain with unary windows.

    ``total_s = (d_min, d_max)`` bounds t_n - t_0. Raises ``PlanningError`` when infeasible.
    """
    return _minimal(_propagate(_build(durations, start_s, windows, total_s)))


def schedule(
    durations: SegmentBounds,
    *,
    start_s: float = 0.0,
    windows: Windows | None = None,
    total_s: tuple[float, float] | None = None,
    preferred_s: Sequence[float] | np.ndarray | None = None,
    alpha: float | _Policy = _Policy.RESERVE,
    speed: float = 1.0,
) -> Schedule:
    """Propagate, then dispatch t_j = t_{j-1} + preferred_j clamped to the remaining window.

    ``preferred_s`` defaults to ``preferred_durations(durations, speed)``: (T_min,j + RESERVE_S) / speed. The time
    above T_min is the controller's authority to absorb disturbances at the scheduled goal time, so the executive
    can keep a schedule instead of rescheduling or replanning; the reserve is what the push envelope needs (see
    ``RESERVE_S``). An explicit ``alpha`` >= 1 prefers alpha * T_min,j instead. ``Schedule.speed`` records
    ``speed`` so that a reschedule keeps it.
    """
    speed = check_speed(speed)
    pref = _preferences(durations, preferred_s, alpha, speed)
    ch = _propagate(_build(durations, start_s, windows, total_s))
    times, binding = _dispatch(ch, 1, lambda j, t: t[j - 1] + pref[j - 1], "start")
    slack = np.diff(times) - durations.lower_s
    return _result(times, _minimal(ch), slack, binding, speed)


def reschedule(
    durations: SegmentBounds,
    executed_s: Sequence[float] | np.ndarray,
    now_s: float,
    remaining_min_s: float,
    *,
    remaining_max_s: float | None = None,
    windows: Windows | None = None,
    total_s: tuple[float, float] | None = None,
    preferred_s: Sequence[float] | np.ndarray | None = None,
    alpha: float | _Policy = _Policy.RESERVE,
    current_target_s: float | None = None,
    speed: float = 1.0,
) -> Schedule:
    """Re-solve the rest of the chain while executing; raises ``PlanningError`` -> replan.

    ``executed_s`` are the times of events 0..k-1 already reached (t_0 first); they stay fixed
    and their own windows and durations are history, not constraints. Event k ends the current
    segment: its bounds from D_k are replaced by the state-dependent ones
    now + remaining_min_s <= t_k <= now + remaining_max_s (T_min(x_now), T_hi(x_now) from Ruckig
    or a rollout); without ``remaining_max_s`` the tube's t_{k-1} + u_k stays the upper bound.
    ``current_target_s`` is the preferred absolute t_k (e.g. the old target, to keep downstream
    events where they were); default ``now + (remaining_min_s + RESERVE_S) / speed`` (``now + alpha *
    remaining_min_s`` with an explicit ``alpha``). Later segments use ``preferred_s`` / ``alpha`` / ``speed``
    as in ``schedule`` (pass the plan's ``Schedule.speed``); ``total_s`` stays relative to t_0.
    """
    _check_durations(durations)
    n = durations.n_segments
    done = _readonly(executed_s, "executed_s")
    k = done.size
    if not 1 <= k <= n:
        raise ValueError(f"executed_s: need 1..{n} executed events (t_0 first) for {n} segments, got {k}")
    if not np.all(np.isfinite(done)) or np.any(np.diff(done) < 0):
        raise ValueError(f"executed_s: times must be finite and non-decreasing ({brief(done.tolist())})")
    now_s = _time(now_s, "now_s")
    remaining_min_s = _time(remaining_min_s, "remaining_min_s")
    if remaining_max_s is not None:
        remaining_max_s = _time(remaining_max_s, "remaining_max_s")
    if not (math.isfinite(now_s) and now_s >= done[-1]):
        raise ValueError(f"now_s: must be finite and >= the last executed event {done[-1]} s (got {now_s})")
    if not (math.isfinite(remaining_min_s) and remaining_min_s >= 0):
        raise ValueError(f"remaining_min_s: must be finite and >= 0 (got {remaining_min_s})")
    if remaining_max_s is not None and not remaining_max_s >= remaining_min_s:
        raise ValueError(f"remaining_max_s: must be >= remaining_min_s {remaining_min_s} s (got {remaining_max_s})")
    speed = check_speed(speed)
    pref = _preferences(durations, preferred_s, alpha, speed)
    if current_target_s is None:
        current_target_s = now_s + (max((remaining_min_s + RESERVE_S) / speed, remaining_min_s)
                                    if alpha is _Policy.RESERVE else _real(alpha, "alpha") * remaining_min_s)
    elif not math.isfinite(current_target_s := _time(current_target_s, "current_target_s")):
        raise ValueError(f"current_target_s: must be finite (got {current_target_s})")

    ch = _build(durations, float(done[0]), windows, total_s, skip_windows_before=k)
    for i in range(1, k):
        t_i = float(done[i])
        ch.tighten(i, t_i, t_i, _Src("executed", i, t_i), _Src("executed", i, t_i))
    for j in range(1, k + 1):  # executed segments and the current one: only unary bounds remain
        ch.seg_lo[j - 1], ch.seg_hi[j - 1] = -math.inf, math.inf
    lo_k = now_s + remaining_min_s
    if remaining_max_s is None:
        hi_k = float(done[-1] + durations.upper_s[k - 1])
        hi_src = _Src("segment_max", k, hi_k)
    else:
        hi_k = now_s + remaining_max_s
        hi_src = _Src("state_max", k, hi_k)
    ch.tighten(k, lo_k, hi_k, _Src("state_min", k, lo_k), hi_src)
    _propagate(ch)
    minimal = _minimal(ch)
    times, binding = _dispatch(
        ch, k, lambda j, t: float(current_target_s) if j == k else t[j - 1] + pref[j - 1], "executed")
    slack = np.diff(times) - durations.lower_s
    slack[: k - 1] = np.nan
    slack[k - 1] = times[k] - lo_k
    return _result(times, minimal, slack, binding, speed)


def minimal_network(n_events: int, constraints: Iterable[tuple[int, int, float, float]]) -> np.ndarray:
    """All-pairs minimal STN by Floyd-Warshall on the distance graph.

    Each constraint ``(i, j, lo, hi)`` means lo <= t_j - t_i <= hi (either side may be infinite;
    i == j allowed). Returns ``d`` with ``d[i, j]`` the tightest upper bound on t_j - t_i, so the
    minimal interval of t_j - t_i is [-d[j, i], d[i, j]]. Absolute windows are constraints
    against a reference event (e.g. t_0). Raises ``PlanningError(reason="stn_inconsistent")``
    on a negative cycle. O(n^3) in numpy: meant for a few dozen events, at most ``MAX_EVENTS``.
    """
    n = _index(n_events, "n_events")
    if not 1 <= n <= MAX_EVENTS:
        raise ValueError(f"n_events: must be in [1, {MAX_EVENTS}] (an n x n table), got {brief(n)}")
    raw: object = constraints  # as given: checked item by item below
    if isinstance(raw, (str, bytes)):
        raise ValueError(f"constraints: expected (i, j, lo, hi) tuples, got {brief(raw)}")
    if not isinstance(raw, Iterable):
        raise ValueError(f"constraints: expected an iterable of (i, j, lo, hi), got {brief(raw)}")
    try:
        items = iter(raw)
    except TypeError:  # a 0-d array
        raise ValueError(f"constraints: expected an iterable of (i, j, lo, hi), got {brief(raw)}") from None
    d = np.full((n, n), np.inf)
    np.fill_diagonal(d, 0.0)
    for c, item in enumerate(items):
        if not (isinstance(item, (tuple, list)) and len(item) == 4
                or isinstance(item, np.ndarray) and item.shape == (4,)):
            raise ValueError(f"constraints[{c}]: expected (i, j, lo, hi), got {brief(item)}")
        i, j = _index(item[0], f"constraints[{c}][0]"), _index(item[1], f"constraints[{c}][1]")
        if not (0 <= i < n and 0 <= j < n):
            raise ValueError(f"constraints[{c}]: event index ({brief(i)}, {brief(j)}) outside 0..{n - 1}")
        lo, hi = _time(item[2], f"constraints[{c}][2]"), _time(item[3], f"constraints[{c}][3]")
        if math.isnan(lo) or math.isnan(hi) or lo == math.inf or hi == -math.inf:
            raise ValueError(f"constraints[{c}]: bounds [{lo}, {hi}] must be numbers with lo < inf and hi > -inf")
        d[i, j] = min(d[i, j], hi)
        d[j, i] = min(d[j, i], -lo)
    for m in range(n):
        np.minimum(d, d[:, m : m + 1] + d[m : m + 1, :], out=d)
    bad = np.flatnonzero(np.diag(d) < -TOL_S)
    if bad.size:
        e = int(bad[0])
        raise PlanningError(
            f"temporal constraints are inconsistent: a negative cycle through event {e} "
            f"asks t_{e} - t_{e} <= {_fmt(float(d[e, e]))} s; relax a window or duration", reason="stn_inconsistent")
    return d


def _result(times: Sequence[float], minimal: Windows, slack: np.ndarray, binding: Sequence[str],
            speed: float = 1.0) -> Schedule:
    t = np.array(times, dtype=float)
    s = np.array(slack, dtype=float)
    t.setflags(write=False)
    s.setflags(write=False)
    return Schedule(t, minimal, s, tuple(binding), speed)
