"""Tests of verification.consistency: margin bounds of the M-circle, fixed-T metrics vs python-control,
envelope systems' admissibility and the output structure."""
from __future__ import annotations

import json
import math
from types import SimpleNamespace

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from dlsq import models
from dlsq.verification import consistency as cons


@pytest.fixture(scope="module")
def rig():
    return models.load_rig()


@pytest.fixture(scope="module")
def findings(rig):
    from dlsq.verification.requirements import load_requirements
    from fakes import PINNED_REQUIREMENTS as REQUIREMENTS_DIR

    return cons.analyse(rig, load_requirements(REQUIREMENTS_DIR))


# ------------------------------------------------------------------------- M-circle -> margins
def test_m_circle_margin_bounds_geometry():
    """Independent geometry: the M-circle (centre -M^2/(M^2-1), radius M/(M^2-1)) meets the negative
    real axis nearest the origin at -M/(M+1) (GM), and the unit circle at the angle solved with brentq
    (PM).  Tolerance 1e-9."""
    for m_db in (1.0, 2.0, 3.0, 6.0):
        M = 10 ** (m_db / 20)
        c, r = -M**2 / (M**2 - 1), M / (M**2 - 1)
        gm = -20 * math.log10(-(c + r))
        theta = brentq(lambda th, M=M: abs(np.exp(1j * th) / (1 + np.exp(1j * th))) - M, math.pi / 2, math.pi - 1e-9,
                       xtol=1e-14)
        pm = 180 - math.degrees(theta)
        b = cons.m_circle_margin_bounds(m_db)
        assert b.gain_margin_db == pytest.approx(gm, abs=1e-9)
        assert b.phase_margin_deg == pytest.approx(pm, abs=1e-9)


def test_two_db_circle_numbers():
    """The 2 dB circle gives GM >= 5.078 dB and PM >= 46.80 deg (not ~5.3 dB / 46.4 deg): both still
    meet 5 dB / 45 deg, with 0.078 dB and 1.80 deg to spare."""
    b = cons.m_circle_margin_bounds(2.0)
    assert b.gain_margin_db == pytest.approx(5.0780, abs=1e-4)
    assert b.phase_margin_deg == pytest.approx(46.802, abs=1e-3)
    assert b.gain_reduction_margin_db == pytest.approx(20 * math.log10(10**0.1 / (10**0.1 - 1)), abs=1e-12)


def test_margin_bound_holds_on_a_loop_that_touches_the_circle():
    """L = k/(s (s+1)(s/10+1)) with k chosen (brentq) so that max |L/(1+L)| = 2 dB exactly:
    python-control's stability_margins gives GM and PM at or above the analytic bounds."""
    w = np.logspace(-2, 2, 20000)
    s = control.tf("s")

    def peak_db(k):
        L = k / (s * (s + 1) * (s / 10 + 1))
        T = L(1j * w)
        return np.max(20 * np.log10(np.abs(T / (1 + T)))) - 2.0

    k = brentq(peak_db, 0.05, 5.0, xtol=1e-12)
    gm, pm, *_ = control.stability_margins(k / (s * (s + 1) * (s / 10 + 1)))
    b = cons.m_circle_margin_bounds(2.0)
    assert 20 * math.log10(gm) >= b.gain_margin_db - 1e-6
    assert pm >= b.phase_margin_deg - 1e-6


# ------------------------------------------------------------------------- fixed-T metrics
@pytest.mark.parametrize("which", ["lower_bound", "upper_bound"])
def test_bound_metrics_against_python_control(rig, which):
    tf = getattr(rig, which)
    sys = tf.to_control()
    # bandwidth: control.bandwidth is the first -3 dB crossing below the DC gain (rel 1e-6)
    assert cons.fixed_bandwidth_hz(tf) == pytest.approx(control.bandwidth(sys) / (2 * math.pi), rel=1e-6)
    # steady-state error from the DC gain (1e-12 absolute, %)
    assert cons.fixed_steady_state_error_percent(tf) == pytest.approx(100 * abs(1 - control.dcgain(sys)), abs=1e-12)
    # overshoot vs step_info on a fine explicit time grid (0.005 percentage points: its sampling)
    t = np.linspace(0, 0.2, 20001)
    ref = control.step_info(sys, T=t)["Overshoot"]
    assert cons.fixed_overshoot_percent(tf) == pytest.approx(ref, abs=5e-3)


def test_bound_values(rig):
    """What the numbers say: T_L's bandwidth is 25.0 Hz (< 35 Hz), T_U's overshoot 4.48 % (> 1.5 %)."""
    assert cons.fixed_bandwidth_hz(rig.lower_bound) == pytest.approx(25.002, abs=1e-3)
    assert cons.fixed_overshoot_percent(rig.upper_bound) == pytest.approx(4.4795, abs=1e-3)


def test_envelope_systems_are_admissible(rig):
    """Every constructed system lies within T_L..T_U up to 200 Hz (checked independently with
    python-control on a 5000-point grid, 1e-9 dB) and is stable."""
    w = np.logspace(-1, math.log10(2 * math.pi * 200), 5000)
    lo = 20 * np.log10(np.abs(rig.lower_bound.to_control()(1j * w)))
    up = 20 * np.log10(np.abs(rig.upper_bound.to_control()(1j * w)))
    systems = cons.envelope_systems(rig)
    assert {"T_L", "T_U", "-T_L", "T_L lag-hug"} <= {s.name for s in systems}
    for s in systems:
        sys = s.tf.to_control()
        m = 20 * np.log10(np.abs(sys(1j * w)))
        assert np.all(m >= lo - 1e-9) and np.all(m <= up + 1e-9), s.name
        assert np.all(np.real(control.poles(sys)) < 0), s.name


