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
start configuration seeds trial 1's IK and is the rest posture of the IK's cost (Eq. 9). With a
robot, a default circle the nominal cannot reach from the default start gets another start, then
a smaller radius, or a refusal (:func:`fit_defaults_to_reach`).
:func:`build_experiment` checks everything before anything is written; bad input raises an
:class:`~ilc_pin.errors.IlcPinError` naming the problem.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..bundled import bundled_urdf
from ..errors import ConfigurationError
from ..files import to_jsonable
from ..gains import Gain, make_gain, make_schedule
from ..ilc import Timing
from ..limits import RateLimits
from ..reach import check_reach, reaches_every_sample
from ..robot import Robot, check_narrower, load_robot, parse_limit_overrides
from ..robots import EXAMPLE_ROBOTS, example_robot_dir
from ..task import (
    WELL_CONDITIONED,
    Task,
    chain_text,
    conditioning,
    fitting_advice,
    generic_rank,
    make_task,
    motion_deficit,
)
from ..trust import DEFAULT_MAX_STEP, check_max_step
from .directory import sha256_bytes, sha256_file
from .reference import centre_setting, reference_from_settings
from .timed import timed_reference

if TYPE_CHECKING:  # the simulated servo and the wear are imported by the runs that ask for them
    from ..dynamics import ServoSettings

