"""Fast flow-tube construction: what depends only on (limits, spec) is built once per builder.

The per-edge reference path (``build._build_reference``: ``worst_start`` + ``certify`` through a
``SegmentFollower``) spends most of its time in call overhead, not arithmetic: a new follower per
tube, one Ruckig call and one profile read per residual, Python lists and numpy calls on arrays of
4–64 rows. ``TubeBuilder`` computes the same tube from the same Ruckig solves with the same
arithmetic, so its output is bitwise the reference's (tests/tubes/test_fast_equals_reference.py):

- Ruckig objects, limit rows, gains and validation are made once per (limits, spec).
- The 4 corner residuals of a joint depend on its own start box only (``Synchronization.No`` solves
  every DOF on its own), and the box's offsets from q_a repeat across edges (q_a ± δ rounded at q_a's
  binade), so they are kept per joint (``_corners_of``); a miss is one unsynchronised 28-DOF solve.
  The interior random starts' residuals are one more solve per edge. A random *vertex* start reuses
  the corner residuals (its joint j is corner k's joint j), as the certificate's vertex sweep argues.
- Lines start from rest through two pre-set 1-DOF inputs (shared limits, then full limits), all of an
  edge's in one loop; the floats read from Ruckig go to the kernel in one packed buffer.
- Everything after the solves is one compiled call (``kernels.certify_packed``).

What is not read from Ruckig: the brake segments, zero for every start solved here (at rest, or a
residual start with zero acceleration and speed below R; each residual solve checks that its phases
sum to Ruckig's own per-DOF durations), and the residual jerks, which the kernel derives (a
time-optimal profile has one of 4 sign patterns of ±J).
Seeded draws come straight from a fresh ``PCG64(seed)``, decoded as a ``Generator`` decodes them;
a caller's generator is drawn from through numpy itself, so it ends in the same state; unseeded
tubes draw from one entropy-seeded stream per builder and process.
Anything out of the ordinary (a Ruckig error or retry, a brake, a jerk pattern in doubt, a random
start that rounds outside the box, energy failing) rebuilds the edge through the reference path
from the same random state, so the result never depends on the path. ``set_shortcuts(False)``
turns the corner memo and the corridor bound off (the same tubes, for tests and benchmarks).
"""

from __future__ import annotations

import math
import os
import struct
import threading
from typing import NoReturn, Sequence, TypedDict

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from chekhov_app.errors import PlanningError
from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes import kernels
from chekhov_app.tubes.build import (InverseDynamics, _build_reference, _configuration, _settings,
                                     duration_bounds, follower_for, motion_energy)
from chekhov_app.tubes.kernels import LINE_RECORD, PHASES, RANDOM_CHECKS, SWEEP_CHECKS
from chekhov_app.tubes.regions import STATE_DIM
from chekhov_app.tubes.spec import TubeSpec
from chekhov_app.tubes.tube import REASON_CHARS, Certificate, FlowTube, Weights, failure_bound, trusted_region

MEMO_SIZE = 8
CORNER_MEMO_SIZE = 4096
"""Joints' corner residuals a builder keeps (``TubeBuilder._corners_of``); when full it starts afresh."""


class _Fixed(TypedDict):
    """The FlowTube fields that every tube of one builder shares: its limits, gains and residual split."""

    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    reseed_threshold_rad: float
    residual_velocity: np.ndarray
    residual_acceleration: np.ndarray
    residual_jerk: np.ndarray
"""Builders kept per thread by ``builder_for`` (a process rarely uses more than one set of limits and spec)."""
_ZERO14 = [0.0] * (2 * PHASES)
_NO_RAW = np.zeros(0, dtype=np.uint64)
_WORKING = Result.Working
_DEFAULT_SPEC = TubeSpec()


class _Fallback(Exception):
    """The fast path met a case it does not model; the reference path builds this edge."""


class _BadInput(Exception):
    """A configuration outside the limits, non-finite, or q_a == q_b: ``build`` raises the reference's ValueError."""


def _read_only(values) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.setflags(write=False)
    return arr


def _residual_input(k: int, limits_residual: np.ndarray) -> tuple[Ruckig, InputParameter, Trajectory]:
    """Ruckig for k residuals side by side: k·7 unsynchronised DOFs to rest at 0 under R."""
    inp = InputParameter(k * NDOF)
    inp.synchronization = Synchronization.No
    inp.target_position = [0.0] * (k * NDOF)
    inp.current_acceleration = [0.0] * (k * NDOF)
    inp.max_velocity = np.tile(limits_residual[0], k).tolist()
    inp.max_acceleration = np.tile(limits_residual[1], k).tolist()
    inp.max_jerk = np.tile(limits_residual[2], k).tolist()
    return Ruckig(k * NDOF), inp, Trajectory(k * NDOF)


