"""The paper's constrained inverse kinematics (Eqs. 8-13) as a sequence of ProxSuite QPs.

Problem, for one desired task sample ``y_des``::

    minimise    g(theta) = sum_i w_i (theta_i - theta_rest_i)^2              (Eq. 9)
    subject to  F_hat(theta) = y_des                                         (Eqs. 10-11)
                theta_min <= theta <= theta_max                              (Eqs. 12-13)

Method: a sequential quadratic programme (SQP). At the iterate ``theta`` with residual
``r = F_hat(theta) (-) y_des``, Jacobian ``J = dr/dtheta`` and multipliers ``lambda`` one QP in
the step ``d``::

    minimise    1/2 d^T (B + mu I) d + grad_g^T d
    subject to  J d = -r,   max(theta_min - theta, -Delta) <= d <= min(theta_max - theta, Delta)

where ``B`` is the Hessian of the Lagrangian ``g + lambda^T r``, ``mu`` a small damping and
``Delta`` a trust box. For the built-in tasks ``B`` is exact: ``2 W + sum_i lambda_i Hess(r_i)``
from the frame Jacobian (:mod:`~ilc_pin.ik.kinematics`; for the pose task exact at ``r = 0``),
so the SQP converges quadratically; for other :class:`~ilc_pin.task.Task` subclasses it is a
Powell-damped BFGS estimate initialised with ``2 W``. If the exact ``B`` is not convex on the
null space of ``J`` at an SQP iterate (or ProxSuite cannot solve the QP with it), that solve
continues with BFGS. The QP is solved in the cheapest form that is provably the same QP
(:mod:`~ilc_pin.ik.step`). When it is infeasible (the linearised target cannot be met inside the
bounds and the trust box) or the residual is still large, a damped least-squares step inside
the same box is taken instead::

    minimise    1/2 d^T (J^T J + C + lambda I) d + (J^T r)^T d,  same box,

with ``C = sum_i r_i Hess(r_i)`` (a damped Newton step on ``1/2 ||r||^2``) where that keeps the
QP convex and the task's curvature is exact at any residual (``xy``, ``position``), ``C = 0``
(Gauss-Newton) otherwise, and the joints that the gradient of ``1/2 ||r||^2`` pushes onto their
bound held there. A point where these steps stall is checked for a saddle of the residual
(negative curvature along the free joints, escaped along it: the paper's Fig. 1(b) start is
one), and :meth:`IKSolver.solve` retries from the rest posture and the box centre before it
reports a target as unreachable.

Convergence: ``||r|| <= tol`` and either a step below ``step_tol`` or a first-order KKT point
(the projected gradient of the Lagrangian below ``kkt_tol``, with the QP's multipliers or,
those being the previous iterate's, the free joints' least-squares multipliers). If the
least-squares steps stall with a residual above tolerance, the target is unreachable under the
bounds and the solver returns the nearest feasible configuration in the least-squares sense
(status ``"unreachable"``). The returned joints are always projected onto the bounds and
verified.

Many samples: :meth:`IKSolver.solve_batch` (:mod:`~ilc_pin.ik.batch`) and
:meth:`IKSolver.solve_path` (:mod:`~ilc_pin.ik.path`) run the same SQP for a whole trial; what
they cannot finish they hand back to :meth:`IKSolver.solve`, so their results are those of
one-by-one solves.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace

import numpy as np

from ..robot import Robot
from ..task import Task
from .kernels import activate
from .kernels.single import forms
from .kinematics import make_kinematics
from .results import CONVERGED, ITERATION_CAP, UNREACHABLE, IKBatch, IKResult, statuses
from .step import LM_MIN, SNAP, SampleSteps

__all__ = ["IKSolver", "warm_up"]


def _rounds(made: dict, kind: str):
    """A solver's batched rounds (``"batch"``: :class:`~ilc_pin.ik.batch.BatchSolver`) or trial-1
    path solver (``"path"``: :class:`~ilc_pin.ik.path.PathSolver`), made for ``made["owner"]``
    when first asked: a process that solves sample by sample (a small run) never imports them;
    the views of :meth:`IKSolver.within` share the owner's."""
    if kind not in made:
        if kind == "batch":
            from .batch import BatchSolver

            made[kind] = BatchSolver(made["owner"])
        else:
            from .path import PathSolver

            made[kind] = PathSolver(made["owner"], _rounds(made, "batch"))
    return made[kind]


