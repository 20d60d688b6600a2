"""Property-based fuzzing of what a user can hand the package: scene files, API arguments, the CLI.

Scene files (``_docs``): valid documents with one or more mutations. Whatever the bytes, ``load_scene``
either returns a Scene or raises SceneError whose text is one clean line naming the file and a field; a
mutation that pins down the culprit (a wrong type, an out-of-range number, an unknown key, a dangling
reference, a duplicate name, a bad name) must be rejected with exactly that field; the file is never
touched; an accepted scene survives save_scene/load_scene unchanged and its text is a fixed point.

API arguments: each public entry gets junk (wrong types, shapes, NaN/inf, huge numbers, ragged nests, listed
boundary scalars and vectors) in one argument, from a pool drawn once by hypothesis. A call may raise ValueError
(SceneError included) as one line starting with the argument's name, or another ChekhovError (a planning
verdict) as one line. A call that returns is an escape, unless the entry's ``valid=`` predicate covers the value
and its ``why=`` says, in user terms, why such values are accepted; the predicate is held to its word both ways
(a value it covers must not be rejected, and it must cover some value of the pool). The escapes this found in
robot/, apsp/, planner/schedule.py and scene/ are fixed; those in code outside this area are tolerated in
``KNOWN``, each with the value that reproduces it (``test_known_escape_still_happens`` fails once it is fixed,
so the list cannot go stale). The CLI: ``chekhov scene check`` prints one line per bad file and exits 2.

Reproduce a failure: every hypothesis run here is derandomized (fixed seed per test, no database), so the
failing example is the same on every machine for the same test selection (hypothesis also draws literal
constants from the modules imported so far, so ``tests/hardening`` and ``tests`` differ). Numbers and how
to rerun: docs/reliability.md.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import numbers
import os
import random
import re
import subprocess
import sys
import tempfile
import tomllib
import unicodedata
import warnings
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from decimal import Decimal
from fractions import Fraction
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
from chekhov_app.errors import brief
from chekhov_app.scene import load_scene, save_scene, scene_to_toml
from chekhov_app.scene.load import MAX_FILE_BYTES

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
        if case.valid_toml and len(case.data) <= MAX_FILE_BYTES:  # a larger file is refused whole, before parsing
            assert err.field, f"{why}: valid TOML rejected without naming a field: {text}"
        elif case.valid_toml:
            assert text == f"{path}: is larger than 4 MiB; not a scene file", f"{why}: {text}"
        if case.field is not None and len(case.data) <= MAX_FILE_BYTES:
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

#: Boundary scalars, listed rather than drawn: the recursive pool is almost all containers (of its 250 values only
#: 15 are bare scalars, none an int or a bool), so a scalar argument would never meet these. Each numeric type at
#: the values where checks break (0, +-1, the int64 and float limits, subnormals, NaN, +-inf, -0.0), bools (not
#: numbers), numbers in other guises (numpy scalars, 0-d arrays, Fraction, Decimal), numeric text and empty
#: containers. Every integer is small or >= 2**31, so count arguments cannot allocate a huge table with them.
EDGES = (None, True, False, np.True_, 0, 1, 2, 3, 7, -1, 2**31, 2**63, 2**64, -(2**63) - 1, 2**70, np.int64(3),
         np.uint8(2), 0.0, -0.0, 0.5, 1.0, 1.5, -1.0, 100.0, 1e-300, 5e-324, 1e300, -1e300, math.nan, math.inf,
         -math.inf, np.float64(1.5), np.float32(0.5), np.float64(math.nan), np.array(1.5), np.array(2), np.array(True),
         Fraction(1, 2), Decimal("1.5"), 1j, complex(1, 0), "", "a", "1.5", "nan", b"", b"1", object(), [], (), {})
_EDGES_NOT_STR = tuple(v for v in EDGES if not isinstance(v, str))


@lru_cache(maxsize=None)
def near(n: int) -> st.SearchStrategy:
    """Almost an n-vector: n +- 1 floats (NaN/inf/huge allowed) as list, tuple or array, or n in a 2-D shape."""
    lengths = st.sampled_from([max(n - 1, 0), n, n + 1])
    lists = lengths.flatmap(lambda k: st.lists(_FLOATS, min_size=k, max_size=k))
    shapes = st.sampled_from([(n,), (n, 1), (1, n), (n, n), (0,), ()])
    return st.one_of(lists, lists.map(tuple), shapes.flatmap(lambda s: hnp.arrays(np.float64, s)))


@lru_cache(maxsize=None)
def vector_edges(n: int) -> tuple:
    """n-vectors that are right in shape and wrong (or unusual) in element type or size, listed: ints (numbers),
    bools, numeric text, Decimal and Fraction, float32, 1e7 and 1e300 (magnitudes), a NaN, a None, a column."""
    half = [0.5] * n
    return ([0.5] * n, [1] * n, [np.int64(1)] * n, [True] * n, np.ones(n, bool), half[:-1] + [True], ["0.5"] * n,
            np.full(n, "1"), [Decimal("0.5")] * n, [Fraction(1, 2)] * n, np.full(n, 0.5, np.float32), [1e7] * n,
            [1e300] * n, [5e-324] * n, half[:-1] + [math.nan], half[:-1] + [None], np.full((n, 1), 0.5))


@lru_cache(maxsize=None)
def junk(n: int) -> tuple:
    """Junk of every kind, plus near misses of an n-vector."""
    return (EDGES, JUNK, near(n), vector_edges(n))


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


# The documented-valid predicates are written from each entry's documented contract, not from its code. They
# take a pool value and say whether it is a legitimate argument; a bool is never a number, a 0-d array is one
# only where ``zero_d`` says so.

INF = math.inf


def num(v: Any, *, zero_d: bool = False) -> float | None:
    """``v`` as a float when it is a real number (not a bool; a 0-d array too with ``zero_d``), else None."""
    if zero_d and isinstance(v, np.ndarray) and v.ndim == 0:
        v = v[()]
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        return None
    try:
        return float(v)
    except OverflowError:
        return None


def vec(v: Any, n: int | None = None) -> list[float] | None:
    """The numbers of a list, tuple or 1-D array of real numbers (exactly ``n`` of them), else None."""
    if isinstance(v, np.ndarray):
        if v.ndim != 1:
            return None
        v = list(v)
    elif not isinstance(v, (list, tuple)):
        return None
    if n is not None and len(v) != n:
        return None
    out = [num(x) for x in v]
    return None if any(x is None for x in out) else out  # type: ignore[return-value]


def within(xs: list[float] | float | None, lo: float = -INF, hi: float = INF) -> bool:
    """Every number finite and in [lo, hi] (a number or a list of them; None is not)."""
    if xs is None:
        return False
    return all(math.isfinite(x) and lo <= x <= hi for x in (xs if isinstance(xs, list) else [xs]))


def integer(v: Any, lo: int, hi: float, *, zero_d: bool = False) -> bool:
    """An integer (Python or numpy, not a bool; a 0-d integer array too with ``zero_d``) in [lo, hi]."""
    if zero_d and isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iu":
        v = v[()]
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_)) and lo <= int(v) <= hi


def pair(v: Any) -> tuple[float, float] | None:
    """(lower, upper) given as a 2-tuple, 2-list or 2-vector of real numbers (0-d arrays inside count)."""
    if not (isinstance(v, (tuple, list)) and len(v) == 2 or isinstance(v, np.ndarray) and v.shape == (2,)):
        return None
    a, b = num(v[0], zero_d=True), num(v[1], zero_d=True)
    return None if a is None or b is None else (a, b)


def empty(v: Any, *, any_iterable: bool = False) -> bool:
    """An empty list, tuple or 1-D array; with ``any_iterable`` also a dict or an array of any shape with a
    zero-length first axis (what iterating finds nothing in)."""
    if isinstance(v, np.ndarray):
        return (v.ndim == 1 or any_iterable and v.ndim > 1) and len(v) == 0
    return isinstance(v, (list, tuple) + ((dict,) if any_iterable else ())) and len(v) == 0


def is_name(v: Any) -> bool:
    """A scene name: 1-64 ASCII letters, digits, '_', '.', '-', not starting with '.' or '-'."""
    return isinstance(v, str) and re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}", v) is not None


def spellings(*names: str) -> tuple[str, ...]:
    """The valid names of a choice argument and near misses of each (case, padding, a suffix), listed: the pool
    holds no valid name, so without them a choice's rule would go unexercised."""
    return tuple(dict.fromkeys(x for n in names for x in (n, n.lower(), n.upper(), f" {n}", f"{n}2", np.str_(n))))


