"""Packaging: one import package ``dlsq``, static imports only, a self-contained repository."""
from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import dlsq

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIRS = ("dlsq", "models", "verification", "reports")
BARE = ("models", "verification", "reports")


def _package_sources():
    for d in PACKAGE_DIRS:
        yield from sorted((ROOT / d).rglob("*.py"))


def _python_sources():
    for d in (*PACKAGE_DIRS, "tests", "benchmarks", "scripts"):
        if (ROOT / d).is_dir():
            yield from sorted((ROOT / d).rglob("*.py"))


@pytest.mark.slow
def test_no_bare_project_imports():
    """Everything imports ``dlsq.models`` etc., never a top-level ``models`` that could be another project's.
    (One test over every source file; importlib and the other static-import rules are ruff's TID251.)"""
    bad = []
    for path in _python_sources():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                bad += [f"{path.relative_to(ROOT)}: {a.name}" for a in node.names if a.name.split(".")[0] in BARE]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                if node.module.split(".")[0] in BARE:
                    bad.append(f"{path.relative_to(ROOT)}: {node.module}")
    assert not bad, f"bare project imports: {bad}"


@pytest.mark.slow
def test_package_code_has_no_dynamic_import_or_lazy_attributes():
    """No ``__import__`` (ruff's banned-api cannot see the builtin) and no module-level ``__getattr__``
    (a lazy attribute hides an import circle); importlib is banned by ruff (pyproject.toml)."""
    bad = []
    for path in _package_sources():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        rel = path.relative_to(ROOT)
        bad += [f"{rel}: __import__" for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id == "__import__"]
        bad += [f"{rel}: module __getattr__" for n in tree.body
                if isinstance(n, ast.FunctionDef) and n.name == "__getattr__"]
    assert not bad, bad


_OUTSIDE = re.compile(r"paper-facts\.md|STYLE\.md|DESIGN\.md|\.\./shared|/work/|/root/")


def test_no_file_names_a_document_outside_the_repository():
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True)
    if tracked.returncode != 0:
        pytest.skip("not a git checkout")
    offenders = []
    for name in tracked.stdout.split():
        p = ROOT / name
        if p.suffix in {".py", ".md", ".yaml", ".yml", ".toml", ".j2", ".css", ".txt", ".json", ""} and p.is_file():
            try:
                text = p.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                continue
            if p.name == "test_packaging.py":
                continue
            for m in _OUTSIDE.finditer(text):
                offenders.append(f"{name}: {m.group(0)}")
    assert not offenders, offenders


def test_version_in_one_place_and_cli():
    assert re.fullmatch(r"\d+\.\d+\.\d+", dlsq.__version__)
    toml = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert 'version = {attr = "dlsq.__version__"}' in toml
    r = subprocess.run([sys.executable, "-m", "dlsq", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == f"dlsq {dlsq.__version__}"
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License")
    assert 'license = {text = "MIT"}' in toml


@pytest.mark.slow
def test_wheel_holds_exactly_one_top_level_package(tmp_path):
    """A non-editable build ships ``dlsq`` (and its data: rigs, templates, requirements, schema) only."""
    # build from a copy: setuptools writes build/ and *.egg-info next to the sources it builds
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv", "build", "*.egg-info", "__pycache__",
                                                              ".hypothesis", ".pytest_cache", ".ruff_cache"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                        "-w", str(tmp_path), str(src)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot build a wheel here: {r.stderr.strip()[-300:]}")
    wheel = next(tmp_path.glob("dlsq-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"dlsq"}
    for needed in ("dlsq/models/rigs/nam-hong-2002.yaml", "dlsq/reports/templates/report.html.j2",
                   "dlsq/paper_requirements/DLS-FRQ-001.yaml", "dlsq/paper_requirements/schema.json",
                   "dlsq/verification/catalog.py", "dlsq/__init__.py"):
        assert needed in names, needed


def test_console_entry_exits_with_the_commands_code_after_freezing(monkeypatch):
    """The console script's entry: main's exit code, objects frozen first (the process ends)."""
    from dlsq import console

    frozen = []
    monkeypatch.setattr(console, "main", lambda: 5)
    monkeypatch.setattr(console.gc, "freeze", lambda: frozen.append(True))
    with pytest.raises(SystemExit) as exc:
        console.entry()
    assert exc.value.code == 5 and frozen == [True]
