"""dlsq.output.json_text: the results.json writer (same JSON as json.dumps, flat arrays on one line)."""
from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq.output import _DIGEST_AWAITED, json_text, json_text_awaiting
from dlsq.verification.record.seal import record_digest, reseal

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


_records = st.dictionaries(st.text(max_size=6).filter(lambda k: k != "outputs"), _json, max_size=6).map(
    lambda d: {**d, "outputs": {"junit.xml": "ab" * 32}})
_digest = st.text(alphabet="0123456789abcdef", min_size=64, max_size=64)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(_records, _digest)
def test_text_encoded_beside_the_report_is_the_finished_records_text(record, sha):
    """The forked encoding with the report's digest put in afterwards equals encoding the finished,
    sealed record (the stand-in of 64 zeros may even occur elsewhere: then the record is encoded
    again), and its record_digest is the canonical digest of the text as read back."""
    finished = {**record, "outputs": {"junit.xml": "ab" * 32, "report.html": sha}}
    pending = json_text_awaiting(record, "report.html")
    got = pending.finish(sha)
    assert got == json_text(reseal(finished))
    assert record["outputs"] == {"junit.xml": "ab" * 32, "report.html": sha}
    back = json.loads(got)
    assert back["record_digest"] == pending.digest == record_digest(back)
    assert pending.digest == record_digest(json.loads(json.dumps(finished)))


def test_awaited_text_falls_back_without_fork_and_when_the_stand_in_is_not_unique(monkeypatch):
    rec = {"a": [1.5, None], "outputs": {"junit.xml": "1" * 64}, "b": "0" * 64}    # a second stand-in
    want = json_text(reseal({**rec, "outputs": {"junit.xml": "1" * 64, "report.html": "f" * 64}}))
    assert json_text_awaiting(dict(rec), "report.html").finish("f" * 64) == want
    rec = {"configuration_id": "c", "outputs": {}, "b": [_DIGEST_AWAITED]}    # the digest's stand-in twice
    want = json_text(reseal({**rec, "outputs": {"report.html": "d" * 64}}))
    assert json_text_awaiting(dict(rec), "report.html").finish("d" * 64) == want
    assert list(json.loads(want))[:2] == ["configuration_id", "record_digest"]
    monkeypatch.delattr("os.fork")
    plain = {"a": [1.5], "outputs": {}}
    assert json_text_awaiting(plain, "report.html").finish("e" * 64) == json_text(
        reseal({"a": [1.5], "outputs": {"report.html": "e" * 64}}))


def test_cancelled_awaited_text_leaves_no_child():
    import os

    big = {"x": [float(i) for i in range(300_000)], "outputs": {}}    # more than a pipe holds
    pending = json_text_awaiting(big, "report.html")
    pid = pending._job.pid
    pending.cancel()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)                                     # reaped: no such child
