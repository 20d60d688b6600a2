"""The certified reference the planner and executive sample: on the segment, within limits, on time."""

from __future__ import annotations

import time

import numpy as np
import pytest

from chekhov_app.tubes import (Reference, ReferenceGenerator, build_tube, corridor_ratio, reference, sample_reference,
                               segment_extremes, tube_generator)


@pytest.fixture(scope="module")
def tube(limits, edges):
    t = build_tube(edges[0][2], edges[1][2], limits, rng=0)
    assert t.valid, t.reason
    return t


@pytest.fixture(scope="module")
def gen(tube):
    return tube_generator(tube)


def inside_corridor(q, q_a, q_b, radius):
    """Oracle independent of ``corridor_ratio``: joint i keeps |q_i − q_a_i − s d_i| <= r_i for s in an
    interval; a point is in C(r) iff those intervals and [0, 1] intersect."""
    d = q_b - q_a
    e = q - q_a
    lo, hi = np.zeros(len(q)), np.ones(len(q))
    ok = np.ones(len(q), dtype=bool)
    for i in range(len(d)):
        if d[i] == 0:
            ok &= np.abs(e[:, i]) <= radius[i]
            continue
        a, b = (e[:, i] - radius[i]) / d[i], (e[:, i] + radius[i]) / d[i]
        lo, hi = np.maximum(lo, np.minimum(a, b)), np.minimum(hi, np.maximum(a, b))
    return ok & (lo <= hi + 1e-12)


def distance_to_segment(q, q_a, q_b, iters: int = 100):
    """min over s ∈ [0, 1] of the largest joint distance |q − q_a − s d|∞ (rad), per point: the function
    is convex in s, so a ternary search on all points at once finds it to ~1e-15."""
    d = q_b - q_a
    e = q - q_a
    lo, hi = np.zeros(len(q)), np.ones(len(q))

    def f(s):
        return np.max(np.abs(e - s[:, None] * d), axis=1)

    for _ in range(iters):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        left = f(m1) <= f(m2)
        hi, lo = np.where(left, m2, hi), np.where(left, lo, m1)
    return f(0.5 * (lo + hi))


def dense(ref, n: int = 1501):
    times = np.linspace(0.0, ref.duration, n)
    return times, *sample_reference(ref, times)


def assert_within_limits(tube, ref, times, q, qd, qdd):
    tol = 1 + 1e-9
    assert np.all(np.abs(qd) <= tube.max_velocity * tol)
    assert np.all(np.abs(qdd) <= tube.max_acceleration * tol)
    jerk = np.abs(np.diff(qdd, axis=0)) / np.diff(times)[:, None]  # finite differences never exceed the peak
    assert np.all(jerk <= tube.max_jerk * (1 + 1e-6))
    ext = segment_extremes(ref.segments)  # exact peaks (the kernel itself is tested in test_profiles)
    assert np.all(ext["velocity"] <= tube.max_velocity * tol)
    assert np.all(ext["acceleration"] <= tube.max_acceleration * tol)
    assert np.all(ext["jerk"] <= tube.max_jerk * tol)


def test_from_rest_at_q_a_the_reference_is_exactly_on_the_segment(tube, gen):
    x0 = np.concatenate([tube.q_a, np.zeros(7)])
    t_lo, t_hi = tube.duration_bounds
    for T in (0.0, t_lo, tube.nominal_duration_s, t_hi):
        ref = reference(tube, x0, T, generator=gen)
        assert ref.mode == "start"
        assert ref.duration == pytest.approx(T if T else tube.t_min_centre_s, abs=1e-9)
        times, q, qd, qdd = dense(ref)
        d = tube.q_b - tube.q_a
        s = np.clip((q - tube.q_a) @ d / (d @ d), 0, 1)
        off = np.abs(q - tube.q_a - s[:, None] * d).max()
        assert off < 1e-9, off
        assert np.all(np.diff(s) >= -1e-12)  # it moves forward only
        assert np.abs(q[-1] - tube.q_b).max() < 1e-9 and np.abs(qd[-1]).max() < 1e-9
        assert_within_limits(tube, ref, times, q, qd, qdd)


