"""How fast the package's constrained IK is, measured beside what a user of the paper would use.

Two problems (:func:`problem_a`, :func:`problem_b`):

* **A** the paper's problem: the nominal 4-link planar arm with Eq. 23's limits, the figure-eight
  of Eq. 24 at the default placement (61 samples), task ``xy``;
* **B** the Panda arm, task ``pose`` (SE(3)), a circle of 5 cm radius at fixed orientation
  (100 samples) around the tool pose at the arm's ``ready`` configuration.

Every solver solves the same samples, warm-started sample to sample from its own previous
solution (as in the first trial of an ILC run), all from the same start for sample 0: the
optimum of sample 0 (computed once, untimed). Solvers (:data:`SOLVERS`):

* ``ilc_pin`` - :meth:`ilc_pin.ik.IKSolver.solve_path`, what :func:`ilc_pin.ilc.solve_trial`
  runs for a trial: its per-sample cost is the amortised cost of the whole trial (the
  trajectory's time divided by N; its median is that mean);
* ``ilc_pin.solve`` - :meth:`~ilc_pin.ik.IKSolver.solve` called sample by sample (a per-call
  time, like the peers'; ``x solve()`` in the report is the peers' ratio to it);
* ``slsqp`` - SciPy's SLSQP on the paper's problem (Eqs. 9-13): cost ``sum (theta - 1e-3)^2``
  with its gradient, the task equality written with Pinocchio (finite-difference Jacobian, as
  the paper gives none), the joint bounds; ``ftol = 1e-12`` so that it reaches 1e-9;
* ``slsqp+jac`` - the same with the analytic constraint Jacobian (a stronger SLSQP);
* ``pink`` - pink's ``FrameTask`` (position, plus orientation for B) and a light
  ``PostureTask`` (cost 1e-3, target the rest posture) with ``ConfigurationLimit`` on proxqp,
  integrated until the residual is below 1e-9 or stalls (under 10 % progress in an iteration),
  at most 50 iterations.

Reported per solver: median and 90th percentile of the time per sample [us] over every sample
of every repeat, the mean (amortised) time per sample, iterations (median), the largest
residual, the share of samples below 1e-9, the objective reached against SLSQP's
(``max_j g_solver(j) - g_slsqp(j)`` [rad^2]: positive means worse than SLSQP), joint-limit
violations (sample-joint pairs outside the bounds), and the speed-up of ``ilc_pin`` over each
peer (ratio of medians). Every solver runs once untimed first (imports, compiled kernels, QP
structures). Repeats are interleaved (every repeat runs every solver on both
problems, in a rotating order), so that the ratios come from the same machine state.

Then the learning loop on A (worn arm as the plant, gain 0.9, tol 1e-8, at most 12 trials):
the IK time of trial 1 (:meth:`~ilc_pin.ik.IKSolver.solve_path`) and of each warm-started
trial (:meth:`~ilc_pin.ik.IKSolver.solve_batch` from the previous trial), the run's trials
replayed in order with one solver as the loop runs them, each also sample by sample, the whole
learning run, and all of it for 61, 610 and 6100 samples.

The peers are imported only here, lazily; a missing one raises
:class:`~ilc_pin.errors.ConfigurationError` with the install command.
"""

from __future__ import annotations

import importlib
import math
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .bundled import bundled_urdf
from .errors import ConfigurationError
from .ik import IKSolver
from .ilc import run_ilc, solve_trial
from .plant import KinematicPlant
from .robot import Robot, load_robot
from .robots import load_example_robot
from .task import PlanarTask, PoseTask, Task, pose_to_se3
from .trajectory import circle, figure_eight

__all__ = [
    "PANDA_READY",
    "PEERS",
    "Problem",
    "SOLVERS",
    "bench_learning",
    "bench_problems",
    "format_report",
    "problem_a",
    "problem_b",
    "run_benchmark",
]

PANDA_READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
"""The Panda's ``ready`` configuration [rad]: the centre of problem B's circle is its tool pose."""

