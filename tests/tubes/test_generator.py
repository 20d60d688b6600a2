"""ReferenceGenerator: the Ruckig facts the tube construction relies on."""

from __future__ import annotations

import numpy as np
import pytest
from ruckig import InputParameter, Ruckig, RuckigError, Trajectory

from chekhov_app.robot.limits import Limits
from chekhov_app.tubes import ReferenceGenerator, Region


def test_synchronised_min_time_is_max_of_independent(limits, edges):
    """Rest targets have no blocked duration intervals, so sync T_min = max of per-joint T_min."""
    gen = ReferenceGenerator(limits)
    rng = np.random.default_rng(0)
    for q_a, q_b in zip(*edges):
        for x in Region.around(q_a, 0.03, 0.15).sample(rng, 50):
            sync = gen.trajectory(x[:7], x[7:], q_b).duration
            assert sync == pytest.approx(gen.independent_min_durations(x[:7], x[7:], q_b).max(), abs=1e-9)


def test_minimum_duration_is_exact_above_t_min(limits, edges):
    gen = ReferenceGenerator(limits)
    rng = np.random.default_rng(1)
    for q_a, q_b in zip(*edges):
        t_min = gen.trajectory(q_a, np.zeros(7), q_b).duration
        for T in t_min * np.array([1.0, 1.0001, 1.5, 3.0, 10.0]) + rng.uniform(0, 1e-3):
            assert gen.trajectory(q_a, np.zeros(7), q_b, T).duration == pytest.approx(T, abs=1e-9)
        # below T_min Ruckig returns its own minimum: the "cannot make it" signal
        assert gen.trajectory(q_a, np.zeros(7), q_b, 0.5 * t_min).duration == pytest.approx(t_min, abs=1e-9)


def test_joints_are_independent_at_fixed_duration(limits, edges):
    """The vertex sweep's premise: at a fixed feasible T a joint's motion ignores the other joints."""
    gen = ReferenceGenerator(limits)
    rng = np.random.default_rng(2)
    q_a, q_b = edges[0][3], edges[1][3]
    region = Region.around(q_a, 0.03, 0.15)
    T = 1.5 * gen.trajectory(q_a, np.zeros(7), q_b).duration + 0.5
    x, y = region.sample(rng, 2)
    y[:3] = x[:3]
    y[7:10] = x[7:10]  # joints 1-3 share their start, joints 4-7 differ
    tx, ty = gen.trajectory(x[:7], x[7:], q_b, T), gen.trajectory(y[:7], y[7:], q_b, T)
    for t in np.linspace(0, T, 50):
        px, py = np.array(tx.at_time(t)[0]), np.array(ty.at_time(t)[0])
        assert np.array_equal(px[:3], py[:3])
    assert not np.allclose(np.array(tx.at_time(T / 2)[0])[3:], np.array(ty.at_time(T / 2)[0])[3:])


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
    one_dof = ReferenceGenerator(limits).independent_min_durations(q0 + 1e-7, np.zeros(7), q1)
    assert got.duration == pytest.approx(one_dof.max(), abs=1e-6)
    assert one_dof[2] == pytest.approx(0.4, abs=1e-5)
    if not raw_failed:
        pytest.skip("this Ruckig build no longer fails on the boundary case (the nudge is harmless)")
