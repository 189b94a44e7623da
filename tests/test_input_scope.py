"""What a command reads and how a change is named (issue 32): YAML files in any letter case,
every other file of a requirement folder named, the rig's declared set as the default, a rig
field set twice refused, and ``dlsq diff`` naming every changed parameter in one unit and every
change of evidence."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from dlsq.cli import main
from dlsq.models import load_rig
from dlsq.models.errors import InputError
from dlsq.models.rig import RIGS_DIR
from dlsq.verification.record.diff import compare, format_text
from dlsq.verification.requirements import load_requirements

from fakes import PINNED_REQUIREMENTS

ROOT = Path(__file__).resolve().parents[1]
THREE = ("DLS-FRQ-003", "DLS-FRQ-004", "DLS-STB-001")


def _standalone(folder: Path, names=THREE, suffixes=(".yaml",) * 3) -> Path:
    """Copies of pinned requirements without their parent link, under the given file suffixes."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, suffix in zip(names, suffixes):
        text = (PINNED_REQUIREMENTS / f"{name}.yaml").read_text(encoding="utf-8")
        (folder / f"{name}{suffix}").write_text(text.replace("derived_from: [DLS-SYS-001]", "derived_from: []"),
                                                encoding="utf-8")
    return folder


def _user_rig(tmp_path: Path, requirements="reqs", name="my-rig.yaml") -> Path:
    text = (RIGS_DIR / "nam-hong-2002.yaml").read_text(encoding="utf-8")
    assert "\nrequirements: shipped" in text
    rig = tmp_path / name
    rig.write_text(text.replace("\nrequirements: shipped", f"\nrequirements: {requirements}"), encoding="utf-8")
    return rig


# -- YAML in any letter case, nothing skipped silently ----------------------------------------------

@pytest.mark.parametrize("suffixes", [(".YAML", ".Yml", ".yaml"), (".yAmL", ".YML", ".yml")])
def test_yaml_extensions_in_any_case_are_read(tmp_path, capsys, suffixes):
    folder = _standalone(tmp_path / "reqs", suffixes=suffixes)
    assert set(load_requirements(folder).ids) == set(THREE)
    assert main(["check", str(folder)]) == 0
    assert "ok: 3 requirement(s)" in capsys.readouterr().out
    assert main(["list", "--requirements", str(folder)]) == 0
    out = capsys.readouterr().out
    assert all(f"{i}  " in out for i in THREE)


def test_a_requirement_file_set_apart_by_its_case_is_not_lost(tmp_path):
    """The trial's false QUALIFIED: a failing requirement in ACME-GM-001.YAML was skipped."""
    folder = _standalone(tmp_path / "reqs", names=THREE[:2])
    text = (PINNED_REQUIREMENTS / "DLS-FRQ-003.yaml").read_text(encoding="utf-8")
    text = text.replace("id: DLS-FRQ-003", "id: ACME-GM-001").replace("derived_from: [DLS-SYS-001]", "derived_from: []")
    (folder / "ACME-GM-001.YAML").write_text(text, encoding="utf-8")
    reqs = load_requirements(folder)
    assert "ACME-GM-001" in reqs.ids and len(reqs) == 3
    assert any(p.endswith("ACME-GM-001.YAML") for p in reqs.files)     # part of the configuration


def test_other_files_of_a_requirement_folder_are_named_as_ignored(tmp_path, capsys):
    folder = _standalone(tmp_path / "reqs")
    (folder / "notes.txt").write_text("draft\n")
    (folder / "DLS-FRQ-009.yaml.bak").write_text("id: DLS-FRQ-009\n")
    (folder / "schema.json").write_text("{}\n")            # the published schema: a known companion
    (folder / "__init__.py").write_text("")
    warnings: list = []
    load_requirements(folder, warnings=warnings)
    ignored = sorted(Path(w.file).name for w in warnings if "ignored" in w.message)
    assert ignored == ["DLS-FRQ-009.yaml.bak", "notes.txt"]
    assert all(w.severity == "warning" for w in warnings if "ignored" in w.message)
    assert main(["check", str(folder)]) == 0
    err = capsys.readouterr().err
    assert "notes.txt" in err and "DLS-FRQ-009.yaml.bak" in err and "not a YAML file: ignored" in err
    assert "schema.json" not in err


def test_a_measured_data_file_beside_its_requirement_is_not_called_ignored(tmp_path):
    src = ROOT / "examples" / "measured"
    folder = tmp_path / "reqs"
    folder.mkdir()
    doc = (src / "requirements" / "DLS-VAL-001.yaml").read_text(encoding="utf-8")
    data_line = next(ln for ln in doc.splitlines() if "file:" in ln)
    rel = data_line.split("file:")[1].split(",")[0].strip()
    shutil.copy((src / "requirements" / rel).resolve(), folder / Path(rel).name)
    (folder / "DLS-VAL-001.yaml").write_text(doc.replace(rel, Path(rel).name), encoding="utf-8")
    (folder / "README.md").write_text("notes\n")
    warnings: list = []
    load_requirements(folder, warnings=warnings, external_ids=["DLS-SYS-001"])
    ignored = [Path(w.file).name for w in warnings if "ignored" in w.message]
    assert ignored == ["README.md"]


