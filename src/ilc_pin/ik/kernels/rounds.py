"""Compiled (numba) steps of a batched SQP round (:mod:`ilc_pin.ik.batch`): the held-joint QP
blocks, the KKT acceptance test of a block's step, the next active-set guess, the convergence
test, and their fused forms ``round_blocks`` / ``accept_steps`` / ``advance`` / ``round_end``
(one call each per round). Each is the formula of the numpy code it replaced, stated in its
docstring and compared with numpy in ``tests/test_kernels.py``. Shapes: ``k`` samples, ``n``
joints, ``m`` task rows.
"""

from __future__ import annotations

import numpy as np

from .dispatch import kernel
from .linalg import convex_one, hessian_one, ls_stationarity_one

__all__ = [
    "accept_steps",
    "advance",
    "blocks_ok",
    "converged",
    "face_guesses",
    "held_blocks",
    "round_blocks",
    "round_end",
]


@kernel
def held_blocks(
    hess, grad, jac, r, theta, lower, upper, at_lower, at_upper, h_out, g_out, a_out, b_out, c_out
):
    """The QP blocks of ``blocks.BlockSteps.steps`` with the joints in ``at_lower`` / ``at_upper``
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


@kernel
def blocks_ok(hess, grad, jac, r, theta, x, y, at_lower, at_upper, lower, upper, trust, solved, push_tol):
    """``blocks.BlockSteps.ok``: (k,) mask of the steps ``x`` that solve their sample's boxed QP.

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


@kernel
def converged(theta, r, jac, y, x, rest, two_w, lower, upper, tol, step_tol, kkt_tol, res_out, grad_out):
    """The convergence test of a batched round (``batch.BatchSolver._chunk``), per sample:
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
            conv[s] = ls_stationarity_one(grad_out[s], jac[s], at_lo, at_hi, lam, a) <= kkt_tol
    return conv


@kernel
def face_guesses(hess, grad, jac, theta, x, y, at_lower, at_upper, lower, upper, trust, push_tol, rows):
    """The next active-set guess of the batched round (``batch.BatchSolver._chunk``) for the samples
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


@kernel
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


@kernel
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


@kernel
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


@kernel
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
        hessian_one(hess0, j6[s], y[s], q_map, strict_upper, hess[s], q, qj)
        keep[s] = convex_one(hess[s], jac[s], a, jtj)
    return conv, keep, hess, res, grad
