"""Shared benchmark helpers: timing statistics, progress bars, memory, isolated runs and report files.

Every benchmark writes its results under ``docs/benchmarks/`` as CSV (one row per measured configuration), JSON
(everything, for later analysis), a markdown summary and a PNG plot. Benchmarks run on a shared, noisy machine, so
they report ratios against baselines measured in the same run, next to the absolute numbers.
"""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
import platform
import queue
import resource
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_OUT = Path("docs") / "benchmarks"


@dataclass(frozen=True)
class TimingStats:
    """Order statistics of a list of durations, in milliseconds (a dataclass: as a tuple, ``count`` hid
    ``tuple.count``)."""

    count: int
    p50_ms: float
    p95_ms: float
    max_ms: float
    mean_ms: float

    @classmethod
    def of(cls, seconds: Sequence[float]) -> TimingStats:
        a = np.asarray(seconds, float) * 1e3
        if a.size == 0:
            nan = float("nan")
            return cls(0, nan, nan, nan, nan)
        return cls(
            int(a.size), float(np.percentile(a, 50)), float(np.percentile(a, 95)), float(a.max()), float(a.mean())
        )

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


class Stopwatch:
    """``with Stopwatch() as sw: ...`` then ``sw.s`` (wall seconds, perf_counter)."""

    def __enter__(self) -> Stopwatch:
        self._t0 = time.perf_counter()
        self.s = 0.0
        return self

    def __exit__(self, *exc: object) -> None:
        self.s = time.perf_counter() - self._t0


def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def peak_rss_bytes() -> int:
    """Peak resident set size of this process (ru_maxrss is KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def rss_bytes() -> int:
    """Current resident set size."""
    try:
        import psutil

        return int(psutil.Process().memory_info().rss)
    except ImportError:  # pragma: no cover - psutil is a bench dependency
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def progress(total: int, desc: str):
    """A tqdm progress bar on stderr."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", dynamic_ncols=True, file=sys.stderr)


def machine_info() -> dict[str, Any]:
    info: dict[str, Any] = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "load_avg_1m": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "numpy": np.__version__,
    }
    try:
        with open("/proc/cpuinfo") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        info["cpu"] = names[0] if names else platform.processor()
    except OSError:
        info["cpu"] = platform.processor()
    return info


def _child(target: Callable[..., Any], kwargs: dict[str, Any], q: Any) -> None:
    def tick(n: int = 1) -> None:
        q.put(("tick", n))

    try:
        result = target(tick=tick, **kwargs)
        q.put(("done", result))
    except BaseException:  # report everything to the parent; the child exits anyway
        q.put(("error", traceback.format_exc()))


def run_isolated(target: Callable[..., Any], kwargs: dict[str, Any], on_tick: Callable[[int], None]) -> Any:
    """Run ``target(tick=..., **kwargs)`` in a fresh process (spawned, so peak RSS is its own) and return its result.

    ``target`` must be importable (module level) and its result picklable; it calls ``tick(n)`` to advance the
    parent's progress bar.
    """
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=_child, args=(target, kwargs, q), daemon=True)
    proc.start()
    try:
        while True:
            try:
                kind, payload = q.get(timeout=1.0)
            except queue.Empty:
                if not proc.is_alive():
                    raise RuntimeError(f"benchmark worker died (exit code {proc.exitcode})") from None
                continue
            if kind == "tick":
                on_tick(payload)
            elif kind == "done":
                return payload
            else:
                raise RuntimeError(f"benchmark worker failed:\n{payload}")
    finally:
        proc.join(timeout=10)
        if proc.is_alive():
            proc.terminate()


def out_dir(path: Path | str) -> Path:
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    return p


def write_csv(path: Path, rows: Iterable[dict[str, Any]]) -> Path:
    rows = list(rows)
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for row in rows:
            w.writerow({k: _fmt(v) for k, v in row.items()})
    return path


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def _jsonable(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o


def write_json(path: Path, obj: Any) -> Path:
    path.write_text(json.dumps(_jsonable(obj), indent=1) + "\n")
    return path


def write_markdown(path: Path, text: str) -> Path:
    path.write_text(text.rstrip() + "\n")
    return path


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            if not np.isfinite(v):
                return "–"
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def figure(nrows: int, ncols: int, size: tuple[float, float]):
    """A matplotlib figure on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(nrows, ncols, figsize=size, squeeze=False)


def save_figure(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
