"""Build the flow tube of each directed roadmap edge.

Per edge: regions from the node rule, the exact worst-case minimum time over R_i from 4 residual
solves and one line solve (certificate.py), D and the nominal duration from the policy, the
certificate (22 line and 16 residual solves), the corridor and the weights. ``build_tube`` and
``build_tubes`` run this through a ``TubeBuilder`` (builder.py: the same computation, bitwise, for a
fraction of the cost; docs/tubes.md, "Cost"); ``_build_reference`` is the straightforward version,
kept as its fallback and as the oracle of its equality test. ``build_tubes`` splits edges into
chunks for an executor; the chunk worker is a top-level function of plain arrays and dicts so
process pools and dask can ship it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Sequence

import numpy as np

from chekhov_app.errors import PlanningError
from chekhov_app.protocols import Executor
from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes.certificate import certify, worst_start
from chekhov_app.tubes.follower import SegmentFollower
from chekhov_app.tubes.profiles import evaluate_segments
from chekhov_app.tubes.regions import Region
from chekhov_app.tubes.spec import TubeSpec
from chekhov_app.tubes.tube import COLUMNS, Certificate, FlowTube, TubeTable, Weights

InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``tau = inverse_dynamics(q, v, a)`` for one state, (7,) arrays in rad, rad/s, rad/s² -> N·m."""

ENERGY_MIN_PIECES = 16
"""The energy quadrature splits the motion at every profile switch and into at least this many pieces."""


def _configuration(q, name: str, limits: Limits) -> np.ndarray:
    arr = np.array(q, dtype=float).reshape(-1)
    if arr.shape != (NDOF,):
        raise ValueError(f"{name}: expected {NDOF} joint values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite ({arr.tolist()})")
    out = np.flatnonzero((arr < limits.position_lower) | (arr > limits.position_upper))
    if out.size:
        k = int(out[0])
        raise ValueError(f"{name}: joint {k + 1} = {arr[k]} rad is outside "
                         f"[{limits.position_lower[k]}, {limits.position_upper[k]}]")
    return arr


def _settings(limits: Limits, spec: TubeSpec | None) -> TubeSpec:
    spec = TubeSpec() if spec is None else spec
    if not isinstance(limits, Limits):
        raise ValueError(f"limits: expected a Limits, got {type(limits).__name__}")
    if not isinstance(spec, TubeSpec):
        raise ValueError(f"spec: expected a TubeSpec, got {type(spec).__name__}")
    spec.regions.check_limits(limits)
    rv = spec.reference.residual_velocity_rad_s
    bad = np.flatnonzero(spec.regions.start_v_rad_s >= rv)
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"tube_spec.reference.residual_velocity_rad_s: {rv} must exceed the start box's velocity "
                         f"half-width ({spec.regions.start_v_rad_s[k]} on joint {k + 1})")
    follower_for(limits, spec)  # residual shares below the limits
    return spec


def follower_for(limits: Limits, spec: TubeSpec) -> SegmentFollower:
    """The reference generator of tubes built with ``spec`` under ``limits``."""
    try:
        return SegmentFollower(limits, *spec.reference.shares())
    except ValueError as err:
        raise ValueError(f"tube_spec.reference: {err}") from None


def duration_bounds(t_worst_s: float, t_centre_s: float, spec: TubeSpec) -> tuple[float, float, float]:
    """(T_lo, T_hi, nominal) from the worst-case and centre minimum times (policy in ``DurationPolicy``)."""
    p = spec.durations
    t_lo = (1.0 + p.margin_rel) * t_worst_s + p.margin_s
    t_hi = max(p.t_hi_factor * t_centre_s, t_lo + p.t_hi_min_slack_s)
    return t_lo, t_hi, min(p.nominal_factor * t_lo, t_hi)


def motion_energy(gen: SegmentFollower, q_a, q_b, start: Region, residual_time_s: float, duration_s: float,
                  inverse_dynamics: InverseDynamics) -> float:
    """∫‖τ‖² dt (N²·m²·s) along the tube reference from rest at q_a, lasting ``duration_s``.

    Between profile switches every joint is a polynomial, so τ is smooth there; 2-point
    Gauss–Legendre on each piece (switches plus a uniform split) is exact for ∫‖q̈‖² and
    converges fast otherwise, where a uniform rule would lose accuracy at every kink.
    """
    q_a = np.asarray(q_a, dtype=float)
    x0 = np.concatenate([q_a, np.zeros(NDOF)])
    seg = gen.reference(q_a, q_b, start, residual_time_s, x0, duration_s).segments
    big_t = float(seg.duration[0])
    cuts = np.unique(np.concatenate([np.clip(seg.t0.ravel(), 0.0, big_t),
                                     np.linspace(0.0, big_t, ENERGY_MIN_PIECES + 1)]))
    cuts = cuts[np.concatenate([[True], np.diff(cuts) > 1e-12 * max(1.0, big_t)])]
    mid, half = 0.5 * (cuts[1:] + cuts[:-1]), 0.5 * np.diff(cuts)
    offset = half / np.sqrt(3.0)
    times = np.concatenate([mid - offset, mid + offset])
    q, qd, qdd = (x[0] for x in evaluate_segments(seg, times[None, :]))
    tau = np.array([np.asarray(inverse_dynamics(q[i], qd[i], qdd[i]), dtype=float).reshape(NDOF)
                    for i in range(len(times))])
    return float(np.sum(np.sum(tau * tau, axis=1) * np.concatenate([half, half])))


