"""The HTML report on a hand-built Qualification: content, escaping, no network, determinism."""
from __future__ import annotations

import dataclasses
import datetime as dt
import difflib
import re
import shutil
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest

from dlsq import models
from dlsq.reports import render_html
from dlsq.reports.html import RUN_INFO_END, RUN_INFO_START
from dlsq.verification import evidence as E
from dlsq.verification.record import Outcome, Qualification, WorstCase
from dlsq.verification.catalog import all_checks, get_check
from dlsq.verification.record.traceability import build as build_traceability
from dlsq.verification.requirements.waivers import Waiver, apply_waivers

XSS = "<script>alert(1)</script>"


def _req(rid, title, check=None, of=None, crit=None, derived=(), method="analysis", random=0):
    c = SimpleNamespace(op=crit[0], value=crit[1], unit=crit[2]) if crit else None
    scope = SimpleNamespace(nominal=False, vertices=True, grid=0, random=random, seed=3, worst_case_search=False)
    return SimpleNamespace(id=rid, title=title, text=f"{rid} shall hold.", source="Nam & Hong 2002, Sec. 3.1",
                           rationale="because", derived_from=tuple(derived),
                           verification=SimpleNamespace(method=method, check=check, of=of, criterion=c,
                                                        scope=scope, options={}))


def _outcome(req, verdict, values, samples, freq=None):
    crit = req.verification.criterion
    v = np.asarray(values, dtype=float)
    i = int(np.argmin(v)) if crit.op.startswith(">") else int(np.argmax(v))
    margin = v[i] - crit.value if crit.op.startswith(">") else crit.value - v[i]
    x = samples[i]
    wc = WorstCase(value=float(v[i]), margin=float(margin),
                   sample={"flow_gain_in3_s_mA": x[0], "natural_frequency_hz": x[1] / (2 * np.pi), "damping": x[2]},
                   frequency_rad_s=freq, source="vertices")
    return Outcome(requirement_id=req.id, title=req.title, verdict=verdict, check=req.verification.check,
                   target=req.verification.of, criterion={"op": crit.op, "value": crit.value, "unit": crit.unit},
                   worst_case=wc, samples_evaluated=len(v), samples_failed=int(verdict != "pass"),
                   scope={"vertices": True, "random": len(v) - 8, "seed": 3}, message=f"{req.id} {verdict.upper()}",
                   per_sample={"samples": np.asarray(samples).tolist(), "values": v.tolist(),
                               "valid": [True] * len(v), "passed": [verdict == "pass"] * len(v)}, duration_s=0.01)


