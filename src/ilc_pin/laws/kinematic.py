"""The kinematic learning laws: how the next trial's desired poses (and the model its IK runs on)
follow from the trials so far, for a robot that reaches its commands.

* ``paper`` (Eq. 14): ``y_des^{i+1} = y_des^i (+) gamma e^i`` on the nominal model's IK.
* ``model``: after each trial, identify the robot from every trial so far
  (:func:`ilc_pin.calibration.calibrate`) and run the next trial's IK on the calibrated model
  ``F_cal``, with Eq. 14 on top for what it still misses::

      y_des^{i+1} = F_cal(theta^i) (+) gamma e^i

  (at ``gamma = 1``: aim at ``y_ref`` less the calibrated model's own error at the last
  commands; an exact model reaches ``y_ref`` in one trial). When no calibration fits the data
  better than the model the last trial used, or the last model-based trial did not lower the
  error, the trial falls back to Eq. 14 on the last trial's model, and its label says why.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..ik import IKSolver

__all__ = ["ModelLaw", "PaperLaw", "Plan"]


@dataclass(frozen=True)
class Plan:
    """What the next trial does: its desired poses (N, size), the IK solver (the model it runs
    on), a label for the table and the trial file, and the identified parameter changes of the
    model (``{"joint.kind": change}`` [m or rad]) or ``None`` for the nominal. A law with a model
    of the robot's response also says what it expects (:class:`~ilc_pin.laws.dynamic.DynamicLaw`):
    ``predicted``, the next trial's max error ``max_j ||e(j)||`` if its model were exact [task
    units], ``contraction``, the lifted bound ``||Q (I - G L)||_2`` of its update, and ``servo``,
    the identified servo ``"HZ,ZETA,DELAY"``, and ``step``, the share of its step it took."""

    y_des: np.ndarray
    solver: IKSolver
    label: str
    model: dict[str, float] | None = None
    predicted: float | None = None
    contraction: float | None = None
    servo: str | None = None
    step: float = 1.0
    solved: tuple | None = None  # (theta, statuses, residuals) of y_des, when the law planned them


def _eq14(y_des: np.ndarray, task, gamma: np.ndarray, e: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``y_des (+) gamma e`` per sample; the rows of ``keep`` (samples not measured: NaN errors)
    stay at their previous desired pose."""
    return np.array(
        [
            k if np.isnan(err).any() else task.correct(d, gamma * err)
            for d, err, k in zip(y_des, e, keep, strict=True)
        ]
    )


class PaperLaw:
    """Eq. 14 on the nominal model's IK."""

    name = "paper"

    def next(self, nominal: IKSolver, last_plan: Plan, trials: Sequence, gamma: np.ndarray) -> Plan:
        last = trials[-1]
        return Plan(_eq14(last.y_des, nominal.task, gamma, last.e, last.y_des), nominal, "paper")


class ModelLaw:
    """Eq. 14 on the model identified from every trial so far (see the module docstring)."""

    name = "model"

    def next(self, nominal: IKSolver, last_plan: Plan, trials: Sequence, gamma: np.ndarray) -> Plan:
        task, last = nominal.task, trials[-1]

        def fallback(reason: str) -> Plan:  # Eq. 14 on the model the last trial used
            y_des = _eq14(last.y_des, task, gamma, last.e, last.y_des)
            return Plan(y_des, last_plan.solver, f"paper ({reason})", last_plan.model)

        if last_plan.label == "model" and len(trials) > 1 and not last.e_norm < trials[-2].e_norm:
            return fallback("the model did not lower the error")
        from ..calibration import CalibrationError, calibrate  # the model law's runs only

        try:
            cal = calibrate(nominal.robot, task, [(t.theta, t.y) for t in trials])
        except CalibrationError as exc:
            return fallback(str(exc))
        if cal.determined == 0 or not cal.improves:
            return fallback("no model fits the trials better")
        solver = nominal.for_robot(cal.robot)
        predicted = np.array([task.measure(cal.robot, q) for q in last.theta])
        model = {f"{p.joint}.{p.kind}": c for p, c, _, _ in cal.estimates() if abs(c) > 1e-12}
        return Plan(_eq14(predicted, task, gamma, last.e, last.y_des), solver, "model", model)
