"""The IK of a trajectory warm-started sample to sample (a first trial): a predictor along the
path, then the batched rounds of :mod:`~ilc_pin.ik.batch`, with the results of sample-to-sample
solves."""

from __future__ import annotations

import numpy as np

from .kernels import ls_multipliers, path_step
from .results import CONVERGED, STATUS_CODES
from .step import PUSH_TOL, SNAP

__all__ = ["PATH_STRIDE", "PathSolver"]

PATH_STRIDE = 3  # the predictor takes an SQP step every this many samples, the rest in between
_CONVERGED = STATUS_CODES[CONVERGED]


class PathSolver:
    """:meth:`IKSolver.solve_path <ilc_pin.ik.IKSolver.solve_path>` for one solver, with its
    batch solver (whose rounds correct the predictions and keep the kinematics at the solutions
    for the next trial)."""

    def __init__(self, solver, batch):
        self.solver = solver
        self.batch = batch
        self._two_w = 2.0 * solver.weights

    def solve(self, y_des: np.ndarray, theta0: np.ndarray | None = None, progress=None):
        """Solve a trajectory ``y_des`` (N, size) warm-started sample to sample, from ``theta0``.

        Sample 0 is solved by ``IKSolver.solve`` from ``theta0``. Then a predictor pass runs
        along the path (:meth:`_predict`): for every third sample (:data:`PATH_STRIDE`, and the
        last) one SQP step from the previous prediction, which is the tangent continuation of
        the solution path; the samples in between start on the straight line between two
        predictions in joint space (inside the box, which is convex). The predictions are only
        warm starts: they are corrected for all samples at once by the batched rounds (measured
        on A: 21 predictor steps and 3 rounds instead of 60 and 3; 10-25 % faster on A and B).
        From the first sample that the rounds do not finish on, the samples are solved one by one
        from the previous solution (not from where the rounds left that sample), so the results
        are those of sample-to-sample solves (measured: the same to 1e-8 rad on the figure-eight,
        Panda, UR5 and TALOS arm paths, and on the printed Eq. 24 figure without limits, where
        the arm folds past its base; finishing the unfinished sample from where the rounds left
        it had put it on another branch at twice the cost, and four later samples too).
        """
        solver = self.solver
        y_des = np.asarray(y_des, dtype=float)
        count = len(y_des)
        first = solver.solve(y_des[0], theta0)
        if progress is not None:
            progress(1, count)
        n = solver.robot.nq
        out_theta, out_res = np.empty((count, n)), np.empty(count)
        out_iters, out_codes = np.empty(count, dtype=int), np.zeros(count, dtype=np.int8)
        out_theta[0], out_res[0], out_iters[0], out_codes[0] = (
            first.theta,
            first.residual,
            first.iterations,
            STATUS_CODES[first.status],
        )
        bad, sequential = 1, True
        if count > 1 and solver.kinematics.has_hessian and first.status == CONVERGED:
            sequential = False
            pred, mult, iters = self._predict(y_des, first.theta)
            rest = self.batch.rounds(y_des[1:], pred, iters, mult, progress, 1, finish=False)
            out_theta[1:], out_res[1:], out_iters[1:], out_codes[1:] = rest[:4]
            # after a sample the rounds did not finish, the warm starts of a sample-to-sample
            # pass differ from the predictions: from there on, the samples are solved one by one
            # from the previous solution (not from where the rounds left them: that can be
            # another branch of the solutions)
            open_ = np.flatnonzero(out_codes != _CONVERGED)
            bad = int(open_[0]) if open_.size else count
            reported = 1 + int(np.count_nonzero(rest[3] == _CONVERGED))
        for j in range(bad, count):
            res = solver.solve(y_des[j], out_theta[j - 1])
            out_theta[j], out_res[j], out_iters[j], out_codes[j] = (
                res.theta,
                res.residual,
                res.iterations,
                STATUS_CODES[res.status],
            )
            if progress is not None and sequential:
                progress(j + 1, count)
        if progress is not None and not sequential and reported < count:
            progress(count, count)
        if not sequential and rest[4] is not None:  # sample 0 and the ones solved one by one: no kinematics
            valid = np.zeros(count, dtype=bool)
            valid[1:bad] = rest[7][: bad - 1]
            pad = (np.zeros((1, *a.shape[1:])) for a in rest[4:7])
            value, jac, j6 = (np.concatenate([p, a]) for p, a in zip(pad, rest[4:7], strict=True))
            self.batch.last_kinematics = (out_theta.copy(), value, jac, j6, valid)
        return solver.batch_result(out_theta, out_res, out_iters, out_codes)

    def _predict(self, y_des: np.ndarray, theta: np.ndarray):
        """The predictions for samples ``1..N-1`` from sample 0's solution ``theta``:
        ``(theta (N-1, nq), multipliers (N-1, dim), iterations spent (N-1,))``. Each step is the
        SQP step's KKT system with the joints on a bound held, in compiled code
        (:func:`~ilc_pin.ik.kernels.path_step`; a warm start only: the rounds solve every
        sample's QPs with ProxSuite); when that cannot tell, the ProxSuite QPs of
        :meth:`SampleSteps.sqp <ilc_pin.ik.step.SampleSteps.sqp>`. No second-order corrections
        here (measured on A: the path 2.0 -> 3.4 ms, samples needing 5-6 iterations: steps from
        a prediction, not from a solution)."""
        solver = self.solver
        count = len(y_des)
        kin = solver.kinematics
        lower, upper = solver.robot.lower, solver.robot.upper
        r, jac, j6 = kin.residual(theta, kin.target(y_des[0]))
        grad = self._two_w * (theta - solver.theta_rest)
        lam = ls_multipliers(grad[None], jac[None])[0][0]  # 0 where J J^T is singular
        # the predictor runs on every PATH_STRIDE-th sample (and the last); the samples between
        # two predictions start from the straight line between them in joint space (inside the box)
        coarse = list(range(0, count, PATH_STRIDE))
        if coarse[-1] != count - 1:
            coarse.append(count - 1)
        n = solver.robot.nq
        pred = np.empty((count, n))
        mult = np.empty((count, len(r)))
        pred[0], mult[0] = theta, lam
        fixed = (solver.cost_hessian, kin.q_map, kin.strict_upper, self._two_w, solver.theta_rest)
        for j in coarse[1:]:
            r, jac, j6 = kin.residual(theta, kin.target(y_des[j]))
            out = np.empty(n + len(r))
            found, hess, grad = path_step(
                *fixed, j6, lam, jac, r, theta, lower, upper, solver.trust, SNAP, PUSH_TOL, out
            )
            if found:
                theta, lam = out[:n], out[n:]
            else:
                found, found_y, _ = solver.steps.sqp(hess, grad, jac, r, theta, solver.held(theta))
                if found is not None:
                    theta = np.minimum(np.maximum(theta + found, lower), upper)
                    lam = np.asarray(found_y, dtype=float)
            pred[j] = theta
            mult[j] = lam
        iters = np.zeros(count, dtype=int)
        iters[coarse] = 1
        # every sample between two predictions a < j < b at once: t = (j - a) / (b - a)
        is_coarse = np.zeros(count, dtype=bool)
        is_coarse[coarse] = True
        between = np.flatnonzero(~is_coarse)
        if between.size:
            nodes, at = np.asarray(coarse), np.searchsorted(coarse, between)
            before, after = nodes[at - 1], nodes[at]  # a, b
            t = ((between - before) / (after - before))[:, None]
            pred[between] = (1 - t) * pred[before] + t * pred[after]
            mult[between] = (1 - t) * mult[before] + t * mult[after]
        return pred[1:], mult[1:], iters[1:]
