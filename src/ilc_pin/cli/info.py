"""``ilc-pin info URDF``: what a robot description holds, before learning on it.

Prints the degrees of freedom, every movable joint with its type, axis and limits, the fixed
joints, the kinematic chain from the root link to the end-effector frame with each joint
origin's translation and its length ``||xyz||`` [m] (the preceding link's length, what
``ilc-pin wear --scale`` changes), the tools (the frames at the end of a chain of movable joints,
each with the number of joints that move it: what ``--ee`` is usually given) and every frame.
Without ``--ee`` the chain is the default tool's (:func:`~ilc_pin.robot.default_tool`).
``--json`` prints the same as one JSON object.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..robots import EXAMPLE_ROBOTS  # the --robot help; the rest is imported by run()

if TYPE_CHECKING:
    from ..robot import Robot
    from ..urdf_reader import URDFModel

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("urdf", nargs="?", metavar="URDF", help="the robot description")
    parser.add_argument(
        "--robot", metavar="NAME", help=f"an example-robot-data arm instead: {', '.join(EXAMPLE_ROBOTS)}"
    )
    parser.add_argument(
        "--ee",
        metavar="FRAME",
        help="end-effector frame for the chain (default: the last frame when a joint moves it, else the "
        "end of the longest chain of movable joints)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def _chain(urdf: URDFModel, robot: Robot) -> list[dict[str, Any]]:
    """Joints from the root link to the end-effector frame's link, root first (URDF level)."""
    import numpy as np

    by_child = {j.child: j for j in urdf.joints}
    joint_names = {j.name: j for j in urdf.joints}
    link = robot.frame_name
    if link not in urdf.links and link in joint_names:  # a joint's frame
        link = joint_names[link].child
    chain = []
    seen = set()
    while link in by_child and link not in seen:
        seen.add(link)
        j = by_child[link]
        xyz = np.array(j.xyz, dtype=float)
        chain.append(
            {
                "joint": j.name,
                "type": j.type,
                "parent": j.parent,
                "child": j.child,
                "xyz": xyz,
                "length": float(np.linalg.norm(xyz)),
            }
        )
        link = j.parent
    return chain[::-1]


def tool_pose(robot: Robot, q, label: str) -> dict[str, Any]:
    """The end-effector's pose at joints ``q``: position [m] and unit quaternion (x, y, z, w), the
    columns of a pose reference CSV."""
    import numpy as np
    import pinocchio as pin

    q = np.asarray(q, dtype=float)
    xyzquat = pin.SE3ToXYZQUAT(robot.placement(q))
    return {
        "label": label,
        "q": q,
        "xyz": xyzquat[:3],
        "quaternion": xyzquat[3:],
        "within_limits": robot.within_bounds(q),
    }


def describe(
    robot: Robot, urdf_path: Path, urdf: URDFModel | None = None, example: str | None = None
) -> dict[str, Any]:
    """The facts ``ilc-pin info`` prints, as plain data (``urdf``: the file's links and joints,
    read from ``urdf_path`` when not given; ``example``: the example-robot-data name, whose home
    posture is the start)."""
    import numpy as np

    from ..runs.experiment import auto_start
    from ..urdf_reader import read_urdf

    urdf = read_urdf(urdf_path) if urdf is None else urdf
    joints = {j.name: j for j in urdf.joints}
    movable = []
    for k, name in enumerate(robot.joint_names):
        j = joints.get(name)
        movable.append(
            {
                "name": name,
                "type": j.type if j is not None else "?",
                "axis": np.array(j.axis, dtype=float) if j is not None else None,
                "lower": float(robot.lower[k]),
                "upper": float(robot.upper[k]),
            }
        )
    chain = _chain(urdf, robot)
    frames = [{"name": f.name, "type": str(f.type)} for f in robot.model.frames]
    return {
        "name": robot.name,
        "urdf": str(urdf_path),
        "dof": robot.nq,
        "ee": robot.frame_name,
        "joints": movable,
        "locked": dict(robot.locked),
        "off_chain": list(robot.off_chain),
        "fixed_joints": [j.name for j in urdf.joints if j.type == "fixed"],
        "chain": chain,
        "reach": float(sum(c["length"] for c in chain)),
        "tools": [{"frame": frame, "joints": count} for frame, count in robot.tools],
        "tool_at_start": tool_pose(robot, *auto_start(robot, example)),
        "tool_at_zero": tool_pose(robot, np.zeros(robot.nq), "the URDF's zero"),
        "frames": frames,
    }