def test_from_the_start_region_on_time_within_limits_and_inside_the_corridor(tube, gen):
    """Vertices and interior points of R_i, durations at both ends of D and inside it."""
    rng = np.random.default_rng(0)
    t_lo, t_hi = tube.duration_bounds
    starts = np.vstack([tube.start_region.sample_vertices(rng, 12), tube.start_region.sample(rng, 12)])
    assert np.all(tube.corridor_radius <= 0.05)
    worst = 0.0
    for i, x0 in enumerate(starts):
        T = (t_lo, t_hi, rng.uniform(t_lo, t_hi))[i % 3]
        ref = reference(tube, x0, T, generator=gen)
        assert ref.mode == "start" and ref.residual_time_s <= tube.residual_time_s + 1e-12
        assert ref.duration == pytest.approx(T, abs=1e-9)
        times, q, qd, qdd = dense(ref)
        assert np.allclose(q[0], x0[:7], atol=1e-12) and np.allclose(qd[0], x0[7:], atol=1e-12)
        assert tube.goal_region.contains(np.concatenate([q[-1], qd[-1]]), tol=1e-9)  # rounding: a bound may be 0
        assert np.abs(q[-1] - tube.q_b).max() < 1e-9 and np.abs(qd[-1]).max() < 1e-9
        assert_within_limits(tube, ref, times, q, qd, qdd)
        assert inside_corridor(q, tube.q_a, tube.q_b, tube.corridor_radius).all()
        # once the residual is at rest the reference is on the segment itself
        after = times >= ref.residual_time_s
        assert inside_corridor(q[after], tube.q_a, tube.q_b, np.full(7, 1e-9)).all()
        worst = max(worst, distance_to_segment(q[::10], tube.q_a, tube.q_b).max())
    # the samples reach most of the corridor: it is not loose
    assert 0.6 * tube.corridor_radius.max() < worst <= tube.corridor_radius.max()


def test_worst_vertex_nearly_fills_the_corridor(tube, gen):
    """Offset and speed outwards on every joint: the certified radius is what it takes."""
    x0 = tube.start_region.hi
    ref = reference(tube, x0, tube.nominal_duration_s, generator=gen)
    ratio, _ = corridor_ratio(ref.segments, tube.q_a, tube.q_b, tube.corridor_radius, 2001)
    assert 0.8 < ratio[0] <= 1.0


def reseed_state(tube, gen, frac, push_q=0.0, push_v=0.0, seed=0):
    """The nominal reference's state part way along the edge, optionally pushed."""
    rng = np.random.default_rng(seed)
    T = tube.nominal_duration_s
    ref = reference(tube, np.concatenate([tube.q_a, np.zeros(7)]), T, generator=gen)
    t = frac * T
    q, qd, qdd = (x[0] for x in sample_reference(ref, [t]))
    x = np.concatenate([q + rng.uniform(-push_q, push_q, 7), qd + rng.uniform(-push_v, push_v, 7)])
    return x, qdd, T - t


@pytest.mark.parametrize("frac, push_q, push_v", [(0.05, 0.0, 0.0), (0.4, 0.0, 0.0), (0.4, 0.015, 0.2),
                                                  (0.6, 0.01, 0.05), (0.2, 0.02, 0.15)])
def test_reseed_mid_edge_meets_the_remaining_time(tube, gen, frac, push_q, push_v):
    x, a0, remaining = reseed_state(tube, gen, frac, push_q, push_v, seed=int(100 * frac))
    ref = reference(tube, x, remaining, a0=a0, generator=gen)
    assert ref.mode == "reseed"
    assert ref.duration == pytest.approx(remaining, abs=1e-9)
    times, q, qd, qdd = dense(ref)
    assert np.allclose(q[0], x[:7], atol=1e-12) and np.allclose(qd[0], x[7:], atol=1e-12)
    assert np.allclose(qdd[0], a0, atol=1e-9)
    assert tube.goal_region.contains(np.concatenate([q[-1], qd[-1]]), tol=1e-9)  # rounding: a bound may be 0
    assert_within_limits(tube, ref, times, q, qd, qdd)
    dev = distance_to_segment(q[::10], tube.q_a, tube.q_b)
    if push_q == 0 and push_v == 0:
        assert dev.max() < 1e-6  # continuing from the reference's own state stays on the segment
    else:  # back on the segment once the residual is at rest, and never far from it before
        assert dev.max() <= push_q + 0.1
        assert inside_corridor(q[times >= ref.residual_time_s], tube.q_a, tube.q_b, np.full(7, 1e-9)).all()


