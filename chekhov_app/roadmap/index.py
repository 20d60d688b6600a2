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

from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np
import pinocchio as pin

VOXEL_M = 0.10
CONFIGS_PER_CHUNK = 4
SUB = 3
"""Each voxel is split into SUB^3 sub-cells; an index entry records which ones its capsules may reach (<= 32)."""
SUB3 = SUB ** 3
BAND_M = 1e-6
"""Half-width [m] of the undecided band around radius + margin; covers float32 storage and coal's tolerance."""

FREE, HIT, UNDECIDED = 0, 1, 2


# ------------------------------------------------------------------------------------------ robot geoms

CAPSULE, CYLINDER, BOX, OTHER = 0, 1, 2, 3
"""Geom kinds: a capsule is its own bounding capsule; cylinders and boxes get an exact convex test; others coal."""


@dataclass(frozen=True, eq=False)
class GeomTable:
    """Per robot collision geom: its bounding capsule (local segment + radius), kind, exact extents, inner capsule.

    ``half``: box half extents ordered (along the capsule axis, along ``local_axis2``, along their cross
    product); cylinder (half length, radius, 0). The inner capsule lies inside the geom, on the bounding
    capsule's axis scaled by ``inner_scale`` about its middle, radius ``inner_radius``; closer than the margin
    to it is a definite hit.
    """

    names: tuple[str, ...]
    local_a: np.ndarray  # (G, 3)
    local_b: np.ndarray  # (G, 3)
    local_axis2: np.ndarray  # (G, 3) a box's second axis in its frame (zero for other kinds)
    radius: np.ndarray  # (G,)
    kind: np.ndarray  # (G,) int8
    half: np.ndarray  # (G, 3)
    inner_scale: np.ndarray  # (G,)
    inner_radius: np.ndarray  # (G,)
    fixed: np.ndarray  # (G,) bool: attached to the universe joint, the same at every configuration

    @classmethod
    def of(cls, robot) -> "GeomTable":
        gm = robot.geometry_model()
        rows = [_local_geom(g.geometry) for g in gm.geometryObjects]

        def col(i, dtype=float):
            return np.array([r[i] for r in rows], dtype)

        return cls(tuple(g.name for g in gm.geometryObjects), col(0).reshape(-1, 3), col(1).reshape(-1, 3),
                   col(2).reshape(-1, 3), col(3), col(4, np.int8), col(5).reshape(-1, 3), col(6), col(7),
                   np.array([g.parentJoint == 0 for g in gm.geometryObjects], bool))


def _local_geom(geometry) -> tuple:
    """(a, b, axis2, radius, kind, half, inner_scale, inner_radius) of a geom in its own frame."""
    import coal

    zero = np.zeros(3)
    if isinstance(geometry, coal.Capsule):
        h, r = float(geometry.halfLength), float(geometry.radius)
        return np.array([0, 0, -h]), np.array([0, 0, h]), zero, r, CAPSULE, np.array([h, r, 0.0]), 1.0, r
    if isinstance(geometry, coal.Cylinder):
        h, r = float(geometry.halfLength), float(geometry.radius)
        rho = min(r, h)  # the capsule of radius rho on the axis, shortened by rho at each end, is inside
        return (np.array([0, 0, -h]), np.array([0, 0, h]), zero, r, CYLINDER, np.array([h, r, 0.0]),
                (h - rho) / h if h > 0 else 0.0, rho)
    geometry.computeLocalAABB()
    bb = geometry.aabb_local
    lo, hi = np.asarray(bb.min_, float), np.asarray(bb.max_, float)
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    axis = int(np.argmax(half))
    second, third = (axis + 1) % 3, (axis + 2) % 3
    a, b = centre.copy(), centre.copy()
    a[axis] -= half[axis]
    b[axis] += half[axis]
    radius = float(np.hypot(half[second], half[third]))
    if isinstance(geometry, coal.Box) and half[axis] > 0:
        rho = float(min(half[second], half[third]))
        axis2 = np.zeros(3)
        axis2[second] = 1.0
        return (a, b, axis2, radius, BOX, np.array([half[axis], half[second], half[third]]),
                (half[axis] - rho) / half[axis], rho)
    return a, b, zero, radius, OTHER, np.zeros(3), 0.0, 0.0  # bounding capsule only; coal decides the rest


