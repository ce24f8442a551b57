"""What is particular to a timed run's settings: its joint velocity and acceleration limits,
``--duration auto``, the refusal of a reference too fast for the limits, and its reference file."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigurationError
from ..ik import IKSolver
from ..ik.timed import solve_within_rates, unreachable_by_rates
from ..ilc import Learner, solve_samples
from ..limits import (
    RateBoxes,
    RateLimits,
    make_rate_limits,
    parse_joint_values,
    rate_violations,
    time_scale_needed,
)
from ..robot import Robot
from ..timing import DEFAULT_RATE
from .directory import csv_text
from .reference import reference_from_settings
from .settings import REFERENCE_NAMES

__all__ = [
    "AUTO_MARGIN",
    "RATE_KEYS",
    "auto_duration",
    "check_fast_enough",
    "fits",
    "rate_limits",
    "reference_text",
    "shortest_duration",
    "timed_reference",
]


RATE_KEYS = ("velocity_limits", "velocity_scale", "acceleration_limits")

AUTO_MARGIN = 0.9
"""``--duration auto`` leaves this fraction of every velocity limit (its square of every
acceleration limit) to the nominal path: the rest is room for the learning's corrections."""


def rate_limits(s: dict[str, Any], robot: Robot) -> RateLimits:
    """The velocity and acceleration limits of a timed run on ``robot`` (all ``inf`` with
    ``--no-limits``)."""
    velocity = parse_joint_values(s["velocity_limits"], "--velocity-limits", "rad/s or m/s")
    acceleration = parse_joint_values(s["acceleration_limits"], "--acceleration-limits", "rad/s^2 or m/s^2")
    rates = make_rate_limits(
        robot, velocity, s["velocity_scale"], acceleration, allow_wider=bool(s["allow_wider_limits"])
    )
    if s["no_limits"]:
        return RateLimits(rates.joints, np.full(robot.nq, np.inf), np.full(robot.nq, np.inf))
    return rates


def auto_duration(s, defaults, profile, task, robot: Robot, start, rates: RateLimits) -> float:
    """``--duration auto``: the shortest duration [s], a whole number of ``rate`` steps, at which
    the nominal model's IK path of the reference (its samples along the quintic law) keeps
    :data:`AUTO_MARGIN` of every velocity limit (its square of every acceleration limit):
    velocities scale as ``1 / T``, accelerations as ``1 / T^2``, so a probe at 1 s tells the
    duration (checked, and corrected once or twice for the new sampling)."""
    if not rates.any:
        raise ConfigurationError(
            "--duration auto needs velocity or acceleration limits (the URDF gives none for this chain; "
            "give --velocity-limits or --acceleration-limits, or a duration)"
        )
    solver = IKSolver(robot, task, theta_rest=start)
    rate = s["rate"] if s["rate"] is not None else DEFAULT_RATE

    def needed(duration: float) -> float:  # the time scale the nominal path needs at this duration
        reference, _, times = reference_from_settings(
            {**s, "duration": duration}, defaults, profile, task, robot, start, {}
        )
        return time_scale_needed(solve_samples(solver, reference, None, start)[0], times, rates)

    duration = max(math.ceil(needed(1.0) / AUTO_MARGIN * rate - 1e-9), 1) / rate
    for _ in range(5):  # the sampling changes a little with the duration: add steps until it fits
        if needed(duration) <= AUTO_MARGIN:
            break
        duration += 1.0 / rate
    return duration


def reference_text(exp) -> str:
    """reference.csv of a run: the task's columns, with ``t`` [s] first for a timed reference."""
    if exp.times is None:
        return csv_text(exp.task.columns, exp.reference)
    return csv_text(("t", *exp.task.columns), np.column_stack([exp.times, exp.reference]))


def fits(solver, reference: np.ndarray, times: np.ndarray, rates: RateLimits, start: np.ndarray) -> bool:
    """Whether ``solver``'s timed IK (:func:`~ilc_pin.ik.timed.solve_within_rates`) reaches every
    sample of ``reference`` at ``times`` inside ``rates`` that it reaches without them."""
    theta, status, residual = solve_samples(solver, reference, None, start)
    boxes = RateBoxes(times, solver.robot.lower, solver.robot.upper, rates)
    after = solve_within_rates(solver, reference, theta, status, residual, boxes)[1]
    return unreachable_by_rates(status, after).size == 0


