"""``ilc-pin reproduce``: every experiment of the paper beside the printed values.

Writes ``DIR/reproduce.json`` (one key per experiment, see docs/paper.md), the figures as PNG
(``fig3c.png``, ``fig3d.png``, ``fig4.png``, ``fig5.png``, ``literal_eq24.png``,
``arimoto.png``) and ``DIR/REPORT.md`` (each of our numbers beside the paper's, every
difference explained). Each experiment is an entry of :data:`EXPERIMENTS`: a key of the JSON
file, a title, and a function ``fn(ctx=None) -> (data, lines)`` -- the JSON value and the text
printed beside the paper's numbers. The experiments share one :class:`Context` (robots, one IK
solver per robot, the raw runs the figures are drawn from).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from ..files import ensure_dir, to_jsonable, write_json_atomic
from ..ik.kernels import expecting
from ..paper import experiments as paper

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", default="out/reproduce", type=Path, help="output directory (default: %(default)s)"
    )
    parser.add_argument(
        "--fast",
        action="store_true",
        help="coarse gain grids and fewer trials (a quick check; the numbers differ from a full run)",
    )


# ---------------------------------------------------------------------------- shared state
class SweepProgress:
    """``progress(done, total)`` for a sweep: one redrawn line on a terminal, else 4 lines."""

    def __init__(self, label: str, stream: TextIO | None = None):
        self.label = label
        self.stream = stream or sys.stdout
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty()) if callable(isatty) else False
        self.start = time.perf_counter()
        self._quarter = 0

    def __call__(self, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.start
        text = f"    {self.label} {done}/{total} ({elapsed:.1f} s)"
        if self.tty:
            end = "\n" if done >= total else ""
            self.stream.write("\r\x1b[K" + text + end)
            self.stream.flush()
            return
        quarter = (4 * done) // total
        if quarter > self._quarter:
            self._quarter = quarter
            print(text, file=self.stream, flush=True)


@dataclass
class Context:
    """What the experiments share: settings, robots and solvers, JSON values, raw runs, figures."""

    out: Path | None = None
    fast: bool = False
    results: dict = field(default_factory=dict)
    raw: dict = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)
    _two: paper.TwoLinkSetup | None = None
    _four: paper.FourLinkSetup | None = None

    @property
    def two(self) -> paper.TwoLinkSetup:
        if self._two is None:
            self._two = paper.two_link_setup()
        return self._two

    @property
    def four(self) -> paper.FourLinkSetup:
        if self._four is None:
            self._four = paper.four_link_setup()
        return self._four

    def grid(self, full: tuple[float, ...], fast: tuple[float, ...]) -> tuple[float, ...]:
        return fast if self.fast else full

    def figure(self, name: str, draw: Callable[[], object]) -> None:
        """Write the figure ``draw()`` returns as ``out/name`` (nothing when there is no ``out``)."""
        if self.out is None:
            return
        from ..paper import figures as paper_figures

        self.figures.append(paper_figures.save(draw(), self.out / name))


def _fmt(value, spec: str = ".3g") -> str:
    return "-" if value is None else format(value, spec)


# ---------------------------------------------------------------------------- core experiments
def _table1(ctx: Context | None = None) -> tuple[object, list[str]]:
    rows = paper.table1_rows(paper.table1("qp"))
    cross = paper.table1_rows(paper.table1("closed_form"))
    cols = ("x_des", "y_des", "theta1", "theta2", "x", "y", "e_norm")
    lines = ["   i  " + "  ".join(f"{c:>15}" for c in cols) + "   (ours / paper)"]
    for ours, printed in zip(rows, paper.TABLE1, strict=False):
        cells = "  ".join(f"{ours[c]:>7.3f}/{printed[c]:<7.3f}" for c in cols)
        lines.append(f"{ours['i']:>4}  {cells}")
    dev = max(abs(o[c] - p[c]) for o, p in zip(rows, paper.TABLE1, strict=False) for c in cols)
    dev_cf = max(abs(o[c] - p[c]) for o, p in zip(cross, paper.TABLE1, strict=False) for c in cols)
    lines.append(
        f"trials: {len(rows)} (paper 3); max deviation {dev:.2e} (ProxSuite IK), "
        f"{dev_cf:.2e} (closed form, Eqs. 21-22)"
    )
    return rows, lines


def _fig1c(ctx: Context | None = None) -> tuple[object, list[str]]:
    res = paper.fig1c()
    theta = [float(v) for v in res.theta]
    lines = [
        "theta ours : "
        + ", ".join(f"{v:.4f}" for v in theta)
        + f"   ({res.status}, residual {res.residual:.1e})",
        "theta paper: " + ", ".join(f"{v:.4f}" for v in paper.FIG1C_THETA),
    ]
    return {"theta": theta}, lines


def _eq5(ctx: Context | None = None) -> tuple[object, list[str]]:
    data = paper.eq5()
    lines = [
        "theta ours : "
        + ", ".join(f"{v:.4f}" for v in data["theta"])
        + f"   violates 0 <= theta1: {data['violates_limits']}",
        "theta paper: " + ", ".join(f"{v:.4f}" for v in paper.EQ5_THETA) + "   violates: True",
    ]
    return data, lines


# ---------------------------------------------------------------------------- Sections 3.4 - 4
FAST_FIG3C = (0.25, 0.5, 0.75, 0.95, 1.0, 1.25, 1.5, 1.75, 2.0)
FAST_FIG5 = (0.5, 1.0, 1.5, 2.0)
FAST_ARIMOTO = (0.05, 0.1, 1.0, 2.0)
REPRODUCE_WORK = {False: 33_500, True: 4_500}
"""The samples the IK solves in ``reproduce`` (``False``) and ``reproduce --fast`` (``True``),
counted on 2026-12-18 (33,532 and 4,537; ``tests/test_kernels.py`` recounts the fast one): the
work declared to the kernel choice (:func:`~ilc_pin.ik.kernels.expecting`). The full sweeps repay
numba's start-up from their first trial; the fast ones, under
:data:`~ilc_pin.ik.kernels.WORK_FROM`, do not (measured: 6.5 s in numpy against 7.3 s compiled)."""


def _fig3c(ctx: Context | None = None) -> tuple[object, list[str]]:
    ctx = ctx or Context()
    gammas = ctx.grid(paper.FIG3C_GAMMAS, FAST_FIG3C)
    rows = paper.fig3c(gammas, setup=ctx.two, progress=SweepProgress("gamma"))
    from ..paper import figures as paper_figures

    ctx.figure("fig3c.png", lambda: paper_figures.fig3c(rows))
    conv = [r for r in rows if r["trials"] is not None]
    at1 = next((r["trials"] for r in rows if r["gamma"] == 1.0), None)
    lines = [
        f"{len(conv)}/{len(rows)} gains converge within {paper.FIG3C_MAX_TRIALS} trials "
        f"(gamma {min(r['gamma'] for r in conv):g}..{max(r['gamma'] for r in conv):g})"
        if conv
        else "no gain converges",
        f"trials at gamma = 1: {_fmt(at1)} (paper 3)",
    ]
    return rows, lines


def _stability(ctx: Context | None = None) -> tuple[object, list[str]]:
    ctx = ctx or Context()
    rows = ctx.results.get("fig3c")
    if rows is None:
        rows = paper.fig3c(ctx.grid(paper.FIG3C_GAMMAS, FAST_FIG3C), setup=ctx.two)
    data = paper.stability(rows, ctx.two)
    from ..paper import figures as paper_figures

    ctx.figure("fig3d.png", lambda: paper_figures.fig3d(data))
    lam = data["linearised_eigenvalues"]
    lines = [
        f"stable gamma < {data['linearised_bound']:.3f} (linearised, eig G = {lam[0]:.3f}, {lam[1]:.3f}), "
        f"< {data['paper_diag_bound']:.3f} (paper's diagonal G), paper {data['paper_claim']}",
        f"measured: converges within 40 trials up to gamma {data['measured_bound']:g} "
        f"(next {_fmt(data['measured_bound_next'], 'g')} does not)",
        f"fastest gamma: measured {data['fastest_gamma_measured']:g} "
        f"(ties {data['fastest_gammas_measured']}), predicted {data['fastest_gamma_predicted']:.3f} "
        f"(linearised), {data['fastest_gamma_predicted_diag']:.3f} (diagonal)",
        f"oscillation from gamma {data['linearised_oscillation_onset']:.3f} (linearised), "
        f"{data['paper_diag_oscillation_onset']:.3f} (diagonal), "
        f"{_fmt(data['measured_oscillation_onset'], 'g')} (measured sign flips); paper 0.9",
    ]
    return data, lines


def _fig8(ctx: Context | None = None) -> tuple[object, list[str]]:
    ctx = ctx or Context()
    out, lines, runs = {}, [], {}
    for limits, key in ((False, "no_limits"), (True, "limits")):
        summary, result = paper.fig8(limits, setup=ctx.four)
        out[key], runs[key] = summary, result
        lines.append(
            f"{key:>9}: gamma {summary['gamma']:g}, trials {_fmt(summary['trials'])} "
            f"(paper {summary['paper_trials']}), errors {', '.join(f'{e:.4f}' for e in summary['errors'])}, "
            f"active bounds {summary['active_bounds']}, violations {summary['violations']}, "
            f"trials by norm {summary['trials_by_norm']}"
        )
    ctx.raw["fig8"] = runs
    four = ctx.four
    from ..paper import figures as paper_figures

    ctx.figure(
        "fig4.png",
        lambda: paper_figures.fig4(out, runs, four.reference, four.nominal.lower, four.nominal.upper),
    )
    return out, lines


def _fig5(ctx: Context | None = None) -> tuple[object, list[str]]:
    ctx = ctx or Context()
    gammas = ctx.grid(paper.FIG5_GAMMAS, FAST_FIG5)
    rows = paper.fig5(gammas, setup=ctx.four, progress=SweepProgress("gamma"))
    fig8 = ctx.results.get("fig8", {})
    from ..paper import figures as paper_figures

    ctx.figure("fig5.png", lambda: paper_figures.fig5(rows, fig8))
    lines = []
    for key in ("no_limits", "limits"):
        trials = [r[f"trials_{key}"] for r in rows]
        gs = [r["gamma"] for r in rows]
        conv = [g for g, t in zip(gs, trials, strict=True) if t is not None]
        best = min((t for t in trials if t is not None), default=None)
        fastest = [g for g, t in zip(gs, trials, strict=True) if t == best and t is not None]
        lines.append(
            f"{key:>9}: converges for gamma {min(conv, default=float('nan')):g}.."
            f"{max(conv, default=float('nan')):g}; fewest trials {_fmt(best)} at gamma {fastest}"
        )
    return rows, lines


def _literal_eq24(ctx: Context | None = None) -> tuple[object, list[str]]:
    ctx = ctx or Context()
    summary, runs = paper.literal_eq24(ctx.four, max_trials=3 if ctx.fast else 6)
    ctx.raw["literal_eq24"] = runs
    from ..paper import figures as paper_figures

    ctx.figure("literal_eq24.png", lambda: paper_figures.literal_eq24(summary, runs))
    part = summary["partial"]
    lines = [
        f"unreachable samples: {len(summary['unreachable_samples'])}/{summary['n_samples']} "
        f"(reference within {summary['reference_max_radius']:.2f} m of the base; the arm under Eq. 23 "
        f"comes no closer than {summary['nominal_min_radius']:.2f} m nominal, "
        f"{summary['worn_min_radius']:.2f} m worn)",
        f"error per trial {', '.join(f'{e:.2f}' for e in summary['errors'])} (bounded), "
        f"violations {summary['violations']}; without limits: trials {_fmt(summary['no_limits']['trials'])}",
        f"full-size figure at {tuple(part['center'])}: {len(part['unreachable_samples'])} "
        "unreachable samples, "
        f"final max error {_fmt(part['final_max_error_reachable'])} m (reachable by the worn arm) / "
        f"{_fmt(part['final_max_error_unreachable'])} m (not), violations {part['violations']}",
    ]
    return summary, lines


def _arimoto(ctx: Context | None = None) -> tuple[object, list[str]]:
    ctx = ctx or Context()
    runs = ctx.raw.get("fig8")
    theta0 = runs["limits"].trials[0].theta if runs else paper.ilc_first_trial(ctx.four)
    gammas = ctx.grid(paper.ARIMOTO_GAMMAS, FAST_ARIMOTO)
    rows = paper.arimoto_sweep(theta0, gammas, setup=ctx.four, progress=SweepProgress("gamma"))
    from ..paper import figures as paper_figures

    ctx.figure("arimoto.png", lambda: paper_figures.arimoto(rows))
    lines = []
    for variant in ("raw", "clamped"):
        mine = [r for r in rows if r["variant"] == variant]
        conv = [r["gamma"] for r in mine if r["converged"]]
        viol = sum(r["violations"] for r in mine if r["converged"])
        lines.append(
            f"{variant:>7}: converges for gamma {conv if conv else 'none'} of {len(mine)} gains"
            + (f" (limit violations in those runs: {viol})" if conv else "")
        )
    lines.append("paper: 'not able to converge for any gamma in (0, 2]'")
    return rows, lines


def _laws(ctx: Context | None = None) -> tuple[object, list[str]]:
    ctx = ctx or Context()
    from ..paper.beyond import laws

    rows = laws(ctx.two, ctx.four)
    lines = [
        f"{r['label']}, {r['metric']} < {r['tol']:g}: Eq. 14 {_fmt(r['trials_paper'])} trials, "
        f"model law {_fmt(r['trials_model'])} (violations {r['violations']})"
        for r in rows
    ]
    return rows, lines


EXPERIMENTS: list[tuple[str, str, Callable[..., tuple[object, list[str]]]]] = [
    ("table1", "Table 1: 2-link pointing task, gamma = 1", _table1),
    ("fig1c", "Fig. 1(c): constrained IK, 0 <= theta1 <= pi/2", _fig1c),
    ("eq5", "Eq. 5: Arimoto's raw update", _eq5),
    ("fig3c", "Fig. 3(c): trials to convergence vs gamma, 2-link pointing task", _fig3c),
    ("stability", "Fig. 3(d): eigenvalues of I - gamma G, predicted and measured stability", _stability),
    ("fig8", "Fig. 4: the 4-link figure-eight, without (gamma 1) and with (gamma 0.9) limits", _fig8),
    ("fig5", "Fig. 5: trials vs gamma, 4-link figure-eight, with and without limits", _fig5),
    ("literal_eq24", "Eq. 24 as printed: a reference the limited arm cannot reach", _literal_eq24),
    ("arimoto", "Arimoto's Eq. 2 on the figure-eight under the limits", _arimoto),
    ("laws", "Beyond the paper: Eq. 14 against the identified-model law", _laws),
]


def run(args: argparse.Namespace) -> int:
    out = ensure_dir(args.out)
    ctx = Context(out=out, fast=bool(getattr(args, "fast", False)))
    total = time.perf_counter()
    timings: dict[str, float] = {}
    # the sweeps are many small runs (Fig. 5 alone: 2 x 40 gains x 2-40 trials x 61 samples): the
    # kernels chosen by the work of them all (ilc_pin.ik.kernels.dispatch), not by each run's
    with expecting(REPRODUCE_WORK[ctx.fast]):
        for k, (key, title, fn) in enumerate(EXPERIMENTS, start=1):
            print(f"[{k}/{len(EXPERIMENTS)}] {title}", flush=True)
            start = time.perf_counter()
            data, lines = fn(ctx)
            ctx.results[key] = to_jsonable(data)
            for line in lines:
                print("    " + line)
            timings[key] = time.perf_counter() - start
            print(f"    ({timings[key]:.2f} s)", flush=True)
    path = write_json_atomic(out / "reproduce.json", ctx.results)
    from ..paper import report

    report_path = report.write_report(out, ctx.results, fast=ctx.fast, timings=timings)
    print(
        f"wrote {path}, {report_path} and {len(ctx.figures)} figures in {time.perf_counter() - total:.1f} s"
    )
    sys.stdout.flush()
    return 0
