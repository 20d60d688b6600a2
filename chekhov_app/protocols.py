"""What one layer needs of another, as structural types (``typing.Protocol``).

Each protocol names only the calls its user makes, so a stand-in (a serial executor, a dask client) fits
without inheriting anything. This module imports nothing of the project at run time: any layer can use it.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol, TypeVar

T = TypeVar("T")
T_co = TypeVar("T_co", covariant=True)


class Pending(Protocol[T_co]):
    """A submitted task: ``result()`` blocks for its value or raises its error (a ``concurrent.futures.Future``)."""

    def result(self) -> T_co: ...


class Executor(Protocol):
    """Where chunked compile work runs (tubes, edge checks): ``concurrent.futures`` pools, ``dask.distributed.Client``,
    ``roadmap.executor.SerialExecutor``. Tasks are top-level functions of plain data, so any of them can run them."""

    def submit(self, fn: Callable[..., T], /, *args: Any) -> Pending[T]: ...
