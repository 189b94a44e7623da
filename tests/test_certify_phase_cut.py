"""Phase-margin certificates where a gain crossing comes near angle L = -360 deg (the branch cut of
arg(-1/L)), and the refusal of any certificate that an evaluated value contradicts.

Independent reference: the phase margin of each parameter point from the rig's own loop
polynomials (``rig.loops``), gain crossings bracketed on a dense logarithmic grid and refined by
scipy's brentq, PM = 180 deg + angle L(j w_c) reduced to [-180, 180) -- no value sets, no check code.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from dlsq import models
from dlsq.verification.catalog import get_check
from dlsq.verification.certify import INCONSISTENT, Certificate, bnb, certify, check_consistent
from dlsq.verification.requirements import Criterion

#: The reproducer of the wrong proof: a lightly damped controller resonance at 3680 rad/s brings a
#: gain crossing at ~3658 rad/s with angle L ~ -358.9 deg at K_qi = 2.2376, f_n = 75 Hz, zeta = 0.5.
REPRODUCER = ["controller.poles=[{corner: 1700}, {wn: 2200, zeta: 0.55}, {wn: 3680, zeta: 0.03}]",
              "controller.gain=0.00100551553", "servo_valve.natural_frequency=[73, 75]",
              "servo_valve.damping=[0.5, 0.55]", "servo_valve.flow_gain=[2.2, 2.2376]"]


def reference_phase_margin(rig, x, w_lo=1.0, w_hi=1e6, n=60_001) -> np.ndarray:
    """min over gain crossings of 180 + angle L (deg, in [-180, 180)) for each point x (m, 3)."""
    lp = rig.loops(np.atleast_2d(x))
    w = np.geomspace(w_lo, w_hi, n)
    out = np.full(len(lp.open_num), np.inf)
    for i, (num, den) in enumerate(zip(lp.open_num, lp.open_den)):
        def log_mag(ww, num=num, den=den):
            s = 1j * np.asarray(ww, float)
            return np.log(np.abs(np.polyval(num, s))) - np.log(np.abs(np.polyval(den, s)))
        g = log_mag(w)
        for k in np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:])):
            wc = brentq(log_mag, w[k], w[k + 1], xtol=1e-13, rtol=1e-15)
            s = 1j * wc
            ang = np.degrees(np.angle(np.polyval(num, s) / np.polyval(den, s)))
            out[i] = min(out[i], (180.0 + ang + 180.0) % 360.0 - 180.0)
    return out


def test_reproducer_certificate_brackets_the_true_worst_phase_margin():
    rig = models.load_rig(overrides=REPRODUCER)
    x = np.array([[rig.box.high_array[0], rig.box.high_array[1], rig.box.low_array[2]]])
    truth = reference_phase_margin(rig, x)[0]
    assert truth == pytest.approx(-178.883, abs=1e-2)          # the crossing the wrong proof missed
    crit = Criterion(op=">=", value=45.0, unit="deg")
    cert = certify(rig, get_check("phase_margin"), target="open_loop", criterion=crit)
    # certified and bracketing the truth (the worst is <= the value at that vertex), or refused
    if cert.certified:
        assert cert.lower <= truth + 1e-9
        assert cert.verdict == "fail"
    else:
        assert cert.reason


def _near_tangential_rig(wn_res, zeta_res, gain_scale, k_hi):
    return models.load_rig(overrides=[
        f"controller.poles=[{{corner: 1700}}, {{wn: 2200, zeta: 0.55}}, {{wn: {wn_res}, zeta: {zeta_res}}}]",
        f"controller.gain={0.00100551553 * gain_scale}", "servo_valve.natural_frequency=[73, 75]",
        "servo_valve.damping=[0.5, 0.55]", f"servo_valve.flow_gain=[2.2, {k_hi}]"])


def _grid(rig, n=4):
    axes = [np.linspace(lo, hi, n) for lo, hi in zip(rig.box.low_array, rig.box.high_array)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@pytest.mark.slow
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(3500, 3900), st.floats(0.02, 0.06), st.floats(0.9, 1.1), st.floats(2.21, 2.2376))
def test_near_tangential_crossings_are_bracketed_or_refused(wn_res, zeta_res, gain_scale, k_hi):
    # A lightly damped controller resonance that brings a gain crossing near angle L = -360 deg.
    rig = _near_tangential_rig(wn_res, zeta_res, gain_scale, k_hi)
    cert = certify(rig, get_check("phase_margin"), target="open_loop")
    if not cert.certified:
        assert cert.reason                                       # refused, with its reason
        return
    ref = reference_phase_margin(rig, _grid(rig), n=20_001)
    ref = ref[np.isfinite(ref)]
    # the proof: no point of the box has a smaller margin than the proved lower end (rounding 1e-7)
    assert ref.size == 0 or ref.min() >= cert.lower - 1e-7


def test_a_value_beyond_the_proved_end_refuses_the_certificate():
    cert = Certificate(True, "m", lower=1.0, upper=1.05, verdict="pass")
    assert check_consistent(cert, [0.3, 1.04], "max") is cert
    refused = check_consistent(cert, [0.3, 1.2], "max")
    assert not refused.certified and refused.reason.startswith(INCONSISTENT) and "1.2" in refused.reason
    assert check_consistent(cert, [2.0, 1.01], "min") is cert
    assert not check_consistent(cert, [0.9], "min").certified
    assert check_consistent(cert, [np.nan, 1.0], "max") is cert    # invalid values are not evidence


def test_branch_and_bound_reports_a_value_above_its_own_bound():
    # an evaluator whose 'bound' is wrong: the achieved value at a node centre exceeds it
    nodes = bnb.initial_nodes([1.0, 100.0, 0.5], [2.0, 200.0, 1.0], 1.0, 10.0)

    def lying(nd):
        n = len(nd)
        return np.zeros(n), np.full(n, 1.0), 0.5 * (nd.w1 + nd.w2), np.full(n, bnb.FREQ_AXIS)

    res = bnb.maximise(lying, nodes, tol=0.05, max_nodes=1000)
    assert res.contradiction and "exceeds that node's proved bound" in res.contradiction
    # and the ends are kept apart: the bound is not widened to the achieved value
    assert res.upper == 0.0 and res.lower == 1.0


def test_an_incumbent_above_the_proved_bound_is_not_absorbed():
    nodes = bnb.initial_nodes([1.0, 100.0, 0.5], [2.0, 200.0, 1.0], 1.0, 10.0)

    def honest(nd):
        n = len(nd)
        return np.full(n, 0.5), np.full(n, 0.5), 0.5 * (nd.w1 + nd.w2), np.full(n, bnb.FREQ_AXIS)

    res = bnb.maximise(honest, nodes, tol=0.05, max_nodes=1000, incumbent=(3.0, np.array([1.5, 150, 0.7]), 2.0))
    assert res.lower == 3.0 and res.upper == 0.5               # lower > upper: the caller refuses


@pytest.mark.slow
@pytest.mark.parametrize("limit", [60, 30])       # samples fail (60 deg) or all pass (30 deg)
def test_engine_refuses_a_certificate_its_samples_contradict(monkeypatch, tmp_path, capsys, limit):
    # A (deliberately wrong) certificate claiming the worst phase margin lies in [100, 100.05] deg:
    # every sample of the default rig has a smaller margin, so the engine must refuse it, the
    # requirement is an error (a contradicted proof is never a pass), and the CLI must say so.
    from dlsq.verification import certify as certification
    from dlsq import cli

    def wrong(rig, spec, **kw):
        return Certificate(True, "test", lower=100.0, upper=100.05, verdict="pass", worst_sample=None)

    monkeypatch.setattr(certification, "certify", wrong)
    req = tmp_path / "reqs"
    req.mkdir()
    (req / "DLS-FRQ-904.yaml").write_text(
        "id: DLS-FRQ-904\ntitle: Phase margin\ntext: PM >= 60 deg.\nsource: test\nrationale: test\n"
        "verification:\n  method: analysis\n  check: phase_margin\n  of: open_loop\n"
        f"  criterion: {{op: \">=\", value: {limit}, unit: deg}}\n"
        "  scope: {nominal: true, vertices: true, random: 0, worst_case_search: false}\n")
    code = cli.main(["qualify", "--requirements", str(req), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1
    assert "DLS-FRQ-904: inconsistent certificate refused" in err
    import json
    rec = json.loads((tmp_path / "out" / "results.json").read_text())
    r = rec["requirements"][0]
    assert r["certified"] is False and r["verdict"] == "error"
    assert r["certificate"]["reason"] in (r.get("error") or "")
    assert r["certificate"]["reason"].startswith(INCONSISTENT)


@pytest.mark.parametrize("scope", ["{nominal: true, vertices: false, random: 50, seed: 1, worst_case_search: false}",
                                   "{nominal: true, vertices: false, random: 0, worst_case_search: false}"])
@pytest.mark.slow
def test_reproducer_is_never_qualified_whatever_the_scope(tmp_path, capsys, scope):
    from dlsq import cli
    req = tmp_path / "reqs"
    req.mkdir()
    (req / "DLS-FRQ-004.yaml").write_text(
        "id: DLS-FRQ-004\ntitle: Phase margin\ntext: PM >= 45 deg.\nsource: Nam & Hong 2002, Sec. 3.1\n"
        "rationale: test\nverification:\n  method: analysis\n  check: phase_margin\n  of: open_loop\n"
        f"  criterion: {{op: \">=\", value: 45, unit: deg}}\n  scope: {scope}\n")
    args = ["qualify", "--requirements", str(req), "--out", str(tmp_path / "out")]
    for o in REPRODUCER:
        args += ["--set", o]
    code = cli.main(args)
    out = capsys.readouterr().out
    assert code == 1, out
    assert "Overall: NOT QUALIFIED" in out and "Overall: QUALIFIED" not in out
