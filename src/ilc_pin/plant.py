"""The real robot behind a small protocol: execute joint commands, return measured task samples.

A :class:`Plant` is what the learning loop acts on. The default, :class:`KinematicPlant`, is the
worn URDF's kinematics (a high-gain position servo reaches every commanded joint value, as the
paper assumes); a user with hardware implements :class:`Plant` with their robot and tracker.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from .robot import Robot
from .task import PoseTask, Task, pose_to_se3, se3_to_pose

__all__ = ["KinematicPlant", "NoisyPlant", "Plant"]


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


class NoisyPlant:
    """A plant whose measurements carry Gaussian noise: ``sigma`` per coordinate [m] for
    positions; for poses the measured pose is ``T Exp6(n)``, ``n ~ N(0, sigma^2 I_6)`` [m, rad]
    (a tracker's error in the tool frame). Trial ``k`` (counted from ``first_trial``) draws from
    ``numpy.random.default_rng((seed, k))``: a resumed run measures what an uninterrupted one
    would have.

    Args:
        plant: the noise-free plant (any :class:`Plant`).
        task: the measured task.
        sigma: the noise level [m per coordinate; rad for orientation], >= 0.
        seed: the seed of the noise.
        first_trial: the number of the next trial executed (``len(history) + 1`` on resume).
    """

    def __init__(self, plant: Plant, task: Task, sigma: float, seed: int = 0, first_trial: int = 1):
        if not (np.isfinite(sigma) and sigma >= 0):
            raise ValueError(f"noise sigma must be a finite number >= 0, got {sigma}")
        self.plant, self.task, self.sigma, self.seed = plant, task, float(sigma), int(seed)
        self.trial = int(first_trial)

    def execute(self, theta: np.ndarray) -> np.ndarray:
        y = np.asarray(self.plant.execute(theta), dtype=float)
        rng = np.random.default_rng((self.seed, self.trial))
        self.trial += 1
        if isinstance(self.task, PoseTask):
            noise = rng.normal(0.0, self.sigma, (len(y), 6))
            return np.array(
                [se3_to_pose(pose_to_se3(s) * pin.exp6(n)) for s, n in zip(y, noise, strict=True)]
            )
        return y + rng.normal(0.0, self.sigma, y.shape)