_LM_MAX = 1e8  # damping at which no least-squares step lowers the residual any more
_GRAD_TOL = 1e-11  # projected gradient of 1/2 ||r||^2 at which the residual is stationary ...
_GRAD_TOL_REL = 1e-8  # ... or this times ||r||: the residual is then within ~1e-14 relative of
# its local minimum (sub-optimality ~ |g|^2 / (2 H ||r||)), and Levenberg-Marquardt's linear
# convergence at a large residual would spend ~100 more iterations on digits that do not exist


@dataclass(slots=True)
class _Point:
    """An iterate and its kinematics: ``r`` (m,), ``J`` (m, nq), ``J6`` (6, nq) or ``None``, ``||r||``;
    ``grad``, the cost gradient ``2 W (theta - theta_rest)`` (nq,), once asked for
    (:meth:`IKSolver._gradient`)."""

    theta: np.ndarray
    r: np.ndarray
    jac: np.ndarray
    j6: np.ndarray | None
    res: float
    grad: np.ndarray | None = None


class IKSolver:
    """Constrained IK for one robot and task; reuse one instance for many samples.

    Args:
        robot: the (nominal) model and its bounds.
        task: the task space whose residual is driven to zero.
        theta_rest: rest posture of Eq. 9, scalar or (nq,) [rad]; the paper uses 1e-3.
        weights: per-joint weights ``w_i >= 0`` of Eq. 9 (default all 1).
        tol: task residual tolerance (2-norm) for convergence [task units].
        step_tol: step size (inf-norm) below which the iteration has converged [rad].
        kkt_tol: projected gradient of the Lagrangian (inf-norm) below which the iteration
            has converged, with ``||r|| <= tol`` [rad].
        max_iter: cap on outer iterations.
        trust: half-width ``Delta`` of the trust box on each step [rad or m].
        damping: ``mu``, regularisation added to the QP Hessian.
        sqp_switch: the SQP (cost-minimising) step is tried once ``||r|| <= sqp_switch``;
            above it the least-squares step drives the residual down first. 0.3 (it was 0.1): a
            learning trial's corrections of ~0.2 m are then SQP steps in the trust box (measured
            on A: the same optima to 1e-10 rad; trial 2 takes 4 SQP rounds, no least-squares step).
        active_tol: distance to a bound under which a joint counts as active.
        restarts: retry from :attr:`restart_seeds` when a solve ends in a least-squares local
            minimum above ``tol``.

    Attributes derived from these (read them, do not set them): ``kinematics`` (the residual
    evaluator, :func:`~ilc_pin.ik.kinematics.make_kinematics`), ``cost_hessian`` (``2 W + mu I``),
    ``steps`` (the step QPs of one sample, :class:`~ilc_pin.ik.step.SampleSteps`).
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
        kkt_tol: float = 1e-9,
        max_iter: int = 200,
        trust: float = 0.5,
        damping: float = 1e-9,
        sqp_switch: float = 0.3,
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
        self.kkt_tol = kkt_tol
        self.max_iter = max_iter
        self.trust = trust
        self.damping = damping
        self.sqp_switch, self.active_tol = sqp_switch, active_tol
        self.restarts = restarts
        self.kinematics = make_kinematics(robot, task)
        self._two_w = 2.0 * self.weights
        self.cost_hessian = np.diag(self._two_w) + damping * np.eye(n)  # 2 W + mu I
        self.lower, self.upper = robot.lower, robot.upper  # the box of single solves (see within)
        self._bounds = (self.lower.tolist(), self.upper.tolist())  # the same box as lists
        self.steps = SampleSteps(robot.lower, robot.upper, trust, damping, task.dim)
        self._made = {"owner": self}  # the batched solvers, made when first asked (_rounds)

    # ------------------------------------------------------------------ public
    _batch = property(lambda self: _rounds(self._made, "batch"), doc="The batched rounds.")

    def for_robot(self, robot: Robot) -> IKSolver:
        """A solver with this one's task and settings on another model of the same joints (a
        calibrated one, say)."""
        return IKSolver(
            robot, self.task, theta_rest=self.theta_rest, weights=self.weights, tol=self.tol,
            step_tol=self.step_tol, kkt_tol=self.kkt_tol, max_iter=self.max_iter, trust=self.trust,
            damping=self.damping, sqp_switch=self.sqp_switch, active_tol=self.active_tol,
            restarts=self.restarts,
        )  # fmt: skip

    def within(self, lower: np.ndarray, upper: np.ndarray, rest: np.ndarray | None = None) -> IKSolver:
        """This solver with the box ``[lower, upper]`` (nq,) [rad or m] in place of the robot's
        bounds for :meth:`solve` (a box inside them: a timed trial's velocity and acceleration
        limits around the previous sample, :class:`~ilc_pin.limits.RateBoxes`), and with the rest
        posture ``rest`` (nq,) of Eq. 9 when given (the previous sample: the least joint motion).
        A light view: it shares the kinematics and the QP objects (not for use from two threads).
        """
        view = copy.copy(self)
        view.lower, view.upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        view._bounds = (view.lower.tolist(), view.upper.tolist())
        view.steps = self.steps.within(view.lower, view.upper)
        if rest is not None:
            view.theta_rest = np.asarray(rest, dtype=float)
        return view

    def _clip(self, q: np.ndarray) -> np.ndarray:
        """Projection of ``q`` onto the solver's box."""
        return np.minimum(np.maximum(q, self.lower), self.upper)

    def objective(self, theta: np.ndarray) -> float:
        """Eq. 9: ``sum w (theta - theta_rest)^2``."""
        d = np.asarray(theta) - self.theta_rest
        return float(np.dot(self.weights * d, d))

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
            if np.allclose(self._clip(seed), best.theta, atol=1e-9):
                continue
            cand = self._solve_from(y_des, seed)
            iterations += cand.iterations
            if cand.status == CONVERGED or cand.residual < best.residual - 1e-12:
                best = cand
            if best.status == CONVERGED:
                break
        return replace(best, iterations=iterations)

    def solve_batch(self, y_des: np.ndarray, theta0: np.ndarray | None = None, progress=None) -> IKBatch:
        """Solve independent samples ``y_des`` (N, size), each from its own start ``theta0[j]``
        ((N, nq), default the rest posture): the results of ``[solve(y, t) for ...]`` (to the
        solver's tolerances), computed in batched rounds (:class:`~ilc_pin.ik.batch.BatchSolver`)
        by the compiled kernels (compiled on the first call: :func:`~ilc_pin.ik.kernels.activate`).
        ``progress(done, N)`` is called as samples finish."""
        activate()
        return self._batch.solve(y_des, theta0, progress)

    def solve_path(self, y_des: np.ndarray, theta0: np.ndarray | None = None, progress=None) -> IKBatch:
        """Solve a trajectory ``y_des`` (N, size) warm-started sample to sample from ``theta0``:
        the results of sample-to-sample :meth:`solve` calls, computed by a predictor and batched
        rounds (:class:`~ilc_pin.ik.path.PathSolver`), compiled as :meth:`solve_batch`.
        ``progress(done, N)`` as samples finish."""
        activate()
        return _rounds(self._made, "path").solve(y_des, theta0, progress)

    @property
    def restart_seeds(self) -> list[np.ndarray]:
        """Starts tried after a least-squares local minimum: the rest posture and the box centre
        (finite bounds only), both projected onto the bounds; empty when ``restarts=False``."""
        if not self.restarts:
            return []
        lower, upper = self.lower, self.upper
        bounded = np.isfinite(lower) & np.isfinite(upper)
        centre = self.theta_rest.copy()
        centre[bounded] = 0.5 * (lower[bounded] + upper[bounded])  # -inf + inf is no centre
        return [self._clip(self.theta_rest), self._clip(centre)]

    # ------------------------------------------------------------------ helpers
    def held(self, theta: np.ndarray):
        """``(at_lower, at_upper)`` masks of the joints within ``SNAP`` of a bound, or ``None``."""
        lows, ups = self._bounds
        values = theta.tolist()
        at_lower = [t - lo <= SNAP for t, lo in zip(values, lows, strict=True)]
        at_upper = [up - t <= SNAP for t, up in zip(values, ups, strict=True)]
        if any(at_lower) or any(at_upper):
            return np.array(at_lower), np.array(at_upper)
        return None

    def _active(self, theta: np.ndarray):
        """``(at_lower, at_upper)`` masks of the joints within ``active_tol`` of a bound."""
        return theta - self.lower <= self.active_tol, self.upper - theta <= self.active_tol

    def _projected_max(self, theta: np.ndarray, grad: np.ndarray) -> float:
        """``max |P grad|``, ``P`` setting to zero the components that push a joint within
        ``active_tol`` of a bound out through it (a NaN component gives NaN)."""
        atol, worst = self.active_tol, 0.0
        lows, ups = self._bounds
        for t, g, lo, up in zip(theta.tolist(), grad.tolist(), lows, ups, strict=True):
            if t - lo <= atol and g > 0.0:
                g = 0.0
            if up - t <= atol and g < 0.0:
                g = 0.0
            g = abs(g)
            if g > worst or g != g:
                worst = g
        return worst

    def _point(self, theta: np.ndarray, target) -> _Point:
        r, jac, j6 = self.kinematics.residual(theta, target)
        return _Point(theta, r, jac, j6, math.sqrt(float(r.dot(r))))

    def _gradient(self, p: _Point) -> np.ndarray:
        """The cost gradient at ``p``, ``2 W (theta - theta_rest)`` (nq,), computed once."""
        if p.grad is None:
            p.grad = self._two_w * (p.theta - self.theta_rest)
        return p.grad

    def result(self, theta: np.ndarray, status: str, res: float, iterations: int) -> IKResult:
        """The :class:`IKResult` at ``theta`` (nq,), checked to lie within the bounds."""
        atol, active = self.active_tol, []
        lows, ups = self._bounds
        for k, (t, lo, up) in enumerate(zip(theta.tolist(), lows, ups, strict=True)):
            if not lo <= t <= up:  # pragma: no cover - every iterate is projected
                raise AssertionError("IK produced joints outside the bounds")
            if min(t - lo, up - t) <= atol:
                active.append(k)
        dev = theta - self.theta_rest
        return IKResult(theta, status, res, iterations, tuple(active), float(self.weights.dot(dev * dev)))

    def batch_result(self, theta, res, iterations, codes) -> IKBatch:
        """The :class:`IKBatch` of the rows of ``theta`` (N, nq) (``codes``: status codes of
        :mod:`~ilc_pin.ik.results`), checked to lie within the bounds."""
        lower, upper = self.robot.lower, self.robot.upper
        if not ((theta >= lower).all() and (theta <= upper).all()):  # pragma: no cover
            raise AssertionError("IK produced joints outside the bounds")  # every iterate is projected
        dev = theta - self.theta_rest
        return IKBatch(
            theta,
            statuses(codes),
            res,
            np.asarray(iterations, dtype=int),
            np.minimum(theta - lower, upper - theta) <= self.active_tol,
            (dev * dev) @ self.weights,
        )

    # ------------------------------------------------------------------ one sample
    def _solve_from(self, y_des: np.ndarray, theta0: np.ndarray) -> IKResult:
        """The SQP / least-squares iteration from ``theta0`` (no restarts), with the one-sample
        kernels of :func:`~ilc_pin.ik.kernels.single.forms` (a failed Cholesky factorisation of
        their numpy forms is NaNs: no warning)."""
        with np.errstate(invalid="ignore"):
            return self._iterate(y_des, theta0, forms())

    def _iterate(self, y_des: np.ndarray, theta0: np.ndarray, one) -> IKResult:
        kin = self.kinematics
        lower, upper, tol = self.lower, self.upper, self.tol
        target = kin.target(y_des)
        p = self._point(self._clip(np.asarray(theta0, float)), target)
        if p.res <= tol:  # the start may be a solution already: the second certificate of the loop
            at_lower, at_upper = self._active(p.theta)
            if one.stationarity(self._gradient(p), p.jac, at_lower, at_upper) <= self.kkt_tol:
                return self.result(p.theta, CONVERGED, p.res, 0)
        fixed = self.held(p.theta)
        exact = kin.has_hessian  # cleared when the exact Hessian is not convex on null(J)
        hess = self.cost_hessian.copy()  # BFGS estimate (custom tasks, or exact Hessian refused)
        mult, lam, status, it = None, 1e-4, ITERATION_CAP, 0
        for it in range(1, self.max_iter + 1):  # noqa: B007 - `it` is reported
            step = new = None
            if p.res <= self.sqp_switch:
                step, new_mult, boxed, hess, exact, new = self._sqp_step(p, mult, hess, exact, fixed, one)
            if step is not None:
                if new is None:  # else theta + step, strictly inside the bounds
                    new = np.minimum(np.maximum(p.theta + step, lower), upper)
                new = self._point(new, target)
                if not exact:
                    s = new.theta - p.theta
                    hess = _bfgs(hess, s, self._two_w * s + (new.jac - p.jac).T @ new_mult)
                p, previous, mult = new, p.theta, new_mult
                if boxed:
                    fixed = self.held(p.theta)
                if p.res <= tol and self._kkt_point(p, previous, mult, fixed, one):
                    status = CONVERGED
                    break
                continue
            mult = None
            p, lam, fixed, stationary = self._ls_iteration(p, lam, fixed, target, y_des)
            if stationary:
                status = UNREACHABLE  # second-order stationary too: nearest feasible pose
                break
        return self.result(p.theta, status, p.res, it)

    def _sqp_step(self, p: _Point, mult, hess, exact: bool, fixed, one):
        """The SQP step at ``p``: ``(step or None, multipliers, boxed, hess, exact, interior)``.
        With the exact Hessian (multipliers: the last QP's, else least squares) when it is convex
        on the null space of ``J`` and ProxSuite solves the QP with it; else with the BFGS
        estimate ``hess`` (and ``exact`` cleared for the rest of the solve). ``one``: the
        one-sample kernels; ``interior``: ``theta + step`` when strictly inside the bounds
        (:meth:`~ilc_pin.ik.step.SampleSteps.sqp_interior`)."""
        grad = self._gradient(p)
        if exact:
            if mult is None:  # least-squares multipliers: grad + J^T mult = 0 (0 if J J^T singular)
                mult = one.multipliers(grad, p.jac)
            hess = self.kinematics.hessian(self.cost_hessian, p.j6, mult)
            if not one.convex(hess, p.jac):
                exact = False  # from here on BFGS, which is convex by construction
                hess = self.cost_hessian.copy()
        step, new_mult, boxed, interior = self.steps.sqp_interior(hess, grad, p.jac, p.r, p.theta, fixed)
        if step is None and exact:  # ProxSuite could not solve it: retry with BFGS
            exact = False
            hess = self.cost_hessian.copy()
            step, new_mult, boxed, interior = self.steps.sqp_interior(hess, grad, p.jac, p.r, p.theta, fixed)
        return step, new_mult, boxed, hess, exact, interior

    def _kkt_point(self, p: _Point, previous: np.ndarray, mult: np.ndarray, fixed, one) -> bool:
        """Convergence at ``p`` (``||r|| <= tol`` known) after the step from ``previous``: a step
        below ``step_tol``, or the projected Lagrangian gradient below ``kkt_tol`` with the QP's
        multipliers, or (those being the previous iterate's) with least-squares ones."""
        # max |.| in Python: the step and the Lagrangian gradient are finite (as the iterates)
        if max(abs(a - b) for a, b in zip(p.theta.tolist(), previous.tolist(), strict=True)) <= self.step_tol:
            return True
        grad = self._gradient(p)
        lagr = grad + p.jac.T.dot(mult)
        worst = max(map(abs, lagr.tolist())) if fixed is None else self._projected_max(p.theta, lagr)
        if worst <= self.kkt_tol:
            return True
        if fixed is None:
            at_lower = at_upper = np.zeros(len(p.theta), dtype=bool)
        else:
            at_lower, at_upper = self._active(p.theta)
        return bool(one.stationarity(grad, p.jac, at_lower, at_upper) <= self.kkt_tol)

    def _ls_iteration(self, p: _Point, lam: float, fixed, target, y_des):
        """One least-squares (Levenberg-Marquardt) iteration that lowers the residual inside the
        box: ``(point, lam, fixed, stationary)``, ``stationary`` when ``p`` is a second-order
        stationary point of ``1/2 ||r||^2`` on the box (the nearest feasible pose)."""
        kin = self.kinematics
        # a joint on a bound that the residual's gradient pushes outwards stays on it: the
        # Gauss-Newton model, blind to the large-residual curvature, would otherwise keep
        # proposing to leave it, be refused, and inflate lambda (measured: ~65 iterations
        # per unreachable sample instead of ~15)
        atol, (lows, ups) = self.active_tol, self._bounds
        values, g_ls = p.theta.tolist(), p.jac.T.dot(p.r).tolist()
        hold_low = [t - lo <= atol and g > 0.0 for t, g, lo in zip(values, g_ls, lows, strict=True)]
        hold_up = [up - t <= atol and g < 0.0 for t, g, up in zip(values, g_ls, ups, strict=True)]
        if any(hold_low) or any(hold_up):
            if any(
                (a and t > lo) or (b and t < up)
                for t, lo, up, a, b in zip(values, lows, ups, hold_low, hold_up, strict=True)
            ):
                # put those joints on their bound exactly (a descent move of <= active_tol), so
                # that the step holds them fixed and the Newton model below stays convex
                moved = [
                    lo if a else (up if b else t)
                    for t, lo, up, a, b in zip(values, lows, ups, hold_low, hold_up, strict=True)
                ]
                new = self._point(np.array(moved), target)
                if new.res <= p.res:
                    p = new
            lo, hi = self.steps.box(p.theta)
            hi = np.where(hold_low, 0.0, hi)
            lo = np.where(hold_up, 0.0, lo)
        else:
            lo, hi = self.steps.box(p.theta)
        newton = kin.has_hessian and kin.curvature_exact
        d = self.steps.least_squares(p.jac, p.r, lam, lo, hi, kin.curvature(p.j6, p.r) if newton else None)
        new = self._point(self._clip(p.theta + d), target)
        if new.res < p.res:
            p, fixed, lam = new, self.held(new.theta), max(lam / 3.0, LM_MIN)
        else:
            lam *= 8.0
        if p.res <= self.tol:
            return p, lam, fixed, False
        worst = self._projected_max(p.theta, p.jac.T.dot(p.r))
        if worst <= max(_GRAD_TOL, _GRAD_TOL_REL * p.res) or lam >= _LM_MAX:
            # first-order stationary for 1/2 ||r||^2 on the box: a minimum or a saddle?
            escaped = self._escape_saddle(p.theta, p.res, y_des)
            if escaped is None:
                return p, lam, fixed, True
            p = self._point(escaped, target)
            return p, 1e-4, self.held(p.theta), False
        return p, lam, fixed, False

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
        free = np.flatnonzero((theta - self.lower > self.active_tol) & (self.upper - theta > self.active_tol))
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
                    cand = self._clip(theta + sign * alpha * self.trust * vec)
                    if np.linalg.norm(task.residual(robot, cand, y_des)[0]) < res * (1 - 1e-9):
                        return cand
        return None


