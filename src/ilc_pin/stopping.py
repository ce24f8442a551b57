"""When the learning stops: converged, diverged, stalled on the noise, underactuated, trial cap.

* converged: the stopping metric below ``tol`` and every sample of the last trial measured;
* diverged: the metric is not finite, or it grew for ``patience`` trials in a row (and, with
  noisy measurements, to more than twice its best: noise alone makes it grow now and then);
* plateau (noisy measurements only): the best metric of the last ``window`` trials is not below
  ``(1 - plateau)`` times the best before them: no improvement beyond the noise (with noise
  ``sigma`` per coordinate and a perfect model the error's floor is about ``sigma sqrt(gamma /
  (2 - gamma))`` per coordinate, so a ``tol`` below it would otherwise run to the trial cap);
* underactuated: see :func:`underactuated_reason`;
* unreachable, limited: samples held away from their desired poses (out of the nominal model's
  reach within its limits, or by the trust region between trials) while the error stops falling,
  see :func:`held_reason`;
* trial cap: ``max_trials`` reached (decided by the loop).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .task import chain_text, fitting_task, generic_rank

__all__ = [
    "CONVERGED",
    "DIVERGED",
    "LIMITED",
    "PLATEAU",
    "TRIAL_CAP",
    "UNDERACTUATED",
    "UNREACHABLE",
    "held_reason",
    "noise_level",
    "stop_reason",
    "underactuated_reason",
    "unmeasured_note",
]

CONVERGED = "converged"
TRIAL_CAP = "trial_cap"
DIVERGED = "diverged"
UNDERACTUATED = "underactuated"
PLATEAU = "plateau"
UNREACHABLE = "unreachable"
LIMITED = "limited"

STILL_LEARNING = 0.9
"""The error of the last trial must be below this fraction of the one before for samples held away
from their desired poses not to stop the run (:func:`held_reason`, :func:`underactuated_reason`)."""


def stop_reason(
    errors: Sequence[float],
    tol: float,
    patience: int,
    *,
    unmeasured: int = 0,
    noisy: bool = False,
    plateau: float | None = 0.2,
    window: int = 3,
    floor: str = "the noise",
) -> tuple[str, str] | None:
    """``(status, reason)`` when a run with these per-trial errors must stop, else ``None``.

    ``unmeasured``: samples of the last trial without a measurement (no convergence while any);
    ``noisy``: the measurements carry noise, or the error has another floor (the plateau rule, and
    divergence beyond it); ``floor``: what the plateau's reason calls that floor;
    ``plateau``: the fraction the error must drop by over ``window`` trials (``None``: no
    plateau rule)."""
    last = errors[-1]
    n = len(errors)
    if not math.isfinite(last):
        return DIVERGED, f"error norm is not finite ({last}) at trial {n}"
    if last < tol and not unmeasured:
        return CONVERGED, f"error norm {last:.3g} < tol {tol:g} at trial {n}"
    grew = n > patience and all(errors[-k] > errors[-k - 1] for k in range(1, patience + 1))
    if grew and (not noisy or last > 2.0 * min(errors)):
        return DIVERGED, f"error norm grew for {patience} trials in a row (to {last:.3g})"
    flat = n > window and plateau is not None
    flat = flat and min(errors[-window:]) > (1.0 - plateau) * min(errors[:-window])
    if noisy and flat:
        return PLATEAU, (
            f"no improvement beyond {floor} over the last {window} trials "
            f"(best {min(errors[-window:]):.3g}, before them {min(errors[:-window]):.3g})"
            + unmeasured_note(last, tol, unmeasured)
        )
    return None


def unmeasured_note(last: float, tol: float, unmeasured: int) -> str:
    """Why an error below ``tol`` did not converge: samples of the last trial not measured."""
    if last < tol and unmeasured:
        return f"; the error was below tol, but {unmeasured} samples of the last trial were not measured"
    return ""


def noise_level(trials: Sequence, predict=None) -> float | None:
    """The measurement noise per coordinate [task units], from the last two trials' measured
    samples ``y_k``, ``y_{k+1}`` (position coordinates, samples measured in both).

    Their difference holds the tool's motion between the trials and two noise draws. With
    ``predict(theta) -> (N, size)`` (the nominal model's samples for the commanded joints) the
    motion is taken out, ``d = (y_{k+1} - y_k) - (predict(theta_{k+1}) - predict(theta_k))``,
    and ``sigma = sqrt(mean(d^2) / 2)`` (the model's error enters only through the small change
    of the joints between the trials). Without it ``d = y_{k+1} - y_k``, which at a plateau of
    gain ``gamma`` also holds the correction: ``sigma`` then reads high by
    ``sqrt((gamma^3 / (2 - gamma) + (1 + gamma)^2 + 1) / 2)`` (1.7 at gamma 1). ``None`` with
    fewer than two trials."""
    if len(trials) < 2:
        return None
    a, b = np.asarray(trials[-1].y, float), np.asarray(trials[-2].y, float)
    cols = slice(0, min(3, a.shape[1]))
    both = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    if not both.any():
        return None
    d = a[both, cols] - b[both, cols]
    if predict is not None:
        moved = np.asarray(predict(trials[-1].theta), float) - np.asarray(predict(trials[-2].theta), float)
        d = d - moved[both, cols]
    return float(np.sqrt(np.mean(d * d) / 2.0))


def underactuated_reason(robot, task, trials: Sequence) -> tuple[str, str] | None:
    """``(UNDERACTUATED, reason)`` when the chain cannot move the tool in every direction of the
    task (its :func:`~ilc_pin.task.generic_rank` is below ``task.dim``: a 6-D pose on a 5-joint
    chain), the last trial's IK left samples unreachable, and learning has stopped winning: the
    error fell by less than 10 % since the trial before. Learning cannot add the motions the
    joints do not give, so the run stops there instead of trying until the error grows. A
    degenerate but consistent task (the planar arm's pose, whose out-of-plane coordinates never
    change) keeps learning: its error falls by 23 % or more per trial even while its IK reports
    samples out of the nominal model's reach. ``None`` otherwise."""
    record = trials[-1]
    unreachable = record.ik_status.get("unreachable", 0)
    if not unreachable or len(trials) < 2:
        return None
    before, now = trials[-2].e_norm, record.e_norm
    if not (math.isfinite(before) and math.isfinite(now)) or now < STILL_LEARNING * before:
        return None
    rank = generic_rank(task, robot)
    if rank >= task.dim:
        return None
    fit = fitting_task(task, robot)
    if fit is not None and fit.task == task.name:  # another plane for the same task: the run knows its own
        fit = None
    return UNDERACTUATED, (
        f"{unreachable} of {len(record.theta)} samples unreachable in trial {record.index} and the error "
        f"no longer falls ({before:.3g} -> {now:.3g}): the {task.name} task asks for {task.dim} "
        f"independent tool motions and the chain to {robot.frame_name!r} gives only {rank} "
        f"({chain_text(robot)})" + (f"; {fit} fits it" if fit else "")
    )


def held_reason(trials: Sequence, max_step: float | None = None) -> tuple[str, str] | None:
    """``(status, reason)`` when the last trial's IK held samples away from their desired poses
    and the error stays flat, within :data:`STILL_LEARNING` of the trial before's either way
    (learning no longer wins them back; a growing error is left to the divergence rule, whose
    remedy, a lower gain, is then the right one): :data:`UNREACHABLE` when some were out of the
    nominal model's reach within its joint limits (the poses the learning asks for there cannot be
    commanded: a reference beyond the arm's reach, or an actual robot that needs more than the
    limits give), else :data:`LIMITED` when the trust region between trials (``max_step`` [rad or
    m], :mod:`ilc_pin.trust`) held some back (the learning asks them for a larger joint step, e.g.
    a wrist flip at a singularity). ``None`` otherwise, and for the first trial."""
    record = trials[-1]
    unreachable = record.ik_status.get(UNREACHABLE, 0)
    limited = record.ik_status.get(LIMITED, 0)
    if not (unreachable or limited) or len(trials) < 2:
        return None
    before, now = trials[-2].e_norm, record.e_norm
    if not (math.isfinite(before) and math.isfinite(now)):
        return None
    if not STILL_LEARNING * before <= now <= before / STILL_LEARNING:
        return None
    n, k = len(record.theta), record.index
    flat = f"the error no longer falls ({before:.3g} -> {now:.3g})"
    if unreachable:
        return UNREACHABLE, (
            f"{unreachable} of {n} samples of trial {k} are out of the nominal model's reach within its "
            f"joint limits and {flat}: the poses the learning asks for there cannot be commanded (the "
            "reference, or what the actual robot needs to track it, is beyond what the limits give); "
            "give a reference inside the arm's reach"
        )
    step = f" (--max-step {max_step:g})" if max_step is not None else ""
    return LIMITED, (
        f"{limited} of {n} samples of trial {k} are held back by the trust region between trials{step} "
        f"and {flat}: the learning asks them for larger joint steps (an IK branch change near a "
        "singularity?); a larger --max-step lets them through, if the robot may make that move"
    )