def quaternion(v: Any) -> bool:
    xs = vec(v, 4)
    return within(xs, -1e6, 1e6) and math.hypot(*xs) >= 1e-9  # type: ignore[misc]


@dataclass(frozen=True)
class Entry:
    """One argument of one public entry: ``call(value)`` passes junk there, the rest valid.

    A call that returns is an escape unless ``valid(value)`` says the value is a legitimate argument, and
    ``why`` says (in user terms, one line) why such values are accepted. The predicate is held to both sides:
    a value it covers must not be rejected with a ValueError, and it must cover at least one value the pool
    holds (a rule no value exercises is untested documentation).
    """

    id: str
    arg: str | tuple[str, ...]  # the error message must start with this (or one of these)
    call: Callable[[Any], Any]
    values: tuple = (EDGES, JUNK)  # strategies (drawn once into a pool) and tuples of listed values
    examples: int = 10_000  # at most this many values, taken round-robin from ``values`` (for slow entries)
    known: tuple[str, ...] = ()  # ids of KNOWN escapes this entry may show
    valid: Callable[[Any], bool] | None = None
    why: str = ""

    def __post_init__(self) -> None:
        assert (self.valid is None) == (not self.why), f"{self.id}: valid= needs its why= (and the reverse)"


@dataclass(frozen=True)
class Known:
    """An escape found by this fuzzer in code outside the hardening area, reported for fixing: ``value``, given to
    the first entry that lists the id in ``known=``, reproduces it."""

    where: str  # file:line of the cause, and what goes wrong
    signature: str  # regex on the problem text check_call produces (for every value of the entry it covers)
    value: Any = field(compare=False)


@lru_cache(maxsize=1)
def robot():
    from chekhov_app.robot import load_robot

    return load_robot(None)


Q0 = np.array([0.1, 0.5, 0.1, 1.5, 0.1, 0.5, 0.1])
Q1 = Q0 + 0.3  # a free straight motion from Q0 in an empty world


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


_PI2 = 2 * math.pi
_WINDOW = "[earliest, latest] s with 0 <= earliest <= latest <= 3600 (a scene's time bound)"


