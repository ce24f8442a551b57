"""Convergence and stability of the task-space ILC (Section 2.2): linearisation, eigenvalues, sweeps.

Pure math on arrays and on the package's solver/plant objects; no files, no plots.

Near a trial, one sample of the closed loop "desired pose -> IK on the nominal model -> worn
robot" is linearised as ``dy = G dy_des`` with::

    G = d plant(IK(y_des)) / d y_des                     (dim, dim)
      = J_worn(theta) J_nominal(theta)^-1                square arm, no active bound

and the learning law ``y_des <- y_des + gamma e`` then gives the error recursion of Eq. 18,
``e^{i+1} = (I - gamma G) e^i``. The paper instead takes ``G`` diagonal, the element-wise ratio
``G_kk = y_k / y_des_k`` (Eq. 17). Either way the iteration contracts when every eigenvalue of
``I - gamma G`` lies inside the unit circle. For an eigenvalue ``lambda`` of ``G``::

    |1 - gamma lambda| < 1   <=>   0 < gamma < 2 Re(lambda) / |lambda|^2      (Re lambda > 0)

so the stable range is ``0 < gamma < min_k 2 Re(lambda_k) / |lambda_k|^2`` (empty when some
``Re lambda_k <= 0``), the asymptotic rate at ``gamma`` is the spectral radius
``rho(gamma) = max_k |1 - gamma lambda_k|``, and a real eigenvalue ``1 - gamma lambda_k`` turns
negative (oscillating error) for ``gamma > 1 / lambda_k``. With several samples (a trajectory)
the worst sample sets the range and the rate.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from .errors import InvalidGain

__all__ = [
    "closed_loop_jacobian",
    "closed_loop_jacobian_fd",
    "contraction_rate",
    "fastest_gamma",
    "fastest_measured",
    "iteration_eigenvalues",
    "measured_bound",
    "oscillation_onset",
    "paper_diagonal_g",
    "sign_changes",
    "spectral_radius",
    "stable_gamma_bound",
    "threshold_interval",
    "trials_to_threshold",
]


def _check_gammas(gammas) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(gammas, dtype=float))
    bad = arr[~np.isfinite(arr) | (arr <= 0)]
    if bad.size:
        raise InvalidGain(float(bad[0]))
    return arr


def _eigs(g_matrices) -> np.ndarray:
    """Eigenvalues of one (dim, dim) matrix or a stack (n, dim, dim): shape (n, dim), complex."""
    g = np.asarray(g_matrices, dtype=float)
    if g.ndim == 2:
        g = g[None]
    if g.ndim != 3 or g.shape[1] != g.shape[2]:
        raise ValueError(f"G must be (dim, dim) or (n, dim, dim), got shape {np.shape(g_matrices)}")
    return np.linalg.eigvals(g)


# ---------------------------------------------------------------------------- the linearisation
def closed_loop_jacobian(j_actual: np.ndarray, j_nominal: np.ndarray) -> np.ndarray:
    """Analytic ``G = J_actual J_nominal^-1`` of a square arm with no active bound, (dim, dim).

    ``J`` are the task Jacobians ``dy/dtheta`` [m/rad] of the actual (worn) and nominal models
    at the commanded joints. (The IK inverts the nominal model exactly: ``dtheta = J_nom^-1
    dy_des``; the robot moves by ``dy = J_act dtheta``.)
    """
    j_actual, j_nominal = np.asarray(j_actual, float), np.asarray(j_nominal, float)
    if j_nominal.shape[0] != j_nominal.shape[1] or j_actual.shape != j_nominal.shape:
        raise ValueError(
            f"the analytic G needs square Jacobians of equal shape, got {j_actual.shape} and "
            f"{j_nominal.shape}; use closed_loop_jacobian_fd for redundant arms"
        )
    return j_actual @ np.linalg.inv(j_nominal)


def closed_loop_jacobian_fd(
    solve: Callable[[np.ndarray, np.ndarray], np.ndarray],
    measure: Callable[[np.ndarray], np.ndarray],
    y_des: np.ndarray,
    theta: np.ndarray,
    step: float = 1e-5,
) -> np.ndarray:
    """``G = d measure(solve(y_des)) / d y_des`` by central differences, shape (dim, dim).

    Args:
        solve: ``(y_des, theta_warm) -> theta``, the IK of one sample (e.g.
            ``lambda y, t: solver.solve(y, t).theta``); warm-started at ``theta`` so the
            difference stays on the same IK branch.
        measure: ``theta -> y``, the plant's task coordinates of one sample [m].
        y_des: the desired sample around which to differentiate [m].
        theta: the joints the IK returned for ``y_des`` [rad].
        step: finite-difference step [m]; the IK's tolerance divided by ``step`` bounds the error.

    Through the real constrained IK this is the sensitivity of the joint-limited inverse too
    (joints held at a bound do not move); at a change of the active set it is one-sided.
    """
    y_des = np.asarray(y_des, dtype=float)
    dim = y_des.size
    g = np.empty((dim, dim))
    for k in range(dim):
        d = np.zeros(dim)
        d[k] = step
        y_plus = np.asarray(measure(solve(y_des + d, theta)), float)
        y_minus = np.asarray(measure(solve(y_des - d, theta)), float)
        g[:, k] = (y_plus - y_minus) / (2 * step)
    return g


def paper_diagonal_g(
    y_des: np.ndarray, y: np.ndarray, y_ref: np.ndarray | None = None, rel_eps: float = 1e-3
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 17's diagonal ``G_kk = y_k / y_des_k`` of one sample, and which entries are meaningful.

    Returns ``(g, usable)``, both shape (dim,). ``g_k`` is NaN where ``|y_des_k|`` is ~0 (the
    ratio is undefined). ``usable_k`` is False there and, when ``y_ref`` is given, also where
    ``|y_ref_k| <= rel_eps * max(1, max |y_ref|)``: as the learning converges ``y_k -> y_ref_k
    ~ 0`` while ``y_des_k`` stays finite, so ``G_kk -> 0`` whatever the robot does (for the
    pointing task's ``y_ref = 0`` it measures nothing about the modelling error).
    """
    y_des, y = np.asarray(y_des, float).ravel(), np.asarray(y, float).ravel()
    scale = max(1.0, float(np.max(np.abs(y_des))))
    defined = np.abs(y_des) > rel_eps * scale
    g = np.full(y_des.shape, np.nan)
    g[defined] = y[defined] / y_des[defined]
    usable = defined.copy()
    if y_ref is not None:
        y_ref = np.asarray(y_ref, float).ravel()
        usable &= np.abs(y_ref) > rel_eps * max(1.0, float(np.max(np.abs(y_ref))))
    return g, usable


