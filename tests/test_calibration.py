"""The calibration tool (dlsq.verification.calibration: evidence, fit, ``dlsq calibrate``) and the issue's
"done when" figures of the shipped rig, recomputed independently of the tool.

No refit here: the stored result is checked in tests/test_rig_files.py; the tool itself is run only
as a tiny smoke search (a couple of generations of a small population).
"""
import json
import math

import control
import numpy as np
import pytest

from dlsq import models
from dlsq.verification.calibration import evidence as cal
from dlsq.verification.calibration import fit as cf
from dlsq.models.qft import tracking_bound
from dlsq.cli import main

QFT = models.load_rig("nam-hong-2002")
LEAD = models.load_rig("nam-hong-2002-lead")


# ------------------------------------------------------------------ the evaluator against references
def test_calibration_measures_what_the_checks_qualify_against():
    """One metric kernel: on the calibrated rig the calibration's step, stability, steady-state and
    bandwidth evidence equal the registered checks' values at the same loops (bit for bit up to
    the order of the polynomial products, 1e-12)."""
    from dlsq.verification.catalog import get_check
    bounds = cal.BoundTable.build(QFT)
    ev = cal.evaluate(QFT, LEAD, cal.Candidates.from_rig(QFT, 1), bounds)
    verts = QFT.box.vertices()

    def worst(rig, name, x, **opts):
        return get_check(name)(rig, x, target="closed_loop", options=opts).values

    assert ev["iv_qft_max_overshoot_pct"][0] == pytest.approx(worst(QFT, "overshoot", verts).max(), rel=1e-12)
    assert ev["iv_qft_max_settling_s"][0] == pytest.approx(worst(QFT, "settling_time", verts).max(), rel=1e-12)
    assert ev["iv_lead_max_overshoot_pct"][0] == pytest.approx(worst(LEAD, "overshoot", verts).max(), rel=1e-12)
    assert ev["v_rightmost_pole_G"][0] == pytest.approx(worst(QFT, "stability", verts).max(), rel=1e-12)
    assert ev["vi_steady_error_G_pct"][0] == pytest.approx(worst(QFT, "steady_state_error", verts).max(),
                                                           rel=1e-9)
    mid = LEAD.nominal()[None]
    assert ev["iv_lead_mid_bandwidth_hz"][0] == pytest.approx(worst(LEAD, "bandwidth", mid)[0], rel=1e-12)
    assert ev["iv_lead_mid_overshoot_pct"][0] == pytest.approx(worst(LEAD, "overshoot", mid)[0], rel=1e-12)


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


@pytest.mark.slow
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
@pytest.mark.slow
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


@pytest.mark.slow
def test_calibrate_reports_progress_per_generation(capsys):
    import io

    from dlsq.progress import Progress
    calls = []
    cf.fit(maxiter=2, popsize=2, seed=5, progress=lambda g, n: calls.append((g, n)))
    assert calls == [(1, 2), (2, 2)]
    tty = io.StringIO()
    Progress(tty, tty=True).step("calibrate headline: generation", 2, 2)
    assert "calibrate headline: generation 2/2" in tty.getvalue() and tty.getvalue().endswith("\n")
    # --quiet: nothing on stderr
    assert main(["calibrate", "--maxiter", "1", "--popsize", "2", "--quiet"]) == 0
    assert "generation" not in capsys.readouterr().err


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
