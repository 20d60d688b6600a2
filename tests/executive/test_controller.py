"""Computed-torque tracking on the MuJoCo plant: the law itself, goal-region arrival, disturbances, cost."""

from __future__ import annotations

import time

import numpy as np
import pytest

from chekhov_app.executive import Command, Estimate, StateEstimator, TubeController
from chekhov_app.executive.controller import FRICTION_KNEE_RAD_S
from chekhov_app.robot.limits import Limits
from chekhov_app.sim import Plant
from chekhov_app.tubes import ReferenceGenerator, build_tube, reference, sample_reference


@pytest.fixture(scope="module")
def tube(robot, scene):
    """The flow tube of the collision-free edge home -> ready (±0.01 rad, ±0.05 rad/s goal box)."""
    return build_tube(scene.pose_q("home"), scene.pose_q("ready"), robot.limits, rng=0)


def track(robot, scene, tube, *, noise=0.0, model_error=None, push=None, controller=None, limits=None,
          check_contacts=False, tell_estimator=True):
    """Fly the tube's reference at its nominal duration on the plant, estimator in the loop.

    Returns a dict with the true state at t_f, the worst tracking error, estimator errors during the
    motion, the saturation report and how many commands were clipped.
    """
    q_a = scene.pose_q("home")
    duration = tube.nominal_duration_s
    if limits is None:
        traj = reference(tube, np.concatenate([q_a, np.zeros(7)]), duration)
    else:  # a reference under other limits (e.g. beyond what the torques allow)
        traj = ReferenceGenerator(limits).trajectory(q_a, np.zeros(7), tube.q_b)  # time-optimal
    plant = Plant(robot, scene, noise_rad=noise, model_error=model_error, seed=4)
    plant.reset(q_a)
    est = StateEstimator(robot, q0=q_a)
    ctl = controller
    if ctl is None:
        ctl = TubeController(robot)
        ctl.use_tube(tube)
    n = int(round(traj.duration / plant.dt_s))
    Q, QD, QDD = sample_reference(traj, np.arange(n + 1) * plant.dt_s)
    e = est.estimate
    worst, err_q, err_v, clipped, contacts = 0.0, [], [], 0, 0
    for k in range(n):
        if push is not None and k == push[0]:
            plant.push(*push[1:])
        c = ctl.command(e, Q[k], QD[k], QDD[k])
        clipped += c.any_saturated
        plant.step(c.tau)
        e = est.update(plant.t, plant.encoders(), plant.applied_tau, c.friction_tau if tell_estimator else None)
        worst = max(worst, float(np.abs(plant.q - Q[k + 1]).max()))
        err_q.append(e.q - plant.q)
        err_v.append(e.qd - plant.qd)
        if check_contacts and k % 50 == 0:
            contacts += len(plant.robot_obstacle_contacts())
    return dict(x=np.concatenate([plant.q, plant.qd]), t=plant.t, duration=traj.duration, worst=worst,
                err_q=np.array(err_q), err_v=np.array(err_v), saturation=plant.saturation, clipped=clipped,
                contacts=contacts, plant=plant)


def in_goal(tube, x) -> bool:
    return bool(tube.goal_region.contains(x))


# ---------------------------------------------------------------------------------------------- the law

def test_torque_is_computed_torque(robot):
    """Against the textbook form with pinocchio's CRBA mass matrix (RNEA is what the controller uses)."""
    rng = np.random.default_rng(1)
    lim = robot.limits
    ctl = TubeController(robot, kp=[90, 100, 110, 120, 130, 140, 150], kd=25.0)
    for _ in range(20):
        q = rng.uniform(lim.position_lower, lim.position_upper)
        v = rng.uniform(-0.5, 0.5, 7)
        dist = rng.uniform(-1, 1, 7)
        ref_q, ref_qd, ref_qdd = q + rng.uniform(-0.01, 0.01, 7), v + rng.uniform(-0.05, 0.05, 7), rng.uniform(-1, 1, 7)
        cmd = ctl.command(Estimate(0.0, q, v, dist), ref_q, ref_qd, ref_qdd)
        a = ref_qdd + ctl.kp * (ref_q - q) + ctl.kd * (ref_qd - v) - dist
        friction = robot.frictionloss * np.tanh(ref_qd / FRICTION_KNEE_RAD_S)
        expected = robot.mass_matrix(q) @ a + robot.inverse_dynamics(q, v, np.zeros(7)) + robot.damping * v + friction
        assert isinstance(cmd, Command) and not cmd.any_saturated
        np.testing.assert_allclose(cmd.tau, expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cmd.friction_tau, friction, atol=1e-12)
    plain = TubeController(robot, reject_disturbance=False, friction_knee_rad_s=None)
    cmd = plain.command(Estimate(0.0, q, v, dist), ref_q, ref_qd, ref_qdd)
    a = ref_qdd + 100 * (ref_q - q) + 20 * (ref_qd - v)
    np.testing.assert_allclose(cmd.tau, robot.inverse_dynamics(q, v, a) + robot.damping * v, atol=1e-9)
    assert not cmd.friction_tau.any()


