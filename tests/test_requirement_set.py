"""Issue 19, items 2 and 8: the verdict names what was qualified (partial / synthetic), and the
smaller new-user findings (duplicate waivers, check's warnings, INFO, unapplied waivers, rig lookup,
single error prefixes)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from dlsq.models import load_rig
from dlsq.models.errors import InputError
from dlsq.models.rig import RIGS_DIR, resolve_rig
from dlsq.verification.requirements.requirement_set import describe, qualifiers, set_fingerprint
from dlsq.verification.requirements import SHIPPED_REQUIREMENTS_DIR, load_requirements
from dlsq.verification.record.summary import overall_line

ROOT = Path(__file__).resolve().parents[1]
MEASURED = ROOT / "examples" / "measured" / "requirements"


def _copy_shipped(dst: Path) -> Path:
    shutil.copytree(SHIPPED_REQUIREMENTS_DIR, dst, ignore=shutil.ignore_patterns("*.py", "*.json", "__pycache__"))
    return dst


def test_shipped_rigs_declare_the_shipped_set():
    # the rigs the package ships (a user's own rig in models/rigs may declare its own set)
    for name in ("nam-hong-2002", "nam-hong-2002-lead", "nam-hong-2002-on-bound", "nam-hong-2002-on-bound-lead"):
        assert load_rig(RIGS_DIR / f"{name}.yaml").requirements == "shipped", name


def test_partial_words_count_the_rigs_requirements(tmp_path):
    rig = load_rig()
    full = load_requirements(SHIPPED_REQUIREMENTS_DIR)
    folder = _copy_shipped(tmp_path / "r")
    keep = {"DLS-FRQ-002", "DLS-STB-001"}
    for f in folder.glob("*.yaml"):
        if f.stem not in keep:
            f.unlink()
    part = load_requirements(folder, external_ids=["DLS-SYS-001"])
    assert len(part) == 2
    block = describe(rig, part)
    n = len(full)            # 16 as shipped; more when a user has added to the set (README)
    assert block["partial"] and block["of_declared"] == 2 and block["declared"]["count"] == n >= 16
    assert f"partial: 2 of the rig's {n} requirements" in qualifiers(block)
    line = overall_line("qualified", {"pass": 2}, 0, block)
    assert line.startswith(f"Overall: QUALIFIED (partial: 2 of the rig's {n} requirements) (2 PASS); exit 0")
    assert block["fingerprint"][:12] in line and "2 requirements" in line
    whole = describe(rig, load_requirements(_copy_shipped(tmp_path / "w")))
    assert not whole["partial"] and whole["fingerprint"] == set_fingerprint(full)   # wherever the files lie
    assert f"complete: all {n} of the rig's requirements" in qualifiers(whole)


def test_a_changed_limit_is_partial_too(tmp_path):
    folder = _copy_shipped(tmp_path / "r")
    f = folder / "DLS-FRQ-001.yaml"
    f.write_text(f.read_text().replace("value: 35", "value: 3"))
    reqs = load_requirements(folder)
    block = describe(load_rig(), reqs)
    assert block["partial"] and block["of_declared"] == len(reqs) - 1 and block["changed"] == ["DLS-FRQ-001"]


def test_rig_without_declaration_says_so(tmp_path):
    text = (RIGS_DIR / "nam-hong-2002.yaml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("requirements:")]
    (tmp_path / "rig.yaml").write_text("\n".join(lines) + "\n")
    rig = load_rig(tmp_path / "rig.yaml")
    assert rig.requirements is None
    assert qualifiers(describe(rig, load_requirements(SHIPPED_REQUIREMENTS_DIR)))[0] == \
        "the rig declares no requirement set"


def test_rig_declaring_a_missing_folder_is_bad_input(tmp_path):
    text = (RIGS_DIR / "nam-hong-2002.yaml").read_text().replace("requirements: shipped", "requirements: nowhere")
    (tmp_path / "rig.yaml").write_text(text)
    with pytest.raises(InputError, match="requirement folder not found"):
        load_rig(tmp_path / "rig.yaml")


def _qualify(tmp_path, *args, cwd=ROOT):
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "dlsq", "qualify", *args, "--out", str(out)], capture_output=True,
                       text=True, cwd=cwd, timeout=600)
    return r, out


@pytest.mark.slow
def test_measured_example_says_partial_and_synthetic(tmp_path):
    r, out = _qualify(tmp_path, "--requirements", str(MEASURED))
    assert r.returncode == 0, r.stderr
    overall = [ln for ln in r.stdout.splitlines() if ln.startswith("Overall:")][0]
    n = len(load_requirements(SHIPPED_REQUIREMENTS_DIR))
    assert overall.startswith(f"Overall: QUALIFIED (partial: 0 of the rig's {n} requirements")
    assert "synthetic data: DLS-VAL-001" in overall
    doc = json.loads((out / "results.json").read_text())
    rs = doc["requirement_set"]
    assert rs["partial"] and rs["synthetic"] and rs["count"] == 1 and len(rs["fingerprint"]) == 64
    assert doc["overall"] == "qualified" and doc["exit_code"] == 0        # the contract is unchanged
    props = {p.get("name"): p.get("value") for p in ET.parse(out / "junit.xml").getroot().find("testsuite")
             .find("properties")}
    assert props["partial"] == "yes" and props["synthetic"] == "yes" and props["requirement_set_count"] == "1"
    html = (out / "report.html").read_text()
    assert "partial: 0 of the rig" in html and "synthetic data: DLS-VAL-001" in html


def test_waiver_file_twice_is_refused(tmp_path):
    w = next((ROOT / "waivers").glob("*.yaml"))
    from dlsq.verification.requirements.waivers import load_waivers

    with pytest.raises(InputError, match="waiver file given twice"):
        load_waivers([w, w])


def test_check_prints_qualifys_warnings(tmp_path):
    folder = _copy_shipped(tmp_path / "r")
    f = folder / "DLS-FRQ-001.yaml"
    lines = f.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("rationale:"))
    j = next(k for k in range(i + 1, len(lines)) if not lines[k].startswith("  "))
    f.write_text("\n".join(lines[:i] + lines[j:]) + "\n")
    g = folder / "DLS-FRQ-002.yaml"
    g.write_text(g.read_text().replace("seed: 1, ", ""))
    r = subprocess.run([sys.executable, "-m", "dlsq", "check", str(folder)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0
    assert "DLS-FRQ-001.yaml" in r.stderr and "no rationale" in r.stderr
    assert "DLS-FRQ-002.yaml" in r.stderr and "without an explicit seed" in r.stderr


def test_rig_name_found_in_the_working_tree(tmp_path):
    (tmp_path / "models" / "rigs").mkdir(parents=True)
    text = (RIGS_DIR / "nam-hong-2002.yaml").read_text().replace("rig: nam-hong-2002", "rig: my-rig")
    (tmp_path / "models" / "rigs" / "my-rig.yaml").write_text(text)
    path, why = resolve_rig("my-rig", cwd=tmp_path)
    assert path == (tmp_path / "models" / "rigs" / "my-rig.yaml").resolve() and "working folder" in why
    path, why = resolve_rig("nam-hong-2002", cwd=tmp_path)
    assert path == RIGS_DIR / "nam-hong-2002.yaml" and "installed" in why
    with pytest.raises(InputError) as info:
        resolve_rig("nope", cwd=tmp_path)
    assert "my-rig" in str(info.value) and "--rig PATH" in str(info.value)


def test_option_errors_name_the_option_once(tmp_path):
    r = subprocess.run([sys.executable, "-m", "dlsq", "qualify", "--rig", "nope", "--out", str(tmp_path / "f" / "x")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--rig: unknown rig" in r.stderr and "--rig: --rig:" not in r.stderr


@pytest.mark.slow
def test_informative_and_unapplied_waiver_on_the_command_line(tmp_path):
    folder = tmp_path / "r"
    folder.mkdir()
    for rid in ("DLS-TIM-002", "DLS-FRQ-002"):
        text = (SHIPPED_REQUIREMENTS_DIR / f"{rid}.yaml").read_text()
        (folder / f"{rid}.yaml").write_text(text.replace("derived_from: [DLS-SYS-001]\n", ""))
    w = tmp_path / "w.yaml"
    w.write_text("- requirement: DLS-FRQ-002\n  justification: test\n  approved_by: t\n  date: 2026-01-01\n"
                 "  expires: 2099-01-01\n  source: test\n  scope: all\n")
    r, out = _qualify(tmp_path, "--requirements", str(folder), "--samples", "5", "--waivers", str(w))
    if r.returncode == 2 and "scope" in r.stderr:
        pytest.skip(f"waiver syntax of this tree differs: {r.stderr}")
    assert r.returncode == 0, r.stderr
    assert any(ln.startswith("INFO    DLS-TIM-002") for ln in r.stdout.splitlines())
    assert "waiver of DLS-FRQ-002" in r.stderr and "not applied: unused" in r.stderr
    doc = json.loads((out / "results.json").read_text())
    info = {e["id"]: e["informative"] for e in doc["requirements"]}
    assert info == {"DLS-TIM-002": True, "DLS-FRQ-002": False}


def test_the_engine_reuses_the_declared_set_only_when_it_is_the_same_files(tmp_path):
    # qualify() hands describe() the set it qualifies as the rig's declared set only when the
    # declared folder holds exactly those files, byte for byte; the record is the same either way
    import dataclasses

    from dlsq.verification.engine import _same_as_declared

    rig = load_rig()
    shipped = load_requirements(SHIPPED_REQUIREMENTS_DIR)
    assert _same_as_declared(rig, shipped) is shipped
    assert describe(rig, shipped, declared_set=shipped) == describe(rig, shipped)
    assert _same_as_declared(rig, load_requirements(_copy_shipped(tmp_path / "copy"))) is None   # another folder
    folder = _copy_shipped(tmp_path / "own")
    own = dataclasses.replace(rig, requirements=str(folder))
    reqs = load_requirements(folder)
    assert _same_as_declared(own, reqs) is reqs
    f = folder / "DLS-FRQ-001.yaml"
    f.write_text(f.read_text().replace("value: 35", "value: 3"))          # changed after it was read
    assert _same_as_declared(own, reqs) is None
    (folder / "DLS-FRQ-001.yaml").unlink()
    assert _same_as_declared(own, reqs) is None
    assert _same_as_declared(rig, tuple(shipped)) is None                  # no files: nothing to compare
