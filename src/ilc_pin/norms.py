"""Error norms of a trial's task-space errors ``e`` (shape (N, dim)).

The paper defines one metric (Eq. 15) but prints another in Table 1:

* :func:`eq15` -- ``1/N sum_j sum_k e_k(j)^2`` (mean squared error summed over components), the
  formula of Eq. 15 and the one its text describes; used for the figure-eight (Example 2).
* :func:`table1` -- ``1/N sum_j sum_k |e_k(j)|`` (mean L1 norm). This is what Table 1's last
  column holds: trial 1 has ``e = (-0.106, 0.247)``, whose L1 norm is 0.353 (printed 0.354), while
  Eq. 15 gives 0.072 and the Euclidean norm 0.269. ``tests/test_paper.py`` checks this.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

__all__ = ["ErrorParts", "NORMS", "eq15", "error_parts", "max_error", "rms", "table1"]


def _as2d(e: np.ndarray) -> np.ndarray:
    """``e`` as (N, dim), the unmeasured samples (rows with a NaN) left out: every norm is over
    the measured samples (NaN when there is none)."""
    e = np.asarray(e, dtype=float)
    e = e.reshape(1, -1) if e.ndim == 1 else e
    return e[~np.isnan(e).any(axis=1)]


def eq15(e: np.ndarray) -> float:
    """Eq. 15: ``1/N sum_j sum_k e_k(j)^2`` [task units^2]."""
    e = _as2d(e)
    return float(np.sum(e * e) / len(e)) if len(e) else math.nan


def table1(e: np.ndarray) -> float:
    """The norm Table 1 prints: ``1/N sum_j sum_k |e_k(j)|`` [task units]."""
    e = _as2d(e)
    return float(np.sum(np.abs(e)) / len(e)) if len(e) else math.nan


def max_error(e: np.ndarray) -> float:
    """Largest per-sample Euclidean error ``max_j ||e(j)||_2`` [task units]."""
    e = _as2d(e)
    return float(np.max(np.linalg.norm(e, axis=1))) if len(e) else math.nan


def rms(e: np.ndarray) -> float:
    """Root mean square of the per-sample Euclidean error ``sqrt(1/N sum_j ||e(j)||^2)``."""
    return float(np.sqrt(eq15(e)))


NORMS = {"eq15": eq15, "table1": table1, "max": max_error, "rms": rms}
"""Stopping metrics by name."""


class ErrorParts(NamedTuple):
    """A trial's errors in engineering terms, per sample (NaN where not measured).

    ``position`` (N,): the distance between the reference and the measured tool position [m];
    ``orientation`` (N,): the angle of the rotation between them [rad] (the pose task; None for
    the ``xy`` and ``position`` tasks).
    """

    position: np.ndarray
    orientation: np.ndarray | None

    def summary(self) -> dict[str, float]:
        """``max`` and ``rms`` of each part over the measured samples: ``position_max``,
        ``position_rms`` [m] and, for poses, ``orientation_max``, ``orientation_rms`` [rad]
        (NaN when nothing is measured)."""
        out = {}
        for name, values in (("position", self.position), ("orientation", self.orientation)):
            if values is None:
                continue
            v = values[~np.isnan(values)]
            out[f"{name}_max"] = float(v.max()) if len(v) else math.nan
            out[f"{name}_rms"] = float(np.sqrt(np.mean(v**2))) if len(v) else math.nan
        return out


def error_parts(e: np.ndarray) -> ErrorParts:
    """Split a trial's errors ``e`` (N, dim) into position and orientation errors.

    ``xy`` and ``position`` tasks (2 or 3 columns, [m]): ``||e(j)||``. The pose task (6 columns,
    the twist ``e = log6(T_y^-1 T_ref)``): the position error is ``||Exp6(e(j)).translation||``,
    which is ``||R_y^T (p_ref - p_y)|| = ||p_ref - p_y||`` exactly (not the twist's linear part,
    which differs from it at second order), and the orientation error ``||e_rot(j)||``, the angle of
    ``R_y^T R_ref``.
    """
    e = np.asarray(e, dtype=float)
    e = e.reshape(1, -1) if e.ndim == 1 else e
    if e.shape[1] != 6:
        return ErrorParts(np.linalg.norm(e, axis=1), None)
    position = np.full(len(e), np.nan)
    for j, twist in enumerate(e):
        if not np.isnan(twist).any():
            position[j] = float(np.linalg.norm(pin.exp6(twist).translation))
    return ErrorParts(position, np.linalg.norm(e[:, 3:], axis=1))
