"""Swept-volume index: which edge pairs does one box block, decided exactly and almost always without coal.

Leven & Hutchinson's occupation lists with an exact geometric test behind them. Every robot collision geom is
covered by a bounding capsule (exact for capsule geoms), stored per check configuration in world coordinates
(float32; a box geom also keeps its second axis). Each pair's check configurations are cut into chunks of
``CONFIGS_PER_CHUNK``, each with one capsule per geom that contains the geom's capsules over the chunk, and chunks
into segments of up to 32. A voxel (``VOXEL_M``) lists a segment when a capsule of one of its chunks, inflated
by the margin, overlaps the voxel's cube, with: which chunks (bits), which geoms (bits), which of the voxel's
``SUB``^3 sub-cells, and the least distance from the voxel centre to an exact capsule (mm).

A query (``SweptIndex.query``) scans the voxels touching the box. An entry whose exact capsule is provably
within the margin (centre-to-capsule distance + the centre's signed distance to the box) blocks its pair on
the spot; the others mark their chunks and geoms when one of their sub-cells touches the box. Each marked
chunk then tests its marked geoms: chunk capsule (separating axes), then each configuration with the exact
segment-box distance -- farther than radius + margin is free (the capsule contains the geom), closer is a hit
for a capsule geom, and the pair's remaining work is skipped. Box and cylinder geoms get an exact test of their
own (box-box distance from edge-box distances; cylinder by certified alternating projections). Decisions within
``BAND_M`` of the margin, and any shape without an exact test, are left UNDECIDED for the caller to confirm
with coal. Geoms on the fixed base are decided once per query. The result equals a brute-force coal check of
every configuration (tests/roadmap/test_index.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numba as nb
import numpy as np

# the pure geometry (states, geom kinds, GeomTable, segment/box/cylinder kernels) lives in the collision package
from ..collision.geometry import (BOX, CAPSULE, CYLINDER, FREE, HIT, UNDECIDED, GeomTable, _axis_d2,  # noqa: F401
                                  _box_tuple, _capsule_near, _capsule_state, _geom_state, _inexact_state, _rotation,
                                  _separated, _seg_dist2, _to_box, box_tuple, seg_box_dist2)

VOXEL_M = 0.10
CONFIGS_PER_CHUNK = 4
SUB = 3
"""Each voxel is split into SUB^3 sub-cells; an index entry records which ones its capsules may reach (<= 32)."""
SUB3 = SUB ** 3
BAND_M = 1e-6
"""Half-width [m] of the undecided band around radius + margin; covers float32 storage and coal's tolerance."""

def geom_capsules(robot, Q: np.ndarray) -> np.ndarray:
    """(S, G, 9) world [a xyz, b xyz, axis2 xyz] of the robot's G bounding capsules per configuration.

    The geom frames come from the collision kernel's compiled forward kinematics (``CollisionKernel.geom_frames``,
    equal to pinocchio's to rounding, ~1 us a configuration where pinocchio's per-configuration calls cost ~40 us;
    the index stores float32 and keeps a 1 um band)."""
    from ..collision.kernel import CollisionKernel

    table = GeomTable.of(robot)
    Q = np.asarray(Q, float).reshape(-1, robot.model.nq)
    F = CollisionKernel(robot, margin_m=0.0, self_margin_m=0.0).geom_frames(Q)
    R, t = F[:, :, 3:12].reshape(len(Q), -1, 3, 3), F[:, :, 0:3]
    out = np.empty((len(Q), len(table.names), 9))
    out[:, :, 0:3] = np.einsum("sgij,gj->sgi", R, table.local_a) + t
    out[:, :, 3:6] = np.einsum("sgij,gj->sgi", R, table.local_b) + t
    out[:, :, 6:9] = np.einsum("sgij,gj->sgi", R, table.local_axis2)
    return out


#: Below this many check configurations the index is voxelized on the calling thread (threads cost more).
_PAR_MIN = 4096


def _workers() -> int:
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# ------------------------------------------------------------------------------------------ query

_OCT_SHIFT = 28
_DIST_SHIFT = _OCT_SHIFT + SUB3
_SEG_FIELD = (1 << _OCT_SHIFT) - 1
assert _DIST_SHIFT + 8 <= 63


def _pack_entries(offsets, segs, dist, octs, bits, masks) -> tuple[np.ndarray, np.ndarray]:
    """Index entries as the scan reads them: one int64 key (segment | sub-cells << 28 | distance << 55) and the
    (chunk bits, geom mask) pair beside it; within each voxel sorted by distance.

    One stream of 8-byte keys instead of five arrays, and the entries that block their pair outright form a
    prefix of each voxel's run (a predictable loop). Derived at load; the stored arrays stay as they are.
    """
    if len(segs) and int(segs.max()) > _SEG_FIELD:
        raise ValueError(f"voxel_segs: segment id {int(segs.max())} does not fit the packed entry key")
    key = (segs.astype(np.int64) | (octs.astype(np.int64) << _OCT_SHIFT)
           | (dist.astype(np.int64) << _DIST_SHIFT))
    voxel = np.repeat(np.arange(len(offsets) - 1, dtype=np.int64), np.diff(offsets))
    order = np.argsort((voxel << 8) | dist.astype(np.int64), kind="stable")
    bm = np.empty((len(segs), 2), np.uint32)
    bm[:, 0] = bits[order]
    bm[:, 1] = masks[order]
    return key[order], bm



