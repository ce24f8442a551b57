"""Samples of a timed trial solved together, where solving them one by one inside their rate boxes
left some unreachable: the arm's redundancy used over a stretch of the trajectory, not sample by
sample (the greedy boxes of :mod:`~ilc_pin.ik.timed` cannot see a slow joint coming: the arm must
move its other joints ahead of time).

Over a window ``a .. b`` of samples (the others fixed), a sequential QP in the steps ``d_j``::

    minimise    sum_j  1/2 d_j^T (2 W + mu I) d_j + (2 W (theta_j - theta_rest))^T d_j       (Eq. 9)
    subject to  J_j d_j = -r_j                                          every sample of the window
                lower <= theta_j + d_j <= upper,  |d_j| <= Delta
                |v_j| <= v_max,  |a_j| <= a_max                         the differences of
                                                                        :mod:`ilc_pin.limits`

with the velocities and accelerations linear in the steps (those next to the window use the
fixed samples), on limits shrunk by a relative 1e-9. The result replaces the window only when it
reaches every sample of it (``||r_j|| <= tol``) and keeps every limit (checked on the whole
trajectory with the exact limits); otherwise the samples solved one by one stay. One ProxSuite
dense QP per iteration (a few hundred variables).
"""

from __future__ import annotations

import numpy as np

from ..limits import RateBoxes, rate_violations
from .qp import proxqp

__all__ = ["MAX_WIDTH", "PAD", "refine_window"]

PAD = 20
"""Samples before the first unreachable one (and after the last) that the window frees."""

MAX_WIDTH = 150
"""The widest window solved together [samples]: beyond it the QP's cost grows as its cube."""

_MAX_ITER = 30


def _rows(boxes: RateBoxes, a: int, b: int, theta: np.ndarray, joint: int):
    """The velocity and acceleration rows of one joint touching samples ``a .. b``:
    ``(coefficients (rows, b - a + 1), constant (rows,), limit (rows,))`` with the value
    ``coefficients @ theta[a:b+1, joint] + constant``."""
    n_total, width = len(theta), b - a + 1
    h, he = boxes.h, boxes.he

    def sample(j):  # theta_j as (coefficients, constant)
        coef = np.zeros(width)
        if a <= j <= b:
            coef[j - a] = 1.0
            return coef, 0.0
        return coef, float(theta[j, joint])

    def velocity(j):  # v_j, with v_0 = v_N = 0
        if j <= 0 or j >= n_total:
            return np.zeros(width), 0.0
        c1, k1 = sample(j)
        c0, k0 = sample(j - 1)
        return (c1 - c0) / h[j], (k1 - k0) / h[j]

    coefs, consts, limits = [], [], []
    vmax, amax = boxes.vmax[joint], boxes.amax[joint]
    if np.isfinite(vmax):
        for j in range(max(a, 1), min(b + 1, n_total - 1) + 1):
            c, k = velocity(j)
            coefs.append(c), consts.append(k), limits.append(vmax)
    if np.isfinite(amax):
        for j in range(max(a - 1, 0), min(b + 1, n_total - 1) + 1):
            c1, k1 = velocity(j + 1)
            c0, k0 = velocity(j)
            coefs.append((c1 - c0) / he[j]), consts.append((k1 - k0) / he[j]), limits.append(amax)
    if not coefs:
        return np.zeros((0, width)), np.zeros(0), np.zeros(0)
    return np.array(coefs), np.array(consts), np.array(limits)


def _rate_matrix(boxes: RateBoxes, a: int, b: int, theta: np.ndarray):
    """``C`` (rows, width * nq), ``offset`` (rows,), ``limit`` (rows,), the rows normalised by
    their limits: ``|C vec(theta[a:b+1]) + offset| <= 1`` (``vec`` sample-major)."""
    nq, width = theta.shape[1], b - a + 1
    blocks, offsets = [], []
    for k in range(nq):
        coef, const, limit = _rows(boxes, a, b, theta, k)
        full = np.zeros((len(coef), width * nq))
        full[:, k::nq] = coef / limit[:, None]
        blocks.append(full)
        offsets.append(const / limit)
    return np.vstack(blocks), np.concatenate(offsets)


def refine_window(
    solver, y_des: np.ndarray, theta: np.ndarray, boxes: RateBoxes, a: int, b: int
) -> np.ndarray | None:
    """The samples ``a .. b`` of ``theta`` (N, nq) solved together (see the module docstring):
    the new trajectory (a copy), or ``None`` when the window's SQP does not reach every sample of
    it inside every limit."""
    kin, task = solver.kinematics, solver.task
    nq, m = theta.shape[1], task.dim
    width = b - a + 1
    x = np.array(theta, dtype=float)
    targets = [kin.target(y) for y in y_des[a : b + 1]]
    lower = np.tile(solver.robot.lower, width)
    upper = np.tile(solver.robot.upper, width)
    rest = np.tile(solver.theta_rest, width)
    two_w = np.tile(2.0 * solver.weights, width)
    hess = np.diag(two_w + solver.damping)
    c_rows = _rate_matrix(boxes, a, b, x)[0].shape[0]
    qp = proxqp.dense.QP(width * nq, width * m, c_rows, True)
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = 1e-10, 0.0, False
    # ProxSuite's default infeasibility threshold (1e-4) called feasible windows infeasible at the
    # first step (measured: the Panda's 0.45 s circle); 1e-9 lets it converge
    qp.settings.eps_primal_inf = 1e-9
    ready = False
    for _ in range(_MAX_ITER):
        jac = np.zeros((width * m, width * nq))
        r = np.empty(width * m)
        for i, target in enumerate(targets):
            ri, ji, _ = kin.residual(x[a + i], target)
            r[i * m : (i + 1) * m], jac[i * m : (i + 1) * m, i * nq : (i + 1) * nq] = ri, ji
        flat = x[a : b + 1].ravel()
        grad = two_w * (flat - rest)
        lo = np.maximum(lower - flat, -solver.trust)
        hi = np.minimum(upper - flat, solver.trust)
        args = [hess, grad, jac, -r]
        if c_rows:
            c, offset = _rate_matrix(boxes, a, b, x)
            value = c @ flat + offset
            args += [c, -1.0 - value, 1.0 - value]
        else:
            args += [None, None, None]
        args += [np.minimum(lo, 0.0), np.maximum(hi, 0.0)]
        if ready:
            qp.update(*args)
        else:
            qp.init(*args)
            ready = True
        qp.solve()
        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        step = np.clip(qp.results.x, args[-2], args[-1])
        x[a : b + 1] = np.minimum(np.maximum(flat + step, lower), upper).reshape(width, nq)
        if float(np.abs(step).max()) <= solver.step_tol:
            break
    residuals = [np.linalg.norm(kin.residual(x[a + i], target)[0]) for i, target in enumerate(targets)]
    if max(residuals) > solver.tol or rate_violations(x, boxes.t, boxes.limits)[0]:
        return None
    return x
