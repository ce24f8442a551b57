"""Console output that follows the learning loop: the per-trial table (like the paper's Table 1),
errors in mm and mrad."""

from __future__ import annotations

import sys
from typing import TextIO

import numpy as np

from ..ilc import TrialRecord
from ..norms import error_parts

__all__ = ["TrialTable", "format_status_counts"]

_SHORT = {"converged": "ok", "unreachable": "unr", "iteration_cap": "cap", "limited": "lim"}


def format_status_counts(counts: dict[str, int]) -> str:
    """``{'converged': 60, 'unreachable': 1}`` -> ``'ok 60, unr 1'``."""
    return ", ".join(f"{_SHORT.get(k, k)} {v}" for k, v in sorted(counts.items())) or "-"


RESOLUTION = 1e-9  # [m or rad]: smaller errors are round-off (1 nm, 1 nrad), shown as "<1e-06"


def _mm(value: float) -> str:
    """A length [m] in mm, or an angle [rad] in mrad, to 4 significant digits; below
    :data:`RESOLUTION` ``<1e-06`` (the digits of round-off differ between processes)."""
    if value != value:
        return "-"
    return f"<{1e3 * RESOLUTION:.0e}" if value < RESOLUTION else f"{1e3 * value:#.4g}"


class TrialTable:
    """An observer printing one row per completed trial, errors in mm and mrad.

    Columns: trial, gamma; the ``xy`` and ``position`` tasks: the largest and the rms position
    error [mm] and Table 1's mean L1 norm [mm]; the pose task: the largest and the rms position
    error [mm] and orientation error [mrad] (:func:`ilc_pin.norms.error_parts`); then active
    bounds (sample-joint pairs at a limit), limit violations, IK statuses (``lim``: samples the
    trust region between trials held short of their desired poses, :mod:`ilc_pin.trust`); with
    ``measured``, the samples measured; with ``forecast``, the max error the learning law predicted
    for the trial [mm] and the predicted and measured ratios of the largest position error to the
    last trial's (``previous`` [m] before the first row printed: a contraction the law's model
    promised, beside the one it got); with ``law``, the learning law that made the trial's desired
    poses (``paper``, ``model``, or the fallback and its reason). The trial files keep the norms in
    the task's units (m, a twist for poses): ``--tol`` applies to those.
    """

    def __init__(
        self,
        stream: TextIO | None = None,
        *,
        law: bool = False,
        measured: bool = False,
        forecast: bool = False,
        previous: float | None = None,
    ):
        self.stream = stream or sys.stdout
        self.law = law  # add the learning law column (what made each trial's desired poses)
        self.measured = measured  # add the count of measured samples (a real robot's tracker)
        self.forecast = forecast  # add the law's prediction beside what the trial measured
        self._printed_header = False
        self._previous: float | None = previous  # the last trial's largest position error [m]

    @staticmethod
    def header(pose: bool) -> str:
        """The column names (``pose``: position and orientation apart)."""
        errors = (
            f"{'pos max [mm]':>12} {'pos rms [mm]':>12} {'rot max [mrad]':>14} {'rot rms [mrad]':>14}"
            if pose
            else f"{'max [mm]':>10} {'rms [mm]':>10} {'mean L1 [mm]':>12}"
        )
        return f"{'trial':>5} {'gamma':>7} {errors} {'active':>6} {'viol':>4}  IK status"

    def __call__(self, trial: TrialRecord) -> None:
        parts = error_parts(trial.e)
        pose = parts.orientation is not None
        if not self._printed_header:
            print(
                self.header(pose)
                + ("  measured" if self.measured else "")
                + ("  predicted [mm] ratio pred/meas" if self.forecast else "")
                + ("  law" if self.law else ""),
                file=self.stream,
            )
            self._printed_header = True
        g = trial.gamma
        gamma = "-" if np.all(np.isnan(g)) else f"{float(np.mean(g)):.3g}"
        s = parts.summary()
        if pose:
            errors = (
                f"{_mm(s['position_max']):>12} {_mm(s['position_rms']):>12} "
                f"{_mm(s['orientation_max']):>14} {_mm(s['orientation_rms']):>14}"
            )
        else:
            errors = (
                f"{_mm(s['position_max']):>10} {_mm(s['position_rms']):>10} {_mm(trial.norms['table1']):>12}"
            )
        print(
            f"{trial.index:>5} {gamma:>7} {errors} {trial.active_bounds:>6} {trial.violations:>4}  "
            f"{format_status_counts(trial.ik_status)}"
            + (f"  {len(trial.theta) - trial.unmeasured}/{len(trial.theta)}" if self.measured else "")
            + (f"  {self._forecast(trial)}" if self.forecast else "")
            + (f"  {trial.law}" if self.law else ""),
            file=self.stream,
            flush=True,
        )
        self._previous = float(np.nanmax(parts.position, initial=0.0))

    def _forecast(self, trial: TrialRecord) -> str:
        """``predicted [mm]`` and ``predicted/measured`` ratios to the last trial's max error, or
        dashes (trial 1, a law without a forecast)."""
        predicted = (trial.forecast or {}).get("predicted")
        if predicted is None or not self._previous:
            return f"{'-':>14} {'-':>15}"
        measured = float(np.nanmax(error_parts(trial.e).position, initial=0.0))
        ratio = f"{predicted / self._previous:.3g}/{measured / self._previous:.3g}"
        return f"{_mm(predicted):>14} {ratio:>15}"