def geom_capsules(robot, Q: np.ndarray) -> np.ndarray:
    """(S, G, 9) world [a xyz, b xyz, axis2 xyz] of the robot's G bounding capsules per configuration."""
    gm = robot.geometry_model()
    model = robot.model
    data = model.createData()
    gd = pin.GeometryData(gm)
    table = GeomTable.of(robot)
    Q = np.asarray(Q, float).reshape(-1, model.nq)
    G = len(table.names)
    H = np.empty((len(Q), G, 4, 4))
    for s, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, gm, gd)
        for g, M in enumerate(gd.oMg):
            H[s, g] = M.homogeneous
    R, t = H[:, :, :3, :3], H[:, :, :3, 3]
    out = np.empty((len(Q), G, 9))
    out[:, :, 0:3] = np.einsum("sgij,gj->sgi", R, table.local_a) + t
    out[:, :, 3:6] = np.einsum("sgij,gj->sgi", R, table.local_b) + t
    out[:, :, 6:9] = np.einsum("sgij,gj->sgi", R, table.local_axis2)
    return out


# ------------------------------------------------------------------------------------------ geometry kernels
#
# Hot kernels take scalars and tuples only: a numba call that passes arrays pays reference counting on every
# array (measured ~0.1-0.2 us per call here), more than the geometry itself. A box travels as the 15-tuple
# B = (centre xyz, rotation row-major (columns = box axes in world), half extents xyz).


@nb.njit(cache=True)
def _axis_d2(x, h):
    if x > h:
        return (x - h) * (x - h)
    if x < -h:
        return (x + h) * (x + h)
    return 0.0


@nb.njit(cache=True)
def _piece_min(lo, hi, a0, a1, a2, d0, d1, d2, h0, h1, h2):
    """Min over t in [lo, hi] of the squared segment-box distance, on a piece where no coordinate crosses a face."""
    if hi <= lo:
        t = lo
    else:
        tm = 0.5 * (lo + hi)
        num = 0.0
        den = 0.0
        x = a0 + tm * d0
        if x > h0:
            num += (a0 - h0) * d0
            den += d0 * d0
        elif x < -h0:
            num += (a0 + h0) * d0
            den += d0 * d0
        x = a1 + tm * d1
        if x > h1:
            num += (a1 - h1) * d1
            den += d1 * d1
        elif x < -h1:
            num += (a1 + h1) * d1
            den += d1 * d1
        x = a2 + tm * d2
        if x > h2:
            num += (a2 - h2) * d2
            den += d2 * d2
        elif x < -h2:
            num += (a2 + h2) * d2
            den += d2 * d2
        t = lo if den <= 0.0 else min(hi, max(lo, -num / den))
    return _axis_d2(a0 + t * d0, h0) + _axis_d2(a1 + t * d1, h1) + _axis_d2(a2 + t * d2, h2)


@nb.njit(cache=True)
def _crossing(a, d, f):
    """t in (0, 1) where a + t d = f, else 1 (a zero-length piece at the end)."""
    if d == 0.0:
        return 1.0
    t = (f - a) / d
    return t if 0.0 < t < 1.0 else 1.0


