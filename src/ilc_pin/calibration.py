"""Geometric calibration: what is wrong with the robot, identified from commanded joints and
measured tool poses (the trials of a learning run, or any recording).

Parameters, along the URDF chain from the root link to the tool frame (every joint on it, fixed
joints included: a tool offset is a fixed joint):

* ``x``, ``y``, ``z``: the translation of the joint's ``<origin>`` in its parent link's frame [m];
* ``zero``: for a revolute (or continuous) joint, its zero offset, a rotation of its origin about
  its own axis [rad] (the encoder offset: the largest error of real arms).

The model is Pinocchio's: a URDF joint's origin is recovered from the frames Pinocchio builds
(``O = P_L^-1 M`` with ``P_L`` the parent link's frame and ``M`` the joint's placement), and a
change ``dt`` of it moves the next element downstream (the next movable joint's placement, or
the tool frame) by the left translation ``R_L dt``. Derivatives are exact: Pinocchio's kinematic
regressor (``pin.computeFrameKinematicRegressor``: tool twist per local variation of each joint
placement) times those maps; ``tests/test_calibration.py`` checks them against finite
differences.

Estimation: residual ``r_j = F(theta_j; p) (-) y_j`` (position [m], or the pose's ``log6`` twist
[m, rad] with unit weights), nonlinear least squares (``scipy.optimize.least_squares`` with that
Jacobian) from the nominal ``p = 0``. **Identifiability**: the regressor ``A`` stacked over the
samples, its columns scaled to unit norm (``D``), ``A D = U S V^T``; a direction ``v_k`` is
determined when ``s_k > 1e-8 s_1`` (numerically) and its signal ``|u_k^T r_0|`` exceeds three times
the noise level (estimated from the residual of a first fit over the numerically determined
directions, with ``m - r`` degrees of freedom). Only those directions move (``p = D V_K z``); the
others, redundant parameters (a fixed joint's translation next to the following joint's) or ones
the trajectory does not excite, stay at the nominal, so a calibration from a short path does not
trade the data's noise for errors away from it. Standard errors ``sqrt(diag(sigma^2 D V_K S_K^-2
V_K^T D))``; a parameter counts as identified when its own direction lies in the determined span
(its estimate, the combination ``w = V_K V_K^T e_i`` in scaled coordinates, is at least 90 %
itself and less than 10 % any other parameter). A parameter that is not identified yet moved is
determined only together with others, those of its combination (a sum when they move the tool
alike); :func:`findings` reports what changed beyond its uncertainty in those terms.
Identification is to first order: the model's predictions are exact whatever the undetermined
directions hold, but an identified parameter can absorb a second-order effect of them (on arm6,
a 4 mrad zero offset of joint 2, which equals joint 3's x plus its zero offset, moves joint 3's
z by 0.45 (1 - cos 0.004) m).

Measurements: samples with a non-finite coordinate (an occluded marker, a blank cell) are left
out; after the fit, samples whose residual exceeds 5 robust standard deviations (median
absolute deviation) and 5 noise levels (:func:`outlier_mask`: noise-free data have none) are
left out as outliers and the fit is repeated once; both counts are reported.

The pieces are shared with :mod:`ilc_pin.campaign` (markers measured by a tracker in its own
frame): the frame's parameter twists (``_Model.twists``), the identifiability rule
(:func:`determine_directions`, :class:`Directions`), the noise level, the standard errors and the
outlier rule (:func:`outlier_mask`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from .errors import IlcPinError
from .robot import Robot
from .task import PoseTask, Task, _VectorTask

__all__ = [
    "Calibration",
    "CalibrationError",
    "Directions",
    "Finding",
    "MOVED",
    "Parameter",
    "RESOLUTION",
    "apply_changes",
    "calibrate",
    "chain_parameters",
    "determination",
    "determine_directions",
    "differences",
    "findings",
    "noise_level",
    "origin_changes",
    "outlier_mask",
]

_NUMERIC_RANK = 1e-8  # singular values below this share of the largest are numerical zeros
_SIGNIFICANCE = 3.0  # a direction moves when its signal exceeds this many noise levels
_OUTLIER = 5.0  # samples beyond this many robust standard deviations are left out
MOVED = 1e-12  # [m or rad]: a smaller change is round-off: the parameter stays at the nominal
RESOLUTION = 5e-7  # [m or rad]: smaller changes are not findings (half of 0.001 mm or mrad)
_PARTNER = 0.1  # a parameter takes part in another's combination above this share of its weight


class CalibrationError(IlcPinError):
    """The data cannot calibrate the model (no usable sample, mismatched shapes)."""


@dataclass(frozen=True)
class Parameter:
    """One geometric parameter: ``kind`` ``x``/``y``/``z`` (``joint``'s origin translation in its
    parent link frame [m]) or ``zero`` (its zero offset about its axis [rad]); ``nominal`` is the
    URDF's value (the translation component, 0 for a zero offset)."""

    joint: str
    kind: str
    nominal: float

    @property
    def unit(self) -> str:
        return "rad" if self.kind == "zero" else "m"


