"""``dlsq sweep``: validate the grid, qualify every variant on the chosen executor, write the files.

Order: (1) parse ``--grid``/``--executor``, load the rig, requirements and waivers once and apply
every variant's overrides to the rig file (all input problems raise :class:`InputError`: exit 2,
nothing computed, nothing written); (2) run the variants, printing one progress line per finished
variant on stderr; (3) write sweep.json, sweep.csv and sweep.html atomically into ``--out``.
Exit code: 0 every variant qualified (possibly with waived deviations), 1 some variant not
qualified or in error, 2 bad input.
"""
from __future__ import annotations

import datetime as _dt
import json
import sys
import time
from pathlib import Path

from dlsq.models.errors import InputError, Issue
from dlsq.models.rig import load_rig, rig_path

from dlsq.output import write_output
from dlsq.verification.sweep import build_variants, parse_grid, validate_variants
from dlsq.verification.sweep.executor import check_reachable, parse_executor, run_variants
from dlsq.verification.sweep.output import SWEEP_FILES, sweep_csv, sweep_document

__all__ = ["run_sweep"]


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")


def _progress(res: dict, done: int, total: int) -> None:
    label = ", ".join(f"{k}={v}" for k, v in res["set_text"].items())
    if res["error"]:
        what = f"ERROR {res['error']}"
    else:
        what = f"{res['overall']} ({res['tally']['text']})"     # the words qualify prints
    print(f"dlsq sweep: [{done}/{total}] {label}: {what} in {res['duration_s']:.1f} s", file=sys.stderr, flush=True)


def run_sweep(args, requirements_dir: Path) -> int:
    from dlsq.verification.engine import software_versions
    from dlsq.verification.requirements import load_requirements
    from dlsq.verification.requirements.waivers import load_waivers

    issues: list[Issue] = []
    axes = []
    try:
        axes = parse_grid(args.grid, fixed_sets=args.set)
    except InputError as exc:
        issues += exc.issues
    try:
        executor = parse_executor(args.executor, args.workers, args.worker_memory * 1024 ** 2)
        check_reachable(executor)      # an unreachable scheduler: exit 2 in seconds, not a traceback
    except InputError as exc:
        issues += exc.issues
    rig_file = rig_name = None
    try:
        rig_file = str(rig_path(args.rig).resolve())
        rig_name = load_rig(rig_file, overrides=tuple(args.set)).name
    except InputError as exc:
        issues += exc.issues
    reqs = None
    try:
        reqs = load_requirements(requirements_dir)
    except InputError as exc:
        issues += exc.issues
    if args.waivers:
        try:
            load_waivers(args.waivers, requirement_ids=reqs.ids if reqs is not None else None)
        except InputError as exc:
            issues += exc.issues
    waivers = tuple(str(Path(w).resolve()) for w in args.waivers)
    specs = build_variants(axes, rig=rig_file, requirements=str(Path(requirements_dir).resolve()),
                           fixed_sets=tuple(args.set), samples=args.samples, seed=args.seed, waivers=waivers)
    if axes and rig_file is not None:
        try:
            validate_variants(specs, axes)
        except InputError as exc:
            issues += exc.issues
    if issues:
        raise InputError(issues)
    out_dir = Path(args.out)
    if out_dir.exists() and out_dir.is_dir() and any(p.name not in SWEEP_FILES for p in out_dir.iterdir()):
        write_output(out_dir, {}, allowed=SWEEP_FILES)   # raises the "holds other files" InputError now

    where = executor.address or ("LocalCluster" if executor.kind == "dask" else "process pool")
    print(f"dlsq sweep: {len(specs)} variants on {executor.kind} ({where}, {executor.workers or '?'} workers)",
          file=sys.stderr, flush=True)
    started, t0 = _now(), time.perf_counter()
    variants = run_variants(specs, executor, None if getattr(args, "quiet", False) else _progress)
    doc = sweep_document(variants=variants, axes=axes, executor=executor.describe(), rig=rig_file, rig_name=rig_name,
                         requirements=str(Path(requirements_dir).resolve()), fixed_sets=args.set,
                         samples=args.samples, seed=args.seed, waivers=waivers, software=software_versions(),
                         started_at=started, finished_at=_now(), duration_s=time.perf_counter() - t0)
    from dlsq.reports.sweep_html import render_sweep_html

    files = {"sweep.json": json.dumps(doc, indent=2, allow_nan=False) + "\n", "sweep.csv": sweep_csv(doc),
             "sweep.html": render_sweep_html(doc)}
    out = write_output(out_dir, files, allowed=SWEEP_FILES)
    keys = [a.key for a in axes]
    for v in variants:
        label = ", ".join(f"{k}={v['set_text'][k]}" for k in keys)
        bad = [rid for rid, r in v["requirements"].items() if r["verdict"] in ("fail", "error")]
        detail = f"ERROR {v['error']}" if v["error"] else (f"failing: {', '.join(bad)}" if bad else "all pass")
        print(f"{v['overall'].upper():<26} {label}: {detail}")
    print(f"Sweep: {doc['overall']} ({', '.join(f'{n} {k}' for k, n in doc['counts'].items())}); "
          f"exit {doc['exit_code']}; wrote {', '.join(sorted(files))} to {out}")
    return doc["exit_code"]
