r"""A simulated robot with dynamics: the actual URDF's rigid-body motion under a joint servo.

:class:`ServoPlant` is a :class:`~ilc_pin.plant.Plant` for timed trials: it executes the joint
commands ``theta`` (N, nq) given at the sample times ``t`` (N,) [s] on the *actual* (worn) robot's
rigid-body dynamics, driven by an industrial-style joint servo tuned on the *nominal* model, and
measures the actual tool's task coordinates at the sample times.

The model, in SI units (joint values [rad] or [m], torques [N m] or [N]):

**1. Command.** The command delayed by ``DELAY`` [s] and interpolated *linearly* between samples::

    r(s) = theta_j + (u - t_j) / (t_(j+1) - t_j) (theta_(j+1) - theta_j),   u = s - DELAY in [t_j, t_(j+1))
    dr(s) = (theta_(j+1) - theta_j) / (t_(j+1) - t_j)                       (the velocity feed-forward)

with ``r = theta_0``, ``dr = 0`` for ``u < 0`` (before the first sample the first command) and
``r = theta_(N-1)``, ``dr = 0`` for ``u >= t_(N-1)`` (the last command held). Linear, not cubic:
the interpolated command is a convex combination of two commands, so it never leaves the joint
box they are in, and its velocity is the difference quotient that the velocity limits bound.

**2. Servo.** A PD law with a gain *matrix* tuned on the nominal model's joint-space inertia at
the tuning configuration ``q_t`` (each trial's first command ``theta_0`` by default), with
velocity feed-forward and the nominal model's gravity at the measured ``q``::

    wn = 2 pi HZ  [rad/s],   Kp = M_nom(q_t) wn^2,   Kd = M_nom(q_t) 2 ZETA wn
    tau = clip(Kp (r - q) + Kd (dr - dq) + g_nom(q), -tau_max, tau_max)

``g_nom`` is Pinocchio's ``computeGeneralizedGravity`` of the nominal model, ``tau_max`` the
actual URDF's ``<limit effort>`` (a zero or missing effort limit is unlimited: ilc_pin's loader
writes ``effort="0"`` for a continuous joint without ``<limit>``). Where ``M_act(q) =
M_nom(q_t)``, the gravity model is right and the Coriolis terms are small, the joint error
``e = r - q`` obeys ``e'' + 2 ZETA wn e' + wn^2 e = r''``: HZ is the closed loop's natural
frequency [Hz], ZETA its damping ratio, and the feed-forward leaves only the command's
acceleration to be tracked (a gravity mismatch ``d`` gives the static error ``Kp^-1 d``).

**3. Robot.** The actual model's forward dynamics, Pinocchio's ABA,
``ddq = M_act(q)^-1 (tau - C_act(q, dq) dq - g_act(q))``, from rest at the first command
(``q(0) = theta_0``, ``dq(0) = 0``). No joint friction and no joint stops: the commands stay in
the joint bounds, the simulated motion may overshoot them by the servo's overshoot.

**4. Integration.** Semi-implicit (symplectic) Euler, ``dq += h ddq`` then ``q += h dq``, with
every sample time on the grid: the interval ``(t_(j-1), t_j]`` is cut into
``ceil((t_j - t_(j-1)) / h_max)`` equal steps. Why it is stable: ``Kd`` and ``Kp`` are both
multiples of ``M_nom``, so the linearised closed loop splits into modes of frequency ``w =
wn sqrt(mu_i)`` and damping ratio ``z = ZETA sqrt(mu_i)``, ``mu_i`` the eigenvalues of
``M_act(q_t)^-1 M_nom(q_t)`` (an actual robot lighter than the nominal one runs faster
modes), and semi-implicit Euler on ``e'' + 2 z w e' + w^2 e = 0`` has the characteristic
polynomial ``x^2 - (2 - 2 z w h - w^2 h^2) x + (1 - 2 z w h)``, whose roots are inside the unit
circle iff ``w h < 2 (sqrt(z^2 + 1) - z)`` (Jury's test): 2 for an undamped mode, 1.04 at
z = 0.7, about ``1 / z`` when z is large. The bound falls as ``mu_i`` grows, so the fastest
mode (``mu = max(1, max_i mu_i)``) sets the step, a tenth of its bound::

    h_max = min(1 ms, 0.1 * 2 (sqrt(z^2 + 1) - z) / w),   w = wn sqrt(mu),  z = ZETA sqrt(mu)

(integration at >= 1 kHz; for ``mu = 1``, ZETA = 0.7: ``0.104 / wn``): stable for any
bandwidth, with a tenfold margin for the modes to change along the motion. Explicit Euler
needs ``w h < 2 z`` and blows up on lightly damped modes (a diagonal-gain PD on the Panda,
whose small wrist inertias couple through ``M``, did at 1 kHz). The integration error is first
order in ``h``.

The loop itself runs in step units (joint velocities in [rad/step] ``w = h dq``, torques ``h^2
tau``, the models' gravity ``h^2 g``): the same semi-implicit Euler with two additions per step and
two Pinocchio calls (the nominal gravity and the actual ABA); everything that does not depend on
the state (the delayed, interpolated command and its feed-forward at every step, the gains) is
computed before it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import ConfigurationError, InvalidReference, UnsupportedRobot
from .robot import Robot
from .task import Task

__all__ = [
    "DEFAULT_DAMPING",
    "DIVERGED_SPEED",
    "MIN_RATE_HZ",
    "ServoPlant",
    "ServoSettings",
    "ServoTrajectory",
    "integration_step",
    "parse_servo",
]

DEFAULT_DAMPING = 0.7
"""The damping ratio ZETA when ``--servo HZ`` gives none: the usual compromise of servo tuning
(4.6 % overshoot of a torque step, the fastest settling into 5 %)."""

MIN_RATE_HZ = 1000.0
"""The slowest integration rate [Hz] (``h_max <= 1 / MIN_RATE_HZ``)."""

try:  # the ufunc behind np.clip, without np.clip's Python wrapper (0.3 us against 1.7 us a call)
    from numpy._core.umath import clip as _clip
except ImportError:  # pragma: no cover - numpy < 2
    from numpy.core.umath import clip as _clip

DIVERGED_SPEED = 1e6
"""A joint speed [rad/s or m/s] above which a simulation has diverged (no arm gets near it)."""

_STEP_MARGIN = 0.1  # the step's fraction of Jury's bound on the fastest mode

_SERVO_FORM = "HZ[,ZETA[,DELAY]] (bandwidth [Hz] > 0, damping ratio >= 0, delay [s] >= 0), e.g. 10,0.7,0.004"


def _problem(bandwidth_hz: float, damping: float, delay: float) -> str | None:
    """What is wrong with these servo settings, or ``None``."""
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        return f"the bandwidth HZ must be a finite number > 0 [Hz], got {bandwidth_hz}"
    if not (math.isfinite(damping) and damping >= 0):
        return f"the damping ratio ZETA must be a finite number >= 0, got {damping}"
    if not (math.isfinite(delay) and delay >= 0):
        return f"the delay DELAY must be a finite number >= 0 [s], got {delay}"
    return None


@dataclass(frozen=True)
class ServoSettings:
    """The joint servo of :class:`ServoPlant` (``--servo HZ[,ZETA[,DELAY]]``).

    Attributes:
        bandwidth_hz: the closed loop's natural frequency HZ [Hz], > 0 (``wn = 2 pi HZ``).
        damping: its damping ratio ZETA, >= 0 (default :data:`DEFAULT_DAMPING`).
        delay: the command's delay DELAY [s], >= 0.

    Raises:
        ConfigurationError: a value out of range (one line naming it).
    """

    bandwidth_hz: float
    damping: float = DEFAULT_DAMPING
    delay: float = 0.0

    def __post_init__(self) -> None:
        problem = _problem(float(self.bandwidth_hz), float(self.damping), float(self.delay))
        if problem:
            raise ConfigurationError(f"invalid servo settings: {problem}")

    @property
    def wn(self) -> float:
        """The natural frequency ``wn = 2 pi HZ`` [rad/s]."""
        return 2 * math.pi * float(self.bandwidth_hz)

    def to_text(self) -> str:
        """``"HZ,ZETA,DELAY"``, what :func:`parse_servo` reads back (for run.json and configs)."""
        return f"{float(self.bandwidth_hz)!r},{float(self.damping)!r},{float(self.delay)!r}"

    def __str__(self) -> str:
        return self.to_text()


def parse_servo(text: str) -> ServoSettings:
    """``"HZ[,ZETA[,DELAY]]"`` -> :class:`ServoSettings` (bandwidth [Hz], damping ratio, delay [s]).

    Raises:
        ConfigurationError: text that is not one to three numbers, a bandwidth that is not a finite
            number > 0, a damping or delay that is negative or not finite (one line naming it).
    """
    fields = str(text).split(",")
    if len(fields) > 3:
        raise ConfigurationError(f"--servo {text!r}: {len(fields)} fields, expected {_SERVO_FORM}")
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise ConfigurationError(f"--servo {text!r}: not numbers, expected {_SERVO_FORM}") from None
    hz, zeta, delay = values + [DEFAULT_DAMPING, 0.0][len(values) - 1 :]
    problem = _problem(hz, zeta, delay)
    if problem:
        raise ConfigurationError(f"--servo {text!r}: {problem}")
    return ServoSettings(hz, zeta, delay)


def integration_step(servo: ServoSettings, mu: float = 1.0) -> float:
    """The largest integration step [s]: a tenth of Jury's bound for semi-implicit Euler on the
    fastest closed-loop mode, ``min(1 / MIN_RATE_HZ, 0.1 * 2 (sqrt(z^2 + 1) - z) / w)`` with ``w =
    wn sqrt(m)``, ``z = ZETA sqrt(m)``, ``m = max(1, mu)``, ``mu`` the largest eigenvalue of
    ``M_act^-1 M_nom`` at the tuning configuration (the module's docstring says why)."""
    m = max(1.0, float(mu))
    w, z = servo.wn * math.sqrt(m), float(servo.damping) * math.sqrt(m)
    return min(1.0 / MIN_RATE_HZ, _STEP_MARGIN * 2 * (math.sqrt(z * z + 1) - z) / w)


@dataclass(frozen=True)
class ServoTrajectory:
    """One simulated trial on the integration grid (:meth:`ServoPlant.simulate`).

    Attributes:
        s: (S+1,) the grid's times [s], from 0 to ``t[-1]``; ``s[sample_index] == t``.
        q: (S+1, nq) the actual robot's joints at the grid times [rad or m].
        dq: (S+1, nv) their velocities [rad/s or m/s].
        tau: (S, nv) the torque applied over each step ``[s_k, s_(k+1))`` [N m or N], clipped.
        r: (S, nq) the delayed, interpolated command at the step starts.
        dr: (S, nv) its velocity (the feed-forward).
        sample_index: (N,) the grid index of each sample time.
        kp: (nv, nv) the proportional gain ``M_nom(q_t) wn^2`` [N m/rad].
        kd: (nv, nv) the derivative gain ``M_nom(q_t) 2 ZETA wn`` [N m s/rad].
    """

    s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    r: np.ndarray
    dr: np.ndarray
    sample_index: np.ndarray
    kp: np.ndarray
    kd: np.ndarray


@dataclass(frozen=True)
class _Grid:
    """The integration grid of one ``h_max`` and what the command needs at every step start."""

    h: np.ndarray  # (N-1,) the step of each sample interval [s]
    counts: np.ndarray  # (N-1,) steps per interval
    h2: np.ndarray  # (S,) the square of each step [s^2]
    s: np.ndarray  # (S+1,) grid times [s]
    segment: np.ndarray  # (S,) command segment j of each step start (r between theta_j, theta_j+1)
    weight: np.ndarray  # (S,) (u - t_j) / (t_j+1 - t_j), in [0, 1]
    slope: np.ndarray  # (S,) 1 / (t_j+1 - t_j) inside the command, 0 before and after it


def _check_times(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) == 0:
        raise InvalidReference(f"sample times t must be a non-empty vector, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InvalidReference("sample times t must be finite numbers [s]")
    if t[0] != 0:
        raise InvalidReference(f"sample times t must start at 0 s, got t[0] = {t[0]}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        j = int(np.argmax(steps <= 0)) + 1
        raise InvalidReference(
            f"sample times t must increase strictly: t[{j}] = {t[j]} after t[{j - 1}] = {t[j - 1]}"
        )
    return t


def _check_chain(nominal: Robot, actual: Robot) -> None:
    if nominal.joint_names != actual.joint_names:
        raise ConfigurationError(
            "the nominal and actual robots must have the same joints in the same order: "
            f"{', '.join(nominal.joint_names)} vs {', '.join(actual.joint_names)}"
        )
    for robot, role in ((nominal, "nominal"), (actual, "actual")):
        model = robot.model
        mimic = [model.names[j] for j in range(1, model.njoints) if "Mimic" in model.joints[j].shortname()]
        if mimic:
            raise UnsupportedRobot(
                f"{role} robot {robot.name!r}: mimic joint(s) {', '.join(mimic)} on the chain; Pinocchio's "
                "forward dynamics (ABA) does not handle them: lock them (--lock JOINT=VALUE) to simulate"
            )
        if model.nq != model.nv:
            raise UnsupportedRobot(f"{role} robot {robot.name!r}: nq = {model.nq} != nv = {model.nv}")


def _inertia(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """The joint-space inertia ``M(q)`` (nv, nv), symmetric (``crba`` fills the upper triangle)."""
    upper = np.triu(pin.crba(model, data, q))
    return upper + np.triu(upper, 1).T


class ServoPlant:
    """The actual robot's rigid-body dynamics under the joint servo (the model: the module's
    docstring): executes the commands ``theta`` (N, nq) given at the sample times ``t`` and returns
    the actual tool's task coordinates at those times, (N, task.size).

    Args:
        nominal: the model the IK uses: the servo's gains (its inertia) and gravity compensation.
        actual: the robot simulated (the worn URDF): its dynamics, effort limits and measured tool.
            Both must have the same joints in the same order (ilc_pin's 1-coordinate joints; a
            mimic joint is refused).
        task: what is measured (``task.measure(actual, q)`` at each sample time).
        t: (N,) the sample times [s]: from 0, strictly increasing, not necessarily uniform.
        servo: the servo's bandwidth, damping and delay; ``None`` switches the servo off
            (``tau = 0``: the free motion of the actual robot from rest at ``theta_0``, for
            validation).
        max_step: the largest integration step [s] (default :func:`integration_step`).
        tune_at: (nq,) the configuration ``q_t`` the gains are tuned at [rad or m] (default: each
            trial's first command).

    Attributes:
        last_q: (N, nq) the actual joints at the sample times in the last :meth:`execute`.
        last_dq: (N, nv) their velocities [rad/s or m/s].
        tau_max: (nv,) the effort limits applied (``inf``: unlimited).

    Raises:
        InvalidReference: bad sample times. ConfigurationError: different joints.
        UnsupportedRobot: a mimic joint on the chain.
    """

    def __init__(
        self,
        nominal: Robot,
        actual: Robot,
        task: Task,
        t: np.ndarray,
        servo: ServoSettings | None,
        *,
        max_step: float | None = None,
        tune_at: np.ndarray | None = None,
    ):
        _check_chain(nominal, actual)
        if max_step is not None and not (math.isfinite(max_step) and max_step > 0):
            raise ConfigurationError(f"max_step must be a finite number > 0 [s], got {max_step}")
        self.nominal, self.actual, self.task, self.servo = nominal, actual, task, servo
        self.t = _check_times(t)
        self.t.setflags(write=False)
        self.max_step = max_step
        self.tune_at = None if tune_at is None else np.array(tune_at, dtype=float).reshape(nominal.nq)
        effort = np.array(actual.model.effortLimit, dtype=float)
        self.tau_max = np.where(effort > 0, effort, np.inf)
        # private copies: the loop sets their gravity to h^2 g (Robot's own models stay untouched)
        self._act, self._nom = pin.Model(actual.model), pin.Model(nominal.model)
        self._act_data, self._nom_data = self._act.createData(), self._nom.createData()
        self._gravity = np.array(actual.model.gravity.vector, dtype=float)
        self._nom_gravity = np.array(nominal.model.gravity.vector, dtype=float)
        self._grid: _Grid | None = None
        self._grid_h = 0.0
        n = len(self.t)
        self.last_q = np.zeros((n, nominal.nq))
        self.last_dq = np.zeros((n, nominal.nq))

    # ------------------------------------------------------------------ set-up
    def gains(self, q_t: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``(Kp, Kd, mu)`` tuned at ``q_t``: ``M_nom(q_t) wn^2``, ``M_nom(q_t) 2 ZETA wn`` (both
        (nv, nv); zero with the servo off) and the largest eigenvalue of ``M_act(q_t)^-1 M_nom(q_t)``."""
        q_t = np.asarray(q_t, dtype=float)
        m_nom = _inertia(self._nom, self._nom_data, q_t)
        m_act = _inertia(self._act, self._act_data, q_t)
        mu = float(np.max(np.linalg.eigvals(np.linalg.solve(m_act, m_nom)).real))
        if self.servo is None:
            return np.zeros_like(m_nom), np.zeros_like(m_nom), mu
        wn, zeta = self.servo.wn, float(self.servo.damping)
        return m_nom * wn**2, m_nom * (2 * zeta * wn), mu

    def step_for(self, mu: float) -> float:
        """The largest integration step [s] used when the tuning point's mass ratio is ``mu``."""
        if self.max_step is not None:
            return float(self.max_step)
        if self.servo is None:
            return 1.0 / MIN_RATE_HZ
        return integration_step(self.servo, mu)

    def _grid_for(self, h_max: float) -> _Grid:
        """The grid of ``h_max`` (the last one is kept: the same ``h_max`` trial after trial)."""
        if self._grid is not None and self._grid_h == h_max:
            return self._grid
        t = self.t
        intervals = np.diff(t)
        counts = np.maximum(1, np.ceil(intervals / h_max - 1e-9)).astype(int)
        h = _snap(intervals / counts)
        s = np.concatenate([[0.0], np.repeat(t[:-1], counts) + (_ranks(counts) + 1) * np.repeat(h, counts)])
        s[np.cumsum(counts)] = t[1:]  # every sample time exactly on the grid
        delay = 0.0 if self.servo is None else float(self.servo.delay)
        u = s[:-1] - delay
        if len(t) > 1:
            # a step that starts on a sample time (to rounding: s - DELAY) takes the segment after it
            nudged = u + 1e-9 * float(np.min(intervals))
            before, after = nudged < 0, nudged >= t[-1]
            segment = np.clip(np.searchsorted(t, nudged, side="right") - 1, 0, len(t) - 2)
            span = t[segment + 1] - t[segment]
            inside = ~before & ~after
            weight = np.where(inside, np.clip((u - t[segment]) / span, 0.0, 1.0), np.where(after, 1.0, 0.0))
            slope = np.where(inside, 1.0 / span, 0.0)
        else:
            segment = weight = slope = np.zeros(0)
        self._grid = _Grid(h, counts, np.repeat(h, counts) ** 2, s, segment.astype(int), weight, slope)
        self._grid_h = h_max
        return self._grid

    def _command(self, theta: np.ndarray, grid: _Grid) -> tuple[np.ndarray, np.ndarray]:
        """The delayed, interpolated command ``r`` and its velocity ``dr`` at every step start."""
        if len(theta) == 1:
            return np.zeros((0, theta.shape[1])), np.zeros((0, theta.shape[1]))
        delta = np.diff(theta, axis=0)[grid.segment]  # (S, nq)
        r = theta[grid.segment] + grid.weight[:, None] * delta
        return r, grid.slope[:, None] * delta

    def _check_theta(self, theta) -> np.ndarray:
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if theta.shape != (len(self.t), self.nominal.nq):
            raise ConfigurationError(
                f"commands of shape {theta.shape}, expected ({len(self.t)}, {self.nominal.nq}): one row per "
                "sample time, one column per joint"
            )
        if not np.all(np.isfinite(theta)):
            raise ConfigurationError("the commands hold values that are not finite numbers")
        return theta

    # ------------------------------------------------------------------ the plant
    def execute(self, theta: np.ndarray) -> np.ndarray:
        """Simulate the trial ``theta`` (N, nq); return the measured (N, task.size) samples (and keep
        the joints in :attr:`last_q`, :attr:`last_dq`)."""
        self._run(self._check_theta(theta), record=False)
        return np.array([self.task.measure(self.actual, q) for q in self.last_q]).reshape(
            len(self.t), self.task.size
        )

    def simulate(self, theta: np.ndarray) -> ServoTrajectory:
        """Simulate the trial ``theta`` (N, nq) and return everything on the integration grid."""
        return self._run(self._check_theta(theta), record=True)

    def _run(self, theta: np.ndarray, record: bool) -> ServoTrajectory | None:
        kp, kd, mu = self.gains(theta[0] if self.tune_at is None else self.tune_at)
        grid = self._grid_for(self.step_for(mu))
        feed = _feed(theta, kp, kd, grid)
        out = _Loop(self, kp, kd, feed, record).run(theta[0], grid)
        self.last_q, self.last_dq = out[0], out[1]
        if not record:
            return None
        q_all, dq_all, tau = out[2], out[3], out[4]
        r, dr = self._command(theta, grid)
        return ServoTrajectory(
            grid.s, q_all, dq_all, tau, r, dr, np.concatenate([[0], np.cumsum(grid.counts)]), kp, kd
        )


def _feed(theta: np.ndarray, kp: np.ndarray, kd: np.ndarray, grid: _Grid) -> np.ndarray:
    """``h^2 (Kp r + Kd dr)`` at every step start, (S, nv): with ``r = theta_i + w (theta_(i+1) -
    theta_i)`` and ``dr = c (theta_(i+1) - theta_i)`` (segment ``i``, weight ``w``, slope ``c``),
    from the products of the N samples with the gains (no product on the S steps)."""
    if len(theta) == 1:
        return np.zeros((0, theta.shape[1]))
    stiff, damp = theta @ kp.T, theta @ kd.T  # (N, nv)
    i = grid.segment
    dstiff, ddamp = np.diff(stiff, axis=0), np.diff(damp, axis=0)
    feed = stiff[i] + grid.weight[:, None] * dstiff[i] + grid.slope[:, None] * ddamp[i]
    feed *= grid.h2[:, None]
    return feed


def _snap(h: np.ndarray) -> np.ndarray:
    """``h`` with each step within a relative 1e-9 of the one before it made equal to it: a uniform
    ``t`` (whose differences differ in their last bits) integrates with one step, so the loop sets
    its step-dependent gains once."""
    out = h.copy()
    for j in range(1, len(out)):
        if abs(out[j] - out[j - 1]) <= 1e-9 * out[j - 1]:
            out[j] = out[j - 1]
    return out


def _ranks(counts: np.ndarray) -> np.ndarray:
    """``[0, 1, ..., c0-1, 0, 1, ..., c1-1, ...]`` for ``counts = [c0, c1, ...]``."""
    total = int(np.sum(counts))
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    return np.arange(total) - starts


class _Loop:
    """The per-step loop of one trial, in step units (see the module's docstring): the state is
    ``x = [q, w]`` with ``w = h dq`` [rad/step], the torque ``h^2 tau``; with the servo off the
    gains, the feed-forward and the nominal model's gravity are zero."""

    def __init__(self, plant: ServoPlant, kp, kd, feed, record: bool):
        self.plant, self.kp, self.kd, self.feed, self.record = plant, kp, kd, feed, record
        self.nom_gravity = plant._nom_gravity if plant.servo is not None else np.zeros(6)

    def _set_step(self, h: float):
        """The models' gravity ``h^2 g`` and the scaled gain (on ``[q, w]``) and limit for ``h``."""
        p = self.plant
        p._act.gravity = pin.Motion(p._gravity * h * h)
        p._nom.gravity = pin.Motion(self.nom_gravity * h * h)
        gain = np.hstack([self.kp * (h * h), self.kd * h])
        return gain, p.tau_max * (h * h)

    def run(self, q0: np.ndarray, grid: _Grid):
        """``(q, dq)`` at the sample times, (N, nv) each, and with ``record`` the grid's ``(q, dq,
        tau)``, (S+1, nv), (S+1, nv), (S, nv) (else ``None``)."""
        p = self.plant
        n, nv = len(p.t), p.nominal.nq
        x = np.concatenate([q0, np.zeros(nv)])
        samples = np.zeros((n, 2 * nv))  # [q, w] at the sample times
        samples[0] = x
        grid_x = np.zeros((int(np.sum(grid.counts)) + 1, 2 * nv)) if self.record else None
        grid_tau = np.zeros((len(grid_x) - 1, nv)) if grid_x is not None else None
        if grid_x is not None:
            grid_x[0] = x
        # runs of sample intervals with one step each: the gains are scaled once per run
        change = np.flatnonzero(np.diff(grid.h)) + 1
        bounds = np.concatenate([[0], change, [n - 1]]).astype(int)
        try:
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                if a == b:
                    continue
                h = float(grid.h[a])
                if a:
                    x[nv:] *= h / float(grid.h[a - 1])  # the same velocity in the new step's units
                gain, limit = self._set_step(h)
                if grid_x is None:
                    _steps(p, x, self.feed, gain.dot, limit, grid.counts, a, b, samples)
                else:
                    _record_steps(
                        p, x, self.feed, gain.dot, limit, grid.counts, a, b, samples, grid_x, grid_tau
                    )
                samples[a + 1 : b + 1, nv:] /= h
                if grid_x is not None:
                    first = int(np.sum(grid.counts[:a]))
                    last = first + int(np.sum(grid.counts[a:b]))
                    grid_x[first + 1 : last + 1, nv:] /= h
                    grid_tau[first:last] /= h * h
        finally:
            p._act.gravity, p._nom.gravity = pin.Motion(p._gravity), pin.Motion(p._nom_gravity)
        bad = ~np.isfinite(samples).all(axis=1) | (np.abs(samples[:, nv:]) > DIVERGED_SPEED).any(axis=1)
        if bad.any():
            j = int(np.argmax(bad))
            raise ConfigurationError(
                f"the simulated servo diverged before t = {p.t[j]:.6g} s (integration step "
                f"{grid.h[j - 1]:.3g} s): the actual robot's closed-loop modes outran the step; lower the "
                "servo's bandwidth (or, from Python, give a smaller max_step)"
            )
        q, dq = np.ascontiguousarray(samples[:, :nv]), np.ascontiguousarray(samples[:, nv:])
        if grid_x is None:
            return q, dq, None, None, None
        return q, dq, grid_x[:, :nv], grid_x[:, nv:], grid_tau


def _steps(p: ServoPlant, x, feed, dot, limit, counts, a: int, b: int, samples) -> None:
    """Sample intervals ``a .. b-1`` of the loop on the state ``x = [q, w]`` (in place), the
    state after each kept in ``samples[j + 1]``: the hot path."""
    nv = len(limit)
    q, w = x[:nv], x[nv:]
    aba, gravity, clip = pin.aba, pin.computeGeneralizedGravity, _clip
    act, act_data, nom, nom_data, lower = p._act, p._act_data, p._nom, p._nom_data, -limit
    k = int(np.sum(counts[:a]))
    for j in range(a, b):
        for k in range(k, k + int(counts[j])):  # noqa: B020 - k runs on across the intervals
            tau = feed[k] - dot(x)
            tau += gravity(nom, nom_data, q)
            clip(tau, lower, limit, out=tau)
            w += aba(act, act_data, q, w, tau)
            q += w
        k += 1
        samples[j + 1] = x


def _record_steps(p: ServoPlant, x, feed, dot, limit, counts, a: int, b: int, samples, grid_x, grid_tau):
    """:func:`_steps` keeping the state after each step in ``grid_x[k + 1]`` and the torque
    applied over it in ``grid_tau[k]`` (step units)."""
    nv = len(limit)
    q, w = x[:nv], x[nv:]
    k = int(np.sum(counts[:a]))
    for j in range(a, b):
        for _ in range(int(counts[j])):
            tau = feed[k] - dot(x)
            tau += pin.computeGeneralizedGravity(p._nom, p._nom_data, q)
            _clip(tau, -limit, limit, out=tau)
            w += pin.aba(p._act, p._act_data, q, w, tau)
            q += w
            grid_tau[k], grid_x[k + 1] = tau, x
            k += 1
        samples[j + 1] = x
