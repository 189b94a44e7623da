"""Benchmark: vectorised checks vs a per-sample python-control loop (a script, not a test).

    python3 benchmarks/bench_engine.py [--samples 2000] [--big 10000] [--seed 1] [--quick]

1. On the same ``--samples`` random samples of the default rig it computes stability, bandwidth,
   gain and phase margin, M-circle peak and overshoot (a) sample by sample with python-control and
   (b) with the registered checks, asserts they agree within the tolerances below and prints the
   time per sample and the speed ratio (target >= 100x).
2. It times one ``--big``-sample evaluation of every frequency-domain and step check (target
   < 10 s in total, peak memory < 2 GB) and prints the peak RSS.
3. The exact metric API (``dlsq.verification.metrics.evaluate``) on ``--loops`` random loops unlike
   the rig's (orders 2-10, poles 0.1-1e4 rad/s, light damping, integrators, right-half-plane
   zeros), as one padded batch and one loop at a time: the largest relative difference (target
   <= 1e-9) and both times.

Timing: both sides are warmed up on ``WARMUP`` samples first; python-control is timed over one
pass (it takes ~40 s), the vectorised checks are timed ``REPEATS`` times and the best is
reported (each repeat recomputes everything: nothing is cached between calls).  Wall-clock and
CPU (process, all threads) times are both printed: on a shared machine the wall time includes
waiting for the CPU, and the CPU time counts BLAS threads.
"""
from __future__ import annotations

import argparse
import os
import resource
import sys
import time

import numpy as np

import control
from dlsq import models
from dlsq.verification.catalog import get_check
from dlsq.verification.metrics import evaluate

#: agreement tolerances (python-control is the reference)
TOL = {
    "stability": ("rel", 1e-8),        # rad/s, both LAPACK eigenvalues
    "bandwidth": ("rel", 1e-6),        # Hz, both root-refined
    "gain_margin": ("abs", 1e-5),      # dB, both root-refined
    "phase_margin": ("abs", 1e-5),     # deg
    "m_circle_peak": ("abs", 0.05),    # dB: python-control on the 2000-point grid, ours refined (>= grid)
    "overshoot": ("abs", 0.05),        # %-points: python-control's tf realisation is ~1e-4 off
}
CHECKS = [("stability", "closed_loop"), ("bandwidth", "closed_loop"), ("gain_margin", "open_loop"),
          ("phase_margin", "open_loop"), ("m_circle_peak", "complementary"), ("overshoot", "closed_loop")]
BIG = [("stability", "closed_loop"), ("bandwidth", "closed_loop"), ("steady_state_error", "closed_loop"),
       ("gain_margin", "open_loop"), ("phase_margin", "open_loop"), ("m_circle_peak", "complementary"),
       ("tracking_envelope", "closed_loop"), ("overshoot", "closed_loop"), ("settling_time", "closed_loop")]


def python_control_loop(rig, samples) -> dict:
    """The reference: one python-control object per sample.

    Only work a competent user would not repeat per sample is hoisted out of the loop: the
    pre-filter F is fixed, so its poles are computed once (before: ``control.poles(F)`` in every
    iteration).  Everything that depends on the sample is computed per sample as before.
    """
    w = np.logspace(-1, 5, 2000)
    t = np.linspace(0.0, 0.2, 2001)
    lp = rig.loops(samples)
    f_poles_max = control.poles(rig.prefilter.to_control()).real.max() if rig.prefilter is not None else -np.inf
    out = {k: np.zeros(len(samples)) for k, _ in CHECKS}
    for i in range(len(samples)):
        loop = control.tf(lp.open_num[i].tolist(), lp.open_den[i].tolist())
        closed = control.tf(lp.closed_num[i].tolist(), lp.closed_den[i].tolist())
        comp = control.feedback(loop, 1)
        out["stability"][i] = max(control.poles(comp).real.max(), f_poles_max)
        out["bandwidth"][i] = control.bandwidth(closed) / (2 * np.pi)
        gm, pm, _, _, _, _ = control.stability_margins(loop, returnall=True)
        gm = np.asarray(gm, dtype=float)
        out["gain_margin"][i] = 20 * np.log10(gm[gm > 1].min()) if (gm > 1).any() else np.nan
        out["phase_margin"][i] = np.asarray(pm, dtype=float).min()
        fr = control.frequency_response(comp, w)
        out["m_circle_peak"][i] = 20 * np.log10(np.abs(fr.magnitude).max())
        out["overshoot"][i] = control.step_info(closed, T=t)["Overshoot"]
    return out


