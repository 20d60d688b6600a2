"""Validation primitives shared by the scene value objects and the TOML loader.

Every check raises :class:`~chekhov_app.errors.SceneError` whose field is relative to the object being
checked (``size[1]``); the caller that knows the enclosing path adds it with :func:`within`, so the
final message names the full path (``static[0] "table".size[1]``) without any layer knowing the others.
Messages are always one line: values are shown compactly and control characters escaped.
"""

from __future__ import annotations

import math
import numbers
import re
from contextlib import contextmanager
from datetime import date, datetime, time
from typing import Any, Iterator, NoReturn, Sequence

import numpy as np

from ..errors import CONTROL_RE, SceneError, one_line
from ..errors import is_real as _is_real

# Bounds that keep a scene physically sensible and cheap to compile; documented in model.py.
MAX_COORD_M = 10.0  # |x|, |y|, |z| of any position in the world frame
MAX_SIZE_M = 5.0  # any obstacle extent (box side, sphere/cylinder radius, cylinder length, mesh extent)
MAX_NAME_LEN = 64
MAX_TEXT_LEN = 2000
MAX_TIME_S = 3600.0  # any time stamp, window or duration
JOINT_ABS_MAX_RAD = 2 * math.pi  # sanity bound before the (robot-specific) joint limits are applied

NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")
CTRL_RE = CONTROL_RE  # what a name or a message may not hold (errors.py has the one definition)
_SHOW_MAX = 60


def key_text(key: str) -> str:
    """A key as messages name it: bare when TOML allows, else quoted; a long key is shortened."""
    if len(key) > _SHOW_MAX:
        key = key[: _SHOW_MAX - 3] + "..."
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else '"' + key + '"'


def show(value: Any) -> str:
    """Compact, single-line rendering of a user-supplied value for an error message."""
    if isinstance(value, (bool, np.bool_)):
        text = "true" if value else "false"
    elif isinstance(value, numbers.Integral):
        text = str(int(value))
    elif isinstance(value, numbers.Real):
        text = repr(float(value))
    elif isinstance(value, str):
        text = '"' + (value if len(value) <= _SHOW_MAX else value[: _SHOW_MAX - 3] + "...") + '"'
    elif isinstance(value, np.ndarray):
        text = show(value.tolist())
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(show(v) for v in value[:8]) + (", ...]" if len(value) > 8 else "]")
    elif isinstance(value, dict):
        keys = list(value)[:6]
        text = "{" + ", ".join(str(k) for k in keys) + (", ...}" if len(value) > 6 else "}")
    elif isinstance(value, (datetime, date, time)):
        text = value.isoformat()
    elif value is None:
        text = "nothing"
    else:
        text = f"<{type(value).__name__}>"
    if len(text) > 2 * _SHOW_MAX:
        text = text[: 2 * _SHOW_MAX - 3] + "..."
    return one_line(text)


def kind_of(value: Any) -> str:
    """What the user wrote, in TOML terms (``a string "abc"``)."""
    if isinstance(value, (bool, np.bool_)):
        what = "a boolean"
    elif isinstance(value, numbers.Integral):
        what = "an integer"
    elif isinstance(value, numbers.Real):
        what = "a float"
    elif isinstance(value, str):
        what = "a string"
    elif isinstance(value, (list, tuple, np.ndarray)):
        what = "an array"
    elif isinstance(value, dict):
        what = "a table"
    elif isinstance(value, (datetime, date, time)):
        what = "a date/time"
    elif value is None:
        return "nothing"
    else:
        what = f"a {type(value).__name__}"
    return f"{what} {show(value)}"


def error(problem: str, field: str | None = None, file: str | None = None) -> SceneError:
    """A SceneError that remembers its bare problem, so :func:`within` can re-prefix its field."""
    problem = one_line(problem)
    err = SceneError(problem, file=one_line(file) if file else None, field=one_line(field) if field else None)
    err.problem = problem
    return err


def fail(field: str | None, problem: str) -> NoReturn:
    raise error(problem, field)


def join_field(prefix: str | None, field: str | None) -> str | None:
    if not prefix:
        return field
    if not field:
        return prefix
    return prefix + field if field.startswith("[") else f"{prefix}.{field}"


def rebase(err: SceneError, prefix: str | None = None, file: str | None = None) -> SceneError:
    """The same problem with ``prefix`` put before its field and ``file`` set (unless already set)."""
    problem = getattr(err, "problem", None)
    if problem is None:  # a SceneError not made by error(): keep its text as the problem
        problem, old_field = str(err), None
    else:
        old_field = err.field
    return error(problem, join_field(prefix, old_field), err.file or file)


@contextmanager
def within(prefix: str | None) -> Iterator[None]:
    """Re-raise any SceneError from the block with ``prefix`` in front of its field."""
    try:
        yield
    except SceneError as err:
        raise rebase(err, prefix) from None


