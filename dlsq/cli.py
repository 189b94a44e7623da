"""``dlsq``: the command line of the qualification suite.

    dlsq qualify [--rig NAME|PATH] [--requirements DIR] [--out DIR] [--samples N] [--seed S]
                 [--set key=value ...] [--waivers FILE ...] [--baseline OLD] [--sign KEY]
    dlsq sweep   --grid KEY=v1,v2,... [--grid ...] [--executor local|dask|dask://HOST:PORT]
                 [--workers N] [--out DIR] [qualify's --rig/--requirements/--samples/--seed/--set/--waivers]
    dlsq list    [--requirements DIR]
    dlsq check   PATH...
    dlsq diff    OLD NEW [--json] [--margin-tolerance X]
    dlsq calibrate [--priority P] [--seed S] [--write-rigs] | --evaluate RIG   (dlsq/calibrate_cli.py)
    dlsq report  RESULTS [--out DIR] [--pdf]     dlsq export RESULTS --reqif FILE   (dlsq/report_cli.py)
    dlsq verify  RESULTS [--rtol R] [--jobs N]   re-derive a record (dlsq/verify_cli.py)

Exit codes (a stable contract): 0 every requirement passes or is waived; 1 at least one fails
(or its check raised); 2 bad input or usage, with a message on stderr naming file, line and field
and no traceback.  ``dlsq diff``: 0 nothing got worse, 1 a verdict got worse or a requirement
disappeared (or a margin shrank by more than ``--margin-tolerance``), 2 bad input.  ``dlsq verify``:
0 re-derived identically, 1 something differs, 2 bad input (a record edited since, an input changed).
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import dlsq
from dlsq.models.errors import InputError, Issue

from dlsq.arg_types import MAX_SAMPLES, nonnegative_float as _nonnegative_float, nonnegative_int as _nonnegative_int
from dlsq.arg_types import positive_int as _positive_int, sample_count as _sample_count
from dlsq.verification.record.summary import overall_line, summary_line, tally

from dlsq.check_cli import cmd_check, cmd_list, print_warnings, requirements_dir

__all__ = ["main", "build_parser", "DEFAULT_OUT", "DEFAULT_RIG", "MAX_SAMPLES"]

DEFAULT_RIG = "nam-hong-2002"
DEFAULT_OUT = "build/qualification"
DEFAULT_SWEEP_OUT = "build/sweep"


def _rig_source(args) -> str:
    """``--rig`` as a file path: a rig name is taken from ./models/rigs of the working folder when it
    is there (a checkout: the working tree's file), else from the installed package (said on stderr)."""
    from dlsq.models.rig import resolve_rig

    try:
        path, why = resolve_rig(args.rig)
    except InputError:
        return args.rig                # load_rig reports it with the other input problems
    if why != "the path given":
        print(f"dlsq: rig {args.rig} from {why} ({path})", file=sys.stderr)
    return str(path)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dlsq", description="Qualification suite for force-control loops of "
                                "aerodynamic load simulators (Nam & Hong 2002).")
    p.add_argument("--version", action="version", version=f"dlsq {dlsq.__version__}")
    sub = p.add_subparsers(dest="command", required=True,
                           metavar="{qualify,sweep,list,check,diff,calibrate,report,export,verify}")

    q = sub.add_parser("qualify", help="evaluate every requirement and write results.json, junit.xml, report.html")
    q.add_argument("--rig", default=DEFAULT_RIG, help=f"rig name or YAML path (default {DEFAULT_RIG})")
    q.add_argument("--requirements", default=None, metavar="DIR",
                   help="folder of requirement documents (default: ./requirements when it exists, "
                   "else the shipped Nam & Hong 2002 set)")
    q.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})")
    q.add_argument("--samples", type=_sample_count, default=None, metavar="N",
                   help=f"random samples per analysis requirement, 1..{MAX_SAMPLES} (overrides the 'random' "
                        "count of every analysis scope that draws random samples; simulation and inspection "
                        "requirements keep theirs)")
    q.add_argument("--seed", type=_nonnegative_int, default=None, metavar="S",
                   help="seed of the random samples of the same analysis scopes")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a rig field, e.g. load_actuator.rod_stiffness=200000 (repeatable)")
    q.add_argument("--waivers", nargs="+", action="extend", default=[], metavar="FILE",
                   help="waiver files (YAML)")
    q.add_argument("--baseline", default=None, metavar="OLD",
                   help="results.json (or output folder) of a previous run: record and report what changed since")
    q.add_argument("--document", default=None, metavar="FILE",
                   help="document control (YAML: title, document_number, revision, applicability, prepared, "
                   "reviewed, approved, distribution); without it the report is an uncontrolled copy")
    q.add_argument("--sign", default=None, metavar="KEY",
                   help="sign the record's digest with this Ed25519 private key (PEM; needs dlsq[sign]): "
                   "record_signature, checked by report/export/diff/verify --public-key")
    q.add_argument("--quiet", action="store_true", help="no progress on stderr (default: live on a terminal, "
                   "a line every 5 s after the first 10 s elsewhere)")
    q.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                   help="worker processes for the requirements, evidence and consistency analysis (default: "
                   "the cores available; 1: all in this process); the record is the same for any N")
    q.set_defaults(func=_cmd_qualify)

    sw = sub.add_parser("sweep", help="qualify every combination of --grid values (rig variants); write "
                        "sweep.json, sweep.csv, sweep.html")
    sw.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="a swept rig field and its values, e.g. load_actuator.rod_stiffness=50000,100000 "
                    "(repeatable: the variants are the Cartesian product)")
    sw.add_argument("--executor", default="local", metavar="local|dask|dask://HOST:PORT",
                    help="local process pool (default), a Dask LocalCluster started for the sweep, or an "
                    "existing Dask scheduler")
    sw.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                    help="worker processes (default: all cores)")
    sw.add_argument("--worker-memory", type=_positive_int, default=4096, metavar="MB",
                    help="memory bound of one worker in MiB (default 4096)")
    sw.add_argument("--out", default=DEFAULT_SWEEP_OUT, metavar="DIR",
                    help=f"output folder (default {DEFAULT_SWEEP_OUT})")
    for a in q._actions:               # the qualification options, exactly as `dlsq qualify` reads them
        if a.dest in ("rig", "requirements", "samples", "seed", "set", "waivers"):
            sw._add_action(a)
    sw.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    sw.set_defaults(func=_cmd_sweep)

    ls = sub.add_parser("list", help="print the requirements with IDs, titles, sources and links")
    ls.add_argument("--rig", default=DEFAULT_RIG, help=f"rig name or YAML path whose declared requirement set is "
                    f"listed when --requirements is not given (default {DEFAULT_RIG})")
    ls.add_argument("--requirements", default=None, metavar="DIR",
                    help="requirement folder (default: the set the rig declares; for a rig that declares none, "
                    "./requirements when it exists, else the shipped set)")
    ls.set_defaults(func=cmd_list)

    ck = sub.add_parser("check", help="validate requirement, rig and waiver files or folders (exit 0 or 2)")
    ck.add_argument("paths", nargs="+", metavar="PATH",
                    help="files or folders; each YAML file is recognised by its content (rig, requirement, waiver)")
    ck.add_argument("--requirements", default=None, metavar="DIR",
                    help="requirement set that single requirement files are checked against (their links, "
                    "children); default: the file's own folder")
    ck.set_defaults(func=cmd_check)

    df = sub.add_parser("diff", help="compare two qualification records (exit 1 when a verdict got worse)")
    df.add_argument("old", metavar="OLD", help="results.json or output folder of the baseline run")
    df.add_argument("new", metavar="NEW", help="results.json or output folder of the new run")
    df.add_argument("--json", action="store_true", help="print the comparison as JSON")
    df.add_argument("--margin-tolerance", type=_nonnegative_float, default=None, metavar="X",
                    help="also a regression: a margin that shrank by more than X (criterion's unit)")
    from dlsq.report_cli import add_record_options

    add_record_options(df)
    df.set_defaults(func=_cmd_diff)

    from dlsq.calibrate_cli import add_parser as add_calibrate_parser

    add_calibrate_parser(sub, _positive_int, _nonnegative_int)
    from dlsq.report_cli import add_parsers as add_report_parsers

    add_report_parsers(sub)
    from dlsq.verify_cli import add_parser as add_verify_parser

    add_verify_parser(sub, _positive_int)
    return p


