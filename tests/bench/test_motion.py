"""Smoke run of ``chekhov bench motion`` at a tiny size (the real stack: executive in MuJoCo, TOPP-RA, OMPL), and
the TOPP-RA baseline against its own limits. Figures are not judged here beyond what must hold by construction."""

from __future__ import annotations

import json

import numpy as np

from chekhov_app.bench import motion
from chekhov_app.robot.limits import Limits

SCENE = "scenes/wam_table.toml"


def test_motion_smoke(tmp_path):
    argv = [SCENE, "--random", "0", "--pose-pairs", "1", "--time-limit", "1", "--no-envelope", "--out", str(tmp_path)]
    assert motion.main(argv) == 0
    data = json.loads((tmp_path / "motion.json").read_text())
    assert {r["motion"] for r in data["rows"]} == set(motion.KINDS) and data["infos"][0]["problems"] == 1
    s = data["summaries"][0]
    assert s["all_three"] >= 1
    # a flown tube plan never beats its own minimum times, and TOPP-RA is time-optimal for its (looser) limits
    assert s["flown"]["duration_s"] >= s["flown"]["t_min_s"] - 1e-6
    assert s["toppra"]["duration_s"] < s["flown"]["duration_s"]
    assert len(data["targets"]) == 2 and {t["status"] for t in data["targets"]} <= {"met", "missed"}
    md = (tmp_path / "motion.md").read_text()
    assert "## Targets" in md and "ignores jerk" in md
    assert (tmp_path / "motion.png").stat().st_size > 0


def test_toppra_baseline_respects_the_limits_and_ends_at_rest():
    lim = Limits()
    W = np.array([[0.0] * 7, [0.5, -0.3, 0.2, 0.4, 0.0, 0.1, -0.2], [1.0, 0.0, 0.4, 0.8, 0.3, 0.2, 0.0]])
    traj = motion.toppra_trajectory(W, lim)
    t = np.linspace(0.0, traj.duration, 2001)
    qd, qdd = traj(t, 1), traj(t, 2)
    assert np.all(np.abs(qd) <= lim.velocity * (1 + 1e-3))
    assert np.all(np.abs(qdd) <= lim.acceleration * (1 + 1e-2))
    assert np.allclose(traj(np.array([0.0, traj.duration]), 0), W[[0, -1]], atol=1e-6)
    assert np.abs(qd[[0, -1]]).max() < 1e-6
    # the straight line at J1's velocity and acceleration limits bounds it from below
    d = np.abs(W[-1] - W[0])
    assert traj.duration >= float(np.max(d / lim.velocity)) - 1e-6
