"""``chekhov compile SCENE``: compile (or verify) a scene's roadmap cache and print what was built."""

from __future__ import annotations

import argparse
import time

from ..errors import CompileError


def main(args: argparse.Namespace) -> int:
    from ..robot import load_robot
    from ..scene import load_scene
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
                                          skip_invalid=args.skip_invalid, progress=True)
    finally:
        (executor.close if args.dask else executor.shutdown)()
    dt = time.perf_counter() - t
    st = rm.stats
    print(f"{how} {cache_stem(scene)}.npz in {dt:.2f} s: {len(rm.nodes)} nodes ({len(rm.node_names)} pre-grasp), "
          f"{len(rm.edges)} directed edges, {st.get('check_configs', 0)} checked configurations at "
          f"{rm.resolution_rad:g} rad, margin {rm.margin_m:g} m")
    if st.get("seconds") and how != "loaded":
        print("  stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in st["seconds"].items()))
    for key, label in (("unconnected_poses", "unconnected pre-grasp poses"), ("skipped_poses", "skipped (invalid) poses")):
        if st.get(key):
            print(f"  {label}: {', '.join(st[key])}")
    return 0