def _scene_entries() -> list[Entry]:
    from chekhov_app import scene as S
    from chekhov_app.robot.limits import Limits

    box = lambda **kw: S.Box(**{"name": "b", "size": (0.1, 0.1, 0.1), "position": (0.0, 0.0, 1.0), **kw})  # noqa: E731
    lim = Limits()
    in_limits = lambda v: (xs := vec(v, 7)) is not None and within(xs) and all(  # noqa: E731
        lo <= x <= hi for x, lo, hi in zip(xs, lim.position_lower, lim.position_upper))
    window = lambda v: (p := pair(v)) is not None and within(list(p), 0, 3600) and p[0] <= p[1]  # noqa: E731
    name_why = "a name: 1-64 ASCII letters, digits, '_', '.', '-', not starting with '.' or '-'"
    quat_why = "a quaternion of any non-zero length (components within 1e6) is normalised on construction"
    none_or = lambda pred: (lambda v: v is None or pred(v))  # noqa: E731
    out = [
        Entry("Box(name)", "name", lambda v: box(name=v), valid=is_name, why=name_why),
        Entry("Box(size)", "size", lambda v: box(size=v), junk(3),
              valid=lambda v: within(xs := vec(v, 3), 0, 5) and 0 not in xs, why="three extents in (0, 5] m"),
        Entry("Box(position)", "position", lambda v: box(position=v), junk(3),
              valid=lambda v: within(vec(v, 3), -10, 10), why="a world point within 10 m of the origin on each axis"),
        Entry("Box(wxyz)", "wxyz", lambda v: box(wxyz=v), junk(4), valid=quaternion, why=quat_why),
        Entry("Sphere(radius)", "radius", lambda v: S.Sphere("s", v, (0, 0, 1)),
              valid=lambda v: within(num(v), 0, 5) and num(v) != 0, why="a radius in (0, 5] m"),
        Entry("Cylinder(length)", "length", lambda v: S.Cylinder("c", 0.1, v, (0, 0, 1)),
              valid=lambda v: within(num(v), 0, 5) and num(v) != 0, why="a length in (0, 5] m"),
        Entry("Mesh(file)", "file", lambda v: S.Mesh("m", v, (0, 0, 1))),
        Entry("Mesh(scale)", "scale", lambda v: S.Mesh("m", "a.stl", (0, 0, 1), scale=v),
              valid=lambda v: within(num(v), 1e-4, 100), why="a uniform scale in [1e-4, 100]"),
        Entry("Pose(q)", "q", lambda v: S.Pose("p", q=v), junk(7),
              valid=lambda v: within(vec(v, 7), -_PI2, _PI2), why="7 joint angles within 2 pi rad (the scene's sanity bound)"),
        Entry("Pose(tool_wxyz)", "tool_wxyz", lambda v: S.Pose("p", tool_position=(0, 0, 1), tool_wxyz=v), junk(4),
              valid=quaternion, why=quat_why),
        Entry("Pose(seed)", "seed", lambda v: S.Pose("p", tool_position=(0, 0, 1), tool_wxyz=(1, 0, 0, 0), seed=v), junk(7),
              valid=none_or(lambda v: within(vec(v, 7), -_PI2, _PI2)), why="no seed, or 7 joint angles within 2 pi rad"),
        Entry("Pose.joints(q)", "q", lambda v: S.Pose.joints("p", v), junk(7),
              valid=lambda v: within(vec(v, 7), -_PI2, _PI2), why="7 joint angles within 2 pi rad"),
        Entry("Pose.tool(position)", ("tool_position", "q"), lambda v: S.Pose.tool("p", v, (1, 0, 0, 0)), junk(3),
              valid=lambda v: within(vec(v, 3), -10, 10), why="a world point within 10 m on each axis"),
        Entry("Goal(window)", "window", lambda v: S.Goal("a", v), junk(2), valid=none_or(window), why=f"no window, or {_WINDOW}"),
        Entry("Task(goals)", "goals", lambda v: S.Task("t", "a", v)),
        Entry("Task(duration)", "duration", lambda v: S.Task("t", "a", (S.Goal("a"),), v), junk(2),
              valid=none_or(lambda v: window(v) and pair(v)[1] > 0),  # type: ignore[index]
              why=f"unbounded, or {_WINDOW} and latest > 0"),
        Entry("Scenario(disturbances)", "disturbance", lambda v: S.Scenario("s", "t", disturbances=v),
              valid=empty, why="an empty list, tuple or 1-D array: no disturbances"),
        Entry("Push(link)", "link", lambda v: S.Push(0.0, v, (0, 0, 0)), valid=lambda v: integer(v, 1, 7), why="a link number 1..7"),
        Entry("Push(force_n)", "force_n", lambda v: S.Push(0.0, 1, v), junk(3),
              valid=lambda v: within(vec(v, 3), -1000, 1000) and math.hypot(*(vec(v, 3) or [])) <= 1000,
              why="a force of up to 1000 N (0 is a push of nothing, allowed)"),
        Entry("ModelError(mass_scale)", "mass_scale", lambda v: S.ModelError(0.0, v), junk(7),
              valid=lambda v: within(vec(v, 7), 0.1, 10) or within(num(v, zero_d=True), 0.1, 10),
              why="7 mass factors in [0.1, 10], or one factor for all links"),
        Entry("Noise(seed)", "seed", lambda v: S.Noise(0.0, 0.1, seed=v), valid=lambda v: integer(v, 0, 2**63 - 1),
              why="an integer seed in [0, 2**63)"),
        Entry("ObstacleAdd(box)", "box", lambda v: S.ObstacleAdd(0.0, v)),
        Entry("GoalChange(goal)", "goal", lambda v: S.GoalChange(0.0, v, "a"), valid=lambda v: integer(v, 0, 10_000),
              why="a goal index (0-based; whether the task has it is the scene's check)"),
        Entry("RobotSpec(mount_position)", "mount_position", lambda v: S.RobotSpec(v), junk(3),
              valid=lambda v: within(vec(v, 3), -10, 10), why="a world point within 10 m on each axis"),
        Entry("RobotSpec(limits)", "limits", lambda v: S.RobotSpec(limits=v)),
        Entry("Scene(static)", "static", lambda v: S.Scene("s", static=v),
              valid=empty, why="an empty list, tuple or 1-D array: no obstacles"),
        Entry("Scene(poses)", "pose", lambda v: S.Scene("s", poses=v),
              valid=empty, why="an empty list, tuple or 1-D array: no poses"),
        Entry("Scene(path)", "path", lambda v: S.Scene("s", path=v),
              valid=lambda v: v is None or isinstance(v, (str, os.PathLike)) and v != "",
              why="where the scene lives: any non-empty str or PathLike is a file name (not opened here)"),
        Entry("Scene(solved)", "solved", lambda v: S.Scene("s", solved=v), valid=lambda v: isinstance(v, Mapping),
              why="any mapping: entries not keyed by a current (tool Pose, RobotSpec) are stale IK results, dropped by design"),
        Entry("Scene.pose(name)", "pose", lambda v: _scene().pose(v), valid=lambda v: isinstance(v, str) and v in ("a", "t"),
              why="the name of one of the scene's poses"),
        Entry("Scene.obstacle(name)", "obstacle", lambda v: _scene().obstacle(v)),
        Entry("Scene.with_pose(pose)", "pose", lambda v: _scene().with_pose(v)),
        Entry("Scene.with_pose(q)", 'pose[1] "t" (IK solution).q', lambda v: _scene().with_pose(_scene().poses[1], q=v), junk(7),
              valid=none_or(in_limits), why="no IK solution, or 7 joint angles within the robot's joint limits"),
        Entry("Scene.rename_pose(new)", "name", lambda v: _scene().rename_pose("a", v),
              valid=lambda v: is_name(v) and v != "t", why="a name no other pose has"),
        Entry("Scene.with_movable(box)", "movable", lambda v: _scene().with_movable(v)),
        Entry("Scene.without_movable(name)", "movable", lambda v: _scene().without_movable(v)),
        Entry("scene_from_toml(text)", "<string>: text", lambda v: S.scene_from_toml(v), (_EDGES_NOT_STR, _NOT_STR)),
        Entry("load_scene(path)", "path", lambda v: S.load_scene(v), (_EDGES_NOT_STR, _NOT_STR)),
    ]
    roadmap_rules = {
        "samples": (lambda v: integer(v, 0, 5000), "a sample count in [0, 5000]"),
        "neighbors": (lambda v: integer(v, 1, 64), "a neighbour count in [1, 64]"),
        "seed": (lambda v: integer(v, 0, 2**63 - 1), "an integer seed in [0, 2**63)"),
        "margin_m": (lambda v: within(num(v), 0, 0.2), "a clearance in [0, 0.2] m"),
        "objective": (lambda v: isinstance(v, str) and v in S.OBJECTIVES, "one of the objectives (np.str_ is a str)"),
        "edge_resolution_rad": (lambda v: within(num(v), 0, 0.5) and num(v) != 0, "a check step in (0, 0.5] rad"),
    }
    for name, (rule, why) in roadmap_rules.items():
        values = (EDGES, JUNK, spellings(*S.OBJECTIVES)) if name == "objective" else (EDGES, JUNK)
        out.append(Entry(f"RoadmapParams({name})", name, lambda v, name=name: S.RoadmapParams(**{name: v}), values,
                         valid=rule, why=why))
    out.append(Entry("RoadmapParams(workspace_lo)", ("workspace_lo", "workspace_hi"),
                     lambda v: S.RoadmapParams(workspace_lo=v, workspace_hi=(1.0, 1.0, 1.0)), junk(3),
                     valid=lambda v: within(xs := vec(v, 3), -10, 10) and max(xs) < 1.0,
                     why="a world box corner within 10 m, below workspace_hi (1, 1, 1) on every axis"))
    return out