def _print_text(info: dict[str, Any]) -> None:
    import math

    print(f"robot {info['name']} ({info['urdf']}): {info['dof']} DoF, end-effector frame {info['ee']!r}")
    print("movable joints, in configuration order (limits in rad, or m for prismatic):")
    width = max(len(j["name"]) for j in info["joints"])
    for k, j in enumerate(info["joints"], start=1):
        axis = " ".join(f"{v:g}" for v in j["axis"]) if j["axis"] is not None else "-"
        unbounded = j["lower"] == -math.inf and j["upper"] == math.inf
        bounds = "unbounded" if unbounded else f"[{j['lower']:+.4f}, {j['upper']:+.4f}]"
        print(f"  {k:>2}  {j['name']:<{width}}  {j['type']:<10}  axis {axis:<10}  {bounds}")
    if info["locked"]:
        print("locked: " + ", ".join(f"{k} = {v:g}" for k, v in info["locked"].items()))
    if info["off_chain"]:
        print(
            f"off the chain to {info['ee']!r} (they do not move it; locked, left out of the IK): "
            + ", ".join(info["off_chain"])
        )
    print("fixed joints: " + (", ".join(info["fixed_joints"]) or "none"))
    print(f"chain to {info['ee']!r} (joint origin xyz in the parent link frame, length = ||xyz||):")
    cum = 0.0
    cw = max((len(c["joint"]) for c in info["chain"]), default=0)
    for c in info["chain"]:
        cum += c["length"]
        xyz = " ".join(f"{v:+.4f}" for v in c["xyz"])
        print(
            f"  {c['joint']:<{cw}}  {c['type']:<10}  {c['parent']} -> {c['child']}: xyz {xyz}  "
            f"length {c['length']:.4f} m  (sum {cum:.4f} m)"
        )
    print(f"sum of link lengths to the end-effector: {info['reach']:.4f} m")
    tools = ", ".join(f"{t['frame']} ({t['joints']})" for t in info["tools"])
    print(f"tools (frames at the end of a chain of movable joints, with the joints that move each): {tools}")
    for key, where in (
        ("tool_at_start", "at the start of 'ilc-pin run' ({label}: {q})"),
        ("tool_at_zero", "at {label} ({q})"),
    ):
        pose = info[key]
        q = ", ".join(f"{v:.4g}" for v in pose["q"]) + (
            "" if pose["within_limits"] else "; outside the limits"
        )
        print(
            f"tool {info['ee']!r} {where.format(label=pose['label'], q=q)}: "
            f"xyz {' '.join(f'{v:+.4f}' for v in pose['xyz'])} m, "
            f"quaternion x y z w {' '.join(f'{v:+.4f}' for v in pose['quaternion'])}"
        )
    print("frames (--ee candidates): " + ", ".join(f["name"] for f in info["frames"]))


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigurationError
    from ..files import to_jsonable
    from ..robot import load_robot
    from ..robots import example_robot_dir, load_example_robot
    from ..urdf_reader import read_urdf

    if bool(args.urdf) == bool(args.robot):
        raise ConfigurationError("give a URDF file or --robot NAME (one of them)")
    if args.robot:
        if args.robot not in EXAMPLE_ROBOTS:
            raise ConfigurationError(
                f"unknown --robot {args.robot!r}; example robots: {', '.join(EXAMPLE_ROBOTS)}"
            )
        path = example_robot_dir() / EXAMPLE_ROBOTS[args.robot].urdf
        urdf = read_urdf(path)
        robot = load_example_robot(args.robot, args.ee)
    else:
        path = Path(args.urdf)
        urdf = read_urdf(path)  # a malformed joint: our one-line error, before Pinocchio's
        robot = load_robot(path, args.ee)
    info = describe(robot, path, urdf, example=args.robot)
    if args.json:
        print(json.dumps(to_jsonable(info), indent=2))
    else:
        _print_text(info)
    return 0
