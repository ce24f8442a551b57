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
from the frame Jacobian (for the pose task, exact at ``r = 0``; see ``_VECTOR_Q`` and
``_POSE_Q``), so the SQP converges quadratically; for other :class:`~ilc_pin.task.Task` subclasses it is a
Powell-damped BFGS estimate initialised with ``2 W``. If the exact ``B`` is not convex on the
null space of ``J`` at an SQP iterate (or ProxSuite cannot solve the QP with it), that solve
continues with BFGS.

The QP is solved by ProxSuite in the cheapest form that is provably the same QP: first without
the box (equality-constrained; when its solution lies inside the box it is the boxed QP's
solution too, the problem being convex on the feasible set), or with the joints that sit on a
bound held there (accepted when the multipliers of those bounds push inwards: the KKT conditions
of the boxed QP), and otherwise with the full box. When the QP is infeasible (the linearised
target cannot be met inside the bounds and the trust box) or the residual is still large, a
damped least-squares (Levenberg-Marquardt) step inside the same box is taken instead::

    minimise    1/2 d^T (J^T J + C + lambda I) d + (J^T r)^T d,  same box,

with ``C = sum_i r_i Hess(r_i)`` (a damped Newton step on ``1/2 ||r||^2``) where that keeps the
QP convex and the task's curvature is exact at any residual (``xy``, ``position``), ``C = 0``
(Gauss-Newton) otherwise, and the joints that the gradient of
``1/2 ||r||^2`` pushes onto their bound held there. A point where these steps stall is checked
for a saddle of the residual (negative curvature along the free joints, escaped along it: the
paper's Fig. 1(b) start is one), and :meth:`IKSolver.solve` retries from the rest posture and the
box centre before it reports a target as unreachable.

Convergence: ``||r|| <= tol`` and either a step below ``step_tol`` or a first-order KKT point
(the projected gradient of the Lagrangian below ``kkt_tol``, with the QP's multipliers or,
those being the previous iterate's, the free joints' least-squares multipliers). If the
least-squares steps stall with a residual above tolerance, the target is unreachable under the
bounds and the solver returns the nearest feasible configuration in the least-squares sense
(status ``"unreachable"``). One ``proxqp.dense.QP`` per shape is built once and reused with ``update()``
before every ``solve()`` (see NOTES.md: proxsuite 0.8's re-solve-without-update bug). The
returned joints are always projected onto the bounds and verified.

Many samples: :meth:`IKSolver.solve_batch` (independent samples, e.g. a trial warm-started from
the previous one) runs the same SQP for all of them in rounds, each round's steps being one
block-diagonal ProxSuite sparse QP whose blocks are accepted only when their KKT conditions
hold (the blocks whose step left the box are solved again with the joints it pushed out held
on their bounds, then with the box, each time as one sparse QP);
:meth:`IKSolver.solve_path` (sample-to-sample warm starts, a first trial) first predicts
every third sample by one SQP step from the previous prediction (the samples in between on the
line between two predictions), then corrects them in such rounds.
Anything a round cannot finish is finished by :meth:`IKSolver.solve`, so the results are those
of one-by-one solves. Both return an :class:`IKBatch` (arrays; also a sequence of
:class:`IKResult`).

The small array loops of a round (Lagrangian Hessians, convexity and KKT checks, the held-joint
blocks, the convergence test) and the predictor's KKT solves are compiled numba kernels
(:mod:`ilc_pin.kernels`); every step the solver returns comes from a ProxSuite QP whose KKT
conditions were verified. This is the only module that imports ProxSuite.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
import scipy.sparse
from proxsuite import proxqp

from . import kernels
from .robot import Robot
from .task import PoseTask, Task, _VectorTask, pose_to_se3

__all__ = ["CONVERGED", "IKBatch", "IKResult", "IKSolver", "ITERATION_CAP", "UNREACHABLE", "warm_up"]

CONVERGED = "converged"
UNREACHABLE = "unreachable"
ITERATION_CAP = "iteration_cap"
_BOUND = 1e9  # stands in for an infinite joint bound inside the QP box
_LM_MIN = 1e-6  # floor of the Levenberg-Marquardt damping: keeps the LS QP well conditioned
_LM_MAX = 1e8  # damping at which no least-squares step lowers the residual any more
_GRAD_TOL = 1e-11  # projected gradient of 1/2 ||r||^2 at which the residual is stationary ...
_GRAD_TOL_REL = 1e-8  # ... or this times ||r||: the residual is then within ~1e-14 relative of
# its local minimum (sub-optimality ~ |g|^2 / (2 H ||r||)), and Levenberg-Marquardt's linear
# convergence at a large residual would spend ~100 more iterations on digits that do not exist
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
_BATCH_ROUNDS = 8  # batched SQP rounds before the samples still open are finished one by one
_CHUNK = 64  # samples per batched QP
_PATH_STRIDE = 3  # solve_path predicts every this many samples by an SQP step, the rest in between
_SNAP = 1e-9  # a joint this close to a bound [rad] is held on it by the first QP guess
_PUSH_TOL = 1e-10  # a held joint's bound multiplier may point outwards by this much (round-off)
_SNAP_QP = 1e-10  # a step of a boxed sparse QP this close to its box [rad] is put on it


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


_STATUS_NAMES = (None, CONVERGED, UNREACHABLE, ITERATION_CAP)  # by the codes of the batch arrays
_STATUS_CODES = {name: code for code, name in enumerate(_STATUS_NAMES) if name}


@dataclass(frozen=True, eq=False)
class IKBatch:
    """Outcomes of many solves (:meth:`IKSolver.solve_batch`, :meth:`IKSolver.solve_path`) as
    arrays, one row per sample; also a sequence of :class:`IKResult` (``batch[j]``, ``len``,
    iteration), built on demand.

    Attributes:
        theta: (N, nq) joint values, always within the robot's bounds [rad or m].
        status: the N statuses (as :attr:`IKResult.status`).
        residual: (N,) ``||F_hat(theta) (-) y_des||_2`` [task units].
        iterations: (N,) outer iterations.
        active: (N, nq) bool, the joints within ``active_tol`` of a bound.
        objective: (N,) ``g(theta)`` of Eq. 9 [rad^2].
    """

    theta: np.ndarray
    status: tuple[str, ...]
    residual: np.ndarray
    iterations: np.ndarray
    active: np.ndarray
    objective: np.ndarray

    def __len__(self) -> int:
        return len(self.status)

    def __getitem__(self, j):
        if isinstance(j, slice):
            return [self[i] for i in range(len(self))[j]]
        return IKResult(
            self.theta[j],
            self.status[j],
            float(self.residual[j]),
            int(self.iterations[j]),
            tuple(np.flatnonzero(self.active[j]).tolist()),
            float(self.objective[j]),
        )

    def __iter__(self):
        return (self[j] for j in range(len(self)))

    @property
    def converged(self) -> np.ndarray:
        """(N,) bool: the samples whose status is ``converged``."""
        return np.array([st == CONVERGED for st in self.status], dtype=bool)

    def counts(self) -> dict[str, int]:
        """How many samples ended with each status."""
        return dict(Counter(self.status))


# ---------------------------------------------------------------------------- kinematics
# Both built-in Hessians are ``mask(J6^T Q(lambda) J6)`` for a 6x6 matrix ``Q`` linear in the
# multipliers: ``Q.flat[_Q_INDEX] = _Q_SIGN * lambda6[_Q_SOURCE]``, where ``S(a)`` below is the
# cross-product matrix (``S(a) b = a x b``) and lambda6 the multipliers padded to 6.
def _skew_entries(row0: int, col0: int, src0: int, sign: float):
    # S(a) = [[0, -a2, a1], [a2, 0, -a0], [-a1, a0, 0]]
    pattern = ((0, 1, 2, -1), (0, 2, 1, 1), (1, 0, 2, 1), (1, 2, 0, -1), (2, 0, 1, -1), (2, 1, 0, 1))
    return [(6 * (row0 + i) + col0 + j, src0 + a, sign * s) for i, j, a, s in pattern]


def _q_tables(entries):
    idx, src, sgn = zip(*entries, strict=True)
    return np.array(idx), np.array(src), np.array(sgn, dtype=float)


# position of the tool in the world, LOCAL_WORLD_ALIGNED Jacobian (v; omega):
# lambda . d2p/dq_j dq_k = lambda . (omega_j x v_k) = -omega_j^T S(lambda) v_k for j <= k
_VECTOR_Q = _q_tables(_skew_entries(3, 0, 0, -1.0))
# log6 of the tool pose, LOCAL Jacobian (v; omega), at r = 0: T(q + d) = T(q) prod_i exp(J_i d_i),
# so by Baker-Campbell-Hausdorff r(d) = J d + 1/2 sum_{i<j} [J_i, J_j] d_i d_j + O(d^3), and
# lambda^T [A, B] = A^T Q B with Q = -[[0, S(lambda_v)], [S(lambda_v), S(lambda_w)]]; halved here
_POSE_Q = _q_tables(
    _skew_entries(0, 3, 0, -0.5) + _skew_entries(3, 0, 0, -0.5) + _skew_entries(3, 3, 3, -0.5)
)


class _VectorKinematics:
    """Residual ``p[rows](q) - y``, its Jacobian and the exact Lagrangian curvature term."""

    has_hessian = True
    curvature_exact = True  # curvature() is sum lam_i Hess(r_i) at any residual
    cacheable = True  # r = value - target: the kinematics at theta serve any later target
    corrections = 2  # second-order corrections of a batch's predictor (kernels.predict_steps)
    q_tables = _VECTOR_Q
    strict_upper = False  # M = J6^T Q J6: its upper triangle, mirrored (kernels.lagrangian_hessians)

    def __init__(self, robot: Robot, dim: int):
        self.model, self.data, self.frame = robot.model, robot.data, robot.frame_id
        self.dim = dim
        n = robot.nq
        self._zero = np.zeros((n, n))
        # Q.flat as a linear map of the multipliers: Q.flat = lambda @ q_map (one entry per column)
        idx, src, sgn = self.q_tables
        used = src < dim
        self.q_map = np.zeros((dim, 36))
        self.q_map[src[used], idx[used]] = sgn[used]

    def target(self, y_des):
        return np.asarray(y_des, dtype=float)

    def residual(self, q, target):
        """``(r (dim,), J (dim, nq), J6 (6, nq) LOCAL_WORLD_ALIGNED)`` at ``q``."""
        model, data, frame = self.model, self.data, self.frame
        pin.computeJointJacobians(model, data, q)
        pos = pin.updateFramePlacement(model, data, frame).translation
        j6 = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        return pos[: self.dim] - target, j6[: self.dim], j6

    def curvature(self, j6, lam):
        """``sum_i lam_i Hess(r_i)``, shape (nq, nq)."""
        return self.curvature_many(j6[None], np.asarray(lam, dtype=float)[None])[0]

    def curvature_many(self, j6, lam, base=None):
        """``base + curvature`` of ``k`` samples at once: ``j6`` (k, 6, nq), ``lam`` (k, dim),
        ``base`` (nq, nq) (default 0) -> (k, nq, nq); ``J6^T Q(lam) J6`` symmetrised
        (:func:`ilc_pin.kernels.lagrangian_hessians`)."""
        n = j6.shape[2]
        out = np.empty((len(lam), n, n))
        base = self._zero if base is None else base
        return kernels.lagrangian_hessians(base, j6, lam, self.q_map, self.strict_upper, out)

    def targets(self, y_des):
        return np.asarray(y_des, dtype=float)

    def residuals(self, theta, targets):
        """:meth:`residual` of each row of ``theta`` (k, nq): arrays (k, dim), (k, dim, nq), (k, 6, nq)."""
        model, data, frame = self.model, self.data, self.frame
        joint_jacobians, frame_placement, frame_jacobian = (
            pin.computeJointJacobians,
            pin.updateFramePlacement,
            pin.getFrameJacobian,
        )
        pos, j6s = [], []
        for q in theta:
            joint_jacobians(model, data, q)
            pos.append(frame_placement(model, data, frame).translation)
            j6s.append(frame_jacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED))
        j6 = np.array(j6s)
        return np.array(pos)[:, : self.dim] - targets, j6[:, : self.dim], j6


class _PoseKinematics(_VectorKinematics):
    """Residual ``log6(T_des^-1 T(q))``, ``Jlog6 J_local`` and the curvature term at ``r = 0``."""

    q_tables = _POSE_Q
    curvature_exact = False  # exact at r = 0 only: not a Newton term for a large residual
    cacheable = False  # log6(T_des^-1 T(q)): a new target needs a new evaluation
    corrections = 0  # the predictor's second-order term is the position one
    strict_upper = True  # 1/2 sum_{i<j} [J_i, J_j]: the strict upper triangle, plus its transpose

    def __init__(self, robot: Robot):
        super().__init__(robot, 6)

    def target(self, y_des):
        return y_des if isinstance(y_des, pin.SE3) else pose_to_se3(y_des)

    def residual(self, q, target):
        model, data, frame = self.model, self.data, self.frame
        pin.computeJointJacobians(model, data, q)
        delta = target.actInv(pin.updateFramePlacement(model, data, frame))
        j6 = pin.getFrameJacobian(model, data, frame, pin.LOCAL)
        return pin.log6(delta).vector, pin.Jlog6(delta) @ j6, j6

    def targets(self, y_des):
        return [self.target(y) for y in y_des]

    def residuals(self, theta, targets):
        model, data, frame = self.model, self.data, self.frame
        joint_jacobians, frame_placement, frame_jacobian = (
            pin.computeJointJacobians,
            pin.updateFramePlacement,
            pin.getFrameJacobian,
        )
        log6, jlog6 = pin.log6, pin.Jlog6
        rs, jlogs, j6s = [], [], []
        for q, target in zip(theta, targets, strict=True):
            joint_jacobians(model, data, q)
            delta = target.actInv(frame_placement(model, data, frame))
            rs.append(log6(delta).vector)
            jlogs.append(jlog6(delta))
            j6s.append(frame_jacobian(model, data, frame, pin.LOCAL))
        j6 = np.array(j6s)
        return np.array(rs), np.array(jlogs) @ j6, j6


class _TaskKinematics:
    """Any :class:`Task`: its own ``residual``; no curvature term (the SQP uses BFGS)."""

    has_hessian = False
    cacheable = False  # the task's residual may depend on the target in any way

    def __init__(self, robot: Robot, task: Task):
        self.robot, self.task = robot, task

    def target(self, y_des):
        return y_des

    def residual(self, q, target):
        r, jac = self.task.residual(self.robot, q, target)
        return np.asarray(r, dtype=float), np.asarray(jac, dtype=float), None


def _kinematics(robot: Robot, task: Task):
    """The fastest exact residual evaluator for ``task`` (the task's own one for custom tasks)."""
    if isinstance(task, _VectorTask) and type(task).residual is _VectorTask.residual:
        return _VectorKinematics(robot, task.dim)
    if isinstance(task, PoseTask) and type(task).residual is PoseTask.residual:
        return _PoseKinematics(robot)
    return _TaskKinematics(robot, task)


def _dense_qp(n: int, n_eq: int, box: bool, eps_abs: float, mu_eq: float | None = None, max_iter: int = 200):
    qp = proxqp.dense.QP(n, n_eq, 0, box)
    qp.settings.eps_abs = eps_abs
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = max_iter
    qp.settings.max_iter_in = 200
    qp.settings.verbose = False
    if mu_eq is not None:
        qp.settings.default_mu_eq = mu_eq
    return qp


class _ReusedQP:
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


class _SparseBlocks:
    """``count`` independent equality-constrained QPs in one ProxSuite sparse QP::

        minimise  sum_i 1/2 x_i^T H_i x_i + g_i^T x_i   subject to  A_i x_i = b_i

    stacked block-diagonally (fixed sparsity pattern: ``init`` once, then ``update``), so that
    one call solves a whole batch of SQP steps.
    """

    def __init__(self, count: int, n: int, m: int, box: bool = False):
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
        self.solved = False  # ProxSuite's status of the last solve was PROXQP_SOLVED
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
        self.solved = results.info.status == _SOLVED
        x, y = np.array(results.x).reshape(count, n), np.array(results.y).reshape(count, m)
        if self.box:
            return x, y, np.array(results.z).reshape(count, n)
        return x, y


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
        self.sqp_switch = sqp_switch
        self.active_tol = active_tol
        self.restarts = restarts
        self._lower = np.maximum(robot.lower, -_BOUND)
        self._upper = np.minimum(robot.upper, _BOUND)
        self._kin = _kinematics(robot, task)
        self._two_w = 2.0 * self.weights
        self._hess0 = np.diag(self._two_w) + damping * np.eye(n)  # 2 W + mu I
        m = task.dim
        # the SQP step must meet the linearised task to 1e-12; the least-squares step only has to
        # lower the residual, and a tight tolerance on its ill-conditioned Hessian costs 1e5 inner
        # iterations (measured), so it gets a looser one. The equality-only QPs are solved in one
        # ProxSuite iteration with a tiny equality proximal parameter; a QP that needs more is
        # left to the boxed one.
        self._qp_box = _ReusedQP(_dense_qp(n, m, True, 1e-12))
        self._qp_ls = _ReusedQP(_dense_qp(n, 0, True, 1e-9))
        self._qp_free = _ReusedQP(_dense_qp(n, m, False, 1e-12, mu_eq=1e-9, max_iter=20))
        self._qp_face: dict[int, _ReusedQP] = {}
        self._blocks: dict[tuple[int, bool], _SparseBlocks] = {}  # by (blocks (powers of two), boxed)
        # the last batch's kinematics at its solutions (vector tasks): (theta (N, nq), task value
        # (N, dim), J (N, dim, nq), J6 (N, 6, nq), valid (N,)); a batch started from those joints
        # (the next ILC trial) skips its first Pinocchio pass
        self._last_kin: tuple | None = None
        self._eye = np.eye(n)

    # ------------------------------------------------------------------ helpers
    def objective(self, theta: np.ndarray) -> float:
        """Eq. 9: ``sum w (theta - theta_rest)^2``."""
        d = np.asarray(theta) - self.theta_rest
        return float(np.dot(self.weights * d, d))

    def _box(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.maximum(self._lower - theta, -self.trust)
        hi = np.minimum(self._upper - theta, self.trust)
        return np.minimum(lo, 0.0), np.maximum(hi, 0.0)

    def _on_bounds(self, theta: np.ndarray):
        """``(at_lower, at_upper)`` masks of the joints within ``_SNAP`` of a bound, or ``None``."""
        at_lower = theta - self.robot.lower <= _SNAP
        at_upper = self.robot.upper - theta <= _SNAP
        return (at_lower, at_upper) if at_lower.any() or at_upper.any() else None

    def _inside(self, theta: np.ndarray, step: np.ndarray) -> bool:
        new = theta + step
        return bool(
            (new >= self.robot.lower).all()
            and (new <= self.robot.upper).all()
            and float(np.abs(step).max()) <= self.trust
        )

    def _sqp_step(self, hess, grad, jac, r, theta, held):
        """``(step, multipliers, boxed)``; ``step`` is ``None`` when the QP fails. ``boxed``:
        the step came from a QP with bounds (so the new iterate may sit on one).

        ``held``: ``(at_lower, at_upper)`` masks of the joints on a bound at ``theta``, or
        ``None``. Tried in turn: the QP without the box (when no joint is on a bound); the QP
        with the joints on a bound, or pushed out by the previous try, held on it, less those
        the previous try's multipliers pull off their bound (at most two guesses, see
        :meth:`_face_step`); the boxed QP.
        """
        guess = held
        if held is None:
            res = self._qp_free.solve(hess, grad, jac, -r)
            if res.info.status == _SOLVED:
                step = res.x
                if self._inside(theta, step):
                    return step, res.y, False
                new = theta + step
                out = (new < self.robot.lower, new > self.robot.upper)
                guess = out if out[0].any() or out[1].any() else None
        for _ in range(2):
            if guess is None:
                break
            step, mult, out = self._face_step(hess, grad, jac, r, theta, *guess)
            if step is not None:
                return step, mult, True
            guess = out
        lo, hi = self._box(theta)
        res = self._qp_box.solve(hess, grad, jac, -r, None, None, None, lo, hi)
        if res.info.status != _SOLVED:
            return None, None, True
        step = np.clip(res.x, lo, hi)
        # the equality must really hold: a QP that "solved" an inconsistent system is rejected
        if np.linalg.norm(jac @ step + r) > 1e-6 * max(1.0, np.linalg.norm(r)):
            return None, None, True
        return step, np.array(res.y), True

    def _face_step(self, hess, grad, jac, r, theta, at_lower, at_upper):
        """The QP with the joints in ``at_lower`` / ``at_upper`` held on that bound (their step
        is ``c = bound - theta``), the others free and unbounded. It is the boxed QP's solution
        (and accepted) when the free joints stay in the box and the trust box and every held
        joint's bound multiplier ``(H d + g + J^T y)_k`` pushes inwards (>= 0 at a lower bound,
        <= 0 at an upper one): the KKT conditions of the boxed QP. Returns ``(step, y, None)``,
        or ``(None, None, (at_lower, at_upper))``, the next guess: these masks with the joints the
        step pushed out of the box added, or else with the held joints whose multiplier pulls
        them off their bound released; or ``(None, None, None)``."""
        lower, upper = self.robot.lower, self.robot.upper
        free = np.flatnonzero(~(at_lower | at_upper))
        if free.size < len(r):
            return None, None, None
        qp = self._qp_face.get(free.size)
        if qp is None:
            qp = self._qp_face[free.size] = _ReusedQP(
                _dense_qp(free.size, len(r), False, 1e-12, mu_eq=1e-9, max_iter=20)
            )
        held = np.where(at_lower, lower - theta, 0.0) + np.where(at_upper, upper - theta, 0.0)
        res = qp.solve(hess[free][:, free], (grad + hess @ held)[free], jac[:, free], -(r + jac @ held))
        if res.info.status != _SOLVED:
            return None, None, None
        step = held
        step[free] = res.x
        new = theta + step
        below, above = new < lower, new > upper
        if below.any() or above.any():
            return None, None, (at_lower | below, at_upper | above)
        if float(np.abs(step).max()) > self.trust:
            return None, None, None
        mult = res.y
        push = hess @ step + grad + jac.T @ mult
        off_lower, off_upper = at_lower & (push < -_PUSH_TOL), at_upper & (push > _PUSH_TOL)
        if off_lower.any() or off_upper.any():
            return None, None, (at_lower & ~off_lower, at_upper & ~off_upper)
        return step, mult, None

    def _solve_ls(self, jac, r, lam, lo, hi, curvature=None):
        """Damped least-squares step in the box: ``(J^T J + C + lambda I) d = -J^T r``.

        ``C = sum_i r_i Hess(r_i)`` (exact, when given) makes it a damped Newton step on
        ``1/2 ||r||^2`` over the joints free to move both ways (the joints held on a bound,
        ``lo = hi = 0``, decoupled); where that is not positive definite because of negative
        curvature along the free joints, their block is shifted by twice its most negative
        eigenvalue; otherwise the step is Gauss-Newton's. Gauss-Newton alone converges only
        linearly at a large residual, the case of an unreachable target (measured: ~230
        iterations per sample of the printed Eq. 24 figure, some ending at the iteration cap).
        """
        n = jac.shape[1]
        hess = jac.T @ jac + (lam + self.damping) * np.eye(n)
        if curvature is not None:
            # only the joints free to move in both directions: a joint on a bound stays there
            # or leaves it, and its curvature must not make the QP non-convex
            free = (lo < 0.0) & (hi > 0.0)
            newton = hess.copy()
            newton[np.ix_(free, free)] += curvature[np.ix_(free, free)]
            # a joint held on its bound (lo = hi = 0) does not move: its couplings do not change
            # the QP's solution, and without them the QP is convex when its free block is
            # (measured: with them the Cholesky test refused Newton at most unreachable samples
            # of Eq. 24, whose Gauss-Newton steps then converged linearly, ~0.56 per step)
            held = (lo >= 0.0) & (hi <= 0.0)
            if held.any():
                diag = newton.diagonal().copy()
                newton[held, :] = 0.0
                newton[:, held] = 0.0
                newton[held, held] = diag[held]
            if _positive_definite(newton):
                hess = newton
            elif free.any():
                # negative curvature along the free joints (near a maximum or a saddle of the
                # residual along them): Newton's model with its free block shifted by twice the
                # most negative eigenvalue leaves at Newton's rate, where Gauss-Newton's steps
                # grow by a few per cent per iteration (measured: an Eq. 24 sample started
                # next to such a maximum took 127 iterations)
                idx = np.flatnonzero(free)
                low = float(np.linalg.eigvalsh(newton[np.ix_(idx, idx)])[0])
                if low < 0.0:
                    newton[idx, idx] -= 2.0 * low
                    if _positive_definite(newton):
                        hess = newton
        res = self._qp_ls.solve(hess, jac.T @ r, None, None, None, None, None, lo, hi)
        return np.clip(res.x, lo, hi)

    def _exact_is_convex(self, hess: np.ndarray, jac: np.ndarray) -> bool:
        """``hess + rho J^T J`` positive definite for a large ``rho``: by Finsler's lemma, the
        exact Hessian is then convex on the null space of ``J`` (the SQP step is a minimiser)."""
        return bool(kernels.convex_on_null_space(hess[None], jac[None])[0])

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
        robot, kin = self.robot, self._kin
        lower, upper = robot.lower, robot.upper
        rest, two_w, hess0 = self.theta_rest, self._two_w, self._hess0
        tol, step_tol, kkt_tol, sqp_switch = self.tol, self.step_tol, self.kkt_tol, self.sqp_switch
        target = kin.target(y_des)
        theta = robot.clip(np.asarray(theta0, float))
        r, jac, j6 = kin.residual(theta, target)
        res = math.sqrt(float(r @ r))
        if res <= tol:  # the start may be a solution already: the second certificate of the loop
            at_lower = theta - lower <= self.active_tol
            at_upper = upper - theta <= self.active_tol
            grad = two_w * (theta - rest)
            if kernels.ls_stationarity(grad[None], jac[None], at_lower[None], at_upper[None])[0] <= kkt_tol:
                return self._result(theta, CONVERGED, res, 0)
        fixed = self._on_bounds(theta)
        exact = kin.has_hessian  # cleared when the exact Hessian is not convex on null(J)
        hess = hess0.copy()  # BFGS estimate (custom tasks, or exact Hessian refused)
        mult = None
        lam = 1e-4
        status = ITERATION_CAP
        it = 0
        for it in range(1, self.max_iter + 1):  # noqa: B007 - `it` is reported
            step = None
            if res <= sqp_switch:
                grad = two_w * (theta - rest)
                if exact:
                    if mult is None:  # least-squares multipliers: grad + J^T mult = 0 (0 if J J^T singular)
                        mult = kernels.ls_multipliers(grad[None], jac[None])[0][0]
                    hess = hess0 + kin.curvature(j6, mult)
                    if not self._exact_is_convex(hess, jac):
                        exact = False  # from here on BFGS, which is convex by construction
                        hess = hess0.copy()
                step, new_mult, boxed = self._sqp_step(hess, grad, jac, r, theta, fixed)
                if step is None and exact:  # ProxSuite could not solve it: retry with BFGS
                    exact = False
                    hess = hess0.copy()
                    step, new_mult, boxed = self._sqp_step(hess, grad, jac, r, theta, fixed)
            if step is not None:
                new = np.minimum(np.maximum(theta + step, lower), upper)
                r_new, jac_new, j6_new = kin.residual(new, target)
                s = new - theta
                if not exact:
                    hess = _bfgs(hess, s, two_w * s + (jac_new - jac).T @ new_mult)
                theta, r, jac, j6, mult = new, r_new, jac_new, j6_new, new_mult
                res = math.sqrt(float(r @ r))
                if boxed:
                    fixed = self._on_bounds(theta)
                if res <= tol:
                    if float(np.abs(s).max()) <= step_tol:
                        status = CONVERGED
                        break
                    grad = two_w * (theta - rest)
                    lagr = grad + jac.T @ mult
                    if fixed is not None:
                        lagr = self._projected_gradient(theta, lagr)
                    if float(np.abs(lagr).max()) <= kkt_tol:
                        status = CONVERGED
                        break
                    # the QP's multipliers belong to the previous iterate: a second certificate
                    if fixed is None:
                        at_lower = at_upper = np.zeros(len(theta), dtype=bool)
                    else:
                        at_lower = theta - lower <= self.active_tol
                        at_upper = upper - theta <= self.active_tol
                    if (
                        kernels.ls_stationarity(grad[None], jac[None], at_lower[None], at_upper[None])[0]
                        <= kkt_tol
                    ):
                        status = CONVERGED
                        break
                continue
            # least-squares (Levenberg-Marquardt) step: reduce the residual inside the box
            mult = None
            # a joint on a bound that the residual's gradient pushes outwards stays on it: the
            # Gauss-Newton model, blind to the large-residual curvature, would otherwise keep
            # proposing to leave it, be refused, and inflate lambda (measured: ~65 iterations
            # per unreachable sample instead of ~15)
            g_ls = jac.T @ r
            hold_low = (theta - lower <= self.active_tol) & (g_ls > 0.0)
            hold_up = (upper - theta <= self.active_tol) & (g_ls < 0.0)
            if (hold_low & (theta > lower)).any() or (hold_up & (theta < upper)).any():
                # put those joints on their bound exactly (a descent move of <= active_tol), so
                # that the step holds them fixed and the Newton model below stays convex
                new = np.where(hold_low, lower, np.where(hold_up, upper, theta))
                r_new, jac_new, j6_new = kin.residual(new, target)
                res_new = math.sqrt(float(r_new @ r_new))
                if res_new <= res:
                    theta, r, jac, j6, res = new, r_new, jac_new, j6_new, res_new
                    g_ls = jac.T @ r
            lo, hi = self._box(theta)
            hi = np.where(hold_low, 0.0, hi)
            lo = np.where(hold_up, 0.0, lo)
            newton = kin.has_hessian and kin.curvature_exact
            d = self._solve_ls(jac, r, lam, lo, hi, kin.curvature(j6, r) if newton else None)
            new = robot.clip(theta + d)
            r_new, jac_new, j6_new = kin.residual(new, target)
            res_new = math.sqrt(float(r_new @ r_new))
            if res_new < res:
                theta, r, jac, j6, res = new, r_new, jac_new, j6_new, res_new
                fixed = self._on_bounds(theta)
                lam = max(lam / 3.0, _LM_MIN)
            else:
                lam *= 8.0
            if res <= tol:
                continue
            grad = self._projected_gradient(theta, jac.T @ r)
            if float(np.max(np.abs(grad))) <= max(_GRAD_TOL, _GRAD_TOL_REL * res) or lam >= _LM_MAX:
                # first-order stationary for 1/2 ||r||^2 on the box: a minimum or a saddle?
                escaped = self._escape_saddle(theta, res, y_des)
                if escaped is None:
                    status = UNREACHABLE  # second-order stationary too: nearest feasible pose
                    break
                theta = escaped
                r, jac, j6 = kin.residual(theta, target)
                res = math.sqrt(float(r @ r))
                fixed = self._on_bounds(theta)
                lam = 1e-4
        return self._result(theta, status, res, it)

    # ------------------------------------------------------------------ many samples
    def solve_batch(self, y_des: np.ndarray, theta0: np.ndarray | None = None, progress=None) -> IKBatch:
        """Solve independent samples ``y_des`` (N, size), each from its own start ``theta0[j]``.

        The same problems and results as ``[solve(y, t) for y, t in zip(y_des, theta0)]`` (to the
        solver's tolerances), computed in batched SQP rounds: every round solves the SQP steps of
        all open samples as one block-diagonal ProxSuite sparse QP (equality-constrained, with the
        joints on a bound held there), and accepts a sample's step only when that block's KKT
        conditions hold (the step then solves the sample's boxed QP); the samples whose active set
        changes are solved again in one boxed sparse QP (joint and trust box as inequalities),
        accepted on the same KKT test. Samples that need a least-squares phase the batch cannot
        take, BFGS or more than a few rounds are finished by :meth:`solve`. The rounds start from
        predictions (:meth:`_predict_batch`: a first SQP step with second-order corrections,
        computed in a kernel) and, when ``theta0`` are the last batch's solutions (the next ILC
        trial), from that batch's kinematics at them.
        ``theta0``: (N, nq), default the rest posture. ``progress(done, N)`` is called as samples
        finish.
        """
        y_des = np.asarray(y_des, dtype=float)
        count = len(y_des)
        start = self.theta_rest if theta0 is None else np.asarray(theta0, dtype=float)
        theta = self.robot.clip(np.broadcast_to(start, (count, self.robot.nq))).copy()
        known = self._cached_kinematics(theta, y_des)
        iters, mult, starts = np.zeros(count, dtype=int), None, theta.copy()
        if self._kin.has_hessian and count > 1:
            theta, mult = self._predict_batch(y_des, theta, iters, known)
            known = None
        out = self._solve_rounds(y_des, theta, iters, mult, progress, 0, known, restart=starts)
        self._keep_kinematics(out)
        return self._batch(*out[:4])

    def _predict_batch(self, y_des, theta, iters, known):
        """Warm starts for :meth:`solve_batch`: from each start within ``sqp_switch`` of its
        target, the first SQP step (exact Lagrangian Hessian, convex on the null space of ``J``;
        the joints on a bound held) plus, for the position tasks, second-order corrections
        (:func:`ilc_pin.kernels.predict_steps`). Returns ``(theta, multipliers)``; counts one
        iteration in ``iters`` for every sample moved. Measured on A: trial 2 from a 0.2 m to a
        5e-3 m residual before its first ProxSuite round (a plain SQP step: 3.6e-2)."""
        kin = self._kin
        r, jac, j6 = kin.residuals(theta, kin.targets(y_des)) if known is None else known
        use = np.einsum("ij,ij->i", r, r) <= self.sqp_switch**2
        grad = self._two_w * (theta - self.theta_rest)
        lam, regular = kernels.ls_multipliers(grad, jac)
        hess = kin.curvature_many(j6, lam, self._hess0)
        use &= regular & kernels.convex_on_null_space(hess, jac)
        pred, mult = theta.copy(), lam
        lower, upper = self.robot.lower, self.robot.upper
        found = kernels.predict_steps(
            hess,
            grad,
            jac,
            r,
            theta,
            j6,
            lower,
            upper,
            self.trust,
            _SNAP,
            _PUSH_TOL,
            kin.corrections,
            use,
            pred,
            mult,
        )
        iters[found] += 1
        return pred, mult

    def _cached_kinematics(self, theta: np.ndarray, y_des: np.ndarray):
        """``(r, J, J6)`` at ``theta`` (N, nq) for the targets ``y_des`` from the last batch's
        kinematics where its solutions are exactly these joints (Pinocchio for the other rows),
        or ``None``. Vector tasks only (``r = F_hat(theta) - y_des``)."""
        last, self._last_kin = self._last_kin, None  # used once: the batch overwrites its arrays
        if last is None or not self._kin.cacheable or last[0].shape != theta.shape:
            return None
        cached, value, jac, j6, valid = last
        match = valid & (cached == theta).all(axis=1)
        if not match.any():
            return None
        r = value - y_des
        if not match.all():
            miss = np.flatnonzero(~match)
            r[miss], jac[miss], j6[miss] = self._kin.residuals(theta[miss], y_des[miss])
        return r, jac, j6

    def _keep_kinematics(self, out) -> None:
        """Keep the kinematics of :meth:`_solve_rounds`' output for :meth:`_cached_kinematics`."""
        if out[4] is not None:  # a copy of the joints: the caller owns the returned array
            self._last_kin = (out[0].copy(), *out[4:])

    def solve_path(self, y_des: np.ndarray, theta0: np.ndarray | None = None, progress=None) -> IKBatch:
        """Solve a trajectory ``y_des`` (N, size) warm-started sample to sample, from ``theta0``.

        Sample 0 is solved by :meth:`solve` from ``theta0``. Then a predictor pass runs along the
        path: for every third sample (:data:`_PATH_STRIDE`, and the last) one SQP step from the
        previous prediction, which is the tangent continuation of the solution path (the step's
        KKT system with the joints on a bound held, :func:`ilc_pin.kernels.face_step`; the
        ProxSuite QPs of :meth:`solve` when that cannot be decided); the samples in between
        start on the straight line between two predictions in joint space (inside the box, which
        is convex). The predictions are only warm starts: they are corrected for all samples at
        once as in :meth:`solve_batch` (measured on A: 21 predictor steps and 3 rounds instead of
        60 and 3; 10-25 % faster on A and B).
        From the first sample that the rounds do not finish on, the samples are solved one by one
        from the previous solution (not from where the rounds left that sample), so the results
        are those of sample-to-sample solves (measured: the same to 1e-8 rad on the figure-eight,
        Panda, UR5 and TALOS arm paths, and on the printed Eq. 24 figure without limits, where
        the arm folds past its base; finishing the unfinished sample from where the rounds left
        it had put it on another branch at twice the cost, and four later samples too).
        """
        y_des = np.asarray(y_des, dtype=float)
        count = len(y_des)
        first = self.solve(y_des[0], theta0)
        if progress is not None:
            progress(1, count)
        kin = self._kin
        n = self.robot.nq
        out_theta, out_res = np.empty((count, n)), np.empty(count)
        out_iters, out_codes = np.empty(count, dtype=int), np.zeros(count, dtype=np.int8)
        out_theta[0], out_res[0], out_iters[0], out_codes[0] = (
            first.theta,
            first.residual,
            first.iterations,
            _STATUS_CODES[first.status],
        )
        bad, sequential = 1, True
        if count > 1 and kin.has_hessian and first.status == CONVERGED:
            sequential = False
            pred, mult, iters = self._predict_path(y_des, first.theta)
            rest = self._solve_rounds(y_des[1:], pred, iters, mult, progress, 1, finish=False)
            out_theta[1:], out_res[1:], out_iters[1:], out_codes[1:] = rest[:4]
            # after a sample the rounds did not finish, the warm starts of a sample-to-sample
            # pass differ from the predictions: from there on, the samples are solved one by one
            # from the previous solution (not from where the rounds left them: that can be
            # another branch of the solutions)
            open_ = np.flatnonzero(out_codes != _STATUS_CODES[CONVERGED])
            bad = int(open_[0]) if open_.size else count
            reported = 1 + int(np.count_nonzero(rest[3] == _STATUS_CODES[CONVERGED]))
        for j in range(bad, count):
            res = self.solve(y_des[j], out_theta[j - 1])
            out_theta[j], out_res[j], out_iters[j], out_codes[j] = (
                res.theta,
                res.residual,
                res.iterations,
                _STATUS_CODES[res.status],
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
            self._last_kin = (out_theta.copy(), value, jac, j6, valid)
        return self._batch(out_theta, out_res, out_iters, out_codes)

    def _predict_path(self, y_des: np.ndarray, theta: np.ndarray):
        """The predictions of :meth:`solve_path` for samples ``1..N-1`` from sample 0's solution
        ``theta``: ``(theta (N-1, nq), multipliers (N-1, dim), iterations spent (N-1,))``."""
        count = len(y_des)
        kin = self._kin
        lower, upper = self.robot.lower, self.robot.upper
        target = kin.target(y_des[0])
        r, jac, j6 = kin.residual(theta, target)
        grad = self._two_w * (theta - self.theta_rest)
        lam = kernels.ls_multipliers(grad[None], jac[None])[0][0]  # 0 where J J^T is singular
        # the predictor runs on every _PATH_STRIDE-th sample (and the last); the samples between
        # two predictions start from the straight line between them in joint space (inside the box)
        coarse = list(range(0, count, _PATH_STRIDE))
        if coarse[-1] != count - 1:
            coarse.append(count - 1)
        pred = np.empty((count, self.robot.nq))
        mult = np.empty((count, len(r)))
        pred[0], mult[0] = theta, lam
        two_w, rest, hess0, trust = self._two_w, self.theta_rest, self._hess0, self.trust
        q_map, strict, n = kin.q_map, kin.strict_upper, self.robot.nq
        for j in coarse[1:]:
            r, jac, j6 = kin.residual(theta, kin.target(y_des[j]))
            # the SQP step's KKT system in compiled code (a warm start only: the rounds below
            # solve every sample's QPs with ProxSuite); when it cannot tell, ProxSuite's QPs.
            # No second-order corrections here (measured on A: the path 2.0 -> 3.4 ms, samples
            # needing 5-6 iterations: steps from a prediction, not from a solution)
            out = np.empty(n + len(r))
            found, hess, grad = kernels.path_step(
                hess0,
                q_map,
                strict,
                two_w,
                rest,
                j6,
                lam,
                jac,
                r,
                theta,
                lower,
                upper,
                trust,
                _SNAP,
                _PUSH_TOL,
                out,
            )
            if found:
                theta, lam = out[:n], out[n:]
            else:
                found, found_y, _ = self._sqp_step(hess, grad, jac, r, theta, self._on_bounds(theta))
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

    def _solve_rounds(self, y_des, theta, iters, mult, progress, done, known=None, finish=True, restart=None):
        """Batched SQP rounds from ``theta`` (N, nq) (modified in place); see :meth:`solve_batch`.

        ``iters``: iterations already spent per sample; ``mult``: multiplier estimates (N, dim)
        or ``None`` (least-squares multipliers at the start); ``done``: samples already reported
        to ``progress`` (whose total is ``done + N``); ``known``: ``(r, J, J6)`` at ``theta``, or
        ``None`` (Pinocchio). The samples are taken in chunks of :data:`_CHUNK`, so the cost grows
        linearly with N. Returns ``(theta, residual, iterations, status code)`` and, for vector
        tasks, the kinematics at the solutions ``(task value, J, J6, valid)`` (else ``None``s).
        The samples the rounds do not finish are solved by :meth:`solve` from ``restart[j]``
        (their own starts; default: where the rounds left them), or, with ``finish=False``, left
        with code 0 (``theta`` where the rounds stopped, residual NaN).
        """
        count = len(y_des)
        total = done + count
        out = (np.empty_like(theta), np.empty(count), iters, np.zeros(count, dtype=np.int8))
        n, m = theta.shape[1], self.task.dim
        if self._kin.cacheable:
            out += (np.empty((count, m)), np.empty((count, m, n)), np.empty((count, 6, n)))
            out += (np.zeros(count, dtype=bool),)
        else:
            out += (None, None, None, None)
        if self._kin.has_hessian and count > 1:
            for first in range(0, count, _CHUNK):
                chunk = slice(first, min(first + _CHUNK, count))
                done = self._rounds(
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
            res = self.solve(y_des[j], origin[j])
            out_theta[j], out_res[j], out_codes[j] = res.theta, res.residual, _STATUS_CODES[res.status]
            iters[j] += res.iterations
            done += 1
            if progress is not None:
                progress(done, total)
        return out

    def _rounds(self, y_des, theta, iters, mult, out, offset, progress, counts, known=None):
        """SQP rounds on one chunk; converged samples go to row ``offset + j`` of the arrays
        ``out = (theta, residual, iterations, status code)`` (code 1), the others are left with
        code 0 (with ``theta`` and ``iters`` where the batch stopped), and, for vector tasks, the
        kinematics at the converged solutions (``out[4:]``). ``known``: ``(r, J, J6)`` at
        ``theta`` or ``None``. Returns the number of samples reported to ``progress`` so far."""
        done, total = counts
        kin = self._kin
        lower, upper = self.robot.lower, self.robot.upper
        rest, two_w, hess0 = self.theta_rest, self._two_w, self._hess0
        targets = kin.targets(y_des)
        r, jac, j6 = kin.residuals(theta, targets) if known is None else known
        res = np.sqrt(np.einsum("ij,ij->i", r, r))
        far = res > self.sqp_switch
        if far.any():
            lost = self._ls_rounds(theta, iters, targets, r, jac, j6, res)
            idx = np.flatnonzero(~lost & (res <= self.sqp_switch))  # the open samples: arrays below
            if idx.size == 0:
                return done
            if mult is not None:
                known = ~(res > self.sqp_switch)[idx]  # multipliers are stale after least-squares steps
                mult = mult[idx] if known.all() else None
            th, r, jac, j6, targets = theta[idx], r[idx], jac[idx], j6[idx], _take(targets, idx)
        else:  # every sample starts in the SQP phase (th is never modified in place)
            idx, th = np.arange(len(theta)), theta.copy()
        grad = two_w * (th - rest)
        if mult is None:  # least-squares multipliers: grad + J^T lam = 0
            lam, regular = kernels.ls_multipliers(grad, jac)
            if not regular.all():
                return done  # a singular J in the chunk: its samples are finished one by one
        else:
            lam = mult
        hess = kin.curvature_many(j6, lam, hess0)
        keep = kernels.convex_on_null_space(hess, jac)
        trust, tol, step_tol, kkt_tol, switch = (
            self.trust,
            self.tol,
            self.step_tol,
            self.kkt_tol,
            self.sqp_switch,
        )
        q_map, strict = kin.q_map, kin.strict_upper
        for _ in range(_BATCH_ROUNDS):
            if not keep.all():
                sel = np.flatnonzero(keep)
                idx, th, r, jac, j6, grad, hess = (a[sel] for a in (idx, th, r, jac, j6, grad, hess))
                targets = _take(targets, sel)
            if idx.size == 0:
                break
            # the QP with the joints on (within _SNAP of) a bound held there, as one sparse QP
            k = len(idx)
            blocks = self._sparse(k)
            h, g, a, b = blocks.buffers(k)
            c = np.empty_like(grad)
            at_lower, at_upper = kernels.round_blocks(
                hess, grad, jac, r, th, lower, upper, _SNAP, h, g, a, b, c
            )
            x, y = blocks.solve(h, g, a, b)
            y = y[:k]
            x, new, ok = kernels.accept_steps(
                x,
                c,
                hess,
                grad,
                jac,
                r,
                th,
                y,
                at_lower,
                at_upper,
                lower,
                upper,
                trust,
                blocks.solved,
                _PUSH_TOL,
            )
            if not ok.all():  # the active set changes: retry those samples (rare after round 1)
                # the joints the step pushed out held too ...
                bad = np.flatnonzero(~ok)
                # ... and the held joints whose bound multiplier pulls them off the bound released
                *guess, face = kernels.face_guesses(
                    hess, grad, jac, th, x, y, at_lower, at_upper, lower, upper, self.trust, _PUSH_TOL, bad
                )
                if face.any():
                    bad, guess = bad[face], (guess[0][face], guess[1][face])
                    hb, gb, jb, rb, tb = hess[bad], grad[bad], jac[bad], r[bad], th[bad]
                    xb, yb, solved = self._block_steps(hb, gb, jb, rb, guess, tb)
                    good = self._blocks_ok(hb, gb, jb, rb, tb, xb, yb, guess, solved)
                    good_idx = bad[good]
                    x[good_idx], y[good_idx], new[good_idx], ok[good_idx] = (
                        xb[good],
                        yb[good],
                        tb[good] + xb[good],
                        True,
                    )
                if not ok.all():  # still open: those samples' boxed QPs, again as one
                    bad = np.flatnonzero(~ok)
                    xb, yb, good = self._boxed_steps(hess[bad], grad[bad], jac[bad], r[bad], th[bad])
                    good_idx = bad[good]
                    x[good_idx], y[good_idx], new[good_idx], ok[good_idx] = (
                        xb[good],
                        yb[good],
                        th[good_idx] + xb[good],
                        True,
                    )
                for j in np.flatnonzero(~ok):  # still open: that sample's step alone
                    held_j = (at_lower[j], at_upper[j]) if at_lower[j].any() or at_upper[j].any() else None
                    step, mult, _ = self._sqp_step(hess[j], grad[j], jac[j], r[j], th[j], held_j)
                    if step is not None:
                        x[j], y[j], new[j], ok[j] = step, mult, th[j] + step, True
                if not ok.all():
                    idx, th, new, x, y, jac, j6, targets = (
                        idx[ok],
                        th[ok],
                        new[ok],
                        x[ok],
                        y[ok],
                        jac[ok],
                        j6[ok],
                        _take(targets, np.flatnonzero(ok)),
                    )
                    if idx.size == 0:
                        break
            th = kernels.advance(new, lower, upper, idx, theta, iters)
            r, jac, j6 = kin.residuals(th, targets)
            conv, keep, hess, res, grad = kernels.round_end(
                th,
                r,
                jac,
                j6,
                y,
                x,
                rest,
                two_w,
                lower,
                upper,
                tol,
                step_tol,
                kkt_tol,
                switch,
                hess0,
                q_map,
                strict,
            )
            if conv.any():
                rows = idx[conv] + offset
                out[0][rows], out[1][rows], out[3][rows] = th[conv], res[conv], _STATUS_CODES[CONVERGED]
                if out[4] is not None:
                    out[4][rows], out[5][rows], out[6][rows] = r[conv] + targets[conv], jac[conv], j6[conv]
                    out[7][rows] = True
                done += len(rows)
                if progress is not None:
                    progress(done, total)
            if not keep.any():  # open: not converged, ||r|| <= sqp_switch, Hessian convex on null(J)
                break
        return done

    def _ls_rounds(self, theta, iters, targets, r, jac, j6, res):
        """A least-squares phase for the samples of a batch with ``||r|| > sqp_switch``:
        Levenberg-Marquardt (Gauss-Newton) steps ``(J^T J + lambda I) d = -J^T r`` as one sparse
        QP when they stay inside the box and the trust box (else that sample's boxed step of
        :meth:`_solve_ls`), accepted when the residual decreases; :meth:`solve`'s own phase adds
        the Newton curvature where convex. Updates the arrays in place; returns the mask of
        samples left to :meth:`solve` (no decrease)."""
        lost = np.zeros(len(theta), dtype=bool)
        lam = np.full(len(theta), 1e-4)
        lower, upper, n, m = self.robot.lower, self.robot.upper, self.robot.nq, self.task.dim
        for _ in range(_BATCH_ROUNDS):
            far = np.flatnonzero(~lost & (res > self.sqp_switch))
            if far.size == 0:
                break
            jf, rf = jac[far], r[far]
            hess = jf.transpose(0, 2, 1) @ jf + (lam[far] + self.damping)[:, None, None] * self._eye
            grad = np.einsum("kij,ki->kj", jf, rf)
            x, _, _ = self._block_steps(
                hess, grad, np.zeros((far.size, m, n)), np.zeros((far.size, m)), None, None
            )
            new = theta[far] + x
            ok = (
                (
                    np.abs(np.einsum("kij,kj->ki", hess, x) + grad).max(axis=1)
                    <= 1e-8 * (1.0 + np.abs(grad).max(axis=1))
                )
                & (np.abs(x).max(axis=1) <= self.trust)
                & (new >= lower).all(axis=1)
                & (new <= upper).all(axis=1)
            )
            for j in np.flatnonzero(~ok):  # the box matters: that sample's boxed step alone
                k = far[j]
                lo, hi = self._box(theta[k])
                d = self._solve_ls(jac[k], r[k], lam[k], lo, hi)
                new[j] = np.minimum(np.maximum(theta[k] + d, lower), upper)
            r_new, jac_new, j6_new = self._kin.residuals(new, _take(targets, far))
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
            lam[far] = np.maximum(lam[far] / 3.0, _LM_MIN)
        return lost

    def _blocks_ok(self, hess, grad, jac, r, theta, x, y, held, solved=False) -> np.ndarray:
        """(k,) mask of the steps ``x`` (multipliers ``y``) from :meth:`_block_steps` that solve
        their sample's boxed QP: ``J x = -r``, inside the joint and trust box, ``H x + g + J^T y``
        zero on the free joints and pushing every held joint inwards (the KKT conditions, with the
        original ``H, g, J``).

        ``solved``: ProxSuite reported ``PROXQP_SOLVED`` for the whole sparse QP. With
        ``eps_abs = 1e-12``, ``eps_rel = 0`` and no preconditioner that status means the unscaled
        residuals ``||A x - b||_inf`` and ``||H x + g + A^T y||_inf`` of the block-diagonal QP are
        <= 1e-12, i.e. in every block ``|J x + r| <= 1e-12`` and the free joints' ``|H x + g + J^T y|
        <= 1e-12`` (the held joints' rows of :meth:`_block_steps` only move the terms of their
        fixed steps to the right-hand side), below the thresholds tested here (1e-9 and 1e-8
        relative): those two tests are then skipped, the box and the held joints' signs are not."""
        if held is None:
            held = (np.zeros(x.shape, dtype=bool),) * 2
        lower, upper = self.robot.lower, self.robot.upper
        return kernels.blocks_ok(
            hess, grad, jac, r, theta, x, y, *held, lower, upper, self.trust, bool(solved), _PUSH_TOL
        )

    def _boxes(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_box` of every row of ``theta`` (k, nq)."""
        lo = np.maximum(self._lower - theta, -self.trust)
        hi = np.minimum(self._upper - theta, self.trust)
        return np.minimum(lo, 0.0), np.maximum(hi, 0.0)

    def _boxed_steps(self, hess, grad, jac, r, theta):
        """The boxed SQP QPs of :meth:`_sqp_step` (joint bounds and trust box) of ``k`` samples as
        one ProxSuite sparse QP: ``(x (k, nq), y (k, dim), ok (k,))``, ``ok`` where the block's
        KKT conditions hold with the original ``H, g, J``: ``J x = -r``, ``lo <= x <= hi`` and
        ``s = H x + g + J^T y`` zero on the free joints, ``>= 0`` on those at their lower limit,
        ``<= 0`` at the upper one (the box multipliers), so that ``x`` is the boxed QP's
        minimiser (the QP is convex on the feasible set)."""
        k, n = grad.shape
        blocks = self._sparse(k, box=True)
        lo, hi = self._boxes(theta)
        h, g, a, b = blocks.buffers(k)
        h[:k], g[:k], a[:k] = hess, grad, jac
        b[:k] = -r
        blo, bhi = blocks.box_buffers(k)
        blo[:k], bhi[:k] = lo, hi
        x, y, _ = blocks.solve(h, g, a, b, blo, bhi)
        x, y = x[:k], y[:k]
        x = np.minimum(np.maximum(x, lo), hi)
        at_lo, at_hi = x - lo <= _SNAP_QP, hi - x <= _SNAP_QP
        x = np.where(at_lo, lo, np.where(at_hi, hi, x))
        stat = np.einsum("kij,kj->ki", hess, x) + grad + np.einsum("kij,ki->kj", jac, y)
        r_lin = np.einsum("kij,kj->ki", jac, x) + r
        scale = 1e-8 * (1.0 + np.abs(grad).max(axis=1))
        free = ~(at_lo | at_hi)
        ok = (
            (np.abs(r_lin).max(axis=1) <= 1e-9 * np.maximum(1.0, np.abs(r).max(axis=1)))
            & (np.where(free, np.abs(stat), 0.0).max(axis=1) <= scale)
            & ~((at_lo & (stat < -_PUSH_TOL)) | (at_hi & (stat > _PUSH_TOL))).any(axis=1)
            & np.isfinite(x).all(axis=1)
        )
        return x, y, ok

    def _sparse(self, k: int, box: bool = False) -> _SparseBlocks:
        """The sparse block QP for ``k`` samples (a power-of-two number of blocks, the rest trivial)."""
        size = 4
        while size < k:
            size *= 2
        blocks = self._blocks.get((size, box))
        if blocks is None:
            blocks = self._blocks[(size, box)] = _SparseBlocks(size, self.robot.nq, self.task.dim, box)
        return blocks

    def _block_steps(self, hess, grad, jac, r, held, theta):
        """The SQP steps ``x`` (k, nq) and multipliers ``y`` (k, dim) of ``k`` samples from one
        ProxSuite sparse QP; ``held``: ``(at_lower, at_upper)`` (k, nq) masks of joints held on
        that bound (as in :meth:`_face_step`; ``theta`` (k, nq) the iterates), or ``None``. The
        QP has a power-of-two number of blocks (the rest trivial): a handful of sizes are built."""
        k = len(grad)
        blocks = self._sparse(k)
        h, g, a, b = blocks.buffers(k)
        if held is None:
            h[:k], g[:k], a[:k] = hess, grad, jac
            b[:k] = -r
            x, y = blocks.solve(h, g, a, b)
            return x[:k], y[:k], blocks.solved
        at_lower, at_upper = held
        c = np.empty_like(grad)
        kernels.held_blocks(
            hess, grad, jac, r, theta, self.robot.lower, self.robot.upper, at_lower, at_upper, h, g, a, b, c
        )
        x, y = blocks.solve(h, g, a, b)
        return np.where(at_lower | at_upper, c, x[:k]), y[:k], blocks.solved

    def _batch(self, theta, res, iterations, codes) -> IKBatch:
        """The :class:`IKBatch` of the rows of ``theta`` (N, nq), built at once."""
        lower, upper = self.robot.lower, self.robot.upper
        if not ((theta >= lower).all() and (theta <= upper).all()):  # pragma: no cover
            raise AssertionError("IK produced joints outside the bounds")  # every iterate is projected
        dev = theta - self.theta_rest
        return IKBatch(
            theta,
            (CONVERGED,) * len(codes)
            if (codes == _STATUS_CODES[CONVERGED]).all()
            else tuple(_STATUS_NAMES[c] for c in codes.tolist()),
            res,
            np.asarray(iterations, dtype=int),
            np.minimum(theta - lower, upper - theta) <= self.active_tol,
            (dev * dev) @ self.weights,
        )

    def _result(self, theta: np.ndarray, status: str, res: float, iterations: int) -> IKResult:
        lower, upper = self.robot.lower, self.robot.upper
        if not ((theta >= lower).all() and (theta <= upper).all()):  # pragma: no cover
            raise AssertionError("IK produced joints outside the bounds")  # every iterate is projected
        near = np.minimum(theta - lower, upper - theta) <= self.active_tol
        active = tuple(np.flatnonzero(near).tolist()) if near.any() else ()
        dev = theta - self.theta_rest
        return IKResult(theta, status, res, iterations, active, float(self.weights @ (dev * dev)))


def _positive_definite(mat: np.ndarray) -> bool:
    """Whether the symmetric ``mat`` has a Cholesky factorisation."""
    try:
        np.linalg.cholesky(mat)
    except np.linalg.LinAlgError:
        return False
    return True


def _take(items, index):
    """``items[index]`` for an array or a list."""
    return items[index] if isinstance(items, np.ndarray) else [items[k] for k in index]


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
    """Compile the solver's numba kernels (:mod:`ilc_pin.kernels`), or load them from numba's
    cache: a short path, a batch and single solves on the bundled planar 4-link arm. The first
    call after installation compiles (about 10 s on a 2-core machine); later processes load the
    machine code in well under a second. Called by ``scripts/_env.sh`` after installing."""
    from .bundled import bundled_urdf
    from .robot import load_robot
    from .task import PlanarTask
    from .trajectory import figure_eight

    robot = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    solver = IKSolver(robot, PlanarTask())
    path = figure_eight(n_intervals=12)
    first = solver.solve_path(path)
    solver.solve_batch(path[::-1], first.theta)
    solver.solve(path[0] + 5.0)  # out of reach: the least-squares phase
