"""The Ruckig facts the segment-following reference and its certificate rely on, against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from ruckig import InputParameter, Ruckig, RuckigError, Synchronization, Trajectory

from chekhov_app.robot.limits import Limits
from chekhov_app.tubes import ReferenceGenerator, Region, ReferenceSpec, SegmentFollower


@pytest.fixture(scope="module")
def follower(limits):
    return SegmentFollower(limits, *ReferenceSpec().shares())


def one_dof(v, a, j):
    otg, inp, traj = Ruckig(1), InputParameter(1), Trajectory(1)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    inp.target_position = [1.0]
    return otg, inp, traj


def test_one_dof_minimum_duration_is_exact_and_stays_on_the_segment():
    """Line facts: every T above the minimum is met exactly, and s(t) is monotone inside [s(0), 1],
    from rest and from the moving states where the full-limit part takes over."""
    rng = np.random.default_rng(0)
    for _ in range(60):
        v, a, j = rng.uniform(0.2, 2.0), rng.uniform(0.5, 4.0), rng.uniform(5.0, 40.0)
        otg, inp, traj = one_dof(v, a, j)
        otg.calculate(inp, traj)
        t_min = traj.duration
        inp.minimum_duration = t_min * rng.uniform(1.0, 4.0)
        otg.calculate(inp, traj)
        assert traj.duration == pytest.approx(inp.minimum_duration, abs=1e-9)
        p, vv, aa = traj.at_time(traj.duration * rng.uniform(0.1, 0.6))
        k = rng.uniform(1.05, 3.0)  # the full limits exceed the shared ones
        inp.current_position, inp.current_velocity, inp.current_acceleration = p, vv, aa
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v * k], [a * k], [j * k]
        inp.minimum_duration = None
        otg.calculate(inp, traj)
        t2 = traj.duration
        for T in (t2, t2 * rng.uniform(1.0, 5.0)):
            inp.minimum_duration = T
            otg.calculate(inp, traj)
            assert traj.duration == pytest.approx(T, abs=1e-9)
            ts = np.linspace(0, T, 300)
            s = np.array([traj.at_time(t)[0][0] for t in ts])
            sd = np.array([traj.at_time(t)[1][0] for t in ts])
            assert s.min() >= p[0] - 1e-12 and s.max() <= 1.0 + 1e-12 and sd.min() >= -1e-12


def test_unsynchronised_joints_are_independent(limits, follower):
    """The vertex sweep's premise: each joint's residual depends only on that joint's start."""
    rng = np.random.default_rng(2)
    region = Region.around(np.zeros(7), 0.03, 0.15)
    x, y = region.sample(rng, 2)
    y[:3], y[7:10] = x[:3], x[7:10]  # joints 1-3 share their start, joints 4-7 differ
    dx, jx, tx = follower.residual(x[:7], x[7:])
    dy, jy, ty = follower.residual(y[:7], y[7:])
    assert dx[:27] == dy[:27] and jx[:27] == jy[:27] and tx[:3] == ty[:3]
    assert dx[27:] != dy[27:]


def residual_grid(follower, n: int, half_q=0.03, half_v=0.15):
    """Dense (n × n) grid of every joint's (q, q̇) rectangle: residual duration and exact peak |r| per start."""
    from chekhov_app.tubes.profiles import segment_extremes, segments_from_profiles

    e = np.linspace(-half_q, half_q, n)
    v = np.linspace(-half_v, half_v, n)
    ee, vv = (g.ravel() for g in np.meshgrid(e, v))
    times, dts, js = [], [], []
    for a, b in zip(ee, vv):
        dt, jerk, dur = follower.residual(np.full(7, a), np.full(7, b))
        times.append(dur)
        dts.append(dt)
        js.append(jerk)
    k = len(ee)
    seg = segments_from_profiles(np.array(dts).reshape(k, 7, 9), np.array(js).reshape(k, 7, 9),
                                 np.repeat(ee[:, None], 7, 1), np.repeat(vv[:, None], 7, 1), 0.0,
                                 np.array(times).max(axis=1))
    ext = segment_extremes(seg)
    peak = np.maximum(np.abs(ext["position_min"]), np.abs(ext["position_max"]))
    return ee, vv, np.array(times), peak