@dataclass(frozen=True)
class _Element:
    """Where a URDF joint's parameters act in the Pinocchio model."""

    joint: str
    origin: pin.SE3  # the URDF joint origin (parent link frame -> joint / child link frame)
    link_rotation: np.ndarray  # R_L: the parent link frame in the parent Pinocchio joint's frame
    target: tuple[str, int]  # ("joint", joint id) or ("frame", frame id) moved by it
    axis: np.ndarray | None  # unit axis (in the joint frame) of a revolute joint, else None


def _axis(jmodel) -> np.ndarray | None:
    name = jmodel.shortname()
    if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return np.eye(3)["XYZ".index(name[-1])]
    if name == "JointModelRevoluteUnaligned":
        axis = np.asarray(jmodel.extract().axis, dtype=float)
        return axis / np.linalg.norm(axis)
    return None


def _parent_frame(model: pin.Model, f: int) -> int:
    """The frame ``f`` hangs from. Pinocchio 4.1's reduced model (a joint locked on the chain) gives
    the locked joint's frame itself as its parent: then the last body frame before it on the same
    Pinocchio joint (its parent link)."""
    parent = model.frames[f].parentFrame
    if parent < f:
        return parent
    joint = model.frames[f].parentJoint
    for g in range(f - 1, -1, -1):
        if model.frames[g].type == pin.FrameType.BODY and model.frames[g].parentJoint == joint:
            return g
    return 0


def _elements(robot: Robot) -> list[_Element]:
    """The URDF joints on the path from the root link to the tool frame, root first."""
    model = robot.model
    path = []
    f = robot.frame_id
    while f > 0:
        path.append(f)
        f = _parent_frame(model, f)
    path.reverse()
    out = []
    downstream: tuple[str, int] = ("frame", robot.frame_id)
    for f in reversed(path):  # walk from the tool up, knowing what each joint moves
        frame = model.frames[f]
        if frame.type == pin.FrameType.JOINT:
            jid = frame.parentJoint
            link = model.frames[_parent_frame(model, f)]
            placement = model.jointPlacements[jid]
            origin = link.placement.inverse() * placement
            out.append(
                _Element(
                    frame.name,
                    origin,
                    link.placement.rotation.copy(),
                    ("joint", jid),
                    _axis(model.joints[jid]),
                )
            )
            downstream = ("joint", jid)
        elif frame.type == pin.FrameType.FIXED_JOINT:
            link = model.frames[_parent_frame(model, f)]
            origin = link.placement.inverse() * frame.placement
            out.append(_Element(frame.name, origin, link.placement.rotation.copy(), downstream, None))
    return out[::-1]


def chain_parameters(robot: Robot) -> list[Parameter]:
    """The parameters of ``robot``'s chain, root first (see the module docstring)."""
    params = []
    for element in _elements(robot):
        for k, kind in enumerate("xyz"):
            params.append(Parameter(element.joint, kind, float(element.origin.translation[k])))
        if _turns(robot, element):
            params.append(Parameter(element.joint, "zero", 0.0))
    return params


def _turns(robot: Robot, element: _Element) -> bool:
    """Whether ``element`` is a revolute joint with its own coordinate (it has a zero offset)."""
    if element.axis is None or element.target[0] != "joint":
        return False
    jid = element.target[1]
    return robot.model.names[jid] == element.joint and robot.model.joints[jid].nq == 1


