"""Reference trajectories: the pointing task, the Lissajous figure-eight (Eq. 24), sampled arrays.

Every reference is an ``(N, size)`` array of task samples (see :mod:`ilc_pin.task`).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .errors import InvalidReference
from .task import PLANE_AXES, Task

__all__ = [
    "DEFAULT_FIGURE8_CENTER",
    "DEFAULT_FIGURE8_SCALE",
    "circle",
    "figure_eight",
    "joint_sweep",
    "load_reference_csv",
    "minimum_jerk_phase",
    "pointing",
]

DEFAULT_FIGURE8_CENTER = (1.25, 3.0)
"""Default centre [m] of the figure-eight: inside the workspace of the 4-link arm under Eq. 23."""
DEFAULT_FIGURE8_SCALE = 0.5
"""Default scale of the figure-eight: half of Eq. 24's 2 x 2 m figure."""


def minimum_jerk_phase(n_intervals: int = 60) -> np.ndarray:
    """Eq. 24's phase ``alpha_j = 2 pi (6 s^5 - 15 s^4 + 10 s^3)``, ``s = j / n``, j = 0..n [rad]."""
    s = np.arange(n_intervals + 1) / n_intervals
    return 2 * math.pi * (6 * s**5 - 15 * s**4 + 10 * s**3)


def figure_eight(
    scale: float = DEFAULT_FIGURE8_SCALE,
    center: tuple[float, float] = DEFAULT_FIGURE8_CENTER,
    n_intervals: int = 60,
    alpha: np.ndarray | None = None,
) -> np.ndarray:
    """The Lissajous figure-eight of Eq. 24, scaled and moved: shape (n_intervals + 1, 2) [m].

    ``x = cx + scale sin(2 alpha)``, ``y = cy + scale sin(alpha + pi/2)``, ``alpha`` Eq. 24's
    phase (:func:`minimum_jerk_phase`) unless given ((N,) [rad], a timed reference's).
    ``scale=1, center=(0, 0)`` is Eq. 24 as printed (it passes through the robot's base).
    """
    if not (scale > 0 and math.isfinite(scale)):
        raise InvalidReference(f"figure-eight scale must be a finite number > 0, got {scale}")
    if n_intervals < 1:
        raise InvalidReference(f"figure-eight needs at least 1 interval, got {n_intervals}")
    if alpha is None:
        alpha = minimum_jerk_phase(n_intervals)
    x = center[0] + scale * np.sin(2 * alpha)
    y = center[1] + scale * np.sin(alpha + math.pi / 2)
    return np.column_stack([x, y])


def pointing(target) -> np.ndarray:
    """A single-sample reference: the pointing task of Example 1. Shape (1, size)."""
    arr = np.asarray(target, dtype=float).reshape(1, -1)
    if not np.all(np.isfinite(arr)):
        raise InvalidReference(f"pointing target must be finite, got {arr.ravel().tolist()}")
    return arr


def circle(
    center,
    radius: float,
    n: int = 100,
    normal: str = "z",
    quaternion=None,
    phase: np.ndarray | None = None,
) -> np.ndarray:
    """A closed circle of ``n`` samples around ``center`` [m] in the plane normal to ``normal``:
    the angle ``2 pi k / n`` of sample ``k`` (the last one short of the first), or
    ``2 pi phase_k`` with ``phase`` (n,) in [0, 1] (a timed reference: once round, from the first
    sample back to it).

    With ``quaternion`` ``(qx, qy, qz, qw)`` the samples are poses at that fixed orientation
    (shape (n, 7)); otherwise positions (shape (n, 3)).
    """
    c = np.asarray(center, dtype=float).reshape(3)
    phi = 2 * math.pi * (np.arange(n) / n if phase is None else np.asarray(phase, dtype=float))
    u, v = PLANE_AXES[normal]
    pts = np.tile(c, (n, 1))
    pts[:, u] += radius * np.cos(phi)
    pts[:, v] += radius * np.sin(phi)
    if quaternion is None:
        return pts
    quat = np.asarray(quaternion, dtype=float).reshape(4)
    return np.hstack([pts, np.tile(quat / np.linalg.norm(quat), (n, 1))])


def joint_sweep(
    start: np.ndarray, lower: np.ndarray, upper: np.ndarray, n: int = 200, phase: np.ndarray | None = None
) -> np.ndarray:
    """Joint configurations (n, nq) [rad or m] of a workspace sweep, for calibration: joint ``k``
    (0-based) follows ``start_k + a_k sin(2 pi (k + 1) t)``, ``t`` in [0, 1] (uniform, or the
    timed reference's ``phase`` (n,)), of amplitude ``a_k``
    a fifth of its range (at most 0.6), clipped to a tenth of the range inside each bound, so
    that every joint moves at its own frequency (the parameters separate) and an arm a little
    off its model still reaches every sample. An unbounded joint counts as the range
    ``start -+ 3``."""
    start = np.asarray(start, dtype=float)
    t = (np.linspace(0.0, 1.0, n) if phase is None else np.asarray(phase, dtype=float))[:, None]
    lo = np.where(np.isfinite(lower), lower, start - 3.0)
    hi = np.where(np.isfinite(upper), upper, start + 3.0)
    amp = np.minimum(0.2 * (hi - lo), 0.6)
    freq = 1.0 + np.arange(start.size)
    return np.clip(start + amp * np.sin(2 * math.pi * freq * t), lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))


def load_reference_csv(
    path: str | Path, task: Task, min_rows: int = 1
) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a reference from CSV: a header row naming the task's columns, one sample per row.

    Columns: ``x,y`` (xy), ``x,y,z`` (position) or ``x,y,z,qx,qy,qz,qw`` (pose), in any order,
    plus an optional ``t`` column [s]. Returns ``(samples (N, size), t (N,) or None)``.

    Raises:
        InvalidReference: missing file, missing/extra columns, non-numeric or non-finite values,
            fewer than ``min_rows`` rows.
    """
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise InvalidReference(f"reference file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidReference(f"cannot read reference file {path}: {exc}") from None
    rows = [r for r in rows if any(cell.strip() for cell in r)]
    if not rows:
        raise InvalidReference(f"reference file {path} is empty")
    header = [h.strip().lower() for h in rows[0]]
    wanted = list(task.columns)
    extra = sorted(set(header) - set(wanted) - {"t"})
    missing = [c for c in wanted if c not in header]
    if missing or extra or len(set(header)) != len(header):
        raise InvalidReference(
            f"reference file {path}: columns {','.join(header)} do not fit task {task.name!r} "
            f"(expected {','.join(wanted)} and optionally t)"
        )
    data = []
    for lineno, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InvalidReference(
                f"reference file {path}, line {lineno}: expected {len(header)} values, got {len(row)}"
            )
        try:
            values = [float(cell) for cell in row]
        except ValueError:
            raise InvalidReference(
                f"reference file {path}, line {lineno}: non-numeric value in {row}"
            ) from None
        if not all(math.isfinite(v) for v in values):
            raise InvalidReference(f"reference file {path}, line {lineno}: NaN or infinite value")
        data.append(values)
    if len(data) < min_rows:
        raise InvalidReference(f"reference file {path}: {len(data)} sample rows, need at least {min_rows}")
    arr = np.array(data)
    samples = arr[:, [header.index(c) for c in wanted]]
    t = arr[:, header.index("t")] if "t" in header else None
    return task.validate(samples), t
