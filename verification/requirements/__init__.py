"""Requirement documents: the public names of the model, the loader and the schema in one place.

The work is split by job: :mod:`dlsq.verification.requirements.model` (the pydantic models and
the loaded set), :mod:`dlsq.verification.requirements.loader` (reading, validating, linking and
ordering the YAML files) and :mod:`dlsq.verification.requirements.schema` (the generated JSON Schema,
``python -m dlsq.verification.requirements.schema > requirements/schema.json``).  ``python -m
dlsq.verification.requirements --schema`` prints the same schema.
"""
from __future__ import annotations

import sys

from dlsq.verification.requirements.loader import (REQUIREMENTS_DIR, SHIPPED_REQUIREMENTS_DIR,
                                                   default_requirements_dir, load_requirements)
from dlsq.verification.requirements.model import (ID_PATTERN, KNOWN_UNITS, MAX_RANDOM_SAMPLES, METHODS, OPERATORS,
                                                  Criterion, Requirement, RequirementSet, Scope, Verification)
from dlsq.verification.requirements.schema import SCHEMA_COMMAND, json_schema, schema_text
from dlsq.verification.requirements.schema import main as _schema_main

__all__ = [
    "Criterion", "Scope", "Verification", "Requirement", "RequirementSet", "load_requirements",
    "json_schema", "schema_text", "REQUIREMENTS_DIR", "SHIPPED_REQUIREMENTS_DIR", "default_requirements_dir",
    "METHODS", "OPERATORS", "ID_PATTERN", "KNOWN_UNITS", "MAX_RANDOM_SAMPLES", "SCHEMA_COMMAND", "main",
]


def main(argv=None) -> int:
    """``python -m dlsq.verification.requirements --schema``: the JSON Schema on stdout."""
    argv = sys.argv[1:] if argv is None else argv
    if argv != ["--schema"]:
        print(f"usage: {SCHEMA_COMMAND}", file=sys.stderr)
        return 2
    return _schema_main([])


if __name__ == "__main__":
    raise SystemExit(main())
