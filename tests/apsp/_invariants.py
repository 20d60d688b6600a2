"""Independent check of the invariants of the path store (notes §9), read straight from the arrays.

Written for small graphs: plain Python loops over every stored path.
"""

from __future__ import annotations

import numpy as np

from chekhov_app.apsp import _store as S
from chekhov_app.apsp.dynamic import DynamicAPSP


def _walk(head: int, nxt: np.ndarray) -> list[int]:
    out = []
    if head < 0:
        return out
    q = head
    while True:
        out.append(int(q))
        q = int(nxt[q])
        if q == head:
            return out
        assert len(out) <= len(nxt), "list does not close"


def check_invariants(g: DynamicAPSP) -> None:
    """Raise AssertionError naming the first invariant that fails."""
    s = g._s
    P = s.p32
    Q = s.p64
    flags_all = P[:, S.FL]
    px, py, pl, pr = P[:, S.X], P[:, S.Y], P[:, S.L], P[:, S.R]
    pw, ph = Q[:, S.W], Q[:, S.H]
    sp_all, phead = s.pairs[:, S.SP], s.pairs[:, S.PH]
    pnext = P[:, S.PN]
    n = g.n
    ncap = int(s.st[S.NCAP])
    top = int(s.st[S.TOP])
    flags = flags_all[:top]
    stored = [p for p in range(top) if flags[p] & S.STORED]
    stored_set = set(stored)
    hist = {p for p in stored if flags[p] & S.HIST}
    assert all(flags[p] in (S.STORED, S.STORED | S.HIST) for p in stored), "stray DEAD flag"
    assert int(s.st[S.NPATHS]) == len(stored), "NPATHS counter"
    assert int(s.st[S.NHIST]) == len(hist), "NHIST counter"
    assert int(s.st[S.HEAPN]) == 0, "heap not drained"
    free = []
    q = int(s.st[S.FREE])
    while q >= 0:
        free.append(q)
        q = int(pnext[q])
    assert len(free) == int(s.st[S.NFREE]) and len(set(free)) == len(free), "free list"
    assert not set(free) & stored_set and len(free) + len(stored) == top, "free list vs stored"

    ew = s.ew[: g.m]
    pair_edge = {}
    for e in range(g.m):
        pair_edge[(int(s.etail[e]), int(s.ehead[e]))] = e

    # 5, 6 and weights: expand each stored path through r pointers; trivial paths are <v>
    verts: dict[int, tuple[int, ...]] = {}
    for p in stored:
        x, y = int(px[p]), int(py[p])
        if pl[p] < 0:
            assert pr[p] < 0 and x == y and pw[p] == 0 and ph[p] == 0, "trivial path"
            assert sp_all[x * ncap + x] == p, "trivial path is the SP of (v, v)"
            verts[p] = (x,)
            continue
        seq = [x]
        q = p
        while pl[q] >= 0:
            q = int(pr[q])
            assert q in stored_set, f"path {p}: r-chain reaches a free slot"
            seq.append(int(px[q]))
        assert seq[-1] == y, f"path {p}: r-chain ends at {seq[-1]}, not {y}"
        assert len(set(seq)) == len(seq), f"path {p} repeats a vertex: {seq}"  # 6
        W = H = 0
        for a, b in zip(seq, seq[1:]):
            e = pair_edge.get((a, b))
            assert e is not None and ew[e] >= 0, f"path {p} uses an absent edge {a}->{b}"  # 5
            W += int(ew[e])
            H += int(s.eh[e])
        assert (W, H) == (int(pw[p]), int(ph[p])), f"path {p}: stored key differs from its edges"
        verts[p] = tuple(seq)
    for p in stored:
        if pl[p] >= 0:
            lq, rq = int(pl[p]), int(pr[p])
            assert verts[lq] == verts[p][:-1] and verts[rq] == verts[p][1:], f"path {p}: l/r are not its subpaths"
            assert lq in hist and rq in hist, f"path {p}: l or r not historical"  # 2
    # one stored path per vertex sequence
    assert len(set(verts.values())) == len(verts), "a vertex sequence is stored twice"

    # 1: SP = argmin P_xy; P lists exactly the stored paths of the pair
    by_pair: dict[int, set[int]] = {}
    for p in stored:
        by_pair.setdefault(int(px[p]) * ncap + int(py[p]), set()).add(p)
    nsp = 0
    for x in range(n):
        for y in range(n):
            pair = x * ncap + y
            members = []
            q = int(phead[pair])
            while q >= 0:
                members.append(q)
                q = int(pnext[q])
            assert len(members) == len(set(members)) and set(members) == by_pair.get(pair, set()), f"P list {x},{y}"
            sp = int(sp_all[pair])
            if not members:
                assert sp < 0, f"pair {x},{y}: SP without stored paths"
                continue
            best = min(members, key=lambda p: (int(pw[p]), int(ph[p])))
            assert sp == best, f"pair {x},{y}: SP {sp} is not argmin P_xy {best}"
            assert sp in hist, f"pair {x},{y}: SP not historical"
            nsp += 1
            if pl[sp] >= 0:  # 3
                for sub in (int(pl[sp]), int(pr[sp])):
                    assert sp_all[int(px[sub]) * ncap + int(py[sub])] == sub, f"pair {x},{y}: subpath not SP"
    assert int(s.st[S.NSP]) == nsp, "NSP counter"

    # 4: L / R lists are the inverse of the r / l pointers, historical members first
    for p in stored:
        for head, nxt, prv, ptr in ((P[:, S.LH], P[:, S.LN], P[:, S.LP], pr), (P[:, S.RH], P[:, S.RN], P[:, S.RP], pl)):
            members = _walk(int(head[p]), nxt)
            assert len(set(members)) == len(members), "list repeats"
            assert set(members) == {q for q in stored if ptr[q] == p}, f"list of {p} is not the inverse pointer"
            for q in members:
                assert prv[nxt[q]] == q, "prev/next mismatch"
            hflags = [q in hist for q in members]
            assert hflags == sorted(hflags, reverse=True), f"list of {p}: historical members not a prefix"

    # completeness: every path whose l and r are historical is stored (locally historical paths)
    lr = {(int(pl[p]), int(pr[p])) for p in stored if pl[p] >= 0}
    for e in range(g.m):
        if ew[e] >= 0:
            ep = int(s.epath[e])
            assert ep in stored_set and verts[ep] == (int(s.etail[e]), int(s.ehead[e])), f"edge path of {e}"
        else:
            assert s.epath[e] < 0, f"absent edge {e} has an edge path"
    for p in hist:
        if pl[p] < 0:
            continue
        for q in hist:
            if pl[q] >= 0 and pr[q] == pl[p] and int(px[q]) != int(py[p]):
                assert (q, p) in lr, f"LHP {verts[q][0]}+{verts[p]} missing"