def _solve_residuals(otg: Ruckig, inp: InputParameter, traj: Trajectory, e: list[float], v: list[float],
                     buf: list[float]) -> list[float]:
    """Residuals from (e, v, 0) to rest: appends each DOF's 7 phase lengths to ``buf`` and returns
    Ruckig's per-DOF durations (the certificate kernel checks that the phases sum to them, and
    derives the jerks)."""
    inp.current_position = e
    inp.current_velocity = v
    try:
        result = otg.calculate(inp, traj)
    except Exception:  # RuckigError: the reference path retries from 1 nrad away
        raise _Fallback from None
    if result != _WORKING:
        raise _Fallback
    for prof in traj.profiles[0]:
        buf += prof.t
    return traj.independent_min_durations


class TubeBuilder:
    """Builds the flow tubes of one (limits, spec), bitwise as ``build._build_reference`` does, faster.

    Construction validates ``limits`` and ``spec`` as ``build_tube`` does and raises the same
    ValueErrors. It owns Ruckig scratch objects, so it is not thread-safe: keep one per thread
    (``builder_for`` does).
    """

    def __init__(self, limits: Limits, spec: TubeSpec | None = None):
        spec = _settings(limits, spec)
        self.limits, self.spec = limits, spec
        self.follower = follower_for(limits, spec)
        f, cs = self.follower, spec.certificate
        self._shared = np.array(f.limits_shared)
        self._full = np.array(f.limits_full)
        self._lower = np.array(limits.position_lower)
        self._upper = np.array(limits.position_upper)
        reg = spec.regions
        self._start_hw = np.stack([reg.start_q_rad, reg.start_v_rad_s]).astype(float)
        self._goal_hw = np.stack([reg.goal_q_rad, reg.goal_v_rad_s]).astype(float)
        self._check_limits = np.stack([limits.velocity, limits.acceleration, limits.jerk, limits.position_lower,
                                       limits.position_upper]).astype(float)
        # the last entry turns on the corridor bound (kernels._clear_of_corridor); see set_shortcuts
        self._params = np.array([cs.end_tol, cs.duration_tol_s, cs.corridor_safety, 1.0], dtype=float)
        self._memoise = True
        self._n_times = int(cs.random_time_samples)
        self._res_jerk = np.array(f.limits_residual[2])
        self._n_vert = cs.n_random // 2
        self._n_inner = cs.n_random - self._n_vert
        kp, kd = spec.controller.gains(NDOF)
        self._fixed = _Fixed(
            max_velocity=_read_only(limits.velocity), max_acceleration=_read_only(limits.acceleration),
            max_jerk=_read_only(limits.jerk), kp=_read_only(kp), kd=_read_only(kd),
            reseed_threshold_rad=float(spec.controller.reseed_threshold_rad),
            residual_velocity=_read_only(f.limits_residual[0]),
            residual_acceleration=_read_only(f.limits_residual[1]),
            residual_jerk=_read_only(f.limits_residual[2]))
        self._line_otg = Ruckig(1)
        self._rest_inp = InputParameter(1)  # the line from rest at s = 0 under the shared limits
        self._cont_inp = InputParameter(1)  # its continuation from the switch under the full limits
        for inp in (self._rest_inp, self._cont_inp):
            inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
            inp.target_position = [1.0]
        self._p1, self._p2 = Trajectory(1), Trajectory(1)
        self._corners = _residual_input(4, f.limits_residual)
        self._inner = _residual_input(self._n_inner, f.limits_residual)  # n_random >= 1: never empty
        # corner memo: (joint, offsets lo/hi, speeds lo/hi) -> slot of its 4 residuals in the store
        self._corner_slot: dict[tuple[int, float, float, float, float], int] = {}
        self._store_t = np.empty((CORNER_MEMO_SIZE, 4, PHASES))
        self._store_d = np.empty((CORNER_MEMO_SIZE, 4))
        self._entropy: tuple[int, np.random.BitGenerator] | None = None
        # the Ruckig floats of one edge, packed at once (kernels.certify_packed has the layout)
        n_flt = (cs.n_durations + cs.n_random) * LINE_RECORD + self._n_inner * NDOF * (PHASES + 1) + cs.n_durations
        self._pack = struct.Struct(f"={n_flt}d").pack_into
        self._flt = np.empty(n_flt)
        self._flt_buffer = self._flt.data  # a memoryview on it, what pack_into writes to

    # ------------------------------------------------------------------ public

    def build(self, q_a, q_b, *, rng: np.random.Generator | int | Sequence[int] | None = None,
              inverse_dynamics: InverseDynamics | None = None) -> FlowTube:
        """The flow tube of edge q_a → q_b, as ``build_tube`` documents (same checks, same errors)."""
        q_a = np.array(q_a, dtype=float).reshape(-1)
        q_b = np.array(q_b, dtype=float).reshape(-1)
        if q_a.shape != (NDOF,) or q_b.shape != (NDOF,):
            self._raise_bad_input(q_a, q_b)
        if isinstance(rng, (np.random.Generator, np.random.BitGenerator)):
            return self.build_checked(q_a, q_b, np.random.default_rng(rng), inverse_dynamics)
        return self.build_seeded(q_a, q_b, rng, inverse_dynamics)

    def build_checked(self, q_a: np.ndarray, q_b: np.ndarray, rng: np.random.Generator,
                      inverse_dynamics: InverseDynamics | None = None) -> FlowTube:
        """``build`` for fresh, writeable (7,) float arrays (the tube keeps them, read-only) and a Generator,
        which is left as ``build_tube`` would leave it."""
        state = rng.bit_generator.state
        try:  # the caller keeps rng: draw through numpy itself, so its state ends exactly as build_tube's
            return self._fast(q_a, q_b, None, rng, inverse_dynamics)
        except _BadInput:
            self._raise_bad_input(q_a, q_b)
        except _Fallback:
            rng.bit_generator.state = state
            return _build_reference(self.follower, q_a, q_b, self.limits, self.spec, rng, inverse_dynamics)

    def build_seeded(self, q_a: np.ndarray, q_b: np.ndarray, seed,
                     inverse_dynamics: InverseDynamics | None = None) -> FlowTube:
        """``build_checked`` with ``np.random.default_rng(seed)`` for an int or a sequence of ints: the draws
        come straight from a fresh ``PCG64(seed)`` (the bit generator ``default_rng`` would wrap), decoded as
        the Generator decodes them (``kernels.draw_samples``), so the tube is bitwise ``build_tube``'s.

        ``seed=None`` (fresh randomness: an online tube) draws from one entropy-seeded PCG64 per builder
        (and per process, so forked workers do not share a stream) instead of seeding a new one per
        tube, which cost a twentieth of a tube; every tube still gets draws of its own.
        """
        bitgen = self._entropy_source() if seed is None else np.random.PCG64(seed)
        try:
            return self._fast(q_a, q_b, bitgen, None, inverse_dynamics)
        except _BadInput:
            self._raise_bad_input(q_a, q_b)
        except _Fallback:
            rng = np.random.default_rng(seed)  # None: fresh entropy, the reference's own draws
            return _build_reference(self.follower, q_a, q_b, self.limits, self.spec, rng, inverse_dynamics)

    def _entropy_source(self) -> np.random.BitGenerator:
        pid = os.getpid()
        if self._entropy is None or self._entropy[0] != pid:
            self._entropy = (pid, np.random.PCG64())
        return self._entropy[1]

    def set_shortcuts(self, on: bool) -> None:
        """Turn the corner memo and the corridor bound off (False) or on (the default).

        Both are exact, so the tubes are the same either way; off, every corner residual is solved
        afresh and every random reference's corridor is sampled at every instant, as the builder did
        before them. tests/tubes/test_online_tubes.py compares the two on 10k edges.
        """
        self._memoise = bool(on)
        self._params[3] = 1.0 if on else 0.0

    def _raise_bad_input(self, q_a, q_b) -> NoReturn:
        _configuration(q_a, "q_a", self.limits)
        _configuration(q_b, "q_b", self.limits)
        raise ValueError("q_b: equals q_a; an edge needs two distinct configurations")

    # ------------------------------------------------------------------ lines

    def _line_time(self, switch: float) -> float:
        """Duration of the fastest line from rest (``SegmentFollower.line`` with duration 0)."""
        p1 = self._p1
        inp = self._rest_inp
        inp.minimum_duration = None
        self._solve(inp, p1)
        d1 = p1.duration
        if d1 <= switch:
            return d1
        cont = self._cont_inp
        cont.current_position, cont.current_velocity, cont.current_acceleration = p1.at_time(switch)
        cont.minimum_duration = None
        self._solve(cont, self._p2)
        return switch + self._p2.duration

    def _lines(self, switches: list[float], durations: list[float], buf: list[float]) -> None:
        """``SegmentFollower.line`` from rest for each (switch, duration): appends each record
        (``kernels.LINE_RECORD``) to ``buf``. One loop for all of an edge's lines, with Ruckig's objects
        in locals: what is left per line is Ruckig's own calls (two solves, their profiles, one state)."""
        calc, p1, p2 = self._line_otg.calculate, self._p1, self._p2
        inp, cont = self._rest_inp, self._cont_inp
        try:
            for switch, duration in zip(switches, durations):
                inp.minimum_duration = duration if duration > 0.0 else None
                if calc(inp, p1) != _WORKING:
                    raise _Fallback
                prof = p1.profiles[0][0]
                d1 = p1.duration
                if d1 <= switch:
                    buf += (1.0, switch, d1)
                    buf += prof.t
                    buf += prof.j
                    buf += _ZERO14
                    continue
                cont.current_position, cont.current_velocity, cont.current_acceleration = p1.at_time(switch)
                rest = duration - switch
                cont.minimum_duration = rest if rest > 0.0 else None
                if calc(cont, p2) != _WORKING:
                    raise _Fallback
                buf += (0.0, switch, switch + p2.duration)
                buf += prof.t
                buf += prof.j
                prof = p2.profiles[0][0]
                buf += prof.t
                buf += prof.j
        except Exception:  # RuckigError: the reference path retries from 1 nrad away
            raise _Fallback from None

    def _solve(self, inp: InputParameter, traj: Trajectory) -> None:
        try:
            result = self._line_otg.calculate(inp, traj)
        except Exception:  # RuckigError: the reference path retries from 1 nrad away
            raise _Fallback from None
        if result != _WORKING:
            raise _Fallback

    # ------------------------------------------------------------------ corners

    def _corners_of(self, c0: list[float], c1: list[float]) -> np.ndarray:
        """Memo slots (7,) of the edge's corner residuals, solving them if any joint's are new.

        Joint i's 4 corner starts (offsets e_lo, e_hi and speeds ±v of its start box, relative to
        q_a) are the same for most edges: the box is q_a ± δ, so e is δ rounded at q_a's binade, and
        only a box clipped at a joint limit is new. ``Synchronization.No`` solves each DOF on its own,
        so a joint's residuals are a function of its own start: a memo hit is bitwise the solve.
        """
        memo = self._corner_slot
        if not self._memoise:
            memo.clear()
        slots = np.empty(NDOF, dtype=np.int64)
        for i in range(NDOF):
            slot = memo.get((i, c0[i], c0[14 + i], c1[i], c1[7 + i]))
            if slot is None:
                return self._solve_corners(c0, c1)
            slots[i] = slot
        return slots

    def _solve_corners(self, c0: list[float], c1: list[float]) -> np.ndarray:
        phases: list[float] = []
        dur = _solve_residuals(*self._corners, c0, c1, phases)
        memo = self._corner_slot
        if len(memo) + NDOF > CORNER_MEMO_SIZE:
            memo.clear()
        t = np.array(phases).reshape(4, NDOF, PHASES)
        d = np.array(dur).reshape(4, NDOF)
        slots = np.empty(NDOF, dtype=np.int64)
        for i in range(NDOF):
            key = (i, c0[i], c0[14 + i], c1[i], c1[7 + i])
            slot = memo.get(key)
            if slot is None:
                slot = memo[key] = len(memo)
                self._store_t[slot] = t[:, i]
                self._store_d[slot] = d[:, i]
            slots[i] = slot
        return slots

    # ------------------------------------------------------------------ one edge

    def _fast(self, q_a: np.ndarray, q_b: np.ndarray, bitgen: np.random.BitGenerator | None,
              rng: np.random.Generator | None, inverse_dynamics: InverseDynamics | None) -> FlowTube:
        """The tube, or _Fallback / _BadInput. The draws come from ``bitgen``'s raw output when it is given
        (a fresh PCG64, or the builder's entropy stream: ``kernels.draw_samples`` decodes them as a
        Generator would), else through the caller's Generator ``rng``."""
        spec, cs = self.spec, self.spec.certificate
        boxes = np.empty((4, STATE_DIM))
        corners = np.empty((2, 4 * NDOF))
        d = np.empty(NDOF)
        line_limits = np.empty((2, 3))
        status = kernels.edge_setup(q_a, q_b, self._lower, self._upper, self._start_hw, self._goal_hw, self._shared,
                                    self._full, boxes, corners, d, line_limits)
        if status:
            raise _BadInput
        (sv, sa, sj), (fv, fa, fj) = line_limits.tolist()
        inp = self._rest_inp
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [sv], [sa], [sj]
        inp = self._cont_inp
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [fv], [fa], [fj]

        # worst start: the 4 corner residuals (its max is the switch time tau) and the fastest line
        c0, c1 = corners.tolist()
        corner_t, corner_dur = np.empty((4 * NDOF, PHASES)), np.empty(4 * NDOF)
        kernels.gather_corners(self._store_t, self._store_d, self._corners_of(c0, c1), corner_t, corner_dur)
        tau = max(corner_dur.tolist())
        line_time = self._line_time(tau)
        t_lo, t_hi, nominal = duration_bounds(max(line_time, tau), line_time, spec)
        energy = float("nan")
        if inverse_dynamics is not None:
            try:
                energy = motion_energy(self.follower, q_a, q_b, trusted_region(boxes[0], boxes[1]), tau, nominal,
                                       inverse_dynamics)
            except PlanningError:
                raise _Fallback from None

        # the vertex sweep's durations, as np.linspace spreads them over D (their lines are solved below)
        nd = cs.n_durations
        step = (t_hi - t_lo) / (nd - 1)
        durations = [t_lo + 0.0 * i for i in range(nd)] if step == 0 else [i * step + t_lo for i in range(nd)]
        durations[-1] = t_hi

        # random part: certify's draws (Region.sample_vertices, Region.sample, uniform T), then start-mode plans
        n, nv, ni = cs.n_random, self._n_vert, self._n_inner
        if bitgen is not None:
            raw = bitgen.random_raw(nv * NDOF + ni * STATE_DIM + n)
            bits = np.empty((nv, STATE_DIM), dtype=np.int64)
            u_inner, u_time = np.empty((ni, STATE_DIM)), np.empty(n)
        else:
            assert rng is not None
            raw, bits = _NO_RAW, rng.integers(0, 2, size=(nv, STATE_DIM))
            u_inner = rng.random((ni, STATE_DIM))
            u_time = rng.random(n)
        rand_x, inner_start = np.empty((n, STATE_DIM)), np.empty((2, ni * NDOF))
        taus, rand_t = np.empty(n), np.empty(n)
        if not kernels.draw_samples(raw, u_inner, u_time, boxes[0], boxes[1], q_a, corner_dur, t_lo, t_hi, bits,
                                    rand_x, inner_start, taus, rand_t):
            raise _Fallback  # an interior start rounded outside the box: a re-seed, the reference path's case
        inner: list[float] = []
        idur = _solve_residuals(*self._inner, inner_start[0].tolist(), inner_start[1].tolist(), inner)
        taus_l = taus[:nv].tolist() + [max(idur[s:s + NDOF]) for s in range(0, ni * NDOF, NDOF)]
        lines: list[float] = []
        self._lines([tau] * nd + [max(tau, tau_s) for tau_s in taus_l], durations + rand_t.tolist(), lines)
        taus = np.array(taus_l)
        lines += inner
        lines += idur
        lines += durations
        self._pack(self._flt_buffer, 0, *lines)

        sweep_flags = np.empty((nd * 4, len(SWEEP_CHECKS)), dtype=np.bool_)
        rand_flags = np.empty((n, len(RANDOM_CHECKS)), dtype=np.bool_)
        corridor, max_dev, stats = np.empty(NDOF), np.empty(NDOF), np.empty(9)
        kernels.certify_packed(self._flt, nd, n, ni, q_a, q_b, d, boxes[2:], self._check_limits, corner_t, corner_dur,
                               self._res_jerk, corners, inner_start, rand_x, bits, rand_t, taus, tau, self._params,
                               self._n_times, sweep_flags, rand_flags, corridor, max_dev, stats)
        end_s, dur_s, end_r, dur_r, bad_sweep, bad_rand, brake, underived, _ = stats.tolist()
        if brake or underived:  # a brake segment, or residual jerks the kernel could not tell
            raise _Fallback
        failures: dict[str, int] = {}
        notes: list[str] = []
        fail_vertex = fail_kin = 0
        if bad_sweep:
            _tally(sweep_flags, SWEEP_CHECKS, "vertex", np.repeat(durations, 4), failures, notes)
            fail_vertex = int(np.sum(~sweep_flags.all(axis=1).reshape(nd, 4).all(axis=1)))
        if bad_rand:
            _tally(rand_flags, RANDOM_CHECKS, "random", rand_t, failures, notes)
            fail_kin = int(np.sum(~rand_flags.all(axis=1)))
        if cs.corridor_cap_rad is not None and np.any(corridor > cs.corridor_cap_rad):
            failures["corridor_cap"] = failures.get("corridor_cap", 0) + 1
            notes.append(f"corridor {corridor.max():.4f} rad exceeds cap {cs.corridor_cap_rad}")
        reason = ""
        if failures:
            counts = ", ".join(f"{k} {v}" for k, v in sorted(failures.items()))
            reason = f"certificate failed ({counts}); first: {notes[0] if notes else ''}"[:REASON_CHARS]
        for arr in (boxes, corridor, max_dev, q_a, q_b):
            arr.setflags(write=False)
        cert = Certificate(n_kin=n, fail_kin=fail_kin, n_vertex_dur=nd, fail_vertex=fail_vertex,
                           failure_bound=failure_bound(n, fail_kin), max_end_error=max(end_s, end_r),
                           max_duration_error_s=max(dur_s, dur_r), max_deviation_rad=max_dev)
        return FlowTube(q_a=q_a, q_b=q_b, start_region=trusted_region(boxes[0], boxes[1]),
                        goal_region=trusted_region(boxes[2], boxes[3]), duration_bounds=(t_lo, t_hi),
                        nominal_duration_s=nominal, t_min_centre_s=line_time, residual_time_s=tau,
                        corridor_radius=corridor, certificate=cert,
                        weights=Weights(nominal, math.sqrt(d.dot(d)), energy), valid=not failures, reason=reason,
                        **self._fixed)


