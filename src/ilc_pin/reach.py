"""What of a reference the nominal model reaches from a start, before any trial runs.

:func:`check_reach` solves the IK of every reference sample as trial 1 does (the same solver
settings, warm-started sample to sample from the start: :func:`~ilc_pin.ilc.solve_trial`), and
measures each solution's residual by forward kinematics: a sample is out of reach when that
residual ``||F(theta_j) (-) y_ref(j)||`` [m; m and rad for the pose task] is above the run's
tolerance. The IK's own status is stricter (1e-10): a planar chain whose plane is tilted by a
URDF's rounded ``rpy`` reaches a circle drawn in a world plane to 1e-7 m and no closer, which a
run with ``--tol 1e-6`` converges on.

Learning corrects the model's error, not the chain's reach: a sample the nominal model cannot
reach from the start stays out of reach trial after trial (the allegro fingers, anymal_b's
straight leg and hextilt's arm under the default 5 cm circle: 39-76 % of the samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ik import IKSolver
from .ilc import solve_trial
from .robot import Robot
from .task import Task

__all__ = ["Reach", "check_reach", "reaches_every_sample"]


@dataclass(frozen=True)
class Reach:
    """The outcome of :func:`check_reach`.

    Attributes:
        theta: the IK solutions, shape (N, nq) [rad or m] (trial 1's commands on the nominal).
        residual: ``||F(theta_j) (-) y_ref(j)||`` per sample, shape (N,) [m; m and rad for pose].
        tol: the residual above which a sample is out of reach.
    """

    theta: np.ndarray
    residual: np.ndarray
    tol: float

    @property
    def unreachable(self) -> np.ndarray:
        """Indices of the samples out of reach (residual above ``tol``), ascending."""
        return np.flatnonzero(~(self.residual <= self.tol))

    @property
    def ok(self) -> bool:
        """Every sample is within reach."""
        return self.unreachable.size == 0

    @property
    def share(self) -> float:
        """The fraction of the samples out of reach (0 to 1)."""
        return self.unreachable.size / max(len(self.residual), 1)


def check_reach(robot: Robot, task: Task, reference: np.ndarray, start: np.ndarray, tol: float) -> Reach:
    """Which samples of ``reference`` (N, task.size) ``robot`` reaches from ``start`` (nq,):
    trial 1's IK (``IKSolver(robot, task, theta_rest=start)``, sample to sample from ``start``;
    no learning, no plant), each solution's residual by forward kinematics, out of reach above
    ``tol`` (the run's ``--tol``)."""
    start = np.asarray(start, dtype=float)
    solver = IKSolver(robot, task, theta_rest=start)
    theta, _, _ = solve_trial(solver, reference, None, start)
    residual = np.array(
        [np.linalg.norm(task.residual(robot, q, y)[0]) for q, y in zip(theta, reference, strict=True)]
    )
    return Reach(theta=theta, residual=residual, tol=float(tol))


def reaches_every_sample(
    robot: Robot, task: Task, samples: np.ndarray, start: np.ndarray, tol: float
) -> bool:
    """A quick look before :func:`check_reach`: whether the IK (as trial 1's, solved one sample
    at a time from the previous solution, from ``start``) puts every one of ``samples`` within
    ``tol``; it stops at the first one it does not. For choosing among candidate references,
    each out-of-reach sample costs the IK's restarts (milliseconds)."""
    start = np.asarray(start, dtype=float)
    solver = IKSolver(robot, task, theta_rest=start)
    theta = start
    for y in samples:
        theta = solver.solve(y, theta).theta
        if not np.linalg.norm(task.residual(robot, theta, y)[0]) <= tol:
            return False
    return True
