"""``ilc-pin sim-campaign --actual WORN.urdf --markers-on LINK -o CAMPAIGN.csv`` (or ``--robot
NAME``, an example-robot-data arm): a simulated measurement campaign, for trying ``ilc-pin
calibrate --data``.

Draws ``--postures`` postures uniformly within the joint limits of the chain to ``LINK`` (seeded by
``--seed``), puts the markers ``--marker X,Y,Z`` (in LINK's frame [m]; default three markers a few
centimetres from its origin) on the ``--actual`` robot, sees them from a tracker whose frame holds
the robot's base at ``--base X,Y,Z,ROLL,PITCH,YAW`` ([m, rad], URDF ``rpy``), adds Gaussian noise
``--noise`` [m per coordinate], and writes the campaign file atomically
(:mod:`ilc_pin.runs.campaign_file`: ``x1,y1,z1,...`` then a column per joint). Prints the truth
(base and markers) that a calibration should find.
"""

from __future__ import annotations

import argparse

import numpy as np

from ..errors import ConfigurationError
from ..robot import load_robot
from ..robots import EXAMPLE_ROBOTS, example_robot_urdf

__all__ = ["DEFAULT_BASE", "DEFAULT_MARKERS", "add_arguments", "parse_base", "parse_vector", "run"]

DEFAULT_BASE = "0.4,-0.3,0.2,0.05,-0.04,0.1"
DEFAULT_MARKERS = ("0.05,0,0.02", "-0.03,0.04,0.03", "0,-0.05,0.06")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--actual", metavar="WORN.urdf", help="the robot measured (its truth)")
    parser.add_argument(
        "--robot",
        metavar="NAME",
        help="an example-robot-data arm as the robot measured: " + ", ".join(EXAMPLE_ROBOTS),
    )
    parser.add_argument("--markers-on", required=True, metavar="LINK", help="the link carrying the markers")
    parser.add_argument("-o", "--output", required=True, metavar="CAMPAIGN.csv", help="the file to write")
    parser.add_argument(
        "--postures", type=int, default=50, metavar="N", help="postures (default %(default)s)"
    )
    parser.add_argument(
        "--noise", type=float, default=1e-4, metavar="SIGMA", help="tracker noise [m] (default %(default)s)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the postures and the noise")
    parser.add_argument(
        "--base",
        default=DEFAULT_BASE,
        metavar="X,Y,Z,ROLL,PITCH,YAW",
        help="the robot base in the tracker's frame [m, rad] (default %(default)s)",
    )
    parser.add_argument(
        "--marker",
        action="append",
        metavar="X,Y,Z",
        help="a marker in LINK's frame [m]; repeatable (default: three, a few cm from the origin)",
    )


def parse_vector(flag: str, text: str, size: int) -> np.ndarray:
    """``"a,b,c"`` -> array of ``size`` finite numbers; :class:`ConfigurationError` otherwise."""
    try:
        values = np.array([float(v) for v in text.split(",")], dtype=float)
    except ValueError:
        values = np.zeros(0)
    if values.shape != (size,) or not np.isfinite(values).all():
        raise ConfigurationError(f"{flag} {text!r}: expected {size} finite numbers separated by commas")
    return values


def parse_base(text: str, flag: str = "--base"):
    """``X,Y,Z,ROLL,PITCH,YAW`` [m, rad] -> ``pin.SE3`` (``R = Rz(yaw) Ry(pitch) Rx(roll)``)."""
    import pinocchio as pin

    v = parse_vector(flag + " X,Y,Z,ROLL,PITCH,YAW", text, 6)
    return pin.SE3(pin.rpy.rpyToMatrix(*v[3:]), v[:3])


def run(args: argparse.Namespace) -> int:
    from ..campaign import predict_markers, random_postures
    from ..runs.campaign_file import write_campaign

    if args.postures < 3:
        raise ConfigurationError(f"--postures {args.postures}: a campaign needs at least 3 postures")
    if not (np.isfinite(args.noise) and args.noise >= 0):
        raise ConfigurationError(f"--noise {args.noise}: SIGMA must be a finite number >= 0 [m]")
    if (args.actual is None) == (args.robot is None):
        raise ConfigurationError(
            "give the robot measured as --actual WORN.urdf or as --robot NAME (one of them)"
        )
    actual = args.actual if args.robot is None else example_robot_urdf(args.robot)[0]
    base = parse_base(args.base)
    markers = np.array([parse_vector("--marker X,Y,Z", m, 3) for m in (args.marker or DEFAULT_MARKERS)])
    robot = load_robot(actual, args.markers_on)
    rng = np.random.default_rng(args.seed)
    theta = random_postures(robot, args.postures, rng)
    y = predict_markers(robot, theta, base, markers)
    y = y + rng.normal(0.0, args.noise, y.shape)
    written = write_campaign(args.output, robot.joint_names, theta, y)
    print(
        f"wrote {written}: {args.postures} postures of {robot.name} ({actual}), {len(markers)} markers "
        f"on {args.markers_on}, noise {args.noise:g} m, seed {args.seed}"
    )
    print(f"truth: base {args.base} (x,y,z [m], roll,pitch,yaw [rad]) in the tracker's frame")
    for k, m in enumerate(markers, start=1):
        print(f"truth: marker {k} at {m[0]:+.4f} {m[1]:+.4f} {m[2]:+.4f} m in {args.markers_on}")
    return 0
