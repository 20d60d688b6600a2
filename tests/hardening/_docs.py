"""Scene documents for fuzzing: valid ones built from a seed, and the mutations that break them.

A document is what ``tomllib`` returns for a scene file (nested dicts and lists). ``valid_doc(rng)`` builds
one that must load (every reference resolves, every number inside its documented range, windows
consistent), written from the format documented in ``chekhov_app/scene/__init__.py``, not from the
loader's code. The mutations then break it in one way each and say what a correct loader must answer,
so the fuzz test can check the field the error names, not only that some error came out.

Randomness: the bulk of a document comes from ``random.Random(seed)`` (cheap, so ten thousand scenes fit
in the CI budget); where to break it and the bad value are drawn by hypothesis, which therefore explores
edge values (NaN, -0.0, huge integers, odd unicode) and shrinks a failure to a small case.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import random
import re
import string
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable

from hypothesis import strategies as st

from chekhov_app.robot.limits import Limits
from chekhov_app.scene.disturbance import MOTOR_TORQUE_NM

HW = Limits()
HW_LO = [float(x) for x in HW.position_lower]
HW_HI = [float(x) for x in HW.position_upper]
NAME_CHARS = string.ascii_letters + string.digits + "_.-"
NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}")  # the documented rule for every name
SECTIONS = ("scene", "robot", "static", "movable", "pose", "roadmap", "task", "scenario")
ARRAY_SECTIONS = ("static", "movable", "pose", "task", "scenario")
MESH_FILE = "tet.obj"  # a 0.1 m tetrahedron the fuzz folder provides (see MESH_TEXT)
MESH_EXTENT_M = 0.1
MESH_TEXT = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


# ------------------------------------------------------------------------------------ valid documents


class _Gen:
    """Draws the parts of one valid document; ``edge`` is the chance of a boundary value."""

    def __init__(self, rng: random.Random, edge: float = 0.15):
        self.r = rng
        self.edge = edge
        self.used: set[str] = set()

    def num(self, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> float:
        r = self.r
        if r.random() < self.edge:
            picks = []
            if not lo_open:
                picks.append(lo)
            if not hi_open:
                picks.append(hi)
            picks.append(math.nextafter(lo, hi) if lo_open else lo + (hi - lo) * 1e-12)
            if lo <= 0.0 <= hi and not (lo_open and lo == 0.0):
                picks.append(-0.0)
            return float(r.choice(picks))
        x = r.uniform(lo, hi)
        if (lo_open and x <= lo) or (hi_open and x >= hi):
            x = (lo + hi) / 2
        if r.random() < 0.3:  # short decimals, as a person writes them
            y = round(x, r.randint(0, 4))
            if (lo < y or (y == lo and not lo_open)) and (y < hi or (y == hi and not hi_open)):
                x = y
        return x

    def vec(self, n: int, lo: float, hi: float, **kw: Any) -> list[float]:
        return [self.num(lo, hi, **kw) for _ in range(n)]

    def name(self) -> str:
        r = self.r
        while True:
            n = 64 if r.random() < 0.03 else r.randint(1, 12)
            s = r.choice(string.ascii_letters + string.digits + "_") + "".join(r.choice(NAME_CHARS) for _ in range(n - 1))
            if s not in self.used:
                self.used.add(s)
                return s

    def text(self, max_len: int = 2000) -> str:
        r = self.r
        k = r.random()
        if k < 0.4:
            return ""
        if k < 0.45:
            return "x" * max_len
        alphabet = string.printable + "äöüß€\u00a0\u200b\u2028\u2029\U0001f916\"\\'\x00\x1b\x7f\x85"
        return "".join(r.choice(alphabet) for _ in range(r.randint(1, 80)))

    def quat(self) -> list[float]:
        r = self.r
        k = r.random()
        if k < 0.3:
            return [1.0, 0.0, 0.0, 0.0]
        if k < 0.4:
            return [0.0, 0.0, 1.0, 0.0]
        while True:
            q = [r.uniform(-1, 1) for _ in range(4)]
            if sum(x * x for x in q) > 1e-3:
                return q

    def position(self) -> list[float]:
        return self.vec(3, -10.0, 10.0)

    def size(self) -> list[float]:
        return self.vec(3, 0.0, 5.0, lo_open=True)

    def box(self, name: str | None = None) -> dict:
        d = {"name": name or self.name(), "size": self.size(), "position": self.position()}
        if self.r.random() < 0.5:
            d["wxyz"] = self.quat()
        return d


def valid_doc(rng: random.Random, *, mesh: bool = True, tool_poses: bool = False) -> dict:
    """A scene document that a correct loader accepts (``mesh``: may use ``MESH_FILE``; ``tool_poses``:
    some poses are reachable tool targets with an IK seed, so loading it builds the robot and solves IK)."""
    g = _Gen(rng)
    r = rng
    doc: dict[str, Any] = {"scene": {"name": g.name()}}
    if r.random() < 0.6:
        doc["scene"]["description"] = g.text()

    lower, upper = list(HW_LO), list(HW_HI)
    if r.random() < 0.5:
        robot: dict[str, Any] = {}
        if r.random() < 0.7:
            robot["mount_position"] = g.vec(3, -2.0, 2.0)
        if r.random() < 0.5:
            robot["mount_yaw"] = g.num(-math.pi, math.pi)
        if r.random() < 0.4:
            lim: dict[str, list[float]] = {}
            if r.random() < 0.5:
                lower = [lo + r.uniform(0, 0.4) * (hi - lo) for lo, hi in zip(HW_LO, HW_HI)]
                lim["position_lower"] = lower
            if r.random() < 0.5:
                upper = [hi - r.uniform(0, 0.4) * (hi - lo) for lo, hi in zip(HW_LO, HW_HI)]
                lim["position_upper"] = upper
            for key, top in (("velocity", 1.0), ("torque", 1.0), ("acceleration", 10.0), ("jerk", 10.0)):
                if r.random() < 0.3:
                    lim[key] = [float(v) * r.uniform(0.05, top) for v in getattr(HW, key)]
            robot["limits"] = lim
        doc["robot"] = robot

    static = []
    for _ in range(r.choice([0, 1, 1, 2, 4])):
        kind = r.choice(["box", "sphere", "cylinder", "mesh"] if mesh else ["box", "sphere", "cylinder"])
        if kind == "box":
            o = g.box()
            o = {"name": o.pop("name"), "type": "box", **o}
        elif kind == "sphere":
            o = {"name": g.name(), "type": "sphere", "radius": g.num(0.0, 5.0, lo_open=True), "position": g.position()}
        elif kind == "cylinder":
            o = {"name": g.name(), "type": "cylinder", "radius": g.num(0.0, 5.0, lo_open=True),
                 "length": g.num(0.0, 5.0, lo_open=True), "position": g.position()}
            if r.random() < 0.5:
                o["wxyz"] = g.quat()
        else:
            o = {"name": g.name(), "type": "mesh", "file": MESH_FILE, "position": g.position()}
            if r.random() < 0.5:
                o["wxyz"] = g.quat()
            if r.random() < 0.5:
                o["scale"] = g.num(1e-4, 5.0 / MESH_EXTENT_M * 0.999)
        static.append(o)
    if static or r.random() < 0.2:
        doc["static"] = static

    movable = [g.box() for _ in range(r.choice([0, 1, 1, 3]))]
    if movable or r.random() < 0.2:
        doc["movable"] = movable

    robot = _robot_for(doc.get("robot", {})) if tool_poses else None
    poses = []
    for _ in range(r.choice([1, 2, 2, 3, 5])):
        if robot is not None and r.random() < 0.6:
            # A tool pose the arm reaches: FK of an interior q, seeded with q itself (the IK is not what
            # is fuzzed here, and it may legitimately miss a target a few hundredths inside a limit).
            q = [lo + r.uniform(0.2, 0.8) * (hi - lo) for lo, hi in zip(lower, upper)]
            T = robot.fk(q)
            p: dict[str, Any] = {"name": g.name(), "tool_position": [float(x) for x in T[:3, 3]],
                                 "tool_wxyz": matrix_to_wxyz(T[:3, :3]), "seed": q}
        else:
            p = {"name": g.name(), "q": [g.num(lo, hi) for lo, hi in zip(lower, upper)]}
        poses.append(p)
    doc["pose"] = poses
    pose_names = [p["name"] for p in poses]

    if r.random() < 0.7:
        rm: dict[str, Any] = {}
        if r.random() < 0.6:
            rm["samples"] = r.choice([0, 5000 - len(poses), r.randint(0, 400)])
        if r.random() < 0.5:
            rm["neighbors"] = r.randint(1, 64)
        if r.random() < 0.5:
            rm["seed"] = r.choice([0, 2**63 - 1, r.randint(0, 2**40)])
        if r.random() < 0.5:
            rm["margin_m"] = g.num(0.0, 0.2)
        if r.random() < 0.5:
            rm["objective"] = r.choice(["duration", "path_length", "energy"])
        if r.random() < 0.5:
            rm["edge_resolution_rad"] = g.num(0.0, 0.5, lo_open=True)
        if r.random() < 0.3:
            lo = g.vec(3, -10.0, 9.0)
            rm["workspace_lo"] = lo
            rm["workspace_hi"] = [g.num(x, 10.0, lo_open=True) for x in lo]
        doc["roadmap"] = rm

    tasks = []
    for _ in range(r.choice([0, 1, 1, 2])):
        goals, t_prev, earliest, last_b = [], 0.0, 0.0, None
        for _k in range(r.choice([1, 2, 2, 4])):
            goal: dict[str, Any] = {"pose": r.choice(pose_names)}
            last_b = None
            if r.random() < 0.5:
                a = g.num(t_prev, min(t_prev + 100.0, 3600.0))
                b = g.num(max(a, earliest), 3600.0)
                goal["window"] = [a, b]
                earliest, t_prev, last_b = max(earliest, a), a, b
            goals.append(goal)
        t: dict[str, Any] = {"name": g.name(), "start": r.choice(pose_names), "goals": goals}
        if r.random() < 0.4:
            d_max = g.num(max(earliest, 1e-3), 3600.0)
            d_min = g.num(0.0, min(d_max, last_b) if last_b is not None else d_max)
            t["duration"] = [d_min, d_max]
        tasks.append(t)
    if tasks:
        doc["task"] = tasks

    scenarios = []
    if tasks:
        for _ in range(r.choice([0, 1, 1, 2])):
            task = r.choice(tasks)
            s: dict[str, Any] = {"name": g.name(), "task": task["name"]}
            if r.random() < 0.4:
                s["description"] = g.text()
            present = [b["name"] for b in movable]
            times = sorted(g.num(0.0, 3600.0) for _ in range(r.choice([0, 1, 2, 2, 4])))
            dist = []
            for at in times:
                d = _disturbance(g, at, present, task, pose_names)
                if d is not None:
                    dist.append(d)
            if dist:
                s["disturbance"] = dist
            scenarios.append(s)
    if scenarios:
        doc["scenario"] = scenarios
    return doc


def _robot_for(robot_table: dict):
    """The arm of a document's [robot] mount (limits do not change FK)."""
    from types import SimpleNamespace

    from chekhov_app.robot import load_robot

    spec = SimpleNamespace(mount_position=robot_table.get("mount_position"), mount_yaw=robot_table.get("mount_yaw"), limits=None)
    return load_robot(SimpleNamespace(robot=spec))


