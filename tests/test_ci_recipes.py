"""Issue 19, item 7: docs/ci.md's two recipes, their shell steps run as written in a temporary git
repository (a clean checkout with its own rig and requirement files), and a regression that must
fail the gate while keeping build/diff.json.  The record of a clean checkout is ``dirty: false``:
the rig and the requirements are read from the working tree."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from dlsq.models.rig import RIGS_DIR

ROOT = Path(__file__).resolve().parents[1]
CI_MD = ROOT / "docs" / "ci.md"

REQ = """id: DLS-TST-{n:03d}
title: {title}
text: The thing shall hold.
source: test
rationale: a test of the CI recipes
verification:
  method: analysis
  check: {check}
  of: closed_loop
  criterion: {{op: "<", value: {limit}, unit: "{unit}"}}
  scope: {{nominal: true, vertices: true}}
"""


def _blocks() -> dict:
    text = CI_MD.read_text()
    out = {}
    for title in ("GitHub Actions", "GitLab CI"):
        section = text[text.index(f"## {title}"):]
        m = re.search(r"```yaml\n(.*?)```", section, re.S)
        out[title] = yaml.safe_load(m.group(1))
    return out


def _github_steps() -> list[str]:
    steps = _blocks()["GitHub Actions"]["jobs"]["qualify"]["steps"]
    runs = [s["run"] for s in steps if "run" in s and "pip install" not in s["run"]]
    assert len(runs) == 2, runs           # the qualify step and the regression gate
    return runs


def _gitlab_script() -> str:
    lines = _blocks()["GitLab CI"]["qualify"]["script"]
    kept = [ln for ln in lines if "pip install" not in ln and "curl" not in ln]
    assert any("dlsq qualify" in ln for ln in kept) and any("dlsq diff" in ln for ln in kept)
    return "\n".join(kept)


def _env():
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.update(GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@example.com", GIT_COMMITTER_NAME="t",
               GIT_COMMITTER_EMAIL="t@example.com")
    return env


def _git(repo, *args):
    subprocess.run(["git", *args], cwd=repo, check=True, capture_output=True, env=_env())


def _write_reqs(repo: Path, limit) -> None:
    reqs = repo / "requirements"
    reqs.mkdir(exist_ok=True)
    (reqs / "DLS-TST-001.yaml").write_text(REQ.format(n=1, title="Stable", check="stability", limit=0,
                                                      unit="rad/s"))
    (reqs / "DLS-TST-002.yaml").write_text(REQ.format(n=2, title="Steady state", check="steady_state_error",
                                                      limit=limit, unit="%"))


@pytest.fixture
def repo(tmp_path):
    if shutil.which("git") is None or shutil.which("bash") is None:
        pytest.skip("needs git and bash")
    repo = tmp_path / "checkout"
    (repo / "models" / "rigs").mkdir(parents=True)
    shutil.copy(RIGS_DIR / "nam-hong-2002.yaml", repo / "models" / "rigs" / "nam-hong-2002.yaml")
    _write_reqs(repo, limit=1.0)
    (repo / ".gitignore").write_text("build/\nbaseline/\n")
    _git(repo, "init", "-q")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", "checkout")
    return repo


def _run(repo: Path, script: str):
    return subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=repo, capture_output=True,
                          text=True, env=_env(), timeout=600)


def _regress(repo: Path) -> None:
    """Keep the first record as the baseline, then make DLS-TST-002 fail and commit it."""
    (repo / "baseline").mkdir(exist_ok=True)
    shutil.copy(repo / "build" / "qualification" / "results.json", repo / "baseline" / "results.json")
    shutil.rmtree(repo / "build")
    _write_reqs(repo, limit="0.000000001")
    _git(repo, "commit", "-q", "-am", "tighter limit")


@pytest.mark.slow
def test_github_recipe(repo):
    qualify, gate = _github_steps()
    r = _run(repo, qualify)
    assert r.returncode == 0, r.stderr
    doc = json.loads((repo / "build" / "qualification" / "results.json").read_text())
    assert doc["dirty"] is False, doc["input_versions"]            # a clean checkout's record is clean
    assert "from ./models/rigs of the working folder" in r.stderr
    assert _run(repo, gate).returncode == 0                          # no baseline yet: nothing to gate
    _regress(repo)
    assert _run(repo, qualify).returncode == 0                       # qualify's exit 1 is not the gate
    r = _run(repo, gate)
    assert r.returncode == 1, r.stdout + r.stderr                    # the gate fails on the regression ...
    diff = json.loads((repo / "build" / "diff.json").read_text())    # ... and diff.json is kept
    assert diff["exit_code"] == 1 and any("DLS-TST-002" in x for x in diff["regressions"])
    assert "DLS-TST-002" in r.stdout                                 # the readable diff is in the log


@pytest.mark.slow
def test_gitlab_recipe(repo):
    script = _gitlab_script()
    r = _run(repo, script)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((repo / "build" / "qualification" / "results.json").read_text())
    assert doc["dirty"] is False
    _regress(repo)
    r = _run(repo, script)
    assert r.returncode == 1, r.stdout + r.stderr
    diff = json.loads((repo / "build" / "diff.json").read_text())
    assert any("DLS-TST-002" in x for x in diff["regressions"])
