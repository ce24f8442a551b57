"""The robot's servo, identified from its trials: the bandwidth, damping and delay of a joint servo
(:class:`~ilc_pin.dynamics.ServoSettings`) that, driving the *nominal* URDF's dynamics
(:class:`~ilc_pin.dynamics.ServoPlant` on the nominal model), best explains what the robot
measured.

What is fitted: the *trial-to-trial changes* once there are two trials or more::

    minimise over (HZ, ZETA, DELAY)   sum_k sum_j || (y_k ⊖ y_(k-1))_j - (ŷ_k ⊖ ŷ_(k-1))_j ||^2

(``y_k`` measured, ``ŷ_k`` the model's tool for the commands of trial ``k``; the :data:`PAIRS`
pairs whose commands changed most), which cancel the static error of the kinematics (link lengths, offsets,
the sag of heavier links) but for its change with the commands, which a linear map of the
commanded tool's change (m x m, by variable projection) takes up, so that the servo is not asked
to explain the kinematics; after the first trial alone, the trial's own error, less the same
linear map of the commanded tool and an offset. Samples not measured
are left out. Search: the delay from the cross-correlation of the measured and commanded tool
velocities (:func:`estimate_delay`), a coarse grid of bandwidths, then SciPy's bounded least
squares on ``(log HZ, ZETA, DELAY)``. A robot that reaches its commands (no lag) comes out as a
fast servo with no delay: a model that predicts no dynamics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..dynamics import ServoPlant, ServoSettings
from ..robot import Robot
from ..task import Task

__all__ = [
    "BANDWIDTHS",
    "PAIRS",
    "ServoFit",
    "ServoJoints",
    "estimate_delay",
    "identify_servo",
    "servo_joints",
]

PAIRS = 3
"""The trial-to-trial changes the fit uses: the three largest."""

BANDWIDTHS = (0.5, 1.0, 2.0, 3.5, 6.0, 10.0, 17.0, 30.0)
"""The coarse grid of servo bandwidths [Hz] the fit starts from."""

_BOUNDS = ((math.log(0.2), 0.05, 0.0), (math.log(60.0), 4.0, 0.5))  # (log HZ, ZETA, DELAY [s])

STATIC = 1.05
"""The robot reaches its commands when what the kinematics leave unexplained is within this
factor of the best servo's misfit (the servo explains nothing of it)."""


@dataclass(frozen=True)
class ServoFit:
    """An identified servo: its ``settings``, the residual ``rms`` [task units] of the fit and
    the share of the fitted signal it explains, ``explained = 1 - rms / rms(signal)``, the signal
    being what the kinematic part alone leaves unexplained (1: all, 0: no better than a robot
    without dynamics), and ``static``: no servo does better than a robot that reaches its
    commands (:data:`STATIC`)."""

    settings: ServoSettings
    rms: float
    explained: float
    static: bool = False