@nb.njit(cache=True)
def seg_box_dist2(a0, a1, a2, d0, d1, d2, h0, h1, h2):
    """Exact squared distance from the segment a + t d, t in [0, 1], to the box |x_i| <= h_i (box frame).

    The squared distance is convex and piecewise quadratic in t, with pieces bounded by the t where a
    coordinate crosses a slab face (six at most, sorted by a network); each piece's minimum is in closed form.
    """
    u0, u1 = _crossing(a0, d0, h0), _crossing(a0, d0, -h0)
    u2, u3 = _crossing(a1, d1, h1), _crossing(a1, d1, -h1)
    u4, u5 = _crossing(a2, d2, h2), _crossing(a2, d2, -h2)
    u0, u5 = min(u0, u5), max(u0, u5)
    u1, u3 = min(u1, u3), max(u1, u3)
    u2, u4 = min(u2, u4), max(u2, u4)
    u1, u2 = min(u1, u2), max(u1, u2)
    u3, u4 = min(u3, u4), max(u3, u4)
    u0, u3 = min(u0, u3), max(u0, u3)
    u2, u5 = min(u2, u5), max(u2, u5)
    u0, u1 = min(u0, u1), max(u0, u1)
    u2, u3 = min(u2, u3), max(u2, u3)
    u4, u5 = min(u4, u5), max(u4, u5)
    u1, u2 = min(u1, u2), max(u1, u2)
    u3, u4 = min(u3, u4), max(u3, u4)
    best = _piece_min(0.0, u0, a0, a1, a2, d0, d1, d2, h0, h1, h2)
    best = min(best, _piece_min(u0, u1, a0, a1, a2, d0, d1, d2, h0, h1, h2))
    best = min(best, _piece_min(u1, u2, a0, a1, a2, d0, d1, d2, h0, h1, h2))
    best = min(best, _piece_min(u2, u3, a0, a1, a2, d0, d1, d2, h0, h1, h2))
    best = min(best, _piece_min(u3, u4, a0, a1, a2, d0, d1, d2, h0, h1, h2))
    best = min(best, _piece_min(u4, u5, a0, a1, a2, d0, d1, d2, h0, h1, h2))
    return min(best, _piece_min(u5, 1.0, a0, a1, a2, d0, d1, d2, h0, h1, h2))


@nb.njit(cache=True)
def _to_box(x, y, z, B):
    """World point -> coordinates in box B's frame."""
    px, py, pz = x - B[0], y - B[1], z - B[2]
    return (B[3] * px + B[6] * py + B[9] * pz, B[4] * px + B[7] * py + B[10] * pz,
            B[5] * px + B[8] * py + B[11] * pz)


@nb.njit(cache=True)
def _dir_to_box(x, y, z, B):
    return B[3] * x + B[6] * y + B[9] * z, B[4] * x + B[7] * y + B[10] * z, B[5] * x + B[8] * y + B[11] * z


@nb.njit(cache=True)
def _separated(a0, a1, a2, b0, b1, b2, h0, h1, h2, far):
    """A separating axis (box faces, segment direction x box axes) proves segment [a, b] (box frame) farther
    than ``far`` from the box."""
    if (min(a0, b0) > h0 + far or max(a0, b0) < -h0 - far or min(a1, b1) > h1 + far or max(a1, b1) < -h1 - far
            or min(a2, b2) > h2 + far or max(a2, b2) < -h2 - far):
        return True
    d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
    far2 = far * far
    sep = abs(d1 * a2 - d2 * a1) - h1 * abs(d2) - h2 * abs(d1)
    if sep > 0.0 and sep * sep > far2 * (d1 * d1 + d2 * d2):
        return True
    sep = abs(d2 * a0 - d0 * a2) - h0 * abs(d2) - h2 * abs(d0)
    if sep > 0.0 and sep * sep > far2 * (d0 * d0 + d2 * d2):
        return True
    sep = abs(d0 * a1 - d1 * a0) - h0 * abs(d1) - h1 * abs(d0)
    return sep > 0.0 and sep * sep > far2 * (d0 * d0 + d1 * d1)


@nb.njit(cache=True)
def _capsule_near(ax, ay, az, bx, by, bz, B, far):
    """False when a separating axis proves segment [a, b] (world) farther than ``far`` from box B (cheap cull)."""
    a0, a1, a2 = _to_box(ax, ay, az, B)
    b0, b1, b2 = _to_box(bx, by, bz, B)
    return not _separated(a0, a1, a2, b0, b1, b2, B[12], B[13], B[14], far)


