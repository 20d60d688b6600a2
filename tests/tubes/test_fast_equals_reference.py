"""The fast builder (builder.py) against the reference path (build._build_reference), field for field.

Every float column is compared bitwise (``np.array_equal``, NaN equal to NaN), the rest exactly:
the fast path makes the same Ruckig solves and the same arithmetic, so nothing is allowed to drift.
The segments mix what the planner asks for online: random WAM segments, starts and goals at a
joint limit (clipped boxes, ``position_limit`` failures), joints that do not move, very short and
very long edges; and specs other than the default (per-joint boxes, other residual shares, other
certificate sizes, a corridor cap that fails edges, other limits).

The 10k run is marked slow (2–3 min wall on our shared 2 cores under load, the reference path is ≈3 ms CPU a tube);
the 1k run is the one that always runs.
"""

from __future__ import annotations

import subprocess
import sys
import threading

import numpy as np
import pytest

from chekhov_app.errors import PlanningError
from chekhov_app.robot.limits import NDOF, Limits
from chekhov_app.tubes import (CertificateSpec, DurationPolicy, ReferenceSpec, RegionSpec, TubeSpec, build_tube,
                               build_tubes)
from chekhov_app.tubes import builder as builder_module
from chekhov_app.tubes.build import _build_reference, _configuration, _settings, follower_for
from chekhov_app.tubes.builder import MEMO_SIZE, TubeBuilder, builder_for

BASE = Limits()
VARIANTS = (
    (BASE, TubeSpec()),
    (BASE, TubeSpec(regions=RegionSpec(start_q_rad=[0.02, 0.03, 0.04, 0.03, 0.02, 0.01, 0.05], start_v_rad_s=0.1),
                    reference=ReferenceSpec(0.3, 0.7, 10.0),
                    certificate=CertificateSpec(n_random=5, n_durations=3, random_time_samples=17))),
    (BASE.with_overrides({"acceleration": BASE.acceleration * 0.5, "jerk": BASE.jerk * 2.0}),
     TubeSpec(durations=DurationPolicy(t_hi_min_slack_s=0.0, t_hi_factor=1.0),
              certificate=CertificateSpec(n_random=1, n_durations=2))),
    (BASE, TubeSpec(certificate=CertificateSpec(corridor_cap_rad=0.0489, n_random=24))),
)


