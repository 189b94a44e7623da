"""The record digest's canonical form (verification.record.seal) and the cross-check's rules
(verification.record.crosscheck), without a run: Hypothesis records and hand-made entries."""
from __future__ import annotations

import copy
import hashlib
import json
import random

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from dlsq.models.errors import InputError
from dlsq.output import json_text
from dlsq.verification.record.crosscheck import inconsistencies
from dlsq.verification.record.seal import (DIGEST_KEY, UNSEALED, VERIFIED, canonical_text, check_digest,
                                           record_digest, reseal)

_scalars = st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.text(max_size=8) \
    | st.floats(allow_nan=False, allow_infinity=False)
_json = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=5)
                     | st.dictionaries(st.text(max_size=6), inner, max_size=5), max_leaves=40)
_records = st.dictionaries(st.text(max_size=8).filter(lambda k: k != DIGEST_KEY), _json, min_size=1, max_size=6)


def _shuffled(o, rng):
    if isinstance(o, dict):
        items = list(o.items())
        rng.shuffle(items)
        return {k: _shuffled(v, rng) for k, v in items}
    if isinstance(o, list):
        return [_shuffled(v, rng) for v in o]
    return o


def _leaves(o, path=()):
    if isinstance(o, dict):
        for k, v in o.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(o, list):
        for i, v in enumerate(o):
            yield from _leaves(v, (*path, i))
    else:
        yield path, o


def _changed(v):
    """A value of the same JSON kind that is not equal (as JSON) to ``v``."""
    if v is None:
        return 0
    if isinstance(v, bool):
        return not v
    if isinstance(v, int):
        return v + 1
    if isinstance(v, float):
        return v + 1.0 if abs(v) < 1e15 else v / 2
    return v + "x"


