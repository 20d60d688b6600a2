"""Piecewise-constant-jerk joint motions (Ruckig's profiles) evaluated in compiled loops.

The certificate checks ~40 trajectories × 64 instants × 7 joints per edge and 20k edges per
roadmap; numpy on arrays this small spends its time in call overhead (≈1.5 ms per edge measured),
so the kernels here are numba loops (≈0.05 ms). Arrays are (rows, width): one row per (trajectory,
joint), one column per constant-jerk segment. A Ruckig profile has width 9 (2 brake segments, then
its 7 phases); a segment-following reference (``compose_segments``) merges its line and residual
profiles into one row per joint, width ``COMPOSED_WIDTH``.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from chekhov_app.robot.limits import NDOF

N_SEGMENTS = 9
"""Columns of one Ruckig profile: its 2 brake segments, then its 7 phases."""
LINE_WIDTH = 2 * N_SEGMENTS
"""Columns of a line profile s(t): the shared-limit part up to the switch, then the full-limit part."""
COMPOSED_WIDTH = LINE_WIDTH + N_SEGMENTS + 1
"""Columns of a composed joint row: every line and residual switch, plus a rest tail to the common end."""


class Segments(NamedTuple):
    """k trajectories; (k, 7, 9) segment start time, length, start state (p, v, a) and jerk; (k,) durations."""

    t0: np.ndarray
    dt: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    duration: np.ndarray


@numba.njit(cache=True)
def _integrate(dt, j, p, v, a, t0):
    """Fill segment start states (columns 1..) from column 0 and the start times, in place."""
    for r in range(dt.shape[0]):
        t = 0.0
        for s in range(dt.shape[1]):
            t0[r, s] = t
            t += dt[r, s]
            if s + 1 < dt.shape[1]:
                h = dt[r, s]
                p[r, s + 1] = p[r, s] + h * (v[r, s] + h * (a[r, s] / 2 + h * j[r, s] / 6))
                v[r, s + 1] = v[r, s] + h * (a[r, s] + h * j[r, s] / 2)
                a[r, s + 1] = a[r, s] + h * j[r, s]


def segments_from_profiles(dt, j, q0, v0, a0, duration) -> Segments:
    """Segments of k trajectories from (k, 7, w) lengths and jerks and (k, 7) start states."""
    dt = np.ascontiguousarray(dt, dtype=float)
    j = np.ascontiguousarray(j, dtype=float)
    k, width = dt.shape[0], dt.shape[-1]
    p, v, a = (np.zeros((k, NDOF, width)) for _ in range(3))
    p[:, :, 0], v[:, :, 0], a[:, :, 0] = q0, v0, a0
    t0 = np.empty_like(dt)
    rows = (k * NDOF, width)
    _integrate(dt.reshape(rows), j.reshape(rows), p.reshape(rows), v.reshape(rows), a.reshape(rows),
               t0.reshape(rows))
    return Segments(t0, dt, p, v, a, j, np.asarray(duration, dtype=float))


@numba.njit(cache=True)
def _segment_at(t0, r, t):
    s = t0.shape[1] - 1
    while s > 0 and t0[r, s] > t:
        s -= 1
    return s


@numba.njit(cache=True)
def _evaluate(t0, p, v, a, j, duration, times, ndof, q_out, v_out, a_out):
    for k in range(times.shape[0]):
        for m in range(times.shape[1]):
            t = min(max(times[k, m], 0.0), duration[k])
            for d in range(ndof):
                r = k * ndof + d
                s = _segment_at(t0, r, t)
                h = t - t0[r, s]
                q_out[k, m, d] = p[r, s] + h * (v[r, s] + h * (a[r, s] / 2 + h * j[r, s] / 6))
                v_out[k, m, d] = v[r, s] + h * (a[r, s] + h * j[r, s] / 2)
                a_out[k, m, d] = a[r, s] + h * j[r, s]


def _rows(seg: Segments):
    shape = (len(seg.duration) * NDOF, seg.dt.shape[-1])
    return (np.ascontiguousarray(seg.t0).reshape(shape), np.ascontiguousarray(seg.dt).reshape(shape),
            np.ascontiguousarray(seg.p).reshape(shape), np.ascontiguousarray(seg.v).reshape(shape),
            np.ascontiguousarray(seg.a).reshape(shape), np.ascontiguousarray(seg.j).reshape(shape))


def evaluate_segments(seg: Segments, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities, accelerations at ``times`` (k, m) s, each (k, m, 7); times clamped to [0, T]."""
    times = np.ascontiguousarray(np.atleast_2d(np.asarray(times, dtype=float)))
    k, m = times.shape
    if k != len(seg.duration):
        raise ValueError(f"times: expected {len(seg.duration)} rows, one per trajectory, got {k}")
    t0, _, p, v, a, j = _rows(seg)
    q_out, v_out, a_out = np.empty((k, m, NDOF)), np.empty((k, m, NDOF)), np.empty((k, m, NDOF))
    _evaluate(t0, p, v, a, j, seg.duration, times, NDOF, q_out, v_out, a_out)
    return q_out, v_out, a_out