def _build(rig, started="2026-01-02T03:04:05Z", finished="2026-01-02T03:04:09Z", systems=False):
    """A record of a small set; ``systems``: with a QFT and a simulation requirement (whose figures
    are drawn only then)."""
    rng = np.random.default_rng(0)
    x = np.vstack([rig.box.vertices(), rig.box.from_unit_cube(rng.random((24, 3)))])
    sys_ = _req("DLS-SYS-001", "Hinge moment", method="decomposition")
    bw = _req("DLS-FRQ-001", XSS, "bandwidth", "closed_loop", (">=", 35.0, "Hz"), ["DLS-SYS-001"])
    mc = _req("DLS-FRQ-005", "2 dB M-circle", "m_circle_peak", "complementary", ("<=", 2.0, "dB"),
              ["DLS-SYS-001"])
    ov = _req("DLS-TIM-001", "Step overshoot", "overshoot", "closed_loop", ("<", 1.5, "%"), ["DLS-SYS-001"])
    tr = _req("DLS-FRQ-006", "Tracking bounds", "tracking_envelope", "closed_loop", ("<=", 0.0, "dB"),
              ["DLS-SYS-001"])
    ins = _req("DLS-INS-001", "Inspection only", method="inspection", derived=["DLS-SYS-001"])
    n = len(x)
    o_bw = _outcome(bw, "pass", 36.0 + x[:, 2], x)
    o_mc = _outcome(mc, "fail", 1.5 + x[:, 0] / 4.0, x, freq=904.0)       # worst ~2.06 dB
    o_ov = _outcome(ov, "fail", np.linspace(0.1, 6.8, n), x)
    o_tr = _outcome(tr, "fail", np.linspace(-3.0, 0.4, n), x, freq=60.0)
    waivers = [Waiver("DLS-FRQ-005", "the 904 rad/s template", "authors accept it",
                      "Nam & Hong (2002), authors' design acceptance — not an independent approval",
                      dt.date(2002, 5, 1), dt.date(2030, 1, 1), "Sec. 3.2", "waivers/w.yaml", 5),
               Waiver("DLS-FRQ-006", "old", "expired acceptance", "Old Board", dt.date(2020, 1, 1),
                      dt.date(2021, 1, 1)),
               Waiver("DLS-FRQ-001", "unneeded", "never needed", "Someone", dt.date(2020, 1, 1), dt.date(2030, 1, 1))]
    outs = list(apply_waivers([o_bw, o_mc, o_ov, o_tr], waivers, dt.date(2026, 1, 2)))
    o_sys = Outcome(requirement_id="DLS-SYS-001", title="Hinge moment", verdict="fail", check="decomposition",
                    target="", criterion={"op": None, "value": None, "unit": None}, worst_case=None,
                    samples_evaluated=4 * n, samples_failed=3, scope={"children": [o.requirement_id for o in outs]},
                    message="DLS-SYS-001 FAIL: worst of children")
    reqs = (sys_, bw, mc, ov, tr, ins)
    outcomes = (o_sys, *outs)
    if systems:
        qft = _req("DLS-QFT-001", "QFT design", "qft_nominal_design", "nominal_loop", (">=", 0.0, "dB"),
                   ["DLS-SYS-001"])
        sim = _req("DLS-SIM-002", "Peak replication", "hinge_moment_peak_error", "integrated_simulation",
                   ("<=", 10.0, "%"), ["DLS-SYS-001"])
        reqs += (qft, sim)
        outcomes += (_outcome(qft, "pass", 1.0 + x[:, 0], x), _outcome(sim, "pass", 2.0 + x[:, 2], x))
    ev = E.collect(rig, reqs, outcomes, producers={})     # without the slow QFT/simulation producers
    ev["qft"] = {"templates": [{"omega_rad_s": w, "boundary": {"phase_deg": [-100.0, -90.0, -95.0, -100.0],
                                                               "mag_db": [10.0, 12.0, 8.0, 10.0]},
                                "nominal": {"phase_deg": -100.0, "mag_db": 10.0}} for w in (10.0, 904.0)]}
    t = [0.0, 0.1, 0.2, 0.3]
    ev["integrated_simulation"] = {
        "figure": "Fig. 9", "time_s": t, "units": {"nz_g": "g"},
        "cases": [{"label": lab, "nz_g": [0.0, -0.05, 0.6, 1.0], "ddv_deflection_deg": [0.0, -0.1, 0.1, 0.2],
                   "load_actuator_deflection_deg": [0.0, -0.1, 0.1, 0.19], "moment_demand_lbf_in": [0, -2e3, 5e3, 7e3],
                   "moment_replicated_lbf_in": [0, -1.9e3, 4.9e3, 7e3], "replication_peak_error_pct": 3.25 + k,
                   "replication_rms_error_pct": 1.5} for k, lab in enumerate(rig.box.vertex_labels()[:2])]}
    inputs = {"models/rigs/nam-hong-2002.yaml": rig.sha256,
              **{f"requirements/{r.id}.yaml": f"{i:064x}" for i, r in enumerate(reqs)}}
    versions = {p: {"state": "tracked-clean", "repository": "/repo", "commit": "abc123"} for p in inputs}
    versions["requirements/DLS-INS-001.yaml"]["state"] = "untracked"
    return Qualification(
        configuration_id="c0ffee" + "0" * 58, input_versions=versions,
        traceability=build_traceability(reqs, outcomes),
        rig=rig, requirements=reqs, outcomes=outcomes, inputs=inputs,
        software={"python": "3.11.7", "numpy": "2.0", "dlsq": "0.1.0"},
        configuration={"command_line": ["dlsq", "qualify", "--seed", "3"], "samples": None, "seed": 3,
                       "started_at": started, "finished_at": finished, "git_commit": "abc123", "git_dirty": False},
        vertices=[], evidence=ev,
        consistency=[{"derived": "DLS-FRQ-005", "parent": "DLS-SYS-001", "implied": False,
                      "evidence": {"system": "nominal loop", "metric": "gain margin", "value": 4.2, "unit": "dB"}},
                     {"derived": "DLS-FRQ-001", "parent": "DLS-SYS-001", "implied": True,
                      "evidence": {"system": "vertices", "metric": "bandwidth", "value": 36.0, "unit": "Hz"}}])


