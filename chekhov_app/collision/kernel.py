"""Batched collision kernel: WAM forward kinematics and every checked pair in one numba loop per configuration.

Each configuration comes out VALID, INVALID or UNDECIDED. A pair's distance is decided against its margin with a
band of ``BAND_M`` (1e-6 m): farther than margin + band is free, closer than margin - band is a hit, in between
(or where the bounds below do not decide) is undecided. A configuration is INVALID at its first hit, VALID when
every pair is free, otherwise UNDECIDED; only UNDECIDED ones go to coal (``CollisionChecker``), so every decision
equals coal's.

Exact distances (closed form): capsule-capsule, capsule-box (segment-box), anything-sphere (point to capsule,
box or solid cylinder), anything-half-space (support function), box-box (edge-box distances). Cylinders against
boxes use certified alternating projections (``geometry._cylinder_state``); capsule-cylinder and
cylinder-cylinder use bounding / inscribed capsules first, then certified alternating projections (an iterate's
point pair bounds the distance from above, its separating slab from below). Meshes (convex hulls in coal) enter
only as their bounding box: far from it is free, near it undecided.

Pairs and margins mirror ``CollisionChecker``: every moving geom against static obstacles and the half-space
floor, every geom (the fixed base too) against movable obstacles, and the given self pairs; ``margin_m`` to the
environment and ``self_margin_m`` to itself, each at least ``MIN_SECURITY_MARGIN_M``.
"""

from __future__ import annotations

import time
from typing import Sequence

import numba as nb
import numpy as np
import pinocchio as pin

from .geometry import BOX, CAPSULE, CYLINDER, HIT, UNDECIDED, GeomTable, _axis_d2, _geom_state, _seg_dist2, _to_box

VALID, INVALID = 0, 1
"""Configuration states (UNDECIDED = 2, as in geometry)."""
BAND_M = 1e-6
"""Half-width [m] of the undecided band around each pair's margin (covers float64 FK and coal's tolerances)."""
SPHERE, HALFSPACE, HULL = 4, 5, 6
"""Obstacle kinds besides CAPSULE, CYLINDER, BOX: HULL is a mesh's bounding box (free far away, else undecided)."""
_AP_ITERATIONS = 64
_FAST = {"contract"}
"""fastmath flags of the hot loop: fused multiply-add only (no reassociation, NaN/inf semantics kept)."""

# Array layouts (float64, C order). Shape rows S: kind, centre xyz, rotation row-major (columns = local axes),
# extents e (box: half sides; capsule / cylinder: half length, radius, 0; sphere: radius) -- S[1:16] is the
# 15-tuple box layout of chekhov_app.collision.geometry.
_CH = 13  # chain row: parent, placement R (9), placement t (3) of z-axis joints
_GE = 34  # geom row: joint, kind, fixed, placement R (9), t (3), e (3), bounding-sphere radius, GeomTable
#           bounding capsule local_a (3), local_b (3), local_axis2 (3), radius, half (3), inner_scale, inner_radius
_OB = 20  # obstacle row: kind, movable, centre (3), R (9), e (3), bounding-sphere radius, inner_scale, inner_radius
# parameters (prm): environment margin, self margin, band


# ------------------------------------------------------------------------------------------ forward kinematics


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _fk(q, chain, geo, W, J, V, full):
    """Joint frames, then each moving geom's world centre (into W and V) and axes (into W).

    Joint frames are pre-rotated so every joint turns about its local z (``_chain_rows``): a frame is its parent
    x a fixed placement x Rz(q_i). Capsules and cylinders only need their centre and axis (column 2): their other
    rotation columns stay as ``_scratch`` left them (zero) unless ``full``. Geoms on the fixed base (joint 0) are
    placed once by ``_scratch``.
    """
    for i in range(chain.shape[0]):
        p = int(chain[i, 0])
        c, s = np.cos(q[i]), np.sin(q[i])
        for a in range(3):
            j0, j1, j2 = J[p, 3 * a], J[p, 3 * a + 1], J[p, 3 * a + 2]
            J[i + 1, 9 + a] = j0 * chain[i, 10] + j1 * chain[i, 11] + j2 * chain[i, 12] + J[p, 9 + a]
            m0 = j0 * chain[i, 1] + j1 * chain[i, 4] + j2 * chain[i, 7]
            m1 = j0 * chain[i, 2] + j1 * chain[i, 5] + j2 * chain[i, 8]
            J[i + 1, 3 * a] = c * m0 + s * m1
            J[i + 1, 3 * a + 1] = c * m1 - s * m0
            J[i + 1, 3 * a + 2] = j0 * chain[i, 3] + j1 * chain[i, 6] + j2 * chain[i, 9]
    for g in range(geo.shape[0]):
        j = int(geo[g, 0])
        if j == 0 and not full:
            continue
        _place(J, j, geo, g, W, V, full or int(geo[g, 1]) == BOX)


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _place(J, j, geo, g, W, V, boxy):
    """World centre and axes of geom g on joint frame j (all three columns when ``boxy``, else column 2)."""
    for a in range(3):
        j0, j1, j2 = J[j, 3 * a], J[j, 3 * a + 1], J[j, 3 * a + 2]
        x = j0 * geo[g, 12] + j1 * geo[g, 13] + j2 * geo[g, 14] + J[j, 9 + a]
        W[g, 1 + a] = x
        V[a, g] = x
        W[g, 6 + 3 * a] = j0 * geo[g, 5] + j1 * geo[g, 8] + j2 * geo[g, 11]
        if boxy:
            W[g, 4 + 3 * a] = j0 * geo[g, 3] + j1 * geo[g, 6] + j2 * geo[g, 9]
            W[g, 5 + 3 * a] = j0 * geo[g, 4] + j1 * geo[g, 7] + j2 * geo[g, 10]


@nb.njit(cache=True)
def _scratch(chain, geo, topo):
    """(W, J, V): per-geom world shape rows, joint frames (J[0] the identity: the universe), and the broad
    phase's rows V = [geom centre x, y, z, bounding radius, then per chunk its sphere x, y, z, r]. Kinds,
    extents, the fixed base's geoms and fixed chunks are filled here, once per call (see ``_obstacle_soa``)."""
    G = geo.shape[0]
    W = np.zeros((G, 16))
    J = np.zeros((chain.shape[0] + 1, 12))
    J[0, 0] = J[0, 4] = J[0, 8] = 1.0
    V = np.zeros((4 + int(topo[0, 0]), max(G, 4)))
    for g in range(G):
        V[3, g] = geo[g, 18]
        W[g, 0] = geo[g, 1]
        W[g, 13], W[g, 14], W[g, 15] = geo[g, 15], geo[g, 16], geo[g, 17]
        if int(geo[g, 0]) == 0:
            _place(J, 0, geo, g, W, V, True)
    for c in range(int(topo[0, 0])):
        if topo[1 + c, 2]:
            _chunk_sphere(V, c, topo[1 + c, 0], topo[1 + c, 1])
    return W, J, V