def _tally(flags: np.ndarray, names: tuple[str, ...], label: str, requested: np.ndarray,
           failures: dict[str, int], notes: list[str]) -> None:
    """``certificate._tally``: per check, in order, the failure count and a note naming the first T."""
    for c, name in enumerate(names):
        bad = np.flatnonzero(~flags[:, c])
        if bad.size:
            key = f"{label}_{name}"
            failures[key] = failures.get(key, 0) + int(bad.size)
            notes.append(f"{label} {name} at T={requested[bad[0]]:.6f}")


_local = threading.local()
# per thread: builders by (id(limits), id(spec)), holding both alive, and by (limits, spec) value
_Memo = tuple[dict[tuple[int, int], tuple[Limits, TubeSpec, "TubeBuilder"]],
              dict[tuple[Limits, TubeSpec], "TubeBuilder"]]


def builder_for(limits: Limits, spec: TubeSpec | None = None) -> TubeBuilder:
    """The ``TubeBuilder`` of (limits, spec), from a bounded memo.

    The memo is per thread (a builder owns Ruckig scratch) and holds at most ``MEMO_SIZE`` builders,
    keyed by the immutable ``Limits`` and ``TubeSpec`` values; a second map by object identity skips
    hashing them when a caller passes the same objects again. It is invisible except in time: a
    builder computes what a fresh one would.
    """
    spec = _DEFAULT_SPEC if spec is None else spec
    memo: _Memo | None = getattr(_local, "memo", None)
    if memo is None:
        memo = _local.memo = ({}, {})
    by_id, by_value = memo
    hit = by_id.get((id(limits), id(spec)))
    if hit is not None:
        return hit[2]
    key = (limits, spec)
    try:
        builder, hashable = by_value.get(key), True
    except TypeError:  # not a Limits / TubeSpec: the builder says which
        builder, hashable = None, False
    if builder is None:
        builder = TubeBuilder(limits, spec)
        if hashable:
            _bounded_put(by_value, key, builder)
    _bounded_put(by_id, (id(limits), id(spec)), (limits, spec, builder))  # keeps both alive: the ids stay theirs
    return builder


def _bounded_put(memo: dict, key, value) -> None:
    if len(memo) >= MEMO_SIZE:
        del memo[next(iter(memo))]
    memo[key] = value


kernels.warm()  # load the compiled kernels now, not in the first online tube (docs/tubes.md, "Cost")
