"""``ilc-pin study``: many learning runs on Dask, over worn twins of one robot and a grid of
gains, laws and noise levels; one row per run in ``DIR/results.parquet``.

Exit codes: 0 every row of the study is stored (whether its runs converged or not: see
summary.md), 1 some tasks failed (their rows are missing; rerun the command), 2 bad input or a
directory holding another study (nothing written), 130 interrupted (the finished rows are kept;
rerun the same command to compute the rest).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigurationError
from ..runs.settings import merge, normalise
from .flags import add_robot_arguments, add_stopping_arguments, add_task_arguments

__all__ = ["Progress", "add_arguments", "run"]

EPILOG = """\
twin k: every chain parameter of the nominal perturbed, drawn from numpy default_rng((SEED, k)):
  each joint origin's x, y, z ~ N(0, SIGMA^2) [m] (--wear-random), each revolute joint's zero
  offset ~ N(0, SIGMA_RAD^2) [rad] (--zero-offset-random)
rows: robots x gamma x law x noise; a rerun into the same --out computes only the missing rows
cluster: by default a local one (--workers W single-threaded processes on 127.0.0.1); or
  dask scheduler --host 127.0.0.1 --port 8786 &  dask worker tcp://127.0.0.1:8786 --nworkers 2 --nthreads 1 &
  ilc-pin study ... --scheduler tcp://127.0.0.1:8786

