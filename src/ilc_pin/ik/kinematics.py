"""The residual ``r(theta)`` of each task, its Jacobian and the exact curvature of the Lagrangian.

For the built-in tasks the Hessian term ``sum_i lambda_i Hess(r_i)`` of the SQP (and
``sum_i r_i Hess(r_i)`` of the least-squares phase) comes from the frame Jacobian alone:
``mask(J6^T Q(lambda) J6)`` for a 6x6 matrix ``Q`` linear in the multipliers (exact for the
position tasks at any residual, for the pose task at ``r = 0``). Other
:class:`~ilc_pin.task.Task` subclasses are evaluated through their own ``residual`` and get no
curvature term (the SQP then uses BFGS). :func:`make_kinematics` picks the evaluator.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..robot import Robot
from ..task import PoseTask, Task, _VectorTask, pose_to_se3
from .kernels import active, lagrangian_hessians, single

__all__ = ["PoseKinematics", "TaskKinematics", "VectorKinematics", "make_kinematics"]

_LWA, _LOCAL = pin.LOCAL_WORLD_ALIGNED, pin.LOCAL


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


class VectorKinematics:
    """Residual ``p[rows](q) - y``, its Jacobian and the exact Lagrangian curvature term."""

    has_hessian = True
    curvature_exact = True  # curvature() is sum lam_i Hess(r_i) at any residual
    cacheable = True  # r = value - target: the kinematics at theta serve any later target
    corrections = 2  # second-order corrections of a batch's predictor (kernels.predict_steps)
    q_tables = _VECTOR_Q
    strict_upper = False  # M = J6^T Q J6: its upper triangle, mirrored (lagrangian_hessians)

    def __init__(self, robot: Robot, dim: int):
        self.model, self.data, self.frame = robot.model, robot.data, robot.frame_id
        self.dim = dim
        n = robot.nq
        self._j6_shape = (6, n)  # Pinocchio returns a (6,) vector for a single joint
        self._single_joint = n == 1
        self._rows = None if dim == 3 else slice(0, dim)  # the task's rows of the tool position
        self._zero = np.zeros((n, n))
        # Q.flat as a linear map of the multipliers: Q.flat = lambda @ q_map (one entry per column)
        idx, src, sgn = self.q_tables
        used = src < dim
        self.q_map = np.zeros((dim, 36))
        self.q_map[src[used], idx[used]] = sgn[used]
        self._select = single.symmetric_selection(n)

    def target(self, y_des):
        return np.asarray(y_des, dtype=float)

    def residual(self, q, target):
        """``(r (dim,), J (dim, nq), J6 (6, nq) LOCAL_WORLD_ALIGNED)`` at ``q``."""
        model, data, frame = self.model, self.data, self.frame
        pin.computeJointJacobians(model, data, q)
        pos = pin.updateFramePlacement(model, data, frame).translation
        j6 = pin.getFrameJacobian(model, data, frame, _LWA)
        if self._single_joint:
            j6 = j6.reshape(self._j6_shape)
        if self._rows is None:
            return pos - target, j6[:3], j6
        return pos[self._rows] - target, j6[self._rows], j6

    def curvature(self, j6, lam):
        """``sum_i lam_i Hess(r_i)``, shape (nq, nq) (by the compiled kernel once it is active, else
        by its one-sample numpy form: :mod:`~ilc_pin.ik.kernels.single`)."""
        lam = np.asarray(lam, dtype=float)
        if active():
            return self.curvature_many(j6[None], lam[None])[0]
        return single.curvature(j6, lam, self.q_map, self.strict_upper, self._select)

    def hessian(self, base, j6, lam):
        """``base + curvature(j6, lam)`` (nq, nq), ``base`` the cost Hessian ``2 W + mu I`` and
        ``lam`` (dim,) float multipliers: the exact Hessian of the Lagrangian of one sample."""
        if active():
            return base + self.curvature(j6, lam)
        return single.hessian(base, j6, lam, self.q_map, self.strict_upper, self._select)

    def curvature_many(self, j6, lam, base=None):
        """``base + curvature`` of ``k`` samples at once: ``j6`` (k, 6, nq), ``lam`` (k, dim),
        ``base`` (nq, nq) (default 0) -> (k, nq, nq); ``J6^T Q(lam) J6`` symmetrised
        (:func:`ilc_pin.lagrangian_hessians`)."""
        n = j6.shape[2]
        out = np.empty((len(lam), n, n))
        base = self._zero if base is None else base
        return lagrangian_hessians(base, j6, lam, self.q_map, self.strict_upper, out)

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
        j6 = np.array(j6s).reshape(len(j6s), *self._j6_shape)
        return np.array(pos)[:, : self.dim] - targets, j6[:, : self.dim], j6


class PoseKinematics(VectorKinematics):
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
        j6 = pin.getFrameJacobian(model, data, frame, _LOCAL)
        if self._single_joint:
            j6 = j6.reshape(self._j6_shape)
        return pin.log6(delta).vector, pin.Jlog6(delta).dot(j6), j6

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
        j6 = np.array(j6s).reshape(len(j6s), *self._j6_shape)
        return np.array(rs), np.array(jlogs) @ j6, j6


class TaskKinematics:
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


def make_kinematics(robot: Robot, task: Task):
    """The fastest exact residual evaluator for ``task`` (the task's own one for custom tasks)."""
    if isinstance(task, _VectorTask) and type(task).residual is _VectorTask.residual:
        return VectorKinematics(robot, task.dim)
    if isinstance(task, PoseTask) and type(task).residual is PoseTask.residual:
        return PoseKinematics(robot)
    return TaskKinematics(robot, task)
