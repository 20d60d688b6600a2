"""Worst-case minimum time over R_i and the certificate, including cases built to fail."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from chekhov_app.robot.limits import Limits
from chekhov_app.tubes import (CertificateSpec, ReferenceSpec, Region, SegmentFollower, TubeSpec, build_tube, certify,
                               evaluate_segments, reference, tube_generator, worst_start)
from chekhov_app.tubes.measure import corridor_coverage, falsify_worst_case


@pytest.fixture(scope="module")
def short_and_long(limits, edges):
    """One edge whose T_lo comes from the residual (short) and one from the line (long)."""
    tubes = [build_tube(edges[0][e], edges[1][e], limits, rng=e) for e in range(len(edges[0]))]
    short = [t for t in tubes if t.residual_time_s > t.t_min_centre_s]
    long = [t for t in tubes if t.residual_time_s < t.t_min_centre_s]
    assert short and long
    return short[0], long[0]


def expected_t_lo(tube, spec=TubeSpec()):
    t_min = max(tube.residual_time_s, tube.t_min_centre_s)
    return (1 + spec.durations.margin_rel) * t_min + spec.durations.margin_s


def test_t_lo_equals_brute_force_over_all_vertices(short_and_long):
    """The fastest reference from each of the 2^14 vertices, and its maximum, is exactly what T_lo is built from."""
    for tube in short_and_long:
        gen = tube_generator(tube)
        brute = max(reference(tube, x, 0.0, generator=gen).duration for x in tube.start_region.vertices())
        ws = worst_start(gen, tube.start_region, tube.q_a, tube.q_b)
        assert ws.t_min_s == pytest.approx(brute, abs=1e-12)
        assert reference(tube, ws.state, 0.0, generator=gen).duration == pytest.approx(brute, abs=1e-12)
        assert tube.duration_bounds[0] == pytest.approx(expected_t_lo(tube), abs=1e-12)


def test_t_lo_bounds_the_fastest_reference_at_random_start_states(limits, edges):
    """No interior point of R_i needs longer than the corners (quasi-convexity), on every fixture edge."""
    rng = np.random.default_rng(0)
    for q_a, q_b in zip(*edges):
        tube = build_tube(q_a, q_b, limits, rng=1)
        gen = tube_generator(tube)
        ws = worst_start(gen, tube.start_region, q_a, q_b)
        for x in tube.start_region.sample(rng, 150):
            ref = reference(tube, x, 0.0, generator=gen)
            assert ref.mode == "start" and ref.duration <= ws.t_min_s + 1e-12 < tube.duration_bounds[0]


def test_vertex_patterns_contain_every_vertex_motion(limits, short_and_long):
    """The sweep's premise: at a fixed T a vertex's joint j moves exactly as joint j of its corner's pattern."""
    tube = short_and_long[1]
    gen = tube_generator(tube)
    T = tube.nominal_duration_s
    cq, cv = tube.start_region.joint_corners()
    patterns = [reference(tube, np.concatenate([cq[k], cv[k]]), T, generator=gen) for k in range(4)]
    rng = np.random.default_rng(4)
    times = np.linspace(0, T, 97)[None]
    pattern_q = np.array([evaluate_segments(p.segments, times)[0][0] for p in patterns])  # (4, m, 7)
    for pick in rng.integers(0, 4, (20, 7)):
        x = np.concatenate([cq[pick, np.arange(7)], cv[pick, np.arange(7)]])
        q = evaluate_segments(reference(tube, x, T, generator=gen).segments, times)[0][0]
        assert np.abs(q - pattern_q[pick, :, np.arange(7)].T).max() < 1e-12


def test_falsifier_does_not_beat_the_corners(limits, short_and_long):
    rng = np.random.default_rng(2)
    for tube in short_and_long:
        res = falsify_worst_case(tube, rng, n_random=60, n_ascent=2)
        assert not res["beaten"], res
        assert res["corner_max_s"] < res["t_lo_s"]


def test_certified_corridor_holds_fresh_samples(limits, edges):
    rng = np.random.default_rng(3)
    for e in (0, 4, 8):
        tube = build_tube(edges[0][e], edges[1][e], limits, rng=e)
        cover = corridor_coverage(tube, rng, n=60)
        assert 0.5 < cover["max_ratio"] <= 1.0
        assert cover["max_corridor_rad"] <= 0.05


def _tube_parts(limits, q_a, q_b, spec=None):
    spec = spec or TubeSpec()
    tube = build_tube(q_a, q_b, limits, spec, rng=0)
    assert tube.valid, tube.reason
    return tube, spec


def _follower(limits):
    return SegmentFollower(limits, *ReferenceSpec().shares())


def test_detects_limits_too_tight_for_d(limits, edges):
    tube, spec = _tube_parts(limits, edges[0][2], edges[1][2])
    slow = Limits(velocity=limits.velocity * 0.7, acceleration=limits.acceleration * 0.7, jerk=limits.jerk * 0.7)
    res = certify(tube.q_a, tube.q_b, tube.start_region, tube.goal_region, tube.duration_bounds, slow,
                  spec.certificate, np.random.default_rng(0), follower=_follower(slow))
    assert res.failures.get("vertex_duration", 0) > 0
    assert res.certificate.fail_vertex >= 1 and res.certificate.fail_vertex < res.certificate.n_vertex_dur
    # D's upper end is still feasible under the slower limits: failures sit at the short end
    assert "T=" in res.first_failure