class _Model:
    """The chain's parameters applied to a copy of the model, and the residual's Jacobian."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.elements = _elements(robot)
        self.params = chain_parameters(robot)
        self.model = robot.model.copy()
        self.data = self.model.createData()
        self.base_joints = {
            jid: pin.SE3(robot.model.jointPlacements[jid]) for jid in range(1, robot.model.njoints)
        }
        self.base_frame = pin.SE3(robot.model.frames[robot.frame_id].placement)
        # per parameter: (target, kind, vector): a left translation R_L e_k of the target, or a
        # rotation of a joint about its axis
        self.maps = []
        for element in self.elements:
            for k in range(3):
                self.maps.append((element.target, "t", element.link_rotation[:, k].copy()))
            if _turns(robot, element):
                self.maps.append((element.target, "r", element.axis.copy()))
        self.axes = {target[1]: vec for target, kind, vec in self.maps if kind == "r"}

    def set(self, p: np.ndarray) -> None:
        """Apply the parameter changes ``p`` (P,) to the working model."""
        shift: dict[tuple[str, int], np.ndarray] = {}
        turn: dict[int, float] = {}
        for value, (target, kind, vec) in zip(p, self.maps, strict=True):
            if kind == "t":
                shift[target] = shift.get(target, np.zeros(3)) + value * vec
            else:
                turn[target[1]] = turn.get(target[1], 0.0) + value
        for jid, base in self.base_joints.items():
            m = pin.SE3(base)
            t = shift.get(("joint", jid))
            if t is not None:
                m.translation = m.translation + t
            if jid in turn:
                m.rotation = m.rotation @ pin.AngleAxis(turn[jid], self.axes[jid]).matrix()
            self.model.jointPlacements[jid] = m
        frame = self.model.frames[self.robot.frame_id]
        f = pin.SE3(self.base_frame)
        t = shift.get(("frame", self.robot.frame_id))
        if t is not None:
            f.translation = f.translation + t
        frame.placement = f
        self.model.frames[self.robot.frame_id] = frame

    def robot_with(self, p: np.ndarray) -> Robot:
        """A :class:`Robot` on a copy of the model with the changes ``p``."""
        self.set(p)
        return replace(self.robot, model=self.model.copy())

    def placement(self, q: np.ndarray) -> pin.SE3:
        """The frame's placement at ``q`` with the working model (its kinematics then current in
        ``self.data``, for :meth:`twists`)."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return self.data.oMf[self.robot.frame_id]

    def twists(self) -> np.ndarray:
        """``(6, P)``: the frame's twist in its own (LOCAL) frame [m, rad] per unit change of each
        parameter, at the configuration of the last :meth:`placement` (Pinocchio's kinematic
        regressor times the parameter maps of the module docstring)."""
        fid = self.robot.frame_id
        reg = pin.computeFrameKinematicRegressor(self.model, self.data, fid, pin.LOCAL)  # (6, 6 njoints-6)
        cols = np.empty((6, len(self.maps)))
        for i, (target, kind, vec) in enumerate(self.maps):
            if target[0] == "joint":
                jid = target[1]
                block = reg[:, 6 * (jid - 1) : 6 * jid]
                local = self.model.jointPlacements[jid].rotation.T @ vec if kind == "t" else vec
                cols[:, i] = block[:, :3] @ local if kind == "t" else block[:, 3:] @ local
            else:  # the frame itself: its local twist
                local = self.model.frames[fid].placement.rotation.T @ vec
                cols[:, i] = np.concatenate([local, np.zeros(3)])
        return cols

    def residuals(self, task: Task, theta: np.ndarray, y: np.ndarray, jacobian: bool):
        """``(r (N, dim), A (N, dim, P))`` at the working model's parameters."""
        rs, jacs = [], []
        for q, yj in zip(theta, y, strict=True):
            pose = self.placement(q)
            if isinstance(task, PoseTask):
                delta = pin.XYZQUATToSE3(yj).actInv(pose)
                rs.append(pin.log6(delta).vector)
            else:
                rs.append(pose.translation[task.rows] - yj)
            if not jacobian:
                continue
            cols = self.twists()
            if isinstance(task, PoseTask):
                jacs.append(pin.Jlog6(delta) @ cols)
            else:
                jacs.append((pose.rotation @ cols[:3])[task.rows])
        r = np.array(rs)
        return (r, np.array(jacs)) if jacobian else (r, None)


