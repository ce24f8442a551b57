#!/usr/bin/env python3
"""How a study scales on Dask: the same rows on a local cluster of 1 and of 2 workers.

The study is ``ilc-pin study``'s default profile (the bundled planar 4-link arm on the
figure-eight under Eq. 23's limits, stop below 1e-6 m or after 20 trials) over ``--robots``
twins worn by N(0, (5 mm)^2) per origin coordinate, gains 0.8 and 1: ``2 x robots`` rows, in
the automatic batches (at most 8 rows per task, at least 4 tasks per worker). Each repeat starts
a fresh :class:`distributed.LocalCluster` (single-threaded worker processes, as ``ilc-pin
study --workers W``) and runs every row (:func:`ilc_pin.studies.engine.run_rows`); 1 and 2
workers alternate. Reported, as medians over ``--repeats``:

* ``rows`` wall: from the first submission to the last result [s] (the rows' phase), and the
  speed-up of 2 workers over 1 on it; ``+ start``: with the cluster's start and the workers'
  one-off set-up (models, compiled kernels) included;
* rows per second and tasks per second over the rows' phase;
* the scheduling overhead ``1 - (compute + setup) / (wall W)``: the share of the workers' time
  spent neither in rows nor in their set-up (idle workers at the end of the study included);
* whether every row is the same in both (all columns but the wall time).

Usage: ``.venv/bin/python scripts/bench_study.py [--robots 100] [--repeats 3]``. It measures; it
asserts nothing (about 2 minutes with the defaults on a 2-core machine). Run it on a quiet
machine: the speed-up of 2 workers needs both cores.
"""

from __future__ import annotations

import argparse
import statistics
import time

from ilc_pin.runs.settings import merge
from ilc_pin.studies import StudyDesign, make_spec
from ilc_pin.studies.engine import run_rows


def _once(spec, rows, workers: int) -> dict:
    got: list[dict] = []
    t0 = time.perf_counter()
    report = run_rows(spec, rows, lambda result: got.extend(result["rows"]), workers=workers)
    total = time.perf_counter() - t0
    return {
        "wall": report.wall_s,
        "total": total,
        "tasks": report.tasks,
        "overhead": report.overhead,
        "rows": sorted(({k: v for k, v in r.items() if k != "wall_s"} for r in got), key=lambda r: r["row"]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    design = StudyDesign(args.robots, 0.005, 0.0, 0, (0.8, 1.0), ("paper",), (0.0,))
    spec = make_spec(merge({}), design)
    rows = design.rows()
    runs: dict[int, list[dict]] = {1: [], 2: []}
    for _ in range(args.repeats):
        for workers in (1, 2):
            runs[workers].append(_once(spec, rows, workers))
    med = {w: {k: statistics.median(r[k] for r in runs[w]) for k in ("wall", "total", "tasks", "overhead")}
           for w in runs}  # fmt: skip
    same = all(r["rows"] == runs[1][0]["rows"] for w in runs for r in runs[w])
    print(f"study: {len(rows)} rows ({args.robots} twins x 2 gains), median of {args.repeats} repeats")
    print(f"{'workers':>8} {'rows [s]':>9} {'+ start [s]':>12} {'rows/s':>8} {'tasks/s':>8} {'tasks':>6} "
          f"{'overhead':>9}")  # fmt: skip
    for w, m in med.items():
        print(f"{w:>8} {m['wall']:>9.2f} {m['total']:>12.2f} {len(rows) / m['wall']:>8.1f} "
              f"{m['tasks'] / m['wall']:>8.2f} {m['tasks']:>6.0f} {100 * m['overhead']:>8.1f}%")  # fmt: skip
    print(f"speed-up of 2 workers over 1: {med[1]['wall'] / med[2]['wall']:.2f}x on the rows, "
          f"{med[1]['total'] / med[2]['total']:.2f}x with the cluster's start (goal >= 1.6x)")  # fmt: skip
    print(f"rows identical with 1 and 2 workers, in every repeat: {same}")


if __name__ == "__main__":
    main()
