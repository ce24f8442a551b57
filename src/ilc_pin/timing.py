"""Time: the sample times of a timed reference and the rest-to-rest time law of the built-in ones.

A *timed* reference carries a time ``t_j`` [s] per sample: ``t_0 = 0``, strictly increasing, not
necessarily uniform (a CSV with a ``t`` column, or a built-in reference with ``--duration``). An
untimed one has none: the robot reaches every command before it is measured (the paper's
quasi-static trials).

The built-in references (circle, figure-eight, sweep, square, line, polyline) with ``--duration T``
and ``--rate HZ`` are sampled at ``t_j = j T / (N - 1)``, ``N = round(T HZ) + 1`` (the rate is
rounded so that the last sample lands on ``T``), and move along their path with the quintic
rest-to-rest (minimum-jerk) law::

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,     tau = t / T in [0, 1]

whose velocity ``ds/dt = 30 tau^2 (1 - tau)^2 / T`` and acceleration
``d2s/dt2 = 60 tau (1 - tau) (1 - 2 tau) / T^2`` are zero at both ends: the tool leaves the first
sample and reaches the last at rest. Its peak speed is ``15/8`` of the mean (at ``tau = 1/2``).
Eq. 24's figure-eight phase is this law (``minimum_jerk_phase``): a timed figure-eight of ``N``
samples has the samples of the untimed one.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidReference

__all__ = ["DEFAULT_RATE", "check_times", "quintic", "sample_times"]

DEFAULT_RATE = 100.0
"""Samples per second of a built-in timed reference [Hz] when ``--rate`` is not given: a 10 ms
command period, what industrial controllers stream (UR: 125 Hz, ABB EGM: 250 Hz; a Panda's
1 kHz interface interpolates between them)."""


def quintic(tau: np.ndarray) -> np.ndarray:
    """The rest-to-rest law ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` at ``tau`` in [0, 1] (clipped)."""
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def sample_times(duration: float, rate: float) -> np.ndarray:
    """The sample times ``t_j = j T / (N - 1)``, ``N = round(T rate) + 1`` (>= 2) [s].

    Raises:
        InvalidReference: a duration or rate that is not a finite number > 0.
    """
    for name, value, unit in (("--duration", duration, "s"), ("--rate", rate, "Hz")):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise InvalidReference(f"{name} must be a finite number > 0 [{unit}], got {value}")
    n = max(int(round(duration * rate)), 1) + 1
    return np.linspace(0.0, float(duration), n)


def check_times(t, samples: int | None = None, where: str = "the reference") -> np.ndarray:
    """``t`` as a float array, checked: finite, ``t_0 = 0``, strictly increasing, ``samples``
    long when given. One-line :class:`~ilc_pin.errors.InvalidReference` naming the first bad
    sample (1-based) otherwise."""
    try:
        arr = np.asarray(t, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidReference(f"{where}: t must be numbers [s]") from None
    if samples is not None and len(arr) != samples:
        raise InvalidReference(f"{where}: {len(arr)} times for {samples} samples")
    if len(arr) < 2:
        raise InvalidReference(f"{where}: a timed reference needs at least 2 samples, got {len(arr)}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise InvalidReference(f"{where}: t of sample {bad[0] + 1} is {arr[bad[0]]}, not a finite number")
    if arr[0] != 0.0:
        raise InvalidReference(f"{where}: t must start at 0 s, the first sample is at t = {arr[0]:g} s")
    steps = np.diff(arr)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        j = int(bad[0]) + 1
        word = "repeats" if steps[bad[0]] == 0.0 else "decreases"
        raise InvalidReference(
            f"{where}: t {word} at sample {j + 1} (t = {arr[j]:g} s after {arr[j - 1]:g} s); "
            "it must be strictly increasing"
        )
    return arr