def matrix_to_wxyz(R: Any) -> list[float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (largest-component branch, numerically safe)."""
    m = [[float(R[i][j]) for j in range(3)] for i in range(3)]
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s]
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        q = [(m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s]
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        q = [(m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s]
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        q = [(m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s]
    n = math.sqrt(sum(x * x for x in q))
    return [x / n for x in q]


def _disturbance(g: _Gen, at: float, present: list[str], task: dict, pose_names: list[str]) -> dict | None:
    r = g.r
    kinds = ["push", "delay", "freeze", "goal_change", "obstacle_add", "model_error", "noise"]
    if present:
        kinds += ["obstacle_move", "obstacle_remove"]
    kind = r.choice(kinds)
    d: dict[str, Any] = {"kind": kind, "at_s": at}
    if kind == "push":
        # components inside the push bounds' magnitudes (1000 N, twice the link's motor torque, 2 s: disturbance.py)
        d.update(link=r.randint(1, 7), force_n=g.vec(3, -577.0, 577.0))
        if r.random() < 0.5:
            d["duration_s"] = g.num(0.0, 2.0, lo_open=True)
        if r.random() < 0.3:
            t = 2 * MOTOR_TORQUE_NM[d["link"] - 1] / math.sqrt(3) * 0.999
            d["torque_nm"] = g.vec(3, -t, t)
    elif kind in ("delay", "freeze"):
        d["duration_s"] = g.num(0.0, 60.0, lo_open=True)
    elif kind == "goal_change":
        d.update(goal=r.randrange(len(task["goals"])), pose=r.choice(pose_names))
    elif kind == "obstacle_add":
        box = g.box()
        present.append(box["name"])
        d.update(box)
    elif kind == "obstacle_move":
        d.update(name=r.choice(present), position=g.position())
        if r.random() < 0.5:
            d["wxyz"] = g.quat()
        if r.random() < 0.5:
            d["duration_s"] = g.num(0.0, 60.0)
    elif kind == "obstacle_remove":
        d["name"] = present.pop(r.randrange(len(present)))
    elif kind == "model_error":
        d["mass_scale"] = g.num(0.1, 10.0) if r.random() < 0.3 else g.vec(7, 0.1, 10.0)
    else:
        d["q_std_rad"] = g.num(0.0, 0.5)
        if r.random() < 0.5:
            d["qd_std_rad"] = g.num(0.0, 5.0)
        if r.random() < 0.4:
            d["duration_s"] = g.num(0.0, 3600.0, lo_open=True)
        if r.random() < 0.4:
            d["seed"] = r.randint(0, 2**63 - 1)
    return d


# ------------------------------------------------------------------------------------------- paths


Path_ = tuple  # a path into a document: table keys (str) and array indices (int)


def walk(node: Any, path: Path_ = ()) -> list[tuple[Path_, Any]]:
    """Every (path, value) below ``node`` (the root itself excluded), depth first."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append(((*path, k), v))
        out += walk(v, (*path, k))
    return out


def get(doc: Any, path: Path_) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def put(doc: Any, path: Path_, value: Any) -> None:
    get(doc, path[:-1])[path[-1]] = value


def key_text(key: str) -> str:
    """How an error message writes a key (bare or quoted, as TOML would)."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else '"' + key + '"'


def render(path: Path_) -> str:
    """``("static", 0, "size", 1)`` -> ``static[0].size[1]``: a field as error messages name it."""
    out = ""
    for k in path:
        if isinstance(k, int):
            out += f"[{k}]"
        else:
            out += ("." if out else "") + key_text(k)
    return out


_LABEL_RE = re.compile(r'\[(\d+)\] "[^"]*"')


def normalise_field(field: str) -> str:
    """Drop the entry names from a field (``static[0] "table".size`` -> ``static[0].size``)."""
    return _LABEL_RE.sub(r"[\1]", field)


def is_numeric(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def is_vector(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(is_numeric(x) for x in v)


# --------------------------------------------------------------------------------------- mutations


@dataclass
class Case:
    """One fuzzed file: its bytes, what was done, and what a correct loader must answer.

    ``must_fail``: the loader must reject it. ``field``: the exact (normalised) field the error must
    name, when the mutation pins it down. ``valid_toml``: the bytes parse as TOML, so every rejection
    must name a field (only unreadable files may be reported at file level).
    """

    data: bytes
    family: str
    note: str
    must_fail: bool = False
    must_pass: bool = False
    field: str | None = None
    valid_toml: bool = True


_STRINGS = st.text(max_size=12)
_DATES = st.one_of(st.datetimes(min_value=dt.datetime(1, 1, 1)), st.dates(), st.times())
_TABLES = st.dictionaries(st.text(string.ascii_lowercase, min_size=1, max_size=6), st.integers(-3, 3), max_size=3)
_SCALAR_LISTS = st.lists(st.one_of(st.integers(-5, 5), st.text(max_size=4)), min_size=1, max_size=4)
#: Values of a TOML type that no field holding the original's type accepts (an int is a valid float and
#: vice versa, and a single number is a valid mass_scale, so those are left out).
_WRONG_FOR_STR = st.one_of(st.integers(-(2**63), 2**63 - 1), st.floats(), st.booleans(), _DATES, _SCALAR_LISTS, _TABLES)
_WRONG_FOR_NUMBER = st.one_of(_STRINGS, st.booleans(), _DATES, _TABLES, _SCALAR_LISTS)
_WRONG_FOR_LIST = st.one_of(_STRINGS, st.booleans(), _DATES, _TABLES)
_WRONG_FOR_TABLE = st.one_of(_STRINGS, st.integers(-9, 9), st.floats(), st.booleans(), _DATES, _SCALAR_LISTS)
_ANY_NUMBER = st.one_of(st.floats(), st.integers(-(2**64), 2**64), st.floats(-20, 20))
_EXTRA_VALUES = st.one_of(st.integers(-3, 3), st.text(max_size=5), st.lists(st.floats(0, 1), max_size=3))
_ODD_KEYS = st.text(st.characters(blacklist_categories=("Cs", "Cc")), min_size=1, max_size=10)
_NEW_NAMES = st.one_of(
    st.text(min_size=0, max_size=80),
    st.text(st.characters(whitelist_categories=("Lu", "Ll", "Nd", "So", "Zs")), min_size=1, max_size=8),
    st.sampled_from(["", " ", ".hidden", "-dash", "a b", "näme", "名前", "\U0001f916", "x" * 64, "x" * 65, "a/b", 'q"uote']),
)
_FRESH_NAMES = st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True)


def wrong_type_values(original: Any) -> st.SearchStrategy:
    if isinstance(original, str):
        return _WRONG_FOR_STR
    if is_numeric(original):
        return _WRONG_FOR_NUMBER
    if isinstance(original, list):
        return _WRONG_FOR_LIST
    return _WRONG_FOR_TABLE


@lru_cache(maxsize=None)
def _index(n: int) -> st.SearchStrategy[int]:
    return st.integers(0, n - 1)


def pick(draw: Callable, items: list) -> Any:
    """One of ``items``, drawn by index (cheaper than a fresh ``sampled_from`` per call)."""
    return items[draw(_index(len(items)))]


#: Numbers outside every documented range (all positions, sizes, times, limits and counts are bounded).
EXTREME = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e19, -1e19, 10**30, -(2**63), 2**64]


LONG = "@@long@@"  # placeholder for a long run of one letter, spliced in by _dump


def _string(s: str) -> str:
    # JSON's escapes are TOML's, except that TOML also wants DEL escaped
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _string(k)


def _inline(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)  # nan, inf, -inf, 1e+300 and -0.0 are TOML as Python writes them
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (dt.datetime, dt.date, dt.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_inline(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_inline(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__}")


def to_toml(doc: dict) -> str:
    """TOML text of a document: top-level tables and arrays of tables as sections, the rest inline.

    Much faster than tomli_w (which the fuzz loop would otherwise spend half its time in) and able to
    write what a scene never holds (dates, NaN, deep nesting); ``tomllib.loads(to_toml(d)) == d``.
    """
    head, body = [], []
    for k, v in doc.items():
        if isinstance(v, dict):
            body.append(f"[{_key(k)}]")
            body += [f"{_key(kk)} = {_inline(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for entry in v:
                body.append(f"[[{_key(k)}]]")
                body += [f"{_key(kk)} = {_inline(vv)}" for kk, vv in entry.items()]
        else:
            head.append(f"{_key(k)} = {_inline(v)}")
    return "\n".join(head + body) + "\n"


def _dump(doc: dict, long_len: int = 0) -> bytes:
    data = to_toml(doc).encode("utf-8")
    if long_len:
        data = data.replace(LONG.encode(), b"n" * long_len)
    return data


def _leaves(doc: dict, pred: Callable[[Path_, Any], bool]) -> list[Path_]:
    return [p for p, v in walk(doc) if pred(p, v)]


def _name_paths(doc: dict) -> list[Path_]:
    return _leaves(doc, lambda p, v: p[-1] == "name" and isinstance(v, str) and p[0] != "scene" or p == ("scene", "name"))


def _reference_paths(doc: dict) -> list[Path_]:
    """Fields that must name an existing pose, task or obstacle."""
    refs = []
    for p, v in walk(doc):
        if p[0] == "task" and len(p) == 3 and p[2] == "start":
            refs.append(p)
        elif p[0] == "task" and len(p) == 5 and p[2] == "goals" and p[4] == "pose":
            refs.append(p)
        elif p[0] == "scenario" and len(p) == 3 and p[2] == "task":
            refs.append(p)
        elif p[0] == "scenario" and len(p) == 5 and p[2] == "disturbance" and isinstance(v, str):
            kind = get(doc, p[:-1]).get("kind")
            if (kind == "goal_change" and p[4] == "pose") or (kind in ("obstacle_move", "obstacle_remove") and p[4] == "name"):
                refs.append(p)
    return refs


def mutate(draw: Callable, doc: dict, family: str) -> Case:
    """Apply one mutation of ``family`` to ``doc`` (in place) and say what the loader must do."""
    if family == "wrong_type":
        paths = [p for p, _ in walk(doc)]
        p = pick(draw, paths)
        old = get(doc, p)
        new = draw(wrong_type_values(old))
        put(doc, p, new)
        return Case(_dump(doc), family, f"{render(p)} = {new!r}", must_fail=True, field=render(p))

    if family == "extreme":
        paths = _leaves(doc, lambda p, v: is_numeric(v))
        if not paths:
            return mutate(draw, doc, "extra_key")
        p = pick(draw, paths)
        new = pick(draw, EXTREME)
        put(doc, p, new)
        return Case(_dump(doc), family, f"{render(p)} = {new!r}", must_fail=True, field=render(p))

    if family == "number":  # any number, anywhere numeric: valid or not, the loader must decide cleanly
        paths = _leaves(doc, lambda p, v: is_numeric(v))
        if not paths:
            return mutate(draw, doc, "extra_key")
        p = pick(draw, paths)
        new = draw(_ANY_NUMBER)
        put(doc, p, new)
        return Case(_dump(doc), family, f"{render(p)} = {new!r}")

    if family == "missing_key":
        paths = _leaves(doc, lambda p, v: isinstance(p[-1], str))
        p = pick(draw, paths)
        del get(doc, p[:-1])[p[-1]]
        return Case(_dump(doc), family, f"del {render(p)}")

    if family == "extra_key":
        tables = [()] + [p for p, v in walk(doc) if isinstance(v, dict)]
        p = pick(draw, tables)
        table = get(doc, p)
        # every real key is [a-z_]+, so a near miss (Size, size2, at-s) or odd unicode is never one
        near = [m for k in table for m in (k.upper(), k.capitalize(), k + "2", k.replace("_", "-"))]
        near = [k for k in near if k not in table and not re.fullmatch(r"[a-z_]+", k)]
        if near and draw(st.booleans()):
            key = pick(draw, near)
        else:
            key = draw(_ODD_KEYS.filter(lambda k: k not in table and not re.fullmatch(r"[a-z_]+", k)))
        value = draw(_EXTRA_VALUES)
        table[key] = value
        return Case(_dump(doc), family, f"{render((*p, key))} = {value!r}", must_fail=True, field=render((*p, key)))

    if family == "wrong_length":
        paths = _leaves(doc, lambda p, v: is_vector(v))
        if not paths:
            return mutate(draw, doc, "extra_key")
        p = pick(draw, paths)
        vec = get(doc, p)
        n = pick(draw, [n for n in (0, len(vec) - 1, len(vec) + 1, 100, 5000) if n != len(vec)])
        new = (vec * (n // len(vec) + 1))[:n]
        put(doc, p, new)  # every vector of a scene has a fixed length (mass_scale: 7 or a single number)
        return Case(_dump(doc), family, f"len({render(p)}) = {n}", must_fail=True, field=render(p))

    if family == "unicode_name":
        p = pick(draw, _name_paths(doc))
        new = draw(_NEW_NAMES)
        old = get(doc, p)
        put(doc, p, new)
        ok = bool(NAME_RE.fullmatch(new))
        return Case(_dump(doc), family, f"{render(p)} = {new!r} (was {old!r})", must_fail=not ok,
                    field=None if ok else render(p))

    if family == "duplicate":
        named = [p for p, v in walk(doc) if len(p) == 2 and p[0] in ARRAY_SECTIONS and isinstance(v, dict) and isinstance(v.get("name"), str)]
        if not named:
            return mutate(draw, doc, "extra_key")
        p = pick(draw, named)
        section, i = p
        entry = dict(doc[section][i])
        if draw(st.booleans()) and section in ("static", "movable"):
            # the same name across static and movable obstacles is a duplicate too
            other = "movable" if section == "static" else "static"
            twin = {"name": entry["name"], "size": [0.1, 0.1, 0.1], "position": [0.0, 0.0, 1.0]}
            if other == "static":
                twin = {"name": entry["name"], "type": "box", **{k: v for k, v in twin.items() if k != "name"}}
            doc.setdefault(other, []).append(twin)
            j = len(doc[other]) - 1
            second = (other, j) if other == "movable" else p  # the later one in static-then-movable order
            return Case(_dump(doc), family, f"{other}[{j}] copies the name of {render(p)}", must_fail=True,
                        field=render((*second, "name")))
        doc[section].insert(i + 1, entry)
        too_many_nodes = section == "pose" and len(doc["pose"]) + doc.get("roadmap", {}).get("samples", 300) > 5000
        return Case(_dump(doc), family, f"{render(p)} duplicated", must_fail=True,
                    field=None if too_many_nodes else render((section, i + 1, "name")))

    if family == "dangling":
        refs = _reference_paths(doc)
        if not refs:
            return mutate(draw, doc, "extra_key")
        p = pick(draw, refs)
        existing = {v for q, v in walk(doc) if q[-1] == "name" and isinstance(v, str)}
        new = draw(_FRESH_NAMES.filter(lambda s: s not in existing))
        put(doc, p, new)
        return Case(_dump(doc), family, f"{render(p)} = {new!r}", must_fail=True, field=render(p))

    if family == "goal_index":
        paths = [p for p, v in walk(doc) if p[-1] == "goal" and len(p) == 5 and is_numeric(v)]
        if not paths:  # no goal_change to bend: give the first scenario one (else the family could go untested)
            scenarios, tasks = doc.get("scenario"), doc.get("task")
            if not (isinstance(scenarios, list) and scenarios and isinstance(scenarios[0], dict)
                    and isinstance(scenarios[0].get("disturbance", []), list) and isinstance(tasks, list)):
                return mutate(draw, doc, "extra_key")
            task = next((t for t in tasks if isinstance(t, dict) and t.get("name") == scenarios[0].get("task")), None)
            if task is None or not isinstance(task.get("goals"), list) or not task["goals"] \
                    or not isinstance(task["goals"][0], dict) or "pose" not in task["goals"][0]:
                return mutate(draw, doc, "extra_key")
            events = scenarios[0].setdefault("disturbance", [])
            last = max((e["at_s"] for e in events if is_numeric(e.get("at_s"))), default=0.0)  # time order kept
            events.append({"kind": "goal_change", "at_s": last, "goal": 0, "pose": task["goals"][0]["pose"]})
            paths = [("scenario", 0, "disturbance", len(events) - 1, "goal")]
        p = pick(draw, paths)
        task = next((t for t in doc.get("task", ()) if isinstance(t, dict)
                     and t.get("name") == doc["scenario"][p[1]].get("task")), None)
        if task is None or not isinstance(task.get("goals"), list):  # an earlier mutation of a combined case broke it
            return mutate(draw, doc, "extra_key")
        put(doc, p, len(task["goals"]) + draw(st.integers(0, 3)))
        return Case(_dump(doc), family, f"{render(p)} past the last goal", must_fail=True, field=render(p))

    if family == "huge":
        # Long strings are spliced into the dumped text, so the generator never builds MBs of str.
        what = pick(draw, ["long_text", "long_name", "many_entries", "many_goals", "long_key"])
        if what == "long_text":
            n = pick(draw, [2001, 100_000, 1_000_000])
            doc["scene"]["description"] = LONG
            return Case(_dump(doc, n), family, f"description of {n} chars", must_fail=True, field="scene.description")
        if what == "long_name":
            p = pick(draw, _name_paths(doc))
            n = pick(draw, [65, 1000, 100_000])
            put(doc, p, LONG)
            return Case(_dump(doc, n), family, f"{render(p)} of {n} chars", must_fail=True, field=render(p))
        if what == "long_key":
            n = pick(draw, [100, 10_000, 100_000])
            doc["scene"][LONG] = 1
            return Case(_dump(doc, n), family, f"a {n}-char key", must_fail=True)
        if what == "many_goals":
            if "task" not in doc:
                return mutate(draw, doc, "extra_key")
            i = draw(st.integers(0, len(doc["task"]) - 1))
            g0 = {"pose": doc["task"][i]["goals"][0]["pose"]}
            doc["task"][i]["goals"] = [g0] * 65
            return Case(_dump(doc), family, f"task[{i}] with 65 goals", must_fail=True)
        section = pick(draw, ["static", "movable", "pose", "task", "scenario"])
        count = {"static": 257, "movable": 257, "pose": 257, "task": 65, "scenario": 257}[section]
        if section in ("task", "scenario") and section not in doc:
            return mutate(draw, doc, "extra_key")
        template = doc.get(section) or [{"name": "x", "size": [0.1] * 3, "position": [0.0] * 3}
                                        | ({"type": "box"} if section == "static" else {})]
        entries = []
        for k in range(count):
            e = dict(template[k % len(template)])
            e["name"] = f"n{k}"
            entries.append(e)
        doc[section] = entries
        return Case(_dump(doc), family, f"{count} [[{section}]] entries", must_fail=True)

    if family == "nesting":
        p = pick(draw, [p for p, _ in walk(doc)])
        depth = pick(draw, [2, 10, 60])  # deeper ones: raw_case
        mask = draw(st.integers(0, 2**depth - 1))  # bit k: level k is an array or a table
        nested: Any = 1
        for k in range(depth):
            nested = [nested] if mask >> k & 1 else {"a": nested}
        put(doc, p, nested)
        return Case(_dump(doc), family, f"{render(p)} nested {depth} deep", must_fail=True)

    raise ValueError(f"unknown family {family!r}")


def raw_case(draw: Callable, doc: dict) -> Case:
    """Damage below the TOML level: bytes, encodings, truncation, deep nesting, garbage."""
    data = _dump(doc)
    how = pick(draw, ["garbage", "splice", "truncate", "invalid_utf8", "nul", "bom_crlf",
                      "deep_array", "deep_table", "huge_file", "empty"])
    if how == "garbage":
        return Case(draw(st.binary(max_size=300)), "raw", how, valid_toml=False)
    if how == "splice":
        k = draw(st.integers(0, len(data)))
        junk = draw(st.binary(min_size=1, max_size=40))
        return Case(data[:k] + junk + data[k:], "raw", f"{junk!r} at byte {k}", valid_toml=False)
    if how == "truncate":
        k = draw(st.integers(0, max(0, len(data) - 1)))
        return Case(data[:k], "raw", f"cut at byte {k}", valid_toml=False)
    if how == "invalid_utf8":
        k = draw(st.integers(0, len(data)))
        bad = pick(draw, [b"\xff", b"\xc3", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\x80"])
        return Case(data[:k] + bad + data[k:], "raw", f"{bad!r} at byte {k}", must_fail=True, valid_toml=False)
    if how == "nul":
        k = draw(st.integers(0, len(data)))
        return Case(data[:k] + b"\x00" + data[k:], "raw", f"NUL at byte {k}", must_fail=True, valid_toml=False)
    if how == "bom_crlf":
        return Case(b"\xef\xbb\xbf" + data.replace(b"\n", b"\r\n"), "raw", "BOM + CRLF", valid_toml=False)
    if how == "deep_array":
        depth = pick(draw, [100, 1000, 100_000])
        return Case(data + b"\nzz = " + b"[" * depth + b"]" * depth + b"\n", "raw", f"[ x {depth}", must_fail=True, valid_toml=False)
    if how == "deep_table":
        depth = pick(draw, [100, 1000, 50_000])
        return Case(data + b"\nzz = " + b"{a=" * depth + b"1" + b"}" * depth + b"\n", "raw", f"{{a= x {depth}", must_fail=True, valid_toml=False)
    if how == "huge_file":
        return Case(data + b"#" * (4 * 1024 * 1024), "raw", "larger than 4 MiB", must_fail=True, valid_toml=False)
    return Case(b"", "raw", "empty file", must_fail=True, valid_toml=False)


MUTATIONS = ("wrong_type", "extreme", "number", "missing_key", "extra_key", "wrong_length", "unicode_name",
             "duplicate", "dangling", "goal_index", "huge", "nesting")
FAMILIES = (*MUTATIONS, "raw", "valid", "combined")
#: How often each family is drawn: valid files (which exercise the save round trip) and the mutations
#: with an exact expected field get more weight than the catch-alls.
WEIGHTS = {"valid": 2, "wrong_type": 2, "extreme": 2, "dangling": 2, "raw": 2, "combined": 2}


@st.composite
def scene_cases(draw: Callable, families: tuple[str, ...] = FAMILIES, *, tool_pose_share: float = 0.05) -> Case:
    """A fuzzed scene file: a valid document (from a drawn seed) with one mutation, or several.

    ``tool_pose_share`` of the documents hold IK-solved tool poses (each costs a robot build and IK on load).
    """
    seed = draw(st.integers(0, 2**32 - 1))
    tools = random.Random(seed ^ 0x7001).random() < tool_pose_share  # from the seed: hypothesis favours 0
    doc = valid_doc(random.Random(seed), tool_poses=tools)
    # Hypothesis draws small numbers far more often than large ones, and its mutation phase replays a seed
    # with other later draws; a uniform offset from the seed plus a drawn shift keeps the families even.
    u = (random.Random(seed).random() + draw(st.integers(0, 999)) / 1000) % 1.0
    family = random.Random(u).choices(families, [WEIGHTS.get(f, 1) for f in families])[0]
    if family == "valid":
        return Case(_dump(doc), "valid", f"seed {seed}{' (tool poses)' if tools else ''}", must_pass=True)
    if family == "raw":
        case = raw_case(draw, doc)
    elif family == "combined":
        steps = draw(st.lists(st.sampled_from(MUTATIONS), min_size=2, max_size=4))
        notes = []
        for f in steps:
            try:
                c = mutate(draw, doc, f)
            except (KeyError, IndexError, TypeError, AttributeError):
                continue  # an earlier step removed what this one works on
            notes.append(f"{c.family}: {c.note}")
        case = Case(_dump(doc), "combined", "; ".join(notes))
    else:
        case = mutate(draw, doc, family)
    case.note = f"seed {seed}{' (tool poses)' if tools else ''}: {case.note}"
    return case
