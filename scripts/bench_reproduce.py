#!/usr/bin/env python3
"""Time the whole ``ilc-pin reproduce`` (plots and REPORT.md included): median of repeated runs.

Usage: ``.venv/bin/python scripts/bench_reproduce.py [--runs 3] [--fast] [--out DIR]``

Each run is a fresh process (imports included, as a user sees it). Prints the wall time of every
run, the median, the per-experiment medians parsed from the command's own ``(x.xx s)`` lines, the
CPUs available to this process and the load average, and whether the median is under the
60 s target. It measures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 60.0
_HEADER = re.compile(r"^\[(\d+)/(\d+)\] (.*)$")
_TIME = re.compile(r"^\s+\((\d+\.\d+) s\)$")


def one_run(out: Path, fast: bool) -> tuple[float, dict[str, float]]:
    """Run ``ilc-pin reproduce`` once; return the wall time [s] and the per-experiment times."""
    cmd = [sys.executable, "-m", "ilc_pin.cli", "reproduce", "--out", str(out)]
    if fast:
        cmd.append("--fast")
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"bench_reproduce: ilc-pin reproduce exited {proc.returncode}:\n{proc.stderr}")
    times: dict[str, float] = {}
    title = None
    for line in proc.stdout.splitlines():
        if m := _HEADER.match(line):
            title = m.group(3)
        elif (m := _TIME.match(line)) and title is not None:
            times[title] = float(m.group(1))
            title = None
    return wall, times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="number of runs (default: %(default)s)")
    parser.add_argument("--fast", action="store_true", help="time `reproduce --fast` instead")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: a temporary one)")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be >= 1")
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"ilc-pin reproduce{' --fast' if args.fast else ''}: {args.runs} runs, {cpus} CPUs available")
    walls: list[float] = []
    per: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_reproduce_") as tmp:
        out = args.out or Path(tmp)
        for k in range(1, args.runs + 1):
            load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
            wall, times = one_run(out, args.fast)
            walls.append(wall)
            for title, t in times.items():
                per.setdefault(title, []).append(t)
            print(f"  run {k}: {wall:6.2f} s   (load average before the run {load:.2f})", flush=True)
    median = statistics.median(walls)
    print("per experiment (median of the runs):")
    for title, values in per.items():
        print(f"  {statistics.median(values):6.2f} s  {title}")
    verdict = "under" if median < TARGET_S else "OVER"
    print(
        f"median {median:.2f} s (min {min(walls):.2f}, max {max(walls):.2f}): "
        f"{verdict} the {TARGET_S:g} s target"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