@dataclass(frozen=True)
class Directions:
    """The parameter directions a linearised least-squares problem ``A dp ~ -r`` determines (the
    module docstring's identifiability rule).

    Attributes:
        scale: ``D``, the inverse column norms of ``A`` (0 for a column at round-off: a parameter
            the data cannot see), shape (P,).
        singular_values: ``s`` of ``A D``, largest first.
        vt: ``V^T`` of ``A D``, shape (len(s), P).
        chosen: per singular direction, whether it is determined (numerically nonzero, and its
            signal above the significance level).
    """

    scale: np.ndarray
    singular_values: np.ndarray
    vt: np.ndarray
    chosen: np.ndarray

    @property
    def count(self) -> int:
        """How many directions are determined."""
        return int(np.count_nonzero(self.chosen))

    @property
    def basis(self) -> np.ndarray:
        """``D V_K`` (P, K): the parameter changes ``p = D V_K z`` the data determine."""
        return self.scale[:, None] * self.vt[self.chosen].T

    @property
    def identified(self) -> np.ndarray:
        """Per parameter, whether the data determine it on its own: its estimate is the
        combination ``w = V_K V_K^T e_i`` of the parameters (scaled coordinates, :attr:`projector`),
        and ``w_i >= 0.9`` with every other ``|w_j| < 0.1 w_i`` (at least 90 % itself, less than a
        tenth of any other parameter)."""
        w = self.projector
        own = np.diag(w).copy()
        others = np.abs(w - np.diag(own)).max(axis=0, initial=0.0)
        return (own >= 1.0 - _PARTNER) & (others < _PARTNER * own)

    @property
    def projector(self) -> np.ndarray:
        """``V_K V_K^T`` (P, P) in scaled coordinates: column ``i`` is the combination of the
        parameters that parameter ``i``'s estimate is (itself when it is identified)."""
        span = self.vt[self.chosen]
        return span.T @ span

    def covariance(self, jac_basis: np.ndarray, noise: float) -> np.ndarray:
        """``noise^2 B (J^T J)^-1 B^T`` (P, P): the estimate's covariance along the determined
        directions (``B`` the :attr:`basis`, ``J`` (m, K) the residual's Jacobian along it), the
        undetermined ones held at the nominal."""
        if not self.count:
            return np.zeros((len(self.scale), len(self.scale)))
        basis = self.basis
        return basis @ np.linalg.pinv(jac_basis.T @ jac_basis) @ basis.T * noise**2

    def limited(self, n: int) -> Directions:
        """The same with only the ``n`` determined directions of largest singular value."""
        chosen = self.chosen & (np.cumsum(self.chosen) <= max(n, 0))
        return replace(self, chosen=chosen)

    def standard_errors(self, jac_basis: np.ndarray, noise: float) -> tuple[np.ndarray, np.ndarray]:
        """``(std, identified)`` per parameter: ``std = sqrt(diag(noise^2 B (J^T J)^-1 B^T))`` with
        ``B`` the :attr:`basis` and ``J`` (m, K) the residual's Jacobian along it (``U_K S_K`` at
        the point of linearisation); NaN where the parameter is not identified."""
        identified = self.identified
        if not self.count:
            return np.full(len(self.scale), np.nan), identified
        std = np.sqrt(np.maximum(np.diag(self.covariance(jac_basis, noise)), 0.0))
        return np.where(identified, std, np.nan), identified


def determine_directions(
    a: np.ndarray, r: np.ndarray, floor: float, used: int = 0, significance: bool = True
) -> Directions:
    """The directions of the parameters that the residual ``r`` (m,) and its Jacobian ``a`` (m, P)
    determine: ``A D = U S V^T`` (columns scaled to unit norm), ``v_k`` determined when
    ``s_k > 1e-8 s_1`` and ``|u_k^T r| > 3 sigma``, ``sigma`` the noise level after fitting every
    numerically determined direction (at least ``floor``, the round-off of exact data), with
    ``m - rank - used`` degrees of freedom (``used``: parameters fitted besides these). Without
    ``significance``, every numerically determined direction (parameters that must be fitted
    whatever their signal, such as a tracker's frame)."""
    n_par = a.shape[1]
    norms = np.linalg.norm(a, axis=0)  # a column at round-off level is a parameter the data cannot see
    seen = norms > _NUMERIC_RANK * max(float(norms.max(initial=0.0)), 1e-300)
    scale = np.where(seen, 1.0 / np.where(seen, norms, 1.0), 0.0)
    if n_par == 0 or a.shape[0] == 0:
        return Directions(scale, np.zeros(0), np.zeros((0, n_par)), np.zeros(0, bool))
    u, s, vt = np.linalg.svd(a * scale, full_matrices=False)
    numeric = s > _NUMERIC_RANK * max(float(s[0]), 1e-300)
    signal = np.abs(u.T @ r)
    resid = r - u[:, numeric] @ (u[:, numeric].T @ r)  # after fitting every numerical direction
    dof = max(r.size - int(numeric.sum()) - used, 1)
    sigma = max(float(np.linalg.norm(resid) / math.sqrt(dof)), floor)
    if not significance:
        return Directions(scale, s, vt, numeric)
    return Directions(scale, s, vt, numeric & (signal > _SIGNIFICANCE * sigma))


