"""Compiled (numba) loops of the batched SQP in :mod:`ilc_pin.ik`: arrays in, arrays out.

A round of :meth:`ilc_pin.ik.IKSolver.solve_batch` does a few dozen small array operations on
``k`` samples of ``nq <= ~10`` joints between its Pinocchio pass and its ProxSuite QP. In numpy
each costs 2-5 us whatever ``k``, so that glue cost as much as the QP itself (README,
Performance). Here each step of a round is one loop over the samples, compiled once by numba
(``cache=True``: the machine code is kept in ``__pycache__`` and reloaded by later processes).

Two kinds of kernel. The round's own (Lagrangian Hessians, convexity, held-joint blocks, KKT
checks, active-set guesses, least-squares multipliers, the convergence test, and their fused
forms ``round_blocks`` / ``accept_steps`` / ``advance`` / ``round_end``) are the formulas the
numpy code had, each stated in its docstring and compared with numpy in the tests. The
predictors (``face_step``, ``path_step``, ``predict_steps``) solve an SQP step's KKT system
directly to make warm starts; no step the solver returns comes from them: every returned step
is a ProxSuite QP's, verified by the KKT checks. Shapes: ``k`` samples, ``n`` joints, ``m``
task rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def _compiled(fn):
    """``numba.njit`` with the machine code cached on disk (next to this file, or in numba's
    user-wide cache when this folder is read-only); compiled in memory in every process when no
    cache location is writable."""
    try:
        return njit(cache=True)(fn)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return njit(fn)


__all__ = [
    "accept_steps",
    "advance",
    "blocks_ok",
    "converged",
    "convex_on_null_space",
    "face_guesses",
    "face_step",
    "held_blocks",
    "lagrangian_hessians",
    "ls_multipliers",
    "ls_stationarity",
    "path_step",
    "predict_steps",
    "round_blocks",
    "round_end",
]


@_compiled
def _cholesky(a, size, floor):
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


@_compiled
def _hessian_one(hess0, j6, lam, q_map, strict_upper, out, q, qj):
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


@_compiled
def lagrangian_hessians(hess0, j6, lam, q_map, strict_upper, out):
    """``out[s] = hess0 + sym(J6_s^T Q(lam_s) J6_s)``, the exact Hessian of the Lagrangian.

    ``Q(lam).flat = lam @ q_map`` (6x6); ``sym`` takes the upper triangle of ``M = J6^T Q J6``
    and mirrors it (diagonal included: the position tasks' ``_VectorKinematics.curvature``), or,
    with ``strict_upper``, its strict upper triangle plus the transpose (the pose task's).
    Shapes: (n, n), (k, 6, n), (k, m), (m, 36), -, (k, n, n) written.
    """
    q, qj = np.empty(36), np.empty((6, j6.shape[2]))
    for s in range(j6.shape[0]):
        _hessian_one(hess0, j6[s], lam[s], q_map, strict_upper, out[s], q, qj)
    return out


@_compiled
def _convex_one(hess, jac, a, jtj):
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
    return _cholesky(a, n, 0.0)


@_compiled
def convex_on_null_space(hess, jac):
    """``IKSolver._exact_is_convex`` of ``k`` samples: ``hess + rho J^T J`` positive definite
    (Cholesky pivots > 0) with ``rho = 1e3 (1 + max|hess|) / max(max_j ||J e_j||^2, 1e-12)``,
    per sample (Finsler's lemma: then ``hess`` is convex on the null space of ``J``).
    (k, n, n), (k, m, n) -> (k,) bool."""
    n = hess.shape[1]
    ok = np.empty(hess.shape[0], dtype=np.bool_)
    a, jtj = np.empty((n, n)), np.empty((n, n))
    for s in range(hess.shape[0]):
        ok[s] = _convex_one(hess[s], jac[s], a, jtj)
    return ok


@_compiled
def held_blocks(
    hess, grad, jac, r, theta, lower, upper, at_lower, at_upper, h_out, g_out, a_out, b_out, c_out
):
    """The QP blocks of ``IKSolver._block_steps`` with the joints in ``at_lower`` / ``at_upper``
    held on that bound: their step ``c = bound - theta`` moved to the right-hand side, their rows
    and columns of ``H`` replaced by the identity's, their columns of ``J`` zeroed::

        H_f = H (free, free), g_f = (g + H c)_free, A_f = J (:, free), b = -(r + J c)

    (no joint held: ``H, g, J, -r``). Writes rows ``[:k]`` of the outputs (``h_out`` may be a
    strided view of the CSC data); ``c_out`` (k, n) gets ``c`` (0 on the free joints)."""
    k, n = grad.shape
    m = r.shape[1]
    for s in range(k):
        for j in range(n):
            if at_lower[s, j]:
                c_out[s, j] = lower[j] - theta[s, j]
            elif at_upper[s, j]:
                c_out[s, j] = upper[j] - theta[s, j]
            else:
                c_out[s, j] = 0.0
        for i in range(n):
            fixed_i = at_lower[s, i] or at_upper[s, i]
            hc = 0.0
            for j in range(n):
                hc += hess[s, i, j] * c_out[s, j]
                fixed_j = at_lower[s, j] or at_upper[s, j]
                if fixed_i or fixed_j:
                    h_out[s, i, j] = 1.0 if (i == j) else 0.0
                else:
                    h_out[s, i, j] = hess[s, i, j]
            g_out[s, i] = 0.0 if fixed_i else grad[s, i] + hc
        for i in range(m):
            jc = 0.0
            for j in range(n):
                jc += jac[s, i, j] * c_out[s, j]
                a_out[s, i, j] = 0.0 if (at_lower[s, j] or at_upper[s, j]) else jac[s, i, j]
            b_out[s, i] = -(r[s, i] + jc)


@_compiled
def blocks_ok(hess, grad, jac, r, theta, x, y, at_lower, at_upper, lower, upper, trust, solved, push_tol):
    """``IKSolver._blocks_ok``: (k,) mask of the steps ``x`` that solve their sample's boxed QP.

    ``theta + x`` inside the joint box, ``|x| <= trust``, ``s = H x + g + J^T y`` pushing every
    held joint inwards (``s >= -push_tol`` at a lower bound, ``<= push_tol`` at an upper one);
    unless ``solved`` (ProxSuite's ``PROXQP_SOLVED`` bounds both by 1e-12), also
    ``|J x + r| <= 1e-9 max(1, max|r|)`` and ``|s| <= 1e-8 (1 + max|g|)`` on the free joints."""
    k, n = grad.shape
    m = r.shape[1]
    ok = np.ones(k, dtype=np.bool_)
    for s in range(k):
        good = True
        gmax = 0.0
        free_stat = 0.0
        for i in range(n):
            new = theta[s, i] + x[s, i]
            if new < lower[i] or new > upper[i] or abs(x[s, i]) > trust:
                good = False
                break
            st = grad[s, i]
            for j in range(n):
                st += hess[s, i, j] * x[s, j]
            for p in range(m):
                st += jac[s, p, i] * y[s, p]
            if at_lower[s, i]:
                if st < -push_tol:
                    good = False
                    break
            elif at_upper[s, i]:
                if st > push_tol:
                    good = False
                    break
            elif abs(st) > free_stat:
                free_stat = abs(st)
            if abs(grad[s, i]) > gmax:
                gmax = abs(grad[s, i])
        if good and not solved:
            rmax = 0.0
            lin = 0.0
            for p in range(m):
                v = r[s, p]
                if abs(v) > rmax:
                    rmax = abs(v)
                for j in range(n):
                    v += jac[s, p, j] * x[s, j]
                if abs(v) > lin:
                    lin = abs(v)
            good = lin <= 1e-9 * max(1.0, rmax) and free_stat <= 1e-8 * (1.0 + gmax)
        ok[s] = good
    return ok


@_compiled
def _ls_multipliers_one(grad, jac, at_lower, at_upper, lam, a):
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
    if not _cholesky(a, m, 1e-300):  # of the symmetric positive semi-definite J_f J_f^T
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


@_compiled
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
        if not _ls_multipliers_one(grad[s], jac[s], none, none, lam[s], a):
            ok[s] = False
            lam[s, :] = 0.0
    return lam, ok


@_compiled
def _ls_stationarity_one(grad, jac, at_lower, at_upper, lam, a):
    """:func:`ls_stationarity` of one sample: (n,), (m, n), (n,), (n,) -> float; work arrays
    ``lam`` (m,), ``a`` (m, m)."""
    m, n = jac.shape
    if not _ls_multipliers_one(grad, jac, at_lower, at_upper, lam, a):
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


@_compiled
def converged(theta, r, jac, y, x, rest, two_w, lower, upper, tol, step_tol, kkt_tol, res_out, grad_out):
    """The convergence test of a batched round (``IKSolver._rounds``), per sample:
    ``||r|| <= tol`` and either ``max|x| <= step_tol`` or the projected Lagrangian gradient
    ``P(g + J^T y)`` (``P``: at a lower bound only negative components count, at an upper one
    only positive ones) at most ``kkt_tol``, or else the same with the free joints'
    least-squares multipliers (:func:`ls_stationarity`). Writes ``||r||`` to ``res_out`` (k,) and
    the cost gradient ``2 W (theta - rest)`` to ``grad_out`` (k, n); returns (k,) bool."""
    k, n = theta.shape
    m = r.shape[1]
    conv = np.zeros(k, dtype=np.bool_)
    at_lo = np.empty(n, dtype=np.bool_)
    at_hi = np.empty(n, dtype=np.bool_)
    lam, a = np.empty(m), np.empty((m, m))
    for s in range(k):
        acc = 0.0
        for p in range(m):
            acc += r[s, p] * r[s, p]
        res = np.sqrt(acc)
        res_out[s] = res
        xmax = 0.0
        for j in range(n):
            grad_out[s, j] = two_w[j] * (theta[s, j] - rest[j])
            if abs(x[s, j]) > xmax:
                xmax = abs(x[s, j])
        if not res <= tol:
            continue
        if xmax <= step_tol:
            conv[s] = True
            continue
        worst = 0.0
        for j in range(n):
            at_lo[j] = theta[s, j] <= lower[j]
            at_hi[j] = theta[s, j] >= upper[j]
            v = grad_out[s, j]
            for p in range(m):
                v += jac[s, p, j] * y[s, p]
            if at_lo[j] and v > 0.0:
                v = 0.0
            if at_hi[j] and v < 0.0:
                v = 0.0
            if abs(v) > worst:
                worst = abs(v)
        if worst <= kkt_tol:
            conv[s] = True
        else:
            conv[s] = _ls_stationarity_one(grad_out[s], jac[s], at_lo, at_hi, lam, a) <= kkt_tol
    return conv


@_compiled
def ls_stationarity(grad, jac, at_lower, at_upper):
    """``max |P(g + J^T lam)|`` per sample, with the free joints' least-squares multipliers
    ``lam = -(J_f J_f^T)^-1 J_f g`` (``J_f``: ``J`` with the columns of the joints at a bound
    zeroed) and ``P`` the projection of ``IKSolver._projected_gradient`` (at a lower bound only
    negative components count, at an upper one only positive ones): a first-order KKT
    certificate of ``min g s.t. r = 0, box`` at a point with ``r = 0`` that does not depend on
    the previous iterate's multipliers; ``inf`` where ``J_f J_f^T`` is singular.
    Shapes (k, n), (k, m, n), (k, n), (k, n) -> (k,)."""
    m = jac.shape[1]
    out = np.empty(grad.shape[0])
    lam, a = np.empty(m), np.empty((m, m))
    for s in range(grad.shape[0]):
        out[s] = _ls_stationarity_one(grad[s], jac[s], at_lower[s], at_upper[s], lam, a)
    return out


@_compiled
def _solve_dense(a, b):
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


@_compiled
def _face_step(hess, grad, jac, r, theta, lower, upper, trust, snap, push_tol, step, mult, ws_b, ws_i, ws_f):
    """:func:`face_step` with the caller's work arrays: ``ws_b`` (2, n) bool, ``ws_i`` (n,)
    int, ``ws_f`` (n + (n + m)^2 + n + m,) float (see :func:`_workspace`)."""
    n = grad.shape[0]
    m = r.shape[0]
    at_lo, at_hi = ws_b[0], ws_b[1]  # work arrays: (2, n) bool, (n,) int, (n + (n+m)^2 + n+m,)
    free = ws_i
    c = ws_f[:n]
    full = n + m
    for j in range(n):
        at_lo[j] = theta[j] - lower[j] <= snap
        at_hi[j] = upper[j] - theta[j] <= snap
    for _ in range(3):
        f = 0
        for j in range(n):
            if at_lo[j]:
                c[j] = lower[j] - theta[j]
            elif at_hi[j]:
                c[j] = upper[j] - theta[j]
            else:
                c[j] = 0.0
                free[f] = j
                f += 1
        if f < m:
            return False
        size = f + m
        a = ws_f[n : n + size * size].reshape((size, size))
        b = ws_f[n + full * full : n + full * full + size]
        a[:, :] = 0.0
        for p in range(f):
            i = free[p]
            v = grad[i]
            for j in range(n):
                v += hess[i, j] * c[j]
            b[p] = -v
            for q in range(f):
                a[p, q] = hess[i, free[q]]
            for q in range(m):
                a[p, f + q] = jac[q, i]
                a[f + q, p] = jac[q, i]
        for q in range(m):
            v = r[q]
            for j in range(n):
                v += jac[q, j] * c[j]
            b[f + q] = -v
        if not _solve_dense(a, b):
            return False
        for j in range(n):
            step[j] = c[j]
        for p in range(f):
            step[free[p]] = b[p]
        for q in range(m):
            mult[q] = b[f + q]
        out = False
        for j in range(n):
            new = theta[j] + step[j]
            if new < lower[j]:
                at_lo[j] = True
                out = True
            elif new > upper[j]:
                at_hi[j] = True
                out = True
        if out:
            continue
        for j in range(n):
            if abs(step[j]) > trust:
                return False
        off = False
        for j in range(n):
            if at_lo[j] or at_hi[j]:
                v = grad[j]
                for i in range(n):
                    v += hess[j, i] * step[i]
                for q in range(m):
                    v += jac[q, j] * mult[q]
                if at_lo[j] and v < -push_tol:
                    at_lo[j] = False
                    off = True
                elif at_hi[j] and v > push_tol:
                    at_hi[j] = False
                    off = True
        if not off:
            return True
    return False


@_compiled
def _workspace(n, m):
    """The work arrays of :func:`_face_step` for ``n`` joints and ``m`` task rows."""
    full = n + m
    return np.empty((2, n), dtype=np.bool_), np.empty(n, dtype=np.int64), np.empty(n + full * full + full)


@_compiled
def face_step(hess, grad, jac, r, theta, lower, upper, trust, snap, push_tol, step, mult):
    """A predictor step of ``IKSolver.solve_path``: the SQP step with the joints on a bound held
    there, by the equality-constrained QP's KKT system on the free joints ``F``::

        [H_FF  J_F^T] [d_F]   [-(g + H c)_F]
        [J_F     0  ] [ y ] = [-(r + J c)  ],   d = c on the held joints (c = bound - theta),

    starting with the joints within ``snap`` of a bound held; a step that leaves the box holds
    the joints it pushed out too, and a held joint whose bound multiplier ``(H d + g + J^T y)_k``
    pulls it off its bound (beyond ``push_tol``) is released; at most three tries. Writes ``step``
    (n,) and ``mult`` (m,); returns ``True`` when the step is inside the joint and trust box with
    every held joint's multiplier pushing inwards, i.e. it solves the boxed QP, ``False`` when
    no try does (the caller then asks ProxSuite). Only a warm start for the batched corrector:
    every result of the solver is a ProxSuite QP step verified there."""
    ws_b, ws_i, ws_f = _workspace(grad.shape[0], r.shape[0])
    return _face_step(
        hess, grad, jac, r, theta, lower, upper, trust, snap, push_tol, step, mult, ws_b, ws_i, ws_f
    )


@_compiled
def face_guesses(hess, grad, jac, theta, x, y, at_lower, at_upper, lower, upper, trust, push_tol, rows):
    """The next active-set guess of the batched round (``IKSolver._rounds``) for the samples
    ``rows`` whose step was refused: the held joints, less those whose bound multiplier
    ``s = H x + g + J^T y`` pulls them off their bound (``s < -push_tol`` at a lower bound,
    ``s > push_tol`` at an upper one), plus the joints the step pushed out of the box.
    Returns ``(guess_lower, guess_upper, face)`` for those rows, ``face`` where that guess
    differs from the held set, the step is within the trust box, and at least ``m`` joints stay
    free (the face QP is then worth a try)."""
    k = rows.shape[0]
    n = grad.shape[1]
    m = jac.shape[1]
    g_lo = np.zeros((k, n), dtype=np.bool_)
    g_hi = np.zeros((k, n), dtype=np.bool_)
    face = np.zeros(k, dtype=np.bool_)
    for t in range(k):
        s = rows[t]
        changed = False
        within = True
        free = 0
        for i in range(n):
            new = theta[s, i] + x[s, i]
            below = new < lower[i]
            above = new > upper[i]
            st = grad[s, i]
            for j in range(n):
                st += hess[s, i, j] * x[s, j]
            for p in range(m):
                st += jac[s, p, i] * y[s, p]
            off_lo = at_lower[s, i] and st < -push_tol
            off_hi = at_upper[s, i] and st > push_tol
            g_lo[t, i] = (at_lower[s, i] and not off_lo) or below
            g_hi[t, i] = (at_upper[s, i] and not off_hi) or above
            if below or above or off_lo or off_hi:
                changed = True
            if abs(x[s, i]) > trust:
                within = False
            if not (g_lo[t, i] or g_hi[t, i]):
                free += 1
        face[t] = changed and within and free >= m
    return g_lo, g_hi, face


@_compiled
def _position_second_order(j6, d, m, out):
    """``out[i] = d^T Hess(p_i) d`` for the tool position ``p`` (rows ``i < m``), from the
    LOCAL_WORLD_ALIGNED Jacobian ``J6 = (v; omega)`` (6, n): ``d2p / dq_j dq_k = omega_a x v_b``
    with ``a = min(j, k)``, ``b = max(j, k)`` (joint ``a`` nearer the base)."""
    n = d.shape[0]
    for i in range(m):
        out[i] = 0.0
    for j in range(n):
        for k in range(n):
            a = min(j, k)
            b = max(j, k)
            w = d[j] * d[k]
            # (omega_a x v_b), rows 0..2 of J6 are v, 3..5 omega
            cx = j6[4, a] * j6[2, b] - j6[5, a] * j6[1, b]
            cy = j6[5, a] * j6[0, b] - j6[3, a] * j6[2, b]
            cz = j6[3, a] * j6[1, b] - j6[4, a] * j6[0, b]
            if m > 0:
                out[0] += w * cx
            if m > 1:
                out[1] += w * cy
            if m > 2:
                out[2] += w * cz


@_compiled
def _predict_step(
    hess,
    grad,
    jac,
    r,
    theta,
    j6,
    lower,
    upper,
    trust,
    snap,
    push_tol,
    corrections,
    step,
    mult,
    ws_b,
    ws_i,
    ws_f,
    ws,
):
    """One warm-start step: the SQP step of :func:`face_step` from ``theta`` (n,), then
    ``corrections`` second-order corrections for the position tasks (Nocedal and Wright 18.3):
    the same KKT system with the residual ``r + 1/2 d^T Hess(r) d`` predicted at the last step
    ``d`` (:func:`_position_second_order`; a correction that :func:`face_step` cannot decide,
    or that moves the step by more than half its size, is dropped and ends the corrections).
    Writes ``step`` (n,) and ``mult`` (m,); ``False`` when no step was found. Work arrays: those
    of :func:`_face_step` and ``ws`` (2 n + 2 m,) float."""
    n = grad.shape[0]
    m = r.shape[0]
    if not _face_step(
        hess, grad, jac, r, theta, lower, upper, trust, snap, push_tol, step, mult, ws_b, ws_i, ws_f
    ):
        return False
    rr, s2 = ws[:m], ws[m : 2 * m]
    trial_step, trial_mult = ws[2 * m : 2 * m + n], ws[2 * m + n : 2 * m + n + m]
    size = 0.0
    for j in range(n):
        size = max(size, abs(step[j]))
    for _ in range(corrections):
        _position_second_order(j6, step, m, s2)
        for i in range(m):
            rr[i] = r[i] + 0.5 * s2[i]
        if not _face_step(
            hess,
            grad,
            jac,
            rr,
            theta,
            lower,
            upper,
            trust,
            snap,
            push_tol,
            trial_step,
            trial_mult,
            ws_b,
            ws_i,
            ws_f,
        ):
            break
        change = 0.0
        for j in range(n):
            change = max(change, abs(trial_step[j] - step[j]))
        if change > 0.5 * size:  # not a correction of the step but another step: keep the last
            break
        step[:] = trial_step
        mult[:] = trial_mult
    return True


@_compiled
def predict_steps(
    hess, grad, jac, r, theta, j6, lower, upper, trust, snap, push_tol, corrections, use, pred, mult
):
    """Warm starts for a batch of SQP solves (``IKSolver.solve_batch``): :func:`_predict_step`
    from ``theta[s]`` for every sample with ``use[s]``. Writes ``pred = clip(theta + d)`` and the
    step's multipliers ``mult`` where a step was found (the other rows are left as they were)
    and returns that mask. Only warm starts: the batched ProxSuite rounds then solve every
    sample."""
    k, n = grad.shape
    m = r.shape[1]
    found = np.zeros(k, dtype=np.bool_)
    step = np.empty(n)
    y = np.empty(m)
    ws_b, ws_i, ws_f = _workspace(n, m)
    ws = np.empty(2 * n + 2 * m)
    for s in range(k):
        if not use[s]:
            continue
        if not _predict_step(
            hess[s],
            grad[s],
            jac[s],
            r[s],
            theta[s],
            j6[s],
            lower,
            upper,
            trust,
            snap,
            push_tol,
            corrections,
            step,
            y,
            ws_b,
            ws_i,
            ws_f,
            ws,
        ):
            continue
        for j in range(n):
            pred[s, j] = min(max(theta[s, j] + step[j], lower[j]), upper[j])
        for i in range(m):
            mult[s, i] = y[i]
        found[s] = True
    return found


# ---------------------------------------------------------------- a batched round, fused
@_compiled
def round_blocks(hess, grad, jac, r, theta, lower, upper, snap, h_out, g_out, a_out, b_out, c_out):
    """The first QP of a batched round: the joints within ``snap`` of a bound held there
    (masks returned as ``(at_lower, at_upper)``), blocks by :func:`held_blocks`."""
    k, n = theta.shape
    at_lower = np.empty((k, n), dtype=np.bool_)
    at_upper = np.empty((k, n), dtype=np.bool_)
    for s in range(k):
        for j in range(n):
            at_lower[s, j] = theta[s, j] <= lower[j] + snap
            at_upper[s, j] = theta[s, j] >= upper[j] - snap
    held_blocks(
        hess, grad, jac, r, theta, lower, upper, at_lower, at_upper, h_out, g_out, a_out, b_out, c_out
    )
    return at_lower, at_upper


@_compiled
def accept_steps(
    x_qp, c, hess, grad, jac, r, theta, y, at_lower, at_upper, lower, upper, trust, solved, push_tol
):
    """The steps of a round's QP (``x_qp``: ProxSuite's solution, rows ``[:k]``): ``c`` on the
    held joints, and which of them solve their sample's boxed QP (:func:`blocks_ok`).
    Returns ``(x, theta + x, ok)``."""
    k, n = theta.shape
    x = np.empty((k, n))
    for s in range(k):
        for j in range(n):
            x[s, j] = c[s, j] if (at_lower[s, j] or at_upper[s, j]) else x_qp[s, j]
    ok = blocks_ok(hess, grad, jac, r, theta, x, y, at_lower, at_upper, lower, upper, trust, solved, push_tol)
    return x, theta + x, ok


@_compiled
def advance(new, lower, upper, idx, theta, iters):
    """Accept a round's steps: ``th = clip(new)`` (k, n), written to ``theta[idx]``, and one
    more iteration in ``iters[idx]``; returns ``th``."""
    k, n = new.shape
    th = np.empty((k, n))
    for s in range(k):
        row = idx[s]
        for j in range(n):
            v = min(max(new[s, j], lower[j]), upper[j])
            th[s, j] = v
            theta[row, j] = v
        iters[row] += 1
    return th


@_compiled
def round_end(
    theta,
    r,
    jac,
    j6,
    y,
    x,
    rest,
    two_w,
    lower,
    upper,
    tol,
    step_tol,
    kkt_tol,
    switch,
    hess0,
    q_map,
    strict_upper,
):
    """After a round's kinematics: :func:`converged` per sample, and for the samples that stay
    open (not converged, ``||r|| <= switch``) the next round's Lagrangian Hessian
    (:func:`lagrangian_hessians` with the QP's multipliers ``y``), kept open only where it is
    convex on the null space of ``J`` (:func:`convex_on_null_space`; the others go to
    ``IKSolver.solve``). Returns ``(converged, keep, hess (k, n, n), ||r|| (k,), grad (k, n))``."""
    k, n = theta.shape
    res = np.empty(k)
    grad = np.empty((k, n))
    conv = converged(theta, r, jac, y, x, rest, two_w, lower, upper, tol, step_tol, kkt_tol, res, grad)
    keep = np.zeros(k, dtype=np.bool_)
    hess = np.empty((k, n, n))
    q, qj, a, jtj = np.empty(36), np.empty((6, n)), np.empty((n, n)), np.empty((n, n))
    for s in range(k):
        if conv[s] or not res[s] <= switch:
            continue
        _hessian_one(hess0, j6[s], y[s], q_map, strict_upper, hess[s], q, qj)
        keep[s] = _convex_one(hess[s], jac[s], a, jtj)
    return conv, keep, hess, res, grad


@_compiled
def path_step(
    hess0, q_map, strict_upper, two_w, rest, j6, lam, jac, r, theta, lower, upper, trust, snap, push_tol, out
):
    """One step of ``IKSolver.solve_path``'s predictor from ``theta`` (n,): the Lagrangian
    Hessian with the multipliers ``lam`` (:func:`lagrangian_hessians`), the cost gradient
    ``2 W (theta - rest)``, and :func:`face_step`. Returns ``(found, hess, grad)``; where
    found, ``out`` (n + m,) gets ``clip(theta + d)`` and the step's multipliers."""
    n = theta.shape[0]
    m = r.shape[0]
    hess = np.empty((n, n))
    _hessian_one(hess0, j6, lam, q_map, strict_upper, hess, np.empty(36), np.empty((6, n)))
    grad = np.empty(n)
    for j in range(n):
        grad[j] = two_w[j] * (theta[j] - rest[j])
    step = np.empty(n)
    mult = np.empty(m)
    if not face_step(hess, grad, jac, r, theta, lower, upper, trust, snap, push_tol, step, mult):
        return False, hess, grad
    for j in range(n):
        out[j] = min(max(theta[j] + step[j], lower[j]), upper[j])
    for i in range(m):
        out[n + i] = mult[i]
    return True, hess, grad
