"""``ilc-pin sim-robot COMMAND.csv MEASURED.csv --urdf WORN.urdf --ee FRAME`` (or ``--robot NAME``):
a stand-in robot.

Implements the ``--plant-cmd`` protocol (``ilc-pin run --plant-cmd 'ilc-pin sim-robot ... {command}
{measured}'``) and the files of the manual loop: reads the joints to execute (a header naming
the chain's joints, one row per sample; a timed trial's ``t`` [s] first, which the measurement file
then carries too), adds each ``--zero-offset JOINT=RAD`` (an encoder
offset: the joint turns to the command plus the offset), measures the tool frame of ``--urdf``
in the task's coordinates (with ``--servo HZ[,ZETA[,DELAY]]``, a timed command executed on the
robot's rigid-body dynamics under a joint servo: :class:`~ilc_pin.dynamics.ServoPlant`, its gains
tuned on ``--servo-model``'s inertia), adds Gaussian tracker noise (``--noise`` [m per coordinate, rad for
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

from ..dynamics import ServoPlant, parse_servo
from ..errors import ConfigurationError
from ..files import write_text_atomic
from ..robot import load_robot
from ..robots import EXAMPLE_ROBOTS
from ..runs.measurements import command_times, read_command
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
    parser.add_argument(
        "--servo",
        metavar="HZ[,ZETA[,DELAY]]",
        help="a timed command: simulate the robot's dynamics under a joint servo (bandwidth [Hz], damping, "
        "delay [s]) instead of reaching every command",
    )
    parser.add_argument(
        "--servo-model",
        metavar="NOMINAL.urdf",
        help="the model whose inertia and masses tune the servo (default: --urdf itself)",
    )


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
    theta = read_command(args.command, robot.joint_names, timed=None)
    times = command_times(args.command)  # a timed trial's t [s]: the measurement carries it too
    offsets = _pairs(args.zero_offset, "--zero-offset")
    for joint, value in offsets.items():
        if joint not in robot.joint_names:
            raise ConfigurationError(
                f"--zero-offset: unknown joint {joint!r}; joints: {', '.join(robot.joint_names)}"
            )
        theta[:, robot.joint_names.index(joint)] += value
    found = re.search(r"(\d+)", Path(args.command).stem)
    rng = np.random.default_rng((args.seed, int(found.group(1)) if found else 0))
    if args.servo is not None:
        servo = parse_servo(args.servo)
        if times is None:
            raise ConfigurationError(
                f"--servo: {args.command} is not timed (no t column): nothing to run on a clock"
            )
        model = (
            robot
            if args.servo_model is None
            else load_robot(args.servo_model, robot.frame_name, lock=robot.locked)
        )
        y = ServoPlant(model, robot, task, times, servo).execute(theta)
    else:
        y = np.array([task.measure(robot, q) for q in theta])
    if args.noise:
        if isinstance(task, PoseTask):
            y = np.array([se3_to_pose(pose_to_se3(s) * pin.exp6(rng.normal(0, args.noise, 6))) for s in y])
        else:
            y = y + rng.normal(0.0, args.noise, y.shape)
    dropped = rng.random(len(y)) < args.drop
    lines = [",".join((("t",) if times is not None else ()) + tuple(task.columns))]
    for j, (row, drop) in enumerate(zip(y, dropped, strict=True)):
        cells = "," * (task.size - 1) if drop else ",".join(repr(float(v)) for v in row)
        lines.append(cells if times is None else f"{float(times[j])!r},{cells}")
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