@nb.njit(cache=True)
def _capsule_state(ax, ay, az, bx, by, bz, B, reach, exact, band):
    """FREE / HIT / UNDECIDED for segment [a, b] (world) with radius + margin = ``reach`` against box B.

    ``exact`` false: only FREE or UNDECIDED (a bounding capsule cannot prove a hit).
    """
    h0, h1, h2 = B[12], B[13], B[14]
    a0, a1, a2 = _to_box(ax, ay, az, B)
    b0, b1, b2 = _to_box(bx, by, bz, B)
    far = reach + band
    if _separated(a0, a1, a2, b0, b1, b2, h0, h1, h2, far):
        return FREE
    near = reach - band
    near2 = near * near if near > 0.0 else -1.0
    if exact and (_axis_d2(a0, h0) + _axis_d2(a1, h1) + _axis_d2(a2, h2) < near2
                  or _axis_d2(b0, h0) + _axis_d2(b1, h1) + _axis_d2(b2, h2) < near2):
        return HIT
    d2 = seg_box_dist2(a0, a1, a2, b0 - a0, b1 - a1, b2 - a2, h0, h1, h2)
    if d2 > far * far:
        return FREE
    if exact and d2 < near2:
        return HIT
    return UNDECIDED


@nb.njit(cache=True)
def _inexact_state(ax, ay, az, bx, by, bz, vx, vy, vz, kind, g0, g1, g2, iscale, irad, B, margin, band):
    """A box or cylinder geom (bounding capsule [a, b], box second axis v, extents g) whose bounding capsule is
    near box B: inner capsule for a quick hit, then the exact test; other shapes stay UNDECIDED (coal)."""
    ax, ay, az = np.float64(ax), np.float64(ay), np.float64(az)
    bx, by, bz = np.float64(bx), np.float64(by), np.float64(bz)
    if irad > 0.0:
        mx, my, mz = 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)
        hx, hy, hz = 0.5 * iscale * (bx - ax), 0.5 * iscale * (by - ay), 0.5 * iscale * (bz - az)
        if _capsule_state(mx - hx, my - hy, mz - hz, mx + hx, my + hy, mz + hz, B, irad + margin, True,
                          band) == HIT:
            return HIT
    if kind == BOX:
        return _box_state(ax, ay, az, bx, by, bz, np.float64(vx), np.float64(vy), np.float64(vz), g0, g1, g2, B,
                          margin, band)
    if kind == CYLINDER:
        return _cylinder_state(ax, ay, az, bx, by, bz, g0, g1, B, margin, band)
    return UNDECIDED


@nb.njit(cache=True)
def _edges_vs_box(X, Y, near2):
    """Least squared distance from the 12 edges of box X to box Y (tuples as B), stopping early below ``near2``."""
    best = np.inf
    for e in range(3):  # edges parallel to axis e
        f, g = (e + 1) % 3, (e + 2) % 3
        ux, uy, uz = X[3 + e], X[6 + e], X[9 + e]
        dx, dy, dz = 2.0 * X[12 + e] * ux, 2.0 * X[12 + e] * uy, 2.0 * X[12 + e] * uz
        d0, d1, d2 = _dir_to_box(dx, dy, dz, Y)
        for k in range(4):
            sf = X[12 + f] if k & 1 else -X[12 + f]
            sg = X[12 + g] if k & 2 else -X[12 + g]
            px = X[0] - 0.5 * dx + sf * X[3 + f] + sg * X[3 + g]
            py = X[1] - 0.5 * dy + sf * X[6 + f] + sg * X[6 + g]
            pz = X[2] - 0.5 * dz + sf * X[9 + f] + sg * X[9 + g]
            a0, a1, a2 = _to_box(px, py, pz, Y)
            best = min(best, seg_box_dist2(a0, a1, a2, d0, d1, d2, Y[12], Y[13], Y[14]))
            if best < near2:
                return best
    return best


