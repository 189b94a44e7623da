"""dlsq.output.json_text: the results.json writer (same JSON as json.dumps, flat arrays on one line)."""
from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dlsq.output import json_text

_scalars = st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.text(max_size=8) \
    | st.floats(allow_nan=False, allow_infinity=False)
_json = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=5) | st.tuples(inner, inner)
                     | st.dictionaries(st.text(max_size=6), inner, max_size=5), max_leaves=40)


@given(_json)
def test_same_value_as_json_dumps(obj):
    """The reference is json itself: parsing our text gives what parsing json.dumps' text gives."""
    text = json_text(obj)
    assert json.loads(text) == json.loads(json.dumps(obj, indent=2))
    if isinstance(obj, dict):                       # key order kept
        assert list(json.loads(text)) == list(json.loads(json.dumps(obj)))


def test_layout_objects_indented_flat_arrays_on_one_line():
    text = json_text({"a": [1, 2.5, None], "b": {"c": [[1, 2], [3, 4]], "d": {}}, "e": []})
    assert text == ('{\n  "a": [1, 2.5, null],\n  "b": {\n    "c": [\n      [1, 2],\n      [3, 4]\n    ],\n'
                    '    "d": {}\n  },\n  "e": []\n}')


def test_non_string_keys_converted_as_json_does():
    obj = {1: "x", None: [1], False: {2.5: "y"}}
    assert json.loads(json_text(obj)) == json.loads(json.dumps(obj))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_numbers_are_refused(bad):
    with pytest.raises(ValueError):
        json_text({"x": [1.0, bad]})
    with pytest.raises(ValueError):
        json_text({"x": {"y": bad}})
