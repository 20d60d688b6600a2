"""Swept-volume index against coal: the blocked set on random boxes, and each geometric kernel on its own."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from chekhov_app.collision import ObstacleProbe
from chekhov_app.roadmap.index import (BAND_M, BOX, CAPSULE, CYLINDER, FREE, HIT, UNDECIDED, GeomTable, SweptIndex,
                                       _box_tuple, _capsule_state, _chunk_table, _geom_state, _outer_capsules,
                                       _rotation, geom_capsules, seg_box_dist2)
from chekhov_app.scene import Box


def _unit(rng, n=4):
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def _capsule_pose(a, b):
    """coal transform of a capsule (z axis) running from a to b."""
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0, 1]), (b - a) / np.linalg.norm(b - a)).matrix()
    return coal.Transform3s(R, (a + b) / 2)


def _coal_hit(shape, tf, half, R, c, margin):
    req, res = coal.CollisionRequest(), coal.CollisionResult()
    req.security_margin = margin
    return bool(coal.collide(shape, tf, coal.Box(*(2 * half)), coal.Transform3s(R, c), req, res))


@pytest.fixture(scope="module")
def brute(roadmap, robot):
    pair_of_sample = np.searchsorted(roadmap.sample_offsets, np.arange(len(roadmap.sample_q)), side="right") - 1

    def blocked(box, margin):
        return np.unique(pair_of_sample[ObstacleProbe(robot, box, margin).collides(roadmap.sample_q)])

    return blocked


def test_blocked_set_equals_brute_force_on_random_boxes(roadmap, robot, brute):
    rng = np.random.default_rng(5)
    tip = robot.fk_batch(roadmap.nodes, "tool")[:, :3, 3]
    lo, hi = tip.min(axis=0) - 0.3, tip.max(axis=0) + 0.3
    n_hit = n_partial = undecided = 0
    for trial in range(240):
        box = Box("probe", tuple(rng.uniform(0.1, 0.6, 3)), tuple(rng.uniform(lo, hi)), tuple(_unit(rng)))
        want = brute(box, roadmap.margin_m)
        got = roadmap.blocked_pairs(box, robot)
        assert np.array_equal(got, want), f"trial {trial}: index {len(got)} vs brute force {len(want)}: {box}"
        n_hit += len(want) > 0
        n_partial += 0 < len(want) < len(roadmap.pairs)
        edges = roadmap.blocked_by(box)
        assert np.all(np.diff(edges) > 0) and set(roadmap.edge_pair[edges].tolist()) == set(want.tolist())
        undecided += len(roadmap.index.query(box.position, box.wxyz, box.size, roadmap.margin_m).undecided)
    assert n_hit > 80 and n_partial > 60  # the boxes really cut the roadmap
    assert undecided < 1e-3 * 240 * len(roadmap.sample_q)  # coal confirms only a sliver of the configurations


def test_boxes_at_the_base_thin_plates_and_smaller_margins(roadmap, robot, brute):
    """Near the fixed base (decided once per query), slabs thinner than a voxel, and margins below the index's."""
    rng = np.random.default_rng(11)
    base = np.array([0.0, 0.0, 0.8])
    boxes = [Box("b", tuple(rng.uniform(0.05, 0.3, 3)), tuple(base + rng.uniform(-0.25, 0.25, 3)), tuple(_unit(rng)))
             for _ in range(25)]
    tip = robot.fk_batch(roadmap.nodes, "tool")[:, :3, 3]
    for _ in range(25):
        size = (rng.uniform(0.3, 0.8), rng.uniform(0.3, 0.8), 0.01)
        boxes.append(Box("plate", size, tuple(rng.choice(tip) + rng.normal(0, 0.05, 3)), tuple(_unit(rng))))
    all_blocked = 0
    for k, box in enumerate(boxes):
        for margin in (roadmap.margin_m, 0.007, 0.0):
            want = brute(box, margin)
            got = roadmap.blocked_pairs(box, robot, margin_m=margin)
            assert np.array_equal(got, want), f"box {k} margin {margin}: {len(got)} vs {len(want)}: {box}"
            all_blocked += len(want) == len(roadmap.pairs)
    assert all_blocked > 5  # some boxes do touch the base (every pair blocked)


def test_margin_above_the_index_margin_is_rejected(roadmap):
    box = Box("b", (0.1, 0.1, 0.1), (0.5, 0.0, 1.0))
    with pytest.raises(ValueError, match="margin_m"):
        roadmap.blocked_pairs(box, margin_m=roadmap.index.margin_m * 2)
    with pytest.raises(ValueError, match="margin_m"):
        roadmap.blocked_by(box, margin_m=float("nan"))


