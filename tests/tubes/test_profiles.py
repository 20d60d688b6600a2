"""Compiled profile kernels against Ruckig's own sampling and brute-force oracles."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.tubes import ReferenceGenerator, corridor_ratio, evaluate_segments, profile_segments, segment_extremes


@pytest.fixture(scope="module")
def wild(limits):
    """Trajectories from awkward starts: non-zero acceleration, some above the velocity limit (brake)."""
    gen = ReferenceGenerator(limits)
    rng = np.random.default_rng(3)
    trajs = []
    for i in range(24):
        qa = rng.uniform(limits.position_lower + 0.3, limits.position_upper - 0.3)
        qb = np.clip(qa + rng.normal(size=7) * 0.6, limits.position_lower, limits.position_upper)
        v0 = rng.uniform(-1, 1, 7) * limits.velocity * (1.3 if i % 3 == 0 else 0.5)
        a0 = rng.uniform(-1, 1, 7) * limits.acceleration * 0.5
        trajs.append(gen.trajectory(qa, v0, qb, rng.uniform(1, 5) if i % 2 else None, a0=a0))
    assert any(p.brake.duration > 0 for t in trajs for p in t.profiles[0])
    return trajs


def test_evaluate_matches_ruckig_at_time(wild):
    seg = profile_segments(wild)
    rng = np.random.default_rng(0)
    times = rng.uniform(0, 1, (len(wild), 40)) * seg.duration[:, None]
    times[:, 0], times[:, -1] = 0.0, seg.duration
    q, qd, qdd = evaluate_segments(seg, times)
    ref = np.array([[np.array(t.at_time(x)) for x in row] for t, row in zip(wild, times)])  # (k, m, 3, 7)
    assert np.abs(q - ref[:, :, 0]).max() < 1e-9
    assert np.abs(qd - ref[:, :, 1]).max() < 1e-9
    assert np.abs(qdd - ref[:, :, 2]).max() < 1e-9


def test_extremes_match_dense_sampling(wild):
    seg = profile_segments(wild)
    ext = segment_extremes(seg)
    times = np.linspace(0, 1, 20001)[None, :] * seg.duration[:, None]
    q, qd, qdd = evaluate_segments(seg, times)
    # exact extremes are never below the sampled ones and only above by the sampling gap
    for name, dense, tol in (("velocity", np.abs(qd).max(1), 1e-5), ("acceleration", np.abs(qdd).max(1), 2e-2),
                             ("position_max", q.max(1), 1e-7), ("position_min", -q.min(1), 1e-7)):
        exact = -ext[name] if name == "position_min" else ext[name]
        assert np.all(exact >= dense - 1e-12), name
        assert np.all(exact <= dense + tol), name


def test_position_range_catches_backtracking(limits):
    """Start velocity away from the target: the arm backs up first, and the range must include it."""
    gen = ReferenceGenerator(limits)
    q0 = np.zeros(7)
    v0 = np.full(7, -0.15)
    traj = gen.trajectory(q0, v0, np.full(7, 0.5))
    ext = segment_extremes(profile_segments([traj], q0[None], v0[None]))
    dense = np.array([traj.at_time(t)[0] for t in np.linspace(0, traj.duration, 20001)])
    assert np.all(ext["position_min"][0] < -1e-3)  # it really backtracks
    assert np.allclose(ext["position_min"][0], dense.min(0), atol=1e-8)


def brute_ratio(q, q_a, q_b, r):
    s = np.linspace(0, 1, 200001)
    pts = q_a + s[:, None] * (q_b - q_a)
    return np.min(np.max(np.abs(q - pts) / r, axis=1))


def test_corridor_ratio_matches_brute_force(limits):
    gen = ReferenceGenerator(limits)
    rng = np.random.default_rng(4)
    for _ in range(6):
        q_a = rng.uniform(-1, 1, 7)
        q_b = q_a + rng.normal(size=7) * 0.5
        q_b[rng.integers(7)] = q_a[rng.integers(7)]  # sometimes a joint that does not move
        x0 = np.concatenate([q_a + rng.uniform(-0.03, 0.03, 7), rng.uniform(-0.15, 0.15, 7)])
        traj = gen.trajectory(x0[:7], x0[7:], q_b, 2.0)
        r = rng.uniform(0.02, 0.08, 7)
        seg = profile_segments([traj], x0[None, :7], x0[None, 7:])
        ratio, end = corridor_ratio(seg, q_a, q_b, r, 9)
        q, qd, _ = evaluate_segments(seg, np.linspace(0, 2.0, 9)[None, :])
        expect = max(brute_ratio(q[0, m], q_a, q_b, r) for m in range(9))
        assert ratio[0] == pytest.approx(expect, rel=1e-4, abs=1e-6)
        assert np.allclose(end[0], np.concatenate([q[0, -1], qd[0, -1]]))


def _parts(limits, rng):
    """A random re-seed-like composition solved by hand with Ruckig: a 1-DOF line and a 7-DOF residual."""
    from ruckig import InputParameter, Ruckig, Synchronization, Trajectory

    line = Trajectory(1)
    otg, inp = Ruckig(1), InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.2], [rng.uniform(0, 0.5)], [0.3]
    inp.target_position = [1.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [0.8], [1.5], [12.0]
    inp.minimum_duration = 3.0
    otg.calculate(inp, line)
    res = Trajectory(7)
    otg7, inp7 = Ruckig(7), InputParameter(7)
    inp7.synchronization = Synchronization.No
    inp7.current_position = rng.uniform(-0.03, 0.03, 7).tolist()
    inp7.current_velocity = rng.uniform(-0.15, 0.15, 7).tolist()
    inp7.current_acceleration = rng.uniform(-0.3, 0.3, 7).tolist()
    inp7.target_position = [0.0] * 7
    inp7.max_velocity, inp7.max_acceleration, inp7.max_jerk = [0.3] * 7, [0.8] * 7, [12.0] * 7
    otg7.calculate(inp7, res)
    return line, res, inp7


def test_composition_matches_ruckig_sampling_of_its_parts(limits):
    """q = q_a + s(t) d + r(t), composed into one row per joint, against Ruckig's at_time of both parts."""
    from chekhov_app.tubes import compose_segments
    from chekhov_app.tubes.generator import profile_rows

    rng = np.random.default_rng(6)
    for _ in range(4):
        line, res, inp7 = _parts(limits, rng)
        q_a, q_b = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
        q_b[3] = q_a[3]  # a joint the line does not move
        (l_dt, l_j), = profile_rows(line)
        rows = profile_rows(res)
        r_dt = np.array([r[0] for r in rows])[None]
        r_j = np.array([r[1] for r in rows])[None]
        start = np.stack([inp7.current_position, inp7.current_velocity, inp7.current_acceleration], axis=1)[None]
        total = max(line.duration, res.duration)
        seg = compose_segments(np.array([l_dt + [0.0] * 9]), np.array([l_j + [0.0] * 9]),
                               np.array([line.at_time(0.0)]).reshape(1, 3), r_dt, r_j, start, q_a, q_b, [total])
        times = np.linspace(0, total, 301)
        q, qd, qdd = (x[0] for x in evaluate_segments(seg, times[None]))
        d = q_b - q_a
        for m, t in enumerate(times):
            s, sd, sdd = (x[0] for x in line.at_time(t))
            r, rd, rdd = (np.array(x) for x in res.at_time(t))
            assert np.abs(q[m] - (q_a + s * d + r)).max() < 1e-9
            assert np.abs(qd[m] - (sd * d + rd)).max() < 1e-9
            assert np.abs(qdd[m] - (sdd * d + rdd)).max() < 1e-9