@nb.njit(cache=True)
def _obstacle_soa(obs):
    """Obstacle centres and bounding radii as rows [x, y, z, r, mask] (a half-space's r is inf): the chunk x
    obstacle sphere test runs over them in one vectorisable loop."""
    O = obs.shape[0]
    T = np.zeros((5, max(O, 1)))
    for o in range(O):
        T[0, o], T[1, o], T[2, o], T[3, o] = obs[o, 2], obs[o, 3], obs[o, 4], obs[o, 17]
    return T


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _chunk_sphere(V, c, start, end):
    """Bounding sphere of geoms start..end-1 (their spheres) into V[4 + c, 0:4]: centroid and radius."""
    x = y = z = 0.0
    for g in range(start, end):
        x += V[0, g]
        y += V[1, g]
        z += V[2, g]
    n = end - start
    x, y, z = x / n, y / n, z / n
    r = 0.0
    for g in range(start, end):
        dx, dy, dz = V[0, g] - x, V[1, g] - y, V[2, g] - z
        r = max(r, np.sqrt(dx * dx + dy * dy + dz * dz) + V[3, g])
    K = V[4 + c]
    K[0], K[1], K[2], K[3] = x, y, z, r * (1.0 + 1e-12) + 1e-12


# ------------------------------------------------------------------------------------------ exact pieces


@nb.njit(cache=True)
def _decide(d, margin, band):
    if d < margin - band:
        return HIT
    if d > margin + band:
        return VALID
    return UNDECIDED


@nb.njit(cache=True)
def _seg_seg_dist2(px, py, pz, ux, uy, uz, rx, ry, rz, vx, vy, vz):
    """Squared distance between segments p + s u and r + t v, s, t in [0, 1] (clamped closest-point solve)."""
    wx, wy, wz = px - rx, py - ry, pz - rz
    a = ux * ux + uy * uy + uz * uz
    e = vx * vx + vy * vy + vz * vz
    f = vx * wx + vy * wy + vz * wz
    s, t = 0.0, 0.0
    if a <= 1e-300 and e <= 1e-300:
        pass
    elif a <= 1e-300:
        t = min(1.0, max(0.0, f / e))
    else:
        cc = ux * wx + uy * wy + uz * wz
        if e <= 1e-300:
            s = min(1.0, max(0.0, -cc / a))
        else:
            b = ux * vx + uy * vy + uz * vz
            den = a * e - b * b
            # near-parallel (sin^2 < 1e-16): any s on the overlap is as good; s = 0 keeps the solve stable
            s = min(1.0, max(0.0, (b * f - cc * e) / den)) if den > 1e-16 * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(1.0, max(0.0, -cc / a))
            elif t > 1.0:
                t = 1.0
                s = min(1.0, max(0.0, (b - cc) / a))
    dx = wx + s * ux - t * vx
    dy = wy + s * uy - t * vy
    dz = wz + s * uz - t * vz
    return dx * dx + dy * dy + dz * dz


@nb.njit(cache=True)
def _axis(S):
    """Local z axis (capsules and cylinders lie along it) of shape row S in world coordinates."""
    return S[6], S[9], S[12]


@nb.njit(cache=True)
def _core_seg_dist2(S, T, hs, ht):
    """Squared distance between the axis segments (half lengths hs, ht) of two round shapes."""
    sx, sy, sz = _axis(S)
    tx, ty, tz = _axis(T)
    return _seg_seg_dist2(S[1] - hs * sx, S[2] - hs * sy, S[3] - hs * sz, 2 * hs * sx, 2 * hs * sy, 2 * hs * sz,
                          T[1] - ht * tx, T[2] - ht * ty, T[3] - ht * tz, 2 * ht * tx, 2 * ht * ty, 2 * ht * tz)


@nb.njit(cache=True)
def _point_dist(S, x, y, z):
    """Exact distance from a point to the solid of shape row S (0 inside); capsule, cylinder or box."""
    kind = int(S[0])
    if kind == BOX:
        l0, l1, l2 = _to_box(x, y, z, S[1:16])
        return np.sqrt(_axis_d2(l0, S[13]) + _axis_d2(l1, S[14]) + _axis_d2(l2, S[15]))
    ax, ay, az = _axis(S)
    h, r = S[13], S[14]
    if kind == CAPSULE:
        d2 = _seg_dist2(x, y, z, S[1] - h * ax, S[2] - h * ay, S[3] - h * az, S[1] + h * ax, S[2] + h * ay,
                        S[3] + h * az)
        return max(0.0, np.sqrt(d2) - r)
    ex, ey, ez = x - S[1], y - S[2], z - S[3]
    t = ex * ax + ey * ay + ez * az
    rx, ry, rz = ex - t * ax, ey - t * ay, ez - t * az
    rho = np.sqrt(rx * rx + ry * ry + rz * rz)
    return np.sqrt(max(0.0, abs(t) - h) ** 2 + max(0.0, rho - r) ** 2)


@nb.njit(cache=True)
def _extent(S, nx, ny, nz):
    """Support of shape row S along unit n, relative to its centre: max over the shape of n . (x - centre)."""
    kind = int(S[0])
    if kind == BOX:
        return (S[13] * abs(nx * S[4] + ny * S[7] + nz * S[10]) + S[14] * abs(nx * S[5] + ny * S[8] + nz * S[11])
                + S[15] * abs(nx * S[6] + ny * S[9] + nz * S[12]))
    ax, ay, az = _axis(S)
    nu = nx * ax + ny * ay + nz * az
    if kind == CAPSULE:
        return S[13] * abs(nu) + S[14]
    return S[13] * abs(nu) + S[14] * np.sqrt(max(0.0, 1.0 - nu * nu))


