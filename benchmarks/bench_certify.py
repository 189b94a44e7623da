"""Benchmark: the cost of certificates (verification.certify) -- a script, not a test.

    python3 benchmarks/bench_certify.py [--rig NAME] [--set K=V ...] [--skip-qualify]

1. Every certifiable requirement of the default set: the certificate alone (CPU and wall time,
   nodes, cells, interval), on the rig as given.
2. The whole default qualification with and without certificates (``qualify(certify=...)``), one
   run each after a short warm-up run (imports, first-call caches), CPU and wall time, and the
   difference; targets: with certificates under 60 s here, and at most 2x the run without them
   (the time-domain certificates, overshoot and settling_time, are included).

CPU time is the process's (all threads); on a shared machine the wall time includes waiting for
the CPU.  Nothing is cached between the runs.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from dlsq import models
from dlsq.verification import engine
from dlsq.verification.catalog import get_check
from dlsq.verification.certify import CERTIFIABLE, certify
from dlsq.verification.requirements import default_requirements_dir, load_requirements


def _timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="nam-hong-2002")
    ap.add_argument("--set", action="append", default=[], metavar="K=V", help="rig override (as dlsq qualify)")
    ap.add_argument("--skip-qualify", action="store_true", help="only the per-requirement certificates")
    args = ap.parse_args(argv)
    rig = models.load_rig(args.rig, overrides=args.set)
    reqs = load_requirements(default_requirements_dir()[0])
    print(f"rig {rig.name} {' '.join(args.set)}; load average {_load()}")
    print(f"{'requirement':12} {'check':20} {'cert':5} {'lower':>12} {'upper':>12} {'width':>7} "
          f"{'cells':>6} {'nodes':>7} {'cpu s':>6} {'wall s':>6}")
    total_cpu = total_wall = 0.0
    for r in reqs:
        v = r.verification
        if v.method == "decomposition" or v.check not in CERTIFIABLE:
            continue
        c, cpu, wall = _timed(lambda v=v: certify(rig, get_check(v.check), target=v.of, options=dict(v.options),
                                                   criterion=v.criterion))
        total_cpu += cpu
        total_wall += wall
        width = (c.upper - c.lower) if c.lower is not None else float("nan")
        lo = f"{c.lower:12.6g}" if c.lower is not None else f"{'-':>12}"
        hi = f"{c.upper:12.6g}" if c.upper is not None else f"{'-':>12}"
        print(f"{r.id:12} {v.check:20} {str(c.certified):5} {lo} {hi} {width:7.4f} {c.cells:6d} {c.nodes:7d} "
              f"{cpu:6.2f} {wall:6.2f}" + ("" if c.certified else f"  ({c.reason})"))
    print(f"certificates alone: {total_cpu:.2f} s CPU, {total_wall:.2f} s wall")
    if args.skip_qualify:
        return 0
    engine.qualify(rig, reqs, samples=20, certify=True)     # warm-up: imports and first-call caches
    runs = {}
    for flag in (False, True):
        q, cpu, wall = _timed(lambda flag=flag: engine.qualify(rig, reqs, certify=flag))
        runs[flag] = (cpu, wall, q.overall)
        print(f"qualify(certify={flag}): {cpu:.2f} s CPU, {wall:.2f} s wall, {q.overall}; load average {_load()}")
    (c0, w0, _), (c1, w1, _) = runs[False], runs[True]
    print(f"with/without certificates: CPU x{c1 / c0:.2f} (+{c1 - c0:.2f} s), wall x{w1 / w0:.2f}; "
          f"target < 60 s with certificates: {'met' if w1 < 60 else 'NOT met'} (wall), "
          f"{'met' if c1 < 60 else 'NOT met'} (CPU); target <= 2x without: "
          f"{'met' if c1 <= 2 * c0 else 'NOT met'} (CPU)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