# Escapes found in code this area may not change, reproduced and tolerated until fixed: id -> Known, with the
# entries that show one naming it in ``known=``. The signatures are specific to the cause, so a new kind of
# escape in the same entry still fails. Fixed ones are listed in docs/reliability.md.
KNOWN: dict[str, Known] = {}


def _joints(bound: float) -> Callable[[Any], bool]:
    return lambda v: within(vec(v, 7), -bound, bound)


def _joint_rows(v: Any) -> bool:
    """An (N, 7) array, or a non-empty list of 7-vectors, of finite numbers within MAX_ABS."""
    from chekhov_app.robot import MAX_ABS

    if isinstance(v, np.ndarray):
        return v.ndim == 2 and v.shape[1] == 7 and all(within(vec(row), -MAX_ABS, MAX_ABS) for row in v)
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(within(vec(row, 7), -MAX_ABS, MAX_ABS) for row in v)


def _robot_entries() -> list[Entry]:
    from chekhov_app.robot import MAX_ABS, MAX_RESTARTS, load_robot

    mount = lambda **kw: load_robot(SimpleNamespace(robot=SimpleNamespace(**{"mount_position": None, "mount_yaw": None, "limits": None, **kw})))  # noqa: E731
    joints = _joints(MAX_ABS)
    q_why = f"7 finite numbers within {MAX_ABS:g} (rad, rad/s): the model is evaluated outside the joint limits too"
    tol = lambda hi: (lambda v: within(num(v), 0, hi) and num(v) > 0)  # noqa: E731
    return [
        Entry("Robot.fk(q)", "q", lambda v: robot().fk(v), junk(7), valid=joints, why=q_why),
        Entry("Robot.fk(frame)", "frame", lambda v: robot().fk(Q0, v), (EDGES, JUNK, spellings("tool", "flange", "link7")),
              valid=lambda v: isinstance(v, str) and v in robot().frame_names, why="one of Robot.frame_names"),
        Entry("Robot.fk_batch(Q)", "Q", lambda v: robot().fk_batch(v), junk(7), valid=_joint_rows,
              why=f"N rows of 7 finite numbers within {MAX_ABS:g} rad (N = 0 as an (0, 7) array)"),
        Entry("Robot.jacobian(q)", "q", lambda v: robot().jacobian(v), junk(7), valid=joints, why=q_why),
        Entry("Robot.mass_matrix(q)", "q", lambda v: robot().mass_matrix(v), junk(7), valid=joints, why=q_why),
        Entry("Robot.gravity(q)", "q", lambda v: robot().gravity(v), junk(7), valid=joints, why=q_why),
        Entry("Robot.inverse_dynamics(v)", "v", lambda v: robot().inverse_dynamics(Q0, v, np.zeros(7)), junk(7),
              valid=joints, why=q_why),
        Entry("Robot.ik(pose)", "pose", lambda v: _ik(pose=v), (EDGES, JUNK, near(4), near(16))),
        Entry("Robot.ik(seed)", "seed", lambda v: _ik(seed=v), junk(7), valid=lambda v: v is None or joints(v),
              why=f"no seed, or 7 finite numbers within {MAX_ABS:g} rad: the seed is clipped into the limits"),
        Entry("Robot.ik(restarts)", "restarts", lambda v: _ik(restarts=v), valid=lambda v: integer(v, 0, MAX_RESTARTS),
              why=f"a count in [0, {MAX_RESTARTS}] (each restart is a full attempt)"),
        Entry("Robot.ik(max_iterations)", "max_iterations", lambda v: _ik(max_iterations=v), valid=lambda v: integer(v, 1, INF),
              why="any count >= 1: an attempt also ends when it stalls, so a large cap costs nothing"),
        Entry("Robot.ik(position_tolerance_m)", "position_tolerance_m", lambda v: _ik(position_tolerance_m=v), valid=tol(1.0),
              why="a tolerance in (0, 1] m (one too fine for float64 just makes IK report failure)"),
        Entry("Robot.ik(rotation_tolerance_rad)", "rotation_tolerance_rad", lambda v: _ik(rotation_tolerance_rad=v),
              valid=tol(math.pi), why="a tolerance in (0, pi] rad (pi: any orientation)"),
        Entry("Robot.ik(rng)", "rng", lambda v: _ik(rng=v), valid=lambda v: v is None or isinstance(v, np.random.Generator),
              why="the default generator, or a numpy Generator"),
        Entry("load_robot(mount_position)", "robot.mount_position", lambda v: mount(mount_position=v), junk(3), 120,
              valid=lambda v: v is None or within(vec(v, 3), -MAX_ABS, MAX_ABS),
              why=f"the asset's mount, or 3 finite numbers within {MAX_ABS:g} m (a scene's RobotSpec bounds it to 10 m)"),
        Entry("load_robot(mount_yaw)", "robot.mount_yaw", lambda v: mount(mount_yaw=v), examples=80,
              valid=lambda v: v is None or within(num(v), -MAX_ABS, MAX_ABS),
              why=f"the asset's yaw, or a finite angle within {MAX_ABS:g} rad"),
        Entry("load_robot(limits)", "robot.limits", lambda v: mount(limits=v), examples=80,
              valid=lambda v: v is None, why="the hardware limits (a Limits object is the other valid value)"),
    ]


