"""Task spaces: what part of the tool pose is tracked, how errors and corrections are formed.

Three tasks, one interface:

========  ==========================  =====  ================================================
name      sample coordinates          dim    error ``e = y_ref (-) y``
========  ==========================  =====  ================================================
xy        ``(x, y)`` [m]              2      ``y_ref - y``
position  ``(x, y, z)`` [m]           3      ``y_ref - y``
pose      ``(x, y, z, qx, qy, qz, qw)``  6      ``log6(T_y^-1 T_ref)`` (twist in the tool frame)
========  ==========================  =====  ================================================

The learning correction is ``y_des (+) gamma e``: a plain sum for the vector tasks and
``T_des Exp6(gamma e)`` on SE(3) for the pose task (never on raw matrix entries).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .errors import InvalidTask
from .robot import Robot

__all__ = [
    "PLANE_AXES",
    "PlanarTask",
    "PoseTask",
    "PositionTask",
    "RANK_TOL",
    "SINGULAR",
    "TASK_NAMES",
    "Task",
    "TaskFit",
    "WELL_CONDITIONED",
    "chain_text",
    "conditioning",
    "fitting_advice",
    "fitting_task",
    "generic_rank",
    "make_task",
    "motion_deficit",
    "pose_to_se3",
    "se3_to_pose",
]

TASK_NAMES = ("xy", "position", "pose")

PLANE_AXES = {"z": (0, 1), "y": (2, 0), "x": (1, 2)}
"""The world axes ``(u, v)`` of the plane normal to each ``--normal`` (a circle runs
``u`` then ``v``)."""

RANK_TOL = 1e-4
"""Singular values below ``RANK_TOL * sigma_max`` are not motions (:func:`generic_rank`,
:func:`motion_deficit`): a URDF's rounded ``rpy`` (borinot_flying_arm_2's axes are 7e-6 rad off
world y) tilts a planar chain's plane by that much, which is no third direction. Of the 577
chain ends of example-robot-data 6.0.0 (:func:`~ilc_pin.robot.chain_ends` of its 66 loadable
files), that one alone ranks otherwise than with 1e-6; 1e-3 would take a real direction from five
iCub frames near the torso (chest, torso, imu: 1e-4 < sigma_3 / sigma_1 < 1e-3)."""


class Task(ABC):
    """A task space. Subclasses supply the measurement, the IK residual and the group maps."""

    name: str
    dim: int  # dimension of errors and corrections (tangent space)
    columns: tuple[str, ...]  # coordinate names of one sample (CSV header)

    @property
    def size(self) -> int:
        """Number of stored coordinates of one sample (2, 3 or 7)."""
        return len(self.columns)

    @abstractmethod
    def measure(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        """Task coordinates of the tool at ``q``: shape (size,)."""

    @abstractmethod
    def residual(self, robot: Robot, q: np.ndarray, y_des: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """IK residual ``r(q) = F(q) (-) y_des``, shape (dim,), and ``dr/dq``, shape (dim, nq)."""

    @abstractmethod
    def error(self, y_ref: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Tracking error ``y_ref (-) y`` of one sample: shape (dim,)."""

    @abstractmethod
    def correct(self, y_des: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Corrected sample ``y_des (+) step`` (``step = gamma e``, shape (dim,))."""

    def errors(self, y_ref: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Row-wise :meth:`error` of (N, size) arrays: shape (N, dim)."""
        return np.array([self.error(a, b) for a, b in zip(y_ref, y, strict=True)]).reshape(len(y), self.dim)

    def validate(self, samples: np.ndarray) -> np.ndarray:
        """Check that ``samples`` is (N, size) and normalise it (unit quaternions for poses)."""
        arr = np.asarray(samples, dtype=float)
        if arr.ndim == 1:
            arr = arr.reshape(1, -1)
        if arr.ndim != 2 or arr.shape[1] != self.size:
            raise InvalidTask(
                f"task {self.name!r} needs samples with {self.size} columns "
                f"({', '.join(self.columns)}), got shape {arr.shape}"
            )
        return arr


class _VectorTask(Task):
    """Translation-only tasks: a selection of the world position of the tool."""

    rows: slice

    def measure(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return robot.placement(q).translation[self.rows].copy()

    def residual(self, robot: Robot, q: np.ndarray, y_des: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        placement, jac = robot.placement_and_jacobian(q, pin.LOCAL_WORLD_ALIGNED)
        return placement.translation[self.rows] - y_des, jac[self.rows]

    def error(self, y_ref: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.asarray(y_ref, float) - np.asarray(y, float)

    def correct(self, y_des: np.ndarray, step: np.ndarray) -> np.ndarray:
        return np.asarray(y_des, float) + step

    def errors(self, y_ref: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.asarray(y_ref, float) - np.asarray(y, float)


class PlanarTask(_VectorTask):
    """Planar ``(x, y)`` position of the tool in the world frame [m] (the paper's task)."""

    name = "xy"
    dim = 2
    columns = ("x", "y")
    rows = slice(0, 2)


class PositionTask(_VectorTask):
    """3-D position of the tool in the world frame [m]."""

    name = "position"
    dim = 3
    columns = ("x", "y", "z")
    rows = slice(0, 3)


def pose_to_se3(sample: np.ndarray) -> pin.SE3:
    """``(x, y, z, qx, qy, qz, qw)`` -> ``pin.SE3`` (the quaternion is normalised)."""
    quat = pin.Quaternion(float(sample[6]), float(sample[3]), float(sample[4]), float(sample[5]))
    quat.normalize()
    return pin.SE3(quat.matrix(), np.asarray(sample[:3], dtype=float))


def se3_to_pose(transform: pin.SE3) -> np.ndarray:
    """``pin.SE3`` -> ``(x, y, z, qx, qy, qz, qw)`` with ``qw >= 0``."""
    quat = pin.Quaternion(transform.rotation).coeffs()  # (x, y, z, w)
    if quat[3] < 0:
        quat = -quat
    return np.concatenate([transform.translation, quat])


class PoseTask(Task):
    """Full tool pose on SE(3): errors by the log map, corrections by the exponential map.

    IK residual ``r(q) = log6(T_des^-1 T(q))`` with ``dr/dq = Jlog6(r) J_tool(q)`` (``J_tool``
    in the LOCAL frame); tracking error ``e = log6(T_y^-1 T_ref)``; correction
    ``T_des <- T_des Exp6(gamma e)``. Twists are ``(v [m], omega [rad])``.
    """

    name = "pose"
    dim = 6
    columns = ("x", "y", "z", "qx", "qy", "qz", "qw")

    def measure(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return se3_to_pose(robot.placement(q))

    def residual(self, robot: Robot, q: np.ndarray, y_des: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        placement, jac = robot.placement_and_jacobian(q, pin.LOCAL)
        target = y_des if isinstance(y_des, pin.SE3) else pose_to_se3(y_des)
        delta = target.actInv(placement)
        r = pin.log6(delta).vector
        return r, pin.Jlog6(delta) @ jac

    def error(self, y_ref: np.ndarray, y: np.ndarray) -> np.ndarray:
        return pin.log6(pose_to_se3(y).actInv(pose_to_se3(y_ref))).vector

    def correct(self, y_des: np.ndarray, step: np.ndarray) -> np.ndarray:
        return se3_to_pose(pose_to_se3(y_des) * pin.exp6(np.asarray(step, float)))

    def validate(self, samples: np.ndarray) -> np.ndarray:
        arr = super().validate(samples).copy()
        norms = np.linalg.norm(arr[:, 3:], axis=1)
        if np.any(norms < 1e-9) or not np.all(np.isfinite(norms)):
            raise InvalidTask("pose samples need a non-zero, finite quaternion (qx, qy, qz, qw)")
        arr[:, 3:] /= norms[:, None]
        return arr


def make_task(name: str) -> Task:
    """The task called ``name`` (``'xy'``, ``'position'`` or ``'pose'``)."""
    tasks = {"xy": PlanarTask, "position": PositionTask, "pose": PoseTask}
    if name not in tasks:
        raise InvalidTask(f"unknown task {name!r}; choose one of {', '.join(TASK_NAMES)}")
    return tasks[name]()


def motion_deficit(task: Task, robot: Robot, q: np.ndarray, targets: np.ndarray) -> tuple[int, float]:
    """What the arm at ``q`` cannot do of what ``targets`` (N, size) ask, to first order:
    ``(rank of the task Jacobian J at q, max_j ||(I - J J^+) r_j|| / ||r_j||)`` with ``r_j`` the
    task residual of target ``j`` at ``q`` (the share of each displacement outside the motions the
    joints give; 0 when every target is reachable by a first-order step). ``J`` has the columns of
    the joints that can move (not :attr:`Robot.frozen`); rank tolerance :data:`RANK_TOL`
    ``sigma_max``."""
    q = np.asarray(q, dtype=float)
    _, jac = task.residual(robot, q, targets[0])
    jac = np.asarray(jac, dtype=float)[:, robot.lower < robot.upper]
    sigma = np.linalg.svd(jac, compute_uv=False) if jac.size else np.zeros(0)
    rank = _rank(sigma)
    proj = jac @ np.linalg.pinv(jac, rcond=RANK_TOL) if jac.size else np.zeros((task.dim, task.dim))
    worst = 0.0
    for target in targets:
        r = task.residual(robot, q, target)[0]
        size = float(np.linalg.norm(r))
        if size > 1e-12:
            worst = max(worst, float(np.linalg.norm(r - proj @ r)) / size)
    return rank, worst


class TaskFit(NamedTuple):
    """A built-in task a chain can do (:func:`fitting_task`), with the plane of its circle when
    that is not the default (``normal``: ``--normal``)."""

    task: str
    normal: str | None = None

    @property
    def flags(self) -> str:
        """The command-line flags: ``--task position --normal y``."""
        return f"--task {self.task}" + (f" --normal {self.normal}" if self.normal else "")

    def __str__(self) -> str:
        where = f" in the plane normal to {self.normal} (--normal {self.normal})" if self.normal else ""
        return f"the {self.task} task{where}"


PLANE_TOL = 1e-3
"""A chain moves the tool in a plane when both of its axes are inside the span of the position
Jacobian to this (relative) at every generic posture: rounding tilts it by far less."""


def fitting_task(task: Task, robot: Robot, normal: str | None = None) -> TaskFit | None:
    """A built-in task ``robot``'s chain can do instead of ``task``: the largest smaller one whose
    every direction the chain moves the tool in (its :func:`generic_rank` equals its dimension:
    ``position`` or ``xy`` for a pose, ``xy`` for a position), else the ``position`` task with a
    circle in a plane the chain moves the tool in at every posture (a planar chain whose plane
    is not xy: ``--normal y`` for one moving in xz; ``normal``, the one asked for, excluded);
    ``None`` when there is none (a single joint, a tool on its joint's axis, or a chain whose
    plane of motion turns with its posture and has no x-y motions: a turn about z, then a lift)."""
    for name in ("position", "xy"):
        candidate = make_task(name)
        if candidate.dim < task.dim and generic_rank(candidate, robot) >= candidate.dim:
            return TaskFit(name)
    if task.dim < 3:
        return None
    position = make_task("position")
    moving = robot.lower < robot.upper
    jacobians = []
    for q in _generic_postures(robot):
        jac = np.asarray(position.residual(robot, q, position.measure(robot, q))[1], dtype=float)[:, moving]
        jacobians.append(jac)
    for axis in ("z", "y", "x"):
        if axis == normal and task.name == "position":
            continue
        plane = np.eye(3)[:, list(PLANE_AXES[axis])]  # (3, 2)
        if all(_spans(jac, plane) for jac in jacobians):
            return TaskFit("position", axis)
    return None


def chain_text(robot: Robot) -> str:
    """``'4 joints'``, or ``'2 joints, joint1, joint2 frozen by lower = upper limits'``: the
    chain's joints as the refusals of a task that does not fit name them."""
    frozen = robot.frozen
    text = f"{robot.nq} joint{'s' * (robot.nq != 1)}"
    if frozen:
        text += f", {', '.join(frozen)} frozen by lower = upper limits"
    return text


def fitting_advice(task: Task, robot: Robot, normal: str | None = None) -> str:
    """What to do when ``task`` asks for motions the chain does not give: ``'use --task xy'`` (the
    :func:`fitting_task`), and for :attr:`Robot.frozen` joints ``'widen ... with --limits'`` (and
    ``--allow-wider-limits`` beyond the URDF's: limits given only narrow them otherwise); else a
    reference of one's own or another tool."""
    fit = fitting_task(task, robot, normal)
    advice = [f"use {fit.flags}"] if fit else []
    frozen = robot.frozen
    if frozen:
        whose = "its" if len(frozen) == 1 else "their"
        beyond = "(and --allow-wider-limits beyond the URDF's)"
        advice.append(f"widen {whose} limits with --limits {frozen[0]}=LO:HI {beyond}")
    if not advice:
        advice.append(
            "no built-in task fits it: give --reference FILE with samples along its motions, or another --ee"
        )
    return "; or ".join(advice)


def _spans(jac: np.ndarray, directions: np.ndarray) -> bool:
    """Whether every column of ``directions`` (unit vectors) is in the column space of ``jac`` to
    :data:`PLANE_TOL`."""
    if not jac.size:
        return False
    proj = jac @ np.linalg.pinv(jac, rcond=RANK_TOL)
    return bool(np.all(np.linalg.norm(directions - proj @ directions, axis=0) <= PLANE_TOL))


SINGULAR = 1e-4
"""A posture whose :func:`conditioning` is below this is at a singularity (``ilc-pin run`` warns):
a straight arm (0) is, the paper's start (1e-3 rad per joint: 5.7e-4 on its 4 m arm) is not."""

WELL_CONDITIONED = 0.05
"""The default start (``--start auto``) keeps the middle of the joint ranges when its
:func:`conditioning` is at least this: 1 rad of joint motion moves the tool by 5 % of the arm's
reach in its weakest direction (0.05 rad of tool rotation). A third of the least conditioned home
posture of the example robots (ur3, 0.145) and of the bundled arm6's middle (0.155); a planar arm
bent by 0.09 rad at every joint is at it."""


def _reach(robot: Robot) -> float:
    """The arm's size [m]: the length of the chain from its first joint to the tool (the distances
    between successive joint origins, at the neutral posture); 1 when the tool is on the axes."""
    model, data = robot.model, robot.data
    pin.framesForwardKinematics(model, data, robot.neutral())
    chain = [j for j in model.supports[model.frames[robot.frame_id].parentJoint] if j > 0]
    points = [data.oMi[j].translation for j in chain] + [data.oMf[robot.frame_id].translation]
    length = float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:], strict=False)))
    return length if length > 1e-9 else 1.0


def _scaled_singular_values(
    task: Task, robot: Robot, q: np.ndarray, reach: float, moving: np.ndarray | None = None
) -> np.ndarray:
    _, jac = task.residual(robot, q, task.measure(robot, q))
    jac = np.array(jac, dtype=float)
    jac[: min(task.dim, 3)] /= reach  # translation rows [m/rad] -> per unit of reach; rotation: rad/rad
    if moving is not None:
        jac = jac[:, moving]
    return np.linalg.svd(jac, compute_uv=False) if jac.size else np.zeros(0)


def _rank(sigma: np.ndarray) -> int:
    return int(np.count_nonzero(sigma > RANK_TOL * max(float(sigma[0]), 1e-12))) if sigma.size else 0


def conditioning(task: Task, robot: Robot, q: np.ndarray) -> float:
    """How far ``q`` is from a singularity of ``task``: the smallest singular value of the task
    Jacobian at ``q`` among the motions the arm has at all, with its translation rows divided by
    the arm's reach (dimensionless; 0 at a singularity).

    "The motions the arm has at all": the ``k`` largest singular values count, ``k`` the rank of
    the Jacobian at a generic posture (the largest at 8 postures spread inside the bounds,
    :func:`_generic_postures`; continuous joints in [-pi, pi]), so that a planar arm's missing z motion in the
    ``position`` task, or a task with more dimensions than joints, is not a singularity. Compare
    with :data:`SINGULAR` and :data:`WELL_CONDITIONED`."""
    q = np.asarray(q, dtype=float)
    reach = _reach(robot)
    sigma = _scaled_singular_values(task, robot, q, reach)
    rank = max(_rank(sigma), generic_rank(task, robot))
    return float(sigma[rank - 1]) if rank else 0.0


def _generic_postures(robot: Robot) -> list[np.ndarray]:
    """8 postures spread inside the bounds (continuous joints in [-pi, pi]; a joint bounded on one
    side only: 2 pi from that bound): the points ``u_k = frac(1/2 + k alpha)``, ``k = 1..8``, of the
    additive recurrence with ``alpha_j = phi^-(j+1)``, ``phi`` the real root of ``x^(n+1) = x + 1``
    (Roberts' low-discrepancy R-sequence: no two joints in step, fixed without a random draw)."""
    lo = np.where(
        np.isfinite(robot.lower),
        robot.lower,
        np.where(np.isfinite(robot.upper), robot.upper - 2 * np.pi, -np.pi),
    )
    hi = np.where(np.isfinite(robot.upper), robot.upper, lo + 2 * np.pi)
    n = len(lo)
    phi = 2.0 ** (1.0 / max(n, 1))  # above the root: r^n = 1 + 1/r < 2
    for _ in range(40):  # Newton on the convex x^(n+1) - x - 1: monotone from above
        phi -= (phi ** (n + 1) - phi - 1) / ((n + 1) * phi**n - 1)
    alpha = phi ** -np.arange(1.0, n + 1)
    return [lo + (hi - lo) * np.mod(0.5 + k * alpha, 1.0) for k in range(1, 9)]


def generic_rank(task: Task, robot: Robot) -> int:
    """How many independent tool motions of ``task`` the chain gives at all: the largest rank of
    the task Jacobian (tolerance :data:`RANK_TOL` ``sigma_max``, translation rows per unit of
    reach, the columns of the joints that can move: not :attr:`Robot.frozen`) at the 8 postures of
    :func:`_generic_postures`. Below ``task.dim`` for a 6-D pose on a 5-joint chain, or for a
    planar arm's position (no z)."""
    reach = _reach(robot)
    moving = robot.lower < robot.upper
    most, rank = min(task.dim, int(np.count_nonzero(moving))), 0
    for q in _generic_postures(robot):
        rank = max(rank, _rank(_scaled_singular_values(task, robot, q, reach, moving)))
        if rank >= most:  # no posture can give more
            break
    return rank