@numba.njit(cache=True)
def _extremes(dt, p, v, a, j, out):
    """Per row: peak |v|, |a|, |j| and min / max position (columns 0..4), exact for cubic segments."""
    for r in range(dt.shape[0]):
        vpk = abs(v[r, 0])
        apk = abs(a[r, 0])
        jpk = 0.0
        qlo = p[r, 0]
        qhi = p[r, 0]
        for s in range(dt.shape[1]):
            h = dt[r, s]
            if h <= 0.0:
                continue
            p0, v0, a0, js = p[r, s], v[r, s], a[r, s], j[r, s]
            jpk = max(jpk, abs(js))
            a1 = a0 + h * js
            v1 = v0 + h * (a0 + h * js / 2)
            p1 = p0 + h * (v0 + h * (a0 / 2 + h * js / 6))
            apk = max(apk, abs(a0), abs(a1))
            vpk = max(vpk, abs(v0), abs(v1))
            qlo = min(qlo, p0, p1)
            qhi = max(qhi, p0, p1)
            if js != 0.0:  # velocity extremum where the acceleration crosses zero
                ts = -a0 / js
                if 0.0 < ts < h:
                    vpk = max(vpk, abs(v0 + ts * (a0 + ts * js / 2)))
            # position extrema where v0 + a0 t + js t²/2 = 0 inside the segment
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
            for i in range(n):
                ts = r1 if i == 0 else r2
                if 0.0 < ts < h:
                    pt = p0 + ts * (v0 + ts * (a0 / 2 + ts * js / 6))
                    qlo = min(qlo, pt)
                    qhi = max(qhi, pt)
        out[r, 0] = vpk
        out[r, 1] = apk
        out[r, 2] = jpk
        out[r, 3] = qlo
        out[r, 4] = qhi


def segment_extremes(seg: Segments) -> dict[str, np.ndarray]:
    """Exact peak |q̇|, |q̈|, |jerk| and the position range of each trajectory and joint, each (k, 7).

    Acceleration is piecewise linear (peaks at segment ends), velocity piecewise quadratic (ends,
    or where the acceleration crosses zero), position piecewise cubic (ends, or velocity roots).
    We compute the position range ourselves: Ruckig 0.19.4's ``position_extrema`` misses the
    backtracking extremum when the start velocity points away from the target (tests show it).
    """
    _, dt, p, v, a, j = _rows(seg)
    out = np.empty((dt.shape[0], 5))
    _extremes(dt, p, v, a, j, out)
    out = out.reshape(len(seg.duration), NDOF, 5)
    return {"velocity": out[:, :, 0], "acceleration": out[:, :, 1], "jerk": out[:, :, 2],
            "position_min": out[:, :, 3], "position_max": out[:, :, 4]}


@numba.njit(cache=True)
def _within(dt, p, v, a, j, ndof, limits, rtol) -> bool:
    """True iff every row's exact peak |v|, |a|, |j| is within ``limits`` (3, ndof) of its joint."""
    out = np.empty((1, 5))
    for r in range(dt.shape[0]):
        _extremes(dt[r:r + 1], p[r:r + 1], v[r:r + 1], a[r:r + 1], j[r:r + 1], out)
        i = r % ndof
        for c in range(3):
            if out[0, c] > limits[c, i] * (1.0 + rtol):
                return False
    return True


def within_limits(seg: Segments, limits: np.ndarray, rtol: float = 1e-9) -> bool:
    """Whether every trajectory's exact peak |q̇|, |q̈|, |jerk| is within ``limits`` (3, 7): v, a, j rows."""
    _, dt, p, v, a, j = _rows(seg)
    return bool(_within(dt, p, v, a, j, NDOF, np.ascontiguousarray(limits, dtype=float), float(rtol)))


