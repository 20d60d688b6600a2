"""The measurement behind docs/tubes.md, on a small sample (the full run is `python -m chekhov_app.tubes.measure`)."""

from __future__ import annotations

from chekhov_app.tubes.measure import measure


def test_small_measurement_run():
    m = measure(n_edges=24, seed=1, n_falsify=3)
    assert m["valid_fraction"] == 1.0, m["reasons"]
    assert m["cert_failures_total"] == 0
    assert m["falsifier_beaten"] == 0 and m["falsifier_max_gap_s"] <= 1e-9
    assert m["corridor_coverage_max_ratio"] <= 1.0 and m["corridor_rad_max"] <= 0.05
    assert m["max_duration_error_s"] <= 1e-6 and m["max_end_error"] <= 1e-6
    assert 1.0 < m["t_lo_over_t_min_centre_median"] < m["t_lo_over_t_min_centre_max"]
    assert m["per_edge_wall_ms"] > 0
    # re-seeds along the edge mostly stay on the segment and meet their time
    assert m["reseed_reseeds"] == 120 and m["reseed_direct"] <= 3
    assert m["reseed_met"] >= 0.5 * m["reseed_reseeds"]