def test_reseed_after_a_hold_and_when_too_late(tube, gen):
    x, _, remaining = reseed_state(tube, gen, 0.4)
    held = np.concatenate([x[:7], np.zeros(7)])  # the arm was held still; the schedule moved by the hold
    ref = reference(tube, held, remaining, a0=np.zeros(7), generator=gen)
    assert ref.mode == "reseed" and ref.duration == pytest.approx(remaining, abs=1e-9)
    times, q, qd, qdd = dense(ref)
    assert_within_limits(tube, ref, times, q, qd, qdd)
    assert distance_to_segment(q[::10], tube.q_a, tube.q_b).max() < 1e-6
    # far too little time left: reported as a longer duration, which is then met exactly
    late = reference(tube, held, 0.05, a0=np.zeros(7), generator=gen)
    assert late.duration > 0.05
    again = reference(tube, held, late.duration, a0=np.zeros(7), generator=gen)
    assert again.duration == pytest.approx(late.duration, abs=1e-9)
    fastest = reference(tube, held, 0.0, a0=np.zeros(7), generator=gen)
    assert fastest.duration == pytest.approx(late.duration, abs=1e-9)
    # the fastest from R_i is what T_lo was built from
    start_fastest = reference(tube, tube.start_region.hi, 0.0, generator=gen)
    assert start_fastest.duration <= tube.duration_bounds[0]


def test_a_state_no_split_fits_gets_the_direct_reference(tube, gen):
    """Fast sideways motion mid-edge: the segment reference would break a limit, so plain Ruckig answers."""
    x, a0, remaining = reseed_state(tube, gen, 0.5)
    d = tube.q_b - tube.q_a
    side = np.where(np.arange(7) % 2 == 0, 1.0, -1.0) * np.sign(d)
    x[7:] = 0.95 * tube.max_velocity * side
    ref = reference(tube, x, remaining, a0=a0, generator=gen)
    assert ref.mode == "direct"
    times, q, qd, qdd = dense(ref)
    assert np.allclose(q[0], x[:7]) and np.abs(q[-1] - tube.q_b).max() < 1e-9
    assert_within_limits(tube, ref, times, q, qd, qdd)


def test_sample_reference_agrees_with_at_time_and_takes_ruckig_trajectories(tube, gen, limits):
    ref = reference(tube, tube.start_region.lo, tube.duration_bounds[1], generator=gen)
    assert isinstance(ref, Reference)
    times = np.linspace(0, ref.duration, 37)
    q, qd, qdd = sample_reference(ref, times)
    at = np.array([np.stack(ref.at_time(t)) for t in times])
    assert np.abs(q - at[:, 0]).max() < 1e-12 and np.abs(qdd - at[:, 2]).max() < 1e-12
    q_late, _, _ = sample_reference(ref, [ref.duration + 5.0])  # clamped to the end
    assert np.allclose(q_late[0], tube.q_b, atol=1e-9)
    traj = ReferenceGenerator(limits).trajectory(tube.q_a, np.zeros(7), tube.q_b, 2.0)
    q, _, qdd = sample_reference(traj, times)
    ruck = np.array([traj.at_time(t) for t in times])
    assert np.abs(q - ruck[:, 0]).max() < 1e-9 and np.abs(qdd - ruck[:, 2]).max() < 1e-9


def test_reference_call_cost_smoke(tube, gen):
    """Generous smoke bound only (the executive re-seeds on events; measured ≈0.1 ms in docs/tubes.md)."""
    x, a0, remaining = reseed_state(tube, gen, 0.4, 0.01, 0.1)
    t = time.perf_counter()
    for _ in range(50):
        reference(tube, x, remaining, a0=a0, generator=gen)
    assert (time.perf_counter() - t) / 50 < 5e-3


def test_reference_bad_input(tube):
    with pytest.raises(ValueError, match="x0: expected 14 finite values"):
        reference(tube, np.zeros(7), 1.0)
    with pytest.raises(ValueError, match="duration_s: must be a finite number >= 0"):
        reference(tube, tube.start_region.center, -1.0)
    with pytest.raises(ValueError, match="a0: expected 7 finite values"):
        reference(tube, tube.start_region.center, 1.0, a0=np.zeros(3))
    with pytest.raises(ValueError, match="times: values must be finite"):
        sample_reference(reference(tube, tube.start_region.center, 1.0), [np.nan])
