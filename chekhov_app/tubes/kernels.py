"""Compiled per-edge work of the fast tube builder (builder.py): regions and corners, and the certificate checks.

``certify`` (certificate.py) checks references one numpy call at a time; on arrays of 4–64 rows
each call costs more in overhead than in arithmetic. These kernels do the same arithmetic, in the
same order, in one compiled call per edge: they reuse the compiled pieces of ``profiles.py``
(``_compose``, ``_integrate``, ``_evaluate``, ``_extremes``, ``_ratio``) and reproduce numpy's
own order where it matters (the pairwise sum behind ``np.sum``, ``np.maximum``'s tie rule), so the
results are bitwise those of ``certify`` (tests/tubes/test_fast_equals_reference.py).

Every kernel is cached (``cache=True``) and ``warm()`` runs each once on tiny inputs, so the first
tube after import does not pay the compile or cache load.
"""

from __future__ import annotations

import numba
import numpy as np

from chekhov_app.robot.limits import NDOF
from chekhov_app.tubes.certificate import _CORRIDOR_SLACK_RAD, _LIMIT_RTOL, _POSITION_TOL_RAD, _SEGMENT_TOL
from chekhov_app.tubes.regions import NEAR_LIMIT_RAD
from chekhov_app.tubes.follower import _scalar_limits
from chekhov_app.tubes.profiles import LINE_WIDTH, N_SEGMENTS, _evaluate, _extremes, _integrate, _ratio_at

PHASES = N_SEGMENTS - 2
"""Ruckig's 7 phases; its 2 brake segments are zero for every start the fast path solves (builder.py)."""
_BOUND_SLACK_RAD = 1e-9
"""Margin of the cheap position bound over rounding (≈1e-15 rad) before a row skips its exact range."""
LINE_RECORD = 3 + 4 * PHASES
"""A line in the line buffer: first profile ended by the switch (1/0), switch, duration, then the first
profile's 7 lengths and 7 jerks and the second's (zeros if there is none)."""
SWEEP_CHECKS = ("duration", "end_state", "velocity", "acceleration", "jerk", "position_limit", "on_segment")
RANDOM_CHECKS = ("duration", "end_state", "velocity", "acceleration", "jerk", "position_limit", "mode",
                 "on_segment", "corridor")
"""Column order of the check flags, the order ``certify`` tallies them in."""


@numba.njit(cache=True)
def _np_max(a, b):
    """``np.maximum`` for scalars: a on ties and when a is NaN."""
    return a if (a >= b or a != a) else b


@numba.njit(cache=True)
def _np_min(a, b):
    return a if (a <= b or a != a) else b


@numba.njit(cache=True)
def _pairwise_sum(x, r):
    """``np.sum`` of row ``r`` of a C-contiguous (rows, n) array, 8 <= n <= 128: numpy's pairwise order."""
    n = x.shape[1]
    s0, s1, s2, s3 = x[r, 0], x[r, 1], x[r, 2], x[r, 3]
    s4, s5, s6, s7 = x[r, 4], x[r, 5], x[r, 6], x[r, 7]
    i = 8
    while i < n - (n % 8):
        s0 += x[r, i]
        s1 += x[r, i + 1]
        s2 += x[r, i + 2]
        s3 += x[r, i + 3]
        s4 += x[r, i + 4]
        s5 += x[r, i + 5]
        s6 += x[r, i + 6]
        s7 += x[r, i + 7]
        i += 8
    res = ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))
    while i < n:
        res += x[r, i]
        i += 1
    return 0.0 + res