def segments(limits: Limits, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` edges (q_a, q_b) of five kinds, in equal shares (see the module doc)."""
    lo, hi = limits.position_lower, limits.position_upper
    q_a = rng.uniform(lo + 0.05, hi - 0.05, (n, NDOF))
    direction = rng.normal(size=(n, NDOF))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    length = np.exp(rng.uniform(np.log(0.05), np.log(3.0), (n, 1)))
    kind = np.arange(n) % 5
    length[kind == 3] = rng.uniform(1e-4, 0.05, (np.sum(kind == 3), 1))
    length[kind == 4] = rng.uniform(2.0, 5.0, (np.sum(kind == 4), 1))
    q_b = np.clip(q_a + length * direction, lo, hi)
    for i in np.flatnonzero(kind == 1):  # one end within 0.03 rad of a joint limit
        j, q = rng.integers(NDOF), (q_a if rng.random() < 0.5 else q_b)
        q[i, j] = lo[j] + rng.uniform(0.0, 0.03) if rng.random() < 0.5 else hi[j] - rng.uniform(0.0, 0.03)
    for i in np.flatnonzero(kind == 2):  # 1..6 joints stay where they are
        still = rng.choice(NDOF, rng.integers(1, NDOF), replace=False)
        q_b[i, still] = q_a[i, still]
    same = np.all(q_a == q_b, axis=1)
    q_b[same, 0] = np.clip(q_a[same, 0] + 0.01, lo[0], hi[0])
    return q_a, q_b


def differing_fields(fast, ref) -> list[str]:
    a, b = fast.row(), ref.row()
    return [k for k in a if not np.array_equal(np.asarray(a[k]), np.asarray(b[k]),
                                               equal_nan=np.asarray(a[k]).dtype.kind == "f")]


@pytest.fixture
def fallbacks(monkeypatch):
    """How often the fast path handed an edge to the reference path (it should not, on these segments)."""
    count = [0]

    def counted(*args, **kwargs):
        count[0] += 1
        return _build_reference(*args, **kwargs)

    monkeypatch.setattr(builder_module, "_build_reference", counted)
    return count


def check_equal(n_default: int, n_variant: int, seed: int, fallbacks) -> None:
    rng = np.random.default_rng(seed)
    total, invalid, bad, on_limit = 0, 0, [], 0
    for v, (limits, spec) in enumerate(VARIANTS):
        n = n_default if v == 0 else n_variant
        q_a, q_b = segments(limits, n, rng)
        follower = follower_for(limits, _settings(limits, spec))
        for i in range(n):
            # the builder itself: build_tube may also retry a failed tube near a limit slower (test_build.py)
            fast = builder_module.builder_for(limits, spec).build(q_a[i], q_b[i], rng=[seed, v, i])
            ref = _build_reference(follower, q_a[i].copy(), q_b[i].copy(), limits, spec,
                                   np.random.default_rng([seed, v, i]), None)
            total += 1
            invalid += not ref.valid
            gap = np.minimum(q_a[i] - limits.position_lower, limits.position_upper - q_a[i])
            on_limit += bool(np.any(gap < 1e-3))
            diff = differing_fields(fast, ref)
            if diff:
                bad.append((v, i, diff))
    assert not bad, f"{len(bad)} of {total} tubes differ; first: {bad[:3]}"
    # the fast path hands an edge to the reference path only when a start corner is (nearly) the node itself at rest:
    # a start within 1 mrad of a limit, where R_i holds no velocity toward it and one corner's residual is a few
    # urad long, too small for the fast path's jerk derivation (1 of 8000 here); the results are equal either way
    assert fallbacks[0] <= on_limit
    assert 0 < invalid < total  # the mix exercises the failure tally too


def test_fast_equals_reference_1k(fallbacks):
    check_equal(600, 134, seed=1, fallbacks=fallbacks)


@pytest.mark.slow
def test_fast_equals_reference_10k(fallbacks):
    check_equal(7000, 1000, seed=2, fallbacks=fallbacks)


def test_caller_generator_ends_in_the_reference_state():
    q_a, q_b = segments(BASE, 20, np.random.default_rng(3))
    follower = follower_for(BASE, TubeSpec())
    for i in range(len(q_a)):
        g_fast, g_ref = np.random.default_rng(i), np.random.default_rng(i)
        if i % 2:  # leave a buffered 32-bit word in the generator
            g_fast.integers(0, 2, size=3)
            g_ref.integers(0, 2, size=3)
        fast = builder_module.builder_for(BASE).build(q_a[i], q_b[i], rng=g_fast)
        ref = _build_reference(follower, q_a[i].copy(), q_b[i].copy(), BASE, TubeSpec(), g_ref, None)
        assert not differing_fields(fast, ref)
        assert g_fast.bit_generator.state == g_ref.bit_generator.state


def test_a_fallback_is_the_reference_tube(fallbacks):
    """An energy that fails with PlanningError sends the edge to the reference path (its "no reference"
    tube), from the generator state the edge started with."""

    def failing_dynamics(q, v, a):
        raise PlanningError("no dynamics here", reason="reference_failed")

    q_a, q_b = segments(BASE, 3, np.random.default_rng(4))
    follower = follower_for(BASE, TubeSpec())
    for i in range(3):
        g_fast, g_ref = np.random.default_rng(i), np.random.default_rng(i)
        fast = builder_module.builder_for(BASE).build(q_a[i], q_b[i], rng=g_fast, inverse_dynamics=failing_dynamics)
        ref = _build_reference(follower, q_a[i].copy(), q_b[i].copy(), BASE, TubeSpec(), g_ref, failing_dynamics)
        assert not fast.valid and fast.reason.startswith("no reference")
        assert not differing_fields(fast, ref)
        assert g_fast.bit_generator.state == g_ref.bit_generator.state
    assert fallbacks[0] == 3


def test_batches_equal_reference_tubes():
    q_a, q_b = segments(BASE, 30, np.random.default_rng(5))
    Q = np.vstack([q_a, q_b])
    E = np.stack([np.arange(30), np.arange(30) + 30], axis=1)
    table = build_tubes(Q, E, BASE, seed=9, chunk_size=7)
    follower = follower_for(BASE, TubeSpec())
    for e in range(30):
        ref = _build_reference(follower, q_a[e].copy(), q_b[e].copy(), BASE, TubeSpec(),
                               np.random.default_rng([9, e]), None)
        assert not differing_fields(table[e], ref)


@pytest.mark.parametrize("q_a, q_b", [
    (np.full(NDOF, 9.0), np.zeros(NDOF)),
    (np.zeros(NDOF), np.r_[np.zeros(NDOF - 1), np.nan]),
    (np.zeros(NDOF - 1), np.zeros(NDOF)),
    (np.zeros(NDOF), np.zeros(NDOF)),
])
def test_bad_input_raises_as_before(q_a, q_b):
    with pytest.raises(ValueError) as fast:
        build_tube(q_a, q_b, BASE)
    with pytest.raises(ValueError) as ref:
        _configuration(q_a, "q_a", BASE)
        _configuration(q_b, "q_b", BASE)
        raise ValueError("q_b: equals q_a; an edge needs two distinct configurations")
    assert str(fast.value) == str(ref.value)


def test_builder_memo_is_by_value_bounded_and_per_thread():
    spec = TubeSpec()
    first = builder_for(BASE, spec)
    assert builder_for(Limits(), TubeSpec()) is first  # equal values, other objects
    assert builder_for(BASE, None) is first
    others = [builder_for(BASE, TubeSpec(certificate=CertificateSpec(n_random=2 + k))) for k in range(MEMO_SIZE)]
    assert len({id(b) for b in others}) == MEMO_SIZE
    assert builder_for(BASE, spec) is not first  # evicted: a bounded memo
    seen = []
    thread = threading.Thread(target=lambda: seen.append(builder_for(BASE, spec)))
    thread.start()
    thread.join()
    assert seen[0] is not builder_for(BASE, spec)  # Ruckig scratch is never shared between threads
    with pytest.raises(ValueError, match="residual_velocity_rad_s"):
        TubeBuilder(BASE, TubeSpec(reference=ReferenceSpec(residual_velocity_rad_s=0.1)))


def test_first_tube_after_import_does_not_stall():
    """The kernels are loaded at import: the first tube costs about what any tube costs."""
    code = ("import time, numpy as np\n"
            "from chekhov_app.tubes import build_tube\n"
            "from chekhov_app.robot.limits import Limits\n"
            "lim = Limits()\n"
            "t = time.process_time()\n"
            "build_tube(np.zeros(7), np.full(7, 0.3), lim, rng=0)\n"
            "print(time.process_time() - t)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert float(out.stdout.split()[-1]) < 0.05
