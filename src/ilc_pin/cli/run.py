"""``ilc-pin run``: learn the joint trajectory that makes the actual robot track a reference.

The IK runs on the nominal model (``--nominal URDF`` or ``--robot NAME``); the trials execute on
the actual robot (``--actual URDF``, or the nominal worn by ``--wear SPEC``). Settings come from
the defaults, then ``--config FILE.toml``, then the flags. Two sets of defaults:

================  ===============================  ========================================
setting           no robot given (paper, Ex. 2)    ``--nominal`` or ``--robot`` given
================  ===============================  ========================================
robots            bundled planar_4link nominal /   the nominal; actual = nominal unless
                  worn, Eq. 23 limits              ``--actual`` / ``--wear``
task              xy                               pose
reference         figure8: Eq. 24 at half size,    circle: radius 0.05 m around the start
                  centre (1.25, 3.0) m, 61         tool position, normal z, 100 samples,
                  samples                          orientation fixed at the start's
start             ``paper``: 1e-3 rad per joint    ``auto``: the example robot's home
                                                   posture, else the middle of each range
gamma             0.9                              1
================  ===============================  ========================================

Always: stop when ``max_j ||e(j)||`` (``--metric max``) is below 1e-6 or after 20 trials. The
start configuration seeds trial 1's IK and is the rest posture of the IK's cost (Eq. 9).

Exit codes: 0 converged, 1 stopped without converging (trial cap or divergence; the reason is
printed), 2 bad input (nothing written), 130 interrupted by SIGINT (Ctrl-C) or SIGTERM (finished
trials kept; ``--resume``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import signal
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..bundled import bundled_urdf
from ..errors import ConfigurationError, InvalidReference, OutputError
from ..files import to_jsonable
from ..ik import IKSolver
from ..ilc import Gain, ILCResult, TrialRecord, make_gain, run_ilc
from ..norms import NORMS
from ..plant import KinematicPlant
from ..robot import Robot, load_robot, parse_limit_overrides
from ..robots import EXAMPLE_ROBOTS, example_robot_dir
from ..runs.directory import (
    ACTUAL_FILE,
    REFERENCE_FILE,
    THETA_FILE,
    RunDirectory,
    check_writable,
    csv_text,
    package_versions,
    sha256_bytes,
    sha256_file,
)
from ..runs.progress import TrialProgress
from ..runs.settings import KEYS, REFERENCE_NAMES, load_config, merge, normalise
from ..runs.table import TrialTable
from ..task import Task, make_task, se3_to_pose
from ..trajectory import (
    DEFAULT_FIGURE8_CENTER,
    DEFAULT_FIGURE8_SCALE,
    circle,
    figure_eight,
    load_reference_csv,
    minimum_jerk_phase,
    pointing,
)
from ..wear import parse_wear_spec, wear_urdf

__all__ = ["HELP", "add_arguments", "run"]

HELP = "learn a joint trajectory for any robot: URDFs or example-robot-data arms, worn models, run dirs"

HOME: dict[str, tuple[float, ...]] = {
    "panda": (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    "ur5": (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
    "ur10": (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
    "talos_arm": (1.5, -1.0, -1.6, 0.1, 0.5, 0.2),
}
"""Start postures ``--start auto`` uses for the example robots [rad]: bent, away from limits
and singularities (smallest singular value of the tool Jacobian >= 0.12)."""

PAPER_START = 1e-3
"""The paper's rest posture of Eq. 9 [rad], ``--start paper``."""

DEFAULTS_PAPER = {"task": "xy", "reference": "figure8", "start": "paper", "gamma": "0.9"}
DEFAULTS_ROBOT = {"task": "pose", "reference": "circle", "start": "auto", "gamma": "1"}
DEFAULTS_COMMON = {"metric": "max", "tol": 1e-6, "max_trials": 20, "normal": "z", "no_limits": False}
SAMPLES = {"figure8": 61, "circle": 100, "pointing": 1}
RADIUS_3D = 0.05
"""Default size [m] of the circle / figure-eight around the start tool position."""

