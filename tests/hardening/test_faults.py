"""Cache and write faults: damaged roadmap caches are caught and rebuilt; killed writers never leave half files.

Roadmap cache: a tiny scene (3 poses, 20 samples, serial executor: ~1.5 s a compile) is compiled once; every
fault is applied to a copy of its two files. A damaged cache must never load as anything but the exact
original (every single-byte flip is caught), and ``load_or_compile`` must say why it rebuilt and rebuild
the same roadmap (compilation is deterministic for a seed).

Killed writers: ``_writer.py`` forks a child that saves numbered versions of a large scene (or of a ~6 MB
cache) in a loop and SIGKILLs it at random moments, half of them armed to land inside a write (temp file
staged, not yet renamed). After every kill the target must hold exactly the last reported version or the
one after it, and at most the killed writer's own temp files may be left (the next save sweeps them).
The children's fsync sleeps 30 ms (a slow disk), which widens the write window the kills aim at.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from chekhov_app.errors import CompileError
from chekhov_app.robot import load_robot
from chekhov_app.roadmap import Roadmap, cache
from chekhov_app.roadmap.cache import _p
from chekhov_app.roadmap.roadmap import cache_stem
from chekhov_app.scene import Box, Pose, RoadmapParams, Scene, load_scene, save_scene

from . import _writer as W

ROOT = Path(__file__).resolve().parents[2]
SCENE_KILLS = 24
CACHE_KILLS = 20
SLOW_FSYNC_MS = 30


def tiny_scene() -> Scene:
    """The roadmap tests' small world (tests/roadmap/conftest.py), with fewer samples."""
    table = Box("table", (1.2, 1.6, 0.05), (0.4, 0.0, 0.725))
    post = Box("post", (0.1, 0.1, 0.5), (0.55, 0.45, 1.0))
    poses = (
        Pose.joints("home", (0.0, -0.6, 0.0, 1.8, 0.0, 0.4, 0.0)),
        Pose.joints("left", (0.5, 0.6, 0.0, 1.5, 0.0, 0.8, 0.0)),
        Pose.joints("right", (-0.5, 0.7, 0.0, 1.4, 0.0, 0.7, 0.0)),
    )
    return Scene("tiny", static=(table, post), poses=poses,
                 roadmap=RoadmapParams(samples=20, neighbors=6, seed=3, edge_resolution_rad=0.05))


@dataclass
class Pristine:
    scene: Scene
    robot: object
    roadmap: Roadmap
    npz: bytes
    json: bytes


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Pristine:
    scene = tiny_scene()
    robot = load_robot(scene)
    folder = tmp_path_factory.mktemp("pristine")
    rm, how = Roadmap.load_or_compile(scene, robot, cache_dir=folder, executor="serial")
    assert how == "compiled (missing)"
    stem = cache_stem(scene, folder)
    return Pristine(scene, robot, rm, _p(stem, ".npz").read_bytes(), _p(stem, ".json").read_bytes())


def _install(p: Pristine, folder: Path, npz: bytes | None = None, head: bytes | None = None) -> Path:
    stem = cache_stem(p.scene, folder)
    folder.mkdir(parents=True, exist_ok=True)
    _p(stem, ".npz").write_bytes(p.npz if npz is None else npz)
    _p(stem, ".json").write_bytes(p.json if head is None else head)
    return stem


def _without_timings(meta: dict) -> str:
    meta = json.loads(json.dumps(meta, default=cache._jsonable))
    meta.get("stats", {}).pop("seconds", None)
    return json.dumps(meta, sort_keys=True)


def same_roadmap(a: Roadmap, b: Roadmap, *, timings: bool = False) -> bool:
    """Every array bit-identical and the metadata equal (compile timings aside unless ``timings``)."""
    if a.key != b.key or set(a._arrays) != set(b._arrays):
        return False
    for k in a._arrays:
        x, y = np.asarray(a._arrays[k]), np.asarray(b._arrays[k])
        if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
            return False
    if timings:
        return json.dumps(a.meta, sort_keys=True, default=cache._jsonable) == json.dumps(b.meta, sort_keys=True, default=cache._jsonable)
    return _without_timings(a.meta) == _without_timings(b.meta)


# --------------------------------------------------------------------------------------------- cache faults


def _flip(data: bytes, at: int, bit: int = 0) -> bytes:
    b = bytearray(data)
    b[at] ^= 1 << bit
    return bytes(b)


def _head(p: Pristine, **change) -> bytes:
    head = json.loads(p.json)
    head.update(change)
    return json.dumps(head, indent=1).encode()


