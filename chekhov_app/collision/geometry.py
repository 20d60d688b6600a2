"""Pure geometry kernels shared by the collision kernel and the swept-volume index (numba, scalars and tuples).

Moved verbatim from chekhov_app/roadmap/index.py so that chekhov_app.collision can use them without importing
the roadmap package (which imports the collision package: a cycle, and ~2 s of imports). The index re-imports
every name from here. States are FREE / HIT / UNDECIDED; geom kinds CAPSULE / CYLINDER / BOX / OTHER.

Note: numba's on-disk cache does not track calls across modules; a cached caller elsewhere keeps its old
inlined copy when a kernel here changes (clear __pycache__ after editing this file).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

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


def box_tuple(position, wxyz, size) -> tuple:
    """A box as the 15-tuple the kernels take: centre, rotation (row-major, columns = box axes), half extents."""
    return _box_tuple(np.array(position, dtype=np.float64), _rotation(float(wxyz[0]), float(wxyz[1]), float(wxyz[2]),
                      float(wxyz[3])), 0.5 * np.array(size, dtype=np.float64))