# ---------------------------------------------------------------------------- eigenvalues
def iteration_eigenvalues(g: np.ndarray, gammas) -> np.ndarray:
    """Eigenvalues of ``I - gamma G`` for each gamma: shape (n_gamma, dim), complex.

    ``g`` is one (dim, dim) matrix (a diagonal one for Eq. 17).
    """
    gammas = _check_gammas(gammas)
    lam = _eigs(g)[0]
    return 1.0 - gammas[:, None] * lam[None, :]


def spectral_radius(g_matrices, gamma: float) -> float:
    """``rho = max_{j,k} |1 - gamma lambda_jk|`` over one G or a stack of per-sample G's."""
    gamma = float(_check_gammas(gamma)[0])
    return float(np.max(np.abs(1.0 - gamma * _eigs(g_matrices))))


def stable_gamma_bound(g_matrices) -> float:
    """Largest ``gamma`` with ``rho(gamma') < 1`` for all ``0 < gamma' < gamma``.

    ``min 2 Re(lambda) / |lambda|^2`` over every eigenvalue of every G; ``0.0`` when an
    eigenvalue has ``Re(lambda) <= 0`` (no positive gain contracts that mode).
    """
    lam = _eigs(g_matrices).ravel()
    if np.any(lam.real <= 0):
        return 0.0
    return float(np.min(2.0 * lam.real / np.abs(lam) ** 2))


def fastest_gamma(g_matrices, tol: float = 1e-10) -> tuple[float, float]:
    """The gain minimising the spectral radius, and that radius: ``(gamma*, rho(gamma*))``.

    ``rho(gamma)`` is a maximum of convex functions ``|1 - gamma lambda|``, hence convex: a
    golden-section search on ``(0, stable bound]`` finds its minimum. For real eigenvalues
    ``0 < l_min <= l_max`` the answer is ``2 / (l_min + l_max)`` with ``rho = (l_max - l_min) /
    (l_max + l_min)``. Returns ``(nan, nan)`` when no positive gain is stable.
    """
    lam = _eigs(g_matrices).ravel()
    hi = stable_gamma_bound(g_matrices)
    if hi <= 0:
        return math.nan, math.nan

    def rho(gamma: float) -> float:
        return float(np.max(np.abs(1.0 - gamma * lam)))

    a, b = 0.0, hi
    inv_phi = (math.sqrt(5) - 1) / 2
    c, d = b - inv_phi * (b - a), a + inv_phi * (b - a)
    while b - a > tol:
        if rho(c) <= rho(d):
            b, d = d, c
            c = b - inv_phi * (b - a)
        else:
            a, c = c, d
            d = a + inv_phi * (b - a)
    best = 0.5 * (a + b)
    return best, rho(best)