@nb.njit(cache=True)
def _capsule_far(ax, ay, az, bx, by, bz, B, far):
    """True when segment [a, b] (world) is provably farther than ``far`` from box B, by two cheap lower bounds on
    the distance: the box-frame bounding box of the segment against the box (per-axis gaps, summed in squares),
    then the separating axes. Short segments -- a geom over one chunk or near the base -- get a bound close to
    the exact distance at a fraction of the cost of ``seg_box_dist2``."""
    a0, a1, a2 = _to_box(np.float64(ax), np.float64(ay), np.float64(az), B)
    b0, b1, b2 = _to_box(np.float64(bx), np.float64(by), np.float64(bz), B)
    h0, h1, h2 = B[12], B[13], B[14]
    g0 = max(0.0, min(a0, b0) - h0, -h0 - max(a0, b0))
    g1 = max(0.0, min(a1, b1) - h1, -h1 - max(a1, b1))
    g2 = max(0.0, min(a2, b2) - h2, -h2 - max(a2, b2))
    if g0 * g0 + g1 * g1 + g2 * g2 > far * far:
        return True
    return _separated(a0, a1, a2, b0, b1, b2, h0, h1, h2, far)


@nb.njit(cache=True)
def _query(B, margin, band, origin, voxel, dims, voxel_offsets, ent_key, ent_bm, chunk_offsets, chunk_caps, seg_chunks,
           seg_pair, pair_segs, caps, axis2, gp, exact_bits, tight):
    """(blocked pair ids ascending, undecided configuration ids ascending) for the moving geoms.

    Scan: every voxel whose cube touches the box visits its entries. An entry whose exact capsule provably comes
    within the margin (centre-to-capsule distance plus the centre's signed distance to the box) blocks its pair
    outright; any other entry with a sub-cell touching the box ORs its chunk bits and geom mask into its
    segment. Then per marked segment of a pair not yet blocked -- capsule geoms over all segments first (cheap,
    and they decide most pairs), then boxes and cylinders -- each masked geom's marked chunks: chunk capsule
    first, then configuration by configuration, until the first hit.

    ``tight``: a chunk capsule is culled by ``_capsule_far`` (its box-frame bounding box, then the separating
    axes) rather than by the separating axes alone. Near the base a geom barely moves over a whole edge, and its
    sub-cell marks (conservative by up to a sub-cell) send the chunks of hundreds of pairs to configuration
    tests that find them free. A cull removes only configurations farther than radius + margin + band, FREE
    either way: the result is the same (tests/roadmap/test_index.py compares both on random boxes).
    """
    n_seg = seg_pair.shape[0]
    n_pairs = pair_segs.shape[0] - 1
    G = caps.shape[0]
    c0, c1, c2 = B[0], B[1], B[2]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = B[3], B[4], B[5], B[6], B[7], B[8], B[9], B[10], B[11]
    h0, h1, h2 = B[12], B[13], B[14]
    ex0 = abs(r00) * h0 + abs(r01) * h1 + abs(r02) * h2
    ex1 = abs(r10) * h0 + abs(r11) * h1 + abs(r12) * h2
    ex2 = abs(r20) * h0 + abs(r21) * h1 + abs(r22) * h2
    i0 = max(0, int(np.floor((c0 - ex0 - origin[0]) / voxel)))
    j0 = max(0, int(np.floor((c1 - ex1 - origin[1]) / voxel)))
    k0 = max(0, int(np.floor((c2 - ex2 - origin[2]) / voxel)))
    i1 = min(dims[0] - 1, int(np.floor((c0 + ex0 - origin[0]) / voxel)))
    j1 = min(dims[1] - 1, int(np.floor((c1 + ex1 - origin[1]) / voxel)))
    k1 = min(dims[2] - 1, int(np.floor((c2 + ex2 - origin[2]) / voxel)))
    sbits = np.zeros(n_seg, np.uint32)
    smask = np.zeros(n_seg, np.uint32)
    touched = np.empty(n_seg + 1, np.int64)  # segments in the order they were first marked (+1: see the scan)
    n_touched = 0
    blocked = np.zeros(n_pairs, np.uint8)
    hv = 0.5 * voxel
    # half extent of a voxel cube along each box axis; a cube touches the box only if it does on every box axis
    e0 = hv * (abs(r00) + abs(r10) + abs(r20)) * (1.0 + 1e-9) + 1e-12
    e1 = hv * (abs(r01) + abs(r11) + abs(r21)) * (1.0 + 1e-9) + 1e-12
    e2 = hv * (abs(r02) + abs(r12) + abs(r22)) * (1.0 + 1e-9) + 1e-12
    # sub-cells: centres one sub-cell apart along each world axis, expressed in the box frame; their half
    # extents along the box axes are the voxel's divided by SUB
    sub = voxel / SUB
    half_sub = 0.5 * (SUB - 1)
    sx0, sx1, sx2 = sub * r00, sub * r01, sub * r02
    sy0, sy1, sy2 = sub * r10, sub * r11, sub * r12
    sz0, sz1, sz2 = sub * r20, sub * r21, sub * r22
    f0, f1, f2 = e0 / SUB + 1e-12, e1 / SUB + 1e-12, e2 / SUB + 1e-12
    all_cells = np.uint32((1 << SUB3) - 1)
    for i in range(i0, i1 + 1):
        x = origin[0] + (i + 0.5) * voxel - c0
        for j in range(j0, j1 + 1):
            y = origin[1] + (j + 0.5) * voxel - c1
            base = (i * dims[1] + j) * dims[2]
            for k in range(k0, k1 + 1):
                v = base + k
                a, b = voxel_offsets[v], voxel_offsets[v + 1]
                if a == b:
                    continue
                z = origin[2] + (k + 0.5) * voxel - c2
                l0 = abs(r00 * x + r10 * y + r20 * z)
                l1 = abs(r01 * x + r11 * y + r21 * z)
                l2 = abs(r02 * x + r12 * y + r22 * z)
                if l0 > h0 + e0 or l1 > h1 + e1 or l2 > h2 + e2:
                    continue  # separated along a box axis: the cube does not touch the box
                # signed distance of the centre to the box; an exact capsule within (margin - sigma) of the
                # centre comes within the margin of the box: the pair is blocked without a test
                if l0 <= h0 and l1 <= h1 and l2 <= h2:
                    sigma = -min(h0 - l0, h1 - l1, h2 - l2)
                else:
                    sigma = np.sqrt(_axis_d2(l0, h0) + _axis_d2(l1, h1) + _axis_d2(l2, h2))
                thr_mm = (margin - band - 2e-6 - sigma) * 1000.0
                # sub-cells whose cube touches the box (their centres in box coordinates step from the voxel's)
                touch = np.uint32(0)
                if l0 + e0 <= h0 and l1 + e1 <= h1 and l2 + e2 <= h2:
                    touch = all_cells  # the whole voxel is inside
                else:
                    m0 = r00 * x + r10 * y + r20 * z
                    m1 = r01 * x + r11 * y + r21 * z
                    m2 = r02 * x + r12 * y + r22 * z
                    o = 0
                    for si in range(SUB):
                        for sj in range(SUB):
                            for sk in range(SUB):
                                u0 = m0 + (si - half_sub) * sx0 + (sj - half_sub) * sy0 + (sk - half_sub) * sz0
                                u1 = m1 + (si - half_sub) * sx1 + (sj - half_sub) * sy1 + (sk - half_sub) * sz1
                                u2 = m2 + (si - half_sub) * sx2 + (sj - half_sub) * sy2 + (sk - half_sub) * sz2
                                if abs(u0) <= h0 + f0 and abs(u1) <= h1 + f1 and abs(u2) <= h2 + f2:
                                    touch |= np.uint32(1) << np.uint32(o)
                                o += 1
                thr = int(min(256.0, np.ceil(thr_mm))) if thr_mm > 0.0 else 0  # dist < thr_mm <=> dist < thr
                # a voxel's entries are sorted by distance (_pack_entries): those blocking outright come first
                e = a
                while e < b:
                    key = ent_key[e]
                    if (key >> _DIST_SHIFT) >= thr:
                        break
                    blocked[seg_pair[key & _SEG_FIELD]] = 1
                    e += 1
                tch = np.int64(touch)
                for e in range(e, b):  # the rest mark chunks when a sub-cell touches (branch-free: unpredictable)
                    key = ent_key[e]
                    sg = key & _SEG_FIELD
                    on = ((key >> _OCT_SHIFT) & tch) != 0
                    keep = np.uint32(0) - np.uint32(on)
                    touched[n_touched] = sg
                    n_touched += on and sbits[sg] == 0
                    sbits[sg] |= ent_bm[e, 0] & keep
                    smask[sg] |= ent_bm[e, 1] & keep
    und = np.empty(64, np.int64)
    n_und = 0
    for rnd in range(2):  # capsule geoms over all pairs first, then boxes and cylinders for the pairs still free
        want = exact_bits if rnd == 0 else ~exact_bits
        for t in range(n_touched):
            sg = touched[t]
            p = seg_pair[sg]
            mk = smask[sg] & want
            if blocked[p] or mk == 0:
                continue
            c0 = seg_chunks[sg]
            for g in range(G):
                if (mk >> np.uint32(min(g, 31))) & np.uint32(1) == 0:
                    continue
                kind = int(gp[g, 1])
                exact = kind == CAPSULE
                reach = gp[g, 0] + margin
                slot = max(0, int(gp[g, 7]))
                bits = sbits[sg]
                ch = c0
                while bits != 0:
                    if bits & np.uint32(1):
                        if tight:
                            far = _capsule_far(chunk_caps[g, ch, 0], chunk_caps[g, ch, 1], chunk_caps[g, ch, 2],
                                               chunk_caps[g, ch, 3], chunk_caps[g, ch, 4], chunk_caps[g, ch, 5], B,
                                               chunk_caps[g, ch, 6] + margin + band)
                        else:
                            far = not _capsule_near(chunk_caps[g, ch, 0], chunk_caps[g, ch, 1], chunk_caps[g, ch, 2],
                                                    chunk_caps[g, ch, 3], chunk_caps[g, ch, 4], chunk_caps[g, ch, 5],
                                                    B, chunk_caps[g, ch, 6] + margin + band)
                        if not far:
                            for s in range(chunk_offsets[ch], chunk_offsets[ch + 1]):
                                st = _capsule_state(caps[g, s, 0], caps[g, s, 1], caps[g, s, 2], caps[g, s, 3],
                                                    caps[g, s, 4], caps[g, s, 5], B, reach, exact, band)
                                if st == UNDECIDED and not exact:
                                    st = _inexact_state(caps[g, s, 0], caps[g, s, 1], caps[g, s, 2], caps[g, s, 3],
                                                        caps[g, s, 4], caps[g, s, 5], axis2[slot, s, 0],
                                                        axis2[slot, s, 1], axis2[slot, s, 2], kind, gp[g, 2], gp[g, 3],
                                                        gp[g, 4], gp[g, 5], gp[g, 6], B, margin, band)
                                if st == HIT:
                                    blocked[p] = 1
                                    break
                                if st == UNDECIDED:
                                    if n_und == und.shape[0]:
                                        und = np.concatenate((und, np.empty(n_und, np.int64)))
                                    und[n_und] = s
                                    n_und += 1
                            if blocked[p]:
                                break
                    bits >>= np.uint32(1)
                    ch += 1
                if blocked[p]:
                    break
    n_left = 0
    for u in range(n_und):  # drop configurations of pairs a later hit already blocked
        if blocked[seg_pair[_chunk_of(seg_chunks, _chunk_of(chunk_offsets, und[u]))]] == 0:
            und[n_left] = und[u]
            n_left += 1
    return np.flatnonzero(blocked), np.unique(und[:n_left])


