"""``dlsq`` CLI: exit codes, messages naming file:line and field without traceback, atomic output.

Most cases run ``main([...])`` in-process (fast, and the fake checks of ``fakes`` and ``conftest``
are visible); a few run the installed ``dlsq`` script in a subprocess, end to end.
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dlsq.models.rig import RIGS_DIR
from fakes import PINNED_REQUIREMENTS, good_doc, write_req
from dlsq.cli import main
from dlsq.output import write_output

ROOT = Path(__file__).resolve().parent.parent
SYS = "id: DLS-SYS-001\ntitle: System\ntext: T\nsource: s\nverification: {method: decomposition}\n"


def _dlsq(*args, cwd=None, timeout=120):
    """The installed console script if on PATH, else the module (same entry point)."""
    cmd = [sys.executable, "-c", "import sys; from dlsq.cli import main; sys.exit(main())", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd or ROOT, timeout=timeout)


BAD = [  # (name, document text, field named, line named)
    ("malformed yaml", "id: DLS-TST-001\ntitle: [unclosed\ntext: x\n", "<yaml>", 3),
    ("misspelled key", good_doc().replace("title:", "titel:"), "titel", 2),
    ("missing field", good_doc().replace("source: test\n", ""), "source", 1),
    ("wrong type", good_doc(value='"20"'), "verification.criterion.value", 10),
    ("unknown operator", good_doc(op="=>"), "verification.criterion.op", 10),
    ("unknown check", good_doc(check="t_metrc"), "verification.check", 8),
    ("of not a target", good_doc(of="plant"), "verification.of", 9),
    ("unknown unit", good_doc(unit="furlongs"), "verification.criterion.unit", 10),
    ("unit not the check's", good_doc(unit="dB"), "verification.criterion.unit", 10),
    ("unknown option", good_doc(extra="  options: {drop: 3}\n"), "verification.options.drop", 12),
    ("option type", good_doc(extra="  options: {drop_db: fast}\n"), "verification.options.drop_db", 12),
    ("unknown derived_from", good_doc(derived="[DLS-XXX-009]"), "derived_from.0", 5),
    ("id not file name", good_doc("DLS-TST-009"), "id", 1),
]


@pytest.mark.parametrize("command", ["check", "qualify"])
@pytest.mark.parametrize("name,text,field,line", BAD, ids=[b[0] for b in BAD])
def test_bad_requirement_exit_2_names_file_line_field(tmp_path, capsys, fake_checks, stub_slow,
                                                      command, name, text, field, line):
    folder = tmp_path / "reqs"
    path = write_req(folder, "DLS-TST-001.yaml", text)
    out = tmp_path / "out"
    args = ["check", str(folder)] if command == "check" else ["qualify", "--requirements", str(folder),
                                                               "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"{path}:{line}: {field}" in err, err
    assert "Traceback" not in err
    assert not out.exists()


def test_cycle_and_empty_folder_exit_2(tmp_path, capsys, fake_checks):
    write_req(tmp_path / "a", "DLS-TST-001.yaml", good_doc(derived="[DLS-TST-002]"))
    write_req(tmp_path / "a", "DLS-TST-002.yaml", good_doc("DLS-TST-002", derived="[DLS-TST-001]"))
    assert main(["check", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "DLS-TST-001.yaml:5: derived_from: link cycle" in err and "Traceback" not in err
    (tmp_path / "empty").mkdir()
    assert main(["qualify", "--requirements", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'empty'}: <folder>: no requirement files" in err


def _bad_rig(tmp_path) -> Path:
    text = (RIGS_DIR / "nam-hong-2002.yaml").read_text()
    assert "unit: in^2," in text
    p = tmp_path / "bad-rig.yaml"
    p.write_text(text.replace("unit: in^2,", "unit: acres,", 1))
    line = 1 + text.splitlines().index(next(ln for ln in text.splitlines() if "unit: in^2," in ln))
    return p, line


def test_bad_rig_file_exit_2(tmp_path, capsys, fake_checks, stub_slow):
    rig, line = _bad_rig(tmp_path)
    assert main(["check", str(rig)]) == 2
    err = capsys.readouterr().err
    assert f"{rig}:{line}: load_actuator.piston_area.unit: unknown unit" in err and "Traceback" not in err
    write_req(tmp_path / "r", "DLS-TST-001.yaml", good_doc())
    assert main(["qualify", "--rig", str(rig), "--requirements", str(tmp_path / "r"),
                 "--out", str(tmp_path / "o")]) == 2
    assert f"{rig}:{line}" in capsys.readouterr().err


def test_bad_override_and_unknown_rig_exit_2(tmp_path, capsys, fake_checks, stub_slow):
    write_req(tmp_path / "r", "DLS-TST-001.yaml", good_doc())
    base = ["qualify", "--requirements", str(tmp_path / "r"), "--out", str(tmp_path / "o")]
    assert main(base + ["--set", "load_actuator.no_such=3"]) == 2
    assert "load_actuator.no_such" in capsys.readouterr().err
    assert main(base + ["--rig", "no-such-rig"]) == 2
    assert "unknown rig" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [[], ["frobnicate"], ["qualify", "--samples", "0"], ["qualify", "--seed", "x"],
                                  ["check"], ["qualify", "--bogus"]])
def test_usage_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "usage:" in err and "Traceback" not in err


def test_help_exit_0(capsys):
    assert main(["--help"]) == 0
    assert "qualify" in capsys.readouterr().out


def test_check_valid_files_and_single_file_links(tmp_path, capsys, fake_checks):
    folder = tmp_path / "reqs"
    write_req(folder, "DLS-SYS-001.yaml", SYS)
    child = write_req(folder, "DLS-TST-001.yaml", good_doc(derived="[DLS-SYS-001]"))
    assert main(["check", str(folder), str(RIGS_DIR / "nam-hong-2002.yaml")]) == 0
    assert "ok: 2 requirement(s), 1 rig file(s)" in capsys.readouterr().out
    # a single file may link to a sibling that was not given (the ID is the file name)
    assert main(["check", str(child)]) == 0
    assert main(["check", str(tmp_path / "missing.yaml")]) == 2


def test_list_prints_ids_titles_sources_links(tmp_path, capsys, fake_checks):
    folder = tmp_path / "reqs"
    write_req(folder, "DLS-SYS-001.yaml", SYS)
    write_req(folder, "DLS-TST-001.yaml", good_doc(derived="[DLS-SYS-001]"))
    assert main(["list", "--requirements", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "DLS-SYS-001  System" in out and "DLS-TST-001  A test requirement" in out
    assert "children:     DLS-TST-001" in out and "derived from: DLS-SYS-001" in out
    assert "source:       test" in out and "t_metric of closed_loop >= 20 Hz" in out


@pytest.mark.slow
def test_qualify_writes_outputs_and_exit_code_follows_verdicts(tmp_path, capsys, fake_checks, stub_slow):
    folder = tmp_path / "reqs"
    write_req(folder, "DLS-SYS-001.yaml", SYS)
    write_req(folder, "DLS-TST-001.yaml", good_doc(derived="[DLS-SYS-001]", op="<", value=25))
    out = tmp_path / "out"
    assert main(["qualify", "--requirements", str(folder), "--out", str(out), "--samples", "5"]) == 0
    stdout = capsys.readouterr().out
    assert "PASS    DLS-TST-001" in stdout and "Overall: QUALIFIED" in stdout
    results = json.loads((out / "results.json").read_text())
    assert results["configuration"]["command_line"][:2] == ["dlsq", "qualify"]
    assert [r["verdict"] for r in results["requirements"]] == ["pass", "pass"]
    for name, sha in results["outputs"].items():      # report.html (when the renderer exists), junit.xml
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == sha
    assert "junit.xml" in results["outputs"]
    # now a failing requirement: exit 1, same folder replaced
    write_req(folder, "DLS-TST-002.yaml", good_doc("DLS-TST-002", derived="[DLS-SYS-001]", op=">=", value=20))
    assert main(["qualify", "--requirements", str(folder), "--out", str(out), "--samples", "5"]) == 1
    stdout = capsys.readouterr().out
    assert "FAIL    DLS-TST-002" in stdout and "flow_gain" in stdout and "Overall: NOT QUALIFIED" in stdout
    results = json.loads((out / "results.json").read_text())
    assert {r["id"]: r["verdict"] for r in results["requirements"]} == {
        "DLS-SYS-001": "fail", "DLS-TST-001": "pass", "DLS-TST-002": "fail"}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]   # no temp folders left


@pytest.mark.slow
def test_failed_run_leaves_previous_output_intact(tmp_path, capsys, fake_checks, stub_slow, monkeypatch):
    folder = tmp_path / "reqs"
    write_req(folder, "DLS-TST-001.yaml", good_doc(op="<", value=25))
    out = tmp_path / "out"
    assert main(["qualify", "--requirements", str(folder), "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # bad input: exit 2, nothing touched
    write_req(folder, "DLS-TST-001.yaml", good_doc(op="=<"))
    assert main(["qualify", "--requirements", str(folder), "--out", str(out)]) == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # a crash while producing the files: nothing touched either
    write_req(folder, "DLS-TST-001.yaml", good_doc(op="<", value=25))
    import dlsq.verification.record.junit

    monkeypatch.setattr(dlsq.verification.record.junit, "junit_xml", lambda q: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        main(["qualify", "--requirements", str(folder), "--out", str(out)])
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_write_output_is_all_or_nothing(tmp_path):
    out = tmp_path / "o"
    write_output(out, {"results.json": "{}", "junit.xml": b"<x/>"})
    assert sorted(p.name for p in out.iterdir()) == ["junit.xml", "results.json"]

    class Boom:
        def __bytes__(self):
            raise OSError("disk full")

    with pytest.raises(OSError):
        write_output(out, {"results.json": "new", "junit.xml": Boom()})
    assert (out / "results.json").read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]          # temp folder removed


def test_write_output_refuses_a_folder_with_other_files(tmp_path, capsys, fake_checks, stub_slow):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "keep.py").write_text("x")
    write_req(tmp_path / "r", "DLS-TST-001.yaml", good_doc())
    assert main(["qualify", "--requirements", str(tmp_path / "r"), "--out", str(tmp_path / "src")]) == 2
    assert "holds other files" in capsys.readouterr().err
    assert (tmp_path / "src" / "keep.py").read_text() == "x"


# ---------------------------------------------------------------------------------------------
# subprocess: the real entry point, real checks


def test_subprocess_bad_input_exit_2_no_traceback(tmp_path):
    folder = tmp_path / "reqs"
    p = write_req(folder, "DLS-FRQ-001.yaml", (PINNED_REQUIREMENTS / "DLS-FRQ-001.yaml").read_text()
                  .replace("derived_from: [DLS-SYS-001]\n", "").replace("  of: closed_loop", "  off: closed_loop"))
    line = 1 + p.read_text().splitlines().index("  off: closed_loop")
    r = _dlsq("qualify", "--requirements", str(folder), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and f"{p}:{line}: verification.off: unknown key" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()



def test_subprocess_usage_error_exit_2():
    r = _dlsq("qualify", "--samples", "-1")
    assert r.returncode == 2 and "usage:" in r.stderr and "Traceback" not in r.stderr


def test_list_and_check_repository_requirements(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for rid in ("DLS-SYS-001", "DLS-FRQ-001", "DLS-TIM-002"):
        assert rid in out
    assert "Nam & Hong 2002" in out
    assert main(["check", str(PINNED_REQUIREMENTS), str(RIGS_DIR / "nam-hong-2002.yaml")]) == 0
    assert capsys.readouterr().out.startswith("ok:")


def test_console_script_installed():
    import shutil

    exe = shutil.which("dlsq")
    if exe is None:
        pytest.skip("dlsq console script not on PATH (package not installed)")
    r = subprocess.run([exe, "check", str(PINNED_REQUIREMENTS / "DLS-FRQ-001.yaml")], capture_output=True,
                       text=True, timeout=60, env=dict(os.environ))
    assert r.returncode == 0 and r.stdout.startswith("ok:"), r.stderr


@pytest.mark.slow
def test_waivers_option_applies_and_records_the_file(tmp_path, capsys, fake_checks, stub_slow):
    folder = tmp_path / "reqs"
    write_req(folder, "DLS-TST-001.yaml", good_doc(op=">=", value=20))
    waiver = tmp_path / "w.yaml"
    waiver.write_text("requirement: DLS-TST-001\nscope: all of it\njustification: test\napproved_by: me\n"
                      "date: 2020-01-01\nexpires: 2999-12-31\n")
    out = tmp_path / "out"
    assert main(["qualify", "--requirements", str(folder), "--out", str(out), "--waivers", str(waiver)]) == 0
    assert "WAIVED  DLS-TST-001" in capsys.readouterr().out
    res = json.loads((out / "results.json").read_text())
    assert res["requirements"][0]["verdict"] == "waived" and res["overall"] == "qualified with deviations"
    assert res["inputs"][str(waiver.resolve())] == hashlib.sha256(waiver.read_bytes()).hexdigest()
    # a waiver naming an unknown requirement is bad input
    waiver.write_text(waiver.read_text().replace("DLS-TST-001", "DLS-TST-999"))
    assert main(["qualify", "--requirements", str(folder), "--out", str(out), "--waivers", str(waiver)]) == 2
    err = capsys.readouterr().err
    assert f"{waiver}:1" in err and "Traceback" not in err


def test_progress_live_on_a_tty_and_throttled_elsewhere():
    import io

    from dlsq.progress import EVERY_S, QUIET_S, Progress
    tty = io.StringIO()
    p = Progress(tty, tty=True)
    p.requirement(1, 2, "DLS-A-001")
    p.requirement(2, 2, "DLS-B-001")
    assert "[1/2] DLS-A-001" in tty.getvalue() and tty.getvalue().endswith("\n")
    # off a terminal: nothing during the first QUIET_S seconds, then a line at most every EVERY_S
    clock = iter([0.0, 1.0, QUIET_S + 1, QUIET_S + 2, QUIET_S + 2 + EVERY_S])
    log = io.StringIO()
    q = Progress(log, tty=False, clock=lambda: next(clock))
    q.requirement(1, 3, "DLS-A-001")
    assert log.getvalue() == ""
    q.requirement(2, 3, "DLS-B-001")
    q.requirement(3, 3, "DLS-C-001")
    q.chunk("DLS-C-001", 5, 10)
    lines = [" ".join(line.split()) for line in log.getvalue().splitlines()]
    assert lines == [f"dlsq: [2/3] DLS-B-001 ({QUIET_S + 1:.0f} s)", f"dlsq: [3/3] DLS-C-001 5/10 samples "
                     f"({QUIET_S + 2 + EVERY_S:.0f} s)"]


def test_check_single_files_of_the_repository_in_their_folder_context(capsys):
    """`dlsq check requirements/DLS-SYS-001.yaml`: a decomposition requirement's children live in
    sibling files, so a single file is judged with its folder, reporting only its own issues."""
    req = PINNED_REQUIREMENTS
    assert main(["check", str(req / "DLS-SYS-001.yaml")]) == 0
    assert "ok: 1 requirement(s)" in capsys.readouterr().out
    assert main(["check", str(req / "DLS-FRQ-001.yaml"), str(RIGS_DIR / "nam-hong-2002.yaml")]) == 0
    assert "ok: 1 requirement(s), 1 rig file(s)" in capsys.readouterr().out


def test_check_single_file_with_a_broken_sibling_is_not_judged_alone(tmp_path, capsys):
    req = PINNED_REQUIREMENTS
    for p in req.glob("*.yaml"):
        (tmp_path / p.name).write_text(p.read_text().replace("check: bandwidth", "check: bandwith"))
    assert main(["check", str(tmp_path / "DLS-FRQ-002.yaml")]) == 2
    err = capsys.readouterr().err
    # the broken sibling is named with its own error (said to be context), not the innocent file
    assert "DLS-FRQ-001.yaml:12: verification.check: unknown check" in err and "Traceback" not in err
    assert "in a requirement file of the set the given files are checked against" in err
    assert "DLS-FRQ-002.yaml" not in err and "run dlsq check" not in err
    assert main(["check", str(tmp_path / "DLS-FRQ-001.yaml")]) == 2
    err = capsys.readouterr().err
    assert "DLS-FRQ-001.yaml:12: verification.check: unknown check" in err
