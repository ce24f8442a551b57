"""Console output that follows the learning loop: the per-trial table (like the paper's Table 1)."""

from __future__ import annotations

import sys
from typing import TextIO

import numpy as np

from ..ilc import TrialRecord

__all__ = ["TrialTable", "format_status_counts"]

_SHORT = {"converged": "ok", "unreachable": "unr", "iteration_cap": "cap", "limited": "lim"}


def format_status_counts(counts: dict[str, int]) -> str:
    """``{'converged': 60, 'unreachable': 1}`` -> ``'ok 60, unr 1'``."""
    return ", ".join(f"{_SHORT.get(k, k)} {v}" for k, v in sorted(counts.items())) or "-"


class TrialTable:
    """An observer printing one row per completed trial.

    Columns: trial, gamma, Eq. 15 norm, Table 1 norm (mean L1), max error, active bounds
    (sample-joint pairs at a limit), IK statuses (``lim``: samples the trust region between trials
    held short of their desired poses, :mod:`ilc_pin.trust`), limit violations; with ``law``, the learning law
    that made the trial's desired poses (``paper``, ``model``, or the fallback and its reason).
    """

    header = (
        f"{'trial':>5} {'gamma':>7} {'eq15':>10} {'mean L1':>10} {'max err':>10} "
        f"{'active':>6} {'viol':>4}  IK status"
    )

    def __init__(self, stream: TextIO | None = None, *, law: bool = False, measured: bool = False):
        self.stream = stream or sys.stdout
        self.law = law  # add the learning law column (what made each trial's desired poses)
        self.measured = measured  # add the count of measured samples (a real robot's tracker)
        self._printed_header = False

    def __call__(self, trial: TrialRecord) -> None:
        if not self._printed_header:
            print(
                self.header + ("  measured" if self.measured else "") + ("  law" if self.law else ""),
                file=self.stream,
            )
            self._printed_header = True
        g = trial.gamma
        gamma = "-" if np.all(np.isnan(g)) else f"{float(np.mean(g)):.3g}"
        n = trial.norms
        print(
            f"{trial.index:>5} {gamma:>7} {n['eq15']:>10.3e} {n['table1']:>10.3e} "
            f"{n['max']:>10.3e} {trial.active_bounds:>6} {trial.violations:>4}  "
            f"{format_status_counts(trial.ik_status)}"
            + (f"  {len(trial.theta) - trial.unmeasured}/{len(trial.theta)}" if self.measured else "")
            + (f"  {trial.law}" if self.law else ""),
            file=self.stream,
            flush=True,
        )