def test_segment_box_distance_matches_coal():
    """seg_box_dist2 against coal's capsule-box distance (capsule radius subtracted back out)."""
    rng = np.random.default_rng(2)
    r = 0.01
    checked = 0
    for _ in range(3000):
        half = rng.uniform(0.01, 0.4, 3)
        R, c = _rotation(*_unit(rng)), rng.normal(0, 0.2, 3)
        a = c + rng.normal(0, 0.45, 3)
        d = rng.normal(0, 0.3, 3) * rng.choice([0.0, 0.02, 1.0, 2.0])
        if np.linalg.norm(d) < 1e-9:
            d = np.array([0.0, 0.0, 1e-9])
        ours = np.sqrt(seg_box_dist2(*(R.T @ (a - c)), *(R.T @ d), *half))  # the segment in the box frame
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        dist = coal.distance(coal.Capsule(r, float(np.linalg.norm(d))), _capsule_pose(a, a + d), coal.Box(*(2 * half)),
                             coal.Transform3s(R, c), req, res)
        if dist > 1e-4:
            assert ours - r == pytest.approx(dist, abs=2e-6)
            checked += 1
        else:
            assert ours < r + 1e-4
    assert checked > 1000


def test_capsule_state_agrees_with_coal_collide():
    """FREE / HIT decisions of the per-geom test equal coal's collide with the same security margin."""
    rng = np.random.default_rng(3)
    margin = 0.02
    counts = {FREE: 0, HIT: 0, UNDECIDED: 0}
    for _ in range(3000):
        half = rng.uniform(0.05, 0.3, 3)
        R, c = _rotation(*_unit(rng)), rng.normal(0, 0.05, 3)
        r, hl = rng.uniform(0.01, 0.09), rng.uniform(1e-3, 0.2)
        axis = _unit(rng, 3)
        mid = c + _unit(rng, 3) * rng.uniform(0, 0.6)
        a, b = mid - hl * axis, mid + hl * axis
        st = _capsule_state(*a, *b, _box_tuple(c, R, half), r + margin, True, BAND_M)
        counts[st] += 1
        if st != UNDECIDED:
            assert (st == HIT) == _coal_hit(coal.Capsule(r, 2 * hl), _capsule_pose(a, b), half, R, c, margin)
    assert counts[FREE] > 500 and counts[HIT] > 500 and counts[UNDECIDED] < 30


def test_robot_geom_states_agree_with_coal(robot):
    """Every robot geom (capsules, the palm box, the flange and base cylinders) at random configurations near
    random boxes: each decision equals coal's collide with the same margin, and almost none stay undecided."""
    rng = np.random.default_rng(4)
    table = GeomTable.of(robot)
    assert {CAPSULE, CYLINDER, BOX} <= set(table.kind.tolist()) and table.fixed.sum() >= 1
    gm = robot.geometry_model()
    gd = pin.GeometryData(gm)
    data = robot.model.createData()
    lim = robot.limits
    decided = {(k, hit): 0 for k in (CAPSULE, CYLINDER, BOX) for hit in (False, True)}
    undecided = 0
    for trial in range(1500):
        q = rng.uniform(lim.position_lower, lim.position_upper)
        geo = geom_capsules(robot, q[None])[0]
        geo[:, 0:6] = geo[:, 0:6].astype(np.float32)  # as stored in the index
        pin.forwardKinematics(robot.model, data, q)
        pin.updateGeometryPlacements(robot.model, data, gm, gd)
        g = int(rng.choice(np.flatnonzero(table.kind != CAPSULE))) if trial % 3 else int(rng.integers(len(table.names)))
        M = gd.oMg[g]
        half = rng.uniform(0.01, 0.3, 3)
        R, c = _rotation(*_unit(rng)), M.translation + _unit(rng, 3) * rng.uniform(0.0, 0.45)
        margin = float(rng.choice([0.02, 0.005, 1e-5]))
        st = _geom_state(*geo[g, 0:9], int(table.kind[g]), table.radius[g], *table.half[g], table.inner_scale[g],
                         table.inner_radius[g], _box_tuple(c, R, half), margin, BAND_M)
        hit = _coal_hit(gm.geometryObjects[g].geometry, coal.Transform3s(M.rotation, M.translation), half, R, c, margin)
        if st == UNDECIDED:
            undecided += 1
        else:
            assert (st == HIT) == hit, (trial, table.names[g], st, hit)
            decided[int(table.kind[g]), hit] += 1
    assert min(decided.values()) > 40, decided
    assert undecided <= 3


def _dist_to_segment(p, A, B):
    ab = B - A
    t = np.clip(np.dot(p - A, ab) / max(np.dot(ab, ab), 1e-300), 0, 1)
    return np.linalg.norm(p - A - t * ab)


