"""Loading requirement documents: YAML files -> a validated, linked, ordered :class:`RequirementSet`.

``load_requirements(folder_or_files)`` collects *every* problem before raising one
:class:`~dlsq.models.errors.InputError`, each issue naming file, line, field, value and what was
expected, through the one validation path of :mod:`dlsq.models.validation` (graded issues: errors
stop the run, warnings are handed to the caller's ``warnings`` sink):

1. structure, by the pydantic models of :mod:`dlsq.verification.requirements.model`;
2. meaning, against the check registry and the other documents: the check exists, ``of`` is one of
   its targets, the criterion's unit is the check's unit, the options are declared by the check
   (type and choices), ``derived_from`` names known IDs, the links have no cycle, a
   ``decomposition`` requirement has children;
3. warnings: a requirement without a rationale, a random scope without an explicit seed.

The order is parents before children (Kahn's topological sort, ties broken by ID).
"""
from __future__ import annotations

import hashlib
import math
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable

from pydantic import BaseModel, ValidationError

from dlsq import paper_requirements as _shipped
from dlsq.models.errors import InputError, Issue
from dlsq.models.validation import IssueCollector, open_input, real_path, yaml_files
from dlsq.models.yamlsrc import LineMap

from dlsq.verification.catalog import all_checks
from dlsq.verification.checks.measured import requirement_data_issues
from dlsq.verification.requirements.model import KNOWN_UNITS, Requirement, RequirementSet

__all__ = ["load_requirements", "default_requirements_dir", "SHIPPED_REQUIREMENTS_DIR", "REQUIREMENTS_DIR"]

#: The shipped Nam & Hong (2002) set (``dlsq.paper_requirements``; the repository's requirements/).
SHIPPED_REQUIREMENTS_DIR = Path(next(iter(_shipped.__path__))).resolve()
#: The shipped set (kept for callers of the old name; the CLI default is default_requirements_dir()).
REQUIREMENTS_DIR = SHIPPED_REQUIREMENTS_DIR


def default_requirements_dir(cwd: Path | None = None) -> tuple[Path, str]:
    """(folder, why): ``./requirements`` of the working folder when it exists, else the shipped set."""
    local = (cwd or Path.cwd()) / "requirements"
    if local.is_dir():
        return local.resolve(), "./requirements"
    return SHIPPED_REQUIREMENTS_DIR, "the shipped Nam & Hong (2002) requirement set"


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


def _option_domain(name: str, opt, value) -> str | None:
    """The option's declared domain (``registry.Domain``) in words when ``value`` lies outside it."""
    return opt.problem(name, value)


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
        outside = spec.limit_problem(v.criterion.value)
        if outside:
            err("verification.criterion.value", f"limit of check '{v.check}' outside its domain",
                v.criterion.value, outside)
    opts = {}
    for key, value in v.options.items():
        if key not in spec.options:
            err(f"verification.options.{key}", f"unknown option of check '{v.check}'", key,
                f"one of {sorted(spec.options)}" if spec.options else "no options (the check declares none)")
            continue
        converted, problem = _option_value(spec.options[key], value)
        outside = None if problem else _option_domain(key, spec.options[key], converted)
        if problem:
            err(f"verification.options.{key}", "invalid option value", value, problem)
        elif outside:
            err(f"verification.options.{key}", f"option '{key}' of check '{v.check}' outside its domain",
                value, outside)
        else:
            opts[key] = converted
    filled = {k: o.default for k, o in spec.options.items()}
    filled.update(opts)
    new_v = v.model_copy(update={"options": filled})
    return issues, req.model_copy(update={"verification": new_v})


def _collect_paths(folder_or_files, ignored: list) -> tuple[list[Path], list[Issue]]:
    if isinstance(folder_or_files, (str, Path)):
        items = [Path(folder_or_files)]
    else:
        items = [Path(p) for p in folder_or_files]
    paths: list[Path] = []
    issues: list[Issue] = []
    for p in items:
        if p.is_dir():
            found, unreadable = yaml_files(p, ignored)     # recursive: a folder is read whole or refused
            issues.extend(unreadable)
            if not found and not unreadable:
                issues.append(Issue(str(p), None, "<folder>", "no requirement files", str(p),
                                    "at least one <ID>.yaml file"))
            paths.extend(found)
        elif p.exists():
            paths.append(p)
        elif p.is_symlink():
            issues.append(Issue(str(p), None, "<file>", "dangling symbolic link or symbolic-link loop", str(p),
                                "a link to an existing requirement file or folder"))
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