@dataclass(frozen=True)
class Finding:
    """A change the data show beyond its uncertainty: one identified parameter, or parameters
    the data determine only together.

    Attributes:
        members: indices of the parameters, the first one's combination (its estimate) first.
        kind: ``"parameter"``; ``"sum"`` (parameters that move the tool alike, such as a fixed
            joint's translation and the next joint's along the same axis: only their signed sum
            is determined, ``signs`` per member); ``"combination"`` (any other).
        value: the change [m or rad]: of the parameter, of the signed sum; NaN for a combination.
        std_error: the standard error of ``value`` [m or rad] (NaN for a combination).
        signs: per member, +1 or -1 (a sum); 0 for a combination.
    """

    members: tuple[int, ...]
    kind: str
    value: float
    std_error: float
    signs: tuple[int, ...] = ()
    significance: float = math.inf  # |value| over its standard error (a combination: of c^T change)


def _combination(i: int, parameters: Sequence[Parameter], directions: Directions, projector: np.ndarray):
    """``(members, coefficients c (len(members),), is_sum)``: the combination ``sum_j c_j p_j``
    (``c_i = 1``) that parameter ``i``'s estimate is (see :func:`findings`), the identified
    parameters left out (each is determined on its own)."""
    w = projector[:, i]
    alone = directions.identified  # determined on their own: not part of another's combination
    order = [
        j
        for j in np.argsort(-np.abs(w), kind="stable")
        if j != i and not alone[j] and abs(w[j]) >= _PARTNER * w[i]
    ]
    members = [i, *(int(j) for j in order)]
    if len(members) == 1:  # only partly determined: its estimate is a share of itself
        return members, np.ones(1), False
    c = np.array([w[j] / directions.scale[j] for j in members])
    c = c / c[0]
    units = {parameters[j].unit for j in members}
    return members, c, len(units) == 1 and bool(np.all(np.abs(np.abs(c) - 1.0) <= 0.01))


def determination(parameters: Sequence[Parameter], change: np.ndarray, directions: Directions) -> list[str]:
    """Per parameter, how the data determine it: ``"identified"`` (on its own), ``"sum"`` or
    ``"combination"`` (it moved, determined only together with others: :func:`findings`; or, with
    no other, only partly determined: its estimate a share of itself), or ``"nominal"`` (not
    determined: it stayed at the nominal, its change below :data:`MOVED`)."""
    projector, identified = directions.projector, directions.identified
    out = []
    for i in range(len(parameters)):
        if identified[i]:
            out.append("identified")
        elif abs(change[i]) <= MOVED:
            out.append("nominal")
        else:
            out.append("sum" if _combination(i, parameters, directions, projector)[2] else "combination")
    return out


