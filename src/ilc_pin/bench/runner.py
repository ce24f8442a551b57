"""The benchmark runs (interleaved repeats, the learning loop) and its report."""

from __future__ import annotations

import contextlib
import math
import os
import platform
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..bundled import bundled_urdf
from ..errors import ConfigurationError
from ..ik import IKSolver
from ..ik.kernels import activate
from ..ilc import run_ilc, solve_trial
from ..plant import KinematicPlant
from ..robot import load_robot
from ..task import PlanarTask
from ..trajectory import figure_eight
from .peers import pink_solver, slsqp_solver
from .problems import REST, TOL, Problem, problem_a, problem_b

__all__ = ["SOLVERS", "bench_learning", "bench_problems", "format_report", "run_benchmark"]

SOLVERS = ("ilc_pin", "ilc_pin.solve", "slsqp", "slsqp+jac", "pink")


# ---------------------------------------------------------------------------- timing
def _run_sequential(solve: Callable, problem: Problem):
    """Warm-started sample to sample; per-sample times [s], thetas (N, nq), iterations (N,)."""
    prev = problem.start
    times, thetas, iters = [], [], []
    clock = time.perf_counter
    for y in problem.samples:
        t0 = clock()
        theta, it = solve(y, prev)
        times.append(clock() - t0)
        thetas.append(theta)
        iters.append(it)
        prev = theta
    return np.array(times), np.array(thetas), np.array(iters)


def _runners(problem: Problem, solvers: Sequence[str]) -> dict[str, Callable]:
    """``run() -> (times (N,), thetas (N, nq), iterations (N,))`` for each solver."""
    ik = IKSolver(problem.robot, problem.task)
    n = len(problem.samples)

    def path():
        t0 = time.perf_counter()
        results = ik.solve_path(problem.samples, problem.start)
        elapsed = time.perf_counter() - t0
        return (
            np.full(n, elapsed / n),
            np.array([r.theta for r in results]),
            np.array([r.iterations for r in results]),
        )

    def one(y, theta0):
        res = ik.solve(y, theta0)
        return res.theta, res.iterations

    def sequential(solve):
        return lambda: _run_sequential(solve, problem)

    makers = {
        "ilc_pin": lambda: path,
        "ilc_pin.solve": lambda: lambda: _run_sequential(one, problem),
        "slsqp": lambda: sequential(slsqp_solver(problem, analytic=False)),
        "slsqp+jac": lambda: sequential(slsqp_solver(problem, analytic=True)),
        "pink": lambda: sequential(pink_solver(problem)),
    }
    return {name: makers[name]() for name in solvers}


def _quality(problem: Problem, thetas: np.ndarray) -> dict:
    robot, task = problem.robot, problem.task
    residuals = np.array(
        [np.linalg.norm(task.residual(robot, q, y)[0]) for q, y in zip(thetas, problem.samples, strict=True)]
    )
    dev = thetas - REST
    objective = np.einsum("ij,ij->i", dev, dev)
    violations = int(np.count_nonzero((thetas < robot.lower) | (thetas > robot.upper)))
    return {"residuals": residuals, "objective": objective, "violations": violations}


def _summary(times: list[np.ndarray], iters: np.ndarray, quality: dict, reference: np.ndarray | None) -> dict:
    per_sample = np.concatenate(times) * 1e6  # [us]
    amortised = np.array([t.sum() / len(t) for t in times]) * 1e6
    out = {
        "median_us": float(np.median(per_sample)),
        "p90_us": float(np.percentile(per_sample, 90)),
        "mean_us": float(np.median(amortised)),
        "iterations_median": float(np.median(iters)),
        "iterations_max": int(np.max(iters)),
        "residual_max": float(quality["residuals"].max()),
        "reached_1e-9": float(np.mean(quality["residuals"] < TOL)),
        "objective_sum": float(quality["objective"].sum()),
        "violations": quality["violations"],
    }
    if reference is not None:
        gap = quality["objective"] - reference
        out["objective_gap_max"] = float(gap.max())
        out["objective_gap_min"] = float(gap.min())
        out["objective_worse_1e-6"] = int(np.count_nonzero(gap > 1e-6))
    return out


