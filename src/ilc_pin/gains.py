"""Learning gains: the ``gamma`` of each correction ``y_des (+) gamma e`` (dimensionless).

* :class:`FixedGain`: a scalar or per-coordinate gain, the same every trial;
* :class:`AdaptiveGain`: the paper's ``gamma = 1 / max G`` of Section 2.2.4 (Eq. 17), from the
  last trial;
* :class:`ScheduledGain`: a gain per trial (``1, 0.5, 0.25``: the last one kept), which lowers
  the error floor that measurement noise leaves (about ``sigma sqrt(gamma / (2 - gamma))`` per
  coordinate: ``sigma`` at gamma 1, ``0.58 sigma`` at 0.5, ``0.38 sigma`` at 0.25).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InvalidGain

__all__ = ["AdaptiveGain", "FixedGain", "Gain", "ScheduledGain", "make_gain", "make_schedule", "paper_gain"]


class Gain:
    """A learning gain policy: the ``gamma`` for the next correction, shape (dim,); ``trial`` is
    the number of the trial whose error it corrects (1-based)."""

    def value(
        self, y_des: np.ndarray, y: np.ndarray, dim: int, trial: int = 1
    ) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


@dataclass(frozen=True)
class FixedGain(Gain):
    """A fixed scalar or per-component gain ``gamma > 0`` (dimensionless)."""

    gamma: float | tuple[float, ...]

    def __post_init__(self) -> None:
        arr = np.atleast_1d(np.asarray(self.gamma, dtype=float))
        if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise InvalidGain(self.gamma)

    def value(self, y_des: np.ndarray, y: np.ndarray, dim: int, trial: int = 1) -> np.ndarray:
        arr = np.atleast_1d(np.asarray(self.gamma, dtype=float))
        if arr.size not in (1, dim):
            raise InvalidGain(self.gamma, f"needs 1 or {dim} components for this task")
        return np.broadcast_to(arr, (dim,)).copy()


def paper_gain(y_des: np.ndarray, y: np.ndarray, rel_eps: float = 1e-3) -> float:
    """The adaptive rule of Section 2.2.4: ``gamma = 1 / max G`` with ``G = y / y_des`` (Eq. 17).

    ``G`` is the element-wise ratio of the measured to the desired task coordinates, over every
    sample and component of the last trial (for pose tasks the caller passes positions only).

    Guard: a ratio is used only where ``|y_des| > rel_eps * max(1 m, max |y_des|)``; near-zero
    components (the pointing task's ``y_des = 0``, say) would make ``G`` arbitrary. When no ratio
    is usable or ``max G <= 0`` (no positive gain is defined), the rule falls back to
    ``gamma = 1``.
    """
    y_des = np.asarray(y_des, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    scale = max(1.0, float(np.max(np.abs(y_des)))) if y_des.size else 1.0
    usable = np.abs(y_des) > rel_eps * scale
    if not np.any(usable):
        return 1.0
    g_max = float(np.max(y[usable] / y_des[usable]))
    if not math.isfinite(g_max) or g_max <= 0:
        return 1.0
    return 1.0 / g_max


@dataclass(frozen=True)
class AdaptiveGain(Gain):
    """The paper's ``gamma^i = 1 / max G^i`` (Section 2.2.4), recomputed after every trial.

    Attributes:
        coords: which coordinates of a sample enter Eq. 17 (default ``None``: all of them, or
            the translation only, ``slice(0, 3)``, for pose samples).
    """

    coords: slice | None = None

    def value(self, y_des: np.ndarray, y: np.ndarray, dim: int, trial: int = 1) -> np.ndarray:
        y_des, y = np.atleast_2d(y_des), np.atleast_2d(y)
        sel = self.coords
        if sel is None:  # pose samples (x, y, z, quaternion): Eq. 17 on the translation only
            sel = slice(0, 3) if y.shape[1] == 7 else slice(None)
        gamma = paper_gain(y_des[:, sel], y[:, sel])
        return np.full(dim, gamma)


def make_gain(spec: str | float | Sequence[float]) -> Gain:
    """``'paper'`` -> :class:`AdaptiveGain`; a number or ``'0.9'`` or ``'1,1,0.5'`` -> fixed."""
    if isinstance(spec, str):
        text = spec.strip().lower()
        if text == "paper":
            return AdaptiveGain()
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise InvalidGain(spec, "must be a number, comma-separated numbers, or 'paper'") from None
        return FixedGain(values[0] if len(values) == 1 else values)
    if isinstance(spec, (int, float)):
        return FixedGain(float(spec))
    return FixedGain(tuple(float(v) for v in spec))


@dataclass(frozen=True)
class ScheduledGain(Gain):
    """A gain per trial: ``schedule[k - 1]`` corrects trial ``k``'s error, the last one kept
    (each entry scalar or per coordinate, > 0)."""

    schedule: tuple[Gain, ...]

    def __post_init__(self) -> None:
        if not self.schedule:
            raise InvalidGain((), "a gain schedule needs at least one gain")

    def value(self, y_des: np.ndarray, y: np.ndarray, dim: int, trial: int = 1) -> np.ndarray:
        gain = self.schedule[min(max(trial, 1), len(self.schedule)) - 1]
        return gain.value(y_des, y, dim, trial)


def make_schedule(spec: str) -> ScheduledGain:
    """``"1,0.5,0.25"`` -> the gains of trials 1, 2, 3 and after (each a number or ``paper``)."""
    parts = [p.strip() for p in str(spec).split(",") if p.strip()]
    if not parts:
        raise InvalidGain(spec, "a gain schedule needs at least one gain, e.g. 1,0.5,0.25")
    return ScheduledGain(tuple(make_gain(p) for p in parts))
