"""Compiled (numba) linear algebra shared by the IK's kernels: Lagrangian Hessians, convexity
on the null space of ``J``, least-squares multipliers and stationarity, small dense solves.

The kernels of :mod:`ilc_pin.ik` replace numpy glue that cost 2-5 us per operation whatever the
number of samples (docs/performance.md) by one loop over the samples, compiled by numba when a
trial is large enough to repay numba's start-up (:mod:`~ilc_pin.ik.kernels.dispatch`;
``cache=True``: the machine code is kept in ``__pycache__`` and reloaded by later processes).
The kernels the single-sample IK calls also have a numpy form, run until they are compiled.
Three modules, by what they serve: this one (used by all), :mod:`~ilc_pin.ik.kernels.rounds`
(the batched rounds of :mod:`~ilc_pin.ik.batch`) and :mod:`~ilc_pin.ik.kernels.predict` (the
warm-start predictors of :mod:`~ilc_pin.ik.batch` and :mod:`~ilc_pin.ik.path`). Each kernel's
formula is in its docstring and compared with numpy in ``tests/test_kernels.py``. The one-sample
forms (``cholesky``, ``hessian_one``, ...) take the caller's work arrays.

numba's on-disk cache is invalidated by a change of the cached function's own file only: after
editing this module, delete ``src/ilc_pin/ik/kernels/__pycache__`` so that the other two recompile
(an installed package is not affected; CI starts from a clean clone).

Shapes: ``k`` samples, ``n`` joints, ``m`` task rows.
"""

from __future__ import annotations

import numpy as np

from .dispatch import kernel

__all__ = [
    "convex_on_null_space",
    "lagrangian_hessians",
    "ls_multipliers",
    "ls_stationarity",
]


# ---------------------------------------------------------------------------- numpy forms
# The same formulas as the kernels below, vectorised over the samples: what runs before the
# kernels are compiled (:mod:`~ilc_pin.ik.kernels.dispatch`), for the single-sample IK.
def _np_lagrangian_hessians(hess0, j6, lam, q_map, strict_upper, out):
    q = (lam @ q_map).reshape(-1, 6, 6)
    m = j6.transpose(0, 2, 1) @ q @ j6
    upper = np.triu(m, 1)
    out[...] = hess0 + upper + upper.transpose(0, 2, 1)
    if not strict_upper:
        n = m.shape[1]
        out.reshape(len(m), -1)[:, :: n + 1] += m.reshape(len(m), -1)[:, :: n + 1]
    return out


def _cholesky_ok(a: np.ndarray, floor: float) -> np.ndarray | None:
    """The lower Cholesky factor of ``a``, or ``None`` when a pivot is not above ``floor``
    (LAPACK's test is ``> 0``; the floor is checked on the factor's diagonal)."""
    try:
        low = np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        return None
    d = np.diagonal(low)
    return low if np.all(d * d > floor) and np.all(np.isfinite(low)) else None


def _np_convex_on_null_space(hess, jac):
    jtj = jac.transpose(0, 2, 1) @ jac
    hmax = np.abs(hess).max(axis=(1, 2))
    jmax = np.diagonal(jtj, axis1=1, axis2=2).max(axis=1)
    rho = 1e3 * (1.0 + hmax) / np.maximum(jmax, 1e-12)
    a = hess + rho[:, None, None] * jtj
    return np.array([_cholesky_ok(a[s], 0.0) is not None for s in range(len(a))], dtype=bool)


def _np_multipliers(grad, jac, free):
    """``-(J_f J_f^T)^-1 J_f g`` of one sample, ``None`` when ``J_f J_f^T`` is singular."""
    jf = jac * free
    low = _cholesky_ok(jf @ jf.T, 1e-300)
    if low is None:
        return None
    z = np.linalg.solve(low, -(jf @ grad))
    return np.linalg.solve(low.T, z)


def _np_ls_multipliers(grad, jac):
    k, m, n = jac.shape
    lam, ok = np.zeros((k, m)), np.ones(k, dtype=bool)
    free = np.ones(n)
    for s in range(k):
        got = _np_multipliers(grad[s], jac[s], free)
        if got is None:
            ok[s] = False
        else:
            lam[s] = got
    return lam, ok


def _np_ls_stationarity(grad, jac, at_lower, at_upper):
    out = np.empty(len(grad))
    for s in range(len(grad)):
        lam = _np_multipliers(grad[s], jac[s], ~(at_lower[s] | at_upper[s]))
        if lam is None:
            out[s] = np.inf
            continue
        v = grad[s] + jac[s].T @ lam
        v = np.where(at_lower[s] & (v > 0.0), 0.0, v)
        v = np.where(at_upper[s] & (v < 0.0), 0.0, v)
        out[s] = np.abs(v).max(initial=0.0)
    return out


