"""Worst-case minimum time over R_i and the certificate, including cases built to fail."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from chekhov_app.robot.limits import Limits
from chekhov_app.tubes import (CertificateSpec, ReferenceGenerator, Region, TubeSpec, build_tube, certify,
                               worst_start)
from chekhov_app.tubes.measure import corridor_coverage, falsify_worst_case


def test_t_lo_bounds_ruckig_at_10k_start_states(limits, edges):
    """T_lo >= T_min at 10k random states of R_i (interior and vertices), by both solver modes."""
    gen = ReferenceGenerator(limits)
    rng = np.random.default_rng(0)
    n_each = 10_000 // (2 * len(edges[0])) + 1
    for q_a, q_b in zip(*edges):
        tube = build_tube(q_a, q_b, limits, rng=1)
        t_lo = tube.duration_bounds[0]
        region = tube.start_region
        xs = np.vstack([region.sample(rng, n_each), region.sample_vertices(rng, n_each)])
        for i, x in enumerate(xs):
            t_ind = gen.independent_min_durations(x[:7], x[7:], q_b).max()
            assert t_ind <= t_lo
            if i % 4 == 0:  # the full synchronised solver on a quarter of them
                assert gen.trajectory(x[:7], x[7:], q_b).duration <= t_lo


def test_worst_corner_equals_brute_force_over_all_vertices(limits, edges):
    gen = ReferenceGenerator(limits)
    q_a, q_b = edges[0][0], edges[1][0]
    region = Region.around(q_a, 0.03, 0.15)
    brute = max(gen.trajectory(x[:7], x[7:], q_b).duration for x in region.vertices())
    ws = worst_start(gen, region, q_b)
    assert ws.t_min_s == pytest.approx(brute, abs=1e-12)
    assert gen.trajectory(ws.state[:7], ws.state[7:], q_b).duration == pytest.approx(brute, abs=1e-12)


def test_falsifier_does_not_beat_the_corners(limits, edges):
    rng = np.random.default_rng(2)
    for e in (1, 5):
        tube = build_tube(edges[0][e], edges[1][e], limits, rng=e)
        res = falsify_worst_case(tube, limits, rng, n_random=100, n_ascent=2)
        assert not res["beaten"], res
        assert res["corner_max_s"] < res["t_lo_s"]


def test_certified_corridor_holds_fresh_samples(limits, edges):
    rng = np.random.default_rng(3)
    for e in (0, 4, 8):
        tube = build_tube(edges[0][e], edges[1][e], limits, rng=e)
        assert corridor_coverage(tube, limits, rng, n=120)["max_ratio"] <= 1.0


def _tube_parts(limits, q_a, q_b, spec=None):
    spec = spec or TubeSpec()
    tube = build_tube(q_a, q_b, limits, spec, rng=0)
    assert tube.valid, tube.reason
    return tube, spec


def test_detects_limits_too_tight_for_d(limits, edges):
    tube, spec = _tube_parts(limits, edges[0][2], edges[1][2])
    slow = Limits(velocity=limits.velocity * 0.5, acceleration=limits.acceleration * 0.5, jerk=limits.jerk * 0.5)
    res = certify(tube.q_a, tube.q_b, tube.start_region, tube.goal_region, tube.duration_bounds, slow,
                  spec.certificate, np.random.default_rng(0))
    assert res.failures.get("vertex_duration", 0) > 0
    assert res.certificate.fail_vertex >= 1 and res.certificate.fail_vertex < res.certificate.n_vertex_dur
    # D's upper end is still feasible under the slower limits: failures sit at the short end
    assert "T=" in res.first_failure


def test_detects_start_region_wider_than_d_was_built_for(limits, edges):
    tube, spec = _tube_parts(limits, edges[0][3], edges[1][3])
    wide = Region.around(tube.q_a, 0.3, 0.9)
    res = certify(tube.q_a, tube.q_b, wide, tube.goal_region, tube.duration_bounds, limits,
                  spec.certificate, np.random.default_rng(0))
    assert res.failures and res.certificate.fail_vertex > 0


def test_detects_t_lo_below_worst_case(limits, edges):
    tube, spec = _tube_parts(limits, edges[0][6], edges[1][6])
    d = (tube.t_min_centre_s, tube.duration_bounds[1])  # the centre's minimum is not enough for corners
    res = certify(tube.q_a, tube.q_b, tube.start_region, tube.goal_region, d, limits, spec.certificate,
                  np.random.default_rng(0))
    assert res.failures.get("vertex_duration", 0) > 0


def test_node_at_joint_limit_fails_on_position(limits):
    q_a = np.zeros(7)
    q_a[3] = limits.position_upper[3] - 0.001  # box clipped at the limit, velocity still ±0.15 rad/s
    q_b = q_a.copy()
    q_b[0] += 0.8
    tube = build_tube(q_a, q_b, limits, rng=0)
    assert not tube.valid
    assert "position_limit" in tube.reason
    assert tube.weight("duration") == np.inf


def test_corridor_cap_fails_wide_corridors(limits, edges):
    spec = TubeSpec(certificate=CertificateSpec(corridor_cap_rad=0.01))
    tube = build_tube(edges[0][0], edges[1][0], limits, spec, rng=0)
    assert not tube.valid and "corridor_cap" in tube.reason
    loose = dataclasses.replace(spec, certificate=CertificateSpec(corridor_cap_rad=1.0))
    assert build_tube(edges[0][0], edges[1][0], limits, loose, rng=0).valid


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
    tube = build_tube(np.zeros(7), np.full(7, 0.5), slow, rng=0)
    assert not tube.valid and tube.reason.startswith("no reference: reference_failed")
    assert tube.weight("duration") == np.inf and tube.duration_bounds == (np.inf, np.inf)