@nb.njit(cache=True)
def _box_state(ax, ay, az, bx, by, bz, vx, vy, vz, h0, h1, h2, B, margin, band):
    """Exact box geom vs box B: a vertex inside for a quick hit, separating axes for a quick FREE, then the
    exact distance of two boxes.

    The geom box is centred between a and b, first axis along b - a, second along v (made orthonormal; float32
    storage), third their cross product. Two boxes' distance is the least distance from an edge of either one
    to the other box (a closest pair, or a point of their intersection, always lies on an edge of one of
    them), so 24 exact segment-box distances decide it.
    """
    mx, my, mz = 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)
    ux, uy, uz = bx - ax, by - ay, bz - az
    n = np.sqrt(ux * ux + uy * uy + uz * uz)
    if n < 1e-12:
        return UNDECIDED
    ux, uy, uz = ux / n, uy / n, uz / n
    dv = ux * vx + uy * vy + uz * vz
    vx, vy, vz = vx - dv * ux, vy - dv * uy, vz - dv * uz
    n = np.sqrt(vx * vx + vy * vy + vz * vz)
    if n < 1e-6:
        return UNDECIDED
    vx, vy, vz = vx / n, vy / n, vz / n
    wx, wy, wz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    A = (mx, my, mz, ux, vx, wx, uy, vy, wy, uz, vz, wz, h0, h1, h2)
    far = margin + band
    near = margin - band
    near2 = near * near if near > 0.0 else -1.0
    for k in range(8):  # a vertex within the margin: hit
        sx = h0 if k & 1 else -h0
        sy = h1 if k & 2 else -h1
        sz = h2 if k & 4 else -h2
        l0, l1, l2 = _to_box(mx + sx * ux + sy * vx + sz * wx, my + sx * uy + sy * vy + sz * wy,
                             mz + sx * uz + sy * vz + sz * wz, B)
        if _axis_d2(l0, B[12]) + _axis_d2(l1, B[13]) + _axis_d2(l2, B[14]) < near2:
            return HIT
    # separating axes: 3 + 3 face normals and 9 edge cross products, each a lower bound on the distance
    tx, ty, tz = B[0] - mx, B[1] - my, B[2] - mz
    for k in range(15):
        if k < 3:
            lx, ly, lz = A[3 + k], A[6 + k], A[9 + k]
        elif k < 6:
            lx, ly, lz = B[k], B[3 + k], B[6 + k]
        else:
            i, j = (k - 6) // 3, (k - 6) % 3
            lx = A[6 + i] * B[9 + j] - A[9 + i] * B[6 + j]
            ly = A[9 + i] * B[3 + j] - A[3 + i] * B[9 + j]
            lz = A[3 + i] * B[6 + j] - A[6 + i] * B[3 + j]
        nl = np.sqrt(lx * lx + ly * ly + lz * lz)
        if nl < 1e-9:
            continue
        ra = (h0 * abs(lx * ux + ly * uy + lz * uz) + h1 * abs(lx * vx + ly * vy + lz * vz)
              + h2 * abs(lx * wx + ly * wy + lz * wz))
        rb = (B[12] * abs(lx * B[3] + ly * B[6] + lz * B[9]) + B[13] * abs(lx * B[4] + ly * B[7] + lz * B[10])
              + B[14] * abs(lx * B[5] + ly * B[8] + lz * B[11]))
        if (abs(lx * tx + ly * ty + lz * tz) - ra - rb) / nl > far:
            return FREE
    d2 = _edges_vs_box(A, B, near2)
    if d2 >= near2:
        d2 = min(d2, _edges_vs_box(B, A, near2))
    if d2 < near2:
        return HIT
    if d2 > far * far:
        return FREE
    return UNDECIDED