# -- the rig's declared requirement set is the default ----------------------------------------------

@pytest.mark.slow
def test_the_declared_set_is_the_default_for_qualify_list_and_check(tmp_path, capsys):
    _standalone(tmp_path / "reqs")
    rig = _user_rig(tmp_path)
    assert main(["list", "--rig", str(rig)]) == 0
    out, err = capsys.readouterr()
    assert sorted(ln.split()[0] for ln in out.splitlines() if ln.startswith("DLS-")) == sorted(THREE)
    assert "declares" in err
    assert main(["check", str(rig)]) == 0
    assert "ok: 3 requirement(s), 1 rig file(s) valid" in capsys.readouterr().out
    out_dir = tmp_path / "out"
    code = main(["qualify", "--rig", str(rig), "--samples", "20", "--out", str(out_dir), "--quiet"])
    stdout = capsys.readouterr().out
    assert code in (0, 1)
    overall = next(ln for ln in stdout.splitlines() if ln.startswith("Overall:"))
    assert "complete: all 3 of the rig's requirements" in overall and "partial" not in overall
    rec = json.loads((out_dir / "results.json").read_text())
    assert sorted(r["id"] for r in rec["requirements"]) == sorted(THREE)
    assert rec["requirement_set"]["partial"] is False


def test_requirements_given_still_win_over_the_declared_set(tmp_path, capsys):
    _standalone(tmp_path / "reqs")
    other = _standalone(tmp_path / "other", names=THREE[:1])
    rig = _user_rig(tmp_path)
    assert main(["list", "--rig", str(rig), "--requirements", str(other)]) == 0
    assert [ln.split()[0] for ln in capsys.readouterr().out.splitlines() if ln.startswith("DLS-")] == [THREE[0]]


# -- a rig field set twice --------------------------------------------------------------------------

