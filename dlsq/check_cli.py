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

__all__ = ["cmd_check", "cmd_list", "print_warnings", "requirements_dir", "rig_or_none", "load_run_inputs"]


def requirements_dir(args, rig=None) -> Path:
    """The requirement set a command reads: ``--requirements`` when given; else the folder ``rig``
    declares (``requirements: <folder>`` in the rig file); else -- a rig that declares
    ``shipped`` or none, or no rig -- ``./requirements`` of the working folder when there is one
    (a checkout's copy of the shipped set, or a project's own set: the record then says how much
    of the rig's declared set it covers), else the shipped set.  Said on stderr unless given."""
    if args.requirements is not None:
        return Path(args.requirements)
    from dlsq.models.rig import SHIPPED_SET

    declared = getattr(rig, "requirements", None)
    if declared is not None and declared != SHIPPED_SET:
        folder = Path(declared)
        print(f"dlsq: requirements from the set the rig declares ({folder})", file=sys.stderr)
        return folder
    folder, why = default_requirements_dir()
    print(f"dlsq: requirements from {why} ({folder})", file=sys.stderr)
    return folder



def load_run_inputs(rig_file, overrides, requirements_of, waiver_files, today, issues: list, warnings: list):
    """(rig, requirement set, waivers) of a run -- ``dlsq qualify``'s and ``dlsq verify``'s re-run
    alike -- every problem added to ``issues`` (the caller raises them together, before any
    computation) and every warning to ``warnings``.  ``requirements_of(rig)``: the requirement
    folder (it may depend on the rig's declared set; ``rig`` is None when the rig did not load);
    ``today``: the date the waivers' expiry is judged on."""
    from dlsq.models import load_rig
    from dlsq.verification.requirements import load_requirements

    rig = reqs = None
    try:
        rig = load_rig(rig_file, overrides=tuple(overrides), warnings=warnings)
    except InputError as exc:
        issues += exc.issues
    try:
        reqs = load_requirements(requirements_of(rig), warnings=warnings)
    except InputError as exc:
        issues += exc.issues
    waivers: tuple = ()
    if waiver_files:
        from dlsq.verification.requirements.waivers import load_waivers

        try:
            waivers = load_waivers(waiver_files, requirement_ids=reqs.ids if reqs is not None else None,
                                   warnings=warnings, today=today)
        except InputError as exc:
            issues += exc.issues
    return rig, reqs, waivers


def rig_or_none(rig_file):
    """The rig of ``rig_file`` (a path or a name), or None when it does not load (the command that
    loads it again reports why)."""
    from dlsq.models import load_rig

    try:
        return load_rig(rig_file)
    except InputError:
        return None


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


def _check_files(raw_paths, ignored: list) -> tuple[dict, list[Issue]]:
    """Every YAML file named or inside a named folder (recursively, ``models.validation.yaml_files``),
    sorted by kind (recognised by content); dangling links and link loops are issues; a folder's
    other files are named in ``ignored`` (warnings)."""
    from dlsq.models.validation import yaml_files
    from dlsq.models.yamlsrc import load_yaml

    kinds: dict[str, list[Path]] = {"rig": [], "requirement": [], "waiver": []}
    issues: list[Issue] = []
    for raw in raw_paths:
        p = Path(raw)
        if p.is_dir():
            files, unreadable = yaml_files(p, ignored)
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
                        scanned: set | None = None, warnings: list | None = None,
                        data_files: set | None = None) -> tuple[int, list[Issue], tuple]:
    """Validate requirement files in the context of a requirement set: ``context`` (--requirements)
    or each file's own folder (recursively).  Files already checked (``scanned``) are not loaded
    again as context; an error in a context file is reported at that file, said to be context.
    Returns (count, issues, IDs known in the set); the measured-data files the requirements read
    are added to ``data_files``."""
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
    if data_files is not None:
        data_files.update(real_path(Path(f)) for f in loaded.data_files)
    n = sum(1 for path in loaded.locations.values() if real_path(Path(path)) not in sib)
    return n, [], loaded.ids


def cmd_check(args, argv) -> int:
    from dlsq.models import load_rig
    from dlsq.models.validation import real_path

    from dlsq.verification.requirements.requirement_set import declared_folder
    from dlsq.verification.requirements.waivers import load_waivers

    ignored: list[Issue] = []
    kinds, issues = _check_files(args.paths, ignored)
    warnings: list[Issue] = []
    data_files: set = set()
    context = Path(args.requirements) if args.requirements else None
    if context is not None and not context.is_dir():
        issues.append(Issue(str(context), None, "--requirements", "requirement folder not found", str(context),
                            "an existing folder of requirement files"))
        context = None
    n_rigs = 0
    declared: list[Path] = []
    for f in kinds["rig"]:
        try:
            rig = load_rig(f, warnings=warnings)
            n_rigs += 1
        except InputError as exc:
            issues += exc.issues
            continue
        folder = declared_folder(rig)
        if folder is not None and real_path(folder) not in {real_path(d) for d in declared}:
            declared.append(folder)
    # a rig is checked with the requirement set it declares -- the default, as for qualify: when no
    # requirement file or --requirements is given
    if declared and not kinds["requirement"] and context is None:
        more, more_issues = _check_files(declared, ignored)
        issues += more_issues
        have = {real_path(f) for f in kinds["requirement"]}
        kinds["requirement"] += [f for f in more["requirement"] if real_path(f) not in have]
    n_reqs, ids = 0, None
    if kinds["requirement"]:
        scanned = {real_path(f) for fs in kinds.values() for f in fs} | {real_path(i.file) for i in issues}
        n_reqs, found, ids = _check_requirements(kinds["requirement"], context, scanned, warnings, data_files)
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
    warnings[:0] = [w for w in ignored if real_path(Path(w.file)) not in data_files]
    print_warnings("check", warnings)
    extra = f", {n_waivers} waiver(s)" if kinds["waiver"] else ""
    print(f"ok: {n_reqs} requirement(s), {n_rigs} rig file(s){extra} valid")
    return 0


def _requirements_set_ids(folder: Path) -> tuple:
    from dlsq.verification.requirements import load_requirements

    return load_requirements(folder).ids


def cmd_list(args, argv) -> int:
    from dlsq.verification.requirements import load_requirements

    from dlsq.models import load_rig
    from dlsq.models.rig import rig_path

    rig = None
    if args.requirements is None:
        rig = load_rig(rig_path(args.rig))     # a bad rig is bad input here as for qualify
    reqs = load_requirements(requirements_dir(args, rig))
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
