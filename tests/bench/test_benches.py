"""Smoke runs of every ``chekhov bench`` module at tiny sizes (the real functions, the real stack), so a bench
that no longer runs fails CI instead of the next person who needs its numbers. Figures are not judged here."""

from __future__ import annotations

import json

import pytest

from chekhov_app.bench import compile as compile_bench
from chekhov_app.bench import table1, table2

SCENE = "scenes/wam_table.toml"


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("bench_cache")


def test_table1_smoke(tmp_path, cache):
    argv = [SCENE, "--samples", "60", "--trials", "3", "--sizes", "0.3,0.5", "--cache-dir", str(cache), "--out", str(tmp_path)]
    assert table1.main(argv) == 0
    data = json.loads((tmp_path / "table1.json").read_text())
    assert len(data["rows"]) == 6 and all(r["scipy_recompute_s"] > 0 for r in data["rows"])  # every trial
    assert {t["verdict"] for t in data["targets"]} <= {"met", "missed"} and len(data["targets"]) == len(table1.TARGETS)
    md = (tmp_path / "table1.md").read_text()
    assert "## Targets" in md and ("**met**" in md or "**missed**" in md)


def test_table2_smoke(tmp_path, cache):
    argv = [SCENE, "--samples", "60", "--problems", "2", "--repeats", "2", "--planners", "RRTConnect", "--pose-pairs",
            "3", "--time-limit", "1", "--facade", "3", "--facade-samples", "60", "--cache-dir", str(cache), "--out", str(tmp_path)]
    assert table2.main(argv) == 0
    data = json.loads((tmp_path / "table2_wam_table.json").read_text())
    planners = {r["planner"] for r in data["rows"]}
    assert {table2.FLOWN, "RRTConnect + simplify", table2.GRAPH, table2.REUSED} <= planners
    assert data["info"]["random_problems"] == 2 and data["info"]["pose_problems"] == 3
    assert all(t["verdict"] in ("met", "missed", "n/a") for t in data["targets"])
    assert data["facade"]["problems"] == 3 and data["facade"]["samples"] == 60 and len(data["facade"]["targets"]) == len(table2.FACADE_TARGETS)
    md = (tmp_path / "table2_wam_table.md").read_text()
    assert md.index(table2.FLOWN) < md.index("RRTConnect + simplify") < md.index(table2.GRAPH)  # equal quality first
    with pytest.raises(SystemExit):
        table2.main([SCENE, "--planners", "RRT", "--out", str(tmp_path)])  # RRTConnect is the baseline: required
    argv = [SCENE, "--facade-only", "--facade", "3", "--facade-samples", "60", "--cache-dir", str(cache), "--out",
            str(tmp_path / "f")]
    assert table2.main(argv) == 0
    fac = json.loads((tmp_path / "f" / "facade_wam_table.json").read_text())
    assert fac["problems"] == 3 and not (tmp_path / "f" / "table2_wam_table.json").exists()
    assert "**met**" in (tmp_path / "f" / "facade_wam_table.md").read_text() or "**missed**" in (
        tmp_path / "f" / "facade_wam_table.md").read_text()


def test_table2_refuses_a_negative_facade_count(tmp_path, capsys):
    # found by mypy: --facade -1 ran the facade timing with no problem and failed on None * 1e3 with a traceback
    with pytest.raises(SystemExit) as exit_:
        table2.main([SCENE, "--facade", "-1", "--out", str(tmp_path)])
    assert exit_.value.code == 2 and "--facade: expected a number of problems >= 0" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"^problems: the facade timing needs at least 1 problem \(got 0\)$"):
        table2.facade(None, problems=0, seed=0, cache_dir=None, time_limit_s=1.0)


def test_compile_smoke(tmp_path):
    argv = [SCENE, "--samples", "40", "--boxes", "2", "--out", str(tmp_path)]
    assert compile_bench.main(argv) == 0
    row = json.loads((tmp_path / "compile.json").read_text())["rows"][0]
    assert row["brute_force_boxes"] == 2 * len(compile_bench.EDGES_M) and row["brute_force_mismatches"] == 0
    assert "compiles in <=" in (tmp_path / "compile.md").read_text()
