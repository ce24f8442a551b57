"""The experiment of a run: its settings validated into robots, task, reference, start and gain.

Two sets of defaults, chosen by whether a robot is given:

================  ===============================  ========================================
setting           no robot given (paper, Ex. 2)    ``nominal`` or ``robot`` given
================  ===============================  ========================================
robots            bundled planar_4link nominal /   the nominal; actual = nominal unless
                  worn, Eq. 23 limits              ``actual`` / ``wear``
task              xy                               pose
reference         figure8: Eq. 24 at half size,    circle: radius 0.05 m around the start
                  centre (1.25, 3.0) m, 61         tool position, normal z, 100 samples,
                  samples                          orientation fixed at the start's
start             ``paper``: 1e-3 rad per joint    ``auto``: the example robot's home
                                                   posture, else the middle of each range
                                                   (bent away from a singularity)
gamma             0.9                              1
================  ===============================  ========================================

Always: stop when ``max_j ||e(j)||`` (``metric = "max"``) is below 1e-6 or after 20 trials. The
start configuration seeds trial 1's IK and is the rest posture of the IK's cost (Eq. 9).
:func:`build_experiment` checks everything before anything is written; bad input raises an
:class:`~ilc_pin.errors.IlcPinError` naming the problem.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..bundled import bundled_urdf
from ..dynamics import ServoSettings, parse_servo
from ..errors import ConfigurationError
from ..files import to_jsonable
from ..gains import Gain, make_gain, make_schedule
from ..ilc import Timing
from ..limits import RateLimits
from ..robot import Robot, check_narrower, load_robot, parse_limit_overrides
from ..robots import EXAMPLE_ROBOTS, example_robot_dir
from ..task import (
    WELL_CONDITIONED,
    Task,
    conditioning,
    fitting_task,
    generic_rank,
    make_task,
    motion_deficit,
)
from ..trust import DEFAULT_MAX_STEP, check_max_step
from ..wear import parse_wear_spec, wear_urdf
from .directory import sha256_bytes, sha256_file
from .timed import timed_reference

__all__ = [
    "DEFAULTS_COMMON",
    "DEFAULTS_PAPER",
    "DEFAULTS_ROBOT",
    "Experiment",
    "PAPER_START",
    "build_experiment",
]

PAPER_START = 1e-3
"""The paper's rest posture of Eq. 9 [rad], ``--start paper``."""

DEFAULTS_PAPER = {"task": "xy", "reference": "figure8", "start": "paper", "gamma": "0.9"}
DEFAULTS_ROBOT = {"task": "pose", "reference": "circle", "start": "auto", "gamma": "1"}
DEFAULTS_COMMON = {"metric": "max", "tol": 1e-6, "max_trials": 20, "normal": "z", "no_limits": False}