def test_chunks_segments_and_chunk_capsules(roadmap, robot):
    """Chunks cut each pair's configurations, segments group <= 32 chunks of one pair, and each chunk capsule
    contains the capsule of its geom at every configuration of the chunk."""
    table = GeomTable.of(robot)
    offsets = roadmap.sample_offsets[:13]
    Q = roadmap.sample_q[: offsets[-1]]
    caps = geom_capsules(robot, Q)
    index = SweptIndex.build(caps, offsets, table, roadmap.margin_m)
    moving = np.flatnonzero(~table.fixed)
    assert np.array_equal(index.moving, moving)
    offs, pair = _chunk_table(offsets, 4)
    assert offs[0] == 0 and offs[-1] == len(Q) and np.all(np.diff(offs) >= 1) and np.all(np.diff(offs) <= 4)
    assert np.array_equal(np.searchsorted(offsets, offs[:-1], side="right") - 1, pair)
    assert np.array_equal(index.chunk_offsets, offs)
    sc, sp, ps = index.seg_chunks, index.seg_pair, index.pair_segs
    assert sc[0] == 0 and sc[-1] == len(pair) and np.all(np.diff(sc) >= 1) and np.all(np.diff(sc) <= 32)
    assert np.array_equal(np.repeat(sp, np.diff(sc)), pair)
    assert np.array_equal(np.repeat(np.arange(12), np.diff(ps)), sp)
    radius = np.broadcast_to(table.radius[moving][None, :, None], (len(Q), len(moving), 1))
    own = np.concatenate([caps[:, moving, 0:6], radius], axis=2).astype(np.float32)
    cc = index.chunk_caps.transpose(1, 0, 2)  # stored geom-major
    assert np.array_equal(_outer_capsules(own, offs), cc)
    cc = cc.astype(float)
    for ch in range(len(pair)):
        for s in range(offs[ch], offs[ch + 1]):
            for gi, g in enumerate(moving):
                for p in (caps[s, g, 0:3], caps[s, g, 3:6]):
                    inside = _dist_to_segment(p, cc[ch, gi, 0:3], cc[ch, gi, 3:6]) + table.radius[g]
                    assert inside <= cc[ch, gi, 6] + 1e-6


def test_capsules_by_the_kernel_fk_equal_pinocchio(robot):
    """``geom_capsules`` places capsules by the collision kernel's compiled FK; pinocchio is the reference."""
    from chekhov_app.roadmap.index import geom_capsules

    rng = np.random.default_rng(3)
    lim = robot.limits
    Q = rng.uniform(lim.position_lower, lim.position_upper, (200, robot.model.nq))
    table = GeomTable.of(robot)
    gm, model = robot.geometry_model(), robot.model
    data, gd = model.createData(), pin.GeometryData(gm)
    got = geom_capsules(robot, Q)
    for s, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, gm, gd)
        for g, M in enumerate(gd.oMg):
            R, t = M.rotation, M.translation
            want = np.concatenate([R @ table.local_a[g] + t, R @ table.local_b[g] + t, R @ table.local_axis2[g]])
            np.testing.assert_allclose(got[s, g], want, atol=1e-12)


def test_threaded_voxelization_equals_the_serial_one(roadmap, robot):
    """The index is voxelized over runs of chunks on several threads; the entries are exactly the serial ones."""
    import chekhov_app.roadmap.index as index
    from chekhov_app.roadmap.index import geom_capsules

    n = min(len(roadmap.sample_offsets) - 1, 400)
    off = roadmap.sample_offsets[: n + 1]
    caps = geom_capsules(robot, roadmap.sample_q[: off[-1]])
    assert off[-1] > index._PAR_MIN  # enough configurations that the threads do split it
    old = index._workers
    try:
        index._workers = lambda: 3  # three runs of chunks, whatever this machine has
        threaded = SweptIndex.build(caps, off, GeomTable.of(robot), roadmap.margin_m)
        index._workers = lambda: 1
        serial = SweptIndex.build(caps, off, GeomTable.of(robot), roadmap.margin_m)
    finally:
        index._workers = old
    for (k, a), b in zip(threaded.arrays().items(), serial.arrays().values()):
        assert np.array_equal(a, b), k