def vectorised(rig, samples) -> dict:
    return {k: get_check(k)(rig, samples, target=tgt) for k, tgt in CHECKS}


def _agree(name, ours, ref) -> tuple[bool, float]:
    kind, tol = TOL[name]
    ok = np.isfinite(ref)
    err = np.abs(ours[ok] - ref[ok])
    if kind == "rel":
        err = err / np.maximum(np.abs(ref[ok]), 1e-300)
    worst = float(err.max()) if err.size else 0.0
    return worst <= tol, worst


WARMUP = 20       # samples evaluated untimed by both sides before timing
REPEATS = 3       # our evaluation is timed this many times, the best is reported


def threads_note() -> str:
    """CPU time counts every thread; wall time is what a user waits (2 shared cores here)."""
    return (f"{os.cpu_count()} cores, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
            f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")


def _clock():
    return time.perf_counter(), time.process_time()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000, help="samples for the python-control comparison")
    ap.add_argument("--big", type=int, default=10_000, help="samples for the all-checks timing")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--loops", type=int, default=300, help="random loops for the batch vs one-at-a-time section")
    ap.add_argument("--quick", action="store_true", help="200 comparison samples, 2000 for the timing, 100 loops")
    args = ap.parse_args(argv)
    if args.quick:
        args.samples, args.big, args.loops = 200, 2000, 100
    rig = models.load_rig()
    rng = np.random.default_rng(args.seed)
    x = rig.box.from_unit_cube(rng.random((args.samples, 3)))

    # warm-up (imports, first-call caches, allocator) on both sides, untimed
    python_control_loop(rig, x[:WARMUP])
    vectorised(rig, x[:WARMUP])
    w0, c0 = _clock()
    ref = python_control_loop(rig, x)            # one pass: ~40 s at 2000 samples
    w1, c1 = _clock()
    pc_wall, pc_cpu_s = w1 - w0, c1 - c0
    walls, cpus = [], []
    for _ in range(REPEATS):                     # ours: best of REPEATS full evaluations (no state
        a = _clock()                             # is carried between them: every call recomputes)
        mets = vectorised(rig, x)
        b = _clock()
        walls.append(b[0] - a[0])
        cpus.append(b[1] - a[1])
    failures = []
    print(f"comparison on {args.samples} random samples (seed {args.seed}):")
    for name, _ in CHECKS:
        m = mets[name]
        ok, worst = _agree(name, m.values, ref[name])
        kind, tol = TOL[name]
        print(f"  {name:15s} max {'rel' if kind == 'rel' else 'abs'} diff {worst:.3g} (tol {tol:g})"
              f"  valid {int(m.valid.sum())}/{m.valid.size}  {'ok' if ok else 'DISAGREE'}")
        if not ok:
            failures.append(name)
    pc_ps, pc_cpu = pc_wall / args.samples, pc_cpu_s / args.samples
    v_ps, v_cpu = min(walls) / args.samples, min(cpus) / args.samples
    print(f"  python-control loop: {1e3 * pc_ps:.3f} ms/sample wall, {1e3 * pc_cpu:.3f} ms/sample CPU (one pass)")
    print(f"  vectorised checks:   {1e3 * v_ps:.4f} ms/sample wall, {1e3 * v_cpu:.4f} ms/sample CPU "
          f"(best of {REPEATS}; all wall: {', '.join(f'{1e3 * v / args.samples:.4f}' for v in walls)})")
    print(f"  speed ratio: {pc_ps / v_ps:.0f}x wall, {pc_cpu / v_cpu:.0f}x CPU (target >= 100x); "
          f"{threads_note()}")
    per = {}
    for name, tgt in CHECKS:                     # per-check CPU, best of REPEATS
        best = np.inf
        for _ in range(REPEATS):
            a = time.process_time()
            get_check(name)(rig, x, target=tgt)
            best = min(best, time.process_time() - a)
        per[name] = best
    print("  per check (CPU, best of %d): " % REPEATS
          + ", ".join(f"{k} {1e3 * v / args.samples:.4f}" for k, v in per.items()) + " ms/sample")

    xb = rig.box.from_unit_cube(np.random.default_rng(args.seed + 1).random((args.big, 3)))
    print(f"\nall frequency-domain and step checks on {args.big} samples:")
    tw, tc = 0.0, 0.0
    for name, tgt in BIG:
        a = _clock()
        m = get_check(name)(rig, xb, target=tgt)
        b = _clock()
        tw, tc = tw + b[0] - a[0], tc + b[1] - a[1]
        print(f"  {name:18s} {b[0] - a[0]:6.2f} s wall {b[1] - a[1]:6.2f} s CPU   "
              f"valid {int(m.valid.sum())}/{m.valid.size}")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"  total {tw:.2f} s wall, {tc:.2f} s CPU (target < 10 s); peak RSS {peak_mb:.0f} MB (target < 2048 MB)")
    failures += batch_vs_single(args.loops, args.seed)
    if failures:
        print(f"\nDISAGREEMENT: {', '.join(failures)}", file=sys.stderr)
        return 1
    return 0


