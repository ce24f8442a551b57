"""The benchmark's problems: A (the paper's 4-link arm) and B (the Panda, SE(3))."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..bundled import bundled_urdf
from ..errors import ConfigurationError
from ..ik import IKSolver
from ..robot import Robot, load_robot
from ..robots import load_example_robot
from ..task import PlanarTask, PoseTask, Task
from ..trajectory import circle, figure_eight

__all__ = ["PANDA_READY", "Problem", "REST", "TOL", "problem_a", "problem_b"]

PANDA_READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
"""The Panda's ``ready`` configuration [rad]: the centre of problem B's circle is its tool pose."""


TOL = 1e-9  # residual a sample must reach [task units]
REST = 1e-3  # the paper's rest posture [rad]


@dataclass(frozen=True)
class Problem:
    """One benchmark problem: a robot, a task, the samples and the start of sample 0."""

    name: str
    label: str
    robot: Robot
    task: Task
    samples: np.ndarray  # (N, task.size)
    start: np.ndarray  # (nq,) the optimum of sample 0 [rad]


def _with_optimal_start(name: str, label: str, robot: Robot, task: Task, samples, seed) -> Problem:
    first = IKSolver(robot, task).solve(samples[0], seed)
    if not first.converged:  # pragma: no cover - both problems are reachable
        raise ConfigurationError(f"benchmark problem {name}: sample 0 is not reachable ({first.status})")
    return Problem(name, label, robot, task, np.asarray(samples, dtype=float), first.theta)


def problem_a(n_samples: int = 61) -> Problem:
    """The paper's 4-link arm under Eq. 23 on the default figure-eight, ``n_samples`` samples."""
    robot = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    samples = figure_eight(n_intervals=n_samples - 1)
    label = f"A: planar 4-link, Eq. 23 limits, figure-eight, {n_samples} samples, task xy"
    return _with_optimal_start("A", label, robot, PlanarTask(), samples, None)


def problem_b(n_samples: int = 100, radius: float = 0.05) -> Problem:
    """The Panda on a circle of ``radius`` [m] at the fixed tool orientation of ``ready``."""
    robot = load_example_robot("panda")
    task = PoseTask()
    ready = np.array(PANDA_READY)
    pose = task.measure(robot, ready)
    samples = circle(pose[:3], radius, n_samples, "z", pose[3:])
    label = f"B: Panda, SE(3) pose, circle r = {radius * 100:g} cm, {n_samples} samples"
    return _with_optimal_start("B", label, robot, task, samples, ready)
