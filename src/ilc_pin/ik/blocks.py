"""The SQP steps of many samples as one ProxSuite sparse QP (block-diagonal, one block per
sample), and the KKT test that accepts a block's step as its sample's boxed-QP solution."""

from __future__ import annotations

import numpy as np

from .kernels import blocks_ok, held_blocks
from .qp import SparseBlocks
from .step import PUSH_TOL, SampleSteps

__all__ = ["BlockSteps", "SNAP_QP"]

SNAP_QP = 1e-10  # a step of a boxed sparse QP this close to its box [rad] is put on it


class BlockSteps:
    """The block QPs of a batch for one robot and task: a pool of :class:`~ilc_pin.ik.qp.SparseBlocks`
    by (number of blocks, boxed), each built once and reused.

    Args:
        sample: the single-sample step QPs (their bounds, trust box and box computation).
        m: task rows.
    """

    def __init__(self, sample: SampleSteps, m: int):
        self.sample = sample
        self.lower, self.upper, self.trust = sample.lower, sample.upper, sample.trust
        self.n, self.m = len(sample.lower), m
        self._pool: dict[tuple[int, bool], SparseBlocks] = {}  # by (blocks (powers of two), boxed)

    def qp(self, k: int, box: bool = False) -> SparseBlocks:
        """The sparse block QP for ``k`` samples (a power-of-two number of blocks, the rest trivial)."""
        size = 4
        while size < k:
            size *= 2
        blocks = self._pool.get((size, box))
        if blocks is None:
            blocks = self._pool[(size, box)] = SparseBlocks(size, self.n, self.m, box)
        return blocks

    def steps(self, hess, grad, jac, r, held, theta):
        """The SQP steps ``x`` (k, nq) and multipliers ``y`` (k, dim) of ``k`` samples from one
        ProxSuite sparse QP; ``held``: ``(at_lower, at_upper)`` (k, nq) masks of joints held on
        that bound (as in :meth:`~ilc_pin.ik.step.SampleSteps.face`; ``theta`` (k, nq) the
        iterates), or ``None``. The QP has a power-of-two number of blocks (the rest trivial): a
        handful of sizes are built."""
        k = len(grad)
        blocks = self.qp(k)
        h, g, a, b = blocks.buffers(k)
        if held is None:
            h[:k], g[:k], a[:k] = hess, grad, jac
            b[:k] = -r
            x, y = blocks.solve(h, g, a, b)
            return x[:k], y[:k], blocks.solved
        at_lower, at_upper = held
        c = np.empty_like(grad)
        held_blocks(hess, grad, jac, r, theta, self.lower, self.upper, at_lower, at_upper, h, g, a, b, c)
        x, y = blocks.solve(h, g, a, b)
        return np.where(at_lower | at_upper, c, x[:k]), y[:k], blocks.solved

    def boxed(self, hess, grad, jac, r, theta):
        """The boxed SQP QPs of :meth:`~ilc_pin.ik.step.SampleSteps.sqp` (joint bounds and trust
        box) of ``k`` samples as one ProxSuite sparse QP: ``(x (k, nq), y (k, dim), ok (k,))``,
        ``ok`` where the block's KKT conditions hold with the original ``H, g, J``: ``J x = -r``,
        ``lo <= x <= hi`` and ``s = H x + g + J^T y`` zero on the free joints, ``>= 0`` on those
        at their lower limit, ``<= 0`` at the upper one (the box multipliers), so that ``x`` is
        the boxed QP's minimiser (the QP is convex on the feasible set)."""
        k, n = grad.shape
        blocks = self.qp(k, box=True)
        lo, hi = self.sample.boxes(theta)
        h, g, a, b = blocks.buffers(k)
        h[:k], g[:k], a[:k] = hess, grad, jac
        b[:k] = -r
        blo, bhi = blocks.box_buffers(k)
        blo[:k], bhi[:k] = lo, hi
        x, y, _ = blocks.solve(h, g, a, b, blo, bhi)
        x, y = x[:k], y[:k]
        x = np.minimum(np.maximum(x, lo), hi)
        at_lo, at_hi = x - lo <= SNAP_QP, hi - x <= SNAP_QP
        x = np.where(at_lo, lo, np.where(at_hi, hi, x))
        stat = np.einsum("kij,kj->ki", hess, x) + grad + np.einsum("kij,ki->kj", jac, y)
        r_lin = np.einsum("kij,kj->ki", jac, x) + r
        scale = 1e-8 * (1.0 + np.abs(grad).max(axis=1))
        free = ~(at_lo | at_hi)
        ok = (
            (np.abs(r_lin).max(axis=1) <= 1e-9 * np.maximum(1.0, np.abs(r).max(axis=1)))
            & (np.where(free, np.abs(stat), 0.0).max(axis=1) <= scale)
            & ~((at_lo & (stat < -PUSH_TOL)) | (at_hi & (stat > PUSH_TOL))).any(axis=1)
            & np.isfinite(x).all(axis=1)
        )
        return x, y, ok

    def ok(self, hess, grad, jac, r, theta, x, y, held, solved=False) -> np.ndarray:
        """(k,) mask of the steps ``x`` (multipliers ``y``) from :meth:`steps` that solve
        their sample's boxed QP: ``J x = -r``, inside the joint and trust box, ``H x + g + J^T y``
        zero on the free joints and pushing every held joint inwards (the KKT conditions, with the
        original ``H, g, J``).

        ``solved``: ProxSuite reported ``PROXQP_SOLVED`` for the whole sparse QP. With
        ``eps_abs = 1e-12``, ``eps_rel = 0`` and no preconditioner that status means the unscaled
        residuals ``||A x - b||_inf`` and ``||H x + g + A^T y||_inf`` of the block-diagonal QP are
        <= 1e-12, i.e. in every block ``|J x + r| <= 1e-12`` and the free joints' ``|H x + g + J^T y|
        <= 1e-12`` (the held joints' rows of :meth:`steps` only move the terms of their
        fixed steps to the right-hand side), below the thresholds tested here (1e-9 and 1e-8
        relative): those two tests are then skipped, the box and the held joints' signs are not."""
        if held is None:
            held = (np.zeros(x.shape, dtype=bool),) * 2
        lower, upper = self.lower, self.upper
        return blocks_ok(
            hess, grad, jac, r, theta, x, y, *held, lower, upper, self.trust, bool(solved), PUSH_TOL
        )
