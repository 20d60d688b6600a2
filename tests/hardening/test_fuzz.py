"""Property-based fuzzing of what a user can hand the package: scene files, API arguments, the CLI.

Scene files (``_docs``): valid documents with one or more mutations. Whatever the bytes, ``load_scene``
either returns a Scene or raises SceneError whose text is one clean line naming the file and a field; a
mutation that pins down the culprit (a wrong type, an out-of-range number, an unknown key, a dangling
reference, a duplicate name, a bad name) must be rejected with exactly that field; the file is never
touched; an accepted scene survives save_scene/load_scene unchanged and its text is a fixed point.

API arguments: each public entry gets junk (wrong types, shapes, NaN/inf, huge numbers, ragged nests) in
one argument, from a pool drawn once by hypothesis; only ValueError (SceneError included) or ChekhovError
may come out, as one line starting with the argument's name. Every entry passes: the escapes this found in
robot/, apsp/ and planner/ are fixed. One found later in code outside this area can be tolerated meanwhile
in ``KNOWN`` with a reproduction (``test_known_escape_still_happens`` fails once it is fixed, so the list
cannot go stale). The CLI: ``chekhov scene check`` prints one line per bad file and exits 2.

Reproduce a failure: every hypothesis run here is derandomized (fixed seed per test, no database), so the
failing example is the same on every machine for the same test selection (hypothesis also draws literal
constants from the modules imported so far, so ``tests/hardening`` and ``tests`` differ). Numbers and how
to rerun: docs/reliability.md.
"""

from __future__ import annotations

import copy
import math
import os
import random
import re
import subprocess
import sys
import tomllib
import unicodedata
import warnings
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from chekhov_app import ChekhovError, SceneError
from chekhov_app.scene import load_scene, save_scene, scene_to_toml

from . import _docs as D

ROOT = Path(__file__).resolve().parents[2]
QUICK_SCENES = 300
SLOW_SCENES = 10_000
MAX_MESSAGE = 1200  # characters after the file name: a message is a line to read, not a dump
FUZZ = dict(deadline=None, derandomize=True, database=None,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])


def check_message(text: str) -> None:
    """One line a terminal shows as written: no line break, no control character (C0, DEL, C1)."""
    assert len(text.splitlines()) == 1, f"not one line: {text!r}"
    bad = [ch for ch in text if unicodedata.category(ch) == "Cc"]
    assert not bad, f"control characters {bad!r} in {text!r}"


# ------------------------------------------------------------------------------------------ scene files


def check_scene_file(case: D.Case, folder: Path) -> str:
    """Load ``case`` as a file in ``folder`` and check every property; returns 'accepted' or 'rejected'."""
    path = folder / "fuzz.toml"
    path.write_bytes(case.data)
    listing = sorted(os.listdir(folder))
    why = f"[{case.family}] {case.note[:300]}"
    try:
        scene = load_scene(path)
    except SceneError as err:
        text = str(err)
        check_message(text)
        assert text.startswith(f"{path}: "), f"{why}: does not name the file: {text}"
        assert len(text) - len(str(path)) <= MAX_MESSAGE, f"{why}: {len(text)}-char message"
        if case.valid_toml:
            assert err.field, f"{why}: valid TOML rejected without naming a field: {text}"
        if case.field is not None:
            got = D.normalise_field(err.field or "")
            assert got == case.field, f"{why}: expected the error at {case.field!r}, got {text}"
        assert not case.must_pass, f"{why}: a valid scene was rejected: {text}"
        assert path.read_bytes() == case.data, f"{why}: the rejected file was modified"
        assert sorted(os.listdir(folder)) == listing, f"{why}: loading created files"
        return "rejected"
    assert not case.must_fail, f"{why}: accepted a scene that must be rejected"
    assert path.read_bytes() == case.data and sorted(os.listdir(folder)) == listing
    out = folder / "saved.toml"
    save_scene(scene, out)
    again = load_scene(out)
    assert again == scene, f"{why}: save/load changed the scene"
    assert scene_to_toml(again) == out.read_text(encoding="utf-8"), f"{why}: the saved text is not canonical"
    return "accepted"