@pytest.fixture(scope="module")
def rig():
    return models.load_rig()


@pytest.fixture(scope="module")
def q(rig):
    return _build(rig)


@pytest.fixture(scope="module")
def html(q):
    return render_html(q)


def test_summary_counts_configuration_id_and_version_state(q, html):
    assert q.overall == "not qualified"
    assert "Overall: <strong>NOT QUALIFIED</strong>" in html
    summary = html[html.index('id="summary"'):html.index('id="requirements"')]
    assert q.configuration_id in summary
    assert "<strong>DIRTY</strong>" in summary                 # one input is untracked
    conf = html[html.index('id="configuration"'):]
    assert "<td><strong>untracked</strong></td>" in conf and "<td>tracked-clean</td>" in conf
    # 2 fail (overshoot, tracking: expired waiver), 1 waived, 1 pass; the decomposition apart
    tally = summary[summary.index('id="tally"'):]
    tally = tally[:tally.index("</td>")]
    own, _, dec = tally.partition("decompositions:")
    assert re.search(r'v-fail">FAIL</span> 2', own) and re.search(r'v-waived">WAIVED</span> 1', own)
    assert re.search(r'v-pass">PASS</span> 1', own) and re.search(r'v-fail">FAIL</span> 1', dec)
    assert f'<span class="tally-text">{q.tally()["text"]}</span>' in tally


def test_requirement_table_links_every_row_to_its_section(q, html):
    for r in q.requirements:
        assert f'href="#req-{r.id}"' in html and f'id="req-{r.id}"' in html
    row = re.search(r'<tr class="row-fail"><td><a href="#req-DLS-TIM-001">.*?</tr>', html).group(0)
    assert "6.8 %" in row and "&lt; 1.5 %" in row and "-5.3 %" in row     # worst, limit, margin


def test_autoescape_renders_markup_as_text(html):
    assert XSS not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert "<script" not in html.lower()


def test_no_external_references(html):
    assert "http" not in html.lower()                          # no URL of any kind (SVG xmlns stripped)
    assert "@import" not in html and "<link" not in html.lower() and "<iframe" not in html.lower()
    for m in re.finditer(r'\b(?:src|href|xlink:href)\s*=\s*["\']?([^"\'\s>]*)', html):
        assert m.group(1).startswith(("#", "data:image/png;base64,")), m.group(0)[:80]
    for m in re.finditer(r"url\(([^)]*)\)", html):
        assert m.group(1).strip("'\" ").startswith("#"), m.group(0)


def _outside_run_info(text: str) -> str:
    assert text.count(RUN_INFO_START) == 1 and text.count(RUN_INFO_END) == 1
    return text[:text.index(RUN_INFO_START)] + text[text.index(RUN_INFO_END):]


def test_deterministic_apart_from_the_run_information_block(rig, q, html):
    later = _build(rig, started="2031-12-31T23:59:59Z", finished="2032-01-01T00:00:01Z")
    slower = tuple(dataclasses.replace(o, duration_s=o.duration_s + 7.0) for o in later.outcomes)
    later = dataclasses.replace(later, outcomes=slower,
                                configuration={**later.configuration, "command_line": ["dlsq", "qualify", "-o", "x"]})
    other = render_html(later)
    assert other != html
    assert _outside_run_info(other) == _outside_run_info(html)
    diff = [d for d in difflib.unified_diff(html.splitlines(), other.splitlines(), lineterm="", n=0)
            if d[:1] in "+-" and not d.startswith(("+++", "---"))]
    assert any("2031-12-31T23:59:59Z" in d for d in diff) and any("7.01 s" in d for d in diff)


