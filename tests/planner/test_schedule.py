"""Chain STN scheduler against the worked example of flow-tubes.md section 4 and a Floyd-Warshall oracle.

Random problems use multiples of 1/4 s, so every sum is exact in binary floating point and the
chain pass and the oracle must agree exactly, including on windows that shrink to a point.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import NegativeCycleError, csgraph_from_dense, floyd_warshall

from chekhov_app.errors import PlanningError
from chekhov_app.planner.schedule import (
    MIN_SPEED,
    RESERVE_S,
    Remaining,
    Schedule,
    SegmentBounds,
    Windows,
    WindowStatus,
    check_speed,
    minimal_network,
    preferred_durations,
    propagate,
    remaining_window,
    reschedule,
    schedule,
)

TOL = 1e-9
T_MIN = np.array([1.5, 0.8, 2.0])
EXAMPLE = SegmentBounds(T_MIN, 3.0 * T_MIN)
PREGRASP = Windows.from_mapping(4, {1: (2.0, 4.0)}, names={1: "pregrasp", 3: "place"})
TOTAL = (5.0, 8.0)
FAST = settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------- independent oracle helpers


def chain_constraints(lo, hi, start, win_lo, win_hi, total, first_window=0):
    """The chain as STN constraints (i, j, lo, hi) against event 0, which is pinned to ``start``."""
    cons = [(j - 1, j, lo[j - 1], hi[j - 1]) for j in range(1, len(lo) + 1)]
    for k in range(first_window, len(win_lo)):
        if math.isfinite(win_lo[k]) or math.isfinite(win_hi[k]):
            cons.append((0, k, win_lo[k] - start, win_hi[k] - start))
    if total is not None:
        cons.append((0, len(lo), total[0], total[1]))
    return cons


def oracle_windows(n_events, cons, start):
    """Absolute minimal windows from Floyd-Warshall, or None when the network is inconsistent."""
    try:
        d = minimal_network(n_events, cons)
    except PlanningError as err:
        assert err.reason == "stn_inconsistent"
        return None
    return start - d[:, 0], start + d[0, :]


def assert_satisfies(times, durations, windows, total, first=0, state=None):
    """Every constraint on the events from ``first`` on; ``state`` = (k, lo, hi) replaces D_k."""
    t = np.asarray(times)
    for j in range(max(first, 1), len(t)):
        if state is not None and j == state[0]:
            assert state[1] - TOL <= t[j] <= state[2] + TOL, (j, t[j], state)
            continue
        dur = t[j] - t[j - 1]
        assert durations.lower_s[j - 1] - TOL <= dur <= durations.upper_s[j - 1] + TOL, (j, dur)
    if windows is not None:
        for k in range(first, len(t)):
            assert windows.lower_s[k] - TOL <= t[k] <= windows.upper_s[k] + TOL, (k, t[k])
    if total is not None:
        assert total[0] - TOL <= t[-1] - t[0] <= total[1] + TOL


# ---------------------------------------------------------------- worked example (flow-tubes.md section 4)


def test_worked_example_minimal_windows():
    w = propagate(EXAMPLE, windows=PREGRASP, total_s=TOTAL)
    np.testing.assert_allclose(w.lower_s, [0.0, 2.0, 2.8, 5.0], atol=TOL)
    np.testing.assert_allclose(w.upper_s, [0.0, 4.0, 6.0, 8.0], atol=TOL)
    assert w.names == PREGRASP.names


def test_worked_example_nominal_schedule():
    s = schedule(EXAMPLE, windows=PREGRASP, total_s=TOTAL, alpha=1.5)
    np.testing.assert_allclose(s.times_s, [0.0, 2.25, 3.45, 6.45], atol=TOL)
    np.testing.assert_allclose(s.slack_s, 0.5 * T_MIN, atol=TOL)
    np.testing.assert_allclose(s.durations_s, 1.5 * T_MIN, atol=TOL)
    assert s.binding == ("start", "preferred", "preferred", "preferred")
    np.testing.assert_allclose(s.minimal.upper_s, [0.0, 4.0, 6.0, 8.0], atol=TOL)


def test_default_schedule_keeps_the_reserve_above_t_min_not_a_factor():
    s = schedule(EXAMPLE, windows=PREGRASP, total_s=TOTAL)
    pref = T_MIN + RESERVE_S
    # event 1 would come at 1.75 s: the pre-grasp window starts at 2 s; the others sit at their preference
    np.testing.assert_allclose(s.times_s, [0.0, 2.0, 2.0 + pref[1], 2.0 + pref[1] + pref[2]], atol=TOL)
    assert s.binding == ("start", "earliest:window@1", "preferred", "preferred")
    np.testing.assert_allclose(s.slack_s[1:], RESERVE_S, atol=TOL)
    assert s.speed == 1.0
    free = schedule(EXAMPLE)
    np.testing.assert_allclose(free.durations_s, pref, atol=TOL)
    np.testing.assert_allclose(preferred_durations(EXAMPLE), pref, atol=TOL)


def test_speed_scales_durations_monotonically_and_never_below_t_min():
    bounds = SegmentBounds(np.array([0.0, 0.4, 1.5, 3.0]), np.array([0.5, 1.4, 4.5, math.inf]))
    speeds = [1.0, 0.9, 0.75, 0.5, 0.3, 0.1, MIN_SPEED]
    durs = [schedule(bounds, speed=v).durations_s for v in speeds]
    for slower, faster in zip(durs[1:], durs[:-1]):
        assert np.all(slower >= faster - TOL)
    assert durs[-1].sum() > durs[0].sum()
    for v, d in zip(speeds, durs):
        np.testing.assert_allclose(d, np.clip((bounds.lower_s + RESERVE_S) / v, bounds.lower_s, bounds.upper_s))
        assert np.all(d >= bounds.lower_s - TOL)
    np.testing.assert_allclose(durs[3][2:], (bounds.lower_s[2:] + RESERVE_S) / 0.5)  # inside D: exactly scaled
    assert durs[-1][0] == 0.5 and durs[-1][1] == 1.4  # capped by T_hi


@pytest.mark.parametrize("bad", [0.0, 1.01, -1.0, MIN_SPEED / 2, math.nan, math.inf, "1", True, None])
def test_speed_out_of_range_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match=r"^speed: "):
        schedule(EXAMPLE, speed=bad)
    with pytest.raises(ValueError, match=r"^speed: "):
        reschedule(EXAMPLE, [0.0], now_s=0.5, remaining_min_s=1.0, speed=bad)
    with pytest.raises(ValueError, match=r"^speed: "):
        check_speed(bad)


def test_reschedule_keeps_the_speed_for_the_current_and_later_segments():
    slow = schedule(EXAMPLE, speed=0.5)
    r = reschedule(EXAMPLE, [0.0], now_s=1.0, remaining_min_s=1.0, speed=slow.speed)
    assert r.speed == 0.5
    assert r.times_s[1] == pytest.approx(1.0 + (1.0 + RESERVE_S) / 0.5)
    np.testing.assert_allclose(r.durations_s[1:], (T_MIN[1:] + RESERVE_S) / 0.5, atol=TOL)
    fast = reschedule(EXAMPLE, [0.0], now_s=1.0, remaining_min_s=1.0)
    assert fast.times_s[1] == pytest.approx(1.0 + 1.0 + RESERVE_S) and np.all(fast.times_s[1:] < r.times_s[1:])


def test_worked_example_with_start_offset_shifts_everything():
    s = schedule(EXAMPLE, start_s=10.0, windows=Windows.from_mapping(4, {1: (12.0, 14.0)}), total_s=TOTAL, alpha=1.5)
    np.testing.assert_allclose(s.times_s, [10.0, 12.25, 13.45, 16.45], atol=TOL)
    np.testing.assert_allclose(s.minimal.lower_s, [10.0, 12.0, 12.8, 15.0], atol=TOL)


def test_binding_reports_the_clamping_constraint():
    slow = schedule(EXAMPLE, windows=PREGRASP, total_s=TOTAL, alpha=3.0)
    np.testing.assert_allclose(slow.times_s, [0.0, 4.0, 6.0, 8.0], atol=TOL)
    assert slow.binding == ("start", "latest:window@1", "latest:d_max", "latest:d_max")
    rushed = schedule(EXAMPLE, windows=PREGRASP, total_s=TOTAL, preferred_s=[0.0, 0.0, 0.0])
    np.testing.assert_allclose(rushed.times_s, [0.0, 2.0, 2.8, 5.0], atol=TOL)
    assert rushed.binding == ("start", "earliest:window@1", "earliest:segment_min@2", "earliest:d_min")
    np.testing.assert_allclose(rushed.slack_s, [0.5, 0.0, 0.2], atol=TOL)


def test_reschedule_push_compresses_later_segments():
    r = reschedule(EXAMPLE, [0.0], now_s=1.0, remaining_min_s=2.6, windows=PREGRASP, total_s=TOTAL, alpha=1.5)
    np.testing.assert_allclose(r.minimal.lower_s, [0.0, 3.6, 4.4, 6.4], atol=TOL)
    np.testing.assert_allclose(r.minimal.upper_s, [0.0, 4.0, 6.0, 8.0], atol=TOL)
    assert r.times_s[0] == 0.0 and r.binding[0] == "start"
    assert_satisfies(r.times_s, EXAMPLE, PREGRASP, TOTAL, state=(1, 3.6, 4.5))
    # Preferred now + 1.5 * 2.6 = 4.9 s is past the pre-grasp window: clamped to its end.
    assert r.binding[1] == "latest:window@1" and r.times_s[1] == pytest.approx(4.0)
    assert r.slack_s[0] == pytest.approx(0.4)


def test_reschedule_push_too_long_is_window_infeasible():
    with pytest.raises(PlanningError) as err:
        reschedule(EXAMPLE, [0.0], now_s=1.0, remaining_min_s=3.2, windows=PREGRASP, total_s=TOTAL)
    assert err.value.reason == "window_infeasible"
    msg = str(err.value)
    assert "event 1 ('pregrasp')" in msg and "[2.000, 4.000]" in msg and "4.200" in msg
    assert "\n" not in msg


def test_reschedule_later_segment_keeps_executed_and_old_target():
    nominal = schedule(EXAMPLE, windows=PREGRASP, total_s=TOTAL, alpha=1.5)
    done = nominal.times_s[:2]
    r = reschedule(EXAMPLE, done, now_s=2.6, remaining_min_s=0.5, windows=PREGRASP, total_s=TOTAL,
                   current_target_s=float(nominal.times_s[2]))
    np.testing.assert_array_equal(r.times_s[:2], done)
    assert r.times_s[2] == nominal.times_s[2] and r.binding[2] == "preferred"
    assert r.binding[1] == "executed" and math.isnan(r.slack_s[0])
    assert r.slack_s[1] == pytest.approx(nominal.times_s[2] - 3.1)
    # A state-dependent upper bound is enforced, and replaces the tube's u_2.
    capped = reschedule(EXAMPLE, done, now_s=2.6, remaining_min_s=0.5, remaining_max_s=0.6,
                        windows=PREGRASP, total_s=TOTAL, current_target_s=10.0)
    assert capped.times_s[2] == pytest.approx(3.2) and capped.binding[2] == "latest:state_max"


def test_reschedule_treats_a_missed_window_of_an_executed_event_as_history():
    # Event 1 was reached late (4.5 s, window [2, 4]); the rest can still meet the total.
    r = reschedule(EXAMPLE, [0.0, 4.5], now_s=4.6, remaining_min_s=0.8, windows=PREGRASP, total_s=TOTAL)
    np.testing.assert_allclose(r.minimal.lower_s, [0.0, 4.5, 5.4, 7.4], atol=TOL)
    np.testing.assert_allclose(r.minimal.upper_s, [0.0, 4.5, 6.0, 8.0], atol=TOL)
    assert r.times_s[1] == 4.5


def test_reschedule_state_bound_beyond_tube_upper_is_infeasible():
    with pytest.raises(PlanningError) as err:
        reschedule(EXAMPLE, [0.0, 2.0], now_s=2.5, remaining_min_s=5.0)
    assert err.value.reason == "window_infeasible"
    assert "event 2" in str(err.value) and "7.500" in str(err.value) and "4.400" in str(err.value)


# ---------------------------------------------------------------- error reasons and messages


def test_deadline_too_short_reports_shortest_total():
    with pytest.raises(PlanningError) as err:
        propagate(EXAMPLE, windows=PREGRASP, total_s=(0.0, 4.0))
    assert err.value.reason == "deadline_too_short"
    assert "4.800" in str(err.value)  # t_1 >= 2 (window), + 0.8 + 2.0


def test_deadline_too_long_reports_longest_total():
    with pytest.raises(PlanningError) as err:
        propagate(EXAMPLE, windows=PREGRASP, total_s=(20.0, 30.0))
    assert err.value.reason == "deadline_too_long"
    assert "12.400" in str(err.value)  # t_1 <= 4 (window), + 2.4 + 6.0


def test_window_infeasible_names_event_and_earliest_time():
    with pytest.raises(PlanningError) as err:
        propagate(EXAMPLE, windows=Windows.from_mapping(4, {2: (0.0, 2.0)}, names={2: "handover"}))
    assert err.value.reason == "window_infeasible"
    assert "event 2 ('handover')" in str(err.value) and "2.300" in str(err.value)
    with pytest.raises(PlanningError) as err:
        propagate(EXAMPLE, windows=Windows.from_mapping(4, {0: (1.0, 2.0)}))
    assert err.value.reason == "window_infeasible" and "event 0" in str(err.value)


# ---------------------------------------------------------------- what is left of a window after elapsed time


def test_remaining_window_clamps_a_passed_lower_bound_and_shifts_the_upper():
    # issue 17: the task's [5, 18] s seen from a replan at 5.065 s was handed to reschedule as [-0.065, 12.935]
    left = remaining_window((5.0, 18.0), 5.065)
    assert left.status is WindowStatus.OPEN and left.lo_s == 0.0 and left.hi_s == pytest.approx(12.935)
    assert remaining_window((5.0, 18.0), 2.0) == Remaining(3.0, 16.0, WindowStatus.OPEN)
    assert remaining_window((0.0, math.inf), 1e3) == Remaining(0.0, math.inf, WindowStatus.OPEN)
    assert remaining_window((5.0, 18.0), 18.0) == Remaining(0.0, 0.0, WindowStatus.OPEN)  # exactly at the deadline
    # the remaining window is always one reschedule accepts as a task total
    reschedule(EXAMPLE, [0.0], 0.5, 1.0, total_s=(left.lo_s, left.hi_s))


def test_remaining_window_past_its_upper_bound_is_missed_not_negative():
    assert remaining_window((5.0, 18.0), 18.001) == Remaining(0.0, 0.0, WindowStatus.MISSED)
    assert remaining_window([1.5, 6.0], 40.0).status == "missed"  # a StrEnum: reports print it as text


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: remaining_window((18.0, 5.0), 1.0, "duration"), "duration"),
        (lambda: remaining_window((math.nan, 5.0), 1.0), "window"),
        (lambda: remaining_window((1.0, 5.0), math.inf), "elapsed_s"),
        (lambda: remaining_window("soon", 1.0, "windows[2]"), "windows[2]"),
        (lambda: SegmentBounds([1.0, 2.0], [1.5, 1.0]), "segment 2"),
        (lambda: SegmentBounds([-1.0], [1.0]), "durations.lower_s"),
        (lambda: SegmentBounds([1.0, 2.0], [3.0]), "durations.upper_s"),
        (lambda: Windows([0.0, 5.0], [1.0, 4.0]), "event 1"),
        (lambda: Windows([0.0], [1.0], names=("a", "b")), "windows.names"),
        (lambda: propagate(EXAMPLE, total_s=(5.0, 4.0)), "total_s"),
        (lambda: propagate(EXAMPLE, windows=Windows.unconstrained(3)), "windows"),
        (lambda: propagate([1.0, 2.0]), "durations"),
        (lambda: schedule(EXAMPLE, alpha=0.5), "alpha"),
        (lambda: schedule(EXAMPLE, preferred_s=[1.0, 2.0]), "preferred_s"),
        (lambda: reschedule(EXAMPLE, [], 0.0, 1.0), "executed_s"),
        (lambda: reschedule(EXAMPLE, [0.0, 1.0, 2.0, 3.0], 3.0, 1.0), "executed_s"),
        (lambda: reschedule(EXAMPLE, [0.0, 2.0], 1.0, 1.0), "now_s"),
        (lambda: reschedule(EXAMPLE, [0.0], 1.0, -1.0), "remaining_min_s"),
        (lambda: reschedule(EXAMPLE, [0.0], 1.0, 2.0, remaining_max_s=1.0), "remaining_max_s"),
        (lambda: minimal_network(2, [(0, 2, 0.0, 1.0)]), "constraints[0]"),
    ],
)
def test_bad_arguments_raise_one_line_value_errors(call, field):
    with pytest.raises(ValueError) as err:
        call()
    assert field in str(err.value) and "\n" not in str(err.value)


def test_results_are_immutable():
    s = schedule(EXAMPLE, windows=PREGRASP, total_s=TOTAL)
    assert isinstance(s, Schedule)
    with pytest.raises(ValueError):
        s.times_s[1] = 3.0
    with pytest.raises(AttributeError):
        s.times_s = np.zeros(4)  # type: ignore[misc]


# ---------------------------------------------------------------- Floyd-Warshall oracle itself


def test_minimal_network_on_worked_example_and_negative_cycle():
    cons = chain_constraints(EXAMPLE.lower_s, EXAMPLE.upper_s, 0.0, PREGRASP.lower_s, PREGRASP.upper_s, TOTAL)
    lo, hi = oracle_windows(4, cons, 0.0)
    np.testing.assert_allclose(lo, [0.0, 2.0, 2.8, 5.0], atol=TOL)
    np.testing.assert_allclose(hi, [0.0, 4.0, 6.0, 8.0], atol=TOL)
    with pytest.raises(PlanningError) as err:
        minimal_network(3, [(0, 1, 2.0, 3.0), (1, 2, 2.0, 3.0), (0, 2, 0.0, 3.5)])
    assert err.value.reason == "stn_inconsistent"
    with pytest.raises(PlanningError):
        minimal_network(1, [(0, 0, 0.25, 1.0)])  # t_0 - t_0 >= 0.25
    np.testing.assert_array_equal(minimal_network(2, [(1, 1, -1.0, 1.0), (0, 1, 0.0, 0.0)]), np.zeros((2, 2)))


@FAST
@given(st.data())
def test_minimal_network_matches_scipy_floyd_warshall(data):
    n = data.draw(st.integers(1, 7))
    cons = data.draw(st.lists(
        st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(-12, 12), st.integers(0, 12)),
        max_size=12))
    cons = [(i, j, lo / 4, (lo + w) / 4) for i, j, lo, w in cons if i != j]  # scipy drops self-loops
    graph = np.full((n, n), np.inf)
    for i, j, lo, hi in cons:
        graph[i, j] = min(graph[i, j], hi)
        graph[j, i] = min(graph[j, i], -lo)
    try:  # null_value=inf keeps zero-weight edges, which a dense scipy graph would drop
        expected = floyd_warshall(csgraph_from_dense(graph, null_value=np.inf), directed=True)
        consistent = np.all(np.diag(expected) >= 0)
    except NegativeCycleError:
        consistent = False
    if consistent:
        np.testing.assert_array_equal(minimal_network(n, cons), expected)
    else:
        with pytest.raises(PlanningError):
            minimal_network(n, cons)


# ---------------------------------------------------------------- property tests on random chains


@st.composite
def chains(draw, max_segments=6):
    """A random chain problem on a 1/4 s grid: durations, windows (some one-sided), optional total."""
    n = draw(st.integers(1, max_segments))
    lo = [draw(st.integers(0, 12)) / 4 for _ in range(n)]
    hi = [math.inf if draw(st.integers(0, 7)) == 0 else l + draw(st.integers(0, 16)) / 4 for l in lo]
    start = draw(st.integers(-8, 8)) / 4
    win_lo, win_hi = [-math.inf] * (n + 1), [math.inf] * (n + 1)
    names = []
    for k in range(n + 1):
        kind = draw(st.sampled_from(["none", "none", "both", "lower", "upper"] if k else ["none"] * 6 + ["both"]))
        a = start + draw(st.integers(-4, 12 * (k + 1))) / 4
        b = a + draw(st.integers(0, 24)) / 4
        if kind in ("both", "lower"):
            win_lo[k] = a
        if kind in ("both", "upper"):
            win_hi[k] = b
        names.append(f"goal{k}" if kind != "none" else "")
    total = None
    if draw(st.booleans()):
        d_min = draw(st.integers(0, 12 * n)) / 4
        d_max = math.inf if draw(st.integers(0, 5)) == 0 else d_min + draw(st.integers(0, 24)) / 4
        total = (d_min, d_max)
    return SegmentBounds(lo, hi), start, Windows(win_lo, win_hi, tuple(names)), total


def _oracle_for(durations, start, windows, total):
    cons = chain_constraints(durations.lower_s, durations.upper_s, start, windows.lower_s, windows.upper_s, total)
    return oracle_windows(durations.n_segments + 1, cons, start)


_NUM = r"(-?\d+\.\d{3})"


@FAST
@given(chains())
def test_chain_propagation_equals_floyd_warshall(problem):
    durations, start, windows, total = problem
    expected = _oracle_for(durations, start, windows, total)
    try:
        got = propagate(durations, start_s=start, windows=windows, total_s=total)
    except PlanningError as err:
        assert expected is None, f"chain says infeasible ({err}) but the oracle found {expected}"
        _check_reason(err, durations, start, windows, total)
        return
    assert expected is not None, "chain found windows but the oracle says inconsistent"
    np.testing.assert_array_equal(got.lower_s, expected[0])
    np.testing.assert_array_equal(got.upper_s, expected[1])


def _check_reason(err, durations, start, windows, total):
    """The numbers a user is told to act on are true bounds, computed here by the oracle."""
    msg = str(err)
    assert "\n" not in msg
    n = durations.n_segments
    if err.reason == "deadline_too_short":
        assert total is not None
        relaxed = _oracle_for(durations, start, windows, (total[0], math.inf))
        if relaxed is not None:
            shortest = relaxed[0][n] - start
            assert shortest > total[1] and f"shortest achievable total {shortest:.3f} s" in msg
    elif err.reason == "deadline_too_long":
        assert total is not None
        relaxed = _oracle_for(durations, start, windows, (0.0, total[1]))
        if relaxed is not None:
            longest = relaxed[1][n] - start
            assert longest < total[0] and f"longest achievable total {longest:.3f} s" in msg
    else:
        assert err.reason == "window_infeasible"
        k = int(re.match(r"window_infeasible: event (\d+)", msg).group(1))
        assert math.isfinite(windows.lower_s[k]) or math.isfinite(windows.upper_s[k])
        m = re.search(r"window \[.*?\] s cannot be met: (earliest|latest) achievable time is " + _NUM, msg)
        if m:  # own window: the time quoted is the true bound over events 0..k without that window side
            lo, hi = windows.lower_s.copy(), windows.upper_s.copy()
            if m.group(1) == "earliest":
                hi[k] = math.inf
            else:
                lo[k] = -math.inf
            cons = chain_constraints(durations.lower_s[:k], durations.upper_s[:k], start, lo[: k + 1], hi[: k + 1],
                                     total if k == n else None)
            relaxed = oracle_windows(k + 1, cons, start)
            if relaxed is not None:
                bound = relaxed[0][k] if m.group(1) == "earliest" else relaxed[1][k]
                assert f"{bound:.3f}" == m.group(2)


@FAST
@given(chains(), st.lists(st.integers(0, 40), min_size=6, max_size=6), st.integers(4, 12), st.integers(1, 20))
def test_every_dispatched_schedule_satisfies_all_constraints(problem, pref_q, alpha_q, speed_q):
    durations, start, windows, total = problem
    assume(_oracle_for(durations, start, windows, total) is not None)
    n = durations.n_segments
    speed = speed_q / 20
    for kwargs in ({"alpha": alpha_q / 4}, {"preferred_s": [q / 4 for q in pref_q[:n]]}, {}, {"speed": speed}):
        s = schedule(durations, start_s=start, windows=windows, total_s=total, **kwargs)
        assert s.times_s[0] == start and len(s.binding) == n + 1
        assert_satisfies(s.times_s, durations, windows, total)
        assert np.all(s.minimal.lower_s - TOL <= s.times_s) and np.all(s.times_s <= s.minimal.upper_s + TOL)
        assert np.all(s.slack_s >= -TOL)
        pref = kwargs.get("preferred_s", (alpha_q / 4) * durations.lower_s if "alpha" in kwargs
                          else preferred_durations(durations, kwargs.get("speed", 1.0)))
        for j in range(1, n + 1):  # unclamped events sit exactly at their preference
            if s.binding[j] == "preferred":
                assert s.times_s[j] == pytest.approx(s.times_s[j - 1] + pref[j - 1], abs=TOL)


@FAST
@given(chains(), st.data())
def test_reschedule_agrees_with_oracle_and_never_moves_executed_events(problem, data):
    durations, start, windows, total = problem
    assume(_oracle_for(durations, start, windows, total) is not None)
    # executed times at 1.5 x T_min: multiples of 1/8 s, so the oracle comparison stays exact (RESERVE_S is not)
    nominal = schedule(durations, start_s=start, windows=windows, total_s=total, alpha=1.5)
    n = durations.n_segments
    k = data.draw(st.integers(1, n))
    executed = nominal.times_s[:k].copy()
    now = float(executed[-1] + data.draw(st.integers(0, 12)) / 4)
    rem_min = data.draw(st.integers(0, 16)) / 4
    rem_max = None if data.draw(st.booleans()) else rem_min + data.draw(st.integers(0, 16)) / 4
    hi_k = now + rem_max if rem_max is not None else executed[-1] + durations.upper_s[k - 1]

    cons = [(0, i, executed[i] - start, executed[i] - start) for i in range(1, k)]
    cons.append((0, k, now + rem_min - start, hi_k - start))
    cons += [(j - 1, j, durations.lower_s[j - 1], durations.upper_s[j - 1]) for j in range(k + 1, n + 1)]
    cons += chain_constraints([], [], start, windows.lower_s, windows.upper_s, None, first_window=k)
    if total is not None:
        cons.append((0, n, total[0], total[1]))
    expected = oracle_windows(n + 1, cons, start)
    try:
        r = reschedule(durations, executed, now, rem_min, remaining_max_s=rem_max, windows=windows, total_s=total)
    except PlanningError as err:
        assert expected is None, f"reschedule says infeasible ({err}) but the oracle found {expected}"
        assert err.reason in ("deadline_too_short", "deadline_too_long", "window_infeasible")
        return
    assert expected is not None, "reschedule found a schedule but the oracle says inconsistent"
    np.testing.assert_array_equal(r.times_s[:k], executed)
    np.testing.assert_array_equal(r.minimal.lower_s, expected[0])
    np.testing.assert_array_equal(r.minimal.upper_s, expected[1])
    assert r.binding[1:k] == ("executed",) * (k - 1)
    assert_satisfies(r.times_s, durations, windows, total, first=k, state=(k, now + rem_min, hi_k))
    assert np.all(np.isnan(r.slack_s[: k - 1])) and np.all(r.slack_s[k - 1 :] >= -TOL)
