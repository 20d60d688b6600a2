"""The MuJoCo plant against independent oracles: pinocchio dynamics, the coal checker, closed-form timing."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from chekhov_app.scene import Box
from chekhov_app.sim import Plant


@pytest.fixture()
def plant(robot, scene):
    return Plant(robot, scene)


def hold(plant, robot, steps, q_ref, kp=400.0, kd=40.0):
    """Gravity compensation (pinocchio) plus a stiff joint PD: a controller that knows nothing of MuJoCo."""
    for _ in range(steps):
        q, v = plant.q, plant.qd
        plant.step(robot.gravity(q) + robot.mass_matrix(q) @ (kp * (q_ref - q) - kd * v))


# ------------------------------------------------------------------------------------------- dynamics

def test_basics(plant, robot):
    assert plant.dt_s == 0.001
    plant.reset(robot.home_q)
    assert plant.t == 0.0 and np.array_equal(plant.q, robot.home_q) and not plant.qd.any()


def test_pinocchio_gravity_holds_the_arm_still(plant, robot, scene):
    """MuJoCo and pinocchio read one MJCF: pinocchio's gravity torque is MuJoCo's equilibrium."""
    q0 = scene.pose_q("ready")
    plant.reset(q0)
    tau = robot.gravity(q0)
    for _ in range(1000):
        plant.step(tau)
    assert np.abs(plant.q - q0).max() < 1e-6


def test_forward_dynamics_inverts_pinocchio_inverse_dynamics(plant, robot):
    """Torque from pinocchio's RNEA for an acceleration a (plus damping and, above the friction knee,
    Coulomb friction f sign v) makes MuJoCo accelerate at a; one step's velocity change agrees up to
    the implicit integration of the damping."""
    rng = np.random.default_rng(3)
    lim = robot.limits
    for _ in range(5):
        q = rng.uniform(lim.position_lower + 0.3, lim.position_upper - 0.3)
        v = rng.choice([-1.0, 1.0], 7) * rng.uniform(0.3, 0.6, 7)
        a = rng.uniform(-3.0, 3.0, 7)
        tau = robot.inverse_dynamics(q, v, a) + robot.damping * v + robot.frictionloss * np.sign(v)
        plant.reset(q, v)
        plant.step(tau)
        np.testing.assert_allclose(plant.mj_data.qacc[:7], a, atol=1e-6)
        np.testing.assert_allclose((plant.qd - v) / plant.dt_s, a, atol=0.3)


def test_model_error_scales_the_plant_only(robot, scene):
    """+20 % on every link: holding now needs 1.2 x pinocchio's (nominal) gravity torque."""
    q0 = scene.pose_q("ready")
    plant = Plant(robot, scene, model_error=[1.2] * 7)
    plant.reset(q0)
    for _ in range(500):
        plant.step(1.2 * robot.gravity(q0))
    assert np.abs(plant.q - q0).max() < 1e-6
    plant.reset(q0)
    for _ in range(500):
        plant.step(robot.gravity(q0))  # the controller's model is not told: the arm sags
    assert np.abs(plant.q - q0).max() > 0.05
    plant.set_model_error(None)
    plant.reset(q0)
    for _ in range(500):
        plant.step(robot.gravity(q0))
    assert np.abs(plant.q - q0).max() < 1e-6


def test_model_error_by_body_name(robot, scene):
    q0 = scene.pose_q("ready")
    plant = Plant(robot, scene, model_error={"link2": 1.5})
    scaled = robot.model.copy()
    scaled.inertias[2] = pin.Inertia(1.5 * scaled.inertias[2].mass, scaled.inertias[2].lever,
                                     1.5 * scaled.inertias[2].inertia)
    tau = pin.computeGeneralizedGravity(scaled, scaled.createData(), q0)
    plant.reset(q0)
    for _ in range(500):
        plant.step(tau)
    assert np.abs(plant.q - q0).max() < 1e-6


