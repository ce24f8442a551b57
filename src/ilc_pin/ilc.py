"""The task-level ILC of Section 2.1: learning law (pure) and trial loop.

Trial ``i`` (1-based)::

    theta^i(j) = F_hat^-1(y_des^i(j))                 constrained IK, Eq. 8 (ilc_pin.ik)
    y^i        = plant.execute(theta^i)               measurement, Eq. 6
    e^i(j)     = y_ref(j) (-) y^i(j)                  tracking error
    y_des^{i+1}(j) = y_des^i(j) (+) gamma^i e^i(j)    learning law, Eqs. 7 / 14

with ``y_des^1 = y_ref``. ``(-)``/``(+)`` are the task's difference and correction: plain vector
arithmetic for the ``xy`` and ``position`` tasks, ``log6``/``Exp6`` on SE(3) for ``pose``.
The loop stops when the chosen error norm is below ``tol`` (converged), after ``max_trials``
(trial cap), or on divergence (the norm grew for ``patience`` trials in a row, or is not finite).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import norms as _norms
from .gains import AdaptiveGain, FixedGain, Gain, make_gain, paper_gain
from .ik import IKSolver
from .ik.kernels import worth_compiling
from .ik.timed import solve_within_rates
from .laws import Plan, make_law
from .limits import RateBoxes, RateLimits, rate_violations
from .plant import Plant
from .stopping import (  # the statuses, importable from here as before
    CONVERGED,
    DIVERGED,
    PLATEAU,
    TRIAL_CAP,
    held_reason,
    noise_level,
    stop_reason,
    underactuated_reason,
    unmeasured_note,
)
from .trust import LIMITED, achieved_poses, blend, check_max_step, limit_steps, nearest_turns, step_boxes

__all__ = [
    "AdaptiveGain",
    "FixedGain",
    "Gain",
    "ILCResult",
    "Learner",
    "Timing",
    "TrialRecord",
    "make_gain",
    "make_record",
    "paper_gain",
    "run_ilc",
]  # the gains are re-exported from ilc_pin.gains (their home since 0.2)


# ---------------------------------------------------------------------------- records
@dataclass
class TrialRecord:
    """Everything about one executed trial.

    Shapes: ``y_des``, ``y`` (N, size); ``theta`` (N, nq) [rad]; ``e`` (N, dim).
    """

    index: int
    gamma: np.ndarray  # gain applied to the correction that produced y_des (NaN for trial 1)
    y_des: np.ndarray
    theta: np.ndarray
    y: np.ndarray
    e: np.ndarray
    norms: dict[str, float]
    ik_status: dict[str, int]
    ik_residual_max: float
    active_bounds: int  # (sample, joint) pairs at a bound
    active_mask: np.ndarray  # (N, nq) bool
    violations: int  # commanded joint values outside the bounds (0 for this algorithm)
    law: str = "paper"  # how y_des was made: "paper" (Eq. 14), "model", or the fallback's reason
    model: dict[str, float] | None = None  # the identified parameter changes the IK used ("joint.kind")
    unmeasured: int = 0  # samples without a measurement (occluded): NaN rows of y and e
    # what the law that planned this trial expected of it (the dynamic law: "predicted", its max
    # error if the model were exact [task units], "contraction", "servo"), or None
    forecast: dict[str, Any] | None = None

    @property
    def e_norm(self) -> float:
        return self.norms["metric"]


@dataclass
class ILCResult:
    """The trials of a learning run and why it stopped."""

    trials: list[TrialRecord]
    status: str
    reason: str
    metric: str
    tol: float
    next_gamma: np.ndarray | None = None

    @property
    def converged(self) -> bool:
        return self.status == CONVERGED

    @property
    def theta(self) -> np.ndarray:
        """The learnt joint trajectory (last trial), shape (N, nq)."""
        return self.trials[-1].theta

    @property
    def errors(self) -> list[float]:
        """The stopping metric per trial."""
        return [t.e_norm for t in self.trials]

    @property
    def violations(self) -> int:
        return sum(t.violations for t in self.trials)


Observer = Callable[[TrialRecord], None]
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Timing:
    """What makes a trial timed: the sample times ``t`` (N,) [s] (``t_0 = 0``, strictly
    increasing) and the joint velocity and acceleration limits every commanded trajectory keeps
    (:mod:`ilc_pin.limits`)."""

    t: np.ndarray
    limits: RateLimits


def count_violations(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> int:
    """Number of joint values strictly outside ``[lower, upper]``."""
    theta = np.asarray(theta)
    return int(np.count_nonzero((theta < lower) | (theta > upper)))


def make_record(
    index: int,
    gamma: np.ndarray,
    y_ref: np.ndarray,
    y_des: np.ndarray,
    theta: np.ndarray,
    y: np.ndarray,
    task,
    lower: np.ndarray,
    upper: np.ndarray,
    metric: str,
    ik_status: dict[str, int] | None = None,
    ik_residual_max: float = 0.0,
    active_tol: float = 1e-7,
    timing: Timing | None = None,
) -> TrialRecord:
    """The record of trial ``index``: commanded ``theta`` (N, nq), measured ``y`` (N * size values;
    a row with a NaN is a sample not measured, an occlusion), the error ``e = y_ref (-) y`` (NaN
    rows where not measured) and every norm of :data:`ilc_pin.norms.NORMS` over the measured
    samples. ``violations`` counts the joint values outside ``[lower, upper]`` and, for a timed
    trial (``timing``), the velocities and accelerations beyond its limits
    (:func:`~ilc_pin.limits.rate_violations`)."""
    y = np.asarray(y, dtype=float).reshape(len(theta), task.size)
    missing = np.isnan(y).any(axis=1)
    y[missing] = np.nan
    e = np.full((len(y), task.dim), np.nan)
    if (~missing).any():
        e[~missing] = task.errors(np.asarray(y_ref, float)[~missing], y[~missing])
    values = {name: fn(e) for name, fn in _norms.NORMS.items()}
    values["metric"] = values[metric]
    mask = (theta - lower <= active_tol) | (upper - theta <= active_tol)
    return TrialRecord(
        index=index,
        gamma=np.asarray(gamma, dtype=float),
        y_des=np.array(y_des, dtype=float),
        theta=np.array(theta, dtype=float),
        y=y,
        e=e,
        norms=values,
        ik_status=dict(ik_status or {}),
        ik_residual_max=ik_residual_max,
        active_bounds=int(np.count_nonzero(mask)),
        active_mask=mask,
        violations=count_violations(theta, lower, upper)
        + (rate_violations(theta, timing.t, timing.limits)[0] if timing is not None else 0),
        unmeasured=int(np.count_nonzero(missing)),
    )


def evaluate_trial(
    index: int,
    gamma: np.ndarray,
    y_ref: np.ndarray,
    y_des: np.ndarray,
    theta: np.ndarray,
    plant: Plant,
    task,
    lower: np.ndarray,
    upper: np.ndarray,
    metric: str,
    ik_status: dict[str, int] | None = None,
    ik_residual_max: float = 0.0,
    active_tol: float = 1e-7,
) -> TrialRecord:
    """Execute ``theta`` on the plant and build the trial record (shared with the baselines)."""
    return make_record(
        index, gamma, y_ref, y_des, theta, plant.execute(theta), task, lower, upper, metric, ik_status,
        ik_residual_max, active_tol,
    )  # fmt: skip


# ---------------------------------------------------------------------------- the loop
def solve_trial(
    solver: IKSolver,
    y_des: np.ndarray,
    warm: np.ndarray | None,
    theta0: np.ndarray | None,
    progress: Progress | None = None,
    batched: bool | None = None,
) -> tuple[np.ndarray, dict[str, int], float]:
    """IK of every sample of one trial: ``(theta (N, nq), status counts, largest residual)``.

    Warm starts: from ``warm[j]`` (the same sample of the previous trial) when given, else from
    the previous sample's solution (``theta0`` for the first sample). Where the work repays the
    compiled kernels' start-up (:func:`~ilc_pin.ik.kernels.worth_compiling`: a trial of
    :data:`~ilc_pin.ik.kernels.WORK_FROM` samples, or a process that declared that much work),
    the kernels are compiled (once per process) and an :class:`IKSolver` solves the trial at
    once (:meth:`IKSolver.solve_batch` with ``warm``, :meth:`IKSolver.solve_path` without);
    else (and for any other object with ``solve(y, theta0)``) it is solved sample by sample
    (:meth:`IKSolver.solve`: the same optimum, without numba's start-up cost;
    :mod:`ilc_pin.ik.kernels.dispatch`). ``batched`` decides
    instead when given (``True``: a process that runs many trials, a study's worker).
    """
    theta, status, residual = solve_samples(solver, y_des, warm, theta0, progress, batched)
    return theta, dict(Counter(status)), float(residual.max(initial=0.0))


def solve_samples(
    solver: IKSolver,
    y_des: np.ndarray,
    warm: np.ndarray | None,
    theta0: np.ndarray | None,
    progress: Progress | None = None,
    batched: bool | None = None,
    done: int = 0,
) -> tuple[np.ndarray, list[str], np.ndarray]:
    """:func:`solve_trial` sample by sample: ``(theta (N, nq), statuses (N), residuals (N,))``;
    ``done``: the samples of the run's trials before this one (the work
    :func:`~ilc_pin.ik.kernels.worth_compiling` weighs)."""
    n = len(y_des)
    batch = getattr(solver, "solve_batch" if warm is not None else "solve_path", None)
    if batch is not None and (worth_compiling(n, done) if batched is None else batched):  # compiles once
        out = batch(y_des, warm if warm is not None else theta0, progress=progress)
        return out.theta, list(out.status), np.asarray(out.residual, dtype=float)
    results, prev = [], theta0
    for j in range(n):
        res = solver.solve(y_des[j], warm[j] if warm is not None else prev)
        results.append(res)
        prev = res.theta
        if progress is not None:
            progress(j + 1, n)
    theta = np.array([res.theta for res in results], dtype=float).reshape(n, solver.robot.nq)
    return theta, [res.status for res in results], np.array([res.residual for res in results], dtype=float)


class Learner:
    """The learning loop of :func:`run_ilc`, one trial at a time: :meth:`plan` solves the IK of
    the next trial's desired poses (the joints to command), :meth:`learn` takes what the robot
    measured, records the trial and applies the learning law (Eq. 14) for the next one::

        learner = Learner(solver, y_ref, gain, tol=1e-6)
        while learner.stop is None:
            theta = learner.plan()                    # (N, nq), inside the bounds
            record = learner.learn(plant.execute(theta))
        result = learner.result()

    The plant may be anything in between (a robot executing a file, a measurement taken by
    hand, hours later): the learner holds no reference to it.

    Args: those of :func:`run_ilc` without ``plant``, ``observer`` and ``progress``, and
        noisy: the measurements carry noise (a real tracker, :class:`~ilc_pin.plant.NoisyPlant`):
            the plateau rule applies and "diverged" needs the error to exceed twice its best
            (:func:`~ilc_pin.stopping.stop_reason`).
        plateau: the plateau rule's fraction (the best error of the last 3 trials must be this
            much below the best before them), ``None`` for no plateau rule.
        batched: solve each trial with the compiled batched IK (``True``), sample by sample
            (``False``), or by the run's work (``None``: the samples of its trials so far and this
            one's, :func:`~ilc_pin.ik.kernels.worth_compiling`).
        max_step: the trust region between trials [rad or m]: no joint of a command moves, at any
            sample, farther than this from the previous trial's (:mod:`ilc_pin.trust`, whose
            :data:`~ilc_pin.trust.DEFAULT_MAX_STEP` ``ilc-pin run`` uses); ``None``: no bound
            (the paper's algorithm).
        stop_held: stop as ``unreachable`` or ``limited`` (:func:`~ilc_pin.stopping.held_reason`)
            when samples are held away from their desired poses and the error stops falling,
            where the run would go on or stop as diverged or on a plateau (``ilc-pin run``);
            ``False``: the paper's stopping rules only.

    Measured rows of NaN are samples not measured (occluded): left out of the norms and the
    gain, their desired pose kept for the next trial, and no convergence while any remains.

    Attributes:
        trials: the recorded trials (``history`` first).
        y_des: the desired poses of the next trial (N, size).
        warm: the IK's warm starts of the next trial (N, nq), ``None`` before the first trial
            (then sample to sample from ``theta0``).
        gamma: the gain of the next correction (dim,), NaN before the first trial.
        stop: ``(status, reason)`` once the run must stop (converged, diverged, trial cap), else
            ``None``.
    """

    def __init__(
        self,
        solver: IKSolver,
        y_ref: np.ndarray,
        gain: Gain | float = 1.0,
        *,
        tol: float = 1e-6,
        max_trials: int = 20,
        metric: str = "eq15",
        patience: int = 3,
        theta0: np.ndarray | None = None,
        history: Sequence[TrialRecord] = (),
        law: str = "paper",
        noisy: bool = False,
        plateau: float | None = 0.2,
        batched: bool | None = None,
        timing: Timing | None = None,
        max_step: float | None = None,
        stop_held: bool = False,
    ):
        task = solver.task
        self.solver, self.task = solver, task
        self.max_step, self.stop_held = check_max_step(max_step), stop_held
        self.noisy, self.plateau, self.batched = noisy, plateau, batched
        self.timing = timing
        self._boxes = (
            RateBoxes(timing.t, solver.robot.lower, solver.robot.upper, timing.limits) if timing else None
        )
        self.untimed: tuple[np.ndarray, list[str]] | None = None  # the last plan before the rates
        self.plan_status: list[str] = []  # the IK status of each sample of the last plan
        self.y_ref = task.validate(y_ref)
        self.gain = gain if isinstance(gain, Gain) else FixedGain(gain)
        if metric not in _norms.NORMS:
            raise ValueError(f"unknown metric {metric!r}; choose one of {', '.join(_norms.NORMS)}")
        if max_trials < 1:
            raise ValueError("max_trials must be >= 1")
        self.tol, self.max_trials, self.metric, self.patience = tol, max_trials, metric, patience
        self.theta0 = theta0
        self.law = make_law(law, None if timing is None else timing.t)
        self.trials: list[TrialRecord] = list(history)
        self.stop: tuple[str, str] | None = None
        self._planned: tuple[np.ndarray, dict[str, int], float] | None = None
        self._planned_for: np.ndarray | None = None  # the y_des that plan was made for
        if self.trials:
            last = self.trials[-1]
            self._plan = self._stored_plan(last)
            self.gamma = self._gain(last)
            self.stop = self._stop()
            self._advance(last)
        else:
            self.gamma = np.full(task.dim, np.nan)
            self._plan = Plan(self.y_ref.copy(), solver, "paper")
            self.y_des, self.warm = self.y_ref.copy(), None

    def _stored_plan(self, record: TrialRecord) -> Plan:
        """The plan a stored trial ran (its model rebuilt from the recorded parameter changes)."""
        if not record.model:
            return Plan(record.y_des, self.solver, record.law)
        from .calibration import apply_changes  # a model law's trials only: not a default run's import

        robot = apply_changes(self.solver.robot, record.model)
        return Plan(record.y_des, self.solver.for_robot(robot), record.law, record.model)

    def plan(self, progress: Progress | None = None) -> np.ndarray:
        """The joints of the next trial (N, nq): the IK of :attr:`y_des`, warm-started from the
        last trial (or sample to sample from ``theta0`` in trial 1), the angles of unbounded
        continuous joints unwrapped along the samples (:meth:`Robot.unwrap
        <ilc_pin.robot.Robot.unwrap>`), inside the rate limits of a timed trial and within
        ``max_step`` of the last trial's command (:mod:`ilc_pin.trust`: the desired poses of the
        samples it holds back become their commands' poses). ``progress(done, N)``."""
        if self.stop is not None:
            raise RuntimeError(f"the learning has stopped ({self.stop[0]}): no trial to plan")
        if self._planned is not None and self._planned_for is self.y_des:
            if progress is not None:
                progress(len(self.y_des), len(self.y_des))
            return self._planned[0]  # planned already (a timed run's first trial, checked when opened)
        if self._plan.solved is not None and self._plan.y_des is self.y_des:
            theta, status, residual = self._plan.solved  # the law planned these joints (its line search)
            if progress is not None:
                progress(len(self.y_des), len(self.y_des))
        else:
            theta, status, residual = self.joints(self._plan.solver, self.y_des, self.warm, progress)
        self.plan_status = status
        self._planned = (theta, dict(Counter(status)), float(residual.max(initial=0.0)))
        self._held_back(theta)
        return theta

    def joints(self, solver: IKSolver, y_des: np.ndarray, warm: np.ndarray | None, progress=None):
        """The IK of ``y_des`` as :meth:`plan` solves it: ``(theta (N, nq), statuses, residuals)``,
        unwrapped, within ``max_step`` of the last trial's command and inside the rate limits of a
        timed run (:attr:`untimed` keeps the solution before the rates)."""
        done = len(self.trials) * len(y_des)  # the run's own work so far: a resumed run chooses alike
        theta, status, residual = solve_samples(
            solver, y_des, warm, self.theta0, progress, self.batched, done
        )
        robot = self.solver.robot
        if robot.continuous:  # no 2 pi jump between neighbouring samples
            theta = robot.unwrap(theta)
        previous = self.trials[-1].theta if self.trials and self.max_step is not None else None
        trust = None
        if previous is not None:  # the trust region (ilc_pin.trust, steps 1-2)
            trust = step_boxes(previous, robot.lower, robot.upper, self.max_step)
            theta = nearest_turns(theta, previous, robot)
            theta, status, residual = limit_steps(solver, y_des, theta, status, residual, trust)
        if self._boxes is not None:  # a timed trial: inside the velocity and acceleration limits too
            self.untimed = (theta, status)
            theta, status, residual, _ = solve_within_rates(
                solver, y_des, theta, status, residual, self._boxes, trust
            )
        if previous is not None:
            theta, status = self._within_trust(previous, theta, status)
        return theta, status, residual

    def _within_trust(self, previous: np.ndarray, theta: np.ndarray, status: list[str]):
        """Step 3 of :mod:`ilc_pin.trust`: a plan whose steps still exceed ``max_step`` (a timed
        trial's rate boxes) blended towards ``previous``, kept only when it keeps every limit."""
        blended, alpha = blend(previous, theta, self.max_step)
        if alpha == 1.0:
            return theta, status
        robot = self.solver.robot
        inside = count_violations(blended, robot.lower, robot.upper) == 0
        if self.timing is not None:
            inside = inside and rate_violations(blended, self.timing.t, self.timing.limits)[0] == 0
        if not inside:  # only when the previous command broke a limit: the limits come first
            return theta, status
        moved = np.any(blended != theta, axis=1)
        held = [LIMITED if m and st == CONVERGED else st for m, st in zip(moved, status, strict=True)]
        return blended, held

    def _held_back(self, theta: np.ndarray) -> None:
        """Step 4 of :mod:`ilc_pin.trust`: the desired poses of the ``limited`` samples of the
        plan become the poses of their commands (for the record and for Eq. 14)."""
        limited = np.array([st == LIMITED for st in self.plan_status], dtype=bool)
        if limited.any():
            robot = self._plan.solver.robot
            self.y_des = achieved_poses(self.task, robot, theta, self.y_des, limited)
            self._plan = replace(self._plan, y_des=self.y_des)
        self._planned_for = self.y_des

    def replace_planned(self, theta: np.ndarray) -> None:
        """Record the planned trial with ``theta`` (N, nq), the joints a robot executed from the
        command file ilc-pin wrote for it (read back from its text, the file checked against the
        SHA-256 recorded when it was written: :func:`~ilc_pin.runs.external.receive`), in place
        of this process's plan of it (the same numbers where this process runs the kernels the
        writing one ran, :mod:`ilc_pin.ik.qp`). ``ValueError`` when its shape is not the plan's
        or a value lies outside the joint limits."""
        if self._planned is None:
            raise RuntimeError("replace_planned() needs a planned trial: call plan() first")
        planned, statuses, worst = self._planned
        theta = np.asarray(theta, dtype=float)
        robot = self.solver.robot
        if theta.shape != planned.shape:
            raise ValueError(f"the executed joints have shape {theta.shape}, the plan {planned.shape}")
        if count_violations(theta, robot.lower, robot.upper):
            raise ValueError("the executed joints leave the joint limits")
        self._planned = (theta, statuses, worst)
        self._held_back(theta)

    def learn(self, y: np.ndarray) -> TrialRecord:
        """Record the planned trial with its measured tool samples ``y`` (N, size) and prepare the
        next one: ``y_des <- y_des (+) gamma e`` (Eq. 14), unless the run must stop."""
        if self._planned is None:
            raise RuntimeError("learn() needs a planned trial: call plan() first")
        theta, statuses, worst = self._planned
        solver = self.solver
        record = make_record(
            len(self.trials) + 1, self.gamma, self.y_ref, self.y_des, theta, y, self.task,
            solver.robot.lower, solver.robot.upper, self.metric, statuses, worst, solver.active_tol,
            self.timing,
        )  # fmt: skip
        record.law, record.model = self._plan.label, self._plan.model
        if self._plan.predicted is not None:
            record.forecast = {
                "predicted": self._plan.predicted,
                "contraction": self._plan.contraction,
                "servo": self._plan.servo,
                "step": self._plan.step,
            }
        self._planned = None
        self.trials.append(record)
        self.stop = self._stop()
        if self.stop is None:
            self.stop = underactuated_reason(solver.robot, self.task, self.trials)
        if self.stop_held and (self.stop is None or self.stop[0] in (DIVERGED, PLATEAU)):
            self.stop = held_reason(self.trials, self.max_step) or self.stop
        self.gamma = self._gain(record)
        self._advance(record)
        return record

    def _gain(self, record: TrialRecord) -> np.ndarray:
        """The gain that corrects ``record``'s error (a schedule's entry for its trial)."""
        measured = ~np.isnan(record.y).any(axis=1)
        return self.gain.value(record.y_des[measured], record.y[measured], self.task.dim, trial=record.index)

    def _stop(self) -> tuple[str, str] | None:
        last = self.trials[-1]
        # a lagging robot's floor (its sag before the servo answers, unmodelled dynamics) ends a
        # dynamic-law run the way the noise ends a noisy one: by the plateau rule
        floored = self.noisy or getattr(self.law, "name", "") == "dynamic"
        floor = "the noise" if self.noisy else "the floor of what the commands can correct"
        stop = stop_reason(
            [t.e_norm for t in self.trials], self.tol, self.patience, unmeasured=last.unmeasured,
            noisy=floored, plateau=self.plateau, floor=floor,
        )  # fmt: skip
        # the noise estimate compares two trials through the nominal kinematics: not for a robot that lags
        if (
            stop is not None
            and stop[0] == PLATEAU
            and self.noisy
            and getattr(self.law, "name", "") != "dynamic"
        ):
            robot, task = self.solver.robot, self.task
            sigma = noise_level(self.trials, lambda theta: np.array([task.measure(robot, q) for q in theta]))
            if sigma is not None:
                stop = (
                    PLATEAU,
                    f"{stop[1]}; noise level about {sigma:.2g} per coordinate (from the last two trials)",
                )
        return stop

    def _advance(self, last: TrialRecord) -> None:
        """The next trial's desired poses and warm start after ``last``, or the trial cap."""
        if self.stop is not None:
            return
        if len(self.trials) >= self.max_trials:
            reason = f"trial cap of {self.max_trials} reached (error {last.e_norm:.3g})" + unmeasured_note(
                last.e_norm, self.tol, last.unmeasured
            )
            self.stop = (TRIAL_CAP, reason)
            return
        # the learning law (Eq. 14, on the task's group; or on the identified model); a law that
        # checks its candidates plans their joints with this learner's IK
        if hasattr(self.law, "planner"):
            self.law.planner = lambda solver, y_des: self.joints(solver, y_des, last.theta)
        self._plan = self.law.next(self.solver, self._plan, self.trials, self.gamma)
        self.y_des = self._plan.y_des
        self.warm = last.theta

    def result(self) -> ILCResult:
        """The trials so far and why the learning stopped (``RuntimeError`` while it goes on)."""
        if self.stop is None:
            raise RuntimeError("the learning has not stopped yet")
        return ILCResult(self.trials, self.stop[0], self.stop[1], self.metric, self.tol, self.gamma)


def run_ilc(
    solver: IKSolver,
    plant: Plant,
    y_ref: np.ndarray,
    gain: Gain | float = 1.0,
    *,
    tol: float = 1e-6,
    max_trials: int = 20,
    metric: str = "eq15",
    patience: int = 3,
    theta0: np.ndarray | None = None,
    history: Sequence[TrialRecord] = (),
    observer: Observer | None = None,
    progress: Progress | None = None,
    law: str = "paper",
    max_step: float | None = None,
) -> ILCResult:
    """Learn ``y_des`` so that the plant tracks ``y_ref``; see the module docstring.

    Args:
        solver: constrained IK on the nominal model (its robot's bounds are the limits).
        plant: the real (or worn, simulated) robot.
        y_ref: reference samples, shape (N, size) for ``solver.task``.
        gain: a :class:`Gain` or a fixed scalar ``gamma``.
        tol: stop when ``metric < tol``.
        max_trials: cap on the total number of trials (including ``history``).
        metric: stopping norm, one of :data:`ilc_pin.norms.NORMS`.
        patience: divergence when the norm grew this many trials in a row.
        theta0: seed of the first sample's IK in trial 1 (default: the IK's rest posture).
        history: trials already done (resume); learning continues after the last one.
        observer: called with each :class:`TrialRecord` as soon as it is complete.
        progress: called with ``(samples done, N)`` during each trial's IK.
        law: ``"paper"`` (Eq. 14) or ``"model"`` (Eq. 14 on the model identified from the trials
            so far, :mod:`ilc_pin.laws`).
        max_step: the trust region between trials [rad or m] (:mod:`ilc_pin.trust`); ``None``
            (default): none, the paper's algorithm.
    """
    learner = Learner(
        solver, y_ref, gain, tol=tol, max_trials=max_trials, metric=metric, patience=patience,
        theta0=theta0, history=history, law=law, max_step=max_step,
    )  # fmt: skip
    while learner.stop is None:
        theta = learner.plan(progress)
        record = learner.learn(plant.execute(theta))
        if observer is not None:
            observer(record)
    return learner.result()
