"""Waivers: loading with file:line:field errors, and apply_waivers' rules (fail -> waived only)."""
from __future__ import annotations

import dataclasses
import datetime as dt
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq.models import InputError
from dlsq.verification.record import Outcome, WorstCase
from dlsq.verification.requirements.waivers import Waiver, apply_waivers, load_waivers

REPO = Path(__file__).resolve().parent.parent
SHIPPED = REPO / "waivers" / "nam-hong-2002-authors-mcircle.yaml"
TODAY = dt.date(2026, 6, 1)

GOOD = """\
requirement: DLS-FRQ-005
scope: free text scope
justification: accepted by the authors
approved_by: somebody
date: 2024-01-01
expires: 2030-01-01
"""


def outcome(rid="DLS-FRQ-005", verdict="fail", value=2.3, margin=-0.3, freq=904.0, per_sample=None):
    wc = WorstCase(value=value, margin=margin, sample={"flow_gain": 2.2376, "natural_frequency_hz": 75.0,
                                                      "damping": 0.5}, frequency_rad_s=freq, source="vertices")
    return Outcome(requirement_id=rid, title="2 dB M-circle", verdict=verdict, check="m_circle_peak",
                   target="complementary", criterion={"op": "<=", "value": 2.0, "unit": "dB"}, worst_case=wc,
                   samples_evaluated=8, samples_failed=1 if verdict == "fail" else 0, scope={"vertices": True},
                   message="m", per_sample=per_sample or {})


def waiver(rid="DLS-FRQ-005", expires=dt.date(2030, 1, 1), scope="text"):
    return Waiver(rid, scope, "why", "who", dt.date(2024, 1, 1), expires)


