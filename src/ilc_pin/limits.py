"""Joint velocity and acceleration limits of a timed run, and the per-sample joint boxes that keep
every commanded trajectory inside them.

A timed trial commands ``theta_j`` at ``t_j`` (j = 0 .. N-1). Its velocities and accelerations
are the differences of the commands, the robot at rest before the first sample and after the
last (it waits at ``theta_0`` and stays at ``theta_{N-1}``)::

    h_j   = t_j - t_{j-1}                  (j = 1 .. N-1; h_0 = h_1, h_N = h_{N-1})
    v_j   = (theta_j - theta_{j-1}) / h_j  (j = 1 .. N-1),   v_0 = v_N = 0
    a_j   = (v_{j+1} - v_j) / ((h_j + h_{j+1}) / 2)          (j = 0 .. N-1)

(for a uniform step ``h``: ``a_j = (theta_{j+1} - 2 theta_j + theta_{j-1}) / h^2``). The limits:
``|v_j| <= v_max`` and, where acceleration limits are given, ``|a_j| <= a_max``, per joint, on
top of the position limits.

The IK keeps them by solving each sample inside a box (:meth:`RateBoxes.box`) that depends on
the two samples before it: the velocities it allows are those within the velocity limit, within
the acceleration limit of the previous velocity, small enough to stop before the last sample
(``|v_j| <= a_max sum_{k>=j} (h_k + h_{k+1}) / 2``) and small enough to stop before a position
limit (``theta_j + B(v_j) <= upper`` for ``v_j > 0``, mirrored at ``lower``), with the braking
allowance ``B(v) = h_max |v| + h_max v^2 / (2 a_max he_min)`` (``h_max`` the longest step,
``he_min`` the shortest ``(h_j + h_{j+1}) / 2``). These make the box of the next sample never
empty: full braking (``v_{j+1} = v_j -+ a_max (h_j + h_{j+1}) / 2``, or 0) always lies in it
(``B(v) - B(v') >= h_max v'`` for the braked ``v'``), so a sample the IK cannot reach inside its
box is reported unreachable, never commanded outside it. Without acceleration limits the box is
the velocity limit around the previous sample, which always contains it. The boxes are built on
limits shrunk by a relative ``1e-9`` so that rounding never shows as a violation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import ConfigurationError, JointNotFound, WiderLimits
from .robot import looks_like_degrees

__all__ = [
    "RateBoxes",
    "RateLimits",
    "RateViolation",
    "joint_rates",
    "make_rate_limits",
    "parse_joint_values",
    "rate_violations",
    "time_scale_needed",
    "urdf_velocity_limits",
]

_SHRINK = 1e-9  # the boxes use limits this much (relative) inside the true ones


@dataclass(frozen=True)
class RateLimits:
    """Velocity [rad/s or m/s] and acceleration [rad/s^2 or m/s^2] limits per joint, ``inf``
    where there is none; ``joints`` names them in the chain's order."""

    joints: tuple[str, ...]
    velocity: np.ndarray  # (nq,)
    acceleration: np.ndarray  # (nq,)

    @property
    def any(self) -> bool:
        """Whether any joint has a finite velocity or acceleration limit."""
        return bool(np.isfinite(self.velocity).any() or np.isfinite(self.acceleration).any())

    def describe(self, values: np.ndarray) -> str:
        """``"joint value, ..."`` of the finite entries of ``values`` (:attr:`velocity` or
        :attr:`acceleration`), or ``"none"``."""
        parts = [f"{joint} {v:.4g}" for joint, v in zip(self.joints, values, strict=True) if math.isfinite(v)]
        return ", ".join(parts) if parts else "none"


def urdf_velocity_limits(robot) -> np.ndarray:
    """The URDF's ``<limit velocity=...>`` of each joint of ``robot``'s chain (nq,) [rad/s or
    m/s]; ``inf`` where the URDF gives none (a missing, zero or negative value: a continuous
    joint without ``<limit>``, a placeholder)."""
    v = np.array(robot.model.velocityLimit, dtype=float).reshape(-1)[: robot.nq]
    return np.where(np.isfinite(v) & (v > 0.0), v, np.inf)


def parse_joint_values(specs: Sequence[str] | Mapping[str, float] | None, flag: str, unit: str) -> dict:
    """``["JOINT=V", ...]`` (or ``{joint: V}``) -> ``{joint: V}`` with every ``V`` a finite
    number > 0; one-line :class:`ConfigurationError` naming ``flag`` otherwise."""
    if not specs:
        return {}
    items = specs.items() if isinstance(specs, Mapping) else [s.partition("=")[::2] for s in specs]
    out: dict[str, float] = {}
    for joint, text in items:
        try:
            value = float(text)
        except (TypeError, ValueError):
            value = float("nan")
        if not joint or not (math.isfinite(value) and value > 0):
            raise ConfigurationError(
                f"{flag} {joint}={text}: expected JOINT=VALUE with a number > 0 [{unit}]"
            )
        out[str(joint)] = value
    return out


