"""Building tubes: D policy, weights per objective, batches, executors and bad input."""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from chekhov_app.tubes import (DurationPolicy, ReferenceSpec, TubeSpec, build_tube, build_tubes, reference,
                               sample_reference, vertex_invariant_violations)

from .conftest import Rnea, seven_dof_arm


def same_columns(a, b):
    for name, col in a.to_arrays().items():
        other = b.column(name)
        equal = np.array_equal(col, other, equal_nan=True) if col.dtype.kind == "f" else np.array_equal(col, other)
        assert equal, name


def test_duration_policy(limits, edges):
    for e in range(len(edges[0])):
        t = build_tube(edges[0][e], edges[1][e], limits, rng=e)
        assert t.valid, t.reason
        t_lo, t_hi = t.duration_bounds
        assert t.t_min_centre_s < t_lo < t.nominal_duration_s <= t_hi
        assert t_hi >= 3.0 * t.t_min_centre_s - 1e-12 and t_hi >= t_lo + 1.0 - 1e-12
        assert t.nominal_duration_s == pytest.approx(min(1.3 * t_lo, t_hi))
        assert t.goal_region.contains(np.concatenate([t.q_b, np.zeros(7)]))
        assert t.start_region.contains(np.concatenate([t.q_a, np.zeros(7)]))
        assert np.allclose(t.kp, 100.0) and np.allclose(t.kd, 20.0) and t.reseed_threshold_rad == 0.02


def test_policy_knobs_move_d(limits, edges):
    q_a, q_b = edges[0][2], edges[1][2]
    base = build_tube(q_a, q_b, limits, rng=0)
    wider = build_tube(q_a, q_b, limits, TubeSpec(durations=DurationPolicy(t_hi_factor=5.0, margin_rel=0.1)), rng=0)
    assert wider.duration_bounds[0] > base.duration_bounds[0]
    assert wider.duration_bounds[1] >= 5.0 * base.t_min_centre_s - 1e-12
    assert wider.valid


def test_batch_matches_single_and_is_chunking_independent(limits, edges):
    Q = np.vstack(edges)
    n = len(edges[0])
    E = np.stack([np.arange(n), np.arange(n) + n], axis=1)
    a = build_tubes(Q, E, limits, seed=5, chunk_size=5)
    b = build_tubes(Q, E, limits, seed=5, chunk_size=100)
    same_columns(a, b)
    single = build_tube(Q[E[3, 0]], Q[E[3, 1]], limits, rng=np.random.default_rng([5, 3]))
    same_columns(type(a).from_tubes([single]), type(a).from_tubes([a[3]]))


def test_process_pool_and_picklable_inverse_dynamics(limits, edges):
    Q = np.vstack(edges)
    E = np.array([[0, 12], [1, 13], [2, 14], [12, 0]])
    local = build_tubes(Q, E, limits, seed=1, chunk_size=2, inverse_dynamics=Rnea(True))
    with cf.ProcessPoolExecutor(max_workers=2) as pool:
        remote = build_tubes(Q, E, limits, seed=1, chunk_size=2, inverse_dynamics=Rnea(True), executor=pool)
    same_columns(local, remote)
    assert np.all(np.isfinite(remote.weights("energy")))


def test_invariant_holds_for_built_tubes_on_random_graph(limits):
    rng = np.random.default_rng(11)
    n = 12
    Q = rng.uniform(limits.position_lower + 0.2, limits.position_upper - 0.2, (n, 7))
    E = np.array([(i, j) for i in range(n) for j in range(n) if i != j and rng.random() < 0.3])
    table = build_tubes(Q, E, limits, seed=0)
    c = table.to_arrays()
    assert vertex_invariant_violations(E, c["goal_lo"], c["goal_hi"], c["start_lo"], c["start_hi"]).size == 0
    # and pairwise, as the planner will chain them
    for i, (u, v) in enumerate(E):
        for k in np.flatnonzero(E[:, 0] == v):
            assert table[k].start_region.contains_region(table[i].goal_region)


def centre_reference(tube):
    """The reference the energy weight integrates: from rest at q_a, at the nominal duration."""
    return reference(tube, np.concatenate([tube.q_a, np.zeros(7)]), tube.nominal_duration_s)


def exact_accel_energy(tube):
    """∫‖q̈‖² dt in closed form: q̈ is linear on each constant-jerk segment."""
    seg = centre_reference(tube).segments
    a0, j, h = seg.a[0], seg.j[0], seg.dt[0]
    return float(np.sum(a0 * a0 * h + a0 * j * h * h + j * j * h ** 3 / 3))


def test_weights_path_length_and_energy_oracles(limits, edges):
    for e in (0, 3, 7):
        q_a, q_b = edges[0][e], edges[1][e]
        t = build_tube(q_a, q_b, limits, rng=0, inverse_dynamics=lambda q, v, a: a)
        assert t.weights.path_length_rad == float(np.linalg.norm(q_b - q_a))
        assert t.weight("path_length") == t.weights.path_length_rad
        assert t.weight("duration") == t.nominal_duration_s
        assert t.weight("energy") == pytest.approx(exact_accel_energy(t), rel=1e-9)