def run_scene_fuzz(n: int, folder: Path, *, families: tuple[str, ...] = D.FAMILIES) -> Counter:
    outcomes: Counter = Counter()

    @settings(max_examples=n, **FUZZ)
    @given(case=D.scene_cases(families))
    def run(case: D.Case) -> None:
        outcomes[(case.family, check_scene_file(case, folder))] += 1

    run()
    return outcomes


def _summary(outcomes: Counter) -> str:
    fams = sorted({f for f, _ in outcomes})
    rows = [f"{f:13s} accepted {outcomes[(f, 'accepted')]:5d}  rejected {outcomes[(f, 'rejected')]:5d}" for f in fams]
    return "\n".join(rows + [f"{'total':13s} {sum(outcomes.values())} scenes"])


def test_document_writer_is_what_tomllib_reads():
    """The fuzz helper's TOML writer (faster than tomli_w) must write exactly the documents it is given."""

    def same(a: Any, b: Any) -> bool:
        if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
            return math.isnan(b)
        if type(a) is not type(b):
            return False
        if isinstance(a, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        if isinstance(a, list):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
        return a == b

    kinds: Counter = Counter()
    for seed in range(300):
        doc = D.valid_doc(random.Random(seed), tool_poses=seed % 10 == 0)
        assert same(tomllib.loads(D.to_toml(doc)), doc), seed
        kinds.update(k for k in doc)
        kinds.update(o["type"] for o in doc.get("static", []))
        kinds.update(d["kind"] for s in doc.get("scenario", []) for d in s.get("disturbance", []))
        kinds.update("tool pose" for p in doc["pose"] if "tool_position" in p)
    odd = {"a": [float("nan"), -0.0, 1e300, 2**64], "b\x7f\"": "\x00\x1b\u2028\U0001f916", "c": {"d": [[], {}]}}
    assert same(tomllib.loads(D.to_toml(odd)), odd)
    # the valid documents cover every section, obstacle type and disturbance kind
    from chekhov_app.scene import DISTURBANCE_KINDS

    assert set(kinds) >= {*D.SECTIONS, "box", "sphere", "cylinder", "mesh", "tool pose", *DISTURBANCE_KINDS}


def test_scene_fuzz_quick(fuzz_folder):
    outcomes = run_scene_fuzz(QUICK_SCENES, fuzz_folder)
    assert sum(outcomes.values()) >= QUICK_SCENES
    assert {f for f, _ in outcomes} == set(D.FAMILIES)
    assert outcomes[("valid", "accepted")] > 0 and sum(n for (_, o), n in outcomes.items() if o == "rejected") > 0


@pytest.mark.slow
def test_scene_fuzz_ten_thousand(fuzz_folder):
    outcomes = run_scene_fuzz(SLOW_SCENES, fuzz_folder)
    print("\n" + _summary(outcomes))
    assert sum(outcomes.values()) >= SLOW_SCENES
    assert {f for f, _ in outcomes} == set(D.FAMILIES)


# ----------------------------------------------------------------------------------------- API arguments

_FLOATS = st.floats()  # NaN and +-inf included
_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), _FLOATS, st.complex_numbers(), st.text(max_size=6),
    st.binary(max_size=4), st.just(object()), st.builds(np.float64, _FLOATS), st.builds(np.int64, st.integers(-(2**63), 2**63 - 1)),
)
_ARRAYS = hnp.arrays(st.sampled_from([np.float64, np.int64, np.bool_, np.complex128, np.dtype("U3")]),
                     hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=8))
JUNK = st.recursive(st.one_of(_SCALARS, _ARRAYS),
                    lambda inner: st.one_of(st.lists(inner, max_size=8), st.tuples(inner, inner),
                                            st.dictionaries(st.text(max_size=3), inner, max_size=3)),
                    max_leaves=6)


