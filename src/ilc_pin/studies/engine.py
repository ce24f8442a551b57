"""The study's rows on Dask (``dask.distributed``): a local cluster, or an existing one.

* ``workers=W``: a :class:`distributed.LocalCluster` of ``W`` single-threaded worker processes,
  bound to 127.0.0.1, no dashboard; started and stopped here.
* ``scheduler="tcp://HOST:PORT"``: an existing cluster's scheduler; nothing is started or stopped
  there (its workers need ilc_pin installed and the URDFs at the same paths).

The rows go out in batches (:func:`batches`: consecutive rows, so a twin's runs share its model),
one task each, :func:`~ilc_pin.studies.runner.run_batch` on the worker. Results are handed to
``on_batch`` as they complete (:func:`distributed.as_completed`), in whatever order they finish.
A task that fails (an exception in a row, a worker lost more often than the scheduler allows) is
reported and the others go on; its rows stay missing, so a rerun computes them.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import ConfigurationError
from .design import Row
from .runner import run_batch, spec_digest

__all__ = ["EngineReport", "INSTALL", "batches", "require_dask", "run_rows"]

INSTALL = "pip install 'dask[distributed]' pyarrow"
"""The exact command that installs what ``ilc-pin study`` needs (or the extra ``ilc_pin[dask]``)."""

MAX_BATCH = 8
"""At most this many rows per task (a lost task costs little; progress stays fine-grained; the
last tasks balance the workers: 1.79x on 2 workers with 8, 1.66x with 16, scripts/bench_study.py)."""
TASKS_PER_SLOT = 4
"""At least this many tasks per worker thread when the study is large enough (load balance)."""


def require_dask() -> None:
    """Raise a one-line :class:`ConfigurationError` with :data:`INSTALL` when Dask or pyarrow is
    missing."""
    missing = []
    for module in ("distributed", "pyarrow"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    if missing:
        raise ConfigurationError(
            f"ilc-pin study needs {' and '.join(missing)}, which cannot be imported: {INSTALL} "
            "(or pip install 'ilc_pin[dask]')"
        )


def batches(rows: Sequence[Row], slots: int, size: int | None = None) -> list[list[Row]]:
    """``rows`` cut into consecutive batches of ``size`` rows (default: ``ceil(len / (4 slots))``,
    at most :data:`MAX_BATCH`, at least 1)."""
    if size is None:
        size = min(MAX_BATCH, max(1, math.ceil(len(rows) / (TASKS_PER_SLOT * max(1, slots)))))
    return [list(rows[i : i + size]) for i in range(0, len(rows), size)]


@dataclass
class EngineReport:
    """How the rows ran.

    Attributes:
        workers: worker threads the cluster had.
        tasks: tasks completed; failed: the error of each failed task.
        compute_s: time spent inside the tasks' rows (sum over tasks) [s]; setup_s: building the
            study's models and loading the compiled kernels, once per worker (sum) [s].
        wall_s: from the first submission to the last result [s]; start_s: connecting or starting
            the cluster [s].
        builds: per worker process, how many study contexts it built (1 each: models once per
            worker).
    """

    workers: int = 0
    tasks: int = 0
    compute_s: float = 0.0
    setup_s: float = 0.0
    wall_s: float = 0.0
    start_s: float = 0.0
    builds: dict[int, int] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)

    @property
    def overhead(self) -> float:
        """The scheduling overhead: the share of the workers' time spent neither in the rows nor
        in their one-off set-up, ``1 - (compute + setup) / (wall W)`` (idle workers at the end of
        a study count as overhead too)."""
        capacity = self.wall_s * max(1, self.workers)
        busy = self.compute_s + self.setup_s
        return max(0.0, 1.0 - busy / capacity) if capacity > 0 else 0.0


def _connect(workers: int | None, scheduler: str | None):
    """``(client, cluster)``; ``cluster`` is ``None`` for an existing scheduler."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigurationError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            client.wait_for_workers(1, timeout=30)
        except TimeoutError:
            client.close()
            raise ConfigurationError(f"--scheduler {scheduler}: no worker joined within 30 s") from None
        return client, None
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def run_rows(
    spec: dict[str, Any],
    rows: Sequence[Row],
    on_batch: Callable[[dict[str, Any]], None],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    batch: int | None = None,
    on_connected: Callable[[], None] | None = None,
) -> EngineReport:
    """Run ``rows`` of the study ``spec`` on Dask; ``on_batch(result)`` for each finished task
    (:func:`~ilc_pin.studies.runner.run_batch`'s result); ``on_connected()`` once the cluster
    answers, before any task is sent (a scheduler that cannot be reached raises a
    :class:`ConfigurationError` before it). ``KeyboardInterrupt`` cancels what is
    still queued and stops the cluster (a local one) before it propagates."""
    from distributed import as_completed

    report = EngineReport()
    t0 = time.perf_counter()
    client, cluster = _connect(workers, scheduler)
    try:
        report.start_s = time.perf_counter() - t0
        report.workers = sum(client.nthreads().values())
        if on_connected is not None:
            on_connected()
        work = batches(rows, report.workers, batch)
        digest = spec_digest(spec)
        t1 = time.perf_counter()
        futures = [
            client.submit(
                run_batch,
                spec,
                [(r.index, r.robot, r.gamma, r.law, r.noise) for r in chunk],
                key=f"ilc-pin-study-{digest}-{chunk[0].index}-{len(chunk)}",
                pure=False,
            )
            for chunk in work
        ]
        try:
            for future in as_completed(futures):
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - a failed task is reported, the others go on
                    report.failed.append(f"{type(exc).__name__}: {exc}")
                    continue
                report.tasks += 1
                report.compute_s += result["compute_s"]
                report.setup_s += result["setup_s"]
                report.builds[result["pid"]] = result["builds"]
                on_batch(result)
        finally:
            for future in futures:
                future.cancel()
        report.wall_s = time.perf_counter() - t1
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return report
