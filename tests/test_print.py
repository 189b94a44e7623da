"""The printed report: headless Chromium prints the default qualification's report.html (US letter
and A4) and a 17-column sweep.html; page count and that no table is wider than the page.

"No table wider than the page" is checked on the page as printed: the print rules applied on
screen at the printable width (page width minus the stylesheet's margins), every table's right
edge within it and no cell's content wider than its cell (clipped).  Skips without Chromium
(``.ci/run`` installs it)."""
from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from dlsq.reports.pdf import CHROMIUM_FLAGS, chromium
from dlsq.cli import main

pytestmark = pytest.mark.browser

#: CSS px (96 per inch) between the page margins: US letter 215.9 mm and A4 210 mm wide, minus the
#: report's 11 mm margins each side (the narrower, A4, decides); sweep.html: landscape, 10 mm
PRINTABLE_PX = {"report": round((210.0 - 22.0) / 25.4 * 96), "sweep": round((279.4 - 20.0) / 25.4 * 96)}
MAX_PAGES = 20           # for the 16 requirements of the shipped set
#: pages a requirement added to the set may add (its table rows and details section; README
#: "Adding a requirement": the suite stays green when a user adds one)
PAGES_PER_ADDED_REQUIREMENT = 1
SHIPPED_COUNT = 16

_PROBE = """<script>
const W = document.documentElement.clientWidth, bad = [];
for (const t of document.querySelectorAll('table')) {
  const r = t.getBoundingClientRect();
  if (r.right > W + 1 || r.left < -1) bad.push('table ' + t.className + ' right ' + Math.round(r.right) + ' > ' + W);
  for (const c of t.querySelectorAll('td, th'))
    if (c.scrollWidth > c.clientWidth + 1)
      bad.push('cell "' + c.textContent.trim().slice(0, 40) + '" ' + c.scrollWidth + ' > ' + c.clientWidth);
}
document.body.insertAdjacentHTML('beforeend', '<pre id="probe">' + JSON.stringify({width: W, bad: bad}) + '</pre>');
</script>"""


@pytest.fixture(scope="module")
def browser():
    exe = chromium()
    if exe is None:
        pytest.skip("chromium is not installed")
    return exe


def _run(exe, tmp: Path, *args, timeout=180):
    with open(tmp / "chromium.log", "a") as log:
        subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp / 'profile'}", *args], stdout=log,
                       stderr=subprocess.STDOUT, timeout=timeout, check=False)


def _pages(pdf: Path) -> int:
    if shutil.which("pdfinfo"):
        out = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, timeout=60).stdout
        return int(re.search(r"^Pages:\s+(\d+)", out, re.M).group(1))
    counts = re.findall(rb"/Type\s*/Pages\b[^>]*?/Count\s+(\d+)", pdf.read_bytes())
    assert counts, "no page tree found in the PDF"
    return max(int(c) for c in counts)


def _print(exe, html: str, tmp: Path, name: str, size: str | None = None) -> Path:
    page = tmp / f"{name}.html"
    page.write_text(html if size is None else html.replace("<style>", f"<style>@page {{ size: {size}; }}", 1),
                    encoding="utf-8")
    pdf = tmp / f"{name}.pdf"
    _run(exe, tmp, f"--print-to-pdf={pdf}", page.as_uri())
    assert pdf.is_file() and pdf.read_bytes()[:5] == b"%PDF-", (tmp / "chromium.log").read_text()[-2000:]
    return pdf


def _overflow(exe, html: str, tmp: Path, name: str, width: int) -> dict:
    probe = html.replace("@media print", "@media all").replace("</body>", _PROBE + "</body>")
    page = tmp / f"{name}-probe.html"
    page.write_text(probe, encoding="utf-8")
    dom = tmp / f"{name}-dom.html"
    with open(dom, "w") as out:
        subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp / 'profile'}", f"--window-size={width},2000",
                        "--dump-dom", page.as_uri()], stdout=out, stderr=subprocess.DEVNULL, timeout=180)
    m = re.search(r'<pre id="probe">(\{.*?)</pre>', dom.read_text())
    assert m, "the probe did not run"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&gt;", ">").replace("&lt;", "<")
                      .replace("&amp;", "&"))


@pytest.fixture(scope="module")
def default_run(tmp_path_factory) -> Path:
    """The default qualification (the shipped rig and requirement set), run as `dlsq qualify` does."""
    out = tmp_path_factory.mktemp("print") / "qualification"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["qualify", "--out", str(out)]) in (0, 1)
    return out


@pytest.fixture(scope="module")
def default_report(default_run) -> str:
    return (default_run / "report.html").read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def default_record(default_run) -> dict:
    return json.loads((default_run / "results.json").read_text(encoding="utf-8"))


