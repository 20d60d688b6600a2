"""Piecewise-constant-jerk joint motions (Ruckig's profiles) evaluated in compiled loops.

The certificate checks ~32 trajectories × 64 instants × 7 joints per edge and 20k edges per
roadmap; numpy on arrays this small spends its time in call overhead (≈1.5 ms per edge measured),
so the kernels here are numba loops (≈0.05 ms). Arrays are (rows, 9): one row per (trajectory,
joint), one column per segment (2 brake segments, then Ruckig's 7 phases).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from chekhov_app.robot.limits import NDOF

N_SEGMENTS = 9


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
    """Segments of k trajectories from (k, 7, 9) lengths and jerks and (k, 7) start states."""
    dt = np.ascontiguousarray(dt, dtype=float)
    j = np.ascontiguousarray(j, dtype=float)
    k = dt.shape[0]
    p, v, a = (np.zeros((k, NDOF, N_SEGMENTS)) for _ in range(3))
    p[:, :, 0], v[:, :, 0], a[:, :, 0] = q0, v0, a0
    t0 = np.empty_like(dt)
    rows = (k * NDOF, N_SEGMENTS)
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
    shape = (len(seg.duration) * NDOF, N_SEGMENTS)
    return tuple(np.ascontiguousarray(x).reshape(shape) for x in (seg.t0, seg.dt, seg.p, seg.v, seg.a, seg.j))


def evaluate_segments(seg: Segments, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities, accelerations at ``times`` (k, m) s, each (k, m, 7); times clamped to [0, T]."""
    times = np.ascontiguousarray(np.atleast_2d(np.asarray(times, dtype=float)))
    k, m = times.shape
    if k != len(seg.duration):
        raise ValueError(f"times: expected {len(seg.duration)} rows, one per trajectory, got {k}")
    t0, _, p, v, a, j = _rows(seg)
    out = tuple(np.empty((k, m, NDOF)) for _ in range(3))
    _evaluate(t0, p, v, a, j, seg.duration, times, NDOF, *out)
    return out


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
def _envelope(t0, p, v, a, j, duration, n_group, step_s, q_a, q_b, ndof, r_out, h_out):
    d = q_b - q_a
    dd = 0.0
    for i in range(ndof):
        dd += d[i] * d[i]
    n_groups = duration.shape[0] // n_group
    lo = np.empty(ndof)
    hi = np.empty(ndof)
    seg = np.zeros((n_group, ndof), dtype=np.int64)
    last = t0.shape[1] - 1
    for i in range(ndof):
        r_out[i] = 0.0
    h_max = 0.0
    for g in range(n_groups):
        big_t = 0.0
        for c in range(n_group):
            big_t = max(big_t, duration[g * n_group + c])
        n_inst = int(np.ceil(big_t / step_s)) + 1
        h = big_t / (n_inst - 1)
        h_max = max(h_max, h)
        seg[:, :] = 0
        for m in range(n_inst):
            t = big_t * m / (n_inst - 1)
            proj = 0.0
            for i in range(ndof):
                lo[i] = np.inf
                hi[i] = -np.inf
                for c in range(n_group):
                    r = (g * n_group + c) * ndof + i
                    tc = min(t, duration[g * n_group + c])  # a member may (wrongly) be shorter: hold its end
                    s = seg[c, i]
                    while s < last and t0[r, s + 1] <= tc:
                        s += 1
                    seg[c, i] = s
                    tau = tc - t0[r, s]
                    q = p[r, s] + tau * (v[r, s] + tau * (a[r, s] / 2 + tau * j[r, s] / 6))
                    lo[i] = min(lo[i], q)
                    hi[i] = max(hi[i], q)
                proj += (0.5 * (lo[i] + hi[i]) - q_a[i]) * d[i]
            sp = min(max(proj / dd, 0.0), 1.0)
            for i in range(ndof):
                c_i = 0.5 * (lo[i] + hi[i])
                r_out[i] = max(r_out[i], abs(c_i - q_a[i] - sp * d[i]) + 0.5 * (hi[i] - lo[i]))
    h_out[0] = h_max


def envelope_radius(seg: Segments, n_group: int, q_a, q_b, step_s: float) -> tuple[np.ndarray, float]:
    """Per-joint corridor radius covering every combination of the trajectories in each group.

    Trajectories come in groups of ``n_group`` with one duration per group. Joints of a
    time-synchronised rest-to-rest motion with a fixed feasible duration move independently, so at
    each instant the motions of all combinations (one group member per joint) fill the box
    Π_i [lo_i, hi_i]; the radius r_i = |c_i − p_i(s*)| + w_i (box centre c, half-width w, s* the L2
    projection of c) puts that box inside the corridor around p(s*). Instants are at most
    ``step_s`` apart; returns the radius and the actual largest spacing (for a Lipschitz slack).
    """
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    if len(seg.duration) % n_group:
        raise ValueError(f"envelope_radius: {len(seg.duration)} trajectories do not form groups of {n_group}")
    t0, _, p, v, a, j = _rows(seg)
    r = np.empty(NDOF)
    h = np.empty(1)
    _envelope(t0, p, v, a, j, seg.duration, int(n_group), float(step_s), q_a, q_b, NDOF, r, h)
    return r, float(h[0])
