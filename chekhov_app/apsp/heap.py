"""A binary min-heap on two parallel arrays (keys, values), for the compiled Dijkstra loops of the dense table's row
repair (``apsp.rows``) and the planner's searches (``planner.search``): one copy of the sift code for both."""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True, nogil=True)
def push(keys, values, size, key, value):
    """Insert (key, value) into a heap of ``size`` entries (the caller then counts size + 1)."""
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= key:
            break
        keys[i] = keys[parent]
        values[i] = values[parent]
        i = parent
    keys[i] = key
    values[i] = value


@nb.njit(cache=True, nogil=True)
def sift_down(keys, values, size):
    """Remove the root of a heap that now has ``size`` entries: entry ``size`` (the old last one) moves down from it."""
    last_k, last_v = keys[size], values[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and keys[c + 1] < keys[c]:
            c += 1
        if keys[c] >= last_k:
            break
        keys[i] = keys[c]
        values[i] = values[c]
        i = c
    keys[i] = last_k
    values[i] = last_v


@nb.njit(cache=True, nogil=True)
def pop(keys, values, size):
    """Remove and return the root (key, value) of a heap of ``size`` entries (the caller then counts size - 1)."""
    k0, v0 = keys[0], values[0]
    sift_down(keys, values, size - 1)
    return k0, v0
