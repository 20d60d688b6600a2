"""Measurements behind docs/tubes.md: build cost, worst-case falsification, corridor coverage, reference cost.

Run ``python -m chekhov_app.tubes.measure [--edges N] [--seed S] [--falsify K] [--pool W]``; it prints
one JSON object. Timings are wall and CPU per edge on whatever machine runs it (ours: 2 shared cores).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes.build import _build_reference, _configuration, _settings, build_tube, build_tubes, follower_for
from chekhov_app.tubes.certificate import worst_start
from chekhov_app.tubes.profiles import corridor_ratio, evaluate_segments
from chekhov_app.tubes.reference import reference, tube_generator
from chekhov_app.tubes.spec import TubeSpec
from chekhov_app.tubes.tube import FlowTube


def random_edges(limits: Limits, n: int, rng: np.random.Generator,
                 margin_rad: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """``n`` edges (q_a, q_b) inside the joint limits, lengths spread like roadmap edges (≈0.05–3 rad)."""
    lo, hi = limits.position_lower + margin_rad, limits.position_upper - margin_rad
    q_a = rng.uniform(lo, hi, size=(n, NDOF))
    direction = rng.normal(size=(n, NDOF))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    length = np.exp(rng.uniform(np.log(0.05), np.log(3.0), size=(n, 1)))
    q_b = np.clip(q_a + length * direction, lo, hi)
    return q_a, q_b


def falsify_worst_case(tube: FlowTube, rng: np.random.Generator, *, n_random: int = 200, n_ascent: int = 3,
                       ascent_iters: int = 60) -> dict[str, float]:
    """Try to beat the exact corner maximum of the reference's minimum time over R_i.

    Each candidate x0 is timed by ``reference(tube, x0, 0)`` (the fastest reference from x0): random
    interior points and random vertices, then coordinate ascent (per coordinate, try both bounds and
    two interior points) from the best few. Returns the corner max and the best found by each;
    "beaten" if any exceeds the corner max by more than 1e-9 s.
    """
    gen = tube_generator(tube)
    region = tube.start_region
    corner = worst_start(gen, region, tube.q_a, tube.q_b).t_min_s

    def t_min(x) -> float:
        return reference(tube, x, 0.0, generator=gen).duration

    samples = np.vstack([region.sample(rng, n_random // 2), region.sample_vertices(rng, n_random - n_random // 2)])
    times = np.array([t_min(x) for x in samples])
    best_random = float(times.max())
    best_ascent = -np.inf
    for x in samples[np.argsort(times)[-n_ascent:]]:
        x = x.copy()
        f = t_min(x)
        for _ in range(ascent_iters // len(x) + 1):
            improved = False
            for i in rng.permutation(len(x)):
                for value in (region.lo[i], region.hi[i], region.lo[i] + 0.618 * (region.hi[i] - region.lo[i]),
                              region.lo[i] + 0.382 * (region.hi[i] - region.lo[i])):
                    y = x.copy()
                    y[i] = value
                    fy = t_min(y)
                    if fy > f + 1e-12:
                        x, f, improved = y, fy, True
            if not improved:
                break
        best_ascent = max(best_ascent, f)
    return {"corner_max_s": corner, "random_max_s": best_random, "ascent_max_s": float(best_ascent),
            "beaten": bool(max(best_random, best_ascent) > corner + 1e-9),
            "t_lo_s": tube.duration_bounds[0]}


def corridor_coverage(tube: FlowTube, rng: np.random.Generator, n: int = 200,
                      n_times: int = 256) -> dict[str, float]:
    """Largest corridor ratio λ over fresh random (x0, T) pairs through ``reference``: C(λ·corridor_radius)
    just holds every sampled point, so <= 1 means the certified corridor covers them."""
    gen = tube_generator(tube)
    region = tube.start_region
    t_lo, t_hi = tube.duration_bounds
    x0 = np.vstack([region.sample(rng, n // 2), region.sample_vertices(rng, n - n // 2)])
    worst = 0.0
    for x in x0:
        seg = reference(tube, x, rng.uniform(t_lo, t_hi), generator=gen).segments
        ratio, _ = corridor_ratio(seg, tube.q_a, tube.q_b, tube.corridor_radius, n_times)
        worst = max(worst, float(ratio[0]))
    return {"max_ratio": worst, "max_corridor_rad": float(tube.corridor_radius.max())}


def reference_call_us(tube: FlowTube, rng: np.random.Generator, n: int = 400) -> dict[str, float]:
    """Median and 95th-percentile CPU time of one ``reference`` call (µs; CPU, so that other jobs on a shared
    machine do not count), from R_i (start mode) and from mid-edge states (re-seed mode: a point part way
    along the segment, pushed by up to 0.02 rad and 0.3 rad/s)."""
    gen = tube_generator(tube)
    t_lo, t_hi = tube.duration_bounds
    starts = tube.start_region.sample(rng, n)
    s = rng.uniform(0.2, 0.8, n)
    q = tube.q_a + s[:, None] * (tube.q_b - tube.q_a) + rng.uniform(-0.02, 0.02, (n, NDOF))
    v = (tube.q_b - tube.q_a) / t_lo * rng.uniform(0.3, 1.0, (n, 1)) + rng.uniform(-0.3, 0.3, (n, NDOF))
    out = {}
    for name, xs in (("start", starts), ("reseed", np.concatenate([q, v], axis=1))):
        times = []
        for x in xs:
            t = time.process_time()
            reference(tube, x, rng.uniform(t_lo, t_hi), generator=gen)
            times.append(time.process_time() - t)
        out[f"reference_{name}_cpu_us_median"] = 1e6 * float(np.median(times))
        out[f"reference_{name}_cpu_us_p95"] = 1e6 * float(np.percentile(times, 95))
    return out


def reseed_absorb(tube: FlowTube, rng: np.random.Generator, n: int = 40) -> dict[str, int]:
    """Re-seeds part way along the nominal reference, as the executive makes them after a push.

    The state at a random time of the nominal reference from rest at q_a, positions pushed by up to 0.02 rad and
    velocities by up to 0.3 rad/s (times U(0, 1)), the reference acceleration as a0 and the remaining nominal time.
    Counts how often the segment reference meets it, how often plain 7-DOF Ruckig under the same limits would
    (the previous reference), and each mode.
    """
    gen = tube_generator(tube)
    T = tube.nominal_duration_s
    nominal = reference(tube, np.concatenate([tube.q_a, np.zeros(NDOF)]), T, generator=gen)
    out = {"reseeds": n, "met": 0, "direct_met": 0, "start": 0, "reseed": 0, "direct": 0}
    for _ in range(n):
        t = rng.uniform(0.02, 0.95) * T
        q, qd, qdd = (x[0, 0] for x in evaluate_segments(nominal.segments, np.array([[t]])))
        x = np.concatenate([q + rng.uniform(-0.02, 0.02, NDOF), qd + rng.uniform(-0.3, 0.3, NDOF) * rng.uniform()])
        ref = reference(tube, x, T - t, a0=qdd, generator=gen)
        out[ref.mode] += 1
        out["met"] += int(ref.duration <= T - t + 1e-9)
        out["direct_met"] += int(gen.direct(x, tube.q_b, T - t, qdd).duration <= T - t + 1e-9)
    return out


def build_cost(n_edges: int = 1000, seed: int = 0) -> dict[str, float]:
    """Per-tube time of ``build_tube`` and of the reference path as ``build_tube`` ran it before the fast
    builder (validation, a new ``SegmentFollower``, ``build._build_reference``), interleaved on the same
    random edges and seeds in one process, so machine load hits both alike. ms; CPU (what the tube costs)
    and wall (what a caller waits, other jobs included), median and p95, and the ratios of the medians."""
    limits, spec = Limits(), TubeSpec()
    q_a, q_b = random_edges(limits, n_edges, np.random.default_rng(seed))

    def before(i: int) -> FlowTube:
        s = _settings(limits, spec)
        a, b = _configuration(q_a[i], "q_a", limits), _configuration(q_b[i], "q_b", limits)
        return _build_reference(follower_for(limits, s), a, b, limits, s, np.random.default_rng([seed, i]), None)

    build_tube(q_a[0], q_b[0], limits, spec)
    before(0)
    times: dict[str, list[float]] = {k: [] for k in ("fast_cpu", "fast_wall", "reference_cpu", "reference_wall")}
    for i in range(n_edges):
        for name, fn in (("fast", lambda: build_tube(q_a[i], q_b[i], limits, spec, rng=[seed, i])),
                         ("reference", lambda: before(i))):
            wall, cpu = time.perf_counter(), time.process_time()
            fn()
            times[f"{name}_cpu"].append(time.process_time() - cpu)
            times[f"{name}_wall"].append(time.perf_counter() - wall)
    out: dict[str, float] = {"edges": n_edges}
    for name, values in times.items():
        out[f"{name}_ms_median"] = 1e3 * float(np.median(values))
        out[f"{name}_ms_p95"] = 1e3 * float(np.percentile(values, 95))
    for kind in ("cpu", "wall"):
        out[f"speedup_{kind}_median"] = out[f"reference_{kind}_ms_median"] / out[f"fast_{kind}_ms_median"]
    return out


def measure(n_edges: int = 400, seed: int = 0, n_falsify: int = 20, pool_workers: int = 0) -> dict[str, object]:
    """Build cost (in-process, one core; and with a process pool if ``pool_workers``), certificate
    figures, falsifier and corridor checks."""
    limits = Limits()
    rng = np.random.default_rng(seed)
    q_a, q_b = random_edges(limits, n_edges, rng)
    build_tube(q_a[0], q_b[0], limits)  # warm the compiled kernels
    Q = np.vstack([q_a, q_b])
    edges = np.stack([np.arange(n_edges), np.arange(n_edges) + n_edges], axis=1)
    wall, cpu = time.perf_counter(), time.process_time()
    table = build_tubes(Q, edges, limits, TubeSpec(), seed=seed)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    pooled = {}
    if pool_workers:
        from concurrent.futures import ProcessPoolExecutor

        wall_pool = time.perf_counter()
        with ProcessPoolExecutor(max_workers=pool_workers) as pool:
            build_tubes(Q, edges, limits, TubeSpec(), seed=seed, executor=pool, chunk_size=256)
        wall_pool = time.perf_counter() - wall_pool
        pooled = {"pool_workers": pool_workers, "pool_wall_s": wall_pool,
                  "pool_per_edge_wall_ms": 1e3 * wall_pool / n_edges}
    bounds = table.duration_bounds
    t_min_c = table.column("t_min_centre_s")
    fals = [falsify_worst_case(table[e], rng) for e in range(min(n_falsify, n_edges))]
    cover = [corridor_coverage(table[e], rng) for e in range(min(n_falsify, n_edges))]
    timing = reference_call_us(table[0], rng)
    absorb = [reseed_absorb(table[e], rng) for e in range(min(n_falsify, n_edges))]
    corridor = table.column("corridor_radius")
    return {
        "edges": n_edges,
        "per_edge_wall_ms": 1e3 * wall / n_edges,
        "per_edge_cpu_ms": 1e3 * cpu / n_edges,
        "valid_fraction": float(table.valid.mean()),
        "reasons": sorted({r for r in table.column("reason").tolist() if r})[:5],
        "cert_samples_total": int(table.column("cert_n_kin").sum()),
        "cert_failures_total": int(table.column("cert_fail_kin").sum()),
        "pooled_failure_bound": table.pooled_failure_bound(),
        "max_end_error": float(table.column("cert_max_end_error").max()),
        "max_duration_error_s": float(table.column("cert_max_duration_error_s").max()),
        "t_lo_over_t_min_centre_median": float(np.median(bounds[:, 0] / t_min_c)),
        "t_lo_over_t_min_centre_max": float(np.max(bounds[:, 0] / t_min_c)),
        "corridor_rad_median": float(np.median(corridor.max(axis=1))),
        "corridor_rad_max": float(corridor.max()),
        "falsifier_edges": len(fals),
        "falsifier_beaten": int(sum(f["beaten"] for f in fals)),
        "falsifier_max_gap_s": float(max(max(f["random_max_s"], f["ascent_max_s"]) - f["corner_max_s"]
                                         for f in fals)),
        "corridor_coverage_max_ratio": float(max(c["max_ratio"] for c in cover)),
        **timing,
        **({f"reseed_{k}": int(sum(a[k] for a in absorb)) for k in absorb[0]} if absorb else {}),
        **pooled,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m chekhov_app.tubes.measure", description=__doc__)
    parser.add_argument("--edges", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--falsify", type=int, default=20, help="edges to run the falsifier and corridor check on")
    parser.add_argument("--pool", type=int, default=0, help="also time a process pool with this many workers")
    parser.add_argument("--cost", action="store_true",
                        help="only time build_tube against the reference path (build_cost) on --edges edges")
    args = parser.parse_args(argv)
    if args.cost:
        print(json.dumps(build_cost(args.edges, args.seed), indent=2))
        return
    print(json.dumps(measure(args.edges, args.seed, args.falsify, args.pool), indent=2))


if __name__ == "__main__":
    main()
