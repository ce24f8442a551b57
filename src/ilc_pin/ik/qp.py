"""The ProxSuite QPs the IK reuses: one dense QP of a fixed shape (``init`` once, then
``update`` before every ``solve``: proxsuite 0.8 re-solved without ``update`` runs 10,000
iterations and leaves the box, see NOTES.md), and many small equality-constrained QPs stacked
block-diagonally into one sparse QP. This package's only ProxSuite import (:data:`proxqp`).

Which ProxSuite: its portable build, not the AVX2 or AVX-512 one its package loads on a CPU that
has them. Measured (proxsuite 0.8, an AVX-512 CPU): the vectorised builds return results that
depend on where the QP's own buffers land in memory (of 300 random 6-variable box QPs, each solved
by fresh QP objects at other heap addresses, 217 differed with the AVX-512 build and 170 with the
AVX2 one, by up to 7e-10 at ``eps_abs = 1e-9``; with the portable build 0), and those addresses
differ from process to process with what the process allocated before. The IK passed that on: a
trial re-planned in another process moved a sample beyond the arm's reach (whose least-squares end
point is known only to the solver's stopping tolerances) by 3.9e-8 rad, and ``ilc-pin record``
refused the command it had written (10 of 20 fresh processes re-planned the issue's 150-pose
sweep differently; with the portable build none does). With it a plan is the same, bit for bit,
in every process that runs the same kernels (numpy or compiled, :mod:`~ilc_pin.ik.kernels.dispatch`:
they differ by about 3e-10 rad). Its cost: none measured for the 6- to 7-variable QPs of one
sample; the windowed QP of a timed trial (a few hundred variables) took 1.3-2.1 s against
0.9-1.5 s for the Panda's 0.45 s circle on this loaded 2-core machine. :data:`PORTABLE` tells
whether this process got it: it cannot when ``proxsuite`` was imported before ``ilc_pin.ik`` (a
second build cannot be loaded beside the first).
"""

from __future__ import annotations

import importlib
import sys
import types

import numpy as np

__all__ = ["PORTABLE", "ReusedQP", "SOLVED", "SparseBlocks", "dense_qp", "proxqp"]


def _portable_proxqp():
    """``(proxqp, portable)``: ProxSuite's ``proxqp`` from its portable build when ``proxsuite``
    is not imported yet (its package then asks ``proxsuite.instructionset`` for AVX-512 and AVX2,
    and is told neither), else from the build already loaded."""
    name = "proxsuite.instructionset"
    if "proxsuite" not in sys.modules:
        probe = types.ModuleType(name)
        probe.has_AVX512F = probe.has_AVX2 = lambda: False  # type: ignore[attr-defined]
        sys.modules[name] = probe
        try:
            importlib.import_module("proxsuite")
        finally:
            if sys.modules.get(name) is probe:
                del sys.modules[name]
    package = importlib.import_module("proxsuite")
    loaded = getattr(getattr(package, "_submodule", None), "__name__", "")
    return package.proxqp, loaded.rpartition(".")[2] == "proxsuite_pywrap"


proxqp, PORTABLE = _portable_proxqp()
"""ProxSuite's ``proxqp`` module, and whether it is the portable build (see the module docstring)."""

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
