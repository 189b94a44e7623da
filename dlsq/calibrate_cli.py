"""``dlsq calibrate``: the calibration tool's command line (docs/calibration.md).

    dlsq calibrate [--priority P|all] [--seed S] [--maxiter N] [--popsize N] [--bound NAME=LOW,HIGH]
                   [--out FILE] [--write-rigs]
    dlsq calibrate --evaluate RIG [--lead RIG]

Without ``--evaluate`` it runs the seeded differential-evolution search of
``dlsq.verification.calibration.fit`` and prints the parameter set, the evidence, every named residual
and the cost.  ``--out`` writes the result JSON (atomically); ``--write-rigs`` writes the values
into the shipped rigs ``nam-hong-2002`` and ``nam-hong-2002-lead`` and the stored result
``models/calibration_result.json`` (priority ``headline`` only).  ``--evaluate`` does no search: it
evaluates a rig file and its lead twin as they are.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "cmd_calibrate"]


def add_parser(sub, positive_int, nonnegative_int) -> None:
    from dlsq.verification.calibration.fit import PRIORITIES

    c = sub.add_parser("calibrate", help="fit the load-actuator parameters the paper leaves out (docs/calibration.md)")
    c.add_argument("--priority", default="headline", choices=[*PRIORITIES, "all"],
                   help="weights of the residuals (default headline); 'all' runs every priority")
    c.add_argument("--seed", type=nonnegative_int, default=1, help="seed of the search (default 1)")
    c.add_argument("--maxiter", type=positive_int, default=None, help="generations (default: DE_SETTINGS)")
    c.add_argument("--popsize", type=positive_int, default=None, help="population multiplier (default: DE_SETTINGS)")
    c.add_argument("--bound", action="append", default=[], metavar="NAME=LOW,HIGH",
                   help="sensitivity run: other bounds for a free parameter (repeatable; never with --write-rigs)")
    c.add_argument("--out", default=None, metavar="FILE", help="write the result JSON here")
    c.add_argument("--quiet", action="store_true", help="no progress on stderr (default: live on a terminal, "
                   "a line every 5 s after the first 10 s elsewhere)")
    c.add_argument("--write-rigs", action="store_true",
                   help="write the fitted values into nam-hong-2002(-lead).yaml and models/calibration_result.json")
    c.add_argument("--evaluate", default=None, metavar="RIG", help="no search: evaluate this QFT rig (name or path)")
    c.add_argument("--lead", default=None, metavar="RIG", help="its lead twin (default: RIG name + '-lead')")
    c.set_defaults(func=cmd_calibrate)


def _bad(field, value, expected):
    from dlsq.models.errors import InputError, Issue

    return InputError([Issue("<command line>", None, field, "invalid value", value, expected)])


def cmd_calibrate(args, argv) -> int:
    from dlsq.verification.calibration import fit as cf
    from dlsq.models import load_rig

    if args.write_rigs and (args.priority != "headline" or args.evaluate):
        raise _bad("--write-rigs", args.priority, "only with --priority headline and without --evaluate")
    overrides = {}
    for text in args.bound:
        name, _, rng = text.partition("=")
        try:
            lo, hi = (float(x) for x in rng.split(","))
            cf.free_bounds({name: (lo, hi)})
        except ValueError as exc:
            raise _bad("--bound", text, f"NAME=LOW,HIGH with NAME one of {sorted(cf.FREE)} and 0 < LOW < HIGH "
                       f"({exc})") from None
        overrides[name] = (lo, hi)
    if overrides and args.write_rigs:
        raise _bad("--bound", args.bound, "no --bound with --write-rigs (the shipped fit uses the documented bounds)")
    if args.out and Path(args.out).is_dir():
        raise _bad("--out", args.out, "a file path, not a folder")
    if args.evaluate:
        rig = load_rig(args.evaluate)
        lead = load_rig(args.lead or f"{rig.name}-lead")
        values = {k: float(getattr(rig.actuator, k)) for k in cf.FREE}
        fixed = {k: float(getattr(rig.actuator, k)) for k in cf.FIXED}
        if any(fixed[k] != v[0] for k, v in cf.FIXED.items()):
            print(f"note: {rig.name} has fixed parameters {fixed}, evaluated as they are", file=sys.stderr)
        result = cf.evaluate_values(values, rigs=(rig, lead), fixed=fixed)
        if rig.aircraft is not None:
            result["integrated"] = cf.integrated_evidence(rig)
        print(cf.summary(result))
        results = [result]
    else:
        names = list(cf.PRIORITIES) if args.priority == "all" else [args.priority]
        results = []
        from dlsq.progress import Progress

        for name in names:
            bar = None if args.quiet else Progress(sys.stderr)
            r = cf.fit(name, seed=args.seed, maxiter=args.maxiter, popsize=args.popsize, bound_overrides=overrides,
                       progress=(lambda g, n, bar=bar, name=name: bar.step(f"calibrate {name}: generation", g, n))
                       if bar else None)
            print(cf.summary(r), flush=True)
            results.append(r)
    if args.out:
        cf.dump(results[0] if len(results) == 1 else {"runs": results}, Path(args.out))
        print(f"wrote {args.out}")
    if args.write_rigs:
        cf.write_rig_values(results[0], cf.shipped_rig_files())
        # items (vii)/(viii) on the written rig, with the pitch law of its file (re-derive it with
        # models.pitch_design.design_pitch_law when the mechanics moved: docs/integrated-simulation.md)
        results[0]["integrated"] = cf.integrated_evidence(load_rig(cf.shipped_rig_files()[0]))
        cf.dump(results[0], cf.RESULT_PATH)
        print("wrote " + ", ".join(str(p.name) for p in cf.shipped_rig_files()) + f", {cf.RESULT_PATH.name}")
    return 0


if __name__ == "__main__":    # pragma: no cover
    p = argparse.ArgumentParser(prog="dlsq")
    add_parser(p.add_subparsers(dest="command", required=True), int, int)
    a = p.parse_args()
    raise SystemExit(a.func(a, sys.argv[1:]))
