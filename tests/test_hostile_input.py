"""Issue 19, items 3, 5, 6 and 8: folders read whole or refused, hostile YAML refused fast, no
traceback on link loops or dangling links."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dlsq.models.errors import InputError
from dlsq.models.yamlsrc import MAX_ALIAS_NODES, MAX_YAML_BYTES, load_yaml, loads_yaml
from dlsq.verification.record.identity import configuration_payload  # noqa: F401  (the ID's inputs come from the set)
from dlsq.verification.requirements import SHIPPED_REQUIREMENTS_DIR, load_requirements

LAUGHS = "\n".join(
    ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    + [f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 9) + "]" for k in range(1, 9)]
    + ["id: DLS-LOL-001"]) + "\n"


def _dlsq(*args, cwd=None, timeout=60):
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "dlsq", *args], capture_output=True, text=True, timeout=timeout,
                       cwd=cwd)
    return r, time.monotonic() - t0


def _shipped_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "reqs"
    shutil.copytree(SHIPPED_REQUIREMENTS_DIR, folder, ignore=shutil.ignore_patterns("*.py", "*.json", "__pycache__"))
    return folder


# -- item 5: hostile YAML -------------------------------------------------------------------------

def test_billion_laughs_is_refused_before_expansion(tmp_path):
    f = tmp_path / "DLS-LOL-001.yaml"
    f.write_text(LAUGHS)
    t0 = time.perf_counter()
    with pytest.raises(InputError) as info:
        load_yaml(f)
    assert time.perf_counter() - t0 < 0.5
    assert "aliases expand the document" in str(info.value) and str(MAX_ALIAS_NODES) in str(info.value)


def test_recursive_alias_and_deep_nesting_are_refused():
    with pytest.raises(InputError, match="recursive YAML alias"):
        loads_yaml("a: &a [1, *a]\n")
    with pytest.raises(InputError, match="nested too deeply"):
        loads_yaml("[" * 5000 + "]" * 5000)


def test_small_aliases_stay_allowed():
    data, _ = loads_yaml("base: &b {x: 1, y: 2}\nother: *b\n")
    assert data["other"] == {"x": 1, "y": 2}


def test_oversized_file_refused_unread(tmp_path):
    f = tmp_path / "DLS-BIG-001.yaml"
    with f.open("w") as fh:
        fh.write("id: DLS-BIG-001\npad: '")
        fh.write("a" * (MAX_YAML_BYTES + 10))
        fh.write("'\n")
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="file too large"):
        load_yaml(f)
    assert time.perf_counter() - t0 < 0.1


@pytest.mark.parametrize("command", ["check", "qualify"])
def test_cli_refuses_hostile_requirement_files_in_seconds(tmp_path, command):
    folder = _shipped_copy(tmp_path)
    (folder / "DLS-LOL-001.yaml").write_text(LAUGHS)
    big = folder / "DLS-BIG-001.yaml"
    big.write_text("id: DLS-BIG-001\npad: '" + "a" * (50 * 2**20) + "'\n")
    args = [str(folder)] if command == "check" else ["--requirements", str(folder), "--out", str(tmp_path / "o")]
    r, dt = _dlsq(command, *args)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "aliases expand" in r.stderr and "file too large" in r.stderr
    assert dt < 20       # the interpreter's start and imports dominate; the refusal itself is < 0.1 s


def test_rig_and_waiver_files_share_the_bounds(tmp_path):
    from dlsq.models import load_rig
    from dlsq.verification.requirements.waivers import load_waivers

    rig = tmp_path / "rig.yaml"
    rig.write_text(LAUGHS.replace("id: DLS-LOL-001", "rig: lol"))
    with pytest.raises(InputError, match="aliases expand"):
        load_rig(rig)
    w = tmp_path / "w.yaml"
    w.write_text("- requirement: DLS-FRQ-001\n  justification: 'x'\n  pad: '" + "a" * MAX_YAML_BYTES + "'\n")
    with pytest.raises(InputError, match="file too large"):
        load_waivers([w])
    with pytest.raises(InputError, match="aliases expand"):
        load_rig("nam-hong-2002", overrides=[
            "load_actuator.rod_stiffness=" + "{a: &a [1,1,1,1,1,1,1,1,1,1], "
            + ", ".join(f"{c}: &{c} [" + ",".join([f"*{p}"] * 10) + "]"
                        for p, c in zip("abcdef", "bcdefg")) + "}"])


# -- item 3: folders are read whole ---------------------------------------------------------------

def test_subfolder_files_are_read_and_enter_the_configuration(tmp_path):
    folder = _shipped_copy(tmp_path)
    (folder / "more").mkdir()
    shutil.move(folder / "DLS-TIM-002.yaml", folder / "more" / "DLS-TIM-002.yaml")
    reqs = load_requirements(folder)
    # as many as the shipped set holds (a user may have added to it, README "Adding a requirement")
    assert "DLS-TIM-002" in reqs.ids and len(reqs) == len(load_requirements(SHIPPED_REQUIREMENTS_DIR))
    assert any(Path(p).parent.name == "more" for p in reqs.files)


def test_duplicate_id_in_a_subfolder_names_both_files(tmp_path):
    folder = _shipped_copy(tmp_path)
    (folder / "sub").mkdir()
    text = (folder / "DLS-FRQ-001.yaml").read_text().replace("value: 35", "value: 30")
    (folder / "sub" / "DLS-FRQ-001.yaml").write_text(text)
    r, dt = _dlsq("check", str(folder))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "duplicate ID" in r.stderr
    assert str(folder / "sub" / "DLS-FRQ-001.yaml") in r.stderr and str(folder / "DLS-FRQ-001.yaml") in r.stderr


# -- item 6 and 8: links ---------------------------------------------------------------------------

@pytest.mark.skipif(not hasattr(os, "symlink"), reason="needs symbolic links")
@pytest.mark.parametrize("command", ["check", "qualify"])
def test_symlink_loop_and_dangling_link_are_named(tmp_path, command):
    folder = _shipped_copy(tmp_path)
    (folder / "sub").mkdir()
    os.symlink("..", folder / "sub" / "up")
    os.symlink("missing.yaml", folder / "DLS-GONE-001.yaml")
    os.symlink("self.yaml", folder / "self.yaml")
    args = [str(folder)] if command == "check" else ["--requirements", str(folder), "--out", str(tmp_path / "o")]
    r, dt = _dlsq(command, *args)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "symbolic-link loop" in r.stderr and "dangling symbolic link" in r.stderr
    assert "DLS-GONE-001.yaml" in r.stderr and "self.yaml" in r.stderr
    assert dt < 30


@pytest.mark.slow
def test_unreachable_dask_scheduler_is_exit_2_in_seconds(tmp_path):
    pytest.importorskip("dask.distributed")
    r, dt = _dlsq("sweep", "--grid", "load_actuator.rod_stiffness=50000,100000", "--executor", "dask://127.0.0.1:1",
                  "--out", str(tmp_path / "sw"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in r.stderr
    assert len(r.stderr.strip().splitlines()) <= 4 and dt < 30
    assert not (tmp_path / "sw").exists()


def test_cli_refusal_comes_before_the_numerical_stack(tmp_path):
    """The ``dlsq`` command (``dlsq.console``) screens the named YAML inputs before importing scipy:
    a hostile file is exit 2, one line, in well under a second."""
    f = tmp_path / "reqs" / "DLS-LOL-001.yaml"
    f.parent.mkdir()
    f.write_text(LAUGHS)
    rig = tmp_path / "rig.yaml"
    rig.write_text("rig: x\npad: '" + "a" * (MAX_YAML_BYTES + 1) + "'\n")
    for args in (["check", str(f)], ["qualify", "--requirements", str(f.parent)], ["qualify", f"--rig={rig}"],
                 ["sweep", "--grid", "a=1", "--waivers", str(f)], ["list", "--requirements", str(f.parent)]):
        r, dt = _dlsq(*args)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
        assert ("aliases expand" in r.stderr or "file too large" in r.stderr) and "Traceback" not in r.stderr
        assert dt < 1.0, (args, dt)
    probe = subprocess.run([sys.executable, "-c", "import sys; from dlsq.input_limits import screen; "
                            "print(len(screen([sys.argv[1]])), 'scipy' in sys.modules)", str(f)],
                           capture_output=True, text=True, timeout=60)
    assert probe.stdout.split() == ["1", "False"], probe.stderr


def test_console_names_the_inputs_of_each_command():
    from dlsq.console import named_inputs

    assert named_inputs(["check", "a", "b", "--requirements", "r"]) == ["a", "b", "r"]
    assert named_inputs(["qualify", "--rig", "x.yaml", "--out", "o", "--waivers", "w1", "w2", "--samples", "3"]) == \
        ["x.yaml", "w1", "w2"]
    assert named_inputs(["qualify", "--requirements=r", "--rig=n"]) == ["r", "n"]
    assert named_inputs(["diff", "a", "b"]) == []


def test_an_impossible_date_is_bad_input_not_a_traceback(tmp_path):
    # YAML resolves 2026-13-01 as a timestamp and PyYAML then raises ValueError (month 13)
    from dlsq.models.errors import InputError
    from dlsq.models.yamlsrc import loads_yaml
    with pytest.raises(InputError) as exc:
        loads_yaml("waivers:\n  - requirement: DLS-FRQ-005\n    expires: 2026-13-01\n", "w.yaml")
    text = str(exc.value)
    assert "w.yaml" in text and "expires" in text and "2026-13-01" in text and "month" in text
