"""The layers and the layout a maintainer can see (README "Layout").

    application (dlsq/: the dlsq command, sweep/report/check/calibrate commands, pytest plugin)
      reports/        renders a record dict (results.json) and nothing else
      verification/   requirements, checks, metric kernel, engine, certificates, record, sweep
        models/       the physics: knows nothing of requirements

Each layer imports only those below it: no module under ``models/`` imports verification, reports
or the application; none under ``verification/`` imports reports or the application; none under
``reports/`` imports verification or the application.  Modules stay small (<= 400 lines) and
``verification/`` keeps at most a dozen modules at its top level (the rest in subpackages named
after what they own).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: below every layer: the input limits the console screens with before anything is imported
#: (dlsq/input_limits.py imports only the standard library and yaml), and the forked-child helper
#: (dlsq/forked.py, the standard library only)
BASE = ("input_limits", "forked")
#: the application layer: the other modules of the dlsq/ folder itself
APP = tuple(f"dlsq.{p.stem}" for p in (ROOT / "dlsq").glob("*.py")
            if p.stem not in ("__init__", "__main__", *BASE))
FORBIDDEN = {
    "models": ("dlsq.verification", "dlsq.reports", *APP),
    "verification": ("dlsq.reports", *APP),
    "reports": ("dlsq.verification", *APP),
}
MAX_LINES = 400
MAX_TOP_LEVEL = 12


def _imported(path: Path):
    """Absolute names of everything ``path`` imports (relative imports resolved in its package)."""
    rel = path.relative_to(ROOT).with_suffix("")
    top = {"models": "dlsq.models", "verification": "dlsq.verification", "reports": "dlsq.reports",
           "dlsq": "dlsq"}[rel.parts[0]]
    pkg = [top, *rel.parts[1:-1]] if path.name != "__init__.py" else [top, *rel.parts[1:-1]]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg)
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            yield mod
            yield from (f"{mod}.{a.name}" for a in node.names)


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_each_layer_imports_only_the_layers_below_it(layer):
    bad = []
    for path in sorted((ROOT / layer).rglob("*.py")):
        for name in _imported(path):
            for banned in FORBIDDEN[layer]:
                if name == banned or name.startswith(banned + "."):
                    bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, "\n".join(sorted(set(bad)))


def test_the_base_layer_imports_nothing_of_the_project():
    for name in BASE:
        assert not [m for m in _imported(ROOT / "dlsq" / f"{name}.py") if m.startswith("dlsq")], name


def test_the_import_check_can_fail(tmp_path):
    # the scanner sees a function-level import and a relative one (a test that cannot fail is no test)
    probe = ROOT / "verification" / "_layer_probe.py"
    probe.write_text("def f():\n    from dlsq.reports import html\n    return html\n", encoding="utf-8")
    try:
        assert "dlsq.reports.html" in set(_imported(probe))
    finally:
        probe.unlink()


def test_no_module_over_400_lines():
    long = []
    for d in ("dlsq", "models", "verification", "reports"):
        for path in sorted((ROOT / d).rglob("*.py")):
            n = len(path.read_text(encoding="utf-8").splitlines())
            if n > MAX_LINES:
                long.append(f"{path.relative_to(ROOT)}: {n} lines")
    assert not long, long


def test_verification_keeps_at_most_a_dozen_top_level_modules():
    top = sorted(p.name for p in (ROOT / "verification").glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL, top
    for pkg in (p for p in (ROOT / "verification").iterdir() if (p / "__init__.py").is_file()):
        doc = ast.get_docstring(ast.parse((pkg / "__init__.py").read_text(encoding="utf-8")))
        assert doc, f"verification/{pkg.name}/ says what it owns in its docstring"


def test_base_modules_import_only_the_standard_library_and_yaml():
    import sys

    for stem in BASE:
        tree = ast.parse((ROOT / "dlsq" / f"{stem}.py").read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else []
            for name in names:
                top = name.split(".")[0]
                assert top in sys.stdlib_module_names or top in ("yaml", "__future__"), f"dlsq/{stem}.py imports {name}"
