"""Compiled profile kernels against Ruckig's own sampling and brute-force oracles."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.tubes import (ReferenceGenerator, corridor_ratio, envelope_radius, evaluate_segments,
                               profile_segments, segment_extremes)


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


def test_envelope_radius_covers_every_combination(limits):
    """Radius from 4 corner patterns holds all mixed-corner (vertex) trajectories at that duration."""
    from chekhov_app.tubes import Region

    gen = ReferenceGenerator(limits)
    rng = np.random.default_rng(5)
    q_a = rng.uniform(-1, 1, 7)
    q_b = q_a + rng.normal(size=7) * 0.7
    region = Region.around(q_a, 0.03, 0.15)
    cq, cv = region.joint_corners()
    T = 1.2 * max(gen.trajectory(cq[k], cv[k], q_b).duration for k in range(4))
    seg = profile_segments([gen.trajectory(cq[k], cv[k], q_b, T) for k in range(4)], cq, cv)
    radius, spacing = envelope_radius(seg, 4, q_a, q_b, 0.005)
    assert spacing <= 0.005
    picks = rng.integers(0, 4, (40, 7))
    starts = np.concatenate([cq[picks, np.arange(7)], cv[picks, np.arange(7)]], axis=1)
    mixed = [gen.trajectory(x[:7], x[7:], q_b, T) for x in starts]
    ratio, _ = corridor_ratio(profile_segments(mixed, starts[:, :7], starts[:, 7:]), q_a, q_b, radius * 1.01, 400)
    assert ratio.max() <= 1.0
    # and the radius is not trivially huge: some vertex comes close to its boundary
    assert ratio.max() > 0.8


def test_kernel_input_errors(wild):
    seg = profile_segments(wild)
    with pytest.raises(ValueError, match="times: expected 24 rows"):
        evaluate_segments(seg, np.zeros((3, 5)))
    with pytest.raises(ValueError, match="radius: expected 7 positive"):
        corridor_ratio(seg, np.zeros(7), np.ones(7), np.zeros(7), 5)
    with pytest.raises(ValueError, match="groups of 5"):
        envelope_radius(seg, 5, np.zeros(7), np.ones(7), 0.01)