# ---------------------------------------------------------------------------------------------


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _prepare_report() -> None:
    """The report's imports and template compile, done while a run's workers compute."""
    from dlsq.reports import html

    html.prepare()


def _render_html(record: dict) -> str:
    """The run's report, rendered from its record exactly as ``dlsq report`` renders results.json."""
    from dlsq.report_cli import render_record

    return render_record(record)


def _cmd_qualify(args, argv) -> int:

    from dlsq.verification.engine import qualify
    from dlsq.verification.engine.parallel import WorkerLost, available_jobs
    from dlsq.verification.record.junit import junit_xml
    from dlsq.output import check_output_dir, json_text_awaiting, sha256_bytes, write_output
    from dlsq.progress import Progress

    issues: list[Issue] = []
    warnings: list[Issue] = []
    try:                               # before any computation: a bad --out must not cost a run
        check_output_dir(args.out)
    except InputError as exc:
        issues += exc.issues
    import datetime as _dt

    from dlsq.check_cli import load_run_inputs

    rig, reqs, waivers = load_run_inputs(_rig_source(args), args.set, lambda r: requirements_dir(args, r),
                                         args.waivers, _dt.datetime.now(_dt.timezone.utc).date(), issues, warnings)
    baseline = None
    if args.baseline is not None:
        from dlsq.verification.record.seal import load_record

        try:                           # a baseline is read as diff reads it: sealed and consistent
            baseline, _ = load_record(args.baseline, option=None)
        except InputError as exc:
            issues += [dataclasses.replace(i, field=f"--baseline: {i.field}") for i in exc.issues]
    from dlsq.report_cli import load_document_option

    document, document_input = load_document_option(args.document, issues, warnings)
    from dlsq.signing import sign_option, sign_text

    signing_key = sign_option(args.sign, issues)     # before any computation, as every input
    if issues:
        raise InputError(issues)
    print_warnings("qualify", warnings)
    extra = {w: _sha256(w) for w in args.waivers}
    extra.update(document_input)
    progress = None if args.quiet else Progress()
    try:
        q = qualify(rig, reqs, samples=args.samples, seed=args.seed, waivers=waivers,
                    progress=progress.requirement if progress else None,
                    chunk_progress=progress.chunk if progress else None,
                    command_line=["dlsq", *argv], extra_inputs=extra, input_warnings=warnings,
                    jobs=args.jobs if args.jobs is not None else available_jobs(), idle=_prepare_report)
    except WorkerLost as exc:          # a --jobs worker died (e.g. killed for memory): no partial record
        print(f"dlsq qualify: {exc}; nothing written", file=sys.stderr)
        return 3
    if baseline is not None:
        from dlsq.verification.record.diff import compare

        block = compare(baseline, q.to_json())
        block["file"] = str(args.baseline)
        q = dataclasses.replace(q, baseline=block)
    if document is not None:
        q = dataclasses.replace(q, document=document)
    files: dict[str, bytes] = {}
    junit = junit_xml(q).encode("utf-8")
    files["junit.xml"] = junit
    outputs = {"junit.xml": sha256_bytes(junit)}
    record = q.to_json(outputs=outputs)     # results.json, less the report's own SHA-256
    pending = json_text_awaiting(record, "report.html")     # encoded beside the report's rendering
    try:
        files["report.html"] = _render_html(record).encode("utf-8")
    except BaseException:
        pending.cancel()
        raise
    outputs["report.html"] = sha256_bytes(files["report.html"])
    results = pending.finish(outputs["report.html"]) + "\n"
    results = sign_text(results, pending.digest, signing_key)       # --sign: record_signature
    files["results.json"] = results.encode("utf-8")

    for w in q.configuration.get("warnings", ()):
        print(f"dlsq qualify: warning: {w}", file=sys.stderr)
    from dlsq.verification.certify import INCONSISTENT

    for o in q.outcomes:               # a proof contradicted by an evaluated value: never silent
        reason = (o.certificate or {}).get("reason") or ""
        if reason.startswith(INCONSISTENT):
            print(f"dlsq qualify: warning: {o.requirement_id}: {reason}", file=sys.stderr)
    _print_unapplied_waivers(q)
    for o in q.outcomes:               # the verdicts first: a failed write must not lose them
        print(summary_line(o))
    coverage = record["proof_summary"]   # the record's, so the console says what results.json says
    print(coverage["text"])
    state = "dirty: an input is not tracked-clean" if q.dirty else "all inputs tracked-clean"
    print(f"Configuration ID: {q.configuration_id} ({state})")
    if q.baseline is not None:
        b = q.baseline
        what = "; ".join(b["regressions"]) if b["regressions"] else "nothing got worse"
        print(f"Since baseline {args.baseline}: {len(b['changed'])} requirement(s) changed; {what}")
    try:
        out = write_output(args.out, files)
    except (OSError, InputError) as exc:
        why = exc.issues[0].message if isinstance(exc, InputError) else (exc.strerror or str(exc))
        print(f"{overall_line(q.overall, tally(q.outcomes), 2, q.requirement_set, coverage)}; NOT SAVED", flush=True)
        print(f"dlsq qualify: --out {args.out}: could not write the output ({why}); the verdicts above are "
              "not saved; exit 2", file=sys.stderr)
        return 2
    written = ", ".join(sorted(files))
    overall = overall_line(q.overall, tally(q.outcomes), q.exit_code, q.requirement_set, coverage)
    print(f"{overall}; wrote {written} to {out}")
    return q.exit_code