_PER_INVOCATION = ("out", "viz", "viz_url", "no_ghost", "html", "plots")
"""Settings that belong to one invocation: not taken over from run.json by ``--resume``."""


# ---------------------------------------------------------------------------- arguments
def _flag(key: str) -> str:
    return "--" + key.replace("_", "-")


EPILOG = """\
defaults                  no robot given (paper, Ex. 2)           --nominal / --robot given
  robots                  bundled planar_4link nominal / worn     actual = nominal unless --actual/--wear
  --task                  xy                                      pose
  --reference             figure8: Eq. 24 half size at (1.25, 3)  circle, r 0.05 m around the start tool
  --start                 paper (1e-3 rad)                        auto (home posture / middle of ranges)
  --gamma                 0.9                                     1
  always                  --metric max --tol 1e-6 --max-trials 20

exit codes: 0 converged, 1 not converged (reason printed), 2 bad input, 130 interrupted
(finished trials are kept; continue with --resume DIR)
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    g = parser.add_argument_group("robots")
    g.add_argument("--nominal", metavar="URDF", help="the model the IK uses (default: bundled planar_4link)")
    g.add_argument(
        "--robot", metavar="NAME", help=f"an example-robot-data arm as nominal: {', '.join(EXAMPLE_ROBOTS)}"
    )
    g.add_argument(
        "--actual", metavar="URDF", help="the robot the trials run on (same joints as the nominal)"
    )
    g.add_argument(
        "--wear",
        metavar="SPEC",
        help="actual = nominal worn by SPEC, written like 'ilc-pin wear' flags, in quotes: "
        "--wear '--scale joint3=1.02 --offset joint6=0,0,0.003'",
    )
    g.add_argument(
        "--ee", metavar="FRAME", help="end-effector frame (see 'ilc-pin info'); default: the last frame"
    )
    g.add_argument(
        "--lock", nargs="+", action="extend", metavar="JOINT=VALUE", help="remove joints, fixed at VALUE"
    )
    g.add_argument(
        "--limits",
        nargs="+",
        action="extend",
        metavar="JOINT=LO:HI",
        help="override URDF joint limits [rad or m]",
    )
    g.add_argument(
        "--no-limits", action="store_true", default=None, help="do not enforce joint limits in the IK"
    )

    g = parser.add_argument_group("task and reference")
    g.add_argument("--task", choices=("xy", "position", "pose"), help="tracked coordinates (defaults below)")
    g.add_argument(
        "--reference", metavar="NAME|FILE.csv", help="figure8, circle, pointing, or a CSV with a header row"
    )
    g.add_argument("--center", metavar="X,Y[,Z]|start|paper", help="centre of figure8/circle [m]")
    g.add_argument("--radius", metavar="R", help="circle radius / figure-eight half-width [m]")
    g.add_argument("--samples", metavar="N", help="samples of figure8/circle (default 61 / 100)")
    g.add_argument("--normal", choices=("x", "y", "z"), help="world axis normal to the figure's plane (z)")
    g.add_argument(
        "--target", metavar="X,Y[,Z[,QX,QY,QZ,QW]]", help="pointing target (default: start + R along x)"
    )
    g.add_argument("--start", metavar="auto|paper|Q1,Q2,...", help="start configuration and IK rest posture")

    g = parser.add_argument_group("learning")
    g.add_argument(
        "--gamma", metavar="G|paper", help="learning gain: a number, per-component list, or 'paper'"
    )
    g.add_argument("--max-trials", metavar="N", help="trial cap, counting resumed trials (default 20)")
    g.add_argument("--tol", metavar="E", help="stop when the metric is below E (default 1e-6)")
    g.add_argument("--metric", choices=tuple(NORMS), help="stopping norm (default: max = max_j ||e(j)||)")

    g = parser.add_argument_group("output")
    g.add_argument("--out", metavar="DIR", help="run directory to create (default: runs/<date-time>)")
    g.add_argument("--resume", metavar="DIR", help="continue the run in DIR after its last finished trial")
    g.add_argument("--config", metavar="FILE.toml", help="settings file; flags override it")

    g = parser.add_argument_group("viewer")
    g.add_argument("--viz", action="store_true", default=None, help="live MeshCat viewer on 127.0.0.1")
    g.add_argument("--viz-url", metavar="URL", help="attach to a running meshcat-server (its zmq URL)")
    g.add_argument("--no-ghost", action="store_true", default=None, help="viewer: hide the nominal model")
    g.add_argument("--html", metavar="FILE", help="write a self-contained replay of the trials")
    g.add_argument("--plots", metavar="DIR", help="write error and joint plots of the run")


def _flag_settings(args: argparse.Namespace) -> dict[str, Any]:
    return {key: normalise(key, getattr(args, key, None)) for key in KEYS}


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
        nominal = nominal.with_limits(limits)

    actual_xml = None
    if s["wear"]:
        spec_w = parse_wear_spec(s["wear"])
        if spec_w.empty:
            raise ConfigurationError(
                f"--wear {s['wear']!r} changes nothing; give --scale, --offset or --random"
            )
        worn = wear_urdf(nominal_path, spec_w, absolute_meshes=True)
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


def _start(s: dict[str, Any], robot: Robot, limited: Robot) -> tuple[np.ndarray, str]:
    """The start configuration and how it was chosen; ``limited`` has the URDF(/overridden) bounds."""
    value = s["start"]
    if value == "paper":
        return robot.clip(np.full(robot.nq, PAPER_START)), f"paper ({PAPER_START} rad per joint)"
    if value == "auto":
        if (
            s["robot"] in HOME
            and len(HOME[s["robot"]]) == robot.nq
            and limited.within_bounds(HOME[s["robot"]])
        ):
            return np.array(HOME[s["robot"]], dtype=float), f"{s['robot']} home posture"
        lo, hi = limited.lower, limited.upper
        mid = np.where(np.isfinite(lo) & np.isfinite(hi), (lo + hi) / 2, np.where(np.isfinite(lo), lo, 0.0))
        mid = np.where(~np.isfinite(lo) & np.isfinite(hi), hi, mid)
        return robot.clip(mid), "middle of each joint range"
    q = np.asarray(value, dtype=float)
    if q.shape != (robot.nq,):
        raise ConfigurationError(
            f"--start needs {robot.nq} values ({', '.join(robot.joint_names)}), got {len(q)}"
        )
    for name, v, lo, hi in zip(robot.joint_names, q, robot.lower, robot.upper, strict=True):
        if not lo <= v <= hi:
            raise ConfigurationError(f"--start: joint {name} = {v} is outside its limits [{lo}, {hi}]")
    return q, "given"


def _plane_axes(normal: str) -> tuple[int, int]:
    return {"z": (0, 1), "y": (2, 0), "x": (1, 2)}[normal]


def _reference(
    s: dict[str, Any], profile: str, task: Task, nominal: Robot, start: np.ndarray, r: dict[str, Any]
) -> tuple[np.ndarray, str]:
    """The reference samples (N, task.size) and a one-line description; fills ``r`` (resolved)."""
    kind = s["reference"] or (DEFAULTS_PAPER if profile == "paper" else DEFAULTS_ROBOT)["reference"]
    r["reference"] = kind
    tool = nominal.placement(start)
    pose0 = se3_to_pose(tool)  # (7,)
    if kind not in REFERENCE_NAMES:
        samples, _ = load_reference_csv(kind, task, min_rows=2)
        return samples, f"{kind} ({len(samples)} samples)"
    normal = s["normal"] or DEFAULTS_COMMON["normal"]
    paper_default = profile == "paper" and task.name == "xy" and kind == "figure8"
    center = s["center"] or ("paper" if paper_default else "start")
    if center == "paper":
        if task.name != "xy" or kind != "figure8":
            raise ConfigurationError(
                "--center paper is the xy figure-eight's (1.25, 3.0) m; give X,Y[,Z] or start"
            )
        c = np.array([*DEFAULT_FIGURE8_CENTER, 0.0])
    elif center == "start":
        c = tool.translation.copy()
    else:
        need = 2 if task.name == "xy" else 3
        if len(center) != need:
            raise ConfigurationError(
                f"--center needs {need} numbers for the {task.name} task, got {len(center)}"
            )
        c = np.array([*center, 0.0][:3], dtype=float)
    radius = (
        s["radius"]
        if s["radius"] is not None
        else (DEFAULT_FIGURE8_SCALE if center == "paper" else RADIUS_3D)
    )
    if not (math.isfinite(radius) and radius > 0):
        raise InvalidReference(f"--radius must be a finite number > 0 [m], got {radius}")
    n = s["samples"] if s["samples"] is not None else SAMPLES[kind]
    r.update(center=to_jsonable(c[: 2 if task.name == "xy" else 3]), radius=radius, normal=normal)
    if task.name == "xy" and normal != "z" and kind != "pointing":
        raise ConfigurationError(
            f"the xy task draws in the plane normal to z; --normal {normal} needs a 3-D task"
        )
    quat = pose0[3:]
    where = (
        "around the start tool position" if center == "start" else f"centred at {np.round(c, 4).tolist()} m"
    )
    if kind == "pointing":
        r["samples"] = 1
        if s["target"] is not None:
            target = np.asarray(s["target"], dtype=float)
            if task.name == "pose" and len(target) == 3:
                target = np.concatenate([target, quat])
            if len(target) != task.size:
                raise ConfigurationError(
                    f"--target needs {task.size} numbers ({', '.join(task.columns)}) for the {task.name} task"
                    + (" or 3 (position, start orientation)" if task.name == "pose" else "")
                )
        else:
            target = np.concatenate([tool.translation + [radius, 0.0, 0.0], quat])[: task.size]
            if task.name == "xy":
                target = target[:2]
        r["target"] = to_jsonable(target)
        return task.validate(pointing(target)), f"pointing at {np.round(target, 4).tolist()}"
    if n < 2:
        raise InvalidReference(f"--samples must be >= 2 for {kind}, got {n}")
    r["samples"] = n
    u, v = _plane_axes(normal)
    if kind == "circle":
        pts = circle(c, radius, n, normal)
        label = f"circle of {n} samples, radius {radius:g} m {where}, normal {normal}"
    else:
        alpha = minimum_jerk_phase(n - 1)
        if task.name == "xy":
            pts = np.column_stack([np.zeros(n), np.zeros(n), np.zeros(n)])
            pts[:, :2] = figure_eight(radius, (c[0], c[1]), n - 1)
        else:
            pts = np.tile(c, (n, 1))
            pts[:, u] += radius * np.sin(2 * alpha)
            pts[:, v] += radius * np.sin(alpha + math.pi / 2)
        label = f"figure-eight (Eq. 24) of {n} samples, half-width {radius:g} m {where}, normal {normal}"
    if task.name == "xy":
        samples = pts[:, :2]
    elif task.name == "position":
        samples = pts
    else:
        samples = np.hstack([pts, np.tile(quat, (n, 1))])
        label += ", orientation fixed at the start tool orientation"
    return task.validate(samples), label


def build_experiment(settings: dict[str, Any], tmp: Path) -> Experiment:
    """Validate every setting and load everything; raises an :class:`IlcPinError` on bad input."""
    s = dict(settings)
    profile = "robot" if (s["nominal"] or s["robot"]) else "paper"
    defaults = {**DEFAULTS_COMMON, **(DEFAULTS_PAPER if profile == "paper" else DEFAULTS_ROBOT)}
    nominal, actual, nominal_path, actual_path, actual_xml = _load_models(s, profile, tmp)
    limited = nominal
    ik_robot = nominal.without_limits() if s["no_limits"] else nominal
    task = make_task(s["task"] or defaults["task"])
    s_start = {**s, "start": s["start"] or defaults["start"]}
    start, start_label = _start(s_start, ik_robot, limited)
    gamma = s["gamma"] or defaults["gamma"]
    gain = make_gain(gamma)
    r: dict[str, Any] = {
        "task": task.name,
        "start": to_jsonable(start),
        "start_from": start_label,
        "gamma": gamma,
    }
    reference, label = _reference(s, profile, task, ik_robot, start, r)
    gain.value(reference[:1], reference[:1], task.dim)  # a per-component gain of the wrong size fails now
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
    )


# ---------------------------------------------------------------------------- output
def _check_output_file(flag: str, path: str) -> None:
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{flag} {p}: is a directory; give a file name")
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{flag} {p}: {parent} is not a directory")


def _default_out() -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / stamp
    out, k = base, 2
    while out.exists():
        out, k = base.with_name(f"{stamp}-{k}"), k + 1
    return out.absolute()


def _robot_entry(robot: Robot, urdf: Path, sha: str) -> dict[str, Any]:
    return {
        "name": robot.name,
        "urdf": str(urdf),
        "sha256": sha,
        "package_dirs": list(robot.package_dirs),
        "joints": robot.joint_names,
        "ee": robot.frame_name,
        "lock": dict(robot.locked),
        "lower": robot.lower,
        "upper": robot.upper,
    }


def _manifest(exp: Experiment, out: Path) -> dict[str, Any]:
    identity = exp.identity
    actual_urdf = out / "actual.urdf" if exp.actual_xml is not None else exp.actual_urdf
    settings = {k: v for k, v in exp.settings.items() if k not in _PER_INVOCATION[1:]}
    settings["out"] = str(out)
    return to_jsonable(
        {
            "settings": settings,
            "resolved": exp.resolved,
            "identity": identity,
            "robots": {
                "nominal": _robot_entry(exp.nominal, exp.nominal_urdf, identity["nominal_sha256"]),
                "actual": _robot_entry(exp.actual, actual_urdf, identity["actual_sha256"]),
            },
            "reference": {
                "label": exp.reference_label,
                "task": exp.task.name,
                "columns": list(exp.task.columns),
                "samples": len(exp.reference),
                "file": REFERENCE_FILE,
                "sha256": identity["reference_sha256"],
            },
            "versions": package_versions(),
        }
    )


def _short(value: Any, width: int = 60) -> str:
    text = str(value)
    return text if len(text) <= width else text[:width] + "..."


def _differences(stored: dict[str, Any], now: dict[str, Any]) -> list[str]:
    out = []
    for key in sorted(set(stored) | set(now)):
        a, b = stored.get(key), now.get(key)
        if a != b:
            out.append(f"{key}: stored {_short(a)}, now {_short(b)}")
    return out


def _compose(observers: Sequence[Callable[[TrialRecord], None]]) -> Callable[[TrialRecord], None]:
    def observe(record: TrialRecord) -> None:
        for observer in observers:
            observer(record)

    return observe


class _Guarded:
    """An optional observer (the viewer): its first failure is reported and it is dropped."""

    def __init__(self, observer: Callable[[TrialRecord], None], name: str):
        self.observer, self.name, self.failed = observer, name, False

    def __call__(self, record: TrialRecord) -> None:
        if self.failed:
            return
        try:
            self.observer(record)
        except Exception as exc:  # noqa: BLE001 - a viewer must never stop the learning
            self.failed = True
            print(f"ilc-pin: warning: {self.name} failed ({exc}); continuing without it", file=sys.stderr)


def _open_viewer(exp: Experiment, s: dict[str, Any]):
    _require("viz", "--viz")
    from ..viz import LiveViewer

    nominal = exp.nominal if exp.actual_urdf != exp.nominal_urdf else None
    return LiveViewer(
        exp.actual,
        exp.task,
        exp.reference,
        nominal=nominal,
        url=s["viz_url"],
        ghost=not s["no_ghost"],
    )


def _require(module: str, flag: str) -> None:
    """Fail before the run (exit 2) when the optional module behind ``flag`` cannot be imported."""
    import importlib

    try:
        importlib.import_module(f"ilc_pin.{module}")
    except ImportError as exc:
        raise ConfigurationError(f"{flag} needs ilc_pin.{module}, which cannot be imported ({exc})") from None


def _sigterm(signum, frame):  # pragma: no cover - exercised by the subprocess test
    raise KeyboardInterrupt


_METRIC_NAMES = {
    "max": "max error max_j ||e(j)||",
    "eq15": "Eq. 15 norm",
    "table1": "mean L1 norm (Table 1)",
    "rms": "RMS error",
}


def _describe(exp: Experiment, out: Path, resuming: bool) -> None:
    nom, act = exp.nominal, exp.actual
    print(f"nominal: {nom.name} ({exp.nominal_urdf}), {nom.nq} joints, end-effector {nom.frame_name!r}")
    if exp.actual_xml is not None:
        print(f"actual:  {act.name}, the nominal worn by --wear {exp.settings['wear']}")
    elif exp.actual_urdf == exp.nominal_urdf:
        print("actual:  the nominal itself (no --actual or --wear: no modelling error to learn)")
    else:
        print(f"actual:  {act.name} ({exp.actual_urdf})")
    if exp.settings["no_limits"]:
        limits = "not enforced (--no-limits)"
    else:
        bounded = int(np.count_nonzero(np.isfinite(nom.lower) | np.isfinite(nom.upper)))
        limits = f"{bounded} of {nom.nq} joints bounded (URDF" + (
            ", --limits overrides)" if exp.settings["limits"] else ")"
        )
    print(f"limits:  {limits}; locked: {', '.join(f'{k}={v:g}' for k, v in nom.locked.items()) or 'none'}")
    print(f"task:    {exp.task.name}; reference: {exp.reference_label}")
    print(f"start:   {exp.resolved['start_from']}: {np.round(exp.start, 4).tolist()}")
    metric = _METRIC_NAMES.get(exp.metric, exp.metric)
    print(
        f"learn:   gamma {exp.resolved['gamma']}; stop when the {metric} < {exp.tol:g} or after "
        f"{exp.max_trials} trials"
    )
    print(f"{'resume' if resuming else 'run dir'}: {out}", flush=True)


def _singularity_warning(exp: Experiment) -> None:
    _, jac = exp.task.residual(exp.nominal, exp.start, exp.task.measure(exp.nominal, exp.start))
    sigma = np.linalg.svd(jac, compute_uv=False)
    if sigma.size and sigma[-1] < 1e-3 and jac.shape[0] <= jac.shape[1]:
        print(
            f"ilc-pin: warning: the start configuration is near a singularity (smallest singular value "
            f"{sigma[-1]:.1e}); choose another with --start",
            file=sys.stderr,
        )


def run(args: argparse.Namespace) -> int:
    flags = _flag_settings(args)
    file_layer = load_config(args.config) if args.config else {}
    rundir: RunDirectory | None = None
    history: list[TrialRecord] = []
    if args.resume:
        if flags["out"]:
            raise ConfigurationError("--resume continues in its own directory; drop --out")
        rundir = RunDirectory.open(args.resume)
        stored = {
            k: v
            for k, v in rundir.manifest.get("settings", {}).items()
            if k in KEYS and k not in _PER_INVOCATION
        }
        settings = merge(stored, file_layer, flags)
    else:
        settings = merge(file_layer, flags)
    with tempfile.TemporaryDirectory(prefix="ilc-pin-") as tmp:
        exp = build_experiment(settings, Path(tmp))
        if settings["html"]:
            _check_output_file("--html", settings["html"])
            _require("viz", "--html")
        if settings["plots"]:
            _require("viz.plots", "--plots")
            check_plots = Path(settings["plots"])
            if check_plots.exists() and not check_plots.is_dir():
                raise OutputError(f"--plots {check_plots}: exists and is not a directory")
            _check_output_file("--plots", str(check_plots / "x"))
        if rundir is not None:
            diff = _differences(rundir.manifest.get("identity", {}), exp.identity)
            if diff:
                raise ConfigurationError(
                    f"--resume {rundir.path}: settings differ from the stored run ({'; '.join(diff)})"
                )
            history = rundir.trials()
            n, nq = len(exp.reference), exp.nominal.nq
            for t in history:
                if t.theta.shape != (n, nq) or t.y_des.shape != (n, exp.task.size):
                    raise ConfigurationError(
                        f"--resume {rundir.path}: trial {t.index} does not fit this run's shapes"
                    )
                if exp.metric not in t.norms:
                    raise ConfigurationError(
                        f"--resume {rundir.path}: trial {t.index} has no {exp.metric} norm"
                    )
                t.norms["metric"] = t.norms[exp.metric]  # --metric may differ from the stored run's
            out = rundir.path
        else:
            out = check_writable(settings["out"]) if settings["out"] else _default_out()
        viewer = None
        try:
            old_handler = signal.signal(signal.SIGTERM, _sigterm)
        except ValueError:  # not the main thread
            old_handler = None
        try:
            if settings["viz"] or settings["viz_url"]:
                viewer = _open_viewer(exp, settings)
                print(f"viewer:  {viewer.url}", flush=True)
            manifest = _manifest(exp, out)
            if rundir is None:
                files = {REFERENCE_FILE: csv_text(exp.task.columns, exp.reference).encode()}
                if exp.actual_xml is not None:
                    files[ACTUAL_FILE] = exp.actual_xml
                rundir = RunDirectory.create(out, manifest, files)
            else:
                resumed = [
                    *rundir.manifest.get("resumed", []),
                    _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                ]
                rundir.manifest.update(
                    {k: manifest[k] for k in ("settings", "resolved", "versions")}, resumed=resumed
                )
                rundir.resume(history)  # stale temporaries of a kill removed, run.json and CSV caught up
            try:
                result = _learn(
                    exp, rundir, history, viewer, resuming=bool(history) or args.resume is not None
                )
            except KeyboardInterrupt:
                done = rundir.interrupted()
                print(
                    f"ilc-pin: stopped; {done} finished trials kept in {out}; continue with: "
                    f"ilc-pin run --resume {out}",
                    file=sys.stderr,
                )
                raise
            rundir.finish(result)
        finally:
            if old_handler is not None:
                signal.signal(signal.SIGTERM, old_handler)
            if viewer is not None:
                viewer.close()
        _extras(exp, settings, result.trials)
    print(f"{result.status}: {result.reason}; limit violations: {result.violations}")
    if result.trials:
        print(
            f"learnt joint trajectory: {out / THETA_FILE} "
            f"({len(exp.reference)} samples x {exp.nominal.nq} joints)"
        )
    if not result.converged:
        print(f"not converged ({result.status}): {result.reason}", file=sys.stderr)
    return 0 if result.converged else 1


def _learn(
    exp: Experiment, rundir: RunDirectory, history: list[TrialRecord], viewer: Any, resuming: bool
) -> ILCResult:
    """Describe the run, show the resumed trials again, and run the trials (each one saved)."""
    _describe(exp, rundir.path, resuming=resuming)
    _singularity_warning(exp)
    table = TrialTable()
    observers: list[Callable[[TrialRecord], None]] = [rundir, table]
    if viewer is not None:
        observers.append(_Guarded(viewer, "viewer"))
    for record in history:  # the resumed trials, shown again (not written again)
        for observer in observers[1:]:
            observer(record)
    return run_ilc(
        IKSolver(exp.nominal, exp.task, theta_rest=exp.start),
        KinematicPlant(exp.actual, exp.task),
        exp.reference,
        exp.gain,
        tol=exp.tol,
        max_trials=exp.max_trials,
        metric=exp.metric,
        theta0=exp.start,
        history=history,
        observer=_compose(observers),
        progress=TrialProgress(first_trial=len(history) + 1),
    )


def _extras(exp: Experiment, s: dict[str, Any], trials: list[TrialRecord]) -> None:
    nominal = exp.nominal if exp.actual_urdf != exp.nominal_urdf else None
    if s["html"] and trials:
        from ..viz import write_replay_html

        path = write_replay_html(
            Path(s["html"]), exp.actual, exp.task, exp.reference, trials, nominal=nominal
        )
        print(f"replay:  {path}")
    if s["plots"] and trials:
        from ..viz.plots import write_run_plots

        paths = write_run_plots(Path(s["plots"]), trials, exp.reference, exp.task, exp.actual)
        print(f"plots:   {', '.join(str(p) for p in paths)}")
