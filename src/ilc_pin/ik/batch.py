"""Batched SQP rounds: the IK of many independent samples at once (a trial warm-started from
the previous trial), with the results of one-by-one solves.

A round takes the SQP step of every open sample as one block-diagonal ProxSuite sparse QP
(:mod:`~ilc_pin.ik.blocks`; equality-constrained, with the joints on a bound held there) and
accepts a sample's step only when that block's KKT conditions hold (the step then solves the
sample's boxed QP); the samples whose active set changes are solved again with the next guess,
then in one boxed sparse QP, then alone (:class:`~ilc_pin.ik.step.SampleSteps`). The small
array work between Pinocchio and ProxSuite is compiled (:mod:`~ilc_pin.ik.kernels.rounds`).
Samples that need a least-squares phase the rounds cannot take, BFGS, or more than
:data:`BATCH_ROUNDS` rounds are finished by :meth:`IKSolver.solve <ilc_pin.ik.IKSolver.solve>`.
"""

from __future__ import annotations

import numpy as np

from .blocks import BlockSteps
from .kernels import (
    accept_steps,
    advance,
    convex_on_null_space,
    face_guesses,
    ls_multipliers,
    predict_steps,
    round_blocks,
    round_end,
)
from .results import CONVERGED, STATUS_CODES
from .step import LM_MIN, PUSH_TOL, SNAP

__all__ = ["BATCH_ROUNDS", "BatchSolver", "CHUNK"]

BATCH_ROUNDS = 8  # batched SQP rounds before the samples still open are finished one by one
CHUNK = 64  # samples per batched QP
_CONVERGED = STATUS_CODES[CONVERGED]


