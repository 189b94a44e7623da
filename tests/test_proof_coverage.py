"""Proof coverage (issue 33): every requirement proved, decided exactly, simulated or sampled, with
its reason; the exact certificate of the parameter-free QFT design check (DLS-QFT-001).

Independent reference for the exact certificate: the same definition (the nominal loop's margins
above its tracking bounds and outside its 2 dB M-circle bands, from the check's computed templates
and tracking bounds) re-evaluated in mpmath at 50 significant digits -- not the arb code of
``verification.certify.exact`` and not the check's numpy code.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re

import mpmath
import numpy as np
import pytest

from dlsq import models
from dlsq.cli import main
from dlsq.verification import certify as certification
from dlsq.verification import engine
from dlsq.verification.catalog import get_check
from dlsq.verification.certify import exact
from dlsq.verification.record import Outcome, summary
from dlsq.verification.requirements import load_requirements
from dlsq.verification.requirements.loader import default_requirements_dir

# each of its qualifications is a whole run over a shipped rig: slow (pytest -m 'not slow' skips them)
pytestmark = pytest.mark.slow

RIGS = ("nam-hong-2002", "nam-hong-2002-lead")


def _requirements():
    return {r.id: r for r in load_requirements(default_requirements_dir()[0])}


@pytest.fixture(scope="module", params=RIGS)
def run(request, tmp_path_factory):
    """``dlsq qualify`` in-process on one rig with the shipped set: (stdout, record, report html)."""
    out = tmp_path_factory.mktemp("proof") / request.param
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["qualify", "--rig", request.param, "--out", str(out)])
    assert code in (0, 1), stderr.getvalue()
    record = json.loads((out / "results.json").read_text())
    return stdout.getvalue(), record, (out / "report.html").read_text()


@pytest.mark.slow
def test_every_shipped_requirement_has_one_of_the_four_kinds(run):
    _, record, _ = run
    cov = record["proof_coverage"]
    shipped = set(_requirements())
    assert set(cov) == shipped == {r["id"] for r in record["requirements"]}
    for rid, e in cov.items():
        assert e["kind"] in summary.PROOF_KINDS and e["reason"], rid
    assert cov["DLS-FRQ-001"]["kind"] == "proved"          # the bandwidth certificate
    assert cov["DLS-QFT-001"]["kind"] == "exact"
    sims = {r["id"] for r in record["requirements"] if r.get("method") == "simulation"}
    assert sims and all(cov[s]["kind"] == "simulation" for s in sims)
    # a kind is what the requirement's own record says: proved/exact only with a proved certificate
    for r in record["requirements"]:
        e = cov[r["id"]]
        if e["kind"] in ("proved", "exact"):
            assert r["certified"] is True and (r["certificate"]["kind"] == "exact") == (e["kind"] == "exact")
        elif not e["decomposition"]:
            assert r["certified"] is False
    # the decomposition: the weakest of its children (simulation), naming them
    sys = cov["DLS-SYS-001"]
    assert sys["decomposition"] and sys["kind"] == "simulation"
    assert all(s in sys["reason"] for s in sims)


def test_the_console_line_the_overall_line_and_the_report_agree_with_the_record(run):
    stdout, record, html = run
    cov, summ = record["proof_coverage"], record["proof_summary"]
    own = [e for e in cov.values() if not e["decomposition"]]
    counts = {k: sum(e["kind"] == k for e in own) for k in summary.PROOF_KINDS}
    assert summ["requirements"] == counts and summ["total"] == len(own)
    line = next(x for x in stdout.splitlines() if x.startswith("Proof coverage: "))
    assert line == summ["text"]
    assert line.startswith(f"Proof coverage: {counts['proved']} proved, {counts['exact']} exact, "
                           f"{counts['simulation']} simulation, {counts['sampled']} sampled "
                           f"(of {len(own)} requirements with a check")
    overall = next(x for x in stdout.splitlines() if x.startswith("Overall: "))
    n = counts["proved"] + counts["exact"]
    assert f"); {n} of {len(own)} requirements proved or decided exactly; exit {record['exit_code']}; " in overall
    # the report: the summary row, the overall line and one table row per requirement, from the record
    assert f'<td id="proof-summary">{summ["text"]}' in html
    assert f"; {summ['proved_text']}</p>" in html
    table = html[html.index('id="proof-coverage"'):]
    table = table[:table.index("</table>")]
    rows = re.findall(r'<tr class="proof-(\w+)"><td><a href="#[^"]+">([^<]+)</a>', table)
    assert rows == [(e["kind"], rid) for rid, e in cov.items()]
    # the exact requirement reads "decided exactly", never "worst value over the continuous box"
    reqs = html[html.index('id="requirements"'):html.index('id="figures"')]
    assert re.search(r'#req-DLS-QFT-001">.*?<td class="method">analysis, decided exactly</td>', reqs)
    detail = html[html.index('id="req-DLS-QFT-001"'):]
    row = detail[detail.index("<th>Certificate</th>"):]
    row = row[:row.index("</tr>")]
    assert "<strong>decided exactly</strong>: a parameter-free value" in row and "continuous box in" not in row


# --------------------------------------------------------------------------- the exact certificate


def _mp_poly(coeffs, s):
    out = mpmath.mpc(0)
    for c in coeffs:
        out = out * s + mpmath.mpf(float(c))
    return out


def mp_qft_value(rig, sample, options=None):
    """The QFT design check's value in mpmath (50 digits) from its computed templates and tracking
    bounds: min over omega_T of max(g - hi, lo - g) (stability band) and g - B_T (tracking, omega_B)."""
    from dlsq.models.qft_bounds import tracking_bound
    from dlsq.models.qft_templates import BOUND_FREQUENCIES_RAD_S
    from dlsq.models.servo_valve import valve_num_den
    from dlsq.verification.checks.qft import _margins, design_templates, renominal

    spec = get_check("qft_nominal_design")
    opts = {k: o.default for k, o in spec.options.items()} | dict(options or {})
    x = np.asarray(sample, float)
    tl = [renominal(t, rig, x) for t in design_templates(rig, opts["tol_db"], opts["tol_deg"])]
    fl = _margins(rig, tl, x, opts["m_db"])
    vnum, vden = valve_num_den(x[None, :])
    fnum, fden = rig.actuator.force_per_flow_num_den()
    with mpmath.workdps(50):
        m2 = mpmath.mpf(10) ** (mpmath.mpf(opts["m_db"]) / 10)
        a = m2 - 1
        best = mpmath.inf
        for k, tpl in enumerate(tl):
            w = float(tpl.omega_rad_s)
            s = mpmath.mpc(0, w)
            L0 = (_mp_poly(rig.controller.num, s) / _mp_poly(rig.controller.den, s)
                  * mpmath.mpf(float(rig.actuator.amplifier_gain))
                  * _mp_poly(vnum[0], s) / _mp_poly(vden[0], s) * _mp_poly(fnum, s) / _mp_poly(fden, s))
            g = 20 * mpmath.log10(abs(L0))
            arg = mpmath.degrees(mpmath.arg(L0))
            ph_f = float(fl.nominal_phase_deg[k])
            ph = arg + 360 * round((ph_f - float(arg)) / 360.0)
            if any(np.isclose(w, wb) for wb in BOUND_FREQUENCIES_RAD_S):
                best = min(best, g - mpmath.mpf(float(tracking_bound(rig, w, [ph_f], template=tpl)[0])))
            nph, nmg = mpmath.mpf(float(tpl.nominal[0])), mpmath.mpf(float(tpl.nominal[1]))
            lo, hi = mpmath.inf, -mpmath.inf
            for bph, bmg in tpl.boundary:
                c = mpmath.cos(mpmath.radians(ph + mpmath.mpf(float(bph)) - nph))
                b = 2 * m2 * c
                disc = b * b - 4 * a * m2
                if not (disc > 0 and c < 0):
                    continue
                dmg = mpmath.mpf(float(bmg)) - nmg
                sq = mpmath.sqrt(disc)
                lo = min(lo, 20 * mpmath.log10((-b - sq) / (2 * a)) - dmg)
                hi = max(hi, 20 * mpmath.log10((-b + sq) / (2 * a)) - dmg)
            if lo < mpmath.inf:
                best = min(best, max(g - hi, lo - g))
        return best


@pytest.mark.slow
@pytest.mark.parametrize("rigname", RIGS)
def test_qft_exact_bracket_contains_an_independent_50_digit_recomputation(rigname):
    rig = models.load_rig(rigname)
    spec = get_check("qft_nominal_design")
    crit = _requirements()["DLS-QFT-001"].verification.criterion
    cert = certification.certify(rig, spec, target="nominal_loop", criterion=crit, points=1)
    assert cert.certified and cert.kind == "exact", cert.reason
    assert cert.method.startswith("exact: parameter-free")
    assert cert.upper - cert.lower <= exact.TOLERANCE
    ref = mp_qft_value(rig, rig.nominal())
    assert mpmath.mpf(cert.lower) <= ref <= mpmath.mpf(cert.upper)
    # and the check's own floating-point value lies in it
    v = float(spec(rig, rig.nominal()[None, :], target="nominal_loop",
                   options={k: o.default for k, o in spec.options.items()}).values[0])
    assert cert.lower <= v <= cert.upper
    # the verdict follows the proved interval: both rigs' nominal loops are below a bound
    assert cert.verdict == ("pass" if cert.lower >= 0 else "fail") and cert.upper < 0


def test_the_exact_interval_is_not_widened_into_a_claim_it_did_not_prove():
    """The ball is the arb evaluation; the hull adds only the check's own value (within 1e-9)."""
    rig = models.load_rig()
    spec = get_check("qft_nominal_design")
    (lo, hi), value, at, kind = exact.qft_margin_ball(rig, {k: o.default for k, o in spec.options.items()},
                                                       rig.nominal())
    assert lo <= hi and hi - lo < 1e-12
    assert abs(value - 0.5 * (lo + hi)) < 1e-9 and kind in ("tracking", "stability") and at > 0


