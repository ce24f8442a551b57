"""URDF -> :class:`Robot`: a Pinocchio model, its tool frame and its joint bounds.

This is the only module that reads a URDF for kinematics. A :class:`Robot` is immutable from the
user's side: changing the limits or the frame gives a new :class:`Robot` that shares the model.

Conventions: joint values in [rad] (revolute) or [m] (prismatic); poses are
``transform_tool_to_world`` (``pin.SE3``); Jacobians are ``(6, nv)`` with the linear part first.

Any URDF a user brings, as measured on example-robot-data's arms:

* **continuous joints** become revolute joints with an unbounded angle (``lower = -inf``,
  ``upper = +inf``, one coordinate in [rad]), the representation mink uses: Pinocchio's own
  continuous joint has two coordinates (cos, sin) and one velocity, which every array of a run
  (IK, trial records, CSVs) would have to carry and convert; an angle never wraps, so a learnt
  trajectory is continuous along its samples, and its kinematics and Jacobian are those of the
  continuous joint. ``--limits`` may bound one like any revolute joint.
* **frames by name**: a body or operational frame is preferred to a joint frame of the same name
  (they coincide for fixed joints; z1's ``gripperStator``, SO-100's ``gripper``), see
  :func:`find_frame`; locking a joint named like a link keeps both frames, with their names.
* **the tool's chain only**: joints that do not move the end-effector frame (the other arm,
  the head, the wheels, the grippers of a tree robot) are locked, at zero projected onto their
  bounds (Pinocchio's neutral configuration for joints of more coordinates) and listed in
  :attr:`Robot.off_chain`.
* **mimic joints** are honoured through Pinocchio (``mimic=True``: a follower has no coordinate
  of its own and moves with its leader); a floating or planar joint on the tool's chain is
  refused with one line.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import (
    FrameNotFound,
    InvalidLimits,
    JointNotFound,
    RobotLoadError,
    UnsupportedRobot,
    WiderLimits,
)

__all__ = [
    "Robot",
    "check_narrower",
    "find_frame",
    "load_robot",
    "looks_like_degrees",
    "parse_limit_overrides",
]


@dataclass(frozen=True, eq=False)
class Robot:
    """A serial manipulator: Pinocchio model, end-effector frame and joint bounds.

    Attributes:
        model: Pinocchio kinematic model (locked joints already removed).
        frame_name: name of the end-effector frame (the task is the pose of this frame).
        lower: lower joint bounds, shape (nq,), [rad] or [m]; ``-inf`` when unbounded.
        upper: upper joint bounds, shape (nq,), [rad] or [m]; ``+inf`` when unbounded.
        urdf_path: the URDF the model came from, if any.
        package_dirs: folders used to resolve ``package://`` mesh paths.
        locked: joints removed from the model at the user's request and their values.
        name: a human-readable name for tables and plots.
        continuous: names of the URDF's continuous joints kept in the model (one unbounded angle
            each, [rad]; a ``--limits`` override may bound them).
        off_chain: joints removed because they do not move the end-effector frame.
    """

    model: pin.Model
    frame_name: str
    lower: np.ndarray
    upper: np.ndarray
    urdf_path: Path | None = None
    package_dirs: tuple[str, ...] = ()
    locked: Mapping[str, float] = field(default_factory=dict)
    name: str = "robot"
    continuous: tuple[str, ...] = ()
    off_chain: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        frame_id = find_frame(self.model, self.frame_name)
        lower = np.array(self.lower, dtype=float).reshape(-1)
        upper = np.array(self.upper, dtype=float).reshape(-1)
        if lower.shape != (self.model.nq,) or upper.shape != (self.model.nq,):
            raise InvalidLimits("*", float("nan"), float("nan"), f"need {self.model.nq} bounds")
        for name, lo, hi in zip(self.joint_names, lower, upper, strict=True):
            if math.isnan(lo) or math.isnan(hi):
                raise InvalidLimits(name, lo, hi, "not a number")
            if lo > hi:
                raise InvalidLimits(name, lo, hi)
        lower.setflags(write=False)
        upper.setflags(write=False)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "_data", self.model.createData())
        object.__setattr__(self, "_frame_id", frame_id)

    # ------------------------------------------------------------------ description
    @property
    def nq(self) -> int:
        """Number of joint coordinates (equal to nv: only 1-DoF revolute/prismatic joints)."""
        return int(self.model.nq)

    @property
    def frame_id(self) -> int:
        """Pinocchio index of the end-effector frame."""
        return self._frame_id  # type: ignore[attr-defined]

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints with a coordinate, in configuration order (mimic followers have
        none: they move with their leader)."""
        return _coordinate_joints(self.model)

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame in the model (the candidates for the end-effector)."""
        return [f.name for f in self.model.frames]

    @property
    def data(self) -> pin.Data:
        """The Pinocchio data this robot computes in (not thread-safe)."""
        return self._data  # type: ignore[attr-defined]

    def within_bounds(self, q: np.ndarray, atol: float = 0.0) -> bool:
        """True when ``lower - atol <= q <= upper + atol`` element-wise."""
        q = np.asarray(q)
        return bool(np.all(q >= self.lower - atol) and np.all(q <= self.upper + atol))

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Projection of ``q`` onto the joint box ``[lower, upper]``."""
        return np.minimum(np.maximum(q, self.lower), self.upper)

    def neutral(self) -> np.ndarray:
        """A configuration inside the bounds: zero, projected onto the box."""
        return self.clip(np.zeros(self.nq))

    # ------------------------------------------------------------------ kinematics
    def placement(self, q: np.ndarray) -> pin.SE3:
        """Forward kinematics: ``transform_tool_to_world`` at ``q`` (a copy)."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.SE3(self.data.oMf[self.frame_id])

    def placement_and_jacobian(
        self, q: np.ndarray, reference: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED
    ) -> tuple[pin.SE3, np.ndarray]:
        """Tool placement and its frame Jacobian, shape (6, nv), in ``reference``.

        With ``LOCAL_WORLD_ALIGNED`` the first three rows are d(position in world)/dq [m/rad];
        with ``LOCAL`` the rows are the tool twist in the tool frame. (6, 1) for a single joint
        (Pinocchio hands that back as a vector).
        """
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jac = pin.getFrameJacobian(self.model, self.data, self.frame_id, reference).reshape(6, self.model.nv)
        return pin.SE3(self.data.oMf[self.frame_id]), jac

    def link_placements(self, q: np.ndarray) -> dict[str, pin.SE3]:
        """World placement of every frame at ``q`` (for viewers and tests)."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return {f.name: pin.SE3(self.data.oMf[i]) for i, f in enumerate(self.model.frames)}

    # ------------------------------------------------------------------ variants
    def with_limits(self, overrides: Mapping[str, tuple[float, float]]) -> Robot:
        """A copy whose bounds for the named joints are replaced by ``(lower, upper)``."""
        lower, upper = self.lower.copy(), self.upper.copy()
        names = self.joint_names
        for joint, (lo, hi) in overrides.items():
            if joint not in names:
                raise JointNotFound(joint, names)
            k = names.index(joint)
            lower[k], upper[k] = float(lo), float(hi)
        return replace(self, lower=lower, upper=upper)

    def with_bounds(self, lower: Sequence[float], upper: Sequence[float]) -> Robot:
        """A copy with the whole bound vectors replaced."""
        return replace(self, lower=np.asarray(lower, float), upper=np.asarray(upper, float))

    def without_limits(self) -> Robot:
        """A copy with every joint unbounded (the paper's 'limits not enforced' case)."""
        return self.with_bounds(np.full(self.nq, -np.inf), np.full(self.nq, np.inf))

    def with_frame(self, frame_name: str) -> Robot:
        """A copy whose end-effector is ``frame_name`` (on the same joints)."""
        return replace(self, frame_name=frame_name)

    def unwrap(self, theta: np.ndarray) -> np.ndarray:
        """``theta`` (N, nq) with each unbounded continuous joint's angle moved by multiples of
        2 pi so that neighbouring samples differ by at most pi (the same tool poses)."""
        theta = np.array(theta, dtype=float)
        names = self.joint_names
        for joint in self.continuous:
            k = names.index(joint)
            if np.isinf(self.lower[k]) and np.isinf(self.upper[k]) and len(theta) > 1:
                steps = np.diff(theta[:, k])
                shift = np.concatenate([[0.0], np.cumsum(-2 * np.pi * np.round(steps / (2 * np.pi)))])
                theta[:, k] += shift
        return theta


