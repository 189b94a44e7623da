"""Peak memory, output sizes and run time of ``dlsq qualify`` at large sample counts.

    python3 benchmarks/bench_memory.py                 # 100,000 samples (several minutes)
    python3 benchmarks/bench_memory.py --samples 20000 --rig nam-hong-2002

Runs the real command line in a child process (``--jobs`` worker processes of its own, default:
the command's default, every available core) and measures its memory two ways:

- ``peak_rss_mb``: the sum over the command's processes (the command and its workers) of each
  one's peak resident set size, read from ``/proc/<pid>/status`` (``VmHWM``) every 20 ms while it
  runs.  An upper bound of the memory the run held at once: the peaks need not coincide, and
  pages a worker shares with the command after the fork are counted in both;
- ``largest_process_mb``: ``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss``, the kernel's
  high-water mark of the largest single process (what ``/usr/bin/time -v`` prints as
  "Maximum resident set size").

then the sizes of results.json and report.html.  The limits it checks are README's: peak
< 1.5 GB, results.json <= 25 MB, report.html <= 10 MB at any sample count.
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LIMITS = {"peak_rss_mb": 1536.0, "results_json_mb": 25.0, "report_html_mb": 10.0}


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _hwm_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def run(samples: int, rig: str, jobs: int | None = None) -> dict:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        cmd = [sys.executable, "-m", "dlsq", "qualify", "--rig", rig, "--samples", str(samples), "--out", str(out)]
        if jobs is not None:
            cmd += ["--jobs", str(jobs)]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        peaks: dict[int, int] = {}
        while proc.poll() is None:
            for pid in [proc.pid, *_children(proc.pid)]:
                peaks[pid] = max(peaks.get(pid, 0), _hwm_kb(pid))
            time.sleep(0.02)
        _, stderr = proc.communicate()
        wall = time.perf_counter() - t0
        largest_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss     # Linux: kilobytes
        if proc.returncode not in (0, 1) or not (out / "results.json").exists():
            raise SystemExit(f"dlsq qualify exited {proc.returncode} without its outputs:\n{stderr[-4000:]}")
        total_kb = max(sum(peaks.values()), largest_kb)
        return {"samples": samples, "exit_code": proc.returncode, "wall_s": wall, "peak_rss_mb": total_kb / 1024.0,
                "processes": len(peaks), "largest_process_mb": largest_kb / 1024.0,
                "results_json_mb": (out / "results.json").stat().st_size / 2**20,
                "report_html_mb": (out / "report.html").stat().st_size / 2**20,
                "junit_xml_kb": (out / "junit.xml").stat().st_size / 1024.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--rig", default="nam-hong-2002")
    ap.add_argument("--jobs", type=int, default=None, help="passed to dlsq qualify --jobs (default: its own)")
    args = ap.parse_args(argv)
    r = run(args.samples, args.rig, args.jobs)
    print(f"dlsq qualify --samples {r['samples']} (rig {args.rig}, --jobs {args.jobs or 'default'}): "
          f"exit {r['exit_code']}, {r['wall_s']:.0f} s wall, {r['processes']} processes "
          f"(largest alone {r['largest_process_mb']:.1f} MB)")
    ok = True
    for key, limit in LIMITS.items():
        good = r[key] <= limit
        ok &= good
        print(f"  {key:<16} {r[key]:9.1f}  (limit {limit:g}) {'ok' if good else 'OVER'}")
    print(f"  junit_xml_kb     {r['junit_xml_kb']:9.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