def test_tight_chunk_cull_keeps_the_separating_axis_answers(roadmap, robot):
    """The query culls chunk capsules by their box-frame bounding box before the separating axes; it must answer
    exactly as the separating-axis-only cull did: same blocked pairs and same configurations left for coal."""
    rng = np.random.default_rng(21)
    tip = robot.fk_batch(roadmap.nodes, "tool")[:, :3, 3]
    lo, hi = tip.min(axis=0) - 0.3, tip.max(axis=0) + 0.3
    base = np.array([0.0, 0.0, 0.8])
    ix = roadmap.index
    differs_from_empty = 0
    for trial in range(1500):
        near_base = trial % 3 == 0  # where the chunk cull does most of its work
        centre = base + rng.uniform(-0.35, 0.35, 3) if near_base else rng.uniform(lo, hi)
        wxyz = _unit(rng) if trial % 2 else (1.0, 0.0, 0.0, 0.0)
        B = _box_tuple(np.asarray(centre, float), _rotation(*wxyz), 0.5 * rng.uniform(0.05, 0.6, 3))
        for margin in (roadmap.margin_m, 0.0):
            tight, loose = ix._scan(B, margin), ix._scan(B, margin, tight=False)
            assert np.array_equal(tight[0], loose[0]) and np.array_equal(tight[1], loose[1]), (trial, margin)
            differs_from_empty += 0 < len(tight[0]) < ix.n_pairs
    assert differs_from_empty > 1000  # most boxes block some pairs and not others


def _voxels_by_definition(caps32, radius, exact, chunk_offsets, origin, voxel, dims, pad):
    """``_voxelize``'s entries from its definition, without its shortcuts: every voxel of each capsule's range
    tested exactly, every sub-cell sphere tested, the (chunk, voxel) entries merged in a dict."""
    from chekhov_app.roadmap.index import SUB, _seg_dist2

    out: dict[tuple[int, int], list[int]] = {}
    half_diag = 0.5 * voxel * np.sqrt(3.0) * (1.0 + 1e-9)
    sub, half_sub = voxel / SUB, 0.5 * (SUB - 1)
    for ch in range(len(chunk_offsets) - 1):
        for s in range(chunk_offsets[ch], chunk_offsets[ch + 1]):
            for g in range(caps32.shape[1]):
                a, b = caps32[s, g, 0:3].astype(float), caps32[s, g, 3:6].astype(float)
                reach = radius[g] + pad + 1e-6
                olim2 = (reach + half_diag / SUB) ** 2
                lo = np.maximum(0, np.floor((np.minimum(a, b) - reach - origin) / voxel).astype(int))
                hi = np.minimum(dims - 1, np.floor((np.maximum(a, b) + reach - origin) / voxel).astype(int))
                for i in range(lo[0], hi[0] + 1):
                    for j in range(lo[1], hi[1] + 1):
                        for k in range(lo[2], hi[2] + 1):
                            c = origin + (np.array([i, j, k]) + 0.5) * voxel
                            if seg_box_dist2(*(a - c), *(b - a), 0.5 * voxel, 0.5 * voxel, 0.5 * voxel) > reach ** 2:
                                continue
                            dmm = 255
                            if exact[g]:
                                dc = np.sqrt(_seg_dist2(*c, *a, *b)) - radius[g]
                                dmm = min(255, max(0, int(np.ceil(dc * 1000.0))))
                            cells, o = 0, 0
                            for si in range(SUB):
                                for sj in range(SUB):
                                    for sk in range(SUB):
                                        p = c + (np.array([si, sj, sk]) - half_sub) * sub
                                        cells |= int(_seg_dist2(*p, *a, *b) <= olim2) << o
                                        o += 1
                            e = out.setdefault((ch, (i * dims[1] + j) * dims[2] + k), [0, 255, 0])
                            e[0] |= 1 << min(g, 31)
                            e[1] = min(e[1], dmm)
                            e[2] |= cells
    keys = sorted(out)
    return (np.array([v for _, v in keys]), np.array([c for c, _ in keys]), np.array([out[k][0] for k in keys]),
            np.array([out[k][1] for k in keys]), np.array([out[k][2] for k in keys]))


def test_voxelization_equals_its_definition(roadmap, robot):
    """The voxelizer's shortcuts (scratch per voxel instead of a sort, the centre-inside and all-sub-cells tests,
    stepped projections) leave its entries those of the plain definition."""
    from chekhov_app.roadmap.index import _voxelize

    table = GeomTable.of(robot)
    moving = np.flatnonzero(~table.fixed)
    off = roadmap.sample_offsets[:4]
    caps = geom_capsules(robot, roadmap.sample_q[: off[-1]])
    caps32 = np.ascontiguousarray(caps[:, moving, 0:6], dtype=np.float32)
    radius, exact = table.radius[moving].astype(float), table.kind[moving] == CAPSULE
    chunks, _ = _chunk_table(off, 4)
    ix = roadmap.index
    args = (caps32, radius, exact, chunks, ix.origin, ix.voxel_m, ix.dims, roadmap.margin_m + BAND_M)
    got, want = _voxelize(*args), _voxels_by_definition(*args)
    assert len(got[0]) > 500
    for name, a, b in zip(("voxel", "chunk", "mask", "distance", "sub-cells"), got, want):
        assert np.array_equal(a, b), name