def segment_peaks(seg: Segments) -> np.ndarray:
    """Exact peak |q̇|, |q̈|, |jerk| of each trajectory and joint, (k, 7, 3); the lean part of ``segment_extremes``."""
    _, dt, p, v, a, j = _rows(seg)
    out = np.empty((dt.shape[0], 5))
    _extremes(dt, p, v, a, j, out)
    return out[:, :3].reshape(len(seg.duration), NDOF, 3)


@numba.njit(cache=True)
def _ratio_at(q, q_a, d, r, ndof, c, b):
    """min over s ∈ [0, 1] of max_i |q_i − q_a_i − s d_i| / r_i, exactly (c, b are scratch arrays).

    Joint i allows s ∈ [c_i − λ b_i, c_i + λ b_i] with c_i = (q_i − q_a_i)/d_i, b_i = r_i/|d_i|; the
    intervals and [0, 1] meet iff λ >= (c_i − c_k)/(b_i + b_k) for all i, k and λ >= (c_i − 1)/b_i,
    λ >= −c_i/b_i; joints with d_i = 0 need λ >= |q_i − q_a_i|/r_i.
    """
    lam = 0.0
    n = 0
    for i in range(ndof):
        e_i = q[i] - q_a[i]
        if d[i] == 0.0:
            lam = max(lam, abs(e_i) / r[i])
            continue
        c[n] = e_i / d[i]
        b[n] = r[i] / abs(d[i])
        lam = max(lam, (c[n] - 1.0) / b[n], -c[n] / b[n])
        n += 1
    for i in range(n):
        for k in range(i + 1, n):
            lam = max(lam, abs(c[i] - c[k]) / (b[i] + b[k]))
    return lam


@numba.njit(cache=True)
def _ratio(t0, p, v, a, j, duration, n_times, q_a, q_b, r, ndof, ratio, end):
    d = q_b - q_a
    q = np.empty(ndof)
    c = np.empty(ndof)
    b = np.empty(ndof)
    seg = np.empty(ndof, dtype=np.int64)
    last = t0.shape[1] - 1
    for k in range(duration.shape[0]):
        ratio[k] = 0.0
        for i in range(ndof):
            seg[i] = 0
        for m in range(n_times):
            t = duration[k] * m / (n_times - 1)
            for i in range(ndof):
                row = k * ndof + i
                s = seg[i]  # instants increase, so each joint's segment pointer only moves forward
                while s < last and t0[row, s + 1] <= t:
                    s += 1
                seg[i] = s
                h = t - t0[row, s]
                q[i] = p[row, s] + h * (v[row, s] + h * (a[row, s] / 2 + h * j[row, s] / 6))
                if m == n_times - 1:
                    end[k, i] = q[i]
                    end[k, ndof + i] = v[row, s] + h * (a[row, s] + h * j[row, s] / 2)
            ratio[k] = max(ratio[k], _ratio_at(q, q_a, d, r, ndof, c, b))


def corridor_ratio(seg: Segments, q_a, q_b, radius, n_times: int) -> tuple[np.ndarray, np.ndarray]:
    """How far each trajectory leaves the corridor C(r) = {q_a + s(q_b − q_a) + δ : s ∈ [0, 1], |δ_i| <= r_i}.

    Returns, per trajectory, the largest λ over ``n_times`` even instants such that the point lies
    on the boundary of C(λ r) (<= 1 means inside), shape (k,); and the end states (q, q̇) at T, (k, 14).
    """
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    radius = np.asarray(radius, dtype=float)
    if radius.shape != (NDOF,) or np.any(radius <= 0):
        raise ValueError(f"radius: expected {NDOF} positive values, got {radius.tolist()}")
    t0, _, p, v, a, j = _rows(seg)
    k = len(seg.duration)
    ratio = np.empty(k)
    end = np.empty((k, 2 * NDOF))
    _ratio(t0, p, v, a, j, seg.duration, int(n_times), q_a, q_b, radius, NDOF, ratio, end)
    return ratio, end


