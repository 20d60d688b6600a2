"""``brief``: how an error message echoes a user value (one bounded line, whatever the value)."""

from __future__ import annotations

import unicodedata

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from chekhov_app.errors import brief


def one_clean_line(text: str) -> bool:
    return len(text.splitlines()) == 1 and not any(unicodedata.category(ch) == "Cc" for ch in text)


def test_short_values_read_as_their_repr():
    assert brief(1.5) == "1.5"
    assert brief("pregrasp") == "'pregrasp'"
    assert brief(None) == "None"
    assert brief((1, "a")) == "(1, 'a')"
    assert brief(np.float64(2.0)) == repr(np.float64(2.0))


def test_a_numpy_array_prints_on_one_line():
    a = np.arange(6.0).reshape(2, 3)
    assert "\n" in repr(a)
    assert brief(a) == "array([[0., 1., 2.], [3., 4., 5.]])"


def test_control_characters_are_escaped_and_line_breaks_collapse():
    # repr escapes these in a str already; a custom repr need not
    class Loud:
        def __repr__(self) -> str:
            return "a\nb\r\n\tc\x1b[31m\x9b\x00d"

    assert brief(Loud()) == "a b c\\x1b[31m\\x9b\\x00d"
    assert brief("x\u2028y\x85z") == repr("x\u2028y\x85z")  # repr already escapes them


def test_long_values_are_cut_with_an_ellipsis():
    text = brief("x" * 10_000)
    assert len(text) <= 80 and "..." in text
    big = list(range(10**6))
    assert brief(big) == "[0, 1, 2, 3, 4, 5, 6, 7, ...]"  # bounded while built: no million-item repr
    assert len(brief(np.zeros((500, 500)), limit=40)) == 40
    assert brief(2**1000).count("...") == 1 and len(brief(2**1000)) <= 80


def test_a_broken_repr_still_gives_a_line():
    class Broken:
        def __repr__(self) -> str:
            raise RuntimeError("no")

    assert one_clean_line(brief(Broken()))


def test_limit_is_checked():
    with pytest.raises(ValueError, match="^limit: "):
        brief(1, limit=3)
    assert brief("abcdef", limit=4) == "'..."


_VALUES = st.recursive(
    st.one_of(st.none(), st.integers(), st.floats(), st.text(), st.binary(), st.complex_numbers(),
              hnp.arrays(st.sampled_from([np.float64, np.int64, np.dtype("U3")]), hnp.array_shapes(max_dims=3))),
    lambda inner: st.one_of(st.lists(inner), st.tuples(inner, inner), st.dictionaries(st.text(), inner)),
    max_leaves=20)


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(value=_VALUES, limit=st.integers(4, 200))
def test_any_value_gives_one_bounded_clean_line(value, limit):
    text = brief(value, limit)
    assert one_clean_line(text), text
    assert len(text) <= limit


def test_real_floats_refuses_complex_and_copies():
    from chekhov_app.errors import real_floats

    a = np.array([1.0, 2.0])
    b = real_floats(a)
    assert b.dtype == float and np.array_equal(a, b) and b is not a
    assert real_floats([1, 2]).dtype == float
    for bad in ([1.0, 2j], np.array([1 + 0j]), [[1j]]):
        with pytest.raises(TypeError):
            real_floats(bad)
    with pytest.raises(TypeError):  # complex inside an object array: numpy's own float() refuses it
        real_floats(np.array([1.0, 2j], dtype=object))


def test_planning_error_names_its_field_and_side():
    from chekhov_app.errors import PlanningError, Reason

    err = PlanningError("start: no collision-free local tube joins the start to the roadmap", reason="disconnected")
    assert err.reason is Reason.DISCONNECTED and err.field == "start" and err.start_side
    err = PlanningError("goals[1]: no pose named 'x' (have: a)", reason="unknown_pose")
    assert err.field == "goals[1]" and not err.start_side
    assert PlanningError("no field here", reason="bad_input").field == ""
