"""The paper's constrained inverse kinematics (Eqs. 8-13) as a sequence of ProxSuite QPs.

Problem, for one desired task sample ``y_des``::

    minimise    g(theta) = sum_i w_i (theta_i - theta_rest_i)^2              (Eq. 9)
    subject to  F_hat(theta) = y_des                                         (Eqs. 10-11)
                theta_min <= theta <= theta_max                              (Eqs. 12-13)

Method: a sequential quadratic programme (SQP). At the iterate ``theta`` with residual
``r = F_hat(theta) (-) y_des`` and Jacobian ``J = dr/dtheta`` one QP in the step ``d``::

    minimise    1/2 d^T (B + mu I) d + grad_g^T d
    subject to  J d = -r,   max(theta_min - theta, -Delta) <= d <= min(theta_max - theta, Delta)

where ``B`` is a Powell-damped BFGS estimate of the Hessian of the Lagrangian (initialised with
``2 W``), ``mu`` a small damping and ``Delta`` a trust box. When that QP is infeasible (the
linearised target cannot be met inside the bounds and the trust box) or the residual is still
large, a damped least-squares (Levenberg-Marquardt) step inside the same box is taken instead::

    minimise    1/2 d^T (J^T J + lambda I) d + (J^T r)^T d,  same box.

If the least-squares steps stall with a residual above tolerance, the target is unreachable under
the bounds and the solver returns the nearest feasible configuration in the least-squares sense
(status ``"unreachable"``). One ``proxqp.dense.QP`` per shape is built once and reused with
``update()`` before every ``solve()`` (see NOTES.md: proxsuite 0.8's re-solve-without-update bug).
The returned joints are always projected onto the bounds and verified.

This is the only module that imports ProxSuite.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from proxsuite import proxqp

from .robot import Robot
from .task import Task

__all__ = ["CONVERGED", "IKResult", "IKSolver", "ITERATION_CAP", "UNREACHABLE"]

CONVERGED = "converged"
UNREACHABLE = "unreachable"
ITERATION_CAP = "iteration_cap"
_BOUND = 1e9  # stands in for an infinite joint bound inside the QP box
_LM_MIN = 1e-6  # floor of the Levenberg-Marquardt damping: keeps the LS QP well conditioned
_LM_MAX = 1e8  # damping at which no least-squares step lowers the residual any more
_GRAD_TOL = 1e-11  # projected gradient of 1/2 ||r||^2 at which the residual is stationary


@dataclass(frozen=True)
class IKResult:
    """Outcome of one constrained IK solve.

    Attributes:
        theta: joint values, shape (nq,), always within the robot's bounds [rad or m].
        status: ``"converged"``, ``"unreachable"`` (nearest feasible pose returned) or
            ``"iteration_cap"``.
        residual: ``||F_hat(theta) (-) y_des||_2`` [task units].
        iterations: outer (SQP / least-squares) iterations.
        active: indices of joints at a bound (within ``active_tol``).
        objective: ``g(theta) = sum w (theta - theta_rest)^2`` [rad^2].
    """

    theta: np.ndarray
    status: str
    residual: float
    iterations: int
    active: tuple[int, ...]
    objective: float

    @property
    def converged(self) -> bool:
        return self.status == CONVERGED


class IKSolver:
    """Constrained IK for one robot and task; reuse one instance for many samples.

    Args:
        robot: the (nominal) model and its bounds.
        task: the task space whose residual is driven to zero.
        theta_rest: rest posture of Eq. 9, scalar or (nq,) [rad]; the paper uses 1e-3.
        weights: per-joint weights ``w_i >= 0`` of Eq. 9 (default all 1).
        tol: task residual tolerance (2-norm) for convergence [task units].
        step_tol: step size (inf-norm) below which the iteration has converged [rad].
        max_iter: cap on outer iterations.
        trust: half-width ``Delta`` of the trust box on each step [rad or m].
        damping: ``mu``, regularisation added to the QP Hessian.
        sqp_switch: the SQP (cost-minimising) step is tried once ``||r|| <= sqp_switch``;
            above it the least-squares step drives the residual down first.
        active_tol: distance to a bound under which a joint counts as active.
        restarts: retry from :attr:`restart_seeds` when a solve ends in a least-squares local
            minimum above ``tol``.
    """

    def __init__(
        self,
        robot: Robot,
        task: Task,
        *,
        theta_rest: float | np.ndarray = 1e-3,
        weights: np.ndarray | None = None,
        tol: float = 1e-10,
        step_tol: float = 1e-9,
        max_iter: int = 200,
        trust: float = 0.5,
        damping: float = 1e-9,
        sqp_switch: float = 0.1,
        active_tol: float = 1e-7,
        restarts: bool = True,
    ):
        n = robot.nq
        self.robot = robot
        self.task = task
        self.theta_rest = np.broadcast_to(np.asarray(theta_rest, float), (n,)).copy()
        self.weights = np.ones(n) if weights is None else np.asarray(weights, float).reshape(n)
        if np.any(self.weights < 0) or not np.all(np.isfinite(self.weights)):
            raise ValueError("IK weights must be finite and >= 0")
        self.tol = tol
        self.step_tol = step_tol
        self.max_iter = max_iter
        self.trust = trust
        self.damping = damping
        self.sqp_switch = sqp_switch
        self.active_tol = active_tol
        self.restarts = restarts
        self._lower = np.maximum(robot.lower, -_BOUND)
        self._upper = np.minimum(robot.upper, _BOUND)
        # the SQP step must meet the linearised task to 1e-12; the least-squares step only has to
        # lower the residual, and a tight tolerance on its ill-conditioned Hessian costs 1e5 inner
        # iterations (measured), so it gets a looser one
        self._qp_eq = self._make_qp(n, task.dim, 1e-12)
        self._qp_ls = self._make_qp(n, 0, 1e-9)
        self._eq_ready = False
        self._ls_ready = False
        self.qp_solves = 0

    @staticmethod
    def _make_qp(n: int, n_eq: int, eps_abs: float) -> proxqp.dense.QP:
        qp = proxqp.dense.QP(n, n_eq, 0, True)
        qp.settings.eps_abs = eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = 200
        qp.settings.max_iter_in = 200
        qp.settings.verbose = False
        return qp

    # ------------------------------------------------------------------ helpers
    def objective(self, theta: np.ndarray) -> float:
        """Eq. 9: ``sum w (theta - theta_rest)^2``."""
        d = np.asarray(theta) - self.theta_rest
        return float(np.dot(self.weights * d, d))

    def _box(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.maximum(self._lower - theta, -self.trust)
        hi = np.minimum(self._upper - theta, self.trust)
        return np.minimum(lo, 0.0), np.maximum(hi, 0.0)

    def _solve_eq(self, hess, grad, jac, r, lo, hi):
        qp = self._qp_eq
        args = (hess, grad, jac, -r, None, None, None, lo, hi)
        if self._eq_ready:
            qp.update(*args)
        else:
            qp.init(*args)
            self._eq_ready = True
        qp.solve()
        self.qp_solves += 1
        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None, None
        step = np.clip(qp.results.x, lo, hi)
        # the equality must really hold: a QP that "solved" an inconsistent system is rejected
        if np.linalg.norm(jac @ step + r) > 1e-6 * max(1.0, np.linalg.norm(r)):
            return None, None
        return step, np.array(qp.results.y)

    def _solve_ls(self, jac, r, lam, lo, hi):
        qp = self._qp_ls
        n = jac.shape[1]
        hess = jac.T @ jac + (lam + self.damping) * np.eye(n)
        args = (hess, jac.T @ r, None, None, None, None, None, lo, hi)
        if self._ls_ready:
            qp.update(*args)
        else:
            qp.init(*args)
            self._ls_ready = True
        qp.solve()
        self.qp_solves += 1
        return np.clip(qp.results.x, lo, hi)

    def _escape_saddle(self, theta: np.ndarray, res: float, y_des: np.ndarray) -> np.ndarray | None:
        """A configuration with a smaller residual along a negative-curvature direction.

        At a point where the least-squares steps stall, the Hessian of ``1/2 ||r||^2``,
        ``J^T J + sum_i r_i Hess(r_i)``, is formed by central differences of ``J^T r`` over the
        joints not at a bound. A negative eigenvalue means a saddle (first-order methods such as
        Gauss-Newton cannot leave it, e.g. the paper's Fig. 1 start); the solver then steps along
        that eigenvector. Returns ``None`` when no such direction lowers the residual: the point
        is a genuine least-squares minimum under the bounds.
        """
        robot, task = self.robot, self.task
        free = np.flatnonzero(
            (theta - robot.lower > self.active_tol) & (robot.upper - theta > self.active_tol)
        )
        if free.size == 0:
            return None
        h = 1e-5
        cols = []
        for k in free:
            e = np.zeros(robot.nq)
            e[k] = h
            rp, jp = task.residual(robot, theta + e, y_des)
            rm, jm = task.residual(robot, theta - e, y_des)
            cols.append(((jp.T @ rp - jm.T @ rm) / (2 * h))[free])
        hess = np.array(cols).T
        hess = 0.5 * (hess + hess.T)
        vals, vecs = np.linalg.eigh(hess)
        for value, sub in zip(vals, vecs.T, strict=True):
            if value >= -1e-9:
                break
            vec = np.zeros(robot.nq)
            vec[free] = sub
            for alpha in (1.0, 0.5, 0.25, 0.1, 0.03):
                for sign in (1.0, -1.0):
                    cand = robot.clip(theta + sign * alpha * self.trust * vec)
                    if np.linalg.norm(task.residual(robot, cand, y_des)[0]) < res * (1 - 1e-9):
                        return cand
        return None

    def _projected_gradient(self, theta: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """``grad`` with the components that push a joint out through its bound set to zero."""
        at_lower = theta - self.robot.lower <= self.active_tol
        at_upper = self.robot.upper - theta <= self.active_tol
        out = grad.copy()
        out[at_lower] = np.minimum(out[at_lower], 0.0)
        out[at_upper] = np.maximum(out[at_upper], 0.0)
        return out

    # ------------------------------------------------------------------ solve
    def solve(self, y_des: np.ndarray, theta0: np.ndarray | None = None) -> IKResult:
        """Solve the IK problem for one desired sample, warm-started from ``theta0``.

        ``theta0`` is projected onto the bounds first; default: the rest posture, projected.
        When the least-squares phase ends in a local minimum with a residual above ``tol`` (the
        target is out of reach, or merely out of reach *from this start*: the joint box makes
        the residual non-convex), the solve is restarted from each of :attr:`restart_seeds` and
        the best outcome is kept: a converged one if any, else the smallest residual.
        """
        start = self.theta_rest if theta0 is None else np.asarray(theta0, float)
        best = self._solve_from(y_des, start)
        if best.status != UNREACHABLE:
            return best
        iterations = best.iterations
        for seed in self.restart_seeds:
            if np.allclose(self.robot.clip(seed), best.theta, atol=1e-9):
                continue
            cand = self._solve_from(y_des, seed)
            iterations += cand.iterations
            if cand.status == CONVERGED or cand.residual < best.residual - 1e-12:
                best = cand
            if best.status == CONVERGED:
                break
        return replace(best, iterations=iterations)

    @property
    def restart_seeds(self) -> list[np.ndarray]:
        """Starts tried after a least-squares local minimum: the rest posture and the box centre
        (finite bounds only), both projected onto the bounds; empty when ``restarts=False``."""
        if not self.restarts:
            return []
        centre = np.where(
            np.isfinite(self.robot.lower) & np.isfinite(self.robot.upper),
            0.5 * (self.robot.lower + self.robot.upper),
            self.theta_rest,
        )
        return [self.robot.clip(self.theta_rest), self.robot.clip(centre)]

    def _solve_from(self, y_des: np.ndarray, theta0: np.ndarray) -> IKResult:
        robot, task = self.robot, self.task
        n = robot.nq
        theta = robot.clip(np.asarray(theta0, float))
        two_w = 2.0 * np.diag(self.weights)
        hess = two_w + 1e-6 * np.eye(n)
        lam = 1e-4
        r, jac = task.residual(robot, theta, y_des)
        res = float(np.linalg.norm(r))
        status = ITERATION_CAP
        it = 0
        for it in range(1, self.max_iter + 1):  # noqa: B007 - `it` is reported
            lo, hi = self._box(theta)
            step = None
            if res <= self.sqp_switch:
                grad = two_w @ (theta - self.theta_rest)
                step, mult = self._solve_eq(hess + self.damping * np.eye(n), grad, jac, r, lo, hi)
            if step is not None:
                new = robot.clip(theta + step)
                r_new, jac_new = task.residual(robot, new, y_des)
                res_new = float(np.linalg.norm(r_new))
                # Powell-damped BFGS update of the Lagrangian Hessian
                s = new - theta
                yv = two_w @ s + (jac_new - jac).T @ mult
                bs = hess @ s
                sbs = float(s @ bs)
                if sbs > 1e-300:
                    sy = float(s @ yv)
                    if sy < 0.2 * sbs:
                        phi = 0.8 * sbs / (sbs - sy)
                        yv = phi * yv + (1.0 - phi) * bs
                        sy = float(s @ yv)
                    if sy > 1e-300:
                        hess = hess - np.outer(bs, bs) / sbs + np.outer(yv, yv) / sy
                theta, r, jac, res = new, r_new, jac_new, res_new
                if res <= self.tol and float(np.max(np.abs(s))) <= self.step_tol:
                    status = CONVERGED
                    break
                continue
            # least-squares (Levenberg-Marquardt) step: reduce the residual inside the box
            d = self._solve_ls(jac, r, lam, lo, hi)
            new = robot.clip(theta + d)
            r_new, jac_new = task.residual(robot, new, y_des)
            res_new = float(np.linalg.norm(r_new))
            if res_new < res:
                theta, r, jac, res = new, r_new, jac_new, res_new
                lam = max(lam / 3.0, _LM_MIN)
            else:
                lam *= 8.0
            if res <= self.tol:
                continue
            grad = self._projected_gradient(theta, jac.T @ r)
            if float(np.max(np.abs(grad))) <= _GRAD_TOL or lam >= _LM_MAX:
                # first-order stationary for 1/2 ||r||^2 on the box: a minimum or a saddle?
                escaped = self._escape_saddle(theta, res, y_des)
                if escaped is None:
                    status = UNREACHABLE  # second-order stationary too: nearest feasible pose
                    break
                theta = escaped
                r, jac = task.residual(robot, theta, y_des)
                res = float(np.linalg.norm(r))
                lam = 1e-4
        theta = robot.clip(theta)
        if not robot.within_bounds(theta):  # pragma: no cover - clip guarantees it
            raise AssertionError("IK produced joints outside the bounds")
        r = task.residual(robot, theta, y_des)[0]
        res = float(np.linalg.norm(r))
        active = tuple(
            int(k)
            for k in np.flatnonzero(
                (theta - robot.lower <= self.active_tol) | (robot.upper - theta <= self.active_tol)
            )
        )
        return IKResult(theta, status, res, it, active, self.objective(theta))
