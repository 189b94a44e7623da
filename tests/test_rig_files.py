"""The shipped rig files and the stored calibration result (models/calibration_result.json).

These tests check the STORED fit, never refit: the rig values equal the stored values, and the
stored evidence/residuals are reproduced by evaluating the rigs as loaded.
"""
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from dlsq import models

ROOT = Path(__file__).resolve().parents[1]
RESULT = json.loads((ROOT / "models" / "calibration_result.json").read_text(encoding="utf-8"))
QFT = models.load_rig("nam-hong-2002")
LEAD = models.load_rig("nam-hong-2002-lead")


def _calibrate_module():
    spec = importlib.util.spec_from_file_location("calibrate", ROOT / "scripts" / "calibrate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _section(name):
    return yaml.safe_load(models.rig_path(name).read_text(encoding="utf-8"))["load_actuator"]


def test_lead_rig_load_actuator_identical_to_default():
    assert _section("nam-hong-2002-lead") == _section("nam-hong-2002")
    assert LEAD.actuator == QFT.actuator


def test_rig_values_equal_stored_fit():
    stored = {**RESULT["free_parameters"], **RESULT["solved_parameters"]}
    for name, entry in stored.items():
        # the files hold the rounded values the script stored: equal to rel 1e-12
        assert getattr(QFT.actuator, name) == pytest.approx(entry["value"], rel=1e-12), name
        lo, hi = entry.get("bounds", (None, None))
        if lo is not None:
            assert lo <= entry["value"] <= hi, name


def test_every_actuator_parameter_has_provenance():
    for p in QFT.parameters:
        assert p.unit and p.source.strip(), p.name
        if p.name.startswith("load_actuator."):
            short = p.name.split(".", 1)[1]
            if short in RESULT["free_parameters"] or short in RESULT["solved_parameters"]:
                assert p.source.startswith("calibrated: scripts/calibrate.py"), p.name
            else:
                assert p.source.startswith(("assumption:", "Nam & Hong 2002")), p.name


def test_actuator_can_produce_the_peak_hinge_load():
    # Sec. 2.1: 10,000 lbf peak; stall force A P_S at 3000 psi (Sec. 2.2)
    assert QFT.actuator.supply_pressure == 3000.0
    assert QFT.actuator.piston_area * 3000.0 >= 10000.0
    assert QFT.actuator.rod_stiffness == 100000.0   # Sec. 4.2, not calibrated


def test_stored_evidence_is_reproduced_by_the_rig_files():
    cal = _calibrate_module()
    ev = cal.evidence(QFT, LEAD)
    assert set(ev) == set(RESULT["evidence"])
    for k, v in RESULT["evidence"].items():
        # deterministic evaluation of the same model: equal to 1e-6 (relative, or absolute near 0);
        # item a's bound comes from models.qft.tracking_bound, bisected to 1e-4 dB, so a change of
        # that search may move it by that much: 5e-4 dB there
        tol = 5e-4 if k.startswith("a_") else 1e-6
        assert ev[k] == pytest.approx(v, rel=1e-6, abs=tol), k
    res = cal.residuals(ev)
    for k, v in RESULT["residuals"].items():
        assert res[k] == pytest.approx(v, rel=1e-6, abs=5e-3 if k == "a" else 1e-6), k
    assert cal.objective_value(res) == pytest.approx(RESULT["objective"], rel=1e-6, abs=1e-4)


def test_item_a_nominal_loop_on_its_10_rad_s_bound():
    """Independent of the script: L0 = G P0 at 10 rad/s against models.qft.tracking_bound (1e-3 dB)."""
    from dlsq.models.qft import tracking_bound

    l0 = QFT.frequency_response(QFT.nominal()[None], [10.0]).open_loop[0, 0]
    bound = float(np.asarray(tracking_bound(QFT, 10.0, [math.degrees(np.angle(l0))]))[0])
    assert 20 * math.log10(abs(l0)) == pytest.approx(bound, abs=1e-3)


@pytest.mark.parametrize("rig", [QFT, LEAD], ids=["G", "K"])
def test_item_b_all_vertices_closed_loop_stable(rig):
    """Explicit: every root of den(L) + num(L) for the 8 vertices in the open left half plane."""
    for c in rig.loops(rig.box.vertices()).char_poly:
        assert np.max(np.roots(c).real) < 0
