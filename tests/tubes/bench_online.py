"""Micro-benchmark of the online tube build (docs/tubes.md, "Cost"): CPU time per tube, and where it goes.

    python tests/tubes/bench_online.py [--edges 1000] [--seed 0] [--against COMMIT]

Edges are roadmap-like (``measure.random_edges`` 0.12 rad inside the limits, ≈0.05–3 rad long); each is
built as the planner builds an online tube (``TubeBuilder.build_seeded(q_a, q_b, None)``). Prints one
JSON object: median / p95 CPU µs per tube, with the shortcuts (corner memo, corridor bound) on and off,
interleaved in one process; the same edges' Ruckig calls alone (the lines, the interior residuals) and
the certificate kernel alone, replayed from what the builds passed them; and ``TubeTable[e]`` against
``FlowTube.from_row``. ``--against COMMIT`` also builds with builder.py and kernels.py of that commit
(its kernels compiled without cache, ≈20 s), interleaved, and checks that its tubes are bitwise these.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from chekhov_app.robot.limits import Limits
from chekhov_app.tubes import TubeSpec, build_tubes, kernels
from chekhov_app.tubes import builder as builder_module
from chekhov_app.tubes.builder import TubeBuilder
from chekhov_app.tubes.measure import random_edges
from chekhov_app.tubes.tube import FlowTube

ROOT = Path(__file__).resolve().parents[2]


def _stats(us: list[float]) -> dict[str, float]:
    return {"median_us": round(float(np.median(us)), 1), "p95_us": round(float(np.percentile(us, 95)), 1)}


def _cpu_us(fn, *args) -> float:
    t = time.thread_time_ns()
    fn(*args)
    return (time.thread_time_ns() - t) / 1e3


def _old_builder(commit: str, limits: Limits, spec: TubeSpec):
    """A TubeBuilder of builder.py + kernels.py at ``commit`` (the rest of the package is today's)."""
    tmp = Path(tempfile.mkdtemp())
    for name in ("builder", "kernels"):
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:chekhov_app/tubes/{name}.py"], check=True,
                             capture_output=True, text=True).stdout
        (tmp / f"{name}.py").write_text(src.replace("cache=True", "cache=False"))
    mods: dict[str, Any] = {}
    for name in ("kernels", "builder"):
        spec_ = importlib.util.spec_from_file_location(f"chekhov_app.tubes._bench_{name}", tmp / f"{name}.py")
        assert spec_ is not None and spec_.loader is not None
        mod = importlib.util.module_from_spec(spec_)
        if name == "builder":
            sys.modules["chekhov_app.tubes.kernels"], real = mods["kernels"], sys.modules["chekhov_app.tubes.kernels"]
            try:
                spec_.loader.exec_module(mod)
            finally:
                sys.modules["chekhov_app.tubes.kernels"] = real
            setattr(mod, "kernels", mods["kernels"])
        else:
            spec_.loader.exec_module(mod)
        mods[name] = mod
    return mods["builder"].TubeBuilder(limits, spec)


def _same(a: FlowTube, b: FlowTube) -> bool:
    x, y = a.row(), b.row()
    return all(np.array_equal(np.asarray(x[k]), np.asarray(y[k]), equal_nan=np.asarray(x[k]).dtype.kind == "f")
               for k in x)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--edges", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", default=None, help="a commit whose builder.py and kernels.py to compare with")
    args = ap.parse_args(argv)
    limits, spec = Limits(), TubeSpec()
    q_a, q_b = random_edges(limits, args.edges, np.random.default_rng(args.seed), margin_rad=0.12)
    fast, plain = TubeBuilder(limits, spec), TubeBuilder(limits, spec)
    plain.set_shortcuts(False)
    old = _old_builder(args.against, limits, spec) if args.against else None
    contenders = {"shortcuts_on": fast, "shortcuts_off": plain, **({"against": old} if old else {})}
    for b in contenders.values():  # warm: memo, Ruckig objects, the old kernels' compile
        for i in range(min(20, args.edges)):
            b.build_seeded(q_a[i].copy(), q_b[i].copy(), None)
    times: dict[str, list[float]] = {k: [] for k in contenders}
    for i in range(args.edges):
        for name, b in contenders.items():
            times[name].append(_cpu_us(b.build_seeded, q_a[i].copy(), q_b[i].copy(), None))
    mismatches = 0
    if old is not None:
        for i in range(min(300, args.edges)):
            mismatches += not _same(fast.build_seeded(q_a[i].copy(), q_b[i].copy(), [7, i]),
                                    old.build_seeded(q_a[i].copy(), q_b[i].copy(), [7, i]))

    # the same edges' Ruckig calls and kernel, replayed alone from what one more build passed them
    cur: list[tuple] = []
    lines, solve, packed = fast._lines, builder_module._solve_residuals, kernels.certify_packed

    def spy_lines(*a):
        cur.append(("ruckig_lines", lines, a[0], a[1], []))
        return lines(*a)

    def spy_solve(*a):
        if a[0] is fast._inner[0]:  # the corners' solve is a memo miss, rare: not counted
            cur.append(("ruckig_interior_residuals", solve, *a[:3], list(a[3]), list(a[4]), []))
        return solve(*a)

    def spy_kernel(*a):
        cur.append(("kernel", packed, *[x.copy() if isinstance(x, np.ndarray) else x for x in a]))
        return packed(*a)

    per_edge: dict[str, list[float]] = {"ruckig_lines": [], "ruckig_interior_residuals": [], "kernel": []}
    fast._lines = spy_lines  # type: ignore[method-assign]
    builder_module._solve_residuals, kernels.certify_packed = spy_solve, spy_kernel  # type: ignore[assignment]
    try:
        for i in range(args.edges):
            cur.clear()
            fast.build_seeded(q_a[i].copy(), q_b[i].copy(), None)
            for k in per_edge:
                per_edge[k].append(sum(_cpu_us(c[1], *c[2:]) for c in cur if c[0] == k))
    finally:
        del fast._lines
        builder_module._solve_residuals, kernels.certify_packed = solve, packed

    # reading roadmap tubes back
    m = min(200, args.edges)
    table = build_tubes(np.vstack([q_a[:m], q_b[:m]]), np.stack([np.arange(m), np.arange(m) + m], axis=1), limits)
    cols = table.to_arrays()
    t_row = [_cpu_us(lambda e=e: FlowTube.from_row({k: c[e] for k, c in cols.items()})) for e in range(m)]
    t_get = [_cpu_us(lambda e=e: table[e]) for e in range(m)]
    out = {"edges": args.edges, **{f"build_{k}": _stats(v) for k, v in times.items()},
           **{k: _stats(v) for k, v in per_edge.items()},
           "from_row": _stats(t_row), "table_getitem": _stats(t_get)}
    if old is not None:
        out["against"] = args.against
        out["median_ratio_against_over_on"] = round(float(np.median(times["against"]) / np.median(times["shortcuts_on"])), 3)
        out["bitwise_mismatches_of_300"] = mismatches
    return out


if __name__ == "__main__":
    print(json.dumps(main()))
