"""Requirement documents: one YAML file per requirement, the file name is the ID (as Doorstop).

``load_requirements(folder_or_files)`` reads, validates and links the documents and returns a
frozen, ordered :class:`RequirementSet`.  Validation runs in two passes and collects *every*
problem before raising one :class:`models.InputError`:

1. structure, by the pydantic models below (frozen, strict, ``extra="forbid"``: a misspelled key
   is an error, never ignored);
2. meaning, against the check registry and the other documents: the check exists, ``of`` is one of
   its targets, the criterion's unit is the check's unit, the options are declared by the check
   (type and choices), ``derived_from`` names known IDs, the links have no cycle, a
   ``decomposition`` requirement has children.

Each issue names the file, the line (from :func:`models.yamlsrc.load_yaml`), the field, the value
and what was expected.  ``python -m verification.requirements --schema`` prints the JSON Schema
(``requirements/schema.json``) generated from the same models plus the registered check names.
"""
from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any, Iterable, Literal, Mapping

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from dlsq import paper_requirements as _shipped
from dlsq.models.errors import InputError, Issue
from dlsq.models.units import DIMENSIONS
from dlsq.models.yamlsrc import LineMap, load_yaml

from .catalog import all_checks
from .checks.measured import requirement_data_issues
from .measured_data import MeasuredData

__all__ = [
    "Criterion", "Scope", "Verification", "Requirement", "RequirementSet", "load_requirements",
    "json_schema", "REQUIREMENTS_DIR", "METHODS", "OPERATORS", "ID_PATTERN", "KNOWN_UNITS",
]

#: The repository's requirement folder (the CLI's and the plugin's default).
SHIPPED_REQUIREMENTS_DIR = Path(next(iter(_shipped.__path__))).resolve()
#: Default requirement folder: ``./requirements`` when it exists, else the shipped paper set.
REQUIREMENTS_DIR = SHIPPED_REQUIREMENTS_DIR


def default_requirements_dir(cwd: Path | None = None) -> tuple[Path, str]:
    """(folder, why): ``./requirements`` of the working folder when it exists, else the shipped set."""
    local = (cwd or Path.cwd()) / "requirements"
    if local.is_dir():
        return local.resolve(), "./requirements"
    return SHIPPED_REQUIREMENTS_DIR, "the shipped Nam & Hong (2002) requirement set"

METHODS = ("analysis", "simulation", "inspection", "decomposition", "test")
OPERATORS = ("<", "<=", ">", ">=")
ID_PATTERN = r"^[A-Z][A-Z0-9]*(-[A-Z0-9]+)+$"
#: Units a criterion may be stated in (besides the units of the registered checks).
KNOWN_UNITS = frozenset({u for table in DIMENSIONS.values() for u in table}
                        | {"dB", "deg", "%", "s", "ms", "Hz", "rad/s", "1", "lbf", "in"})

_STRICT = ConfigDict(strict=True, frozen=True, extra="forbid")
_Text = Annotated[str, Field(min_length=1)]


class Criterion(BaseModel):
    """``value op limit``: the metric of every sample must satisfy it."""

    model_config = _STRICT
    op: Literal["<", "<=", ">", ">="] = Field(description="comparison of the metric with the limit")
    value: float = Field(allow_inf_nan=False, description="the limit, in `unit`")
    unit: _Text = Field(description="must equal the registered check's unit")

    @property
    def sense(self) -> str:
        """'min' when small metric values are the bad ones (>=, >), else 'max'."""
        return "min" if self.op in (">", ">=") else "max"

    def holds(self, values):
        import numpy as np

        v = np.asarray(values, dtype=float)
        with np.errstate(invalid="ignore"):
            return {"<": v < self.value, "<=": v <= self.value,
                    ">": v > self.value, ">=": v >= self.value}[self.op]

    def margin(self, value: float) -> float:
        """Signed distance to the limit in the criterion's unit; >= 0 passes (for < and >, 0 fails)."""
        return value - self.value if self.op in (">", ">=") else self.value - value

    def text(self) -> str:
        return f"{self.op} {self.value:g} {self.unit}"


class Scope(BaseModel):
    """Which points of the uncertainty box are evaluated."""

    model_config = _STRICT
    nominal: bool = Field(True, description="the rig's nominal plant")
    vertices: bool = Field(True, description="the 8 extreme cases of Eq. 7")
    grid: int = Field(0, ge=0, le=50, description="points per axis of a full grid (0: none)")
    random: int = Field(0, ge=0, le=1_000_000, description="number of seeded uniform random samples")
    seed: int = Field(0, ge=0, description="seed of the random samples (recorded in results.json)")
    worst_case_search: bool = Field(False, description="bounded local search from the worst samples")