def oscillation_onset(g_matrices) -> float:
    """Smallest ``gamma`` at which some real eigenvalue of ``I - gamma G`` is negative.

    ``min 1 / lambda`` over the real positive eigenvalues ``lambda`` of the G's; ``0.0`` when an
    eigenvalue is complex (the error rotates from the start), ``inf`` when none is positive.
    """
    lam = _eigs(g_matrices).ravel()
    if np.any(np.abs(lam.imag) > 1e-9 * np.maximum(1.0, np.abs(lam))):
        return 0.0
    pos = lam.real[lam.real > 0]
    return float(1.0 / np.max(pos)) if pos.size else math.inf


# ---------------------------------------------------------------------------- measured sweeps
def trials_to_threshold(errors: Sequence[float], tol: float) -> int | None:
    """1-based index of the first trial whose error is below ``tol``; ``None`` if none is."""
    for i, value in enumerate(errors, start=1):
        if value < tol:
            return i
    return None


def threshold_interval(errors: Sequence[float], n: int) -> tuple[float, float] | None:
    """The thresholds ``tol`` for which trial ``n`` is the first below ``tol``: ``(lo, hi]``.

    ``lo = errors[n-1]`` (trial n must be below), ``hi = min(errors[:n-1])`` (no earlier trial
    is); ``None`` when the interval is empty or there are fewer than ``n`` trials.
    """
    if n < 1 or len(errors) < n:
        return None
    lo = float(errors[n - 1])
    hi = float(min(errors[: n - 1])) if n > 1 else math.inf
    return (lo, hi) if hi > lo else None


def contraction_rate(errors: Sequence[float], last: int = 4) -> float:
    """Measured asymptotic rate: geometric mean of ``e_{i+1} / e_i`` over the last ``last`` steps.

    NaN with fewer than two positive finite errors. For a linear recursion with spectral
    radius ``rho`` this tends to ``rho``.
    """
    e = np.asarray([v for v in errors if math.isfinite(v)], dtype=float)
    e = e[-(last + 1) :]
    if e.size < 2 or np.any(e <= 0):
        return math.nan
    return float(np.exp(np.mean(np.log(e[1:] / e[:-1]))))


def sign_changes(errors: np.ndarray, floor: float = 1e-12) -> bool:
    """True when some component of the signed error ``e`` (trials, ...) flips sign between trials.

    ``errors``: shape (n_trials, dim) or (n_trials, N, dim). Components smaller than ``floor``
    in either trial are ignored (numerical noise has a random sign). A flip is what an
    oscillating (negative-eigenvalue) mode does.
    """
    e = np.asarray(errors, dtype=float)
    e = e.reshape(len(e), -1)
    a, b = e[:-1], e[1:]
    big = (np.abs(a) > floor) & (np.abs(b) > floor)
    return bool(np.any((np.sign(a) != np.sign(b)) & big))


def measured_bound(gammas: Sequence[float], trials: Sequence[int | None]) -> tuple[float, float | None]:
    """Edge of the converging range of a sweep: ``(last converging gamma, next gamma or None)``.

    Starting from the fastest gamma, walks up the (sorted) grid while runs converge; returns the
    last converging grid point and the first non-converging one above it (``None`` when all
    larger gammas converged). The true edge lies between the two.
    """
    order = np.argsort(gammas)
    g = [float(gammas[k]) for k in order]
    t = [trials[k] for k in order]
    conv = [k for k, v in enumerate(t) if v is not None]
    if not conv:
        return math.nan, None
    start = min(conv, key=lambda k: (t[k], k))
    k = start
    while k + 1 < len(g) and t[k + 1] is not None:
        k += 1
    return g[k], (g[k + 1] if k + 1 < len(g) else None)


def fastest_measured(
    gammas: Sequence[float], trials: Sequence[int | None], final_errors: Sequence[float] | None = None
) -> tuple[float, list[float]]:
    """The measured fastest gain: ``(gamma, all gammas tied at the fewest trials)``.

    Ties are broken by the smaller final error when ``final_errors`` is given, else by the
    smaller gamma. ``(nan, [])`` when nothing converged.
    """
    conv = [k for k, v in enumerate(trials) if v is not None]
    if not conv:
        return math.nan, []
    fewest = min(trials[k] for k in conv)  # type: ignore[type-var]
    tied = [k for k in conv if trials[k] == fewest]
    if final_errors is not None:
        best = min(tied, key=lambda k: (final_errors[k], gammas[k]))
    else:
        best = min(tied, key=lambda k: gammas[k])
    return float(gammas[best]), sorted(float(gammas[k]) for k in tied)
