"""The calibration tool (dlsq.models.calibration, calibration_fit, ``dlsq calibrate``) and the issue's
"done when" figures of the shipped rig, recomputed independently of the tool.

No refit here: the stored result is checked in tests/test_rig_files.py; the tool itself is run only
as a tiny smoke search (a couple of generations of a small population).
"""
import json
import math

import control
import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq import models
from dlsq.models import calibration as cal
from dlsq.models import calibration_fit as cf
from dlsq.models.qft import tracking_bound
from dlsq.verification.cli import main

QFT = models.load_rig("nam-hong-2002")
LEAD = models.load_rig("nam-hong-2002-lead")


# ------------------------------------------------------------------ the evaluator against references
@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(5.0, 3000.0), st.floats(0.05, 0.95)), min_size=1, max_size=3,
                unique_by=lambda m: round(math.log(m[0]), 1)),
       st.lists(st.floats(2.0, 5000.0), min_size=0, max_size=2, unique_by=lambda p: round(math.log(p), 1)),
       st.lists(st.floats(-0.9, 0.9), min_size=0, max_size=2))
def test_step_response_is_the_exact_modal_sum(modes, real_poles, zeros_rel):
    """Random stable loops unlike ours (distinct complex pairs w, zeta; distinct real poles; real zeros)
    against matrix exponentials.  The modal sum assumes simple poles (a repeated pole of a candidate
    has measure zero in the search)."""
    den = np.array([1.0])
    for w, z in modes:
        den = np.polymul(den, [1.0, 2 * z * w, w * w])
    for p in real_poles:
        den = np.polymul(den, [1.0, 1.01 * p])
    num = np.array([1.0])
    for r in zeros_rel:
        num = np.polymul(num, [1.0, (1 + r) * 100.0])
    num = num * den[-1] / num[-1]
    y, dc, _ = cal.step_response(num[None], den[None])
    # reference: the exact partial-fraction sum over the poles the test constructed, in 40-digit
    # arithmetic (mpmath).  A matrix exponential of the companion realisation is not accurate enough
    # here: for a pole spread of 2 to 4,700 rad/s it is off by 1e-4 of the step (Hypothesis found one).
    mpmath.mp.dps = 40
    poles = [complex(-z * w, s_ * w * math.sqrt(1 - z * z)) for w, z in modes for s_ in (1.0, -1.0)]
    poles += [complex(-1.01 * p, 0.0) for p in real_poles]
    pk = [mpmath.mpc(p.real, p.imag) for p in poles]

    def n_at(x):
        return mpmath.polyval([mpmath.mpf(float(v)) for v in num], x)

    k = mpmath.mpf(float(den[0]))
    res = []
    for i, p in enumerate(pk):
        d_prime = k
        for j, q in enumerate(pk):
            if j != i:
                d_prime *= p - q
        res.append(n_at(p) / (p * d_prime))
    dc0 = n_at(0) / mpmath.polyval([mpmath.mpf(float(v)) for v in den], 0)
    idx = np.unique(np.linspace(0, cal.STEP_T.size - 1, 40).astype(int))
    ref = np.array([float(mpmath.re(dc0 + sum(r * mpmath.exp(p * mpmath.mpf(float(t))) for r, p in zip(res, pk))))
                    for t in cal.STEP_T[idx]])
    y = y[:, idx]
    assert dc[0] == pytest.approx(1.0)
    scale = max(1.0, np.abs(ref).max())
    # 1e-4 of the step = 0.01 percentage points of overshoot: the companion roots of a wide pole spread
    # (2 to 3000 rad/s) and nearby modes' residues cancel in the
    # modal sum (a few digits lost), the running products accumulate ~1e-13 per step
    assert np.max(np.abs(y[0] - ref)) <= 1e-4 * scale


def test_step_metrics_on_a_second_order_loop():
    """Overshoot exp(-pi zeta/sqrt(1-zeta^2)) and the 2 % settling of a textbook second-order step."""
    w, z = 200.0, 0.4
    y, dc, _ = cal.step_response(np.array([[w * w]]), np.array([[1.0, 2 * z * w, w * w]]))
    over, settle, settled = cal.step_metrics(y, dc)
    assert over[0] == pytest.approx(100 * math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-4)
    ref = control.step_info(control.tf([w * w], [1, 2 * z * w, w * w]), T=np.linspace(0, 0.4, 40001),
                            SettlingTimeThreshold=0.02)
    assert settle[0] == pytest.approx(ref["SettlingTime"], abs=5e-4) and settled[0]


def test_tracking_bound_depends_on_eq7_only():
    """The bound is set by the relative template P_i/P_0: another actuator gives the same bound."""
    other = QFT.with_actuator(surface_mass=2.0, backup_stiffness=5e4, amplifier_gain=7.0)
    ph = np.array([-200.0, -120.0, -60.0])
    for w in (17.5, 293.2):
        assert np.allclose(tracking_bound(QFT, w, ph), tracking_bound(other, w, ph), atol=1e-9)


def test_bound_table_interpolates_the_direct_bound():
    table = cal.BoundTable.build(QFT)
    rng = np.random.default_rng(3)
    ph = rng.uniform(-300.0, -20.0, 12)
    for k, w in enumerate(cal.TRACKING_FREQS):
        assert np.max(np.abs(table.at(k, ph) - tracking_bound(QFT, w, ph))) < 0.1, w