def test_impossible_acceleration_is_clipped_and_reported(robot):
    ctl = TubeController(robot)
    rng = np.random.default_rng(2)
    lim = robot.limits
    for _ in range(10):
        q = rng.uniform(lim.position_lower, lim.position_upper)
        qdd = rng.choice([-1.0, 1.0], 7) * rng.uniform(0.0, 3000.0, 7)
        cmd = ctl.command(Estimate(0.0, q, np.zeros(7), np.zeros(7)), q, np.zeros(7), qdd)
        wanted = robot.mass_matrix(q) @ qdd + robot.gravity(q)
        np.testing.assert_array_equal(cmd.saturated, np.abs(wanted) > lim.torque)
        np.testing.assert_allclose(cmd.tau, np.clip(wanted, -lim.torque, lim.torque), atol=1e-9)
        assert cmd.any_saturated


def test_gains_come_from_the_tube(robot, tube):
    ctl = TubeController(robot, kp=1.0, kd=1.0)
    ctl.use_tube(tube)
    np.testing.assert_array_equal(ctl.kp, tube.kp)
    np.testing.assert_array_equal(ctl.kd, tube.kd)


# ---------------------------------------------------------------------------------------------- closed loop

def test_tracks_into_the_goal_region_at_the_reference_duration(robot, scene, tube):
    run = track(robot, scene, tube, check_contacts=True)
    assert run["t"] == pytest.approx(tube.nominal_duration_s, abs=1e-3)
    assert in_goal(tube, run["x"]), run["x"] - tube.goal_region.center
    assert run["worst"] < 0.01
    assert run["contacts"] == 0 and run["clipped"] == 0


def test_encoder_noise_still_ends_in_the_goal_region(robot, scene, tube):
    """1 mrad encoders; the estimator's velocity error stays bounded while the arm moves."""
    run = track(robot, scene, tube, noise=1e-3)
    assert in_goal(tube, run["x"])
    moving = slice(100, len(run["err_v"]) - 100)
    assert np.sqrt(np.mean(run["err_v"][moving] ** 2)) < 0.05
    assert np.abs(run["err_v"][moving]).max() < 0.2
    assert np.sqrt(np.mean(run["err_q"][moving] ** 2)) < 0.6e-3  # below the encoder noise while moving


def test_heavier_plant_still_ends_in_the_goal_region(robot, scene, tube):
    """+20 % on every link's mass and inertia, unknown to the controller; with encoder noise too."""
    run = track(robot, scene, tube, noise=1e-3, model_error=[1.2] * 7)
    assert in_goal(tube, run["x"]), run["x"] - tube.goal_region.center
    assert run["worst"] < 0.03


def test_push_on_link4_is_recovered(robot, scene, tube):
    """40 N sideways on the forearm for 0.1 s at t = 1 s, mid-motion: knocked off, back in the box by t_f."""
    run = track(robot, scene, tube, push=(1000, "link4", (0.0, 40.0, 0.0), (0.0, 0.0, 0.0), 0.1))
    assert run["worst"] > 0.02  # the push mattered
    assert in_goal(tube, run["x"])