@nb.njit(cache=True)
def _project(S, x, y, z):
    """Closest point of shape row S (capsule, cylinder or box) to a point."""
    kind = int(S[0])
    cx, cy, cz = S[1], S[2], S[3]
    if kind == BOX:
        l0, l1, l2 = _to_box(x, y, z, S[1:16])
        l0, l1, l2 = min(S[13], max(-S[13], l0)), min(S[14], max(-S[14], l1)), min(S[15], max(-S[15], l2))
        return (cx + S[4] * l0 + S[5] * l1 + S[6] * l2, cy + S[7] * l0 + S[8] * l1 + S[9] * l2,
                cz + S[10] * l0 + S[11] * l1 + S[12] * l2)
    ax, ay, az = _axis(S)
    h, r = S[13], S[14]
    ex, ey, ez = x - cx, y - cy, z - cz
    t = ex * ax + ey * ay + ez * az
    tc = min(h, max(-h, t))
    if kind == CAPSULE:
        sx, sy, sz = cx + tc * ax, cy + tc * ay, cz + tc * az
        dx, dy, dz = x - sx, y - sy, z - sz
        n = np.sqrt(dx * dx + dy * dy + dz * dz)
        k = 1.0 if n <= r else r / n
        return sx + k * dx, sy + k * dy, sz + k * dz
    rx, ry, rz = ex - t * ax, ey - t * ay, ez - t * az
    n = np.sqrt(rx * rx + ry * ry + rz * rz)
    k = 1.0 if n <= r else r / n
    return cx + tc * ax + k * rx, cy + tc * ay + k * ry, cz + tc * az + k * rz


@nb.njit(cache=True)
def _ap_state(S, T, margin, band):
    """Certified alternating projections between two convex shape rows.

    Each iterate's point pair (p on S, q on T) bounds the distance from above; the slab between the two
    supports along (q - p) bounds it from below. Slow or stalled convergence only leaves the pair UNDECIDED.
    """
    px, py, pz = S[1], S[2], S[3]
    for _ in range(_AP_ITERATIONS):
        qx, qy, qz = _project(T, px, py, pz)
        px, py, pz = _project(S, qx, qy, qz)
        dx, dy, dz = qx - px, qy - py, qz - pz
        upper = np.sqrt(dx * dx + dy * dy + dz * dz)
        if upper < margin - band:
            return HIT
        if upper <= 1e-300:
            return UNDECIDED
        nx, ny, nz = dx / upper, dy / upper, dz / upper
        lower = (nx * (T[1] - S[1]) + ny * (T[2] - S[2]) + nz * (T[3] - S[3]) - _extent(T, -nx, -ny, -nz)
                 - _extent(S, nx, ny, nz))
        if lower > margin + band:
            return VALID
        if upper - lower < 0.5 * band:
            return UNDECIDED  # converged inside the band
    return UNDECIDED


@nb.njit(cache=True)
def _round_state(S, T, margin, band):
    """Capsule or cylinder against capsule or cylinder: axis capsules, exact for capsule pairs.

    A cylinder lies inside the capsule on its axis with its radius, and contains the capsule of radius
    rho = min(r, h) on its axis shortened by rho at each end; undecided cases go to alternating projections.
    """
    cs, ct = int(S[0]) == CAPSULE, int(T[0]) == CAPSULE
    d = np.sqrt(_core_seg_dist2(S, T, S[13], T[13]))
    gap = d - S[14] - T[14]
    if cs and ct:
        return _decide(gap, margin, band)
    if gap > margin + band:
        return VALID
    hs, rs = S[13], S[14]
    if not cs:
        rs = min(S[13], S[14])
        hs = S[13] - rs
    ht, rt = T[13], T[14]
    if not ct:
        rt = min(T[13], T[14])
        ht = T[13] - rt
    if np.sqrt(_core_seg_dist2(S, T, hs, ht)) - rs - rt < margin - band:
        return HIT
    return _ap_state(S, T, margin, band)


# ------------------------------------------------------------------------------------------ pair dispatch


@nb.njit(cache=True)
def _vs_box(W, g, geo, B, margin, band):
    """Robot geom g against a box tuple B, through the swept-volume index's geom test (exact up to the band)."""
    cx, cy, cz = W[g, 1], W[g, 2], W[g, 3]
    if int(geo[g, 1]) != BOX:  # capsule / cylinder: the bounding capsule is the axis segment
        h = W[g, 13]
        zx, zy, zz = W[g, 6], W[g, 9], W[g, 12]
        ax, ay, az, bx, by, bz = cx - h * zx, cy - h * zy, cz - h * zz, cx + h * zx, cy + h * zy, cz + h * zz
        vx, vy, vz = 0.0, 0.0, 0.0
    else:
        r00, r01, r02, r10, r11, r12 = W[g, 4], W[g, 5], W[g, 6], W[g, 7], W[g, 8], W[g, 9]
        r20, r21, r22 = W[g, 10], W[g, 11], W[g, 12]
        ax = r00 * geo[g, 19] + r01 * geo[g, 20] + r02 * geo[g, 21] + cx
        ay = r10 * geo[g, 19] + r11 * geo[g, 20] + r12 * geo[g, 21] + cy
        az = r20 * geo[g, 19] + r21 * geo[g, 20] + r22 * geo[g, 21] + cz
        bx = r00 * geo[g, 22] + r01 * geo[g, 23] + r02 * geo[g, 24] + cx
        by = r10 * geo[g, 22] + r11 * geo[g, 23] + r12 * geo[g, 24] + cy
        bz = r20 * geo[g, 22] + r21 * geo[g, 23] + r22 * geo[g, 24] + cz
        vx = r00 * geo[g, 25] + r01 * geo[g, 26] + r02 * geo[g, 27]
        vy = r10 * geo[g, 25] + r11 * geo[g, 26] + r12 * geo[g, 27]
        vz = r20 * geo[g, 25] + r21 * geo[g, 26] + r22 * geo[g, 27]
    return _geom_state(ax, ay, az, bx, by, bz, vx, vy, vz, int(geo[g, 1]), geo[g, 28], geo[g, 29], geo[g, 30],
                       geo[g, 31], geo[g, 32], geo[g, 33], B, margin, band)