@numba.njit(cache=True)
def _compose(line_dt, line_j, line_start, res_dt, res_j, res_start, q_a, d, total, t0, dt, jerk, p, v, a):
    """Merge each line row (k, wl) scaled by d_i with residual row (k·7, wr) into (k·7, W) segments,
    then integrate the start states (sum of both parts) through them.

    Between consecutive switches of either part both jerks are constant, so the sum is one
    constant-jerk segment with jerk d_i·j_line + j_res; a part that has ended contributes 0 (it is
    at rest). A rest tail (jerk 0) runs each row to the common duration ``total[k]``.
    """
    ndof = d.shape[0]
    wl = line_dt.shape[1]
    wr = res_dt.shape[1]
    width = dt.shape[1]
    for k in range(line_dt.shape[0]):
        for i in range(ndof):
            r = k * ndof + i
            for c in range(width):
                dt[r, c] = 0.0
                jerk[r, c] = 0.0
            ia = 0
            ib = 0
            end_a = line_dt[k, 0]
            end_b = res_dt[r, 0]
            t = 0.0
            col = 0
            while t < total[k] and col < width:
                t_next = min(end_a, end_b, total[k])
                if t_next > t:
                    jl = d[i] * line_j[k, ia] if ia < wl else 0.0
                    jr = res_j[r, ib] if ib < wr else 0.0
                    dt[r, col] = t_next - t
                    jerk[r, col] = jl + jr
                    col += 1
                    t = t_next
                while ia < wl and end_a <= t:
                    ia += 1
                    end_a = end_a + line_dt[k, ia] if ia < wl else np.inf
                while ib < wr and end_b <= t:
                    ib += 1
                    end_b = end_b + res_dt[r, ib] if ib < wr else np.inf
            p[r, 0] = q_a[i] + line_start[k, 0] * d[i] + res_start[r, 0]
            v[r, 0] = line_start[k, 1] * d[i] + res_start[r, 1]
            a[r, 0] = line_start[k, 2] * d[i] + res_start[r, 2]
    _integrate(dt, jerk, p, v, a, t0)


def compose_segments(line_dt, line_j, line_start, res_dt, res_j, res_start, q_a, q_b, duration) -> Segments:
    """Segments of k references q(t) = q_a + s(t)(q_b − q_a) + r(t), one row per joint.

    ``line_dt``/``line_j`` (k, wl) are the segments of s(t) with start state ``line_start`` (k, 3) =
    (s, ṡ, s̈); ``res_dt``/``res_j`` (k, 7, wr) the residual's per-joint segments with start states
    ``res_start`` (k, 7, 3); ``duration`` (k,) the common end. The start state of row i is the sum of
    the parts, and the positions are integrated from it, so the end state checks both profiles.
    """
    q_a = np.asarray(q_a, dtype=float)
    d = np.asarray(q_b, dtype=float) - q_a
    line_dt = np.ascontiguousarray(line_dt, dtype=float)
    k, wl = line_dt.shape
    wr = np.shape(res_dt)[-1]
    width = wl + wr + 1
    rows = k * NDOF
    t0, dt, jerk, p, v, a = (np.empty((rows, width)) for _ in range(6))
    total = np.ascontiguousarray(duration, dtype=float).reshape(k)
    _compose(line_dt, np.ascontiguousarray(line_j, dtype=float), np.ascontiguousarray(line_start, dtype=float),
             np.ascontiguousarray(res_dt, dtype=float).reshape(rows, wr),
             np.ascontiguousarray(res_j, dtype=float).reshape(rows, wr),
             np.ascontiguousarray(res_start, dtype=float).reshape(rows, 3), q_a, d, total, t0, dt, jerk, p, v, a)
    shape = (k, NDOF, width)
    return Segments(t0.reshape(shape), dt.reshape(shape), p.reshape(shape), v.reshape(shape), a.reshape(shape),
                    jerk.reshape(shape), total)


def line_extremes(line_dt, line_j, line_start) -> np.ndarray:
    """Exact extremes of each line profile s(t): (k, 5) columns peak |ṡ|, |s̈|, |jerk|, min s, max s."""
    dt = np.ascontiguousarray(line_dt, dtype=float)
    j = np.ascontiguousarray(line_j, dtype=float)
    start = np.asarray(line_start, dtype=float).reshape(-1, 3)
    k, width = dt.shape
    p, v, a = (np.zeros((k, width)) for _ in range(3))
    p[:, 0], v[:, 0], a[:, 0] = start[:, 0], start[:, 1], start[:, 2]
    t0 = np.empty_like(dt)
    _integrate(dt, j, p, v, a, t0)
    out = np.empty((k, 5))
    _extremes(dt, p, v, a, j, out)
    return out


def line_range(line_dt, line_j, line_start) -> tuple[np.ndarray, np.ndarray]:
    """Exact (min, max) of each line profile s(t), (k,) each: the reference lies on the segment iff ⊂ [0, 1]."""
    out = line_extremes(line_dt, line_j, line_start)
    return out[:, 3], out[:, 4]
