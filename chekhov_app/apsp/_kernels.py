"""The hot loops of the dynamic APSP engine, compiled by numba with an on-disk cache.

Every kernel takes the ``Store`` tuple (see ``_store``) and works on record indices only. Paths are compared by
the key (W, H): fixed-point weight first, then the additive tie-break, so the order is strict and consistent under
extension. Kernels that may create paths never grow the arena: ``run_heap`` stops before a pop that could overflow
the arena or the heap and returns ``NEED_ROOM``; the caller grows the store and calls it again, the heap state
being kept in the store.

List layout: L(q) = {p : r(p) = q} and R(q) = {p : l(p) = q} are circular doubly linked lists whose historical
members form a prefix (a path moves to the front when it becomes historical, new paths join at the tail), so
L*(q) and R*(q) are walked as prefixes of L(q) and R(q) and need no links of their own.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._store import (
    CREATED,
    DEAD,
    FL,
    FREE,
    H,
    HEAPN,
    HIST,
    HH,
    HID,
    HW,
    L,
    LH,
    LN,
    LP,
    MARK,
    NCAP,
    NFREE,
    NHIST,
    NPATHS,
    NSP,
    PH,
    PN,
    R,
    RH,
    RN,
    RP,
    SP,
    STORED,
    TOP,
    W,
    X,
    Y,
    ZHEAD,
    ZTAIL,
)

DONE = 0
NEED_ROOM = 1


# ---------------------------------------------------------------- list and heap primitives
# A list is given by the column of its head (LH or RH) and of its links (LN/LP or RN/RP).


@njit(cache=True, nogil=True)
def _append(P, owner, p, head, nx, pv):
    h = P[owner, head]
    if h < 0:
        P[owner, head] = p
        P[p, nx] = p
        P[p, pv] = p
    else:
        t = P[h, pv]
        P[t, nx] = p
        P[p, pv] = t
        P[p, nx] = h
        P[h, pv] = p


@njit(cache=True, nogil=True)
def _unlink(P, owner, p, head, nx, pv):
    n = P[p, nx]
    if n == p:
        P[owner, head] = -1
    else:
        b = P[p, pv]
        P[b, nx] = n
        P[n, pv] = b
        if P[owner, head] == p:
            P[owner, head] = n


@njit(cache=True, nogil=True)
def _to_front(P, owner, p, head, nx, pv):
    h = P[owner, head]
    if h != p:
        if P[h, pv] != p:  # unless p is the tail, where turning the circle suffices
            _unlink(P, owner, p, head, nx, pv)
            _append(P, owner, p, head, nx, pv)
        P[owner, head] = p


@njit(cache=True, nogil=True)
def _less(w1, h1, w2, h2):
    return w1 < w2 or (w1 == w2 and h1 < h2)


@njit(cache=True, nogil=True)
def _heap_push(hp, st, w, h, p):
    """4-ary min-heap on (w, h): half the depth of a binary heap, and the children share cache lines."""
    i = st[HEAPN]
    st[HEAPN] = i + 1
    while i > 0:
        par = (i - 1) >> 2
        if _less(w, h, hp[par, HW], hp[par, HH]):
            hp[i, HW] = hp[par, HW]
            hp[i, HH] = hp[par, HH]
            hp[i, HID] = hp[par, HID]
            i = par
        else:
            break
    hp[i, HW] = w
    hp[i, HH] = h
    hp[i, HID] = p


@njit(cache=True, nogil=True)
def _heap_pop(hp, st):
    """Remove the minimum; returns (path, weight, tie-break)."""
    top = hp[0, HID]
    tw = hp[0, HW]
    th = hp[0, HH]
    n = st[HEAPN] - 1
    st[HEAPN] = n
    w = hp[n, HW]
    h = hp[n, HH]
    p = hp[n, HID]
    i = 0
    while True:
        c = 4 * i + 1
        if c >= n:
            break
        end = min(c + 4, n)
        for j in range(c + 1, end):
            if _less(hp[j, HW], hp[j, HH], hp[c, HW], hp[c, HH]):
                c = j
        if _less(hp[c, HW], hp[c, HH], w, h):
            hp[i, HW] = hp[c, HW]
            hp[i, HH] = hp[c, HH]
            hp[i, HID] = hp[c, HID]
            i = c
        else:
            break
    if n > 0:
        hp[i, HW] = w
        hp[i, HH] = h
        hp[i, HID] = p
    return top, tw, th


@njit(cache=True, nogil=True)
def _grow(a, n):
    b = np.empty(max(2 * len(a), n, 16), a.dtype)
    b[: len(a)] = a
    return b


# ---------------------------------------------------------------- path creation


@njit(cache=True, nogil=True)
def _new_path(P, Q, pairs, st, x, y, l, r, w, h, ncap):
    """Allocate and link a path into P_xy, L(r) and R(l); the caller guarantees room."""
    p = st[FREE]
    if p >= 0:
        st[FREE] = P[p, PN]
        st[NFREE] -= 1
    else:
        p = st[TOP]
        st[TOP] = p + 1
    P[p, X] = x
    P[p, Y] = y
    P[p, L] = l
    P[p, R] = r
    Q[p, W] = w
    Q[p, H] = h
    P[p, FL] = STORED
    P[p, LH] = -1
    P[p, RH] = -1
    pair = x * ncap + y
    P[p, PN] = pairs[pair, PH]
    pairs[pair, PH] = p
    if r >= 0:
        _append(P, r, p, LH, LN, LP)
    if l >= 0:
        _append(P, l, p, RH, RN, RP)
    st[NPATHS] += 1
    st[CREATED] += 1
    return p


@njit(cache=True, nogil=True)
def init_trivial(s, v0, v1):
    """Create the permanent historical paths <v> for vertices v0..v1-1 (room guaranteed by the caller)."""
    st = s.st
    ncap = st[NCAP]
    for v in range(v0, v1):
        p = _new_path(s.p32, s.p64, s.pairs, st, v, v, -1, -1, 0, 0, ncap)
        s.p32[p, FL] = STORED | HIST
        s.pairs[v * ncap + v, SP] = p
        st[NHIST] += 1
        st[NSP] += 1


@njit(cache=True, nogil=True)
def insert_edges(s, edges):
    """Fixup phase 1: the single-edge path of every (now finite) edge, offered to the heap."""
    P = s.p32
    Q = s.p64
    pairs = s.pairs
    st = s.st
    ncap = st[NCAP]
    for i in range(len(edges)):
        e = edges[i]
        x = s.etail[e]
        y = s.ehead[e]
        w = s.ew[e]
        h = s.eh[e]
        p = _new_path(P, Q, pairs, st, x, y, pairs[x * ncap + x, SP], pairs[y * ncap + y, SP], w, h, ncap)
        s.epath[e] = p
        q = pairs[x * ncap + y, SP]
        if q < 0 or _less(w, h, Q[q, W], Q[q, H]):
            _heap_push(s.heap, st, w, h, p)


@njit(cache=True, nogil=True)
def seed_pairs(s, affected):
    """Fixup phase 2: offer the best surviving stored path of every affected pair."""
    P = s.p32
    Q = s.p64
    for i in range(len(affected)):
        q = s.pairs[affected[i], PH]
        best = -1
        while q >= 0:
            if best < 0 or _less(Q[q, W], Q[q, H], Q[best, W], Q[best, H]):
                best = q
            q = P[q, PN]
        if best >= 0:
            _heap_push(s.heap, s.st, Q[best, W], Q[best, H], best)


@njit(cache=True, nogil=True)
def run_heap(s, max_ext):
    """Fixup phase 3: settle pairs in key order, extending every path that newly becomes historical.

    Returns NEED_ROOM (heap state kept) when fewer than ``max_ext`` arena or heap slots are left, since one pop
    creates at most in-degree + out-degree paths, or when the zombie log is full. A replaced shortest path that
    stays historical becomes a zombie and is logged.
    """
    P = s.p32
    Q = s.p64
    pairs = s.pairs
    hp = s.heap
    st = s.st
    zlog = s.zlog
    ncap = st[NCAP]
    cap = len(P)
    hcap = len(hp)
    zcap = len(zlog)
    while st[HEAPN] > 0:
        if cap - st[TOP] + st[NFREE] < max_ext or hcap - st[HEAPN] < max_ext or st[ZTAIL] >= zcap:
            return NEED_ROOM
        p, w, h = _heap_pop(hp, st)
        x = P[p, X]
        y = P[p, Y]
        pair = x * ncap + y
        q = pairs[pair, SP]
        if q >= 0:
            if not _less(w, h, Q[q, W], Q[q, H]):
                continue
            zlog[st[ZTAIL]] = q
            st[ZTAIL] += 1
        else:
            st[NSP] += 1
        pairs[pair, SP] = p
        if P[p, FL] & HIST:
            continue
        P[p, FL] = STORED | HIST
        st[NHIST] += 1
        a = P[p, L]
        b = P[p, R]
        _to_front(P, b, p, LH, LN, LP)
        _to_front(P, a, p, RH, RN, RP)
        # left extensions x'.p, one per q in L*(a) (historical, r(q) = a)
        wa = Q[a, W]
        ha = Q[a, H]
        q0 = P[a, LH]
        if q0 >= 0:
            q = q0
            while P[q, FL] & HIST:
                xq = P[q, X]
                if xq != y:
                    nw = Q[q, W] + w - wa
                    nh = Q[q, H] + h - ha
                    _heap_push(hp, st, nw, nh, _new_path(P, Q, pairs, st, xq, y, q, p, nw, nh, ncap))
                q = P[q, LN]
                if q == q0:
                    break
        # right extensions p.y', one per q in R*(b) (historical, l(q) = b)
        wb = Q[b, W]
        hb = Q[b, H]
        q0 = P[b, RH]
        if q0 >= 0:
            q = q0
            while P[q, FL] & HIST:
                yq = P[q, Y]
                if yq != x:
                    nw = w + Q[q, W] - wb
                    nh = h + Q[q, H] - hb
                    _heap_push(hp, st, nw, nh, _new_path(P, Q, pairs, st, x, yq, p, q, nw, nh, ncap))
                q = P[q, RN]
                if q == q0:
                    break
    return DONE


# ---------------------------------------------------------------- cleanup and purge


@njit(cache=True, nogil=True)
def cleanup(s, starts):
    """Delete every stored path that contains one of the start paths, all at once (the batch cleanup).

    Returns (affected pairs whose shortest path was deleted, paths deleted, zombies deleted, paths deleted per
    start: each deleted path is counted for the first start whose closure reaches it).
    """
    P = s.p32
    st = s.st
    pairs = s.pairs
    queue = np.empty(max(64, 4 * len(starts)), np.int32)
    per_start = np.zeros(len(starts), np.int64)
    qn = 0
    i = 0
    for j in range(len(starts)):
        p = starts[j]
        if P[p, FL] & DEAD:
            continue
        q_before = qn
        P[p, FL] |= DEAD
        if qn == len(queue):
            queue = _grow(queue, qn + 1)
        queue[qn] = p
        qn += 1
        while i < qn:
            p = queue[i]
            i += 1
            for side in range(2):
                head = LH if side == 0 else RH
                nx = LN if side == 0 else RN
                q0 = P[p, head]
                if q0 < 0:
                    continue
                q = q0
                while True:
                    if not P[q, FL] & DEAD:
                        P[q, FL] |= DEAD
                        if qn == len(queue):
                            queue = _grow(queue, qn + 1)
                        queue[qn] = q
                        qn += 1
                    q = P[q, nx]
                    if q == q0:
                        break
        per_start[j] = qn - q_before
    ncap = st[NCAP]
    affected = np.empty(max(16, qn // 2), np.int64)
    na = 0
    nz = 0
    for i in range(qn):
        p = queue[i]
        a = P[p, L]
        b = P[p, R]
        if not P[b, FL] & DEAD:
            _unlink(P, b, p, LH, LN, LP)
        if not P[a, FL] & DEAD:
            _unlink(P, a, p, RH, RN, RP)
        pair = P[p, X] * ncap + P[p, Y]
        q = pairs[pair, PH]
        if q == p:
            pairs[pair, PH] = P[p, PN]
        else:
            while P[q, PN] != p:
                q = P[q, PN]
                if q < 0:
                    raise AssertionError("path store corrupted: a deleted path is missing from its pair list")
            P[q, PN] = P[p, PN]
        if P[p, FL] & HIST:
            st[NHIST] -= 1
            if pairs[pair, SP] == p:
                pairs[pair, SP] = -1
                st[NSP] -= 1
                if na == len(affected):
                    affected = _grow(affected, na + 1)
                affected[na] = pair
                na += 1
            else:
                nz += 1
    free = st[FREE]
    for i in range(qn):
        p = queue[i]
        P[p, FL] = 0
        P[p, PN] = free
        free = p
    st[FREE] = free
    st[NFREE] += qn
    st[NPATHS] -= qn
    return affected[:na], qn, nz, per_start


@njit(cache=True, nogil=True)
def find_zombies(s):
    """Historical paths that are no longer the shortest path of their pair (a full scan of the arena)."""
    P = s.p32
    ncap = s.st[NCAP]
    out = np.empty(1024, np.int32)
    k = 0
    for p in range(s.st[TOP]):
        if P[p, FL] & HIST and s.pairs[P[p, X] * ncap + P[p, Y], SP] != p:
            if k == len(out):
                out = _grow(out, k + 1)
            out[k] = p
            k += 1
    return out[:k]


@njit(cache=True, nogil=True)
def oldest_zombies(s, k):
    """Up to k current zombies from the head of the zombie log, consuming it (stale entries are skipped)."""
    P = s.p32
    st = s.st
    ncap = st[NCAP]
    out = np.empty(max(k, 1), np.int32)
    j = 0
    i = st[ZHEAD]
    tail = st[ZTAIL]
    while i < tail and j < k:
        p = s.zlog[i]
        i += 1
        if P[p, FL] & HIST and not P[p, FL] & MARK and s.pairs[P[p, X] * ncap + P[p, Y], SP] != p:
            P[p, FL] |= MARK
            out[j] = p
            j += 1
    for t in range(j):
        P[out[t], FL] &= ~MARK
    st[ZHEAD] = i
    return out[:j]


@njit(cache=True, nogil=True)
def compact_zlog(s):
    """Keep only the log entries that are still zombies (once each), in order, at the front of the log."""
    P = s.p32
    st = s.st
    ncap = st[NCAP]
    j = 0
    for i in range(st[ZHEAD], st[ZTAIL]):
        p = s.zlog[i]
        if P[p, FL] & HIST and not P[p, FL] & MARK and s.pairs[P[p, X] * ncap + P[p, Y], SP] != p:
            P[p, FL] |= MARK
            s.zlog[j] = p
            j += 1
    for i in range(j):
        P[s.zlog[i], FL] &= ~MARK
    st[ZHEAD] = 0
    st[ZTAIL] = j


@njit(cache=True, nogil=True)
def extensions_of(s, paths):
    """Every stored path whose l or r is one of ``paths`` (the starts of a purge)."""
    P = s.p32
    out = np.empty(1024, np.int32)
    k = 0
    for i in range(len(paths)):
        p = paths[i]
        for side in range(2):
            q0 = P[p, LH] if side == 0 else P[p, RH]
            if q0 < 0:
                continue
            q = q0
            while True:
                if k == len(out):
                    out = _grow(out, k + 1)
                out[k] = q
                k += 1
                q = P[q, LN] if side == 0 else P[q, RN]
                if q == q0:
                    break
    return out[:k]


@njit(cache=True, nogil=True)
def demote(s, paths):
    """Clear the historical flag of the still-stored ``paths`` (zombies), moving them behind the historical prefix.

    Returns how many were demoted (the others were deleted as extensions of other zombies).
    """
    P = s.p32
    k = 0
    for i in range(len(paths)):
        p = paths[i]
        if not P[p, FL] & HIST:
            continue
        P[p, FL] = STORED
        s.st[NHIST] -= 1
        a = P[p, L]
        b = P[p, R]
        _unlink(P, b, p, LH, LN, LP)
        _append(P, b, p, LH, LN, LP)
        _unlink(P, a, p, RH, RN, RP)
        _append(P, a, p, RH, RN, RP)
        k += 1
    return k


@njit(cache=True, nogil=True)
def reset(s):
    """Empty the store in place (a rebuild reuses the arena instead of allocating a second one)."""
    st = s.st
    top = st[TOP]
    st[TOP] = 0
    st[FREE] = -1
    st[NFREE] = 0
    st[NPATHS] = 0
    st[NHIST] = 0
    st[NSP] = 0
    st[HEAPN] = 0
    st[ZHEAD] = 0
    st[ZTAIL] = 0
    s.pairs[:] = -1
    s.epath[:] = -1
    s.p32[:top, FL] = 0  # the arena above the high-water mark is untouched (and not resident)


# ---------------------------------------------------------------- queries


@njit(cache=True, nogil=True)
def path_vertices(s, pair):
    """Vertices of the shortest path of ``pair``, following r pointers (the r of a shortest path is one too)."""
    P = s.p32
    p = s.pairs[pair, SP]
    if p < 0:
        return np.empty(0, np.int64)
    k = 1
    q = p
    while P[q, L] >= 0:
        q = P[q, R]
        k += 1
    out = np.empty(k, np.int64)
    q = p
    for i in range(k - 1):
        out[i] = P[q, X]
        q = P[q, R]
    out[k - 1] = P[q, X]
    return out


@njit(cache=True, nogil=True)
def distances_fixed(s, n):
    """(n, n) fixed-point distances, -1 where unreachable."""
    ncap = s.st[NCAP]
    out = np.empty((n, n), np.int64)
    for x in range(n):
        for y in range(n):
            p = s.pairs[x * ncap + y, SP]
            out[x, y] = s.p64[p, W] if p >= 0 else -1
    return out
