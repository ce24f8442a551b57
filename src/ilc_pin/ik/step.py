"""The QPs of one SQP iteration of one sample, each a reused ProxSuite dense QP.

At the iterate ``theta`` with residual ``r``, Jacobian ``J``, Lagrangian Hessian ``H`` and cost
gradient ``g``, the SQP step ``d`` solves::

    minimise    1/2 d^T H d + g^T d
    subject to  J d = -r,   max(theta_min - theta, -Delta) <= d <= min(theta_max - theta, Delta)

in the cheapest form that is provably the same QP (:meth:`SampleSteps.sqp`): without the box
when its solution lies inside it; with the joints on a bound held there when the multipliers of
those bounds push inwards (:meth:`SampleSteps.face`: the KKT conditions of the boxed QP); else
with the full box. When that QP is infeasible, a damped least-squares (Levenberg-Marquardt or
damped Newton) step on ``1/2 ||r||^2`` in the same box (:meth:`SampleSteps.least_squares`).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from .kernels.single import cholesky_factor
from .qp import SOLVED, ReusedQP, dense_qp

__all__ = ["BOUND", "LM_MIN", "PUSH_TOL", "SNAP", "SampleSteps", "positive_definite"]

BOUND = 1e9  # stands in for an infinite joint bound inside the QP box [rad or m]
SNAP = 1e-9  # a joint this close to a bound [rad] is held on it by the first QP guess
PUSH_TOL = 1e-10  # a held joint's bound multiplier may point outwards by this much (round-off)
LM_MIN = 1e-6  # floor of the Levenberg-Marquardt damping: keeps the least-squares QP well conditioned


class SampleSteps:
    """The step QPs of one sample for a robot's bounds, shared by the single-sample solve and
    the batch and path solvers (which fall back on them sample by sample).

    Args:
        lower: lower joint bounds (nq,) [rad or m], ``-inf`` where unbounded.
        upper: upper joint bounds (nq,) [rad or m], ``+inf`` where unbounded.
        trust: half-width ``Delta`` of the trust box on each step [rad or m].
        damping: ``mu``, added to the least-squares Hessian's diagonal.
        m: task rows (equality constraints of the SQP step).
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, trust: float, damping: float, m: int):
        n = len(lower)
        self.lower, self.upper, self.trust, self.damping = lower, upper, trust, damping
        self._lower, self._upper = np.maximum(lower, -BOUND), np.minimum(upper, BOUND)
        self._bounds = (lower.tolist(), upper.tolist())  # the bounds as lists: per-joint tests
        # the SQP step must meet the linearised task to 1e-12; the least-squares step only has to
        # lower the residual, and a tight tolerance on its ill-conditioned Hessian costs 1e5 inner
        # iterations (measured), so it gets a looser one. The equality-only QPs are solved in one
        # ProxSuite iteration with a tiny equality proximal parameter; a QP that needs more is
        # left to the boxed one.
        self._boxed = ReusedQP(dense_qp(n, m, True, 1e-12))
        self._ls = ReusedQP(dense_qp(n, 0, True, 1e-9))
        self._free = ReusedQP(dense_qp(n, m, False, 1e-12, mu_eq=1e-9, max_iter=20))
        self._faces: dict[int, ReusedQP] = {}  # by the number of free joints
        self._face_index: dict[tuple, tuple] = {}  # free joints -> (their indices, flat (k, k) indices)
        self._eye = np.eye(n)

    def within(self, lower: np.ndarray, upper: np.ndarray) -> SampleSteps:
        """These steps with the bounds ``lower``, ``upper`` (nq,): a view sharing the QPs."""
        view = copy.copy(self)
        view.lower, view.upper = lower, upper
        view._lower, view._upper = np.maximum(lower, -BOUND), np.minimum(upper, BOUND)
        view._bounds = (lower.tolist(), upper.tolist())
        return view

    def box(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.maximum(self._lower - theta, -self.trust)
        hi = np.minimum(self._upper - theta, self.trust)
        return np.minimum(lo, 0.0), np.maximum(hi, 0.0)

    def boxes(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`box` of every row of ``theta`` (k, nq)."""
        lo = np.maximum(self._lower - theta, -self.trust)
        hi = np.minimum(self._upper - theta, self.trust)
        return np.minimum(lo, 0.0), np.maximum(hi, 0.0)

    def _inside(self, new: np.ndarray, step: np.ndarray) -> int:
        """Where ``new = theta + step`` lies: 0 outside the bounds (or ``step`` outside the trust
        box), 1 inside with a joint on a bound, 2 strictly inside the bounds."""
        lows, ups = self._bounds
        where = 2
        for v, lo, up in zip(new.tolist(), lows, ups, strict=True):
            if not lo <= v <= up:  # NaN too
                return 0
            if v == lo or v == up:
                where = 1
        # finite here, or inf on an unbounded joint
        return where if max(map(abs, step.tolist())) <= self.trust else 0

    def sqp(self, hess, grad, jac, r, theta, held):
        """``(step, multipliers, boxed)``; ``step`` is ``None`` when the QP fails. ``boxed``:
        the step came from a QP with bounds (so the new iterate may sit on one).

        ``held``: ``(at_lower, at_upper)`` masks of the joints on a bound at ``theta``, or
        ``None``. Tried in turn: the QP without the box (when no joint is on a bound); the QP
        with the joints on a bound, or pushed out by the previous try, held on it, less those
        the previous try's multipliers pull off their bound (at most two guesses, see
        :meth:`face`); the boxed QP.
        """
        return self.sqp_interior(hess, grad, jac, r, theta, held)[:3]

    def sqp_interior(self, hess, grad, jac, r, theta, held):
        """:meth:`sqp` and ``theta + step`` when that lies strictly inside the bounds (then it is
        its own projection onto them, bit for bit), else ``None``: ``(step, multipliers, boxed,
        interior)``."""
        guess = held
        if held is None:
            res = self._free.solve(hess, grad, jac, -r)
            if res.info.status == SOLVED:
                step = res.x
                new = theta + step
                where = self._inside(new, step)
                if where:
                    return step, res.y, False, (new if where == 2 else None)
                guess = self._outside(new)
        for _ in range(2):
            if guess is None:
                break
            step, mult, out = self.face(hess, grad, jac, r, theta, *guess)
            if step is not None:
                return step, mult, True, None
            guess = out
        lo, hi = self.box(theta)
        res = self._boxed.solve(hess, grad, jac, -r, None, None, None, lo, hi)
        if res.info.status != SOLVED:
            return None, None, True, None
        step = np.clip(res.x, lo, hi)
        # the equality must really hold: a QP that "solved" an inconsistent system is rejected
        if np.linalg.norm(jac @ step + r) > 1e-6 * max(1.0, np.linalg.norm(r)):
            return None, None, True, None
        return step, np.array(res.y), True, None

    def _outside(self, new: np.ndarray):
        """``(new < lower, new > upper)`` masks (nq,), or ``None`` when both are empty."""
        lows, ups = self._bounds
        values = new.tolist()
        below = [v < lo for v, lo in zip(values, lows, strict=True)]
        above = [v > up for v, up in zip(values, ups, strict=True)]
        return (np.array(below), np.array(above)) if any(below) or any(above) else None

    def _free_index(self, free: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """``(free (k,), flat (k, k))``: the free joints and the flat indices of their block of an
        (nq, nq) matrix (``hess.take(flat)`` is ``hess[free][:, free]``), cached per set."""
        key = tuple(free)
        found = self._face_index.get(key)
        if found is None:
            idx = np.array(free, dtype=np.intp)
            found = self._face_index[key] = (idx, idx[:, None] * len(self._bounds[0]) + idx[None, :])
        return found

    def face(self, hess, grad, jac, r, theta, at_lower, at_upper):
        """The QP with the joints in ``at_lower`` / ``at_upper`` held on that bound (their step
        is ``c = bound - theta``), the others free and unbounded. It is the boxed QP's solution
        (and accepted) when the free joints stay in the box and the trust box and every held
        joint's bound multiplier ``(H d + g + J^T y)_k`` pushes inwards (>= 0 at a lower bound,
        <= 0 at an upper one): the KKT conditions of the boxed QP. Returns ``(step, y, None)``,
        or ``(None, None, (at_lower, at_upper))``, the next guess: these masks with the joints the
        step pushed out of the box added, or else with the held joints whose multiplier pulls
        them off their bound released; or ``(None, None, None)``."""
        lows, ups = self._bounds
        lower_held, upper_held = at_lower.tolist(), at_upper.tolist()
        free = [k for k, (a, b) in enumerate(zip(lower_held, upper_held, strict=True)) if not (a or b)]
        if len(free) < len(r):
            return None, None, None
        qp = self._faces.get(len(free))
        if qp is None:
            qp = self._faces[len(free)] = ReusedQP(
                dense_qp(len(free), len(r), False, 1e-12, mu_eq=1e-9, max_iter=20)
            )
        idx, block = self._free_index(free)
        # (lower - theta where held at lower, else 0) + (upper - theta where held at upper, else 0)
        held = np.array(
            [
                ((lo - t) if a else 0.0) + ((up - t) if b else 0.0)
                for t, lo, up, a, b in zip(theta.tolist(), lows, ups, lower_held, upper_held, strict=True)
            ]
        )
        grad_free = (grad + hess.dot(held)).take(idx)
        res = qp.solve(hess.take(block), grad_free, jac.take(idx, axis=1), -(r + jac.dot(held)))
        if res.info.status != SOLVED:
            return None, None, None
        step = held
        step[idx] = res.x
        out = self._outside(theta + step)
        if out is not None:
            return None, None, (at_lower | out[0], at_upper | out[1])
        if float(np.abs(step).max()) > self.trust:
            return None, None, None
        mult = res.y
        push = (hess.dot(step) + grad + jac.T.dot(mult)).tolist()
        off_lower = [a and v < -PUSH_TOL for a, v in zip(lower_held, push, strict=True)]
        off_upper = [b and v > PUSH_TOL for b, v in zip(upper_held, push, strict=True)]
        if any(off_lower) or any(off_upper):
            return None, None, (at_lower & ~np.array(off_lower), at_upper & ~np.array(off_upper))
        return step, mult, None

    def least_squares(self, jac, r, lam, lo, hi, curvature=None):
        """Damped least-squares step in the box: ``(J^T J + C + lambda I) d = -J^T r``.

        ``C = sum_i r_i Hess(r_i)`` (exact, when given) makes it a damped Newton step on
        ``1/2 ||r||^2`` over the joints free to move both ways (the joints held on a bound,
        ``lo = hi = 0``, decoupled); where that is not positive definite because of negative
        curvature along the free joints, their block is shifted by twice its most negative
        eigenvalue; otherwise the step is Gauss-Newton's. Gauss-Newton alone converges only
        linearly at a large residual, the case of an unreachable target (measured: ~230
        iterations per sample of the printed Eq. 24 figure, some ending at the iteration cap).
        """
        hess = jac.T.dot(jac) + (lam + self.damping) * self._eye
        if curvature is not None:
            # only the joints free to move in both directions: a joint on a bound stays there
            # or leaves it, and its curvature must not make the QP non-convex
            lows, highs = lo.tolist(), hi.tolist()
            free_joints = [k for k, (a, b) in enumerate(zip(lows, highs, strict=True)) if a < 0.0 and b > 0.0]
            free = np.zeros(len(lows), dtype=bool)
            free[free_joints] = True
            newton = hess.copy()
            if free_joints:  # newton[ix_(free, free)] += curvature[ix_(free, free)]
                block = self._free_index(free_joints)[1]
                newton.reshape(-1)[block] += curvature.take(block)
            # a joint held on its bound (lo = hi = 0) does not move: its couplings do not change
            # the QP's solution, and without them the QP is convex when its free block is
            # (measured: with them the Cholesky test refused Newton at most unreachable samples
            # of Eq. 24, whose Gauss-Newton steps then converged linearly, ~0.56 per step)
            held = [k for k, (a, b) in enumerate(zip(lows, highs, strict=True)) if a >= 0.0 and b <= 0.0]
            if held:
                diag = newton.diagonal().copy()
                newton[held, :] = 0.0
                newton[:, held] = 0.0
                newton[held, held] = diag[held]
            if positive_definite(newton):
                hess = newton
            elif free_joints:
                # negative curvature along the free joints (near a maximum or a saddle of the
                # residual along them): Newton's model with its free block shifted by twice the
                # most negative eigenvalue leaves at Newton's rate, where Gauss-Newton's steps
                # grow by a few per cent per iteration (measured: an Eq. 24 sample started
                # next to such a maximum took 127 iterations)
                idx = np.flatnonzero(free)
                low = float(np.linalg.eigvalsh(newton[np.ix_(idx, idx)])[0])
                if low < 0.0:
                    newton[idx, idx] -= 2.0 * low
                    if positive_definite(newton):
                        hess = newton
        res = self._ls.solve(hess, jac.T.dot(r), None, None, None, None, None, lo, hi)
        return np.clip(res.x, lo, hi)


def positive_definite(mat: np.ndarray) -> bool:
    """Whether the symmetric ``mat`` has a Cholesky factorisation (LAPACK's ``potrf`` succeeds:
    where it fails, numpy's gufunc returns NaNs, and a successful factor starts with
    ``sqrt(mat[0, 0]) > 0``)."""
    with np.errstate(invalid="ignore"):
        return not math.isnan(cholesky_factor(mat).item(0))