@pytest.mark.slow
@given(_records, st.randoms(use_true_random=False))
def test_key_order_and_layout_do_not_change_the_digest(record, rng):
    d = record_digest(record)
    assert record_digest(_shuffled(record, rng)) == d
    assert record_digest(json.loads(json_text(record))) == d                 # results.json's layout
    assert record_digest(json.loads(json.dumps(record, indent=3))) == d
    assert record_digest({**record, DIGEST_KEY: "f" * 64}) == d             # the digest is not its own input
    # the documented recipe
    text = json.dumps(record, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    assert hashlib.sha256(text.encode("ascii")).hexdigest() == d and canonical_text(record) == text


@pytest.mark.slow
@settings(max_examples=100)
@given(_records, st.data())
def test_any_single_value_change_changes_the_digest(record, data):
    leaves = list(_leaves(record))
    assume(leaves)
    path, value = data.draw(st.sampled_from(leaves))
    edited = copy.deepcopy(record)
    target = edited
    for p in path[:-1]:
        target = target[p]
    target[path[-1]] = _changed(value)
    assert json.dumps(edited, sort_keys=True) != json.dumps(record, sort_keys=True)
    assert record_digest(edited) != record_digest(record)


@pytest.mark.slow
@given(_records, st.text(max_size=8))
def test_a_key_added_or_removed_changes_the_digest(record, key):
    if key in record or key == DIGEST_KEY:
        return
    assert record_digest({**record, key: None}) != record_digest(record)
    first = next(iter(record))
    assert record_digest({k: v for k, v in record.items() if k != first}) != record_digest(record)


def test_check_digest_states():
    rec = reseal({"configuration_id": "c", "x": [1.5, "é"]})
    assert list(rec)[:2] == ["configuration_id", DIGEST_KEY]
    assert check_digest(rec, "f.json") == VERIFIED
    assert check_digest({"x": 1}, "f.json") == UNSEALED
    with pytest.raises(InputError, match="does not match its content"):
        check_digest({**rec, "x": [1.5, "e"]}, "f.json")
    with pytest.raises(InputError, match="not a SHA-256 digest"):
        check_digest({**rec, DIGEST_KEY: "ABC"}, "f.json")


# ---------------------------------------------------------------------------------------------
# cross-check rules on hand-made entries

def _entry(**kw):
    """A checked requirement: >= 5 dB, worst 5.5 (margin 0.5), certified [5.4, 5.5], pass."""
    e = {"id": "R-1", "verdict": "pass", "check": "gain_margin", "criterion": {"op": ">=", "value": 5.0, "unit": "dB"},
         "worst_case": {"value": 5.5, "margin": 0.5}, "samples_failed": 0, "samples_evaluated": 10,
         "statistics": {"samples": 9, "failed": 0, "min": 5.5, "max": 9.0},
         "certificate": {"lower": 5.4, "upper": 5.5, "verdict": "pass", "reason": "the proved worst side ..."},
         "certified": True, "waiver": None, "error": None, "informative": False, "scope": {}}
    for k, v in kw.items():
        if isinstance(v, dict) and isinstance(e.get(k), dict):
            e[k] = {**e[k], **v}
        else:
            e[k] = v
    return e


def _found(*entries, **top):
    return [w for _, _, w in inconsistencies({"requirements": list(entries), **top})]


def test_genuine_entries_are_consistent():
    assert _found(_entry()) == []
    # a certified straddle fails though every sample passes
    assert _found(_entry(verdict="fail", certificate={"lower": 4.98, "verdict": "fail"})) == []
    # informative: no limit, passes while every sample's metric is defined
    info = _entry(criterion={"op": None, "value": None, "unit": "s"}, informative=True,
                  worst_case={"value": 9.0, "margin": None}, certificate={"lower": 8.9, "upper": 9.0})
    assert _found(info) == []
    assert _found(_entry(verdict="error", error="ValueError: boom", worst_case=None)) == []
    # an invalid worst sample (a value, no margin) fails
    assert _found(_entry(verdict="fail", worst_case={"value": 7.0, "margin": None}, samples_failed=1,
                         certified=False)) == []
    # an infinite worst value (e.g. no phase crossover) is recorded as null and may pass
    assert _found(_entry(worst_case={"value": None, "margin": None}, certified=False)) == []


def test_verdict_against_worst_value_and_certificate():
    assert "verdict pass, but 1 sample(s) fail and the worst value 4.5 violates >= 5 dB" in _found(
        _entry(worst_case={"value": 4.5, "margin": -0.5}, samples_failed=1, certified=False))
    # margin not the worst value's
    assert any("is not the margin" in w for w in _found(_entry(worst_case={"margin": 0.7})))
    # the worst value beyond the proved interval (supremum side for <=, infimum for >=)
    assert any("below the certificate's proved lower bound" in w
               for w in _found(_entry(worst_case={"value": 5.3, "margin": 0.3}, statistics={"min": 5.3})))
    # a pass whose certificate proves the worst side violates
    found = _found(_entry(certificate={"lower": 4.8, "upper": 4.9, "verdict": "fail"},
                          worst_case={"value": 4.9, "margin": -0.1 + 0.0}, statistics={"min": 4.9}))
    assert any("its certificate proves the worst side 4.8 violates >= 5 dB" in w for w in found)
    # a certificate's verdict its own bounds contradict
    assert any("its certificate says 'pass'" in w for w in _found(_entry(
        verdict="fail", certificate={"lower": 4.95}, worst_case={"value": 5.0, "margin": 0.0},
        statistics={"min": 5.0})))
    # within the 1e-9 rounding allowance of the proof: consistent
    assert _found(_entry(worst_case={"value": 5.4 - 1e-10, "margin": (5.4 - 1e-10) - 5.0},
                         statistics={"min": 5.4 - 1e-10})) == []
    # a fail with nothing failing
    assert any(w.startswith("verdict fail, but no sample fails") for w in _found(_entry(verdict="fail")))
    # the worst value better than a sampled one
    assert any("above the smallest sampled value" in w for w in _found(_entry(statistics={"min": 5.2})))
    # an inconsistent (refused) certificate makes an error
    assert any("refused as inconsistent" in w for w in _found(_entry(
        certified=False, certificate={"reason": "inconsistent certificate refused: a sampled value ..."})))
    # informative flag and criterion disagree
    assert any("marked informative" in w for w in _found(_entry(informative=True)))


def test_waivers_and_decompositions():
    waived = _entry(verdict="waived", worst_case={"value": 4.5, "margin": -0.5}, samples_failed=1, certified=False,
                    waiver={"status": "applied"})
    assert _found(waived) == []
    assert "verdict waived without an applied waiver" in _found({**waived, "waiver": {"status": "expired"}})
    assert any(w.startswith("verdict waived, but no sample fails") for w in _found(
        _entry(verdict="waived", waiver={"status": "applied"})))
    parent = {"id": "P", "verdict": "waived", "check": "decomposition", "scope": {"children": ["R-1"]},
              "waiver": None}
    assert _found(parent, waived) == []                     # a waived child makes a waived parent
    assert "verdict waived, but the worst verdict of its children (R-1) is pass" in _found(parent, _entry())
    parent_waived = {**parent, "waiver": {"status": "applied"}}
    assert _found(parent_waived, waived) == []             # waived itself
    assert any("only a fail is waived" in w for w in _found(parent_waived, _entry()))
    parent.update(verdict="fail")
    assert _found(parent, _entry(verdict="fail", worst_case={"value": 4.5, "margin": -0.5}, samples_failed=1,
                                 certified=False)) == []
    assert "verdict pass, but the worst verdict of its children (R-1) is fail" in _found(
        {**parent, "verdict": "pass"}, _entry(verdict="fail", worst_case={"value": 4.5, "margin": -0.5},
                                              samples_failed=1, certified=False))
    assert any("not in the record" in w for w in _found({**parent, "scope": {"children": ["R-9"]}}))
    assert any("is error" in w for w in _found({**parent, "scope": {"children": []}}))


def test_top_level_follows_from_the_verdicts():
    found = _found(_entry(), overall="not qualified", exit_code=1, counts={"pass": 0, "fail": 1})
    assert any("the verdicts make it 'qualified'" in w for w in found)
    assert any(w.startswith("counts ") for w in found)
    assert _found(_entry(), overall="qualified", exit_code=0,
                  counts={"pass": 1, "waived": 0, "fail": 0, "error": 0}) == []


def test_entries_of_any_shape_give_findings_not_tracebacks():
    rng = random.Random(5)
    base = _entry()
    for key in list(base):
        for junk in (None, "x", 3, [1], {"a": 1}, True, float("nan")):
            e = copy.deepcopy(base)
            e[key] = junk
            inconsistencies({"requirements": [e], "counts": rng.choice([None, {}, "x"])})