@lru_cache(maxsize=None)
def near(n: int) -> st.SearchStrategy:
    """Almost an n-vector: n +- 1 floats (NaN/inf/huge allowed) as list, tuple or array, or n in a 2-D shape."""
    lengths = st.sampled_from([max(n - 1, 0), n, n + 1])
    lists = lengths.flatmap(lambda k: st.lists(_FLOATS, min_size=k, max_size=k))
    shapes = st.sampled_from([(n,), (n, 1), (1, n), (n, n), (0,), ()])
    return st.one_of(lists, lists.map(tuple), shapes.flatmap(lambda s: hnp.arrays(np.float64, s)))


@lru_cache(maxsize=None)
def junk(n: int) -> tuple[st.SearchStrategy, ...]:
    """Junk of every kind, plus near misses of an n-vector."""
    return (JUNK, near(n))


@lru_cache(maxsize=None)
def pool(strategy: st.SearchStrategy, size: int) -> tuple:
    """``size`` values drawn once (derandomized) and shared by every entry: generating recursive junk costs
    ~6 ms a value, calling an entry with it microseconds, so each entry gets the whole pool instead."""
    out: list = []

    @settings(max_examples=size, **FUZZ)
    @given(value=strategy)
    def collect(value: Any) -> None:
        out.append(value)

    collect()
    return tuple(out)


_NOT_STR = JUNK.filter(lambda v: not isinstance(v, str))  # a str is a path (named as the file) or TOML text
#: Counts for entries that allocate n x n tables: small, negative, or so large (>= 1e7, 800 TB) that an
#: allocation fails at once instead of paging the machine to death.
_SAFE_COUNT = st.one_of(st.integers(-5, 12), st.integers(10**7, 2**70), st.integers(-(2**70), -6), st.floats(-5, 12),
                        _SCALARS.filter(lambda v: not isinstance(v, (int, float, np.integer, np.floating))), _ARRAYS)


@dataclass(frozen=True)
class Entry:
    """One argument of one public entry: ``call(value)`` passes junk there, the rest valid."""

    id: str
    arg: str | tuple[str, ...]  # the error message must start with this (or one of these)
    call: Callable[[Any], Any]
    values: tuple[st.SearchStrategy, ...] = (JUNK,)
    examples: int = 10_000  # at most this many pool values (for entries that cost milliseconds a call)
    known: tuple[str, ...] = ()  # ids of KNOWN escapes this entry may show


@dataclass(frozen=True)
class Known:
    """An escape found by this fuzzer in code outside the hardening area, reported for fixing."""

    where: str  # file:line of the cause
    signature: str  # regex on the problem text check_call produces
    reproduce: Callable[[], Any] = field(compare=False)


@lru_cache(maxsize=1)
def robot():
    from chekhov_app.robot import load_robot

    return load_robot(None)


Q0 = np.array([0.1, 0.5, 0.1, 1.5, 0.1, 0.5, 0.1])


def _ik(**kw: Any):
    r = robot()
    return r.ik(kw.pop("pose", r.fk(Q0)), kw.pop("seed", Q0), **kw)


def _apsp(**kw: Any):
    from chekhov_app.apsp import DynamicAPSP

    args = {"n": 3, "tails": [0, 1, 2], "heads": [1, 2, 0], "weights": [1.0, 2.0, 0.5], **kw}
    n, t, h, w = args.pop("n"), args.pop("tails"), args.pop("heads"), args.pop("weights")
    return DynamicAPSP(n, t, h, w, **args)


def _bounds(**kw: Any):
    from chekhov_app.planner import SegmentBounds

    return SegmentBounds(kw.get("lower_s", [1.0, 1.0]), kw.get("upper_s", [2.0, 3.0]))


def _sched(fn: str, **kw: Any):
    from chekhov_app import planner

    if fn == "reschedule":
        base = dict(executed_s=[0.0], now_s=0.5, remaining_min_s=0.4)
        base.update(kw)
        return planner.reschedule(_bounds(), base.pop("executed_s"), base.pop("now_s"), base.pop("remaining_min_s"), **base)
    durations = kw.pop("durations") if "durations" in kw else _bounds()
    return getattr(planner, fn)(durations, **kw)


