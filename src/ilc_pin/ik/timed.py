"""The IK of a timed trial: every sample inside its position limits and inside the velocity and
acceleration box that the samples before it leave (:class:`~ilc_pin.limits.RateBoxes`).

The trial is first solved as an untimed one (position limits only, batched or sample by sample:
:func:`ilc_pin.ilc.solve_trial`). Where that solution keeps the rates it is the answer (the same
optimum: the boxes are inactive). From the first sample outside its box on, the samples are
solved one by one inside their boxes (:meth:`IKSolver.within <ilc_pin.ik.IKSolver.within>`),
each from its untimed solution projected onto its box; a sample whose untimed solution lies in
its box keeps it. The arm's redundancy is used to stay inside the boxes (the IK meets the task
with the joints that may still move). Samples left unreachable that way are solved again together
with the :data:`~ilc_pin.ik.trajectory.PAD` samples around them (:func:`~ilc_pin.ik.trajectory.refine_window`:
the other joints move ahead of time); what that cannot reach either is reported ``unreachable``
with the nearest pose inside its box, never a command outside it.
"""

from __future__ import annotations

import numpy as np

from ..limits import RateBoxes
from .results import CONVERGED, UNREACHABLE
from .trajectory import MAX_WIDTH, PAD, refine_window

__all__ = ["solve_within_rates", "unreachable_by_rates"]


def solve_within_rates(
    solver,
    y_des: np.ndarray,
    theta: np.ndarray,
    status: list[str],
    residual: np.ndarray,
    boxes: RateBoxes,
    within: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, list[str], np.ndarray, int]:
    """Make the untimed solution ``theta`` (N, nq) of ``y_des`` (N, size), with its per-sample
    ``status`` and ``residual``, keep the rates of ``boxes``; returns ``(theta, status,
    residual, resolved)``, ``resolved`` the number of samples solved again inside their box.
    ``within = (lo, hi)`` (N, nq): a box per sample (the trust region between trials,
    :mod:`ilc_pin.trust`) that a sample solved again keeps too where it meets its rate box (the
    rate box alone where it does not: the rates come first). The arrays are copies; the inputs
    are not modified."""
    theta, status, residual = np.array(theta, dtype=float), list(status), np.array(residual, dtype=float)
    before = list(status)
    first = boxes.first_outside(theta)
    if first is None:
        return theta, status, residual, 0
    v_prev = (
        boxes.velocity(first - 1, theta[first - 1], theta[first - 2])
        if first > 1
        else np.zeros(theta.shape[1])
    )
    resolved = 0
    for j in range(first, len(theta)):
        lo, hi = boxes.box(j, theta[j - 1], v_prev)
        if within is not None:
            both = np.maximum(lo, within[0][j]), np.minimum(hi, within[1][j])
            if (both[0] <= both[1]).all():
                lo, hi = both
        free = theta[j]
        if not ((free >= lo).all() and (free <= hi).all()):
            res = solver.within(lo, hi).solve(y_des[j], np.minimum(np.maximum(free, lo), hi))
            theta[j], status[j], residual[j] = (
                np.minimum(np.maximum(res.theta, lo), hi),
                res.status,
                res.residual,
            )
            resolved += 1
        v_prev = boxes.velocity(j, theta[j], theta[j - 1])
    lost = np.flatnonzero(
        [a == UNREACHABLE and b != UNREACHABLE for a, b in zip(status, before, strict=True)]
    )
    if lost.size:  # the greedy boxes left samples behind: those stretches solved together
        a, b = max(int(lost[0]) - PAD, 0), min(int(lost[-1]) + PAD, len(theta) - 1)
        if b - a + 1 <= MAX_WIDTH:
            refined = refine_window(solver, y_des, theta, boxes, a, b)
            if refined is not None:
                theta = refined
                for j in range(a, b + 1):
                    if status[j] == UNREACHABLE and before[j] != UNREACHABLE:
                        status[j] = CONVERGED
                residual[a : b + 1] = [
                    np.linalg.norm(
                        solver.kinematics.residual(theta[j], solver.kinematics.target(y_des[j]))[0]
                    )
                    for j in range(a, b + 1)
                ]
    return theta, status, residual, resolved


def unreachable_by_rates(before: list[str], after: list[str]) -> np.ndarray:
    """The samples (indices) that the rates made unreachable: not ``unreachable`` in the untimed
    solve, ``unreachable`` inside their boxes."""
    return np.flatnonzero([a == UNREACHABLE and b != UNREACHABLE for b, a in zip(before, after, strict=True)])