def test_requirement_section_has_definition_scope_worst_case_and_links(html):
    sec = html[html.index('id="req-DLS-TIM-001"'):html.index('id="req-DLS-FRQ-006"')]
    first_line = get_check("overshoot").definition.strip().splitlines()[0]
    from markupsafe import escape

    assert str(escape(first_line)) in sec
    assert "random: 24" in sec and "seed: 3" in sec                         # the scope evaluated
    assert 'href="#req-DLS-SYS-001"' in sec                                 # parent link
    assert "natural frequency ω_n" in sec and "rad/s)" in sec              # Hz and rad/s
    assert "requirements/DLS-TIM-001.yaml" in sec and "::DLS-TIM-001" in sec
    assert 'href="#fig-step"' in sec and "<svg" in sec                     # shared figure ref + own scatter
    m_sec = html[html.index('id="req-DLS-FRQ-005"'):html.index('id="req-DLS-TIM-001"')]
    assert "143.88 Hz (904 rad/s)" in m_sec                                 # worst frequency in both units


def test_each_shared_figure_embedded_once(rig):
    q = _build(rig, systems=True)
    html = render_html(q)
    for key, label in (("bode", "bode"), ("nichols", "nichols"), ("step", "step"), ("qft", "qft"),
                       ("integrated_simulation", "integrated")):
        assert html.count(f'<figure id="fig-{key}"') == 1
        assert html.count(f'aria-label="{label}"') == 1
    n_scatter = len(q.evidence["requirements"])
    assert html.count("<svg") == 5 + n_scatter
    assert "<td>Kq-/wn-/z+</td><td class=\"num\">4.25</td>" in html        # replication error per case
    assert html.count('href="#fig-nichols"') >= 2                           # referenced, not re-embedded


def test_a_figure_no_requirement_uses_is_not_drawn(q, html):
    # the record holds QFT and simulation evidence, but no requirement of the set uses either
    assert "qft" in q.evidence and "integrated_simulation" in q.evidence
    for key in ("qft", "integrated_simulation"):
        assert f'id="fig-{key}"' not in html and f'href="#fig-{key}"' not in html
    assert html.count("<svg") == 3 + len(q.evidence["requirements"])


def test_deviations_show_waivers_with_flags_and_measured_values(html):
    dev = html[html.index('id="deviations"'):html.index('id="configuration"')]
    assert "waiver APPLIED" in dev and "not an independent approval" in dev
    assert "2.059 dB (limit &lt;= 2 dB; margin -0.0594 dB)" in dev            # measured worst still visible
    assert "waiver EXPIRED" in dev and "(EXPIRED)" in dev and "Old Board" in dev
    assert "waiver UNUSED" in dev and "nothing to waive" in dev
    assert "2030-01-01" in dev and "2002-05-01" in dev


def test_traceability_coverage_and_consistency(html):
    tr = html[html.index('id="traceability"'):html.index('id="consistency"')]
    assert "decomposition (its children)" in tr and "by DLS-FRQ-001" in tr
    un = tr[tr.index("Unverified requirements"):tr.index("Orphan checks")]
    assert "DLS-INS-001" in un and "no executable check" in un
    orph = tr[tr.index("Orphan checks"):]
    used = {"bandwidth", "m_circle_peak", "overshoot", "tracking_envelope"}
    for name in set(all_checks()) - used:
        assert f"<code>{name}</code>" in orph
    for name in used:
        assert f"<code>{name}</code>" not in orph
    assert "requirements/DLS-FRQ-005.yaml<wbr>::DLS-FRQ-005" in tr
    con = html[html.index('id="consistency"'):html.index('id="deviations"')]
    assert "WARNING: does not imply" in con and "4.2 dB" in con and "implies" in con