def write(tmp_path, text, name="w.yaml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# ---------------------------------------------------------------------------------------------
# loading


def test_shipped_waiver_is_the_authors_acceptance():
    (w,) = load_waivers([SHIPPED], requirement_ids=["DLS-FRQ-005"])
    assert w.requirement == "DLS-FRQ-005"
    assert "not an independent approval" in w.approved_by and "Nam & Hong (2002)" in w.approved_by
    assert "no significant impact on gain or phase margin" in w.justification
    assert "Sec. 3.2" in w.source
    assert w.scope["frequency_rad_s"] == (514.8, 1198.0)   # the template frequencies around 904 rad/s
    assert w.date < w.expires


def test_load_good_file_and_list(tmp_path):
    (w,) = load_waivers(write(tmp_path, GOOD))
    assert (w.date, w.expires, w.scope) == (dt.date(2024, 1, 1), dt.date(2030, 1, 1), "free text scope")
    other = GOOD.replace("DLS-FRQ-005", "DLS-FRQ-001")
    lst = "- " + GOOD.replace("\n", "\n  ").rstrip() + "\n- " + other.replace("\n", "\n  ").rstrip() + "\n"
    ws = load_waivers([write(tmp_path, lst, "l.yaml")])
    assert [x.requirement for x in ws] == ["DLS-FRQ-005", "DLS-FRQ-001"]


@pytest.mark.parametrize("text, line, field, words", [
    (GOOD + "approvd_by: typo\n", 7, "approvd_by", "unknown key"),
    (GOOD.replace("approved_by: somebody\n", ""), 1, "<root>", "missing field 'approved_by'"),
    (GOOD.replace("2030-01-01", "next year"), 6, "expires", "invalid date"),
    (GOOD.replace("2030-01-01", "2020-01-01"), 6, "expires", "expires before the approval date"),
    (GOOD.replace("free text scope", "{frequency_rad_s: [900, 100]}"), 2, "scope.frequency_rad_s",
     "invalid frequency band"),
    (GOOD.replace("free text scope", "{samples: all}"), 2, "scope.samples", "unknown key"),
    (GOOD.replace("justification: accepted by the authors", "justification: ''"), 3, "justification",
     "non-empty"),
    ("requirement: [unclosed\n", 2, "<yaml>", "malformed YAML"),   # PyYAML marks the stream end
])
def test_bad_files_name_file_line_field(tmp_path, text, line, field, words):
    p = write(tmp_path, text)
    with pytest.raises(InputError) as exc:
        load_waivers([p])
    issues = exc.value.issues
    hit = [i for i in issues if i.field == field]
    assert hit, str(exc.value)
    assert hit[0].file == str(p) and hit[0].line == line and words in hit[0].message
    assert f"{p}:{line}: {field}:" in str(exc.value)


def test_unknown_requirement_is_an_error_only_against_a_set(tmp_path):
    p = write(tmp_path, GOOD.replace("DLS-FRQ-005", "DLS-NOPE-001"))
    assert load_waivers([p])[0].requirement == "DLS-NOPE-001"
    with pytest.raises(InputError) as exc:
        load_waivers([p], requirement_ids=["DLS-FRQ-005"])
    (i,) = exc.value.issues
    assert (i.line, i.field, i.message, i.value) == (1, "requirement", "unknown requirement ID", "DLS-NOPE-001")


def test_every_problem_of_every_file_is_reported(tmp_path):
    a = write(tmp_path, GOOD + "extra: 1\n", "a.yaml")
    b = write(tmp_path, GOOD.replace("2024-01-01", "yesterday"), "b.yaml")
    with pytest.raises(InputError) as exc:
        load_waivers([a, b])
    assert {i.file for i in exc.value.issues} == {str(a), str(b)}


# ---------------------------------------------------------------------------------------------
# applying


def test_fail_becomes_waived_and_keeps_the_measured_value():
    o = outcome()
    (w,) = apply_waivers([o], [waiver()], TODAY)
    assert w.verdict == "waived" and w.waiver["status"] == "applied"
    assert w.worst_case == o.worst_case and w.samples_failed == o.samples_failed   # still visible
    assert w.waiver["approved_by"] == "who" and w.waiver["expires"] == "2030-01-01"


def test_expired_waiver_no_longer_applies():
    (w,) = apply_waivers([outcome()], [waiver(expires=dt.date(2026, 5, 31))], TODAY)
    assert w.verdict == "fail" and w.waiver["status"] == "expired"
    (w,) = apply_waivers([outcome()], [waiver(expires=TODAY)], TODAY)   # expires < today, not <=
    assert w.verdict == "waived"


def test_waiver_of_a_pass_is_unused_and_an_error_is_never_waived():
    p, e = outcome(rid="A", verdict="pass", margin=0.5, value=1.5), outcome(rid="B", verdict="error")
    rp, re_ = apply_waivers([p, e], [waiver("A"), waiver("B")], TODAY)
    assert rp.verdict == "pass" and rp.waiver["status"] == "unused"
    assert re_.verdict == "error" and re_.waiver["status"] == "unused"


def test_outcome_without_waiver_is_untouched():
    o = outcome(rid="X")
    assert apply_waivers([o], [waiver()], TODAY) == (o,)


def test_shipped_waiver_covers_a_slight_penetration_near_904_only():
    ws = load_waivers([SHIPPED])
    (slight,) = apply_waivers([outcome(value=2.3, margin=-0.3, freq=904.0)], ws, TODAY)
    assert slight.verdict == "waived"
    (far,) = apply_waivers([outcome(value=2.3, margin=-0.3, freq=1314.0)], ws, TODAY)
    assert far.verdict == "fail" and far.waiver["status"] == "out of scope" and "1314" in far.waiver["note"]
    (big,) = apply_waivers([outcome(value=11.4, margin=-9.4, freq=904.0)], ws, TODAY)
    assert big.verdict == "fail" and "max_exceedance" in big.waiver["note"]


def test_structured_scope_checks_every_failing_sample_frequency():
    sel = {"frequency_rad_s": (500.0, 1200.0)}
    ps = {"values": [1.0, 2.5, 2.4], "valid": [True, True, True], "passed": [True, False, False],
          "at_rad_s": [100.0, 904.0, 1500.0]}
    (o,) = apply_waivers([outcome(per_sample=ps)], [waiver(scope=sel)], TODAY)
    assert o.verdict == "fail" and "1500" in o.waiver["note"]      # the 1500 rad/s failure is not covered
    ps["at_rad_s"][2] = 1100.0
    (o,) = apply_waivers([outcome(per_sample=ps)], [waiver(scope=sel)], TODAY)
    assert o.verdict == "waived"


_verdicts = st.sampled_from(["pass", "fail", "waived", "error"])
_dates = st.dates(min_value=dt.date(2020, 1, 1), max_value=dt.date(2032, 1, 1))


@settings(max_examples=150, deadline=None)
@given(verdicts=st.lists(_verdicts, min_size=1, max_size=6),
       ws=st.lists(st.tuples(st.integers(0, 7), _dates, st.booleans()), max_size=6), today=_dates)
def test_property_never_pass_from_non_pass_and_pass_unchanged(verdicts, ws, today):
    outs = [outcome(rid=f"R-{i}", verdict=v) for i, v in enumerate(verdicts)]
    waivers = [Waiver(f"R-{k}", {"max_exceedance": 1.0} if structured else "t", "j", "a", dt.date(2020, 1, 1), exp)
               for k, exp, structured in ws]
    res = apply_waivers(outs, waivers, today)
    assert len(res) == len(outs)
    for before, after in zip(outs, res):
        assert after.requirement_id == before.requirement_id and after.worst_case == before.worst_case
        if before.verdict != "fail":
            assert after.verdict == before.verdict          # a pass stays pass; nothing becomes pass
        else:
            assert after.verdict in ("fail", "waived")
        if after.verdict == "waived" and before.verdict == "fail":
            assert after.waiver["status"] == "applied" and dt.date.fromisoformat(after.waiver["expires"]) >= today
        assert dataclasses.replace(after, verdict=before.verdict, waiver=before.waiver) == before