def test_residual_time_and_peak_are_largest_at_the_corners(limits, follower):
    """T_lo and the corridor take the residual's corners; a dense 41 × 41 grid of each joint's
    rectangle (the corners included) never beats them, for the default split and for per-joint
    shares of other sizes (one per joint: 7 splits at once)."""
    other = SegmentFollower(limits, [0.16, 0.2, 0.3, 0.4, 0.5, 0.6, 0.9], [0.3, 0.5, 0.8, 1.2, 1.6, 2.5, 4.0],
                            [4.0, 6.0, 9.0, 12.0, 18.0, 25.0, 40.0])
    for f in (follower, other):
        ee, vv, times, peak = residual_grid(f, 41)
        corner = (np.abs(ee) == 0.03) & (np.abs(vv) == 0.15)
        assert times.max(axis=0) == pytest.approx(times[corner].max(axis=0), abs=1e-12)
        assert peak.max(axis=0) == pytest.approx(peak[corner].max(axis=0), abs=1e-12)
        # the worst corner is offset and speed both outwards, as the certificate argues
        for k in range(7):
            worst = np.argmax(peak[:, k])
            assert abs(ee[worst]) == 0.03 and ee[worst] * vv[worst] > 0
    # the default peak is the offset plus about the jerk-limited stopping distance, v (v/a + a/j) / 2
    a, j = 0.8, 12.0
    ee, vv, _, peak = residual_grid(follower, 2)
    assert peak.max() == pytest.approx(0.03 + 0.15 * (0.15 / a + a / j) / 2, abs=2e-3)


def test_residual_peak_on_peak_dense_sampling(follower):
    """The exact residual peak agrees with Ruckig's own sampling of the same motion."""
    otg, inp, traj = Ruckig(7), InputParameter(7), Trajectory(7)
    inp.synchronization = Synchronization.No
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (r.tolist() for r in follower.limits_residual)
    inp.current_position, inp.current_velocity, inp.target_position = [0.03] * 7, [0.15] * 7, [0.0] * 7
    otg.calculate(inp, traj)
    dense = np.abs([traj.at_time(t)[0] for t in np.linspace(0, traj.duration, 20001)]).max(axis=0)
    _, _, _, peak = residual_grid(follower, 2)
    assert peak.max(axis=0) == pytest.approx(dense, abs=1e-8)


def test_direct_generator_meets_durations_exactly(limits, edges):
    """The 7-DOF fallback: every duration above the minimum is met, below it the minimum is returned."""
    gen = ReferenceGenerator(limits)
    for q_a, q_b in zip(*edges):
        t_min = gen.trajectory(q_a, np.zeros(7), q_b).duration
        for T in t_min * np.array([1.0, 1.5, 4.0]):
            assert gen.trajectory(q_a, np.zeros(7), q_b, T).duration == pytest.approx(T, abs=1e-9)
        assert gen.trajectory(q_a, np.zeros(7), q_b, 0.5 * t_min).duration == pytest.approx(t_min, abs=1e-9)