def _scene():
    from chekhov_app.scene import Box, Pose, Scene

    return Scene("s", movable=(Box("b", (0.1, 0.1, 0.1), (0.5, 0.0, 1.0)),),
                 poses=(Pose.joints("a", [0.0] * 7), Pose.tool("t", (0.5, 0.0, 1.0), (0.0, 1.0, 0.0, 0.0))))


def _scene_entries() -> list[Entry]:
    from chekhov_app import scene as S

    box = lambda **kw: S.Box(**{"name": "b", "size": (0.1, 0.1, 0.1), "position": (0.0, 0.0, 1.0), **kw})  # noqa: E731
    out = [
        Entry("Box(name)", "name", lambda v: box(name=v)),
        Entry("Box(size)", "size", lambda v: box(size=v), junk(3)),
        Entry("Box(position)", "position", lambda v: box(position=v), junk(3)),
        Entry("Box(wxyz)", "wxyz", lambda v: box(wxyz=v), junk(4)),
        Entry("Sphere(radius)", "radius", lambda v: S.Sphere("s", v, (0, 0, 1))),
        Entry("Cylinder(length)", "length", lambda v: S.Cylinder("c", 0.1, v, (0, 0, 1))),
        Entry("Mesh(file)", "file", lambda v: S.Mesh("m", v, (0, 0, 1))),
        Entry("Mesh(scale)", "scale", lambda v: S.Mesh("m", "a.stl", (0, 0, 1), scale=v)),
        Entry("Pose(q)", "q", lambda v: S.Pose("p", q=v), junk(7)),
        Entry("Pose(tool_wxyz)", "tool_wxyz", lambda v: S.Pose("p", tool_position=(0, 0, 1), tool_wxyz=v), junk(4)),
        Entry("Pose(seed)", "seed", lambda v: S.Pose("p", tool_position=(0, 0, 1), tool_wxyz=(1, 0, 0, 0), seed=v), junk(7)),
        Entry("Pose.joints(q)", "q", lambda v: S.Pose.joints("p", v), junk(7)),
        Entry("Pose.tool(position)", ("tool_position", "q"), lambda v: S.Pose.tool("p", v, (1, 0, 0, 0)), junk(3)),
        Entry("Goal(window)", "window", lambda v: S.Goal("a", v), junk(2)),
        Entry("Task(goals)", "goals", lambda v: S.Task("t", "a", v)),
        Entry("Task(duration)", "duration", lambda v: S.Task("t", "a", (S.Goal("a"),), v), junk(2)),
        Entry("Scenario(disturbances)", "disturbance", lambda v: S.Scenario("s", "t", disturbances=v)),
        Entry("Push(link)", "link", lambda v: S.Push(0.0, v, (0, 0, 0))),
        Entry("Push(force_n)", "force_n", lambda v: S.Push(0.0, 1, v), junk(3)),
        Entry("ModelError(mass_scale)", "mass_scale", lambda v: S.ModelError(0.0, v), junk(7)),
        Entry("Noise(seed)", "seed", lambda v: S.Noise(0.0, 0.1, seed=v)),
        Entry("ObstacleAdd(box)", "box", lambda v: S.ObstacleAdd(0.0, v)),
        Entry("GoalChange(goal)", "goal", lambda v: S.GoalChange(0.0, v, "a")),
        Entry("RobotSpec(mount_position)", "mount_position", lambda v: S.RobotSpec(v), junk(3)),
        Entry("RobotSpec(limits)", "limits", lambda v: S.RobotSpec(limits=v)),
        Entry("Scene(static)", "static", lambda v: S.Scene("s", static=v)),
        Entry("Scene(poses)", "pose", lambda v: S.Scene("s", poses=v)),
        Entry("Scene(path)", "path", lambda v: S.Scene("s", path=v)),
        Entry("Scene(solved)", "solved", lambda v: S.Scene("s", solved=v)),
        Entry("Scene.pose(name)", "pose", lambda v: _scene().pose(v)),
        Entry("Scene.obstacle(name)", "obstacle", lambda v: _scene().obstacle(v)),
        Entry("Scene.with_pose(pose)", "pose", lambda v: _scene().with_pose(v)),
        Entry("Scene.with_pose(q)", 'pose[1] "t" (IK solution).q', lambda v: _scene().with_pose(_scene().poses[1], q=v), junk(7)),
        Entry("Scene.rename_pose(new)", "name", lambda v: _scene().rename_pose("a", v)),
        Entry("Scene.with_movable(box)", "movable", lambda v: _scene().with_movable(v)),
        Entry("Scene.without_movable(name)", "movable", lambda v: _scene().without_movable(v)),
        Entry("scene_from_toml(text)", "<string>: text", lambda v: S.scene_from_toml(v), (_NOT_STR,)),
        Entry("load_scene(path)", "path", lambda v: S.load_scene(v), (_NOT_STR,)),
    ]
    for name in ("samples", "neighbors", "seed", "margin_m", "objective", "edge_resolution_rad"):
        out.append(Entry(f"RoadmapParams({name})", name, lambda v, name=name: S.RoadmapParams(**{name: v})))
    out.append(Entry("RoadmapParams(workspace_lo)", ("workspace_lo", "workspace_hi"),
                     lambda v: S.RoadmapParams(workspace_lo=v, workspace_hi=(1.0, 1.0, 1.0)), junk(3)))
    return out


