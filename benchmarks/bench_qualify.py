"""Benchmark: per-sample cost of a whole qualification vs a per-sample python-control loop.

    python3 benchmarks/bench_qualify.py [--small 200] [--large 10200] [--seed 1] [--pc-samples 200]
                                        [--no-default]

In ONE run (both sides see the same machine load), it times

1. ``dlsq qualify --samples SMALL`` and ``dlsq qualify --samples LARGE``, each as a user runs it:
   a fresh ``python -m dlsq qualify`` process (imports, engine, certificates, worst-case searches,
   integrated simulations, evidence, report.html, results.json, junit.xml, atomic write; nothing
   cached from an earlier run); the qualification-level cost per sample is
   (T(LARGE) - T(SMALL)) / (LARGE - SMALL): every analysis requirement draws that many more samples,
   everything else (imports, simulations, searches, fixed figures) cancels;
2. the python-control reference on the first ``--pc-samples`` of the same random samples
   (``bench_engine.python_control_loop``: feedback, poles, bandwidth, stability_margins, frequency
   response for the M-circle peak, step_info per sample);
3. the default ``dlsq qualify`` (no overrides), also a fresh process (target: no more wall time
   than 300 python-control samples), with its configuration ID.

``--jobs N`` is passed to every ``dlsq qualify`` (default: the command's own default, every
available core).  It prints wall-clock and CPU time of each (CPU: the process and its workers),
the ratio (target >= 300x), the load average before and after and the core count: the machine may
be shared, so compare the ratio (same load on both sides), not absolute times across runs.
Order: SMALL, reference, LARGE, reference again, default; the reference is the mean of its two
passes, bracketing the large run in time.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_engine import python_control_loop, threads_note  # noqa: E402

from dlsq import models  # noqa: E402
from dlsq.verification import sampling  # noqa: E402


def _clock():
    return time.perf_counter(), time.process_time()


def timed_qualify(out: Path, *extra: str) -> tuple[float, float, int]:
    """(wall s, CPU s of the process and its workers, exit code) of one fresh ``dlsq qualify`` process."""
    before = os.times()
    a = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "dlsq", "qualify", "--quiet", "--out", str(out), *extra],
                          capture_output=True, text=True)
    b = time.perf_counter()
    after = os.times()
    if done.returncode not in (0, 1):
        raise SystemExit(f"dlsq qualify {' '.join(extra)} exited {done.returncode}:\n{done.stderr}")
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    return b - a, cpu, done.returncode


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", type=int, default=200)
    ap.add_argument("--large", type=int, default=10_200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--pc-samples", type=int, default=200, help="samples of the python-control reference")
    ap.add_argument("--no-default", action="store_true", help="skip timing the default dlsq qualify")
    ap.add_argument("--jobs", type=int, default=None, help="passed to dlsq qualify --jobs (default: its own)")
    args = ap.parse_args(argv)
    rig = models.load_rig()
    scope = {"nominal": False, "vertices": False, "grid": 0, "random": args.pc_samples, "seed": args.seed}
    x = np.asarray(sampling.scope_samples(rig, scope).samples, dtype=float)   # = the qualify draws' prefix
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}; {threads_note()}; "
          f"dlsq qualify --jobs {args.jobs if args.jobs is not None else 'default'}")
    with tempfile.TemporaryDirectory(prefix="bench-qualify-") as tmp:
        tmp = Path(tmp)
        # warm-up, untimed: imports, first-call caches, matplotlib font cache
        jobs = () if args.jobs is None else ("--jobs", str(args.jobs))
        timed_qualify(tmp / "warm", "--samples", "20", "--seed", str(args.seed), *jobs)
        python_control_loop(rig, x[:10])
        ws, cs, _ = timed_qualify(tmp / "small", "--samples", str(args.small), "--seed", str(args.seed), *jobs)
        a = _clock()
        python_control_loop(rig, x)
        b = _clock()
        wl, cl, _ = timed_qualify(tmp / "large", "--samples", str(args.large), "--seed", str(args.seed), *jobs)
        c = _clock()
        python_control_loop(rig, x)
        d = _clock()
        size = (tmp / "large" / "results.json").stat().st_size + (tmp / "large" / "report.html").stat().st_size
        wd = cd = config = None
        if not args.no_default:
            wd, cd, _ = timed_qualify(tmp / "default", *jobs)
            config = json.loads((tmp / "default" / "results.json").read_text(encoding="utf-8"))["configuration_id"]
    n = args.large - args.small
    pc_wall = ((b[0] - a[0]) + (d[0] - c[0])) / (2 * len(x))
    pc_cpu = ((b[1] - a[1]) + (d[1] - c[1])) / (2 * len(x))
    q_wall, q_cpu = (wl - ws) / n, (cl - cs) / n
    print(f"dlsq qualify --samples {args.small}: {ws:.2f} s wall, {cs:.2f} s CPU")
    print(f"dlsq qualify --samples {args.large}: {wl:.2f} s wall, {cl:.2f} s CPU "
          f"(results.json + report.html {size / 1e6:.1f} MB)")
    print(f"qualification level, per sample: {1e3 * q_wall:.4f} ms wall, {1e3 * q_cpu:.4f} ms CPU")
    print(f"python-control loop ({len(x)} samples, 2 passes): {1e3 * pc_wall:.3f} ms/sample wall, "
          f"{1e3 * pc_cpu:.3f} ms/sample CPU")
    print(f"ratio: {pc_wall / q_wall:.0f}x wall, {pc_cpu / q_cpu:.0f}x CPU (target >= 300x)")
    if wd is not None:
        print(f"default dlsq qualify: {wd:.2f} s wall, {cd:.2f} s CPU = {wd / pc_wall:.0f} python-control samples "
              f"of wall time (target <= 300); configuration ID {config}")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
