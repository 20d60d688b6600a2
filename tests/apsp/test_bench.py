"""Smoke run of ``chekhov bench apsp`` on a tiny roadmap, and the shared benchmark helpers it relies on."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from chekhov_app.bench import _common as C
from chekhov_app.bench import apsp as bench


def test_timing_stats():
    s = C.TimingStats.of([0.001, 0.002, 0.003, 0.004, 0.100])
    assert s.count == 5 and s.p50_ms == pytest.approx(3.0) and s.max_ms == pytest.approx(100.0)
    assert s.p95_ms == pytest.approx(np.percentile([1, 2, 3, 4, 100], 95))
    assert C.TimingStats.of([]).count == 0
    # found by mypy: as a NamedTuple its count field hid tuple.count; the report keys stay the field names
    assert s.as_dict() == {"count": 5, "p50_ms": s.p50_ms, "p95_ms": s.p95_ms, "max_ms": s.max_ms, "mean_ms": s.mean_ms}
    assert not isinstance(s, tuple)


def test_roadmap_and_obstacle_batches():
    rng = np.random.default_rng(0)
    pts, t, h, w = bench.roadmap(200, 7, 10, rng)
    pairs = set(zip(t.tolist(), h.tolist()))
    assert len(pairs) == len(t) and all((b, a) in pairs for a, b in pairs) and np.all(t != h)
    np.testing.assert_allclose(w, np.linalg.norm(pts[t] - pts[h], axis=1))
    ids = bench.nearest_edges(pts, t, h, pts[0], 12)
    assert len(set(ids.tolist())) == 12 and all(0 in (t[i], h[i]) for i in ids[:2])


def test_bench_runs_end_to_end(tmp_path):
    argv = ["--sizes", "60", "--dims", "2", "--batches", "1,6", "--reps", "2", "--scipy-reps", "1", "--soak", "10",
            "--out", str(tmp_path)]
    assert bench.main(argv) == 0
    with open(tmp_path / "apsp.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["batch_edges"]) for r in rows] == [1, 6]
    assert all(float(r["speedup_p50"]) > 0 and float(r["structure_mb"]) > 0 for r in rows)
    data = json.loads((tmp_path / "apsp.json").read_text())
    assert data["results"][0]["soak"]["default"] and data["results"][0]["calibration"]["rows"]
    md = (tmp_path / "apsp.md").read_text()
    assert "## Update time per batch size" in md and "speed-up" in md
    assert (tmp_path / "apsp.png").stat().st_size > 10_000


def test_bench_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        bench.main(["--sizes", "ten"])
    assert "expected comma-separated integers" in capsys.readouterr().err
