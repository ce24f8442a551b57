"""The paper's worked examples, computed with the package's own IK, plants and learning loop.

Each function returns plain data (lists, dicts, floats) so that ``ilc-pin reproduce`` can print
it beside the printed values and write it to ``reproduce.json``; tests compare both.

What the paper prints and what reproduces it (measured, see ``tests/test_paper.py``):

* Table 1's worn link is ``l2 = 1.25 m`` (as in Fig. 3 and Section 3.1), not the caption's 1.2;
  its ``e_norm`` column is the mean L1 norm (:func:`ilc_pin.norms.table1`), not Eq. 15.
* Eq. 22 as printed has the denominator ``l1^2 - l2^2 + 2 l1 l2 c2``; the identity
  ``x^2 + y^2 = l1^2 + l2^2 + 2 l1 l2 c2`` needs ``+ l2^2`` (with l1 = l2 = 1 the printed form
  divides by ``2 c2`` instead of ``2 + 2 c2``). Table 1 also uses the ``theta2 < 0`` branch,
  although Section 3.2 says both angles are assumed positive. :class:`TwoLinkClosedFormIK` uses
  the corrected formula on the printed branch, with ``atan2`` for the sign of ``theta1``.

Sections 3.4-4 (Figs. 3(c), 3(d), 4, 5, Arimoto): :func:`fig3c`, :func:`stability`,
:func:`fig8`, :func:`fig5`, :func:`literal_eq24`, :func:`arimoto_sweep`. They share the robots
and one :class:`IKSolver` per robot through :class:`TwoLinkSetup` / :class:`FourLinkSetup`.
Readings of the paper they encode (``ilc_pin.paper.report`` explains each beside the numbers):

* Example 2's threshold 0.05 is applied to Table 1's printed norm (mean L1); Eq. 15 as printed
  is already below 0.05 in trial 1 at the default placement (no learning needed), see
  :func:`fig8` (it records the trial counts under every norm).
* Eq. 24 as printed (centred on the base, 2 m wide) lies entirely inside the region Eq. 23's
  limits cannot reach; the figure-eight experiments use the half-size figure centred at
  (1.25, 3.0) m (:data:`ilc_pin.trajectory.DEFAULT_FIGURE8_CENTER`), and :func:`literal_eq24`
  shows what the algorithm does on the printed one.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .. import analysis
from .. import norms as _norms
from ..bundled import bundled_urdf
from ..ik import CONVERGED, UNREACHABLE, IKResult, IKSolver
from ..ilc import ILCResult, run_ilc, solve_trial
from ..plant import KinematicPlant
from ..robot import Robot, load_robot
from ..task import PlanarTask
from ..trajectory import figure_eight
from .arimoto import arimoto_step, run_arimoto

__all__ = [
    "ARIMOTO_GAMMAS",
    "EQ5_THETA",
    "FIG1C_THETA",
    "FIG3C_GAMMAS",
    "FIG5_GAMMAS",
    "FIG8_GAMMA",
    "FIG8_METRIC",
    "FIG8_PAPER_TRIALS",
    "FIG8_TOL",
    "FourLinkSetup",
    "PAPER_FIG5_DIVERGES_ABOVE",
    "PAPER_MONOTONIC_BELOW",
    "PAPER_STABLE_BELOW",
    "TABLE1",
    "TABLE1_SEED",
    "TwoLinkClosedFormIK",
    "TwoLinkSetup",
    "arimoto_linearised",
    "arimoto_sweep",
    "eq5",
    "fig1_robot",
    "fig1c",
    "fig3c",
    "fig5",
    "fig8",
    "four_link_setup",
    "gamma_grid",
    "ilc_first_trial",
    "literal_eq24",
    "per_sample_g",
    "stability",
    "table1",
    "table1_rows",
    "two_link_models",
    "two_link_setup",
]

_TABLE1_COLUMNS = ("i", "x_des", "y_des", "theta1", "theta2", "x", "y", "e_norm")
TABLE1 = [
    dict(zip(_TABLE1_COLUMNS, row, strict=True))
    for row in (
        (1, 1.414, 0.000, 0.785, -1.571, 1.520, -0.247, 0.354),
        (2, 1.308, 0.247, 1.029, -1.685, 1.455, 0.009, 0.050),
        (3, 1.268, 0.238, 1.056, -1.740, 1.412, -0.007, 0.009),
    )
]
"""Table 1 as printed."""

FIG1C_THETA = (0.0710, 0.6620, 0.9342, 0.6039)
"""Fig. 1(c): the constrained IK solution printed in Section 1 [rad]."""

EQ5_THETA = (-0.5, math.pi / 2, 0.0, 0.0)
"""Eq. 5: Arimoto's raw update from (0, pi/2, 0, 0) towards (1, 2.5) with gamma = 1 [rad]."""

