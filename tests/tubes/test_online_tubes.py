"""The online-tube shortcuts of the fast builder (builder.py, kernels.py) change no bit of any tube.

- The corner memo: a joint's 4 corner residuals are kept by their exact start values, so a hit
  must be what a fresh Ruckig solve gives.
- The corridor bound: a random reference whose own residual clears the corridor by a margin far
  above rounding is not sampled; its flag must be what sampling gives.
- Raw PCG64 draws: ``build_seeded`` decodes a fresh PCG64's outputs as a Generator would;
  ``build_checked`` draws through the Generator itself.

``check_shortcuts`` builds edges both ways (shortcuts and raw draws, against a builder with the
shortcuts off drawing through a Generator: the builder as it was before them) and compares every
field bitwise: 2k edges in the default run (≈3 s CPU), 10k marked slow (≈16 s CPU). Against the
straightforward reference path (``build._build_reference``), test_fast_equals_reference.py runs 1k
by default and 10k marked slow.
"""

from __future__ import annotations

import numpy as np
import pytest

from chekhov_app.robot.limits import NDOF
from chekhov_app.tubes import TubeSpec, build_tubes, kernels
from chekhov_app.tubes import builder as builder_module
from chekhov_app.tubes.builder import TubeBuilder
from chekhov_app.tubes.tube import FlowTube

from .test_fast_equals_reference import BASE, VARIANTS, differing_fields, segments


@pytest.fixture
def kernel_stats(monkeypatch):
    """Per built tube: how many random references the corridor bound passed (kernel stats[8])."""
    passed: list[float] = []
    packed = kernels.certify_packed

    def spy(*args):
        packed(*args)
        passed.append(float(args[-1][8]))

    monkeypatch.setattr(kernels, "certify_packed", spy)
    return passed


def check_shortcuts(n_default: int, n_variant: int, seed: int, kernel_stats) -> None:
    rng = np.random.default_rng(seed)
    bad, total, misses, exercised = [], 0, 0, 0.0
    for v, (limits, spec) in enumerate(VARIANTS):
        n = n_default if v == 0 else n_variant
        q_a, q_b = segments(limits, n, rng)
        fast, plain = TubeBuilder(limits, spec), TubeBuilder(limits, spec)
        plain.set_shortcuts(False)
        solve = fast._solve_corners
        calls = [0]

        def counted(c0, c1, solve=solve, calls=calls):
            calls[0] += 1
            return solve(c0, c1)

        fast._solve_corners = counted  # type: ignore[method-assign]
        for i in range(n):
            kernel_stats.clear()
            a = fast.build_seeded(q_a[i].copy(), q_b[i].copy(), [seed, v, i])
            exercised += kernel_stats[0] if v == 0 and kernel_stats else 0.0
            b = plain.build_checked(q_a[i].copy(), q_b[i].copy(), np.random.default_rng([seed, v, i]))
            total += 1
            diff = differing_fields(a, b)
            if diff:
                bad.append((v, i, diff))
        misses += calls[0]
    assert not bad, f"{len(bad)} of {total} tubes differ; first: {bad[:3]}"
    # the shortcuts were taken, not bypassed: most corners came from the memo (clipped boxes are its
    # misses), and the bound passed most random references of the default spec (16 per tube)
    assert misses < 0.2 * total
    assert exercised > 0.8 * n_default * 16


def test_shortcuts_change_no_tube_2k(kernel_stats):
    check_shortcuts(1400, 200, seed=11, kernel_stats=kernel_stats)


@pytest.mark.slow
def test_shortcuts_change_no_tube_10k(kernel_stats):
    check_shortcuts(7000, 1000, seed=12, kernel_stats=kernel_stats)


def test_corner_memo_hit_is_the_fresh_solve():
    """Edges whose start boxes round alike share their corner residuals bit for bit; a clipped box is new."""
    builder = TubeBuilder(BASE, TubeSpec())
    q = np.full(NDOF, 0.5)
    first = builder.build_seeded(q, np.full(NDOF, 0.9), 1)
    slots = len(builder._corner_slot)
    second = builder.build_seeded(np.full(NDOF, 0.5), np.full(NDOF, 0.2), 2)  # same q_a: all 7 joints hit
    assert len(builder._corner_slot) == slots == NDOF
    fresh = TubeBuilder(BASE, TubeSpec())
    assert not differing_fields(second, fresh.build_seeded(np.full(NDOF, 0.5), np.full(NDOF, 0.2), 2))
    assert first.residual_time_s == second.residual_time_s
    at_limit = np.r_[BASE.position_lower[0], np.full(NDOF - 1, 0.5)]  # joint 1's box is clipped: one new slot
    builder.build_seeded(at_limit, np.full(NDOF, 0.2), 3)
    assert len(builder._corner_slot) == NDOF + 1


def test_corner_memo_is_bounded(monkeypatch):
    monkeypatch.setattr(builder_module, "CORNER_MEMO_SIZE", 2 * NDOF)
    builder = TubeBuilder(BASE, TubeSpec())
    rng = np.random.default_rng(5)
    for k in range(6):  # joint limits clip every box differently: every edge is new
        q_a = BASE.position_lower + rng.uniform(0.0, 0.02, NDOF)
        builder.build_seeded(q_a, np.zeros(NDOF), k)
        assert len(builder._corner_slot) <= 2 * NDOF


def test_unseeded_tubes_draw_afresh_and_per_process(monkeypatch):
    builder = TubeBuilder(BASE, TubeSpec())
    source = builder._entropy_source()
    state = source.state["state"]["state"]
    builder.build_seeded(np.zeros(NDOF), np.full(NDOF, 0.3), None)
    assert builder._entropy_source() is source and source.state["state"]["state"] != state
    monkeypatch.setattr(builder_module.os, "getpid", lambda: -1)  # as in a forked worker
    assert builder._entropy_source() is not source


def test_table_rows_equal_from_row():
    """``TubeTable[e]`` skips re-validating its own columns; the tube is ``from_row``'s, field for field and type."""
    q_a, q_b = segments(BASE, 20, np.random.default_rng(8))
    table = build_tubes(np.vstack([q_a, q_b]), np.stack([np.arange(20), np.arange(20) + 20], axis=1), BASE)
    cols = table.to_arrays()
    for e in range(len(table)):
        fast, checked = table[e], FlowTube.from_row({k: c[e] for k, c in cols.items()})
        assert not differing_fields(fast, checked)
        assert all(type(x) is type(y) for x, y in zip(fast.row().values(), checked.row().values()))
        for arr in (fast.q_a, fast.start_region.lo, fast.goal_region.hi, fast.corridor_radius,
                    fast.certificate.max_deviation_rad):
            assert not arr.flags.writeable
    assert table[-1].q_a.tolist() == table[19].q_a.tolist()
    with pytest.raises(IndexError):
        table[20]
    with pytest.raises(ValueError, match="tube.q_a"):
        FlowTube.from_row(dict(table[0].row(), q_a=np.zeros(3)))  # rows from elsewhere are still checked
