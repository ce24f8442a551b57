"""Where each sample of a trial falls on a MeshCat animation's time axis.

meshcat's animation keys are *frames*: the viewer (three.js's ``AnimationClip.parse``) plays the
key of frame ``f`` at ``f / fps`` seconds, ``fps`` the clip's. Two clocks:

=========  =================================================================================
untimed    a clip of ``fps`` frames per second; sample ``j`` of a trial starting at frame
           ``s`` is the key of frame ``s + j`` (an integer): the samples ``1 / fps`` s apart
timed      the trial's sample times ``t`` (N,) [s]; the clip's ``fps`` is 1, so that a key's
           frame *is* its time in seconds: sample ``j`` at ``s + t_j``, the trial in real time
=========  =================================================================================

After a trial's last sample the robot rests there for ``hold`` (untimed: ``max(1, round(hold
fps))`` frames; timed: ``max(hold, 1 / fps)`` s), then moves to the next trial's first sample in one
frame (``1 / fps`` s): trial ``k + 1`` starts at ``rest_k + step``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigurationError
from ..timing import check_times

__all__ = ["Timeline"]


@dataclass(frozen=True)
class Timeline:
    """The clock of an animation (see the module docstring): ``fps`` the clip's frames per second,
    ``times`` (N,) [s] a timed run's sample times (``None``: untimed), ``hold`` and ``step`` in
    the clip's frames (the rest after a trial's last sample; the move to the next trial's first)."""

    fps: float
    times: np.ndarray | None
    hold: float
    step: float

    @classmethod
    def make(cls, fps: float, hold: float, times: np.ndarray | None = None) -> Timeline:
        """The clock of a replay at ``fps`` frames per second with ``hold`` s between trials,
        in real time when ``times`` (N,) [s] are given (checked: from 0, strictly increasing).

        Raises:
            ConfigurationError: ``fps`` not > 0 or ``hold`` not >= 0 (finite numbers).
            InvalidReference: bad ``times``.
        """
        if not (fps > 0 and math.isfinite(fps)) or not (hold >= 0 and math.isfinite(hold)):
            raise ConfigurationError(f"replay needs fps > 0 and hold >= 0, got fps={fps}, hold={hold}")
        if times is None:
            return cls(float(fps), None, max(1, int(round(hold * fps))), 1)
        t = check_times(times, where="the replay's sample times")
        t.setflags(write=False)
        return cls(1.0, t, max(float(hold), 1.0 / fps), 1.0 / fps)

    @property
    def timed(self) -> bool:
        return self.times is not None

    def keys(self, start: float, samples: int) -> list:
        """The frames of a trial's ``samples`` samples starting at frame ``start``: ``start + j``
        (Python ints when ``start`` is one), or ``start + t_j`` (timed).

        Raises:
            ConfigurationError: a timed trial with another number of samples than ``times``.
        """
        if self.times is None:
            return [start + j for j in range(samples)]
        if samples != len(self.times):
            raise ConfigurationError(
                f"a trial of {samples} samples on a timeline of {len(self.times)} sample times"
            )
        return [float(start + t) for t in self.times]
