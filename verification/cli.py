"""``dlsq``: the command line of the qualification suite.

    dlsq qualify [--rig NAME|PATH] [--requirements DIR] [--out DIR] [--samples N] [--seed S]
                 [--set key=value ...] [--waivers FILE ...] [--baseline OLD]
    dlsq sweep   --grid KEY=v1,v2,... [--grid ...] [--executor local|dask|dask://HOST:PORT]
                 [--workers N] [--out DIR] [qualify's --rig/--requirements/--samples/--seed/--set/--waivers]
    dlsq list    [--requirements DIR]
    dlsq check   PATH...
    dlsq diff    OLD NEW [--json] [--margin-tolerance X]
    dlsq calibrate [--priority P] [--seed S] [--write-rigs] | --evaluate RIG   (verification/calibrate.py)

Exit codes (a stable contract): 0 every requirement passes or is waived; 1 at least one fails
(or its check raised); 2 bad input or usage, with a message on stderr naming file, line and field
and no traceback.  ``dlsq diff``: 0 nothing got worse, 1 a verdict got worse or a requirement
disappeared (or a margin shrank by more than ``--margin-tolerance``), 2 bad input.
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

from .requirements import default_requirements_dir
from .summary import overall_line, summary_line

__all__ = ["main", "build_parser", "DEFAULT_OUT", "DEFAULT_RIG"]

DEFAULT_RIG = "nam-hong-2002"
DEFAULT_OUT = "build/qualification"
DEFAULT_SWEEP_OUT = "build/sweep"


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _nonnegative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def _nonnegative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def _requirements_dir(args) -> Path:
    """``--requirements`` when given; else ``./requirements`` or the shipped set (said on stderr)."""
    if args.requirements is not None:
        return Path(args.requirements)
    folder, why = default_requirements_dir()
    print(f"dlsq: requirements from {why} ({folder})", file=sys.stderr)
    return folder


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dlsq", description="Qualification suite for force-control loops of "
                                "aerodynamic load simulators (Nam & Hong 2002).")
    p.add_argument("--version", action="version", version=f"dlsq {dlsq.__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="{qualify,sweep,list,check,diff,calibrate}")

    q = sub.add_parser("qualify", help="evaluate every requirement and write results.json, junit.xml, report.html")
    q.add_argument("--rig", default=DEFAULT_RIG, help=f"rig name or YAML path (default {DEFAULT_RIG})")
    q.add_argument("--requirements", default=None, metavar="DIR",
                   help="folder of requirement documents (default: ./requirements when it exists, "
                   "else the shipped Nam & Hong 2002 set)")
    q.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})")
    q.add_argument("--samples", type=_positive_int, default=None, metavar="N",
                   help="random samples per analysis requirement (overrides the 'random' count of every "
                        "analysis scope that draws random samples; simulation scopes keep theirs)")
    q.add_argument("--seed", type=_nonnegative_int, default=None, metavar="S",
                   help="seed of the random samples (overrides every scope's 'seed')")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a rig field, e.g. load_actuator.rod_stiffness=200000 (repeatable)")
    q.add_argument("--waivers", nargs="+", action="extend", default=[], metavar="FILE",
                   help="waiver files (YAML)")
    q.add_argument("--baseline", default=None, metavar="OLD",
                   help="results.json (or output folder) of a previous run: record and report what changed since")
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
    sw.set_defaults(func=_cmd_sweep)

    ls = sub.add_parser("list", help="print the requirements with IDs, titles, sources and links")
    ls.add_argument("--requirements", default=None, metavar="DIR",
                    help="requirement folder (default: ./requirements when it exists, else the shipped set)")
    ls.set_defaults(func=_cmd_list)

    ck = sub.add_parser("check", help="validate requirement and rig files only (exit 0 or 2)")
    ck.add_argument("paths", nargs="+", metavar="PATH")
    ck.set_defaults(func=_cmd_check)

    df = sub.add_parser("diff", help="compare two qualification records (exit 1 when a verdict got worse)")
    df.add_argument("old", metavar="OLD", help="results.json or output folder of the baseline run")
    df.add_argument("new", metavar="NEW", help="results.json or output folder of the new run")
    df.add_argument("--json", action="store_true", help="print the comparison as JSON")
    df.add_argument("--margin-tolerance", type=_nonnegative_float, default=None, metavar="X",
                    help="also a regression: a margin that shrank by more than X (criterion's unit)")
    df.set_defaults(func=_cmd_diff)

    from .calibrate import add_parser as add_calibrate_parser

    add_calibrate_parser(sub, _positive_int, _nonnegative_int)
    return p


# ---------------------------------------------------------------------------------------------


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _progress_printer():
    if not sys.stderr.isatty():
        return None

    def show(i, n, rid):
        sys.stderr.write(f"\r[{i}/{n}] {rid:<20}")
        if i == n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def _render_html(qualification) -> str:
    from dlsq.reports import render_html

    return render_html(qualification)


def _cmd_qualify(args, argv) -> int:
    from dlsq.models import load_rig

    from .engine import qualify
    from .junit import junit_xml
    from .output import sha256_bytes, write_output
    from .requirements import load_requirements

    issues: list[Issue] = []
    rig = reqs = None
    try:
        rig = load_rig(args.rig, overrides=tuple(args.set))
    except InputError as exc:
        issues += exc.issues
    try:
        reqs = load_requirements(_requirements_dir(args))
    except InputError as exc:
        issues += exc.issues
    waivers: tuple = ()
    if args.waivers:
        from .waivers import load_waivers

        try:
            waivers = load_waivers(args.waivers, requirement_ids=reqs.ids if reqs is not None else None)
        except InputError as exc:
            issues += exc.issues
    baseline = None
    if args.baseline is not None:
        from .diff import load_results

        try:
            baseline = load_results(args.baseline)
        except InputError as exc:
            issues += [dataclasses.replace(i, field=f"--baseline: {i.field}") for i in exc.issues]
    if issues:
        raise InputError(issues)
    extra = {w: _sha256(w) for w in args.waivers}
    q = qualify(rig, reqs, samples=args.samples, seed=args.seed, waivers=waivers,
                progress=_progress_printer(), command_line=["dlsq", *argv], extra_inputs=extra)
    if baseline is not None:
        from .diff import compare

        block = compare(baseline, q.to_json())
        block["file"] = str(args.baseline)
        q = dataclasses.replace(q, baseline=block)
    files: dict[str, bytes] = {}
    junit = junit_xml(q).encode("utf-8")
    files["junit.xml"] = junit
    outputs = {"junit.xml": sha256_bytes(junit)}
    files["report.html"] = _render_html(q).encode("utf-8")
    outputs["report.html"] = sha256_bytes(files["report.html"])
    results = json.dumps(q.to_json(outputs=outputs), indent=2, allow_nan=False) + "\n"
    files["results.json"] = results.encode("utf-8")
    out = write_output(args.out, files)

    for w in q.configuration.get("warnings", ()):
        print(f"dlsq qualify: warning: {w}", file=sys.stderr)
    for o in q.outcomes:
        print(summary_line(o))
    state = "dirty: an input is not tracked-clean" if q.dirty else "all inputs tracked-clean"
    print(f"Configuration ID: {q.configuration_id} ({state})")
    if q.baseline is not None:
        b = q.baseline
        what = "; ".join(b["regressions"]) if b["regressions"] else "nothing got worse"
        print(f"Since baseline {args.baseline}: {len(b['changed'])} requirement(s) changed; {what}")
    written = ", ".join(sorted(files))
    print(f"{overall_line(q.overall, q.counts(), q.exit_code)}; wrote {written} to {out}")
    return q.exit_code


def _cmd_sweep(args, argv) -> int:
    from .sweep_cli import run_sweep

    return run_sweep(args, _requirements_dir(args))


def _cmd_list(args, argv) -> int:
    from .requirements import load_requirements

    reqs = load_requirements(_requirements_dir(args))
    for r in reqs:
        v = r.verification
        print(f"{r.id}  {r.title}")
        print(f"    source:       {r.source}")
        if v.method == "decomposition":
            how = "decomposition (worst verdict of its children)"
        elif v.criterion is None:
            how = f"{v.method}: {v.check} of {v.of} (informative)"
        else:
            how = f"{v.method}: {v.check} of {v.of} {v.criterion.text()}"
        print(f"    verification: {how}")
        print(f"    derived from: {', '.join(r.derived_from) or '-'}")
        kids = [c.id for c in reqs.children(r.id)]
        print(f"    children:     {', '.join(kids) or '-'}")
        print(f"    file:         {reqs.locations.get(r.id, '')}")
    return 0


def _cmd_check(args, argv) -> int:
    from dlsq.models import load_rig
    from dlsq.models.yamlsrc import load_yaml

    from .requirements import load_requirements

    issues: list[Issue] = []
    req_paths: list[Path] = []
    n_rigs = 0
    for raw in args.paths:
        p = Path(raw)
        if p.is_dir():
            req_paths.append(p)
            continue
        if not p.exists():
            issues.append(Issue(str(p), None, "<file>", "file or folder not found", str(p),
                                "a requirement or rig YAML file, or a requirement folder"))
            continue
        try:
            data, _ = load_yaml(p)
        except InputError as exc:
            issues += exc.issues
            continue
        if isinstance(data, dict) and "rig" in data:
            try:
                load_rig(p)
                n_rigs += 1
            except InputError as exc:
                issues += exc.issues
        else:
            req_paths.append(p)
    n_reqs = 0
    if req_paths:
        given = {q.resolve() for q in req_paths}
        # A single file is validated in the context of its folder (its links, and for a
        # decomposition requirement its children, live in sibling files); only the issues of the
        # files asked about are reported.
        siblings = [s for q in req_paths if q.is_file() for s in sorted(q.parent.glob("*.y*ml"))
                    if s.resolve() not in given and s.name != "schema.json"]
        try:
            loaded = load_requirements([*req_paths, *siblings])
            sib = {s.resolve() for s in siblings}
            n_reqs = sum(1 for path in loaded.locations.values() if Path(path).resolve() not in sib)
        except InputError as exc:
            sib = {s.resolve() for s in siblings}
            mine = [i for i in exc.issues if Path(i.file).resolve() not in sib]
            if not mine and exc.issues:   # only siblings are broken: the given files can't be judged alone
                mine = [Issue(str(req_paths[0]), None, "<context>",
                              "sibling requirement files in the same folder have errors", None,
                              f"run dlsq check {req_paths[0].parent}")]
            issues += mine
    if issues:
        raise InputError(issues)
    print(f"ok: {n_reqs} requirement(s), {n_rigs} rig file(s) valid")
    return 0


def _cmd_diff(args, argv) -> int:
    from .diff import compare, format_text, load_results

    issues: list[Issue] = []
    docs = []
    for given in (args.old, args.new):
        try:
            docs.append(load_results(given))
        except InputError as exc:
            issues += exc.issues
    if issues:
        raise InputError(issues)
    d = compare(docs[0], docs[1], margin_tolerance=args.margin_tolerance)
    if args.json:
        print(json.dumps(d, indent=2, allow_nan=False))
    else:
        print(format_text(d, args.old, args.new))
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
        print(f"dlsq {args.command}: bad input ({n} issue{'s' if n != 1 else ''}):", file=sys.stderr)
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