def test_encoder_noise_is_seeded_gaussian(robot, scene):
    a = Plant(robot, scene, seed=5, noise_rad=1e-3)
    b = Plant(robot, scene, seed=5, noise_rad=1e-3)
    draws = np.array([a.encoders() - a.q for _ in range(4000)])
    assert np.array_equal(draws[0] + a.q, b.encoders())
    assert abs(draws.std() - 1e-3) < 0.05e-3 and abs(draws.mean()) < 0.05e-3
    assert np.array_equal(Plant(robot, scene).encoders(), robot.home_q)


def test_saturation_is_clipped_and_reported(plant, robot, scene):
    plant.reset(scene.pose_q("ready"))
    plant.step(robot.gravity(scene.pose_q("ready")))
    assert not plant.saturation.any and plant.saturation.saturated_steps == 0
    tau = 2.0 * robot.limits.torque * np.array([1, -1, 1, -1, 1, -1, 1])
    plant.step(tau, n_steps=3)
    s = plant.saturation
    assert s.joints == (True,) * 7 and s.saturated_steps == 3 and s.steps == 4 and s.fraction == 0.75
    np.testing.assert_array_equal(plant.applied_tau, robot.limits.torque * np.sign(tau))


def test_chunked_steps_equal_single_steps(robot, scene):
    """n_steps splits itself at push ends: the same trajectory as stepping one at a time."""
    q0 = scene.pose_q("ready")
    runs = []
    for chunk in (1, 7, 250):
        plant = Plant(robot, scene)
        plant.reset(q0)
        plant.push("link4", (0.0, 30.0, 0.0), duration_s=0.1)
        plant.push(6, (0.0, 0.0, 5.0), torque_xyz=(0.0, 0.2, 0.0), duration_s=0.033)
        tau = robot.gravity(q0)
        left = 250
        while left:
            plant.step(tau, n_steps=min(chunk, left))
            left -= min(chunk, left)
        runs.append(np.concatenate([plant.q, plant.qd]))
        assert plant.t == pytest.approx(0.25)
    np.testing.assert_allclose(runs[1], runs[0], atol=1e-12)
    np.testing.assert_allclose(runs[2], runs[0], atol=1e-12)


def test_push_lasts_its_duration(plant, robot, scene):
    """Momentum check: a 100 ms push moves the arm; the same push for 50 ms moves it about half as fast."""
    q0 = scene.pose_q("ready")
    speeds = []
    for duration in (0.05, 0.1):
        plant.reset(q0)
        plant.push("link4", (0.0, 20.0, 0.0), duration_s=duration)
        tau = robot.gravity(q0)
        plant.step(tau, n_steps=int(round(duration / plant.dt_s)))
        speeds.append(np.linalg.norm(plant.qd))
        plant.step(tau)
        assert not plant.mj_data.xfrc_applied.any()  # ended
    assert speeds[0] > 0.05 and speeds[1] / speeds[0] == pytest.approx(2.0, rel=0.15)


def test_push_is_recovered_by_a_holding_controller(plant, robot, scene):
    q0 = scene.pose_q("ready")
    plant.reset(q0)
    plant.push("link4", (0.0, 40.0, 0.0), duration_s=0.1)
    hold(plant, robot, 150, q0)
    assert np.abs(plant.q - q0).max() > 0.005
    hold(plant, robot, 1500, q0)
    assert np.abs(plant.q - q0).max() < 3e-3  # what dry friction leaves a plain PD (a wrist joint sticks)


# ------------------------------------------------------------------------------------------- holds

def test_freeze_brakes_against_full_torque(plant, robot, scene):
    q0 = scene.pose_q("ready")
    plant.reset(q0)
    plant.freeze(0.3)
    assert plant.held == "brake"
    for _ in range(300):
        plant.step(robot.limits.torque)  # the motors push as hard as they can
    assert np.abs(plant.q - q0).max() < 1e-3
    plant.step(robot.limits.torque)
    assert plant.held is None
    for _ in range(50):
        plant.step(robot.limits.torque)
    assert np.abs(plant.q - q0).max() > 0.05  # released