def _apsp_entries() -> list[Entry]:
    from chekhov_app.apsp.dynamic import DEFAULT_SCALE, MAX_FIXED_WEIGHT, MAX_SCALE, MAX_VERTICES

    def weight(x: float | None) -> bool:  # >= 0 (inf = blocked), and fits the fixed point at the default scale
        return x is not None and x >= 0 and (x == INF or round(x * DEFAULT_SCALE) < MAX_FIXED_WEIGHT)

    w_why = "weights >= 0 (inf: a blocked edge) below 2**46 fixed-point units (7.0e7 at the default scale)"
    vertex = lambda v: integer(v, 0, 2, zero_d=True)  # noqa: E731
    edges_why = "an empty iterable (list, tuple, dict, array; not text): a vertex without edges"
    no_edges = lambda v: empty(v, any_iterable=True)  # noqa: E731
    return [
        # n below the vertices used, or tails of another length, are (rightly) reported at tails/heads
        Entry("DynamicAPSP(n)", ("n", "tails", "heads"), lambda v: _apsp(n=v), (EDGES, _SAFE_COUNT),
              valid=lambda v: integer(v, 3, MAX_VERTICES, zero_d=True),
              why=f"a vertex count covering the edges' vertices, at most {MAX_VERTICES}"),
        Entry("DynamicAPSP(tails)", ("tails", "heads"), lambda v: _apsp(tails=v), junk(3)),
        Entry("DynamicAPSP(heads)", ("heads", "tails/heads"), lambda v: _apsp(heads=v), junk(3)),
        Entry("DynamicAPSP(weights)", "weights", lambda v: _apsp(weights=v), junk(3),
              valid=lambda v: (xs := vec(v, 3)) is not None and all(weight(x) for x in xs), why=w_why),
        Entry("DynamicAPSP(seed)", "seed", lambda v: _apsp(seed=v), valid=lambda v: integer(v, 0, 2**64 - 1, zero_d=True),
              why="an integer seed in [0, 2**64) (a 0-d integer array is an integer, as for operator.index)"),
        Entry("DynamicAPSP(scale)", "scale", lambda v: _apsp(scale=v), valid=lambda v: integer(v, 1, MAX_SCALE, zero_d=True),
              why=f"fixed-point units per weight unit, an integer in [1, {MAX_SCALE:g}]"),
        Entry("DynamicAPSP(rebuild_fraction)", "rebuild_fraction", lambda v: _apsp(rebuild_fraction=v),
              valid=lambda v: (x := num(v)) is not None and x > 0, why="a fraction > 0 of the edges (>= 1 or inf: never rebuild by batch size)"),
        Entry("DynamicAPSP(rebuild_threshold)", "rebuild_threshold", lambda v: _apsp(rebuild_threshold=v),
              valid=lambda v: (x := num(v)) is not None and x > 0, why="a cost ratio > 0 (inf: never rebuild by prediction)"),
        Entry("DynamicAPSP(zombie_limit)", "zombie_limit", lambda v: _apsp(zombie_limit=v),
              valid=lambda v: within(num(v), 0), why="zombies kept per pair, a finite number >= 0 (0: purge after every update)"),
        Entry("DynamicAPSP.update(edge_ids)", "edge_ids", lambda v: _apsp().update(v, 1.0), junk(3),
              valid=lambda v: not (isinstance(v, np.ndarray) and v.dtype.kind == "c") and empty(v) or (
                  (xs := vec(v)) is not None and len(xs) > 0 and all(integer(x, 0, 2) for x in v)
                  and len(set(xs)) == len(xs)),
              why="distinct edge ids of the graph; an empty batch (not of a complex dtype: that is no id) changes "
                  "nothing"),
        Entry("DynamicAPSP.update(new_weights)", "new_weights", lambda v: _apsp().update([0, 2], v), junk(2),
              valid=lambda v: weight(num(v, zero_d=True)) or (xs := vec(v, 2)) is not None and all(weight(x) for x in xs),
              why=f"one weight per edge, or one number (0-d array too) for the whole batch: {w_why}"),
        Entry("DynamicAPSP.add_vertex(out_edges)", "out_edges", lambda v: _apsp().add_vertex(v), valid=no_edges, why=edges_why),
        Entry("DynamicAPSP.add_vertex(in_edges)", "in_edges", lambda v: _apsp().add_vertex(in_edges=v), valid=no_edges, why=edges_why),
        Entry("DynamicAPSP.remove_vertex(v)", "v", lambda v: _apsp().remove_vertex(v), valid=vertex, why="a vertex id 0..2 (n = 3)"),
        Entry("DynamicAPSP.distance(x)", "x", lambda v: _apsp().distance(v, 0), valid=vertex, why="a vertex id 0..2 (n = 3)"),
        Entry("DynamicAPSP.path(y)", "y", lambda v: _apsp().path(0, v), valid=vertex, why="a vertex id 0..2 (n = 3)"),
    ]


