"""The floor of the per-sample cost under the exact method: the eigenvalue calls that seed it.

    python3 benchmarks/bench_floor.py [--samples 10000] [--pc-samples 100] [--cores N]

Every crossing and extremum of the frequency metrics, the closed-loop poles and the modal sample
points start from the eigenvalues of a companion matrix (``verification.metrics.roots``: LAPACK
``geev`` through ``np.linalg.eigvals``); the sign-change scan, the refinement and the step-response
grid come on top.  In ONE run this script times

1. all nine metrics on ``--samples`` loops of the default rig in one per-run cache (the sharing a
   qualification worker has: the requirements draw the same samples), CPU time per sample, with
   one BLAS thread as in a ``--jobs`` worker, and within it the CPU time of every
   ``np.linalg.eigvals`` call, by polynomial degree and calling metric;
2. the python-control reference (``bench_engine.python_control_loop``) on ``--pc-samples`` of the
   same samples, before and after (bracketing; the mean is used).

It prints the ratio of the kernel alone (one process) and the CEILING of the qualification-level
ratio that the eigenvalues alone leave: python-control's wall time per sample over (eigenvalue CPU
per sample / cores), i.e. the ratio a qualification would reach on ``--cores`` cores (default:
those available) if everything but the eigenvalue calls cost nothing and the cores shared them
perfectly.  A target above that ceiling needs fewer or cheaper eigenvalue problems, not tuning.
"""
from __future__ import annotations

import argparse
import collections
import os
import sys
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_engine import python_control_loop  # noqa: E402

from dlsq import models  # noqa: E402
from dlsq.verification import sampling  # noqa: E402
from dlsq.verification.cache import run_cache  # noqa: E402
from dlsq.verification.metrics import METRICS, evaluate  # noqa: E402

def _pair(tf):
    return None if tf is None else (tf.num_array, tf.den_array)


class _EigTimer:
    """Wraps ``np.linalg.eigvals``: CPU time and matrices per (degree, what called it)."""

    def __init__(self):
        self.by = collections.defaultdict(lambda: [0, 0.0])
        self.metric = ""
        self._orig = np.linalg.eigvals

    def __enter__(self):
        def eigvals(a):
            t = time.process_time()
            out = self._orig(a)
            dt = time.process_time() - t
            names = [f.name for f in traceback.extract_stack(limit=12)]
            if "closed_loop_poles" in names:
                what = "closed-loop poles (char)"
            elif "_modal_points" in names:
                what = f"{self.metric}: modal sample points (roots of its polynomials)"
            elif "_stationary" in names:
                what = f"{self.metric}: stationary points (seeds)"
            else:
                what = f"{self.metric}: crossings (seeds)"
            entry = self.by[(a.shape[-1], what)]
            entry[0] += a.shape[0]
            entry[1] += dt
            return out

        np.linalg.eigvals = eigvals
        return self

    def __exit__(self, *exc):
        np.linalg.eigvals = self._orig


def _reference(rig, x) -> tuple[float, float]:
    a, ca = time.perf_counter(), time.process_time()
    python_control_loop(rig, x)
    return (time.perf_counter() - a) / len(x), (time.process_time() - ca) / len(x)


def cores_available() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def kernel_profile(rig, samples: int) -> dict:
    """The nine metrics on ``samples`` loops of ``rig`` (seeded random draws of its box) in one
    per-run cache with one BLAS thread: CPU seconds per sample in all (``kernel``), per metric,
    and in the eigenvalue calls (``eig``; ``by``: (degree, role) -> [matrices, seconds])."""
    from threadpoolctl import threadpool_limits

    scope = {"nominal": False, "vertices": False, "grid": 0, "random": samples, "seed": 1}
    x = np.asarray(sampling.scope_samples(rig, scope).samples, dtype=float)
    lp = rig.loops(x)
    pre = _pair(rig.prefilter)
    bounds = {"lower": _pair(rig.lower_bound), "upper": _pair(rig.upper_bound)}
    evaluate("stability", open_loop=(lp.open_num[:50], lp.open_den[:50]), prefilter=pre)   # warm-up
    per_metric = {}
    with threadpool_limits(limits=1), run_cache(), _EigTimer() as eig:
        t0 = time.process_time()
        for metric in METRICS:
            eig.metric = metric
            t = time.process_time()
            evaluate(metric, open_loop=(lp.open_num, lp.open_den), prefilter=pre,
                     **(bounds if metric == "tracking_envelope" else {}))
            per_metric[metric] = (time.process_time() - t) / samples
        kernel = (time.process_time() - t0) / samples
    return {"kernel": kernel, "per_metric": per_metric, "by": dict(eig.by),
            "eig": sum(v[1] for v in eig.by.values()) / samples, "samples": samples}


def ceiling(pc_wall: float, eig: float, cores: int) -> float:
    """The per-sample ratio the eigenvalue calls alone allow: python-control's wall time per sample
    over the eigenvalue CPU per sample shared perfectly by ``cores``."""
    return pc_wall / (eig / cores)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--pc-samples", type=int, default=100)
    ap.add_argument("--cores", type=int, default=None, help="cores sharing the work (default: those available)")
    args = ap.parse_args(argv)
    if args.samples < 1 or args.pc_samples < 1:
        ap.error("--samples and --pc-samples must be at least 1")
    cores = args.cores or cores_available()
    rig = models.load_rig()
    scope = {"nominal": False, "vertices": False, "grid": 0, "random": args.pc_samples, "seed": 1}
    x = np.asarray(sampling.scope_samples(rig, scope).samples, dtype=float)   # the profile's first draws
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}; {args.samples} loops of the "
          f"default rig, all nine metrics in one per-run cache, one BLAS thread; python-control on the first "
          f"{args.pc_samples}; cores {cores}")
    python_control_loop(rig, x[:5])                                   # warm-up, untimed
    ref = [_reference(rig, x)]
    prof = kernel_profile(rig, args.samples)
    ref.append(_reference(rig, x))
    pc_wall, pc_cpu = float(np.mean([r[0] for r in ref])), float(np.mean([r[1] for r in ref]))
    kernel, eig_total, n = prof["kernel"], prof["eig"], prof["samples"]
    print("eigenvalue problems per sample (CPU):")
    for (deg, what), (mats, dt) in sorted(prof["by"].items(), key=lambda kv: -kv[1][1]):
        print(f"  degree {deg:3d}  {1e6 * dt / n:7.1f} us  ({mats / n:.2f} per sample)  {what}")
    print("metrics, CPU per sample (in this order, sharing the run cache): "
          + ", ".join(f"{m} {1e6 * v:.1f} us" for m, v in prof["per_metric"].items()))
    print(f"kernel: {1e6 * kernel:.1f} us CPU per sample, of which eigenvalues {1e6 * eig_total:.1f} us "
          f"({100 * eig_total / kernel:.0f} %)")
    print(f"python-control: {1e3 * pc_wall:.3f} ms/sample wall, {1e3 * pc_cpu:.3f} ms/sample CPU (bracketing passes)")
    print(f"ratio of the kernel alone, one process: {pc_cpu / kernel:.0f}x CPU")
    print(f"ceiling left by the eigenvalues alone on {cores} cores: python-control wall / (eigenvalue CPU / {cores}) "
          f"= {ceiling(pc_wall, eig_total, cores):.0f}x (everything else free); 300x needs the eigenvalue calls at "
          f"most {1e6 * pc_wall / 300 * cores:.1f} us CPU per sample")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