@pytest.mark.parametrize("first, second", [
    ("load_actuator.rod_stiffness=1", "load_actuator.rod_stiffness=2"),
    ("load_actuator.rod_stiffness=1", "load_actuator.rod_stiffness=1"),
    ("load_actuator.rod_stiffness=1", "load_actuator.rod_stiffness.value=2"),
])
def test_a_field_set_twice_is_refused_naming_both(tmp_path, capsys, first, second):
    with pytest.raises(InputError) as exc:
        load_rig("nam-hong-2002", overrides=[first, second])
    text = str(exc.value)
    assert f"--set {first}" in text and f"--set {second}" in text
    assert main(["qualify", "--set", first, "--set", second, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "set twice" in err and first in err and second in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_distinct_fields_may_each_be_set():
    rig = load_rig("nam-hong-2002", overrides=["load_actuator.rod_stiffness=200000",
                                               "load_actuator.backup_stiffness=150000"])
    assert dict(rig.overrides) == {"load_actuator.rod_stiffness": 200000, "load_actuator.backup_stiffness": 150000}


# -- dlsq diff names every change -------------------------------------------------------------------

def _param(name, given, unit, value, internal_unit, source="s"):
    return {"name": name, "unit": unit, "given": given, "source": source, "value": value, "low": None,
            "high": None, "internal_unit": internal_unit, "overridden": False}


def _record(params=(), controller=None, samples=657, random=600, certified=True, count=16):
    req = {"id": "R-1", "title": "t", "verdict": "pass", "criterion": {"op": ">=", "value": 5, "unit": "dB"},
           "worst_case": {"value": 6.0, "margin": 1.0}, "samples_evaluated": samples, "certified": certified,
           "scope": {"nominal": True, "vertices": True, "random": random, "seed": 1}, "fingerprint": "f" * 64}
    rig = {"name": "r", "parameters": list(params),
           "controller": controller or {"name": "G", "source": "Eq. 10", "num": [2.0, 4.0], "den": [1.0, 3.0, 1.0]}}
    return {"configuration_id": "c" * 64, "overall": "qualified", "requirements": [req], "rig": rig,
            "requirement_set": {"name": "reqs", "path": "reqs", "count": count, "fingerprint": "a" * 64,
                                "partial": False, "of_declared": count}}


def test_diff_names_a_controller_gain_change():
    old = _record()
    new = _record(controller={"name": "G", "source": "Eq. 10", "num": [2.2, 4.4], "den": [1.0, 3.0, 1.0]})
    d = compare(old, new)
    (tf,) = [p for p in d["rig_parameters"] if p["name"] == "controller"]
    assert tf["coefficients"] == ["num"] and tf["value_changed"]
    text = format_text(d)
    assert "controller: static gain 4 -> 4.4; num x 1.1 (every coefficient)" in text


def test_diff_names_a_sample_count_drop_and_a_lost_certificate():
    d = compare(_record(), _record(samples=114, random=100, certified=False))
    (r,) = d["requirements"]
    fields = {e["field"]: e for e in r["evidence"]}
    assert fields["samples_evaluated"]["old"] == 657 and fields["samples_evaluated"]["new"] == 114
    assert fields["samples_evaluated"]["reduced"] and fields["scope"]["reduced"] and fields["certified"]["reduced"]
    assert d["evidence_reduced"] == ["R-1"] and r["change"] == "changed"
    text = format_text(d)
    assert "samples 657 -> 114 (less evidence)" in text and "scope random 600 -> 100 (less evidence)" in text
    assert "certified True -> False" in text and "less evidence: R-1" in text
    assert d["exit_code"] == 0             # less evidence is named; only a worse verdict is a regression


def test_diff_names_a_smaller_requirement_set():
    d = compare(_record(), _record(count=12))
    assert d["requirement_set"]["reduced"]
    assert "requirement set: reqs (16 requirements" in format_text(d) and "(less in scope)" in format_text(d)


def test_diff_compares_parameters_in_one_unit():
    kg = 2.2046226218 / 386.08858          # lbf*s^2/in per kg (models/units.py)
    same = compare(_record([_param("m", 0.06, "lbf*s^2/in", 0.06, "lbf*s^2/in")]),
                   _record([_param("m", 0.06 / kg, "kg", 0.06 / kg * kg, "lbf*s^2/in")]))
    (p,) = same["rig_parameters"]
    assert not p["value_changed"] and "value unchanged, 0.06 lbf*s^2/in (restated" in format_text(same)
    moved = compare(_record([_param("m", 0.06, "lbf*s^2/in", 0.06, "lbf*s^2/in")]),
                    _record([_param("m", 10.0, "kg", 10.0 * kg, "lbf*s^2/in")]))
    (p,) = moved["rig_parameters"]
    assert p["value_changed"] and p["unit"] == "lbf*s^2/in"
    assert p["old"] == 0.06 and p["new"] == pytest.approx(10.0 * kg, rel=1e-15)
    assert f"m: 0.06 -> {10.0 * kg:.6g} lbf*s^2/in (given 0.06 lbf*s^2/in -> 10.0 kg)" in format_text(moved)


def test_record_states_each_parameters_internal_unit():
    from dlsq.models.units import DIMENSIONS
    from dlsq.verification.record import Qualification

    rig = load_rig("nam-hong-2002")
    rows = Qualification(rig=rig, requirements=(), outcomes=(), inputs={}, software={}, configuration={},
                         vertices=[]).provenance()
    assert len(rows) == len(rig.parameters) > 20
    by_name = {p.name: p for p in rig.parameters}
    for row in rows:
        table = DIMENSIONS[by_name[row["name"]].dimension]
        assert table[row["internal_unit"]] == 1.0       # value/low/high are in it


# -- a criterion that admits what its check exists to exclude ---------------------------------------

def _stability_doc(folder: Path, op: str, value) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = (PINNED_REQUIREMENTS / "DLS-STB-001.yaml").read_text(encoding="utf-8")
    assert 'criterion: {op: "<", value: 0, unit: rad/s}' in text
    text = text.replace("derived_from: [DLS-SYS-001]", "derived_from: []").replace(
        'criterion: {op: "<", value: 0, unit: rad/s}', f'criterion: {{op: "{op}", value: {value}, unit: rad/s}}')
    (folder / "DLS-STB-001.yaml").write_text(text, encoding="utf-8")
    return folder


@pytest.mark.parametrize("op, value", [("<", 600), ("<=", "1.0e-9"), ("<", 0.5)])
def test_a_positive_stability_limit_is_refused(tmp_path, capsys, op, value):
    folder = _stability_doc(tmp_path / "reqs", op, value)
    with pytest.raises(InputError) as exc:
        load_requirements(folder)
    (issue,) = exc.value.issues
    assert issue.field == "verification.criterion.value" and issue.line == 15 and "limit <= 0 rad/s" in issue.expected
    out = tmp_path / "out"
    assert main(["qualify", "--requirements", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "outside its domain" in err and "right half-plane" in err and "Traceback" not in err
    assert not out.exists()
    assert main(["check", str(folder)]) == 2


@pytest.mark.parametrize("op, value", [("<", 0), ("<=", 0), ("<", -50)])
def test_a_stability_limit_at_or_below_zero_is_accepted(tmp_path, op, value):
    assert load_requirements(_stability_doc(tmp_path / "reqs", op, value)).ids == ("DLS-STB-001",)


def test_the_stability_limit_domain_is_in_the_schema():
    from dlsq.verification.requirements import json_schema

    (rule,) = [r for r in json_schema()["$defs"]["Verification"]["allOf"]
               if r["if"]["properties"]["check"]["const"] == "stability"]
    assert rule["then"]["properties"]["criterion"]["properties"]["value"]["maximum"] == 0