class BatchSolver:
    """The batched rounds of one :class:`~ilc_pin.ik.IKSolver` (its problem, tolerances and
    single-sample solve); :meth:`IKSolver.solve_batch <ilc_pin.ik.IKSolver.solve_batch>` calls
    :meth:`solve`, the path solver :meth:`rounds`.

    Keeps the kinematics at the last batch's solutions (vector tasks: ``(theta (N, nq), task value
    (N, dim), J (N, dim, nq), J6 (N, 6, nq), valid (N,))``): a batch started from those joints
    (the next ILC trial) skips its first Pinocchio pass.
    """

    def __init__(self, solver):
        self.solver = solver
        self.blocks = BlockSteps(solver.steps, solver.task.dim)
        self._two_w = 2.0 * solver.weights
        self._eye = np.eye(solver.robot.nq)
        self.last_kinematics: tuple | None = None

    def solve(self, y_des: np.ndarray, theta0: np.ndarray | None = None, progress=None):
        """:meth:`IKSolver.solve_batch <ilc_pin.ik.IKSolver.solve_batch>`: the samples ``y_des``
        (N, size) from ``theta0`` (N, nq) (default the rest posture). The rounds start from
        predictions (:meth:`_predict`: a first SQP step with second-order corrections) and, when
        ``theta0`` are the last batch's solutions, from that batch's kinematics at them."""
        solver = self.solver
        y_des = np.asarray(y_des, dtype=float)
        count = len(y_des)
        start = solver.theta_rest if theta0 is None else np.asarray(theta0, dtype=float)
        theta = solver.robot.clip(np.broadcast_to(start, (count, solver.robot.nq))).copy()
        known = self._cached_kinematics(theta, y_des)
        iters, mult, starts = np.zeros(count, dtype=int), None, theta.copy()
        if solver.kinematics.has_hessian and count > 1:
            theta, mult = self._predict(y_des, theta, iters, known)
            known = None
        out = self.rounds(y_des, theta, iters, mult, progress, 0, known, restart=starts)
        if out[4] is not None:  # a copy of the joints: the caller owns the returned array
            self.last_kinematics = (out[0].copy(), *out[4:])
        return solver.batch_result(*out[:4])

    def _predict(self, y_des, theta, iters, known):
        """Warm starts: from each start within ``sqp_switch`` of its target, the first SQP step
        (exact Lagrangian Hessian, convex on the null space of ``J``; the joints on a bound held)
        plus, for the position tasks, second-order corrections
        (:func:`~ilc_pin.ik.kernels.predict_steps`). Returns ``(theta, multipliers)``; counts one
        iteration in ``iters`` for every sample moved. Measured on A: trial 2 from a 0.2 m to a
        5e-3 m residual before its first ProxSuite round (a plain SQP step: 3.6e-2)."""
        solver = self.solver
        kin = solver.kinematics
        r, jac, j6 = kin.residuals(theta, kin.targets(y_des)) if known is None else known
        use = np.einsum("ij,ij->i", r, r) <= solver.sqp_switch**2
        grad = self._two_w * (theta - solver.theta_rest)
        lam, regular = ls_multipliers(grad, jac)
        hess = kin.curvature_many(j6, lam, solver.cost_hessian)
        use &= regular & convex_on_null_space(hess, jac)
        pred, mult = theta.copy(), lam
        lower, upper = solver.robot.lower, solver.robot.upper
        found = predict_steps(
            hess, grad, jac, r, theta, j6, lower, upper, solver.trust, SNAP, PUSH_TOL, kin.corrections,
            use, pred, mult,
        )  # fmt: skip
        iters[found] += 1
        return pred, mult

    def _cached_kinematics(self, theta: np.ndarray, y_des: np.ndarray):
        """``(r, J, J6)`` at ``theta`` (N, nq) for the targets ``y_des`` from the last batch's
        kinematics where its solutions are exactly these joints (Pinocchio for the other rows),
        or ``None``. Vector tasks only (``r = F_hat(theta) - y_des``)."""
        last, self.last_kinematics = self.last_kinematics, None  # used once: the batch overwrites its arrays
        kin = self.solver.kinematics
        if last is None or not kin.cacheable or last[0].shape != theta.shape:
            return None
        cached, value, jac, j6, valid = last
        match = valid & (cached == theta).all(axis=1)
        if not match.any():
            return None
        r = value - y_des
        if not match.all():
            miss = np.flatnonzero(~match)
            r[miss], jac[miss], j6[miss] = kin.residuals(theta[miss], y_des[miss])
        return r, jac, j6

    def rounds(self, y_des, theta, iters, mult, progress, done, known=None, finish=True, restart=None):
        """Batched SQP rounds from ``theta`` (N, nq) (modified in place).

        ``iters``: iterations already spent per sample; ``mult``: multiplier estimates (N, dim)
        or ``None`` (least-squares multipliers at the start); ``done``: samples already reported
        to ``progress`` (whose total is ``done + N``); ``known``: ``(r, J, J6)`` at ``theta``, or
        ``None`` (Pinocchio). The samples are taken in chunks of :data:`CHUNK`, so the cost grows
        linearly with N. Returns ``(theta, residual, iterations, status code)`` and, for vector
        tasks, the kinematics at the solutions ``(task value, J, J6, valid)`` (else ``None``s).
        The samples the rounds do not finish are solved by ``IKSolver.solve`` from ``restart[j]``
        (their own starts; default: where the rounds left them), or, with ``finish=False``, left
        with code 0 (``theta`` where the rounds stopped, residual NaN).
        """
        solver = self.solver
        count = len(y_des)
        total = done + count
        out = (np.empty_like(theta), np.empty(count), iters, np.zeros(count, dtype=np.int8))
        n, m = theta.shape[1], solver.task.dim
        if solver.kinematics.cacheable:
            out += (np.empty((count, m)), np.empty((count, m, n)), np.empty((count, 6, n)))
            out += (np.zeros(count, dtype=bool),)
        else:
            out += (None, None, None, None)
        if solver.kinematics.has_hessian and count > 1:
            for first in range(0, count, CHUNK):
                chunk = slice(first, min(first + CHUNK, count))
                done = self._chunk(
                    y_des[chunk],
                    theta[chunk],
                    iters[chunk],
                    None if mult is None else mult[chunk],
                    out,
                    first,
                    progress,
                    (done, total),
                    None if known is None else tuple(a[chunk] for a in known),
                )
        out_theta, out_res, _, out_codes = out[:4]
        if not finish:
            unfinished = out_codes == 0
            out_theta[unfinished], out_res[unfinished] = theta[unfinished], np.nan
            return out
        origin = theta if restart is None else restart
        for j in np.flatnonzero(out_codes == 0).tolist():
            res = solver.solve(y_des[j], origin[j])
            out_theta[j], out_res[j], out_codes[j] = res.theta, res.residual, STATUS_CODES[res.status]
            iters[j] += res.iterations
            done += 1
            if progress is not None:
                progress(done, total)
        return out

    def _chunk(self, y_des, theta, iters, mult, out, offset, progress, counts, known=None):
        """SQP rounds on one chunk; converged samples go to row ``offset + j`` of the arrays
        ``out = (theta, residual, iterations, status code)`` (code 1), the others are left with
        code 0 (with ``theta`` and ``iters`` where the batch stopped), and, for vector tasks, the
        kinematics at the converged solutions (``out[4:]``). ``known``: ``(r, J, J6)`` at
        ``theta`` or ``None``. Returns the number of samples reported to ``progress`` so far."""
        done, total = counts
        solver = self.solver
        kin = solver.kinematics
        lower, upper = solver.robot.lower, solver.robot.upper
        rest, two_w, hess0 = solver.theta_rest, self._two_w, solver.cost_hessian
        targets = kin.targets(y_des)
        r, jac, j6 = kin.residuals(theta, targets) if known is None else known
        res = np.sqrt(np.einsum("ij,ij->i", r, r))
        far = res > solver.sqp_switch
        if far.any():
            lost = self._ls_rounds(theta, iters, targets, r, jac, j6, res)
            idx = np.flatnonzero(~lost & (res <= solver.sqp_switch))  # the open samples: arrays below
            if idx.size == 0:
                return done
            if mult is not None:
                known = ~(res > solver.sqp_switch)[idx]  # multipliers are stale after least-squares steps
                mult = mult[idx] if known.all() else None
            th, r, jac, j6, targets = theta[idx], r[idx], jac[idx], j6[idx], _take(targets, idx)
        else:  # every sample starts in the SQP phase (th is never modified in place)
            idx, th = np.arange(len(theta)), theta.copy()
        grad = two_w * (th - rest)
        if mult is None:  # least-squares multipliers: grad + J^T lam = 0
            lam, regular = ls_multipliers(grad, jac)
            if not regular.all():
                return done  # a singular J in the chunk: its samples are finished one by one
        else:
            lam = mult
        hess = kin.curvature_many(j6, lam, hess0)
        keep = convex_on_null_space(hess, jac)
        tolerances = (solver.tol, solver.step_tol, solver.kkt_tol, solver.sqp_switch)
        for _ in range(BATCH_ROUNDS):
            if not keep.all():
                sel = np.flatnonzero(keep)
                idx, th, r, jac, j6, grad, hess = (a[sel] for a in (idx, th, r, jac, j6, grad, hess))
                targets = _take(targets, sel)
            if idx.size == 0:
                break
            # the QP with the joints on (within SNAP of) a bound held there, as one sparse QP
            k = len(idx)
            blocks = self.blocks.qp(k)
            h, g, a, b = blocks.buffers(k)
            c = np.empty_like(grad)
            at_lower, at_upper = round_blocks(hess, grad, jac, r, th, lower, upper, SNAP, h, g, a, b, c)
            x, y = blocks.solve(h, g, a, b)
            y = y[:k]
            x, new, ok = accept_steps(
                x, c, hess, grad, jac, r, th, y, at_lower, at_upper, lower, upper, solver.trust,
                blocks.solved, PUSH_TOL,
            )  # fmt: skip
            if not ok.all():  # the active set changes: retry those samples (rare after round 1)
                self._repair(hess, grad, jac, r, th, x, y, new, ok, at_lower, at_upper)
                if not ok.all():
                    keep_ok = np.flatnonzero(ok)
                    idx, th, new, x, y, jac, j6 = (a[ok] for a in (idx, th, new, x, y, jac, j6))
                    targets = _take(targets, keep_ok)
                    if idx.size == 0:
                        break
            th = advance(new, lower, upper, idx, theta, iters)
            r, jac, j6 = kin.residuals(th, targets)
            conv, keep, hess, res, grad = round_end(
                th, r, jac, j6, y, x, rest, two_w, lower, upper, *tolerances, hess0, kin.q_map,
                kin.strict_upper,
            )  # fmt: skip
            if conv.any():
                rows = idx[conv] + offset
                out[0][rows], out[1][rows], out[3][rows] = th[conv], res[conv], _CONVERGED
                if out[4] is not None:
                    out[4][rows], out[5][rows], out[6][rows] = r[conv] + targets[conv], jac[conv], j6[conv]
                    out[7][rows] = True
                done += len(rows)
                if progress is not None:
                    progress(done, total)
            if not keep.any():  # open: not converged, ||r|| <= sqp_switch, Hessian convex on null(J)
                break
        return done

    def _repair(self, hess, grad, jac, r, th, x, y, new, ok, at_lower, at_upper) -> None:
        """The samples of a round whose step was refused (``~ok``: their active set changes), in
        place in ``x``, ``y``, ``new``, ``ok``: the QP with the next active-set guess (the joints
        the step pushed out held too, the held joints whose bound multiplier pulls them off the
        bound released), as one sparse QP; then those still open in one boxed sparse QP; then
        each one's step alone (:meth:`SampleSteps.sqp <ilc_pin.ik.step.SampleSteps.sqp>`)."""
        solver = self.solver
        lower, upper = solver.robot.lower, solver.robot.upper
        bad = np.flatnonzero(~ok)
        *guess, face = face_guesses(
            hess, grad, jac, th, x, y, at_lower, at_upper, lower, upper, solver.trust, PUSH_TOL, bad
        )
        if face.any():
            bad, guess = bad[face], (guess[0][face], guess[1][face])
            hb, gb, jb, rb, tb = hess[bad], grad[bad], jac[bad], r[bad], th[bad]
            xb, yb, solved = self.blocks.steps(hb, gb, jb, rb, guess, tb)
            good = self.blocks.ok(hb, gb, jb, rb, tb, xb, yb, guess, solved)
            good_idx = bad[good]
            x[good_idx], y[good_idx], new[good_idx] = xb[good], yb[good], tb[good] + xb[good]
            ok[good_idx] = True
        if not ok.all():  # still open: those samples' boxed QPs, again as one
            bad = np.flatnonzero(~ok)
            xb, yb, good = self.blocks.boxed(hess[bad], grad[bad], jac[bad], r[bad], th[bad])
            good_idx = bad[good]
            x[good_idx], y[good_idx], new[good_idx] = xb[good], yb[good], th[good_idx] + xb[good]
            ok[good_idx] = True
        for j in np.flatnonzero(~ok):  # still open: that sample's step alone
            held_j = (at_lower[j], at_upper[j]) if at_lower[j].any() or at_upper[j].any() else None
            step, mult, _ = solver.steps.sqp(hess[j], grad[j], jac[j], r[j], th[j], held_j)
            if step is not None:
                x[j], y[j], new[j], ok[j] = step, mult, th[j] + step, True

    def _ls_rounds(self, theta, iters, targets, r, jac, j6, res):
        """A least-squares phase for the samples of a batch with ``||r|| > sqp_switch``:
        Levenberg-Marquardt (Gauss-Newton) steps ``(J^T J + lambda I) d = -J^T r`` as one sparse
        QP when they stay inside the box and the trust box (else that sample's boxed step of
        :meth:`SampleSteps.least_squares <ilc_pin.ik.step.SampleSteps.least_squares>`), accepted
        when the residual decreases; ``IKSolver.solve``'s own phase adds the Newton curvature
        where convex. Updates the arrays in place; returns the mask of samples left to
        ``IKSolver.solve`` (no decrease)."""
        solver = self.solver
        lost = np.zeros(len(theta), dtype=bool)
        lam = np.full(len(theta), 1e-4)
        lower, upper, n, m = solver.robot.lower, solver.robot.upper, solver.robot.nq, solver.task.dim
        for _ in range(BATCH_ROUNDS):
            far = np.flatnonzero(~lost & (res > solver.sqp_switch))
            if far.size == 0:
                break
            jf, rf = jac[far], r[far]
            hess = jf.transpose(0, 2, 1) @ jf + (lam[far] + solver.damping)[:, None, None] * self._eye
            grad = np.einsum("kij,ki->kj", jf, rf)
            no_task = np.zeros((far.size, m, n)), np.zeros((far.size, m))  # unconstrained blocks
            x, _, _ = self.blocks.steps(hess, grad, *no_task, None, None)
            new = theta[far] + x
            ok = (
                (
                    np.abs(np.einsum("kij,kj->ki", hess, x) + grad).max(axis=1)
                    <= 1e-8 * (1.0 + np.abs(grad).max(axis=1))
                )
                & (np.abs(x).max(axis=1) <= solver.trust)
                & (new >= lower).all(axis=1)
                & (new <= upper).all(axis=1)
            )
            for j in np.flatnonzero(~ok):  # the box matters: that sample's boxed step alone
                k = far[j]
                lo, hi = solver.steps.box(theta[k])
                d = solver.steps.least_squares(jac[k], r[k], lam[k], lo, hi)
                new[j] = np.minimum(np.maximum(theta[k] + d, lower), upper)
            r_new, jac_new, j6_new = solver.kinematics.residuals(new, _take(targets, far))
            res_new = np.sqrt(np.einsum("ij,ij->i", r_new, r_new))
            better = res_new < res[far]
            lost[far[~better]] = True
            far = far[better]
            theta[far], r[far], jac[far], j6[far], res[far] = (
                new[better],
                r_new[better],
                jac_new[better],
                j6_new[better],
                res_new[better],
            )
            iters[far] += 1
            lam[far] = np.maximum(lam[far] / 3.0, LM_MIN)
        return lost


def _take(items, index):
    """``items[index]`` for an array or a list."""
    return items[index] if isinstance(items, np.ndarray) else [items[k] for k in index]