def findings(
    parameters: Sequence[Parameter], change: np.ndarray, covariance: np.ndarray, directions: Directions
) -> list[Finding]:
    """What changed beyond its uncertainty, strongest evidence first (the identified parameters,
    then the sums, then the other combinations, each by ``|value| / std_error``): each identified
    parameter whose
    change exceeds 3 standard errors and :data:`RESOLUTION`; and, once per combination, the
    parameters that moved (beyond :data:`MOVED`) without being identified: parameter ``i``'s
    estimate is the combination ``w = V_K V_K^T e_i`` (scaled coordinates) of the parameters
    weighing at least a tenth of its own weight; in physical units ``sum_j c_j p_j`` with ``c_j =
    w_j / D_j``. Members of equal unit and equal ``|c_j|`` (to 1 %) form a sum; it is a finding
    when the signed sum exceeds 3 standard errors and :data:`RESOLUTION`; any other combination
    when ``|c^T change|`` exceeds 3 standard errors of it and a member moved by
    :data:`RESOLUTION`. Every other parameter either stayed at the nominal (a change below
    :data:`MOVED`) or changed by less than its uncertainty."""
    projector, identified = directions.projector, directions.identified
    out: list[Finding] = []
    seen: set[frozenset[int]] = set()
    for i in range(len(parameters)):
        if abs(change[i]) <= MOVED:
            continue
        if identified[i]:
            se = math.sqrt(max(float(covariance[i, i]), 0.0))
            if abs(change[i]) >= RESOLUTION and abs(change[i]) > _SIGNIFICANCE * se:
                out.append(Finding((i,), "parameter", float(change[i]), se, (1,), _ratio(change[i], se)))
            continue
        members, c, is_sum = _combination(i, parameters, directions, projector)
        if frozenset(members) in seen:
            continue
        seen.add(frozenset(members))
        coef = np.zeros(len(change))
        coef[members] = np.sign(c) if is_sum else c
        value = float(coef @ change)
        se = math.sqrt(max(float(coef @ covariance @ coef), 0.0))
        if abs(value) <= _SIGNIFICANCE * se:
            continue
        if is_sum and abs(value) >= RESOLUTION:
            signs = tuple(int(v) for v in np.sign(c))
            out.append(Finding(tuple(members), "sum", value, se, signs, _ratio(value, se)))
        elif not is_sum and max(abs(change[j]) for j in members) >= RESOLUTION:
            zeros = (0,) * len(members)
            out.append(Finding(tuple(members), "combination", math.nan, math.nan, zeros, _ratio(value, se)))
    kinds = {"parameter": 0, "sum": 1, "combination": 2}
    return sorted(out, key=lambda f: (kinds[f.kind], -f.significance))


def _ratio(value: float, se: float) -> float:
    return abs(value) / se if se > 0 else math.inf


def noise_level(r: np.ndarray, fitted: int) -> float:
    """The residual's noise level per coordinate, ``||r|| / sqrt(m - fitted)``."""
    return float(np.linalg.norm(r) / math.sqrt(max(np.size(r) - fitted, 1)))


def outlier_mask(per: np.ndarray, keep: np.ndarray, floor: float) -> np.ndarray:
    """Samples whose residual norm ``per`` is out of line with the noise: beyond the median of
    the ``keep`` ones by 5 robust standard deviations (1.4826 median absolute deviations), beyond
    5 times the noise level of the samples within that bound (their rms residual norm,
    ``sigma sqrt(dim)`` for a noise of ``sigma`` per coordinate), and beyond ``floor``
    (round-off).

    The noise level keeps noise-free data free of outliers: their residuals are the fit's own
    second-order and round-off errors, which differ from sample to sample by a few times (the
    UR5's first trial on a 10 cm square: 1e-9 m against 5e-10 m, 5 robust deviations out) but
    never by five noise levels; a measurement glitch, a swapped marker or a gross error is far
    beyond both. The noise level comes from the samples within the robust bound, so that many
    outliers cannot hide one another by inflating it."""
    if not keep.any():
        return np.zeros(len(per), dtype=bool)
    median = float(np.median(per[keep]))
    robust = 1.4826 * float(np.median(np.abs(per[keep] - median)))
    bound = median + _OUTLIER * robust
    inliers = per[keep & (per <= bound)]
    noise = float(np.sqrt(np.mean(inliers**2))) if len(inliers) else 0.0
    return per > max(bound, _OUTLIER * noise, floor)