def test_plain_pd_misses_the_goal_region(robot, scene, tube):
    """Why the controller cancels friction and d̂: without them dry friction holds a wrist joint back."""
    plain = TubeController(robot, reject_disturbance=False, friction_knee_rad_s=None)
    run = track(robot, scene, tube, controller=plain)
    assert not in_goal(tube, run["x"]) and run["worst"] > 0.05


def test_the_estimator_must_hear_of_the_friction_feed_forward(robot, scene, tube):
    """Why ``StateEstimator.update`` requires ``friction_tau``: unaware of it, d̂ learns to cancel the
    friction the feed-forward already pays, and the controller then pays it twice."""
    run = track(robot, scene, tube, tell_estimator=False)
    assert not in_goal(tube, run["x"]) and run["worst"] > 0.1


def test_saturation_is_reported_under_an_impossible_reference(robot, scene, tube):
    """The same edge, time-optimal at 10x the velocity and 200x the acceleration and jerk limits
    (0.32 s instead of 4 s; the unloaded WAM model has torque headroom to spare below that)."""
    fast = Limits(velocity=10 * robot.limits.velocity, acceleration=200 * robot.limits.acceleration,
                  jerk=200 * robot.limits.jerk)
    run = track(robot, scene, tube, limits=fast)
    assert run["clipped"] > 0 and run["saturation"].fraction > 0.0
    assert run["saturation"].saturated_steps == run["clipped"]
    assert np.all(np.abs(run["plant"].applied_tau) <= robot.limits.torque)


def test_bad_input_names_the_argument(robot):
    ctl = TubeController(robot)
    q = robot.home_q
    ok = Estimate(0.0, q, np.zeros(7), np.zeros(7))
    z = np.zeros(7)
    for call, name in [
        (lambda: ctl.command(ok, q[:6], z, z), "ref_q"),
        (lambda: ctl.command(ok, q, z, "fast"), "ref_qdd"),
        (lambda: ctl.command(Estimate(0.0, q, z, np.full(7, np.nan)), q, z, z), "estimate.disturbance"),
        (lambda: ctl.command(ok, q, np.full(7, np.inf), z), "ref_qd"),
        (lambda: ctl.set_gains(-1.0, 20.0), "kp"),
        (lambda: ctl.set_gains(100.0, [1, 2]), "kd"),
        (lambda: TubeController(robot, friction_knee_rad_s=0.0), "friction_knee_rad_s"),
    ]:
        with pytest.raises(ValueError, match=name) as info:
            call()
        assert "\n" not in str(info.value)


# ---------------------------------------------------------------------------------------------- cost

def test_cycle_cost(robot, scene, tube, capsys):
    """Plant step + controller + estimator per 1 ms cycle over a 5 s tracking run (the tube's motion,
    then holding). Prints p50/p99 and the real-time factor; asserts only a generous smoke bound."""
    q_a = scene.pose_q("home")
    traj = reference(tube, np.concatenate([q_a, np.zeros(7)]), tube.nominal_duration_s)
    plant = Plant(robot, scene, noise_rad=1e-3)
    est, ctl = StateEstimator(robot, q0=q_a), TubeController(robot)
    n = 5000
    Q, QD, QDD = sample_reference(traj, np.arange(n) * plant.dt_s)
    best_rtf, cycles = 0.0, None
    for _ in range(3):  # the machine is shared: keep the best of three
        plant.reset(q_a)
        e = est.reset(0.0, q_a)
        per = np.empty(n)
        pc = time.perf_counter
        t_start = pc()
        for k in range(n):
            t0 = pc()
            c = ctl.command(e, Q[k], QD[k], QDD[k])
            plant.step(c.tau)
            e = est.update(plant.t, plant.encoders(), plant.applied_tau, c.friction_tau)
            per[k] = pc() - t0
        rtf = n * plant.dt_s / (pc() - t_start)
        if rtf > best_rtf:
            best_rtf, cycles = rtf, per
    assert in_goal(tube, np.concatenate([plant.q, plant.qd]))
    with capsys.disabled():
        print(f"\ncycle (plant step + controller + estimator): p50 {np.percentile(cycles, 50) * 1e6:.1f} us, "
              f"p99 {np.percentile(cycles, 99) * 1e6:.1f} us; 5 s run real-time factor {best_rtf:.1f}x")
    assert best_rtf > 2.0