# ---------------------------------------------------------------------------- experiment
@dataclass
class Experiment:
    """Everything a run needs, validated; built before anything is written."""

    settings: dict[str, Any]  # merged user-level settings (canonical form)
    resolved: dict[str, Any]  # every setting with its default filled in
    profile: str  # "paper" | "robot"
    nominal: Robot  # the IK model, with the bounds the IK enforces
    actual: Robot
    nominal_urdf: Path
    actual_urdf: Path
    actual_xml: bytes | None  # the worn URDF when made with --wear
    task: Task
    reference: np.ndarray  # (N, size)
    reference_label: str
    start: np.ndarray  # (nq,)
    gain: Gain
    max_trials: int
    tol: float
    metric: str
    law: str = "paper"  # "paper" (Eq. 14) or "model" (Eq. 14 on the identified model)
    noise: float = 0.0  # simulated measurement noise of the built-in plant [m, rad]
    seed: int = 0  # its seed
    plant: str = "sim"  # "sim" (the actual URDF), "cmd" (--plant-cmd) or "manual" (ilc-pin record)
    times: np.ndarray | None = None  # (N,) [s]: a timed reference's sample times (None: untimed)
    rates: RateLimits | None = None  # the joint velocity / acceleration limits of a timed run
    servo: ServoSettings | None = None  # the simulated robot's joint servo (--servo), or quasi-static
    max_step: float | None = DEFAULT_MAX_STEP  # the trust region between trials [rad or m] (None: none)
    allow_unreachable: bool = False  # a reference the nominal cannot reach everywhere may start
    retimer: Callable[[float], tuple[np.ndarray, np.ndarray]] | None = field(default=None, repr=False)

    def retime(self, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """The reference and its times at another ``duration`` [s]: a built-in one re-sampled at
        its rate along the quintic law, a CSV one with its times scaled (a timed run only)."""
        if self.retimer is None:
            assert self.times is not None
            return self.reference, self.times * (duration / float(self.times[-1]))
        return self.retimer(duration)

    @property
    def timing(self) -> Timing | None:
        """The times and rate limits of a timed run (the learner keeps them), ``None`` if untimed."""
        if self.times is None or self.rates is None:
            return None
        return Timing(self.times, self.rates)

    @property
    def external(self) -> bool:
        """The trials run on a robot outside the process (its measurements come from files)."""
        return self.plant != "sim"

    @property
    def noisy(self) -> bool:
        """The measurements carry noise: the plateau rule and divergence beyond the noise apply."""
        return self.external or self.noise > 0

    @property
    def identity(self) -> dict[str, Any]:
        """What determines the trials' contents: ``--resume`` refuses when any of it differs."""
        return to_jsonable(
            {
                "nominal_sha256": sha256_file(self.nominal_urdf),
                "actual_sha256": sha256_bytes(self.actual_xml)
                if self.actual_xml is not None
                else sha256_file(self.actual_urdf),
                "joints": self.nominal.joint_names,
                "ee": self.nominal.frame_name,
                "lock": dict(self.nominal.locked),
                "lower": self.nominal.lower,
                "upper": self.nominal.upper,
                "task": self.task.name,
                "reference_sha256": sha256_bytes(np.ascontiguousarray(self.reference, dtype="<f8").tobytes()),
                "samples": len(self.reference),
                "start": self.start,
                "gamma": self.resolved["gamma"],
                "wear": self.resolved["wear"],
                # only when not the default, so that runs made before these settings resume
                **({"law": self.law} if self.law != "paper" else {}),
                **({"noise": self.noise, "seed": self.seed} if self.noise else {}),
                **({"servo": self.servo.to_text()} if self.servo is not None else {}),
                **(
                    {"gamma_schedule": self.resolved["gamma_schedule"]}
                    if self.resolved.get("gamma_schedule")
                    else {}
                ),
                **({"plant": "external"} if self.external else {}),
                **(
                    {
                        "times_sha256": sha256_bytes(np.ascontiguousarray(self.times, dtype="<f8").tobytes()),
                        "velocity_limits": self.rates.velocity,
                        "acceleration_limits": self.rates.acceleration,
                    }
                    if self.times is not None and self.rates is not None
                    else {}
                ),
            }
        )


def _parse_locks(items: Sequence[str] | None) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items or ():
        joint, sep, value = item.partition("=")
        try:
            if not sep or not joint:
                raise ValueError
            number = float(value)
            if not math.isfinite(number):
                raise ValueError
        except ValueError:
            raise ConfigurationError(f"--lock {item!r}: expected JOINT=VALUE with a finite number") from None
        out[joint] = number
    return out


def _package_dirs(urdf: Path) -> tuple[str, ...]:
    """Folders that may hold the packages of ``package://`` URIs: the URDF's folder and 2 parents."""
    parents = [urdf.parent, *list(urdf.parent.parents)[:2]]
    return tuple(str(p) for p in parents)


def _load_models(s: dict[str, Any], profile: str, tmp: Path) -> tuple[Robot, Robot, Path, Path, bytes | None]:
    if s["nominal"] and s["robot"]:
        raise ConfigurationError("give either --nominal URDF or --robot NAME, not both")
    if s["actual"] and s["wear"]:
        raise ConfigurationError("give either --actual URDF or --wear SPEC, not both")
    if s["limits"] and s["no_limits"]:
        raise ConfigurationError("give either --limits or --no-limits, not both")
    lock = _parse_locks(s["lock"])
    limits = parse_limit_overrides(s["limits"]) if s["limits"] else {}
    ee = s["ee"]
    if s["robot"]:
        name = s["robot"]
        if name not in EXAMPLE_ROBOTS:
            raise ConfigurationError(f"unknown --robot {name!r}; example robots: {', '.join(EXAMPLE_ROBOTS)}")
        spec = EXAMPLE_ROBOTS[name]
        robots = example_robot_dir()
        nominal_path = robots / spec.urdf
        package_dirs: tuple[str, ...] = (str(robots.parents[1]),)
        ee = ee or spec.ee
        lock = {**spec.lock, **lock}
        display = name
    elif s["nominal"]:
        nominal_path = Path(s["nominal"])
        package_dirs = _package_dirs(nominal_path)
        display = None
    else:
        nominal_path = bundled_urdf("planar_4link_nominal")
        package_dirs = ()
        ee = ee or "tool"
        display = None
    nominal = load_robot(nominal_path, ee, package_dirs=package_dirs, lock=lock, name=display)
    if limits:
        if not s["allow_wider_limits"]:  # limits given only narrow the URDF's
            check_narrower(nominal, limits)
        nominal = nominal.with_limits(limits)

    actual_xml = None
    if s["wear"]:
        spec_w = parse_wear_spec(s["wear"])
        if spec_w.empty:
            raise ConfigurationError(
                f"--wear {s['wear']!r} changes nothing; give --scale, --offset, --random, --mass-scale or "
                "--payload"
            )
        # a --payload goes to the tool's link unless --payload-link names another
        worn = wear_urdf(nominal_path, spec_w, absolute_meshes=True, tool_frame=nominal.frame_name)
        actual_xml = worn.xml
        actual_path = tmp / "actual.urdf"
        actual_path.write_bytes(worn.xml)
    elif s["actual"]:
        actual_path = Path(s["actual"])
    elif profile == "paper":
        actual_path = bundled_urdf("planar_4link_worn")
    else:
        actual_path = nominal_path
    actual = load_robot(actual_path, nominal.frame_name, package_dirs=package_dirs, lock=lock)
    if actual.joint_names != nominal.joint_names:
        only_n = [j for j in nominal.joint_names if j not in actual.joint_names]
        only_a = [j for j in actual.joint_names if j not in nominal.joint_names]
        detail = (
            f"only in nominal: {', '.join(only_n) or '-'}; only in actual: {', '.join(only_a) or '-'}"
            if only_n or only_a
            else f"different order: {', '.join(nominal.joint_names)} vs {', '.join(actual.joint_names)}"
        )
        raise ConfigurationError(
            f"nominal {nominal_path} and actual {actual_path} have different joints ({detail})"
        )
    return nominal, actual, nominal_path, actual_path, actual_xml


BEND_FRACTIONS = (0.125, 0.25, 0.5)
"""How far ``--start auto`` bends a singular middle: these fractions of each half-range."""


def _middle_start(task: Task, robot: Robot, limited: Robot) -> tuple[np.ndarray, str]:
    """The middle of each joint range (continuous joints: 0; one bound only: that bound); when
    its :func:`~ilc_pin.task.conditioning` is below :data:`~ilc_pin.task.WELL_CONDITIONED`, the
    best conditioned of the middle bent by ``f`` of each half-range (``f`` in
    :data:`BEND_FRACTIONS`; continuous joints: of pi) with the signs ``+ + + ...``, ``- - - ...``,
    ``+ - + ...`` or ``- + - ...`` joint by joint (the first best in that order; the middle unless
    one is better): at least a quarter of each range from its bounds."""
    lo, hi = limited.lower, limited.upper
    bounded = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(np.isfinite(lo), lo, 0.0)
    mid[bounded] = (lo[bounded] + hi[bounded]) / 2  # continuous joints (unbounded): 0
    mid = np.where(~np.isfinite(lo) & np.isfinite(hi), hi, mid)
    mid = robot.clip(mid)
    best = conditioning(task, limited, mid)
    if best >= WELL_CONDITIONED:
        return mid, "middle of each joint range"
    half = np.where(bounded, (hi - lo) / 2, np.where(np.isinf(lo) & np.isinf(hi), np.pi, 0.0))
    alternate = (-1.0) ** np.arange(robot.nq)
    chosen, fraction = mid, None
    for f in BEND_FRACTIONS:
        for signs in (np.ones(robot.nq), -np.ones(robot.nq), alternate, -alternate):
            q = robot.clip(mid + f * signs * half)
            value = conditioning(task, limited, q)
            if value > best:
                chosen, best, fraction = q, value, f
    if fraction is None:
        return mid, "middle of each joint range"
    return (
        chosen,
        f"middle of each joint range, bent away from a singularity (by {50 * fraction:g} % of each range)",
    )


def _start(s: dict[str, Any], task: Task, robot: Robot, limited: Robot) -> tuple[np.ndarray, str]:
    """The start configuration and how it was chosen; ``limited`` has the URDF(/overridden) bounds."""
    value = s["start"]
    if value == "paper":
        return robot.clip(np.full(robot.nq, PAPER_START)), f"paper ({PAPER_START} rad per joint)"
    if value == "auto":
        home = EXAMPLE_ROBOTS[s["robot"]].home if s["robot"] in EXAMPLE_ROBOTS else ()
        if len(home) == robot.nq and limited.within_bounds(home):
            return np.array(home, dtype=float), f"{s['robot']} home posture"
        return _middle_start(task, robot, limited)
    q = np.asarray(value, dtype=float)
    if q.shape != (robot.nq,):
        raise ConfigurationError(
            f"--start needs {robot.nq} values ({', '.join(robot.joint_names)}), got {len(q)}"
        )
    for name, v, lo, hi in zip(robot.joint_names, q, robot.lower, robot.upper, strict=True):
        if not lo <= v <= hi:
            raise ConfigurationError(f"--start: joint {name} = {v} is outside its limits [{lo}, {hi}]")
    return q, "given"


def _check_task_fits(task: Task, robot: Robot, start: np.ndarray, reference: np.ndarray) -> None:
    """Refuse a task with more dimensions than the chain gives tool motions
    (:func:`~ilc_pin.task.generic_rank`) when the reference asks, from a non-singular start, for
    motions the joints do not give (to first order, more than 5 % of a sample's displacement); a
    degenerate but consistent task (the planar arm's pose) passes."""
    generic = generic_rank(task, robot)
    if generic >= task.dim:
        return
    rank, outside = motion_deficit(task, robot, start, reference)
    if rank < generic or outside <= 0.05:  # a singular start says nothing; the trials will tell
        return
    fit = fitting_task(task, robot)
    raise ConfigurationError(
        f"the {task.name} task asks for {task.dim} independent tool motions and the chain to "
        f"{robot.frame_name!r} gives only {generic} ({robot.nq} joints): the reference asks for motions "
        "they do not give "
        f"({outside:.0%} of a sample's displacement)" + (f"; use --task {fit}" if fit else "")
    )


def _check_plant(s: dict[str, Any], plant: str) -> None:
    """The settings of the plant: a robot outside the process (``cmd``, ``manual``) takes no
    simulated robot, no simulated noise and no ``--no-limits`` without ``--allow-wider-limits``;
    the simulated one (``sim``) no real robot's settings."""
    if plant != "sim" and (s["actual"] or s["wear"]):
        raise ConfigurationError(
            "the trials run on your robot (--plant-cmd / --plant manual): drop --actual and --wear"
        )
    if plant != "sim" and s["noise"]:
        raise ConfigurationError(
            "--noise simulates a tracker on the built-in plant; your robot's measurements carry their own"
        )
    if s["plant_cmd"] and s["plant"] == "manual":
        raise ConfigurationError("give either --plant-cmd or --plant manual, not both")
    if plant != "sim" and s["no_limits"] and not s["allow_wider_limits"]:
        raise ConfigurationError(
            "--no-limits drops the URDF's joint limits: on your robot (--plant-cmd, --plant manual) that "
            "needs --allow-wider-limits too"
        )
    if s["plant_cmd"] is not None and (
        "{command}" not in s["plant_cmd"] or "{measured}" not in s["plant_cmd"]
    ):
        raise ConfigurationError(
            f"--plant-cmd {s['plant_cmd']!r}: give both {{command}} (the joints to execute) and {{measured}} "
            "(the file it writes)"
        )
    real = (("plant_timeout", "--plant-timeout", "s"), ("plausible", "--plausible", "m"))
    for key, flag, unit in (*real, ("plausible_angle", "--plausible-angle", "rad")):
        if s[key] is not None and not (math.isfinite(s[key]) and s[key] > 0):
            raise ConfigurationError(f"{flag} must be a number > 0 [{unit}], got {s[key]:g}")
    if plant == "sim" and any(
        s[key] is not None for key in ("plant_timeout", "plausible", "plausible_angle")
    ):
        raise ConfigurationError(
            "--plant-timeout, --plausible and --plausible-angle are for a real robot (--plant-cmd, "
            "--plant manual)"
        )


def build_experiment(settings: dict[str, Any], tmp: Path) -> Experiment:
    """Validate every setting and load everything; raises an :class:`IlcPinError` on bad input."""
    s = dict(settings)
    profile = "robot" if (s["nominal"] or s["robot"]) else "paper"
    defaults = {**DEFAULTS_COMMON, **(DEFAULTS_PAPER if profile == "paper" else DEFAULTS_ROBOT)}
    nominal, actual, nominal_path, actual_path, actual_xml = _load_models(s, profile, tmp)
    limited = nominal
    ik_robot = nominal.without_limits() if s["no_limits"] else nominal
    robot_task = EXAMPLE_ROBOTS[s["robot"]].task if s["robot"] in EXAMPLE_ROBOTS else None
    task = make_task(s["task"] or robot_task or defaults["task"])
    s_start = {**s, "start": s["start"] or defaults["start"]}
    start, start_label = _start(s_start, task, ik_robot, limited)
    law = s["law"] or "paper"
    # an identified model removes what it explains at once: the model law's default gain is 1
    gamma = s["gamma"] or ("1" if law == "model" else defaults["gamma"])
    if s["gamma_schedule"] and s["gamma"]:
        raise ConfigurationError("give either --gamma or --gamma-schedule, not both")
    gain = make_schedule(s["gamma_schedule"]) if s["gamma_schedule"] else make_gain(gamma)
    plant = "cmd" if s["plant_cmd"] else (s["plant"] or "sim")
    _check_plant(s, plant)
    try:
        max_step = check_max_step(s["max_step"] if s["max_step"] is not None else DEFAULT_MAX_STEP)
    except ValueError:
        raise ConfigurationError(
            f"--max-step must be a number > 0 [rad or m] (inf: no bound), got {s['max_step']:g}"
        ) from None
    noise = s["noise"] if s["noise"] is not None else 0.0
    if not (math.isfinite(noise) and noise >= 0):
        raise ConfigurationError(f"--noise must be a finite number >= 0 [m, rad], got {noise}")
    r: dict[str, Any] = {
        "task": task.name,
        "start": to_jsonable(start),
        "start_from": start_label,
        "gamma": gamma if not s["gamma_schedule"] else s["gamma_schedule"],
        "gamma_schedule": s["gamma_schedule"],
    }
    reference, label, times, rates, retimer = timed_reference(s, defaults, profile, task, ik_robot, start, r)
    servo = _servo(s, plant, times)
    gain.value(reference[:1], reference[:1], task.dim)  # a per-component gain of the wrong size fails now
    _check_task_fits(task, ik_robot, start, reference)
    max_trials = s["max_trials"] if s["max_trials"] is not None else defaults["max_trials"]
    tol = s["tol"] if s["tol"] is not None else defaults["tol"]
    metric = s["metric"] or defaults["metric"]
    if max_trials < 1:
        raise ConfigurationError(f"--max-trials must be >= 1, got {max_trials}")
    if not (math.isfinite(tol) and tol > 0):
        raise ConfigurationError(f"--tol must be a finite number > 0, got {tol}")
    r.update(
        profile=profile,
        nominal=str(nominal_path),
        actual=None if actual_xml is not None else str(actual_path),
        wear=s["wear"],
        ee=nominal.frame_name,
        lock=dict(nominal.locked),
        no_limits=bool(s["no_limits"]),
        limits=s["limits"] or [],
        max_trials=max_trials,
        tol=tol,
        metric=metric,
        law=law,
        noise=noise,
        seed=s["seed"] or 0,
        plant=plant,
        servo=None if servo is None else servo.to_text(),
        max_step=max_step,
    )
    return Experiment(
        settings=s,
        resolved=r,
        profile=profile,
        nominal=ik_robot,
        actual=actual,
        nominal_urdf=nominal_path,
        actual_urdf=actual_path,
        actual_xml=actual_xml,
        task=task,
        reference=reference,
        reference_label=label,
        start=start,
        gain=gain,
        max_trials=max_trials,
        tol=tol,
        metric=metric,
        law=law,
        noise=noise,
        seed=s["seed"] or 0,
        plant=plant,
        times=times,
        rates=rates,
        retimer=retimer,
        servo=servo,
        max_step=max_step,
        allow_unreachable=bool(s["allow_unreachable"]),
    )


def _servo(s: dict[str, Any], plant: str, times) -> ServoSettings | None:
    """``--servo`` parsed, for a timed run on the simulated robot; ``None`` without it."""
    if s["servo"] is None:
        return None
    servo = parse_servo(s["servo"])
    if plant != "sim":
        raise ConfigurationError(
            "--servo simulates the actual robot's dynamics; your robot has its own (drop it)"
        )
    if times is None:
        raise ConfigurationError(
            "--servo needs a timed reference (--duration, or a reference CSV with a t column): "
            "the servo runs on the reference's clock"
        )
    return servo
