"""``ilc-pin bench --product``: what a user feels, the whole ``ilc-pin`` process, timed against
its floors and against the same learning run written with SciPy SLSQP.

Three rows, each a set of whole processes (wall clock from ``fork`` to exit, the run directory
written), run interleaved in a rotating order ``repeats`` times (medians reported):

* ``ilc-pin --help`` against ``python -c "import pinocchio"`` (goal: at most 0.5x);
* ``ilc-pin run --max-trials 3`` (the paper's default run, 61 samples) against
  ``python -c "import pinocchio, proxsuite"`` (goal: at most 1.5x);
* ``ilc-pin run --samples 1221 --max-trials 4`` against ``python -m ilc_pin.bench.slsqp_ilc``
  (:mod:`ilc_pin.bench.slsqp_ilc`: the same run, IK by SciPy SLSQP with a finite-difference
  Jacobian, the IK benchmark's ``slsqp``; goal: at least 30x faster), and against the same with
  the analytic Jacobian (the benchmark's ``slsqp+jac``, a stronger peer than the goal's).

The processes inherit the environment (``ILC_PIN_KERNELS`` included: the default is the
product's rule, :mod:`ilc_pin.ik.kernels.dispatch`), with bytecode caching on as on a user's
machine (``PYTHONDONTWRITEBYTECODE`` unset).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["ROWS", "bench_product", "format_product", "user_env"]

ROWS = (
    # (label, our command, the floor or peer, what the peer is, goal: "<=" ratio or ">=" speed-up)
    ("ilc-pin --help", ["--help"], ["-c", "import pinocchio"], 'python -c "import pinocchio"', ("<=", 0.5)),
    (
        "ilc-pin run --max-trials 3 (61 samples)",
        ["run", "--max-trials", "3", "--out", "{out}"],
        ["-c", "import pinocchio, proxsuite"],
        'python -c "import pinocchio, proxsuite"',
        ("<=", 1.5),
    ),
    (
        "ilc-pin run --samples 1221 --max-trials 4",
        ["run", "--samples", "1221", "--max-trials", "4", "--out", "{out}"],
        ["-m", "ilc_pin.bench.slsqp_ilc", "--samples", "1221", "--trials", "4", "--out", "{out}"],
        "the same ILC with SciPy SLSQP, finite-difference Jacobian (python -m ilc_pin.bench.slsqp_ilc)",
        (">=", 30.0),
    ),
    (
        "ilc-pin run --samples 1221 --max-trials 4",
        ["run", "--samples", "1221", "--max-trials", "4", "--out", "{out}"],
        ["-m", "ilc_pin.bench.slsqp_ilc", "--samples", "1221", "--trials", "4", "--jacobian", "analytic"]
        + ["--out", "{out}"],
        "the same with SLSQP given the analytic Jacobian (--jacobian analytic)",
        (">=", 20.0),
    ),
)


def _ilc_pin() -> list[str]:
    """The ``ilc-pin`` console script beside this Python, else ``python -m ilc_pin.cli``."""
    script = Path(sys.executable).with_name("ilc-pin")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "ilc_pin.cli"]


def user_env() -> dict[str, str]:
    """This environment as a user's Python sees it: with bytecode caching (a machine that sets
    ``PYTHONDONTWRITEBYTECODE`` recompiles every module of every process, ~0.1 s for
    ``ilc-pin run``; the untimed first round writes the caches)."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _time(argv: list[str], tmp: Path) -> float:
    out = tmp / "out"
    shutil.rmtree(out, ignore_errors=True)
    argv = [a.replace("{out}", str(out)) for a in argv]
    t0 = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=user_env())
    elapsed = time.perf_counter() - t0
    if done.returncode not in (0, 1):  # 1: a run that stopped at its trial cap, as asked
        raise RuntimeError(f"{' '.join(argv)} exited with {done.returncode}: {done.stderr.decode()[-300:]}")
    return elapsed


def bench_product(repeats: int = 5, log: Callable[[str], None] | None = None) -> dict:
    """The three rows (see the module docstring) as a JSON-ready dict: per row our and the
    peer's median [s], every time, the ratio and whether the goal is met."""
    ours, python = _ilc_pin(), [sys.executable]
    jobs = [
        (k, side, cmd)
        for k, row in enumerate(ROWS)
        for side, cmd in (("ours", ours + row[1]), ("peer", python + row[2]))
    ]
    times: dict[tuple[int, str], list[float]] = {(k, side): [] for k, side, _ in jobs}
    with tempfile.TemporaryDirectory(prefix="ilc-pin-bench-") as tmp:
        for _, _, cmd in jobs:  # once untimed: the OS's file cache, numba's kernel cache
            _time(cmd, Path(tmp))
        for r in range(repeats):
            order = jobs[r % len(jobs) :] + jobs[: r % len(jobs)]
            for k, side, cmd in order:
                times[(k, side)].append(_time(cmd, Path(tmp)))
            if log is not None:
                log(f"product repeat {r + 1} of {repeats} done")
    rows = []
    for k, (label, _, _, peer, (sense, goal)) in enumerate(ROWS):
        a, b = float(np.median(times[(k, "ours")])), float(np.median(times[(k, "peer")]))
        value = a / b if sense == "<=" else b / a
        rows.append(
            {
                "what": label,
                "ours_s": a,
                "peer": peer,
                "peer_s": b,
                "measure": "ratio to the floor" if sense == "<=" else "speed-up over the peer",
                "value": value,
                "goal": f"{sense} {goal:g}",
                "met": value <= goal if sense == "<=" else value >= goal,
                "ours_all_s": times[(k, "ours")],
                "peer_all_s": times[(k, "peer")],
            }
        )
    return {"repeats": repeats, "rows": rows}


def format_product(report: dict) -> str:
    """The table of :func:`bench_product`."""
    lines = [
        f"whole processes, medians of {report['repeats']} interleaved repeats [s]",
        f"{'what':<44} {'ilc-pin':>8} {'floor/peer':>10} {'value':>7}  goal    met  peer",
    ]
    for row in report["rows"]:
        unit = "x" if row["measure"].startswith("ratio") else "x faster"
        lines.append(
            f"{row['what']:<44} {row['ours_s']:>8.3f} {row['peer_s']:>10.3f} {row['value']:>6.2f}{unit[0]}  "
            f"{row['goal']:<7} {'yes' if row['met'] else 'NO ':<4} {row['peer']}"
        )
    return "\n".join(lines)
