"""The JSON Schema of a requirement document (``requirements/schema.json``, for editors).

Generated from the pydantic models of :mod:`dlsq.verification.requirements.model` plus the
registered checks (an enum of names, and per check its targets, unit and options).  Regenerate
after adding a check::

    python -m dlsq.verification.requirements.schema > requirements/schema.json
"""
from __future__ import annotations

import json
import sys

from dlsq.verification.catalog import all_checks
from dlsq.verification.requirements.model import Requirement

__all__ = ["json_schema", "schema_text", "main", "SCHEMA_COMMAND"]

#: The documented regeneration command (README, tests).
SCHEMA_COMMAND = "python -m dlsq.verification.requirements.schema > requirements/schema.json"


def _option_schema(opt) -> dict:
    types = {float: {"type": "number"}, int: {"type": "integer"}, bool: {"type": "boolean"},
             str: {"type": "string"}, tuple: {"type": "array"}, list: {"type": "array"}}
    out = dict(types.get(opt.type, {}))
    out["description"] = opt.description
    if opt.choices is not None:
        out["enum"] = list(opt.choices)
    if opt.domain is not None:           # the option's declared domain (registry.Domain)
        out.update(opt.domain.json_schema())
        out["description"] += f" (domain: {opt.domain.text()})"
    if opt.default is not None:
        out["default"] = list(opt.default) if isinstance(opt.default, tuple) else opt.default
    return out


def json_schema() -> dict:
    """JSON Schema of a requirement document: the pydantic model plus the registered checks
    (an enum of names, and per check its targets, unit and options)."""

    checks = all_checks()
    schema = Requirement.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "DLS requirement document"
    ver = schema["$defs"]["Verification"]
    ver["properties"]["check"] = {"description": "a registered check", "enum": sorted(checks), "type": "string"}
    ver["allOf"] = [
        {
            "if": {"properties": {"check": {"const": name}}, "required": ["check"]},
            "then": {"properties": {
                "of": {"enum": list(spec.targets)},
                "criterion": {"properties": {"unit": {"const": spec.unit},
                                             **({"value": {**spec.limit.json_schema(),
                                                           "description": f"the limit: {spec.limit.text('value')}"
                                                                          f" ({spec.limit_reason})"}}
                                                if spec.limit is not None else {})}},
                "options": {"type": "object", "additionalProperties": False,
                            "properties": {k: _option_schema(o) for k, o in sorted(spec.options.items())}},
            }},
        }
        for name, spec in sorted(checks.items())
    ]
    return schema


def schema_text() -> str:
    return json.dumps(json_schema(), indent=2, sort_keys=True) + "\n"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv not in ([], ["--schema"]):
        print(f"usage: {SCHEMA_COMMAND}", file=sys.stderr)
        return 2
    sys.stdout.write(schema_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