def _warnings(ctx: IssueCollector, req: Requirement, data: dict) -> None:
    """Graded issues that do not stop a run (reported, recorded in results.json)."""
    if not req.rationale.strip():
        ctx.warn("rationale", "no rationale", "", "why the limit is what it is (reviewers and waivers need it)")
    d = req.verification.data
    if d is not None and not d.synthetic and "synthetic" in Path(d.file).name.lower():
        ctx.warn("verification.data", "the data file's name says synthetic but the data are not marked so",
                 d.file, "synthetic: true in verification.data (records then say 'synthetic')")
    scope = (data.get("verification") or {}).get("scope")
    if isinstance(scope, dict) and scope.get("random") and "seed" not in scope:
        ctx.warn("verification.scope", "random samples without an explicit seed (seed 0 is used)",
                 f"random: {scope['random']}", "seed: S, so the draw is stated in the document")


def load_requirements(folder_or_files, *, external_ids: Iterable[str] = (),
                      warnings: list | None = None) -> RequirementSet:
    """Read and validate requirement documents.

    ``folder_or_files``: a folder (every ``*.yaml`` / ``*.yml`` in it, extension in any letter case,
    and, recursively, in its subfolders: ``models.validation.yaml_files``) or a list of files and
    folders.  Every file read is part of the set (and of its configuration ID); an ID given twice
    anywhere is an error naming both files; every other file of a folder is named in an "ignored"
    warning (unless it is a measured-data file of a requirement).
    ``external_ids``: IDs that ``derived_from`` may name without being loaded (``dlsq check`` on
    single files).  Raises :class:`models.InputError` with every error found; warnings are
    appended to ``warnings`` when given.
    """

    checks = all_checks()
    ignored: list[Issue] = []
    paths, issues = _collect_paths(folder_or_files, ignored)
    loaded: dict[str, tuple[Requirement, IssueCollector, Path]] = {}
    collectors: list[IssueCollector] = []
    hashes: dict[str, str] = {}
    data_hashes: dict[str, str] = {}
    for path in paths:
        try:
            data, ctx = open_input(path)
        except InputError as exc:
            issues.extend(exc.issues)
            continue
        lines = ctx.lines
        collectors.append(ctx)
        hashes[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
        if isinstance(data, dict) and "rig" in data and "verification" not in data:
            ctx.err("<root>", "a rig file, not a requirement document", path.name,
                    "only requirement documents in a requirement folder (give a rig with --rig PATH)", line=1)
            continue
        if not isinstance(data, dict):
            ctx.err("<root>", "must be a mapping", type(data).__name__ if data is not None else "an empty file",
                    "a requirement document with keys id, title, text, source, verification", line=lines.line(""))
            continue
        try:
            req = Requirement.model_validate(data)
        except ValidationError as exc:
            ctx.extend(_pydantic_issues(exc, lines))
            continue
        if req.id != path.stem:
            ctx.err("id", "ID does not match the file name", req.id,
                    f"'{path.stem}' (or rename the file to {req.id}{path.suffix})")
        if req.id in loaded:
            ctx.err("id", f"duplicate ID (also in {loaded[req.id][2]})", req.id, "each ID once")
            continue
        sem, req = _semantic_issues(req, lines, checks)
        ctx.extend(sem)
        if req.verification.method == "test" or req.verification.data is not None:
            found, req, files = requirement_data_issues(req, checks.get(req.verification.check), lines, path)
            ctx.extend(found)
            data_hashes.update(files)
        _warnings(ctx, req, data)
        loaded[req.id] = (req, ctx, path)

    reqs = {i: t[0] for i, t in loaded.items()}
    known = set(reqs) | set(external_ids)
    for i, (req, ctx, _path) in loaded.items():
        for k, parent in enumerate(req.derived_from):
            if parent not in known:
                ctx.err(f"derived_from.{k}", "unknown requirement ID", parent, f"one of {sorted(known)}",
                        line=ctx.lines.line(("derived_from", k)))
        if req.verification.method == "decomposition" and not any(i in r.derived_from for r in reqs.values()):
            ctx.err("verification.method", "a decomposition requirement needs children", "decomposition",
                    "at least one requirement with this ID in its derived_from")
    for cyc in _cycles(reqs):
        loaded[cyc[0]][1].err("derived_from", "link cycle", " -> ".join(cyc), "derived_from links that form no cycle")
    for ctx in collectors:
        issues.extend(ctx.errors)
    if issues:
        raise InputError(issues)
    if warnings is not None:
        data = {real_path(f) for f in data_hashes}
        warnings.extend(w for w in ignored if real_path(w.file) not in data)
        warnings.extend(w for ctx in collectors for w in ctx.warnings)
    order = _order(reqs)
    return RequirementSet(
        requirements=tuple(reqs[i] for i in order),
        files=MappingProxyType(dict(hashes)),
        locations=MappingProxyType({i: str(loaded[i][2]) for i in order}),
        data_files=MappingProxyType(dict(data_hashes)),
    )