class Verification(BaseModel):
    """How a requirement is verified.  ``decomposition``: the worst verdict of its children;
    ``test``: a check against measured rig data named in ``data`` (``verification.measured_data``)."""

    model_config = _STRICT
    method: Literal["analysis", "simulation", "inspection", "decomposition", "test"]
    check: str | None = Field(None, description="a registered check")
    of: str | None = Field(None, description="what the check is applied to (one of the check's targets)")
    criterion: Criterion | None = None
    data: MeasuredData | None = Field(None, description="measured data of a 'test' (file relative to the "
                                                        "requirement file; the loader resolves it)")
    scope: Scope = Field(default_factory=Scope)
    options: Annotated[dict[str, Any], Field(strict=False)] = Field(
        default_factory=dict, description="options declared by the check (defaults filled in by the loader)")


class Requirement(BaseModel):
    """One requirement document (``requirements/<id>.yaml``)."""

    model_config = _STRICT
    id: str = Field(pattern=ID_PATTERN, description="equals the file name without .yaml")
    title: _Text
    text: _Text = Field(description="the 'shall' statement")
    source: _Text = Field(description="where the requirement comes from (paper section, standard)")
    rationale: str = ""
    derived_from: Annotated[tuple[str, ...], Field(strict=False)] = Field(
        (), description="IDs of the parent requirements")
    verification: Verification

    @property
    def informative(self) -> bool:
        """An inspection with a check but no criterion: measured and shown, not judged on a limit."""
        return self.verification.method == "inspection" and self.verification.criterion is None


@dataclass(frozen=True)
class RequirementSet:
    """Loaded, validated requirements in a parent-before-child order."""

    requirements: tuple                       # tuple[Requirement, ...]
    files: Mapping[str, str]                  # path -> SHA-256 of every requirement file
    locations: Mapping[str, str] = field(default_factory=dict)   # id -> path
    data_files: Mapping[str, str] = field(default_factory=dict)  # path -> SHA-256 of measured data files

    @property
    def input_files(self) -> Mapping[str, str]:
        """Every file the set was read from (requirement documents and measured data): path -> SHA-256.
        The one hook for anything that identifies a qualification by its inputs."""
        return MappingProxyType({**dict(self.files), **dict(self.data_files)})

    def __iter__(self):
        return iter(self.requirements)

    def __len__(self) -> int:
        return len(self.requirements)

    def __getitem__(self, i):
        return self.requirements[i]

    @property
    def by_id(self) -> Mapping[str, Requirement]:
        return MappingProxyType({r.id: r for r in self.requirements})

    @property
    def ids(self) -> tuple:
        return tuple(r.id for r in self.requirements)

    def children(self, requirement_id: str) -> tuple:
        """Requirements whose ``derived_from`` names ``requirement_id``, in set order."""
        return tuple(r for r in self.requirements if requirement_id in r.derived_from)


# ---------------------------------------------------------------------------------------------
# loading