def test_freeze_stops_a_moving_arm(plant, robot, scene):
    q0 = scene.pose_q("ready")
    plant.reset(q0, np.full(7, 0.5))
    plant.freeze(0.2)
    tau = robot.gravity(q0)
    plant.step(tau, n_steps=20)
    q_stop = plant.q
    assert np.abs(plant.qd).max() < 0.01
    plant.step(tau, n_steps=150)
    assert np.abs(plant.q - q_stop).max() < 1e-4
    assert np.abs(q_stop - q0).max() < 0.5 * 0.02  # stopped within a few ms of travel


def test_delay_pauses_the_drives_and_brakes(plant, robot, scene):
    q0 = scene.pose_q("ready")
    plant.reset(q0)
    plant.delay(0.1)
    plant.step(robot.limits.torque, n_steps=100)
    assert plant.held == "paused" and not plant.applied_tau.any()
    assert np.abs(plant.q - q0).max() < 1e-4  # gravity alone, held by the brakes
    plant.step(robot.gravity(q0))
    assert plant.held is None
    np.testing.assert_allclose(plant.applied_tau, robot.gravity(q0))


def test_freeze_last_torque_keeps_the_drive_output(plant, robot, scene):
    q0 = scene.pose_q("ready")
    plant.reset(q0)
    g = robot.gravity(q0)
    plant.step(g)
    plant.freeze(0.05, mode="last_torque")
    for _ in range(50):
        plant.step(np.zeros(7))  # ignored: the drives keep the last torque
        np.testing.assert_array_equal(plant.applied_tau, g)
    assert np.abs(plant.q - q0).max() < 1e-6
    plant.step(np.zeros(7))
    assert not plant.applied_tau.any()


# ------------------------------------------------------------------------------------------- obstacles

def test_base_on_table_is_not_a_contact(plant, scene):
    for name in ("home", "ready"):
        plant.reset(scene.pose_q(name))
        assert plant.robot_obstacle_contacts() == []
        assert plant.min_clearance_m(0.5) > 0.0


def test_moved_obstacle_touches_the_arm(plant, scene):
    plant.reset(scene.pose_q("ready"))
    elbow = plant.mj_data.xpos[plant.mj_model.body("link4").id].copy()
    plant.move_obstacle("crate", elbow)
    contacts = plant.robot_obstacle_contacts()
    assert contacts and {c.obstacle_geom for c in contacts} == {"obstacle_crate"}
    assert {c.robot_geom for c in contacts} & {"link3_elbow", "link4_forearm", "link3_upperarm"}
    assert all(c.distance_m < 0 for c in contacts)
    assert plant.clearance(0.1).obstacle_geom == "obstacle_crate" and plant.min_clearance_m(0.1) < 0
    plant.move_obstacle("crate", (0.3, 0.45, 0.81), (1.0, 0.0, 0.0, 0.0))
    assert plant.robot_obstacle_contacts() == []
    assert plant.min_clearance_m(0.1) > 0


def test_obstacle_moves_in_a_straight_line_over_time(plant, robot, scene):
    q0 = scene.pose_q("ready")
    plant.reset(q0)
    start, _ = plant.obstacle_pose("parcel")
    goal = np.array([0.55, 0.75, 1.05])
    plant.move_obstacle("parcel", goal, duration_s=0.2)
    plant.step(robot.gravity(q0), n_steps=100)
    mid, _ = plant.obstacle_pose("parcel")
    np.testing.assert_allclose(mid, start + (100 - 1) / 200 * (goal - start), atol=1e-9)  # pose of the last step
    plant.step(robot.gravity(q0), n_steps=150)
    np.testing.assert_allclose(plant.obstacle_pose("parcel")[0], goal)


