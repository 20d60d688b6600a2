"""Where per-edge compile work runs: in-process, a local process pool (default), or Dask distributed.

Everything handed to a worker is plain data (numpy arrays, dicts, strings): workers rebuild the robot and the
checker from the recipe, so the same chunk functions run under ``concurrent.futures`` and ``dask.distributed``.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, Callable, Iterable

from ..protocols import Executor, T

__all__ = ["Executor", "SerialExecutor", "dask_client", "local_pool", "run_all"]


class SerialExecutor:
    """Runs each task at submit time; used for tests and tiny roadmaps."""

    def submit(self, fn: Callable[..., T], /, *args: Any) -> Future[T]:
        f: Future[T] = Future()
        try:
            f.set_result(fn(*args))
        except BaseException as err:  # surfaced by result(), as a pool would
            f.set_exception(err)
        return f

    def shutdown(self) -> None:
        pass


def local_pool(workers: int | None = None) -> ProcessPoolExecutor:
    n = max(1, workers or os.cpu_count() or 1)
    return ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("fork"))


def dask_client(address: str):
    """A ``dask.distributed.Client`` connected to ``tcp://HOST:PORT`` (needs the ``cluster`` extra)."""
    try:
        from dask.distributed import Client
    except ImportError as err:  # pragma: no cover - depends on the install
        raise RuntimeError("--dask needs the 'cluster' extra: pip install 'chekhov[cluster]'") from err
    return Client(address, timeout="10s")


def run_all(executor: Executor, fn: Callable, payloads: Iterable[Any], progress=None) -> list:
    futures = [executor.submit(fn, p) for p in payloads]
    out = []
    for f in futures:
        out.append(f.result())
        if progress is not None:
            progress.update(1)
    return out