def _planner_entries() -> list[Entry]:
    from chekhov_app import planner as P
    from chekhov_app.planner.schedule import MAX_CHAIN_EVENTS, MAX_EVENTS, MAX_TIME_S, minimal_network

    T = MAX_TIME_S

    def times(v: Any, n: int, lo: list[float], hi: list[float], *, inf_ok: bool = False) -> bool:
        """n numbers with lo[k] <= x <= hi[k], each finite within MAX_TIME_S, or +-inf where ``inf_ok``."""
        xs = vec(v, n)
        return xs is not None and all(
            a <= x <= b and (abs(x) <= T or inf_ok and math.isinf(x)) for x, a, b in zip(xs, lo, hi))

    def total(v: Any) -> bool:
        p = pair(v)
        return v is None or p is not None and 0 <= p[0] <= p[1] and p[0] <= T and (p[1] <= T or p[1] == INF)

    def scalar_time(v: Any, lo: float = -T) -> bool:
        return within(num(v, zero_d=True), lo, T)

    def executed(v: Any) -> bool:
        xs = vec(v)
        return xs is not None and 1 <= len(xs) <= 2 and within(xs, -T, 0.5) and xs == sorted(xs)

    t_why = f"finite seconds within {T:g} (31.7 years, where float64 still resolves 0.1 us)"
    total_why = f"no task bound, or (d_min, d_max) with 0 <= d_min <= d_max, {t_why} or d_max = inf"
    names = lambda v: empty(v, any_iterable=True) and not isinstance(v, dict) or (  # noqa: E731
        (isinstance(v, (list, tuple)) or isinstance(v, np.ndarray) and v.ndim == 1) and len(v) == 3
        and all(isinstance(s, str) for s in v))
    return [
        Entry("SegmentBounds(lower_s)", "durations", lambda v: _bounds(lower_s=v), junk(2),
              valid=lambda v: times(v, 2, [0, 0], [2, 3]), why=f"T_min per segment: 0 <= lower <= upper (2, 3), {t_why}"),
        Entry("SegmentBounds(upper_s)", "durations", lambda v: _bounds(upper_s=v), junk(2),
              valid=lambda v: times(v, 2, [1, 1], [INF, INF], inf_ok=True), why=f"upper >= lower (1, 1): {t_why}, or inf"),
        Entry("Windows(lower_s)", "windows", lambda v: P.Windows(v, [1.0, 2.0, 3.0]), junk(3),
              valid=lambda v: times(v, 3, [-INF] * 3, [1, 2, 3], inf_ok=True), why=f"lower <= upper (1, 2, 3): {t_why}, or -inf"),
        Entry("Windows(names)", "windows.names", lambda v: P.Windows([0, 0, 0], [1, 2, 3], v), valid=names,
              why="no names (any empty iterable but a mapping), or one str per event"),
        Entry("Windows.from_mapping(windows)", "windows", lambda v: P.Windows.from_mapping(3, v),
              valid=lambda v: isinstance(v, Mapping) and len(v) == 0, why="an empty mapping: no windows"),
        Entry("Windows.from_mapping(names)", "windows.names", lambda v: P.Windows.from_mapping(3, {}, v),
              valid=lambda v: v is None or isinstance(v, Mapping) and all(
                  integer(k, 0, 2) and isinstance(s, str) for k, s in v.items()), why="no names, or event index -> str"),
        Entry("Windows.from_mapping(n_events)", "n_events", lambda v: P.Windows.from_mapping(v, {}), (EDGES, _SAFE_COUNT),
              valid=lambda v: integer(v, 0, MAX_CHAIN_EVENTS, zero_d=True),
              why=f"an event count in [0, {MAX_CHAIN_EVENTS}] (0: an empty Windows; a 0-d integer array is an integer)"),
        Entry("Windows.unconstrained(n_events)", "n_events", lambda v: P.Windows.unconstrained(v), (EDGES, _SAFE_COUNT),
              valid=lambda v: integer(v, 0, MAX_CHAIN_EVENTS, zero_d=True), why=f"an event count in [0, {MAX_CHAIN_EVENTS}]"),
        Entry("schedule(durations)", "durations", lambda v: _sched("schedule", durations=v)),
        Entry("schedule(start_s)", "start_s", lambda v: _sched("schedule", start_s=v), valid=scalar_time,
              why=f"any clock reading: {t_why} (0-d arrays too)"),
        Entry("schedule(windows)", "windows", lambda v: _sched("schedule", windows=v), valid=lambda v: v is None,
              why="no windows (a Windows of 3 events is the other valid value)"),
        Entry("schedule(total_s)", "total_s", lambda v: _sched("schedule", total_s=v), junk(2), valid=total, why=total_why),
        Entry("schedule(preferred_s)", "preferred_s", lambda v: _sched("schedule", preferred_s=v), junk(2),
              valid=lambda v: v is None or times(v, 2, [0, 0], [T, T]), why=f"alpha * T_min, or a duration per segment >= 0 ({t_why})"),
        Entry("schedule(alpha)", "alpha", lambda v: _sched("schedule", alpha=v), valid=lambda v: within(num(v, zero_d=True), 1, T),
              why=f"a factor >= 1 on T_min that keeps alpha * T_min (here 1 s) within {T:g} s"),
        Entry("propagate(total_s)", "total_s", lambda v: _sched("propagate", total_s=v), junk(2), valid=total, why=total_why),
        Entry("reschedule(executed_s)", ("executed_s", "now_s"), lambda v: _sched("reschedule", executed_s=v), junk(2),
              valid=executed, why=f"1..2 non-decreasing event times up to now (0.5 s), {t_why}"),
        Entry("reschedule(now_s)", "now_s", lambda v: _sched("reschedule", now_s=v), valid=lambda v: scalar_time(v, 0.0),
              why=f"a time at or after the last executed event (0 s), {t_why}"),
        Entry("reschedule(remaining_min_s)", "remaining_min_s", lambda v: _sched("reschedule", remaining_min_s=v),
              valid=lambda v: scalar_time(v, 0.0), why=f"T_min(x_now) >= 0, {t_why}"),
        Entry("reschedule(remaining_max_s)", "remaining_max_s", lambda v: _sched("reschedule", remaining_max_s=v),
              valid=lambda v: v is None or (x := num(v, zero_d=True)) is not None and x >= 0.4 and (x <= T or x == INF),
              why=f"the tube's bound, or T_hi(x_now) >= T_min(x_now) (0.4 s): {t_why}, or inf"),
        Entry("reschedule(current_target_s)", "current_target_s", lambda v: _sched("reschedule", current_target_s=v),
              valid=lambda v: v is None or scalar_time(v), why=f"the default target, or any target time ({t_why})"),
        Entry("minimal_network(n_events)", "n_events", lambda v: minimal_network(v, []), (EDGES, _SAFE_COUNT),
              valid=lambda v: integer(v, 1, MAX_EVENTS, zero_d=True), why=f"an event count in [1, {MAX_EVENTS}]"),
        Entry("minimal_network(constraints)", "constraints", lambda v: minimal_network(3, v),
              valid=lambda v: empty(v, any_iterable=True), why="an empty iterable (not text): no constraints"),
    ]


