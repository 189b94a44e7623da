"""One vocabulary, honest figures and no stray warnings (issue 32).

- The verdict words and the tally (``verification.record.summary``: VERDICT_WORDS, tally_counts)
  read the same in the console, report.html, junit.xml and the ReqIF export, for the default rig,
  the lead rig, a run with the authors' waiver and the measured-data example set.
- A user's own rig (a shipped rig copied under another name, without ``references:``) gets
  captions citing no figure or equation of the paper; the shipped rig keeps its references; a set
  with no QFT or simulation requirement gets no QFT or simulation figure.
- ``dlsq qualify --quiet`` writes no warning to stderr, on the shipped rigs and on perturbed and
  unstable ones; on an unstable force loop the simulation requirements fail with the reason and
  no number.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from dlsq.cli import main
from dlsq.models import load_rig
from dlsq.models.errors import InputError
from dlsq.models.references import EQUATION_KEYS, FIGURE_KEYS
from dlsq.reports.html import FIGURES, LEGACY_REFERENCES, figure_texts, record_references
from dlsq.reports.reqif import REQIF_NS
from dlsq.verification.record.summary import VERDICT_WORDS

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {
    "default": [],
    "lead": ["--rig", "nam-hong-2002-lead"],
    "waived": ["--waivers", str(ROOT / "waivers" / "nam-hong-2002-authors-mcircle.yaml")],
    "measured": ["--requirements", str(ROOT / "examples" / "measured" / "requirements")],
}
WORDS = set(VERDICT_WORDS.values())


def _qualify(args: list, out: Path) -> str:
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["qualify", *args, "--samples", "20", "--seed", "5", "--quiet", "--out", str(out)])
    assert code in (0, 1), stderr.getvalue()
    return stdout.getvalue()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("words")
    out = {}
    for name, args in CONFIGS.items():
        d = base / name
        console = _qualify(args, d)
        target = d / "export.reqif"
        assert main(["export", str(d), "--reqif", str(target)]) == 0
        out[name] = {"console": console, "record": json.loads((d / "results.json").read_text()),
                     "html": (d / "report.html").read_text(), "junit": ET.parse(d / "junit.xml").getroot(),
                     "reqif": ET.parse(target).getroot()}
    return out


def _console(text: str) -> tuple[dict, str]:
    """(requirement id -> word, tally) of the console output."""
    words = {}
    for line in text.splitlines():
        m = re.match(r"(\S+)\s+(\S+)\s", line)
        if m and m.group(1) in WORDS:
            words[m.group(2)] = m.group(1)
    overall = next(line for line in text.splitlines() if line.startswith("Overall: "))
    # the tally, then (since the proof coverage) how many requirements are proved or decided exactly
    return words, re.search(r"\) \(([^()]*)\); \d+ of \d+ requirements proved or decided exactly; exit \d",
                            overall).group(1)


def _report(html: str) -> tuple[dict, str, str]:
    """(requirement id -> badge word of the requirement table, tally text, tally rebuilt from the badges)."""
    table = html[html.index('id="requirements"'):html.index('id="figures"')]
    words = dict(re.findall(r'<a href="#req-[^"]+">([^<]+)</a></td>.*?<span class="verdict v-\w+">([^<]+)</span>',
                            table))
    cell = html[html.index('<td id="tally">'):]
    cell = cell[:cell.index("</td>")]
    text = re.search(r'<span class="tally-text">([^<]*)</span>', cell).group(1)
    own, _, dec = cell.partition("decompositions:")

    def badges(part):
        return ", ".join(f"{n} {w}" for w, n in re.findall(r'class="verdict v-\w+">([^<]+)</span> (\d+)', part))

    rebuilt = badges(own) + (f"; decompositions: {badges(dec)}" if dec else "")
    overall = re.search(r'<p class="overall[^>]*>(.*?)</p>', html).group(1)
    # the overall line gives the tally too, then how many requirements are proved or decided exactly
    assert re.search(re.escape(f"({text})") + r"; \d+ of \d+ requirements proved or decided exactly$", overall)
    return words, text, rebuilt


def _junit(root) -> tuple[dict, str]:
    suite = root.find("testsuite")
    props = {p.get("name"): p.get("value") for p in suite.find("properties")}
    words = {}
    for case in suite.findall("testcase"):
        p = {x.get("name"): x.get("value") for x in case.find("properties")}
        words[p["id"]] = p["word"]
    return words, props["tally"]


def _reqif(root) -> tuple[dict, str]:
    ns = {"r": REQIF_NS}
    comment = root.find("r:THE-HEADER/r:REQ-IF-HEADER/r:COMMENT", ns).text
    words = {}
    for so in root.iterfind(".//r:SPEC-OBJECT", ns):
        vals = {v.find("r:DEFINITION/r:ATTRIBUTE-DEFINITION-STRING-REF", ns).text: v.get("THE-VALUE")
                for v in so.iterfind("r:VALUES/r:ATTRIBUTE-VALUE-STRING", ns)}
        words[vals["attr-foreign-id"]] = vals["attr-verdict"]
    return words, comment.split("; tally: ", 1)[1]


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CONFIGS))
def test_console_report_junit_and_reqif_say_the_same_words(runs, name):
    r = runs[name]
    rec = r["record"]
    c_words, c_tally = _console(r["console"])
    h_words, h_tally, h_badges = _report(r["html"])
    j_words, j_tally = _junit(r["junit"])
    q_words, q_tally = _reqif(r["reqif"])
    assert c_tally == h_tally == h_badges == j_tally == q_tally == rec["tally"]["text"]
    expected = {e["id"]: e["word"] for e in rec["requirements"]}
    assert c_words == h_words == j_words == q_words == expected
    # the tally counts those words: the requirements with a check apart from the decompositions
    own = [e["word"] for e in rec["requirements"] if e["check"] != "decomposition"]
    for key, n in rec["tally"]["requirements"].items():
        assert own.count(VERDICT_WORDS[key]) == n
    # an informative requirement's pass is INFO everywhere, never PASS
    for e in rec["requirements"]:
        assert (e["word"] == "INFO") == (e["verdict"] == "pass" and e["informative"])


@pytest.mark.slow
def test_the_informative_requirement_and_the_decomposition_are_counted_apart(runs):
    rec = runs["default"]["record"]
    t = rec["tally"]
    assert t["requirements"]["informative"] == 1 and t["decompositions"]["fail"] == 1     # DLS-TIM-002, SYS-001
    assert "1 INFO" in t["text"] and t["text"].endswith("; decompositions: 1 FAIL")
    assert sum(t["requirements"].values()) + sum(t["decompositions"].values()) == len(rec["requirements"])
    assert rec["traceability"]["verdicts"]["informative"]["word"] == "INFO"
    waived = runs["waived"]["record"]["tally"]
    assert waived["requirements"]["waived"] == 1 and "1 WAIVED" in waived["text"]


@pytest.mark.slow
def test_the_shipped_rig_keeps_the_papers_references(runs):
    rec, html = runs["default"]["record"], runs["default"]["html"]
    assert rec["rig"]["references"]["source"] == "Nam & Hong 2002"
    figures = html[html.index('id="figures"'):html.index('id="details"')]
    for text in ("Closed-loop Bode magnitude (paper Fig. 7)", "(paper Fig. 6)", "(paper Fig. 8)", "(paper Fig. 9)",
                 "vertices of the Eq. 7 box", "T_U (solid) of Eq. 9", "T_L (Eq. 9)", "(Sec. 3.2 template)",
                 "those of Nam &amp; Hong 2002"):
        assert text in figures, text


@pytest.mark.slow
def test_figures_follow_the_requirement_set(runs):
    html = runs["measured"]["html"]            # one measured-data requirement: no shared figure uses it
    for key in ("qft", "integrated_simulation", "bode", "nichols", "step"):
        assert f'id="fig-{key}"' not in html, key
    default = runs["default"]["html"]
    for key in ("qft", "integrated_simulation", "bode", "nichols", "step"):
        assert f'id="fig-{key}"' in default, key


@pytest.mark.slow
def test_a_set_without_qft_or_simulation_requirements_draws_neither(tmp_path):
    folder = tmp_path / "reqs"
    folder.mkdir()
    for rid in ("DLS-FRQ-001", "DLS-TIM-001"):
        text = (ROOT / "requirements" / f"{rid}.yaml").read_text(encoding="utf-8")
        (folder / f"{rid}.yaml").write_text(re.sub(r"(?m)^derived_from:.*\n", "", text), encoding="utf-8")
    _qualify(["--requirements", str(folder)], tmp_path / "out")
    html = (tmp_path / "out" / "report.html").read_text()
    assert 'id="fig-bode"' in html and 'id="fig-step"' in html
    for key in ("qft", "integrated_simulation", "nichols"):
        assert f'id="fig-{key}"' not in html, key
    # the figures are numbered in order of what is drawn
    assert "Figure 1. Closed-loop Bode magnitude" in html and "Figure 2. Force step responses" in html


def _user_rig(tmp_path: Path) -> Path:
    """A shipped rig copied as a user's own: another name and title, no references, and its
    sources no longer citing the paper."""
    text = (ROOT / "models" / "rigs" / "nam-hong-2002.yaml").read_text(encoding="utf-8")
    text = re.sub(r"(?m)^references:\n(?:  .*\n)+", "", text)
    text = text.replace("rig: nam-hong-2002", "rig: my-bench")
    text = re.sub(r"(?ms)^title: .*?(?=^nominal:)", 'title: "My bench"\ndescription: "our own force loop"\n', text)
    text = re.sub(r"Nam & Hong 2002[^\"\n]*", "our datasheet", text)
    text = re.sub(r"(?m)^requirements: .*$", "requirements: reqs", text)
    folder = tmp_path / "reqs"
    folder.mkdir()
    for rid in ("DLS-FRQ-001", "DLS-FRQ-005", "DLS-TIM-001", "DLS-SIM-003"):   # texts citing no paper equation
        req = (ROOT / "requirements" / f"{rid}.yaml").read_text(encoding="utf-8")
        (folder / f"{rid}.yaml").write_text(re.sub(r"(?m)^derived_from:.*\n", "", req), encoding="utf-8")
    path = tmp_path / "my-bench.yaml"
    path.write_text(text, encoding="utf-8")
    assert "references:" not in text and load_rig(path).references is None
    return path


@pytest.mark.slow
def test_a_users_rig_gets_no_paper_figure_or_equation_numbers(tmp_path):
    rig = _user_rig(tmp_path)
    _qualify(["--rig", str(rig), "--requirements", str(tmp_path / "reqs")], tmp_path / "out")
    rec = json.loads((tmp_path / "out" / "results.json").read_text())
    html = (tmp_path / "out" / "report.html").read_text()
    assert rec["rig"]["name"] == "my-bench" and rec["rig"]["references"] is None
    assert "paper Fig." not in html and "Eq. 7" not in html
    figures = html[html.index('id="figures"'):html.index('id="details"')]
    assert 'id="fig-bode"' in figures and 'id="fig-integrated_simulation"' in figures
    for text in ("paper", "Eq. ", "Sec. 3.2", "Nam &amp; Hong", "Fig. 9"):
        assert text not in figures, text
    assert "vertices of the uncertainty box" in figures


@pytest.mark.slow
def test_the_measured_data_caption_cites_the_paper_only_for_its_rig(runs):
    from dlsq.reports import render_html

    def caption(html):
        fig = html[html.index('<figure class="measured">'):]
        return fig[fig.index("<figcaption>"):fig.index("</figcaption>")]

    rec = runs["measured"]["record"]
    assert "the paper's two extreme analytic cases" in caption(runs["measured"]["html"])
    mine = caption(render_html(dict(rec, rig=dict(rec["rig"], references=None))))
    assert "the two extreme analytic cases" in mine and "paper" not in mine


def test_figure_texts_cite_only_what_the_rig_declares():
    bare = figure_texts(None)
    assert set(bare) == set(FIGURES) == set(FIGURE_KEYS)
    assert not any(re.search(r"paper|Eq\. \d|Sec\. \d", t + c) for t, c in bare.values())
    some = figure_texts({"source": "X 1999", "figures": {"step": "Fig. 3"}, "equations": {"tracking_bounds": "(4)"}})
    assert some["step"][0] == "Force step responses (paper Fig. 3)" and some["bode"][0] == "Closed-loop Bode magnitude"
    assert "T_U (solid) of (4)" in some["bode"][1] and "uncertainty box" in some["bode"][1]
    assert set(load_rig().references.to_json()["equations"]) == set(EQUATION_KEYS)


@pytest.mark.slow
def test_a_record_from_before_the_references_renders_as_it_did(runs):
    rec = runs["default"]["record"]
    assert rec["rig"]["references"] == LEGACY_REFERENCES           # the shipped rigs' declaration
    for name in ("nam-hong-2002-lead", "nam-hong-2002-on-bound", "nam-hong-2002-on-bound-lead"):
        assert load_rig(name).references.to_json() == LEGACY_REFERENCES, name
    old = dict(rec, rig={k: v for k, v in rec["rig"].items() if k != "references"})
    assert figure_texts(record_references(old)) == figure_texts(LEGACY_REFERENCES)
    assert record_references(dict(rec, rig=dict(rec["rig"], references=None))) is None


def test_a_bad_references_section_names_the_field(tmp_path):
    text = (ROOT / "models" / "rigs" / "nam-hong-2002.yaml").read_text(encoding="utf-8")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace('figures: {bode: "Fig. 7"', 'figures: {bodee: "Fig. 7"'), encoding="utf-8")
    with pytest.raises(InputError, match="references.figures.bodee"):
        load_rig(bad)


# --- no stray warnings; an unstable force loop ----------------------------------------------

def _quiet_run(tmp_path: Path, name: str, *args: str):
    out = tmp_path / name
    env = dict(os.environ, PYTHONWARNINGS="default")        # show every warning once, as a user sees it
    proc = subprocess.run([sys.executable, "-m", "dlsq", "qualify", *args, "--quiet", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode in (0, 1), proc.stderr
    return proc, out


@pytest.mark.parametrize("name,args", [
    ("lead", ("--rig", "nam-hong-2002-lead")),
    ("soft-rod", ("--set", "load_actuator.rod_stiffness=1000")),
    ("lead-unstable", ("--rig", "nam-hong-2002-lead", "--set", "controller.gain=100")),   # diverging steps
])
@pytest.mark.slow
def test_quiet_qualify_writes_no_warning(tmp_path, name, args):
    proc, _ = _quiet_run(tmp_path, name, *args, "--samples", "50")
    assert "Warning" not in proc.stderr and "warning" not in proc.stderr.lower(), proc.stderr


@pytest.mark.slow
def test_an_unstable_force_loop_fails_the_simulation_requirements_with_the_reason_and_no_number(tmp_path):
    # the QFT controller's gain x 100: the force loop itself is unstable at every valve sample
    proc, out = _quiet_run(tmp_path, "unstable", "--set", "controller.gain=0.1795", "--samples", "50")
    assert "Warning" not in proc.stderr, proc.stderr
    rec = json.loads((out / "results.json").read_text())
    sims = [e for e in rec["requirements"] if e["of"] == "integrated_simulation"]
    assert len(sims) == 5
    junit = {c.find("properties/property[@name='id']").get("value"): c
             for c in ET.parse(out / "junit.xml").getroot().iter("testcase")}
    html = (out / "report.html").read_text()
    for e in sims:
        wc = e["worst_case"]
        assert e["verdict"] == "fail" and e["word"] == "FAIL"
        assert wc["value"] is None and wc["margin"] is None
        assert re.match(r"force loop unstable: rightmost closed-loop pole \+\d", wc["note"]), wc["note"]
        line = next(x for x in proc.stdout.splitlines() if f" {e['id']} " in x)
        assert f"worst undefined ({wc['note']})" in line and not re.search(r"worst -?\d", line)
        assert junit[e["id"]].find("properties/property[@name='value']").get("value") == ""
        table = html[html.index('id="requirements"'):]           # the requirement table's row
        row = re.search(rf'<a href="#req-{e["id"]}">{e["id"]}</a>.*?</tr>', table).group(0)
        assert '<td class="num">—</td>' in row and "v-fail" in row
    assert rec["overall"] == "not qualified"
    # the same for every check: an invalid worst sample has no value and no frequency, only its reason
    unstable = [e for e in rec["requirements"] if (e["worst_case"] or {}).get("note")]
    assert {e["check"] for e in unstable} >= {"bandwidth", "gain_margin", "m_circle_peak", "overshoot"}
    for e in unstable:
        assert e["worst_case"]["value"] is None and e["worst_case"]["frequency_rad_s"] is None, e["id"]
    stb = next(e for e in rec["requirements"] if e["check"] == "stability")
    assert stb["verdict"] == "fail" and stb["worst_case"]["value"] > 0      # the pole itself is the metric