#: checks whose limit is a line on a shared figure, and the figure's aria-label
DRAWN = {"bandwidth": "bode", "tracking_envelope": "bode", "gain_margin": "nichols", "phase_margin": "nichols",
         "m_circle_peak": "nichols", "overshoot": "step", "settling_time": "step",
         "nz_command_settling": "integrated", "hinge_moment_peak_error": "integrated"}


@pytest.mark.slow
def test_every_limit_of_the_default_set_is_drawn_in_its_figure(default_report, default_record):
    seen = 0
    for r in default_record["requirements"]:
        fig = DRAWN.get(r["check"])
        if fig is None:
            continue
        svg = default_report[default_report.index(f'aria-label="{fig}"'):]
        svg = svg[:svg.index("</svg>")]
        assert f"{r['id']}: " in svg, (r["id"], fig)
        seen += 1
    assert seen >= 8


@pytest.mark.slow
def test_first_printed_page_states_what_was_qualified(browser, default_report, tmp_path):
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext (poppler-utils) is not installed")
    pdf = _print(browser, default_report, tmp_path, "first")
    first = subprocess.run(["pdftotext", "-f", "1", "-l", "1", str(pdf), "-"], capture_output=True, text=True,
                           timeout=60).stdout
    for text in ("UNCONTROLLED COPY", "Requirement set", "Verdicts", "Configuration ID", "Method", "page 1 of"):
        assert text in first, text


@pytest.mark.slow
@pytest.mark.parametrize("size", [None, "A4"])         # None: Chromium's default paper, US letter
def test_default_report_prints_to_at_most_20_pages(browser, default_report, default_record, tmp_path, size):
    pdf = _print(browser, default_report, tmp_path, "report", size)
    n = _pages(pdf)
    added = max(0, len(default_record["requirements"]) - SHIPPED_COUNT)
    assert 5 <= n <= MAX_PAGES + PAGES_PER_ADDED_REQUIREMENT * added, n


@pytest.mark.slow
def test_no_table_of_the_printed_report_is_wider_than_the_page(browser, default_report, tmp_path):
    found = _overflow(browser, default_report, tmp_path, "report", PRINTABLE_PX["report"])
    assert abs(found["width"] - PRINTABLE_PX["report"]) <= 20, found["width"]      # the window really was that wide
    assert found["bad"] == []


def _sweep_page(n_requirements: int) -> str:
    from dlsq.reports.sweep_html import render_sweep_html
    from dlsq.verification.sweep import build_variants, parse_grid
    from dlsq.verification.sweep.executor import Executor
    from dlsq.verification.sweep.output import sweep_document

    axes = parse_grid(["load_actuator.rod_stiffness=50000,100000,200000"])
    ids = [f"DLS-REQ-{k:03d}" for k in range(n_requirements)]
    variants = []
    for i, spec in enumerate(build_variants(axes, rig="models/rigs/nam-hong-2002.yaml", requirements="requirements")):
        reqs = {rid: {"verdict": "fail" if (i + k) % 3 == 0 else "pass", "worst_value": 1.0 + k,
                      "margin": -0.123456 if (i + k) % 3 == 0 else 12.3456, "unit": "rad/s",
                      "criterion": {"op": ">=", "value": 1, "unit": "rad/s"}, "error": None}
                for k, rid in enumerate(ids)}
        variants.append({"index": i, "set": dict(spec.sets), "set_text": dict(spec.sets),
                         "configuration_id": f"{i:064x}", "overall": "not qualified", "exit_code": 1, "counts": {},
                         "duration_s": 1.0, "error": None, "requirements": reqs})
    doc = sweep_document(variants=variants, axes=axes, executor=Executor("local", None, 2).describe(),
                         rig="models/rigs/nam-hong-2002.yaml", requirements="requirements", software={"dlsq": "x"},
                         started_at="a", finished_at="b", duration_s=1.0)
    return render_sweep_html(doc)


@pytest.mark.slow
def test_sweep_page_prints_every_column(browser, tmp_path):
    page = _sweep_page(16)                    # 1 grid column + overall + 16 requirements + configuration
    assert page.count("<th>") >= 19
    pdf = _print(browser, page, tmp_path, "sweep")
    assert _pages(pdf) >= 1
    found = _overflow(browser, page, tmp_path, "sweep", PRINTABLE_PX["sweep"])
    assert found["bad"] == []


@pytest.mark.slow
def test_the_overflow_probe_sees_a_clipped_table(browser, tmp_path):
    # the check above can fail: a table of unbreakable cells wider than the page is reported
    wide = "<tr>" + "".join(f"<td style='white-space: nowrap'>{'W' * 30}{k}</td>" for k in range(12)) + "</tr>"
    page = ("<!DOCTYPE html><html><head><style>body { margin: 0 }</style></head>"
            f"<body><table>{wide}</table></body></html>")
    found = _overflow(browser, page, tmp_path, "wide", 700)
    assert any(b.startswith("table ") for b in found["bad"]), found
