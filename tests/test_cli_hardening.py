"""A new user's mistakes (issue 14): bad output paths, bad overrides, huge sample counts, folders
given to ``dlsq check``, and which requirements ``--samples``/``--seed`` touch."""
from __future__ import annotations

import json
import os
import time

import pytest

from dlsq.models.rig import RIGS_DIR
from dlsq import output
from dlsq.verification import engine
from dlsq.cli import MAX_SAMPLES, main
from dlsq.verification.requirements import load_requirements
from fakes import PINNED_REQUIREMENTS, good_doc, write_req


def _folder(tmp_path):
    folder = tmp_path / "reqs"
    write_req(folder, "DLS-TST-001.yaml", good_doc(op="<", value=25))
    return folder


def _no_compute(monkeypatch):
    """Make any evaluation an error: bad input must be refused before computing."""
    def boom(*a, **k):
        raise AssertionError("computed before refusing bad input")

    monkeypatch.setattr(engine, "qualify", boom)


@pytest.mark.parametrize("kind", ["inside a file", "a file", "under /proc", "unwritable"])
def test_bad_out_exit_2_before_computing(tmp_path, capsys, monkeypatch, fake_checks, stub_slow, kind):
    afile = tmp_path / "afile"
    afile.write_text("x")
    if kind == "unwritable":
        monkeypatch.setattr(output.tempfile, "mkdtemp", lambda **k: (_ for _ in ()).throw(
            PermissionError(13, "Permission denied")))
    out = {"inside a file": afile / "out", "a file": afile, "under /proc": "/proc/dlsq-out",
           "unwritable": tmp_path / "ro" / "out"}[kind]
    _no_compute(monkeypatch)
    t0 = time.perf_counter()
    assert main(["qualify", "--requirements", str(_folder(tmp_path)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and str(out) in err and "Traceback" not in err
    assert time.perf_counter() - t0 < 10
    assert afile.read_text() == "x"


@pytest.mark.slow
def test_write_failure_at_the_end_keeps_the_verdicts(tmp_path, capsys, monkeypatch, fake_checks, stub_slow):
    def fail(out, files):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(output, "write_output", fail)
    assert main(["qualify", "--requirements", str(_folder(tmp_path)), "--out", str(tmp_path / "o")]) == 2
    cap = capsys.readouterr()
    assert "PASS    DLS-TST-001" in cap.out and "NOT SAVED" in cap.out
    assert "could not write the output" in cap.err and "No space left" in cap.err and "Traceback" not in cap.err


def test_bad_set_names_the_override_not_the_rig_line(tmp_path, capsys, monkeypatch, fake_checks, stub_slow):
    _no_compute(monkeypatch)
    assert main(["qualify", "--requirements", str(_folder(tmp_path)), "--out", str(tmp_path / "o"),
                 "--set", "load_actuator.rod_stiffness=abc"]) == 2
    err = capsys.readouterr().err
    assert "--set load_actuator.rod_stiffness=abc: must be a number" in err
    assert "nam-hong-2002.yaml:" not in err and "Traceback" not in err


def test_samples_beyond_the_limit_exit_2(capsys):
    assert main(["qualify", "--samples", str(MAX_SAMPLES + 1)]) == 2
    err = capsys.readouterr().err
    assert f"at most {MAX_SAMPLES}" in err and "Traceback" not in err


def test_check_folders_recognised_by_content(tmp_path, capsys):
    from dlsq.models import load_rig
    from dlsq.verification.requirements import load_requirements
    from dlsq.verification.requirements.requirement_set import declared_folder

    rigs = sorted(RIGS_DIR.glob("*.yaml"))
    n_rigs = len(rigs)
    # a rig is checked with the requirement set it declares: the union of the rigs' sets
    declared = {declared_folder(load_rig(f)) for f in rigs} - {None}
    n_reqs = len({i for d in declared for i in load_requirements(d).ids})
    assert n_reqs >= 16
    assert main(["check", str(RIGS_DIR)]) == 0
    assert f"ok: {n_reqs} requirement(s), {n_rigs} rig file(s) valid" in capsys.readouterr().out
    assert main(["check", str(PINNED_REQUIREMENTS), str(RIGS_DIR)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("ok:") and f"{n_rigs} rig file(s)" in out
    (tmp_path / "notes.yaml").write_text("just: notes\n")
    assert main(["check", str(tmp_path)]) == 2
    assert "not a requirement, rig or waiver document" in capsys.readouterr().err


def test_check_single_requirement_against_a_given_set(tmp_path, capsys):
    """A requirement file outside the set's folder is checked against ``--requirements DIR``."""
    text = (PINNED_REQUIREMENTS / "DLS-FRQ-001.yaml").read_text().replace("DLS-FRQ-001", "DLS-FRQ-107")
    mine = tmp_path / "DLS-FRQ-107.yaml"
    mine.write_text(text)
    assert main(["check", str(mine)]) == 2                       # alone: derived_from is unknown
    assert "derived_from" in capsys.readouterr().err
    assert main(["check", str(mine), "--requirements", str(PINNED_REQUIREMENTS)]) == 0
    assert "ok: 1 requirement(s)" in capsys.readouterr().out


def test_seed_and_samples_touch_only_analysis_requirements():
    reqs = {r.id: r for r in load_requirements(PINNED_REQUIREMENTS)}
    for rid, r in reqs.items():
        v = r.verification
        if v.method == "decomposition":
            continue
        eff = engine.effective_requirement(r, 7, 99).verification.scope
        if v.method == "analysis" and v.scope.random:
            assert (eff.random, eff.seed) == (7, 99), rid
        else:
            assert eff == v.scope, rid                              # simulation, inspection: as written


@pytest.mark.slow
def test_input_warnings_printed_and_recorded(tmp_path, capsys, fake_checks, stub_slow):
    folder = tmp_path / "reqs"
    path = write_req(folder, "DLS-TST-001.yaml", good_doc(op="<", value=25))     # it has no rationale
    out = tmp_path / "o"
    assert main(["qualify", "--requirements", str(folder), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    res = json.loads((out / "results.json").read_text())
    warned = res["configuration"]["input_warnings"]
    assert f"warning: {path}:1: rationale: no rationale" in err
    assert [(w["file"], w["field"], w["severity"]) for w in warned] == [(str(path), "rationale", "warning")]
    assert all({"file", "line", "field", "value", "expected", "severity"} <= set(w) for w in warned)


def test_engine_chunks_keep_worst_and_statistics(tmp_path, monkeypatch, fake_checks):
    """Chunked evaluation (tiny chunks) gives the same worst case and counts as one call."""
    from dlsq.models import load_rig

    rig = load_rig()
    folder = tmp_path / "r"
    write_req(folder, "DLS-TST-001.yaml", good_doc(op=">=", value=20, scope="{vertices: true, random: 300, seed: 3}"))
    reqs = load_requirements(folder)
    whole = engine.evaluate_requirement(rig, reqs[0])
    monkeypatch.setattr(engine.requirement, "CHUNK_SAMPLES", 7)
    monkeypatch.setattr(engine.requirement, "PLOT_SAMPLES", 50)
    seen = []
    parts = engine.evaluate_requirement(rig, reqs[0], progress=lambda d, t: seen.append((d, t)))
    assert parts.worst_case == whole.worst_case and parts.samples_failed == whole.samples_failed
    assert parts.statistics == whole.statistics and parts.statistics["samples"] == whole.samples_evaluated
    assert seen[-1][0] == seen[-1][1] == whole.samples_evaluated
    ps = parts.per_sample
    assert ps["shown"] <= 50 and ps["total"] == whole.samples_evaluated == len(whole.per_sample["values"])
    assert len(ps["values"]) == ps["shown"]
    assert min(v for v in ps["values"] if v is not None) == pytest.approx(parts.worst_case.value)


def test_no_output_folder_created_for_bad_input(tmp_path, capsys, fake_checks):
    out = tmp_path / "new" / "out"
    write_req(tmp_path / "r", "DLS-TST-001.yaml", good_doc(op="=<"))
    assert main(["qualify", "--requirements", str(tmp_path / "r"), "--out", str(out)]) == 2
    assert not (tmp_path / "new").exists() and not os.path.exists(out)


@pytest.mark.slow
def test_quiet_qualify_prints_no_progress(tmp_path, capsys, monkeypatch):
    # a terminal would get live progress; --quiet prints none (the verdict lines still go to stdout)
    from dlsq.cli import main
    monkeypatch.setattr("sys.stderr.isatty", lambda: True, raising=False)
    req = tmp_path / "reqs"
    req.mkdir()
    (req / "DLS-FRQ-002.yaml").write_text(
        "id: DLS-FRQ-002\ntitle: Steady-state error\ntext: below 1 %.\nsource: Nam & Hong 2002, Sec. 3.1\n"
        "rationale: test\nverification:\n  method: analysis\n  check: steady_state_error\n  of: closed_loop\n"
        "  criterion: {op: \"<\", value: 1, unit: \"%\"}\n  scope: {nominal: true, vertices: true}\n")
    assert main(["qualify", "--requirements", str(req), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert "PASS    DLS-FRQ-002" in out
    assert "[1/1]" not in err and "\r" not in err
