"""The joint-space baseline of Arimoto et al. as the paper states it for the static case (Eq. 2).

    theta^{i+1} = theta^i + gamma J_hat(theta^i)^T (y_ref - y^i)

``J_hat`` is the nominal model's task Jacobian (what a user of the baseline knows). ``variant``
``"raw"`` applies the update as printed (it may leave the joint limits: every violation is
counted); ``"clamped"`` projects each update onto the bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import norms as _norms
from ..errors import InvalidGain
from ..ilc import TRIAL_CAP, ILCResult, count_violations, evaluate_trial, stop_reason
from ..plant import Plant
from ..robot import Robot
from ..task import Task

__all__ = ["ArimotoStep", "arimoto_step", "run_arimoto"]


@dataclass(frozen=True)
class ArimotoStep:
    """One Eq. 2 update of a single configuration."""

    theta: np.ndarray  # (nq,) [rad], after the update (clamped for the clamped variant)
    violates_limits: bool  # the raw update leaves [lower, upper]
    violations: int  # number of joints outside the bounds after the (raw) update


def arimoto_step(
    robot: Robot,
    task: Task,
    theta: np.ndarray,
    y_ref: np.ndarray,
    y: np.ndarray,
    gamma: float = 1.0,
    clamp: bool = False,
) -> ArimotoStep:
    """Eq. 2 for one sample: ``theta + gamma J_hat(theta)^T e`` with ``e = y_ref (-) y``.

    ``y`` is the measured sample (for Eq. 5: the model's own FK, ``(1, 3)``).
    """
    theta = np.asarray(theta, dtype=float)
    _, jac = task.residual(robot, theta, np.asarray(y_ref, dtype=float))
    e = task.error(np.asarray(y_ref, dtype=float), np.asarray(y, dtype=float))
    raw = theta + gamma * jac.T @ e
    n_out = count_violations(raw, robot.lower, robot.upper)
    return ArimotoStep(robot.clip(raw) if clamp else raw, n_out > 0, n_out)


def run_arimoto(
    robot: Robot,
    plant: Plant,
    task: Task,
    y_ref: np.ndarray,
    theta0: np.ndarray,
    gamma: float = 1.0,
    *,
    variant: str = "raw",
    tol: float = 0.05,
    max_trials: int = 40,
    metric: str = "eq15",
    patience: int = 3,
) -> ILCResult:
    """Learn with Eq. 2 over repeated trials from the joint trajectory ``theta0`` (N, nq).

    Violations are counted on the commanded joints of every trial (the raw variant commands
    the unclamped update).
    """
    if not (np.isfinite(gamma) and gamma > 0):
        raise InvalidGain(gamma)
    if variant not in ("raw", "clamped"):
        raise ValueError("variant must be 'raw' or 'clamped'")
    if metric not in _norms.NORMS:
        raise ValueError(f"unknown metric {metric!r}")
    y_ref = task.validate(y_ref)
    theta = np.array(theta0, dtype=float).reshape(len(y_ref), robot.nq)
    if variant == "clamped":
        theta = robot.clip(theta)
    trials = []
    gvec = np.full(task.dim, gamma)
    while len(trials) < max_trials:
        rec = evaluate_trial(
            len(trials) + 1,
            gvec,
            y_ref,
            theta,
            theta,
            plant,
            task,
            robot.lower,
            robot.upper,
            metric,
        )
        trials.append(rec)
        stop = stop_reason([t.e_norm for t in trials], tol, patience)
        if stop is not None:
            return ILCResult(trials, stop[0], stop[1], metric, tol, gvec)
        new = np.empty_like(theta)
        for j in range(len(theta)):
            new[j] = arimoto_step(
                robot, task, theta[j], y_ref[j], rec.y[j], gamma, variant == "clamped"
            ).theta
        theta = new
    return ILCResult(trials, TRIAL_CAP, f"trial cap of {max_trials} reached", metric, tol, gvec)
