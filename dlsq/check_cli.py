"""``dlsq check PATH...`` (validate requirement, rig and waiver files or folders; exit 0 or 2) and
``dlsq list`` (the requirements with their IDs, sources and links).

Each YAML file is recognised by its content (rig, requirement or waiver); a single requirement
file is checked against the requirement set of its own folder or of ``--requirements DIR``; the
warnings ``dlsq qualify`` would print are printed too (``print_warnings``).
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from dlsq.models.errors import InputError, Issue
from dlsq.verification.requirements import default_requirements_dir

__all__ = ["cmd_check", "cmd_list", "print_warnings", "requirements_dir"]


def requirements_dir(args) -> Path:
    """``--requirements`` when given; else ``./requirements`` or the shipped set (said on stderr)."""
    if args.requirements is not None:
        return Path(args.requirements)
    folder, why = default_requirements_dir()
    print(f"dlsq: requirements from {why} ({folder})", file=sys.stderr)
    return folder



def print_warnings(command: str, warnings) -> None:
    for w in warnings:
        text = w.format() if hasattr(w, "format") else str(w)
        prefix = "" if text.startswith("warning: ") else "warning: "
        print(f"dlsq {command}: {prefix}{text}", file=sys.stderr)


def _kind_of(data) -> str | None:
    """What a YAML document is, by its content: 'rig', 'requirement', 'waiver' or None."""
    first = data[0] if isinstance(data, list) and data else data
    if isinstance(data, dict) and "rig" in data:
        return "rig"
    if isinstance(data, dict) and ("verification" in data or ("id" in data and "title" in data)):
        return "requirement"
    if isinstance(first, dict) and "requirement" in first and ("justification" in first or "expires" in first):
        return "waiver"
    return None


def _check_files(raw_paths) -> tuple[dict, list[Issue]]:
    """Every YAML file named or inside a named folder (recursively, ``models.validation.yaml_files``),
    sorted by kind (recognised by content); dangling links and link loops are issues."""
    from dlsq.models.validation import yaml_files
    from dlsq.models.yamlsrc import load_yaml

    kinds: dict[str, list[Path]] = {"rig": [], "requirement": [], "waiver": []}
    issues: list[Issue] = []
    for raw in raw_paths:
        p = Path(raw)
        if p.is_dir():
            files, unreadable = yaml_files(p)
            issues += unreadable
            if not files and not unreadable:
                issues.append(Issue(str(p), None, "<folder>", "no YAML files in the folder", str(p),
                                    "a folder of requirement, rig or waiver files"))
        elif p.exists():
            files = [p]
        elif p.is_symlink():
            issues.append(Issue(str(p), None, "<file>", "dangling symbolic link or symbolic-link loop", str(p),
                                "a link to an existing requirement, rig or waiver file"))
            continue
        else:
            issues.append(Issue(str(p), None, "<file>", "file or folder not found", str(p),
                                "a requirement, rig or waiver YAML file, or a folder of them"))
            continue
        for f in files:
            try:
                data, _ = load_yaml(f)
            except InputError as exc:
                issues += exc.issues
                continue
            kind = _kind_of(data)
            if kind is None:
                issues.append(Issue(str(f), 1, "<root>", "not a requirement, rig or waiver document",
                                    type(data).__name__ if data is not None else "an empty file",
                                    "a requirement (id, title, verification), a rig (rig, servo_valve, ...) "
                                    "or a waiver (requirement, justification, expires)"))
            else:
                kinds[kind].append(f)
    return kinds, issues


def _context_siblings(folders, scanned: set) -> list[Path]:
    """Requirement documents of the context folders (recursively) that were not checked themselves."""
    from dlsq.models.validation import real_path, yaml_files
    from dlsq.models.yamlsrc import load_yaml

    out = []
    for d in folders:
        for s in yaml_files(d)[0]:
            if real_path(s) in scanned:
                continue
            try:
                data, _ = load_yaml(s)
            except InputError:
                out.append(s)            # broken: loading it reports it (as context)
                continue
            if _kind_of(data) == "requirement":
                out.append(s)
    return out


def _check_requirements(given: list[Path], context: Path | None,
                        scanned: set | None = None, warnings: list | None = None) -> tuple[int, list[Issue], tuple]:
    """Validate requirement files in the context of a requirement set: ``context`` (--requirements)
    or each file's own folder (recursively).  Files already checked (``scanned``) are not loaded
    again as context; an error in a context file is reported at that file, said to be context.
    Returns (count, issues, IDs known in the set)."""
    from dlsq.models.validation import real_path

    from dlsq.verification.requirements import load_requirements

    scanned = set(scanned or ()) | {real_path(q) for q in given}
    stems = {q.stem for q in given}
    folders = [context] if context is not None else sorted({q.parent for q in given})
    siblings = [s for s in _context_siblings(folders, scanned) if s.stem not in stems]
    sib = {real_path(s) for s in siblings}
    found: list = []
    try:
        loaded = load_requirements([*given, *siblings], warnings=found)
    except InputError as exc:
        own = [i for i in exc.issues if real_path(Path(i.file)) not in sib]
        ctx = [dataclasses.replace(i, message=f"{i.message} (in a requirement file of the set the given files "
                                              "are checked against)")
               for i in exc.issues if real_path(Path(i.file)) in sib]
        return 0, own + ctx, ()
    if warnings is not None:           # the same warnings as `dlsq qualify`, for the files checked
        warnings.extend(w for w in found if real_path(Path(w.file)) not in sib)
    n = sum(1 for path in loaded.locations.values() if real_path(Path(path)) not in sib)
    return n, [], loaded.ids


def cmd_check(args, argv) -> int:
    from dlsq.models import load_rig
    from dlsq.models.validation import real_path

    from dlsq.verification.requirements.waivers import load_waivers

    kinds, issues = _check_files(args.paths)
    warnings: list[Issue] = []
    context = Path(args.requirements) if args.requirements else None
    if context is not None and not context.is_dir():
        issues.append(Issue(str(context), None, "--requirements", "requirement folder not found", str(context),
                            "an existing folder of requirement files"))
        context = None
    n_rigs = 0
    for f in kinds["rig"]:
        try:
            load_rig(f, warnings=warnings)
            n_rigs += 1
        except InputError as exc:
            issues += exc.issues
    n_reqs, ids = 0, None
    if kinds["requirement"]:
        scanned = {real_path(f) for fs in kinds.values() for f in fs} | {real_path(i.file) for i in issues}
        n_reqs, found, ids = _check_requirements(kinds["requirement"], context, scanned, warnings)
        issues += found
    elif context is not None:
        try:
            ids = _requirements_set_ids(context)
        except InputError as exc:
            issues += exc.issues
    n_waivers = 0
    if kinds["waiver"]:
        try:
            n_waivers = len(load_waivers(kinds["waiver"], requirement_ids=ids or None, warnings=warnings))
        except InputError as exc:
            issues += exc.issues
    if issues:
        raise InputError(issues)
    print_warnings("check", warnings)
    extra = f", {n_waivers} waiver(s)" if kinds["waiver"] else ""
    print(f"ok: {n_reqs} requirement(s), {n_rigs} rig file(s){extra} valid")
    return 0


def _requirements_set_ids(folder: Path) -> tuple:
    from dlsq.verification.requirements import load_requirements

    return load_requirements(folder).ids


def cmd_list(args, argv) -> int:
    from dlsq.verification.requirements import load_requirements

    reqs = load_requirements(requirements_dir(args))
    for r in reqs:
        v = r.verification
        print(f"{r.id}  {r.title}")
        print(f"    source:       {r.source}")
        if v.method == "decomposition":
            how = "decomposition (worst verdict of its children)"
        elif v.criterion is None:
            how = f"informative, no limit: {v.check} of {v.of} computed and shown (method {v.method})"
        else:
            how = f"{v.method}: {v.check} of {v.of} {v.criterion.text()}"
        print(f"    verification: {how}")
        print(f"    derived from: {', '.join(r.derived_from) or '-'}")
        kids = [c.id for c in reqs.children(r.id)]
        print(f"    children:     {', '.join(kids) or '-'}")
        print(f"    file:         {reqs.locations.get(r.id, '')}")
    return 0
