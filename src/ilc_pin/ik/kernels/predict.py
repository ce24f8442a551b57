"""Compiled (numba) warm-start predictors: an SQP step's KKT system solved directly, with the
joints on a bound held (``face_step``), second-order corrections for the position tasks
(``predict_steps``, :mod:`ilc_pin.ik.batch`) and the path predictor's step (``path_step``,
:mod:`ilc_pin.ik.path`). No step the solver returns comes from them: every returned step is a
ProxSuite QP's, verified by the KKT checks. Shapes: ``n`` joints, ``m`` task rows.
"""

from __future__ import annotations

import numpy as np

from .dispatch import kernel
from .linalg import hessian_one, solve_dense

__all__ = ["face_step", "path_step", "predict_steps"]


@kernel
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
        if not solve_dense(a, b):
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


@kernel
def _workspace(n, m):
    """The work arrays of :func:`_face_step` for ``n`` joints and ``m`` task rows."""
    full = n + m
    return np.empty((2, n), dtype=np.bool_), np.empty(n, dtype=np.int64), np.empty(n + full * full + full)


@kernel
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


@kernel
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


@kernel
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


@kernel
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


@kernel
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
    hessian_one(hess0, j6, lam, q_map, strict_upper, hess, np.empty(36), np.empty((6, n)))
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