def test_print_stylesheet_and_black_and_white_verdicts(html):
    css = html[html.index("<style>"):html.index("</style>")]
    pr = css[css.index("@media print"):]
    assert re.search(r"figure[^{]*\{ break-inside: avoid", pr) and "overflow-wrap: anywhere" in pr
    assert 'counter(page) " of " counter(pages)' in css and "@bottom-left" in css     # margin boxes
    # verdicts differ by text and border pattern, not only colour
    assert re.search(r"\.v-fail \{[^}]*double", css) and re.search(r"\.v-waived \{[^}]*dashed", css)


def test_dense_scatter_is_rasterised_and_small(rig):
    # 2000 samples x 3 panels as vector circles would be ~1 MB per requirement; raster markers
    # inside the vector axes keep the default report (10 requirements) well under 3 MB
    from dlsq.reports.plots import scatter_figure

    rng = np.random.default_rng(1)
    x = rig.box.from_unit_cube(rng.random((2000, 3)))
    data = E._per_requirement([], [_outcome(_req("R-1", "t", "bandwidth", "closed_loop", (">=", 35.0, "Hz")),
                                            "pass", 36.0 + x[:, 0], x)])["R-1"]
    svg = scatter_figure("R-1", E.jsonable(data), None)
    assert "data:image/png;base64," in svg and len(svg) < 200_000


def test_report_size(html):
    assert len(html.encode()) < 3_000_000


# ---------------------------------------------------------------------------------------------
# the report in a real browser: headless Chromium renders it, without console errors

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-quic",
         "--no-first-run", "--disable-component-update", "--disable-sync"]