@dataclass(frozen=True)
class Calibration:
    """An identified model.

    Attributes:
        parameters: every parameter of the chain (:func:`chain_parameters`).
        change: estimate minus nominal per parameter [m or rad] (0 where not moved).
        std_error: standard error per parameter [m or rad] (NaN where not identified).
        identified: per parameter, whether the data determine it on its own.
        determined: how many parameter directions the data determine (of ``len(parameters)``).
        singular_values: of the scaled regressor at the nominal, largest first.
        noise: the residual's noise level after the fit (per coordinate) [task units].
        rms_before, max_before, rms_after, max_after: residual norms per sample [task units].
        samples, occluded, outliers: samples used, left out as non-finite, left out as outliers.
        robot: the calibrated :class:`~ilc_pin.robot.Robot` (same joints and bounds).
        covariance: (P, P) of the estimate along the determined directions [m or rad squared].
        directions: the determined directions (:class:`Directions`).
    """

    parameters: tuple[Parameter, ...]
    change: np.ndarray
    std_error: np.ndarray
    identified: np.ndarray
    determined: int
    singular_values: np.ndarray
    noise: float
    rms_before: float
    max_before: float
    rms_after: float
    max_after: float
    samples: int
    occluded: int
    outliers: int
    robot: Robot
    covariance: np.ndarray
    directions: Directions

    @property
    def complete(self) -> bool:
        """Whether every parameter direction the chain has is determined (less its exact
        redundancies: the numerical rank of the regressor over the whole joint space is not known
        here, so this compares with the count of numerically nonzero singular values)."""
        return self.determined >= int(
            np.count_nonzero(self.singular_values > _NUMERIC_RANK * self.singular_values[0])
        )

    @property
    def improves(self) -> bool:
        """The calibrated model fits the measurements better than the nominal."""
        return self.rms_after < self.rms_before

    def origin_changes(self) -> dict[str, tuple[np.ndarray, float]]:
        """``{joint: (dxyz [m], zero [rad])}`` for the URDF writer
        (:func:`ilc_pin.wear.patch_urdf`): every joint with a nonzero change."""
        return origin_changes(self.parameters, self.change)

    def findings(self) -> list[Finding]:
        """What changed beyond its uncertainty (:func:`findings`)."""
        return findings(self.parameters, self.change, self.covariance, self.directions)

    def determination(self) -> list[str]:
        """How the data determine each parameter (:func:`determination`)."""
        return determination(self.parameters, self.change, self.directions)

    def estimates(self) -> list[tuple[Parameter, float, float, bool]]:
        """``(parameter, change, std error, identified)`` rows."""
        return [
            (p, float(c), float(s), bool(i))
            for p, c, s, i in zip(self.parameters, self.change, self.std_error, self.identified, strict=True)
        ]


def origin_changes(
    parameters: Sequence[Parameter], change: np.ndarray
) -> dict[str, tuple[np.ndarray, float]]:
    """``{joint: (dxyz [m], zero [rad])}``: the parameter ``change`` per joint (for
    :func:`ilc_pin.wear.patch_urdf`), every joint with a nonzero change."""
    out: dict[str, tuple[np.ndarray, float]] = {}
    for param, value in zip(parameters, change, strict=True):
        if abs(value) <= MOVED:  # round-off of the parameters not moved
            continue
        dxyz, zero = out.get(param.joint, (np.zeros(3), 0.0))
        if param.kind == "zero":
            zero = float(value)
        else:
            dxyz = dxyz.copy()
            dxyz["xyz".index(param.kind)] = float(value)
        out[param.joint] = (dxyz, zero)
    return out


def apply_changes(robot: Robot, changes: dict[str, float]) -> Robot:
    """``robot`` with the parameter changes ``{"joint.kind": change}`` [m or rad] of
    :func:`chain_parameters` (what a trial file records as the model its IK used)."""
    work = _Model(robot)
    keys = [f"{p.joint}.{p.kind}" for p in work.params]
    unknown = sorted(set(changes) - set(keys))
    if unknown:
        raise CalibrationError(f"unknown parameters {', '.join(unknown)}; the chain has {', '.join(keys)}")
    return work.robot_with(np.array([float(changes.get(k, 0.0)) for k in keys]))


def differences(nominal: Robot, other: Robot) -> np.ndarray:
    """``other``'s chain parameters relative to ``nominal``'s (same joints and tool frame), in the
    order of :func:`chain_parameters`: origin translations [m] and, for revolute joints, the angle
    of the relative origin rotation about the joint's axis [rad] (its zero offset)."""
    a, b = _elements(nominal), _elements(other)
    if [e.joint for e in a] != [e.joint for e in b]:
        raise CalibrationError("the two models have different chains: " + ", ".join(e.joint for e in b))
    out = []
    for ea, eb in zip(a, b, strict=True):
        out += list(eb.origin.translation - ea.origin.translation)
        if _turns(nominal, ea):
            rel = ea.origin.rotation.T @ eb.origin.rotation
            out.append(float(pin.log3(rel) @ ea.axis))
    return np.array(out)


