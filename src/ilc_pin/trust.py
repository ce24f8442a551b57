"""The trust region between trials: no commanded joint moves, at any sample, by more than
``max_step`` from the previous trial's command, whatever the learning law asked::

    |theta^i_k(j) - theta^{i-1}_k(j)| <= max_step        every sample j, every joint k [rad or m]

How :meth:`Learner.plan <ilc_pin.ilc.Learner.plan>` keeps it (trial 1 has no previous command):

1. The angle of an unbounded continuous joint is moved by whole turns to the one nearest the
   previous command (:func:`nearest_turns`: the same tool poses).
2. Every sample ``j`` whose IK solution leaves its box ``B_j = [theta^{i-1}(j) - max_step,
   theta^{i-1}(j) + max_step]`` intersected with the joint limits (never empty: the previous
   command lies in both) is solved again inside ``B_j`` (:meth:`IKSolver.within
   <ilc_pin.ik.IKSolver.within>`, from its solution projected onto ``B_j``,
   :func:`limit_steps`): the pose nearest to its desired pose that the box allows. It is
   ``limited`` when that pose misses the desired one (``converged`` when the arm's redundancy
   reaches it inside the box; ``unreachable`` stays ``unreachable``).
3. A timed trial solves the samples its velocity and acceleration boxes re-solve inside
   ``B_j`` too, where the two boxes meet. Where they do not (a rate box far from the previous
   command), or when a stretch of samples was solved together, the whole trial is brought back
   towards the previous command (:func:`blend`): ``theta = theta^{i-1} + alpha (theta -
   theta^{i-1})`` with ``alpha = max_step / max |theta - theta^{i-1}|``. The position, velocity
   and acceleration limits are convex sets of trajectories (bounds on linear maps of them) and
   both trajectories keep them, so the blend keeps them: the joint limits and the rate limits stay
   as sacred as the step.
4. Anti-windup: the desired pose of every ``limited`` sample becomes the pose the plan's model
   gives its command, ``y_des^i(j) := F_hat(theta^i(j))`` (:func:`achieved_poses`), so that the
   next correction (Eq. 14, ``y_des^{i+1} = y_des^i (+) gamma e^i``) starts from where the
   command is instead of piling corrections on a pose it never reached. A large correction is so
   taken ``max_step`` at a time, each step measured before the next (the error still falls every
   trial), and Eq. 14 runs unchanged once the steps fit.

:data:`DEFAULT_MAX_STEP` is 0.3 rad: more than the largest step the benchmarks' learning takes
when it converges (0.255 rad, the 2-link Table 1 example's first correction, with the paper's
own wear; the bundled 4-link arm's 0.149, the Panda's 0.03, arm6's 0.008) and than the largest
encoder offset a worn twin may have without ``--force`` (0.2 rad, :mod:`ilc_pin.wear`), so the
trials of those runs are unchanged; a sixth of the 1.79 rad wrist move that a measurement with a
scalar-first quaternion asked of a UR5, and below the 0.9-3.1 rad jumps between IK branches of
the paper law on arm6's wide joint sweep.
"""

from __future__ import annotations

import math

import numpy as np

from .ik.results import CONVERGED, UNREACHABLE

__all__ = [
    "DEFAULT_MAX_STEP",
    "LIMITED",
    "achieved_poses",
    "blend",
    "check_max_step",
    "limit_steps",
    "nearest_turns",
    "step_boxes",
]

DEFAULT_MAX_STEP = 0.3
"""The default bound on any joint's change between two trials' commands [rad or m] (see the
module docstring for why)."""

LIMITED = "limited"
"""The IK status of a sample whose command the trust region held short of its desired pose."""


def check_max_step(value: float | None) -> float | None:
    """``value`` if it is a number > 0, ``None`` for ``None`` or ``inf`` (no trust region);
    ``ValueError`` otherwise."""
    if value is None:
        return None
    value = float(value)
    if math.isnan(value) or value <= 0:
        raise ValueError(f"max_step must be a number > 0 [rad or m] (inf: no bound), got {value:g}")
    return None if math.isinf(value) else value


def step_boxes(previous: np.ndarray, lower: np.ndarray, upper: np.ndarray, max_step: float):
    """``(lo, hi)`` (N, nq): the box ``B_j`` of every sample (see the module docstring), never
    empty (the previous command projected onto the limits lies in it)."""
    previous = np.minimum(np.maximum(np.asarray(previous, float), lower), upper)
    return np.maximum(previous - max_step, lower), np.minimum(previous + max_step, upper)


def nearest_turns(theta: np.ndarray, previous: np.ndarray, robot) -> np.ndarray:
    """``theta`` (N, nq) with the angle of each unbounded continuous joint of ``robot`` moved by
    whole turns (2 pi) to the one nearest ``previous`` (N, nq), sample by sample: the same poses."""
    theta = np.array(theta, dtype=float)
    names = robot.joint_names
    for joint in robot.continuous:
        k = names.index(joint)
        if np.isinf(robot.lower[k]) and np.isinf(robot.upper[k]):
            theta[:, k] += 2 * np.pi * np.round((previous[:, k] - theta[:, k]) / (2 * np.pi))
    return theta


def limit_steps(solver, y_des, theta, status, residual, boxes):
    """Step 2 of the module docstring: ``(theta, status, residual)`` (copies) with every sample of
    ``theta`` (N, nq) outside its box of ``boxes = (lo, hi)`` (N, nq) solved again inside it by
    ``solver`` for ``y_des`` (N, size)."""
    theta, status, residual = np.array(theta, dtype=float), list(status), np.array(residual, dtype=float)
    lo, hi = boxes
    for j in np.flatnonzero(((theta < lo) | (theta > hi)).any(axis=1)):
        start = np.minimum(np.maximum(theta[j], lo[j]), hi[j])
        res = solver.within(lo[j], hi[j]).solve(y_des[j], start)
        theta[j] = np.minimum(np.maximum(res.theta, lo[j]), hi[j])
        residual[j] = res.residual
        if res.status == CONVERGED:
            status[j] = CONVERGED
        elif status[j] != UNREACHABLE:
            status[j] = LIMITED
    return theta, status, residual


def blend(previous: np.ndarray, theta: np.ndarray, max_step: float) -> tuple[np.ndarray, float]:
    """Step 3 of the module docstring: ``(previous + alpha (theta - previous), alpha)`` with the
    largest ``alpha <= 1`` whose joint steps are at most ``max_step`` (``theta`` itself when its
    steps fit)."""
    previous, theta = np.asarray(previous, float), np.asarray(theta, float)
    largest = float(np.abs(theta - previous).max(initial=0.0))
    if largest <= max_step:
        return theta, 1.0
    alpha = max_step / largest * (1.0 - 1e-12)  # rounding never shows as a step beyond the bound
    return previous + alpha * (theta - previous), alpha


def achieved_poses(task, robot, theta: np.ndarray, y_des: np.ndarray, limited: np.ndarray) -> np.ndarray:
    """Step 4 of the module docstring: ``y_des`` (a copy) with the rows of the ``limited`` samples
    (bool (N,)) replaced by ``F_hat(theta_j)``, the model ``robot``'s tool pose for the command."""
    out = np.array(y_des, dtype=float)
    for j in np.flatnonzero(limited):
        out[j] = task.measure(robot, theta[j])
    return out