@numba.njit(cache=True)
def edge_setup(q_a, q_b, lower, upper, start_hw, goal_hw, shared, full, boxes, corners, d, line_limits) -> int:
    """Validity, regions, corner starts and the line's scalar limits of edge q_a → q_b, as ``build._configuration``,
    ``RegionSpec.node_boxes``, ``Region.joint_corners`` and ``SegmentFollower.line_limits`` compute them.

    Returns 0, or 1 / 2 if q_a / q_b is not finite and inside [lower, upper], or 3 if no joint moves.
    ``start_hw``/``goal_hw`` (2, 7): position and velocity half-widths. Fills ``boxes`` (4, 14):
    start lo, start hi, goal lo, goal hi; ``corners`` (2, 28): residual start offset and velocity of
    corner k, joint i at k·7 + i (corners (lo, lo), (lo, hi), (hi, lo), (hi, hi) in (q, q̇));
    ``d`` = q_b − q_a; ``line_limits`` (2, 3): shared and full (v, a, j) of s.
    """
    for i in range(NDOF):
        if not lower[i] <= q_a[i] <= upper[i]:
            return 1
    for i in range(NDOF):
        if not lower[i] <= q_b[i] <= upper[i]:
            return 2
    for i in range(NDOF):
        boxes[0, i] = _np_max(q_a[i] - start_hw[0, i], lower[i])
        boxes[1, i] = _np_min(q_a[i] + start_hw[0, i], upper[i])
        # no velocity toward a limit the node's start box comes near (RegionSpec.node_boxes)
        boxes[0, NDOF + i] = 0.0 if boxes[0, i] - lower[i] < NEAR_LIMIT_RAD else -start_hw[1, i]
        boxes[1, NDOF + i] = 0.0 if upper[i] - boxes[1, i] < NEAR_LIMIT_RAD else start_hw[1, i]
        boxes[2, i] = _np_max(q_b[i] - goal_hw[0, i], lower[i])
        boxes[3, i] = _np_min(q_b[i] + goal_hw[0, i], upper[i])
        b_lo = _np_max(q_b[i] - start_hw[0, i], lower[i])  # q_b's own start box decides its regions' velocities
        b_hi = _np_min(q_b[i] + start_hw[0, i], upper[i])
        boxes[2, NDOF + i] = 0.0 if b_lo - lower[i] < NEAR_LIMIT_RAD else -goal_hw[1, i]
        boxes[3, NDOF + i] = 0.0 if upper[i] - b_hi < NEAR_LIMIT_RAD else goal_hw[1, i]
        d[i] = q_b[i] - q_a[i]
        for k in range(4):
            corners[0, k * NDOF + i] = boxes[k // 2, i] - q_a[i]
            corners[1, k * NDOF + i] = boxes[k % 2, NDOF + i]
    return 0 if _scalar_limits(shared, full, d, line_limits) else 3


@numba.njit(cache=True)
def gather_corners(store_t, store_d, slots, corner_t, corner_dur):
    """The 4 corner residuals of each joint from the builder's corner memo (``TubeBuilder._corners_of``):
    joint i's are ``store_t[slots[i]]`` (4, 7) and ``store_d[slots[i]]`` (4,); row k·7 + i of
    ``corner_t`` (28, 7) and ``corner_dur`` (28,) is corner k, joint i, as one 28-DOF solve lays them out."""
    for i in range(NDOF):
        for k in range(4):
            corner_dur[k * NDOF + i] = store_d[slots[i], k]
            for c in range(PHASES):
                corner_t[k * NDOF + i, c] = store_t[slots[i], k, c]


@numba.njit(cache=True)
def draw_samples(raw, u_inner, u_time, lo, hi, q_a, corner_dur, t_lo, t_hi, bits, rand_x, inner_start, taus,
                 rand_t) -> bool:
    """The certificate's random starts and durations from raw draws, as ``certify`` draws them.

    ``raw``: the 64-bit outputs of a fresh PCG64 (empty: ``bits``, ``u_inner`` and ``u_time`` were drawn
    through numpy). From them, as a ``Generator`` on that bit generator would draw: the vertex bits
    ``rng.integers(0, 2, (nv, 14))`` (one 32-bit word each, the low half of an output first; Lemire's
    step keeps the top bit for a range of 2), then ``rng.random`` doubles (the top 53 bits of an output
    times 2^-53) for ``u_inner`` (ni, 14) and ``u_time`` (n,). The doubles are mapped as ``rng.uniform``
    maps them, low + (high − low)·u. Fills ``bits``, ``rand_x`` (n, 14: vertices first), ``inner_start``
    (2, ni·7: the interior starts' residual offsets and velocities), the vertices' residual times
    ``taus[:nv]`` (from the corners' ``corner_dur``) and ``rand_t``. False if an interior start rounded
    outside the box (``plans`` would treat it as a re-seed).
    """
    nv = bits.shape[0]
    if raw.shape[0]:
        for w in range(nv * NDOF):
            bits[(2 * w) // (2 * NDOF), (2 * w) % (2 * NDOF)] = (raw[w] >> np.uint64(31)) & np.uint64(1)
            bits[(2 * w + 1) // (2 * NDOF), (2 * w + 1) % (2 * NDOF)] = raw[w] >> np.uint64(63)
        w = nv * NDOF
        for s in range(u_inner.shape[0]):
            for c in range(2 * NDOF):
                u_inner[s, c] = (raw[w] >> np.uint64(11)) * (1.0 / 9007199254740992.0)
                w += 1
        for s in range(u_time.shape[0]):
            u_time[s] = (raw[w] >> np.uint64(11)) * (1.0 / 9007199254740992.0)
            w += 1
    inside = True
    for s in range(nv):
        tau = 0.0
        for i in range(NDOF):
            rand_x[s, i] = hi[i] if bits[s, i] == 1 else lo[i]
            rand_x[s, NDOF + i] = hi[NDOF + i] if bits[s, NDOF + i] == 1 else lo[NDOF + i]
            t = corner_dur[(2 * bits[s, i] + bits[s, NDOF + i]) * NDOF + i]
            tau = t if i == 0 else max(tau, t)
        taus[s] = tau
    for s in range(u_inner.shape[0]):
        for c in range(2 * NDOF):
            x = lo[c] + (hi[c] - lo[c]) * u_inner[s, c]
            rand_x[nv + s, c] = x
            inside = inside and lo[c] <= x <= hi[c]
        for i in range(NDOF):
            inner_start[0, s * NDOF + i] = rand_x[nv + s, i] - q_a[i]
            inner_start[1, s * NDOF + i] = rand_x[nv + s, NDOF + i]
    span = t_hi - t_lo
    for s in range(u_time.shape[0]):
        rand_t[s] = t_lo + span * u_time[s]
    return inside


@numba.njit(cache=True)
def _residual_rows(res, rows):
    """Rows ``rows`` of the Ruckig residual buffer (r, 14: 7 phase lengths, 7 jerks) as (len(rows), 9)
    segment rows, the 2 zero brake segments first, as ``generator.profile_rows`` lays them out."""
    dt = np.zeros((rows.shape[0], N_SEGMENTS))
    jk = np.zeros((rows.shape[0], N_SEGMENTS))
    for n in range(rows.shape[0]):
        for c in range(PHASES):
            dt[n, 2 + c] = res[rows[n], c]
            jk[n, 2 + c] = res[rows[n], PHASES + c]
    return dt, jk


@numba.njit(cache=True)
def _line_rows(lines):
    """``SegmentFollower.line`` rows (k, 18) from the line buffer (k, ``LINE_RECORD``).

    A line whose first profile ends by the switch is that profile plus zeros; otherwise the first
    profile truncated at the switch (``follower._truncate``), then the second.
    """
    k = lines.shape[0]
    dt = np.zeros((k, LINE_WIDTH))
    jk = np.zeros((k, LINE_WIDTH))
    for r in range(k):
        switch = lines[r, 1]
        short = lines[r, 0] == 1.0
        t = 0.0
        for c in range(PHASES):
            h = lines[r, 3 + c] if short else min(lines[r, 3 + c], max(switch - t, 0.0))
            dt[r, 2 + c] = h
            t += h  # the truncated length, as _truncate adds it
            jk[r, 2 + c] = lines[r, 3 + PHASES + c]
            if not short:
                dt[r, N_SEGMENTS + 2 + c] = lines[r, 3 + 2 * PHASES + c]
                jk[r, N_SEGMENTS + 2 + c] = lines[r, 3 + 3 * PHASES + c]
    return dt, jk


@numba.njit(cache=True)
def _compose_rows(line_dt, line_j, res_dt, res_j, res_start, q_a, d, total, limits_lo, limits_hi, t0, dt, jerk, p,
                  v, a, ext):
    """``profiles._compose`` for lines from rest at s = 0, then ``profiles._extremes`` of its rows, in one pass.

    The merge is ``_compose``'s. Its rows end in zero-length columns (a row has as many segments as
    switches before ``total``); integrating those leaves the state as it is, so here it is copied
    instead: the same values (an exact zero may differ in sign, which no check can see). The
    extremes (``ext`` (rows, 5)) are ``_extremes``' arithmetic on each filled segment, while its start
    state is at hand; only the position range, which is compared with the joint limits
    (``limits_lo``/``limits_hi``) and nothing else, is exact only where it could matter: a row whose
    chord-and-bulge bound clears the limits by ``_BOUND_SLACK_RAD`` reports the limits themselves
    (its exact range is inside, rounding included), any other row gets ``_exact_range``.
    """
    ndof = d.shape[0]
    wl = line_dt.shape[1]
    wr = res_dt.shape[1]
    width = dt.shape[1]
    line_end = np.empty(wl)  # the line's and the residual's switch times as _compose accumulates them,
    line_jk = np.empty(wl)   # empty segments left out (the merge passes over them anyway)
    res_end = np.empty(wr)
    res_jk = np.empty(wr)
    for k in range(line_dt.shape[0]):
        n_line = 0
        end = 0.0
        for c in range(wl):
            end = end + line_dt[k, c]
            if line_dt[k, c] > 0.0:
                line_end[n_line] = end
                line_jk[n_line] = line_j[k, c]
                n_line += 1
        for i in range(ndof):
            r = k * ndof + i
            n_res = 0
            end = 0.0
            for c in range(wr):
                end = end + res_dt[r, c]
                if res_dt[r, c] > 0.0:
                    res_end[n_res] = end
                    res_jk[n_res] = res_j[r, c]
                    n_res += 1
            for c in range(width):
                dt[r, c] = 0.0
                jerk[r, c] = 0.0
            ia = 0
            ib = 0
            t = 0.0
            col = 0
            tk = total[k]
            while t < tk and col < width:
                end_a = line_end[ia] if ia < n_line else np.inf
                end_b = res_end[ib] if ib < n_res else np.inf
                t_next = min(end_a, end_b, tk)
                if t_next > t:
                    jl = d[i] * line_jk[ia] if ia < n_line else 0.0
                    jr = res_jk[ib] if ib < n_res else 0.0
                    dt[r, col] = t_next - t
                    jerk[r, col] = jl + jr
                    col += 1
                    t = t_next
                while ia < n_line and line_end[ia] <= t:
                    ia += 1
                while ib < n_res and res_end[ib] <= t:
                    ib += 1
            p0 = q_a[i] + 0.0 * d[i] + res_start[r, 0]
            v0 = 0.0 * d[i] + res_start[r, 1]
            a0 = 0.0 * d[i] + res_start[r, 2]
            vpk = abs(v0)
            apk = abs(a0)
            jpk = 0.0
            qlo = p0
            qhi = p0
            tt = 0.0
            for s in range(width):  # _integrate's arithmetic, with the state kept in registers
                p[r, s] = p0
                v[r, s] = v0
                a[r, s] = a0
                t0[r, s] = tt
                h = dt[r, s]
                tt += h
                if s >= col:
                    continue
                js = jerk[r, s]  # from here to the end of the loop: _extremes, segment s
                jpk = max(jpk, abs(js))
                a1 = a0 + h * js
                v1 = v0 + h * (a0 + h * js / 2)
                p1 = p0 + h * (v0 + h * (a0 / 2 + h * js / 6))
                apk = max(apk, abs(a0), abs(a1))
                vpk = max(vpk, abs(v0), abs(v1))
                if js != 0.0:
                    ts = -a0 / js
                    if 0.0 < ts < h:
                        vpk = max(vpk, abs(v0 + ts * (a0 + ts * js / 2)))
                # a cubic stays within h²/8 · max|p''| of the chord between its ends
                bulge = h * h / 8 * max(abs(a0), abs(a1))
                qlo = min(qlo, min(p0, p1) - bulge)
                qhi = max(qhi, max(p0, p1) + bulge)
                p0, v0, a0 = p1, v1, a1
            ext[r, 0] = vpk
            ext[r, 1] = apk
            ext[r, 2] = jpk
            if qlo - _BOUND_SLACK_RAD >= limits_lo[i] and qhi + _BOUND_SLACK_RAD <= limits_hi[i]:
                ext[r, 3] = limits_lo[i]  # inside the limits whatever the exact range: it is not needed
                ext[r, 4] = limits_hi[i]
            else:
                _exact_range(dt, p, v, a, jerk, r, col, ext)


@numba.njit(cache=True)
def _exact_range(dt, p, v, a, j, r, n_seg, ext):
    """``profiles._extremes``' position range of row ``r`` (its first ``n_seg`` segments), into ext[r, 3:5]."""
    qlo = p[r, 0]
    qhi = p[r, 0]
    for s in range(n_seg):
        h = dt[r, s]
        if h <= 0.0:
            continue
        p0, v0, a0, js = p[r, s], v[r, s], a[r, s], j[r, s]
        p1 = p0 + h * (v0 + h * (a0 / 2 + h * js / 6))
        qlo = min(qlo, p0, p1)
        qhi = max(qhi, p0, p1)
        n = 0
        r1 = 0.0
        r2 = 0.0
        if js != 0.0:
            disc = a0 * a0 - 2.0 * js * v0
            if disc >= 0.0:
                sq = np.sqrt(disc)
                r1 = (-a0 + sq) / js
                r2 = (-a0 - sq) / js
                n = 2
        elif a0 != 0.0:
            r1 = -v0 / a0
            n = 1
        for m in range(n):
            ts = r1 if m == 0 else r2
            if 0.0 < ts < h:
                pt = p0 + ts * (v0 + ts * (a0 / 2 + ts * js / 6))
                qlo = min(qlo, pt)
                qhi = max(qhi, pt)
    ext[r, 3] = qlo
    ext[r, 4] = qhi


@numba.njit(cache=True)
def _check_references(ld, lj, res_dt, res_j, res_start, q_a, q_b, d, total, requested, goal, limits, end_tol,
                      dur_tol, flags, end_err, dur_err):
    """``certificate._checks`` for k composed references (line rows ``ld``/``lj`` (k, 18), residual rows
    (k·7, 9), starts (k·7, 3)): flag columns 0..5 in ``SWEEP_CHECKS`` order, end and duration errors.
    ``limits`` (5, 7): v, a, j, position lower, position upper. Returns the segments (t0, p, v, a, j)."""
    k = total.shape[0]
    rows = k * NDOF
    width = LINE_WIDTH + N_SEGMENTS + 1
    t0 = np.empty((rows, width))
    dt = np.empty((rows, width))
    jk = np.empty((rows, width))
    p = np.empty((rows, width))
    v = np.empty((rows, width))
    a = np.empty((rows, width))
    ext = np.empty((rows, 5))
    _compose_rows(ld, lj, res_dt, res_j, res_start, q_a, d, total, limits[3], limits[4], t0, dt, jk, p, v, a, ext)
    q_end = np.empty((k, 1, NDOF))
    v_end = np.empty((k, 1, NDOF))
    a_end = np.empty((k, 1, NDOF))
    _evaluate(t0, p, v, a, jk, total, total.reshape(k, 1).copy(), NDOF, q_end, v_end, a_end)
    rtol = 1 + _LIMIT_RTOL
    for r in range(k):
        err = abs(q_end[r, 0, 0] - q_b[0])
        inside = True
        for c in range(2 * NDOF):
            x = q_end[r, 0, c] if c < NDOF else v_end[r, 0, c - NDOF]
            e = abs(x - q_b[c]) if c < NDOF else abs(x - 0.0)
            if c:
                err = _np_max(err, e)
            inside = inside and x >= goal[0, c] - _POSITION_TOL_RAD and x <= goal[1, c] + _POSITION_TOL_RAD
        end_err[r] = err
        dur_err[r] = abs(total[r] - requested[r])
        flags[r, 0] = dur_err[r] <= dur_tol
        flags[r, 1] = (err <= end_tol) and inside
        ok_v = ok_a = ok_j = ok_p = True
        for i in range(NDOF):
            e_row = r * NDOF + i
            ok_v = ok_v and ext[e_row, 0] <= limits[0, i] * rtol
            ok_a = ok_a and ext[e_row, 1] <= limits[1, i] * rtol
            ok_j = ok_j and ext[e_row, 2] <= limits[2, i] * rtol
            ok_p = (ok_p and ext[e_row, 3] >= limits[3, i] - _POSITION_TOL_RAD
                    and ext[e_row, 4] <= limits[4, i] + _POSITION_TOL_RAD)
        flags[r, 2] = ok_v
        flags[r, 3] = ok_a
        flags[r, 4] = ok_j
        flags[r, 5] = ok_p
    return t0, p, v, a, jk


@numba.njit(cache=True)
def _line_excess(line_dt, line_j, excess):
    """Each line's excess beyond s ∈ [0, 1] (``certificate._line_checks``), lines starting at rest at 0."""
    k = line_dt.shape[0]
    p = np.zeros((k, LINE_WIDTH))
    v = np.zeros((k, LINE_WIDTH))
    a = np.zeros((k, LINE_WIDTH))
    t0 = np.empty((k, LINE_WIDTH))
    _integrate(line_dt, line_j, p, v, a, t0)
    out = np.empty((k, 5))
    _extremes(line_dt, p, v, a, line_j, out)
    for r in range(k):
        excess[r] = _np_max(_np_max(out[r, 4] - 1.0, -out[r, 3]), 0.0)


@numba.njit(cache=True)
def _inside_corridor(t0, p, v, a, j, duration, n_times, q_a, q_b, r, decided, inside):
    """``profiles._ratio(...) <= 1`` per trajectory (inside C(r) at ``n_times`` even instants), same instants
    and positions, without the O(n²) exact ratio where it cannot matter. A trajectory already
    ``decided`` inside (``_clear_of_corridor``) is not sampled.

    λ <= 1 iff every term of ``_ratio_at`` is <= 1. An instant whose s-intervals
    [c_i − b_i, c_i + b_i] overlap each other and [0, 1] by more than 1e-11 of their scale has every
    term below 1 by far more than rounding (c_i from a reciprocal here differs from ``_ratio_at``'s by
    an ulp), so it passes as ``_ratio_at`` would; any other instant gets the exact ``_ratio_at``. The
    flags are therefore those of ``_ratio``; only the time differs (≈O(n) instead of O(n²) divisions).
    """
    d = q_b - q_a
    inv_d = np.empty(NDOF)
    b = np.empty(NDOF)
    for i in range(NDOF):
        if d[i] != 0.0:
            inv_d[i] = 1.0 / d[i]
            b[i] = r[i] / abs(d[i])
    q = np.empty(NDOF)
    c_s = np.empty(NDOF)
    b_s = np.empty(NDOF)
    seg = np.empty(NDOF, dtype=np.int64)
    last = t0.shape[1] - 1
    for k in range(duration.shape[0]):
        inside[k] = True
        if decided[k]:
            continue
        for i in range(NDOF):
            seg[i] = 0
        for m in range(n_times):
            t = duration[k] * m / (n_times - 1)
            lo = -np.inf
            hi = np.inf
            scale = 1.0
            still = True
            for i in range(NDOF):
                row = k * NDOF + i
                s = seg[i]  # instants increase, so each joint's segment pointer only moves forward
                while s < last and t0[row, s + 1] <= t:
                    s += 1
                seg[i] = s
                h = t - t0[row, s]
                q[i] = p[row, s] + h * (v[row, s] + h * (a[row, s] / 2 + h * j[row, s] / 6))
                e_i = q[i] - q_a[i]
                if d[i] == 0.0:
                    still = still and abs(e_i) / r[i] <= 1.0
                else:
                    c = e_i * inv_d[i]
                    lo = max(lo, c - b[i])
                    hi = min(hi, c + b[i])
                    scale = max(scale, abs(c) + b[i])
            margin = 1e-11 * scale
            if still and lo - hi <= -margin and lo <= 1.0 - margin and hi >= margin:
                continue
            if not _ratio_at(q, q_a, d, r, NDOF, c_s, b_s) <= 1.0:
                inside[k] = False
                break


@numba.njit(cache=True)
def _clear_of_corridor(res_dt, res_jk, res_start, plan_dur, excess, d, r, clear):
    """Per start-mode reference: True if it is inside C(r) at every instant by a margin no rounding reaches,
    so ``_inside_corridor`` would pass every one of its instants.

    Its position is q_a + s(t)·d + r(t) with s(t) within ``excess`` of [0, 1] (``_line_excess``) and r the
    residual (rows ``res_dt``/``res_jk`` from ``res_start``), so with s* = s(t) clipped to [0, 1] every
    term of ``_ratio_at`` is at most max_i (|r_i(t)| + excess·|d_i|) / r_i. |r_i| is bounded by the
    residual's exact position range (``_extremes``) plus the drift of what Ruckig leaves of its end
    velocity and acceleration (≈1e-15) until ``plan_dur``. The bound must clear r_i by 1e-10 of r_i
    plus 1e-11 rad: the composed positions ``_inside_corridor`` samples differ from the exact ones by
    ≈1e-13 rad (a few ulps per segment), so such a reference passes there too; any other is sampled.
    """
    rows = res_dt.shape[0]
    width = res_dt.shape[1]
    p = np.zeros((rows, width))
    v = np.zeros((rows, width))
    a = np.zeros((rows, width))
    t0 = np.empty((rows, width))
    for row in range(rows):
        p[row, 0] = res_start[row, 0]
        v[row, 0] = res_start[row, 1]
        a[row, 0] = res_start[row, 2]
    _integrate(res_dt, res_jk, p, v, a, t0)
    ext = np.empty((rows, 5))
    _extremes(res_dt, p, v, a, res_jk, ext)
    last = width - 1
    for k in range(plan_dur.shape[0]):
        ok = excess[k] >= 0.0
        for i in range(NDOF):
            row = k * NDOF + i
            h = res_dt[row, last]
            js = res_jk[row, last]
            v_end = v[row, last] + h * (a[row, last] + h * js / 2)
            a_end = a[row, last] + h * js
            rest = max(plan_dur[k] - (t0[row, last] + h), 0.0)
            peak = max(abs(ext[row, 3]), abs(ext[row, 4])) + abs(v_end) * rest + abs(a_end) * rest * rest / 2
            ok = ok and peak + excess[k] * abs(d[i]) <= r[i] * (1.0 - 1e-10) - 1e-11
        clear[k] = ok


@numba.njit(cache=True)
def _derive_jerks(res, e, v, jmax) -> bool:
    """Jerks of time-optimal residual profiles from their phase lengths ``res[:, :7]``, into ``res[:, 7:]``.

    A step-1 (time-optimal) Ruckig profile has jerk σ·J·(1, 0, −1, 0, ∓1, 0, ±1) (σ its direction,
    J the DOF's jerk limit, UDDU or UDUD), so only 4 patterns are possible; each row takes the one
    whose integral from (e, v, 0) ends at rest (Ruckig's own precision is 1e-8). False if a row is not
    decided beyond doubt (no pattern within 1e-7, or another pattern that differs on a non-empty
    phase within 1e-5): the caller then reads Ruckig's jerks. Reading them costs more than this.
    """
    for r in range(res.shape[0]):
        best = -1
        best_err = np.inf
        errs = np.empty(4)
        for c in range(4):
            sign = jmax[r] if c < 2 else -jmax[r]
            p = e[r]
            vel = v[r]
            acc = 0.0
            for ph in range(PHASES):
                h = res[r, ph]
                jk = _pattern_jerk(c % 2, ph) * sign
                p = p + h * (vel + h * (acc / 2 + h * jk / 6))
                vel = vel + h * (acc + h * jk / 2)
                acc = acc + h * jk
            errs[c] = max(abs(p), abs(vel), abs(acc))
            if errs[c] < best_err:
                best, best_err = c, errs[c]
        if not best_err <= 1e-7:
            return False
        for c in range(4):
            if c != best and errs[c] <= 1e-5:
                for ph in range(PHASES):
                    if res[r, ph] > 0.0 and _pattern_jerk(c % 2, ph) * (1 if c < 2 else -1) != \
                            _pattern_jerk(best % 2, ph) * (1 if best < 2 else -1):
                        return False
        sign = jmax[r] if best < 2 else -jmax[r]
        for ph in range(PHASES):
            res[r, PHASES + ph] = _pattern_jerk(best % 2, ph) * sign
    return True


@numba.njit(cache=True)
def _pattern_jerk(udud, phase) -> float:
    """Jerk sign of ``phase`` in Ruckig's UDDU (0) or UDUD (1) control pattern."""
    if phase % 2:
        return 0.0
    if phase == 0:
        return 1.0
    if phase == 2:
        return -1.0
    if phase == 4:
        return 1.0 if udud else -1.0
    return -1.0 if udud else 1.0


@numba.njit(cache=True)
def certify_edge(q_a, q_b, d, goal, limits, corner_t, inner_t, corner_dur, inner_dur, res_jerk, corners, inner_start,
                 lines, durations, rand_x, bits, rand_t, taus, tau, params, n_times, sweep_flags, rand_flags, corridor,
                 max_dev, stats):
    """The whole of ``certify`` after its Ruckig solves, for one edge.

    ``corner_t`` (28, 7): phase lengths of the 4 corner residuals (row k·7 + i = corner k, joint i,
    starts in ``corners`` (2, 28)); ``inner_t`` (ni·7, 7) those of the interior random starts (starts
    in ``inner_start``); their jerks are derived (``_derive_jerks``, with the per-joint jerk limits
    ``res_jerk``); ``corner_dur``/``inner_dur``: Ruckig's per-DOF durations. ``lines`` (nd + n,
    ``LINE_RECORD``): the sweep lines at ``durations``, then the random lines. ``rand_x`` (n, 14),
    vertices first (``bits`` as drawn: their residuals are corner rows); ``rand_t`` the requested
    durations and ``taus`` their residual times; ``tau`` the tube's.
    ``params``: end_tol, duration_tol, corridor_safety, and 1 to let ``_clear_of_corridor`` pass the references
    it can (0: sample every one, the same flags more slowly). Fills flags per sweep reference (nd·4,
    ``SWEEP_CHECKS``) and per random one (n, ``RANDOM_CHECKS``), the corridor and max deviation (7,),
    and ``stats``: sweep max end error, sweep max duration error, random max end error, random max
    duration error, failed sweep flags, failed random flags, 1 if a residual's phases do not sum to
    Ruckig's duration (a brake segment), 1 if the jerks could not be derived (nothing else is
    filled then; either sends the edge to the reference path), and how many random references the
    corridor bound passed without sampling.
    """
    end_tol, dur_tol, safety = params[0], params[1], params[2]
    stats[6] = 0.0
    stats[7] = 0.0
    n_c = corner_t.shape[0]
    n_res = n_c + inner_t.shape[0]
    res = np.empty((n_res, 2 * PHASES))
    res[:n_c, :PHASES] = corner_t
    res[n_c:, :PHASES] = inner_t
    e = np.empty(n_res)
    v = np.empty(n_res)
    jmax = np.empty(n_res)
    for r in range(n_res):
        e[r] = corners[0, r] if r < n_c else inner_start[0, r - n_c]
        v[r] = corners[1, r] if r < n_c else inner_start[1, r - n_c]
        jmax[r] = res_jerk[r % NDOF]
    if not _derive_jerks(res, e, v, jmax):
        stats[7] = 1.0
        return
    for r in range(n_res):
        res_sum = 0.0
        for c in range(PHASES):
            res_sum += res[r, c]
        if res_sum != (corner_dur[r] if r < n_c else inner_dur[r - n_c]):
            stats[6] = 1.0
    n_corner = 4 * NDOF
    corner_dt, corner_jk = _residual_rows(res, np.arange(n_corner))
    corner_time = np.empty(4)
    for k in range(4):
        m = _pairwise_sum(corner_dt, k * NDOF)
        for i in range(1, NDOF):
            m = _np_max(m, _pairwise_sum(corner_dt, k * NDOF + i))
        corner_time[k] = m
    line_dt, line_j = _line_rows(lines)
    nd = durations.shape[0]

    # vertex sweep: reference n·4 + k is line n with corner k
    kk = nd * 4
    ld = np.empty((kk, LINE_WIDTH))
    lj = np.empty((kk, LINE_WIDTH))
    total = np.empty(kk)
    req = np.empty(kk)
    rows = np.empty(kk * NDOF, dtype=np.int64)
    res_start = np.zeros((kk * NDOF, 3))
    for n in range(nd):
        for k in range(4):
            r = n * 4 + k
            ld[r] = line_dt[n]
            lj[r] = line_j[n]
            total[r] = _np_max(lines[n, 2], corner_time[k])
            req[r] = durations[n]
            for i in range(NDOF):
                rows[r * NDOF + i] = k * NDOF + i
                res_start[r * NDOF + i, 0] = corners[0, k * NDOF + i]
                res_start[r * NDOF + i, 1] = corners[1, k * NDOF + i]
    res_dt, res_jk = _residual_rows(res, rows)
    end_err = np.empty(kk)
    dur_err = np.empty(kk)
    _check_references(ld, lj, res_dt, res_jk, res_start, q_a, q_b, d, total, req, goal, limits, end_tol, dur_tol,
                      sweep_flags, end_err, dur_err)
    excess = np.empty(nd)
    _line_excess(line_dt[:nd], line_j[:nd], excess)
    excess_max = excess[0]
    for n in range(nd):
        for k in range(4):
            sweep_flags[n * 4 + k, 6] = excess[n] <= _SEGMENT_TOL
        excess_max = _np_max(excess_max, excess[n])
    stats[0] = end_err[0]
    stats[1] = dur_err[0]
    for r in range(1, kk):
        stats[0] = _np_max(stats[0], end_err[r])
        stats[1] = _np_max(stats[1], dur_err[r])

    # corridor: the exact peak of the corner residuals, plus the lines' excess
    p = np.zeros((n_corner, N_SEGMENTS))
    v = np.zeros((n_corner, N_SEGMENTS))
    a = np.zeros((n_corner, N_SEGMENTS))
    t0 = np.empty((n_corner, N_SEGMENTS))
    for r in range(n_corner):
        p[r, 0] = corners[0, r]
        v[r, 0] = corners[1, r]
    _integrate(corner_dt, corner_jk, p, v, a, t0)
    ext = np.empty((n_corner, 5))
    _extremes(corner_dt, p, v, a, corner_jk, ext)
    for i in range(NDOF):
        peak = _np_max(abs(ext[i, 3]), abs(ext[i, 4]))
        for k in range(1, 4):
            peak = _np_max(peak, _np_max(abs(ext[k * NDOF + i, 3]), abs(ext[k * NDOF + i, 4])))
        max_dev[i] = peak + excess_max * abs(d[i])
        corridor[i] = safety * max_dev[i] + _CORRIDOR_SLACK_RAD

    # random part: start-mode plans, the line from rest plus the start's residual
    n = rand_x.shape[0]
    nv = bits.shape[0]
    rows = np.empty(n * NDOF, dtype=np.int64)
    res_start = np.zeros((n * NDOF, 3))
    plan_dur = np.empty(n)
    for s in range(n):
        for i in range(NDOF):
            r = s * NDOF + i
            if s < nv:
                rows[r] = (2 * bits[s, i] + bits[s, NDOF + i]) * NDOF + i
            else:
                rows[r] = n_corner + (s - nv) * NDOF + i
            res_start[r, 0] = rand_x[s, i] - q_a[i]
            res_start[r, 1] = rand_x[s, NDOF + i]
        line_dur = lines[nd + s, 2]
        plan_dur[s] = taus[s] if taus[s] > line_dur else line_dur
    res_dt, res_jk = _residual_rows(res, rows)
    end_err = np.empty(n)
    dur_err = np.empty(n)
    rand_ld = line_dt[nd:].copy()
    rand_lj = line_j[nd:].copy()
    t0, p, v, a, jk = _check_references(rand_ld, rand_lj, res_dt, res_jk, res_start, q_a, q_b, d, plan_dur, rand_t,
                                        goal, limits, end_tol, dur_tol, rand_flags, end_err, dur_err)
    excess = np.empty(n)
    _line_excess(rand_ld, rand_lj, excess)
    clear = np.zeros(n, dtype=np.bool_)
    if params[3] != 0.0:
        _clear_of_corridor(res_dt, res_jk, res_start, plan_dur, excess, d, corridor, clear)
    inside = np.empty(n, dtype=np.bool_)
    _inside_corridor(t0, p, v, a, jk, plan_dur, n_times, q_a, q_b, corridor, clear, inside)
    stats[8] = np.sum(clear)
    stats[2] = end_err[0]
    stats[3] = dur_err[0]
    for s in range(n):
        rand_flags[s, 6] = taus[s] <= tau
        rand_flags[s, 7] = excess[s] <= _SEGMENT_TOL
        rand_flags[s, 8] = inside[s]
        stats[2] = _np_max(stats[2], end_err[s])
        stats[3] = _np_max(stats[3], dur_err[s])
    bad = 0
    for r in range(kk):
        for c in range(sweep_flags.shape[1]):
            bad += not sweep_flags[r, c]
    stats[4] = bad
    bad = 0
    for s in range(n):
        for c in range(rand_flags.shape[1]):
            bad += not rand_flags[s, c]
    stats[5] = bad


@numba.njit(cache=True)
def certify_packed(flt, nd, n, ni, q_a, q_b, d, goal, limits, corner_t, corner_dur, res_jerk, corners, inner_start,
                   rand_x, bits, rand_t, taus, tau, params, n_times, sweep_flags, rand_flags, corridor, max_dev, stats):
    """``certify_edge`` with the Ruckig numbers the builder read as Python floats in one buffer ``flt``
    (one ``struct`` pack is cheaper than an array per kind): the nd + n line records
    (``LINE_RECORD`` each), the interior residuals' phase lengths (ni·7 rows of 7), their per-DOF
    durations (ni·7) and the sweep durations (nd)."""
    o = (nd + n) * LINE_RECORD
    lines = flt[:o].copy().reshape(nd + n, LINE_RECORD)
    inner_t = flt[o:o + ni * NDOF * PHASES].copy().reshape(ni * NDOF, PHASES)
    o += ni * NDOF * PHASES
    inner_dur = flt[o:o + ni * NDOF].copy()
    o += ni * NDOF
    durations = flt[o:o + nd].copy()
    certify_edge(q_a, q_b, d, goal, limits, corner_t, inner_t, corner_dur, inner_dur, res_jerk, corners, inner_start,
                 lines, durations, rand_x, bits, rand_t, taus, tau, params, n_times, sweep_flags, rand_flags, corridor,
                 max_dev, stats)


def warm() -> None:
    """Run every kernel once on a tiny edge so that the first real call loads nothing."""
    z = np.zeros(NDOF)
    one = np.ones(NDOF)
    hw = np.full((2, NDOF), 0.01)
    lim = np.ones((3, NDOF))
    boxes, corners, d, line_limits = np.empty((4, 2 * NDOF)), np.empty((2, 4 * NDOF)), np.empty(NDOF), np.empty((2, 3))
    edge_setup(z, one, z - 1, one + 1, hw, hw, lim, lim + 1, boxes, corners, d, line_limits)
    nd, n, nv = 2, 2, 1
    bits = np.zeros((nv, 2 * NDOF), dtype=np.int64)
    rand_x, inner_start, taus, rand_t = np.empty((n, 2 * NDOF)), np.empty((2, NDOF)), np.empty(n), np.empty(n)
    for raw in (np.zeros(0, dtype=np.uint64), np.arange(nv * NDOF + (n - nv) * 2 * NDOF + n, dtype=np.uint64)):
        draw_samples(raw, np.zeros((n - nv, 2 * NDOF)), np.zeros(n), boxes[0].copy(), boxes[1].copy(), z,
                     np.zeros(4 * NDOF), 1.0, 2.0, bits, rand_x, inner_start, taus, rand_t)
    gather_corners(np.zeros((1, 4, PHASES)), np.zeros((1, 4)), np.zeros(NDOF, dtype=np.int64),
                   np.empty((4 * NDOF, PHASES)), np.empty(4 * NDOF))
    limits = np.vstack((lim, -9 * one[None], 9 * one[None]))
    flt = np.zeros((nd + n) * LINE_RECORD + (n - nv) * NDOF * (PHASES + 1) + nd)
    certify_packed(flt, nd, n, n - nv, z, one, d, boxes[2:].copy(), limits, np.zeros((4 * NDOF, PHASES)),
                   np.zeros(4 * NDOF), one, corners, inner_start, rand_x, bits, rand_t, taus, 1.0,
                   np.array([1e-6, 1e-6, 1.0, 1.0]), 4, np.empty((nd * 4, len(SWEEP_CHECKS)), dtype=np.bool_),
                   np.empty((n, len(RANDOM_CHECKS)), dtype=np.bool_), np.empty(NDOF), np.empty(NDOF), np.empty(9))