def test_evaluate_matches_the_rig_loops():
    """Vectorised plant/closed loop of the evaluator = models.load_actuator/loop for the same values."""
    cand = cal.Candidates.from_rig(QFT, 1)
    w = np.geomspace(1.0, 1e4, 50)
    fq, num, den = cal._fq(QFT, cand, 1j * w)
    assert np.allclose(fq[0], QFT.actuator.force_per_flow_freqresp(w), rtol=1e-12)
    tn, td, ch = cal._closed_loop(QFT, cand, QFT.box.vertices())
    lp = QFT.loops(QFT.box.vertices())
    assert np.allclose(tn, lp.closed_num, rtol=1e-12) and np.allclose(td, lp.closed_den, rtol=1e-12)


def test_residual_sources_and_scales_are_stated():
    for name, (paper, scale, fn) in cal.RESIDUALS.items():
        assert paper.startswith("Sec.") and scale and callable(fn), name


# ------------------------------------------------------------------ "done when", independently
def _db(x):
    return 20 * np.log10(np.abs(x))


def test_nominal_loop_within_1_db_of_or_above_every_tracking_bound():
    for w in cal.TRACKING_FREQS:
        l0 = QFT.frequency_response(QFT.nominal()[None], [w]).open_loop[0, 0]
        b = float(tracking_bound(QFT, w, [math.degrees(np.angle(l0))])[0])
        assert _db(l0) - b >= -1.0, w


def test_extreme_closed_loops_within_1_db_of_the_bounds_below_200_hz():
    w = 2 * np.pi * np.geomspace(0.01, 200.0, 20001)
    t = _db(QFT.frequency_response(QFT.box.vertices(), w).closed_loop)
    exc = np.maximum(t - _db(QFT.upper_bound.freqresp(w)), _db(QFT.lower_bound.freqresp(w)) - t)
    assert exc.max() <= 1.0


def _tf(loops, i):
    return control.tf(loops.closed_num[i], loops.closed_den[i])


def test_lead_meets_the_specs_on_its_mid_plant():
    lp = LEAD.loops(LEAD.nominal()[None])
    T = _tf(lp, 0)
    assert control.bandwidth(T) / (2 * np.pi) >= 35.0
    info = control.step_info(T, T=np.linspace(0, 0.4, 40001))
    assert info["Overshoot"] < 1.5
    assert abs(1 - control.dcgain(T)) < 0.01


def test_lead_spreads_far_more_than_qft_over_the_8_cases():
    t = np.linspace(0, 0.4, 40001)
    out = {}
    for name, rig in (("G", QFT), ("K", LEAD)):
        lp = rig.loops(rig.box.vertices())
        infos = [control.step_info(_tf(lp, i), T=t, SettlingTimeThreshold=0.02) for i in range(8)]
        out[name] = (max(i["Overshoot"] for i in infos), max(i["SettlingTime"] for i in infos))
    assert out["K"][0] >= out["G"][0] + 3.0
    assert out["K"][1] > out["G"][1]


@pytest.mark.parametrize("rig", [QFT, LEAD], ids=["G", "K"])
def test_steady_state_error_below_1_pct_on_every_vertex(rig):
    lp = rig.loops(rig.box.vertices())
    err = np.abs(1 - lp.closed_num[:, -1] / lp.closed_den[:, -1])
    assert err.max() < 0.01


# ------------------------------------------------------------------ the tool
def test_calibrate_smoke_run_is_deterministic_and_records_its_settings(tmp_path):
    outs = []
    for k in range(2):
        p = tmp_path / f"r{k}.json"
        assert main(["calibrate", "--maxiter", "2", "--popsize", "2", "--seed", "5", "--out", str(p)]) == 0
        outs.append(json.loads(p.read_text()))
    assert outs[0]["free_parameters"] == outs[1]["free_parameters"]
    o = outs[0]["optimiser"]
    assert o["seed"] == 5 and o["maxiter"] == 2 and o["popsize"] == 2 and o["updating"] == "deferred"
    assert set(outs[0]["residuals"]) == set(cal.RESIDUALS)
    for name, e in outs[0]["free_parameters"].items():
        assert cf.FREE[name].low <= e["value"] <= cf.FREE[name].high


def test_calibrate_evaluate_prints_every_residual(capsys):
    assert main(["calibrate", "--evaluate", "nam-hong-2002"]) == 0
    text = capsys.readouterr().out
    for name in cal.RESIDUALS:
        assert name in text


@pytest.mark.parametrize("argv", [["calibrate", "--write-rigs", "--priority", "equal"],
                                  ["calibrate", "--evaluate", "no-such-rig"],
                                  ["calibrate", "--priority", "nonsense"],
                                  ["calibrate", "--maxiter", "0"],
                                  ["calibrate", "--bound", "surface_mass=5,1"],
                                  ["calibrate", "--bound", "piston_area=1,2"],
                                  ["calibrate", "--bound", "surface_mass=0.1,5", "--write-rigs"]])
def test_calibrate_bad_input_exit_2(argv, capsys):
    assert main(argv) == 2
    assert "Traceback" not in capsys.readouterr().err