# Escapes found in code this area may not change, reproduced and tolerated until fixed: id -> Known, with the
# entries that show one naming it in ``known=``. Empty: the repr-multiline, apsp-seed, apsp-asarray, apsp-scale,
# apsp-add-vertex, planner-types, planner-unbounded and planner-names escapes are fixed (docs/reliability.md).
KNOWN: dict[str, Known] = {}


def _robot_entries() -> list[Entry]:
    from chekhov_app.robot import load_robot

    mount = lambda **kw: load_robot(SimpleNamespace(robot=SimpleNamespace(**{"mount_position": None, "mount_yaw": None, "limits": None, **kw})))  # noqa: E731
    return [
        Entry("Robot.fk(q)", "q", lambda v: robot().fk(v), junk(7)),
        Entry("Robot.fk(frame)", "frame", lambda v: robot().fk(Q0, v)),
        Entry("Robot.fk_batch(Q)", "Q", lambda v: robot().fk_batch(v), junk(7)),
        Entry("Robot.jacobian(q)", "q", lambda v: robot().jacobian(v), junk(7)),
        Entry("Robot.mass_matrix(q)", "q", lambda v: robot().mass_matrix(v), junk(7)),
        Entry("Robot.inverse_dynamics(v)", "v", lambda v: robot().inverse_dynamics(Q0, v, np.zeros(7)), junk(7)),
        Entry("Robot.ik(pose)", "pose", lambda v: _ik(pose=v), (JUNK, near(4), near(16))),
        Entry("Robot.ik(seed)", "seed", lambda v: _ik(seed=v), junk(7)),
        Entry("Robot.ik(restarts)", "restarts", lambda v: _ik(restarts=v)),
        Entry("Robot.ik(max_iterations)", "max_iterations", lambda v: _ik(max_iterations=v)),
        Entry("Robot.ik(position_tolerance_m)", "position_tolerance_m", lambda v: _ik(position_tolerance_m=v)),
        Entry("Robot.ik(rng)", "rng", lambda v: _ik(rng=v)),
        Entry("load_robot(mount_position)", "robot.mount_position", lambda v: mount(mount_position=v), junk(3), 80),
        Entry("load_robot(mount_yaw)", "robot.mount_yaw", lambda v: mount(mount_yaw=v), examples=80),
        Entry("load_robot(limits)", "robot.limits", lambda v: mount(limits=v), examples=80),
    ]