SOLVERS = ("ilc_pin", "ilc_pin.solve", "slsqp", "slsqp+jac", "pink")
PEERS = {"scipy": "scipy", "pink": "pin-pink"}
"""Peer modules and the distributions that provide them."""

_TOL = 1e-9  # residual a sample must reach [task units]
_REST = 1e-3  # the paper's rest posture [rad]


@dataclass(frozen=True)
class Problem:
    """One benchmark problem: a robot, a task, the samples and the start of sample 0."""

    name: str
    label: str
    robot: Robot
    task: Task
    samples: np.ndarray  # (N, task.size)
    start: np.ndarray  # (nq,) the optimum of sample 0 [rad]


def _with_optimal_start(name: str, label: str, robot: Robot, task: Task, samples, seed) -> Problem:
    first = IKSolver(robot, task).solve(samples[0], seed)
    if not first.converged:  # pragma: no cover - both problems are reachable
        raise ConfigurationError(f"benchmark problem {name}: sample 0 is not reachable ({first.status})")
    return Problem(name, label, robot, task, np.asarray(samples, dtype=float), first.theta)


def problem_a(n_samples: int = 61) -> Problem:
    """The paper's 4-link arm under Eq. 23 on the default figure-eight, ``n_samples`` samples."""
    robot = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    samples = figure_eight(n_intervals=n_samples - 1)
    label = f"A: planar 4-link, Eq. 23 limits, figure-eight, {n_samples} samples, task xy"
    return _with_optimal_start("A", label, robot, PlanarTask(), samples, None)


def problem_b(n_samples: int = 100, radius: float = 0.05) -> Problem:
    """The Panda on a circle of ``radius`` [m] at the fixed tool orientation of ``ready``."""
    robot = load_example_robot("panda")
    task = PoseTask()
    ready = np.array(PANDA_READY)
    pose = task.measure(robot, ready)
    samples = circle(pose[:3], radius, n_samples, "z", pose[3:])
    label = f"B: Panda, SE(3) pose, circle r = {radius * 100:g} cm, {n_samples} samples"
    return _with_optimal_start("B", label, robot, task, samples, ready)


# ---------------------------------------------------------------------------- peers
def _import_peer(module: str):
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        dist = PEERS[module.split(".")[0]]
        raise ConfigurationError(
            f"the benchmark peer {dist} is not installed ({exc}); "
            f"pip install 'ilc_pin[bench]' (or: pip install {dist})"
        ) from None


def _constraint(problem: Problem, model, data, frame):
    """The task equality ``F(theta) (-) y`` and its Jacobian, written with Pinocchio."""
    if problem.task.name == "pose":

        def make(y):
            target = pose_to_se3(y)

            def fun(q):
                pin.framesForwardKinematics(model, data, q)
                return pin.log6(target.actInv(data.oMf[frame])).vector

            def jac(q):
                pin.computeJointJacobians(model, data, q)
                delta = target.actInv(pin.updateFramePlacement(model, data, frame))
                return pin.Jlog6(delta) @ pin.getFrameJacobian(model, data, frame, pin.LOCAL)

            return fun, jac

        return make
    dim = problem.task.dim

    def make(y):
        y = np.asarray(y, dtype=float)

        def fun(q):
            pin.framesForwardKinematics(model, data, q)
            return data.oMf[frame].translation[:dim] - y

        def jac(q):
            return pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:dim]

        return fun, jac

    return make


def _slsqp(problem: Problem, analytic: bool):
    """``solve(y, theta0) -> (theta, iterations)``: SciPy SLSQP on Eqs. 9-13."""
    optimize = _import_peer("scipy.optimize")
    robot = problem.robot
    model = robot.model
    data = model.createData()
    make = _constraint(problem, model, data, robot.frame_id)
    bounds = optimize.Bounds(robot.lower, robot.upper)

    def cost(q):
        d = q - _REST
        return float(d @ d)

    def grad(q):
        return 2.0 * (q - _REST)

    def solve(y, theta0):
        fun, jac = make(y)
        con = {"type": "eq", "fun": fun, "jac": jac} if analytic else {"type": "eq", "fun": fun}
        out = optimize.minimize(
            cost,
            theta0,
            jac=grad,
            bounds=bounds,
            constraints=[con],
            method="SLSQP",
            options={"ftol": 1e-12, "maxiter": 200},
        )
        return out.x, int(out.nit)

    return solve