def bench_problems(problems: Sequence[Problem], solvers: Sequence[str], repeats: int, log=None) -> dict:
    """Time every solver on every problem, ``repeats`` times, interleaved (rotating order)."""
    runners = {p.name: _runners(p, solvers) for p in problems}
    for p in problems:  # warm-up, untimed: imports, compiled kernels, QP structures, caches
        for name in solvers:
            runners[p.name][name]()
    times = {p.name: {s: [] for s in solvers} for p in problems}
    last: dict = {p.name: {} for p in problems}
    for rep in range(repeats):
        order = list(solvers[rep % len(solvers) :]) + list(solvers[: rep % len(solvers)])
        for name in order:
            for p in problems:
                t, thetas, iters = runners[p.name][name]()
                times[p.name][name].append(t)
                last[p.name][name] = (thetas, iters)
        if log is not None:
            log(f"repeat {rep + 1}/{repeats} done")
    out = {}
    for p in problems:
        quality = {s: _quality(p, last[p.name][s][0]) for s in solvers}
        reference = quality["slsqp"]["objective"] if "slsqp" in quality else None
        rows = {
            s: _summary(times[p.name][s], last[p.name][s][1], quality[s], None if s == "slsqp" else reference)
            for s in solvers
        }
        if "ilc_pin" in rows:
            base = rows["ilc_pin"]
            for s, row in rows.items():
                if s != "ilc_pin":
                    row["speedup_of_ilc_pin"] = row["median_us"] / base["median_us"]
                    row["speedup_of_ilc_pin_mean"] = row["mean_us"] / base["mean_us"]
        if "ilc_pin.solve" in rows:  # the same ratios for solve() called sample by sample
            one = rows["ilc_pin.solve"]
            for s, row in rows.items():
                if not s.startswith("ilc_pin"):
                    row["speedup_of_ilc_pin_solve"] = row["median_us"] / one["median_us"]
        out[p.name] = {"label": p.label, "samples": len(p.samples), "nq": p.robot.nq, "solvers": rows}
    return out


