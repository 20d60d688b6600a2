"""The state estimator: its gain, its exactness with a perfect model, and its noise on the real plant."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.executive import BANDWIDTH_RAD_S, Estimate, StateEstimator, TubeController, steady_state_gain
from chekhov_app.sim import Plant

SIGMA = 1e-3


@pytest.mark.parametrize("bandwidth, dt", [(10.0, 1e-3), (40.0, 1e-3), (40.0, 2e-3), (150.0, 5e-4)])
def test_gain_puts_the_poles_on_a_butterworth_circle(bandwidth, dt):
    """Kalman gain for white jerk vs white measurement noise: third-order Butterworth poles of radius ω."""
    k = steady_state_gain(dt, bandwidth)
    A = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    poles = np.log(np.linalg.eigvals((np.eye(3) - np.outer(k, [1.0, 0.0, 0.0])) @ A).astype(complex)) / dt
    np.testing.assert_allclose(np.abs(poles), bandwidth, rtol=0.02)
    angles = np.sort(np.degrees(np.abs(np.angle(poles))))
    np.testing.assert_allclose(angles, [120.0, 120.0, 180.0], atol=1.0)


def test_exact_with_a_perfect_model_and_no_noise(robot):
    """Torques from pinocchio's RNEA (+ damping) for a known motion: the filter reproduces the motion
    and reports no disturbance. Integrating the model with the filter's own one-step rule makes the
    measurements consistent, so any error would be the filter's."""
    dt = 1e-3
    rng = np.random.default_rng(0)
    q = robot.home_q.copy() - np.array([0, -0.5, 0, 0.5, 0, 0, 0])
    v = np.zeros(7)
    est = StateEstimator(robot, q0=q, qd0=v)
    for k in range(1, 801):
        a = 2.0 * np.sin(2 * np.pi * (k * dt) * (1.0 + np.arange(7) / 7) + rng.uniform(0, 0.01, 7))
        tau = robot.inverse_dynamics(q, v, a) + robot.damping * v
        q = q + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
        e = est.update(k * dt, q, tau, None)
    assert isinstance(e, Estimate) and e.t == pytest.approx(0.8)
    np.testing.assert_allclose(e.q, q, atol=1e-9)
    np.testing.assert_allclose(e.qd, v, atol=1e-6)
    np.testing.assert_allclose(e.disturbance, 0.0, atol=1e-3)


def _hold_run(robot, scene, *, steps, noise, model_error=None, seed=2):
    """The closed loop holding 'ready' with the estimator in the loop; returns estimate and truth per step."""
    q0 = scene.pose_q("ready")
    plant = Plant(robot, scene, noise_rad=noise, model_error=model_error, seed=seed)
    plant.reset(q0)
    est = StateEstimator(robot, q0=q0)
    ctl = TubeController(robot)
    zero = np.zeros(7)
    e = est.estimate
    rows = []
    for _ in range(steps):
        c = ctl.command(e, q0, zero, zero)
        plant.step(c.tau)
        e = est.update(plant.t, plant.encoders(), plant.applied_tau, c.friction_tau)
        rows.append((e.q - plant.q, e.qd - plant.qd, e.disturbance))
    return plant, est, np.array(rows)


def test_noise_is_cut_well_below_the_encoder_noise_at_rest(robot, scene):
    """1 mrad encoders, arm held still: the estimate's error is well below the measurement's."""
    _, _, rows = _hold_run(robot, scene, steps=3000, noise=SIGMA)
    err_q, err_v = rows[500:, 0], rows[500:, 1]
    rms_q = np.sqrt(np.mean(err_q**2, axis=0))
    assert rms_q.max() < 0.5 * SIGMA
    assert np.sqrt(np.mean(err_v**2)) < 0.05  # finite differences of the encoders: 1.4 rad/s
    assert np.abs(err_v).max() < 0.15


def test_disturbance_converges_to_the_model_error(robot, scene):
    """+20 % mass, held still. At rest the true acceleration is zero, so d̂ must become minus the
    acceleration pinocchio predicts from the applied torque, and the loop must apply the 1.2 g(q)
    the heavier arm needs. Checked on the joints where gravity dwarfs the 0.1 N m of dry friction
    (which the model leaves out and which creeps on the wrist joints)."""
    plant, est, rows = _hold_run(robot, scene, steps=1500, noise=0.0, model_error=[1.2] * 7)
    q = plant.q
    g = robot.gravity(q)
    heavy = np.abs(g) > 1.0  # 10x the friction
    assert heavy.sum() >= 2
    predicted = np.linalg.solve(robot.mass_matrix(q), plant.applied_tau - g)
    np.testing.assert_allclose(rows[-1, 2][heavy], -predicted[heavy], rtol=0.02)
    np.testing.assert_allclose(plant.applied_tau[heavy], 1.2 * g[heavy], rtol=0.01)
    # inside the goal box; the wrist still creeps against its soft dry friction (~6 mrad at 1.5 s)
    assert np.abs(plant.q - scene.pose_q("ready")).max() < 0.01


def test_bad_input_keeps_the_estimate(robot):
    est = StateEstimator(robot)
    before = est.estimate
    tau = np.zeros(7)
    for call, name in [
        (lambda: est.update(0.0, robot.home_q, tau, None), "t"),
        (lambda: est.update(-1.0, robot.home_q, tau, None), "t"),
        (lambda: est.update(0.001, robot.home_q[:6], tau, None), "q_meas"),
        (lambda: est.update(0.001, robot.home_q, [1.0, 2.0], None), "tau"),
        (lambda: est.update(0.001, np.full(7, np.nan), tau, None), "finite"),
        (lambda: est.update(0.001, robot.home_q, tau, friction_tau="x"), "friction_tau"),
        (lambda: StateEstimator(robot, bandwidth_rad_s=0.0), "bandwidth_rad_s"),
        (lambda: est.reset(0.0, [1.0]), "q"),
    ]:
        with pytest.raises(ValueError, match=name) as info:
            call()
        assert "\n" not in str(info.value)
    after = est.estimate
    assert after.t == before.t and np.array_equal(after.q, before.q) and np.array_equal(after.qd, before.qd)
    assert est.bandwidth_rad_s == BANDWIDTH_RAD_S


@pytest.mark.parametrize("forget", [False, True])
def test_a_brake_hold_is_learnt_as_disturbance_until_forgotten(robot, scene, forget):
    """The controller pulls 0.05 rad against the plant's brakes for 0.6 s, then the reference returns
    to where the arm was held. The brake torque became d̂; cancelling it after the release kicks the
    arm unless ``reset_disturbance`` is called when the hold ends."""
    q0 = scene.pose_q("ready")
    plant = Plant(robot, scene)
    plant.reset(q0)
    est = StateEstimator(robot, q0=q0)
    ctl = TubeController(robot)
    zero = np.zeros(7)
    e = est.estimate
    after = 0.0
    for k in range(1500):
        if k == 100:
            plant.freeze(0.6)
        c = ctl.command(e, q0 + 0.05 if 100 <= k < 700 else q0, zero, zero)
        plant.step(c.tau)
        e = est.update(plant.t, plant.encoders(), plant.applied_tau, c.friction_tau)
        if k == 700:
            assert plant.held is None and np.abs(e.disturbance).max() > 10.0
            if forget:
                e = est.reset_disturbance()
                assert not e.disturbance.any()
        if k > 700:
            after = max(after, float(np.abs(plant.q - q0).max()))
    if forget:
        assert after < 0.005
    else:
        assert after > 0.05
