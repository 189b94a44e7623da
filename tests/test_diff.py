"""``dlsq diff`` and ``dlsq qualify --baseline`` (issue 13).

The end-to-end case is the issue's own: the shipped gain-margin requirement (DLS-FRQ-003, which
passes on the default rig with a worst case of about 6.6 dB) gets its limit raised to 8 dB and its
text reworded; the diff must exit 1 and show ``pass -> fail`` and the changed content."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from dlsq.cli import main
from dlsq.verification.record.diff import compare, format_text

ROOT = Path(__file__).resolve().parent.parent
GM = (ROOT / "requirements" / "DLS-FRQ-003.yaml").read_text(encoding="utf-8")


def _qualify(folder: Path, out: Path, *extra) -> int:
    return main(["qualify", "--requirements", str(folder), "--out", str(out), "--samples", "4", *extra])


@pytest.fixture
def gain_margin_runs(tmp_path, stub_slow, capsys):
    """(base output, identical rerun, run after raising the limit and rewording the text)."""
    folder = tmp_path / "reqs"
    folder.mkdir()
    # alone in its folder, without its parent link (the parent is a decomposition of 14 children)
    doc = GM.replace("derived_from: [DLS-SYS-001]\n", "")
    (folder / "DLS-FRQ-003.yaml").write_text(doc, encoding="utf-8")
    assert _qualify(folder, tmp_path / "base") == 0
    assert _qualify(folder, tmp_path / "same") == 0
    raised = doc.replace("value: 5, unit: dB", "value: 8, unit: dB").replace(
        "gain margin of at least 5 dB", "gain margin of no less than 8 dB")
    assert raised != doc
    (folder / "DLS-FRQ-003.yaml").write_text(raised, encoding="utf-8")
    assert _qualify(folder, tmp_path / "new") == 1
    capsys.readouterr()
    return tmp_path / "base", tmp_path / "same", tmp_path / "new"


@pytest.mark.slow
def test_raised_limit_and_reworded_text_is_a_regression(gain_margin_runs, capsys):
    base, _, new = gain_margin_runs
    assert main(["diff", str(base), str(new / "results.json")]) == 1
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "DLS-FRQ-003" in ln and "->" in ln)
    assert "pass -> fail" in line and "content changed" in line
    assert "text reworded" in line and "criterion >= 5 dB -> >= 8 dB" in line
    assert "margin" in line                                         # 1.6 dB -> -1.4 dB
    assert "configuration_id: " in out and "(unchanged)" not in out
    assert "WORSE" in out and "DLS-FRQ-003: verdict pass -> fail" in out


@pytest.mark.slow
def test_identical_runs_diff_clean(gain_margin_runs, capsys):
    base, same, _ = gain_margin_runs
    a = json.loads((base / "results.json").read_text())
    b = json.loads((same / "results.json").read_text())
    assert a["configuration_id"] == b["configuration_id"]
    assert main(["diff", str(base), str(same)]) == 0
    out = capsys.readouterr().out
    assert "0 changed of 1" in out and "nothing got worse" in out and "(unchanged)" in out


@pytest.mark.slow
def test_json_output(gain_margin_runs, capsys):
    base, _, new = gain_margin_runs
    assert main(["diff", "--json", str(base), str(new)]) == 1
    d = json.loads(capsys.readouterr().out)
    (r,) = d["requirements"]
    assert r["verdict_change"] == "pass -> fail" and r["worse"] and r["content_changed"]
    assert r["fingerprint"]["old"] != r["fingerprint"]["new"]
    assert r["margin"]["new"] == pytest.approx(r["margin"]["old"] - 3.0)   # same worst value, limit +3 dB
    assert d["configuration_id_changed"] and d["exit_code"] == 1


@pytest.mark.slow
def test_qualify_baseline_records_and_reports_the_change(gain_margin_runs, tmp_path, capsys):
    base, _, new = gain_margin_runs
    folder = tmp_path / "reqs"
    assert _qualify(folder, tmp_path / "with-baseline", "--baseline", str(base)) == 1
    out = capsys.readouterr().out
    assert "Since baseline" in out and "DLS-FRQ-003: verdict pass -> fail" in out
    doc = json.loads((tmp_path / "with-baseline" / "results.json").read_text())
    assert doc["baseline"]["regressions"] == ["DLS-FRQ-003: verdict pass -> fail"]
    assert doc["baseline"]["old"]["configuration_id"] == json.loads((base / "results.json").read_text())[
        "configuration_id"]
    html = (tmp_path / "with-baseline" / "report.html").read_text()
    sec = html[html.index('<section id="baseline">'):]
    sec = sec[:sec.index("</section>")]
    assert "Changes since baseline" in sec and 'href="#req-DLS-FRQ-003"' in sec
    assert "verdict pass -&gt; fail" in sec and "content changed (fingerprint)" in sec and "text reworded" in sec
    assert 'href="#baseline"' in html                                      # in the contents


def test_bad_input_exit_2_before_any_work(tmp_path, capsys, stub_slow):
    bad = tmp_path / "bad.json"
    bad.write_text('{"requirements": [\n  {"id": "X", "verdict": "pass"},\n  oops\n]}\n')
    assert main(["diff", str(bad), str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:3: <json>: not valid JSON" in err and "no results.json here" in err and "Traceback" not in err
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"requirements": [{"id": "X", "verdict": "maybe"}]}))
    assert main(["diff", str(wrong), str(wrong)]) == 2
    assert "requirements.0.verdict: unknown verdict (got 'maybe')" in capsys.readouterr().err
    out = tmp_path / "out"
    assert main(["qualify", "--out", str(out), "--baseline", str(tmp_path / "nope.json")]) == 2
    assert "--baseline" in capsys.readouterr().err and not out.exists()
    assert main(["diff", "--margin-tolerance", "-1", str(wrong), str(wrong)]) == 2


def _doc(**verdicts):
    reqs = [{"id": rid, "title": rid, "verdict": v, "criterion": {"op": ">=", "value": 5.0, "unit": "dB"},
             "worst_case": {"value": 6.0 if v == "pass" else 4.0, "margin": 1.0 if v == "pass" else -1.0},
             "fingerprint": "f" * 64, "text": "t"} for rid, v in verdicts.items()]
    return {"configuration_id": "c" * 64, "overall": "qualified", "requirements": reqs,
            "rig": {"name": "r", "parameters": [{"name": "a.b", "given": 1, "unit": "1", "source": "s"}]}}


def test_compare_rules():
    old = _doc(A="pass", B="fail", C="pass")
    assert compare(old, copy.deepcopy(old))["exit_code"] == 0
    better = _doc(A="pass", B="pass", C="pass")
    assert compare(old, better)["exit_code"] == 0                      # fail -> pass is not worse
    gone = _doc(A="pass", B="fail")
    d = compare(old, gone)
    assert d["exit_code"] == 1 and d["regressions"] == ["C: removed (was pass)"]
    added_pass, added_fail = _doc(A="pass", B="fail", C="pass", D="pass"), _doc(A="pass", B="fail", C="pass", D="fail")
    assert compare(old, added_pass)["exit_code"] == 0
    assert compare(old, added_fail)["regressions"] == ["D: new requirement, verdict fail"]
    waived = _doc(A="waived", B="fail", C="pass")
    assert compare(old, waived)["regressions"] == ["A: verdict pass -> waived"]
    shrunk = copy.deepcopy(old)
    shrunk["requirements"][0]["worst_case"] = {"value": 5.5, "margin": 0.5}
    assert compare(old, shrunk)["exit_code"] == 0                      # no tolerance given: not a regression
    assert compare(old, shrunk, margin_tolerance=0.6)["exit_code"] == 0
    d = compare(old, shrunk, margin_tolerance=0.4)
    assert d["exit_code"] == 1 and "A: margin shrank by 0.5 dB" in d["regressions"][0]
    moved = copy.deepcopy(old)
    moved["rig"]["parameters"][0].update(given=2, source="command line `--set`")
    d = compare(old, moved)
    assert d["rig_parameters"][0]["old"] == 1 and d["rig_parameters"][0]["new"] == 2 and d["exit_code"] == 0
    assert "a.b: 1 -> 2" in format_text(d)


def test_report_words_for_added_removed_and_changed():
    from dlsq.reports.changes import change_text

    d = compare(_doc(A="pass", B="fail"), _doc(A="fail", C="pass"))
    how = {r["id"]: change_text(r) for r in d["requirements"]}
    assert how["A"].startswith("verdict pass -> fail; worst value 6 → 4 dB; margin 1 → -1 dB")
    assert how["B"] == "removed (was fail)" and how["C"] == "added (verdict pass)"