def test_add_and_remove_obstacles_while_running(robot, scene):
    plant = Plant(robot, scene, spare_slots=2)
    q0 = scene.pose_q("ready")
    plant.reset(q0)
    elbow = plant.mj_data.xpos[plant.mj_model.body("link4").id].copy()
    plant.step(robot.gravity(q0), n_steps=10)
    plant.add_obstacle(Box("dropped", (0.3, 0.3, 0.3), tuple(elbow)))  # larger than the slot was built
    assert {c.obstacle_geom for c in plant.robot_obstacle_contacts()} == {"obstacle_dropped"}
    assert "dropped" in plant.obstacle_names
    plant.add_obstacle(Box("far", (0.1, 0.1, 0.1), (2.0, 2.0, 1.0)))
    with pytest.raises(ValueError, match="no free obstacle slot"):
        plant.add_obstacle(Box("third", (0.1, 0.1, 0.1), (2.0, -2.0, 1.0)))
    with pytest.raises(ValueError, match="already an obstacle"):
        plant.add_obstacle(Box("crate", (0.1, 0.1, 0.1), (2.0, -2.0, 1.0)))
    plant.remove_obstacle("dropped")
    assert plant.robot_obstacle_contacts() == [] and "dropped" not in plant.obstacle_names
    plant.remove_obstacle("crate")  # scene boxes free their slot as well
    plant.add_obstacle(Box("dropped", (0.05, 0.05, 0.05), tuple(elbow)))
    plant.add_obstacle(Box("third", (0.1, 0.1, 0.1), (2.0, -2.0, 1.0)))
    assert {c.obstacle_geom for c in plant.robot_obstacle_contacts()} == {"obstacle_dropped"}
    with pytest.raises(ValueError, match="static obstacle"):
        plant.remove_obstacle("table")
    with pytest.raises(ValueError, match="no movable obstacle named 'nope'"):
        plant.move_obstacle("nope", (0, 0, 1))
    plant.reset(q0)  # the world survives a reset
    assert "dropped" in plant.obstacle_names and plant.robot_obstacle_contacts()


def test_step_contacts_are_mujocos_own_list_of_the_last_step(robot, scene):
    """The per-cycle contact check reads what mj_step's collision pass left in MjData: the same contacts a fresh
    collision pass finds at the state that step started from, and nothing while the arm touches nothing."""
    plant = Plant(robot, scene)
    q0 = scene.pose_q("ready")
    plant.reset(q0)
    plant.step(robot.gravity(q0), n_steps=5)
    assert not plant.in_contact and plant.step_contacts() == []
    elbow = plant.mj_data.xpos[plant.mj_model.body("link4").id].copy()
    plant.add_obstacle(Box("dropped", (0.2, 0.2, 0.2), tuple(elbow)))
    assert not plant.in_contact  # no step has seen the box yet
    before = plant.q, plant.qd
    plant.step(robot.gravity(q0))
    found = plant.step_contacts()
    assert plant.in_contact and {c.obstacle_geom for c in found} == {"obstacle_dropped"}
    plant.mj_data.qpos[:7], plant.mj_data.qvel[:7] = before  # back to where the step began: recompute
    fresh = plant.robot_obstacle_contacts()
    assert sorted((c.robot_geom, c.obstacle_geom) for c in fresh) == sorted((c.robot_geom, c.obstacle_geom) for c in found)
    np.testing.assert_allclose(sorted(c.distance_m for c in fresh), sorted(c.distance_m for c in found), atol=1e-12)
    plant.remove_obstacle("dropped")
    plant.step(robot.gravity(q0))
    assert not plant.in_contact and plant.step_contacts() == []