def _pink(problem: Problem):
    """``solve(y, theta0) -> (theta, iterations)``: pink's differential IK iterated to rest."""
    pink = _import_peer("pink")
    tasks = _import_peer("pink.tasks")
    limits = _import_peer("pink.limits")
    robot = problem.robot
    model = robot.model
    data = model.createData()
    if problem.task.name == "pose":
        frame_task = tasks.FrameTask(robot.frame_name, position_cost=1.0, orientation_cost=1.0)
    else:
        frame_task = tasks.FrameTask(robot.frame_name, position_cost=[1.0, 1.0, 0.0], orientation_cost=0.0)
    posture = tasks.PostureTask(cost=1e-3)
    posture.set_target(np.full(robot.nq, _REST))
    limit = limits.ConfigurationLimit(model)
    dim = problem.task.dim

    def residual(transform, y, target):
        if problem.task.name == "pose":
            return float(np.linalg.norm(pin.log6(target.actInv(transform)).vector))
        return float(np.linalg.norm(transform.translation[:dim] - y))

    def solve(y, theta0):
        if problem.task.name == "pose":
            target = pose_to_se3(y)
        else:
            target = pin.SE3(np.eye(3), np.array([y[0], y[1], 0.0]))
        frame_task.set_target(target)
        config = pink.Configuration(model, data, np.array(theta0, dtype=float))
        res = residual(config.get_transform_frame_to_world(robot.frame_name), y, target)
        it = 0
        for it in range(1, 51):  # noqa: B007 - reported
            v = pink.solve_ik(
                config, [frame_task, posture], 1.0, solver="proxqp", limits=[limit], safety_break=False
            )
            config.integrate_inplace(v, 1.0)
            new = residual(config.get_transform_frame_to_world(robot.frame_name), y, target)
            stalled = new > 0.9 * res
            res = new
            if res <= _TOL or stalled:
                break
        return np.array(config.q), it

    return solve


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

    makers = {
        "ilc_pin": lambda: path,
        "ilc_pin.solve": lambda: lambda: _run_sequential(one, problem),
        "slsqp": lambda: (lambda s: lambda: _run_sequential(s, problem))(_slsqp(problem, analytic=False)),
        "slsqp+jac": lambda: (lambda s: lambda: _run_sequential(s, problem))(_slsqp(problem, analytic=True)),
        "pink": lambda: (lambda s: lambda: _run_sequential(s, problem))(_pink(problem)),
    }
    return {name: makers[name]() for name in solvers}


def _quality(problem: Problem, thetas: np.ndarray) -> dict:
    robot, task = problem.robot, problem.task
    residuals = np.array(
        [np.linalg.norm(task.residual(robot, q, y)[0]) for q, y in zip(thetas, problem.samples, strict=True)]
    )
    dev = thetas - _REST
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
        "reached_1e-9": float(np.mean(quality["residuals"] < _TOL)),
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
    """The whole benchmark as one JSON-ready dict (see the module docstring)."""
    unknown = [s for s in solvers if s not in SOLVERS]
    if unknown:
        raise ConfigurationError(f"unknown benchmark solver {unknown[0]!r}; choose from {', '.join(SOLVERS)}")
    if repeats < 1 or samples_a < 2 or samples_b < 2 or any(n < 2 for n in scaling):
        raise ConfigurationError("the benchmark needs repeats >= 1 and at least 2 samples per problem")
    problems = [problem_a(samples_a), problem_b(samples_b)]
    out: dict = {
        "machine": {"python": platform.python_version(), "processor": platform.machine(), "cpus": _cpus()},
        "settings": {"repeats": repeats, "solvers": list(solvers), "tolerance": _TOL},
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
    import os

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
