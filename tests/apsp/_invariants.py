"""Independent check of the path-store invariants (design notes §9), read straight from the arrays.

Meant for small graphs: plain Python over every stored path. Raises AssertionError naming the broken invariant.
"""

from __future__ import annotations

from chekhov_app.apsp import _store as S
from chekhov_app.apsp.dynamic import DynamicAPSP


def _walk(head: int, nxt: list[int], limit: int) -> list[int]:
    out: list[int] = []
    if head < 0:
        return out
    q = head
    while True:
        out.append(q)
        q = nxt[q]
        if q == head:
            return out
        assert len(out) <= limit, "a circular list does not close"


def check_invariants(g: DynamicAPSP) -> None:
    s = g._s
    n, m = g.n, g.m
    ncap = int(s.st[S.NCAP])
    top = int(s.st[S.TOP])
    cols = s.p32[:top].T.tolist()
    px, py, pl, pr = cols[S.X], cols[S.Y], cols[S.L], cols[S.R]
    ln, lp, rn, rp, pn, lh, rh, fl = (cols[c] for c in (S.LN, S.LP, S.RN, S.RP, S.PN, S.LH, S.RH, S.FL))
    pw = s.p64[:top, S.W].tolist()
    ph = s.p64[:top, S.H].tolist()
    sp = s.pairs[:, S.SP].tolist()
    phead = s.pairs[:, S.PH].tolist()
    ew = s.ew[:m].tolist()
    eh = s.eh[:m].tolist()
    epath = s.epath[:m].tolist()
    edge_of = {(int(a), int(b)): e for e, (a, b) in enumerate(zip(s.etail[:m].tolist(), s.ehead[:m].tolist()))}

    stored = [p for p in range(top) if fl[p] & S.STORED]
    stored_set = set(stored)
    hist = {p for p in stored if fl[p] & S.HIST}
    assert all(fl[p] in (S.STORED, S.STORED | S.HIST) for p in stored), "a stray DEAD/MARK flag"
    assert int(s.st[S.NPATHS]) == len(stored), "NPATHS counter"
    assert int(s.st[S.NHIST]) == len(hist), "NHIST counter"
    assert int(s.st[S.HEAPN]) == 0, "heap not drained"
    free = []
    q = int(s.st[S.FREE])
    while q >= 0:
        free.append(q)
        q = pn[q]
        assert len(free) <= top, "free list does not end"
    assert len(free) == int(s.st[S.NFREE]) and not set(free) & stored_set, "free list"
    assert len(free) + len(stored) == top, "a slot is neither stored nor free"

    # 5, 6, keys: expand every stored path through its r pointers
    verts: dict[int, tuple[int, ...]] = {}
    for p in stored:
        if pl[p] < 0:
            assert pr[p] < 0 and px[p] == py[p] and pw[p] == 0 and ph[p] == 0, f"trivial path {p}"
            assert sp[px[p] * ncap + px[p]] == p, "a trivial path is the SP of (v, v)"
            verts[p] = (px[p],)
            continue
        seq = [px[p]]
        q = p
        while pl[q] >= 0:
            q = pr[q]
            assert q in stored_set, f"path {p}: its r-chain reaches a free slot"
            seq.append(px[q])
        assert seq[-1] == py[p], f"path {p}: r-chain ends at {seq[-1]}, not {py[p]}"
        assert len(set(seq)) == len(seq), f"path {p} repeats a vertex: {seq}"  # 6
        wsum = hsum = 0
        for a, b in zip(seq, seq[1:]):
            e = edge_of.get((a, b))
            assert e is not None and ew[e] >= 0, f"path {p} uses the absent edge {a}->{b}"  # 5
            wsum += ew[e]
            hsum += eh[e]
        assert (wsum, hsum) == (pw[p], ph[p]), f"path {p}: stored key differs from the sum over its edges"
        verts[p] = tuple(seq)
    assert len(set(verts.values())) == len(verts), "a vertex sequence is stored twice"
    for p in stored:
        if pl[p] >= 0:
            assert verts[pl[p]] == verts[p][:-1] and verts[pr[p]] == verts[p][1:], f"path {p}: l/r are not subpaths"
            assert pl[p] in hist and pr[p] in hist, f"path {p}: l or r not historical"  # 2

    # 1, 3: SP = argmin of P_xy, P_xy lists exactly the pair's stored paths, subpaths of SPs are SPs
    by_pair: dict[int, set[int]] = {}
    for p in stored:
        by_pair.setdefault(px[p] * ncap + py[p], set()).add(p)
    nsp = 0
    for x in range(n):
        for y in range(n):
            pair = x * ncap + y
            members = []
            q = phead[pair]
            while q >= 0:
                members.append(q)
                q = pn[q]
                assert len(members) <= top, "P list does not end"
            assert len(set(members)) == len(members) and set(members) == by_pair.get(pair, set()), f"P list {x},{y}"
            best = sp[pair]
            if not members:
                assert best < 0, f"pair {x},{y}: SP without stored paths"
                continue
            assert best == min(members, key=lambda p: (pw[p], ph[p])), f"pair {x},{y}: SP is not argmin P_xy"
            assert best in hist, f"pair {x},{y}: SP not historical"
            nsp += 1
            if pl[best] >= 0:
                for sub in (pl[best], pr[best]):
                    assert sp[px[sub] * ncap + py[sub]] == sub, f"pair {x},{y}: a subpath of the SP is not an SP"
    assert int(s.st[S.NSP]) == nsp, "NSP counter"

    # 4: L / R lists are the inverse of the r / l pointers, historical members first (so L*, R* are prefixes)
    by_r: dict[int, set[int]] = {}
    by_l: dict[int, set[int]] = {}
    for p in stored:
        if pl[p] >= 0:
            by_r.setdefault(pr[p], set()).add(p)
            by_l.setdefault(pl[p], set()).add(p)
    for p in stored:
        for head, nxt, prv, inverse in ((lh, ln, lp, by_r), (rh, rn, rp, by_l)):
            members = _walk(head[p], nxt, top)
            assert len(set(members)) == len(members), "a list repeats a path"
            assert set(members) == inverse.get(p, set()), f"list of {p} is not the inverse of its pointers"
            assert all(prv[nxt[q]] == q for q in members), "prev/next mismatch"
            flags = [q in hist for q in members]
            assert flags == sorted(flags, reverse=True), f"list of {p}: historical members are not a prefix"

    # edge paths, and completeness: every path whose l and r are historical is stored
    for e in range(m):
        if ew[e] >= 0:
            assert epath[e] in stored_set and verts[epath[e]] == edge_of_key(s, e), f"edge path of {e}"
        else:
            assert epath[e] < 0, f"absent edge {e} has an edge path"
    lr = {(pl[p], pr[p]) for p in stored if pl[p] >= 0}
    hist_by_r: dict[int, list[int]] = {}
    for q in hist:
        if pl[q] >= 0:
            hist_by_r.setdefault(pr[q], []).append(q)
    for p in hist:
        if pl[p] >= 0:
            for q in hist_by_r.get(pl[p], ()):
                if px[q] != py[p]:
                    assert (q, p) in lr, f"locally historical path {verts[q][0]}+{verts[p]} missing"
    for e in range(m):  # single-edge paths have trivial (historical) l and r
        if ew[e] >= 0:
            assert epath[e] >= 0, f"edge {e} is finite but has no edge path"


def edge_of_key(s: S.Store, e: int) -> tuple[int, int]:
    return (int(s.etail[e]), int(s.ehead[e]))