def test_a_parameter_free_check_over_several_points_is_not_exact():
    """DLS-QFT-001 with its vertices in the scope: the value is a minimum over the eight vertices (the
    QFT nominal is one of them), not one parameter-free value -- refused, so it reads sampled."""
    rig = models.load_rig()
    req = _requirements()["DLS-QFT-001"]
    v = req.verification
    req9 = req.model_copy(update={"verification": v.model_copy(update={
        "scope": v.scope.model_copy(update={"vertices": True})})})
    o = engine.evaluate_requirement(rig, req9)
    assert o.samples_evaluated == 8 and not o.certified
    assert "the scope evaluates 8 points" in o.certificate["reason"]
    kind, reason = summary.proof_kind(o)
    assert kind == "sampled" and reason == o.certificate["reason"]


def test_a_refused_certificate_reads_sampled_with_its_refusal_reason(monkeypatch):
    """The gain margin with a node budget too small for its proof (here the stability step it needs
    runs out first): refused, so it reads sampled with the certificate's own refusal reason."""
    monkeypatch.setattr(certification, "MAX_NODES", 40)
    rig = models.load_rig()
    req = _requirements()["DLS-FRQ-003"]
    v = req.verification
    req = req.model_copy(update={"verification": v.model_copy(update={
        "scope": v.scope.model_copy(update={"random": 20, "worst_case_search": False})})})
    o = engine.evaluate_requirement(rig, req)
    assert not o.certified and "not proved within" in o.certificate["reason"]
    kind, reason = summary.proof_kind(o)
    assert (kind, reason) == ("sampled", o.certificate["reason"])
    cov = summary.proof_coverage([o], {}, ())
    assert cov == {"DLS-FRQ-003": {"kind": "sampled", "reason": o.certificate["reason"], "decomposition": False}}


