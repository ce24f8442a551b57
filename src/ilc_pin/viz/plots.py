"""PNG figures of a learning run (matplotlib's object API on the Agg canvas; no pyplot state).

Three figures, each a pure function of the trial records, the reference and the robot's bounds:

=============  ==========================================================================
errors.png     the error per trial, log scale: the largest and the rms position error [mm]
               (and Table 1's mean L1 norm [mm]); the pose task: position [mm] and
               orientation [mrad] in two panels (:func:`ilc_pin.norms.error_parts`)
paths.png      the reference and the measured path of every trial (x-y; plus x-z in 3-D)
joints.png     each joint's trajectory per trial against the sample index, each panel
               scaled to that joint's motion; its limits drawn (red, the region beyond
               shaded grey) when in view, else written in the panel
=============  ==========================================================================

Trials are coloured by a ramp from the first (pale) to the last (dark); the last trial is drawn
thicker.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import ConfigurationError, InvalidReference
from ..files import ensure_dir, write_bytes_atomic
from ..ilc import TrialRecord
from ..norms import error_parts
from ..robot import Robot
from ..task import Task

__all__ = [
    "error_figure",
    "error_series",
    "joint_view",
    "joints_figure",
    "paths_figure",
    "save",
    "write_run_plots",
]

LIMIT_GREY = "0.82"
REFERENCE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.4, "label": "reference"}
LIMIT_RED = "#c0392b"
ERROR_LABELS = {
    "position_max": "max position error [mm]",
    "position_rms": "RMS position error [mm]",
    "table1": "Table 1: mean of |e|₁ [mm]",
    "orientation_max": "max orientation error [mrad]",
    "orientation_rms": "RMS orientation error [mrad]",
}
"""Legend entries of errors.png (each in the unit of its panel's axis)."""


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _trial_colors(count: int) -> list[tuple[float, float, float, float]]:
    from matplotlib import colormaps

    cmap = colormaps["Blues"]
    return [cmap(0.35 + 0.6 * (k / max(1, count - 1) if count > 1 else 1.0)) for k in range(count)]


def _check(trials: Sequence[TrialRecord], reference: np.ndarray, task: Task) -> np.ndarray:
    if not trials:
        raise ConfigurationError("no trials to plot")
    reference = task.validate(reference)
    if len(reference) != len(trials[0].y):
        raise InvalidReference(
            f"reference has {len(reference)} samples but the trials have {len(trials[0].y)}"
        )
    return reference


def error_series(trials: Sequence[TrialRecord]) -> list[dict[str, np.ndarray]]:
    """The series errors.png draws, per panel: label key -> values per trial [mm or mrad]
    (position: max, rms and Table 1's mean L1 norm; the pose task: position max and rms, then
    orientation max and rms)."""
    parts = [error_parts(t.e).summary() for t in trials]
    if "orientation_max" in parts[0]:
        names = [("position_max", "position_rms"), ("orientation_max", "orientation_rms")]
    else:
        names = [("position_max", "position_rms", "table1")]
    out = []
    for panel in names:
        out.append(
            {
                name: 1e3
                * np.array(
                    [
                        t.norms["table1"] if name == "table1" else p[name]
                        for t, p in zip(trials, parts, strict=True)
                    ]
                )
                for name in panel
            }
        )
    return out


def error_figure(trials: Sequence[TrialRecord], task: Task | None = None):
    """The error per trial on a log scale (a matplotlib ``Figure``): :func:`error_series`, one
    panel per unit (mm; for the pose task mm and mrad); zeros are left out, as a log axis
    cannot show them. ``task`` is not needed (the errors' width tells the pose task)."""
    if not trials:
        raise ConfigurationError("no trials to plot")
    panels = error_series(trials)
    fig = _figure(6.4 if len(panels) == 1 else 10.4, 4.2)
    index = np.array([t.index for t in trials])
    for k, series in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        for name, values in series.items():
            keep = values > 0
            ax.plot(index[keep], values[keep], marker="o", label=ERROR_LABELS[name])
        ax.set_yscale("log")
        ax.set_xlabel("trial")
        rotation = "orientation_max" in series
        ax.set_ylabel("orientation error [mrad]" if rotation else "position error [mm]")
        ax.set_xticks(index)
        ax.set_title("Orientation error per trial" if rotation else "Position error per trial")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small")
    return fig


def _xyz(task: Task, samples: np.ndarray) -> np.ndarray:
    arr = np.asarray(samples, dtype=float).reshape(len(samples), -1)
    if arr.shape[1] == 2:
        return np.column_stack([arr, np.zeros(len(arr))])
    return arr[:, :3]


def paths_figure(trials: Sequence[TrialRecord], reference: np.ndarray, task: Task):
    """Reference vs measured tool path of every trial: x-y, and x-z for 3-D tasks [m]."""
    reference = _check(trials, reference, task)
    planes = [(0, 1)] if task.name == "xy" else [(0, 1), (0, 2)]
    fig = _figure(5.2 * len(planes), 4.8)
    colors = _trial_colors(len(trials))
    ref = _xyz(task, reference)
    names = "xyz"
    for p, (a, b) in enumerate(planes):
        ax = fig.add_subplot(1, len(planes), p + 1)
        for k, trial in enumerate(trials):
            y = _xyz(task, trial.y)
            last = k == len(trials) - 1
            ax.plot(
                y[:, a],
                y[:, b],
                color=colors[k],
                linewidth=2.0 if last else 1.0,
                label=f"trial {trial.index}",
            )
        ax.plot(ref[:, a], ref[:, b], **REFERENCE_STYLE)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{names[a]} [m]")
        ax.set_ylabel(f"{names[b]} [m]")
        ax.grid(True, alpha=0.3)
        if p == 0:
            ax.set_title("Reference and measured paths")
            handles, labels = ax.get_legend_handles_labels()
            keep = [0, len(trials) - 1, len(trials)] if len(trials) > 2 else list(range(len(labels)))
            ax.legend([handles[i] for i in keep], [labels[i] for i in keep], fontsize="small")
    return fig


def joint_view(values: np.ndarray, lower: float, upper: float) -> tuple[float, float]:
    """The y-range of a joint's panel: its values' range padded by 15 % (at least 0.01 rad or m
    on each side), widened to a limit that lies within one more span of it (so that a limit the
    trajectory approaches shows), never to a limit farther away."""
    lo, hi = float(np.min(values)), float(np.max(values))
    pad = max(0.15 * (hi - lo), 0.01)
    bottom, top = lo - pad, hi + pad
    span = top - bottom
    if np.isfinite(lower) and bottom - span <= lower < bottom:
        bottom = lower - 0.1 * span
    if np.isfinite(upper) and top < upper <= top + span:
        top = upper + 0.1 * span
    return bottom, top


def joints_figure(trials: Sequence[TrialRecord], robot: Robot):
    """Joint values per sample for every trial, one panel per joint [rad or m], each panel scaled
    to that joint's motion (:func:`joint_view`).

    A limit in view is a red line with the region beyond it shaded grey (a trajectory touching
    it sits at the limit); limits out of view are written in the panel's corner.
    """
    if not trials:
        raise ConfigurationError("no trials to plot")
    nq = trials[0].theta.shape[1]
    if nq != robot.nq:
        raise ConfigurationError(f"trials have {nq} joints but robot {robot.name} has {robot.nq}")
    fig = _figure(7.0, 1.7 * nq + 0.8)
    axes = fig.subplots(nq, 1, sharex=True, squeeze=False)[:, 0]
    colors = _trial_colors(len(trials))
    samples = np.arange(trials[0].theta.shape[0])
    for j, ax in enumerate(axes):
        values = np.concatenate([t.theta[:, j] for t in trials])
        lo, hi = float(robot.lower[j]), float(robot.upper[j])
        bottom, top = joint_view(values, lo, hi)
        off = []
        for limit, beyond in ((lo, (bottom, lo)), (hi, (hi, top))):
            if not np.isfinite(limit):
                continue
            if bottom <= limit <= top:
                ax.axhspan(*beyond, color=LIMIT_GREY, zorder=0)
                ax.axhline(limit, color=LIMIT_RED, linewidth=1.0, zorder=1)
            else:
                off.append(f"{limit:+.3g}")
        for k, trial in enumerate(trials):
            last = k == len(trials) - 1
            ax.plot(samples, trial.theta[:, j], color=colors[k], linewidth=2.0 if last else 1.0, zorder=2)
        ax.set_ylim(bottom, top)
        ax.set_ylabel(robot.joint_names[j], fontsize="small")
        ax.grid(True, alpha=0.3)
        if off:
            ax.text(
                0.99, 0.04, f"limits {' / '.join(off)} out of view", transform=ax.transAxes,
                ha="right", va="bottom", fontsize="x-small", color="0.35",
            )  # fmt: skip
    axes[0].set_title(f"Joint trajectories of {robot.name} (red: a limit, grey: beyond it)")
    axes[-1].set_xlabel("sample")
    return fig


def save(fig, path: str | Path) -> Path:
    """Write the figure ``fig`` as PNG to ``path`` atomically; the path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return write_bytes_atomic(path, buf.getvalue())


def write_run_plots(
    directory: str | Path,
    trials: Sequence[TrialRecord],
    reference: np.ndarray,
    task: Task,
    robot: Robot,
) -> list[Path]:
    """Write ``errors.png``, ``paths.png`` and ``joints.png`` into ``directory``; their paths.

    Raises:
        ConfigurationError: no trials, or trials with another number of joints than ``robot``.
        InvalidReference / InvalidTask: a reference that does not fit the trials or the task.
        OutputError: the directory cannot be created or written.
    """
    trials = list(trials)
    figures = {
        "errors.png": error_figure(trials, task),
        "paths.png": paths_figure(trials, reference, task),
        "joints.png": joints_figure(trials, robot),
    }
    directory = ensure_dir(directory)
    return [save(fig, directory / name) for name, fig in figures.items()]
