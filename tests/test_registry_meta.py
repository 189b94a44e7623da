"""Meta-test of the check registry (Hypothesis-style): every registered check is documented,
tested and known to the requirement schema."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from dlsq.verification.catalog import all_checks
from dlsq.verification.registry import TARGETS

TESTS = Path(__file__).resolve().parent
SCHEMA = TESTS.parent / "requirements" / "schema.json"
CHECKS = sorted(all_checks())


def _marked_names() -> set:
    """Names in ``@pytest.mark.check("<name>")`` anywhere in tests/ (source text, so a test
    parametrised over checks must still name each one)."""
    pat = re.compile(r"""mark\.check\(\s*["']([A-Za-z0-9_]+)["']\s*\)""")
    return {m for p in TESTS.rglob("*.py") for m in pat.findall(p.read_text(encoding="utf-8"))}


def test_registry_is_not_empty():
    assert {"stability", "bandwidth", "gain_margin", "phase_margin", "m_circle_peak"} <= set(CHECKS)


@pytest.mark.parametrize("name", CHECKS)
def test_check_has_a_docstring(name):
    spec = all_checks()[name]
    assert spec.definition.strip(), f"check {name!r} has no docstring (its definition in the report)"
    assert spec.summary


@pytest.mark.parametrize("name", CHECKS)
def test_check_has_a_marked_unit_test(name):
    assert name in _marked_names(), f'no test marked @pytest.mark.check("{name}") in tests/'


@pytest.mark.parametrize("name", CHECKS)
def test_check_is_in_the_schema_enum(name):
    schema = json.loads(SCHEMA.read_text(encoding="utf-8"))
    enum = schema["$defs"]["Verification"]["properties"]["check"]["enum"]
    assert name in enum, "regenerate: python -m dlsq.verification.requirements.schema > requirements/schema.json"


@pytest.mark.parametrize("name", CHECKS)
def test_check_declaration_is_well_formed(name):
    spec = all_checks()[name]
    assert spec.targets and set(spec.targets) <= set(TARGETS)
    assert isinstance(spec.unit, str) and spec.unit
    for oname, opt in spec.options.items():
        assert opt.description, f"option {name}.{oname} has no description"
        if opt.choices is not None:
            assert opt.default in opt.choices
