"""Swept-volume index: workspace voxels -> the edge check configurations whose robot volume touches them.

Leven & Hutchinson's occupation lists, kept per check configuration rather than per edge, so an obstacle first
yields only the configurations near it (a lookup), and coal then confirms just those against that one obstacle.
Each configuration contributes every voxel within reach of a bounding capsule of each robot collision geom,
inflated by the safety margin; a query covers the obstacle's world AABB. The capsules contain their geometry, so a configuration closer than the margin
to an obstacle is always a candidate: the index never misses an edge that a brute-force check at the same
configurations would block (tests/roadmap/test_index.py checks it against brute force).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
import pinocchio as pin

VOXEL_M = 0.10


def _bounding_capsule(geometry) -> tuple[np.ndarray, np.ndarray, float]:
    """Local segment endpoints and radius of a capsule that contains the geom (exact for capsules)."""
    import coal

    if isinstance(geometry, coal.Capsule):
        h, r = float(geometry.halfLength), float(geometry.radius)
        return np.array([0, 0, -h]), np.array([0, 0, h]), r
    if isinstance(geometry, coal.Cylinder):
        h, r = float(geometry.halfLength), float(geometry.radius)
        return np.array([0, 0, -h]), np.array([0, 0, h]), r
    geometry.computeLocalAABB()
    bb = geometry.aabb_local
    lo, hi = np.asarray(bb.min_, float), np.asarray(bb.max_, float)
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    axis = int(np.argmax(half))
    others = [i for i in range(3) if i != axis]
    a, b = centre.copy(), centre.copy()
    a[axis] -= half[axis]
    b[axis] += half[axis]
    return a, b, float(np.hypot(half[others[0]], half[others[1]]))


def geom_capsules(robot, Q: np.ndarray) -> np.ndarray:
    """(S, G, 7) world bounding capsules [a xyz, b xyz, radius] of the robot's G collision geoms per configuration."""
    gm = robot.geometry_model()
    model = robot.model
    data = model.createData()
    gd = pin.GeometryData(gm)
    local = [_bounding_capsule(g.geometry) for g in gm.geometryObjects]
    A = np.array([c[0] for c in local])
    B = np.array([c[1] for c in local])
    R = np.array([c[2] for c in local])
    out = np.empty((len(Q), len(local), 7))
    out[:, :, 6] = R
    for s, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, gm, gd)
        for g in range(len(local)):
            M = gd.oMg[g]
            out[s, g, 0:3] = M.rotation @ A[g] + M.translation
            out[s, g, 3:6] = M.rotation @ B[g] + M.translation
    return out


@nb.njit(cache=True)
def _seg_dist2(p, a, b):
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ap0, ap1, ap2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    den = ab0 * ab0 + ab1 * ab1 + ab2 * ab2
    t = 0.0
    if den > 0:
        t = (ap0 * ab0 + ap1 * ab1 + ap2 * ab2) / den
        t = min(1.0, max(0.0, t))
    d0, d1, d2 = ap0 - t * ab0, ap1 - t * ab1, ap2 - t * ab2
    return d0 * d0 + d1 * d1 + d2 * d2


@nb.njit(cache=True)
def _voxelize(caps, origin, voxel, dims, pad):
    """Unique (voxel id, sample id) entries: voxels within reach of any of a sample's capsules.

    A voxel is kept when its centre lies within radius + pad + half its diagonal of the capsule's segment,
    i.e. whenever any point of the voxel can be within ``pad`` of the capsule (conservative).
    """
    S, G = caps.shape[0], caps.shape[1]
    cap = S * 16 + 16
    vox = np.empty(cap, np.int64)
    smp = np.empty(cap, np.int32)
    n = 0
    buf = np.empty(4096, np.int64)
    half_diag = 0.5 * voxel * np.sqrt(3.0)
    p = np.empty(3)
    for s in range(S):
        m = 0
        for g in range(G):
            a = caps[s, g, 0:3]
            b = caps[s, g, 3:6]
            reach = caps[s, g, 6] + pad
            lim = reach + half_diag
            lim2 = lim * lim
            lo0 = min(a[0], b[0]) - reach
            lo1 = min(a[1], b[1]) - reach
            lo2 = min(a[2], b[2]) - reach
            hi0 = max(a[0], b[0]) + reach
            hi1 = max(a[1], b[1]) + reach
            hi2 = max(a[2], b[2]) + reach
            i0 = max(0, int(np.floor((lo0 - origin[0]) / voxel)))
            j0 = max(0, int(np.floor((lo1 - origin[1]) / voxel)))
            k0 = max(0, int(np.floor((lo2 - origin[2]) / voxel)))
            i1 = min(dims[0] - 1, int(np.floor((hi0 - origin[0]) / voxel)))
            j1 = min(dims[1] - 1, int(np.floor((hi1 - origin[1]) / voxel)))
            k1 = min(dims[2] - 1, int(np.floor((hi2 - origin[2]) / voxel)))
            for i in range(i0, i1 + 1):
                p[0] = origin[0] + (i + 0.5) * voxel
                for j in range(j0, j1 + 1):
                    p[1] = origin[1] + (j + 0.5) * voxel
                    for k in range(k0, k1 + 1):
                        p[2] = origin[2] + (k + 0.5) * voxel
                        if _seg_dist2(p, a, b) > lim2:
                            continue
                        if m >= buf.shape[0]:
                            nbuf = np.empty(buf.shape[0] * 2, np.int64)
                            nbuf[:m] = buf[:m]
                            buf = nbuf
                        buf[m] = (i * dims[1] + j) * dims[2] + k
                        m += 1
        u = np.unique(buf[:m])
        if n + u.shape[0] > cap:
            cap = max(cap * 2, n + u.shape[0])
            nv = np.empty(cap, np.int64)
            ns = np.empty(cap, np.int32)
            nv[:n] = vox[:n]
            ns[:n] = smp[:n]
            vox, smp = nv, ns
        vox[n:n + u.shape[0]] = u
        smp[n:n + u.shape[0]] = s
        n += u.shape[0]
    return vox[:n], smp[:n]