def test_encoder_noise_drawn_in_blocks_is_the_per_call_stream(robot, scene):
    plant = Plant(robot, scene, seed=5, noise_rad=0.01)
    plant.reset(scene.pose_q("ready"))
    got = np.array([plant.encoders() - plant.q for _ in range(600)])  # crosses two blocks
    want = 0.01 * np.random.default_rng(5).standard_normal((600, 7))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_clearance_bounds_skip_no_pair_that_matters(robot, scene):
    """The pruned clearance (box and sphere bounds, nearest first, capped at the best so far) equals MuJoCo's
    distance over every live pair, with a rotated box and a parked slot in the world."""
    import mujoco

    plant = Plant(robot, scene, spare_slots=2)
    plant.add_obstacle(Box("tilted", (0.3, 0.05, 0.2), (0.45, 0.1, 1.1), (0.9238795, 0.0, 0.3826834, 0.0)))
    m, d = plant.mj_model, plant.mj_data
    rng = np.random.default_rng(3)
    lim = robot.limits
    for k in range(40):
        plant.reset(rng.uniform(lim.position_lower, lim.position_upper))
        margin = (0.02, 0.1, 0.3)[k % 3]
        mujoco.mj_kinematics(m, d)
        brute = margin
        for i, r in enumerate(plant._rg):
            for j, o in enumerate(plant._og):
                if plant._pair_ok[i, j] and (m.geom_contype[o] | m.geom_conaffinity[o]):
                    brute = min(brute, mujoco.mj_geomDistance(m, d, int(r), int(o), margin, None))
        assert plant.clearance(margin).distance_m == pytest.approx(brute, abs=1e-9)


def test_clearance_agrees_with_the_coal_checker(plant, robot, scene):
    """MuJoCo's geom distances against coal's (chekhov_app.collision) on the same scene geometry."""
    checker = robot.checker(scene, margin_m=0.0, self_collision=False)
    rng = np.random.default_rng(11)
    lim = robot.limits
    margin = 0.25
    compared = 0
    for _ in range(60):
        q = rng.uniform(lim.position_lower, lim.position_upper)
        plant.reset(q)
        mine, ref = plant.min_clearance_m(margin), checker.clearance(q)
        if ref >= margin:
            assert mine == margin
        elif ref > 0:
            assert mine == pytest.approx(ref, abs=1e-6)
            compared += 1
        else:
            assert mine < 0 and plant.robot_obstacle_contacts()
    assert compared >= 5


# ------------------------------------------------------------------------------------------- bad input

def test_bad_input_names_the_argument(plant, robot):
    cases = [
        (lambda: plant.step(np.zeros(6)), "tau"),
        (lambda: plant.step([0.0, 1.0, np.nan, 0, 0, 0, 0]), "tau"),
        (lambda: plant.step(np.zeros(7), n_steps=0), "n_steps"),
        (lambda: plant.reset(np.full(7, 5.0)), r"q\[0\]"),
        (lambda: plant.push("link9", (1, 0, 0)), "body"),
        (lambda: plant.push(8, (1, 0, 0)), "body"),
        (lambda: plant.push("link4", (1, 0)), "force_xyz"),
        (lambda: plant.push("link4", (1, 0, 0), duration_s=0), "duration_s"),
        (lambda: plant.freeze(1.0, mode="glue"), "mode"),
        (lambda: plant.delay(-1.0), "duration_s"),
        (lambda: plant.move_obstacle("crate", (0, 0)), "position"),
        (lambda: plant.move_obstacle("crate", (0, 0, 1), (0, 0, 0, 0)), "wxyz"),
        (lambda: plant.min_clearance_m(0.0), "margin_m"),
        (lambda: plant.set_model_error({"link8": 1.2}), "model_error"),
        (lambda: plant.set_model_error({"link2": -1}), "model_error"),
        (lambda: Plant(robot, spare_slots=-1), "spare_slots"),
        (lambda: Plant(robot, noise_rad=-0.1), "noise_rad"),
    ]
    for call, name in cases:
        with pytest.raises(ValueError, match=name) as info:
            call()
        assert "\n" not in str(info.value)

