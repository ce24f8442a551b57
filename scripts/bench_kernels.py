#!/usr/bin/env python3
"""The kernel choice, whole processes side by side: each workload under the default rule, under
``ILC_PIN_KERNELS=compiled`` and under ``ILC_PIN_KERNELS=numpy``.

The three run in turn, in a rotating order (a process that follows numba's start-up runs
slower: the memory it freed), after one warm-up round (numba's cache and the OS's file cache
filled); reported: the median wall time of each over ``--repeats``
rounds and the default's ratio to the better of the other two (the bar of issue 25: at most
1.15). Workloads (``--only NAME,...``):

* ``run``: ``ilc-pin run --max-trials 3`` (the default run: the planar 4-link arm, 61 samples);
* ``fig8-1221x4``: ``ilc-pin run --samples 1221 --max-trials 4``;
* ``reproduce-fast``: ``ilc-pin reproduce --fast``; ``reproduce``: the full ``ilc-pin reproduce``;
* ``study-100``: ``ilc-pin study --robots 50 --wear-random 0.005 --gamma 0.8,1`` (100 rows,
  2 workers);
* ``at-speed``: the Panda at 0.8 s on the simulated servo, the dynamic law, 4 trials;
* ``at-speed-eq14``: the same under Eq. 14 (``--law paper``).

Usage: ``.venv/bin/python scripts/bench_kernels.py [--repeats 3] [--only run,fig8-1221x4]``.
It measures; it asserts nothing. The package it times is the one ``python -c "import ilc_pin"``
finds (``PYTHONPATH=/other/checkout/src`` times another checkout). A full round takes about 4
minutes on a 2-core machine; run it on a quiet one.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ilc_pin.bench.product import user_env

CLI = [sys.executable, "-m", "ilc_pin.cli"]
SERVO = ["--robot", "panda", "--task", "position", "--duration", "0.8", "--servo", "5,0.7,0.01"]
WORKLOADS: dict[str, list[str]] = {
    "run": ["run", "--max-trials", "3"],
    "fig8-1221x4": ["run", "--samples", "1221", "--max-trials", "4"],
    "reproduce-fast": ["reproduce", "--fast"],
    "reproduce": ["reproduce"],
    "study-100": ["study", "--robots", "50", "--wear-random", "0.005", "--gamma", "0.8,1", "--workers", "2"],
    "at-speed": ["run", *SERVO, "--max-trials", "4"],
    "at-speed-eq14": ["run", *SERVO, "--law", "paper", "--max-trials", "4"],
}
MODES = {"default": None, "compiled": "compiled", "numpy": "numpy"}


def _once(args: list[str], mode: str | None, scratch: Path) -> float:
    env = user_env()  # bytecode caching on, as on a user's machine
    env.pop("ILC_PIN_KERNELS", None)
    if mode is not None:
        env["ILC_PIN_KERNELS"] = mode
    out = Path(tempfile.mkdtemp(dir=scratch))
    t0 = time.perf_counter()
    done = subprocess.run([*CLI, *args, "--out", str(out / "o")], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 1):  # 1: a run that stopped without converging (the cap)
        what = f"{' '.join(args)} ({mode or 'default'})"
        raise SystemExit(f"{what} exited {done.returncode}: {done.stderr[-500:]}")
    return wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", default=",".join(WORKLOADS), help="comma-separated workloads")
    a = ap.parse_args(argv)
    names = [n for n in a.only.split(",") if n]
    unknown = sorted(set(names) - set(WORKLOADS))
    if unknown:
        ap.error(f"unknown workload(s) {', '.join(unknown)}; known: {', '.join(WORKLOADS)}")
    print("| workload | default [s] | compiled [s] | numpy [s] | default / best |")
    print("|---|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory(prefix="bench-kernels-") as tmp:
        for name in names:
            walls: dict[str, list[float]] = {m: [] for m in MODES}
            modes = list(MODES.items())
            for r in range(a.repeats + 1):
                k = r % len(modes)  # a rotating order: each mode after each other in turn
                for m, env in modes[k:] + modes[:k]:
                    w = _once(WORKLOADS[name], env, Path(tmp))
                    if r:  # round 0 is the warm-up
                        walls[m].append(w)
            med = {m: statistics.median(v) for m, v in walls.items()}
            best = min(med["compiled"], med["numpy"])
            print(
                f"| `{name}` | {med['default']:.2f} | {med['compiled']:.2f} | {med['numpy']:.2f} "
                f"| {med['default'] / best:.2f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
