"""Exceptions of the whole package, defined once.

Every error a user can cause carries one line that names where (file, field) and what (value),
so the CLI can print ``str(err)`` and exit without a traceback.
"""

from __future__ import annotations

import math
import numbers
import re
import reprlib
from enum import StrEnum

import numpy as np


class ChekhovError(Exception):
    """Base of every error the package raises on purpose."""


class SceneError(ChekhovError, ValueError):
    """A scene file or scene value is invalid: message is ``file: field: problem (value)``."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = field
        self.problem: str | None = None  # the bare problem, when scene._check.error made it (re-prefixable)
        parts = [p for p in (file, field) if p]
        super().__init__(": ".join(parts + [message]) if parts else message)


class CompileError(ChekhovError):
    """The roadmap could not be compiled (e.g. a pre-grasp pose in collision)."""


class Reason(StrEnum):
    """Why a planning request was refused: the one vocabulary the planner raises and the executive, the UI and
    the reports branch on (never the message text). The value is the tag a user reads at the head of the line."""

    BAD_INPUT = "bad_input"
    UNKNOWN_POSE = "unknown_pose"
    DUPLICATE = "duplicate"
    LIMITS = "limits"
    COLLISION = "collision"
    IK_UNREACHABLE = "ik_unreachable"
    IK_LIMITS = "ik_limits"
    IK_COLLISION = "ik_collision"
    BLOCKED = "blocked"
    DISCONNECTED = "disconnected"
    NO_PATH_FOUND = "no_path_found"
    DEADLINE_TOO_SHORT = "deadline_too_short"
    DEADLINE_TOO_LONG = "deadline_too_long"
    WINDOW_INFEASIBLE = "window_infeasible"
    STN_INCONSISTENT = "stn_inconsistent"
    REFERENCE_FAILED = "reference_failed"
    UNSUPPORTED_PROFILE = "unsupported_profile"

    @property
    def is_timing(self) -> bool:
        """The path exists but its timing cannot meet the windows or the task duration: retrying without the
        timing constraints (and shifting the windows) can still move the arm."""
        return self in _TIMING

    @property
    def is_structural(self) -> bool:
        """No timing relaxation helps: the request itself (a pose, a configuration, the world) must change."""
        return not self.is_timing

    @property
    def no_route(self) -> bool:
        """The world has no free route to the goal right now (an obstacle may yet move away)."""
        return self in _NO_ROUTE


_TIMING = frozenset({Reason.DEADLINE_TOO_SHORT, Reason.DEADLINE_TOO_LONG, Reason.WINDOW_INFEASIBLE,
                     Reason.STN_INCONSISTENT})
_NO_ROUTE = frozenset({Reason.BLOCKED, Reason.DISCONNECTED, Reason.NO_PATH_FOUND})


class PlanningError(ChekhovError):
    """A planning request is infeasible; ``reason`` (a ``Reason``) says why in a form code branches on, and the
    message (``"<reason>: <field>: <problem>"``) says it in a form a user reads."""

    def __init__(self, message: str, *, reason: Reason | str):
        self.reason = Reason(reason)  # an unknown tag is a programming error: ValueError names it
        #: The argument the refusal is about (``start``, ``goal``, ``goals[1]``, ``windows``...): every message
        #: names it first (``field: problem``), read here once so callers never parse the text.
        self.field = message.split(": ", 1)[0] if ": " in message else ""
        super().__init__(f"{self.reason}: {message}")

    @property
    def start_side(self) -> bool:
        """The refusal concerns where the arm starts (nothing about the goals can help)."""
        return self.field == "start"


def _bounded_repr() -> reprlib.Repr:
    r = reprlib.Repr()  # keyword arguments need Python 3.12
    r.maxlevel, r.maxstring, r.maxlong, r.maxother = 3, 60, 40, 200
    r.maxtuple = r.maxlist = r.maxarray = r.maxset = r.maxfrozenset = r.maxdeque = 8
    r.maxdict = 4
    return r


_REPR = _bounded_repr()
CONTROL_RE = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")  # C0, DEL, C1 (e.g. CSI \x9b), line breaks


def one_line(text: str, max_len: int | None = None) -> str:
    """``text`` with every line break and control character escaped, so a message can never span lines or move
    a terminal's cursor; shortened to ``max_len`` (ending in ``...``) when given."""
    out = CONTROL_RE.sub(lambda m: m.group(0).encode("unicode_escape").decode("ascii"), str(text))
    return out if max_len is None or len(out) <= max_len else out[: max_len - 3] + "..."


def is_real(x: object) -> bool:
    """A real number (Python, numpy, Fraction), not a bool (True is no length)."""
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def brief(value: object, limit: int = 80) -> str:
    """``value`` as an error message may echo it: a repr on one line of at most ``limit`` characters.

    A user value can be anything (a numpy array prints over several lines, a nested list or a string can be
    megabytes, a repr can hold control characters), and a message must stay one short line. The repr is bounded
    while it is built (``reprlib``), runs of whitespace (line breaks included) become one space, any other
    control character is escaped, and what is still too long ends in ``...``.
    """
    if limit < 4:
        raise ValueError(f"limit: must be >= 4, got {limit}")
    try:
        text = _REPR.repr(value)
    except Exception:  # noqa: BLE001 -- a broken __repr__ must not hide the error being reported
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())
    text = CONTROL_RE.sub(lambda m: m.group(0).encode("unicode_escape").decode("ascii"), text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def real_floats(value: object) -> np.ndarray:
    """``np.array(value, dtype=float)`` (a copy) of real numbers only, else TypeError (callers turn it into their
    one-line error naming the argument). numpy itself would drop an imaginary part with only a ComplexWarning,
    read a bool as 0 or 1, and parse text ("1.5" becomes 1.5), silently; a list that mixes a bool into floats
    even comes back with a float dtype, so a list's leaves are checked one by one (arrays by their dtype)."""
    raw = np.asarray(value)
    kind = raw.dtype.kind
    if kind in "iuf" and isinstance(value, np.ndarray):
        return raw.astype(float)
    if kind not in "iufO":
        raise TypeError(f"{raw.dtype} values are not real numbers")
    for x in (raw if kind == "O" else np.asarray(value, dtype=object)).flat:
        if isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype.kind in "iuf":
            continue  # a 0-d numeric array in a list is a number
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
            raise TypeError(f"{type(x).__name__} values are not real numbers")
    return raw.astype(float)


# ------------------------------------------------------------------------ checking user values (one place)


def number(name: str, value: object, lo: float, hi: float, *, lo_open: bool = False) -> float:
    """``value`` as a float when it is a real number (not a bool, not text; numpy scalars count) in [lo, hi]
    (``lo_open``: (lo, hi]); else ValueError ``name: ...`` on one line."""
    x = math.nan
    if not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Real):
        try:
            x = float(value)
        except (OverflowError, ValueError):
            pass
    low = "(" if lo_open else "["
    if not (math.isfinite(x) and (lo < x if lo_open else lo <= x) and x <= hi):
        raise ValueError(f"{name}: expected a number in {low}{lo:g}, {hi:g}], got {brief(value)}")
    return x


def count(name: str, value: object, lo: int, hi: float) -> int:
    """``value`` as an int when it is an integer (Python or numpy, not a bool) in [lo, hi]; else ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or not lo <= int(value) <= hi:
        raise ValueError(f"{name}: expected an integer in [{lo}, {hi:g}], got {brief(value)}")
    return int(value)


def choice(name: str, value: object, options) -> str:
    """``value`` when it is one of the text ``options``; else ValueError naming them."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name}: expected one of {', '.join(options)}, got {brief(value)}")
    return value
