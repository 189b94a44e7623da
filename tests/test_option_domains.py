"""Issue 19, item 1: every check option declares its domain once (``registry.Option.domain``); the
loader, the JSON Schema and the checks themselves read that one declaration, and a value outside
it is bad input (exit 2, file, line, option, value and domain), never a pass."""
from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dlsq.models import load_rig
from dlsq.models.errors import InputError
from dlsq.verification.catalog import all_checks
from dlsq.verification.engine import evaluate_requirement
from dlsq.verification.registry import Domain
from dlsq.verification.requirements import SHIPPED_REQUIREMENTS_DIR, json_schema, load_requirements

CHECKS = all_checks()


def test_every_numeric_option_declares_a_domain_holding_its_default():
    for name, spec in CHECKS.items():
        for key, opt in spec.options.items():
            if opt.type in (float, int, tuple, list):
                assert opt.domain is not None, f"{name}.{key} declares no domain"
                assert opt.problem(key, opt.default) is None, f"{name}.{key}: default outside its domain"


@pytest.mark.parametrize("domain, inside, outside", [
    (Domain(gt=0), [1e-300, 1.0, 1e300], [0.0, -1.0, -1e-300]),
    (Domain(gt=0, lt=100), [1e-9, 50.0, 99.999], [0.0, 100.0, 150.0, -5.0]),
    (Domain(ge=0, le=1), [0.0, 0.5, 1.0], [-1e-12, 1.0000001]),
    (Domain(nonzero=True), [-1.0, 1e-9], [0.0]),
    (Domain(gt=0, band=True), [(1.0, 100.0), (1e-3, 2e-3)], [(0.0, 10.0), (10.0, 10.0), (100.0, 1.0), (-1.0, 5.0),
                                                             (1.0,), "ab"]),
])
def test_domain_membership(domain, inside, outside):
    assert all(domain.contains(v) for v in inside)
    assert not any(domain.contains(v) for v in outside)


def _copy_with_options(tmp_path: Path, rid: str, options: str) -> Path:
    folder = tmp_path / "reqs"
    shutil.copytree(SHIPPED_REQUIREMENTS_DIR, folder, ignore=shutil.ignore_patterns("*.py", "*.json", "__pycache__"))
    f = folder / f"{rid}.yaml"
    lines = [ln for ln in f.read_text().splitlines() if not ln.strip().startswith("options:")]
    i = next(k for k, ln in enumerate(lines) if ln.startswith("verification:"))
    lines.insert(i + 1, f"  options: {options}")
    f.write_text("\n".join(lines) + "\n")
    return folder


def _check_id(rid: str) -> str:
    return load_requirements(SHIPPED_REQUIREMENTS_DIR).by_id[rid].verification.check


@pytest.mark.parametrize("rid, options", [
    ("DLS-FRQ-006", "{band_hz: -200}"), ("DLS-FRQ-006", "{band_hz: 0}"),
    ("DLS-FRQ-001", "{drop_db: 0}"), ("DLS-TIM-002", "{band_percent: 100}"), ("DLS-TIM-002", "{band_percent: -2}"),
])
def test_loader_refuses_a_value_outside_the_domain(tmp_path, rid, options):
    folder = _copy_with_options(tmp_path, rid, options)
    with pytest.raises(Exception) as info:
        load_requirements(folder)
    text = str(info.value)
    key = options.strip("{}").split(":")[0]
    assert f"{rid}.yaml:" in text and f"verification.options.{key}" in text and "outside its domain" in text
    assert CHECKS[_check_id(rid)].options[key].domain.text(key) in text


@pytest.mark.parametrize("command", ["check", "qualify"])
def test_cli_exit_2_names_file_line_option_value_domain(tmp_path, command):
    folder = _copy_with_options(tmp_path, "DLS-FRQ-006", "{band_hz: -200}")
    args = [str(folder)] if command == "check" else ["--requirements", str(folder), "--out", str(tmp_path / "o")]
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "dlsq", command, *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and "QUALIFIED" not in r.stdout
    assert "DLS-FRQ-006.yaml:" in r.stderr and "band_hz" in r.stderr and "-200" in r.stderr
    assert "band_hz > 0" in r.stderr
    assert time.monotonic() - t0 < 60
    assert not (tmp_path / "o").exists()