def _model_at(model: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The pydantic model class that owns the field at ``loc`` (for 'unknown key' messages)."""
    cur: Any = model
    for part in loc:
        if not (isinstance(cur, type) and issubclass(cur, BaseModel)) or part not in cur.model_fields:
            return None
        ann = cur.model_fields[part].annotation
        args = getattr(ann, "__args__", ())
        cur = next((a for a in (ann, *args) if isinstance(a, type) and issubclass(a, BaseModel)), ann)
    return cur if isinstance(cur, type) and issubclass(cur, BaseModel) else None


def _pydantic_issues(exc: ValidationError, lines: LineMap) -> list[Issue]:
    issues = []
    for err in exc.errors():
        loc = tuple(str(p) for p in err["loc"])
        path = ".".join(loc) or "<root>"
        kind = err["type"]
        if kind == "extra_forbidden":
            owner = _model_at(Requirement, loc[:-1]) if len(loc) > 1 else Requirement
            allowed = sorted(owner.model_fields) if owner else []
            issues.append(Issue(lines.file, lines.line(loc), path, "unknown key", loc[-1],
                                f"one of {allowed}" if allowed else None))
        elif kind == "missing":
            issues.append(Issue(lines.file, lines.line(loc[:-1]), path, f"missing field '{loc[-1]}'",
                                None, f"'{loc[-1]}' to be given"))
        else:
            msg = err["msg"]
            expected = msg[len("Input should be "):] if msg.startswith("Input should be ") else msg
            issues.append(Issue(lines.file, lines.line(loc), path, "invalid value", err.get("input"),
                                expected))
    return issues


def _option_value(opt, value):
    """Check ``value`` against a registry ``Option``; return (converted, problem or None)."""
    t = opt.type
    if t is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return None, "a finite number"
        value = float(value)
    elif t is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return None, "an integer"
    elif t is bool:
        if not isinstance(value, bool):
            return None, "true or false"
    elif t in (tuple, list):
        if not isinstance(value, list):
            return None, "a list"
        value = t(value)
    elif isinstance(t, type) and not isinstance(value, t):
        return None, f"a {t.__name__}"
    if opt.choices is not None and value not in opt.choices:
        return None, f"one of {list(opt.choices)}"
    return value, None


def _semantic_issues(req: Requirement, lines: LineMap, checks: dict) -> tuple[list[Issue], Requirement]:
    """Registry-dependent checks of one document; returns the issues and the document with the
    check's option defaults filled in."""
    issues: list[Issue] = []
    f = lines.file

    def err(path, message, value=None, expected=None):
        issues.append(Issue(f, lines.line(path), path, message, value, expected))

    v = req.verification
    if v.method == "decomposition":
        for key in ("check", "of", "criterion"):
            if getattr(v, key) is not None:
                err(f"verification.{key}", "a decomposition requirement has no check of its own",
                    getattr(v, key) if key != "criterion" else v.criterion.model_dump(),
                    "no 'check', 'of' or 'criterion' (its verdict is the worst of its children's)")
        if v.options:
            err("verification.options", "a decomposition requirement has no options", v.options, "no options")
        return issues, req
    sc = v.scope
    if not (sc.nominal or sc.vertices or sc.grid or sc.random):
        err("verification.scope", "scope selects no samples", sc.model_dump(),
            "at least one of nominal: true, vertices: true, grid: k (k >= 2), random: N (N >= 1)")
    if sc.grid == 1:
        err("verification.scope.grid", "a grid needs at least 2 points per axis (the faces)", 1, "0 (none) or >= 2")
    if v.check is None:
        err("verification", "missing field 'check'", None, f"one of {sorted(checks)}")
        return issues, req
    spec = checks.get(v.check)
    if spec is None:
        err("verification.check", "unknown check", v.check, f"one of {sorted(checks)}")
        return issues, req
    if v.of is None:
        err("verification", "missing field 'of'", None, f"one of {list(spec.targets)}")
    elif v.of not in spec.targets:
        err("verification.of", f"not a target of check '{v.check}'", v.of, f"one of {list(spec.targets)}")
    if v.criterion is None:
        if v.method != "inspection":
            err("verification", "missing field 'criterion'", None,
                "{op, value, unit} (only an informative 'inspection' may omit it)")
    else:
        unit = v.criterion.unit
        known = KNOWN_UNITS | {s.unit for s in checks.values()}
        if unit not in known:
            err("verification.criterion.unit", "unknown unit", unit, f"'{spec.unit}' (the unit of check '{v.check}')")
        elif unit != spec.unit:
            err("verification.criterion.unit", f"unit does not match check '{v.check}'", unit, f"'{spec.unit}'")
    opts = {}
    for key, value in v.options.items():
        if key not in spec.options:
            err(f"verification.options.{key}", f"unknown option of check '{v.check}'", key,
                f"one of {sorted(spec.options)}" if spec.options else "no options (the check declares none)")
            continue
        converted, problem = _option_value(spec.options[key], value)
        if problem:
            err(f"verification.options.{key}", "invalid option value", value, problem)
        else:
            opts[key] = converted
    filled = {k: o.default for k, o in spec.options.items()}
    filled.update(opts)
    new_v = v.model_copy(update={"options": filled})
    return issues, req.model_copy(update={"verification": new_v})


def _collect_paths(folder_or_files) -> tuple[list[Path], list[Issue]]:
    if isinstance(folder_or_files, (str, Path)):
        items = [Path(folder_or_files)]
    else:
        items = [Path(p) for p in folder_or_files]
    paths: list[Path] = []
    issues: list[Issue] = []
    for p in items:
        if p.is_dir():
            found = sorted(list(p.glob("*.yaml")) + list(p.glob("*.yml")))
            if not found:
                issues.append(Issue(str(p), None, "<folder>", "no requirement files", str(p),
                                    "at least one <ID>.yaml file"))
            paths.extend(found)
        elif p.exists():
            paths.append(p)
        else:
            issues.append(Issue(str(p), None, "<file>", "file or folder not found", str(p),
                                "an existing requirement file or folder"))
    if not items:
        issues.append(Issue("<requirements>", None, "<folder>", "no requirement files given", None,
                            "a folder or files"))
    return paths, issues


def _order(reqs: dict[str, Requirement]) -> list[str]:
    """Parents before children (Kahn's topological sort), ties broken by ID."""
    import heapq

    parents = {i: {p for p in r.derived_from if p in reqs} for i, r in reqs.items()}
    ready = [i for i, ps in parents.items() if not ps]
    heapq.heapify(ready)
    out: list[str] = []
    while ready:
        i = heapq.heappop(ready)
        out.append(i)
        for j, ps in parents.items():
            if i in ps:
                ps.discard(i)
                if not ps:
                    heapq.heappush(ready, j)
    out += sorted(set(reqs) - set(out))     # only on a cycle, which is already an error
    return out


def _cycles(reqs: dict[str, Requirement]) -> list[list[str]]:
    """Every link cycle once, as a list of IDs (a -> b: a is derived_from b)."""
    state: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(i):
        state[i] = 1
        stack.append(i)
        for p in reqs[i].derived_from:
            if p not in reqs:
                continue
            if state.get(p) == 1:
                found.append(stack[stack.index(p):] + [p])
            elif p not in state:
                visit(p)
        stack.pop()
        state[i] = 2

    for i in sorted(reqs):
        if i not in state:
            visit(i)
    return found


def load_requirements(folder_or_files, *, external_ids: Iterable[str] = ()) -> RequirementSet:
    """Read and validate requirement documents.

    ``folder_or_files``: a folder (every ``*.yaml`` in it) or a list of files and folders.
    ``external_ids``: IDs that ``derived_from`` may name without being loaded (``dlsq check`` on
    single files).  Raises :class:`models.InputError` with every issue found.
    """

    checks = all_checks()
    paths, issues = _collect_paths(folder_or_files)
    loaded: dict[str, tuple[Requirement, LineMap, Path]] = {}
    hashes: dict[str, str] = {}
    data_hashes: dict[str, str] = {}
    for path in paths:
        try:
            data, lines = load_yaml(path)
        except InputError as exc:
            issues.extend(exc.issues)
            continue
        hashes[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
        if not isinstance(data, dict):
            issues.append(Issue(str(path), lines.line(""), "<root>", "must be a mapping",
                                type(data).__name__ if data is not None else "an empty file",
                                "a requirement document with keys id, title, text, source, verification"))
            continue
        try:
            req = Requirement.model_validate(data)
        except ValidationError as exc:
            issues.extend(_pydantic_issues(exc, lines))
            continue
        if req.id != path.stem:
            issues.append(Issue(str(path), lines.line("id"), "id", "ID does not match the file name", req.id,
                                f"'{path.stem}' (or rename the file to {req.id}{path.suffix})"))
        if req.id in loaded:
            other = loaded[req.id][2]
            issues.append(Issue(str(path), lines.line("id"), "id", f"duplicate ID (also in {other})", req.id,
                                "each ID once"))
            continue
        sem, req = _semantic_issues(req, lines, checks)
        issues.extend(sem)
        if req.verification.method == "test" or req.verification.data is not None:
            found, req, files = requirement_data_issues(req, checks.get(req.verification.check), lines, path)
            issues.extend(found)
            data_hashes.update(files)
        loaded[req.id] = (req, lines, path)

    reqs = {i: t[0] for i, t in loaded.items()}
    known = set(reqs) | set(external_ids)
    for i, (req, lines, path) in loaded.items():
        for k, parent in enumerate(req.derived_from):
            if parent not in known:
                issues.append(Issue(str(path), lines.line(("derived_from", k)), f"derived_from.{k}",
                                    "unknown requirement ID", parent, f"one of {sorted(known)}"))
        if req.verification.method == "decomposition" and not any(i in r.derived_from for r in reqs.values()):
            issues.append(Issue(str(path), lines.line("verification.method"), "verification.method",
                                "a decomposition requirement needs children", "decomposition",
                                "at least one requirement with this ID in its derived_from"))
    for cyc in _cycles(reqs):
        req, lines, path = loaded[cyc[0]]
        issues.append(Issue(str(path), lines.line("derived_from"), "derived_from", "link cycle",
                            " -> ".join(cyc), "derived_from links that form no cycle"))
    if issues:
        raise InputError(issues)
    order = _order(reqs)
    return RequirementSet(
        requirements=tuple(reqs[i] for i in order),
        files=MappingProxyType(dict(hashes)),
        locations=MappingProxyType({i: str(loaded[i][2]) for i in order}),
        data_files=MappingProxyType(dict(data_hashes)),
    )


# ---------------------------------------------------------------------------------------------
# JSON Schema


def _option_schema(opt) -> dict:
    types = {float: {"type": "number"}, int: {"type": "integer"}, bool: {"type": "boolean"},
             str: {"type": "string"}, tuple: {"type": "array"}, list: {"type": "array"}}
    out = dict(types.get(opt.type, {}))
    out["description"] = opt.description
    if opt.choices is not None:
        out["enum"] = list(opt.choices)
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
                "criterion": {"properties": {"unit": {"const": spec.unit}}},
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
    if argv != ["--schema"]:
        print("usage: python -m verification.requirements --schema > requirements/schema.json", file=sys.stderr)
        return 2
    sys.stdout.write(schema_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