def test_detects_start_region_wider_than_d_was_built_for(limits, edges):
    tube, spec = _tube_parts(limits, edges[0][3], edges[1][3])
    wide = Region.around(tube.q_a, 0.3, 0.9)
    res = certify(tube.q_a, tube.q_b, wide, tube.goal_region, tube.duration_bounds, limits,
                  spec.certificate, np.random.default_rng(0), follower=_follower(limits))
    assert res.failures and res.certificate.fail_vertex > 0


def test_detects_t_lo_below_worst_case(limits, short_and_long):
    for tube in short_and_long:
        t_min = max(tube.residual_time_s, tube.t_min_centre_s)
        d = (0.97 * t_min, tube.duration_bounds[1])
        res = certify(tube.q_a, tube.q_b, tube.start_region, tube.goal_region, d, limits, CertificateSpec(),
                      np.random.default_rng(0), follower=_follower(limits))
        assert res.failures.get("vertex_duration", 0) > 0
        assert res.certificate.fail_vertex == 1  # only the shortest duration


def test_node_at_joint_limit_fails_on_position_unless_its_start_box_holds_no_velocity_toward_it(limits):
    q_a = np.zeros(7)
    q_a[3] = limits.position_upper[3] - 0.001  # box clipped at the limit
    q_b = q_a.copy()
    q_b[0] += 0.8
    tube = build_tube(q_a, q_b, limits, rng=0)  # R_i without velocity toward the limit (regions.NEAR_LIMIT_RAD)
    assert tube.valid and tube.start_region.hi[7 + 3] == 0.0 and tube.start_region.lo[7 + 3] == -0.15
    lo, hi = tube.start_region.lo.copy(), tube.start_region.hi.copy()
    hi[7 + 3] = 0.15  # velocity still +0.15 rad/s toward the limit: the residual cannot stop inside it
    res = certify(tube.q_a, tube.q_b, Region(lo, hi), tube.goal_region, tube.duration_bounds, limits,
                  CertificateSpec(), np.random.default_rng(0), follower=_follower(limits))
    assert res.failures.get("vertex_position_limit", 0) > 0


def test_corridor_cap_fails_wide_corridors(limits, edges):
    spec = TubeSpec(certificate=CertificateSpec(corridor_cap_rad=0.01))
    tube = build_tube(edges[0][0], edges[1][0], limits, spec, rng=0)
    assert not tube.valid and "corridor_cap" in tube.reason
    for cap in (0.05, 1.0):  # the segment reference's corridor fits 0.05 rad
        loose = dataclasses.replace(spec, certificate=CertificateSpec(corridor_cap_rad=cap))
        assert build_tube(edges[0][0], edges[1][0], limits, loose, rng=0).valid


def test_corridor_is_the_residual_peak_and_shrinks_with_a_larger_share(limits, edges):
    """The corridor is the start offset plus the residual's stopping distance; more R narrows it."""
    base = build_tube(edges[0][3], edges[1][3], limits, rng=0)
    a, j, v0 = 0.8, 12.0, 0.15
    assert base.corridor_radius.max() == pytest.approx(0.03 + v0 * (v0 / a + a / j) / 2, abs=2e-3)
    assert np.allclose(base.corridor_radius, base.certificate.max_deviation_rad)
    wide = TubeSpec(reference=ReferenceSpec(residual_acceleration_rad_s2=1.5, residual_jerk_rad_s3=15.0))
    strong = build_tube(edges[0][3], edges[1][3], limits, wide, rng=0)
    assert strong.valid and strong.corridor_radius.max() < base.corridor_radius.max() - 0.003
    assert strong.residual_time_s < base.residual_time_s


def test_certificate_counts(limits, edges):
    tube = build_tube(edges[0][1], edges[1][1], limits, rng=0)
    c = tube.certificate
    assert (c.n_kin, c.fail_kin, c.n_vertex_dur, c.fail_vertex) == (16, 0, 6, 0)
    assert c.failure_bound == pytest.approx(3 / 16)
    assert c.max_duration_error_s <= 1e-6 and c.max_end_error <= 1e-6
    assert np.all(tube.corridor_radius >= c.max_deviation_rad)


@pytest.mark.parametrize("acc, jerk", [(1e-12, 1e3), (1e-9, 1e-9)])
def test_edge_ruckig_cannot_solve_is_invalid_not_a_crash(acc, jerk):
    """Absurd limits: Ruckig throws (step 1) or returns a code its binding cannot name (-101)."""
    slow = Limits(acceleration=[acc] * 7, jerk=[jerk] * 7)
    spec = TubeSpec(reference=ReferenceSpec(residual_acceleration_rad_s2=acc / 2, residual_jerk_rad_s3=jerk / 2))
    tube = build_tube(np.zeros(7), np.full(7, 0.5), slow, spec, rng=0)
    assert not tube.valid and tube.reason.startswith("no reference: reference_failed")
    assert tube.weight("duration") == np.inf and tube.duration_bounds == (np.inf, np.inf)
