"""The paper's worked examples, computed with the package's own IK, plants and learning loop.

Each function returns plain data (lists, dicts, floats) so that ``ilc-pin reproduce`` can print
it beside the printed values and write it to ``reproduce.json``; tests compare both.

What the paper prints and what reproduces it (measured, see ``tests/test_paper.py``):

* Table 1's worn link is ``l2 = 1.25 m`` (as in Fig. 3 and Section 3.1), not the caption's 1.2;
  its ``e_norm`` column is the mean L1 norm (:func:`ilc_pin.norms.table1`), not Eq. 15.
* Eq. 22 as printed has the denominator ``l1^2 - l2^2 + 2 l1 l2 c2``; the identity
  ``x^2 + y^2 = l1^2 + l2^2 + 2 l1 l2 c2`` needs ``+ l2^2`` (with l1 = l2 = 1 the printed form
  divides by ``2 c2`` instead of ``2 + 2 c2``). Table 1 also uses the ``theta2 < 0`` branch,
  although Section 3.2 says both angles are assumed positive. :class:`TwoLinkClosedFormIK` uses
  the corrected formula on the printed branch, with ``atan2`` for the sign of ``theta1``.
"""

from __future__ import annotations

import math

import numpy as np

from .arimoto import arimoto_step
from .bundled import bundled_urdf
from .ik import CONVERGED, UNREACHABLE, IKResult, IKSolver
from .ilc import ILCResult, run_ilc
from .plant import KinematicPlant
from .robot import Robot, load_robot
from .task import PlanarTask

__all__ = [
    "EQ5_THETA",
    "FIG1C_THETA",
    "TABLE1",
    "TABLE1_SEED",
    "TwoLinkClosedFormIK",
    "eq5",
    "fig1c",
    "fig1_robot",
    "table1",
    "table1_rows",
    "two_link_models",
]

_TABLE1_COLUMNS = ("i", "x_des", "y_des", "theta1", "theta2", "x", "y", "e_norm")
TABLE1 = [
    dict(zip(_TABLE1_COLUMNS, row, strict=True))
    for row in (
        (1, 1.414, 0.000, 0.785, -1.571, 1.520, -0.247, 0.354),
        (2, 1.308, 0.247, 1.029, -1.685, 1.455, 0.009, 0.050),
        (3, 1.268, 0.238, 1.056, -1.740, 1.412, -0.007, 0.009),
    )
]
"""Table 1 as printed."""

FIG1C_THETA = (0.0710, 0.6620, 0.9342, 0.6039)
"""Fig. 1(c): the constrained IK solution printed in Section 1 [rad]."""

EQ5_THETA = (-0.5, math.pi / 2, 0.0, 0.0)
"""Eq. 5: Arimoto's raw update from (0, pi/2, 0, 0) towards (1, 2.5) with gamma = 1 [rad]."""

TABLE1_TARGET = (1.414, 0.0)
TABLE1_SEED = (0.5, -1.0)
"""IK seed on the elbow branch Table 1 uses (theta2 < 0) [rad]."""