def shortest_duration(exp, solver, step: float) -> float:
    """The shortest duration [s], on a grid of ``step``, at which the experiment's reference
    (re-timed by ``exp.retime``) fits the limits (:func:`fits`): a bisection between its own
    duration (too short) and the duration at which the nominal path without the rate limits keeps
    them (:func:`~ilc_pin.limits.time_scale_needed`), checked, and lengthened while it does not fit."""
    duration = float(exp.times[-1])
    theta = solve_samples(solver, exp.reference, None, exp.start)[0]
    lo = math.floor(duration / step + 1e-9) * step
    hi = max(math.ceil(duration * time_scale_needed(theta, exp.times, exp.rates) / step - 1e-9), 1) * step
    hi = max(hi, lo + step)
    for _ in range(20):  # the scaled path fits the velocities; a rounding may need a step more
        if fits(solver, *exp.retime(hi), exp.rates, exp.start):
            break
        lo, hi = hi, hi + max(step, 0.1 * hi)
    while hi - lo > step * 1.5:
        mid = round((lo + hi) / 2 / step) * step
        if fits(solver, *exp.retime(mid), exp.rates, exp.start):
            hi = mid
        else:
            lo = mid
    return hi


def check_fast_enough(exp, learner: Learner) -> None:
    """Refuse a timed reference too fast for the limits at the nominal model: trial 1's IK (planned
    here, and kept by ``learner`` for the first trial) cannot reach some samples inside the
    velocity and acceleration limits that it reaches without them. The message names the joint
    and the time of the worst excess of the path without the rate limits, and the shortest duration
    that fits (:func:`shortest_duration`: for a built-in reference on the grid of its rate, for a
    CSV its times scaled, on a grid of 1 %)."""
    learner.plan()
    untimed, before = learner.untimed
    lost = unreachable_by_rates(before, learner.plan_status)
    if lost.size == 0:
        return
    _, worst = rate_violations(untimed, exp.times, exp.rates)
    duration = float(exp.times[-1])
    builtin = exp.settings.get("reference") in (*REFERENCE_NAMES, None)
    step = 1.0 / (exp.settings.get("rate") or DEFAULT_RATE) if builtin else 0.01 * duration
    shortest = shortest_duration(exp, learner.solver, step)
    unit = "rad/s" if worst is None or worst.kind == "velocity" else "rad/s^2"
    what = (
        f"{worst.joint} needs {abs(worst.value):.4g} {unit} at t = {worst.time:g} s (its {worst.kind} "
        f"limit is {worst.limit:.4g} {unit})"
        if worst is not None
        else "the path needs more than the limits allow"
    )
    fix = (
        f"--duration {shortest:g}, or --duration auto for one with room for the learning's corrections"
        if builtin
        else f"scale the t column of {exp.settings['reference']} by {shortest / duration:.3g}"
    )
    raise ConfigurationError(
        f"the reference is too fast for the joint limits at the nominal model: {what}; {lost.size} of "
        f"{len(exp.times)} samples cannot be reached inside the limits (first at "
        f"t = {exp.times[lost[0]]:g} s); the shortest duration that fits is {shortest:g} s ({fix})"
    )


def timed_reference(s: dict[str, Any], defaults, profile: str, task, robot: Robot, start, r: dict[str, Any]):
    """The reference of the settings ``s`` (:func:`~ilc_pin.runs.reference.reference_from_settings`)
    and what makes it timed: ``(reference, label, times, rates, retimer)``, ``times`` and
    ``rates`` ``None`` for an untimed one, ``retimer(duration) -> (reference, times)`` for a
    built-in timed one (``None`` otherwise: a CSV's times are scaled). Resolves ``--duration
    auto`` (into ``s``) and refuses rate limits without a timed reference; fills ``r``."""
    rates = rate_limits(s, robot)
    if s["duration"] == "auto":
        s["duration"] = auto_duration(s, defaults, profile, task, robot, start, rates)
        r["duration_from"] = "auto"
    reference, label, times = reference_from_settings(s, defaults, profile, task, robot, start, r)
    if times is None:
        if any(s[k] is not None for k in RATE_KEYS):
            raise ConfigurationError(
                "--velocity-limits, --velocity-scale and --acceleration-limits are for a timed reference: "
                "give --duration (or a reference CSV with a t column)"
            )
        return reference, label, None, None, None
    r.update(
        duration=float(times[-1]), velocity_limits=rates.velocity, acceleration_limits=rates.acceleration
    )
    if s["reference"] not in (*REFERENCE_NAMES, None):
        return reference, label, times, rates, None

    def retimer(duration: float) -> tuple[np.ndarray, np.ndarray]:
        ref, _, t = reference_from_settings(
            {**s, "duration": duration}, defaults, profile, task, robot, start, {}
        )
        return ref, t

    return reference, label, times, rates, retimer
