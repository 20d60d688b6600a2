"""``chekhov compile SCENE``: compile (or verify) a scene's roadmap cache and print what was built.

Also the roadmap part of ``chekhov scene check``. A pre-grasp pose the compile could not connect to the others
(within the scene's ``bridge_budget_s`` of bridging) is one ``FAIL`` line and exit 2 from both, unless
``--allow-unconnected``: a roadmap that leaves poses out breaks the paper's premise that it covers them all.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Mapping

from ..errors import CompileError


def unconnected_line(path, stats: Mapping[str, Any]) -> str | None:
    """``<file>: roadmap: pose 'x' is not connected to 'y' within N s of bridging`` (None when all are)."""
    from ..scene._check import one_line

    apart = stats.get("unconnected_to") or [[p, None] for p in stats.get("unconnected_poses", [])]
    if not apart:
        return None
    x, y = apart[0]
    budget = float(stats.get("bridge_budget_s", 0.0))
    how = f"within {budget:g} s of bridging" if budget > 0 else "(bridging is off: bridge_budget_s = 0)"
    line = f"{one_line(str(path))}: roadmap: pose {x!r} is not connected to {y!r} {how}" if y else \
        f"{one_line(str(path))}: roadmap: pose {x!r} is not connected to the other poses {how}"
    if len(apart) > 1:
        line += f" (also unconnected: {', '.join(a for a, _ in apart[1:])})"
    return line


def scene_roadmap_status(path: Path, *, compile: bool = False, allow_unconnected: bool = False) -> str:
    """The roadmap clause of a ``scene check`` ok line; raises CompileError (the FAIL line) for unconnected poses.

    Reads only the cache's metadata when it is current (no arrays, no compile); with ``compile`` a missing or
    stale cache is built first, otherwise connectivity is reported as not checked.
    """
    from ..robot import load_robot
    from ..scene import load_scene
    from . import cache
    from .roadmap import Roadmap, cache_stem

    scene = load_scene(path, resolve=True)
    robot = load_robot(scene)
    if compile:
        rm, how = Roadmap.load_or_compile(scene, robot)
        stats, source = rm.stats, "cache" if how == "loaded" else "compiled"
    else:
        meta = cache.peek(cache_stem(scene), Roadmap.cache_key(scene, robot))
        if isinstance(meta, str):
            return f"roadmap cache {meta}, connectivity not checked (chekhov compile, or scene check --compile)"
        stats, source = meta.get("stats", {}), "cache"
    line = unconnected_line(path, stats)
    n = int(stats.get("pregrasp", 0))
    if line is None:
        return f"roadmap ({source}): all {n} poses connected"
    if not allow_unconnected:
        raise CompileError(line)
    return f"roadmap ({source}): {len(stats['unconnected_poses'])} of {n} poses unconnected (allowed)"


def main(args: argparse.Namespace) -> int:
    from ..robot import load_robot
    from ..scene import load_scene
    from . import learned
    from .executor import dask_client, local_pool
    from .roadmap import Roadmap, cache_stem

    if args.workers is not None and args.workers < 1:
        raise CompileError(f"--workers: must be at least 1 (got {args.workers})")
    scene = load_scene(args.scene)
    robot = load_robot(scene)
    if args.dask:
        try:
            executor = dask_client(args.dask)
        except (OSError, TimeoutError) as err:
            raise CompileError(f"--dask {args.dask}: cannot connect ({err})") from None
    else:
        executor = local_pool(args.workers)
    t = time.perf_counter()
    try:
        rm, how = Roadmap.load_or_compile(scene, robot, executor=executor, force=args.force,
                                          skip_invalid=args.skip_invalid, progress=sys.stderr.isatty())
    finally:
        (executor.close if args.dask else executor.shutdown)()
    dt = time.perf_counter() - t
    st = rm.stats
    print(f"{how} {cache_stem(scene)}.npz in {dt:.2f} s: {len(rm.nodes)} nodes ({len(rm.node_names)} pre-grasp), "
          f"{len(rm.edges)} directed edges, {st.get('check_configs', 0)} checked configurations at "
          f"{rm.resolution_rad:g} rad, margin {rm.margin_m:g} m")
    if st.get("seconds") and how != "loaded":
        print("  stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in st["seconds"].items()))
    if st.get("bridge_attempts") or (st.get("unconnected_poses") and st.get("bridge_budget_s")):
        print(f"  bridging: {st['bridges']} bridges from {st['bridge_attempts']} {st.get('bridge_planner', 'OMPL')} queries, "
              f"+{st['bridge_nodes']} nodes, +{st['bridge_edges']} directed edges "
              f"({st['bridge_pairs_refused']} candidate pairs refused), {st['seconds'].get('bridging', 0.0):.2f} s "
              f"(OMPL {st['bridge_ompl_s']:.2f} s) of a {st['bridge_budget_s']:g} s budget")
    for key, label in (("unconnected_poses", "unconnected pre-grasp poses"), ("skipped_poses", "skipped (invalid) poses")):
        if st.get(key):
            print(f"  {label}: {', '.join(st[key])}")
    learned_file = learned.learned_stem(cache_stem(scene))
    if getattr(args, "forget_learned", False):
        gone = learned.forget(learned_file)
        print(f"  learned nodes {'dropped' if gone else 'none to drop'} ({learned_file}.npz)")
    else:
        records, why = learned.load(learned_file, rm.key)
        if records:
            print(f"  learned: {len(records)} nodes from fallback plans kept in {learned_file}.npz "
                  "(--forget-learned drops them)")
    line = unconnected_line(args.scene, st)
    if line is not None and not getattr(args, "allow_unconnected", False):
        sys.stdout.flush()
        print(f"FAIL {line}", file=sys.stderr)
        return 2
    return 0
