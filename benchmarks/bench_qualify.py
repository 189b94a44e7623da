"""Benchmark: per-sample cost of a whole qualification vs a per-sample python-control loop.

    python3 benchmarks/bench_qualify.py [--small 200] [--large 10200] [--seed 1] [--pc-samples 200]
                                        [--no-default] [--jobs N] [--repeat 3]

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
   than 300 python-control samples), with its configuration ID;
4. at the end, the eigenvalue floor (``bench_floor.kernel_profile``, ``--floor-samples``, 0 to
   skip): the ceiling the companion-matrix eigenvalue calls alone leave on the per-sample ratio
   against this run's python-control reference.

``--jobs N`` is passed to every ``dlsq qualify`` (default: the command's own default, every
available core).  It prints wall-clock and CPU time of each (CPU: the process and its workers),
the ratio (target >= 300x), the load average before and after and the core count: the machine may
be shared, so compare the ratio (same load on both sides), not absolute times across runs.
``--repeat R`` (default 3) repeats the whole sequence R times -- SMALL, reference, LARGE,
reference, default, reference -- each repetition with its own reference (the mean of its three
passes, bracketing the runs in time), and prints every repetition and the medians: on a shared or
throttled virtual machine one run's speed moves by +-20 %.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_engine import python_control_loop, threads_note  # noqa: E402
from bench_floor import ceiling, cores_available, kernel_profile  # noqa: E402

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
    ap.add_argument("--repeat", type=int, default=3, help="repetitions of the whole sequence (medians printed)")
    ap.add_argument("--floor-samples", type=int, default=10_000,
                    help="loops of the eigenvalue-floor profile at the end (bench_floor.py; 0: skip)")
    ap.add_argument("--bytecode", choices=("as-is", "cached"), default="as-is",
                    help="cached: byte-compile dlsq's sources first (what Python's own cache or a non-editable "
                         "pip install gives), removed afterwards; as-is: whatever this environment does")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.large <= args.small:
        ap.error("--repeat must be >= 1 and --large greater than --small")
    rig = models.load_rig()
    scope = {"nominal": False, "vertices": False, "grid": 0, "random": args.pc_samples, "seed": args.seed}
    x = np.asarray(sampling.scope_samples(rig, scope).samples, dtype=float)   # = the qualify draws' prefix
    created = _byte_compile() if args.bytecode == "cached" else []
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}; {threads_note()}; "
          f"dlsq qualify --jobs {args.jobs if args.jobs is not None else 'default'}; {args.repeat} repetitions; "
          f"{_bytecode_note(args.bytecode)}")
    try:
        return _run(args, rig, x)
    finally:
        for d in created:
            shutil.rmtree(d, ignore_errors=True)


def _package_dirs() -> list[Path]:
    import dlsq.models
    import dlsq.reports
    import dlsq.verification

    return [Path(m.__path__[0]) for m in (dlsq, dlsq.models, dlsq.verification, dlsq.reports)]


def _byte_compile() -> list[Path]:
    """Byte-compile dlsq's sources into their __pycache__ folders; the folders this created."""
    before = {p for d in _package_dirs() for p in d.rglob("__pycache__")}
    subprocess.run([sys.executable, "-m", "compileall", "-q", *map(str, _package_dirs())], check=True,
                   capture_output=True)
    return sorted({p for d in _package_dirs() for p in d.rglob("__pycache__")} - before)


def _bytecode_note(mode: str) -> str:
    if mode == "cached":
        return "bytecode: dlsq's sources byte-compiled beforehand"
    if sys.flags.dont_write_bytecode or os.environ.get("PYTHONDONTWRITEBYTECODE"):
        return ("bytecode: not cached (PYTHONDONTWRITEBYTECODE is set): every dlsq start compiles dlsq's "
                "sources, ~0.1 s (--bytecode cached measures without that)")
    return "bytecode: Python's own cache"


