"""Swept-volume index against a brute-force coal check of every edge at the same configurations."""

from __future__ import annotations

import numpy as np

from chekhov_app.collision import ObstacleProbe
from chekhov_app.scene import Box


def test_blocked_set_equals_brute_force_on_random_boxes(roadmap, robot):
    rng = np.random.default_rng(5)
    probe_margin = roadmap.margin_m
    tip = np.array([robot.fk(q, frame="tool")[:3, 3] for q in roadmap.nodes])
    lo, hi = tip.min(axis=0) - 0.3, tip.max(axis=0) + 0.3
    pair_of_sample = np.searchsorted(roadmap.sample_offsets, np.arange(len(roadmap.sample_q)), side="right") - 1
    n_hit = 0
    for trial in range(200):
        size = tuple(rng.uniform(0.1, 0.6, 3))
        wxyz = rng.normal(size=4)
        box = Box("probe", size, tuple(rng.uniform(lo, hi)), tuple(wxyz / np.linalg.norm(wxyz)))
        brute = np.unique(pair_of_sample[ObstacleProbe(robot, box, probe_margin).collides(roadmap.sample_q)])
        fast = roadmap.blocked_pairs(box, robot)
        assert np.array_equal(fast, brute), f"trial {trial}: index {len(fast)} vs brute force {len(brute)}"
        n_hit += len(brute) > 0
        edges = roadmap.blocked_by(box)
        assert set(roadmap.edge_pair[edges].tolist()) == set(brute.tolist())
    assert n_hit > 50  # the boxes really hit the roadmap