@kernel
def cholesky(a, size, floor):
    """The lower Cholesky factor ``L`` (``a = L L^T``) of ``a[:size, :size]``, in place in its
    lower triangle; ``False`` as soon as a pivot is not above ``floor``."""
    for j in range(size):
        d = a[j, j]
        for p in range(j):
            d -= a[j, p] * a[j, p]
        if not d > floor:
            return False
        d = np.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, size):
            v = a[i, j]
            for p in range(j):
                v -= a[i, p] * a[j, p]
            a[i, j] = v / d
    return True


@kernel
def hessian_one(hess0, j6, lam, q_map, strict_upper, out, q, qj):
    """:func:`lagrangian_hessians` of one sample: (n, n), (6, n), (m,), (m, 36), -, (n, n) out;
    work arrays ``q`` (36,), ``qj`` (6, n)."""
    n = j6.shape[1]
    m = lam.shape[0]
    for e in range(36):
        acc = 0.0
        for i in range(m):
            acc += lam[i] * q_map[i, e]
        q[e] = acc
    for a in range(6):  # Q J6
        for c in range(n):
            acc = 0.0
            for b in range(6):
                acc += q[6 * a + b] * j6[b, c]
            qj[a, c] = acc
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for a in range(6):
                acc += j6[a, i] * qj[a, j]
            if strict_upper and i == j:  # (M_upper + M_upper^T): 0 on the diagonal
                acc = 0.0
            out[i, j] = hess0[i, j] + acc
            if j != i:
                out[j, i] = hess0[j, i] + acc


@kernel(numpy=_np_lagrangian_hessians)
def lagrangian_hessians(hess0, j6, lam, q_map, strict_upper, out):
    """``out[s] = hess0 + sym(J6_s^T Q(lam_s) J6_s)``, the exact Hessian of the Lagrangian.

    ``Q(lam).flat = lam @ q_map`` (6x6); ``sym`` takes the upper triangle of ``M = J6^T Q J6``
    and mirrors it (diagonal included: the position tasks' ``_VectorKinematics.curvature``), or,
    with ``strict_upper``, its strict upper triangle plus the transpose (the pose task's).
    Shapes: (n, n), (k, 6, n), (k, m), (m, 36), -, (k, n, n) written.
    """
    q, qj = np.empty(36), np.empty((6, j6.shape[2]))
    for s in range(j6.shape[0]):
        hessian_one(hess0, j6[s], lam[s], q_map, strict_upper, out[s], q, qj)
    return out


@kernel
def convex_one(hess, jac, a, jtj):
    """:func:`convex_on_null_space` of one sample: (n, n), (m, n) -> bool; work arrays ``a``,
    ``jtj`` (n, n)."""
    n = hess.shape[0]
    m = jac.shape[0]
    hmax = 0.0
    for i in range(n):
        for j in range(n):
            v = abs(hess[i, j])
            if v > hmax:
                hmax = v
    jmax = 0.0
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for r in range(m):
                acc += jac[r, i] * jac[r, j]
            jtj[i, j] = acc
        if jtj[i, i] > jmax:
            jmax = jtj[i, i]
    rho = 1e3 * (1.0 + hmax) / max(jmax, 1e-12)
    for i in range(n):
        for j in range(n):
            a[i, j] = hess[i, j] + rho * jtj[i, j]
    return cholesky(a, n, 0.0)


@kernel(numpy=_np_convex_on_null_space)
def convex_on_null_space(hess, jac):
    """The convexity test of the SQP of ``k`` samples: ``hess + rho J^T J`` positive definite
    (Cholesky pivots > 0) with ``rho = 1e3 (1 + max|hess|) / max(max_j ||J e_j||^2, 1e-12)``,
    per sample (Finsler's lemma: then ``hess`` is convex on the null space of ``J``).
    (k, n, n), (k, m, n) -> (k,) bool."""
    n = hess.shape[1]
    ok = np.empty(hess.shape[0], dtype=np.bool_)
    a, jtj = np.empty((n, n)), np.empty((n, n))
    for s in range(hess.shape[0]):
        ok[s] = convex_one(hess[s], jac[s], a, jtj)
    return ok


