"""The path store: one arena of path records, the pair table, the edges and the heap scratch, all numpy arrays.

A path is a row index into the arena, never a Python object. Each record is one 64-byte cache line holding the
columns below (int32) plus the int64 weight and tie-break, reached through an int64 view of the same buffer. The
fields are the struct-of-arrays set of the design notes, packed per path: a path is created, linked and compared by
touching all its fields at once, and packing measured 3-4x faster than one array per field on random slots (the
free list hands out scattered slots), see docs/apsp.md.

All arrays live in one ``Store`` NamedTuple so a numba kernel takes a single argument. Growing an array replaces it,
so growth returns a new tuple.

The arena and the heap are reserved generously with ``np.zeros``, whose pages the OS commits only when first
touched: resident memory follows the slots actually used, and the arena rarely has to be copied to grow (a copy
would briefly hold two arenas).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# int32 columns of a path record
X = 0  # first vertex
Y = 1  # last vertex
L = 2  # path minus its last edge (-1 for a trivial path)
R = 3  # path minus its first edge (-1 for a trivial path)
LN = 4  # next / prev in L(r(p)), the circular list of paths whose r is r(p)
LP = 5
RN = 6  # next / prev in R(l(p)), the circular list of paths whose l is l(p)
RP = 7
PN = 8  # next in P_xy (singly linked); next free slot while the slot is free
LH = 9  # head of L(p) = {q : r(q) = p}
RH = 10  # head of R(p) = {q : l(q) = p}
FL = 11  # flags
N_I32 = 12
# int64 columns of the same record (int64 column c covers int32 columns 2c and 2c + 1)
W = 6  # fixed-point weight
H = 7  # tie-break sum
RECORD_BYTES = 64

# pair table columns (int32, ncap * ncap rows)
SP = 0  # the pair's shortest path, -1 when unreachable
PH = 1  # head of P_xy, the stored paths of the pair

# heap columns (int64)
HW = 0
HH = 1
HID = 2

# flag bits; 0 means the slot is free
STORED = 1
HIST = 2
DEAD = 4
MARK = 8  # scratch bit of one kernel call

# slots of the int64 state vector ``st``
TOP = 0  # first never-used arena slot
FREE = 1  # head of the free list (-1 when empty)
NFREE = 2  # slots on the free list
NPATHS = 3  # stored paths, trivial ones included
NHIST = 4  # historical paths (shortest paths and zombies), trivial ones included
NSP = 5  # pairs with a shortest path (finite distance), the diagonal included
HEAPN = 6  # entries in the heap scratch
NCAP = 7  # row stride of the pair table (vertex capacity)
CREATED = 8  # paths created since the counter was last cleared
ZHEAD = 9  # first unread entry of the zombie log
ZTAIL = 10  # entries written to the zombie log
N_STATE = 11

BYTES_PER_PATH = RECORD_BYTES
BYTES_PER_PAIR = 8


class Store(NamedTuple):
    p32: np.ndarray  # (capacity, 16) int32 path records
    p64: np.ndarray  # (capacity, 8) int64 view of the same records
    pairs: np.ndarray  # (ncap * ncap, 2) int32: SP, PH
    etail: np.ndarray
    ehead: np.ndarray
    ew: np.ndarray  # fixed-point edge weight, -1 = absent (inf)
    eh: np.ndarray  # per-edge tie-break
    epath: np.ndarray  # the edge's single-edge path, -1 when the edge is absent
    heap: np.ndarray  # (capacity, 3) int64: weight, tie-break, path
    zlog: np.ndarray  # paths that became zombies, oldest first (entries may be stale; checked when read)
    st: np.ndarray


def _records(cap: int) -> tuple[np.ndarray, np.ndarray]:
    """A 64-byte-aligned arena of ``cap`` records, so each record is exactly one cache line."""
    raw = np.zeros(cap * 8 + 8, np.int64)
    off = (-raw.ctypes.data % RECORD_BYTES) // 8
    p64 = raw[off : off + cap * 8].reshape(cap, 8)
    return p64.view(np.int32).reshape(cap, 16), p64


def allocate(path_cap: int, ncap: int, edge_cap: int, heap_cap: int, zlog_cap: int = 1024) -> Store:
    p32, p64 = _records(path_cap)
    st = np.zeros(N_STATE, np.int64)
    st[FREE] = -1
    st[NCAP] = ncap
    return Store(
        p32=p32,
        p64=p64,
        pairs=np.full((ncap * ncap, 2), -1, np.int32),
        etail=np.empty(edge_cap, np.int32),
        ehead=np.empty(edge_cap, np.int32),
        ew=np.empty(edge_cap, np.int64),
        eh=np.empty(edge_cap, np.int64),
        epath=np.empty(edge_cap, np.int32),
        heap=np.zeros((heap_cap, 3), np.int64),
        zlog=np.empty(zlog_cap, np.int32),
        st=st,
    )


def path_capacity(s: Store) -> int:
    return len(s.p32)


def path_room(s: Store) -> int:
    return int(len(s.p32) - s.st[TOP] + s.st[NFREE])


def used_path_bytes(s: Store) -> int:
    """Bytes of the arena below its high-water mark (the part that is resident)."""
    return int(s.st[TOP]) * RECORD_BYTES


def grow_paths(s: Store, need: int) -> Store:
    """Make room for ``need`` more paths; the reserve grows by half, and only its used part is copied."""
    room = path_room(s)
    if room >= need:
        return s
    cap = len(s.p32)
    new_cap = max(cap + cap // 2 + 1024, cap + need - room + 1024)
    used = int(s.st[TOP])
    p32, p64 = _records(new_cap)
    p64[:used] = s.p64[:used]
    return s._replace(p32=p32, p64=p64)


def grow_heap(s: Store, need: int) -> Store:
    n = int(s.st[HEAPN])
    cap = len(s.heap)
    if cap - n >= need:
        return s
    heap = np.zeros((max(2 * cap + 1024, n + need + 1024), 3), np.int64)
    heap[:n] = s.heap[:n]
    return s._replace(heap=heap)


def zlog_room(s: Store) -> int:
    return int(len(s.zlog) - s.st[ZTAIL])


def grow_zlog(s: Store, need: int) -> Store:
    """Grow the zombie log (the caller compacts it first, so this runs only when the zombies need the room)."""
    if zlog_room(s) >= need:
        return s
    live = int(s.st[ZTAIL])
    zlog = np.empty(max(2 * len(s.zlog), live + need + 1024), np.int32)
    zlog[:live] = s.zlog[:live]
    return s._replace(zlog=zlog)


def shrink_heap(s: Store, cap: int) -> Store:
    """Drop the heap scratch back to ``cap`` entries after a build (it peaks there)."""
    if len(s.heap) <= cap or s.st[HEAPN] > 0:
        return s
    return s._replace(heap=np.empty((cap, 3), np.int64))


def grow_edges(s: Store, new_m: int) -> Store:
    cap = len(s.etail)
    if cap >= new_m:
        return s
    new_cap = max(int(cap * 1.25) + 64, new_m)
    d = {}
    for name in ("etail", "ehead", "ew", "eh", "epath"):
        old = getattr(s, name)
        new = np.empty(new_cap, old.dtype)
        new[:cap] = old
        d[name] = new
    return s._replace(**d)


def relayout_pairs(s: Store, n: int, new_ncap: int) -> Store:
    """Copy the pair table to a larger row stride (adding vertices beyond the reserve)."""
    old_ncap = int(s.st[NCAP])
    old = s.pairs.reshape(old_ncap, old_ncap, 2)
    new = np.full((new_ncap, new_ncap, 2), -1, np.int32)
    new[:n, :n] = old[:n, :n]
    s.st[NCAP] = new_ncap
    return s._replace(pairs=new.reshape(-1, 2))


def nbytes(s: Store) -> int:
    """Resident bytes: the used part of the arena plus every other array (the int64 view shares the arena)."""
    return used_path_bytes(s) + int(sum(a.nbytes for name, a in zip(s._fields, s) if name not in ("p32", "p64")))