def _build_reference(gen: SegmentFollower, q_a: np.ndarray, q_b: np.ndarray, limits: Limits, spec: TubeSpec,
                     rng: np.random.Generator, inverse_dynamics: InverseDynamics | None) -> FlowTube:
    """One edge's tube the straightforward way (``worst_start`` + ``certify``, ≈3 ms).

    ``TubeBuilder`` (builder.py) computes the same tube bitwise in a tenth of the time; this stays as
    its fallback for the cases it does not model and as the oracle of its equality test.
    """
    start = spec.regions.start_region(q_a, limits)
    goal = spec.regions.goal_region(q_b, limits)
    kp, kd = spec.controller.gains(NDOF)
    common = dict(q_a=q_a, q_b=q_b, start_region=start, goal_region=goal, max_velocity=limits.velocity,
                  max_acceleration=limits.acceleration, max_jerk=limits.jerk, kp=kp, kd=kd,
                  reseed_threshold_rad=spec.controller.reseed_threshold_rad, residual_velocity=gen.limits_residual[0],
                  residual_acceleration=gen.limits_residual[1], residual_jerk=gen.limits_residual[2])
    path_length = float(np.linalg.norm(q_b - q_a))
    try:
        worst = worst_start(gen, start, q_a, q_b)
        t_lo, t_hi, nominal = duration_bounds(worst.t_min_s, worst.line_time_s, spec)
        energy = float("nan")
        if inverse_dynamics is not None:
            energy = motion_energy(gen, q_a, q_b, start, worst.residual_time_s, nominal, inverse_dynamics)
    except PlanningError as err:  # Ruckig could not even solve the edge's extreme cases: no tube
        inf, nan = float("inf"), float("nan")
        nothing = Certificate(n_kin=0, fail_kin=0, n_vertex_dur=0, fail_vertex=0, failure_bound=1.0,
                              max_end_error=nan, max_duration_error_s=nan, max_deviation_rad=np.full(NDOF, nan))
        tube = FlowTube(**common, residual_time_s=inf, duration_bounds=(inf, inf), nominal_duration_s=inf,
                        t_min_centre_s=nan, corridor_radius=np.full(NDOF, inf), certificate=nothing,
                        weights=Weights(inf, path_length, nan), valid=False, reason=f"no reference: {err}")
        return FlowTube.from_row(tube.row())
    res = certify(q_a, q_b, start, goal, (t_lo, t_hi), limits, spec.certificate, rng, follower=gen, worst=worst)
    valid = not res.failures
    reason = ""
    if not valid:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(res.failures.items()))
        reason = f"certificate failed ({counts}); first: {res.first_failure}"
    tube = FlowTube(
        **common, residual_time_s=worst.residual_time_s, duration_bounds=(t_lo, t_hi), nominal_duration_s=nominal,
        t_min_centre_s=worst.line_time_s, corridor_radius=res.corridor_radius, certificate=res.certificate,
        weights=Weights(nominal, path_length, energy), valid=valid, reason=reason,
    )
    return FlowTube.from_row(tube.row())  # validated, read-only arrays


def build_tube(q_a, q_b, limits: Limits, spec: TubeSpec | None = None, *,
               rng: np.random.Generator | int | Sequence[int] | None = None,
               inverse_dynamics: InverseDynamics | None = None) -> FlowTube:
    """The flow tube of edge q_a → q_b (rest-to-rest, following the straight segment) under ``limits``.

    An edge whose certificate fails is returned with ``valid=False`` and a ``reason``; bad input
    (shape, non-finite, outside the joint limits, q_a == q_b) raises ValueError naming the argument.
    ``energy`` is NaN unless ``inverse_dynamics`` is given.

    Near a joint limit (an end within ``NEAR_LIMIT_RAD``), a failed certificate is tried again with D's lower end
    raised by ``SLOWER_S`` in turn (``DurationPolicy.margin_s``): at the shortest durations the line reaches the limit
    while the residual from R_i's corners has not settled yet, and a slower tube is certified for its own, later D.
    """
    builder = _builder.builder_for(limits, spec)
    tube = builder.build(q_a, q_b, rng=rng, inverse_dynamics=inverse_dynamics)
    if tube.valid or _limit_gap(tube, limits) > NEAR_LIMIT_RAD:
        return tube
    spec = builder.spec
    for extra in SLOWER_S:
        slower = replace(spec, durations=replace(spec.durations, margin_s=spec.durations.margin_s + extra))
        retry = _builder.builder_for(limits, slower).build(q_a, q_b, rng=rng, inverse_dynamics=inverse_dynamics)
        if retry.valid:
            return retry
    return tube


