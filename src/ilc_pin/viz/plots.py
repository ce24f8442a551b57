"""PNG figures of a learning run (matplotlib's object API on the Agg canvas; no pyplot state).

Three figures, each a pure function of the trial records, the reference and the robot's bounds:

=============  ==========================================================================
errors.png     every error norm of :data:`ilc_pin.norms.NORMS` per trial, log scale
paths.png      the reference and the measured path of every trial (x-y; plus x-z in 3-D)
joints.png     each joint's trajectory per trial against the sample index, the region
               outside ``[lower, upper]`` shaded grey (the limit bands)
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
from ..robot import Robot
from ..task import Task

__all__ = ["error_figure", "joints_figure", "paths_figure", "save", "write_run_plots"]

LIMIT_GREY = "0.82"
REFERENCE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.4, "label": "reference"}
NORM_LABELS = {
    "eq15": "Eq. 15: mean of |e|² [m²]",
    "table1": "Table 1: mean of |e|₁ [m]",
    "max": "max |e| [m]",
    "rms": "RMS |e| [m]",
}
"""Legend entries; for the pose task the error is a twist (m and rad), so the units are mixed."""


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


def error_figure(trials: Sequence[TrialRecord], task: Task | None = None):
    """The error norms per trial on a log scale (a matplotlib ``Figure``).

    One line per norm in the records (``eq15``, ``table1``, ``max``, ``rms``: see
    :mod:`ilc_pin.norms`); zeros are left out, as a log axis cannot show them.
    """
    if not trials:
        raise ConfigurationError("no trials to plot")
    fig = _figure(6.4, 4.2)
    ax = fig.add_subplot()
    index = np.array([t.index for t in trials])
    for name in (n for n in trials[0].norms if n != "metric"):
        values = np.array([t.norms[name] for t in trials], dtype=float)
        keep = values > 0
        ax.plot(index[keep], values[keep], marker="o", label=NORM_LABELS.get(name, name))
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    pose = task is not None and task.name == "pose"
    ax.set_ylabel("tracking error" + (" (pose twist: m and rad mixed)" if pose else ""))
    ax.set_xticks(index)
    ax.set_title("Error per trial")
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


def joints_figure(trials: Sequence[TrialRecord], robot: Robot):
    """Joint values per sample for every trial, one panel per joint [rad or m].

    The grey bands are the forbidden regions ``q < lower`` and ``q > upper`` (none for an
    unbounded side); a trajectory touching a band sits at its limit.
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
        finite = [v for v in (lo, hi) if np.isfinite(v)]
        span_lo = min([values.min(), *finite])
        span_hi = max([values.max(), *finite])
        pad = 0.15 * max(span_hi - span_lo, 1e-3)
        bottom, top = span_lo - pad, span_hi + pad
        if np.isfinite(lo):
            ax.axhspan(bottom, lo, color=LIMIT_GREY, zorder=0, label="beyond limit")
        if np.isfinite(hi):
            ax.axhspan(hi, top, color=LIMIT_GREY, zorder=0)
        for k, trial in enumerate(trials):
            last = k == len(trials) - 1
            ax.plot(samples, trial.theta[:, j], color=colors[k], linewidth=2.0 if last else 1.0)
        ax.set_ylim(bottom, top)
        ax.set_ylabel(robot.joint_names[j], fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"Joint trajectories of {robot.name} (grey: beyond the limits)")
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
