"""Collision capsules fitted to link meshes: conservative by construction, checked, and cached.

A capsule is convex, so one that contains every vertex of a mesh contains the mesh's convex hull and the mesh
itself: the fit is conservative when ``max_slack_m`` (the largest vertex distance to the axis segment minus the
radius) is <= 0. ``fit_capsule`` searches the axis direction (trimesh's minimum cylinder, the principal axes,
then Nelder-Mead on the capsule's volume); for a given axis the radius is the minimum enclosing circle of the
vertices projected across it (``trimesh.nsphere``) and the ends are pulled in as far as the hemispherical caps
allow. The radius is padded by ``PAD_M`` so the capsule still holds every vertex after its numbers pass through
MJCF text into MuJoCo and pinocchio; ``CONTAINMENT_TOLERANCE_M`` is what a check of the placed geometry allows.

Where one capsule is too coarse (an L-shaped link, a wide hand), ``fit_capsules`` cuts the mesh's convex hull by
planes into convex pieces and fits one capsule to each piece (its hull vertices plus the points where hull
edges cross the cut). Each capsule contains its convex piece and the pieces cover the hull, so the union still
contains the mesh. A cut is kept only when it shrinks the union's volume by ``SPLIT_GAIN`` (the union's volume
is a seeded Monte Carlo estimate; the fit error stated is the hull's volume over it).

Fits are cached as JSON (never a pickle), keyed by the sha256 of the mesh file's bytes, the fit parameters and
``FIT_VERSION``; the record carries a sha256 of its own content, and a record whose digest or key differs,
or whose capsules no longer contain the mesh, is refitted.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

FIT_VERSION = 2
MAX_PIECES = 3
"""At most this many capsules per mesh."""
SPLIT_GAIN = 0.9
"""A cut is kept when the union of the capsules after it has at most this fraction of the volume before."""
PAD_M = 1e-6
"""Radius padding [m] over the tightest radius of the chosen axis: room for float rounding downstream."""
CONTAINMENT_TOLERANCE_M = 1e-9
"""A vertex may lie at most this far outside a placed capsule (MuJoCo's or pinocchio's numbers) [m]."""


@dataclass(frozen=True)
class Capsule:
    """Axis segment a -> b and radius [m] in the mesh's frame, with how good the fit is.

    ``hull_volume_m3`` / ``volume_m3``: the mesh's convex hull and the capsule (their ratio is the fit's
    tightness); ``max_slack_m``: largest vertex distance to the segment minus the radius (<= -PAD_M + rounding).
    """

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    volume_m3: float
    hull_volume_m3: float
    max_slack_m: float

    @property
    def tightness(self) -> float:
        """Hull volume / capsule volume, in (0, 1]: 1 would be a mesh that is itself this capsule."""
        return self.hull_volume_m3 / self.volume_m3 if self.volume_m3 > 0 else 1.0

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> "Capsule":
        """The same capsule with its ends mapped by x -> R x + t (a mesh's placement in its link)."""
        R, t = np.asarray(rotation, float), np.asarray(translation, float)
        a, b = R @ np.array(self.a) + t, R @ np.array(self.b) + t
        return Capsule(_t3(a), _t3(b), self.radius, self.volume_m3, self.hull_volume_m3, self.max_slack_m)


def _t3(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def segment_distances(points: np.ndarray, a, b) -> np.ndarray:
    """Distance of each point (N, 3) to the segment [a, b]."""
    P = np.asarray(points, float)
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    den = float(d @ d)
    t = np.zeros(len(P)) if den <= 0 else np.clip((P - a) @ d / den, 0.0, 1.0)
    return np.linalg.norm(P - (a + t[:, None] * d), axis=1)


def containment_slack(points: np.ndarray, a, b, radius: float) -> float:
    """Largest (distance to segment - radius) over the points: <= 0 when the capsule contains them all."""
    return float(np.max(segment_distances(points, a, b)) - radius)


def _basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


def _capsule_on_axis(P: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The smallest capsule with axis direction u around points P: (a, b, radius) before padding."""
    import trimesh.nsphere

    u = u / np.linalg.norm(u)
    e1, e2 = _basis(u)
    xy = np.stack([P @ e1, P @ e2], axis=1)
    centre, r = trimesh.nsphere.minimum_nsphere(xy)
    r = float(max(r, np.max(np.linalg.norm(xy - centre, axis=1))))  # the solver's own rounding, outwards
    t = P @ u
    rho = np.linalg.norm(xy - centre, axis=1)
    cap = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    t_lo, t_hi = float(np.min(t + cap)), float(np.max(t - cap))
    c3 = centre[0] * e1 + centre[1] * e2
    if t_lo <= t_hi:
        return c3 + t_lo * u, c3 + t_hi * u, r
    mid = 0.5 * (t_lo + t_hi)  # the points fit in a sphere on the axis: a zero-length capsule
    p = c3 + mid * u
    return p, p.copy(), float(np.max(np.linalg.norm(P - p, axis=1)))


def _volume(a, b, r) -> float:
    return math.pi * r * r * float(np.linalg.norm(np.asarray(b) - np.asarray(a))) + 4.0 / 3.0 * math.pi * r ** 3


def _direction(angles: np.ndarray) -> np.ndarray:
    th, ph = float(angles[0]), float(angles[1])
    return np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])


def _angles(u: np.ndarray) -> np.ndarray:
    u = u / np.linalg.norm(u)
    return np.array([math.acos(max(-1.0, min(1.0, float(u[2])))), math.atan2(float(u[1]), float(u[0]))])


def fit_capsule(vertices: np.ndarray) -> Capsule:
    """The smallest-volume capsule found around ``vertices`` (N, 3), padded by PAD_M and checked."""
    import trimesh
    from scipy.optimize import minimize

    V = np.asarray(vertices, float).reshape(-1, 3)
    if len(V) < 4 or not np.all(np.isfinite(V)):
        raise ValueError(f"mesh: expected at least 4 finite vertices, got {len(V)}")
    hull = trimesh.convex.convex_hull(V)
    P = np.asarray(hull.vertices, float)
    starts = list(np.linalg.svd(P - P.mean(axis=0), full_matrices=False)[2])
    try:
        cyl = trimesh.bounds.minimum_cylinder(hull)
        starts.insert(0, np.asarray(cyl["transform"], float)[:3, 2])
    except Exception:  # noqa: BLE001 - the minimum cylinder is only a starting axis; the principal axes remain
        pass

    def cost(x: np.ndarray) -> float:
        return _volume(*_capsule_on_axis(P, _direction(x)))

    best = None
    for u in starts:
        res = minimize(cost, _angles(np.asarray(u, float)), method="Nelder-Mead",
                       options={"xatol": 1e-4, "fatol": 1e-9, "maxiter": 200})
        for x in (res.x, _angles(np.asarray(u, float))):
            v = cost(x)
            if best is None or v < best[0]:
                best = (v, x)
    assert best is not None
    a, b, r = _capsule_on_axis(P, _direction(best[1]))
    r += PAD_M
    slack = containment_slack(V, a, b, r)
    if slack > 0:  # cannot happen by construction; a fit that fails its own check is never returned
        raise RuntimeError(f"capsule fit leaves a vertex {slack:.3g} m outside")
    return Capsule(_t3(a), _t3(b), float(r), _volume(a, b, r), float(abs(hull.volume)), slack)


# ------------------------------------------------------------------------------------------ several capsules

#: Cut-plane normals tried: the 13 directions of a cube's faces, edges and corners (the piece's principal axes
#: are added per piece).
_CUT_NORMALS = tuple(np.array(v, float) / np.linalg.norm(v) for v in
                     ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1), (0, 1, 1),
                      (0, 1, -1), (1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1)))
_CUT_FRACTIONS = np.linspace(0.15, 0.85, 11)
_UNION_SAMPLES = 60000
_CUT_SHORTLIST = 12  # cuts re-scored with capsules after the quick cylinder proxy


def set_slack(points: np.ndarray, capsules) -> float:
    """Largest over the points of (distance to the nearest capsule's surface, inside < 0): <= 0 when the union of
    the capsules contains every point."""
    P = np.asarray(points, float)
    best = np.full(len(P), np.inf)
    for c in capsules:
        best = np.minimum(best, segment_distances(P, c.a, c.b) - c.radius)
    return float(np.max(best))


def union_volume(capsules, samples: int = _UNION_SAMPLES) -> float:
    """Volume of the union of capsules [m^3]: seeded Monte Carlo in their bounding box (about 1 % here)."""
    caps = list(capsules)
    if len(caps) == 1:
        return caps[0].volume_m3
    lo = np.min([np.minimum(c.a, c.b) - c.radius for c in caps], axis=0)
    hi = np.max([np.maximum(c.a, c.b) + c.radius for c in caps], axis=0)
    X = np.random.default_rng(0).uniform(lo, hi, size=(samples, 3))
    inside = np.zeros(samples, dtype=bool)
    for c in caps:
        inside |= segment_distances(X, c.a, c.b) <= c.radius
    return float(inside.mean() * np.prod(hi - lo))


def _halfspace_points(H: np.ndarray, edges: np.ndarray, n: np.ndarray, c: float, below: bool) -> np.ndarray:
    """Vertices of (convex hull with vertices H and edges) cut by n.x <= c (below) or >= c: the hull's vertices
    on that side and the points where its edges cross the plane (a convex piece's vertices are among these)."""
    s = H @ n
    side = s <= c if below else s >= c
    sa, sb = s[edges[:, 0]], s[edges[:, 1]]
    m = (np.minimum(sa, sb) < c) & (np.maximum(sa, sb) > c)
    a, b = H[edges[m, 0]], H[edges[m, 1]]
    t = (c - sa[m]) / (sb[m] - sa[m])
    return np.concatenate([H[side], a + t[:, None] * (b - a)])


def _proxy_volume(P: np.ndarray) -> float:
    """Quick size of a piece for the cut search: the smallest bounding cylinder about a principal axis through
    the centroid (the final capsules are fitted properly)."""
    X = P - P.mean(axis=0)
    best = math.inf
    for u in np.linalg.svd(X, full_matrices=False)[2]:
        t = X @ u
        r = float(np.max(np.linalg.norm(X - t[:, None] * u, axis=1)))
        best = min(best, math.pi * r * r * float(t.max() - t.min()))
    return best


def _best_cut(P: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The plane cut of the convex hull of P into two pieces with the smallest summed proxy volume."""
    import trimesh

    hull = trimesh.convex.convex_hull(P)
    H, E = np.asarray(hull.vertices, float), np.asarray(hull.edges_unique)
    normals = list(_CUT_NORMALS) + list(np.linalg.svd(H - H.mean(axis=0), full_matrices=False)[2])
    found = []
    for n in normals:
        s = H @ n
        lo, hi = float(s.min()), float(s.max())
        for f in _CUT_FRACTIONS:
            c = lo + float(f) * (hi - lo)
            A, B = _halfspace_points(H, E, n, c, True), _halfspace_points(H, E, n, c, False)
            if len(A) >= 4 and len(B) >= 4:
                found.append((_proxy_volume(A) + _proxy_volume(B), A, B))
    if not found:
        return None
    found.sort(key=lambda x: x[0])

    def capsule_volume(Q: np.ndarray) -> float:  # the tightest capsule about the piece's principal axes
        return min(_volume(*_capsule_on_axis(Q, u)) for u in np.linalg.svd(Q - Q.mean(axis=0), full_matrices=False)[2])

    _, A, B = min(found[:_CUT_SHORTLIST], key=lambda x: capsule_volume(x[1]) + capsule_volume(x[2]))
    return A, B


def fit_capsules(vertices: np.ndarray, max_pieces: int = MAX_PIECES) -> tuple[Capsule, ...]:
    """Capsules whose union contains the convex hull of ``vertices`` (hence the mesh): one, or up to
    ``max_pieces`` where cutting the hull shrinks the union's volume by SPLIT_GAIN each time (greedy: the piece
    whose cut shrinks it most is cut next). Each capsule's ``hull_volume_m3`` is its own piece's."""
    import trimesh

    V = np.asarray(vertices, float).reshape(-1, 3)
    pieces = [np.asarray(trimesh.convex.convex_hull(V).vertices, float)] if len(V) >= 4 else [V]
    caps = [fit_capsule(V)]
    while len(caps) < max_pieces:
        best = None
        for i, P in enumerate(pieces):
            cut = _best_cut(P)
            if cut is None:
                continue
            trial = caps[:i] + [fit_capsule(cut[0]), fit_capsule(cut[1])] + caps[i + 1:]
            vol = union_volume(trial)
            if best is None or vol < best[0]:
                best = (vol, i, cut, trial)
        if best is None or best[0] > SPLIT_GAIN * union_volume(caps):
            break
        _, i, cut, caps = best
        pieces = pieces[:i] + [cut[0], cut[1]] + pieces[i + 1:]
    slack = set_slack(V, caps)
    if slack > 0:  # cannot happen by construction; a fit that fails its own check is never returned
        raise RuntimeError(f"capsule fit leaves a vertex {slack:.3g} m outside")
    return tuple(caps)


def tightness(capsules) -> float:
    """The fit error stated for a mesh: its convex hull's volume (the pieces' volumes add up to it) over the
    union of its capsules, in (0, 1]."""
    caps = list(capsules)
    u = union_volume(caps)
    return min(1.0, sum(c.hull_volume_m3 for c in caps) / u) if u > 0 else 1.0


# ------------------------------------------------------------------------------------------ mesh files + cache


def mesh_vertices(path: Path, scale=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Vertices (N, 3) of a mesh file (STL, OBJ, ...) in its own frame, scaled per axis."""
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh")
    except (OSError, ValueError) as err:
        raise ValueError(f"mesh: cannot read {path} ({err})") from None
    V = np.asarray(getattr(mesh, "vertices", ()), dtype=np.float64) * np.asarray(scale, float)
    if len(V) < 4:
        raise ValueError(f"mesh: {path} has {len(V)} vertices (need at least 4)")
    return V


def default_cache_dir() -> Path:
    """``$CHEKHOV_CACHE_DIR/capsules``, else ``$XDG_CACHE_HOME/chekhov/capsules``, else ~/.cache/chekhov/capsules."""
    root = os.environ.get("CHEKHOV_CACHE_DIR")
    if root:
        return Path(root) / "capsules"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "chekhov" / "capsules"


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _record_digest(record: dict) -> str:
    body = {k: v for k, v in record.items() if k != "digest"}
    return _sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode())


def fit_mesh_file(path: Path, scale=(1.0, 1.0, 1.0), cache_dir: Path | None = None,
                  max_pieces: int = MAX_PIECES) -> tuple[Capsule, ...]:
    """The capsules of one mesh file, from the cache when a valid record exists, else fitted and stored.

    ``cache_dir=None`` uses ``default_cache_dir()``; a cache that cannot be written is skipped (the fit stands).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ValueError(f"mesh: cannot read {path} ({err.strerror})") from None
    key = _sha256(json.dumps({"mesh": _sha256(data), "scale": [float(s) for s in scale], "fit": FIT_VERSION,
                              "pad": PAD_M, "pieces": int(max_pieces), "gain": SPLIT_GAIN},
                             sort_keys=True).encode())
    folder = default_cache_dir() if cache_dir is None else Path(cache_dir)
    file = folder / f"{key}.json"
    vertices = mesh_vertices(path, scale)
    cached = _read_record(file, key, vertices)
    if cached is not None:
        return cached
    caps = fit_capsules(vertices, max_pieces)
    record = {"key": key, "source": path.name, "capsules": [asdict(c) for c in caps]}
    record["digest"] = _record_digest(record)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{key}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(record, indent=1, sort_keys=True), encoding="utf-8")
        os.replace(tmp, file)
    except OSError:
        pass
    return caps


def _read_record(file: Path, key: str, vertices: np.ndarray) -> tuple[Capsule, ...] | None:
    """Cached capsules whose key and digest match and whose union still contains the vertices, else None."""
    try:
        record = json.loads(file.read_text(encoding="utf-8"))
        if not isinstance(record, dict) or record.get("key") != key or record.get("digest") != _record_digest(record):
            return None
        caps = tuple(Capsule(_t3(c["a"]), _t3(c["b"]), float(c["radius"]), float(c["volume_m3"]),
                             float(c["hull_volume_m3"]), float(c["max_slack_m"])) for c in record["capsules"])
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return None
    if not caps or not all(math.isfinite(c.radius) and c.radius > 0 for c in caps) or set_slack(vertices, caps) > 0:
        return None
    return caps
