"""What a study found: per (law, noise, gamma) group, how often learning converged, in how many
trials, and to what error; written as ``summary.md`` and three plots.

Statistics over the group's twins: ``converged`` the share of runs whose stopping metric went
below tol; ``trials`` the median (and the 25th and 75th percentiles) of the trials the converged
runs took (trials to tolerance); ``floor`` the median of the last trial's noise-free error
``true_max`` over all runs (where the learning left the tool: below tol for converged runs, the
floor the noise leaves for runs that stopped on it); ``violations`` their sum.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..files import write_bytes_atomic, write_text_atomic

__all__ = ["Group", "dodged", "groups", "summary_markdown", "write_plots", "write_summary"]


@dataclass(frozen=True)
class Group:
    """The runs of one (law, noise, gamma) setting over the twins."""

    law: str
    noise: float
    gamma: float
    runs: int
    converged: float  # share of runs converged, in [0, 1]
    trials_median: float  # of the converged runs (NaN: none converged)
    trials_p25: float
    trials_p75: float
    floor: float  # median noise-free max error of the last trial [task units]
    violations: int


def groups(rows: Sequence[dict[str, Any]]) -> list[Group]:
    """The groups of ``rows`` (study result rows), sorted by law, noise, gamma."""
    by_key: dict[tuple[str, float, float], list[dict[str, Any]]] = {}
    for r in rows:
        by_key.setdefault((r["law"], r["noise"], r["gamma"]), []).append(r)
    out = []
    for (law, noise, gamma), members in sorted(by_key.items()):
        done = np.array([r["trials"] for r in members if r["converged"]], dtype=float)
        q = np.percentile(done, [25, 50, 75]) if len(done) else np.full(3, np.nan)
        out.append(
            Group(
                law,
                noise,
                gamma,
                len(members),
                len(done) / len(members),
                float(q[1]),
                float(q[0]),
                float(q[2]),
                float(np.median([r["true_max"] for r in members])),
                int(sum(r["violations"] for r in members)),
            )
        )
    return out


def _fmt(value: float, spec: str = ".3g") -> str:
    return "-" if not np.isfinite(value) else format(value, spec)


def summary_markdown(
    rows: Sequence[dict[str, Any]], total: int, title: str, settings: dict[str, str], plots: Sequence[str]
) -> str:
    """The study's ``summary.md``: its settings, the group table and the plots."""
    gs = groups(rows)
    lines = [f"# {title}", ""]
    lines += [f"- {key}: {value}" for key, value in settings.items()]
    lines += [f"- runs: {len(rows)} of {total}" + ("" if len(rows) == total else " (study not finished)"), ""]
    lines += [
        "| law | noise | gamma | runs | converged | trials to tol (median [p25, p75]) | final error "
        "(median noise-free max) | violations |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for g in gs:
        trials = (
            "-"
            if not np.isfinite(g.trials_median)
            else (f"{g.trials_median:g} [{g.trials_p25:g}, {g.trials_p75:g}]")
        )
        lines.append(
            f"| {g.law} | {g.noise:g} | {g.gamma:g} | {g.runs} | {100 * g.converged:.0f} % | {trials} | "
            f"{_fmt(g.floor)} | {g.violations} |"
        )
    best = {}
    for g in gs:
        if g.converged > 0 and np.isfinite(g.trials_median):
            key = (g.law, g.noise)
            rank = (-g.converged, g.trials_median, g.gamma)
            if key not in best or rank < best[key][0]:
                best[key] = (rank, g)
    if best:
        lines += ["", "Best gain per law and noise (most runs converged, then fewest trials):", ""]
        for (law, noise), (_, g) in sorted(best.items()):
            lines.append(
                f"- {law}, noise {noise:g}: gamma {g.gamma:g}, {100 * g.converged:.0f} % converged, median "
                f"{g.trials_median:g} trials"
            )
    if plots:
        lines += [""] + [f"![{Path(p).stem}]({Path(p).name})" for p in plots]
    return "\n".join(lines) + "\n"


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")
LINESTYLES = ("-", "--", "-.", ":")
DODGE = 0.015  # each series is offset sideways by this share of the x range, so none hides another


def dodged(xs: Sequence[float], k: int, n: int, span: float) -> np.ndarray:
    """The x positions of series ``k`` of ``n``: ``xs`` shifted by ``(k - (n - 1) / 2) DODGE
    span`` (``span``: the axis' x range, or 1 for a single value), so that series with equal
    values stay side by side instead of on top of each other."""
    return np.asarray(xs, dtype=float) + (k - (n - 1) / 2) * DODGE * span


def _style(k: int) -> dict[str, Any]:
    return {
        "marker": MARKERS[k % len(MARKERS)],
        "linestyle": LINESTYLES[k % len(LINESTYLES)],
        "markersize": 6,
    }


def _span(values: Sequence[float]) -> float:
    values = [v for v in values if np.isfinite(v)]
    return (max(values) - min(values)) if len(values) > 1 and max(values) > min(values) else 1.0


def write_plots(rows: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """``trials_vs_gamma.png``, ``success_rate.png``, ``error_floor.png`` in ``out``: one series
    per (law, noise) or (law, gamma), each with its own marker and line style, offset sideways
    (:func:`dodged`) so that equal series stay visible."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gs = groups(rows)
    series: dict[tuple[str, float], list[Group]] = {}
    for g in gs:
        series.setdefault((g.law, g.noise), []).append(g)
    paths = []
    span = _span([g.gamma for g in gs])
    shifted = " (series offset sideways to stay visible)" if len(series) > 1 else ""

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, ((law, noise), members) in enumerate(series.items()):
        gamma = dodged([g.gamma for g in members], k, len(series), span)
        median = [g.trials_median for g in members]
        line = ax.plot(gamma, median, label=f"{law}, noise {noise:g}", **_style(k))[0]
        ax.fill_between(
            gamma,
            [g.trials_p25 for g in members],
            [g.trials_p75 for g in members],
            alpha=0.15,
            color=line.get_color(),
        )
    ax.set(
        xlabel="gamma" + shifted, ylabel="trials to tolerance (converged runs)", title="Trials to converge"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "trials_vs_gamma.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, ((law, noise), members) in enumerate(series.items()):
        ax.plot(
            dodged([g.gamma for g in members], k, len(series), span),
            [100 * g.converged for g in members],
            label=f"{law}, noise {noise:g}",
            **_style(k),
        )
    ax.set(xlabel="gamma" + shifted, ylabel="runs converged [%]", ylim=(-5, 105), title="Success rate")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "success_rate.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    by_gamma: dict[tuple[str, float], list[Group]] = {}
    for g in gs:
        by_gamma.setdefault((g.law, g.gamma), []).append(g)
    noise_span = _span([g.noise for g in gs])
    for k, ((law, gamma), members) in enumerate(by_gamma.items()):
        members = sorted(members, key=lambda g: g.noise)
        ax.plot(
            dodged([g.noise for g in members], k, len(by_gamma), noise_span),
            [g.floor for g in members],
            label=f"{law}, gamma {gamma:g}",
            **_style(k),
        )
    ax.set(
        xlabel="measurement noise sigma"
        + (" (series offset sideways to stay visible)" if len(by_gamma) > 1 else ""),
        ylabel="median noise-free max error, last trial",
        title="Final error against noise",
    )
    if all(g.floor > 0 for g in gs):
        ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "error_floor.png"))
    return paths


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return write_bytes_atomic(path, buffer.getvalue())


def write_summary(rows, total, title, settings, out: Path, plots: bool = True) -> list[Path]:
    """Write the plots (with ``plots``) and ``summary.md`` into ``out``; returns their paths."""
    paths = write_plots(rows, out) if plots and rows else []
    text = summary_markdown(rows, total, title, settings, [str(p) for p in paths])
    return [*paths, write_text_atomic(out / "summary.md", text)]