@dataclass(frozen=True, eq=False)
class SweptIndex:
    """CSR map voxel -> sample ids (into the roadmap's edge sample table)."""

    origin: np.ndarray  # (3,) world position of voxel (0, 0, 0)'s min corner
    voxel_m: float
    dims: np.ndarray  # (3,) int64
    margin_m: float
    offsets: np.ndarray  # (V+1,) int64
    samples: np.ndarray  # (entries,) int32

    @classmethod
    def build(cls, caps: np.ndarray, margin_m: float, voxel_m: float = VOXEL_M) -> "SweptIndex":
        """Index of (S, G, 7) world capsules from ``geom_capsules``."""
        ends = np.concatenate([caps[:, :, 0:3].reshape(-1, 3), caps[:, :, 3:6].reshape(-1, 3)])
        reach = float(caps[:, :, 6].max()) + margin_m + voxel_m
        lo = ends.min(axis=0) - reach
        hi = ends.max(axis=0) + reach
        dims = np.maximum(1, np.ceil((hi - lo) / voxel_m).astype(np.int64))
        vox, smp = _voxelize(np.ascontiguousarray(caps, dtype=np.float64), lo, float(voxel_m), dims, float(margin_m))
        order = np.argsort(vox, kind="stable")
        vox, smp = vox[order], smp[order]
        n_vox = int(np.prod(dims))
        offsets = np.zeros(n_vox + 1, dtype=np.int64)
        np.cumsum(np.bincount(vox, minlength=n_vox), out=offsets[1:])
        return cls(lo, float(voxel_m), dims, float(margin_m), offsets, smp.astype(np.int32))

    def candidate_samples(self, aabb_lo: np.ndarray, aabb_hi: np.ndarray) -> np.ndarray:
        """Sorted unique sample ids whose inflated robot AABBs share a voxel with the world box [lo, hi]."""
        i0 = np.floor((np.asarray(aabb_lo) - self.origin) / self.voxel_m).astype(np.int64)
        i1 = np.floor((np.asarray(aabb_hi) - self.origin) / self.voxel_m).astype(np.int64)
        i0 = np.maximum(i0, 0)
        i1 = np.minimum(i1, self.dims - 1)
        if np.any(i1 < i0):
            return np.zeros(0, dtype=np.int32)
        return _gather(self.offsets, self.samples, i0, i1, self.dims)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"index_origin": self.origin, "index_voxel_m": np.array(self.voxel_m), "index_dims": self.dims,
                "index_margin_m": np.array(self.margin_m), "index_offsets": self.offsets, "index_samples": self.samples}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> "SweptIndex":
        return cls(np.asarray(a["index_origin"], float), float(a["index_voxel_m"]), np.asarray(a["index_dims"], np.int64),
                   float(a["index_margin_m"]), np.asarray(a["index_offsets"], np.int64), np.asarray(a["index_samples"], np.int32))


@nb.njit(cache=True)
def _gather(offsets, samples, i0, i1, dims):
    total = 0
    for i in range(i0[0], i1[0] + 1):
        for j in range(i0[1], i1[1] + 1):
            base = (i * dims[1] + j) * dims[2]
            total += offsets[base + i1[2] + 1] - offsets[base + i0[2]]
    out = np.empty(total, np.int32)
    n = 0
    for i in range(i0[0], i1[0] + 1):
        for j in range(i0[1], i1[1] + 1):
            base = (i * dims[1] + j) * dims[2]
            a, b = offsets[base + i0[2]], offsets[base + i1[2] + 1]
            out[n:n + b - a] = samples[a:b]
            n += b - a
    return np.unique(out)


def box_world_aabb(position, wxyz, size) -> tuple[np.ndarray, np.ndarray]:
    w, x, y, z = wxyz
    q = pin.Quaternion(float(w), float(x), float(y), float(z))
    q.normalize()
    R = q.matrix()
    half = np.abs(R) @ (np.asarray(size, float) / 2.0)
    c = np.asarray(position, float)
    return c - half, c + half
