"""Records that cannot be forged unnoticed, and re-derived on demand (issue 32), end to end.

One qualification (the shipped set on the default rig with the authors' M-circle waiver, 4 random
samples: pass, fail, waived, informative, certified, decomposition) is sealed by ``dlsq qualify``;
``dlsq report``, ``dlsq export`` and ``dlsq diff`` must accept it and ``dlsq verify`` re-derive it,
while an edited record (any field), a re-sealed forgery and a record whose input changed are refused.
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from dlsq.cli import main
from dlsq.verification.record.crosscheck import inconsistencies

from sealing import edit_record, read_record, requirement

ROOT = Path(__file__).resolve().parent.parent
WAIVER = ROOT / "waivers" / "nam-hong-2002-authors-mcircle.yaml"


@pytest.fixture(scope="module")
def sealed(tmp_path_factory):
    """(the output folder of one sealed run, the folder of its requirement copies)."""
    base = tmp_path_factory.mktemp("sealed")
    reqs = base / "reqs"
    shutil.copytree(ROOT / "requirements", reqs)
    waiver = base / WAIVER.name
    shutil.copy(WAIVER, waiver)
    out = base / "out"
    assert main(["qualify", "--requirements", str(reqs), "--waivers", str(waiver), "--samples", "4",
                 "--out", str(out), "--quiet"]) == 1
    return out, reqs


def _three(record: Path, tmp_path: Path, *extra) -> dict:
    """Exit codes of report (to a fresh folder), export and diff (record against itself)."""
    report_out, reqif = tmp_path / "report-out", tmp_path / "x.reqif"
    codes = {"report": main(["report", str(record), "--out", str(report_out), *extra]),
             "export": main(["export", str(record), "--reqif", str(reqif), *extra]),
             "diff": main(["diff", str(record), str(record), *extra])}
    codes["wrote"] = sorted(p.name for p in (report_out.iterdir() if report_out.exists() else ())) + (
        ["x.reqif"] if reqif.exists() else [])
    return codes


@pytest.mark.slow
def test_qualify_seals_the_record_with_the_documented_canonical_digest(sealed):
    out, _ = sealed
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert list(doc)[:2] == ["configuration_id", "record_digest"]
    # the README's recipe, verbatim
    body = {k: v for k, v in doc.items() if k != "record_digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    assert hashlib.sha256(text.encode("ascii")).hexdigest() == doc["record_digest"]
    assert doc["outputs"]["report.html"] == hashlib.sha256((out / "report.html").read_bytes()).hexdigest()
    verdicts = {r["id"]: r["verdict"] for r in doc["requirements"]}
    assert verdicts["DLS-FRQ-005"] == "waived" and verdicts["DLS-FRQ-006"] == "fail"
    assert verdicts["DLS-FRQ-003"] == "pass" and verdicts["DLS-SYS-001"] == "fail"
    assert inconsistencies(doc) == []


@pytest.mark.slow
def test_genuine_record_passes_report_export_diff(sealed, tmp_path, capsys):
    out, _ = sealed
    codes = _three(out / "results.json", tmp_path)
    assert codes == {"report": 0, "export": 0, "diff": 0, "wrote": ["report.html", "x.reqif"]}
    html = (tmp_path / "report-out" / "report.html").read_text(encoding="utf-8")
    digest = read_record(out)["record_digest"]
    assert f"record digest {digest} verified" in html and "UNVERIFIED RECORD" not in html
    assert "UNVERIFIED RECORD" not in (tmp_path / "x.reqif").read_text(encoding="utf-8")
    assert "nothing got worse" in capsys.readouterr().out


@pytest.mark.slow
def test_genuine_record_re_derives(sealed, capsys):
    out, _ = sealed
    assert main(["verify", str(out), "--quiet"]) == 0
    stdout = capsys.readouterr().out
    n = len(read_record(out)["requirements"])       # the shipped set's 16, or more a user added (README)
    assert f"RE-DERIVED: every verdict and value of {n} requirement(s)" in stdout and "exact comparison" in stdout
    assert f"configuration ID {read_record(out)['configuration_id']} re-derived" in stdout
    assert not (out / "verify").exists() and sorted(p.name for p in out.iterdir()) == [
        "junit.xml", "report.html", "results.json"]                     # nothing written beside the record


def _verdict(doc):
    requirement(doc, "DLS-FRQ-006")["verdict"] = "pass"


def _worst_value(doc):
    requirement(doc, "DLS-FRQ-005")["worst_case"]["value"] = 1.5


def _certificate(doc):
    requirement(doc, "DLS-TIM-001")["certificate"]["verdict"] = "pass"


def _rig_title(doc):
    doc["rig"]["title"] += " "


def _evidence_float(doc):
    def first_float_list(o):
        if isinstance(o, dict):
            for v in o.values():
                if (found := first_float_list(v)) is not None:
                    return found
        if isinstance(o, list):
            if o and all(type(x) is float for x in o):
                return o
            for v in o:
                if (found := first_float_list(v)) is not None:
                    return found
        return None

    series = first_float_list(doc["evidence"])
    series[0] = float.fromhex(series[0].hex()[:-1] + ("1" if series[0].hex()[-1] != "1" else "2"))  # one ulp-ish


def _overall(doc):
    doc["overall"] = "qualified"


@pytest.mark.parametrize("edit", [_verdict, _worst_value, _certificate, _rig_title, _evidence_float, _overall],
                         ids=lambda f: f.__name__.strip("_"))
@pytest.mark.slow
def test_any_edit_after_writing_is_refused(sealed, tmp_path, capsys, edit):
    out, _ = sealed
    forged = edit_record(out, tmp_path / "forged", edit)
    assert read_record(forged) != read_record(out)
    capsys.readouterr()
    codes = _three(forged, tmp_path)
    assert codes == {"report": 2, "export": 2, "diff": 2, "wrote": []}        # nothing written, no half a report
    err = capsys.readouterr().err
    assert err.count("the record's digest does not match its content") == 4   # diff names both sides
    assert f"{forged}: record_digest:" in err and "Traceback" not in err


@pytest.mark.slow
def test_verify_catches_an_edited_record_and_shows_what_was_changed(sealed, tmp_path, capsys):
    """The auditor's case: the record was edited after writing (no re-sealing).  verify says so
    first, re-derives, and lists what differs: exit 1, never a pass."""
    out, _ = sealed
    forged = edit_record(out, tmp_path / "forged", _thorough_forgery)
    capsys.readouterr()
    assert main(["verify", str(forged), "--quiet"]) == 1
    cap = capsys.readouterr()
    assert "TAMPERED: the record's digest does not match its content" in cap.err
    lines = [ln.split() for ln in cap.out.splitlines()]
    assert ["DLS-FRQ-006", "verdict:", "recorded", "'pass',", "re-derived", "'fail'"] in lines
    assert "[TAMPERED: the record's digest does not match its content]:" in cap.out
    harmless = edit_record(out, tmp_path / "harmless", _rig_title)     # a change no re-run can show
    assert main(["verify", str(harmless), "--quiet"]) == 1
    assert "TAMPERED" in capsys.readouterr().out


def test_key_given_twice_is_refused(sealed, tmp_path, capsys):
    out, _ = sealed
    text = (out / "results.json").read_text(encoding="utf-8")
    twice = text.replace('"overall": "not qualified",', '"overall": "qualified",\n  "overall": "not qualified",', 1)
    assert twice != text
    (tmp_path / "results.json").write_text(twice, encoding="utf-8")     # json.loads keeps the last one
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "overall: a key given twice in one object" in capsys.readouterr().err and not (tmp_path / "o").exists()
    nan = text.replace('"samples_failed": 0,', '"samples_failed": NaN,', 1)
    assert nan != text
    (tmp_path / "results.json").write_text(nan, encoding="utf-8")
    assert main(["diff", str(tmp_path), str(out)]) == 2
    err = capsys.readouterr().err
    assert "<json>: a non-finite number (not JSON, never written by dlsq) (got 'NaN')" in err and "Traceback" not in err


def _forged_pass(doc):
    """A forger's record: DLS-FRQ-006 (tracking envelope, 0.54 dB beyond its 0 dB limit, certified)
    made a pass, the overall verdict and counts made to match."""
    _verdict(doc)
    doc["counts"]["pass"] += 1
    doc["counts"]["fail"] -= 1


def _thorough_forgery(doc):
    """... and its worst value, margin, failing counts and statistics too: only the certificate,
    which proves every value of its interval violates the limit, is left as it was."""
    _forged_pass(doc)
    r = requirement(doc, "DLS-FRQ-006")
    r["worst_case"].update(value=-0.25, margin=0.25)
    r["samples_failed"] = 0
    r["statistics"].update(failed=0, max=-0.25)


@pytest.mark.parametrize("forge, says", [
    (_forged_pass, "verdict pass, but"),
    (_thorough_forgery, "its certificate proves the worst side 0.594338 violates <= 0 dB"),
], ids=["verdict", "thorough"])
@pytest.mark.slow
def test_resealed_forgery_is_refused_and_verify_names_what_differs(sealed, tmp_path, capsys, forge, says):
    out, _ = sealed
    forged = edit_record(out, tmp_path / "forged", forge, reseal_it=True)
    capsys.readouterr()
    codes = _three(forged, tmp_path)
    assert codes == {"report": 2, "export": 2, "diff": 2, "wrote": []}
    err = capsys.readouterr().err
    assert "digest does not match" not in err                               # the digest was recomputed
    assert "DLS-FRQ-006: inconsistent record:" in err and says in err and "Traceback" not in err
    assert main(["verify", str(forged), "--quiet"]) == 1
    stdout = capsys.readouterr().out
    assert "DIFFERS" in stdout
    lines = [ln.split() for ln in stdout.splitlines()]
    assert ["DLS-FRQ-006", "verdict:", "recorded", "'pass',", "re-derived", "'fail'"] in lines
    if forge is _thorough_forgery:
        value = next(ln for ln in lines if ln[:2] == ["DLS-FRQ-006", "worst_case.value:"])
        assert value[2:4] == ["recorded", "-0.25,"] and float(value[5]) == pytest.approx(0.5443, abs=1e-4)


@pytest.mark.slow
def test_record_without_digest_needs_unverified_and_is_marked(sealed, tmp_path, capsys):
    out, _ = sealed

    def drop_digest(doc):
        del doc["record_digest"]

    old = edit_record(out, tmp_path / "old", drop_digest)
    codes = _three(old, tmp_path)
    assert codes == {"report": 2, "export": 2, "diff": 2, "wrote": []}
    err = capsys.readouterr().err
    assert "record_digest: the record has no digest" in err and "--unverified" in err
    codes = _three(old, tmp_path, "--unverified")
    assert codes == {"report": 0, "export": 0, "diff": 0, "wrote": ["report.html", "x.reqif"]}
    captured = capsys.readouterr()
    assert captured.err.count("no record digest; its content cannot be verified") == 4
    html = (tmp_path / "report-out" / "report.html").read_text(encoding="utf-8")
    assert "<title>UNVERIFIED RECORD: " in html and 'class="unverified-record"' in html
    assert html.index('class="unverified-record"') < html.index("<header>")
    assert "UNVERIFIED RECORD (results.json without a record digest" in (tmp_path / "x.reqif").read_text()
    assert "UNVERIFIED RECORD:" in captured.out                              # the diff's text
    # an unverified record is still cross-checked
    old_forged = edit_record(old, tmp_path / "old-forged", _forged_pass)
    assert main(["report", str(old_forged), "--out", str(tmp_path / "o2"), "--unverified"]) == 2
    assert "DLS-FRQ-006: inconsistent record" in capsys.readouterr().err


def test_changed_input_makes_verify_refuse_naming_the_file(sealed, capsys):
    out, reqs = sealed
    changed = reqs / "DLS-FRQ-003.yaml"
    before = changed.read_bytes()
    try:
        changed.write_bytes(before.replace(b"value: 5, unit: dB", b"value: 6, unit: dB"))
        assert changed.read_bytes() != before
        assert main(["verify", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"{changed}: <file>: changed since the record was written" in err
        assert hashlib.sha256(before).hexdigest() in err and "Traceback" not in err
    finally:
        changed.write_bytes(before)
    waiver = reqs.parent / WAIVER.name
    moved = waiver.with_suffix(".moved")
    waiver.rename(moved)
    try:
        assert main(["verify", str(out), "--quiet"]) == 2
        assert f"{waiver}: <file>: recorded input not found" in capsys.readouterr().err
    finally:
        moved.rename(waiver)


def test_verify_bad_input(tmp_path, capsys):
    assert main(["verify", str(tmp_path / "nothing")]) == 2
    assert "no results.json here" in capsys.readouterr().err
    assert main(["verify", str(tmp_path), "--rtol", "-1"]) == 2
    assert main(["--help"]) == 0
    assert "verify" in capsys.readouterr().out


@pytest.mark.slow
def test_verify_refuses_a_record_it_cannot_re_derive(sealed, tmp_path, capsys):
    out, _ = sealed

    def other_command(doc):
        doc["configuration"]["command_line"] = ["pytest", "--dlsq"]

    rec = edit_record(out, tmp_path / "plugin", other_command, reseal_it=True)
    assert main(["verify", str(rec), "--quiet"]) == 2
    assert "configuration.command_line: not a dlsq qualify command line" in capsys.readouterr().err

    def unknown_option(doc):
        doc["configuration"]["command_line"] = ["dlsq", "qualify", "--frobnicate"]

    rec = edit_record(out, tmp_path / "newer", unknown_option, reseal_it=True)
    assert main(["verify", str(rec), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "the recorded command line does not parse (dlsq: error: unrecognized arguments: --frobnicate)" in err
    assert "Traceback" not in err


@pytest.mark.slow
def test_measured_data_record_is_consistent_and_re_derives(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)            # the record's paths are relative to the folder it ran in
    out = tmp_path / "measured"
    assert main(["qualify", "--requirements", "examples/measured/requirements", "--out", str(out), "--quiet"]) == 0
    doc = read_record(out)
    assert any(role == "data" for role, _, _ in doc["identity"]["files"])
    assert inconsistencies(doc) == []
    assert main(["verify", str(out), "--quiet"]) == 0


def test_forged_or_unsealed_baseline_is_refused_before_any_work(sealed, tmp_path, capsys):
    out, reqs = sealed
    forged = edit_record(out, tmp_path / "forged", _overall)

    def drop_digest(doc):
        del doc["record_digest"]

    old = edit_record(out, tmp_path / "old", drop_digest)
    for baseline, says in ((forged, "the record's digest does not match its content"),
                           (old, "the record has no digest")):
        target = tmp_path / "new"
        assert main(["qualify", "--requirements", str(reqs), "--out", str(target), "--baseline", str(baseline),
                     "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"{baseline}: --baseline: record_digest: {says}" in err and not target.exists()


@pytest.mark.slow
def test_parent_waived_through_its_child_is_consistent(tmp_path, capsys):
    """A decomposition whose only failing child is waived reads "waived" without a waiver of its own."""
    reqs = tmp_path / "reqs"
    reqs.mkdir()
    shutil.copy(ROOT / "requirements" / "DLS-SYS-001.yaml", reqs)
    text = (ROOT / "requirements" / "DLS-FRQ-005.yaml").read_text(encoding="utf-8")
    (reqs / "DLS-FRQ-005.yaml").write_text(                # linked to the parent only
        text.replace("derived_from: [DLS-SYS-001, DLS-FRQ-003, DLS-FRQ-004]", "derived_from: [DLS-SYS-001]"),
        encoding="utf-8")
    out = tmp_path / "out"
    assert main(["qualify", "--requirements", str(reqs), "--waivers", str(WAIVER), "--samples", "4",
                 "--out", str(out), "--quiet"]) == 0
    doc = read_record(out)
    assert {r["id"]: (r["verdict"], bool(r["waiver"])) for r in doc["requirements"]} == {
        "DLS-SYS-001": ("waived", False), "DLS-FRQ-005": ("waived", True)}
    assert inconsistencies(doc) == []
    assert main(["report", str(out), "--out", str(tmp_path / "r")]) == 0


@pytest.mark.slow
def test_verify_re_runs_with_the_recorded_jobs(tmp_path, capsys):
    """A --jobs 1 record is re-derived in one process (the nonlinear simulation's evidence differs
    in its last digits between one process and several, each fresh: README, "dlsq verify")."""
    import types

    from dlsq.verify_cli import _jobs

    reqs = tmp_path / "reqs"
    reqs.mkdir()
    text = (ROOT / "requirements" / "DLS-FRQ-003.yaml").read_text(encoding="utf-8")
    (reqs / "DLS-FRQ-003.yaml").write_text(text.replace("derived_from: [DLS-SYS-001]\n", ""), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["qualify", "--requirements", str(reqs), "--samples", "4", "--out", str(out), "--quiet",
                 "--jobs", "1"]) == 0
    assert main(["verify", str(out), "--quiet"]) == 0
    assert "RE-DERIVED" in capsys.readouterr().out
    run = types.SimpleNamespace(jobs=1)
    assert _jobs(types.SimpleNamespace(jobs=None), run, lambda: 8) == 1
    assert _jobs(types.SimpleNamespace(jobs=3), run, lambda: 8) == 3
    assert _jobs(types.SimpleNamespace(jobs=None), types.SimpleNamespace(jobs=None), lambda: 8) == 8


def _forged_words(doc):
    """Only what the views show: the requirement's word, its traceability row's word and the tally
    text say PASS; the verdict and the evidence still say fail."""
    r = requirement(doc, "DLS-FRQ-006")
    r["word"] = "PASS"
    for row in doc["traceability"]["rows"]:
        if row.get("id") == "DLS-FRQ-006":
            row["verdict_word"] = "PASS"
    doc["tally"]["text"] = "15 PASS; decompositions: 1 PASS"


@pytest.mark.slow
def test_a_resealed_record_whose_shown_words_lie_is_refused(sealed, tmp_path, capsys):
    out, _ = sealed
    forged = edit_record(out, tmp_path / "forged", _forged_words, reseal_it=True)
    capsys.readouterr()
    assert _three(forged, tmp_path) == {"report": 2, "export": 2, "diff": 2, "wrote": []}
    err = capsys.readouterr().err
    assert "DLS-FRQ-006: inconsistent record: word 'PASS', but verdict 'fail' is shown as 'FAIL'" in err
    assert "verdict_word 'PASS'" in err and "tally '15 PASS; decompositions: 1 PASS'" in err


def _forged_proof(doc):
    """The proof coverage says a simulation requirement is proved over the box."""
    doc["proof_coverage"]["DLS-SIM-002"].update(kind="proved", reason="certified over the box")


@pytest.mark.slow
def test_a_resealed_record_that_claims_a_proof_it_lacks_is_refused(sealed, tmp_path, capsys):
    out, _ = sealed
    forged = edit_record(out, tmp_path / "forged", _forged_proof, reseal_it=True)
    capsys.readouterr()
    assert _three(forged, tmp_path) == {"report": 2, "export": 2, "diff": 2, "wrote": []}
    err = capsys.readouterr().err
    assert "DLS-SIM-002: inconsistent record: proof coverage 'proved', but" in err and "'simulation'" in err


def test_every_top_level_key_of_a_record_is_re_derived_or_says_why_not(sealed):
    """A field added to results.json is either compared by dlsq verify or declared not compared
    with its reason: nothing the record claims escapes the re-derivation unnoticed."""
    from dlsq.verification.record.rederive import COMPARED, NOT_COMPARED

    out, _ = sealed
    keys = set(read_record(out))
    assert not keys - set(COMPARED) - set(NOT_COMPARED), sorted(keys - set(COMPARED) - set(NOT_COMPARED))
    assert {"tally", "proof_coverage", "proof_summary"} <= set(COMPARED)