def _print_unapplied_waivers(q) -> None:
    """A waiver that changed nothing (the requirement passed, it expired, it does not cover the
    failure) is said on stderr, not only in the report."""
    for o in q.outcomes:
        w = o.waiver or {}
        for rec in [w, *(w.get("others") or [])] if w else []:
            if rec.get("status") and rec["status"] != "applied":
                where = f" ({rec['file']}:{rec['line']})" if rec.get("file") else ""
                print(f"dlsq qualify: warning: waiver of {o.requirement_id}{where} not applied: {rec['status']}"
                      f"{': ' + rec['note'] if rec.get('note') else ''}", file=sys.stderr)


def _cmd_sweep(args, argv) -> int:
    from dlsq.sweep_cli import run_sweep

    from dlsq.check_cli import rig_or_none

    args.rig = _rig_source(args)
    return run_sweep(args, requirements_dir(args, rig_or_none(args.rig)))


def _cmd_diff(args, argv) -> int:
    from dlsq.report_cli import load_records, unverified_note
    from dlsq.verification.record.diff import compare, format_text

    docs, unsealed = load_records((args.old, args.new), args, "diff")     # sealed and consistent
    d = compare(docs[0], docs[1], margin_tolerance=args.margin_tolerance)
    if args.json:
        print(json.dumps({**d, "unverified": unsealed} if unsealed else d, indent=2, allow_nan=False))
    else:
        print(unverified_note(unsealed) + format_text(d, args.old, args.new))
    return d["exit_code"]


def main(argv=None) -> int:
    """Entry point (``dlsq``); returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # argparse: usage errors are exit code 2, --help is 0
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    try:
        return args.func(args, argv)
    except InputError as exc:
        n = len(exc.issues)
        if n == 1:                     # one problem: one line
            print(f"dlsq {args.command}: bad input: {exc.issues[0].format()}", file=sys.stderr)
            return 2
        print(f"dlsq {args.command}: bad input ({n} issues):", file=sys.stderr)
        for issue in exc.issues:
            print(f"  {issue.format()}", file=sys.stderr)
        return 2
    except BrokenPipeError:            # `dlsq list | head`: the reader left; not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"dlsq {args.command}: interrupted; nothing written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
