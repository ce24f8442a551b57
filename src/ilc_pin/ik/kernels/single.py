"""One sample's forms of the kernels that :meth:`IKSolver.solve <ilc_pin.ik.IKSolver.solve>`
calls: the least-squares multipliers, the convexity test on ``null(J)``, the KKT certificate and
the Lagrangian Hessian.

Until the kernels are compiled (:mod:`.dispatch`), a solve runs their numpy forms
(:mod:`.linalg`), written for ``k`` samples. On one sample those cost more in numpy's call
overhead than in arithmetic (measured on the planar arm: ~60 % of a solve's time went to the
batch axis, the wrappers of :func:`numpy.linalg.cholesky` and :func:`numpy.linalg.solve` and
``triu``/``diagonal`` calls on 4x4 matrices). The forms here perform the same floating-point
operations on the same operands (the same BLAS and LAPACK routines: numpy's own gufuncs behind
``cholesky`` and ``solve``; selections instead of masked sums whose other terms are zeros), so their
results are those of the numpy forms bit for bit (``tests/test_kernels.py`` checks it), and
with them a solve's results. After :func:`~.dispatch.activate` a solve calls the compiled kernels,
as before (:func:`forms`).

A failed Cholesky factorisation comes back as NaNs with the floating-point "invalid" flag set:
callers run these forms under ``numpy.errstate(invalid="ignore")`` (one per solve, not one per
call as ``numpy.linalg`` does), and every factor is checked to be finite.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .dispatch import active
from .linalg import convex_on_null_space, ls_multipliers, ls_stationarity

try:  # the gufuncs behind numpy.linalg.cholesky and numpy.linalg.solve (numpy >= 1.24)
    from numpy.linalg._umath_linalg import cholesky_lo as _cholesky_lo
    from numpy.linalg._umath_linalg import solve1 as _solve1
except ImportError:  # pragma: no cover - a numpy without them: the public functions
    _cholesky_lo = _solve1 = None

_INF = float("inf")

__all__ = ["SampleForms", "cholesky_factor", "curvature", "forms", "hessian", "symmetric_selection"]


def cholesky_factor(a: np.ndarray) -> np.ndarray:
    """The lower Cholesky factor of ``a`` (n, n), all NaN where LAPACK's ``potrf`` fails (with
    the floating-point "invalid" flag raised: call it under ``numpy.errstate(invalid=...)``)."""
    if _cholesky_lo is None:  # pragma: no cover
        try:
            return np.linalg.cholesky(a)
        except np.linalg.LinAlgError:
            return np.full(a.shape, np.nan)
    return _cholesky_lo(a, signature="d->d")


def _cholesky(a: np.ndarray, floor: float) -> np.ndarray | None:
    """:func:`~.linalg._cholesky_ok`: the lower Cholesky factor of ``a``, or ``None`` when a
    pivot is not above ``floor`` or the factor is not finite.

    Only the diagonal is read: where LAPACK's ``potrf`` fails the factor is all NaN, and an
    entry of row ``i`` that is not finite makes pivot ``i`` NaN or ``-inf``, a failure; so the
    factor is finite exactly when its diagonal is."""
    low = cholesky_factor(a)
    for d in low.diagonal().tolist():
        if not (d * d > floor and d < _INF):  # NaN fails both
            return None
    return low


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``numpy.linalg.solve(a, b)`` for a nonsingular ``a`` and a vector ``b``."""
    if _solve1 is None:  # pragma: no cover
        return np.linalg.solve(a, b)
    return _solve1(a, b, signature="dd->d")


def _multipliers_free(grad: np.ndarray, jac: np.ndarray, jf: np.ndarray) -> np.ndarray | None:
    """``-(J_f J_f^T)^-1 J_f g`` with ``J_f = jf`` (:func:`~.linalg._np_multipliers`)."""
    low = _cholesky(jf.dot(jf.T), 1e-300)
    if low is None:
        return None
    return _solve(low.T, _solve(low, -jf.dot(grad)))


def multipliers(grad: np.ndarray, jac: np.ndarray) -> np.ndarray:
    """``ls_multipliers(grad[None], jac[None])[0][0]``: (n,), (m, n) -> (m,), zeros where
    ``J J^T`` is singular. (The numpy form's ``J * 1`` is ``J``: not formed.)"""
    lam = _multipliers_free(grad, jac, jac)
    return np.zeros(jac.shape[0]) if lam is None else lam


