"""The shipped rig files and the stored calibrations (models/calibration_result.json for the default
rig and its lead twin, models/calibration_on_bound.json for the on-bound pair).

These tests check the STORED fit, never refit: the rig values equal the stored values and lie in
their bounds, and the stored evidence/residuals are reproduced by evaluating the rigs as loaded.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from dlsq import models
from dlsq.verification.calibration import fit as cf

ROOT = Path(__file__).resolve().parents[1]
RESULT = json.loads((ROOT / "models" / "calibration_result.json").read_text(encoding="utf-8"))
ON_BOUND = json.loads((ROOT / "models" / "calibration_on_bound.json").read_text(encoding="utf-8"))
QFT = models.load_rig("nam-hong-2002")
LEAD = models.load_rig("nam-hong-2002-lead")


def _section(name):
    return yaml.safe_load(models.rig_path(name).read_text(encoding="utf-8"))["load_actuator"]


@pytest.mark.parametrize("base", ["nam-hong-2002", "nam-hong-2002-on-bound"])
def test_lead_twin_load_actuator_identical(base):
    assert _section(f"{base}-lead") == _section(base)
    assert models.load_rig(f"{base}-lead").actuator == models.load_rig(base).actuator


def test_rig_values_equal_stored_fit_and_lie_in_their_bounds():
    assert RESULT["tool"] == "dlsq calibrate" and RESULT["priority"] == "headline"
    for name, entry in RESULT["free_parameters"].items():
        assert getattr(QFT.actuator, name) == pytest.approx(entry["value"], rel=1e-12), name
        lo, hi = entry["bounds"]
        assert lo <= entry["value"] <= hi, name
        assert [lo, hi] == [cf.FREE[name].low, cf.FREE[name].high], name
    for name, entry in RESULT["fixed_parameters"].items():
        assert getattr(QFT.actuator, name) == entry["value"] == cf.FIXED[name][0], name


def test_on_bound_rig_keeps_the_previous_fit():
    rig = models.load_rig("nam-hong-2002-on-bound")
    for name, entry in {**ON_BOUND["free_parameters"], **ON_BOUND["solved_parameters"]}.items():
        assert getattr(rig.actuator, name) == pytest.approx(entry["value"], rel=1e-12), name
    assert rig.actuator != QFT.actuator


def test_optimiser_settings_seed_and_cost_are_recorded():
    o = RESULT["optimiser"]
    assert o["method"].startswith("scipy.optimize.differential_evolution")
    for k, v in cf.DE_SETTINGS.items():
        assert o[k] == (list(v) if isinstance(v, tuple) else v), k
    assert isinstance(o["seed"], int) and o["nfev"] > 0 and o["nit"] > 0
    assert math.isfinite(RESULT["cost"]) and RESULT["cost"] >= 0


def test_every_actuator_parameter_has_provenance():
    for p in QFT.parameters:
        assert p.unit and p.source.strip(), p.name
        if p.name.startswith("load_actuator."):
            short = p.name.split(".", 1)[1]
            if short in cf.FREE:
                b = cf.FREE[short]
                assert p.source.startswith("calibrated: dlsq calibrate"), p.name
                assert f"[{b.low:g}, {b.high:g}]" in p.source and b.reason in p.source, p.name
            else:
                assert p.source.startswith(("assumption:", "Nam & Hong 2002")), p.name


def test_actuator_can_produce_the_peak_hinge_load():
    # Sec. 2.1: 10,000 lbf peak; stall force A P_S at 3000 psi (Sec. 2.2)
    assert QFT.actuator.supply_pressure == 3000.0
    assert QFT.actuator.piston_area * 3000.0 >= 10000.0
    assert QFT.actuator.rod_stiffness == 100000.0   # Sec. 4.2, not calibrated


def test_stored_evidence_is_reproduced_by_the_rig_files():
    values = {k: getattr(QFT.actuator, k) for k in cf.FREE}
    got = cf.evaluate_values(values, rigs=(QFT, LEAD))
    assert set(got["evidence"]) == set(RESULT["evidence"])
    for k, v in RESULT["evidence"].items():
        # the bound table comes from models.qft.tracking_bound (bisected to 1e-4 dB): 5e-4 dB there
        tol = 5e-4 if k.startswith("i_") else 1e-6
        assert np.allclose(got["evidence"][k], v, rtol=1e-6, atol=tol), k
    for k, v in RESULT["residuals"].items():
        assert got["residuals"][k] == pytest.approx(v, rel=1e-6, abs=3e-3), k
    assert got["cost"] == pytest.approx(RESULT["cost"], rel=1e-5, abs=1e-3)


@pytest.mark.parametrize("rig", [QFT, LEAD], ids=["G", "K"])
def test_all_vertices_closed_loop_stable(rig):
    """Explicit: every root of den(L) + num(L) for the 8 vertices in the open left half plane."""
    for c in rig.loops(rig.box.vertices()).char_poly:
        assert np.max(np.roots(c).real) < 0


def test_stored_integrated_evidence_is_reproduced_and_holds():
    """Items (vii)/(viii), Sec. 4.2: stored on the shipped rig (its pitch law), recomputed here."""
    got = cf.integrated_evidence(QFT)
    for k, v in RESULT["integrated"].items():
        assert got[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    assert got["vii_travel_mismatch_max_pct"] < 10.0          # "almost the same distance" (DLS-SIM-005's 10 %)
    assert got["vii_spread_max_pct"] < 3.0                    # "relatively small variation" (DLS-SIM-004's 3 %)
    assert got["viii_stiffer_rod_larger_mismatch"]
