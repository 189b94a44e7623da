"""End to end: ``dlsq qualify`` on the default rig and the repository's requirements, real checks.

No verdict is hard-coded (the model calibration is someone else's and may change): the test
asserts the results.json contract, that the exit code is what the verdicts imply, that every
failing requirement names a worst sample, and that the recorded vertex coefficients reproduce the
rig's frequency response when evaluated independently by python-control.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from dlsq.models import load_rig
from dlsq.cli import main

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = 20


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One qualification through ``main`` in-process (the subprocess entry point is exercised by
    test_cli.py; a second interpreter start would double this module's time)."""
    out = tmp_path_factory.mktemp("e2e") / "qualification"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["qualify", "--samples", str(SAMPLES), "--seed", "7", "--out", str(out)])
    proc = types.SimpleNamespace(returncode=code, stdout=stdout.getvalue(), stderr=stderr.getvalue())
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr
    return proc, out, json.loads((out / "results.json").read_text())


@pytest.mark.slow
def test_exit_code_follows_verdicts(run):
    proc, out, res = run
    verdicts = [r["verdict"] for r in res["requirements"]]
    assert set(verdicts) <= {"pass", "fail", "waived", "error"}
    expected = 1 if {"fail", "error"} & set(verdicts) else 0
    assert proc.returncode == expected == res["exit_code"]
    assert ("Overall: NOT QUALIFIED" in proc.stdout) == (expected == 1)
    for r in res["requirements"]:     # an informative requirement's pass is shown as INFO
        word = "INFO" if r["verdict"] == "pass" and r.get("informative") else r["verdict"].upper()
        assert f"{word:<7} {r['id']}" in proc.stdout


def test_results_contract(run):
    _, out, res = run
    assert {"rig", "inputs", "software", "requirements", "vertices", "configuration", "consistency",
            "evidence"} <= set(res)
    assert res["rig"]["name"] == "nam-hong-2002"
    assert res["configuration"]["samples"] == SAMPLES and res["configuration"]["seed"] == 7
    for key in ("python", "numpy", "scipy", "control", "pydantic", "yaml", "jinja2", "mpmath", "flint", "dlsq"):
        assert key in res["software"]
    rig_file = ROOT / "models" / "rigs" / "nam-hong-2002.yaml"
    assert res["inputs"]["models/rigs/nam-hong-2002.yaml"] == hashlib.sha256(rig_file.read_bytes()).hexdigest()
    for p in (ROOT / "requirements").glob("*.yaml"):
        assert res["inputs"][f"requirements/{p.name}"] == hashlib.sha256(p.read_bytes()).hexdigest()
    ids = [r["id"] for r in res["requirements"]]
    assert ids[0] == "DLS-SYS-001" and "DLS-FRQ-001" in ids and len(ids) == len(set(ids))
    for r in res["requirements"]:
        assert {"id", "title", "verdict", "check", "criterion", "worst_case", "samples_evaluated"} <= set(r)
        assert set(r["criterion"]) == {"op", "value", "unit"}
        if r["check"] != "decomposition" and r["verdict"] != "error":
            assert {"value", "margin", "sample", "frequency_rad_s"} <= set(r["worst_case"])
            assert r["samples_evaluated"] >= 1
        if r["verdict"] == "fail" and r["check"] != "decomposition":
            assert len(r["worst_case"]["sample"]) == 3 and "worst sample" in r["message"]
            assert r["id"] in r["message"]
    for name, sha in res["outputs"].items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == sha


def test_junit_has_one_case_per_requirement(run):
    _, out, res = run
    cases = list(ET.parse(out / "junit.xml").getroot().iter("testcase"))
    assert len(cases) == len(res["requirements"])
    for case, r in zip(cases, res["requirements"]):
        props = {p.get("name"): p.get("value") for p in case.iter("property")}
        assert props["id"] == r["id"] and props["verdict"] == r["verdict"]
        assert (case.find("failure") is not None) == (r["verdict"] == "fail")


def test_vertex_coefficients_reproduce_rig_response(run):
    """python-control on the JSON coefficients vs the rig's factor-wise response (rtol 1e-6)."""
    import control

    _, _, res = run
    rig = load_rig()
    assert len(res["vertices"]) == 8
    vx = np.array([[v["parameters_internal"][k] for k in ("flow_gain", "natural_frequency", "damping")]
                   for v in res["vertices"]])
    np.testing.assert_allclose(vx, rig.box.vertices(), rtol=1e-12)
    w = np.logspace(0, 4, 40)
    fr = rig.frequency_response(vx, w)
    for i, v in enumerate(res["vertices"]):
        for key, ref in (("open_loop", fr.open_loop[i]), ("closed_loop", fr.closed_loop[i])):
            tf = control.tf(v[key]["num"], v[key]["den"])
            np.testing.assert_allclose(tf(1j * w), ref, rtol=1e-6)