def convex(hess: np.ndarray, jac: np.ndarray) -> bool:
    """``convex_on_null_space(hess[None], jac[None])[0]``: ``hess + rho J^T J`` positive definite,
    ``rho = 1e3 (1 + max|hess|) / max(max_j ||J e_j||^2, 1e-12)``; (n, n), (m, n)."""
    jtj = jac.T.dot(jac)
    # max |hess| in Python (cheaper than numpy's reduction on n^2 entries; a NaN entry fails the
    # factorisation below either way)
    rho = 1e3 * (1.0 + max(map(abs, hess.ravel().tolist()))) / max(max(jtj.diagonal().tolist()), 1e-12)
    return _cholesky(hess + rho * jtj, 0.0) is not None


def stationarity(grad: np.ndarray, jac: np.ndarray, at_lower: np.ndarray, at_upper: np.ndarray) -> float:
    """``ls_stationarity(grad[None], jac[None], at_lower[None], at_upper[None])[0]``: ``max |P(g +
    J^T lam)|`` with the free joints' least-squares multipliers, ``inf`` where ``J_f J_f^T`` is
    singular; (n,), (m, n), (n,) bool, (n,) bool."""
    lam = _multipliers_free(grad, jac, jac * ~(at_lower | at_upper))
    if lam is None:
        return np.inf
    worst, lagr = 0.0, (grad + jac.T.dot(lam)).tolist()
    for v, low, up in zip(lagr, at_lower.tolist(), at_upper.tolist(), strict=True):
        if (low and v > 0.0) or (up and v < 0.0):
            continue  # a component pushing a joint out through its bound: 0
        v = abs(v)
        if v > worst or v != v:  # NaN propagates, as numpy's max does
            worst = v
    return worst


def symmetric_selection(n: int) -> np.ndarray:
    """``(n, n)`` flat indices of ``M`` (n, n) that mirror its upper triangle: ``M.take(s)[i, j] =
    M[min(i, j), max(i, j)]``."""
    i, j = np.indices((n, n))
    return np.minimum(i, j) * n + np.maximum(i, j)


def _product(j6: np.ndarray, lam: np.ndarray, q_map: np.ndarray) -> np.ndarray:
    """``M = J6^T Q(lam) J6`` (n, n), ``Q.flat = lam @ q_map`` (``ndarray.dot``: the BLAS calls of
    ``@`` on these shapes, with less overhead)."""
    return j6.T.dot(lam.dot(q_map).reshape(6, 6)).dot(j6)


def hessian(base, j6, lam, q_map, strict_upper: bool, select: np.ndarray) -> np.ndarray:
    """``base + curvature(j6, lam)`` of one sample, ``base`` (n, n) with no ``-0.0`` (the cost
    Hessian ``2 W + mu I``): the numpy form of ``lagrangian_hessians`` adds zeros to each
    selected entry of ``M``, which leaves ``base + M_sel`` bit for bit as it is."""
    out = base + j6.T.dot(lam.dot(q_map).reshape(6, 6)).dot(j6).take(select)  # base + M_sel
    if strict_upper:  # the strict upper triangle mirrored: the diagonal is base's
        out.reshape(-1)[:: len(out) + 1] = base.diagonal()
    return out


def curvature(j6, lam, q_map, strict_upper: bool, select: np.ndarray) -> np.ndarray:
    """``sum_i lam_i Hess(r_i)`` (n, n) of one sample, as the numpy form of
    ``lagrangian_hessians`` with a zero base computes it (``0 + M_sel``: the sign of a zero too)."""
    out = 0.0 + _product(j6, lam, q_map).take(select)
    if strict_upper:
        out.reshape(-1)[:: len(out) + 1] = 0.0
    return out


def _compiled_multipliers(grad, jac):
    return ls_multipliers(grad[None], jac[None])[0][0]


def _compiled_convex(hess, jac):
    return bool(convex_on_null_space(hess[None], jac[None])[0])


def _compiled_stationarity(grad, jac, at_lower, at_upper):
    return float(ls_stationarity(grad[None], jac[None], at_lower[None], at_upper[None])[0])


class SampleForms(NamedTuple):
    """The one-sample kernels of a solve (see the module docstring)."""

    multipliers: Callable  # (grad (n,), jac (m, n)) -> lam (m,)
    convex: Callable  # (hess (n, n), jac (m, n)) -> bool
    stationarity: Callable  # (grad, jac, at_lower, at_upper) -> float
    compiled: bool


_NUMPY = SampleForms(multipliers, convex, stationarity, False)
_COMPILED = SampleForms(_compiled_multipliers, _compiled_convex, _compiled_stationarity, True)


def forms() -> SampleForms:
    """The forms a solve runs now: the compiled kernels on one sample once they are active, else
    the numpy forms of this module."""
    return _COMPILED if active() else _NUMPY