@lru_cache(maxsize=1)
def _empty_world():
    """A collision checker of the arm alone (no obstacles): OMPL entries solve Q0 -> Q1 in it at once."""
    from chekhov_app.collision import CollisionChecker

    return CollisionChecker(robot(), (), ())


@lru_cache(maxsize=1)
def workbench():
    """One small Workbench for the entries that need one: wam_table with 40 samples, compiled once into a
    temporary cache that is removed when the process ends. Returns (workbench, cache folder)."""
    from chekhov_app.workbench import Workbench

    scene = load_scene(ROOT / "scenes" / "wam_table.toml")
    scene = dataclasses.replace(scene, roadmap=dataclasses.replace(scene.roadmap, samples=40))
    folder = tempfile.TemporaryDirectory(prefix="chekhov-fuzz-wb-")
    return Workbench(scene, cache_dir=Path(folder.name), restore="inline"), folder


@pytest.fixture(scope="module", autouse=True)
def _release_workbench():
    """The Workbench and its temporary cache live as long as this module's tests."""
    yield
    if workbench.cache_info().currsize:
        workbench()[1].cleanup()
        workbench.cache_clear()


def _fallback(**kw: Any):
    from chekhov_app.planner.fallback import sample_path
    from chekhov_app.tubes import TubeSpec, build_tube

    r, spec = robot(), TubeSpec()
    args = {"budget_s": 1.0, "planner": "RRTConnect", **kw}
    return sample_path(_empty_world(), r.limits, Q0, Q1, resolution_rad=0.05,
                       tube_for=lambda a, b: build_tube(a, b, r.limits, spec), **args)


