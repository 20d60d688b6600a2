"""check_scene and ``chekhov scene check``: ok lines for good files, one FAIL line and exit 2 for bad ones."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from chekhov_app.scene import check_scene

REPO = Path(__file__).resolve().parents[2]
# the WAM's scenes; scenes/panda_*.toml need the robots extra and are checked in tests/robot/test_panda_scene.py
SCENES = sorted(str(p) for p in (REPO / "scenes").glob("wam_*.toml"))


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "chekhov_app.cli", "scene", "check", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=120)


def test_summary_is_one_line_with_counts(base, write):
    line = check_scene(write(base))
    assert "\n" not in line
    assert line.startswith('scene "base": 3 static + 1 movable obstacles, 2 poses (0 solved by IK), 1 tasks, 1 scenarios')


def test_cli_ok_for_shipped_scenes():
    done = _cli(*SCENES)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == len(SCENES) and all(l.startswith("ok   ") for l in lines)
    assert done.stderr == ""


def test_cli_bad_file_is_one_fail_line_and_exit_2(base, write):
    bad = write(base.replace("q = [0.3, 0.8, 0.0, 1.6, 0.0, 0.7, 0.0]", "q = [0.3, 0.8, 0.0, 3.5, 0.0, 0.7, 0.0]"), "bad.toml")
    done = _cli(SCENES[0], str(bad))
    assert done.returncode == 2
    assert done.stderr == f'FAIL {bad}: pose[1] "bin".q[3]: 3.5 is outside the joint limits [-0.9, 3.1]\n'
    assert len(done.stdout.splitlines()) == 1 and done.stdout.startswith(f"ok   {SCENES[0]}")


def test_cli_malformed_and_missing_files(tmp_path, write):
    broken = write("[scene\nname = 'x'\n", "broken.toml")
    done = _cli(str(broken), str(tmp_path / "missing.toml"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    lines = done.stderr.splitlines()
    assert lines == [f"FAIL {broken}: line 1, column 7: malformed TOML: Expected ']' at the end of a table declaration",
                     f"FAIL {tmp_path / 'missing.toml'}: cannot read: no such file"]
