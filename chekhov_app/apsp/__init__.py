"""Dynamic all-pairs shortest paths (Demetrescu-Italiano) with a compiled numba core.

Importing the package loads (or, the first time, compiles) every kernel and runs it once on a tiny graph, so no
interactive call waits on the JIT.
"""

from __future__ import annotations

from .dynamic import DynamicAPSP, UpdateStats
from ._warmup import warm_up

__all__ = ["DynamicAPSP", "UpdateStats", "warm_up"]

warm_up()