def test_schema_carries_the_domains():
    """(JSON Schema cannot say low < high of a band: the loader's test above covers that.)"""
    jsonschema = pytest.importorskip("jsonschema")
    schema = json_schema()
    doc = {"id": "DLS-X-1", "title": "t", "text": "t", "source": "s",
           "verification": {"method": "analysis", "check": "tracking_envelope", "of": "closed_loop",
                            "criterion": {"op": "<=", "value": 0, "unit": "dB"}, "options": {"band_hz": -200}}}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, schema)
    doc["verification"]["options"]["band_hz"] = 200
    jsonschema.validate(doc, schema)
    doc["verification"] = {"method": "test", "check": "measured_frf", "of": "plant",
                           "criterion": {"op": "<=", "value": 1, "unit": "dB"}, "options": {"band_hz": [0, 10]}}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, schema)


def test_engine_errors_on_an_option_outside_the_domain_or_an_empty_scope():
    """The API path around the loader: the check's own guard (same declaration) makes it an error."""
    rig = load_rig()
    req = load_requirements(SHIPPED_REQUIREMENTS_DIR).by_id["DLS-FRQ-006"]
    v = req.verification
    bad = req.model_copy(update={"verification": v.model_copy(update={"options": {**v.options, "band_hz": 0.0}})})
    out = evaluate_requirement(rig, bad, certify=False)
    assert out.verdict == "error" and "outside its domain" in out.error
    empty = v.scope.model_copy(update={"nominal": False, "vertices": False, "grid": 0, "random": 0})
    none = req.model_copy(update={"verification": v.model_copy(update={"scope": empty})})
    out = evaluate_requirement(rig, none, certify=False)
    assert out.verdict == "error" and "no samples" in out.error
    with pytest.raises(ValueError, match="outside its domain"):
        CHECKS["tracking_envelope"](rig, np.asarray([rig.box.low]), target="closed_loop", options={"band_hz": -1.0})


def test_an_empty_requirement_set_is_never_qualified():
    from dlsq.verification.engine import qualify

    with pytest.raises(ValueError, match="empty requirement set"):
        qualify(load_rig(), ())


def test_a_per_loop_option_is_checked_value_by_value_and_a_document_cannot_give_one(tmp_path):
    """The settling band may be one value per sample (the settling certificate's shrunk bands):
    every value must lie in the domain, and each sample gets its own band's value."""
    spec = all_checks()["settling_time"]
    rig = load_rig()
    x = np.asarray([rig.nominal(), rig.box.low_array])
    with pytest.raises(ValueError, match=r"band_percent=150.0 outside its domain"):
        spec(rig, x, target="closed_loop", options={"band_percent": np.array([2.0, 150.0])})
    both = spec(rig, x, target="closed_loop", options={"band_percent": np.array([2.0, 5.0])}).values
    one = [spec(rig, x[i:i + 1], target="closed_loop", options={"band_percent": b}).values[0]
           for i, b in enumerate((2.0, 5.0))]
    assert both.tolist() == one
    assert not all_checks()["bandwidth"].options["drop_db"].per_loop     # only the declared ones
    reqs = tmp_path / "requirements"
    shutil.copytree(SHIPPED_REQUIREMENTS_DIR, reqs)
    doc = reqs / "DLS-TIM-002.yaml"
    src = doc.read_text(encoding="utf-8")
    assert "band_percent: 2.0" in src
    doc.write_text(src.replace("band_percent: 2.0", "band_percent: [2.0, 5.0]"), encoding="utf-8")
    with pytest.raises(InputError) as err:                  # a document's option is one number
        load_requirements(reqs)
    assert any("band_percent" in i.field and i.expected == "a finite number" for i in err.value.issues)
