"""Roadmap nodes learned from fallback paths: what they link to, a cap with least-recently-used eviction, and
a hash-checked file next to the roadmap cache so they survive a restart.

When the sampling fallback finds a way the graph did not have, its interior states join the live graph (the
experience-based idea of Lightning / Thunder, kept here in our own roadmap), so the same query is a lookup
the next time. Only the learned nodes and their links are stored; links reach compiled nodes (stable ids
under the roadmap key) or earlier learned nodes (by position in the file). Links to authored poses that were
never compiled are not stored: those poses are saved to the scene, and the next compile holds them.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import count
from ..tubes import FlowTube, TubeTable
from . import cache
from .cache import _p

#: At most this many learned nodes are kept; past it the least recently used one leaves the graph.
LEARNED_CAP = 256
FORMAT = "chekhov.learned.1"


@dataclass
class LearnedNode:
    """One learned vertex: its configuration and its links ``{other vertex: (tube self->other, other->self)}``."""

    q: np.ndarray
    links: dict[int, tuple[FlowTube, FlowTube]]
    last_used: int = 0


@dataclass
class LearnedStore:
    """The learned vertices of one live graph (vertex id -> node), in the order they were learned."""

    n_compiled: int
    cap: int = LEARNED_CAP
    nodes: dict[int, LearnedNode] = field(default_factory=dict)
    clock: int = 0

    def __post_init__(self) -> None:
        self.cap = count("cap", self.cap, 0, math.inf)

    def __len__(self) -> int:
        return len(self.nodes)

    def add(self, v: int, q: np.ndarray, links: dict[int, tuple[FlowTube, FlowTube]]) -> None:
        self.clock += 1
        self.nodes[int(v)] = LearnedNode(np.array(q, float), dict(links), self.clock)

    def touch(self, vertices) -> bool:
        """Mark learned vertices on a plan's path as used now; True when any was learned."""
        hit = [int(v) for v in vertices if int(v) in self.nodes]
        if hit:
            self.clock += 1
            for v in hit:
                self.nodes[v].last_used = self.clock
        return bool(hit)

    def over_cap(self) -> list[int]:
        """Learned vertices to evict (least recently used first) so that at most ``cap`` remain."""
        extra = len(self.nodes) - self.cap
        if extra <= 0:
            return []
        return [v for v, _ in sorted(self.nodes.items(), key=lambda kv: kv[1].last_used)[:extra]]

    def remove(self, v: int) -> None:
        self.nodes.pop(int(v), None)
        for node in self.nodes.values():
            node.links.pop(int(v), None)

    # ------------------------------------------------------------------------------------ file form

    def to_arrays(self) -> dict[str, np.ndarray]:
        order = list(self.nodes)
        pos = {v: i for i, v in enumerate(order)}
        q = np.array([self.nodes[v].q for v in order], float).reshape(-1, 7)
        src, dst, learned, fw, bw = [], [], [], [], []
        for i, v in enumerate(order):
            for u, (t_out, t_in) in self.nodes[v].links.items():
                if u < self.n_compiled:
                    dst.append(u)
                    learned.append(False)
                elif u in pos and pos[u] < i:
                    dst.append(pos[u])
                    learned.append(True)
                else:
                    continue  # an authored pose (not compiled) or a later learned node (stored with that node)
                src.append(i)
                fw.append(t_out)
                bw.append(t_in)
        arrays = {"q": q, "link_src": np.array(src, np.int64), "link_dst": np.array(dst, np.int64),
                  "link_learned": np.array(learned, bool),
                  "last_used": np.array([self.nodes[v].last_used for v in order], np.int64)}
        if fw:
            arrays |= {f"fw_{k}": c for k, c in TubeTable.from_tubes(fw).to_arrays().items()}
            arrays |= {f"bw_{k}": c for k, c in TubeTable.from_tubes(bw).to_arrays().items()}
        return arrays


@dataclass(frozen=True)
class LearnedRecord:
    """A learned node as read from the file: links name compiled node ids or earlier records' positions."""

    q: np.ndarray
    links: tuple[tuple[int, bool, FlowTube, FlowTube], ...]  # (target, target is a learned position, out, in)
    last_used: int


def learned_stem(roadmap_stem: Path) -> Path:
    """``<scene>.roadmap`` -> ``<scene>.learned`` in the same cache folder."""
    name = Path(roadmap_stem).name
    base = name[: -len(".roadmap")] if name.endswith(".roadmap") else name
    return Path(roadmap_stem).parent / f"{base}.learned"


def _key(roadmap_key: str) -> str:
    return cache.digest({"format": FORMAT, "roadmap": roadmap_key})


def save(stem: Path, roadmap_key: str, store: LearnedStore) -> None:
    """Write the learned nodes atomically (both files staged, then renamed; see roadmap.cache)."""
    cache.save(stem, _key(roadmap_key), store.to_arrays(), {"format": FORMAT, "cap": store.cap})


def load(stem: Path, roadmap_key: str) -> tuple[list[LearnedRecord], str]:
    """(records, how): the learned nodes of this roadmap, or [] with why none ("missing", "stale", "corrupt"...)."""
    loaded = cache.load(stem, _key(roadmap_key))
    if loaded[0] is None:
        return [], loaded[1]
    arrays, _ = loaded
    try:
        q = np.asarray(arrays["q"], float).reshape(-1, 7)
        src, dst = np.asarray(arrays["link_src"], np.int64), np.asarray(arrays["link_dst"], np.int64)
        learned = np.asarray(arrays["link_learned"], bool)
        used = np.asarray(arrays["last_used"], np.int64)
        fw = TubeTable({k[3:]: v for k, v in arrays.items() if k.startswith("fw_")}) if len(src) else None
        bw = TubeTable({k[3:]: v for k, v in arrays.items() if k.startswith("bw_")}) if len(src) else None
        if not (len(src) == len(dst) == len(learned) and len(used) == len(q)) or not np.all(np.isfinite(q)):
            raise ValueError("array lengths disagree")
        if len(src) and (src.min() < 0 or src.max() >= len(q) or np.any(learned & (dst >= src)) or dst.min() < 0):
            raise ValueError("a link points outside the file")
        links: list[list] = [[] for _ in range(len(q))]
        if fw is not None and bw is not None:  # None only when there are no links
            for k in range(len(src)):
                links[int(src[k])].append((int(dst[k]), bool(learned[k]), fw[k], bw[k]))
        return [LearnedRecord(q[i], tuple(links[i]), int(used[i])) for i in range(len(q))], "loaded"
    except (KeyError, ValueError, TypeError, IndexError) as err:
        return [], f"corrupt ({type(err).__name__}: {err})"


def forget(stem: Path) -> bool:
    """Delete the learned nodes' files; True when there were any."""
    gone = False
    for suffix in (".npz", ".json"):
        try:
            os.unlink(_p(stem, suffix))
            gone = True
        except FileNotFoundError:
            pass
    return gone