def test_boundary_case_that_ruckig_throws_on_is_nudged():
    """Ruckig 0.19.4 fails in step 1 for a rest-to-rest move of exactly 2a³/j² from this start."""
    limits = Limits(acceleration=[2, 2, 3, 3, 6, 6, 6], jerk=[20, 20, 30, 30, 60, 60, 60])
    q0 = np.array([2.185354520412272, 0.07768703161082119, 1.450292465242464, -0.5534748602803456,
                   -4.551524103078696 + 4.0, 0.8389763987122885, 0.9621764033376827])
    q1 = q0 + 0.06
    otg, inp, traj = Ruckig(7), InputParameter(7), Trajectory(7)
    inp.current_position, inp.target_position = q0.tolist(), q1.tolist()
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits.velocity, limits.acceleration, limits.jerk
    try:
        otg.calculate(inp, traj)
        raw_failed = False
    except RuckigError:
        raw_failed = True
    got = ReferenceGenerator(limits).trajectory(q0, np.zeros(7), q1)
    # joint 3 (a=3, j=30): d = 2a³/j² is the pure jerk pulse that just touches a_max, T = 4a/j = 0.4 s
    one = ReferenceGenerator(limits).independent_min_durations(q0 + 1e-7, np.zeros(7), q1)
    assert got.duration == pytest.approx(one.max(), abs=1e-6)
    assert one[2] == pytest.approx(0.4, abs=1e-5)
    if not raw_failed:
        pytest.skip("this Ruckig build no longer fails on the boundary case (the nudge is harmless)")


def test_follower_rejects_shares_at_or_above_the_limits(limits):
    with pytest.raises(ValueError, match="residual_acceleration: joint 1 value 2.0 must be > 0 and below"):
        SegmentFollower(limits, 0.2, 2.0, 12.0)
    with pytest.raises(ValueError, match="residual_velocity: joint 1 value 0.0"):
        SegmentFollower(limits, 0.0, 0.8, 12.0)
    with pytest.raises(ValueError, match="limits: expected a Limits"):
        SegmentFollower("wam", 0.2, 0.8, 12.0)


def test_brake_comes_to_rest_inside_the_limits_from_any_state(limits):
    """The executive's stop: from states a shove leaves (beyond the velocity limits, past a joint stop) each
    joint reaches rest inside its range with the inset."""
    gen = ReferenceGenerator(limits)
    rng = np.random.default_rng(3)
    lo, hi = limits.position_lower, limits.position_upper
    for i in range(200):
        q = rng.uniform(lo - 0.3, hi + 0.3)  # some joints past a stop
        v = rng.uniform(-3.0, 3.0, 7) * limits.velocity  # up to 3x the velocity limit
        traj = gen.brake(q, v)
        t = np.linspace(0.0, traj.duration, 400)
        P = np.array([traj.at_time(x)[0] for x in t])
        V = np.array([traj.at_time(x)[1] for x in t])
        assert np.allclose(V[-1], 0.0, atol=1e-9), i
        assert np.all(P[-1] >= lo + 0.05 - 1e-9) and np.all(P[-1] <= hi - 0.05 + 1e-9), (i, P[-1])
    # From inside the range at a speed that can be stopped in time, the brake never leaves the range.
    for i in range(200):
        q = rng.uniform(lo + 0.5, hi - 0.5)
        v = rng.uniform(-1.0, 1.0, 7) * limits.velocity * 0.5
        traj = gen.brake(q, v)
        P = np.array([traj.at_time(x)[0] for x in np.linspace(0.0, traj.duration, 400)])
        assert np.all(P >= lo) and np.all(P <= hi), i
    # Unsynchronised: a joint already at rest is not dragged along by a fast one.
    q = (lo + hi) / 2
    v = np.zeros(7)
    v[0] = limits.velocity[0]
    P = np.array([gen.brake(q, v).at_time(x)[0] for x in np.linspace(0.0, 1.0, 50)])
    assert np.allclose(P[:, 1:], q[1:], atol=1e-12)


def test_emergency_brake_uses_the_stronger_acceleration_and_restores_the_limits(limits):
    gen = ReferenceGenerator(limits)
    q = (limits.position_lower + limits.position_upper) / 2
    v = 0.9 * limits.velocity
    before = gen.independent_min_durations(q, v, q + 0.5)
    normal = gen.brake(q, v)
    strong = gen.brake(q, v, acceleration=5.0 * limits.acceleration)
    assert strong.duration < 0.5 * normal.duration
    reach = lambda t: np.abs(np.array(t.at_time(t.duration)[0]) - q)  # noqa: E731
    assert np.all(reach(strong) < reach(normal))
    assert np.allclose(gen.independent_min_durations(q, v, q + 0.5), before)  # planning limits are back
