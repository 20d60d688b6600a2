"""Roadmap edges: symmetric k-nearest neighbours in joint space, checked along the straight segment.

A motion is checked at configurations no more than ``resolution_rad`` apart in every joint (infinity norm),
endpoints included, each with the scene's safety margin. The swept-volume index is built from exactly these
configurations, so an obstacle query and a brute-force check agree by construction of the same samples.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def knn_pairs(Q: np.ndarray, k: int) -> np.ndarray:
    """Undirected pairs (i < j) where j is among i's k nearest or i among j's (symmetric kNN)."""
    n = len(Q)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    kk = min(k + 1, n)
    _, idx = cKDTree(Q).query(Q, k=kk)  # kk >= 2: one row of kk neighbours per point
    rows = np.repeat(np.arange(n), kk - 1)
    cols = np.asarray(idx)[:, 1:].reshape(-1)
    a, b = np.minimum(rows, cols), np.maximum(rows, cols)
    pairs = np.unique(np.stack([a, b], axis=1), axis=0)
    return pairs[pairs[:, 0] != pairs[:, 1]]


def segment_steps(qa: np.ndarray, qb: np.ndarray, resolution_rad: float) -> int:
    """Number of intervals so that no joint moves more than ``resolution_rad`` between checks."""
    return max(1, int(np.ceil(np.max(np.abs(qb - qa)) / resolution_rad - 1e-12)))


def segment_samples(qa: np.ndarray, qb: np.ndarray, resolution_rad: float) -> np.ndarray:
    s = segment_steps(qa, qb, resolution_rad)
    t = np.linspace(0.0, 1.0, s + 1)[:, None]
    return qa[None, :] * (1.0 - t) + qb[None, :] * t


def edge_sample_table(Q: np.ndarray, pairs: np.ndarray, resolution_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """All check configurations of all pairs: (S, 7) configurations and (P+1,) CSR offsets per pair."""
    counts = np.array([segment_steps(Q[a], Q[b], resolution_rad) + 1 for a, b in pairs], dtype=np.int64)
    offsets = np.zeros(len(pairs) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    samples = np.empty((int(offsets[-1]), Q.shape[1]))
    for p, (a, b) in enumerate(pairs):
        samples[offsets[p]:offsets[p + 1]] = segment_samples(Q[a], Q[b], resolution_rad)
    return samples, offsets


def select_pairs(samples: np.ndarray, offsets: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sample table restricted to the pairs where ``keep`` is true (same layout as ``edge_sample_table``)."""
    counts = np.diff(offsets)[keep]
    rows = np.repeat(keep, np.diff(offsets))
    new_offsets = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=new_offsets[1:])
    return samples[rows], new_offsets
