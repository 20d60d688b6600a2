"""Dynamics: pinocchio against MuJoCo on the same text, and the torque-derived acceleration bound."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from chekhov_app.robot import Limits
from chekhov_app.robot.dynamics import torque_acceleration_bound

from .conftest import random_q


def _rigid_mujoco(robot):
    """MuJoCo model of the same text with passive forces and friction loss off, so mj_inverse
    returns exactly M(q) a + bias(q, v)."""
    m = robot.mujoco_model()
    off = mujoco.mjtDisableBit
    m.opt.disableflags |= off.mjDSBL_DAMPER | off.mjDSBL_SPRING | off.mjDSBL_FRICTIONLOSS | off.mjDSBL_LIMIT
    return m, mujoco.MjData(m)


def _states(rng, n, limits=Limits()):
    Q = random_q(rng, n)
    V = rng.uniform(-limits.velocity, limits.velocity, size=(n, 7))
    A = rng.uniform(-10, 10, size=(n, 7))
    return Q, V, A


@pytest.mark.parametrize("which", ["robot", "mounted_robot"])
def test_gravity_equals_mujoco_bias_at_rest(which, request, rng):
    robot = request.getfixturevalue(which)
    m, d = _rigid_mujoco(robot)
    for q in random_q(rng, 200):
        d.qpos[:] = q
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(robot.gravity(q), d.qfrc_bias, atol=1e-9, rtol=0)


@pytest.mark.parametrize("which", ["robot", "mounted_robot"])
def test_inverse_dynamics_equals_mj_inverse(which, request, rng):
    robot = request.getfixturevalue(which)
    m, d = _rigid_mujoco(robot)
    for q, v, a in zip(*_states(rng, 200)):
        d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
        mujoco.mj_inverse(m, d)
        np.testing.assert_allclose(robot.inverse_dynamics(q, v, a), d.qfrc_inverse, atol=1e-9, rtol=0)


def test_mass_matrix_equals_mujoco(robot, rng):
    m, d = _rigid_mujoco(robot)
    full = np.zeros((7, 7))
    for q in random_q(rng, 100):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, full)
        M = robot.mass_matrix(q)
        np.testing.assert_allclose(M, full, atol=1e-12, rtol=0)
        np.testing.assert_array_equal(M, M.T)


def test_motor_torque_reproduces_the_commanded_acceleration(robot, rng):
    """Closing the loop through the plant: ctrl = inverse_dynamics + the plant's own damping
    gives MuJoCo's forward dynamics the acceleration we asked for (frictionloss off)."""
    m = robot.mujoco_model()
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    m.actuator_ctrllimited[:] = 0
    d = mujoco.MjData(m)
    for q, v, a in zip(*_states(rng, 50)):
        d.qpos[:], d.qvel[:] = q, v
        d.ctrl[:] = robot.inverse_dynamics(q, v, a) + robot.damping * v
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qacc, a, atol=1e-7, rtol=0)


# ---------------------------------------------------------------------------- torque-derived bound
def _plant_torque(m, d, q, v, a):
    """Torque the MuJoCo plant needs for (q, v, a): rigid body + damping + dry friction."""
    d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
    mujoco.mj_inverse(m, d)
    return d.qfrc_inverse + m.dof_damping * v + m.dof_frictionloss * np.sign(v)


def test_box_bound_is_feasible_and_tight_on_its_states(robot, rng):
    """Independent check with MuJoCo: every sign corner of the box fits the torque limits in every
    state the bound saw, and some state's worst corner reaches a limit exactly."""
    n = 60
    Q = random_q(rng, n)
    V = rng.uniform(-robot.limits.velocity, robot.limits.velocity, size=(n, 7))
    bound = torque_acceleration_bound(robot.model, robot.data, robot.limits, n, 0, states=(Q, V))
    A = bound.box_rad_s2
    assert np.all(A > 0) and np.all(A <= bound.single_joint_rad_s2)
    m, d = _rigid_mujoco(robot)
    tau = robot.limits.torque
    tightest = np.inf
    for q, v in zip(Q, V):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        M = np.zeros((7, 7))
        mujoco.mj_fullM(m, d, M)
        b = _plant_torque(m, d, q, v, np.zeros(7))
        for i in range(7):  # the worst corner for row i: push every term the way b_i already points
            corner = np.sign(b[i]) * np.sign(M[i]) * A
            need = _plant_torque(m, d, q, v, corner)
            assert abs(need[i]) <= tau[i] * (1 + 1e-9)
            tightest = min(tightest, tau[i] - abs(need[i]))
        for s in rng.choice([-1.0, 1.0], size=(20, 7)):  # random corners never break any row
            assert np.all(np.abs(_plant_torque(m, d, q, v, s * A)) <= tau * (1 + 1e-9))
    assert tightest == pytest.approx(0.0, abs=1e-6)


def test_planning_defaults_leave_headroom(robot):
    """The justification of the Limits acceleration defaults: flow tubes plan with <= 60-70 % of
    the torque-feasible acceleration. On the model (no hand mass) they use about 1/18 of it; with
    a 1.2 kg BarrettHand-sized point mass at the tool and speeds up to half the velocity limits
    they still use at most ~1/2 (measured 1.85-1.92 over 5 seeds x 20000 states)."""
    bare = robot.torque_acceleration_bound(1000, 0)
    loaded = robot.torque_acceleration_bound(1000, 0, payload_kg=1.2, velocity_fraction=0.5)
    assert bare.planning_scale > 10
    assert loaded.planning_scale >= 1.5
    assert np.all(loaded.box_rad_s2 < bare.box_rad_s2)
    assert np.all(bare.static_torque_fraction < 1)


def test_bound_is_reproducible_and_reports_inputs(robot):
    a = robot.torque_acceleration_bound(200, 7)
    b = robot.torque_acceleration_bound(200, 7)
    np.testing.assert_array_equal(a.box_rad_s2, b.box_rad_s2)
    assert (a.n_samples, a.seed, a.velocity_fraction) == (200, 7, 1.0)
    np.testing.assert_array_equal(a.torque_nm, robot.limits.torque)
    assert not np.array_equal(robot.torque_acceleration_bound(200, 8).box_rad_s2, a.box_rad_s2)


def test_too_little_torque_to_hold_is_reported(robot):
    """libbarrett's PID saturation limits (25, 20, 15, ...) cannot even hold the arm: the bound
    says so with a negative scale instead of inventing a box."""
    weak = robot.torque_acceleration_bound(300, 0, torque_nm=[25, 20, 15, 15, 5, 5, 5])
    assert weak.planning_scale < 0
    assert np.all(weak.box_rad_s2 == 0)
    assert np.max(weak.static_torque_fraction) > 1


@pytest.mark.parametrize(
    "kwargs,msg",
    [
        ({"n_samples": 0}, "n_samples"),
        ({"velocity_fraction": 2.0}, "velocity_fraction"),
        ({"torque_nm": [1, 2, 3]}, "torque_nm"),
        ({"payload_kg": -1.0}, "payload_kg"),
    ],
)
def test_bound_rejects_bad_arguments(robot, kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        robot.torque_acceleration_bound(**kwargs)