__all__ = [
    "DEFAULTS_COMMON",
    "DEFAULTS_PAPER",
    "DEFAULTS_ROBOT",
    "Experiment",
    "PAPER_START",
    "auto_start",
    "build_experiment",
    "fit_defaults_to_reach",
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
        from ..wear import parse_wear_spec, wear_urdf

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


def _bent_starts(robot: Robot, limited: Robot) -> tuple[np.ndarray, list[tuple[np.ndarray, float]]]:
    """The middle of each joint range (continuous joints: 0; one bound only: that bound) and its
    bent variants ``(q, f)``: the middle moved by ``f`` of each half-range (``f`` in
    :data:`BEND_FRACTIONS`; continuous joints: of pi) with the signs ``+ + + ...``, ``- - - ...``,
    ``+ - + ...`` and ``- + - ...`` joint by joint, in that order, projected onto the bounds."""
    lo, hi = limited.lower, limited.upper
    bounded = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(np.isfinite(lo), lo, 0.0)
    mid[bounded] = (lo[bounded] + hi[bounded]) / 2  # continuous joints (unbounded): 0
    mid = np.where(~np.isfinite(lo) & np.isfinite(hi), hi, mid)
    mid = robot.clip(mid)
    half = np.where(bounded, (hi - lo) / 2, np.where(np.isinf(lo) & np.isinf(hi), np.pi, 0.0))
    alternate = (-1.0) ** np.arange(robot.nq)
    bent = [
        (robot.clip(mid + f * signs * half), f)
        for f in BEND_FRACTIONS
        for signs in (np.ones(robot.nq), -np.ones(robot.nq), alternate, -alternate)
    ]
    return mid, bent


def _bent_label(fraction: float, why: str = "away from a singularity") -> str:
    return f"middle of each joint range, bent {why} (by {50 * fraction:g} % of each range)"


def _middle_start(task: Task, robot: Robot, limited: Robot) -> tuple[np.ndarray, str]:
    """The middle of each joint range (:func:`_bent_starts`); when its
    :func:`~ilc_pin.task.conditioning` is below :data:`~ilc_pin.task.WELL_CONDITIONED`, the best
    conditioned of its bent variants (the first best in their order; the middle unless one is
    better): at least a quarter of each range from its bounds."""
    mid, bent = _bent_starts(robot, limited)
    best = conditioning(task, limited, mid)
    if best >= WELL_CONDITIONED:
        return mid, "middle of each joint range"
    chosen, fraction = mid, None
    for q, f in bent:
        value = conditioning(task, limited, q)
        if value > best:
            chosen, best, fraction = q, value, f
    if fraction is None:
        return mid, "middle of each joint range"
    return chosen, _bent_label(fraction)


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


def auto_start(robot: Robot, name: str | None = None) -> tuple[np.ndarray, str]:
    """The start ``ilc-pin run --start auto`` takes on ``robot`` (``name``: its example-robot-data
    name, if any) with the default task, and how it was chosen (``ilc-pin info`` shows the tool
    there, to write a reference around)."""
    task = make_task(
        (EXAMPLE_ROBOTS[name].task if name in EXAMPLE_ROBOTS else None) or DEFAULTS_ROBOT["task"]
    )
    return _start({"start": "auto", "robot": name}, task, robot, robot)


def _check_task_fits(
    task: Task, robot: Robot, start: np.ndarray, reference: np.ndarray, normal: str | None = None
) -> None:
    """Refuse a task with more dimensions than the chain gives tool motions
    (:func:`~ilc_pin.task.generic_rank`) when the reference asks, from a non-singular start, for
    motions the joints do not give (to first order, more than 5 % of a sample's displacement); a
    degenerate but consistent task (the planar arm's pose, a position circle in the plane of a
    planar chain) passes. The refusal names the chain's frozen joints and what fits
    (:func:`~ilc_pin.task.fitting_advice`; ``normal``: the circle's plane asked for)."""
    generic = generic_rank(task, robot)
    if generic >= task.dim:
        return
    rank, outside = motion_deficit(task, robot, start, reference)
    if rank < generic or outside <= 0.05:  # a singular start says nothing; the trials will tell
        return
    raise ConfigurationError(
        f"the {task.name} task asks for {task.dim} independent tool motions and the chain to "
        f"{robot.frame_name!r} gives only {generic} ({chain_text(robot)}): the reference asks for motions "
        f"they do not give ({outside:.0%} of a sample's displacement); {fitting_advice(task, robot, normal)}"
    )


RADIUS_HALVINGS = 3
"""How often a default radius is halved to fit a chain's reach: 0.05 m down to 6.25 mm."""


def fit_defaults_to_reach(
    s: dict[str, Any],
    defaults: dict[str, Any],
    profile: str,
    task: Task,
    robot: Robot,
    limited: Robot,
    chosen: tuple[np.ndarray, str, np.ndarray, str],
    r: dict[str, Any],
    tol: float,
) -> tuple[np.ndarray, str, np.ndarray, str]:
    """``chosen = (start, how it was chosen, reference, its description)``, or, when a default
    decided them and the nominal cannot reach every sample from that start
    (:func:`~ilc_pin.reach.check_reach`, residual above ``tol``), the first pair that it can
    reach: the default radius (a circle, figure-eight or pointing target around the start tool
    position without ``--radius``) halved up to :data:`RADIUS_HALVINGS` times, and for each radius
    the start (``--start auto``) then the middle of the ranges and its bent variants
    (:func:`_bent_starts`) from the best conditioned. A chain of a few centimetres (a finger),
    a straight leg at the edge of its reach or an arm bent against its limits gets a reference
    it can follow; when none fits, one line says what to give. Given ``--radius`` or ``--start``,
    only the other one is fitted, and when that is not enough both stand as given (and with
    ``--allow-unreachable`` the defaults too); with ``--center``, a CSV reference or the paper's
    profile nothing is changed (``r``, the resolved settings, follows the changes).

    The test of reach is the one function a check before trial 1 of any reference can share:
    :func:`~ilc_pin.reach.check_reach`."""
    start, start_label, reference, label = chosen
    kind = r["reference"]
    around_start = (
        profile == "robot"  # the paper's runs keep the paper's settings
        and kind in ("circle", "figure8", "pointing")
        and centre_setting(s, profile, task, kind) == "start"
        and not (kind == "pointing" and s.get("target") is not None)  # a target given is the reference
    )
    adjust_radius = around_start and s["radius"] is None
    adjust_start = around_start and s["start"] == "auto"
    if not (adjust_radius or adjust_start):
        return chosen
    reach = check_reach(robot, task, reference, start, tol)
    if reach.ok:
        return chosen
    radius = float(r["radius"])
    radii = [radius / 2**k for k in range(RADIUS_HALVINGS + 1)] if adjust_radius else [radius]
    starts = [(start, start_label)]
    if adjust_start:
        mid, bent = _bent_starts(robot, limited)
        others = [(mid, "middle of each joint range")]
        others += [(q, _bent_label(f, "to keep the reference within reach")) for q, f in bent]
        others = [(q, text) for q, text in others if not np.allclose(q, start)]
        others.sort(key=lambda item: -conditioning(task, limited, item[0]))  # stable: ties keep their order
        starts += others
    for value in radii:
        for q, text in starts:
            trial = {**s, "radius": value}
            candidate = reference_from_settings(trial, defaults, profile, task, robot, q, {})[0]
            if not reaches_every_sample(robot, task, candidate[::4], q, tol):  # a quick look first
                continue
            if not check_reach(robot, task, candidate, q, tol).ok:
                continue
            candidate, label, _ = reference_from_settings(trial, defaults, profile, task, robot, q, r)
            if value != radius:
                label += f" (the default {radius:g} m is beyond the chain's reach)"
            return q, text, candidate, label
    if not (adjust_radius and adjust_start) or s.get("allow_unreachable"):  # the given ones stand
        return chosen
    raise ConfigurationError(
        f"the {kind} of radius {radius:g} m around the start tool position: {reach.unreachable.size} of "
        f"{len(reference)} samples are out of the reach of the chain to {robot.frame_name!r} from the start, "
        f"{start_label} (IK residual above --tol {tol:g}), and some from every other start --start auto "
        f"tries, at every radius down to {radii[-1]:g} m; give --radius, --start or --reference FILE (or "
        "--allow-unreachable)"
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
    r: dict[str, Any] = {"task": task.name, "start": to_jsonable(start), "start_from": start_label}
    reference, label, times, rates, retimer = timed_reference(s, defaults, profile, task, ik_robot, start, r)
    # a timed run learns with the servo's lifted model (the dynamic law), an untimed one by Eq. 14
    law = s["law"] or ("dynamic" if times is not None else "paper")
    if law == "dynamic" and times is None:
        raise ConfigurationError("--law dynamic is for a timed reference (--duration, or a reference with t)")
    # an identified model removes what it explains at once: those laws' default gain is 1
    gamma = s["gamma"] or ("1" if law in ("model", "dynamic") else defaults["gamma"])
    if s["gamma_schedule"] and s["gamma"]:
        raise ConfigurationError("give either --gamma or --gamma-schedule, not both")
    gain = make_schedule(s["gamma_schedule"]) if s["gamma_schedule"] else make_gain(gamma)
    r.update(
        gamma=gamma if not s["gamma_schedule"] else s["gamma_schedule"], gamma_schedule=s["gamma_schedule"]
    )
    servo = _servo(s, plant, times)
    gain.value(reference[:1], reference[:1], task.dim)  # a per-component gain of the wrong size fails now
    _check_task_fits(task, ik_robot, start, reference, r.get("normal"))
    max_trials = s["max_trials"] if s["max_trials"] is not None else defaults["max_trials"]
    tol = s["tol"] if s["tol"] is not None else defaults["tol"]
    metric = s["metric"] or defaults["metric"]
    if max_trials < 1:
        raise ConfigurationError(f"--max-trials must be >= 1, got {max_trials}")
    if not (math.isfinite(tol) and tol > 0):
        raise ConfigurationError(f"--tol must be a finite number > 0, got {tol}")
    chosen = (start, start_label, reference, label)
    fitted = fit_defaults_to_reach(s_start, defaults, profile, task, ik_robot, limited, chosen, r, tol)
    if fitted is not chosen:
        start, start_label, reference, label = fitted
        r.update(start=to_jsonable(start), start_from=start_label)
        if times is not None:  # the same times along the fitted circle: the re-timing follows it
            fit = {**s, "radius": r["radius"]}
            reference, _, times, rates, retimer = timed_reference(
                fit, defaults, profile, task, ik_robot, start, r
            )
        _check_task_fits(task, ik_robot, start, reference, r.get("normal"))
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
    from ..dynamics import parse_servo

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
