"""The record is the contract: ``dlsq report`` re-renders report.html from results.json alone,
document control (``dlsq qualify --document``), the summary and method column, the limits drawn
in the figures, and the ReqIF export (``dlsq export --reqif``) parsed back by the ``reqif`` package.

One real qualification of three shipped requirements (bandwidth, M-circle, overshoot: a sampled,
a certified and a time-domain check), with and without a document-control file."""
from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import pytest

from dlsq.reports import render_html
from dlsq.reports.html import RUN_INFO_END, RUN_INFO_START
from dlsq.cli import main

ROOT = Path(__file__).resolve().parent.parent
REQS = ("DLS-FRQ-001", "DLS-FRQ-005", "DLS-TIM-001")
DOC = """\
title: Force-loop qualification of the DLS rig
document_number: DLS-QR-0042
revision: C
applicability:
  rig_build: "nam-hong-2002 rig file, QFT controller of Eq. 10"
  requirement_baseline: three shipped requirements
  software: dlsq as recorded
prepared: {name: A. Engineer, date: 2026-12-01, role: test engineer}
reviewed: {name: B. Reviewer, date: 2026-12-03}
approved: {name: C. Approver, date: 2026-12-04}
distribution: [Programme office, Certification authority]
"""


def _outside_run_info(text: str) -> str:
    assert text.count(RUN_INFO_START) == 1 and text.count(RUN_INFO_END) == 1
    return text[:text.index(RUN_INFO_START)] + text[text.index(RUN_INFO_END):]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("report-cli")
    folder = base / "reqs"
    folder.mkdir()
    for rid in REQS:                   # alone in their folder: without the parent link
        text = (ROOT / "requirements" / f"{rid}.yaml").read_text(encoding="utf-8")
        (folder / f"{rid}.yaml").write_text(re.sub(r"(?m)^derived_from:.*\n", "", text), encoding="utf-8")
    doc = base / "document.yaml"
    doc.write_text(DOC, encoding="utf-8")
    common = ["qualify", "--requirements", str(folder), "--samples", "8", "--seed", "3"]
    assert main([*common, "--out", str(base / "plain")]) in (0, 1)
    assert main([*common, "--document", str(doc), "--out", str(base / "controlled")]) in (0, 1)
    out = {}
    for name in ("plain", "controlled"):
        d = base / name
        out[name] = (d, json.loads((d / "results.json").read_text()), (d / "report.html").read_text())
    out["doc"] = doc
    return out


@pytest.mark.slow
def test_report_rerendered_from_results_json_equals_the_runs_own(runs, tmp_path, capsys):
    for name in ("plain", "controlled"):
        folder, res, html = runs[name]
        assert main(["report", str(folder / "results.json"), "--out", str(tmp_path / name)]) == 0
        again = (tmp_path / name / "report.html").read_text()
        assert again != html                                  # the run-information block says how
        assert _outside_run_info(again) == _outside_run_info(html)
        block = again[again.index(RUN_INFO_START):again.index(RUN_INFO_END)]
        assert "re-rendered by <code>dlsq report</code> from results.json" in block
        assert "by the run itself" in html[html.index(RUN_INFO_START):html.index(RUN_INFO_END)]
    assert "wrote report.html" in capsys.readouterr().out