TABLE1_TARGET = (1.414, 0.0)
TABLE1_SEED = (0.5, -1.0)
"""IK seed on the elbow branch Table 1 uses (theta2 < 0) [rad]."""


class TwoLinkClosedFormIK:
    """The closed-form inverse of Eqs. 21-22 for a planar 2-link arm, as an IK solver.

    ``theta2 = elbow * acos((x^2 + y^2 - l1^2 - l2^2) / (2 l1 l2))`` and
    ``theta1 = atan2(y, x) - atan2(l2 sin theta2, l1 + l2 cos theta2)``; ``elbow = -1`` is
    Table 1's branch. Out-of-reach targets are clipped to the workspace boundary
    (status ``"unreachable"``). It has :class:`IKSolver`'s ``solve`` interface, so
    :func:`ilc_pin.ilc.run_ilc` can use it as a cross-check.
    """

    def __init__(self, robot: Robot, l1: float, l2: float, elbow: int = -1):
        self.robot = robot
        self.task = PlanarTask()
        self.l1, self.l2, self.elbow = float(l1), float(l2), int(np.sign(elbow) or -1)
        self.active_tol = 1e-7

    def solve(self, y_des: np.ndarray, theta0: np.ndarray | None = None) -> IKResult:
        x, y = float(y_des[0]), float(y_des[1])
        c2 = (x * x + y * y - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        status = CONVERGED if -1.0 <= c2 <= 1.0 else UNREACHABLE
        t2 = self.elbow * math.acos(min(1.0, max(-1.0, c2)))
        t1 = math.atan2(y, x) - math.atan2(self.l2 * math.sin(t2), self.l1 + self.l2 * math.cos(t2))
        theta = self.robot.clip(np.array([t1, t2]))
        res = float(np.linalg.norm(self.task.measure(self.robot, theta) - np.asarray(y_des)))
        return IKResult(theta, status, res, 0, (), float(np.sum((theta - 1e-3) ** 2)))


def two_link_models() -> tuple[Robot, Robot]:
    """Example 1's nominal (1, 1 m) and worn (0.9, 1.25 m) 2-link arms."""
    return (
        load_robot(bundled_urdf("planar_2link_nominal"), "tool"),
        load_robot(bundled_urdf("planar_2link_worn"), "tool"),
    )


def table1(solver: str = "qp", max_trials: int = 10) -> ILCResult:
    """Example 1: the pointing task (1.414, 0), gamma = 1, stop when Table 1's norm < 0.01.

    ``solver``: ``"qp"`` (the package's ProxSuite IK seeded at :data:`TABLE1_SEED`) or
    ``"closed_form"`` (Eqs. 21-22).
    """
    nominal, worn = two_link_models()
    task = PlanarTask()
    if solver == "qp":
        ik = IKSolver(nominal, task)
    elif solver == "closed_form":
        ik = TwoLinkClosedFormIK(nominal, 1.0, 1.0)
    else:
        raise ValueError("solver must be 'qp' or 'closed_form'")
    return run_ilc(
        ik,  # type: ignore[arg-type]
        KinematicPlant(worn, task),
        np.array([TABLE1_TARGET]),
        1.0,
        tol=0.01,
        metric="table1",
        max_trials=max_trials,
        theta0=np.array(TABLE1_SEED),
    )


def table1_rows(result: ILCResult) -> list[dict]:
    """Table 1's columns from a learning run on the pointing task."""
    return [
        {
            "i": t.index,
            "x_des": float(t.y_des[0, 0]),
            "y_des": float(t.y_des[0, 1]),
            "theta1": float(t.theta[0, 0]),
            "theta2": float(t.theta[0, 1]),
            "x": float(t.y[0, 0]),
            "y": float(t.y[0, 1]),
            "e_norm": float(t.norms["table1"]),
        }
        for t in result.trials
    ]


def fig1_robot() -> Robot:
    """The nominal 4-link arm with Fig. 1's only limit, ``0 <= theta1 <= pi/2``."""
    robot = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    inf = math.inf
    return robot.with_bounds([0.0, -inf, -inf, -inf], [math.pi / 2, inf, inf, inf])


def fig1c() -> IKResult:
    """Fig. 1(c): constrained IK from (0, pi/2, 0, 0) to the target (1, 2.5)."""
    robot = fig1_robot()
    return IKSolver(robot, PlanarTask()).solve(np.array([1.0, 2.5]), np.array([0, math.pi / 2, 0, 0]))


def eq5() -> dict:
    """Eq. 5: one raw Arimoto update (Eq. 2) from Fig. 1(b)'s configuration, gamma = 1."""
    robot, task = fig1_robot(), PlanarTask()
    theta = np.array([0.0, math.pi / 2, 0.0, 0.0])
    step = arimoto_step(robot, task, theta, np.array([1.0, 2.5]), task.measure(robot, theta), 1.0)
    return {"theta": [float(v) for v in step.theta], "violates_limits": step.violates_limits}


# ============================================================================ Sections 3.4 - 4
def gamma_grid(start: float, stop: float, step: float) -> tuple[float, ...]:
    """``start, start + step, ..., stop`` rounded to 10 digits (no float drift in the JSON)."""
    n = int(round((stop - start) / step))
    return tuple(round(start + k * step, 10) for k in range(n + 1))


FIG3C_GAMMAS = gamma_grid(0.05, 2.0, 0.05)
"""Fig. 3(c)'s sweep: gamma in (0, 2], step 0.05."""
FIG5_GAMMAS = FIG3C_GAMMAS
"""Fig. 5's sweep: gamma in (0, 2], step 0.05."""
ARIMOTO_GAMMAS = gamma_grid(0.01, 0.2, 0.01) + gamma_grid(0.25, 2.0, 0.05)
"""Arimoto sweep: fine below 0.2, where Eq. 2's gains can contract at all, then step 0.05."""

PAPER_STABLE_BELOW = 1.8
"""Section 3.5: 'For 0 < gamma < 1.8 ... the ILC scheme is stable'."""
PAPER_MONOTONIC_BELOW = 0.9
"""Section 3.5: monotonic convergence for gamma < 0.9, oscillatory for 0.9 < gamma < 1.8."""
PAPER_FIG5_DIVERGES_ABOVE = 1.0
"""Fig. 5's caption: 'the solution diverges for gamma > 1'."""
FIG3C_MAX_TRIALS = 40
"""Section 3.4: 'We stop the learning if it takes more than 40 iterations'."""

FIG8_TOL = 0.05
"""Section 4.3: 'We stopped the algorithm when the error was below 0.05'."""
FIG8_METRIC = "table1"
"""The norm the 0.05 applies to: Table 1's printed e_norm (mean L1), see :func:`fig8`."""
FIG8_GAMMA = {"no_limits": 1.0, "limits": 0.9}
"""Section 4.3's gains: gamma = 1 without limits, 0.9 with Eq. 23's limits."""
FIG8_PAPER_TRIALS = {"no_limits": 2, "limits": 4}
"""Section 4.3 / Fig. 4: converged in trial 2 (no limits) and trial 4 (limits)."""
FIG8_MAX_TRIALS = 40


@dataclass
class TwoLinkSetup:
    """Example 1: the nominal and worn 2-link arms, one IK solver, the pointing target."""

    nominal: Robot
    worn: Robot
    task: PlanarTask
    ik: IKSolver
    plant: KinematicPlant
    target: np.ndarray  # (1, 2) [m]

    def run(self, gamma: float, *, tol: float = 0.01, max_trials: int = 10, patience: int = 3) -> ILCResult:
        """Table 1's learning run (mean L1 norm, seeded on the elbow branch) at gain ``gamma``."""
        return run_ilc(
            self.ik,
            self.plant,
            self.target,
            gamma,
            tol=tol,
            metric="table1",
            max_trials=max_trials,
            patience=patience,
            theta0=np.array(TABLE1_SEED),
        )


def two_link_setup() -> TwoLinkSetup:
    nominal, worn = two_link_models()
    task = PlanarTask()
    return TwoLinkSetup(
        nominal, worn, task, IKSolver(nominal, task), KinematicPlant(worn, task), np.array([TABLE1_TARGET])
    )


@dataclass
class FourLinkSetup:
    """Example 2: nominal arm with Eq. 23's limits and without, the worn arm, one IK per robot."""

    nominal: Robot  # unit links, Eq. 23's limits
    free: Robot  # unit links, no limits
    worn: Robot  # 1.25, 0.88, 1.15, 0.92 m, Eq. 23's limits (the plant ignores them)
    task: PlanarTask
    ik_limits: IKSolver
    ik_free: IKSolver
    ik_worn: IKSolver  # what the worn robot itself could reach under the limits
    plant: KinematicPlant
    reference: np.ndarray  # (61, 2) [m], the default figure-eight

    def solver(self, limits: bool) -> IKSolver:
        return self.ik_limits if limits else self.ik_free


def four_link_setup() -> FourLinkSetup:
    task = PlanarTask()
    nominal = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    worn = load_robot(bundled_urdf("planar_4link_worn"), "tool")
    free = nominal.without_limits()
    return FourLinkSetup(
        nominal,
        free,
        worn,
        task,
        IKSolver(nominal, task),
        IKSolver(free, task),
        IKSolver(worn, task),
        KinematicPlant(worn, task),
        figure_eight(),
    )


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _rate_window(errors: Sequence[float], lo: float = 1e-9, hi: float = 0.1) -> float:
    """Measured contraction rate from the trials whose error lies in ``[lo, hi]`` (linear regime)."""
    window = [e for e in errors if lo <= e <= hi]
    return analysis.contraction_rate(window, last=5) if len(window) >= 3 else math.nan


# ---------------------------------------------------------------------------- Fig. 3(c)
def fig3c(
    gammas: Sequence[float] = FIG3C_GAMMAS,
    max_trials: int = FIG3C_MAX_TRIALS,
    setup: TwoLinkSetup | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict]:
    """Fig. 3(c): trials to Table 1's threshold (mean L1 < 0.01) vs gamma, at most 40 trials.

    Each gain runs all ``max_trials`` trials (the learning law does not depend on the stopping
    rule, so the first trial below 0.01 is the trial Table 1's rule stops at); ``trials`` is
    ``None`` when no trial is below 0.01. Also per gain: the error after the last trial, the
    measured contraction rate (:func:`ilc_pin.analysis.contraction_rate` over the trials with
    errors in [1e-9, 0.1]) and whether some component of the signed error flips sign between
    two trials while above 1e-10 m (an oscillating mode that dominates somewhere in the run).
    """
    setup = setup or two_link_setup()
    rows = []
    for k, gamma in enumerate(gammas, start=1):
        res = setup.run(float(gamma), tol=0.0, max_trials=max_trials, patience=max_trials + 1)
        errors = res.errors
        trials = analysis.trials_to_threshold(errors, 0.01)
        rows.append(
            {
                "gamma": float(gamma),
                "trials": trials,
                "final_error": _finite(errors[-1]),
                "rate": _finite(_rate_window(errors)),
                "oscillatory": analysis.sign_changes(np.array([t.e for t in res.trials]), floor=1e-10),
            }
        )
        if progress is not None:
            progress(k, len(gammas))
    return rows


# ---------------------------------------------------------------------------- Fig. 3(d), stability
def stability(rows: Sequence[dict], setup: TwoLinkSetup | None = None) -> dict:
    """Section 3.5 / Fig. 3(d): eigenvalues of ``I - gamma G``, two ways, against the sweep ``rows``.

    (a) the paper's diagonal ``G`` (Eq. 17) at the converged trial of Table 1's run (gamma = 1):
    ``G_kk = y_k / y_des_k``; (b) the linearisation of the closed loop ``y_des -> y`` at the
    same trial, analytic ``J_worn J_nominal^-1`` and by finite differences through the real IK
    and plant. ``rows`` is :func:`fig3c`'s output (the measured side).
    """
    setup = setup or two_link_setup()
    task, nominal, worn, ik = setup.task, setup.nominal, setup.worn, setup.ik
    run = setup.run(1.0)
    conv = run.trials[-1]
    y_ref = setup.target[0]

    def lin_g(rec) -> np.ndarray:
        theta, y_des = rec.theta[0], rec.y_des[0]
        _, j_nom = task.residual(nominal, theta, y_des)
        _, j_worn = task.residual(worn, theta, y_des)
        return analysis.closed_loop_jacobian(j_worn, j_nom)

    g_lin = lin_g(conv)
    g_fd = analysis.closed_loop_jacobian_fd(
        lambda y, t: ik.solve(y, t).theta, lambda t: task.measure(worn, t), conv.y_des[0], conv.theta[0]
    )
    lam = np.linalg.eigvals(g_lin)
    lam = lam[np.argsort(lam.real)]
    g_diag, usable = analysis.paper_diagonal_g(conv.y_des[0], conv.y[0], y_ref)
    g_diag_t1, _ = analysis.paper_diagonal_g(run.trials[0].y_des[0], run.trials[0].y[0], y_ref)
    diag_used = np.diag(g_diag[usable])
    diag_all = np.diag(g_diag) if np.all(np.isfinite(g_diag)) else None

    gammas = [r["gamma"] for r in rows]
    trials = [r["trials"] for r in rows]
    finals = [r["final_error"] if r["final_error"] is not None else math.inf for r in rows]
    edge, edge_next = analysis.measured_bound(gammas, trials)
    fastest, tied = analysis.fastest_measured(gammas, trials, finals)
    fastest_pred, rho_pred = analysis.fastest_gamma(g_lin)
    osc = [r["gamma"] for r in rows if r["oscillatory"] and r["trials"] is not None]
    return {
        "paper_diag_bound": analysis.stable_gamma_bound(diag_used),
        "linearised_bound": analysis.stable_gamma_bound(g_lin),
        "measured_bound": edge,
        "paper_claim": PAPER_STABLE_BELOW,
        "fastest_gamma_measured": fastest,
        "fastest_gamma_predicted": fastest_pred,
        # details (see docs/paper.md, reproduce.json)
        "converged_trial": conv.index,
        "measured_bound_next": edge_next,
        "fastest_gammas_measured": tied,
        "fastest_gamma_predicted_diag": analysis.fastest_gamma(diag_used)[0],
        "rho_at_fastest_predicted": rho_pred,
        "paper_oscillatory_above": PAPER_MONOTONIC_BELOW,
        "paper_diag_G": g_diag,
        "paper_diag_G_trial1": g_diag_t1,
        "paper_diag_usable": usable,
        "paper_diag_bound_all_elements": None if diag_all is None else analysis.stable_gamma_bound(diag_all),
        "paper_diag_oscillation_onset": analysis.oscillation_onset(diag_used),
        "linearised_G": g_lin,
        "linearised_G_fd": g_fd,
        "linearised_fd_deviation": float(np.max(np.abs(g_fd - g_lin))),
        "linearised_eigenvalues": lam.real,
        "linearised_eigenvalues_imag": lam.imag,
        "linearised_eigenvalues_by_trial": [np.sort(np.linalg.eigvals(lin_g(t)).real) for t in run.trials],
        "linearised_oscillation_onset": analysis.oscillation_onset(g_lin),
        "measured_oscillation_onset": min(osc) if osc else None,
        "rates": [
            {
                "gamma": r["gamma"],
                "measured": r["rate"],
                "linearised": analysis.spectral_radius(g_lin, r["gamma"]),
                "paper_diag": analysis.spectral_radius(diag_used, r["gamma"]),
            }
            for r in rows
        ],
    }


# ---------------------------------------------------------------------------- Example 2
def per_sample_g(solver: IKSolver, worn: Robot, task: PlanarTask, y_des: np.ndarray, theta: np.ndarray):
    """Per-sample closed-loop Jacobians ``G_j`` through the real IK and plant, (N, dim, dim)."""
    return np.array(
        [
            analysis.closed_loop_jacobian_fd(
                lambda y, t: solver.solve(y, t).theta, lambda t: task.measure(worn, t), yd, th
            )
            for yd, th in zip(y_des, theta, strict=True)
        ]
    )


def fig8(
    limits: bool,
    gamma: float | None = None,
    setup: FourLinkSetup | None = None,
    *,
    tol: float = FIG8_TOL,
    metric: str = FIG8_METRIC,
    extra_trials: int = 3,
    linearise: bool = True,
) -> tuple[dict, ILCResult]:
    """Example 2 (Fig. 4): the worn 4-link arm learns the default figure-eight.

    ``limits``: Eq. 23 enforced (default gamma 0.9) or not (``robot.without_limits()``,
    default gamma 1). The run stops at ``metric < tol`` (the paper's rule); it is then
    continued ``extra_trials`` more trials so that the per-trial errors under every norm
    (:data:`ilc_pin.norms.NORMS`) tell at which trial each reading of "error below 0.05" is met.

    Returns ``(summary, result)``: the summary holds the JSON values (``gamma``, ``trials``,
    ``errors`` per trial up to the converged one, ``violations`` over all trials,
    ``active_bounds`` of the converged trial, and details); ``result`` the extended run.
    """
    setup = setup or four_link_setup()
    case = "limits" if limits else "no_limits"
    gamma = FIG8_GAMMA[case] if gamma is None else float(gamma)
    solver = setup.solver(limits)
    res = run_ilc(
        solver, setup.plant, setup.reference, gamma, tol=tol, metric=metric, max_trials=FIG8_MAX_TRIALS
    )
    ext = run_ilc(
        solver,
        setup.plant,
        setup.reference,
        gamma,
        tol=0.0,
        metric=metric,
        max_trials=len(res.trials) + extra_trials,
        patience=FIG8_MAX_TRIALS + extra_trials,
        history=res.trials,
    )
    trials = len(res.trials) if res.converged else None
    last = res.trials[-1]
    by_norm = {name: [t.norms[name] for t in ext.trials] for name in _norms.NORMS}
    paper_n = FIG8_PAPER_TRIALS[case]
    summary: dict = {
        "gamma": gamma,
        "trials": trials,
        "errors": res.errors,
        "violations": res.violations,
        "active_bounds": last.active_bounds,
        # details
        "paper_trials": paper_n,
        "metric": metric,
        "tol": tol,
        "status": res.status,
        "active_by_joint": np.count_nonzero(last.active_mask, axis=0),
        "active_bounds_by_trial": [t.active_bounds for t in ext.trials],
        "ik_status": last.ik_status,
        "ik_residual_max": max(t.ik_residual_max for t in res.trials),
        "errors_by_norm": by_norm,
        "trials_by_norm": {name: analysis.trials_to_threshold(v, tol) for name, v in by_norm.items()},
        "paper_trials_tol_interval": {
            name: analysis.threshold_interval(v, paper_n) for name, v in by_norm.items()
        },
        "max_error_converged": last.norms["max"],
    }
    if linearise:
        g = per_sample_g(solver, setup.worn, setup.task, last.y_des, last.theta)
        lam = np.linalg.eigvals(g)
        fastest, rho = analysis.fastest_gamma(g)
        summary.update(
            linearised_bound=analysis.stable_gamma_bound(g),
            fastest_gamma_predicted=fastest,
            rho_at_gamma=analysis.spectral_radius(g, gamma),
            rho_at_fastest=rho,
            eigenvalue_range=[float(lam.real.min()), float(lam.real.max())],
            eigenvalue_imag_max=float(np.abs(lam.imag).max()),
        )
    return summary, ext


def fig5(
    gammas: Sequence[float] = FIG5_GAMMAS,
    setup: FourLinkSetup | None = None,
    *,
    max_trials: int = FIG8_MAX_TRIALS,
    patience: int = 3,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict]:
    """Fig. 5: trials to mean L1 < 0.05 vs gamma, with and without Eq. 23's limits.

    Each run stops at the threshold, after ``max_trials``, or when its error grew ``patience``
    trials in a row (``run_ilc``'s divergence rule; the growing runs are the costly ones, as
    their desired poses leave the workspace). ``trials_*`` is ``None`` when not converged.
    """
    setup = setup or four_link_setup()
    rows = []
    for k, gamma in enumerate(gammas, start=1):
        row: dict = {"gamma": float(gamma)}
        for limits, key in ((True, "limits"), (False, "no_limits")):
            res = run_ilc(
                setup.solver(limits),
                setup.plant,
                setup.reference,
                float(gamma),
                tol=FIG8_TOL,
                metric=FIG8_METRIC,
                max_trials=max_trials,
                patience=patience,
            )
            row[f"trials_{key}"] = len(res.trials) if res.converged else None
            row[f"status_{key}"] = res.status
            row[f"final_error_{key}"] = _finite(res.errors[-1])
            row[f"violations_{key}"] = res.violations
        rows.append(row)
        if progress is not None:
            progress(k, len(gammas))
    return rows


class _RecordingSolver:
    """An :class:`IKSolver` stand-in that keeps the status of every solve, in call order.

    ``run_ilc`` solves trial 1's samples first, in order, so ``statuses[:N]`` are the nominal
    IK's verdicts on the reference itself, at no extra cost.
    """

    def __init__(self, solver: IKSolver):
        self.solver = solver
        self.robot = solver.robot
        self.task = solver.task
        self.active_tol = solver.active_tol
        self.statuses: list[str] = []

    def solve(self, y_des: np.ndarray, theta0: np.ndarray | None = None) -> IKResult:
        res = self.solver.solve(y_des, theta0)
        self.statuses.append(res.status)
        return res


def _worn_unreachable(setup: FourLinkSetup, ref: np.ndarray, min_radius: float) -> list[int]:
    """Samples the worn robot cannot reach under the limits.

    Closer to the base than the worn arm's closest approach ``min_radius`` [m]: unreachable
    without an IK solve; the others are solved with the worn robot's own IK (warm-started
    along the reference) and count when the solve does not converge.
    """
    out, prev = [], None
    for j, y in enumerate(ref):
        if np.linalg.norm(y) < min_radius:
            out.append(j)
            continue
        res = setup.ik_worn.solve(y, prev)
        prev = res.theta
        if res.status != CONVERGED:
            out.append(j)
    return out


def _learn_unreachable(setup: FourLinkSetup, ref: np.ndarray, gamma: float, max_trials: int):
    """Learning run on a partly unreachable reference, no early stop, plus trial 1's IK statuses."""
    rec = _RecordingSolver(setup.ik_limits)
    res = run_ilc(
        rec,  # type: ignore[arg-type]
        setup.plant,
        ref,
        gamma,
        tol=FIG8_TOL,
        metric=FIG8_METRIC,
        max_trials=max_trials,
        patience=max_trials + 1,
    )
    return res, rec.statuses[: len(ref)]


def literal_eq24(
    setup: FourLinkSetup | None = None,
    gamma: float = FIG8_GAMMA["limits"],
    max_trials: int = 8,
    partial_center: tuple[float, float] = (1.25, 3.0),
) -> tuple[dict, dict[str, ILCResult]]:
    """Eq. 24 as printed (``figure_eight(scale=1, center=(0, 0))``) under Eq. 23's limits.

    Runs ``max_trials`` trials (no divergence stop) and records: the samples the nominal IK does
    not solve in trial 1 (its input is the reference itself), by status; those the worn robot
    could not reach either; the error per trial; the drift ``max_j ||y_des(j) - y_ref(j)||`` of
    the desired poses (Eq. 14 integrates a persistent error); the limit violations. Also: each
    arm's closest approach to its base under the limits (IK of the target (0, 0)), the same
    reference without limits (the paper's Fig. 4 top row), and the full-size figure centred at
    ``partial_center``, of which only part is unreachable.

    Returns ``(summary, {"limits": ..., "no_limits": ..., "partial": ...})``.
    """
    setup = setup or four_link_setup()
    ref = figure_eight(scale=1.0, center=(0.0, 0.0))
    base = np.zeros(2)  # the closest approach to the base is the IK's nearest pose to (0, 0)
    nominal_min = float(np.linalg.norm(setup.task.measure(setup.nominal, setup.ik_limits.solve(base).theta)))
    worn_min = float(np.linalg.norm(setup.task.measure(setup.worn, setup.ik_worn.solve(base).theta)))
    res, statuses = _learn_unreachable(setup, ref, gamma, max_trials)
    nominal_bad = [j for j, st in enumerate(statuses) if st != CONVERGED]
    worn_bad = _worn_unreachable(setup, ref, worn_min)
    free = run_ilc(setup.ik_free, setup.plant, ref, FIG8_GAMMA["no_limits"], tol=FIG8_TOL, metric=FIG8_METRIC)
    last = res.trials[-1]
    per_sample = np.linalg.norm(last.e, axis=1)

    ref_p = figure_eight(scale=1.0, center=partial_center)
    part, statuses_p = _learn_unreachable(setup, ref_p, gamma, max_trials)
    bad_p = [j for j, st in enumerate(statuses_p) if st != CONVERGED]
    worn_bad_p = _worn_unreachable(setup, ref_p, worn_min)
    err_p = np.linalg.norm(part.trials[-1].e, axis=1)
    reach_p = np.setdiff1d(np.arange(len(ref_p)), worn_bad_p)
    summary = {
        "unreachable_samples": sorted(set(nominal_bad) | set(worn_bad)),
        "final_error": last.norms[FIG8_METRIC],
        "violations": res.violations,
        # details
        "n_samples": len(ref),
        "gamma": gamma,
        "trials_run": len(res.trials),
        "converged": res.converged,
        "nominal_unreachable_samples": [j for j, st in enumerate(statuses) if st == UNREACHABLE],
        "nominal_not_converged_samples": nominal_bad,
        "nominal_status_counts": dict(sorted(Counter(statuses).items())),
        "worn_unreachable_samples": worn_bad,
        "reference_max_radius": float(np.max(np.linalg.norm(ref, axis=1))),
        "nominal_min_radius": nominal_min,
        "worn_min_radius": worn_min,
        "errors": res.errors,
        "max_error_by_trial": [t.norms["max"] for t in res.trials],
        "final_max_error": float(per_sample.max()),
        "final_min_error": float(per_sample.min()),
        "y_des_drift": [float(np.max(np.linalg.norm(t.y_des - ref, axis=1))) for t in res.trials],
        "active_bounds_final": last.active_bounds,
        "ik_status_final": last.ik_status,
        "no_limits": {"trials": len(free.trials) if free.converged else None, "errors": free.errors},
        "partial": {
            "center": list(partial_center),
            "scale": 1.0,
            "unreachable_samples": sorted(set(bad_p) | set(worn_bad_p)),
            "nominal_not_converged_samples": bad_p,
            "worn_unreachable_samples": worn_bad_p,
            "errors": part.errors,
            "violations": part.violations,
            "final_max_error_reachable": float(err_p[reach_p].max()) if reach_p.size else None,
            "final_max_error_unreachable": float(err_p[worn_bad_p].max()) if worn_bad_p else None,
        },
    }
    return summary, {"limits": res, "no_limits": free, "partial": part}


def arimoto_sweep(
    theta0: np.ndarray,
    gammas: Sequence[float] = ARIMOTO_GAMMAS,
    setup: FourLinkSetup | None = None,
    *,
    max_trials: int = FIG8_MAX_TRIALS,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict]:
    """Arimoto's Eq. 2 on the default figure-eight under Eq. 23's limits, per gamma and variant.

    ``theta0`` (N, 4): the starting joints, the nominal IK solution of the reference (trial 1
    of the ILC). Same threshold and norm as :func:`fig8`, at most ``max_trials`` trials, no
    early divergence stop (a run is cheap: no IK). ``violations`` counts commanded joint values
    outside the limits over all trials (the raw variant commands its update unclamped).
    ``predicted_rho`` and ``linearised_bound`` come from :func:`arimoto_linearised` at ``theta0``.
    """
    setup = setup or four_link_setup()
    g_lin = arimoto_linearised(setup, theta0)
    bounds = {v: analysis.stable_gamma_bound(g) for v, g in g_lin.items()}
    rows = []
    for k, gamma in enumerate(gammas, start=1):
        for variant in ("raw", "clamped"):
            res = run_arimoto(
                setup.nominal,
                setup.plant,
                setup.task,
                setup.reference,
                theta0,
                float(gamma),
                variant=variant,
                tol=FIG8_TOL,
                max_trials=max_trials,
                metric=FIG8_METRIC,
                patience=max_trials + 1,
            )
            rows.append(
                {
                    "gamma": float(gamma),
                    "variant": variant,
                    "converged": res.converged,
                    "final_error": _finite(res.errors[-1]),
                    "violations": res.violations,
                    "trials": len(res.trials) if res.converged else None,
                    "violations_final": res.trials[-1].violations,
                    "min_error": _finite(min(res.errors)),
                    "predicted_rho": analysis.spectral_radius(g_lin[variant], float(gamma)),
                    "linearised_bound": bounds[variant],
                }
            )
        if progress is not None:
            progress(k, len(gammas))
    return rows


def arimoto_linearised(setup: FourLinkSetup, theta: np.ndarray) -> dict[str, np.ndarray]:
    """Per-sample iteration matrices of Eq. 2 linearised at the joints ``theta`` (N, nq).

    ``e^{i+1} = (I - gamma G_j) e^i`` with ``G_j = J_worn(theta_j) J_nominal(theta_j)^T`` [m^2]
    for the raw update and ``J_worn P_j J_nominal^T`` for the clamped one, ``P_j`` keeping the
    joints not at a bound at ``theta_j`` (those at a bound are held by the clamp, to first
    order when the update pushes them outwards). Returns ``{"raw": (N, 2, 2), "clamped": ...}``.
    """
    task, nominal = setup.task, setup.nominal
    raw, clamped = [], []
    for th, y in zip(theta, setup.reference, strict=True):
        _, j_nom = task.residual(nominal, th, y)
        _, j_worn = task.residual(setup.worn, th, y)
        free = (th - nominal.lower > setup.ik_limits.active_tol) & (
            nominal.upper - th > setup.ik_limits.active_tol
        )
        raw.append(j_worn @ j_nom.T)
        clamped.append(j_worn[:, free] @ j_nom[:, free].T)
    return {"raw": np.array(raw), "clamped": np.array(clamped)}


def ilc_first_trial(setup: FourLinkSetup) -> np.ndarray:
    """Joints of trial 1 of the ILC under the limits: the nominal IK of the reference, (N, 4)."""
    return solve_trial(setup.ik_limits, setup.reference, None, None)[0]