@nb.njit(cache=True)
def _cylinder_state(ax, ay, az, bx, by, bz, hl, r, B, margin, band):
    """Exact cylinder geom (axis a -> b, half length hl, radius r) vs box B: alternating projections between
    the two, decided by certified bounds on the distance.

    Every iterate gives a point pair (upper bound |q - p|) and a direction n, whose slab between the two
    supports is a lower bound; slow or failed convergence can only leave the geom UNDECIDED, never decide it
    wrongly.
    """
    mx, my, mz = 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)
    ux, uy, uz = bx - ax, by - ay, bz - az
    nu = np.sqrt(ux * ux + uy * uy + uz * uz)
    if nu < 1e-12:
        return UNDECIDED
    ux, uy, uz = ux / nu, uy / nu, uz / nu
    h0, h1, h2 = B[12], B[13], B[14]
    px, py, pz = mx, my, mz
    for it in range(64):
        # q: projection of p onto the obstacle box
        l0, l1, l2 = _to_box(px, py, pz, B)
        l0, l1, l2 = min(h0, max(-h0, l0)), min(h1, max(-h1, l1)), min(h2, max(-h2, l2))
        qx = B[0] + B[3] * l0 + B[4] * l1 + B[5] * l2
        qy = B[1] + B[6] * l0 + B[7] * l1 + B[8] * l2
        qz = B[2] + B[9] * l0 + B[10] * l1 + B[11] * l2
        # p: projection of q onto the cylinder (axial clamp, radial clamp)
        e0, e1, e2 = qx - mx, qy - my, qz - mz
        t = e0 * ux + e1 * uy + e2 * uz
        tc = min(hl, max(-hl, t))
        r0, r1, r2 = e0 - t * ux, e1 - t * uy, e2 - t * uz
        nr = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        sc = 1.0 if nr <= r else r / nr
        px, py, pz = mx + tc * ux + sc * r0, my + tc * uy + sc * r1, mz + tc * uz + sc * r2
        dx, dy, dz = qx - px, qy - py, qz - pz
        upper = np.sqrt(dx * dx + dy * dy + dz * dz)
        if upper < margin - band:
            return HIT
        if upper <= 1e-300:
            return UNDECIDED  # touching with a margin below the band: leave it to coal
        n0, n1, n2 = dx / upper, dy / upper, dz / upper
        # lower bound: min over the obstacle of <n, x>  -  max over the cylinder of <n, y>
        lo_b = (n0 * B[0] + n1 * B[1] + n2 * B[2] - h0 * abs(n0 * B[3] + n1 * B[6] + n2 * B[9])
                - h1 * abs(n0 * B[4] + n1 * B[7] + n2 * B[10]) - h2 * abs(n0 * B[5] + n1 * B[8] + n2 * B[11]))
        nu_ = n0 * ux + n1 * uy + n2 * uz
        hi_a = n0 * mx + n1 * my + n2 * mz + hl * abs(nu_) + r * np.sqrt(max(0.0, 1.0 - nu_ * nu_))
        lower = lo_b - hi_a
        if lower > margin + band:
            return FREE
        if upper - lower < 0.5 * band:  # converged inside the band
            return UNDECIDED
    return UNDECIDED


@nb.njit(cache=True)
def _geom_state(ax, ay, az, bx, by, bz, vx, vy, vz, kind, radius, g0, g1, g2, iscale, irad, B, margin, band):
    """State of one geom from its bounding capsule [a, b] (and a box geom's second axis v)."""
    exact = kind == CAPSULE
    st = _capsule_state(ax, ay, az, bx, by, bz, B, radius + margin, exact, band)
    if st != UNDECIDED or exact:
        return st
    return _inexact_state(ax, ay, az, bx, by, bz, vx, vy, vz, kind, g0, g1, g2, iscale, irad, B, margin, band)


