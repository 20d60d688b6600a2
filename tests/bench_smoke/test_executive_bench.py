"""`chekhov bench executive` at a tiny size: one scenario through the CLI path, one push, results in a tmp dir."""

import json

import pytest

from chekhov_app.bench import executive
from chekhov_app.cli import DEFAULT_SCENE


def test_executive_bench_measures_through_the_cli_and_judges_its_targets(tmp_path, capsys):
    assert executive.main([str(DEFAULT_SCENE), "--scenarios", "nominal", "--repeats", "1", "--forces", "20",
                           "--out", str(tmp_path)]) == 0
    info = json.loads((tmp_path / "executive.json").read_text())["info"]
    assert list(info["rtf_by_scenario"]) == ["nominal"] and info["rtf_by_scenario"]["nominal"] > 1.0
    assert info["failed"] == {} and info["cycle_p50_us"] > 0
    assert [t["status"] in ("met", "missed") for t in info["targets"]] == [True] * 3  # RTF, cycle, push envelope
    md = (tmp_path / "executive.md").read_text()
    assert all(f"| {t['status']} |" in md for t in info["targets"]) and "| 20 |" in md
    assert (tmp_path / "executive.png").stat().st_size > 10_000
    assert (tmp_path / "executive.csv").read_text().count("\n") == 2  # header + the 20 N row
    assert "## Targets" in capsys.readouterr().out


def test_executive_bench_rejects_bad_forces_in_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        executive.main(["--forces", "ten"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--forces: expected comma-separated newtons, got 'ten'" in err and "Traceback" not in err