def _stack(trials: Sequence[tuple[np.ndarray, np.ndarray]], task: Task, nq: int):
    thetas, ys = [], []
    for theta, y in trials:
        theta = np.asarray(theta, dtype=float).reshape(-1, nq)
        y = np.asarray(y, dtype=float).reshape(len(theta), task.size)
        thetas.append(theta)
        ys.append(y)
    if not thetas:
        raise CalibrationError("no trials to calibrate from")
    theta, y = np.vstack(thetas), np.vstack(ys)
    keep = np.isfinite(y).all(axis=1) & np.isfinite(theta).all(axis=1)
    return theta[keep], y[keep], int(np.count_nonzero(~keep))


def _norms(r: np.ndarray) -> tuple[float, float]:
    per = np.linalg.norm(r, axis=1)
    return float(np.sqrt(np.mean(per**2))), float(per.max(initial=0.0))


def calibrate(robot: Robot, task: Task, trials: Sequence[tuple[np.ndarray, np.ndarray]]) -> Calibration:
    """Identify ``robot``'s chain parameters from ``trials``: pairs ``(theta (N, nq), y (N, size))``
    of commanded joints [rad or m] and measured tool samples in ``task``'s coordinates.

    Raises:
        CalibrationError: no usable sample (every one non-finite), or shapes that do not fit.
    """
    from scipy.optimize import least_squares

    if not isinstance(task, (PoseTask, _VectorTask)):
        raise CalibrationError(f"calibration measures xy, position or pose samples, not the {task.name} task")
    theta, y, occluded = _stack(trials, task, robot.nq)
    if len(theta) == 0:
        raise CalibrationError(f"no usable sample: all {occluded} measured samples have non-finite values")
    work = _Model(robot)
    n_par = len(work.params)
    zero = np.zeros(n_par)
    work.set(zero)
    r0, a0 = work.residuals(task, theta, y, jacobian=True)
    before = _norms(r0)
    keep = np.ones(len(theta), dtype=bool)
    for _ in range(2):  # a fit, then once more without the outliers it revealed
        r, a = r0[keep].reshape(-1), a0[keep].reshape(-1, n_par)
        directions = determine_directions(a, r, floor=1e-9 * before[0])
        basis = directions.basis

        def fun(z, basis=basis, keep=keep):
            work.set(basis @ z)
            return work.residuals(task, theta[keep], y[keep], jacobian=False)[0].reshape(-1)

        def jac(z, basis=basis, keep=keep):
            work.set(basis @ z)
            return work.residuals(task, theta[keep], y[keep], jacobian=True)[1].reshape(-1, n_par) @ basis

        if basis.shape[1]:
            z = least_squares(
                fun, np.zeros(basis.shape[1]), jac=jac, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14
            ).x
        else:
            z = np.zeros(0)
        p = basis @ z
        work.set(p)
        r_all = work.residuals(task, theta, y, jacobian=False)[0]
        outliers = outlier_mask(np.linalg.norm(r_all, axis=1), keep, floor=1e-9 * before[0])
        if not outliers.any() or (~keep == outliers).all():
            break
        keep = ~outliers
    r_fit = r_all[keep]
    noise = noise_level(r_fit, directions.count)
    # the linearised problem at the nominal: its Jacobian along the determined directions is U_K S_K
    std, identified = directions.standard_errors(a @ basis, noise)
    covariance = directions.covariance(a @ basis, noise)
    after = _norms(r_fit)
    return Calibration(
        parameters=tuple(work.params),
        change=p,
        std_error=std,
        identified=identified,
        determined=directions.count,
        singular_values=directions.singular_values,
        noise=noise,
        rms_before=_norms(r0[keep])[0] if keep.any() else before[0],
        max_before=_norms(r0[keep])[1] if keep.any() else before[1],
        rms_after=after[0],
        max_after=after[1],
        samples=int(np.count_nonzero(keep)),
        occluded=occluded,
        outliers=int(np.count_nonzero(~keep)),
        robot=work.robot_with(p),
        covariance=covariance,
        directions=directions,
    )