def test_line_range_and_limit_check_against_dense_sampling(limits):
    from chekhov_app.tubes import line_range, within_limits
    from chekhov_app.tubes.generator import profile_rows

    rng = np.random.default_rng(8)
    line, res, _ = _parts(limits, rng)
    (l_dt, l_j), = profile_rows(line)
    lo, hi = line_range(np.array([l_dt]), np.array([l_j]), np.array([line.at_time(0.0)]).reshape(1, 3))
    dense = np.array([line.at_time(t)[0][0] for t in np.linspace(0, line.duration, 20001)])
    assert lo[0] == pytest.approx(dense.min(), abs=1e-9) and hi[0] == pytest.approx(dense.max(), abs=1e-9)
    seg = profile_segments([res])  # unsynchronised: the joints end at different times
    assert len(set(np.round(res.independent_min_durations, 9))) > 1
    q, _, _ = evaluate_segments(seg, np.linspace(0, res.duration, 50)[None])
    ruck = np.array([res.at_time(t)[0] for t in np.linspace(0, res.duration, 50)])
    assert np.abs(q[0] - ruck).max() < 1e-9
    peaks = segment_extremes(seg)
    exact = np.stack([peaks["velocity"][0], peaks["acceleration"][0], peaks["jerk"][0]])
    assert within_limits(seg, exact * (1 + 1e-6))
    for row in range(3):  # just below the exact peak of any one row and joint fails
        tight = exact * (1 + 1e-6)
        k = int(np.argmax(exact[row]))
        tight[row, k] = exact[row, k] * (1 - 1e-6)
        assert not within_limits(seg, tight)


def test_kernel_input_errors(wild):
    seg = profile_segments(wild)
    with pytest.raises(ValueError, match="times: expected 24 rows"):
        evaluate_segments(seg, np.zeros((3, 5)))
    with pytest.raises(ValueError, match="radius: expected 7 positive"):
        corridor_ratio(seg, np.zeros(7), np.ones(7), np.zeros(7), 5)
