"""The learning law of a timed run: norm-optimal iterative learning control on a lifted model of
the robot's servo, identified from the trials themselves (the default of a timed run).

Why not Eq. 14: a robot that lags its commands answers a correction of the desired pose at
sample ``j`` at later samples; Eq. 14 applied at the same sample corrects late, amplifies what
the servo cannot follow and stalls (measured: a 10 cm Panda circle in 0.8 s behind a 5 Hz
servo, 20.7 mm in trial 1, 3.5 mm after six trials).

After trial ``i``, with the commands ``theta^i`` (N, nq), their nominal tool poses ``u^i`` and the
error ``e^i = y_ref (-) y^i`` (N, m)::

    servo    = identify_servo(trials)                   (:mod:`~ilc_pin.laws.servo_fit`)
    G        = lifted model of the nominal URDF under that servo, around theta^i
               (:mod:`~ilc_pin.laws.lifted`: delta y = G delta y_des, N m x N m)
    L        = (G^T P G + lambda I)^-1 G^T P            P: the measured samples
    du       = gamma Q(L e^i)                           Q: a zero-phase low-pass (optional)
    y_des^(i+1) = u^i (+) du

the minimiser of ``||e^i - G du||_P^2 + lambda ||du||^2`` (Amann, Owens and Rogers' norm-optimal
ILC, one step), with ``lambda = LAMBDA * sigma_max(G)^2``. Starting from the nominal poses of the
commands actually sent (``u^i``, not ``y_des^i``) keeps a command that a limit held back from
winding up. If the model were exact, the next error would be ``(I - G L) e^i``: the law records
its largest sample norm (``predicted``) and the lifted contraction ``||Q (I - G L)||_2``
(``contraction``; below 1, the error falls monotonically in the lifted 2-norm when the model is
right: the convergence condition of norm-optimal ILC), which the table prints beside the
measured ratio.

The kinematic errors are learnt at the same time: the error is what the robot measured, whatever
caused it; the model needs only to say how a change of the desired poses moves the tool, to
first order. The limits stay the IK's (Learner.plan): the law asks, the IK keeps every position,
velocity and acceleration limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..dynamics import ServoPlant
from ..ik import IKSolver
from ..norms import error_parts
from .kinematic import Plan
from .lifted import ik_sensitivity, joint_response, lifted_model
from .servo_fit import estimate_delay, identify_servo

__all__ = [
    "DynamicLaw",
    "LAMBDA",
    "MAX_STEP",
    "OVERCONFIDENT",
    "Parts",
    "TRUST",
    "TRUST_FIRST",
    "step_factor",
]

LAMBDA = 1e-4
"""The regularisation ``lambda / sigma_max(G)^2`` of the inverse: directions the model moves the
tool less than 1 % of its largest gain in are corrected less than fully (where a model's relative
error is largest)."""


@dataclass(frozen=True)
class Parts:
    """The law's parts, each of which can be switched off to see what it buys (``ilc-pin bench
    --fast``): ``delay`` (the servo's command delay, else 0), ``dynamics`` (the servo's
    bandwidth and damping, else a servo that reaches its commands: ``G = J K``, Eq. 14 with the
    kinematic coupling), ``lifted`` (the time-varying lifted model, else a scalar filter per
    coordinate: the servo's response averaged over the joints), ``qfilter`` (a zero-phase
    low-pass on the update at twice the servo's bandwidth)."""

    delay: bool = True
    dynamics: bool = True
    lifted: bool = True
    qfilter: bool = False


class DynamicLaw:
    """Norm-optimal ILC on a lifted model identified from the trials (see the module docstring).

    Args:
        t: the sample times of the trials (N,) [s].
        parts: which parts of the law are on.
    """

    name = "dynamic"

    def __init__(self, t: np.ndarray, parts: Parts = Parts()):
        self.t = np.asarray(t, dtype=float)
        self.parts = parts
        # ``planner(solver, y_des) -> (theta, statuses, residuals)``: the learner's IK, set by the
        # learner before each :meth:`next` (None: no line search, the linear prediction)
        self.planner = None

    def next(self, nominal: IKSolver, last_plan: Plan, trials: Sequence, gamma: np.ndarray) -> Plan:
        task, robot, last = nominal.task, nominal.robot, trials[-1]
        fit = identify_servo(robot, task, self.t, [(r.theta, r.y) for r in trials])
        servo = fit.settings
        if not self.parts.delay:
            servo = type(servo)(servo.bandwidth_hz, servo.damping, 0.0)
        trusted = fit.explained >= (TRUST_FIRST if len(trials) == 1 else TRUST)
        label, lag = "dynamic", 0.0
        if trusted:
            g = self.model(nominal, last.theta, servo)
        else:  # the servo model does not explain the trials: a pure lag of the commands (a phase lead)
            commanded = np.array([task.measure(robot, q) for q in last.theta])
            lag = estimate_delay(commanded, last.y, self.t) if self.parts.delay else 0.0
            g = self.lead_model(nominal, last.theta, lag)
            label = f"dynamic (lead {lag:.3g} s: the servo model explains {max(fit.explained, 0.0):.0%})"
        measured = ~np.isnan(last.e).any(axis=1)
        e = np.where(measured[:, None], last.e, 0.0).ravel()
        weight = np.repeat(measured.astype(float), task.dim)
        gw = g * weight[:, None]
        lam = LAMBDA * float(np.linalg.norm(g, 2)) ** 2
        gain = np.linalg.solve(g.T @ gw + lam * np.eye(len(e)), gw.T)  # L
        du = _hold_the_tail(gain @ e, g, task.dim)
        if self.parts.qfilter:
            du = _zero_phase_lowpass(du.reshape(-1, task.dim), self.t, 2.0 * servo.bandwidth_hz).ravel()
        step = step_factor(trials)
        du = du * np.tile(np.asarray(gamma, dtype=float), len(self.t)) * step
        largest, worst = float(np.abs(du).max(initial=0.0)), float(np.abs(e).max(initial=0.0))
        if largest > MAX_STEP * worst > 0:  # a model asking for far more than the error: not at this scale
            du *= MAX_STEP * worst / largest
            step *= MAX_STEP * worst / largest
        predicted_e = ((e - g @ du) * weight).reshape(-1, task.dim)  # the next error, if G were exact
        predicted = largest_position_error(predicted_e)
        contraction = float(np.linalg.norm(np.eye(len(e)) - gain @ gw, 2))  # ||I - L G||_2
        u = np.array([task.measure(robot, q) for q in last.theta])
        steps = du.reshape(-1, task.dim)
        y_des = np.array([task.correct(uj, sj) for uj, sj in zip(u, steps, strict=True)])
        solved = None
        if self.planner is not None:
            simulate = self._simulator(nominal, servo if trusted else None, lag)
            y_des, solved, predicted, scale = self._line_search(nominal, last, u, steps, simulate)
            step *= scale
        return Plan(y_des, nominal, label, None, predicted, contraction, servo.to_text(), step, solved)

    def _simulator(self, nominal: IKSolver, servo, lag: float):
        """The model's measured tool for commands ``theta``: the nominal URDF under the servo, or
        (``servo`` None) its tool ``lag`` [s] late."""
        task, robot = nominal.task, nominal.robot
        if servo is not None:
            plant = ServoPlant(robot, robot, task, self.t, servo)
            return plant.execute
        source = self._lagged(lag)
        return lambda theta: np.array([task.measure(robot, theta[j]) for j in source])

    def _lagged(self, lag: float) -> np.ndarray:
        """For each sample, the one nearest ``lag`` [s] before it (the first before the trial)."""
        n = len(self.t)
        return np.clip(np.rint(np.interp(self.t - lag, self.t, np.arange(n))).astype(int), 0, n - 1)

    def _line_search(self, nominal: IKSolver, last, u: np.ndarray, steps: np.ndarray, simulate):
        """The update ``u (+) s du`` for the first ``s`` of :data:`LINE_SEARCH` whose joints
        (planned by the learner's IK, limits and all) the model predicts to lower the largest
        error, else the best one tried: ``(y_des, (theta, statuses, residuals), predicted max
        error, s)``. The prediction is the model's change of the tool from the last trial's
        commands to the new ones, added to the last trial's error: ``e_s = e (-) (ŷ_s (-) ŷ)``, so
        the model's own static error cancels; it sees what the linear model cannot (the IK's
        branches and limits, the servo's nonlinearity)."""
        task = nominal.task
        measured = ~np.isnan(last.e).any(axis=1)
        current = largest_position_error(last.e[measured])
        base = simulate(last.theta)
        best = None
        for scale in LINE_SEARCH:
            y_des = np.array([task.correct(uj, scale * sj) for uj, sj in zip(u, steps, strict=True)])
            solved = self.planner(nominal, y_des)
            change = task.errors(simulate(solved[0]), base)
            predicted = largest_position_error((last.e - change)[measured])
            if best is None or predicted < best[2]:
                best = (y_des, solved, predicted, scale)
            if predicted < current:
                break
        return best

    def _ik_sensitivities(self, nominal: IKSolver, theta: np.ndarray) -> np.ndarray:
        """``K_j`` (N, nq, m) at the commands ``theta``: :func:`~ilc_pin.laws.lifted.ik_sensitivity`."""
        task, robot = nominal.task, nominal.robot
        jacobians = [task.residual(robot, q, task.measure(robot, q))[1] for q in theta]
        return np.array(
            [
                ik_sensitivity(j, q, robot.lower, robot.upper, nominal.weights)
                for j, q in zip(jacobians, theta, strict=True)
            ]
        )

    def lead_model(self, nominal: IKSolver, theta: np.ndarray, lag: float) -> np.ndarray:
        """``G`` of a robot that reaches its commands ``lag`` [s] late: ``Psi[i, j] = I`` for the
        sample ``j`` nearest ``t_i - lag`` (the first command before the trial), 0 elsewhere."""
        task, robot = nominal.task, nominal.robot
        n, nq = len(theta), robot.nq
        psi = np.zeros((n, nq, n, nq))
        for i, j in enumerate(self._lagged(lag)):
            psi[i, :, j, :] = np.eye(nq)
        jac = np.array([task.residual(robot, q, task.measure(robot, q))[1] for q in theta])
        return lifted_model(psi, jac, self._ik_sensitivities(nominal, theta))

    def model(self, nominal: IKSolver, theta: np.ndarray, servo) -> np.ndarray:
        """``G`` (N m, N m) around the commands ``theta`` for the servo ``servo`` on the nominal
        model (:func:`~ilc_pin.laws.lifted.lifted_model`), as reduced by :attr:`parts`."""
        task, robot = nominal.task, nominal.robot
        n, nq = len(theta), robot.nq
        k_ik = self._ik_sensitivities(nominal, theta)
        if not self.parts.dynamics:
            psi = np.zeros((n, nq, n, nq))
            psi[np.arange(n), :, np.arange(n), :] = np.eye(nq)
            q_model = theta
        else:
            plant = ServoPlant(robot, robot, task, self.t, servo)
            traj = plant.simulate(theta)
            psi = joint_response(robot.model, traj, self.t, servo.delay)
            q_model = traj.q[traj.sample_index]
            if not self.parts.lifted:
                psi = _averaged(psi)
        jac = np.array([task.residual(robot, q, task.measure(robot, q))[1] for q in q_model])
        return lifted_model(psi, jac, k_ik)


TRUST_FIRST = 0.8
"""After trial 1 the identified servo is used when it explains this share of the trial's dynamic
error (its mean per coordinate removed): a large static error of the kinematics (the paper's
worn arm: 0.21 m) leaves it unexplained, and a phase lead does the first correction."""

TRUST = 0.5
"""From trial 2 on (the fit of the trial-to-trial changes), the share it must explain."""

LINE_SEARCH = (1.0, 0.5, 0.25, 0.125)
"""The shares of the norm-optimal step the law tries, in turn, on the model (see
:meth:`DynamicLaw._line_search`)."""

MAX_STEP = 3.0
"""No update moves a desired pose by more than this many times the largest error of the trial
(the whole update scaled down): a model asking for more is wrong at that scale."""

OVERCONFIDENT = 2.0
"""A trial whose max error is above this many times what the law predicted for it (and above a
tenth of the error before it) was planned on a model that no longer describes the robot at that
scale: the next step is halved."""


def step_factor(trials: Sequence) -> float:
    """The share of the norm-optimal step the next trial takes: ``0.5^k``, ``k`` the number of
    trials in a row, ending with the last, that came out above :data:`OVERCONFIDENT` times their
    forecast (near the floor of what the commands can correct, an unmodelled effect dominates and
    full steps make the error wander)."""
    k = 0
    for before, record in zip(reversed(trials[:-1]), reversed(trials), strict=False):
        forecast = record.forecast or {}
        predicted = forecast.get("predicted")
        if predicted is None:
            break
        measured, previous = record.norms["max"], before.norms["max"]
        if measured > OVERCONFIDENT * predicted and measured > 0.1 * previous:
            k += 1
        else:
            break
    return 0.5**k


TAIL = 0.1
"""An input whose effect on the measured samples (its column of ``G``) is below this share of the
median input's is beyond what a trial observes (the last commands of a lagging robot)."""


def _hold_the_tail(du: np.ndarray, g: np.ndarray, m: int) -> np.ndarray:
    """``du`` (N m,) with the samples after the last observable one (:data:`TAIL`) given its
    correction: their own is what the model's regularisation makes of nothing (the measured
    samples do not see them), and it would move the robot where no measurement looks."""
    reach = np.linalg.norm(g, axis=0).reshape(-1, m).max(axis=1)  # (N,) per sample
    seen = np.flatnonzero(reach >= TAIL * float(np.median(reach)))
    if seen.size == 0 or seen[-1] == len(reach) - 1:
        return du
    out = du.reshape(-1, m).copy()
    out[seen[-1] + 1 :] = out[seen[-1]]
    return out.ravel()


def largest_position_error(e: np.ndarray) -> float:
    """The largest position error [m] of the errors ``e`` (N, m) (:func:`~ilc_pin.norms.error_parts`:
    the pose task's exact distance; the orientation is the IK's second concern here)."""
    if len(e) == 0:
        return 0.0
    return float(np.nanmax(error_parts(e).position, initial=0.0))


def _averaged(psi: np.ndarray) -> np.ndarray:
    """``Psi`` replaced by one scalar filter for every joint: the mean of its diagonal blocks'
    diagonals, by lag (a time-invariant, decoupled servo)."""
    nq = psi.shape[1]
    diag = np.einsum("ikjk->ij", psi) / nq  # (N, N)
    out = np.zeros_like(psi)
    for k in range(nq):
        out[:, k, :, k] = diag
    return out


def _zero_phase_lowpass(x: np.ndarray, t: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """``x`` (N, d) filtered forwards and backwards by a 2nd-order Butterworth low-pass at
    ``cutoff_hz`` (no phase shift); unchanged when the cutoff is above 0.8 of the Nyquist rate
    or the trial is too short to filter."""
    from scipy.signal import butter, filtfilt

    rate = 1.0 / float(np.median(np.diff(t)))
    if cutoff_hz >= 0.4 * rate or len(x) < 16:
        return x
    b, a = butter(2, cutoff_hz / (0.5 * rate))
    return filtfilt(b, a, x, axis=0, padlen=min(3 * max(len(a), len(b)), len(x) - 1))