@kernel
def ls_multipliers_one(grad, jac, at_lower, at_upper, lam, a):
    """``lam = -(J_f J_f^T)^-1 J_f g`` of one sample into ``lam`` (m,), ``J_f`` being ``J`` with
    the columns of the joints at a bound zeroed; ``False`` when ``J_f J_f^T`` is singular (a
    zero pivot of its Cholesky factorisation). Shapes (n,), (m, n), (n,), (n,); work array
    ``a`` (m, m)."""
    m, n = jac.shape
    for p in range(m):
        acc = 0.0
        for j in range(n):
            if not (at_lower[j] or at_upper[j]):
                acc += jac[p, j] * grad[j]
        lam[p] = -acc
        for q in range(m):
            acc = 0.0
            for j in range(n):
                if not (at_lower[j] or at_upper[j]):
                    acc += jac[p, j] * jac[q, j]
            a[p, q] = acc
    if not cholesky(a, m, 1e-300):  # of the symmetric positive semi-definite J_f J_f^T
        return False
    for i in range(m):  # L z = rhs
        v = lam[i]
        for p in range(i):
            v -= a[i, p] * lam[p]
        lam[i] = v / a[i, i]
    for i in range(m - 1, -1, -1):  # L^T lam = z
        v = lam[i]
        for p in range(i + 1, m):
            v -= a[p, i] * lam[p]
        lam[i] = v / a[i, i]
    return True


@kernel(numpy=_np_ls_multipliers)
def ls_multipliers(grad, jac):
    """The least-squares multipliers ``lam = -(J J^T)^-1 J g`` (``g + J^T lam`` orthogonal to
    the rows of ``J``) per sample: (k, n), (k, m, n) -> ``(lam (k, m), ok (k,))``, ``ok`` false
    (and ``lam`` 0) where ``J J^T`` is singular."""
    k, m, n = jac.shape
    lam = np.zeros((k, m))
    ok = np.ones(k, dtype=np.bool_)
    none = np.zeros(n, dtype=np.bool_)
    a = np.empty((m, m))
    for s in range(k):
        if not ls_multipliers_one(grad[s], jac[s], none, none, lam[s], a):
            ok[s] = False
            lam[s, :] = 0.0
    return lam, ok


@kernel
def ls_stationarity_one(grad, jac, at_lower, at_upper, lam, a):
    """:func:`ls_stationarity` of one sample: (n,), (m, n), (n,), (n,) -> float; work arrays
    ``lam`` (m,), ``a`` (m, m)."""
    m, n = jac.shape
    if not ls_multipliers_one(grad, jac, at_lower, at_upper, lam, a):
        return np.inf
    worst = 0.0
    for j in range(n):
        v = grad[j]
        for p in range(m):
            v += jac[p, j] * lam[p]
        if at_lower[j] and v > 0.0:
            v = 0.0
        if at_upper[j] and v < 0.0:
            v = 0.0
        if abs(v) > worst:
            worst = abs(v)
    return worst


@kernel(numpy=_np_ls_stationarity)
def ls_stationarity(grad, jac, at_lower, at_upper):
    """``max |P(g + J^T lam)|`` per sample, with the free joints' least-squares multipliers
    ``lam = -(J_f J_f^T)^-1 J_f g`` (``J_f``: ``J`` with the columns of the joints at a bound
    zeroed) and ``P`` the projection of ``solver.IKSolver._projected_max`` (at a lower bound only
    negative components count, at an upper one only positive ones): a first-order KKT
    certificate of ``min g s.t. r = 0, box`` at a point with ``r = 0`` that does not depend on
    the previous iterate's multipliers; ``inf`` where ``J_f J_f^T`` is singular.
    Shapes (k, n), (k, m, n), (k, n), (k, n) -> (k,)."""
    m = jac.shape[1]
    out = np.empty(grad.shape[0])
    lam, a = np.empty(m), np.empty((m, m))
    for s in range(grad.shape[0]):
        out[s] = ls_stationarity_one(grad[s], jac[s], at_lower[s], at_upper[s], lam, a)
    return out


@kernel
def solve_dense(a, b):
    """``a x = b`` by Gaussian elimination with partial pivoting (``a``, ``b`` overwritten);
    returns ``False`` when a pivot is zero or not finite (singular ``a``)."""
    n = a.shape[0]
    for col in range(n):
        piv = col
        big = abs(a[col, col])
        for i in range(col + 1, n):
            if abs(a[i, col]) > big:
                big = abs(a[i, col])
                piv = i
        if not big > 1e-300 or not np.isfinite(big):
            return False
        if piv != col:
            for j in range(n):
                a[col, j], a[piv, j] = a[piv, j], a[col, j]
            b[col], b[piv] = b[piv], b[col]
        for i in range(col + 1, n):
            f = a[i, col] / a[col, col]
            if f != 0.0:
                for j in range(col, n):
                    a[i, j] -= f * a[col, j]
                b[i] -= f * b[col]
    for i in range(n - 1, -1, -1):
        v = b[i]
        for j in range(i + 1, n):
            v -= a[i, j] * b[j]
        b[i] = v / a[i, i]
    return True