@nb.njit(cache=True)
def _cyl_vs_box(S, iscale, irad, B, margin, band):
    """A cylinder row S (an obstacle) against box tuple B (a robot box geom), by the same geom test."""
    ax, ay, az = _axis(S)
    h = S[13]
    return _geom_state(S[1] - h * ax, S[2] - h * ay, S[3] - h * az, S[1] + h * ax, S[2] + h * ay, S[3] + h * az,
                       0.0, 0.0, 0.0, CYLINDER, S[14], h, S[14], 0.0, iscale, irad, B, margin, band)


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _env_state(W, g, geo, obs, o, margin, band):
    kind = int(obs[o, 0])
    gk = int(geo[g, 1])
    if gk != CAPSULE and gk != CYLINDER and gk != BOX:
        return UNDECIDED  # a robot shape without a kernel test: coal
    S = (W[g, 0], W[g, 1], W[g, 2], W[g, 3], W[g, 4], W[g, 5], W[g, 6], W[g, 7], W[g, 8], W[g, 9], W[g, 10],
         W[g, 11], W[g, 12], W[g, 13], W[g, 14], W[g, 15])
    if kind == HALFSPACE:
        nx, ny, nz = obs[o, 7], obs[o, 10], obs[o, 13]
        d = nx * (S[1] - obs[o, 2]) + ny * (S[2] - obs[o, 3]) + nz * (S[3] - obs[o, 4]) - _extent(S, -nx, -ny, -nz)
        return _decide(d, margin, band)
    if kind == SPHERE:
        return _decide(_point_dist(S, obs[o, 2], obs[o, 3], obs[o, 4]) - obs[o, 14], margin, band)
    B = (obs[o, 2], obs[o, 3], obs[o, 4], obs[o, 5], obs[o, 6], obs[o, 7], obs[o, 8], obs[o, 9], obs[o, 10],
         obs[o, 11], obs[o, 12], obs[o, 13], obs[o, 14], obs[o, 15], obs[o, 16])
    if kind == BOX:
        return _vs_box(W, g, geo, B, margin, band)
    if kind == HULL:
        return VALID if _vs_box(W, g, geo, B, margin, band) == VALID else UNDECIDED
    if kind == CYLINDER:
        T = (float(CYLINDER),) + B
        if gk == BOX:
            return _cyl_vs_box(T, obs[o, 18], obs[o, 19], S[1:16], margin, band)
        return _round_state(S, T, margin, band)
    return UNDECIDED


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _self_state(W, i, j, geo, margin, band):
    ki, kj = int(geo[i, 1]), int(geo[j, 1])
    if ki == BOX or kj == BOX:
        b, o = (i, j) if ki == BOX else (j, i)
        B = (W[b, 1], W[b, 2], W[b, 3], W[b, 4], W[b, 5], W[b, 6], W[b, 7], W[b, 8], W[b, 9], W[b, 10], W[b, 11],
             W[b, 12], W[b, 13], W[b, 14], W[b, 15])
        ko = int(geo[o, 1])
        if ko != CAPSULE and ko != CYLINDER and ko != BOX:
            return UNDECIDED
        return _vs_box(W, o, geo, B, margin, band)
    if (ki != CAPSULE and ki != CYLINDER) or (kj != CAPSULE and kj != CYLINDER):
        return UNDECIDED
    S = (W[i, 0], W[i, 1], W[i, 2], W[i, 3], W[i, 4], W[i, 5], W[i, 6], W[i, 7], W[i, 8], W[i, 9], W[i, 10],
         W[i, 11], W[i, 12], W[i, 13], W[i, 14], W[i, 15])
    T = (W[j, 0], W[j, 1], W[j, 2], W[j, 3], W[j, 4], W[j, 5], W[j, 6], W[j, 7], W[j, 8], W[j, 9], W[j, 10],
         W[j, 11], W[j, 12], W[j, 13], W[j, 14], W[j, 15])
    return _round_state(S, T, margin, band)


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _state(q, chain, geo, obs, topo, prm, W, J, V, T):
    """VALID / INVALID / UNDECIDED of one configuration (W, J, V, T: scratch from _scratch, _obstacle_soa).

    Two-level broad phase: chunks (runs of geoms on neighbouring links, ``_chunks``) get a bounding sphere per
    configuration, tested against every obstacle's in one loop; an obstacle (or a self-pair group's other chunk)
    far from a chunk skips all its geoms. Then per geom its bounding sphere (and a box obstacle's or a plane's
    own extent), then the narrow phase.
    """
    _fk(q, chain, geo, W, J, V, False)
    me, ms, band = prm[0], prm[1], prm[2]
    und = False
    C, NG = int(topo[0, 0]), int(topo[0, 1])
    X, Y, Z, RB = V[0], V[1], V[2], V[3]
    for c in range(C):
        if not topo[1 + c, 2]:
            _chunk_sphere(V, c, topo[1 + c, 0], topo[1 + c, 1])
    O = obs.shape[0]
    OX, OY, OZ, OR, OM = T[0], T[1], T[2], T[3], T[4]
    reach = me + band
    for c in range(C):
        fixed = topo[1 + c, 2] != 0
        K = V[4 + c]
        kx, ky, kz, kr = K[0], K[1], K[2], K[3] + reach
        for o in range(O):  # chunk sphere x every obstacle's bounding sphere (vectorised)
            dx, dy, dz = OX[o] - kx, OY[o] - ky, OZ[o] - kz
            lim = kr + OR[o]
            OM[o] = dx * dx + dy * dy + dz * dz <= lim * lim
        for o in range(O):
            if OM[o] == 0.0 or (fixed and obs[o, 1] == 0.0):
                continue  # far, or the fixed base against a static obstacle (tested against movable ones only)
            kind = int(obs[o, 0])
            ox, oy, oz, ro = obs[o, 2], obs[o, 3], obs[o, 4], obs[o, 17]
            boxy = kind == BOX or kind == HULL
            half = kind == HALFSPACE
            nx, ny, nz = obs[o, 7], obs[o, 10], obs[o, 13]
            if (half or boxy) and not _sphere_near(kx, ky, kz, K[3], ox, oy, oz, ro, obs, o, half, boxy, nx, ny, nz,
                                                   reach):
                continue
            for g in range(topo[1 + c, 0], topo[1 + c, 1]):
                if not _sphere_near(X[g], Y[g], Z[g], RB[g], ox, oy, oz, ro, obs, o, half, boxy, nx, ny, nz, reach):
                    continue
                st = _env_state(W, g, geo, obs, o, me, band)
                if st == HIT:
                    return INVALID
                und |= st == UNDECIDED
    reach = ms + band
    for k in range(1 + C, 1 + C + NG):
        a, b = 4 + topo[k, 0], 4 + topo[k, 1]
        dx, dy, dz = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
        lim = V[a, 3] + V[b, 3] + reach
        if a != b and dx * dx + dy * dy + dz * dz > lim * lim:
            continue
        for m in range(topo[k, 2], topo[k, 3]):
            i, j = topo[m, 0], topo[m, 1]
            dx, dy, dz = X[j] - X[i], Y[j] - Y[i], Z[j] - Z[i]
            lim = RB[i] + RB[j] + reach
            if dx * dx + dy * dy + dz * dz > lim * lim:
                continue
            st = _self_state(W, i, j, geo, ms, band)
            if st == HIT:
                return INVALID
            und |= st == UNDECIDED
    return UNDECIDED if und else VALID


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _sphere_near(x, y, z, r, ox, oy, oz, ro, obs, o, half, boxy, nx, ny, nz, reach):
    """A sphere within reach of obstacle o: the plane for a half-space, else the obstacle's bounding sphere and,
    for a box, the box itself."""
    if half:
        return nx * (x - ox) + ny * (y - oy) + nz * (z - oz) - r <= reach
    dx, dy, dz = x - ox, y - oy, z - oz
    lim = r + reach
    if dx * dx + dy * dy + dz * dz > (lim + ro) * (lim + ro):
        return False
    if not boxy:
        return True
    l0 = obs[o, 5] * dx + obs[o, 8] * dy + obs[o, 11] * dz
    l1 = obs[o, 6] * dx + obs[o, 9] * dy + obs[o, 12] * dz
    l2 = nx * dx + ny * dy + nz * dz
    return _axis_d2(l0, obs[o, 14]) + _axis_d2(l1, obs[o, 15]) + _axis_d2(l2, obs[o, 16]) <= lim * lim


