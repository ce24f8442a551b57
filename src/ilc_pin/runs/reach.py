"""Before trial 1: the reference's samples that the nominal model cannot reach within its joint
limits, refused with what they are and how far they miss (``--allow-unreachable`` lets the run
start: the paper's printed Eq. 24, or a worn arm that reaches what the nominal cannot)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import UnreachableReference
from ..ilc import Learner

__all__ = ["check_reachable", "misses"]


def misses(task, robot, theta: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """``(position miss (N,) [m], orientation miss (N,) [rad] or None)`` of the commands ``theta``
    (N, nq) against ``reference`` (N, size): ``||p(theta_j) - p_ref(j)||`` over the task's position
    coordinates and, for a pose task, the angle ``2 acos |<q(theta_j), q_ref(j)>|``."""
    reached = np.array([task.measure(robot, q) for q in theta]).reshape(len(theta), task.size)
    cols = min(3, task.size)
    position = np.linalg.norm(reached[:, :cols] - reference[:, :cols], axis=1)
    if task.size < 7:
        return position, None
    dots = np.abs(np.einsum("ij,ij->i", reached[:, 3:7], reference[:, 3:7]))
    return position, 2.0 * np.arccos(np.clip(dots, 0.0, 1.0))


def check_reachable(exp, learner: Learner) -> None:
    """Refuse (:class:`~ilc_pin.errors.UnreachableReference`) a reference with samples that
    trial 1's IK (planned here, and kept by ``learner`` for the first trial; a timed run's before
    its rate limits) leaves out of reach: their residual by forward kinematics above the run's
    ``--tol``, the test of :func:`ilc_pin.reach.check_reach` (the IK's own status is stricter:
    a chain in a plane tilted by a URDF's rounded ``rpy`` reaches a world-plane circle to 1e-7 m),
    and above ten times the IK's own tolerance (a ``--tol`` below what the IK resolves, 1e-12,
    is no test of reach), unless ``exp.allow_unreachable``. The message names them (0-based
    indices, and times for a timed reference), how far the worst one misses, and whether it lies
    beyond the arm's reach (farther from the chain's first joint than the nearest pose the IK
    found) or inside it (a hole the joint limits leave)."""
    theta = learner.plan()
    if learner.untimed is not None:  # the rates' own refusal is check_fast_enough's
        theta = learner.untimed[0]
    robot, task = exp.nominal, exp.task
    residual = np.array(
        [np.linalg.norm(task.residual(robot, q, y)[0]) for q, y in zip(theta, exp.reference, strict=True)]
    )
    bad = np.flatnonzero(~(residual <= max(exp.tol, 10.0 * learner.solver.tol)))
    if bad.size == 0 or exp.allow_unreachable:
        return
    position, angle = misses(task, robot, theta[bad], exp.reference[bad])
    w = int(np.argmax(position if angle is None or position.max() > 1e-6 else angle))
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, np.asarray(exp.start, float))
    cols = min(3, task.size)
    base = np.asarray(data.oMi[1].translation)[:cols]  # the chain's first joint
    reached = np.asarray(task.measure(robot, theta[bad[w]]), float)[:cols]
    target = np.asarray(exp.reference[bad[w]], float)[:cols]
    beyond = bool(np.linalg.norm(target - base) > np.linalg.norm(reached - base) + 1e-9)
    raise UnreachableReference(
        bad.tolist(), exp.times, len(exp.reference), float(position[w]),
        None if angle is None else float(angle[w]), int(bad[w]), beyond,
    )  # fmt: skip