def make_rate_limits(
    robot,
    velocity: Mapping[str, float] | None = None,
    velocity_scale: float | None = None,
    acceleration: Mapping[str, float] | None = None,
    *,
    allow_wider: bool = False,
) -> RateLimits:
    """The limits of ``robot``'s chain: the URDF's velocity limits (:func:`urdf_velocity_limits`),
    replaced joint by joint by ``velocity``, all times ``velocity_scale`` (in (0, 1]: a fraction
    of them), and the acceleration limits ``acceleration`` (URDF has none: ``inf`` elsewhere).
    A ``velocity`` above the URDF's is refused (:class:`~ilc_pin.errors.WiderLimits`, saying
    when it looks like degrees per second) unless ``allow_wider``."""
    names = list(robot.joint_names)
    vel = urdf_velocity_limits(robot)
    acc = np.full(robot.nq, np.inf)
    for given, target in ((velocity or {}, vel), (acceleration or {}, acc)):
        for joint, value in given.items():
            if joint not in names:
                raise JointNotFound(joint, names)
            k = names.index(joint)
            if target is vel and float(value) > vel[k] and not allow_wider:
                revolute = "P" not in robot.model.joints[robot.model.getJointId(joint)].shortname()[10:]
                degrees = revolute and looks_like_degrees([float(value)])
                raise WiderLimits("--velocity-limits", joint, (None, float(value)), (None, float(vel[k])),
                                  "rad/s" if revolute else "m/s", degrees)  # fmt: skip
            target[k] = float(value)
    if velocity_scale is not None:
        if not (math.isfinite(velocity_scale) and 0 < velocity_scale <= 1):
            raise ConfigurationError(
                f"--velocity-scale must be a number in (0, 1] (a fraction of the limits), "
                f"got {velocity_scale:g}"
            )
        vel = vel * velocity_scale
    return RateLimits(tuple(names), vel, acc)