def _bfgs(hess: np.ndarray, s: np.ndarray, yv: np.ndarray) -> np.ndarray:
    """Powell-damped BFGS update of the Lagrangian Hessian estimate with step ``s`` and
    gradient change ``yv``."""
    bs = hess @ s
    sbs = float(s @ bs)
    if sbs <= 1e-300:
        return hess
    sy = float(s @ yv)
    if sy < 0.2 * sbs:
        phi = 0.8 * sbs / (sbs - sy)
        yv = phi * yv + (1.0 - phi) * bs
        sy = float(s @ yv)
    if sy <= 1e-300:
        return hess
    return hess - np.outer(bs, bs) / sbs + np.outer(yv, yv) / sy


def warm_up() -> None:
    """Compile the solver's numba kernels (:mod:`ilc_pin.ik.kernels`), or load them from numba's
    cache: a short path, a batch and single solves on the bundled planar 4-link arm. The first
    call after installation compiles (about 10 s on a 2-core machine); later processes load the
    machine code in about half a second. Called by ``scripts/_env.sh`` after installing."""
    from ..bundled import bundled_urdf
    from ..robot import load_robot
    from ..task import PlanarTask
    from ..trajectory import figure_eight

    robot = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    solver = IKSolver(robot, PlanarTask())
    path = figure_eight(n_intervals=12)
    first = solver.solve_path(path)
    solver.solve_batch(path[::-1], first.theta)
    solver.solve(path[0] + 5.0)  # out of reach: the least-squares phase
