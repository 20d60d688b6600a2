"""A writer to kill: saves numbered versions of a large scene (or roadmap cache) in a loop, in a child process.

Run as ``python _writer.py scene|cache TARGET [SLOW_FSYNC_MS]`` (the repository root on PYTHONPATH). With
SLOW_FSYNC_MS every ``os.fsync`` of the children sleeps that long after syncing, like a slow disk, so that
random kills often land inside the write (temp file staged, not yet renamed) rather than in the CPU work
before it. The process reads commands on stdin, one per line, and answers each with one line on stdout:

``run K DELAY_S [PRE_S]``
                   fork a child that saves versions K, K+1, ... to TARGET without pause; DELAY_S after
                   the fork -- or, given PRE_S, DELAY_S after the first temp file the child has staged
                   once PRE_S passed, so the kill lands inside a write -- SIGKILL it, reap it, and
                   answer ``killed DONE`` where DONE is the last version the child reported as
                   completely saved, or ``killed none``
``quit``           exit

The child reports each finished save on a pipe *after* ``save_scene`` / ``cache.save`` returned, so when
the answer is ``killed DONE`` the target must hold version DONE or DONE + 1 (killed after the rename but
before the report), and nothing else. Importing once and forking per kill keeps a kill cycle at a few
milliseconds instead of a fresh interpreter's second.

``make_scene(k)`` / ``make_cache(k)`` build version k; the test imports them to know what to expect.
"""

from __future__ import annotations

import itertools
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

CACHE_KEY = "f" * 64  # a fixed key: every version is a valid cache for it, told apart by its content


def make_scene(k: int):
    """Version k of a large scene (~70 KB of TOML: 100 obstacles, 100 poses, tasks and scenarios)."""
    from chekhov_app.scene import Box, Goal, Pose, Push, RoadmapParams, Scenario, Scene, Sphere, Task

    rng = np.random.default_rng(1000 + k)
    static = tuple(
        Box(f"b{i}", tuple(rng.uniform(0.05, 0.5, 3)), tuple(rng.uniform(-2, 2, 3))) if i % 2 else
        Sphere(f"s{i}", float(rng.uniform(0.05, 0.5)), tuple(rng.uniform(-2, 2, 3)))
        for i in range(75)
    )
    movable = tuple(Box(f"m{i}", (0.1, 0.1, 0.1), tuple(rng.uniform(-2, 2, 3))) for i in range(25))
    poses = tuple(Pose.joints(f"p{i}", rng.uniform(-0.8, 0.8, 7)) for i in range(100))
    tasks = tuple(Task(f"t{i}", f"p{i}", tuple(Goal(f"p{(i + j) % 100}") for j in range(1, 6))) for i in range(20))
    scenarios = tuple(
        Scenario(f"sc{i}", f"t{i % 20}", f"scenario {i} of version {k}",
                 tuple(Push(float(j), 1 + j % 7, tuple(rng.uniform(-50, 50, 3))) for j in range(3)))
        for i in range(50)
    )
    return Scene(f"big_{k}", f"version {k}", static=static, movable=movable, poses=poses,
                 roadmap=RoadmapParams(samples=100, seed=k), tasks=tasks, scenarios=scenarios)


def scene_version(k_base: int, k: int):
    """What ``_child`` saves as version k when it started from version k_base."""
    from dataclasses import replace

    return replace(make_scene(k_base), description=f"version {k}")


def cache_version(k_base: int, k: int) -> tuple[dict[str, np.ndarray], dict]:
    arrays, meta = make_cache(k_base)
    arrays["blob"][:] = float(k)
    return arrays, {**meta, "version": k}


def make_cache(k: int) -> tuple[dict[str, np.ndarray], dict]:
    """Version k of a ~6 MB roadmap-cache payload: arrays and metadata that all depend on k."""
    rng = np.random.default_rng(2000 + k)
    arrays = {
        "nodes": rng.normal(size=(2000, 7)),
        "edges": rng.integers(0, 2000, size=(20_000, 2)),
        "blob": np.full(600_000, float(k)),
    }
    meta = {"version": k, "node_names": {f"p{i}": i for i in range(50)}, "margin_m": 0.02 + k * 1e-6}
    return arrays, meta


def _child(mode: str, target: Path, k: int, report_fd: int) -> None:
    """Save versions k, k+1, ... until killed; report each one once its save has returned."""
    if mode == "scene":
        from dataclasses import replace

        from chekhov_app.scene import save_scene

        base = make_scene(k)
        for i in itertools.count():
            save_scene(replace(base, description=f"version {k + i}"), target)
            os.write(report_fd, f"{k + i}\n".encode())
    else:
        from chekhov_app.roadmap import cache

        arrays, meta = make_cache(k)
        for i in itertools.count():
            arrays["blob"][:] = float(k + i)
            cache.save(target, CACHE_KEY, arrays, {**meta, "version": k + i})
            os.write(report_fd, f"{k + i}\n".encode())


def _slow_fsync(delay_s: float):
    real = os.fsync

    def fsync(fd: int) -> None:
        real(fd)
        time.sleep(delay_s)

    return fsync


def _wait_for_temp(target: Path, pid: int, timeout_s: float) -> None:
    """Until a temp file of ``target`` written by ``pid`` exists (the naming of scene.save.temp_path)."""
    stems = (target.name, target.name + ".npz", target.name + ".json")
    marks = tuple(f".{s}.{pid}-" for s in stems)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if any(e.name.startswith(marks) for e in os.scandir(target.parent)):
            return
        time.sleep(0.0005)


def main() -> int:
    mode, target = sys.argv[1], Path(sys.argv[2])
    slow_s = float(sys.argv[3]) / 1000 if len(sys.argv) > 3 else 0.0
    if mode == "scene":
        import chekhov_app.scene  # noqa: F401  (imported once, inherited by every child)
    else:
        import chekhov_app.roadmap.cache  # noqa: F401
    print("ready", flush=True)
    for line in sys.stdin:
        cmd = line.split()
        if not cmd or cmd[0] == "quit":
            break
        k, delay_s = int(cmd[1]), float(cmd[2])
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child never returns: it saves until it is killed
            os.close(r)
            if slow_s:
                os.fsync = _slow_fsync(slow_s)
            try:
                _child(mode, target, k, w)
            finally:
                os._exit(1)
        os.close(w)
        if len(cmd) > 3:
            time.sleep(float(cmd[3]))
            _wait_for_temp(target, pid, timeout_s=5.0)
        time.sleep(delay_s)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        reports = b""
        while chunk := os.read(r, 65536):
            reports += chunk
        os.close(r)
        done = [int(x) for x in reports.split()]
        print(f"killed {done[-1] if done else 'none'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
