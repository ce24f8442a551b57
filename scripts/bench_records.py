#!/usr/bin/env python3
"""What saving a trial costs beside that trial's IK: the record ``ilc-pin run`` writes per trial.

The run of ``ilc-pin run --samples N`` (the planar 4-link arm on the figure-eight of Eq. 24,
its defaults otherwise; a :class:`~ilc_pin.runs.session.RunSession`). Trial 2 is the trial
measured, a warm-started one like every trial after the first: its IK
(:meth:`~ilc_pin.ik.IKSolver.solve_batch` from trial 1's joints, what
:meth:`~ilc_pin.ilc.Learner.plan` runs) against writing its record:

* ``npz + JSON`` - :func:`~ilc_pin.runs.directory.write_trial`, the trial file of a run
  directory: ``trial_0002.npz`` (the arrays) then ``trial_0002.json`` (the summary);
* ``all JSON`` - the former trial file, every array as JSON text in ``trial_0002.json``
  (:func:`~ilc_pin.runs.directory.trial_to_json`);
* ``whole trial`` - everything the run directory writes per trial (the npz + JSON record,
  theta_learnt.csv and run.json: :class:`~ilc_pin.runs.directory.RunDirectory` called with
  the record);

and reading the record back (``--resume``, ``ilc-pin status``). Each file is written as a run
writes it (atomically, fsync'd) into a temporary folder of ``--dir`` (default: the current
folder, where ``runs/`` goes), removed at the end. Every time is the median of ``--repeats``
interleaved repeats, after one untimed run of each.

Usage: ``.venv/bin/python scripts/bench_records.py [--samples 6100] [--repeats 7] [--dir .]``.
It measures; it asserts nothing (about 20 s at 6100 samples on a 2-core machine).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ilc_pin.files import write_json_atomic
from ilc_pin.ilc import solve_trial
from ilc_pin.runs.directory import read_trial, trial_to_json, write_trial
from ilc_pin.runs.session import RunSession


def _median_s(runs: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median time [s] of each callable, repeats interleaved, one untimed run first."""
    for run in runs.values():
        run()
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(t)) for name, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=6100, help="samples of the figure-eight (6100)")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats of each (7)")
    parser.add_argument("--dir", default=".", help="where the temporary folder goes (.)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix=".bench-records-", dir=args.dir) as tmp:
        root = Path(tmp)
        session = RunSession.open({"samples": args.samples, "out": str(root / "run")}, root)
        first = session.step()
        record = session.step()  # trial 2, the one measured
        run, solver, nq = session.directory, session.learner.solver, first.theta.shape[1]
        old, new = root / "old", root / "new"
        old.mkdir()
        new.mkdir()
        old_file = write_json_atomic(old / "trial_0002.json", trial_to_json(record))
        new_file = write_trial(new, record)
        times = _median_s(
            {
                "ik": lambda: solve_trial(solver, record.y_des, first.theta, None),
                "npz + JSON": lambda: write_trial(new, record),
                "all JSON": lambda: write_json_atomic(old / "trial_0002.json", trial_to_json(record)),
                "whole trial": lambda: run(record),  # type: ignore[misc]
                "read npz + JSON": lambda: read_trial(new_file),
                "read all JSON": lambda: read_trial(old_file),
            },
            args.repeats,
        )
        sizes = {
            "npz + JSON": new_file.stat().st_size + new_file.with_suffix(".npz").stat().st_size,
            "all JSON": old_file.stat().st_size,
        }

    ik = times["ik"]
    print(
        f"trial 2 of ilc-pin run --samples {args.samples} ({nq} joints), "
        f"median of {args.repeats} (files in {Path(args.dir).absolute()})"
    )
    print(f"  {'':<16} {'ms':>9} {'% of IK':>8} {'size':>9}")
    print(f"  {'IK (solve_batch)':<16} {ik * 1e3:>9.2f} {100.0:>7.1f}%")
    for name in ("npz + JSON", "all JSON", "whole trial", "read npz + JSON", "read all JSON"):
        size = f"{sizes[name] / 1e3:>7.0f}kB" if name in sizes else ""
        print(f"  {name:<16} {times[name] * 1e3:>9.2f} {100 * times[name] / ik:>7.1f}% {size:>9}")
    ratio = times["npz + JSON"] / ik
    print(
        f"record / IK: {100 * ratio:.1f}% (target <= 10%); all JSON was {100 * times['all JSON'] / ik:.0f}%"
    )


if __name__ == "__main__":
    main()