@pytest.mark.browser
def test_report_renders_in_headless_chromium(tmp_path, html):
    exe = shutil.which("chromium")
    if exe is None:
        pytest.skip("chromium is not installed")
    page = tmp_path / "report.html"
    page.write_text(html, encoding="utf-8")
    url = page.resolve().as_uri()
    png = tmp_path / "shot.png"
    base = [exe, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    # output to files, not pipes: chromium's helper processes may keep a pipe open after it exits
    with open(tmp_path / "shot.log", "w") as log:
        subprocess.run([*base, f"--screenshot={png}", "--window-size=1280,2000", url],
                       stdout=log, stderr=subprocess.STDOUT, timeout=120)
    assert png.exists(), (tmp_path / "shot.log").read_text()[-2000:]
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000     # a page with plots, not a blank
    with open(tmp_path / "dom.html", "w") as out, open(tmp_path / "console.log", "w") as err:
        subprocess.run([*base, "--enable-logging=stderr", "--v=0", "--dump-dom", url],
                       stdout=out, stderr=err, timeout=120)
    dom = SimpleNamespace(stdout=(tmp_path / "dom.html").read_text(), stderr=(tmp_path / "console.log").read_text())
    assert "1. Summary" in dom.stdout and "NOT QUALIFIED" in dom.stdout
    assert 'id="req-DLS-FRQ-005"' in dom.stdout and "<svg" in dom.stdout
    bad = [ln for ln in dom.stderr.splitlines()
           if "Uncaught" in ln or "CONSOLE" in ln.upper() and "error" in ln.lower()]
    assert not bad, bad


def test_record_without_evidence_or_outcomes_still_renders(rig, q):
    # e.g. an engine run whose evidence step was skipped: no figures, requirements marked unverified
    bare = dataclasses.replace(q, outcomes=q.outcomes[:2], evidence={}, consistency=[],
                               traceability=build_traceability(q.requirements, q.outcomes[:2]))
    out = render_html(bare)
    assert "No shared evidence figure" in out and "<svg" not in out
    assert "UNVERIFIED" in out and "no outcome in the record" in out
    assert "No consistency findings in the record." in out


def test_generic_time_history_figure():
    from dlsq.reports.system_plots import series_figure

    svg = series_figure({"time_s": [0.0, 1.0, 2.0], "units": {"a": "g"}, "a": [1.0, 2.0, None],
                         "b": {"rows": [[1.0, 2.0, 3.0], [2.0, 3.0, 4.0]]}, "skip": [1.0]}, "T", "hist")
    assert 'aria-label="hist"' in svg and "a (g)" in svg and "b.rows" in svg and "skip" not in svg
    assert series_figure({"a": [1.0]}, "T", "x") is None


def test_figures_are_chosen_by_check_then_kind_then_target():
    from dlsq.reports.html import figure_keys_for

    assert figure_keys_for("m_circle_peak", "complementary", "frequency") == ("nichols",)
    assert figure_keys_for("steady_state_error", "closed_loop", "frequency") == ("bode", "step")
    assert figure_keys_for("some_sim_check", "integrated_simulation", "simulation") == ("integrated_simulation",)
    assert figure_keys_for("new_check", "closed_loop", "frequency") == ("bode",)
    assert figure_keys_for(None, None, None) == ()


def _png_alpha(b64: str) -> np.ndarray:
    """Alpha channel of an 8-bit RGBA PNG without filters (decoded here, independently of the writer)."""
    import base64
    import struct
    import zlib

    raw = base64.b64decode(b64)
    assert raw[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", None
    while pos < len(raw):
        n, kind = struct.unpack(">I4s", raw[pos:pos + 8])
        body = raw[pos + 8:pos + 8 + n]
        assert struct.unpack(">I", raw[pos + 8 + n:pos + 12 + n])[0] == zlib.crc32(kind + body)
        if kind == b"IHDR":
            size = struct.unpack(">II", body[:8])
            assert body[8:10] == b"\x08\x06"          # 8-bit RGBA
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    w, h = size
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + 4 * w)
    assert np.all(rows[:, 0] == 0)                      # filter type 0
    return rows[:, 1:].reshape(h, w, 4)[..., 3]


def test_scatter_figure_places_the_points_and_is_deterministic():
    # the scatter plots are written as SVG directly (reports.scatter_plot): the axes are the data
    # range plus 5 % each side, so a point at the middle of both ranges is drawn at the centre of
    # each panel's image; the limit and the worst case are in the legend; text is escaped
    import re as _re

    from dlsq.reports.plots import scatter_figure

    data = {"parameters": [{"name": n, "label": lab, "unit": "1", "values": [0.0, 1.0, 2.0]}
                           for n, lab in (("flow_gain", "flow gain"), ("natural_frequency_hz", "ω_n"),
                                          ("damping", "ζ"))],
            "metric": [10.0, 20.0, 30.0], "valid": [False, True, False], "limit": 25.0, "op": "<=",
            "unit": "dB", "check": "m_circle_peak", "samples_shown": 3, "samples_total": 9}
    worst = {"flow_gain": 1.0, "natural_frequency_hz": 1.0, "damping": 1.0, "value": 20.0}
    svg = scatter_figure("R<&>", data, worst)
    assert svg == scatter_figure("R<&>", data, worst)
    assert 'aria-label="scatter-R&lt;&amp;&gt;"' in svg and "R<&>" not in svg
    assert "limit &lt;= 25" in svg and "worst case" in svg and "3 of 9 samples shown" in svg
    assert "m_circle_peak (dB)" in svg and svg.count("<image") == 3 and svg.count("<polygon") >= 3
    for b64 in _re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", svg):
        a = _png_alpha(b64).astype(float)
        h, w = a.shape
        yy, xx = np.mgrid[0:h, 0:w]
        assert a.max() > 100 and np.count_nonzero(a) < 30          # one disc (the invalid ones not drawn)
        cx, cy = (a * (xx + 0.5)).sum() / a.sum(), (a * (yy + 0.5)).sum() / a.sum()
        # x: the lone valid x and the star's, 1 +- 5 % (centre); y: the point 20 and the limit 25 plus
        # 5 % each side, [19.75, 25.25]: 20 lies 0.25/5.5 of the height above the bottom
        assert abs(cx - 0.5 * w) < 1.0 and abs(cy - (1 - 0.25 / 5.5) * h) < 1.0, (cx, cy, w, h)


def _figure_svg(page: str, label: str) -> str:
    s = page[page.index(f'aria-label="{label}"'):]
    return s[:s.index("</svg>")]


def test_each_figure_draws_its_legend_entries_limits_and_labels(rig):
    q = _build(rig, systems=True)            # with the QFT and simulation requirements: every figure
    html = render_html(q)
    labels = q.evidence["vertices"]["labels"]
    bode = _figure_svg(html, "bode")
    for text in (*labels, "T_L (Eq. 9)", "T_U (Eq. 9)", "envelope of ", "DLS-FRQ-001: bandwidth &gt;= 35 Hz",
                 "-3 dB (bandwidth level)", "worst bandwidth", "DLS-FRQ-006: excursion &lt;= 0 dB",
                 "judged band ends 200 Hz", "envelope of the random samples", "frequency (rad/s)", "frequency (Hz)",
                 "|T(jω)| (dB)", "outside T_L..T_U (dB)", "(a) closed-loop magnitude", "(b) excursion outside"):
        assert text in bode, text
    # the 8 vertices differ by dash pattern as well as colour (black-and-white print): 7 dash arrays + solid
    from dlsq.reports.plots import VERTEX_STYLES

    strokes = {re.search(r'stroke-dasharray="([^"]+)"', m).group(1) if "dasharray" in m else None
               for m in re.findall(r'<path d="[^"]*" fill="none" stroke="(?:' + "|".join(c for c, _ in VERTEX_STYLES)
                                   + r')" stroke-width="1"[^>]*>', bode)}
    assert len(strokes) == 8, strokes
    nichols = _figure_svg(html, "nichols")
    for text in (*labels, "DLS-FRQ-005: 2 dB M-circle", "nominal plant", "phase of L(jω) (deg)", "|L(jω)| (dB)",
                 "Nichols chart of the loop L = G P", "\u2212180"):
        assert text in nichols, text
    assert "<pattern " in nichols                                        # the hatched M-circle
    step = _figure_svg(html, "step")
    for text in (*labels, "step of T_L", "step of T_U", "DLS-TIM-001: overshoot &lt; 1.5 % (final value 1)",
                 "worst overshoot", "time (ms)", "force / commanded force (1)"):
        assert text in step, text
    integrated = _figure_svg(html, "integrated")
    for text in (*labels[:2], "(a) normal load factor", "(c) hinge moment", "demanded (", "n_z (g)", "time (s)"):
        assert text in integrated, text
    qft = _figure_svg(html, "qft")
    for text in ("10 rad/s", "904 rad/s", "ω_T", "Plant templates"):
        assert text in qft, text
    ids = re.findall(r'\bid="([^"]+)"', html)
    assert len(ids) == len(set(ids))                                      # unique across the page
    for ref in set(re.findall(r'url\(#([^)]+)\)', html)):
        assert f'id="{ref}"' in html, ref


def test_figures_are_deterministic_and_compact(q):
    from dlsq.reports import plots, system_plots
    from dlsq.reports.certificate_plot import partition_figure

    ev = q.evidence
    for fn in (plots.bode_figure, plots.nichols_figure, plots.step_figure):
        assert fn(ev, None) == fn(ev, None)
    assert system_plots.qft_figure(ev["qft"]) == system_plots.qft_figure(ev["qft"])
    s = plots.bode_figure(ev, None)
    assert not re.search(r"\d\.\d{3,}", s)                                # coordinates with <= 2 decimals
    cells = [[[1.0, 2.0], [250.0, 300.0], [0.5, 0.6]], [[1.0, 2.0], [250.0, 300.0], [0.6, 0.7]],
             [[2.0, 3.0], [250.0, 300.0], [0.5, 0.6]]]
    p = partition_figure("R<1>", cells, worst=[2.0, 260.0, 0.55])
    assert p == partition_figure("R<1>", cells, worst=[2.0, 260.0, 0.55])
    assert 'aria-label="partition-R&lt;1&gt;"' in p and "(3 cells, projections)" in p and "attained worst value" in p
    # each projection (w_n against damping, w_n against flow gain) has 2 distinct rectangles of the 3
    assert p.count("Z") == 4