_FRAME_PREFERENCE = (
    pin.FrameType.BODY,
    pin.FrameType.OP_FRAME,
    pin.FrameType.FIXED_JOINT,
    pin.FrameType.JOINT,
)


def find_frame(model: pin.Model, name: str) -> int:
    """The index of frame ``name``: a body frame if there is one of that name, else an operational
    frame, a fixed-joint frame, a joint frame (URDFs may give a joint and its child link the same
    name). :class:`FrameNotFound` (listing every frame) when none has that name."""
    ids = [i for i, frame in enumerate(model.frames) if frame.name == name]
    if not ids:
        raise FrameNotFound(name, [f.name for f in model.frames])
    rank = {kind: r for r, kind in enumerate(_FRAME_PREFERENCE)}
    return min(ids, key=lambda i: (rank.get(model.frames[i].type, len(rank)), i))


def _coordinate_joints(model: pin.Model) -> list[str]:
    """Names of the joints that have coordinates, in the order of the configuration vector."""
    joints = [j for j in range(1, model.njoints) if model.joints[j].nq > 0]
    return [model.names[j] for j in sorted(joints, key=lambda j: model.joints[j].idx_q)]


def _check_urdf_file(path: Path) -> ET.Element:
    if not path.exists():
        raise RobotLoadError(str(path), "no such file")
    if path.is_dir():
        raise RobotLoadError(str(path), "is a directory, not a URDF file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotLoadError(str(path), f"not valid XML ({exc})") from None
    except OSError as exc:
        raise RobotLoadError(str(path), exc.strerror or str(exc)) from None
    if root.tag != "robot":
        raise RobotLoadError(str(path), f"not a URDF (root element <{root.tag}>, expected <robot>)")
    return root


def load_robot(
    urdf: str | Path,
    ee: str | None = None,
    *,
    package_dirs: Sequence[str | Path] = (),
    lock: Mapping[str, float] | None = None,
    limits: Mapping[str, tuple[float, float]] | None = None,
    name: str | None = None,
) -> Robot:
    """Load a URDF into a :class:`Robot`.

    Args:
        urdf: path of the URDF file.
        ee: end-effector frame; default: the last frame of the kinematic tree.
        package_dirs: folders that contain the packages of ``package://`` mesh URIs.
        lock: joints to remove from the model, with the value each is locked at.
        limits: per-joint ``(lower, upper)`` overrides of the URDF limits.
        name: display name; default: the URDF's robot name.

    Raises:
        RobotLoadError: missing file, invalid XML, not a URDF, or Pinocchio cannot parse it.
        UnsupportedRobot: no movable joint, or a joint with more than one coordinate.
        FrameNotFound / JointNotFound / InvalidLimits: bad ``ee``, ``lock`` or ``limits``.
    """
    path = Path(urdf)
    root = _check_urdf_file(path)
    continuous = _continuous_as_revolute(root)
    try:
        full = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"), mimic=True)
    except Exception as exc:  # noqa: BLE001 - pinocchio raises bare RuntimeError/ValueError
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RobotLoadError(str(path), f"Pinocchio could not parse it ({first})") from None
    if full.nq == 0:
        raise UnsupportedRobot(f"{path}: the URDF has no movable joint")
    movable = _coordinate_joints(full)
    ee = ee or full.frames[len(full.frames) - 1].name
    chain = [j for j in full.supports[full.frames[find_frame(full, ee)].parentJoint] if j > 0]
    multi = [full.names[j] for j in chain if full.joints[j].nq > 1]
    if multi:
        kinds = ", ".join(
            f"{full.names[j]} ({full.joints[j].shortname()})" for j in chain if full.joints[j].nq > 1
        )
        raise UnsupportedRobot(
            f"{path}: joints {kinds} on the chain to {ee!r} have more than one coordinate (floating or "
            "planar); ilc_pin handles revolute, prismatic, continuous and mimic joints"
        )
    lower = np.array(full.lowerPositionLimit, dtype=float)
    upper = np.array(full.upperPositionLimit, dtype=float)
    for joint in continuous:
        k = full.joints[full.getJointId(joint)].idx_q
        lower[k], upper[k] = -np.inf, np.inf
    lock = dict(lock or {})
    for joint in lock:  # a mimic follower may be named too (it has no value of its own)
        if joint not in list(full.names)[1:]:
            raise JointNotFound(joint, movable)
    off_chain = [
        full.names[j] for j in range(1, full.njoints) if j not in chain and full.names[j] not in lock
    ]
    model, lower, upper = _reduce(full, path, lower, upper, lock, off_chain)
    if model.nq == 0:
        raise UnsupportedRobot(f"{path}: every movable joint of the chain to {ee!r} is locked")
    kept = set(_coordinate_joints(model))
    robot = Robot(
        model=model,
        frame_name=ee,
        lower=lower,
        upper=upper,
        urdf_path=path,
        package_dirs=tuple(str(p) for p in package_dirs),
        locked=lock,
        name=name or root.get("name", path.stem),
        continuous=tuple(j for j in continuous if j in kept),
        off_chain=tuple(j for j in off_chain if j in movable),
    )
    return robot.with_limits(limits) if limits else robot


def _continuous_as_revolute(root: ET.Element) -> list[str]:
    """Turn every ``continuous`` joint of the URDF tree into a revolute joint (in place; its
    bounds are set to +-inf after loading) and return their names."""
    names = []
    for joint in root.iter("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", "-1e10")  # replaced by -inf / +inf: an unbounded angle
            limit.set("upper", "1e10")
            names.append(joint.get("name", ""))
    return names


def _reduce(full: pin.Model, path: Path, lower, upper, lock: Mapping[str, float], off_chain: Sequence[str]):
    """The model with the ``lock`` joints (at their values) and the ``off_chain`` ones (at zero
    projected onto their bounds, Pinocchio's neutral configuration for joints of several
    coordinates, no coordinate for mimic followers) removed; ``(model, lower, upper)``."""
    if not lock and not off_chain:
        return full, lower, upper
    q_ref = pin.neutral(full)
    ids = []
    for joint in (*off_chain, *lock):
        jmodel = full.joints[full.getJointId(joint)]
        if jmodel.nq == 1:
            k = jmodel.idx_q
            q_ref[k] = float(lock[joint]) if joint in lock else min(max(0.0, lower[k]), upper[k])
        ids.append(full.getJointId(joint))
    unique, original_names = _unique_frame_names(full)
    try:
        model = pin.buildReducedModel(unique, sorted(ids), q_ref)
    except Exception as exc:  # noqa: BLE001 - pinocchio raises bare RuntimeError/ValueError
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UnsupportedRobot(
            f"{path}: cannot lock {', '.join(lock) or 'the joints off the tool chain'} ({first})"
        ) from None
    for frame in model.frames:  # the names users see: the URDF's, not the temporary ones
        frame.name = original_names.get(frame.name, frame.name)
    keep = [full.joints[full.getJointId(j)].idx_q for j in _coordinate_joints(model)]
    return model, lower[keep], upper[keep]


def _unique_frame_names(model: pin.Model) -> tuple[pin.Model, dict[str, str]]:
    """``model``, or a copy whose frames that share a name with another frame are renamed to
    unique temporary names, and ``{temporary: original}``.

    Pinocchio 4.1's ``buildReducedModel`` finds frames by name without a type (a locked joint's
    frame, a frame's previous frame), so a locked joint named like a link (SO-100's ``gripper``)
    raises "Several frames match the filter". Joint frames keep their names (the joint's name is
    how it finds them) and so does the universe frame; the others that clash are renamed, and
    their names restored on the reduced model, whose frames keep their types.
    """
    count: dict[str, int] = {}
    for frame in model.frames:
        count[frame.name] = count.get(frame.name, 0) + 1
    clashing = [
        i
        for i, frame in enumerate(model.frames)
        if i > 0 and count[frame.name] > 1 and frame.type != pin.FrameType.JOINT
    ]
    if not clashing:
        return model, {}
    copy, taken, original = model.copy(), set(count) | set(model.names), {}
    for i in clashing:
        name = copy.frames[i].name
        temporary = f"{name}#ilc_pin{i}"
        while temporary in taken:
            temporary += "_"
        taken.add(temporary)
        original[temporary] = name
        copy.frames[i].name = temporary
    return copy, original


def parse_limit_overrides(specs: Sequence[str]) -> dict[str, tuple[float, float]]:
    """Parse ``JOINT=LO:HI`` strings into ``{joint: (lo, hi)}``.

    ``LO`` and ``HI`` are floats in [rad] (or [m]); ``inf``/``-inf`` are allowed; ``pi``
    multiples such as ``-pi/2`` are accepted for convenience.
    """
    out: dict[str, tuple[float, float]] = {}
    for spec in specs:
        joint, sep, rng = spec.partition("=")
        lo_s, sep2, hi_s = rng.partition(":")
        if not sep or not sep2 or not joint:
            raise InvalidLimits(spec, float("nan"), float("nan"), "expected JOINT=LO:HI")
        try:
            lo, hi = _parse_angle(lo_s), _parse_angle(hi_s)
        except ValueError:
            raise InvalidLimits(joint, lo_s, hi_s, "bounds must be numbers") from None  # type: ignore[arg-type]
        if lo > hi:
            raise InvalidLimits(joint, lo, hi)
        out[joint] = (lo, hi)
    return out


def _parse_angle(text: str) -> float:
    """``'1.2'``, ``'-pi/2'``, ``'pi'``, ``'2*pi/5'`` -> float; ValueError otherwise."""
    s = text.strip().lower().replace(" ", "")
    if not s:
        raise ValueError(text)
    try:
        value = float(s)
    except ValueError:
        sign = -1.0 if s.startswith("-") else 1.0
        s = s.lstrip("+-")
        num, _, den = s.partition("/")
        coeff, star, pi_word = num.rpartition("*")
        if (star and pi_word != "pi") or (not star and num != "pi"):
            raise ValueError(text) from None
        value = sign * (float(coeff) if star else 1.0) * math.pi / (float(den) if den else 1.0)
    if math.isnan(value):
        raise ValueError(text)
    return value


def looks_like_degrees(given: Sequence[float]) -> bool:
    """Whether angles ``given`` [rad] look like degrees: one of them exceeds a full turn (2 pi) in
    magnitude, which no joint's limit and few joints' velocity limits [rad/s] do."""
    return max(abs(float(v)) for v in given) > 2 * math.pi


def check_narrower(
    robot: Robot, overrides: Mapping[str, tuple[float, float]], flag: str = "--limits"
) -> None:
    """Refuse (:class:`~ilc_pin.errors.WiderLimits`) an override ``(lo, hi)`` of ``overrides``
    that is wider than ``robot``'s own bounds (the URDF's: an unbounded continuous joint takes
    any), naming the joint, both ranges and, for a revolute joint, whether the numbers look like
    degrees (:func:`looks_like_degrees`); ``JointNotFound`` for an unknown joint."""
    names = robot.joint_names
    for joint, (lo, hi) in overrides.items():
        if joint not in names:
            raise JointNotFound(joint, names)
        k = names.index(joint)
        urdf = (float(robot.lower[k]), float(robot.upper[k]))
        if lo >= urdf[0] and hi <= urdf[1]:
            continue
        model = robot.model
        kind = model.joints[model.getJointId(joint)].shortname() if model.existJointName(joint) else ""
        revolute = "R" in kind.removeprefix("JointModel") and "P" not in kind.removeprefix("JointModel")
        degrees = revolute and looks_like_degrees((lo, hi))
        raise WiderLimits(flag, joint, (lo, hi), urdf, "rad" if revolute else "rad or m", degrees)
