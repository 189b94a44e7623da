"""dlsq.output.read_back: the record as read back from its JSON file, without writing the text.

The reference is json itself, json.loads(json.dumps(obj, allow_nan=False)): the same value with the
same types (a list is not a tuple, 1 is not 1.0 or True, -0.0 is not 0.0), or the same exception."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq.output import read_back

_floats = st.floats(allow_nan=True, allow_infinity=True) | st.floats(allow_nan=False, allow_infinity=False)
_scalars = (st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.text(max_size=6) | _floats
            | _floats.map(np.float64) | st.integers(-5, 5).map(np.int64) | st.booleans().map(np.bool_))
_keys = st.text(max_size=4) | st.integers(-3, 3) | st.booleans() | st.none() | st.floats(-2, 2)
_values = st.recursive(
    _scalars,
    lambda inner: (st.lists(inner, max_size=6) | st.tuples(inner, inner)
                   | st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=8)   # flat arrays
                   | st.dictionaries(_keys, inner, max_size=4)
                   | st.dictionaries(st.text(max_size=4), inner, max_size=4)),
    max_leaves=30)


def _same(a, b) -> bool:
    """Equal with equal types throughout (floats by their repr: -0.0 differs from 0.0)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float):
        return repr(a) == repr(b)
    return a == b


def _reference(obj):
    try:
        return json.loads(json.dumps(obj, allow_nan=False)), None
    except (TypeError, ValueError) as exc:
        return None, type(exc)


@settings(max_examples=400, deadline=None)
@given(_values)
def test_same_as_the_json_round_trip(obj):
    expected, error = _reference(obj)
    if error is not None:
        with pytest.raises(error):
            read_back(obj)
        return
    got = read_back(obj)
    assert _same(got, expected)


@given(st.dictionaries(st.text(max_size=4), st.lists(st.floats(-1e6, 1e6), max_size=5), min_size=1, max_size=4))
def test_new_containers_never_the_input(obj):
    got = read_back(obj)
    assert got is not obj and all(got[k] is not obj[k] for k in obj)
    for v in got.values():
        v.append(0.0)
    assert all(len(got[k]) == len(obj[k]) + 1 for k in obj)


def test_a_float_array_whose_sum_overflows_is_still_copied_exactly():
    obj = {"a": [1e308, 1e308, -0.0, 5e-324]}
    assert _same(read_back(obj), json.loads(json.dumps(obj)))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, np.float64(math.nan)])
def test_non_finite_numbers_are_refused_as_json_refuses_them(bad):
    for obj in ({"x": [1.0, bad]}, {"x": {"y": bad}}, [bad], {"x": [1, "a", bad]}):
        with pytest.raises(ValueError):
            read_back(obj)


def test_a_cycle_is_refused_as_json_refuses_it():
    obj: dict = {"a": []}
    obj["a"].append(obj)
    with pytest.raises(ValueError):
        read_back(obj)


def test_numpy_floats_become_the_floats_json_writes():
    got = read_back({"lower": np.float64(0.1), "x": [np.float64(-0.0), 2.5]})
    assert _same(got, {"lower": 0.1, "x": [-0.0, 2.5]})