def test_energy_against_pinocchio_dense_oracle(limits, edges):
    q_a, q_b = edges[0][5], edges[1][5]
    t = build_tube(q_a, q_b, limits, rng=0, inverse_dynamics=Rnea(True))
    model = seven_dof_arm(True)
    data = model.createData()
    ref = centre_reference(t)
    times = np.linspace(0, ref.duration, 4001)
    q, qd, qdd = sample_reference(ref, times)
    f = [np.sum(pin.rnea(model, data, q[i], qd[i], qdd[i]) ** 2) for i in range(len(times))]
    assert t.weight("energy") == pytest.approx(np.trapezoid(f, times), rel=1e-5)
    assert t.weight("energy") > 0


def test_energy_scales_with_duration_and_gravity(limits, edges):
    q_a, q_b = edges[0][4], edges[1][4]
    fast, slow = (TubeSpec(durations=DurationPolicy(nominal_factor=k, t_hi_factor=6.0)) for k in (1.3, 2.6))
    no_g = Rnea(False)
    e_fast = build_tube(q_a, q_b, limits, fast, rng=0, inverse_dynamics=no_g).weight("energy")
    e_slow = build_tube(q_a, q_b, limits, slow, rng=0, inverse_dynamics=no_g).weight("energy")
    assert 0 < e_slow < e_fast
    # without gravity a pure time scaling by 2 would cut ∫‖τ‖² by 2³; jerk-limited profiles are not
    # pure scalings, but the drop is of that order
    assert 3.0 < e_fast / e_slow < 20.0
    e_g = build_tube(q_a, q_b, limits, slow, rng=0, inverse_dynamics=Rnea(True)).weight("energy")
    assert e_g != pytest.approx(e_slow, rel=1e-3)


def test_table_weights(limits, edges):
    Q = np.vstack(edges)
    E = np.array([[0, 12], [1, 13]])
    table = build_tubes(Q, E, limits)
    assert np.array_equal(table.weights("duration"), table.column("nominal_duration_s"))
    with pytest.raises(ValueError, match="built without inverse_dynamics"):
        table.weights("energy")
    with pytest.raises(ValueError, match="objective: expected one of"):
        table.weights("jerk")