def _meta_digit(p: Pristine) -> int:
    """Offset of a digit inside the metadata (margin_m's value): the json part no other digest covered."""
    at = p.json.index(b'"margin_m": ') + len(b'"margin_m": ')
    while not chr(p.json[at]).isdigit() or p.json[at] == ord("0"):
        at += 1
    return at


FAULTS = {
    # name: (damage: pristine -> (npz, json), None = file missing; expected reason; also rebuild? -- each
    # rebuild is a ~1.5 s compile, so the faults that only differ in how they are read are checked as read)
    "npz truncated": (lambda p: (p.npz[: len(p.npz) // 2], p.json), "corrupt", True),
    "npz empty": (lambda p: (b"", p.json), "corrupt", False),
    "npz byte flipped": (lambda p: (_flip(p.npz, len(p.npz) // 3, 5), p.json), "corrupt", True),
    "json truncated": (lambda p: (p.npz, p.json[: len(p.json) // 2]), "unreadable (JSONDecodeError)", True),
    "json metadata digit flipped": (lambda p: (p.npz, _flip(p.json, _meta_digit(p), 0)), "corrupt (metadata)", True),
    "stale key": (lambda p: (p.npz, _head(p, key="0" * 64)), "stale", True),
    "older format version": (lambda p: (p.npz, _head(p, format=cache.FORMAT_VERSION - 1)), "other format version", True),
    "json not an object": (lambda p: (p.npz, b"[]"), "other format version", False),
    "npz missing": (lambda p: (None, p.json), "missing", False),
    "json missing": (lambda p: (p.npz, None), "missing", False),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_damaged_cache_is_detected_and_rebuilt(pristine: Pristine, tmp_path: Path, fault: str):
    damage, reason, rebuild = FAULTS[fault]
    npz, head = damage(pristine)
    stem = _install(pristine, tmp_path, npz if npz is not None else b"", head if head is not None else b"")
    for suffix, data in ((".npz", npz), (".json", head)):
        if data is None:
            _p(stem, suffix).unlink()
    arrays, why = cache.load(stem, pristine.roadmap.key)
    assert arrays is None and why == reason
    with pytest.raises(CompileError) as info:  # the explicit load names the file and the reason, one line
        Roadmap.load(stem, pristine.roadmap.key)
    assert str(info.value).startswith(str(_p(stem, ""))) and "\n" not in str(info.value)
    if not rebuild:
        return

    rm, how = Roadmap.load_or_compile(pristine.scene, pristine.robot, cache_dir=tmp_path, executor="serial")
    assert how == f"compiled ({reason})"
    assert same_roadmap(rm, pristine.roadmap)  # rebuilt identically
    again, how2 = Roadmap.load_or_compile(pristine.scene, pristine.robot, cache_dir=tmp_path, executor="serial")
    assert how2 == "loaded" and same_roadmap(again, rm, timings=True)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["tiny.roadmap.json", "tiny.roadmap.npz"]


def test_every_single_bit_flip_is_caught(pristine: Pristine, tmp_path: Path):
    """Flip one bit at 150 random offsets of each file: every damaged cache is refused, none half-trusted.

    (A flip the cache could not see would have to leave both files' parsed content unchanged; in JSON no
    single-bit change of a byte is whitespace-to-whitespace, so every flip must be caught.)"""
    rng = random.Random(11)
    reasons: Counter = Counter()
    for name, data in (("npz", pristine.npz), ("json", pristine.json)):
        for at in sorted(rng.sample(range(len(data)), 150)):
            flipped = _flip(data, at, rng.randrange(8))
            stem = _install(pristine, tmp_path, flipped if name == "npz" else None, flipped if name == "json" else None)
            arrays, why = cache.load(stem, pristine.roadmap.key)
            assert arrays is None, f"{name} with bit flipped at byte {at} was loaded"
            reasons[f"{name}: {why}"] += 1
    print(dict(reasons))
    assert sum(reasons.values()) == 300


# -------------------------------------------------------------------------------------------- killed writers


class Writer:
    """The ``_writer.py`` process (see its docstring): forks savers and kills them on request."""

    def __init__(self, mode: str, target: Path):
        env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
        self.proc = subprocess.Popen([sys.executable, str(Path(W.__file__)), mode, str(target), str(SLOW_FSYNC_MS)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
        assert self.proc.stdout.readline().strip() == "ready"

    def run(self, k: int, delay_s: float, pre_s: float | None = None) -> int | None:
        self.proc.stdin.write(f"run {k} {delay_s:.4f}{'' if pre_s is None else f' {pre_s:.4f}'}\n")
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline().split()
        assert answer[:1] == ["killed"], answer
        return None if answer[1] == "none" else int(answer[1])

    def close(self) -> None:
        try:
            self.proc.stdin.write("quit\n")
            self.proc.stdin.flush()
            self.proc.wait(timeout=30)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()


def _temps(folder: Path) -> list[str]:
    return sorted(x.name for x in folder.iterdir() if x.name.endswith(".tmp"))


def _kill_loop(mode: str, target: Path, kills: int, check, save_clean) -> dict:
    """Kill ``kills`` writers; ``check(base, version)`` validates the target after each; returns counts."""
    rng = random.Random(2024 if mode == "scene" else 2025)
    writer = Writer(mode, target)
    stats = {"kills": 0, "left_temp": 0, "max_temps": 0, "no_save_completed": 0, "new_version": 0, "corrupt": 0}
    prev = (0, 0)  # (base, version) of what the target holds
    k = 1
    try:
        for i in range(kills):
            if i % 2:  # armed: inside the write of some later save (fsync takes SLOW_FSYNC_MS)
                done = writer.run(k, rng.uniform(0.0, 2 * SLOW_FSYNC_MS / 1000), rng.uniform(0.0, 0.25))
            else:  # anywhere: building the text, validating it, writing, renaming
                done = writer.run(k, rng.uniform(0.0, 0.35 if mode == "scene" else 0.2))
            stats["kills"] += 1
            temps = _temps(target.parent)
            stats["max_temps"] = max(stats["max_temps"], len(temps))
            stats["left_temp"] += bool(temps)
            assert len(temps) <= (1 if mode == "scene" else 2), temps  # only the killed writer's own
            allowed = {prev[1], k} if done is None else {done, done + 1}
            got = check(k, allowed, prev)
            if got is None:  # the cache pair disagreed (killed between its two renames): refused, not used
                stats["corrupt"] += 1
                continue
            stats["no_save_completed"] += done is None
            stats["new_version"] += got != prev[1]
            prev = (k if got >= k else prev[0], got)
            k = max(got, done or 0) + 2
    finally:
        writer.close()
    save_clean()  # an ordinary save afterwards sweeps what the killed writers left
    assert _temps(target.parent) == []
    return stats


def test_killed_scene_writer_leaves_the_old_or_the_new_file(tmp_path: Path):
    target = tmp_path / "big.toml"
    save_scene(W.scene_version(0, 0), target)

    def check(k: int, allowed: set[int], prev: tuple[int, int]) -> int:
        scene = load_scene(target, resolve=False)
        v = int(scene.description.split()[1])
        assert v in allowed, (v, allowed)
        assert scene == W.scene_version(k if v >= k else prev[0], v)  # complete, not a mix of two versions
        return v

    stats = _kill_loop("scene", target, SCENE_KILLS, check, lambda: save_scene(W.scene_version(0, 0), target))
    print(stats)
    assert stats["kills"] == SCENE_KILLS and stats["new_version"] > 0
    assert stats["left_temp"] > 0  # some kills did land inside a write


def test_killed_cache_writer_leaves_the_old_or_the_new_cache(tmp_path: Path):
    target = tmp_path / "big.roadmap"
    cache.save(target, W.CACHE_KEY, *W.cache_version(0, 0))

    def check(k: int, allowed: set[int], prev: tuple[int, int]) -> int | None:
        arrays, meta = cache.load(target, W.CACHE_KEY)
        if arrays is None:
            assert meta == "corrupt", meta  # the only other outcome the format allows (see cache.py)
            cache.save(target, W.CACHE_KEY, *W.cache_version(prev[0], prev[1]))  # as a rebuild would
            return None
        v = meta["version"]
        assert v in allowed, (v, allowed)
        want_arrays, want_meta = W.cache_version(k if v >= k else prev[0], v)
        assert set(arrays) == set(want_arrays) and all(np.array_equal(arrays[a], want_arrays[a]) for a in arrays)
        assert meta == json.loads(json.dumps(want_meta))
        return v

    stats = _kill_loop("cache", target, CACHE_KILLS, check,
                       lambda: cache.save(target, W.CACHE_KEY, *W.cache_version(0, 0)))
    print(stats)
    assert stats["kills"] == CACHE_KILLS and stats["new_version"] > 0 and stats["left_temp"] > 0