def _recent_entries() -> list[Entry]:
    """Arguments added this week: the sampling fallback (OMPL), learned vertices, restore modes."""
    from chekhov_app.roadmap.learned import LearnedStore
    from chekhov_app.roadmap.sampling_planner import PLANNERS, OmplPlanner
    from chekhov_app.workbench import RestoreMode, Workbench

    ompl = lambda **kw: OmplPlanner(_empty_world(), robot().limits, **kw)  # noqa: E731
    planner = lambda v: isinstance(v, str) and v in PLANNERS  # noqa: E731
    seconds = lambda hi: (lambda v: (x := num(v)) is not None and 0 < x <= hi)  # noqa: E731

    def plan(fallback_s: Any):
        wb = workbench()[0]
        return wb.plan_route(["ready"], start="home", fallback_s=fallback_s)

    def rebuilt(restore: Any):
        wb = workbench()[0]
        return Workbench(wb.authoring.base_scene, robot=wb.robot, roadmap=wb.roadmap, restore=restore)

    return [
        Entry("LearnedStore(cap)", "cap", lambda v: LearnedStore(n_compiled=3, cap=v),
              valid=lambda v: integer(v, 0, INF),
              why="a count of learned vertices kept (a cap above any graph's size just never evicts)"),
        Entry("OmplPlanner(planner)", "planner", lambda v: ompl(planner=v), (EDGES, JUNK, spellings(*PLANNERS)), valid=planner,
              why="one of PLANNERS"),
        Entry("OmplPlanner(resolution_rad)", "resolution_rad", lambda v: ompl(resolution_rad=v),
              valid=seconds(0.5), why="a motion-check step in (0, 0.5] rad (a scene's edge_resolution_rad bound)"),
        Entry("OmplPlanner.solve(time_limit_s)", "time_limit_s", lambda v: ompl().solve(Q0, Q1, time_limit_s=v),
              valid=seconds(3600.0), why="a time budget in (0, 3600] s (a scene's MAX_BUDGET_S)"),
        Entry("OmplPlanner.solve(seed)", "seed", lambda v: ompl().solve(Q0, Q1, seed=v),
              valid=lambda v: integer(v, 0, 2**63 - 1),
              why="an integer seed in [0, 2**63)"),
        Entry("sample_path(budget_s)", "budget_s", lambda v: _fallback(budget_s=v), valid=seconds(3600.0),
              why="a time budget in (0, 3600] s (a scene's MAX_BUDGET_S)"),
        Entry("sample_path(planner)", "planner", lambda v: _fallback(planner=v), (EDGES, JUNK, spellings(*PLANNERS)),
              valid=planner, why="one of PLANNERS"),
        Entry("Workbench.plan_route(fallback_s)", "fallback_s", plan, examples=60,
              valid=lambda v: v is None or (x := num(v)) is not None and 0 <= x <= 3600,
              why="the scene's budget, or seconds in [0, 3600] (0: no fallback)"),
        Entry("Workbench(restore)", "restore", rebuilt, (tuple(RestoreMode), EDGES, JUNK), examples=40,
              valid=lambda v: isinstance(v, str) and v in {m.value for m in RestoreMode}, why="one of the restore modes"),
    ]


def check_call(entry: Entry, value: Any) -> str | None:
    """None when the call raised a proper error or accepted a documented-valid value; else the problem, as one
    string. The call gets a deep copy (a call that mutates cannot spoil the pool). A ComplexWarning counts as an
    escape: numpy dropped an imaginary part and the call went on with a value nobody gave it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            entry.call(copy.deepcopy(value))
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
        if entry.valid is not None and entry.valid(value):
            return f"rejected a value valid= documents ({entry.why}): {text[:300]}"
        return None
    except Exception as err:  # noqa: BLE001 -- any other type is exactly what this test looks for
        return f"{type(err).__name__}: {str(err)[:300]}"
    if entry.valid is not None and entry.valid(value):
        return None
    return f"accepted {brief(value, 60)}: the call returned and no valid= covers the value"


ENTRIES = [*_scene_entries(), *_robot_entries(), *_apsp_entries(), *_planner_entries(), *_recent_entries()]


POOL_SIZE = {JUNK: 250}  # per strategy; near misses and the special strategies: 60 each


def entry_values(entry: Entry) -> list:
    """The entry's values, round-robin over its sources (so a capped entry still meets every kind)."""
    sources = [list(s) if isinstance(s, tuple) else list(pool(s, POOL_SIZE.get(s, 60))) for s in entry.values]
    mixed = [v for group in itertools.zip_longest(*sources, fillvalue=_GAP) for v in group if v is not _GAP]
    return mixed[: entry.examples]


_GAP = object()


@pytest.mark.parametrize("entry", ENTRIES, ids=[e.id for e in ENTRIES])
def test_bad_argument_is_rejected_in_one_line_or_documented_valid(entry: Entry):
    unknown, covered = [], 0
    values = entry_values(entry)
    for value in values:
        problem = check_call(entry, value)
        if problem is not None and not any(re.search(KNOWN[k].signature, problem) for k in entry.known):
            unknown.append(f"{brief(value, 200)}: {problem}")
        elif problem is None and entry.valid is not None and entry.valid(value):
            covered += 1  # accepted (or a planning verdict) and documented valid
    assert not unknown, f"{entry.id}: {len(unknown)} of {len(values)} values escape, e.g.\n" + "\n".join(unknown[:4])
    assert entry.valid is None or covered, f"{entry.id}: valid= covers no value of the pool: a rule nothing exercises"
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
    problem = check_call(entry, known.value)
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