# ---------------------------------------------------------------------------- differences
def _steps(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``h`` (N+1,) with ``h_0 = h_1`` and ``h_N = h_{N-1}``, and ``he`` (N,), ``(h_j + h_{j+1})/2``."""
    d = np.diff(t)
    h = np.concatenate([[d[0]], d, [d[-1]]])
    return h, 0.5 * (h[:-1] + h[1:])


def _velocities(theta: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``v`` (N+1, nq): ``v_0 = 0``, ``v_j`` for j = 1..N-1, ``v_N = 0``."""
    v = np.zeros((len(theta) + 1, theta.shape[1]))
    v[1:-1] = np.diff(theta, axis=0) / np.diff(t)[:, None]
    return v


def joint_rates(theta, t) -> tuple[np.ndarray, np.ndarray]:
    """The velocities and accelerations the limits are checked on (the module docstring):
    ``v`` (N-1, nq), ``v_j`` at ``t_j`` for j = 1 .. N-1 [rad/s or m/s], and ``a`` (N, nq),
    ``a_j`` at ``t_j`` for j = 0 .. N-1 [rad/s^2 or m/s^2], of the commands ``theta`` (N, nq) at
    the times ``t`` (N,) [s] (the robot at rest before the first sample and after the last)."""
    theta, t = np.asarray(theta, dtype=float), np.asarray(t, dtype=float)
    _, he = _steps(t)
    v = _velocities(theta, t)
    return v[1:-1], np.diff(v, axis=0) / he[:, None]


@dataclass(frozen=True)
class RateViolation:
    """The worst excess of a trajectory over its limits: ``kind`` ("velocity" or
    "acceleration"), the joint, the sample (0-based) and its time [s], the value and the limit,
    and ``ratio = |value| / limit`` (> 1)."""

    kind: str
    joint: str
    sample: int
    time: float
    value: float
    limit: float

    @property
    def ratio(self) -> float:
        return abs(self.value) / self.limit


def rate_violations(theta, t, limits: RateLimits) -> tuple[int, RateViolation | None]:
    """The number of (sample, joint) values of ``theta`` (N, nq) beyond its velocity or
    acceleration limits (the differences of the module docstring, the exact limits) and the
    worst of them (largest ratio), or ``(0, None)``."""
    t = np.asarray(t, dtype=float)
    vel, acc = joint_rates(theta, t)  # (N-1, nq) at samples 1..N-1; (N, nq)
    count, worst = 0, None
    for kind, values, limit, first in (
        ("velocity", vel, limits.velocity, 1),
        ("acceleration", acc, limits.acceleration, 0),
    ):
        over = np.abs(values) > limit
        count += int(np.count_nonzero(over))
        if over.any():
            ratio = np.where(over, np.abs(values) / limit, 0.0)
            j, k = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            found = RateViolation(kind, limits.joints[k], int(j) + first, float(t[j + first]),
                                  float(values[j, k]), float(limit[k]))  # fmt: skip
            if worst is None or found.ratio > worst.ratio:
                worst = found
    return count, worst


def time_scale_needed(theta, t, limits: RateLimits) -> float:
    """The smallest factor ``k`` by which every time of ``t`` must be multiplied for ``theta``
    (N, nq) to keep its limits (velocities scale as ``1/k``, accelerations as ``1/k^2``):
    ``max(max |v| / v_max, sqrt(max |a| / a_max))``; at most 1 when it keeps them already."""
    vel, acc = joint_rates(theta, t)
    k_v = float(np.max(np.abs(vel) / limits.velocity, initial=0.0))
    k_a = float(np.max(np.abs(acc) / limits.acceleration, initial=0.0))
    return max(k_v, math.sqrt(k_a))


# ---------------------------------------------------------------------------- boxes
class RateBoxes:
    """The joint box of each sample of a timed trial (see the module docstring).

    Args:
        t: the sample times (N,) [s], checked (:func:`~ilc_pin.timing.check_times`).
        lower: the lower position limits (nq,) [rad or m] (``-inf`` where unbounded).
        upper: the upper position limits (nq,) [rad or m] (``inf`` where unbounded).
        limits: the velocity and acceleration limits.
    """

    def __init__(self, t: np.ndarray, lower: np.ndarray, upper: np.ndarray, limits: RateLimits):
        self.t = np.asarray(t, dtype=float)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.limits = limits
        self.h, self.he = _steps(self.t)
        self.vmax = limits.velocity * (1.0 - _SHRINK)
        self.amax = limits.acceleration * (1.0 - _SHRINK)
        self._accel = np.isfinite(self.amax)
        amax = np.where(self._accel, self.amax, 1.0)
        # |v_j| <= R_j: the deceleration left to stop after the last sample, a_max sum_{k>=j} he_k
        self.stop_budget = np.where(
            self._accel[None, :], amax[None, :] * np.cumsum(self.he[::-1])[::-1][:, None], np.inf
        )  # (N, nq)
        self.h_max = float(self.h.max())
        self.curvature = np.where(self._accel, self.h_max / (2.0 * amax * float(self.he.min())), 0.0)
        self.braking_step = np.where(self._accel, self.h_max, 0.0)

    def _reach(self, room: np.ndarray, h: float) -> np.ndarray:
        """The largest ``v >= 0`` with ``h v + B(v) <= room`` (``room >= 0``), per joint."""
        b = h + self.braking_step
        c = self.curvature
        room = np.maximum(room, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            root = 2.0 * room / (b + np.sqrt(b * b + 4.0 * c * room))
        return np.where(np.isinf(room), np.inf, root)

    def velocity_range(self, j: int, prev: np.ndarray, v_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(v_lo, v_hi)`` (nq,) allowed for ``v_j`` after ``theta_{j-1} = prev`` at velocity
        ``v_prev`` (j >= 1)."""
        h = float(self.h[j])
        dv = self.amax * self.he[j - 1]
        hi = np.minimum.reduce(
            [self.vmax, v_prev + dv, self.stop_budget[j], self._reach(self.upper - prev, h)]
        )
        lo = np.maximum.reduce(
            [-self.vmax, v_prev - dv, -self.stop_budget[j], -self._reach(prev - self.lower, h)]
        )
        brake = np.sign(v_prev) * np.maximum(np.abs(v_prev) - np.where(self._accel, dv, np.inf), 0.0)
        empty = lo > hi  # only by rounding: the braking velocity is always allowed
        return np.where(empty, brake, np.minimum(lo, brake)), np.where(empty, brake, np.maximum(hi, brake))

    def box(self, j: int, prev: np.ndarray, v_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The joint box ``(lo, hi)`` (nq,) of sample ``j >= 1`` after ``theta_{j-1} = prev`` at
        velocity ``v_prev`` [rad/s or m/s], inside the position limits; never empty."""
        v_lo, v_hi = self.velocity_range(j, prev, v_prev)
        h = float(self.h[j])
        lo = np.maximum(prev + v_lo * h, self.lower)
        hi = np.minimum(prev + v_hi * h, self.upper)
        return np.minimum(lo, hi), np.maximum(lo, hi)

    def velocity(self, j: int, theta_j: np.ndarray, prev: np.ndarray) -> np.ndarray:
        """``v_j = (theta_j - theta_{j-1}) / h_j``."""
        return (theta_j - prev) / self.h[j]

    def first_outside(self, theta: np.ndarray) -> int | None:
        """The first sample ``j >= 1`` of ``theta`` (N, nq) outside its box (given the samples
        before it), or ``None``: where a solve that ignored the rates must start again."""
        theta = np.asarray(theta, dtype=float)
        v_prev = np.zeros(theta.shape[1])
        for j in range(1, len(theta)):
            lo, hi = self.box(j, theta[j - 1], v_prev)
            if (theta[j] < lo).any() or (theta[j] > hi).any():
                return j
            v_prev = self.velocity(j, theta[j], theta[j - 1])
        return None