# ---------------------------------------------------------------------------- learning loop
def _median_time(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    best, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best.append(time.perf_counter() - t0)
    return float(np.median(best)), out


class _OneByOne:
    """An IKSolver seen through ``solve`` only: :func:`solve_trial` then goes sample by sample."""

    def __init__(self, solver: IKSolver):
        self.solver, self.robot, self.task, self.active_tol = (
            solver,
            solver.robot,
            solver.task,
            solver.active_tol,
        )

    def solve(self, y_des, theta0=None):
        return self.solver.solve(y_des, theta0)


def _trial_times(solver, ref: np.ndarray, trials, repeats: int) -> list[float]:
    """The IK time [s] of each trial of a learning run, replayed in order as the loop runs them
    (trial 1 along the path, trial k from trial k-1's joints, one solver throughout), the
    median over ``repeats`` replays of each."""
    clock = time.perf_counter
    rows = []
    for _ in range(repeats):
        t0 = clock()
        solve_trial(solver, ref, None, None)
        times = [clock() - t0]
        for prev, cur in zip(trials, trials[1:], strict=False):
            t0 = clock()
            solve_trial(solver, cur.y_des, prev.theta, None)
            times.append(clock() - t0)
        rows.append(times)
    return [float(t) for t in np.median(np.array(rows), axis=0)]


def bench_learning(
    n_samples: int, repeats: int, gain: float = 0.9, tol: float = 1e-8, max_trials: int = 12
) -> dict:
    """The learning loop on problem A's arm and figure-eight with ``n_samples`` samples [ms]."""
    task = PlanarTask()
    nominal = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    worn = load_robot(bundled_urdf("planar_4link_worn"), "tool")
    ref = figure_eight(n_intervals=n_samples - 1)
    plant = KinematicPlant(worn, task)

    def learn():
        return run_ilc(IKSolver(nominal, task), plant, ref, gain, tol=tol, max_trials=max_trials)

    learn()  # warm-up, untimed
    run_s, result = _median_time(learn, repeats)
    trials = result.trials  # type: ignore[attr-defined]
    first_s, *warm = _trial_times(IKSolver(nominal, task), ref, trials, repeats)
    first_one_s, *warm_one = _trial_times(_OneByOne(IKSolver(nominal, task)), ref, trials, repeats)
    ik_total = first_s + sum(warm)
    n_solves = n_samples * len(trials)
    return {
        "samples": n_samples,
        "trials": len(trials),
        "status": result.status,  # type: ignore[attr-defined]
        "final_error": float(trials[-1].e_norm),
        "violations": int(sum(t.violations for t in trials)),
        "run_ms": run_s * 1e3,
        "first_trial_ms": first_s * 1e3,
        "first_trial_one_by_one_ms": first_one_s * 1e3,
        "warm_trial_ms_median": float(np.median(warm)) * 1e3 if warm else math.nan,
        "warm_trial_ms_max": float(np.max(warm)) * 1e3 if warm else math.nan,
        "warm_trials_ms": [w * 1e3 for w in warm],
        "warm_trial_one_by_one_ms_median": float(np.median(warm_one)) * 1e3 if warm_one else math.nan,
        "ik_us_per_sample_amortised": ik_total / n_solves * 1e6,
        "run_us_per_sample": run_s / n_solves * 1e6,
    }


# ---------------------------------------------------------------------------- all of it
def run_benchmark(
    *,
    repeats: int = 5,
    samples_a: int = 61,
    samples_b: int = 100,
    solvers: Sequence[str] = SOLVERS,
    scaling: Sequence[int] = (61, 610, 6100),
    learning: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict:
    """The whole benchmark as one JSON-ready dict (see the module docstring). In-process, warm:
    the IK runs its compiled kernels at every size (``ILC_PIN_KERNELS=compiled`` for the
    duration; ``ilc-pin bench --product`` measures whole processes with the default rule)."""
    with _compiled_kernels():
        return _run_benchmark(repeats, samples_a, samples_b, solvers, scaling, learning, log)


@contextlib.contextmanager
def _compiled_kernels():
    old = os.environ.get("ILC_PIN_KERNELS")
    os.environ["ILC_PIN_KERNELS"] = "compiled"
    try:
        activate()
        yield
    finally:
        if old is None:
            os.environ.pop("ILC_PIN_KERNELS", None)
        else:
            os.environ["ILC_PIN_KERNELS"] = old


def _run_benchmark(repeats, samples_a, samples_b, solvers, scaling, learning, log) -> dict:
    unknown = [s for s in solvers if s not in SOLVERS]
    if unknown:
        raise ConfigurationError(f"unknown benchmark solver {unknown[0]!r}; choose from {', '.join(SOLVERS)}")
    if repeats < 1 or samples_a < 2 or samples_b < 2 or any(n < 2 for n in scaling):
        raise ConfigurationError("the benchmark needs repeats >= 1 and at least 2 samples per problem")
    problems = [problem_a(samples_a), problem_b(samples_b)]
    out: dict = {
        "machine": {"python": platform.python_version(), "processor": platform.machine(), "cpus": _cpus()},
        "settings": {"repeats": repeats, "solvers": list(solvers), "tolerance": TOL},
        "problems": bench_problems(problems, solvers, repeats, log),
    }
    if learning:
        rows = []
        for n in scaling:
            reps = max(1, repeats if n <= 100 else repeats // 5 if n <= 1000 else 1)
            rows.append(bench_learning(n, reps))
            if log is not None:
                log(f"learning run with {n} samples done")
        out["learning"] = rows
    return out


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def format_report(report: dict) -> str:
    """The benchmark as text tables."""
    lines = []
    for prob in report["problems"].values():
        lines.append(prob["label"])
        lines.append(
            f"  {'solver':<14} {'median':>8} {'p90':>8} {'mean':>8} {'iters':>5} {'max resid':>10} "
            f"{'<1e-9':>6} {'obj gap':>10} {'viol':>5} {'x faster':>8} {'x solve()':>9}"
        )
        for solver, row in prob["solvers"].items():
            gap = row.get("objective_gap_max")
            speed = row.get("speedup_of_ilc_pin")
            speed_one = row.get("speedup_of_ilc_pin_solve")
            lines.append(
                f"  {solver:<14} {row['median_us']:>8.1f} {row['p90_us']:>8.1f} {row['mean_us']:>8.1f} "
                f"{row['iterations_median']:>5.1f} {row['residual_max']:>10.1e} {row['reached_1e-9']:>6.0%} "
                f"{'ref' if gap is None else f'{gap:+.1e}':>10} {row['violations']:>5} "
                f"{'-' if speed is None else f'{speed:.1f}':>8} "
                f"{'-' if speed_one is None else f'{speed_one:.1f}':>9}"
            )
        lines += [
            "  (us per sample. ilc_pin: the amortised cost of a whole trial, solve_path's time / N, so",
            "  median = mean; ilc_pin.solve: solve() called sample by sample; peers: per call.",
            "  'x faster' = this solver's median / ilc_pin's; 'x solve()' = / ilc_pin.solve's)",
        ]
        lines.append("")
    if "learning" in report:
        lines.append("Learning on A (worn arm, gain 0.9, tol 1e-8): IK time per trial [ms]")
        lines.append(
            f"  {'samples':>7} {'trials':>6} {'trial 1':>8} {'1-by-1':>8} {'warm':>8} {'1-by-1':>8} "
            f"{'run':>9} {'IK us/sample':>12} {'viol':>5}"
        )
        for row in report["learning"]:
            lines.append(
                f"  {row['samples']:>7} {row['trials']:>6} {row['first_trial_ms']:>8.2f} "
                f"{row['first_trial_one_by_one_ms']:>8.2f} {row['warm_trial_ms_median']:>8.2f} "
                f"{row['warm_trial_one_by_one_ms_median']:>8.2f} {row['run_ms']:>9.1f} "
                f"{row['ik_us_per_sample_amortised']:>12.1f} {row['violations']:>5}"
            )
        lines.append("  (warm = median over trials 2.. of a trial warm-started from the previous one;")
        lines.append("  IK us/sample = the run's IK time, all trials, / (samples x trials))")
    return "\n".join(lines)
