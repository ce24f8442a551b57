"""``ilc-pin sim-robot COMMAND.csv MEASURED.csv --urdf WORN.urdf --ee FRAME`` (or ``--robot NAME``):
a stand-in robot.

Implements the ``--plant-cmd`` protocol (``ilc-pin run --plant-cmd 'ilc-pin sim-robot ... {command}
{measured}'``) and the files of the manual loop: reads the joints to execute (a header naming
the chain's joints, one row per sample), adds each ``--zero-offset JOINT=RAD`` (an encoder
offset: the joint turns to the command plus the offset), measures the tool frame of ``--urdf``
in the task's coordinates, adds Gaussian tracker noise (``--noise`` [m per coordinate, rad for
orientation]), leaves samples out as occluded with probability ``--drop`` (empty rows), and writes
the measurement file atomically, and says what it wrote. Seeded: trial ``k`` (read from the
command file's name ``trial_k.csv``) draws from ``(--seed, k)``. ``--robot NAME`` stands for an
example-robot-data arm instead of ``--urdf`` (with its default tool frame).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ConfigurationError
from ..files import write_text_atomic
from ..robot import load_robot
from ..robots import EXAMPLE_ROBOTS
from ..runs.measurements import read_command
from ..task import PoseTask, make_task, pose_to_se3, se3_to_pose

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("command", metavar="COMMAND.csv", help="the joints to execute")
    parser.add_argument("measured", metavar="MEASURED.csv", help="where to write the measured tool samples")
    parser.add_argument("--urdf", metavar="WORN.urdf", help="the robot (its true kinematics)")
    parser.add_argument(
        "--robot",
        metavar="NAME",
        help="an example-robot-data arm instead of --urdf (its default tool frame and locks): "
        + ", ".join(EXAMPLE_ROBOTS),
    )
    parser.add_argument("--ee", metavar="FRAME", help="the measured tool frame (required with --urdf)")
    parser.add_argument("--task", choices=("xy", "position", "pose"), default="pose", help="what is measured")
    parser.add_argument("--lock", nargs="+", action="extend", metavar="JOINT=VALUE", help="locked joints")
    parser.add_argument(
        "--zero-offset",
        action="append",
        default=[],
        metavar="JOINT=RAD",
        help="an encoder offset; repeatable",
    )
    parser.add_argument("--noise", type=float, default=0.0, metavar="SIGMA", help="tracker noise [m, rad]")
    parser.add_argument("--drop", type=float, default=0.0, metavar="P", help="share of samples not measured")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise and the drops")


def _pairs(items, flag: str) -> dict[str, float]:
    out = {}
    for item in items or ():
        joint, sep, value = item.partition("=")
        try:
            if not sep or not joint:
                raise ValueError
            out[joint] = float(value)
        except ValueError:
            raise ConfigurationError(f"{flag} {item!r}: expected JOINT=NUMBER") from None
    return out


def run(args: argparse.Namespace) -> int:
    if not (np.isfinite(args.noise) and args.noise >= 0) or not 0 <= args.drop < 1:
        raise ConfigurationError("--noise must be >= 0 and --drop in [0, 1)")
    robot = _robot(args)
    task = make_task(args.task)
    theta = read_command(args.command, robot.joint_names)
    offsets = _pairs(args.zero_offset, "--zero-offset")
    for joint, value in offsets.items():
        if joint not in robot.joint_names:
            raise ConfigurationError(
                f"--zero-offset: unknown joint {joint!r}; joints: {', '.join(robot.joint_names)}"
            )
        theta[:, robot.joint_names.index(joint)] += value
    found = re.search(r"(\d+)", Path(args.command).stem)
    rng = np.random.default_rng((args.seed, int(found.group(1)) if found else 0))
    y = np.array([task.measure(robot, q) for q in theta])
    if args.noise:
        if isinstance(task, PoseTask):
            y = np.array([se3_to_pose(pose_to_se3(s) * pin.exp6(rng.normal(0, args.noise, 6))) for s in y])
        else:
            y = y + rng.normal(0.0, args.noise, y.shape)
    dropped = rng.random(len(y)) < args.drop
    lines = [",".join(task.columns)]
    for row, drop in zip(y, dropped, strict=True):
        lines.append("," * (task.size - 1) if drop else ",".join(repr(float(v)) for v in row))
    written = write_text_atomic(args.measured, "\n".join(lines) + "\n")
    offsets_text = ", ".join(f"{j} {1e3 * v:+.3f} mrad" for j, v in offsets.items()) or "none"
    measured = f"{len(y) - int(dropped.sum())} of {len(y)} samples of {robot.frame_name!r} ({task.name})"
    print(
        f"wrote {written}: {measured} measured on {robot.name}, encoder offsets {offsets_text}, "
        f"noise {args.noise:g}, seed {args.seed}"
    )
    return 0


def _robot(args: argparse.Namespace):
    """The stand-in's robot: ``--urdf`` with ``--ee``, or ``--robot NAME`` (its tool frame and
    locks unless ``--ee`` and ``--lock`` say otherwise)."""
    lock = _pairs(args.lock, "--lock")
    if (args.urdf is None) == (args.robot is None):
        raise ConfigurationError("give the robot as --urdf WORN.urdf or as --robot NAME (one of them)")
    if args.robot is not None:
        from ..robots import load_example_robot

        return load_example_robot(args.robot, args.ee, lock=lock or None)
    if args.ee is None:
        raise ConfigurationError("--urdf needs --ee FRAME, the measured tool frame (see 'ilc-pin info')")
    return load_robot(args.urdf, args.ee, lock=lock)