@nb.njit(cache=True)
def _chunk_of(chunk_offsets, s):
    return np.searchsorted(chunk_offsets, s, side="right") - 1


@nb.njit(cache=True)
def _fixed_state(B, margin, band, caps, axis2, gp):
    """Worst state over the fixed geoms (HIT > UNDECIDED > FREE)."""
    worst = FREE
    for g in range(caps.shape[0]):
        st = _geom_state(caps[g, 0], caps[g, 1], caps[g, 2], caps[g, 3], caps[g, 4], caps[g, 5], axis2[g, 0],
                         axis2[g, 1], axis2[g, 2], int(gp[g, 1]), gp[g, 0], gp[g, 2], gp[g, 3], gp[g, 4],
                         gp[g, 5], gp[g, 6], B, margin, band)
        if st == HIT:
            return HIT
        if st == UNDECIDED:
            worst = UNDECIDED
    return worst


# ------------------------------------------------------------------------------------------ build


@nb.njit(cache=True)
def _chunk_table(sample_offsets, per_chunk):
    """(chunk_offsets (C+1,), chunk_pair (C,)): each pair's configurations cut into near-equal runs."""
    P = sample_offsets.shape[0] - 1
    C = 0
    for p in range(P):
        n = sample_offsets[p + 1] - sample_offsets[p]
        C += max(1, (n + per_chunk - 1) // per_chunk)
    offs = np.empty(C + 1, np.int64)
    pair = np.empty(C, np.int32)
    k = 0
    for p in range(P):
        s0, n = sample_offsets[p], sample_offsets[p + 1] - sample_offsets[p]
        m = max(1, (n + per_chunk - 1) // per_chunk)
        for i in range(m):
            offs[k] = s0 + (n * i) // m
            pair[k] = p
            k += 1
    offs[C] = sample_offsets[P]
    return offs, pair


@nb.njit(cache=True)
def _outer_capsules(inner, groups):
    """(K, G, 7) float32: per group k (rows groups[k]:groups[k+1] of ``inner``) and geom, a capsule containing them."""
    K, G = groups.shape[0] - 1, inner.shape[1]
    out = np.empty((K, G, 7), np.float32)
    for k in range(K):
        r0, r1 = groups[k], groups[k + 1]
        for g in range(G):
            for d in range(3):
                sa, sb = 0.0, 0.0
                for r in range(r0, r1):
                    sa += inner[r, g, d]
                    sb += inner[r, g, 3 + d]
                out[k, g, d] = np.float32(sa / (r1 - r0))
                out[k, g, 3 + d] = np.float32(sb / (r1 - r0))
            A0, A1, A2 = np.float64(out[k, g, 0]), np.float64(out[k, g, 1]), np.float64(out[k, g, 2])
            B0, B1, B2 = np.float64(out[k, g, 3]), np.float64(out[k, g, 4]), np.float64(out[k, g, 5])
            rad = 0.0
            for r in range(r0, r1):
                da = np.sqrt(_seg_dist2(inner[r, g, 0], inner[r, g, 1], inner[r, g, 2], A0, A1, A2, B0, B1, B2))
                db = np.sqrt(_seg_dist2(inner[r, g, 3], inner[r, g, 4], inner[r, g, 5], A0, A1, A2, B0, B1, B2))
                rad = max(rad, max(da, db) + inner[r, g, 6])
            out[k, g, 6] = np.float32(rad * (1.0 + 1e-6) + 1e-7)  # rounded up: float32 must not shrink it
    return out


@nb.njit(cache=True, nogil=True)
def _voxelize(caps32, radius, exact, chunk_offsets, origin, voxel, dims, pad):
    """Unique (voxel id, chunk id, geom mask, distance, sub-cells) entries: the voxels any capsule of the chunk reaches.

    A voxel is kept when the capsule inflated by ``pad`` (+1e-6 for float32) overlaps the voxel's cube (exact
    segment-box distance). Geom g sets bit min(g, 31) of the mask. The distance (uint8, mm, rounded up, 255 =
    none) is the least from the voxel centre to the surface of an exact capsule of the chunk there. A chunk's
    entries come out in ascending voxel id; they are gathered in per-voxel scratch (stamped with the chunk)
    rather than by sorting every (voxel, geom) hit, and a voxel whose centre is close enough to the segment that
    every sub-cell's sphere reaches it skips the sub-cell tests (triangle inequality, with a 1 nm cushion).
    """
    C, G = chunk_offsets.shape[0] - 1, caps32.shape[1]
    n_vox = dims[0] * dims[1] * dims[2]
    cap = C * 64 + 16
    vox = np.empty(cap, np.int64)
    chk = np.empty(cap, np.int32)
    msk = np.empty(cap, np.uint32)
    dst = np.empty(cap, np.uint8)
    oct_ = np.empty(cap, np.uint32)
    n = 0
    stamp = np.full(n_vox, -1, np.int64)  # the chunk whose scratch a voxel holds
    v_msk = np.zeros(n_vox, np.uint32)
    v_dst = np.zeros(n_vox, np.uint8)
    v_oct = np.zeros(n_vox, np.uint32)
    seen = np.empty(1024, np.int64)
    half_diag = 0.5 * voxel * np.sqrt(3.0) * (1.0 + 1e-9)
    hv = 0.5 * voxel
    sub = voxel / SUB
    half_sub = 0.5 * (SUB - 1)
    corner = half_diag * (SUB - 1) / SUB  # the farthest sub-cell centre from the voxel centre
    all_cells = (1 << SUB3) - 1
    for ch in range(C):
        m = 0
        for s in range(chunk_offsets[ch], chunk_offsets[ch + 1]):
            for g in range(G):
                a0, a1, a2 = np.float64(caps32[s, g, 0]), np.float64(caps32[s, g, 1]), np.float64(caps32[s, g, 2])
                b0, b1, b2 = np.float64(caps32[s, g, 3]), np.float64(caps32[s, g, 4]), np.float64(caps32[s, g, 5])
                reach = radius[g] + pad + 1e-6
                reach2 = reach * reach
                lim = reach + half_diag
                lim2 = lim * lim
                olim = reach + half_diag / SUB
                olim2 = olim * olim
                full = olim - corner - 1e-9
                full2 = full * full if full > 0.0 else -1.0
                bit = np.uint32(1) << np.uint32(min(g, 31))
                inside2 = reach2 * (1.0 - 1e-12)  # a centre this close lies in the inflated capsule: the cube meets it
                ab0, ab1, ab2 = b0 - a0, b1 - a1, b2 - a2
                den = ab0 * ab0 + ab1 * ab1 + ab2 * ab2
                inv_den = 1.0 / den if den > 0.0 else 0.0
                # a sub-cell centre's projection onto the segment moves by these per lattice step along x, y, z
                tx, ty, tz = sub * ab0 * inv_den, sub * ab1 * inv_den, sub * ab2 * inv_den
                i0 = max(0, int(np.floor((min(a0, b0) - reach - origin[0]) / voxel)))
                j0 = max(0, int(np.floor((min(a1, b1) - reach - origin[1]) / voxel)))
                k0 = max(0, int(np.floor((min(a2, b2) - reach - origin[2]) / voxel)))
                i1 = min(dims[0] - 1, int(np.floor((max(a0, b0) + reach - origin[0]) / voxel)))
                j1 = min(dims[1] - 1, int(np.floor((max(a1, b1) + reach - origin[1]) / voxel)))
                k1 = min(dims[2] - 1, int(np.floor((max(a2, b2) + reach - origin[2]) / voxel)))
                for i in range(i0, i1 + 1):
                    px = origin[0] + (i + 0.5) * voxel
                    for j in range(j0, j1 + 1):
                        py = origin[1] + (j + 0.5) * voxel
                        for k in range(k0, k1 + 1):
                            pz = origin[2] + (k + 0.5) * voxel
                            d2 = _seg_dist2(px, py, pz, a0, a1, a2, b0, b1, b2)
                            if d2 > lim2:
                                continue  # cheap necessary condition first, then the exact capsule-cube test
                            if d2 > inside2:
                                # the segment point nearest the centre bounds the distance from above: within
                                # reach of the cube, the capsule meets it; else the exact segment-cube distance
                                t = min(1.0, max(0.0, ((px - a0) * ab0 + (py - a1) * ab1 + (pz - a2) * ab2) * inv_den))
                                q0 = max(0.0, abs(a0 + t * ab0 - px) - hv)
                                q1 = max(0.0, abs(a1 + t * ab1 - py) - hv)
                                q2 = max(0.0, abs(a2 + t * ab2 - pz) - hv)
                                if q0 * q0 + q1 * q1 + q2 * q2 > inside2 and seg_box_dist2(
                                        a0 - px, a1 - py, a2 - pz, ab0, ab1, ab2, hv, hv, hv) > reach2:
                                    continue
                            dmm = 255
                            if exact[g]:  # capsule surface distance from the centre, in mm rounded up
                                dc = np.sqrt(d2) - radius[g]
                                dmm = min(255, max(0, int(np.ceil(dc * 1000.0))))
                            vid = (i * dims[1] + j) * dims[2] + k
                            fresh = stamp[vid] != ch
                            prior = 0 if fresh else np.int64(v_oct[vid])  # the chunk's sub-cells so far: OR'd anyway
                            if d2 < full2 or prior == all_cells:
                                cells = all_cells  # every sub-cell centre is within olim of the segment
                            else:
                                # sub-cells the inflated capsule may reach (sphere around each sub-cell): the
                                # point-segment distance of each lattice centre, its projection stepped along
                                cells = 0
                                o = 0
                                tc = ((px - a0) * ab0 + (py - a1) * ab1 + (pz - a2) * ab2) * inv_den
                                for si in range(SUB):
                                    ox = px + (si - half_sub) * sub - a0
                                    for sj in range(SUB):
                                        oy = py + (sj - half_sub) * sub - a1
                                        for sk in range(SUB):
                                            oz = pz + (sk - half_sub) * sub - a2
                                            t = tc + (si - half_sub) * tx + (sj - half_sub) * ty + (sk - half_sub) * tz
                                            t = min(1.0, max(0.0, t))
                                            e0, e1, e2 = ox - t * ab0, oy - t * ab1, oz - t * ab2
                                            if e0 * e0 + e1 * e1 + e2 * e2 <= olim2:
                                                cells |= 1 << o
                                            o += 1
                            if fresh:
                                stamp[vid] = ch
                                if m >= seen.shape[0]:
                                    grown = np.empty(seen.shape[0] * 2, np.int64)
                                    grown[:m] = seen[:m]
                                    seen = grown
                                seen[m] = vid
                                m += 1
                                v_msk[vid] = bit
                                v_dst[vid] = dmm
                                v_oct[vid] = cells
                            else:
                                v_msk[vid] |= bit
                                v_dst[vid] = min(v_dst[vid], dmm)
                                v_oct[vid] |= cells
        if n + m > cap:
            cap = max(cap * 2, n + m)
            nv = np.empty(cap, np.int64)
            nc = np.empty(cap, np.int32)
            nm = np.empty(cap, np.uint32)
            nd = np.empty(cap, np.uint8)
            no = np.empty(cap, np.uint32)
            nv[:n] = vox[:n]
            nc[:n] = chk[:n]
            nm[:n] = msk[:n]
            nd[:n] = dst[:n]
            no[:n] = oct_[:n]
            vox, chk, msk, dst, oct_ = nv, nc, nm, nd, no
        for vid in np.sort(seen[:m]):
            vox[n] = vid
            chk[n] = ch
            msk[n] = v_msk[vid]
            dst[n] = v_dst[vid]
            oct_[n] = v_oct[vid]
            n += 1
    return vox[:n], chk[:n], msk[:n], dst[:n], oct_[:n]


def _voxelize_threads(caps32, radius, exact, chunk_offsets, origin, voxel, dims, pad):
    """``_voxelize`` over runs of chunks on one thread per core (it releases the GIL); chunks are independent and
    the runs are joined in chunk order, so the entries are exactly the serial ones."""
    C = len(chunk_offsets) - 1
    k = _workers() if C and chunk_offsets[-1] - chunk_offsets[0] > _PAR_MIN else 1
    cuts = [C * i // k for i in range(k + 1)]
    runs = [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]

    def run(ab):
        a, b = ab
        out = _voxelize(caps32, radius, exact, np.ascontiguousarray(chunk_offsets[a:b + 1]), origin, voxel, dims, pad)
        out[1][:] += a  # chunk ids relative to the run
        return out

    if len(runs) <= 1:
        return _voxelize(caps32, radius, exact, chunk_offsets, origin, voxel, dims, pad)
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(len(runs)) as pool:
        parts = list(pool.map(run, runs))
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(5))


def _segment_table(chunk_pair: np.ndarray, n_pairs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each pair's chunks in runs of at most 32 (one bit per chunk): (seg_chunks, seg_pair, pair_segs)."""
    pair_chunks = np.searchsorted(chunk_pair, np.arange(n_pairs + 1), side="left")
    per_pair = np.maximum(1, -(-np.diff(pair_chunks) // 32))
    pair_segs = np.zeros(n_pairs + 1, np.int64)
    np.cumsum(per_pair, out=pair_segs[1:])
    seg_pair = np.repeat(np.arange(n_pairs, dtype=np.int32), per_pair)
    first = pair_chunks[seg_pair] + 32 * (np.arange(len(seg_pair)) - pair_segs[seg_pair])
    seg_chunks = np.append(first, pair_chunks[-1]).astype(np.int64)
    return seg_chunks, seg_pair, pair_segs


@nb.njit(cache=True)
def _merge_kernel(vox, chk, msk, dst, octs, seg_chunks, n_vox):
    """One pass per step of ``_merge_entries``: a stable counting sort by voxel, then runs of one segment merged."""
    n = vox.shape[0]
    n_seg = seg_chunks.shape[0] - 1
    seg_of = np.empty(max(1, seg_chunks[n_seg]), np.int64)  # chunk -> segment
    for sg in range(n_seg):
        for c in range(seg_chunks[sg], seg_chunks[sg + 1]):
            seg_of[c] = sg
    start = np.zeros(n_vox + 1, np.int64)
    for e in range(n):
        start[vox[e] + 1] += 1
    for v in range(n_vox):
        start[v + 1] += start[v]
    order = np.empty(n, np.int64)
    for e in range(n):
        order[start[vox[e]]] = e
        start[vox[e]] += 1
    offsets = np.zeros(n_vox + 1, np.int64)
    o_seg = np.empty(n, np.int32)
    o_bits = np.empty(n, np.uint32)
    o_msk = np.empty(n, np.uint32)
    o_dst = np.empty(n, np.uint8)
    o_oct = np.empty(n, np.uint32)
    m = 0
    prev_v, prev_s = -1, -1
    for r in range(n):
        e = order[r]
        v, c = vox[e], chk[e]
        sg = seg_of[c]
        bit = np.uint32(1) << np.uint32(c - seg_chunks[sg])
        if v == prev_v and sg == prev_s:
            o_bits[m - 1] |= bit
            o_msk[m - 1] |= msk[e]
            o_dst[m - 1] = min(o_dst[m - 1], dst[e])
            o_oct[m - 1] |= octs[e]
        else:
            o_seg[m] = sg
            o_bits[m] = bit
            o_msk[m] = msk[e]
            o_dst[m] = dst[e]
            o_oct[m] = octs[e]
            offsets[v + 1] += 1
            m += 1
            prev_v, prev_s = v, sg
    for v in range(n_vox):
        offsets[v + 1] += offsets[v]
    return offsets, o_seg[:m].copy(), o_bits[:m].copy(), o_msk[:m].copy(), o_dst[:m].copy(), o_oct[:m].copy()


def _merge_entries(vox, chk, msk, dst, octs, seg_chunks, n_vox):
    """(voxel, chunk, mask, distance) entries -> voxel CSR of (segment, chunk bits, OR of masks, least distance).

    The entries arrive in chunk order (``_voxelize``), and chunks ascend with their segments, so the stable
    order by voxel alone (a counting sort) is the order by (voxel, segment); each run of one segment in one
    voxel becomes an entry."""
    return _merge_kernel(np.asarray(vox, np.int64), np.asarray(chk, np.int64), np.asarray(msk, np.uint32),
                         np.asarray(dst, np.uint8), np.asarray(octs, np.uint32), np.asarray(seg_chunks, np.int64),
                         int(n_vox))


# ------------------------------------------------------------------------------------------ the index


class QueryResult(NamedTuple):
    """Pair ids certainly blocked, configuration ids left for coal, and the state of the fixed base geoms."""

    blocked: np.ndarray
    undecided: np.ndarray
    fixed: int


_ARRAYS = ("origin", "dims", "voxel_offsets", "voxel_segs", "voxel_bits", "voxel_masks", "voxel_dist", "voxel_octs",
           "chunk_offsets", "chunk_caps", "seg_chunks", "seg_pair", "pair_segs", "caps", "axis2", "params", "f_caps",
           "f_axis2", "f_params", "moving", "fixed_ids")


def _params(table: GeomTable, ids: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """(len(ids), 8) float64 per geom: radius, kind, half (3), inner_scale, inner_radius, axis2 slot."""
    out = np.zeros((len(ids), 8))
    out[:, 0] = table.radius[ids]
    out[:, 1] = table.kind[ids]
    out[:, 2:5] = table.half[ids]
    out[:, 5] = table.inner_scale[ids]
    out[:, 6] = table.inner_radius[ids]
    out[:, 7] = slots
    return out


@dataclass(frozen=True, eq=False)
class SweptIndex:
    """Voxel -> segment entries plus the chunk and per-configuration capsules (and box axes) that decide them."""

    voxel_m: float
    margin_m: float
    n_pairs: int
    origin: np.ndarray  # (3,) world position of voxel (0, 0, 0)'s min corner
    dims: np.ndarray  # (3,) int64
    voxel_offsets: np.ndarray  # (V+1,) int64 CSR into the entries
    voxel_segs: np.ndarray  # (entries,) int32 segment: up to 32 consecutive chunks of one pair
    voxel_bits: np.ndarray  # (entries,) uint32: which chunks of the segment reach the voxel
    voxel_masks: np.ndarray  # (entries,) uint32: bit min(g, 31) when moving geom g of those chunks reaches it
    voxel_dist: np.ndarray  # (entries,) uint8 mm: least distance from the voxel centre to an exact capsule there
    voxel_octs: np.ndarray  # (entries,) uint32: sub-cells (bit (x SUB + y) SUB + z) its capsules may reach
    chunk_offsets: np.ndarray  # (C+1,) int64 into the sample table
    chunk_caps: np.ndarray  # (Gm, C, 7) float32 [A, B, radius]
    seg_chunks: np.ndarray  # (Sg+1,) int64 CSR segment -> chunks
    seg_pair: np.ndarray  # (Sg,) int32
    pair_segs: np.ndarray  # (P+1,) int64 CSR pair -> segments
    caps: np.ndarray  # (Gm, S, 6) float32 moving geoms' capsule endpoints per configuration
    axis2: np.ndarray  # (max(1, moving boxes), S, 3) float32 second axis of each moving box geom
    params: np.ndarray  # (Gm, 8) see _params
    f_caps: np.ndarray  # (Gf, 6) float64 fixed geoms (configuration-independent)
    f_axis2: np.ndarray  # (Gf, 3)
    f_params: np.ndarray  # (Gf, 8)
    moving: np.ndarray  # (Gm,) geom ids in the robot's geometry model
    fixed_ids: np.ndarray  # (Gf,)
    # derived in __post_init__: the packed entries the query kernel reads, and the exact-capsule mask bits
    _ent_key: np.ndarray = field(init=False, repr=False)
    _ent_bm: np.ndarray = field(init=False, repr=False)
    _exact_bits: np.uint32 = field(init=False, repr=False)

    @classmethod
    def build(cls, caps: np.ndarray, sample_offsets: np.ndarray, table: GeomTable, margin_m: float,
              voxel_m: float = VOXEL_M, per_chunk: int = CONFIGS_PER_CHUNK) -> "SweptIndex":
        """Index of the (S, G, 9) world geoms from ``geom_capsules`` for the pairs' sample table."""
        caps = np.asarray(caps, float).reshape(-1, len(table.names), 9)
        sample_offsets = np.asarray(sample_offsets, np.int64)
        moving, fixed = np.flatnonzero(~table.fixed), np.flatnonzero(table.fixed)
        boxes = moving[table.kind[moving] == BOX]
        slots = np.full(len(moving), -1)
        slots[np.isin(moving, boxes)] = np.arange(len(boxes))
        caps32 = np.ascontiguousarray(caps[:, moving, 0:6], dtype=np.float32)
        axis2 = np.zeros((len(caps), max(1, len(boxes)), 3), np.float32)
        axis2[:, : len(boxes)] = caps[:, boxes, 6:9]
        f_caps = caps[0, fixed, :] if len(caps) else np.zeros((len(fixed), 9))
        radius = table.radius[moving].astype(float)
        chunk_offsets, chunk_pair = _chunk_table(sample_offsets, int(per_chunk))
        if len(caps32):
            ends = np.concatenate([caps32[:, :, 0:3].reshape(-1, 3), caps32[:, :, 3:6].reshape(-1, 3)]).astype(float)
        else:
            ends = np.zeros((1, 3))
        reach = float(radius.max(initial=0.0)) + margin_m + BAND_M + voxel_m
        lo = ends.min(axis=0) - reach
        hi = ends.max(axis=0) + reach
        dims = np.maximum(1, np.ceil((hi - lo) / voxel_m).astype(np.int64))
        if float(np.prod(dims)) * 32 * 256 * 2 ** SUB3 >= 2.0 ** 63:
            raise ValueError(f"voxel_m: {voxel_m} gives {int(np.prod(dims))} voxels, too many for the entry keys")
        if len(caps32):
            own = np.empty(caps32.shape[:2] + (7,), np.float32)
            own[:, :, 0:6] = caps32
            own[:, :, 6] = radius
            # distance to a segment is convex: capsules whose endpoints lie within R - r of [A, B] lie in (A, B, R)
            chunk_caps = _outer_capsules(own, chunk_offsets)
            del own
            vox, chk, msk, dst, octs = _voxelize_threads(caps32, radius, table.kind[moving] == CAPSULE, chunk_offsets,
                                                         lo, float(voxel_m), dims, float(margin_m) + BAND_M)
        else:
            chunk_caps = np.zeros((0, len(moving), 7), np.float32)
            vox, chk, msk = np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0, np.uint32)
            dst, octs = np.zeros(0, np.uint8), np.zeros(0, np.uint32)
        seg_chunks, seg_pair, pair_segs = _segment_table(chunk_pair, len(sample_offsets) - 1)
        n_vox = int(np.prod(dims))
        offsets, ent_seg, ent_bits, ent_mask, ent_dist, ent_oct = _merge_entries(vox, chk, msk, dst, octs, seg_chunks,
                                                                                 n_vox)
        def by_geom(a):  # geom-major: a chunk's configurations of one geom are adjacent in memory
            return np.ascontiguousarray(a.transpose(1, 0, 2))

        return cls(float(voxel_m), float(margin_m), len(sample_offsets) - 1, lo, dims, offsets, ent_seg, ent_bits,
                   ent_mask, ent_dist, ent_oct, chunk_offsets, by_geom(chunk_caps), seg_chunks, seg_pair, pair_segs,
                   by_geom(caps32), by_geom(axis2),
                   _params(table, moving, slots), np.ascontiguousarray(f_caps[:, 0:6]),
                   np.ascontiguousarray(f_caps[:, 6:9]), _params(table, fixed, np.arange(len(fixed))),
                   moving.astype(np.int64), fixed.astype(np.int64))

    def query(self, position, wxyz, size, margin_m: float) -> QueryResult:
        """Pairs a box (centre, unit quaternion, full extents) certainly blocks, and configurations left for coal.

        ``fixed``: state of the base geoms (HIT means every pair is blocked; UNDECIDED leaves it to coal).
        """
        if not (0.0 <= margin_m <= self.margin_m + BAND_M):
            raise ValueError(f"margin_m: {margin_m} must be >= 0 and at most the index's margin {self.margin_m}")
        B = box_tuple(position, wxyz, size)
        fixed = FREE
        if len(self.f_caps):
            fixed = int(_fixed_state(B, margin_m, BAND_M, self.f_caps, self.f_axis2, self.f_params))
        if fixed == HIT:
            return QueryResult(np.arange(self.n_pairs, dtype=np.int64), np.zeros(0, np.int64), HIT)
        blocked, und = self._scan(B, margin_m)
        return QueryResult(blocked, und, fixed)

    def _scan(self, B: tuple, margin_m: float, tight: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The moving geoms' (blocked pairs, undecided configurations); ``tight=False`` is the cull by separating
        axes alone that the exact segment/chunk cull replaced (kept as the reference the tests compare to)."""
        return _query(B, margin_m, BAND_M, self.origin, self.voxel_m, self.dims, self.voxel_offsets, self._ent_key,
                      self._ent_bm, self.chunk_offsets, self.chunk_caps, self.seg_chunks, self.seg_pair, self.pair_segs,
                      self.caps, self.axis2, self.params, self._exact_bits, tight)

    def __post_init__(self) -> None:
        # mask bits that stand only for exact capsule geoms (bit 31 is shared by geoms 31 and up)
        kinds = self.params[:, 1].astype(int)
        bits = sum(1 << g for g in range(min(31, len(kinds))) if kinds[g] == CAPSULE)
        if len(kinds) > 31 and np.all(kinds[31:] == CAPSULE):
            bits |= 1 << 31
        object.__setattr__(self, "_exact_bits", np.uint32(bits))
        key, bm = _pack_entries(self.voxel_offsets, self.voxel_segs, self.voxel_dist, self.voxel_octs, self.voxel_bits, self.voxel_masks)
        object.__setattr__(self, "_ent_key", key)
        object.__setattr__(self, "_ent_bm", bm)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {f"index_{k}": getattr(self, k) for k in _ARRAYS}
        out.update(index_voxel_m=np.array(self.voxel_m), index_margin_m=np.array(self.margin_m),
                   index_n_pairs=np.array(self.n_pairs))
        return out

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> "SweptIndex":
        kw = {k: np.ascontiguousarray(a[f"index_{k}"]) for k in _ARRAYS}
        return cls(float(a["index_voxel_m"]), float(a["index_margin_m"]), int(a["index_n_pairs"]), **kw)


def fixed_geoms_collide(robot, fixed_ids: np.ndarray, box, margin_m: float) -> bool:
    """coal's verdict for the base geoms alone (configuration-independent), with ObstacleProbe's request."""
    import coal

    from ..collision.checker import MIN_SECURITY_MARGIN_M

    gm = robot.geometry_model()
    R = _rotation(*(float(v) for v in box.wxyz))
    shape, tf = coal.Box(*map(float, box.size)), coal.Transform3s(R, np.asarray(box.position, float))
    req = coal.CollisionRequest()
    req.security_margin = max(MIN_SECURITY_MARGIN_M, float(margin_m))
    for g in np.asarray(fixed_ids, np.int64):
        obj = gm.geometryObjects[int(g)]
        M = obj.placement  # parent joint 0: the placement is the world pose
        res = coal.CollisionResult()
        if coal.collide(obj.geometry, coal.Transform3s(M.rotation, M.translation), shape, tf, req, res):
            return True
    return False