def label(section: str, index: int, name: Any) -> str:
    """``pose[2] "bin"``: the field path of the index-th entry of an array section."""
    base = f"{section}[{index}]"
    if isinstance(name, str) and NAME_RE.fullmatch(name) and len(name) <= MAX_NAME_LEN:
        return f'{base} "{name}"'
    return base


def _bounds_text(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def number(
    value: Any,
    field: str | None,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    hi_open: bool = False,
    what: str = "",
) -> float:
    """A finite float inside the bounds; ints are accepted, -0.0 is normalised to 0.0."""
    if not _is_real(value):
        fail(field, f"expected a number, got {kind_of(value)}")
    x = float(value)
    if not math.isfinite(x):
        fail(field, f"{show(x)} is not a finite number")
    below = x <= lo if lo_open else x < lo
    above = x >= hi if hi_open else x > hi
    if below or above:
        if math.isinf(lo):
            rule = f"must be {'<' if hi_open else '<='} {hi:g}"
        elif math.isinf(hi):
            rule = f"must be {'>' if lo_open else '>='} {lo:g}"
        else:
            rule = f"is outside {what + ' ' if what else ''}{_bounds_text(lo, hi, lo_open, hi_open)}"
        fail(field, f"{show(x)} {rule}")
    return x + 0.0


def integer(value: Any, field: str | None, *, lo: int, hi: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        fail(field, f"expected an integer, got {kind_of(value)}")
    n = int(value)
    if not lo <= n <= hi:
        fail(field, f"{n} is outside [{lo}, {hi}]")
    return n


def sequence(value: Any, field: str | None, *, what: str = "an array") -> list:
    if isinstance(value, np.ndarray):
        return value.tolist() if value.ndim == 1 else fail(field, f"expected {what}, got a {value.ndim}-d array")
    if not isinstance(value, (list, tuple)):
        fail(field, f"expected {what}, got {kind_of(value)}")
    return list(value)


def vector(
    value: Any,
    field: str | None,
    n: int,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    hi_open: bool = False,
) -> tuple[float, ...]:
    """A tuple of exactly ``n`` finite floats; element errors name ``field[i]``."""
    items = sequence(value, field, what=f"an array of {n} numbers")
    if len(items) != n:
        fail(field, f"expected {n} numbers, got {len(items)} ({show(items)})")
    return tuple(
        number(v, join_field(field, f"[{i}]"), lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open)
        for i, v in enumerate(items)
    )


def text(value: Any, field: str | None, *, max_len: int = MAX_TEXT_LEN) -> str:
    if not isinstance(value, str):
        fail(field, f"expected a string, got {kind_of(value)}")
    if len(value) > max_len:
        fail(field, f"{show(value)} is longer than {max_len} characters")
    return value


def name(value: Any, field: str | None) -> str:
    """Names key poses, obstacles, tasks: 1-64 of [A-Za-z0-9_.-], not starting with '.' or '-'."""
    s = text(value, field, max_len=MAX_NAME_LEN)
    if not NAME_RE.fullmatch(s):
        fail(field, f"{show(s)} is not a valid name (use 1-{MAX_NAME_LEN} letters, digits, '_', '.', '-')")
    return s


def choice(value: Any, field: str | None, options: Sequence[str]) -> str:
    s = text(value, field, max_len=MAX_NAME_LEN)
    if s not in options:
        fail(field, f"{show(s)} is not one of {', '.join(options)}")
    return s


def quaternion(value: Any, field: str | None) -> tuple[float, float, float, float]:
    """A unit quaternion (w, x, y, z). Normalisation is idempotent (a unit input is kept bit-exact),
    so a saved and re-loaded scene compares equal."""
    q = vector(value, field, 4, lo=-1e6, hi=1e6)
    norm = math.sqrt(sum(c * c for c in q))
    if norm < 1e-9:
        fail(field, f"{show(list(q))} has zero length; a rotation needs a unit quaternion (w, x, y, z)")
    if abs(norm - 1.0) > 1e-12:
        q = tuple(c / norm + 0.0 for c in q)
    w, x, y, z = q  # vector() gave exactly 4
    return w, x, y, z


def position(value: Any, field: str | None) -> tuple[float, float, float]:
    x, y, z = vector(value, field, 3, lo=-MAX_COORD_M, hi=MAX_COORD_M)
    return x, y, z


def unique(names: Sequence[str], field_of: Any, what: str) -> None:
    """Reject the second use of a name; ``field_of(i)`` gives the field path of entry i."""
    seen: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in seen:
            fail(field_of(i) + ".name", f"{show(n)} is already used by {field_of(seen[n])} (names of {what} must be unique)")
        seen[n] = i


def quat_to_matrix(wxyz: Sequence[float]) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def transform(position: Sequence[float], wxyz: Sequence[float]) -> np.ndarray:
    """4x4 homogeneous transform from a position and a unit quaternion."""
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(wxyz)
    T[:3, 3] = position
    return T
