"""The ProxSuite QPs the IK reuses: one dense QP of a fixed shape (``init`` once, then
``update`` before every ``solve``: proxsuite 0.8 re-solved without ``update`` runs 10,000
iterations and leaves the box, see NOTES.md), and many small equality-constrained QPs stacked
block-diagonally into one sparse QP. This package's only ProxSuite import.
"""

from __future__ import annotations

import numpy as np
from proxsuite import proxqp

__all__ = ["ReusedQP", "SOLVED", "SparseBlocks", "dense_qp"]

SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED


def dense_qp(n: int, n_eq: int, box: bool, eps_abs: float, mu_eq: float | None = None, max_iter: int = 200):
    qp = proxqp.dense.QP(n, n_eq, 0, box)
    qp.settings.eps_abs = eps_abs
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = max_iter
    qp.settings.max_iter_in = 200
    qp.settings.verbose = False
    if mu_eq is not None:
        qp.settings.default_mu_eq = mu_eq
    return qp


class ReusedQP:
    """One ProxSuite dense QP of a fixed shape: ``init`` once, then ``update`` before each solve."""

    def __init__(self, qp: proxqp.dense.QP):
        self.qp = qp
        self.ready = False

    def solve(self, *args):
        qp = self.qp
        if self.ready:
            qp.update(*args)
        else:
            qp.init(*args, compute_preconditioner=False)
            self.ready = True
        qp.solve()
        return qp.results


class SparseBlocks:
    """``count`` independent equality-constrained QPs in one ProxSuite sparse QP::

        minimise  sum_i 1/2 x_i^T H_i x_i + g_i^T x_i   subject to  A_i x_i = b_i

    stacked block-diagonally (fixed sparsity pattern: ``init`` once, then ``update``), so that
    one call solves a whole batch of SQP steps.
    """

    def __init__(self, count: int, n: int, m: int, box: bool = False):
        import scipy.sparse  # here: 0.14 s to import, and only the batched IK needs it

        blocks = np.arange(count)
        self.shape = (count, n, m)
        self.box = box
        self.h_index = (
            np.tile(np.arange(n), count * n) + np.repeat(blocks * n, n * n),
            np.arange(0, count * n * n + 1, n),
        )
        self.a_index = (
            np.tile(np.arange(m), count * n) + np.repeat(blocks * m, n * m),
            np.arange(0, count * n * m + 1, m),
        )
        self.h = scipy.sparse.csc_matrix(
            (np.zeros(count * n * n), *self.h_index), shape=(count * n, count * n)
        )
        self.a = scipy.sparse.csc_matrix(
            (np.zeros(count * n * m), *self.a_index), shape=(count * m, count * n)
        )
        qp = proxqp.sparse.QP(count * n, count * m, count * n if box else 0)
        qp.settings.compute_preconditioner = False
        qp.settings.eps_abs = 1e-12
        qp.settings.eps_rel = 0.0
        qp.settings.default_mu_eq = 1e-9
        qp.settings.max_iter = 100 if box else 20
        self.c = scipy.sparse.identity(count * n, format="csc") if box else None
        qp.settings.verbose = False
        self.qp = qp
        self.ready = False
        self.solved = False  # ProxSuite's status of the last solve was PROXQPSOLVED
        # H and A are filled in place: their buffers are (transposed) views of the CSC data
        self._buffers = (
            self.h.data.reshape(count, n, n).transpose(0, 2, 1),
            np.empty((count, n)),
            self.a.data.reshape(count, n, m).transpose(0, 2, 1),
            np.empty((count, m)),
        )
        self._used = count
        self._box_buffers = (np.full((count, n), -1.0), np.full((count, n), 1.0)) if box else None

    def box_buffers(self, k: int):
        """``(lo, hi)`` arrays to fill in rows ``[:k]`` (the trivial rows keep ``[-1, 1]``)."""
        return self._box_buffers

    def buffers(self, k: int):
        """``(H, g, A, b)`` arrays to fill in rows ``[:k]``; rows ``[k:]`` are trivial blocks
        (``H = I``, the rest 0: solution 0)."""
        h, g, a, b = self._buffers
        if self._used > k:
            h[k:] = np.eye(h.shape[1])
            g[k:] = 0.0
            a[k:] = 0.0
            b[k:] = 0.0
        self._used = k
        return self._buffers

    def solve(self, hess, grad, jac, rhs, lo=None, hi=None):
        """Shapes (count, n, n), (count, n), (count, m, n), (count, m) -> ``x`` (count, n), ``y`` (count, m)
        (and ``z`` (count, n), the box multipliers, for a boxed QP: ``lo <= x <= hi``, (count, n)).

        ProxSuite's overall status is not used: the caller verifies every block's KKT conditions.
        """
        count, n, m = self.shape
        h, a = self.h, self.a  # column-major blocks, filled in place (same sparsity pattern)
        if hess is not self._buffers[0]:
            np.copyto(self._buffers[0], hess)
        if jac is not self._buffers[2]:
            np.copyto(self._buffers[2], jac)
        if self.box:
            args = (h, grad.reshape(-1), a, rhs.reshape(-1), self.c, lo.reshape(-1), hi.reshape(-1))
        else:
            args = (h, grad.reshape(-1), a, rhs.reshape(-1), None, None, None)
        if self.ready:
            self.qp.update(*args)
        else:
            self.qp.init(*args, compute_preconditioner=False)
            self.ready = True
        self.qp.solve()
        results = self.qp.results
        self.solved = results.info.status == SOLVED
        x, y = np.array(results.x).reshape(count, n), np.array(results.y).reshape(count, m)
        if self.box:
            return x, y, np.array(results.z).reshape(count, n)
        return x, y