@nb.njit(cache=True, nogil=True, fastmath=_FAST)
def _run(Q, chain, geo, obs, topo, prm, out, und, scan):
    """States of the rows of Q into ``out``. With ``scan``: stop at the first INVALID row and return its index
    (-1 if none), the UNDECIDED rows before it in ``und``, terminated by -1. The one loop every entry point calls,
    so the inlined pair tests are compiled once."""
    W, J, V = _scratch(chain, geo, topo)
    T = _obstacle_soa(obs)
    m = 0
    for n in range(Q.shape[0]):
        st = _state(Q[n], chain, geo, obs, topo, prm, W, J, V, T)
        out[n] = st
        if scan:
            if st == INVALID:
                und[m] = -1
                return n
            if st == UNDECIDED:
                und[m] = n
                m += 1
    und[m] = -1
    return -1


_ARGS = "float64[:, ::1], float64[:, ::1], float64[:, ::1], int64[:, ::1], float64[::1]"


@nb.njit(f"int64(float64[::1], {_ARGS})", cache=True, nogil=True)
def _classify_one(q, chain, geo, obs, topo, prm):
    """State of one configuration; -1 when q has the wrong length or is not finite."""
    if q.shape[0] != chain.shape[0]:
        return -1
    for i in range(q.shape[0]):
        if not np.isfinite(q[i]):
            return -1
    out = np.empty(1, np.int8)
    _run(q.reshape((1, q.shape[0])), chain, geo, obs, topo, prm, out, np.empty(1, np.int64), False)
    return out[0]


@nb.njit(f"void(float64[:, ::1], {_ARGS}, int8[::1])", cache=True, nogil=True)
def _classify(Q, chain, geo, obs, topo, prm, out):
    _run(Q, chain, geo, obs, topo, prm, out, np.empty(1, np.int64), False)


@nb.njit(f"int64(float64[:, ::1], {_ARGS}, int64[::1])", cache=True, nogil=True)
def _scan(Q, chain, geo, obs, topo, prm, und):
    """Index of the first INVALID configuration (-1 if none); the UNDECIDED ones before it go into ``und``,
    terminated by -1."""
    return _run(Q, chain, geo, obs, topo, prm, np.empty(Q.shape[0], np.int8), und, True)


@nb.njit("float64[:, ::1](float64[::1], float64[::1], float64)", cache=True, nogil=True)
def _segment_rows(qa, qb, resolution_rad):
    """The check configurations of the straight motion qa -> qb (``roadmap.edges.segment_samples``, bit for bit:
    the same step count and the same linspace arithmetic), far end first, near end, then midpoints breadth-first
    (``sampling_planner._check_order``): a collision is usually found after a few rows."""
    n = qa.shape[0]
    span = 0.0
    for j in range(n):
        span = max(span, abs(qb[j] - qa[j]))
    steps = max(1, int(np.ceil(span / resolution_rad - 1e-12)))
    order = np.empty(steps + 1, np.int64)
    lo = np.empty(2 * steps, np.int64)  # every split of a span queues 2: at most 1 + 2 (steps - 1) spans
    hi = np.empty(2 * steps, np.int64)
    order[0], order[1] = steps, 0
    k, head, tail = 2, 0, 1
    lo[0], hi[0] = 0, steps
    while head < tail:  # FIFO over spans = the level-by-level order
        a, b = lo[head], hi[head]
        head += 1
        if b - a < 2:
            continue
        m = (a + b) // 2
        order[k] = m
        k += 1
        lo[tail], hi[tail] = a, m
        tail += 1
        lo[tail], hi[tail] = m, b
        tail += 1
    step = 1.0 / steps
    out = np.empty((steps + 1, n))
    for r in range(steps + 1):
        i = order[r]
        t = 1.0 if i == steps else i * step + 0.0
        for j in range(n):
            out[r, j] = qa[j] * (1.0 - t) + qb[j] * t
    return out


# ------------------------------------------------------------------------------------------ building


def _z_to(k: np.ndarray) -> np.ndarray:
    """A rotation taking the local z axis to the unit vector k."""
    z = np.array([0.0, 0.0, 1.0])
    w = np.cross(z, k)
    sn, cs = float(np.linalg.norm(w)), float(k @ z)
    if sn < 1e-12:
        return np.eye(3) if cs > 0 else np.diag([1.0, -1.0, -1.0])
    return pin.exp3(w / sn * np.arctan2(sn, cs))


