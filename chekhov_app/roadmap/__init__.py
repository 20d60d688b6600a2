"""Tube-based roadmap: sampled nodes, flow-tube edges, swept-volume index, cache and parallel compile."""

from .roadmap import CompileStats, Roadmap, cache_stem

__all__ = ["CompileStats", "Roadmap", "cache_stem"]