def _run(args, rig, x) -> int:
    n = args.large - args.small
    jobs = () if args.jobs is None else ("--jobs", str(args.jobs))
    rows = []
    config = None

    def reference() -> tuple[float, float]:
        a = _clock()
        python_control_loop(rig, x)
        b = _clock()
        return (b[0] - a[0]) / len(x), (b[1] - a[1]) / len(x)

    with tempfile.TemporaryDirectory(prefix="bench-qualify-") as tmp:
        tmp = Path(tmp)
        # warm-up, untimed: the OS file cache, first-call caches
        timed_qualify(tmp / "warm", "--samples", "20", "--seed", str(args.seed), *jobs)
        python_control_loop(rig, x[:10])
        for _ in range(args.repeat):
            ref = []
            ws, cs, _ = timed_qualify(tmp / "small", "--samples", str(args.small), "--seed", str(args.seed), *jobs)
            ref.append(reference())
            wl, cl, _ = timed_qualify(tmp / "large", "--samples", str(args.large), "--seed", str(args.seed), *jobs)
            ref.append(reference())
            wd = cd = None
            if not args.no_default:
                wd, cd, _ = timed_qualify(tmp / "default", *jobs)
                config = json.loads((tmp / "default" / "results.json").read_text(encoding="utf-8"))["configuration_id"]
                ref.append(reference())
            size = (tmp / "large" / "results.json").stat().st_size + (tmp / "large" / "report.html").stat().st_size
            pc_wall, pc_cpu = float(np.mean([r[0] for r in ref])), float(np.mean([r[1] for r in ref]))
            row = {"ws": ws, "cs": cs, "wl": wl, "cl": cl, "wd": wd, "cd": cd, "pc_wall": pc_wall, "pc_cpu": pc_cpu,
                   "q_wall": (wl - ws) / n, "q_cpu": (cl - cs) / n, "size": size}
            rows.append(row)
            _print_row(len(rows), row, args, len(x))
    med = {k: float(np.median([r[k] for r in rows])) for k in ("q_wall", "q_cpu", "pc_wall", "pc_cpu")}
    ratio_w = [r["pc_wall"] / r["q_wall"] for r in rows]
    ratio_c = [r["pc_cpu"] / r["q_cpu"] for r in rows]
    print(f"median over {len(rows)}: per sample {1e3 * med['q_wall']:.4f} ms wall, {1e3 * med['q_cpu']:.4f} ms CPU; "
          f"python-control {1e3 * med['pc_wall']:.3f} ms/sample wall; ratio {np.median(ratio_w):.0f}x wall "
          f"(range {min(ratio_w):.0f}-{max(ratio_w):.0f}), {np.median(ratio_c):.0f}x CPU (target >= 300x)")
    if not args.no_default:
        wd = [r["wd"] for r in rows]
        samples = [r["wd"] / r["pc_wall"] for r in rows]
        print(f"median over {len(rows)}: default dlsq qualify {np.median(wd):.2f} s wall "
              f"(range {min(wd):.2f}-{max(wd):.2f}) = {np.median(samples):.0f} python-control samples of wall time "
              f"(range {min(samples):.0f}-{max(samples):.0f}; target <= 300); configuration ID {config}")
    if args.floor_samples > 0:
        prof = kernel_profile(rig, args.floor_samples)
        cores = cores_available() if args.jobs is None else min(args.jobs, cores_available())
        print(f"floor (bench_floor.py, {args.floor_samples} loops in this process, one BLAS thread): the kernel "
              f"{1e6 * prof['kernel']:.0f} us CPU per sample, its eigenvalue calls {1e6 * prof['eig']:.0f} us; "
              f"those alone allow at most {ceiling(med['pc_wall'], prof['eig'], cores):.0f}x on {cores} cores "
              f"against this run's median python-control wall time")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


def _print_row(k: int, r: dict, args, pc_n: int) -> None:
    print(f"[{k}] dlsq qualify --samples {args.small}: {r['ws']:.2f} s wall, {r['cs']:.2f} s CPU; "
          f"--samples {args.large}: {r['wl']:.2f} s wall, {r['cl']:.2f} s CPU "
          f"(results.json + report.html {r['size'] / 1e6:.1f} MB)")
    print(f"[{k}] qualification level, per sample: {1e3 * r['q_wall']:.4f} ms wall, {1e3 * r['q_cpu']:.4f} ms CPU; "
          f"python-control loop ({pc_n} samples, bracketing passes): {1e3 * r['pc_wall']:.3f} ms/sample wall, "
          f"{1e3 * r['pc_cpu']:.3f} ms/sample CPU; ratio {r['pc_wall'] / r['q_wall']:.0f}x wall, "
          f"{r['pc_cpu'] / r['q_cpu']:.0f}x CPU (target >= 300x)")
    if r["wd"] is not None:
        print(f"[{k}] default dlsq qualify: {r['wd']:.2f} s wall, {r['cd']:.2f} s CPU = "
              f"{r['wd'] / r['pc_wall']:.0f} python-control samples of wall time (target <= 300)")


if __name__ == "__main__":
    sys.exit(main())