def test_report_into_the_results_folder_keeps_the_other_files(runs, tmp_path):
    folder = tmp_path / "archived"
    shutil.copytree(runs["plain"][0], folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert main(["report", str(folder)]) == 0                # default --out: the folder of RESULTS
    after = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert set(after) == set(before)
    assert after["results.json"] == before["results.json"] and after["junit.xml"] == before["junit.xml"]
    assert _outside_run_info(after["report.html"].decode()) == _outside_run_info(before["report.html"].decode())


def test_report_of_a_missing_or_broken_record_is_exit_2(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    bad = tmp_path / "results.json"
    bad.write_text("{not json", encoding="utf-8")
    assert main(["report", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "no results.json here" in err and "not valid JSON" in err and "Traceback" not in err


def test_the_record_carries_what_the_report_shows(runs):
    _, res, html = runs["plain"]
    assert res["rig"]["description"] and res["rig"]["description"].split()[0] in html
    certified = [r for r in res["requirements"] if r["certified"]]
    assert certified and all(r["certificate_partition"] for r in certified)
    # cells (K_qi lo, hi, w_n lo, hi, zeta lo, hi), each inside the valve box of the rig
    box = {p["name"]: (p["low"], p["high"]) for p in res["rig"]["parameters"] if p.get("low") is not None}
    names = ("servo_valve.flow_gain", "servo_valve.natural_frequency", "servo_valve.damping")
    for c in certified[0]["certificate_partition"]:
        assert len(c) == 6
        for k, name in enumerate(names):
            lo, hi = box[name]
            assert lo - 1e-9 <= c[2 * k] <= c[2 * k + 1] <= hi + 1e-9
    assert 'aria-label="partition-' in html
    # paths relative to the inputs' repository, whatever folder the command ran in
    for path, shown in res["input_paths"].items():
        repo = res["input_versions"][path]["repository"]
        if repo:
            assert not shown.startswith(("/", "..")) and (Path(repo) / shown).resolve() == Path(path).resolve()


def test_without_document_the_first_page_says_uncontrolled_copy(runs):
    _, res, html = runs["plain"]
    assert res["document"] is None
    first = html[:html.index('id="summary"')]
    assert "UNCONTROLLED COPY" in first
    assert re.search(r"@bottom-left \{ content: \"UNCONTROLLED COPY\"", html)


def test_document_control_on_the_first_page_and_in_the_record(runs):
    _, res, html = runs["controlled"]
    _, plain, _ = runs["plain"]
    d = res["document"]
    assert d["document_number"] == "DLS-QR-0042" and d["revision"] == "C"
    assert d["prepared"] == {"name": "A. Engineer", "date": "2026-12-01", "role": "test engineer"}
    assert d["distribution"] == ["Programme office", "Certification authority"]
    first = html[:html.index('id="summary"')]
    for text in ("Force-loop qualification of the DLS rig", "DLS-QR-0042", "<strong>C</strong>", "A. Engineer",
                 "2026-12-03", "C. Approver", "Certification authority", "rig build"):
        assert text in first, text
    assert "UNCONTROLLED" not in html
    assert re.search(r'@bottom-left \{ content: "DLS-QR-0042 rev. C"', html)
    # its content enters the configuration ID: it is an input of the run
    doc_path = next(p for p in res["inputs"] if p.endswith("document.yaml"))
    import hashlib

    assert res["inputs"][doc_path] == hashlib.sha256(runs["doc"].read_bytes()).hexdigest()
    assert res["configuration_id"] != plain["configuration_id"]


@pytest.mark.parametrize("text, needles", [
    ("title: T\nrevision: A\napplicability: {}\nprepared: {name: X, date: 1st of May}\n",
     ["missing field 'document_number'", "applicability", "prepared.date", "invalid date"]),
    ("title: T\ndocument_number: N\nrevision: A\napplicability: x\nprepared: {name: X, date: 2026-01-01}\n"
     "approver: Y\n", ["approver", "unknown key"]),
    ("- not a mapping\n", ["must be a mapping"]),
])
def test_bad_document_is_exit_2_naming_file_line_and_field(tmp_path, capsys, text, needles):
    doc = tmp_path / "doc.yaml"
    doc.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["qualify", "--document", str(doc), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and f"{doc}:" in err
    for n in needles:
        assert n in err, (n, err)
    assert not out.exists()                                   # refused before computing


def test_document_warnings_for_missing_review_and_approval(tmp_path):
    from dlsq.verification.record.document_control import load_document

    doc = tmp_path / "d.yaml"
    doc.write_text("title: T\ndocument_number: 7\nrevision: 2\napplicability: the rig\n"
                   "prepared: {name: X, date: 2026-01-02}\n", encoding="utf-8")
    warnings: list = []
    d = load_document(doc, warnings=warnings)
    assert d["document_number"] == "7" and d["revision"] == "2" and d["applicability"] == {"scope": "the rig"}
    assert sorted(w.message.split("'")[1] for w in warnings) == ["approved", "reviewed"]
    assert all(w.severity == "warning" for w in warnings)


def test_summary_names_the_requirement_set_and_the_method_column(runs):
    _, res, html = runs["plain"]
    summary = html[html.index('id="summary"'):html.index('id="requirements"')]
    # the run's own record names its requirement set (issue 19): 3 of the rig's 16, so partial
    rs = res["requirement_set"]
    assert rs["count"] == 3 and rs["partial"] is True
    assert "3 requirements" in summary and rs["fingerprint"] in summary and "PARTIAL" in summary
    old = {k: v for k, v in res.items() if k != "requirement_set"}    # a record from before that field
    legacy = render_html(old)
    assert "not recorded" in legacy[legacy.index('id="summary"'):legacy.index('id="requirements"')]
    table = html[html.index('id="requirements"'):html.index('id="figures"')]
    assert "<th>Method</th>" in table
    for r in res["requirements"]:
        exact = (r["certificate"] or {}).get("kind") == "exact"
        word = ("decided exactly" if exact else "certified") if r["certified"] else "sampled"
        assert re.search(rf'#req-{r["id"]}">.*?<td class="method">{r["method"]}, {word}</td>', table), r["id"]
    # a record naming its requirement set (issue 19's field): name, count, fingerprint, partial,
    # the rig's declared set, synthetic evidence
    named = dict(res, requirement_set={
        "name": "Nam & Hong 2002", "path": "requirements", "count": 3, "fingerprint": "ab" * 32, "partial": True,
        "declared": {"source": "shipped set", "path": "requirements", "count": 16, "fingerprint": "cd" * 32},
        "of_declared": 3, "outside_declared": [], "changed": ["DLS-FRQ-001"], "synthetic": True,
        "synthetic_requirements": ["DLS-MEA-001"], "words": ["partial: 3 of 16", "synthetic evidence"]})
    page = render_html(named)
    summary = page[page.index('id="summary"'):page.index('id="requirements"')]
    assert "Nam &amp; Hong 2002" in summary and "ab" * 32 in summary and "PARTIAL" in summary
    assert "shipped set: 16 requirements, fingerprint " + "cd" * 32 in summary and "3 of them" in summary
    assert (f"</strong> (partial: 3 of 16; synthetic evidence) ({res['tally']['text']}); "
            f"{res['proof_summary']['proved_text']}</p>") in summary
    assert "changed from it</strong>: DLS-FRQ-001" in summary and "DLS-MEA-001</strong> rest on" in summary
    complete = render_html(dict(res, requirement_set=dict(named["requirement_set"], partial=False)))
    assert "<strong>complete</strong>" in complete[complete.index('id="summary"'):complete.index('id="requirements"')]


def test_figures_draw_every_limit_that_applies(runs):
    _, res, html = runs["plain"]
    bode = html[html.index('aria-label="bode"'):]
    bode = bode[:bode.index("</svg>")]
    assert "DLS-FRQ-001: bandwidth &gt;= 35 Hz" in bode and "-3 dB (bandwidth level)" in bode
    assert "excursion outside the tracking bounds" in bode               # its own panel and scale
    step = html[html.index('aria-label="step"'):]
    step = step[:step.index("</svg>")]
    assert "DLS-TIM-001: overshoot &lt; 1.5 %" in step and "worst overshoot" in step
    nichols = html[html.index('aria-label="nichols"'):]
    assert "DLS-FRQ-005: 2 dB M-circle" in nichols[:nichols.index("</svg>")]
    from dlsq.reports.plots import nichols_figure

    lim = {"gain_margin": [{"id": "GM", "op": ">=", "value": 5.0, "unit": "dB", "options": {}, "worst": {}}],
           "phase_margin": [{"id": "PM", "op": ">=", "value": 45.0, "unit": "deg", "options": {}, "worst": {}}]}
    svg = nichols_figure(res["evidence"], lim)
    assert "GM: gain margin &gt;= 5 dB" in svg and "PM: phase margin &gt;= 45 deg" in svg


def test_configuration_shows_values_not_none_null_or_brackets(runs):
    _, _, html = runs["plain"]
    conf = html[html.index('id="configuration"'):]
    for raw in (">None<", ">null<", ">[]<", "<code>null</code>", "<code>[]</code>", "<code>None</code>"):
        assert raw not in conf, raw
    assert "not set (each requirement's own scope)" not in conf       # --samples and --seed were given
    assert "--set overrides</th><td>none" in conf


def test_pdf_without_a_browser_says_so(runs, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATH", str(tmp_path))                 # no chromium on this PATH
    assert main(["report", str(runs["plain"][0]), "--out", str(tmp_path / "o"), "--pdf"]) == 2
    err = capsys.readouterr().err
    assert "no headless Chromium found" in err and (tmp_path / "o" / "report.html").is_file()


@pytest.mark.slow
@pytest.mark.browser
def test_pdf_with_chromium(runs, tmp_path):
    if shutil.which("chromium") is None:
        pytest.skip("chromium is not installed")
    assert main(["report", str(runs["plain"][0]), "--out", str(tmp_path), "--pdf"]) == 0
    assert (tmp_path / "report.pdf").read_bytes()[:5] == b"%PDF-"


# ---------------------------------------------------------------------------------------------
# ReqIF: written by dlsq, read back by the `reqif` package (StrictDoc's parser) and validated
# against the ReqIF 1.2 schema that package ships


def test_reqif_export_parses_back_with_ids_texts_verdicts_and_links(runs, tmp_path):
    reqif_parser = pytest.importorskip("reqif.parser")
    folder, res, _ = runs["controlled"]
    target = tmp_path / "set.reqif"
    assert main(["export", str(folder), "--reqif", str(target)]) == 0
    bundle = reqif_parser.ReqIFParser.parse(str(target))
    content = bundle.core_content.req_if_content
    names = {d.identifier: d.long_name for t in content.spec_types if hasattr(t, "attribute_definitions")
             for d in (t.attribute_definitions or ())}
    got = {}
    for so in content.spec_objects:
        values = {names[a.definition_ref]: a.value for a in so.attributes}
        got[values["ReqIF.ForeignID"]] = values
    assert list(got) == [r["id"] for r in res["requirements"]]
    for r in res["requirements"]:
        g = got[r["id"]]
        assert g["ReqIF.Name"] == r["title"] and g["ReqIF.Text"] == r["text"] and g["Verdict"] == r["word"]
        assert g["Fingerprint"] == r["fingerprint"] and g["Configuration ID"] == res["configuration_id"]
    assert bundle.core_content.req_if_content.specifications[0].long_name == res["document"]["title"]


def test_reqif_trace_links_and_schema(tmp_path):
    pytest.importorskip("reqif.parser")
    xmlschema = pytest.importorskip("xmlschema")
    import reqif
    from reqif.parser import ReqIFParser

    from dlsq.reports.reqif import reqif_document

    reqs = [{"id": "S-1", "title": "system", "text": "The system shall <work> & fly.", "verdict": "fail",
             "method": "decomposition", "check": "decomposition", "of": "", "criterion": {}, "derived_from": []},
            {"id": "D-1", "title": "derived", "text": "t", "verdict": "pass", "method": "analysis",
             "check": "bandwidth", "of": "closed_loop", "criterion": {"op": ">=", "value": 35, "unit": "Hz"},
             "worst_case": {"value": 36.0, "margin": 1.0}, "derived_from": ["S-1", "NOT-IN-SET"]},
            {"id": "D 2/x", "title": "odd id", "text": "t", "verdict": "waived", "method": "test",
             "derived_from": ["D-1"]}]
    record = {"configuration_id": "c" * 64, "overall": "not qualified", "requirements": reqs,
              "configuration": {"finished_at": "2026-01-02T03:04:05Z"}}
    target = tmp_path / "x.reqif"
    target.write_text(reqif_document(record), encoding="utf-8")
    content = ReqIFParser.parse(str(target)).core_content.req_if_content
    links = {(r.source, r.target) for r in content.spec_relations}
    assert links == {("req-D-1", "req-S-1"), ("req-D_2_x", "req-D-1")}       # the unknown parent is skipped
    top = content.specifications[0].children
    assert [h.spec_object for h in top] == ["req-S-1"]
    assert [h.spec_object for h in top[0].children] == ["req-D-1"]
    assert [h.spec_object for h in top[0].children[0].children] == ["req-D_2_x"]
    text = {a.value for so in content.spec_objects for a in so.attributes}
    assert "The system shall <work> & fly." in text                           # escaped on write, exact on read
    root = Path(reqif.__file__).resolve().parent.parent
    cwd = os.getcwd()
    try:                               # the schema's imports resolve from the package root (as `reqif validate`)
        os.chdir(root)
        schema = xmlschema.XMLSchema(str(root / "reqif" / "reqif_schema" / "reqif.xsd"))
        schema.validate(str(target))
    finally:
        os.chdir(cwd)


def test_page_label_is_a_safe_css_string():
    # the document number goes into the page's <style> (margin boxes): every character but letters,
    # digits, space and -._ is a CSS escape, so no text can close the string or the element
    from dlsq.reports.html import css_string

    text = str(css_string('QR-1 rev. "A"</style><script>x</script>\\'))
    assert text == '"QR-1 rev. \\22 A\\22 \\3c \\2f style\\3e \\3c script\\3e x\\3c \\2f script\\3e \\5c "'