def _chain_rows(model: pin.Model) -> tuple[np.ndarray, list[np.ndarray]]:
    """(7, 16) placements of a serial chain of revolute joints, re-expressed so each joint turns about its z.

    With A_i taking z to joint i's axis, frame_i A_i = frame_(i-1) A_(i-1) (A_(i-1)^T P_i A_i) Rz(q_i); rows hold
    parent, A_(i-1)^T P_i A_i (R row-major, t). Also returns A_0..A_7 (A_0 = I) to re-express the geom placements.
    """
    rows = np.zeros((model.njoints - 1, _CH))
    data = model.createData()
    A = [np.eye(3)]
    for i in range(1, model.njoints):
        j = model.joints[i]
        if j.nq != 1 or j.nv != 1 or "Revolute" not in j.shortname() and j.shortname() not in (
                "JointModelRX", "JointModelRY", "JointModelRZ"):
            raise ValueError(f"joint {model.names[i]!r}: the kernel handles revolute joints only ({j.shortname()})")
        if model.parents[i] != i - 1:
            raise ValueError(f"joint {model.names[i]!r}: the kernel needs a serial chain")
        q = np.zeros(model.nq)
        q[j.idx_q] = 1.0
        pin.forwardKinematics(model, data, q)
        P = model.jointPlacements[i]
        rot = (P.inverse() * data.liMi[i])
        axis = pin.log3(rot.rotation)
        if not (np.allclose(rot.translation, 0.0, atol=1e-12) and abs(np.linalg.norm(axis) - 1.0) < 1e-9):
            raise ValueError(f"joint {model.names[i]!r}: not a rotation about an axis through its origin")
        A.append(_z_to(axis / np.linalg.norm(axis)))
        rows[i - 1, 0] = i - 1
        rows[i - 1, 1:10] = (A[i - 1].T @ P.rotation @ A[i]).reshape(-1)
        rows[i - 1, 10:13] = A[i - 1].T @ P.translation
    return rows, A


def _shape_extents(geometry) -> tuple[int, np.ndarray, float]:
    """(kind, extents, bounding-sphere radius about the local origin) of a coal shape the kernel tests."""
    import coal

    if isinstance(geometry, coal.Capsule):
        h, r = float(geometry.halfLength), float(geometry.radius)
        return CAPSULE, np.array([h, r, 0.0]), h + r
    if isinstance(geometry, coal.Cylinder):
        h, r = float(geometry.halfLength), float(geometry.radius)
        return CYLINDER, np.array([h, r, 0.0]), float(np.hypot(h, r))
    if isinstance(geometry, coal.Box):
        e = np.asarray(geometry.halfSide, float)
        return BOX, e.copy(), float(np.linalg.norm(e))
    if isinstance(geometry, coal.Sphere):
        r = float(geometry.radius)
        return SPHERE, np.array([r, 0.0, 0.0]), r
    raise TypeError(type(geometry).__name__)


def _geom_rows(robot, A: list[np.ndarray]) -> np.ndarray:
    """Geom rows; placements re-expressed in the pre-rotated joint frames (A from ``_chain_rows``)."""
    gm = robot.geometry_model()
    table = GeomTable.of(robot)
    rows = np.zeros((len(gm.geometryObjects), _GE))
    for g, obj in enumerate(gm.geometryObjects):
        try:
            kind, e, rb = _shape_extents(obj.geometry)
        except TypeError:  # a shape the kernel has no test for: coal decides every pair it is near
            obj.geometry.computeLocalAABB()
            bb = obj.geometry.aabb_local
            kind, e = -1, np.zeros(3)
            rb = float(max(np.linalg.norm(bb.min_), np.linalg.norm(bb.max_)))
        if kind == SPHERE:
            kind = -1  # robot spheres are not in the WAM model; leave them to coal rather than add a path
        rows[g, 0] = obj.parentJoint
        rows[g, 1] = kind
        rows[g, 2] = obj.parentJoint == 0
        Aj = A[obj.parentJoint]
        rows[g, 3:12] = (Aj.T @ obj.placement.rotation).reshape(-1)
        rows[g, 12:15] = Aj.T @ obj.placement.translation
        rows[g, 15:18] = e
        rows[g, 18] = rb
        rows[g, 19:22], rows[g, 22:25], rows[g, 25:28] = table.local_a[g], table.local_b[g], table.local_axis2[g]
        rows[g, 28] = table.radius[g]
        rows[g, 29:32] = table.half[g]
        rows[g, 32], rows[g, 33] = table.inner_scale[g], table.inner_radius[g]
    return rows


def obstacle_row(geometry, rotation, translation, movable: bool) -> np.ndarray:
    """The kernel's row for one coal obstacle shape placed at (rotation, translation)."""
    import coal

    R = np.asarray(rotation, float).reshape(3, 3)
    t = np.asarray(translation, float).reshape(3)
    row = np.zeros(_OB)
    row[1] = bool(movable)
    if isinstance(geometry, coal.Halfspace):
        n = R @ np.asarray(geometry.n, float)
        n /= np.linalg.norm(n)
        p0 = t + float(geometry.d) * n  # a point on the plane n . x = d (moved with the placement)
        frame = np.eye(3)
        frame[:, 2] = n
        row[0], row[2:5], row[5:14], row[17] = HALFSPACE, p0, frame.reshape(-1), np.inf
        return row
    try:
        kind, e, rb = _shape_extents(geometry)
        centre = t
    except TypeError:  # convex hull (mesh) or any other shape: its bounding box, for the "far away" test only
        geometry.computeLocalAABB()
        bb = geometry.aabb_local
        lo, hi = np.asarray(bb.min_, float), np.asarray(bb.max_, float)
        kind, e = HULL, np.maximum((hi - lo) / 2, 1e-9)
        centre = t + R @ ((lo + hi) / 2)
        rb = float(np.linalg.norm(e))
    row[0], row[2:5], row[5:14], row[14:17], row[17] = kind, centre, R.reshape(-1), e, rb
    if kind == CYLINDER:
        h, r = e[0], e[1]
        rho = min(r, h)
        row[18], row[19] = ((h - rho) / h if h > 0 else 0.0), rho
    return row


_CHUNK_RADIUS_M = 0.35
"""Neighbouring links' geoms share a broad-phase chunk while its sphere stays this small (speed only)."""


