"""Peak memory, output sizes and run time of ``dlsq qualify`` at large sample counts.

    python3 benchmarks/bench_memory.py                 # 100,000 samples (several minutes)
    python3 benchmarks/bench_memory.py --samples 20000 --rig nam-hong-2002

Runs the real command line in a child process and reads the child's peak resident set size
from ``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` (the kernel's high-water mark, the figure
``/usr/bin/time -v`` prints as "Maximum resident set size"), then the sizes of results.json and
report.html.  The limits it checks are README's: peak < 1.5 GB, results.json <= 25 MB,
report.html <= 10 MB at any sample count.
"""
from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LIMITS = {"peak_rss_mb": 1536.0, "results_json_mb": 25.0, "report_html_mb": 10.0}


def run(samples: int, rig: str) -> dict:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        cmd = [sys.executable, "-m", "dlsq", "qualify", "--rig", rig, "--samples", str(samples), "--out", str(out)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss     # Linux: kilobytes
        if proc.returncode not in (0, 1) or not (out / "results.json").exists():
            raise SystemExit(f"dlsq qualify exited {proc.returncode} without its outputs:\n{proc.stderr[-4000:]}")
        return {"samples": samples, "exit_code": proc.returncode, "wall_s": wall, "peak_rss_mb": peak_kb / 1024.0,
                "results_json_mb": (out / "results.json").stat().st_size / 2**20,
                "report_html_mb": (out / "report.html").stat().st_size / 2**20,
                "junit_xml_kb": (out / "junit.xml").stat().st_size / 1024.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--rig", default="nam-hong-2002")
    args = ap.parse_args(argv)
    r = run(args.samples, args.rig)
    print(f"dlsq qualify --samples {r['samples']} (rig {args.rig}): exit {r['exit_code']}, {r['wall_s']:.0f} s wall")
    ok = True
    for key, limit in LIMITS.items():
        good = r[key] <= limit
        ok &= good
        print(f"  {key:<16} {r[key]:9.1f}  (limit {limit:g}) {'ok' if good else 'OVER'}")
    print(f"  junit_xml_kb     {r['junit_xml_kb']:9.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
