"""Configuration identity (issue 13): configuration_id, per-input version state, requirement
fingerprints, overrides in the provenance table, and the one summary formatter."""
from __future__ import annotations

import ast
import dataclasses
import datetime as dt
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from dlsq.models import load_rig
from dlsq.verification.record import identity
from dlsq.verification.engine import qualify
from dlsq.verification.record.junit import junit_xml
from dlsq.verification.record import OVERRIDE_SOURCE
from dlsq.verification.requirements import load_requirements
from dlsq.verification.record.summary import VERDICT_WORDS, detail, message, summary_line
from fakes import good_doc, write_req

ROOT = Path(__file__).resolve().parent.parent
SYS = "id: DLS-SYS-001\ntitle: System\ntext: T\nsource: s\nverification: {method: decomposition}\n"


def _folder(tmp_path, **over):
    folder = tmp_path / "reqs"
    write_req(folder, "DLS-SYS-001.yaml", SYS)
    write_req(folder, "DLS-TST-001.yaml", good_doc(derived="[DLS-SYS-001]", **over))
    return folder


def _q(folder, rig=None, **kw):
    return qualify(rig or load_rig(), load_requirements(folder), **kw)


def test_same_inputs_same_id_and_every_input_changes_it(tmp_path, fake_checks, stub_slow):
    folder = _folder(tmp_path, scope="{nominal: true, vertices: true, random: 4, seed: 1}")
    base = _q(folder, samples=None)
    assert len(base.configuration_id) == 64 and int(base.configuration_id, 16) >= 0
    assert _q(folder).configuration_id == base.configuration_id           # a second run: same ID
    others = {
        "--set": _q(folder, rig=load_rig(overrides=("load_actuator.rod_stiffness=200000",))),
        "--samples": _q(folder, samples=5),
        "--seed": _q(folder, seed=9),
    }
    write_req(folder, "DLS-TST-001.yaml", good_doc(derived="[DLS-SYS-001]", value=21))
    others["requirement file"] = _q(folder)
    ids = {k: q.configuration_id for k, q in others.items()}
    assert base.configuration_id not in ids.values() and len(set(ids.values())) == len(ids), ids


def test_id_ignores_timestamps_and_folder_but_not_waiver_or_data_files(tmp_path, fake_checks, stub_slow, monkeypatch):
    folder = _folder(tmp_path)
    base = _q(folder)
    moved = tmp_path / "elsewhere" / "reqs"
    shutil.copytree(folder, moved)
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert _q(moved, today=dt.date(2031, 1, 1)).configuration_id == base.configuration_id
    assert _q(moved, extra_inputs={"w.yaml": "a" * 64}).configuration_id != base.configuration_id
    reqs = load_requirements(moved)
    with_data = dataclasses.replace(reqs, data_files={"frf.csv": "b" * 64})
    q = qualify(load_rig(), with_data)
    assert q.configuration_id != base.configuration_id and q.inputs["frf.csv"] == "b" * 64
    assert ["data", "frf.csv", "b" * 64] in q.identity["files"]