#: How close to a joint limit an edge's end must be for ``build_tube`` to retry a failed certificate slower.
NEAR_LIMIT_RAD = 0.15
#: The extra seconds on D's lower end it tries, in turn. On the Panda's limits, the last 0.1 rad into a goal on a
#: limit: 7 of 40 MotionBenchMaker goals certify at once, 21 / 24 / 27 / 29 with these (docs/robots.md); the rest
#: start from R_i corners moving outward faster than the residual can stop inside the limit, at any duration.
SLOWER_S = (0.25, 0.5, 1.0, 2.0)


def _limit_gap(tube: FlowTube, limits: Limits) -> float:
    """The smallest distance of the tube's ends from a joint limit."""
    ends = np.stack([tube.q_a, tube.q_b])
    return float(np.min(np.minimum(ends - limits.position_lower, limits.position_upper - ends)))


def build_tube_chunk(payload: dict) -> dict[str, np.ndarray]:
    """Worker: tubes of a chunk of edges, plain arrays in and out (see ``build_tubes`` for the keys).

    Each edge draws from ``default_rng([seed, edge_id])``, so results do not depend on chunking.
    """
    builder = _builder.builder_for(Limits(**payload["limits"]), TubeSpec.from_dict(payload["spec"]))
    q_a, q_b = np.asarray(payload["q_a"], dtype=float), np.asarray(payload["q_b"], dtype=float)
    tubes = [
        builder.build_seeded(q_a[i].copy(), q_b[i].copy(), [int(payload["seed"]), int(e)],
                             payload.get("inverse_dynamics"))
        for i, e in enumerate(payload["edge_ids"])
    ]
    return TubeTable.from_tubes(tubes).to_arrays()


def _edge_array(edges, n_nodes: int) -> np.ndarray:
    arr = np.asarray(edges)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"edges: expected an integer array of shape (m, 2), got {arr.dtype} {arr.shape}")
    bad = np.flatnonzero((arr < 0).any(1) | (arr >= n_nodes).any(1))
    if bad.size:
        raise ValueError(f"edges[{int(bad[0])}]: node id {arr[bad[0]].tolist()} outside 0..{n_nodes - 1}")
    loops = np.flatnonzero(arr[:, 0] == arr[:, 1])
    if loops.size:
        raise ValueError(f"edges[{int(loops[0])}]: self-loop at node {int(arr[loops[0], 0])}")
    return arr.astype(np.int64)


def build_tubes(Q, edges, limits: Limits, spec: TubeSpec | None = None, *, seed: int = 0,
                inverse_dynamics: InverseDynamics | None = None, executor: Executor | None = None,
                chunk_size: int = 512) -> TubeTable:
    """Tubes of all directed ``edges`` (m, 2) between nodes ``Q`` (n, 7), in edge order.

    ``executor`` is anything with ``submit(fn, payload)`` returning a future with ``result()``
    (``concurrent.futures`` pools, ``dask.distributed.Client``); None runs in-process. With a
    process pool, ``inverse_dynamics`` must be picklable (a top-level function or a partial of one).
    """
    spec = _settings(limits, spec)
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != NDOF:
        raise ValueError(f"Q: expected shape (n, {NDOF}), got {Q.shape}")
    for i in range(len(Q)):
        _configuration(Q[i], f"Q[{i}]", limits)
    E = _edge_array(edges, len(Q))
    same = np.flatnonzero(np.all(Q[E[:, 0]] == Q[E[:, 1]], axis=1))
    if same.size:
        raise ValueError(f"edges[{int(same[0])}]: nodes {E[same[0]].tolist()} have the same configuration")
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ValueError(f"chunk_size: must be a positive integer ({chunk_size!r})")
    if len(E) == 0:
        return TubeTable({name: np.zeros((0, *shape), dtype=dtype) for name, (shape, dtype) in COLUMNS.items()})
    base = {"limits": limits.as_dict(), "spec": spec.to_dict(), "seed": int(seed),
            "inverse_dynamics": inverse_dynamics}
    payloads = [dict(base, q_a=Q[E[s:s + chunk_size, 0]], q_b=Q[E[s:s + chunk_size, 1]],
                     edge_ids=np.arange(s, min(s + chunk_size, len(E))))
                for s in range(0, len(E), chunk_size)]
    if executor is None:
        results = [build_tube_chunk(p) for p in payloads]
    else:
        futures = [executor.submit(build_tube_chunk, p) for p in payloads]
        results = [f.result() for f in futures]
    return TubeTable.concat([TubeTable(r) for r in results])



from chekhov_app.tubes import builder as _builder  # noqa: E402  (builder.py imports this module's helpers)