exit codes: 0 every row stored, 1 some tasks failed (rerun), 2 bad input, 130 interrupted (rerun)
"""

# the run settings a study takes from its flags (robots, task and reference, stopping)
_RUN_KEYS = (
    "nominal",
    "robot",
    "ee",
    "lock",
    "limits",
    "no_limits",
    "allow_wider_limits",
    "task",
    "reference",
    "center",
    "radius",
    "samples",
    "normal",
    "target",
    "start",
    "max_trials",
    "tol",
    "metric",
    "duration",
    "rate",
    "hold",
    "velocity_limits",
    "velocity_scale",
    "acceleration_limits",
    "servo",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    add_robot_arguments(parser, worn=False)
    add_task_arguments(parser)
    g = parser.add_argument_group("twins and sweep")
    g.add_argument("--robots", metavar="N", type=int, required=True, help="number of worn twins")
    g.add_argument(
        "--wear-random",
        metavar="SIGMA",
        type=float,
        default=0.0,
        help="standard deviation of each joint origin coordinate's change [m]",
    )
    g.add_argument(
        "--zero-offset-random",
        metavar="SIGMA_RAD",
        type=float,
        default=0.0,
        help="standard deviation of each revolute joint's zero offset [rad] (default 0)",
    )
    g.add_argument("--seed", metavar="S", type=int, default=0, help="the study's seed (twin k from (S, k))")
    g.add_argument("--gamma", metavar="G1,G2,...", help="gains (default: the run's default, 0.9 or 1)")
    g.add_argument(
        "--law",
        metavar="paper,model,dynamic",
        help="learning laws (default: paper; dynamic for a timed reference)",
    )
    g.add_argument(
        "--noise",
        metavar="S1,S2,...",
        default="0",
        help="measurement noise levels [m per coordinate, rad for orientation] (default 0)",
    )
    add_stopping_arguments(g)
    g = parser.add_argument_group("cluster")
    g.add_argument(
        "--workers",
        metavar="W",
        type=int,
        help="a local cluster of W single-threaded workers (default: cores)",
    )
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask cluster's scheduler")
    g.add_argument("--batch", metavar="ROWS", type=int, help="rows per task (default: automatic, <= 8)")
    g = parser.add_argument_group("output")
    g.add_argument("--out", metavar="DIR", required=True, help="the study directory (rerun: the same DIR)")


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    return merge({key: normalise(key, getattr(args, key, None)) for key in _RUN_KEYS})


class Progress:
    """Rows done, rate and time left on ``stream`` (stderr) while a study works.

    Nothing for the first :attr:`FIRST` seconds (a short study prints no progress); then, on a
    terminal, one line redrawn every second (``study [######    ] 120/400 rows, 3.1 rows/s, 1:30
    left``); otherwise a line every :attr:`PERIOD` seconds, from the time the cluster answers
    (before: a bad address is one line). Before the first row: the rows done and the time so far
    (the workers build their models and kernels). The rate
    is over this invocation's wall time. :meth:`tick` draws (a thread started by :meth:`start`
    calls it every second); ``clock`` is the time source [s].
    """

    FIRST, PERIOD = 3.0, 10.0

    def __init__(self, total: int, done: int, stream=None, tty: bool | None = None, clock=time.monotonic):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.total, self.done, self.first = total, done, done
        self.clock = clock
        self.begin = clock()
        self.shown = None  # when the last line was written
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def line(self) -> str:
        """The progress text now."""
        elapsed = self.clock() - self.begin
        if self.done == self.first:
            return f"study: {self.done}/{self.total} rows after {elapsed:.0f} s (the workers start up first)"
        rate = (self.done - self.first) / max(elapsed, 1e-9)
        left = (self.total - self.done) / rate
        bar = f"[{'#' * int(30 * self.done / self.total):<30}] " if self.tty else ""
        return (
            f"study: {bar}{self.done}/{self.total} rows, {rate:.2g} rows/s, "
            f"{int(left // 60)}:{int(left % 60):02d} left"
        )

    def tick(self) -> None:
        """Write the line when it is due."""
        with self._lock:
            now = self.clock()
            if now - self.begin < self.FIRST:
                return
            if self.tty:
                self.stream.write(f"\r{self.line()}\x1b[K")
            elif self.shown is None or now - self.shown >= self.PERIOD:
                self.stream.write(self.line() + "\n")
            else:
                return
            self.shown = now
            self.stream.flush()

    def __call__(self, n: int) -> None:
        """``n`` more rows are done."""
        with self._lock:
            self.done += n

    def start(self) -> Progress:
        def loop() -> None:
            while not self._stop.wait(1.0):
                self.tick()

        self._thread = threading.Thread(target=loop, name="ilc-pin-study-progress", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            if self.tty and self.shown is not None:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
            self.shown = None


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from ..studies.design import StudyDesign, parse_list
    from ..studies.engine import require_dask

    require_dask()
    if args.workers is not None and args.scheduler:
        raise ConfigurationError("give either --workers W (a local cluster) or --scheduler ADDRESS, not both")
    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers must be >= 1, got {args.workers}")
    if args.batch is not None and args.batch < 1:
        raise ConfigurationError(f"--batch must be >= 1, got {args.batch}")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise ConfigurationError(f"--scheduler {args.scheduler!r}: give an address like tcp://HOST:PORT")
    settings = _settings(args)
    from ..runs.experiment import build_experiment

    with tempfile.TemporaryDirectory(prefix="ilc-pin-") as tmp:
        exp = build_experiment(settings, Path(tmp))
    gammas = parse_list("--gamma", args.gamma, strict=True) if args.gamma else [float(exp.resolved["gamma"])]
    design = StudyDesign(
        robots=args.robots,
        wear_sigma=args.wear_random,
        zero_offset_sigma=args.zero_offset_random,
        seed=args.seed,
        gammas=tuple(gammas),
        laws=tuple(item.strip() for item in (args.law or exp.law).split(",")),
        noises=tuple(parse_list("--noise", args.noise)),
    )
    if "dynamic" in design.laws and exp.times is None:
        raise ConfigurationError("--law dynamic is for a timed reference (--duration, or a reference with t)")
    from ..calibration import chain_parameters
    from ..studies.runner import make_spec
    from ..studies.store import StudyStore

    parameters = chain_parameters(exp.actual)
    design.twin(exp.actual, parameters, 0)  # a chain the twins cannot be made of fails now
    identity = {
        "experiment": {k: v for k, v in exp.identity.items() if k != "gamma"},
        "design": design.as_dict(),
        "stopping": {"tol": exp.tol, "max_trials": exp.max_trials, "metric": exp.metric},
    }
    store = StudyStore.open(args.out, identity, settings, design.size)
    rows = [r for r in design.rows() if r.index not in store.rows]
    nom = exp.nominal
    print(f"nominal: {nom.name} ({exp.nominal_urdf}), {nom.nq} joints, end-effector {nom.frame_name!r}")
    zero = f", zero offsets N(0, {design.zero_offset_sigma:g}^2) rad" if design.zero_offset_sigma else ""
    print(
        f"twins:   {design.robots} from seed {design.seed}: {len(parameters)} chain parameters, origins "
        f"N(0, {design.wear_sigma:g}^2) m{zero}"
    )
    print(
        f"task:    {exp.task.name}; reference: {exp.reference_label}; stop below {exp.tol:g} ({exp.metric}) "
        f"or after {exp.max_trials} trials"
    )
    print(
        f"sweep:   gamma {', '.join(f'{g:g}' for g in design.gammas)}; law {', '.join(design.laws)}; "
        f"noise {', '.join(f'{s:g}' for s in design.noises)}: {design.size} runs"
    )
    print(
        f"study:   {store.path}"
        + (f" ({len(store.rows)} rows stored, {len(rows)} to compute)" if store.resumed else ""),
        flush=True,
    )
    spec = make_spec(settings, design)
    if rows:
        _compute(args, spec, rows, store, design.size)
    else:
        print("every row is stored: nothing to compute")
    from ..studies.summary import write_summary

    title = f"Study of {design.robots} worn twins of {nom.name}"
    described = {
        "nominal": f"{nom.name} ({exp.nominal_urdf}), end-effector {nom.frame_name}",
        "wear": f"origins N(0, {design.wear_sigma:g}^2) m{zero}, seed {design.seed}",
        "task": f"{exp.task.name}, {exp.reference_label}",
        "stop": f"{exp.metric} < {exp.tol:g} or {exp.max_trials} trials",
    }
    stored = [store.rows[i] for i in sorted(store.rows)]
    paths = write_summary(stored, design.size, title, described, store.path)
    _print_groups(stored)
    print(
        f"results: {store.path / 'results.parquet'} ({len(stored)} rows); {', '.join(p.name for p in paths)}"
    )
    return 0 if len(stored) == design.size else 1


def _compute(args, spec, rows, store, total) -> None:
    from ..studies.engine import run_rows

    workers = args.workers if args.workers is not None else (None if args.scheduler else os.cpu_count() or 1)
    bar = Progress(total, len(store.rows))  # shown once the cluster answers (bad input: one line)

    def on_batch(result: dict[str, Any]) -> None:
        store.add(result["rows"])
        bar(len(result["rows"]))

    def on_connected() -> None:
        store.start({"workers": workers, "scheduler": args.scheduler, "batch": args.batch, "rows": len(rows)})
        bar.start()

    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        report = run_rows(
            spec,
            rows,
            on_batch,
            workers=workers,
            scheduler=args.scheduler,
            batch=args.batch,
            on_connected=on_connected,
        )
    except KeyboardInterrupt:
        bar.close()
        if not store.started:  # stopped before the cluster answered: nothing written
            raise
        store.finish("interrupted")
        print(
            f"ilc-pin: stopped; {len(store.rows)} of {total} rows kept in {store.path}; rerun the same "
            "command to compute the rest",
            file=sys.stderr,
        )
        raise
    finally:
        signal.signal(signal.SIGTERM, old)
        bar.close()
    where = args.scheduler or f"a local cluster of {report.workers} workers"
    print(
        f"dask:    {report.tasks} tasks on {where}: {report.compute_s:.1f} s of runs in "
        f"{report.wall_s:.1f} s "
        f"(+{report.start_s:.1f} s to start the cluster, {report.setup_s:.1f} s for the workers' models and "
        f"kernels: {sum(report.builds.values())} builds in {len(report.builds)} processes), scheduling "
        f"overhead {100 * report.overhead:.1f} %"
    )
    if report.failed:
        store.finish("failed", failed=report.failed[:10])
        print(
            f"ilc-pin: {len(report.failed)} tasks failed (first: {report.failed[0]}); their rows are "
            "missing: rerun the same command",
            file=sys.stderr,
        )
        return
    store.finish(
        "complete" if len(store.rows) == total else "incomplete",
        wall_s=report.wall_s,
        compute_s=report.compute_s,
        tasks=report.tasks,
        workers=report.workers,
        setup_s=report.setup_s,
        builds={str(pid): n for pid, n in report.builds.items()},
    )


def _print_groups(rows) -> None:
    from ..studies.summary import groups

    print(f"{'law':>6} {'noise':>8} {'gamma':>6} {'runs':>5} {'conv':>6} {'trials':>7} {'final':>9}")
    for g in groups(rows):
        trials = f"{g.trials_median:g}" if not math.isnan(g.trials_median) else "-"
        print(
            f"{g.law:>6} {g.noise:>8g} {g.gamma:>6g} {g.runs:>5} {100 * g.converged:>5.0f}% {trials:>7} "
            f"{g.floor:>9.2e}"
        )
