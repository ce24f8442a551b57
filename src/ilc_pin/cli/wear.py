"""``ilc-pin wear NOMINAL.urdf -o WORN.urdf`` (or ``--robot NAME``): a worn twin of a robot
description.

``--scale JOINT=FACTOR`` multiplies the translation of JOINT's origin (the preceding link),
``--offset JOINT=dx,dy,dz`` adds to it [m], ``--zero-offset JOINT=RAD`` turns a revolute joint's
origin about its axis (an encoder offset), ``--random SIGMA --seed N`` adds Gaussian noise of
SIGMA [m] to every joint origin; ``--mass-scale LINK=F`` multiplies a link's mass and inertia by
F, ``--payload KG`` adds a point mass at the origin of ``--payload-link LINK`` (default: the
file's only leaf link). Everything else in the file is kept (see :mod:`ilc_pin.wear`). Values
beyond a worn arm's are refused unless ``--force`` (:func:`ilc_pin.wear.check_plausible`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..robots import EXAMPLE_ROBOTS, example_robot_urdf

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("nominal", nargs="?", metavar="NOMINAL.urdf", help="the nominal robot description")
    parser.add_argument(
        "--robot",
        metavar="NAME",
        help="an example-robot-data arm as the nominal instead: " + ", ".join(EXAMPLE_ROBOTS),
    )
    parser.add_argument(
        "-o", "--output", required=True, metavar="WORN.urdf", help="where to write the worn URDF"
    )
    parser.add_argument("--name", help="robot name in the worn file (default: <name>_worn)")
    parser.add_argument(
        "--scale",
        action="append",
        default=[],
        metavar="JOINT=FACTOR",
        help="multiply the translation of JOINT's origin (the preceding link) by FACTOR; repeatable",
    )
    parser.add_argument(
        "--offset",
        action="append",
        default=[],
        metavar="JOINT=DX,DY,DZ",
        help="add (dx, dy, dz) [m] to JOINT's origin, in the parent link frame; repeatable",
    )
    parser.add_argument(
        "--zero-offset",
        action="append",
        default=[],
        metavar="JOINT=RAD",
        help="turn a revolute joint's origin about its own axis by RAD (an encoder offset); repeatable",
    )
    parser.add_argument(
        "--random",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="add N(0, SIGMA^2) [m] to every component of every joint origin",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of --random (default: %(default)s)")
    parser.add_argument(
        "--mass-scale",
        action="append",
        default=[],
        metavar="LINK=F",
        help="multiply LINK's mass and inertia tensor by F > 0 (its centre of mass stays); repeatable",
    )
    parser.add_argument(
        "--payload",
        type=float,
        default=0.0,
        metavar="KG",
        help="add a point mass of KG [kg] at the origin of the payload link's frame (a tool load)",
    )
    parser.add_argument(
        "--payload-link",
        metavar="LINK",
        help="the link that carries --payload (default: the file's only leaf link)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="accept wear beyond a worn arm's (a zero offset above 0.2 rad, an offset above 5 %% of the "
        "chain's length, a scale outside 0.8-1.2)",
    )


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigurationError
    from ..wear import make_wear_spec, write_worn_urdf

    if (args.nominal is None) == (args.robot is None):
        raise ConfigurationError("give the nominal as NOMINAL.urdf or as --robot NAME (one of them)")
    nominal = args.nominal if args.robot is None else example_robot_urdf(args.robot)[0]
    spec = make_wear_spec(
        args.scale,
        args.offset,
        args.random,
        args.seed,
        args.zero_offset,
        mass_scale=args.mass_scale,
        payload=args.payload,
        payload_link=args.payload_link,
        force=args.force,
    )
    if spec.empty:
        raise ConfigurationError(
            "nothing to wear: give --scale, --offset, --zero-offset, --random, --mass-scale or --payload"
        )
    if Path(args.output).absolute() == Path(nominal).absolute():
        raise ConfigurationError(f"-o {args.output} would overwrite the nominal file; choose another name")
    worn = write_worn_urdf(nominal, args.output, spec, name=args.name)
    inertials = f", {len(worn.links)} link inertials changed" if worn.links else ""
    print(f"wrote {args.output} (robot {worn.name!r}): {len(worn.changes)} joint origins changed{inertials}")
    for c in worn.changes:
        before = " ".join(f"{v:+.6f}" for v in c.before)
        after = " ".join(f"{v:+.6f}" for v in c.after)
        turned = f", turned {1000 * c.zero:+.3f} mrad about its axis" if c.zero else ""
        print(f"  {c.joint}: xyz {before} -> {after}  (moved {1000 * c.delta:.3f} mm{turned})")
    for link in worn.links:
        com = " ".join(f"{v:+.6f}" for v in link.com[1])
        print(f"  {link.link}: mass {link.mass[0]:.6g} -> {link.mass[1]:.6g} kg, centre of mass {com} m")
    if args.robot is not None:
        print(
            f"meshes: package:// URIs of example-robot-data, found with --robot {args.robot} as the nominal "
            f"(ilc-pin run --robot {args.robot} --actual {args.output}) or with --package-dir"
        )
    return 0
