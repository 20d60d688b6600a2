"""Capsule fitting: conservative on any mesh, tight on shapes with a known answer, and a cache that cannot lie."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from chekhov_app.robot.capsules import (PAD_M, SPLIT_GAIN, Capsule, containment_slack, fit_capsule, fit_capsules,
                                        fit_mesh_file, segment_distances, set_slack, tightness, union_volume)


def _rotation(rng) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q * np.sign(np.linalg.det(Q))


def test_recovers_a_capsule_mesh(rng):
    R, t = _rotation(rng), np.array([0.3, -0.1, 0.7])
    mesh = trimesh.creation.capsule(height=0.3, radius=0.05, count=[32, 32])
    V = np.asarray(mesh.vertices) @ R.T + t
    cap = fit_capsule(V)
    assert containment_slack(V, cap.a, cap.b, cap.radius) <= -PAD_M * 0.999
    assert cap.radius == pytest.approx(0.05, abs=1e-3)
    assert np.linalg.norm(np.subtract(cap.b, cap.a)) == pytest.approx(0.3, abs=5e-3)
    assert cap.tightness > 0.95


@pytest.mark.parametrize("shape", ["box", "cylinder", "icosphere", "random"])
def test_contains_every_vertex(shape, rng):
    if shape == "box":
        mesh = trimesh.creation.box(extents=(0.3, 0.1, 0.05))
    elif shape == "cylinder":
        mesh = trimesh.creation.cylinder(radius=0.04, height=0.25)
    elif shape == "icosphere":
        mesh = trimesh.creation.icosphere(radius=0.1)
    else:
        mesh = trimesh.convex.convex_hull(rng.normal(size=(60, 3)) * (0.2, 0.05, 0.08))
    V = np.asarray(mesh.vertices) @ _rotation(rng).T + rng.normal(size=3)
    cap = fit_capsule(V)
    assert cap.max_slack_m <= 0 and containment_slack(V, cap.a, cap.b, cap.radius) <= 0
    assert 0 < cap.tightness <= 1
    # a sphere stays a sphere: the axis collapses instead of growing
    if shape == "icosphere":
        assert cap.radius == pytest.approx(0.1, rel=1e-3)


def test_segment_distances_is_exact():
    P = np.array([[0.0, 1.0, 0.0], [-2.0, 0.0, 0.0], [3.0, 0.0, 4.0], [0.5, 0.0, 0.0]])
    np.testing.assert_allclose(segment_distances(P, (0, 0, 0), (1, 0, 0)), [1.0, 2.0, np.hypot(2, 4), 0.0])


def test_too_few_vertices_is_one_line():
    with pytest.raises(ValueError, match="at least 4 finite vertices"):
        fit_capsule(np.zeros((3, 3)))


def _stl(tmp_path, rng):
    mesh = trimesh.convex.convex_hull(rng.normal(size=(24, 3)) * (0.1, 0.03, 0.04))
    path = tmp_path / "part.stl"
    mesh.export(path)
    return path


def test_cache_round_trip_and_tampering(tmp_path, rng):
    path = _stl(tmp_path, rng)
    cache = tmp_path / "cache"
    first = fit_mesh_file(path, cache_dir=cache)
    (record,) = cache.glob("*.json")
    assert fit_mesh_file(path, cache_dir=cache) == first  # read back, same numbers
    data = json.loads(record.read_text())
    # a smaller radius without a matching digest: rejected, refitted
    data["capsules"][0]["radius"] = first[0].radius / 2
    record.write_text(json.dumps(data))
    assert fit_mesh_file(path, cache_dir=cache) == first
    # a smaller radius with a recomputed digest: the containment check still rejects it
    from chekhov_app.robot.capsules import _record_digest

    data = json.loads(record.read_text())
    data["capsules"][0]["radius"] = first[0].radius / 2
    data["digest"] = _record_digest(data)
    record.write_text(json.dumps(data))
    assert fit_mesh_file(path, cache_dir=cache) == first
    record.write_text("{not json")
    assert fit_mesh_file(path, cache_dir=cache) == first


def test_cache_key_follows_the_mesh_bytes(tmp_path, rng):
    path = _stl(tmp_path, rng)
    cache = tmp_path / "cache"
    a = fit_mesh_file(path, cache_dir=cache)
    trimesh.creation.box(extents=(0.5, 0.1, 0.1)).export(path)
    b = fit_mesh_file(path, cache_dir=cache)
    assert a != b and len(list(cache.glob("*.json"))) == 2
    assert len(b) == 1 and b[0].radius == pytest.approx(np.hypot(0.05, 0.05) + PAD_M, rel=1e-6)


def test_unreadable_cache_folder_still_fits(tmp_path, rng):
    path = _stl(tmp_path, rng)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert all(isinstance(c, Capsule) for c in fit_mesh_file(path, cache_dir=blocker / "sub"))


def test_missing_mesh_is_one_line(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        fit_mesh_file(tmp_path / "nope.stl", cache_dir=tmp_path)


def _l_shape(rng) -> np.ndarray:
    """An L of two perpendicular rods (as a Panda link's two joint housings): one capsule fits it badly."""
    a = trimesh.creation.capsule(height=0.3, radius=0.04, count=[16, 16])
    b = trimesh.creation.capsule(height=0.25, radius=0.04, count=[16, 16])
    b.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    b.apply_translation((0, 0.125, 0.15))
    V = np.concatenate([a.vertices, b.vertices])
    return V @ _rotation(rng).T


def test_an_l_shape_gets_several_capsules_whose_union_holds_the_hull(rng):
    V = _l_shape(rng)
    one, caps = fit_capsules(V, max_pieces=1), fit_capsules(V)
    assert len(one) == 1 and 2 <= len(caps) <= 3
    assert union_volume(caps) <= SPLIT_GAIN * union_volume(one)
    assert tightness(caps) > tightness(one) + 0.1
    hull = trimesh.convex.convex_hull(V)
    assert sum(c.hull_volume_m3 for c in caps) == pytest.approx(hull.volume, rel=1e-6)  # the pieces tile the hull
    # conservative: every vertex, and points sampled over the hull's surface and inside it, lie in some capsule
    assert set_slack(V, caps) <= -PAD_M * 0.999
    surface = trimesh.sample.sample_surface(hull, 20000, seed=1)[0]
    from scipy.spatial import Delaunay

    X = np.random.default_rng(2).uniform(V.min(axis=0), V.max(axis=0), size=(40000, 3))
    inner = X[Delaunay(hull.vertices).find_simplex(X) >= 0]
    assert len(inner) > 1000
    assert set_slack(np.concatenate([surface, inner]), caps) <= 0


def test_a_compact_shape_stays_one_capsule(rng):
    mesh = trimesh.creation.capsule(height=0.2, radius=0.05, count=[24, 24])
    assert len(fit_capsules(np.asarray(mesh.vertices) @ _rotation(rng).T)) == 1


def test_set_slack_is_the_distance_outside_the_nearest_capsule():
    a = Capsule((0, 0, 0), (1, 0, 0), 0.1, 1.0, 1.0, 0.0)
    b = Capsule((0, 0, 0), (0, 1, 0), 0.2, 1.0, 1.0, 0.0)
    P = np.array([[0.05, 0.5, 0.0], [0.0, 0.5, 0.5]])  # inside b (0.15 deep), outside a; then 0.3 outside b
    assert set_slack(P[:1], (a, b)) == pytest.approx(-0.15)
    assert set_slack(P, (a, b)) == pytest.approx(0.3)