class TwoLinkClosedFormIK:
    """The closed-form inverse of Eqs. 21-22 for a planar 2-link arm, as an IK solver.

    ``theta2 = elbow * acos((x^2 + y^2 - l1^2 - l2^2) / (2 l1 l2))`` and
    ``theta1 = atan2(y, x) - atan2(l2 sin theta2, l1 + l2 cos theta2)``; ``elbow = -1`` is
    Table 1's branch. Out-of-reach targets are clipped to the workspace boundary
    (status ``"unreachable"``). It has :class:`IKSolver`'s ``solve`` interface, so
    :func:`ilc_pin.ilc.run_ilc` can use it as a cross-check.
    """

    def __init__(self, robot: Robot, l1: float, l2: float, elbow: int = -1):
        self.robot = robot
        self.task = PlanarTask()
        self.l1, self.l2, self.elbow = float(l1), float(l2), int(np.sign(elbow) or -1)
        self.active_tol = 1e-7

    def solve(self, y_des: np.ndarray, theta0: np.ndarray | None = None) -> IKResult:
        x, y = float(y_des[0]), float(y_des[1])
        c2 = (x * x + y * y - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        status = CONVERGED if -1.0 <= c2 <= 1.0 else UNREACHABLE
        t2 = self.elbow * math.acos(min(1.0, max(-1.0, c2)))
        t1 = math.atan2(y, x) - math.atan2(self.l2 * math.sin(t2), self.l1 + self.l2 * math.cos(t2))
        theta = self.robot.clip(np.array([t1, t2]))
        res = float(np.linalg.norm(self.task.measure(self.robot, theta) - np.asarray(y_des)))
        return IKResult(theta, status, res, 0, (), float(np.sum((theta - 1e-3) ** 2)))


def two_link_models() -> tuple[Robot, Robot]:
    """Example 1's nominal (1, 1 m) and worn (0.9, 1.25 m) 2-link arms."""
    return (
        load_robot(bundled_urdf("planar_2link_nominal"), "tool"),
        load_robot(bundled_urdf("planar_2link_worn"), "tool"),
    )


def table1(solver: str = "qp", max_trials: int = 10) -> ILCResult:
    """Example 1: the pointing task (1.414, 0), gamma = 1, stop when Table 1's norm < 0.01.

    ``solver``: ``"qp"`` (the package's ProxSuite IK seeded at :data:`TABLE1_SEED`) or
    ``"closed_form"`` (Eqs. 21-22).
    """
    nominal, worn = two_link_models()
    task = PlanarTask()
    if solver == "qp":
        ik = IKSolver(nominal, task)
    elif solver == "closed_form":
        ik = TwoLinkClosedFormIK(nominal, 1.0, 1.0)
    else:
        raise ValueError("solver must be 'qp' or 'closed_form'")
    return run_ilc(
        ik,  # type: ignore[arg-type]
        KinematicPlant(worn, task),
        np.array([TABLE1_TARGET]),
        1.0,
        tol=0.01,
        metric="table1",
        max_trials=max_trials,
        theta0=np.array(TABLE1_SEED),
    )


def table1_rows(result: ILCResult) -> list[dict]:
    """Table 1's columns from a learning run on the pointing task."""
    return [
        {
            "i": t.index,
            "x_des": float(t.y_des[0, 0]),
            "y_des": float(t.y_des[0, 1]),
            "theta1": float(t.theta[0, 0]),
            "theta2": float(t.theta[0, 1]),
            "x": float(t.y[0, 0]),
            "y": float(t.y[0, 1]),
            "e_norm": float(t.norms["table1"]),
        }
        for t in result.trials
    ]


def fig1_robot() -> Robot:
    """The nominal 4-link arm with Fig. 1's only limit, ``0 <= theta1 <= pi/2``."""
    robot = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    inf = math.inf
    return robot.with_bounds([0.0, -inf, -inf, -inf], [math.pi / 2, inf, inf, inf])


def fig1c() -> IKResult:
    """Fig. 1(c): constrained IK from (0, pi/2, 0, 0) to the target (1, 2.5)."""
    robot = fig1_robot()
    return IKSolver(robot, PlanarTask()).solve(np.array([1.0, 2.5]), np.array([0, math.pi / 2, 0, 0]))


def eq5() -> dict:
    """Eq. 5: one raw Arimoto update (Eq. 2) from Fig. 1(b)'s configuration, gamma = 1."""
    robot, task = fig1_robot(), PlanarTask()
    theta = np.array([0.0, math.pi / 2, 0.0, 0.0])
    step = arimoto_step(robot, task, theta, np.array([1.0, 2.5]), task.measure(robot, theta), 1.0)
    return {"theta": [float(v) for v in step.theta], "violates_limits": step.violates_limits}