@nb.njit(cache=True)
def _box_tuple(c, R, h):
    return (c[0], c[1], c[2], R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2],
            h[0], h[1], h[2])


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
def _query(B, margin, band, origin, voxel, dims, voxel_offsets, ent_key, ent_bm, chunk_offsets, chunk_caps, seg_chunks,
           seg_pair, pair_segs, caps, axis2, gp, exact_bits):
    """(blocked pair ids ascending, undecided configuration ids ascending) for the moving geoms.

    Scan: every voxel whose cube touches the box visits its entries. An entry whose exact capsule provably comes
    within the margin (centre-to-capsule distance plus the centre's signed distance to the box) blocks its pair
    outright; any other entry with a sub-cell touching the box ORs its chunk bits and geom mask into its
    segment. Then per marked segment of a pair not yet blocked -- capsule geoms over all segments first (cheap,
    and they decide most pairs), then boxes and cylinders -- each masked geom's marked chunks: chunk capsule
    first, then configuration by configuration, until the first hit.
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
                    if bits & np.uint32(1) and _capsule_near(
                            chunk_caps[g, ch, 0], chunk_caps[g, ch, 1], chunk_caps[g, ch, 2], chunk_caps[g, ch, 3],
                            chunk_caps[g, ch, 4], chunk_caps[g, ch, 5], B, chunk_caps[g, ch, 6] + margin + band):
                        for s in range(chunk_offsets[ch], chunk_offsets[ch + 1]):
                            st = _capsule_state(caps[g, s, 0], caps[g, s, 1], caps[g, s, 2], caps[g, s, 3],
                                                caps[g, s, 4], caps[g, s, 5], B, reach, exact, band)
                            if st == UNDECIDED and not exact:
                                st = _inexact_state(caps[g, s, 0], caps[g, s, 1], caps[g, s, 2], caps[g, s, 3],
                                                    caps[g, s, 4], caps[g, s, 5], axis2[slot, s, 0], axis2[slot, s, 1],
                                                    axis2[slot, s, 2], kind, gp[g, 2], gp[g, 3], gp[g, 4], gp[g, 5],
                                                    gp[g, 6], B, margin, band)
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
    keep = 0
    for u in range(n_und):  # drop configurations of pairs a later hit already blocked
        if blocked[seg_pair[_chunk_of(seg_chunks, _chunk_of(chunk_offsets, und[u]))]] == 0:
            und[keep] = und[u]
            keep += 1
    return np.flatnonzero(blocked), np.unique(und[:keep])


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


@nb.njit(cache=True)
def _rotation(w, x, y, z):
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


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
def _seg_dist2(px, py, pz, ax, ay, az, bx, by, bz):
    """Squared distance from point p to segment [a, b]."""
    ab0, ab1, ab2 = bx - ax, by - ay, bz - az
    ap0, ap1, ap2 = px - ax, py - ay, pz - az
    den = ab0 * ab0 + ab1 * ab1 + ab2 * ab2
    t = 0.0
    if den > 0:
        t = min(1.0, max(0.0, (ap0 * ab0 + ap1 * ab1 + ap2 * ab2) / den))
    d0, d1, d2 = ap0 - t * ab0, ap1 - t * ab1, ap2 - t * ab2
    return d0 * d0 + d1 * d1 + d2 * d2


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


@nb.njit(cache=True)
def _voxelize(caps32, radius, exact, chunk_offsets, origin, voxel, dims, pad):
    """Unique (voxel id, chunk id, geom mask, distance) entries: the voxels any capsule of the chunk reaches.

    A voxel is kept when the capsule inflated by ``pad`` (+1e-6 for float32) overlaps the voxel's cube (exact
    segment-box distance). Geom g sets bit min(g, 31) of the mask. The distance (uint8, mm, rounded up, 255 =
    none) is the least from the voxel centre to the surface of an exact capsule of the chunk there.
    """
    C, G = chunk_offsets.shape[0] - 1, caps32.shape[1]
    cap = C * 64 + 16
    vox = np.empty(cap, np.int64)
    chk = np.empty(cap, np.int32)
    msk = np.empty(cap, np.uint32)
    dst = np.empty(cap, np.uint8)
    oct_ = np.empty(cap, np.uint32)
    n = 0
    buf = np.empty(4096, np.int64)
    half_diag = 0.5 * voxel * np.sqrt(3.0) * (1.0 + 1e-9)
    hv = 0.5 * voxel
    sub = voxel / SUB
    half_sub = 0.5 * (SUB - 1)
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
                            if _seg_dist2(px, py, pz, a0, a1, a2, b0, b1, b2) > lim2:
                                continue  # cheap necessary condition first, then the exact capsule-cube test
                            if seg_box_dist2(a0 - px, a1 - py, a2 - pz, b0 - a0, b1 - a1, b2 - a2, hv, hv, hv) > reach2:
                                continue
                            if m >= buf.shape[0]:
                                nbuf = np.empty(buf.shape[0] * 2, np.int64)
                                nbuf[:m] = buf[:m]
                                buf = nbuf
                            dmm = 255
                            if exact[g]:  # capsule surface distance from the centre, in mm rounded up
                                dc = np.sqrt(_seg_dist2(px, py, pz, a0, a1, a2, b0, b1, b2)) - radius[g]
                                dmm = min(255, max(0, int(np.ceil(dc * 1000.0))))
                            cells = 0  # sub-cells the inflated capsule may reach (sphere around each sub-cell)
                            o = 0
                            for si in range(SUB):
                                ox = px + (si - half_sub) * sub
                                for sj in range(SUB):
                                    oy = py + (sj - half_sub) * sub
                                    for sk in range(SUB):
                                        oz = pz + (sk - half_sub) * sub
                                        if _seg_dist2(ox, oy, oz, a0, a1, a2, b0, b1, b2) <= olim2:
                                            cells |= 1 << o
                                        o += 1
                            vid = (i * dims[1] + j) * dims[2] + k  # key: voxel, geom, distance, sub-cells
                            buf[m] = ((vid * 32 + min(g, 31)) * 256 + dmm) * 2 ** SUB3 + cells
                            m += 1
        u = np.unique(buf[:m])
        if n + u.shape[0] > cap:
            cap = max(cap * 2, n + u.shape[0])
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
        for t in range(u.shape[0]):
            rest, octs = u[t] // 2 ** SUB3, u[t] % 2 ** SUB3
            vid, bit, dmm = rest // 8192, (rest // 256) % 32, rest % 256
            if n > 0 and chk[n - 1] == ch and vox[n - 1] == vid:
                msk[n - 1] |= np.uint32(1) << np.uint32(bit)
                dst[n - 1] = min(dst[n - 1], dmm)
                oct_[n - 1] |= octs
            else:
                vox[n] = vid
                chk[n] = ch
                msk[n] = np.uint32(1) << np.uint32(bit)
                dst[n] = dmm
                oct_[n] = octs
                n += 1
    return vox[:n], chk[:n], msk[:n], dst[:n], oct_[:n]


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


def _merge_entries(vox, chk, msk, dst, octs, seg_chunks, n_vox):
    """(voxel, chunk, mask, distance) entries -> voxel CSR of (segment, chunk bits, OR of masks, least distance)."""
    n_seg = max(1, len(seg_chunks) - 1)
    seg = np.repeat(np.arange(len(seg_chunks) - 1, dtype=np.int64), np.diff(seg_chunks))[chk]
    bits = np.left_shift(np.uint32(1), (chk - seg_chunks[seg]).astype(np.uint32))
    key = vox.astype(np.int64) * n_seg + seg
    order = np.argsort(key, kind="stable")
    key = key[order]
    offsets = np.zeros(n_vox + 1, np.int64)
    if not len(key):
        return (offsets, np.zeros(0, np.int32), np.zeros(0, np.uint32), np.zeros(0, np.uint32), np.zeros(0, np.uint8),
                np.zeros(0, np.uint32))
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    np.cumsum(np.bincount(key[starts] // n_seg, minlength=n_vox), out=offsets[1:])
    def union(a):
        return np.bitwise_or.reduceat(a[order], starts).astype(np.uint32)

    return (offsets, (key[starts] % n_seg).astype(np.int32), union(bits), union(msk),
            np.minimum.reduceat(dst[order], starts).astype(np.uint8), union(octs))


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
            vox, chk, msk, dst, octs = _voxelize(caps32, radius, table.kind[moving] == CAPSULE, chunk_offsets, lo,
                                                 float(voxel_m), dims, float(margin_m) + BAND_M)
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
        blocked, und = _query(B, margin_m, BAND_M, self.origin, self.voxel_m, self.dims, self.voxel_offsets,
                              self._ent_key, self._ent_bm, self.chunk_offsets, self.chunk_caps, self.seg_chunks, self.seg_pair, self.pair_segs,
                              self.caps, self.axis2, self.params, self._exact_bits)
        return QueryResult(blocked, und, fixed)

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


def box_tuple(position, wxyz, size) -> tuple:
    """A box as the 15-tuple the kernels take: centre, rotation (row-major, columns = box axes), half extents."""
    return _box_tuple(np.array(position, dtype=np.float64), _rotation(float(wxyz[0]), float(wxyz[1]), float(wxyz[2]),
                      float(wxyz[3])), 0.5 * np.array(size, dtype=np.float64))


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
