"""The paper's figures (Figs. 3(c), 3(d), 4, 5) and the extras, drawn from our runs.

Each figure function takes the plain data of one :mod:`ilc_pin.paper.experiments` experiment and returns a
matplotlib ``Figure`` on the Agg canvas (no display, no global pyplot state), so what it draws
can be read back (lines' data, spans); :func:`save` writes a figure as PNG, atomically.
Lengths in [m], joint angles in [rad]; "trial" is the paper's iteration ``i``.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .. import analysis
from ..files import write_bytes_atomic

__all__ = ["arimoto", "fig3c", "fig3d", "fig4", "fig5", "literal_eq24", "save"]

_PAPER = dict(color="0.45", ls="--", lw=1)
_DPI = 110


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG (at the figures' resolution) to ``path`` atomically; the path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    return write_bytes_atomic(path, buf.getvalue())


def _trials_axis(ax, gammas, trials, cap: int, **style) -> None:
    """Trials vs gamma; runs that did not converge are drawn as open markers at ``cap + 2``."""
    g = np.asarray(gammas, float)
    t = np.array([np.nan if v is None else v for v in trials], float)
    ax.plot(g, t, **style)
    miss = np.isnan(t)
    if np.any(miss):
        label = style.get("label")
        ax.plot(
            g[miss],
            np.full(miss.sum(), cap + 2),
            ls="none",
            marker=style.get("marker", "o"),
            mfc="none",
            color=style.get("color"),
            label=f"{label}: not converged" if label else "not converged",
        )


# ---------------------------------------------------------------------------- Fig. 3(c)
def fig3c(rows: Sequence[Mapping], *, max_trials: int = 40) -> Figure:
    """Fig. 3(c): trials to Table 1's threshold vs gamma (2-link pointing task)."""
    fig = _figure(6.4, 4.2)
    ax = fig.add_subplot()
    _trials_axis(
        ax,
        [r["gamma"] for r in rows],
        [r["trials"] for r in rows],
        max_trials,
        marker="o",
        color="C0",
        label="ours",
    )
    ax.axvline(1.8, **_PAPER, label="paper: stable below 1.8")
    ax.axvline(0.9, color="0.65", ls=":", lw=1, label="paper: oscillatory above 0.9")
    ax.axhline(max_trials, color="0.8", lw=0.8)
    ax.set_xlabel("learning gain gamma")
    ax.set_ylabel(f"trials to mean L1 error < 0.01 (cap {max_trials})")
    ax.set_title("Fig. 3(c): 2-link pointing task")
    ax.set_xlim(0, 2.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------- Fig. 3(d)
def fig3d(data: Mapping) -> Figure:
    """Fig. 3(d): eigenvalues of ``I - gamma G`` vs gamma, two ways, and the measured rates."""
    gammas = np.linspace(0.005, 2.0, 400)
    g_lin = np.asarray(data["linearised_G"], float)
    g_diag = np.array([np.nan if v is None else v for v in data["paper_diag_G"]], float)
    eig_lin = analysis.iteration_eigenvalues(g_lin, gammas).real
    fig = _figure(11, 4.4)
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    lam = data["linearised_eigenvalues"]
    for k in range(eig_lin.shape[1]):
        ax.plot(gammas, eig_lin[:, k], color="C0", lw=2, label=f"linearised: 1 - gamma {lam[k]:.3g}")
    names = ("x", "y", "z")
    for k, value in enumerate(g_diag):
        if np.isfinite(value):
            ax.plot(
                gammas,
                1 - gammas * value,
                color="C3",
                ls="--" if data["paper_diag_usable"][k] else ":",
                label=f"paper's diagonal G_{names[k] * 2} = {value:.3g}"
                + ("" if data["paper_diag_usable"][k] else " (reference ~ 0)"),
            )
    for level in (1, -1):
        ax.axhline(level, color="k", lw=0.8)
    ax.axhline(0, color="0.7", lw=0.6)
    ax.axvline(data["paper_claim"], **_PAPER, label="paper: stable below 1.8")
    ax.axvline(data["measured_bound"], color="C2", lw=1, label=f"measured edge {data['measured_bound']:g}")
    ax.set_xlabel("learning gain gamma")
    ax.set_ylabel("eigenvalues of I - gamma G")
    ax.set_ylim(-1.8, 1.3)
    ax.set_title("Fig. 3(d): eigenvalues vs gain")
    ax.legend(fontsize=7, loc="lower left")

    rates = data["rates"]
    rg = np.array([r["gamma"] for r in rates], float)
    measured = np.array([np.nan if r["measured"] is None else r["measured"] for r in rates], float)
    rho_lin = [analysis.spectral_radius(g_lin, g) for g in gammas]
    usable = np.asarray(data["paper_diag_usable"], bool)
    bx.plot(gammas, rho_lin, color="C0", lw=2, label="linearised: max |1 - gamma lambda|")
    if np.any(usable):
        rho_diag = [analysis.spectral_radius(np.diag(g_diag[usable]), g) for g in gammas]
        bx.plot(gammas, rho_diag, color="C3", ls="--", label="paper's diagonal G (x entry)")
    bx.plot(rg, measured, "o", color="k", ms=4, label="measured rate e_(i+1) / e_i")
    bx.axhline(1, color="k", lw=0.8)
    bx.axvline(data["paper_claim"], **_PAPER)
    bx.set_xlabel("learning gain gamma")
    bx.set_ylabel("spectral radius / contraction per trial")
    bx.set_ylim(0, 1.6)
    bx.set_title("predicted vs measured rate")
    bx.legend(fontsize=7)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------- Fig. 4
def fig4(
    summaries: Mapping[str, Mapping],
    runs: Mapping,
    reference: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> Figure:
    """Fig. 4: per case (rows: no limits, limits) the reference, trial 1 and converged paths, and
    the joint commands vs sample for trial 1 (dashed) and the converged trial (solid), with the
    Eq. 23 limit bands in grey.
    """
    cases = [c for c in ("no_limits", "limits") if c in summaries]
    fig = _figure(12, 4.6 * len(cases))
    outer = fig.add_gridspec(len(cases), 2, width_ratios=(1, 1.3))
    ref = np.asarray(reference)
    j = np.arange(len(ref))
    for row, case in enumerate(cases):
        summary, result = summaries[case], runs[case]
        n_conv = summary["trials"] or len(result.trials)
        first, conv = result.trials[0], result.trials[n_conv - 1]
        ax = fig.add_subplot(outer[row, 0])
        ax.plot(ref[:, 0], ref[:, 1], "k-", lw=2.5, alpha=0.35, label="reference")
        ax.plot(first.y[:, 0], first.y[:, 1], "C3--", lw=1.2, label="trial 1")
        ax.plot(conv.y[:, 0], conv.y[:, 1], "C0-", lw=1.2, label=f"trial {conv.index} (converged)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        title = "limits enforced" if case == "limits" else "limits not enforced"
        ax.set_title(
            f"{title}, gamma {summary['gamma']:g}: {summary['trials']} trials (paper "
            f"{summary['paper_trials']})"
        )
        ax.legend(fontsize=8)
        inner = outer[row, 1].subgridspec(len(lower), 1, hspace=0.08)
        for k in range(len(lower)):
            jx = fig.add_subplot(inner[k])
            if np.isfinite(lower[k]) and np.isfinite(upper[k]):
                jx.axhspan(lower[k], upper[k], color="0.88", zorder=0)
                jx.axhline(lower[k], color="0.6", lw=0.7)
                jx.axhline(upper[k], color="0.6", lw=0.7)
            jx.plot(j, first.theta[:, k], "--", color=f"C{k}", lw=1)
            jx.plot(j, conv.theta[:, k], "-", color=f"C{k}", lw=1.4)
            jx.set_ylabel(f"theta{k + 1}", fontsize=8)
            jx.tick_params(labelsize=7)
            if k < len(lower) - 1:
                jx.set_xticklabels([])
            else:
                jx.set_xlabel("sample j (time)")
            if k == 0:
                jx.set_title(
                    f"joint commands [rad]: trial 1 dashed, trial {conv.index} solid; grey: Eq. 23 limits "
                    f"({'enforced' if case == 'limits' else 'not enforced'}); active bounds "
                    f"{summary['active_bounds']}",
                    fontsize=8,
                )
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------- Fig. 5
def fig5(rows: Sequence[Mapping], fig8: Mapping | None = None, *, max_trials: int = 40) -> Figure:
    """Fig. 5: trials to mean L1 < 0.05 vs gamma, with (red dots) and without (blue crosses) limits."""
    fig = _figure(6.6, 4.3)
    ax = fig.add_subplot()
    g = [r["gamma"] for r in rows]
    _trials_axis(
        ax,
        g,
        [r["trials_limits"] for r in rows],
        max_trials,
        ls="none",
        marker="o",
        color="C3",
        label="limits",
    )
    _trials_axis(
        ax,
        g,
        [r["trials_no_limits"] for r in rows],
        max_trials,
        ls="none",
        marker="x",
        color="C0",
        label="no limits",
    )
    ax.axvline(1.0, **_PAPER, label="paper: diverges above 1")
    for key, color in (("limits", "C3"), ("no_limits", "C0")):
        bound = (fig8 or {}).get(key, {}).get("linearised_bound")
        if bound is not None:
            ax.axvline(bound, color=color, lw=0.8, ls="-.", label=f"linearised bound ({key}) {bound:.2f}")
    ax.set_xlabel("learning gain gamma")
    ax.set_ylabel(f"trials to mean L1 error < 0.05 (cap {max_trials})")
    ax.set_title("Fig. 5: 4-link figure-eight")
    ax.set_xlim(0, 2.05)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------- extras
def literal_eq24(summary: Mapping, runs: Mapping) -> Figure:
    """Eq. 24 as printed and the full-size figure at the default centre: paths and errors."""
    fig = _figure(12, 4.4)
    axes = [fig.add_subplot(1, 3, k) for k in (1, 2, 3)]
    phi = np.linspace(0, 2 * np.pi, 200)
    for ax, key, title in (
        (axes[0], "limits", "Eq. 24 as printed"),
        (axes[1], "partial", "full size at (1.25, 3)"),
    ):
        res = runs[key]
        ref = res.trials[0].y_des
        ax.plot(ref[:, 0], ref[:, 1], "k-", lw=2.5, alpha=0.35, label="reference")
        for name, color in (("nominal_min_radius", "C1"), ("worn_min_radius", "C2")):
            r = summary[name]
            ax.plot(
                r * np.cos(phi),
                r * np.sin(phi),
                color=color,
                lw=0.8,
                label=f"closest approach {name[:4]} {r:.2f} m",
            )
        ax.plot(res.trials[0].y[:, 0], res.trials[0].y[:, 1], "C3--", lw=1, label="trial 1")
        last = res.trials[-1]
        ax.plot(last.y[:, 0], last.y[:, 1], "C0-", lw=1, label=f"trial {last.index}")
        unr = summary["unreachable_samples"] if key == "limits" else summary["partial"]["unreachable_samples"]
        if unr:
            ax.plot(ref[unr, 0], ref[unr, 1], "x", color="C3", ms=4, label="unreachable samples")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=6)
    bx = axes[2]
    for key, label in (("limits", "Eq. 24 as printed"), ("partial", "full size at (1.25, 3)")):
        errs = [t.norms["table1"] for t in runs[key].trials]
        bx.semilogy(np.arange(1, len(errs) + 1), errs, "o-", label=label)
    bx.axhline(0.05, color="0.5", ls="--", label="threshold 0.05")
    bx.set_xlabel("trial")
    bx.set_ylabel("mean L1 error [m]")
    bx.set_title(f"bounded error, limit violations: {summary['violations']}", fontsize=10)
    bx.legend(fontsize=7)
    fig.tight_layout()
    return fig


def arimoto(rows: Sequence[Mapping], *, tol: float = 0.05) -> Figure:
    """Arimoto's Eq. 2 per gamma: final mean L1 error and limit violations, raw and clamped."""
    fig = _figure(11, 4.2)
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for variant, color, marker in (("raw", "C3", "o"), ("clamped", "C0", "s")):
        mine = [r for r in rows if r["variant"] == variant]
        g = np.array([r["gamma"] for r in mine])
        err = np.array([np.nan if r["final_error"] is None else r["final_error"] for r in mine])
        best = np.array([np.nan if r["min_error"] is None else r["min_error"] for r in mine])
        ax.semilogy(g, err, marker=marker, ms=3, color=color, label=f"{variant}: after the last trial")
        ax.semilogy(g, best, ls=":", color=color, label=f"{variant}: smallest over the trials")
        conv = np.array([r["converged"] for r in mine])
        if np.any(conv):
            ax.semilogy(g[conv], err[conv], "*", ms=10, color=color, label=f"{variant}: converged")
        bx.plot(g, [r["violations"] for r in mine], marker=marker, ms=3, color=color, label=variant)
    ax.axhline(tol, color="0.5", ls="--", label=f"threshold {tol:g}")
    ax.set_xscale("log")
    ax.set_xlabel("learning gain gamma")
    ax.set_ylabel("mean L1 error [m]")
    ax.set_title("Arimoto (Eq. 2) on the figure-eight, Eq. 23 limits")
    ax.legend(fontsize=7)
    bx.set_xscale("log")
    bx.set_xlabel("learning gain gamma")
    bx.set_ylabel("commanded joint values outside the limits (all trials)")
    bx.set_title("limit violations")
    bx.legend(fontsize=8)
    fig.tight_layout()
    return fig
