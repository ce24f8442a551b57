"""Arms shipped in example-robot-data, loaded by name with meshes resolved.

The example-robot-data wheel ships data only (``import example_robot_data`` fails); its robots
live under ``<site-packages>/cmeel.prefix/share/example-robot-data/robots`` and reference meshes
as ``package://example-robot-data/...``. This module finds that folder from the installed
distribution's file list and loads the arms with grippers and fingers locked.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import RobotLoadError

if TYPE_CHECKING:  # Pinocchio only when a robot is loaded: the CLI's --help lists these names
    from .robot import Robot

__all__ = ["EXAMPLE_ROBOTS", "ExampleRobot", "example_robot_dir", "example_robot_urdf", "load_example_robot"]


@dataclass(frozen=True)
class ExampleRobot:
    """Where an example-robot-data arm lives and how it is used by default.

    Attributes:
        urdf: the URDF, relative to the robots folder.
        ee: the default end-effector frame.
        lock: joints on the tool's chain locked by default (grippers, fingers) and their values.
        home: the start posture ``--start auto`` uses [rad or m]: bent, inside the limits, away
            from singularities (the smallest singular value of the task Jacobian >= 0.1; a test
            checks it), with room for a 5 cm circle around the tool.
        task: the default task when the arm cannot do the 6-D ``pose`` (fewer than 6 joints).
    """

    urdf: str
    ee: str
    lock: Mapping[str, float] = field(default_factory=dict)
    home: tuple[float, ...] = ()
    task: str | None = None


EXAMPLE_ROBOTS: dict[str, ExampleRobot] = {
    "panda": ExampleRobot(
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
        (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    ),
    "ur5": ExampleRobot(
        "ur_description/urdf/ur5_robot.urdf", "tool0", home=(0.0, -1.571, 1.571, -1.571, -1.571, 0.0)
    ),
    "ur10": ExampleRobot(
        "ur_description/urdf/ur10_robot.urdf", "tool0", home=(0.0, -1.571, 1.571, -1.571, -1.571, 0.0)
    ),
    "ur3": ExampleRobot(
        "ur_description/urdf/ur3_robot.urdf", "tool0", home=(0.0, -1.571, 1.571, -1.571, -1.571, 0.0)
    ),
    "talos_arm": ExampleRobot(
        "talos_data/robots/talos_left_arm.urdf",
        "gripper_left_base_link",
        {"gripper_left_joint": 0.0},
        (1.5, -1.0, -1.6, 0.1, 0.5, 0.2),
    ),
    "kinova": ExampleRobot(
        "kinova_description/robots/kinova.urdf",
        "j2s6s200_end_effector",
        home=(1.33, 4.28, 1.14, 0.06, 5.25, -0.76),
    ),
    "xarm7": ExampleRobot(
        "xarm_description/urdf/xarm7.urdf", "link_eef", home=(-1.04, -1.56, -0.35, 0.85, 2.06, 0.96, 0.77)
    ),
    "z1": ExampleRobot(
        "z1_description/urdf/z1.urdf", "gripperStator", home=(-1.31, 1.92, -0.96, 1.0, 0.02, 0.65)
    ),
    "so101": ExampleRobot(
        "so_arm_description/urdf/so101.urdf",
        "gripper_frame_link",
        home=(-0.34, 0.0, -0.31, 1.34, 0.67),
        task="position",
    ),
    "baxter_left": ExampleRobot(
        "baxter_description/urdf/baxter.urdf",
        "left_gripper",
        home=(0.83, 0.42, -0.79, 2.16, -0.17, 1.64, 0.1),
    ),
    "tiago_arm": ExampleRobot(
        "tiago_description/robots/tiago.urdf",
        "arm_tool_link",
        home=(0.28, 1.75, 0.72, -3.17, 1.02, 1.44, -0.98, -1.3),
    ),
}
"""The arms ``--robot NAME`` knows."""


@lru_cache(maxsize=1)
def example_robot_dir() -> Path:
    """The ``robots`` folder of the installed example-robot-data distribution."""
    import importlib.metadata as md  # ~20 ms to import: only for --robot NAME

    try:
        dist = md.distribution("example-robot-data")
    except md.PackageNotFoundError:
        raise RobotLoadError("example-robot-data", "not installed (pip install example-robot-data)") from None
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "robots" in parts and parts[-1].endswith(".urdf"):
            path = Path(str(dist.locate_file(f)))
            idx = len(parts) - 1 - parts[::-1].index("robots")
            return path.parents[len(parts) - 1 - idx - 1]
    raise RobotLoadError("example-robot-data", "the installed distribution contains no robots folder")


def example_robot_urdf(name: str) -> tuple[Path, tuple[str, ...]]:
    """``(URDF path, package dirs)`` of the example-robot-data arm ``name``: the file to read and
    the folder its ``package://example-robot-data/...`` mesh URIs resolve in."""
    if name not in EXAMPLE_ROBOTS:
        raise RobotLoadError(name, f"unknown robot; known: {', '.join(EXAMPLE_ROBOTS)}")
    robots = example_robot_dir()
    return robots / EXAMPLE_ROBOTS[name].urdf, (str(robots.parents[1]),)


def load_example_robot(
    name: str,
    ee: str | None = None,
    lock: Mapping[str, float] | None = None,
    limits: Mapping[str, tuple[float, float]] | None = None,
) -> Robot:
    """Load the example-robot-data arm ``name`` (see :data:`EXAMPLE_ROBOTS`).

    ``lock`` defaults to the robot's gripper/finger joints; pass ``{}`` to keep them movable.
    """
    if name not in EXAMPLE_ROBOTS:
        raise RobotLoadError(name, f"unknown robot; known: {', '.join(sorted(EXAMPLE_ROBOTS))}")
    spec = EXAMPLE_ROBOTS[name]
    robots = example_robot_dir()
    from .robot import load_robot

    return load_robot(
        robots / spec.urdf,
        ee or spec.ee,
        package_dirs=(str(robots.parents[1]),),
        lock=spec.lock if lock is None else lock,
        limits=limits,
        name=name,
    )