def random_loops(n: int, seed: int):
    """n random loops (num, den) padded into (n, k) arrays: orders 2-10, poles 0.1-1e4 rad/s
    (real or pairs with damping 0.005-0.7), up to two integrators, zeros of either sign, the gain
    set for a gain crossing at a random frequency."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        order = int(rng.integers(2, 11))
        poles = [0.0] * int(rng.integers(0, min(2, order - 1) + 1))
        while len(poles) < order:
            m = 10 ** rng.uniform(-1, 4)
            if len(poles) + 2 <= order and rng.random() < 0.5:
                z = float(rng.choice([0.005, 0.02, 0.1, 0.3, 0.7]))
                poles += [complex(-z * m, m * np.sqrt(1 - z * z)), complex(-z * m, -m * np.sqrt(1 - z * z))]
            else:
                poles.append(-m)
        nz = int(rng.integers(0, order))
        zeros = [float(rng.choice([-1.0, 1.0])) * 10 ** rng.uniform(-1, 4) for _ in range(nz)]
        den = np.real(np.poly(poles))
        num = np.real(np.poly(zeros)) if zeros else np.array([1.0])
        s = 1j * 10 ** rng.uniform(-1, 4)
        rows.append((abs(np.polyval(den, s) / np.polyval(num, s)) * 10 ** rng.uniform(-0.5, 0.5) * num, den))
    k = max(d.size for _, d in rows)
    num, den = np.zeros((n, k)), np.zeros((n, k))
    for i, (a, b) in enumerate(rows):
        num[i, k - a.size:], den[i, k - b.size:] = a, b
    return num, den, rows


def batch_vs_single(n: int, seed: int) -> list:
    """Section 3 of the module docstring; returns the names of metrics that disagree beyond 1e-9."""
    num, den, rows = random_loops(n, seed + 2)
    print(f"\nexact metric API on {n} random loops (orders 2-10, poles 0.1-1e4 rad/s), batch vs one at a time:")
    bad = []
    for metric in ("stability", "bandwidth", "steady_state_error", "gain_margin", "phase_margin", "m_circle_peak",
                   "overshoot", "settling_time"):
        a = time.process_time()
        b = evaluate(metric, open_loop=(num, den))
        t_batch = time.process_time() - a
        a = time.process_time()
        ones = [evaluate(metric, open_loop=r) for r in rows]
        t_one = time.process_time() - a
        v1 = np.array([o.value[0] for o in ones])
        ok1 = np.array([o.valid[0] for o in ones])
        fin = np.isfinite(v1) & np.isfinite(b.value)
        same_inf = np.array_equal(np.isfinite(v1), np.isfinite(b.value))
        rel = np.abs(b.value[fin] - v1[fin]) / np.maximum(np.abs(v1[fin]), 1e-300)
        worst = float(rel.max()) if rel.size else 0.0
        agree = worst <= 1e-9 and same_inf and np.array_equal(ok1, b.valid)
        print(f"  {metric:18s} batch {1e3 * t_batch / n:7.3f} ms/loop, one at a time {1e3 * t_one / n:7.3f} ms/loop "
              f"CPU; max rel diff {worst:.2g}; valid {int(b.valid.sum())}/{n}  {'ok' if agree else 'DISAGREE'}")
        if not agree:
            bad.append(metric)
    return bad


if __name__ == "__main__":
    sys.exit(main())
