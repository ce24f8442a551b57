"""The real robot behind a small protocol: execute joint commands, return measured task samples.

A :class:`Plant` is what the learning loop acts on. The default, :class:`KinematicPlant`, is the
worn URDF's kinematics (a high-gain position servo reaches every commanded joint value, as the
paper assumes); a user with hardware implements :class:`Plant` with their robot and tracker.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .robot import Robot
from .task import Task

__all__ = ["KinematicPlant", "Plant"]


@runtime_checkable
class Plant(Protocol):
    """Anything that executes a joint trajectory and measures the task-space result."""

    def execute(self, theta: np.ndarray) -> np.ndarray:
        """Run the joint trajectory ``theta`` (N, nq) [rad]; return the measured (N, size) samples."""
        ...


class KinematicPlant:
    """A simulated robot: the task coordinates of ``robot`` (the worn model) at each command.

    Args:
        robot: the actual (worn) kinematics; its joint order must match the nominal model.
        task: which task coordinates are measured.
    """

    def __init__(self, robot: Robot, task: Task):
        self.robot = robot
        self.task = task

    def execute(self, theta: np.ndarray) -> np.ndarray:
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return np.array([self.task.measure(self.robot, q) for q in theta]).reshape(len(theta), self.task.size)
