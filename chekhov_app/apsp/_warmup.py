"""Run every kernel once on a tiny graph so numba loads its cached machine code before real work arrives."""

from __future__ import annotations

import time

import numpy as np

from . import _kernels as K
from .dynamic import DynamicAPSP


def warm_up() -> float:
    """Exercise build, update (block, restore, change, rebuild), purge, vertex add/remove and queries; returns s."""
    t0 = time.perf_counter()
    tails = np.array([0, 1, 2, 3, 0, 2, 1, 3])
    heads = np.array([1, 2, 3, 0, 2, 0, 3, 1])
    g = DynamicAPSP(4, tails, heads, np.array([1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 0.0, 3.0]), zombie_limit=0.0)
    g.update([0, 4], [np.inf, 0.5])
    g.update([0], [1.0])
    g.update(np.arange(8), np.full(8, 2.0))
    v = g.add_vertex([(0, 1.0)], [(2, 1.0)])
    g.path(v, 3)
    g.path_edges(v, 3)
    g.next_hop(v, 3)
    g.distance(v, 3)
    g.distances()
    g.remove_vertex(v)
    K.compact_zlog(g._s)  # otherwise reached only when the zombie log fills up
    g.purge_zombies()
    return time.perf_counter() - t0
