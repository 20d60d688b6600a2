"""The certified reference motion the planner and executive sample."""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.tubes import build_tube, reference, sample_reference, segment_extremes, profile_segments


@pytest.fixture(scope="module")
def tube(limits, edges):
    return build_tube(edges[0][2], edges[1][2], limits, rng=0)


def test_reference_from_start_region_meets_schedule(tube):
    rng = np.random.default_rng(0)
    t_lo, t_hi = tube.duration_bounds
    for x0 in tube.start_region.sample(rng, 20):
        T = rng.uniform(t_lo, t_hi)
        traj = reference(tube, x0, T)
        assert traj.duration == pytest.approx(T, abs=1e-9)
        q, qd, qdd = sample_reference(traj, np.array([0.0, T / 2, T]))
        assert np.allclose(q[0], x0[:7]) and np.allclose(qd[0], x0[7:])
        assert tube.goal_region.contains(np.concatenate([q[-1], qd[-1]]))
        assert np.allclose(q[-1], tube.q_b, atol=1e-9)
        ext = segment_extremes(profile_segments([traj]))
        assert np.all(ext["velocity"] <= tube.max_velocity * (1 + 1e-9))


def test_reference_reseed_with_acceleration_and_late_schedule(tube):
    x0 = tube.start_region.center
    a0 = np.full(7, 0.5)
    traj = reference(tube, x0, tube.nominal_duration_s, a0=a0)
    assert np.allclose(traj.at_time(0.0)[2], a0)
    # a schedule below the tube's minimum is not met: Ruckig answers with its own (longer) minimum
    late = reference(tube, tube.start_region.hi, 0.5 * tube.t_min_centre_s)
    assert late.duration > 0.5 * tube.t_min_centre_s


def test_sample_reference_matches_ruckig(tube):
    traj = reference(tube, tube.start_region.lo, tube.duration_bounds[1])
    times = np.linspace(0, traj.duration, 37)
    q, qd, qdd = sample_reference(traj, times)
    ref = np.array([traj.at_time(t) for t in times])
    assert np.abs(q - ref[:, 0]).max() < 1e-9 and np.abs(qdd - ref[:, 2]).max() < 1e-9


def test_reference_bad_input(tube):
    with pytest.raises(ValueError, match="x0: expected 14 finite values"):
        reference(tube, np.zeros(7), 1.0)
    with pytest.raises(ValueError, match="duration_s: must be a finite number >= 0"):
        reference(tube, tube.start_region.center, -1.0)
    with pytest.raises(ValueError, match="a0: expected 7 finite values"):
        reference(tube, tube.start_region.center, 1.0, a0=np.zeros(3))
    with pytest.raises(ValueError, match="times: values must be finite"):
        sample_reference(reference(tube, tube.start_region.center, 1.0), [np.nan])