def _apsp_entries() -> list[Entry]:
    return [
        # n below the vertices used, or tails of another length, are (rightly) reported at tails/heads
        Entry("DynamicAPSP(n)", ("n", "tails", "heads"), lambda v: _apsp(n=v), (_SAFE_COUNT,)),
        Entry("DynamicAPSP(tails)", ("tails", "heads"), lambda v: _apsp(tails=v), junk(3)),
        Entry("DynamicAPSP(heads)", ("heads", "tails/heads"), lambda v: _apsp(heads=v), junk(3)),
        Entry("DynamicAPSP(weights)", "weights", lambda v: _apsp(weights=v), junk(3)),
        Entry("DynamicAPSP(seed)", "seed", lambda v: _apsp(seed=v)),
        Entry("DynamicAPSP(scale)", "scale", lambda v: _apsp(scale=v)),
        Entry("DynamicAPSP(rebuild_fraction)", "rebuild_fraction", lambda v: _apsp(rebuild_fraction=v)),
        Entry("DynamicAPSP(rebuild_threshold)", "rebuild_threshold", lambda v: _apsp(rebuild_threshold=v)),
        Entry("DynamicAPSP(zombie_limit)", "zombie_limit", lambda v: _apsp(zombie_limit=v)),
        Entry("DynamicAPSP.update(edge_ids)", "edge_ids", lambda v: _apsp().update(v, 1.0), junk(3)),
        Entry("DynamicAPSP.update(new_weights)", "new_weights", lambda v: _apsp().update([0, 2], v), junk(2)),
        Entry("DynamicAPSP.add_vertex(out_edges)", "out_edges", lambda v: _apsp().add_vertex(v)),
        Entry("DynamicAPSP.add_vertex(in_edges)", "in_edges", lambda v: _apsp().add_vertex(in_edges=v)),
        Entry("DynamicAPSP.remove_vertex(v)", "v", lambda v: _apsp().remove_vertex(v)),
        Entry("DynamicAPSP.distance(x)", "x", lambda v: _apsp().distance(v, 0)),
        Entry("DynamicAPSP.path(y)", "y", lambda v: _apsp().path(0, v)),
    ]


def _planner_entries() -> list[Entry]:
    from chekhov_app import planner as P
    from chekhov_app.planner.schedule import minimal_network

    return [
        Entry("SegmentBounds(lower_s)", "durations", lambda v: _bounds(lower_s=v), junk(2)),
        Entry("SegmentBounds(upper_s)", "durations", lambda v: _bounds(upper_s=v), junk(2)),
        Entry("Windows(lower_s)", "windows", lambda v: P.Windows(v, [1.0, 2.0, 3.0]), junk(3)),
        Entry("Windows(names)", "windows.names", lambda v: P.Windows([0, 0, 0], [1, 2, 3], v)),
        Entry("Windows.from_mapping(windows)", "windows", lambda v: P.Windows.from_mapping(3, v)),
        Entry("Windows.from_mapping(names)", "windows.names", lambda v: P.Windows.from_mapping(3, {}, v)),
        Entry("Windows.from_mapping(n_events)", "n_events", lambda v: P.Windows.from_mapping(v, {}), (_SAFE_COUNT,)),
        Entry("Windows.unconstrained(n_events)", "n_events", lambda v: P.Windows.unconstrained(v), (_SAFE_COUNT,)),
        Entry("schedule(durations)", "durations", lambda v: _sched("schedule", durations=v)),
        Entry("schedule(start_s)", "start_s", lambda v: _sched("schedule", start_s=v)),
        Entry("schedule(windows)", "windows", lambda v: _sched("schedule", windows=v)),
        Entry("schedule(total_s)", "total_s", lambda v: _sched("schedule", total_s=v), junk(2)),
        Entry("schedule(preferred_s)", "preferred_s", lambda v: _sched("schedule", preferred_s=v), junk(2)),
        Entry("schedule(alpha)", "alpha", lambda v: _sched("schedule", alpha=v)),
        Entry("propagate(total_s)", "total_s", lambda v: _sched("propagate", total_s=v), junk(2)),
        Entry("reschedule(executed_s)", ("executed_s", "now_s"), lambda v: _sched("reschedule", executed_s=v), junk(2)),
        Entry("reschedule(now_s)", "now_s", lambda v: _sched("reschedule", now_s=v)),
        Entry("reschedule(remaining_min_s)", "remaining_min_s", lambda v: _sched("reschedule", remaining_min_s=v)),
        Entry("reschedule(remaining_max_s)", "remaining_max_s", lambda v: _sched("reschedule", remaining_max_s=v)),
        Entry("reschedule(current_target_s)", "current_target_s", lambda v: _sched("reschedule", current_target_s=v)),
        Entry("minimal_network(n_events)", "n_events", lambda v: minimal_network(v, []), (_SAFE_COUNT,)),
        Entry("minimal_network(constraints)", "constraints", lambda v: minimal_network(3, v)),
    ]