def _git(repo, *args):
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True,
                   env={"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
                        "GIT_COMMITTER_EMAIL": "t@t", "HOME": str(repo), "PATH": "/usr/bin:/bin"})


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_input_version_states(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    for name in ("clean.yaml", "modified.yaml"):
        (repo / name).write_text("a: 1\n")
    _git(repo, "add", ".")
    _git(repo, "commit", "-q", "-m", "x")
    (repo / "modified.yaml").write_text("a: 2\n")
    (repo / "new.yaml").write_text("a: 3\n")
    outside = tmp_path / "outside.yaml"
    outside.write_text("a: 4\n")
    paths = [str(repo / n) for n in ("clean.yaml", "modified.yaml", "new.yaml")] + [str(outside)]
    v = identity.input_versions(paths)
    assert [v[p]["state"] for p in paths] == ["tracked-clean", "modified", "untracked", "outside any repository"]
    assert v[paths[0]]["repository"] == str(repo.resolve()) and len(v[paths[0]]["commit"]) == 40
    assert not identity.run_is_dirty({paths[0]: v[paths[0]]}) and identity.run_is_dirty(v)


def test_untracked_requirements_make_the_run_dirty(tmp_path, fake_checks, stub_slow):
    q = _q(_folder(tmp_path))                        # tmp files: outside any repository
    assert q.dirty and q.configuration["git_dirty"] is True
    assert {v["state"] for v in q.input_versions.values()} >= {"outside any repository"}
    rig_entry = q.input_versions[identity.relpath(q.rig.file)]
    assert rig_entry["state"] in identity.VERSION_STATES
    doc = q.to_json()
    assert list(doc)[0] == "configuration_id" and doc["dirty"] is True


def test_fingerprint_normalises_layout_and_sees_content(tmp_path, fake_checks):
    def fp(text, name="DLS-TST-001"):
        folder = tmp_path / f"f{abs(hash(text))}"
        write_req(folder, f"{name}.yaml", text)
        return identity.fingerprint(load_requirements(folder).by_id[name])

    doc = good_doc()
    base = fp(doc)
    assert len(base) == 64
    folded = doc.replace("text: The thing shall do it.", "text: >-\n  The thing shall\n  do it.")
    assert fp(folded) == base                                           # layout, not content
    assert fp(doc + "  options: {drop_db: 3.0}\n") == base              # option at its default
    assert fp(doc.replace("value: 20", "value: 20.0")) == base
    assert fp(doc.replace("title: A test requirement", "title: Renamed")) == base
    assert fp(doc.replace("shall do it", "shall do it well")) != base   # reworded text
    assert fp(good_doc(value=21)) != base                               # criterion
    assert fp(good_doc(scope="{nominal: true, vertices: false}")) != base  # verification block
    # links: the same document without its parent link
    folder = _folder(tmp_path / "links")
    a = identity.fingerprint(load_requirements(folder).by_id["DLS-TST-001"])
    write_req(folder, "DLS-TST-001.yaml", good_doc())
    write_req(folder, "DLS-TST-002.yaml", good_doc("DLS-TST-002", derived="[DLS-SYS-001]"))
    assert identity.fingerprint(load_requirements(folder).by_id["DLS-TST-001"]) != a


def test_every_outcome_has_its_fingerprint(tmp_path, fake_checks, stub_slow):
    q = _q(_folder(tmp_path))
    reqs = {r.id: r for r in q.requirements}
    for o in q.outcomes:
        assert o.fingerprint == identity.fingerprint(reqs[o.requirement_id])
    assert all(len(r["fingerprint"]) == 64 for r in q.to_json()["requirements"])


def test_override_in_the_provenance_rows_and_report(tmp_path, fake_checks, stub_slow):
    from dlsq.reports import render_html

    rig = load_rig(overrides=("load_actuator.rod_stiffness=200000",))
    q = _q(_folder(tmp_path), rig=rig)
    rows = {p["name"]: p for p in q.provenance()}
    row = rows["load_actuator.rod_stiffness"]
    assert row["overridden"] and row["given"] == 200000 and row["file_value"] == 100000
    assert row["source"] == OVERRIDE_SOURCE and "Sec. 4.2" in row["file_source"]
    assert not rows["load_actuator.piston_area"]["overridden"]
    assert q.to_json()["rig"]["parameters"][[p["name"] for p in q.provenance()].index(row["name"])] == row
    html = render_html(q)
    tr = html[html.index('<tr class="overridden">'):]
    tr = tr[:tr.index("</tr>")]
    assert "OVERRIDDEN" in tr and "200000" in tr and "(file: 100000)" in tr and "command line `--set`" in tr
    assert html.count('<tr class="overridden">') == 1


def test_one_summary_formatter_for_cli_junit_and_record(tmp_path, fake_checks, stub_slow):
    from dlsq.verification.requirements.waivers import Waiver

    folder = _folder(tmp_path)                                          # t_metric >= 20 fails at K_qi low
    w = Waiver("DLS-TST-001", "all", "accepted", "Board", dt.date(2020, 1, 1), dt.date(2099, 1, 1),
               file="w.yaml", line=1)
    q = _q(folder, waivers=[w], today=dt.date(2026, 1, 1))
    o = {x.requirement_id: x for x in q.outcomes}["DLS-TST-001"]
    assert o.verdict == "waived" and o.message == message(o)
    assert o.message.startswith("DLS-TST-001 WAIVED: ") and "waived by a recorded deviation (w.yaml:1)" in o.message
    assert summary_line(o) == f"{VERDICT_WORDS['waived']:<7} DLS-TST-001  {o.title}: {detail(o)}"
    plain = _q(folder)
    fail = {x.requirement_id: x for x in plain.outcomes}["DLS-TST-001"]
    cases = {c.find("properties/property[@name='id']").get("value"): c
             for c in ET.fromstring(junit_xml(plain)).iter("testcase")}
    assert cases["DLS-TST-001"].find("failure").get("message") == fail.message
    sys_o = plain.outcomes[0]
    assert sys_o.message == message(sys_o) and "worst of 1 children (DLS-TST-001)" in sys_o.message


def test_traceability_is_in_the_record(tmp_path, fake_checks, stub_slow):
    q = _q(_folder(tmp_path))
    t = q.to_json()["traceability"]
    assert [r["id"] for r in t["rows"]] == ["DLS-SYS-001", "DLS-TST-001"]
    assert t["rows"][1]["depth"] == 1 and t["rows"][1]["check_known"] and t["rows"][1]["kind"] == "frequency"
    assert t["coverage"]["decomposed"] == [{"id": "DLS-SYS-001", "children": ["DLS-TST-001"]}]
    assert "t_metric" in t["checks"] and t["checks"]["t_metric"]["definition"]
    assert "bandwidth" in {c["name"] for c in t["coverage"]["orphan_checks"]}
    assert t["verdicts"]["unverified"]["word"] == "UNVERIFIED"
    assert t["rows"][1]["summary"] == q.outcomes[1].message


def _imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = "dlsq.reports" if node.level else ""
            mod = node.module or ""
            yield f"{base}.{mod}".strip(".") if node.level else mod
            if mod in ("dlsq", "dlsq.verification"):
                yield from (f"{mod}.{a.name}" for a in node.names)


def test_reports_import_nothing_from_verification():
    # reports/ renders the record (results.json) alone; reports/ruff.toml bans the import too
    files = sorted((ROOT / "reports").rglob("*.py"))
    assert files
    for f in files:
        for name in _imports(f):
            assert not name.startswith(("dlsq.verification", "dlsq.reports.verification")), f"{f.name} imports {name}"
        text = f.read_text(encoding="utf-8")
        for word in ("get_check", "all_checks", "catalog", "registry"):
            assert word not in text, f"{f.name} mentions {word}"