def _fake(rid, kind):
    """An outcome with just what the proof kind reads."""
    cert = {"proved": {"lower": 1.0, "upper": 1.01, "kind": "box"},
            "exact": {"lower": 1.0, "upper": 1.0, "kind": "exact"},
            "simulation": {"lower": None, "reason": "simulation"},
            "sampled": {"lower": None, "reason": f"no certificate procedure for the check 'x{rid}'"}}[kind]
    return Outcome(requirement_id=rid, title=rid, verdict="pass", check="c", target="t",
                          criterion={"op": ">=", "value": 0.0, "unit": "dB"}, worst_case=None,
                          samples_evaluated=3, samples_failed=0, scope={}, message="",
                          certificate=cert, certified=kind in ("proved", "exact"))


def test_a_decomposition_has_the_kind_of_its_weakest_child():
    kids = {"A": "proved", "B": "exact", "C": "simulation", "D": "sampled"}
    outs = [_fake(k, v) for k, v in kids.items()]
    dec = dataclasses.replace(_fake("P", "proved"), check="decomposition", certificate=None, certified=False)
    top = dataclasses.replace(dec, requirement_id="Q")

    def cov(children):
        return summary.proof_coverage([top, dec] + outs, {"Q": ["P"], **children}, {"C"})

    got = cov({"P": ["A", "B", "C", "D"]})
    assert got["C"]["kind"] == "simulation" and got["D"]["kind"] == "sampled"
    assert got["P"]["kind"] == "sampled" and "sampled (D)" in got["P"]["reason"]
    assert got["Q"]["kind"] == "sampled" and got["Q"]["decomposition"]      # nested: its child's weakest
    assert list(got) == ["Q", "P", "A", "B", "C", "D"]                      # the record's order
    assert cov({"P": ["A", "B", "C"]})["P"]["kind"] == "simulation"
    assert cov({"P": ["A", "B"]})["P"]["kind"] == "proved"                  # proofs both, one over the box
    assert cov({"P": ["B"]})["P"]["kind"] == "exact"
    assert cov({"P": []})["P"]["kind"] == "sampled"
    s = summary.proof_summary(cov({"P": ["A", "B", "C", "D"]}))
    assert s["text"] == ("Proof coverage: 1 proved, 1 exact, 1 simulation, 1 sampled (of 4 requirements with a "
                         "check; decompositions: 2 sampled)")
    assert s["proved_text"] == "2 of 4 requirements proved or decided exactly"


def test_without_certificates_every_analysis_reads_sampled_and_says_why():
    o = dataclasses.replace(_fake("A", "sampled"), certificate=None)
    assert summary.proof_kind(o, certificates=False) == (
        "sampled", "certificates not computed in this run (configuration.certificates is false)")
