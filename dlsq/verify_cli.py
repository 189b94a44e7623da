"""``dlsq verify RESULTS``: the auditor's re-derivation of a qualification record.

    dlsq verify RESULTS [--rtol R] [--jobs N] [--quiet] [--unverified] [--public-key PUB]

1. reads the record as ``dlsq report`` does (structure, no key twice, ``record_digest`` matches
   its content; a record without a digest only with ``--unverified``) -- but an inconsistent
   record is not refused here: its inconsistencies are listed and re-derivation shows the truth;
2. checks every recorded input (``inputs``: path -> SHA-256, paths relative to the folder
   ``dlsq qualify`` ran in) against the file on disk: a missing or changed file makes
   re-deriving meaningless (exit 2, naming the file);
3. re-runs the recorded configuration in memory -- the rig file with the recorded ``--set``
   overrides, the requirement set, the waivers (applied on the run's own date, the date of
   ``configuration.started_at``), ``--samples``, ``--seed``, as the recorded
   ``configuration.command_line`` gives them -- and checks it read exactly the recorded inputs;
4. compares the re-derived record with the recorded one: every requirement's every field but
   its ``duration_s`` (verdict, worst case, margins, counts, certificate, statistics, per-sample
   evidence, message, waiver, ...), the overall verdict, counts, tally, proof coverage, rig, vertices, evidence,
   consistency findings, traceability and requirement set.  Comparison is exact (a run is
   deterministic); ``--rtol R`` accepts a float within R relative (another machine's floating
   point), never another verdict, count or text.  The re-run uses the recorded ``--jobs`` (else
   the default, as ``qualify``): the nonlinear simulation's values differ between one process and
   several (each run in a fresh process; ~1e-9 relative in the SIM worst values, up to ~1e-7 in
   their statistics and time histories), so one or several matters.

Exit 0: everything re-derived identically; 1: something differs (each difference on stdout:
requirement ID, field, recorded, re-derived) or the record's digest does not match its content
(edited after writing: said first, then re-derived to show what was changed); 2: bad input
(unreadable record, an input missing or changed, a record that holds no ``dlsq qualify`` command
line).  Nothing is
written: the run stays in memory.  Progress on stderr as ``dlsq qualify``'s (``--quiet``: none).
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import sys
from pathlib import Path

from dlsq.models.errors import InputError, Issue

__all__ = ["add_parser", "cmd_verify"]

#: at most this many differences listed per requirement or top-level key (the rest are counted)
_SHOWN = 12


def add_parser(sub, positive_int) -> None:
    vp = sub.add_parser("verify", help="re-derive a results.json: check its digest and inputs, re-run its "
                        "configuration, list every verdict or value that differs (exit 0 same, 1 differs, 2 bad input)")
    vp.add_argument("results", metavar="RESULTS", help="results.json or the output folder holding it")
    vp.add_argument("--rtol", type=_rtol, default=0.0, metavar="R",
                    help="accept a float within R relative of the recorded one (default 0: exact; verdicts, "
                    "counts and texts are always compared exactly)")
    vp.add_argument("--jobs", type=positive_int, default=None, metavar="N",
                    help="worker processes of the re-run (default: the recorded run's --jobs, else the cores "
                    "available, as qualify)")
    vp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    from dlsq.report_cli import add_record_options

    add_record_options(vp)
    vp.set_defaults(func=cmd_verify)


def _rtol(text: str) -> float:
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}") from None
    if not 0 <= v < 1:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}")
    return v


# ---------------------------------------------------------------------------------------------
# the recorded configuration


def _say(args, text: str) -> None:
    if not args.quiet:
        print(f"dlsq verify: {text}", file=sys.stderr)


def _recorded_args(doc: dict, src: Path):
    """The recorded ``dlsq qualify`` command line, parsed as ``dlsq qualify`` parses it."""
    import contextlib
    import io

    from dlsq.cli import build_parser

    line = (doc.get("configuration") or {}).get("command_line")
    if not (isinstance(line, list) and len(line) >= 2 and all(isinstance(a, str) for a in line)
            and line[1] == "qualify"):
        raise InputError.single(src, None, "configuration.command_line", "not a dlsq qualify command line: the "
                                "record cannot be re-derived by dlsq verify", line,
                                "a record written by dlsq qualify")
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = build_parser().parse_args(line[1:])
    except SystemExit:
        why = (err.getvalue().strip().splitlines() or ["argparse refused it"])[-1]
        raise InputError.single(src, None, "configuration.command_line", f"the recorded command line does not "
                                f"parse ({why})", " ".join(line), "a dlsq qualify command line") from None
    conf = doc.get("configuration") or {}
    for key in ("samples", "seed"):
        if key in conf and conf[key] != getattr(args, key):
            raise InputError.single(src, None, f"configuration.{key}", f"differs from the recorded command line's "
                                    f"--{key} ({getattr(args, key)!r})", conf[key], "the value the run used")
    return args


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


def _check_inputs(doc: dict, src: Path) -> list[Issue]:
    """Each recorded input against the file on disk (missing, unreadable, changed)."""
    issues = []
    inputs = doc.get("inputs")
    if not isinstance(inputs, dict) or not inputs:
        return [Issue(str(src), None, "inputs", "no recorded inputs: nothing to re-derive from", inputs,
                      "path -> SHA-256 of every input file")]
    for path, sha in inputs.items():
        p = Path(path)
        try:
            now = _sha256(p)
        except FileNotFoundError:
            issues.append(Issue(path, None, "<file>", "recorded input not found (the record's paths are relative to "
                                "the folder dlsq qualify ran in: run dlsq verify there)", None,
                                f"the file with SHA-256 {sha}"))
            continue
        except OSError as exc:
            issues.append(Issue(path, None, "<file>", f"recorded input cannot be read: {exc.strerror or exc}", None,
                                "a readable file"))
            continue
        if now != sha:
            issues.append(Issue(path, None, "<file>", f"changed since the record was written (SHA-256 now {now}): "
                                "re-deriving would not re-run the recorded configuration", None,
                                f"the file with the recorded SHA-256 {sha} (restore it, e.g. from version control "
                                "at the record's git commit)"))
    return issues


def _rig_path(doc: dict, args) -> str:
    """The rig file the run read: the recorded input whose SHA-256 and name are the rig's (its
    SHA-256 was checked against the file on disk)."""
    rig = doc.get("rig") or {}
    name = Path(str(rig.get("file") or "")).name
    for path, sha in (doc.get("inputs") or {}).items():
        if sha == rig.get("sha256") and Path(path).name == name:
            return path
    return str(rig.get("file") or args.rig)


def _requirements_dir(doc: dict, args) -> Path:
    if args.requirements is not None:
        return Path(args.requirements)
    path = (doc.get("requirement_set") or {}).get("path")
    if isinstance(path, str) and Path(path).is_dir():
        return Path(path)
    from dlsq.check_cli import requirements_dir

    return requirements_dir(args)


def _run_date(doc: dict, src: Path) -> _dt.date:
    started = (doc.get("configuration") or {}).get("started_at")
    try:
        return _dt.date.fromisoformat(str(started)[:10])
    except ValueError:
        raise InputError.single(src, None, "configuration.started_at", "not a date: the waivers' expiry cannot be "
                                "judged on the run's own date", started, "an ISO 8601 time stamp") from None


def _rederive(doc: dict, src: Path, args):
    """The re-derived record (plain JSON data, as read back from a results.json)."""
    from dlsq.check_cli import load_run_inputs
    from dlsq.output import read_back
    from dlsq.progress import Progress
    from dlsq.report_cli import load_document_option
    from dlsq.verification.engine import qualify
    from dlsq.verification.engine.parallel import WorkerLost, available_jobs

    run = _recorded_args(doc, src)
    today = _run_date(doc, src)
    issues: list[Issue] = []
    warnings: list = []
    rig, reqs, waivers = load_run_inputs(_rig_path(doc, run), run.set, lambda _rig: _requirements_dir(doc, run),
                                         run.waivers, today, issues, warnings)
    _, document_input = load_document_option(run.document, issues, warnings)
    if issues:
        raise InputError(issues)
    extra = {w: _sha256(Path(w)) for w in run.waivers}
    extra.update(document_input)
    certify = (doc.get("configuration") or {}).get("certificates", True) is not False
    progress = None if args.quiet else Progress()
    try:
        q = qualify(rig, reqs, samples=run.samples, seed=run.seed, waivers=waivers, today=today,
                    progress=progress.requirement if progress else None,
                    chunk_progress=progress.chunk if progress else None,
                    command_line=doc["configuration"]["command_line"], extra_inputs=extra, input_warnings=warnings,
                    jobs=_jobs(args, run, available_jobs), certify=certify)
    except WorkerLost as exc:
        raise _Lost(str(exc)) from None
    return q.configuration_id, read_back(q.to_json())


def _jobs(args, run, available_jobs) -> int:
    """The re-run's worker count: ``--jobs``, else the recorded run's ``--jobs``, else the default.
    One process or several matters: the simulation checks' values differ between a ``--jobs 1``
    run and a parallel one, each in a fresh process (README, "Record digest, cross-check and
    dlsq verify")."""
    if args.jobs is not None:
        return args.jobs
    return run.jobs if getattr(run, "jobs", None) is not None else available_jobs()


class _Lost(Exception):
    """A worker of the re-run died: nothing re-derived."""


def _print_differences(diffs: list) -> None:
    from dlsq.verification.record.rederive import short

    shown: dict = {}
    for rid, field, a, b in diffs:
        group = rid or field.split(".")[0].split("[")[0]
        shown[group] = shown.get(group, 0) + 1
        if shown[group] <= _SHOWN:
            print(f"  {rid or '(record)':<14} {field}: recorded {short(a)}, re-derived {short(b)}")
        elif shown[group] == _SHOWN + 1:
            more = sum(1 for r, f, _, _ in diffs if (r or f.split(".")[0].split("[")[0]) == group) - _SHOWN
            print(f"  {rid or '(record)':<14} ... and {more} more difference(s)")


def cmd_verify(args, argv) -> int:
    from dlsq.report_cli import load_checked
    from dlsq.verification.record.crosscheck import inconsistencies
    from dlsq.verification.record.rederive import COMPARED, differences
    from dlsq.verification.record.seal import TAMPERED, UNSEALED, UNVERIFIED_MARK

    src = Path(args.results)
    src = src / "results.json" if src.is_dir() else src
    doc, state = load_checked(args, cross=False, tampered=True)
    if state == TAMPERED:              # the auditor's case: say so first, then show what was changed
        print(f"dlsq verify: {src}: TAMPERED: the record's digest does not match its content (the file was edited "
              "after dlsq qualify wrote it); re-deriving shows what differs", file=sys.stderr)
    _say(args, f"{src}: " + ("no record digest (--unverified): the record's integrity is not checked" if
                             state == UNSEALED else "record digest does not match its content" if state == TAMPERED
                             else f"record digest {doc['record_digest']} matches its content"))
    issues = _check_inputs(doc, src)
    if issues:
        raise InputError(issues)
    _say(args, f"{len(doc['inputs'])} recorded input(s) unchanged (SHA-256); re-running the recorded configuration")
    try:
        cid, derived = _rederive(doc, src, args)
    except _Lost as exc:
        print(f"dlsq verify: {exc}; nothing re-derived", file=sys.stderr)
        return 3
    if derived.get("inputs") != doc.get("inputs"):
        d = [p for p in sorted(set(derived.get("inputs") or {}) ^ set(doc.get("inputs") or {}))]
        raise InputError.single(src, None, "inputs", "the re-run reads other inputs than the record lists (a file "
                                "added to or removed from the requirement folder since?): re-deriving would not "
                                "re-run the recorded configuration", ", ".join(d) or "(the same paths)",
                                "the recorded input files and no others")
    found = inconsistencies(doc)
    diffs = differences(doc, derived, rtol=args.rtol)
    how = "exact comparison" if args.rtol == 0 else f"floats within {args.rtol:g} relative"
    soft, soft_now = doc.get("software") or {}, derived.get("software") or {}
    if cid == doc.get("configuration_id"):
        print(f"dlsq verify: {src}: configuration ID {cid} re-derived")
    else:
        changed = [f"{k} {soft.get(k)} -> {soft_now.get(k)}" for k in sorted(set(soft) | set(soft_now))
                   if soft.get(k) != soft_now.get(k)]
        print(f"dlsq verify: {src}: configuration ID differs (recorded {doc.get('configuration_id')}, re-derived "
              f"{cid}): other software ({', '.join(changed) or 'see the record'})")
    mark = f" [{UNVERIFIED_MARK}: no record digest]" if state == UNSEALED else \
        " [TAMPERED: the record's digest does not match its content]" if state == TAMPERED else ""
    n = len(doc.get("requirements") or [])
    if diffs or found or state == TAMPERED:
        many = f", {len(found)} inconsistenc{'y' if len(found) == 1 else 'ies'}" if found else ""
        print(f"dlsq verify: {src}: DIFFERS: {len(diffs)} difference(s) in re-deriving {n} requirement(s) "
              f"({how}){many}{mark}:")
        for _field, rid, what in found:
            print(f"  {rid or '(record)':<14} inconsistent record: {what}")
        _print_differences(diffs)
        return 1
    print(f"dlsq verify: {src}: RE-DERIVED: every verdict and value of {n} requirement(s) and the record's "
          f"{', '.join(k for k in COMPARED if k != 'requirements')} re-derived identically ({how}){mark}")
    return 0
