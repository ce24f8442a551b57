"""The flags ``ilc-pin run`` shares with ``ilc-pin study`` and the other commands: the robots
(the nominal model, the chain, its limits), the task and its reference, the stopping rule, where
meshes are found, which trials of a run."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

from ..errors import ConfigurationError
from ..norms import NORMS
from ..robots import EXAMPLE_ROBOTS

if TYPE_CHECKING:
    from ..robot import Robot
    from ..runs.experiment import Experiment

__all__ = [
    "METRIC_HELP",
    "add_package_dir_argument",
    "add_robot_arguments",
    "add_stopping_arguments",
    "add_task_arguments",
    "drawn_robots",
    "pick_trials",
]


def add_robot_arguments(parser: argparse.ArgumentParser, *, worn: bool = True) -> None:
    """The group "robots": ``--nominal``/``--robot``, ``--ee``, ``--lock``, ``--limits``,
    ``--no-limits``, ``--allow-wider-limits``, the rate limits of timed runs
    (``--velocity-limits``, ``--velocity-scale``, ``--acceleration-limits``), and with ``worn``
    the actual robot's ``--actual``/``--wear``."""
    g = parser.add_argument_group("robots")
    g.add_argument("--nominal", metavar="URDF", help="the model the IK uses (default: bundled planar_4link)")
    g.add_argument(
        "--robot", metavar="NAME", help=f"an example-robot-data arm as nominal: {', '.join(EXAMPLE_ROBOTS)}"
    )
    if worn:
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
        "--servo",
        metavar="HZ[,ZETA[,DELAY]]",
        help="timed runs: simulate the actual robot's dynamics under a joint servo of bandwidth HZ "
        "[Hz], damping ZETA (0.7) and command delay DELAY [s] (0)",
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
    g.add_argument(
        "--allow-wider-limits",
        action="store_true",
        default=None,
        help="let --limits and --velocity-limits widen the URDF's (refused otherwise: they may only "
        "narrow them), and --no-limits drive a real robot",
    )
    g.add_argument(
        "--velocity-limits",
        nargs="+",
        action="extend",
        metavar="JOINT=V",
        help="timed runs: override the URDF's joint velocity limits [rad/s or m/s]",
    )
    g.add_argument(
        "--velocity-scale", metavar="F", help="timed runs: use this fraction (0, 1] of the velocity limits"
    )
    g.add_argument(
        "--acceleration-limits",
        nargs="+",
        action="extend",
        metavar="JOINT=A",
        help="timed runs: joint acceleration limits [rad/s^2 or m/s^2] (URDF has none)",
    )


def add_task_arguments(parser: argparse.ArgumentParser) -> None:
    """The group "task and reference": ``--task``, ``--reference`` and its shape, ``--start``,
    and a timed reference's ``--duration`` and ``--rate``."""
    g = parser.add_argument_group("task and reference")
    g.add_argument("--task", choices=("xy", "position", "pose"), help="tracked coordinates (defaults below)")
    g.add_argument(
        "--reference",
        metavar="NAME|FILE.csv",
        help="figure8, circle, square, line, polyline, pointing, sweep (for calibrate), or a CSV with a "
        "header row",
    )
    g.add_argument("--center", metavar="X,Y[,Z]|start|paper", help="centre of figure8/circle [m]")
    g.add_argument("--radius", metavar="R", help="circle radius / figure-eight half-width [m]")
    g.add_argument("--size", metavar="L", help="square side / line length [m] (default 0.1)")
    g.add_argument(
        "--points",
        metavar="'X,Y[,Z];...'",
        help="polyline vertices [m], relative to --center (the start tool)",
    )
    g.add_argument("--samples", metavar="N", help="samples of figure8/circle (default 61 / 100)")
    g.add_argument("--normal", choices=("x", "y", "z"), help="world axis normal to the figure's plane (z)")
    g.add_argument(
        "--target", metavar="X,Y[,Z[,QX,QY,QZ,QW]]", help="pointing target (default: start + R along x)"
    )
    g.add_argument("--start", metavar="auto|paper|Q1,Q2,...", help="start configuration and IK rest posture")
    g.add_argument(
        "--duration",
        metavar="S|auto",
        help="a timed reference: one pass in S seconds, rest to rest (quintic law); auto: the shortest "
        "within the joint velocity and acceleration limits",
    )
    g.add_argument("--rate", metavar="HZ", help="samples per second of a timed reference (default 100)")
    g.add_argument(
        "--hold",
        metavar="S",
        help="a timed reference rests S seconds at its end (the robot settles there: a lagging servo's last "
        "samples learn better)",
    )


METRIC_HELP = (
    "stopping norm of e(j) = y_ref(j) (-) y(j) in task units (m; the pose task: a twist, m and rad "
    "summed in one norm): max = max_j ||e(j)|| [m] (default), rms = sqrt(mean_j ||e(j)||^2) [m], "
    "eq15 = mean_j ||e(j)||^2 [m^2], table1 = mean_j sum_k |e_k(j)| [m]"
)
"""What ``--metric`` and ``--tol`` measure (the trial table shows mm and mrad instead)."""


def add_stopping_arguments(group) -> None:
    """``--max-trials``, ``--tol``, ``--metric`` into ``group`` (an argument group)."""
    group.add_argument("--max-trials", metavar="N", help="trial cap, counting resumed trials (default 20)")
    group.add_argument(
        "--tol", metavar="E", help="stop when the metric is below E, in its unit (see --metric; default 1e-6)"
    )
    group.add_argument("--metric", choices=tuple(NORMS), help=METRIC_HELP)


def add_package_dir_argument(group) -> None:
    """``--package-dir DIR`` (repeatable) into ``group``."""
    group.add_argument(
        "--package-dir",
        action="append",
        metavar="DIR",
        help="a folder holding the packages of package://NAME/... mesh URIs (the folder NAME is in DIR), "
        "for the viewer and the replay; repeatable; ROS_PACKAGE_PATH is searched too",
    )


def drawn_robots(exp: Experiment, package_dirs: Sequence[str] | None) -> tuple[Robot, Robot | None]:
    """``(robot drawn, nominal ghost or None)`` of a run: the actual robot (a real robot's runs:
    the nominal model, at the commanded joints) and, when it differs from it, the nominal, both
    looking for meshes in ``package_dirs`` too."""
    extra = tuple(str(d) for d in package_dirs or ())

    def found(robot: Robot) -> Robot:
        return dataclasses.replace(robot, package_dirs=tuple(robot.package_dirs) + extra) if extra else robot

    if exp.external:  # the robot is real: what is known of it is the nominal model
        return found(exp.nominal), None
    nominal = exp.nominal if exp.actual_urdf != exp.nominal_urdf else None
    return found(exp.actual), None if nominal is None else found(nominal)


def pick_trials(trials: Sequence, spec: str, flag: str = "--trials") -> list:
    """The trials ``spec`` names: ``all``, or their numbers such as ``1,3``."""
    if spec.strip().lower() == "all":
        return list(trials)
    try:
        wanted = [int(v) for v in spec.split(",")]
    except ValueError:
        raise ConfigurationError(f"{flag} {spec!r}: expected all or trial numbers such as 1,3") from None
    have = {t.index: t for t in trials}
    missing = [k for k in wanted if k not in have]
    if missing:
        raise ConfigurationError(
            f"{flag}: the run has no trial {', '.join(map(str, missing))} (it has 1..{len(trials)})"
        )
    return [have[k] for k in wanted]
