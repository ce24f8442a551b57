"""A progress bar within a trial: which sample the IK is at, drawn on stderr.

The learning loop calls ``progress(done, total)`` after each sample's IK
(:func:`ilc_pin.ilc.run_ilc`). :class:`TrialProgress` draws ``trial 3 [######    ] 61/100`` on
one line, redrawn only when the integer percentage changes (at most 101 writes per trial), and
erases the line when the trial's IK is done, so the per-trial table printed on stdout is never
interleaved with it. It draws nothing unless the stream is a terminal (``isatty()``): logs and
pipes get the table only.
"""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["TrialProgress"]


class TrialProgress:
    """``progress(done, total)`` callback drawing a one-line bar.

    Args:
        stream: where to draw (default ``sys.stderr``).
        first_trial: number shown for the first trial (``len(history) + 1`` when resuming).
        enabled: force drawing on (``True``) or off (``False``); default: ``stream.isatty()``.
        width: bar width in characters.
    """

    def __init__(
        self,
        stream: TextIO | None = None,
        *,
        first_trial: int = 1,
        enabled: bool | None = None,
        width: int = 30,
    ):
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty()) if callable(isatty) else False
        self.enabled = enabled
        self.width = width
        self.trial = first_trial - 1
        self._last_percent = -1

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        if done == 1:  # a new trial's IK starts
            self.trial += 1
            self._last_percent = -1
        percent = (100 * done) // total
        if done >= total:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self._last_percent = -1
            return
        if percent == self._last_percent:
            return
        self._last_percent = percent
        filled = (self.width * done) // total
        bar = "#" * filled + " " * (self.width - filled)
        self.stream.write(f"\rtrial {self.trial} [{bar}] {done}/{total} samples")
        self.stream.flush()
