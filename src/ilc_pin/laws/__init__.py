"""Learning laws: how the next trial's desired poses (and the model its IK runs on) follow from the
trials so far.

* ``paper`` (Eq. 14) and ``model`` (Eq. 14 on the identified kinematics):
  :mod:`~ilc_pin.laws.kinematic`, for a robot that reaches its commands;
* ``dynamic``, the default of a timed run: :mod:`~ilc_pin.laws.dynamic`, for a robot whose
  servos lag (the lifted model of :mod:`~ilc_pin.laws.lifted` on a servo identified from the
  trials, :mod:`~ilc_pin.laws.servo_fit`).
"""

from __future__ import annotations

from .kinematic import ModelLaw, PaperLaw, Plan

__all__ = ["DYNAMIC", "LAWS", "ModelLaw", "PaperLaw", "Plan", "make_law"]

DYNAMIC = "dynamic"
LAWS = ("paper", "model", DYNAMIC)


def make_law(name: str, t=None):
    """``"paper"``, ``"model"`` or ``"dynamic"`` (a timed run's: ``t`` its sample times [s])."""
    if name == "paper":
        return PaperLaw()
    if name == "model":
        return ModelLaw()
    if name == DYNAMIC:
        if t is None:
            raise ValueError("the dynamic law is for timed runs: give the sample times t")
        from .dynamic import DynamicLaw  # SciPy and the servo model: on use

        return DynamicLaw(t)
    raise ValueError(f"unknown learning law {name!r}; choose one of {', '.join(LAWS)}")