def check_call(entry: Entry, value: Any) -> str | None:
    """None when the call returned or raised a proper error; else the problem, as one string. A ComplexWarning
    counts as an escape: numpy dropped an imaginary part and the call went on with a value nobody gave it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            entry.call(value)
    except (ValueError, ChekhovError) as err:
        text = str(err)
        try:
            check_message(text)
        except AssertionError as bad:
            return str(bad)
        if len(text) > MAX_MESSAGE:
            return f"{len(text)}-char message: {text[:200]}"
        if not isinstance(err, ValueError):
            return None  # PlanningError / CompileError: a verdict on valid input ("reason: ..."), not a bad argument
        args = entry.arg if isinstance(entry.arg, tuple) else (entry.arg,)
        if not any(re.match(re.escape(a) + r"($|[\[\].:/ ])", text) for a in args):
            return f"does not start with {args[0]!r}: {text[:300]}"
        return None
    except Exception as err:  # noqa: BLE001 -- any other type is exactly what this test looks for
        return f"{type(err).__name__}: {str(err)[:300]}"
    return None


ENTRIES = [*_scene_entries(), *_robot_entries(), *_apsp_entries(), *_planner_entries()]


POOL_SIZE = {JUNK: 250}  # per strategy; near misses and the special strategies: 60 each


def entry_values(entry: Entry) -> list:
    values = [v for strategy in entry.values for v in pool(strategy, POOL_SIZE.get(strategy, 60))]
    return values[: entry.examples]


@pytest.mark.parametrize("entry", ENTRIES, ids=[e.id for e in ENTRIES])
def test_bad_argument_is_a_one_line_value_error(entry: Entry):
    unknown = []
    values = entry_values(entry)
    for value in values:
        problem = check_call(entry, copy.deepcopy(value))  # deep copy: a call that mutates cannot spoil the pool
        if problem is not None and not any(re.search(KNOWN[k].signature, problem) for k in entry.known):
            unknown.append(f"{value!r:.200}: {problem}")
    assert not unknown, f"{entry.id}: {len(unknown)} of {len(values)} bad values escape, e.g.\n" + "\n".join(unknown[:3])
    assert len(values) >= min(entry.examples, 60)


def test_known_ids_are_consistent():
    """Every ``known=`` id names a KNOWN escape, and every KNOWN escape is tolerated by some entry."""
    used = {k for e in ENTRIES for k in e.known}
    assert used <= set(KNOWN), f"entries name escapes missing from KNOWN: {sorted(used - set(KNOWN))}"
    assert set(KNOWN) <= used, f"KNOWN escapes no entry tolerates: {sorted(set(KNOWN) - used)}"


_NO_KNOWN = pytest.param(None, marks=pytest.mark.skip(reason="KNOWN is empty: no escape is tolerated"))


@pytest.mark.parametrize("kid", list(KNOWN) or [_NO_KNOWN])
def test_known_escape_still_happens(kid: str):
    """Each KNOWN escape reproduces; when one is fixed this fails, and its entry in KNOWN should go."""
    known = KNOWN[kid]
    entry = next(e for e in ENTRIES if kid in e.known)
    problem = check_call(Entry(entry.id, entry.arg, lambda _: known.reproduce()), None)
    assert problem is not None and re.search(known.signature, problem), (
        f"{kid} ({known.where}) no longer reproduces ({problem!r}): remove it from KNOWN")


# ----------------------------------------------------------------------------------------------------- CLI

_CLI_CASES = {
    "wrong_type.toml": b'[scene]\nname = "x"\n[[static]]\nname = "t"\ntype = "box"\nsize = [0.1, "big", 0.1]\nposition = [0, 0, 1]\n',
    "nan.toml": b'[scene]\nname = "x"\n[[pose]]\nname = "p"\nq = [0, 0, nan, 0, 0, 0, 0]\n',
    "dangling.toml": b'[scene]\nname = "x"\n[[pose]]\nname = "p"\nq = [0, 0, 0, 0, 0, 0, 0]\n'
                     b'[[task]]\nname = "t"\nstart = "nowhere"\ngoals = [{ pose = "p" }]\n',
    "binary.toml": bytes(range(256)) * 4,
    "deep.toml": b"[scene]\nname = \"x\"\nz = " + b"[" * 100_000 + b"]" * 100_000 + b"\n",
    # ESC / CSI / LINE SEPARATOR in the file name and (TOML-escaped) in the scene name
    "csi\x1b[31m\u009b.toml".encode(): b'[scene]\nname = "\\u001b[2J\\u009b1m\\u2028"\n',
    "unreachable.toml": b'[scene]\nname = "x"\n[[pose]]\nname = "far"\ntool_position = [3.0, 0.0, 1.0]\ntool_wxyz = [1, 0, 0, 0]\n',
}


def _run_cli(*files: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "chekhov_app.cli", "scene", "check", *map(str, files)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory) -> list[Path]:
    folder = tmp_path_factory.mktemp("cli")
    paths = []
    for name, data in _CLI_CASES.items():
        path = folder / (os.fsdecode(name) if isinstance(name, bytes) else name)
        path.write_bytes(data)
        paths.append(path)
    for family in ("raw", "combined", "huge", "nesting", "extra_key", "dangling"):  # and some from the fuzzer
        path = folder / f"fuzz_{family}.toml"
        path.write_bytes(_first_case(family, folder).data)
        paths.append(path)
    (folder / "a_folder.toml").mkdir()
    return [*paths, folder / "a_folder.toml", folder / "missing.toml"]


def _first_case(family: str, folder: Path) -> D.Case:
    """The first fuzz case of ``family`` that the loader rejects (derandomized: the same on every run)."""
    found: list[D.Case] = []
    probe = folder / "probe.toml"

    @settings(max_examples=30, **FUZZ)
    @given(case=D.scene_cases((family,), tool_pose_share=0.0))
    def grab(case: D.Case) -> None:
        if found:
            return
        probe.write_bytes(case.data)
        try:
            load_scene(probe, resolve=False)
        except SceneError:
            found.append(case)

    grab()
    probe.unlink()
    return found[0]


def test_cli_scene_check_reports_each_bad_file_in_one_line(cli_files):
    """One ``chekhov scene check`` over every bad file: exit 2, one FAIL line per file in order, no traceback,
    terminal escapes in file and scene names printed escaped, and no file touched."""
    before = {p: p.read_bytes() for p in cli_files if p.is_file()}
    res = _run_cli(*cli_files)
    lines = res.stderr.splitlines()
    assert res.returncode == 2 and not res.stdout and "Traceback" not in res.stderr, res.stderr[-2000:]
    assert len(lines) == len(cli_files), res.stderr
    for path, line in zip(cli_files, lines):
        check_message(line)
        assert line.startswith("FAIL ") and ": " in line, line
        if path.name.isascii() and path.name.isprintable():
            assert line.startswith(f"FAIL {path}: "), line
    assert "\x1b" not in res.stderr and "\u009b" not in res.stderr and "\\x1b" in res.stderr
    assert {p: p.read_bytes() for p in before} == before
    one = _run_cli(cli_files[0])  # and alone: the same line, exit 2
    assert one.returncode == 2 and one.stderr.splitlines() == lines[:1] and not one.stdout


def test_cli_scene_check_accepts_a_fuzzer_valid_scene(tmp_path):
    path = tmp_path / "valid.toml"
    (tmp_path / D.MESH_FILE).write_text(D.MESH_TEXT)
    path.write_bytes(D.to_toml(D.valid_doc(random.Random(5), tool_poses=True)).encode())
    res = _run_cli(path)
    assert res.returncode == 0 and res.stdout.startswith(f"ok   {path}: ") and len(res.stdout.splitlines()) == 1, res