def estimate_delay(commanded: np.ndarray, measured: np.ndarray, t: np.ndarray, max_lag: float = 0.5) -> float:
    """The lag [s] of ``measured`` (N, d) behind ``commanded`` (N, d): the shift (0 to
    ``max_lag``) that maximises the correlation of their velocities (finite differences, summed
    over the coordinates; rows with NaN left out), refined between samples by a parabola through
    the peak and its neighbours. On a uniform grid it recovers a pure delay to a fraction of a
    sample; for a servo it is the delay plus the servo's own lag. The correlation of each shift
    is normalised by the norms of its overlap (raw sums favour the shortest shifts)."""
    dt = float(np.median(np.diff(t)))
    vc = np.diff(commanded, axis=0) / np.diff(t)[:, None]
    vm = np.diff(measured, axis=0) / np.diff(t)[:, None]
    ok = np.isfinite(vc).all(axis=1) & np.isfinite(vm).all(axis=1)
    vc, vm = np.where(ok[:, None], vc, 0.0), np.where(ok[:, None], vm, 0.0)
    lags = range(0, max(1, min(int(max_lag / dt), len(vc) // 2)) + 1)

    def score_at(k: int) -> float:  # the normalised correlation over the overlap of the shift
        a, b = vc[: len(vc) - k], vm[k:]
        norm = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
        return float(np.sum(a * b)) / norm if norm > 0 else 0.0

    score = np.array([score_at(k) for k in lags])
    best = int(np.argmax(score))
    shift = float(best)
    if 0 < best < len(score) - 1:
        a, b, c = score[best - 1], score[best], score[best + 1]
        denom = a - 2 * b + c
        if denom < 0:
            shift += 0.5 * (a - c) / denom
    return max(0.0, shift * dt)


def _signal(task: Task, trials: Sequence[tuple[np.ndarray, np.ndarray]]):
    """What is fitted, per the module docstring: ``("first", None)`` after one trial, else
    ``("changes", pairs)``: the :data:`PAIRS` consecutive pairs ``(k - 1, k)`` whose commands
    changed most (largest ``max |theta_k - theta_(k-1)|``: near convergence the changes shrink to
    what the noise and the unmodelled dynamics make of them, and tell nothing of the servo)."""
    if len(trials) == 1:
        return "first", None
    sizes = [float(np.max(np.abs(trials[k][0] - trials[k - 1][0]))) for k in range(1, len(trials))]
    order = sorted(range(1, len(trials)), key=lambda k: (-sizes[k - 1], k))
    return "changes", sorted(order[:PAIRS])


def identify_servo(
    nominal: Robot, task: Task, t: np.ndarray, trials: Sequence[tuple[np.ndarray, np.ndarray]]
) -> ServoFit:
    """The servo that best explains ``trials`` (``(commanded theta (N, nq), measured y (N,
    size))`` in order; NaN rows: not measured) on the nominal model (see the module docstring)."""
    from scipy.optimize import least_squares  # SciPy on use: only timed runs with lag need it

    kind, pairs = _signal(task, trials)
    used = [len(trials) - 1] if kind == "first" else sorted({k for p in pairs for k in (p - 1, p)})
    measured = {k: np.asarray(trials[k][1], dtype=float) for k in used}
    rows = np.ones(len(t), dtype=bool)
    for k in used:
        rows &= np.isfinite(measured[k]).all(axis=1)

    nominal_tool = {k: np.array([task.measure(nominal, q) for q in trials[k][0]]) for k in used}
    regressor = _KinematicRegressor(nominal, task)
    if kind == "first":
        (k,) = used
        commanded = nominal_tool[k]
        basis = regressor(trials[k][0][rows])  # (rows, m, P)
        basis = np.concatenate(
            [basis.reshape(-1, basis.shape[2]), np.tile(np.eye(task.dim), (int(rows.sum()), 1))], axis=1
        )
        signal = task.errors(commanded[rows], measured[k][rows])
    else:
        commanded = nominal_tool[used[-1]]
        basis = np.concatenate(
            [
                (regressor(trials[p][0][rows]) - regressor(trials[p - 1][0][rows])).reshape(
                    -1, len(regressor.params)
                )
                for p in pairs
            ]
        )
        signal = np.concatenate([task.errors(measured[p][rows], measured[p - 1][rows]) for p in pairs])
    # what the kinematics explain, to first order: the chain's parameter errors (calibration's
    # regressor at the commands, after one trial with an offset), fitted with the servo (variable
    # projection)
    pseudo = np.linalg.pinv(basis, rcond=1e-8)

    def project(x: np.ndarray) -> np.ndarray:  # x (flattened rows) less its least-squares fit on the basis
        flat = x.reshape(-1)
        return (flat - basis @ (pseudo @ flat)).reshape(x.shape)

    signal = project(signal).ravel()  # what a robot without dynamics cannot explain

    def target_of(y_by_trial) -> np.ndarray:
        if kind == "first":
            (k,) = used
            misfit = task.errors(y_by_trial[k][rows], measured[k][rows])  # model (-) measured
        else:
            misfit = np.concatenate(
                [
                    task.errors(y_by_trial[p][rows], y_by_trial[p - 1][rows])
                    - task.errors(measured[p][rows], measured[p - 1][rows])
                    for p in pairs
                ]
            )
        return project(misfit)

    def residual(x) -> np.ndarray:
        servo = ServoSettings(math.exp(x[0]), float(x[1]), float(x[2]))
        plant = ServoPlant(nominal, nominal, task, t, servo)
        predicted = {k: plant.execute(trials[k][0]) for k in used}
        return target_of(predicted).ravel()

    lag = estimate_delay(commanded, measured[used[-1]], t)
    starts = [(math.log(bw), 0.7, d) for bw in BANDWIDTHS for d in sorted({0.0, min(lag, _BOUNDS[1][2])})]
    costs = [float(np.sum(residual(np.array(x)) ** 2)) for x in starts]
    x0 = np.array(starts[int(np.argmin(costs))])
    fit = least_squares(residual, x0, bounds=_BOUNDS, x_scale=(0.3, 0.2, 0.01), max_nfev=40, diff_step=1e-3)
    rms = float(np.sqrt(np.mean(fit.fun**2))) if fit.fun.size else 0.0
    scale = float(np.sqrt(np.mean(signal**2))) if signal.size else 0.0
    explained = 1.0 - rms / scale if scale > 0 else 1.0
    settings = ServoSettings(math.exp(fit.x[0]), float(fit.x[1]), float(fit.x[2]))
    # a robot that reaches its commands: no servo explains more than the kinematics alone
    static = scale <= STATIC * max(rms, 1e-300) or scale <= 1e-12
    return ServoFit(settings, rms, explained, static)


class _KinematicRegressor:
    """``d y / d p`` (N, m, P) at configurations ``theta``: how the measured tool changes with
    the chain's kinematic parameters (joint origins, zero offsets: :mod:`ilc_pin.calibration`)."""

    def __init__(self, robot: Robot, task: Task):
        from ..calibration import _Model  # the calibration's regressor, kept in one place

        self.model = _Model(robot)
        self.params = self.model.params
        self.task = task
        self.model.set(np.zeros(len(self.params)))

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        targets = np.array([self.task.measure(self.model.robot, q) for q in theta])
        _, jac = self.model.residuals(self.task, theta, targets, True)
        return jac


@dataclass(frozen=True)
class ServoJoints:
    """Where an identified servo put the joints of each trial: ``joints`` (one (N, nq) array per
    trial) [rad or m], the ``fit``, and ``lag``: the largest distance [task units] between the
    nominal tool at the commands and at those joints (how far the servo model says the tool was
    from where it was commanded)."""

    joints: list[np.ndarray]
    fit: ServoFit
    lag: float


def servo_joints(
    nominal: Robot, task: Task, t: np.ndarray, trials: Sequence[tuple[np.ndarray, np.ndarray]]
) -> ServoJoints:
    """The servo identified from ``trials`` (:func:`identify_servo`) run on each trial's commands
    on the nominal model: the joints at the sample times, from which the kinematics can be
    calibrated without selling the servo's lag as link lengths."""
    fit = identify_servo(nominal, task, t, trials)
    if fit.static:
        return ServoJoints([np.array(theta, dtype=float) for theta, _ in trials], fit, 0.0)
    plant = ServoPlant(nominal, nominal, task, t, fit.settings)
    joints, lag = [], 0.0
    for theta, _ in trials:
        plant.execute(theta)
        q = plant.last_q.copy()
        joints.append(q)
        commanded = np.array([task.measure(nominal, x) for x in theta])
        reached = np.array([task.measure(nominal, x) for x in q])
        lag = max(lag, float(np.linalg.norm(task.errors(commanded, reached), axis=1).max()))
    return ServoJoints(joints, fit, lag)
