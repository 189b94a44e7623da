"""Per-loop cost of every exact metric (``verification.metrics.evaluate``) on the default rig.

Batch: N loops of the default rig (Sobol-free uniform samples of its parameter box, fixed seed) with
its pre-filter, one ``evaluate`` call per metric; single: one loop per call (the worst-case
searches call the metrics one sample at a time).  Prints microseconds per loop and the load
average (the machine is shared: compare runs made together).

    python3 benchmarks/bench_metrics.py [N]
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

from dlsq.models.rig import load_rig
from dlsq.verification.cache import run_cache
from dlsq.verification.metrics import METRICS, evaluate


def _pair(tf):
    return None if tf is None else (tf.num_array, tf.den_array)


def main(n: int = 2000) -> None:
    rig = load_rig()
    rng = np.random.default_rng(24)
    lo, hi = rig.box.low_array, rig.box.high_array
    x = lo + (hi - lo) * rng.random((n, lo.size))
    lp = rig.loops(x)
    pre = _pair(rig.prefilter)
    kw = {"lower": _pair(rig.lower_bound), "upper": _pair(rig.upper_bound)}
    print(f"load average {os.getloadavg()[0]:.1f}; {n} loops of the default rig, prefilter {pre is not None}")
    for metric in METRICS:
        opts = kw if metric == "tracking_envelope" else {}
        with run_cache():
            t0 = time.perf_counter()
            evaluate(metric, open_loop=(lp.open_num, lp.open_den), prefilter=pre, **opts)
            batch = (time.perf_counter() - t0) / n * 1e6
        t0 = time.perf_counter()
        for i in range(20):
            with run_cache():
                evaluate(metric, open_loop=(lp.open_num[i], lp.open_den[i]), prefilter=pre, **opts)
        single = (time.perf_counter() - t0) / 20 * 1e6
        print(f"{metric:20s} batch {batch:9.1f} us/loop   single {single:9.1f} us/call")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)