def _chunks(chain: np.ndarray, geo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(chunk of each geom, chunk rows [start, end, fixed, 0]): geoms in model order cut into runs on the same or
    neighbouring links whose mean bounding-sphere radius over random configurations stays under
    ``_CHUNK_RADIUS_M``; the fixed base is a chunk of its own. Any partition is correct; this one is fast."""
    G = len(geo)
    topo0 = np.zeros((1, 4), np.int64)
    rng = np.random.default_rng(0)
    centres = np.empty((64, G, 3))
    for n in range(len(centres)):
        centres[n] = _fk_py(rng.uniform(-np.pi, np.pi, len(chain)), chain, geo, topo0)[:, 1:4]
    radius = geo[:, 18]
    rows, start = [], 0
    for g in range(1, G + 1):
        if g < G and bool(geo[g, 2]) == bool(geo[start, 2]):
            c = centres[:, start:g + 1].mean(axis=1, keepdims=True)
            r = np.linalg.norm(centres[:, start:g + 1] - c, axis=2) + radius[start:g + 1]
            if r.max(axis=1).mean() <= _CHUNK_RADIUS_M or geo[start, 2]:
                continue
        rows.append((start, g, int(geo[start, 2] != 0), 0))
        start = g
    chunk_of = np.concatenate([np.full(e - s, k) for k, (s, e, _, _) in enumerate(rows)]).astype(np.int64)
    return chunk_of, np.array(rows, np.int64).reshape(-1, 4)


def _topology(chunks: np.ndarray, chunk_of: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """The kernel's int64 table: header [chunks C, groups NG, pairs P, 0], C chunk rows, NG self-pair groups
    [chunk a, chunk b, first pair row, end pair row] (pairs sorted by chunk pair), then the P pairs [i, j, 0, 0]."""
    a, b = chunk_of[pairs[:, 0]], chunk_of[pairs[:, 1]]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((hi, lo))
    pairs, lo, hi = pairs[order], lo[order], hi[order]
    starts = np.flatnonzero(np.r_[True, (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])]) if len(pairs) else np.zeros(0, int)
    ends = np.r_[starts[1:], len(pairs)].astype(np.int64)
    C, NG = len(chunks), len(starts)
    base = 1 + C + NG
    topo = np.zeros((base + len(pairs), 4), np.int64)
    topo[0, :3] = C, NG, len(pairs)
    topo[1:1 + C] = chunks
    topo[1 + C:base, 0], topo[1 + C:base, 1] = lo[starts], hi[starts]
    topo[1 + C:base, 2], topo[1 + C:base, 3] = base + starts, base + ends
    topo[base:, :2] = pairs
    return topo


class CollisionKernel:
    """The robot's chain, geoms and self pairs plus an obstacle table, classified in numba.

    Obstacle rows are coal shapes (as the checker's GeometryModel holds them); ``place`` moves one row in
    O(1). Margins are floored at ``min_margin_m`` (the checker passes MIN_SECURITY_MARGIN_M), as coal's
    requests are. Not thread-safe for concurrent edits; classification itself only reads the arrays.
    """

    def __init__(self, robot, self_pairs: Sequence[tuple[int, int]] = (), *, margin_m: float, self_margin_m: float,
                 min_margin_m: float = 0.0, band_m: float = BAND_M):
        if not (0.0 < band_m < 1e-3):
            raise ValueError(f"band_m: expected a small positive band, got {band_m!r}")
        self.nq = int(robot.model.nq)
        chain, A = _chain_rows(robot.model)
        self._chain = np.ascontiguousarray(chain)
        self._geo = np.ascontiguousarray(_geom_rows(robot, A))
        self._prm = np.array([max(min_margin_m, margin_m), max(min_margin_m, self_margin_m), band_m])
        self._obs = np.zeros((0, _OB))
        self._chunk_of, self._chunk_rows = _chunks(self._chain, self._geo)
        self.set_self_pairs(self_pairs)

    @property
    def band_m(self) -> float:
        return float(self._prm[2])

    @property
    def n_obstacles(self) -> int:
        return len(self._obs)

    def set_self_pairs(self, pairs: Sequence[tuple[int, int]]) -> None:
        """Self-collision pairs as geom indices into ``robot.geometry_model()``."""
        P = np.asarray(list(pairs), np.int64).reshape(-1, 2)
        if len(P) and (P.min() < 0 or P.max() >= len(self._geo)):
            raise ValueError("self_pairs: geom index out of range")
        self._pairs = P
        self._topo = _topology(self._chunk_rows, self._chunk_of, P)

    def set_obstacles(self, rows: Sequence[np.ndarray]) -> None:
        """Replace the obstacle table (rows from ``obstacle_row``, in the caller's slot order)."""
        self._obs = np.ascontiguousarray(np.array(list(rows), float).reshape(-1, _OB))

    def place(self, slot: int, rotation, translation) -> None:
        """Move obstacle ``slot`` (a box, sphere or cylinder) to a new pose: O(1), no rebuild."""
        row = self._obs[slot]
        if int(row[0]) not in (BOX, SPHERE, CYLINDER):
            raise ValueError(f"slot {slot}: only primitive obstacles can be placed")
        row[2:5] = np.asarray(translation, float)
        row[5:14] = np.asarray(rotation, float).reshape(-1)

    def _Q(self, Q) -> np.ndarray:
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise ValueError(f"Q: expected shape (N, {self.nq}), got {Q.shape}")
        return Q if Q.flags.writeable else Q.copy()  # the compiled signatures take writeable arrays

    def state(self, q: np.ndarray) -> int:
        """VALID, INVALID or UNDECIDED for one configuration (a float64 vector of nq finite angles)."""
        try:
            s = _classify_one(q, self._chain, self._geo, self._obs, self._topo, self._prm)
        except TypeError:  # read-only, non-contiguous or not float64: a fresh array matches the signature
            q = np.array(q, dtype=np.float64)
            if q.ndim != 1:
                raise ValueError(f"q: expected a vector of {self.nq} joint angles, got shape {q.shape}") from None
            s = _classify_one(q, self._chain, self._geo, self._obs, self._topo, self._prm)
        if s < 0:
            raise ValueError("q: expected finite joint angles")
        return s

    def classify(self, Q) -> np.ndarray:
        """(N,) int8 states of the rows of Q."""
        Q = self._Q(Q)
        out = np.empty(len(Q), np.int8)
        _classify(Q, self._chain, self._geo, self._obs, self._topo, self._prm, out)
        return out

    def scan(self, Q) -> tuple[int, np.ndarray]:
        """(first INVALID row or -1, UNDECIDED rows before it): the early-exit pass of a segment check."""
        Q = self._Q(Q)
        und = np.empty(len(Q) + 1, np.int64)
        first = int(_scan(Q, self._chain, self._geo, self._obs, self._topo, self._prm, und))
        return first, und[: int(np.argmax(und < 0))]

    def segment_rows(self, qa, qb, resolution_rad: float) -> np.ndarray:
        """(steps + 1, nq) check configurations of qa -> qb in far-end-first order, built in one compiled call (the
        per-segment numpy work of a motion check cost several times the check itself)."""
        return _segment_rows(np.ascontiguousarray(qa, np.float64), np.ascontiguousarray(qb, np.float64),
                             float(resolution_rad))

    def geom_frames(self, Q) -> np.ndarray:
        """(N, G, 12) world [translation, row-major rotation] of every robot geom for the rows of Q, by the kernel's
        forward kinematics in one compiled loop (the swept-volume index needs them for every check configuration:
        pinocchio's per-configuration calls cost ~40 us, this ~1 us). Releases the GIL."""
        Q = self._Q(Q)
        out = np.empty((len(Q), len(self._geo), 12))
        _fk_batch(Q, self._chain, self._geo, self._topo, out)
        return out

    def geom_poses(self, q) -> np.ndarray:
        """(G, 4, 4) world poses of the robot geoms by the kernel's own forward kinematics (for tests)."""
        W = _fk_py(np.ascontiguousarray(q, np.float64), self._chain, self._geo, self._topo)
        H = np.tile(np.eye(4), (len(W), 1, 1))
        H[:, :3, :3] = W[:, 4:13].reshape(-1, 3, 3)
        H[:, :3, 3] = W[:, 1:4]
        return H


@nb.njit(cache=True)
def _fk_py(q, chain, geo, topo):
    W, J, V = _scratch(chain, geo, topo)
    _fk(q, chain, geo, W, J, V, True)
    return W


@nb.njit(cache=True, nogil=True)
def _fk_batch(Q, chain, geo, topo, out):
    W, J, V = _scratch(chain, geo, topo)
    for s in range(Q.shape[0]):
        _fk(Q[s], chain, geo, W, J, V, True)
        for g in range(W.shape[0]):
            for c in range(12):
                out[s, g, c] = W[g, 1 + c]


# ------------------------------------------------------------------------------------------ benchmark


def _best(f, repeats: int) -> float:
    """Least wall time of ``repeats`` calls: on a shared machine the minimum of short runs is the cost itself."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def benchmark(scene_path: str | None = None, n: int = 20000, seed: int = 0, clutter: int = 0,
              repeats: int = 30) -> dict[str, float]:
    """Kernel path vs the coal-only path on one scene (default ``scenes/wam_table.toml``), in this process.

    ``clutter`` > 0 adds that many random boxes, spheres and cylinders around the arm to the scene's static
    obstacles. ``coal_fraction`` (share of the ``n`` random configurations coal had to confirm) and
    ``valid_fraction`` come from all of them; times are the least over ``repeats`` short runs, in microseconds:
    per configuration batched (``kernel_us``: the kernel alone; ``is_valid_batch_us``: kernel + coal for the
    undecided; 2000 configurations a run), per single ``is_valid`` call, per configuration of the coal-only path
    (the checker before the kernel), and per segment check of 0.05 rad steps from a valid configuration
    (``all_valid`` vs coal with early exit). ``speedup`` = coal-only / ``is_valid_batch``.
    """
    from pathlib import Path

    from ..robot import load_robot
    from ..scene import load_scene
    from .checker import CollisionChecker

    scene = load_scene(scene_path or Path(__file__).resolve().parents[2] / "scenes" / "wam_table.toml")
    robot = load_robot(scene)
    checker = CollisionChecker(robot, scene)  # a Scene: its obstacles and margin
    if clutter:
        checker = CollisionChecker(robot, list(scene.static) + random_clutter(clutter, seed), scene.movable,
                                   margin_m=checker.margin_m, allowed_self_pairs=checker.allowed_self_pairs)
    rng = np.random.default_rng(seed)
    lim = robot.limits
    Q = rng.uniform(lim.position_lower, lim.position_upper, (max(n, 2000), robot.model.nq))
    kernel = checker.kernel
    states = kernel.classify(Q)
    if not np.array_equal(checker._coal_valid_batch(Q[:2000]), checker.is_valid_batch(Q[:2000])):
        raise AssertionError("the kernel path and coal disagree")
    B, S, C = Q[:2000], Q[:500], Q[:300]
    t_kernel = _best(lambda: kernel.classify(B), repeats) / len(B)
    t_batch = _best(lambda: checker.is_valid_batch(B), repeats) / len(B)
    t_single = _best(lambda: [checker.is_valid(q) for q in S], repeats) / len(S)
    t_coal = _best(lambda: checker._coal_valid_batch(C), max(1, repeats // 6)) / len(C)
    starts = Q[:400][checker.is_valid_batch(Q[:400])][:50]
    segs = []
    for a in starts:
        b = a + np.clip(rng.normal(0, 0.3, a.shape), -0.5, 0.5)
        segs.append(np.linspace(a, b, int(np.ceil(np.abs(b - a).max() / 0.05)) + 1))
    t_seg = _best(lambda: [checker.all_valid(X) for X in segs], repeats) / len(segs)
    t_seg_coal = _best(lambda: [all(checker._coal_valid(q) for q in X) for X in segs], max(1, repeats // 6)) / len(segs)
    us = 1e6
    return {"configs": float(len(Q)), "obstacles": float(kernel.n_obstacles), "kernel_us": t_kernel * us,
            "is_valid_batch_us": t_batch * us, "is_valid_us": t_single * us, "coal_us": t_coal * us,
            "coal_fraction": float(np.mean(states == UNDECIDED)), "valid_fraction": float(np.mean(states == VALID)),
            "speedup": t_coal / t_batch, "segment_samples": float(np.mean([len(X) for X in segs])),
            "segment_us": t_seg * us, "segment_coal_us": t_seg_coal * us}


def random_clutter(count: int, seed: int) -> list:
    """Random boxes, spheres and cylinders (in turn) around the arm: centres within ~1 m of the shoulder."""
    from ..scene import Box, Cylinder, Sphere

    rng = np.random.default_rng(seed)
    out: list[Box | Sphere | Cylinder] = []
    for i in range(count):
        centre = np.array([0.0, 0.0, 1.1]) + rng.uniform([-0.9, -0.9, -0.5], [0.9, 0.9, 0.7])
        if np.linalg.norm(centre[:2]) < 0.2:
            centre[:2] += 0.3
        wxyz = rng.normal(size=4)
        wxyz /= np.linalg.norm(wxyz)
        kind = i % 3
        if kind == 0:
            out.append(Box(f"clutter_b{i}", tuple(rng.uniform(0.05, 0.3, 3)), tuple(centre), tuple(wxyz)))
        elif kind == 1:
            out.append(Sphere(f"clutter_s{i}", float(rng.uniform(0.04, 0.15)), tuple(centre)))
        else:
            out.append(Cylinder(f"clutter_c{i}", float(rng.uniform(0.03, 0.12)), float(rng.uniform(0.1, 0.4)),
                                tuple(centre), tuple(wxyz)))
    return out