def test_lowest_envelope_bandwidth(rig):
    """Infimum: T_L(w) = T_U(0)/sqrt(2)-ish level, solved independently with brentq on |T_L|."""
    level = 20 * math.log10(rig.upper_bound.dc_gain()) - 3.0
    ref = brentq(lambda w: 20 * math.log10(abs(rig.lower_bound.freqresp(w))) - level, 1.0, 1e4, xtol=1e-12)
    got = cons.lowest_envelope_bandwidth_hz(rig.lower_bound, rig.upper_bound)
    assert got == pytest.approx(ref / (2 * math.pi), rel=1e-9)


# ------------------------------------------------------------------------- analyse()
def test_findings_structure_and_verdicts(findings):
    json.dumps(findings, allow_nan=False)
    pairs = {(f["derived"], f["parent"]): f for f in findings}
    assert {("DLS-FRQ-005", "DLS-FRQ-003"), ("DLS-FRQ-005", "DLS-FRQ-004"), ("DLS-FRQ-006", "DLS-FRQ-001"),
            ("DLS-FRQ-006", "DLS-TIM-001"), ("DLS-FRQ-006", "DLS-FRQ-002")} <= set(pairs)
    for f in findings:
        assert set(f) >= {"derived", "parent", "implied", "evidence"}
        assert set(f["evidence"]) >= {"system", "metric", "value", "unit"}
        assert isinstance(f["implied"], bool)
    assert pairs[("DLS-FRQ-005", "DLS-FRQ-003")]["implied"] is True
    assert pairs[("DLS-FRQ-005", "DLS-FRQ-004")]["implied"] is True
    assert pairs[("DLS-FRQ-006", "DLS-FRQ-001")]["implied"] is False
    assert pairs[("DLS-FRQ-006", "DLS-FRQ-001")]["evidence"]["value"] < 35
    assert pairs[("DLS-FRQ-006", "DLS-TIM-001")]["implied"] is False
    assert pairs[("DLS-FRQ-006", "DLS-TIM-001")]["evidence"]["value"] >= 1.5
    # minimum-phase evidence too: T_U itself (4.48 %) or T_U pushed down by a low-pass overshoots > 1.5 %
    mp = pairs[("DLS-FRQ-006", "DLS-TIM-001")]["worst_minimum_phase"]
    assert mp["holds"] is False and mp["value"] >= 4.4795 - 1e-3
    # steady-state error: the bounds sit exactly on 1 %, which the strict "< 1 %" does not admit
    sse = pairs[("DLS-FRQ-006", "DLS-FRQ-002")]
    assert sse["implied"] is False
    assert sse["positive_dc_bound"]["value"] == pytest.approx(1.0, abs=1e-12)


def test_analyse_accepts_plain_objects(rig):
    """Defensive access: any objects with .id/.derived_from/.verification... (here SimpleNamespace)."""
    def req(id_, check, op, value, unit, parents=(), options=None):
        crit = SimpleNamespace(op=op, value=value, unit=unit)
        ver = SimpleNamespace(check=check, of="closed_loop", criterion=crit, options=options or {})
        return SimpleNamespace(id=id_, derived_from=tuple(parents), verification=ver)

    reqs = [req("A-1", "gain_margin", ">=", 6.0, "dB"), req("A-2", "m_circle_peak", "<=", 2.0, "dB", ["A-1"])]
    out = cons.analyse(rig, reqs)
    assert len(out) == 1 and out[0]["parent"] == "A-1" and out[0]["relation"] == "derived_from"
    assert out[0]["implied"] is False and out[0]["evidence"]["value"] == pytest.approx(5.078, abs=1e-3)


def test_qft_design_counterexamples(rig, findings):
    """DLS-QFT-001 does not imply DLS-FRQ-005/006: on the resonance rig (placed between two template
    frequencies) every QFT margin is >= 0
    (models.qft directly) while python-control's |L/(1+L)| of the same loop peaks above 2 dB; on the
    0.9 F rig |T(0)| = 0.9 |L/(1+L)|(0) falls below T_L(0) = 0.99."""
    from dlsq.models import qft

    pairs = {(f["derived"], f["parent"]): f for f in findings}
    f5, f6 = pairs[("DLS-QFT-001", "DLS-FRQ-005")], pairs[("DLS-QFT-001", "DLS-FRQ-006")]
    assert f5["implied"] is False and f6["implied"] is False
    assert f6["evidence"]["system"] == "0.9 F"
    rigs = {name: r for name, _, r in cons.qft_counterexample_rigs(rig)}
    r = rigs[f5["evidence"]["system"]]
    m = qft.nichols_margins(r)
    assert m.worst_margin_db >= 0
    L = r.controller.to_control() * models.plant_control(r.actuator, r.nominal())
    w0 = float(f5["evidence"]["system"].split("(")[1].split(" rad/s")[0])
    w = np.linspace(0.9 * w0, 1.1 * w0, 20001)     # the +/-10 % around the resonance, 1e-5 w0 spacing
    T = np.asarray(L(1j * w))
    assert np.max(20 * np.log10(np.abs(T / (1 + T)))) > 2.0
    assert f5["evidence"]["value"] == pytest.approx(np.max(20 * np.log10(np.abs(T / (1 + T)))), abs=1e-3)
    r9 = rigs["0.9 F"]
    assert qft.nichols_margins(r9).worst_margin_db >= 0
    Lc = r9.controller.to_control() * models.plant_control(r9.actuator, r9.nominal())
    t0 = r9.prefilter.dc_gain() * control.dcgain(Lc / (1 + Lc))
    assert t0 < rig.lower_bound.dc_gain()
