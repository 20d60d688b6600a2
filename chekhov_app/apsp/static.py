"""Static build of the path store: the uniform-paths computation (a Dijkstra over pairs).

Starting from the trivial paths and the single-edge paths, pairs are settled in key order and every newly settled
shortest path is extended by the shortest paths settled so far. That is exactly the fixup of the dynamic engine run
on an empty store, so the build and the updates share one kernel and produce the same state: every locally
shortest path stored, every shortest path historical, no zombies.
"""

from __future__ import annotations

import numpy as np

from . import _kernels as K
from ._store import NPATHS, Store, grow_heap, grow_paths, grow_zlog, zlog_room


def settle(s: Store, max_ext: int) -> Store:
    """Run fixup phase 3 to completion, growing the arena and heap whenever the kernel asks for room."""
    while K.run_heap(s, max_ext) == K.NEED_ROOM:
        s = grow_paths(s, max_ext)
        s = grow_heap(s, max_ext)
        if zlog_room(s) == 0:
            K.compact_zlog(s)
            s = grow_zlog(s, max(1024, len(s.zlog) // 4))
    return s


def build(s: Store, n: int, finite_edges: np.ndarray, max_ext: int) -> Store:
    """Reset ``s`` in place and fill it from the edges listed in ``finite_edges`` (weights already in ``s.ew``)."""
    K.reset(s)
    s = grow_paths(s, n + len(finite_edges))
    s = grow_heap(s, len(finite_edges))
    K.init_trivial(s, 0, n)
    K.insert_edges(s, finite_edges)
    s = settle(s, max_ext)
    assert s.st[NPATHS] >= n
    return s
