"""Roadmap nodes: the scene's pre-grasp poses plus seeded, collision-free samples near the work.

Uniform sampling over the WAM's joint limits wastes most nodes on poses far from any task (arm behind its back,
tool at the ceiling). We concentrate samples where the tasks are: a share as Gaussian perturbations of the
pre-grasp poses, a share whose tool lies in the workspace of interest (the scene's ``workspace_lo/hi`` box, else
the box around the pre-grasp tool positions grown by ``WORKSPACE_PAD_M``), and a small uniform share that keeps
the roadmap connected across the joint space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POSE_SIGMA_RAD = 0.35
WORKSPACE_PAD_M = 0.35
SHARE_NEAR_POSES = 0.4
SHARE_WORKSPACE = 0.45  # the rest is uniform
MAX_ATTEMPTS_PER_NODE = 400
LIMIT_BUFFER_RAD = 0.12
"""Sampled nodes keep this far from joint limits, so a start region plus the reference's overshoot stays inside."""


@dataclass(frozen=True)
class SampleStats:
    requested: int
    near_poses: int
    workspace: int
    uniform: int
    attempts: int


def workspace_box(robot, poses_q: np.ndarray, params) -> tuple[np.ndarray, np.ndarray]:
    """World box [m] the sampled tool positions must lie in."""
    if params.workspace_lo is not None:
        return np.asarray(params.workspace_lo, float), np.asarray(params.workspace_hi, float)
    if len(poses_q) == 0:
        base = robot.fk(np.zeros(7), frame="flange")[:3, 3]
        return base - np.array([1.0, 1.0, 1.2]), base + np.array([1.0, 1.0, 0.2])
    tips = np.array([robot.fk(q, frame="tool")[:3, 3] for q in poses_q])
    return tips.min(axis=0) - WORKSPACE_PAD_M, tips.max(axis=0) + WORKSPACE_PAD_M


def sample_nodes(robot, is_valid, poses_q: np.ndarray, params, count: int, seed: int) -> tuple[np.ndarray, SampleStats]:
    """``count`` valid configurations, reproducible for a given seed; ``is_valid(q) -> bool``."""
    rng = np.random.default_rng(seed)
    lim = robot.limits
    lo, hi = lim.position_lower + LIMIT_BUFFER_RAD, lim.position_upper - LIMIT_BUFFER_RAD
    wlo, whi = workspace_box(robot, poses_q, params)
    n_near = int(round(count * SHARE_NEAR_POSES)) if len(poses_q) else 0
    n_ws = int(round(count * SHARE_WORKSPACE))
    n_uni = count - n_near - n_ws
    out: list[np.ndarray] = []
    attempts = 0

    def draw(n: int, proposal) -> int:
        nonlocal attempts
        got = 0
        budget = n * MAX_ATTEMPTS_PER_NODE
        while got < n and budget > 0:
            budget -= 1
            attempts += 1
            q = proposal()
            if q is not None and is_valid(q):
                out.append(q)
                got += 1
        return got

    def near():
        centre = poses_q[rng.integers(len(poses_q))]
        return np.clip(centre + rng.normal(0.0, POSE_SIGMA_RAD, 7), lo, hi)

    def in_workspace():
        q = rng.uniform(lo, hi)
        p = robot.fk(q, frame="tool")[:3, 3]
        return q if np.all(p >= wlo) and np.all(p <= whi) else None

    def uniform():
        return rng.uniform(lo, hi)

    got_near = draw(n_near, near)
    got_ws = draw(n_ws, in_workspace)
    got_uni = draw(count - got_near - got_ws, uniform)  # uniform fills any shortfall
    Q = np.array(out, dtype=float).reshape(-1, 7)
    return Q, SampleStats(count, got_near, got_ws, got_uni, attempts)