def test_bad_input_errors(limits, edges):
    q_a, q_b = edges[0][0], edges[1][0]
    cases = [
        (lambda: build_tube(q_a[:6], q_b, limits), "q_a: expected 7 joint values, got 6"),
        (lambda: build_tube(q_a, np.full(7, np.nan), limits), "q_b: values must be finite"),
        (lambda: build_tube(q_a + np.eye(7)[1] * 5, q_b, limits), "q_a: joint 2 = .* outside"),
        (lambda: build_tube(q_a, q_a, limits), "q_b: equals q_a"),
        (lambda: build_tube(q_a, q_b, "wam"), "limits: expected a Limits, got str"),
        (lambda: build_tube(q_a, q_b, limits, spec={}), "spec: expected a TubeSpec, got dict"),
        (lambda: build_tubes(np.vstack(edges), [[0, 0]], limits), r"edges\[0\]: self-loop at node 0"),
        (lambda: build_tubes(np.vstack(edges), [[0, 99]], limits), r"edges\[0\]: node id \[0, 99\] outside 0..23"),
        (lambda: build_tubes(np.vstack(edges), [[0.0, 1.0]], limits), "edges: expected an integer array"),
        (lambda: build_tubes(np.vstack([q_a, q_a]), [[0, 1]], limits), r"edges\[0\]: nodes \[0, 1\] have the same"),
        (lambda: build_tubes(np.vstack(edges)[:, :6], [[0, 1]], limits), r"Q: expected shape \(n, 7\)"),
        (lambda: build_tubes(np.vstack(edges), [[0, 1]], limits, chunk_size=0), "chunk_size: must be a positive"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message):
            call()
    assert len(build_tubes(np.vstack(edges), np.zeros((0, 2), int), limits)) == 0


def test_spec_errors():
    from chekhov_app.tubes import CertificateSpec, ControllerSpec

    with pytest.raises(ValueError, match="tube_spec.t_hi_factor: must be >= 1"):
        DurationPolicy(t_hi_factor=0.5)
    with pytest.raises(ValueError, match="tube_spec.margin_s: expected a number, got 'x'"):
        DurationPolicy(margin_s="x")
    with pytest.raises(ValueError, match="tube_spec.natural_frequency_rad_s"):
        ControllerSpec(natural_frequency_rad_s=-1)
    with pytest.raises(ValueError, match="tube_spec.n_random: must be an integer >= 1"):
        CertificateSpec(n_random=0)
    with pytest.raises(ValueError, match="tube_spec.regions: expected a RegionSpec"):
        TubeSpec(regions=None)
    with pytest.raises(ValueError, match="tube_spec.residual_jerk_rad_s3: must be a finite number > 0"):
        ReferenceSpec(residual_jerk_rad_s3=0)
    spec = TubeSpec(certificate=CertificateSpec(corridor_cap_rad=0.3),
                    reference=ReferenceSpec(residual_acceleration_rad_s2=1.0))
    assert TubeSpec.from_dict(spec.to_dict()) == spec
    assert dataclasses.replace(spec) == spec


def test_reference_spec_must_fit_the_limits_and_the_start_box(limits, edges):
    q_a, q_b = edges[0][0], edges[1][0]
    slow = TubeSpec(reference=ReferenceSpec(residual_velocity_rad_s=0.1))
    with pytest.raises(ValueError, match="residual_velocity_rad_s: 0.1 must exceed the start box's velocity"):
        build_tube(q_a, q_b, limits, slow)
    big = TubeSpec(reference=ReferenceSpec(residual_acceleration_rad_s2=2.0))
    with pytest.raises(ValueError, match="tube_spec.reference: residual_acceleration: joint 1 value 2.0"):
        build_tube(q_a, q_b, limits, big)


def test_wam_model_energy_and_torque_headroom():
    """On the project's WAM (chekhov_app.robot): energy via its RNEA, and references well inside torque limits."""
    from chekhov_app.robot import load_robot
    from chekhov_app.tubes.measure import random_edges

    robot = load_robot()
    lim = robot.limits
    q_a, q_b = random_edges(lim, 4, np.random.default_rng(2), margin_rad=0.12)
    for e in range(4):
        t = build_tube(q_a[e], q_b[e], lim, rng=e, inverse_dynamics=robot.inverse_dynamics)
        assert t.valid, t.reason
        ref = reference(t, np.concatenate([q_a[e], np.zeros(7)]), t.nominal_duration_s)
        times = np.linspace(0, ref.duration, 4001)
        q, qd, qdd = sample_reference(ref, times)
        tau = np.array([robot.inverse_dynamics(q[i], qd[i], qdd[i]) for i in range(len(times))])
        assert t.weight("energy") == pytest.approx(np.trapezoid(np.sum(tau**2, axis=1), times), rel=1e-5)
        # the fastest certified reference from the worst vertex still leaves most of the torque for feedback
        fast = reference(t, t.start_region.lo, t.duration_bounds[0])
        q, qd, qdd = sample_reference(fast, np.linspace(0, fast.duration, 400))
        tau = np.array([robot.inverse_dynamics(q[i], qd[i], qdd[i]) for i in range(len(q))])
        assert np.all(np.abs(tau) < 0.6 * lim.torque)


def test_a_goal_exactly_on_a_joint_limit_certifies(limits):
    # MotionBenchMaker's goals sit on joint limits; the composed reference lands ~1e-16 rad past them, and before the
    # 1 nrad position tolerance every such tube failed its position-limit / goal-region checks (0 of 30 here)
    rng = np.random.default_rng(0)
    lo, hi = limits.position_lower, limits.position_upper
    for k in range(14):
        j = k % 7
        q_b = rng.uniform(lo + 0.6, hi - 0.6)
        q_b[j] = hi[j] if k % 2 else lo[j]
        q_a = q_b + rng.uniform(-0.2, 0.2, 7) * (np.arange(7) != j)
        q_a[j] = q_b[j] + (-0.5 if k % 2 else 0.5)
        tube = build_tube(q_a, q_b, limits, TubeSpec(), rng=k)
        assert tube.valid, (k, tube.reason)
        assert tube.goal_region.contains(np.concatenate([q_b, np.zeros(7)]))


def test_near_a_limit_a_failed_tube_is_certified_slower():
    # the Panda's low jerk limits: the last 0.1 rad into a goal on a limit fails at its shortest durations (the line
    # reaches the limit before the residual from R_i's corners settles); build_tube retries with D raised
    import importlib.metadata as md

    try:
        md.distribution("example-robot-data")
    except md.PackageNotFoundError:
        pytest.skip("needs the optional 'robots' extra (example-robot-data)")
    from chekhov_app.robot.description import describe
    from chekhov_app.tubes import builder as tube_builder

    lim = describe("panda").limits
    rng = np.random.default_rng(2)
    lo, hi = lim.position_lower, lim.position_upper
    once = slower = 0
    for k in range(40):
        q_b = rng.uniform(lo + 0.3, hi - 0.3)
        j = k % 7
        q_b[j] = hi[j] if k % 2 else lo[j]
        d = rng.normal(size=7)
        d[j] = -abs(d[j]) if k % 2 else abs(d[j])
        q_a = np.clip(q_b + 0.1 * d / np.linalg.norm(d), lo, hi)
        first = tube_builder.builder_for(lim).build(q_a, q_b, rng=k)
        tube = build_tube(q_a, q_b, lim, rng=k)
        once += first.valid
        if first.valid:
            assert tube.duration_bounds == first.duration_bounds  # a valid tube is never rebuilt
        elif tube.valid:
            slower += 1
            assert tube.duration_bounds[0] >= first.duration_bounds[0] + 0.25 - 1e-9
    # measured: 15 at once (R_i holds no velocity toward the limit, regions.NEAR_LIMIT_RAD), 1 more slower; before
    # that rule 1 at once and 4 slower
    assert once >= 10 and slower >= 1, (once, slower)
