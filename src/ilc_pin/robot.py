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
  of its own and moves with its leader). When Pinocchio cannot build them (4.1 refuses a leader
  that comes after its follower in the tree, or one the file does not have: romeo, talos_full_v2,
  alex_psyonic_hands), only those with both joints on the tool's chain are kept: a follower off
  the chain is an ordinary joint, locked with the others, and one on the chain whose leader is
  off it is locked at ``multiplier * leader + offset``, the leader at its lock (see
  :func:`load_robot`). A floating or planar joint on the tool's chain is refused with one line.
* **the default tool** is the last frame of the tree (an arm's tool, as URDFs are written) when a
  joint moves it, else the end of the longest chain of movable joints (a legged robot whose last
  frame is a sensor on its base): :func:`default_tool`; :attr:`Robot.tools` lists every chain's
  end with the joints that move it (what ``ilc-pin info`` offers for ``--ee``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Collection, Mapping, Sequence
from copy import deepcopy
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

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
    "chain_ends",
    "check_narrower",
    "default_tool",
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
        tools: the frames at the end of a chain of movable joints in the URDF, each with the
            number of joints that move it (:func:`chain_ends`: the candidates for the tool).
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
    tools: tuple[tuple[str, int], ...] = ()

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
    def frozen(self) -> list[str]:
        """Joints whose bounds are equal (``lower = upper``: a URDF ``<limit>`` without ``lower``
        and ``upper`` reads as 0 and 0): they cannot move."""
        return [n for n, lo, hi in zip(self.joint_names, self.lower, self.upper, strict=True) if lo == hi]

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


def _chain(model: pin.Model, frame_id: int) -> list[int]:
    """The joints (ids > 0) from the root link to frame ``frame_id``, root first."""
    return [j for j in model.supports[model.frames[frame_id].parentJoint] if j > 0]


def _chain_ends(model: pin.Model, passive: Collection[str] = ()) -> list[tuple[int, int]]:
    """``(frame id, joints)`` of :func:`chain_ends`, in frame order."""
    parents = {frame.parentFrame for frame in model.frames}
    out = []
    for i in range(1, len(model.frames)):
        if i in parents:
            continue
        chain = _chain(model, i)
        if any(model.joints[j].nq > 1 for j in chain):
            continue
        count = sum(1 for j in chain if model.joints[j].nq == 1 and model.names[j] not in passive)
        if count:
            out.append((i, count))
    return out


def chain_ends(model: pin.Model, passive: Collection[str] = ()) -> list[tuple[str, int]]:
    """The frames at the end of a chain of movable joints, in the model's frame order, each with
    the number of one-coordinate joints (revolute, prismatic, continuous) that move it: the frames
    no other frame hangs from whose chain has such a joint and no floating or planar one. Mimic
    followers (no coordinate) and the joints named in ``passive`` are not counted."""
    return [(model.frames[i].name, count) for i, count in _chain_ends(model, passive)]


def default_tool(model: pin.Model, passive: Collection[str] = ()) -> str | None:
    """The end-effector frame :func:`load_robot` uses when none is given: the model's last frame
    when a joint moves it (an arm's tool, as URDFs are usually written), else the end of the
    longest chain of :func:`chain_ends` (the last of the longest in frame order: a legged robot's
    last foot, when its last frame is a sensor on the base); ``None`` when no frame moves."""
    ends = _chain_ends(model, passive)
    if not ends:
        return None
    if ends[-1][0] == len(model.frames) - 1:
        return model.frames[ends[-1][0]].name
    longest = max(count for _, count in ends)
    return model.frames[[i for i, count in ends if count == longest][-1]].name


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
    if not root.get("name"):  # what urdfdom checks first, printing to stderr before it fails
        raise RobotLoadError(str(path), "the <robot> element has no name (a URDF needs one)")
    if root.find("link") is None:
        raise RobotLoadError(str(path), "no <link> element (a URDF needs at least one)")
    links = {link.get("name") for link in root.findall("link")}
    for joint in root.findall("joint"):
        for end in ("parent", "child"):
            element = joint.find(end)
            link = element.get("link") if element is not None else None
            if link not in links:
                what = (
                    f"{end} link {link!r} is not a <link> of the file" if link else f"has no <{end} link=...>"
                )
                raise RobotLoadError(str(path), f"joint {joint.get('name')!r}: {what}")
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

    Mimic joints are Pinocchio's (``mimic=True``). When Pinocchio cannot build them (a leader
    after its follower in the tree, a leader the file does not have), the file is read as
    Pinocchio reads it by default (mimic joints as plain joints) to find the tool's chain, and
    only the mimic joints whose follower and leader are both on that chain are kept: a follower
    off the chain is locked like any joint off it, a follower on the chain whose leader is off it
    is locked (:attr:`Robot.locked`) at ``multiplier * leader + offset``, the leader at its lock
    value or at 0 projected onto its bounds. A follower on the chain whose leader is not in the
    file is refused, naming both.

    Args:
        urdf: path of the URDF file.
        ee: end-effector frame; default: :func:`default_tool` (the last frame when a joint moves
            it, else the end of the longest chain of movable joints).
        package_dirs: folders that contain the packages of ``package://`` mesh URIs.
        lock: joints to remove from the model, with the value each is locked at.
        limits: per-joint ``(lower, upper)`` overrides of the URDF limits.
        name: display name; default: the URDF's robot name.

    Raises:
        RobotLoadError: missing file, invalid XML, not a URDF, or Pinocchio cannot parse it.
        UnsupportedRobot: no movable joint, no joint moving ``ee``, or a joint with more than one
            coordinate on its chain.
        FrameNotFound / JointNotFound / InvalidLimits: bad ``ee``, ``lock`` or ``limits``.
    """
    path = Path(urdf)
    root = _check_urdf_file(path)
    continuous = _continuous_as_revolute(root)
    passive = {j.get("name", "") for j in root.findall("joint") if j.find("mimic") is not None}
    lock = dict(lock or {})
    try:
        built = _build(root, path, ee, lock, continuous)
    except _PinocchioRefused as refused:
        if root.find("joint/mimic") is None:
            raise refused.error from None
        root, ee, followers, kept = _mimics_on_chain(root, path, ee, lock)
        lock = {**lock, **followers}
        try:
            built = _build(root, path, ee, lock, continuous)
        except _PinocchioRefused as again:
            if not kept:
                raise again.error from None
            pairs = ", ".join(f"{f} follows {leader}" for f, leader in kept)
            raise RobotLoadError(
                str(path),
                f"Pinocchio could not build the mimic joints on the chain to {ee!r} ({pairs}): {again.error}",
            ) from None
    kept_joints = set(_coordinate_joints(built.model))
    movable = set(_coordinate_joints(built.full))
    robot = Robot(
        model=built.model,
        frame_name=built.ee,
        lower=built.lower,
        upper=built.upper,
        urdf_path=path,
        package_dirs=tuple(str(p) for p in package_dirs),
        locked=lock,
        name=name or root.get("name", path.stem),
        continuous=tuple(j for j in continuous if j in kept_joints),
        off_chain=tuple(j for j in built.off_chain if j in movable),
        tools=tuple(chain_ends(built.full, passive)),  # mimic followers never count
    )
    return robot.with_limits(limits) if limits else robot


class _PinocchioRefused(Exception):
    """Pinocchio could not build or reduce the model; ``error`` is what the user is told."""

    def __init__(self, error: Exception):
        super().__init__(str(error))
        self.error = error


class _Built(NamedTuple):
    full: pin.Model  # the whole file
    model: pin.Model  # the tool's chain, the rest locked
    lower: np.ndarray
    upper: np.ndarray
    ee: str
    off_chain: list[str]


def _first_line(exc: Exception) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _parse(root: ET.Element, path: Path, mimic: bool) -> pin.Model:
    try:
        return pin.buildModelFromXML(ET.tostring(root, encoding="unicode"), mimic=mimic)
    except Exception as exc:  # noqa: BLE001 - pinocchio raises bare RuntimeError/ValueError
        error = RobotLoadError(str(path), f"Pinocchio could not parse it ({_first_line(exc)})")
        raise _PinocchioRefused(error) from None


def _tools_text(ends: Sequence[tuple[str, int]], most: int = 12) -> str:
    """``'RR_foot (3 joints), ...'``: the chain ends with the most joints first."""
    ranked = sorted(ends, key=lambda end: -end[1])
    text = ", ".join(f"{frame} ({count} joint{'s' * (count != 1)})" for frame, count in ranked[:most])
    return text + (f", and {len(ranked) - most} more (ilc-pin info)" if len(ranked) > most else "")


def _build(root: ET.Element, path: Path, ee: str | None, lock: Mapping[str, float], continuous) -> _Built:
    """The whole model of ``root`` and the tool's chain (Pinocchio's refusals as
    :class:`_PinocchioRefused`, the user's mistakes as their errors)."""
    full = _parse(root, path, mimic=True)
    if full.nq == 0:
        raise UnsupportedRobot(f"{path}: the URDF has no movable joint")
    movable = _coordinate_joints(full)
    ee = ee or default_tool(full)
    if ee is None:
        raise UnsupportedRobot(
            f"{path}: no frame is moved by a revolute, prismatic or continuous joint (its movable joints, "
            f"{', '.join(movable)}, are floating or planar)"
        )
    chain = _chain(full, find_frame(full, ee))
    multi = [j for j in chain if full.joints[j].nq > 1]
    if multi:
        kinds = ", ".join(f"{full.names[j]} ({full.joints[j].shortname()})" for j in multi)
        raise UnsupportedRobot(
            f"{path}: joints {kinds} on the chain to {ee!r} have more than one coordinate (floating or "
            "planar); ilc_pin handles revolute, prismatic, continuous and mimic joints"
        )
    if not any(full.joints[j].nq == 1 for j in chain):
        where = f" (it is fixed to the root link {full.frames[1].name!r})" if not chain else ""
        raise UnsupportedRobot(
            f"{path}: no joint moves {ee!r}{where}; frames that joints move: {_tools_text(chain_ends(full))}"
        )
    lower = np.array(full.lowerPositionLimit, dtype=float)
    upper = np.array(full.upperPositionLimit, dtype=float)
    for joint in continuous:
        k = full.joints[full.getJointId(joint)].idx_q
        lower[k], upper[k] = -np.inf, np.inf
    for joint in lock:  # a mimic follower may be named too (it has no value of its own)
        if joint not in list(full.names)[1:]:
            raise JointNotFound(joint, movable)
    off_chain = [
        full.names[j] for j in range(1, full.njoints) if j not in chain and full.names[j] not in lock
    ]
    model, lower, upper = _reduce(full, path, lower, upper, lock, off_chain)
    if model.nq == 0:
        locked = [full.names[j] for j in chain if full.names[j] in lock]
        raise UnsupportedRobot(
            f"{path}: every movable joint of the chain to {ee!r} is locked ({', '.join(locked)})"
        )
    return _Built(full, model, lower, upper, ee, off_chain)


def _mimics_on_chain(
    root: ET.Element, path: Path, ee: str | None, lock: Mapping[str, float]
) -> tuple[ET.Element, str | None, dict[str, float], list[tuple[str, str]]]:
    """For a file whose mimic joints Pinocchio cannot build: ``(a copy of root keeping only the
    mimic joints with both joints on the tool's chain, the tool, {follower on the chain whose
    leader is off it: its value}, [(follower, leader) kept])``. The chain is found on the file
    read as Pinocchio does by default (mimic joints as plain joints); the default tool does not
    count followers. A follower's value is ``multiplier * leader + offset`` [rad or m], the leader
    at its ``lock`` value or at 0 projected onto its bounds (as :func:`_reduce` locks it)."""
    plain = _parse(root, path, mimic=False)
    mimics = {
        j.get("name", ""): j.find("mimic") for j in root.findall("joint") if j.find("mimic") is not None
    }
    ee = ee or default_tool(plain, passive=set(mimics))
    if ee is None:
        return root, ee, {}, []
    chain = {plain.names[j] for j in _chain(plain, find_frame(plain, ee))}
    joints = {j.get("name") for j in root.findall("joint")}
    copy = deepcopy(root)
    followers: dict[str, float] = {}
    kept = []
    for joint in copy.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is None:
            continue
        follower, leader = joint.get("name", ""), mimic.get("joint", "")
        if follower in chain and leader in chain:
            kept.append((follower, leader))
            continue
        joint.remove(mimic)
        if follower not in chain:
            continue
        if leader not in joints:
            raise RobotLoadError(
                str(path),
                f"the mimic joint {follower!r} on the chain to {ee!r} follows {leader!r}, which is "
                "not a joint of the file",
            )
        k = plain.joints[plain.getJointId(leader)].idx_q
        value = lock.get(leader, min(max(0.0, plain.lowerPositionLimit[k]), plain.upperPositionLimit[k]))
        followers[follower] = float(mimic.get("multiplier", 1)) * float(value) + float(mimic.get("offset", 0))
    return copy, ee, followers, kept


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
        error = UnsupportedRobot(
            f"{path}: cannot lock {', '.join(lock) or 'the joints off the tool chain'} ({_first_line(exc)})"
        )
        raise _PinocchioRefused(error) from None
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
