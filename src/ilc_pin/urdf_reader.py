"""The links and joints of a URDF, read from its XML (lxml): what ``ilc-pin info`` prints and
what ``ilc-pin wear`` changes and checks.

Per joint: name, type, parent and child links, the origin as a (4, 4) transform (``xyz`` [m]
and ``rpy`` [rad], ``R = Rz(yaw) Ry(pitch) Rx(roll)``; identity when absent), the axis (``1 0 0``
when absent, as the URDF specification says), the limits and the mimic. Nothing else of the
file is interpreted (inertials, geometry and meshes are Pinocchio's business), so reading is
quick and needs no mesh library. A malformed joint is a one-line :class:`RobotLoadError`
naming the file and the joint. The tests cross-check this reader against yourdfpy on every
URDF they reach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import RobotLoadError

__all__ = [
    "JOINT_TYPES",
    "URDFJoint",
    "URDFLimit",
    "URDFMimic",
    "URDFModel",
    "parse_urdf",
    "read_urdf",
    "read_urdf_tree",
    "rpy_matrix",
    "urdf_model",
]

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
"""The joint types of the URDF specification."""


@dataclass(frozen=True)
class URDFLimit:
    """A joint's ``<limit>``: position bounds [rad or m], effort and velocity; ``None`` when the
    attribute is absent."""

    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None


@dataclass(frozen=True)
class URDFMimic:
    """A joint's ``<mimic>``: ``q = multiplier * q[joint] + offset``."""

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class URDFJoint:
    """One ``<joint>`` as written. ``origin`` is the joint frame in the parent link frame, a
    read-only (4, 4) transform; ``axis`` a read-only (3,) vector, as written (not normalised)."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    limit: URDFLimit | None = None
    mimic: URDFMimic | None = None

    @property
    def xyz(self) -> np.ndarray:
        """The origin's translation [m] (the preceding link)."""
        return self.origin[:3, 3]


@dataclass(frozen=True, eq=False)
class URDFModel:
    """A URDF's robot name, link names and joints, in document order; ``source`` is the file
    (or the label) the errors name."""

    name: str
    links: tuple[str, ...]
    joints: tuple[URDFJoint, ...]
    source: str

    @property
    def robot(self) -> URDFModel:
        """The model itself, for code written against yourdfpy's ``URDF.robot.joints``."""
        return self

    def joint(self, name: str) -> URDFJoint:
        """The joint ``name`` (``KeyError`` when the file has none)."""
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise KeyError(name)


def _parser():
    from lxml import etree

    return etree.XMLParser(remove_blank_text=False, resolve_entities=False)


def read_urdf_tree(path: str | Path):
    """The lxml document of the URDF file ``path``.

    Raises:
        RobotLoadError: missing file, a folder, not XML, or its root is not ``<robot>``.
    """
    from lxml import etree

    path = Path(path)
    if not path.exists():
        raise RobotLoadError(str(path), "no such file")
    if path.is_dir():
        raise RobotLoadError(str(path), "is a directory, not a URDF file")
    try:
        tree = etree.parse(str(path), _parser())
    except etree.XMLSyntaxError as exc:
        raise RobotLoadError(str(path), f"not valid XML ({exc})") from None
    except OSError as exc:
        raise RobotLoadError(str(path), exc.strerror or str(exc)) from None
    _check_root(tree.getroot(), str(path))
    return tree


def _check_root(root, source: str) -> None:
    if root.tag != "robot":
        raise RobotLoadError(source, f"not a URDF (root element <{root.tag}>, expected <robot>)")


def read_urdf(path: str | Path) -> URDFModel:
    """The links and joints of the URDF file ``path``.

    Raises:
        RobotLoadError: the file is missing or not a URDF, or a link or joint is malformed.
    """
    return urdf_model(read_urdf_tree(path).getroot(), str(path))


def parse_urdf(xml: bytes, source: str) -> URDFModel:
    """The links and joints of a URDF document in memory; errors name ``source``."""
    from lxml import etree

    try:
        root = etree.fromstring(xml, _parser())
    except etree.XMLSyntaxError as exc:
        raise RobotLoadError(source, f"not valid XML ({exc})") from None
    _check_root(root, source)
    return urdf_model(root, source)


def urdf_model(root, source: str) -> URDFModel:
    """The links and joints of the parsed ``<robot>`` element ``root``; errors name ``source``."""
    links = []
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            raise RobotLoadError(source, "a <link> without a name")
        links.append(name)
    _unique(links, "link", source)
    joints = tuple(_joint(element, source) for element in root.findall("joint"))
    _unique([j.name for j in joints], "joint", source)
    return URDFModel(root.get("name", ""), tuple(links), joints, source)


def _unique(names: list[str], kind: str, source: str) -> None:
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise RobotLoadError(source, f"two {kind}s named {name!r}")
        seen.add(name)


def _joint(element, source: str) -> URDFJoint:
    name = element.get("name")
    if not name:
        raise RobotLoadError(source, "a <joint> without a name")
    kind = element.get("type")
    if kind not in JOINT_TYPES:
        raise RobotLoadError(source, f"joint {name!r}: type {kind!r} is not one of {', '.join(JOINT_TYPES)}")
    ends = []
    for end in ("parent", "child"):
        link = element.find(end)
        if link is None or not link.get("link"):
            raise RobotLoadError(source, f"joint {name!r}: no <{end} link=...>")
        ends.append(link.get("link"))
    origin = element.find("origin")
    transform = np.eye(4)
    if origin is not None:
        xyz = _vector(origin, "xyz", "0 0 0", name, source)
        rpy = _vector(origin, "rpy", "0 0 0", name, source)
        transform[:3, :3], transform[:3, 3] = rpy_matrix(rpy), xyz
    axis_element = element.find("axis")
    axis = (
        _vector(axis_element, "xyz", "1 0 0", name, source)
        if axis_element is not None
        else np.eye(3)[0].copy()
    )
    transform.flags.writeable = False
    axis.flags.writeable = False
    return URDFJoint(
        name,
        kind,
        ends[0],
        ends[1],
        transform,
        axis,
        _limit(element, name, source),
        _mimic(element, name, source),
    )


def _vector(element, attribute: str, default: str, joint: str, source: str) -> np.ndarray:
    """Three finite numbers from ``element``'s ``attribute``."""
    text = element.get(attribute, default)
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        values = np.array([])
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise RobotLoadError(
            source, f'joint {joint!r}: <{element.tag} {attribute}="{text}"> is not three finite numbers'
        )
    return values


def _number(element, attribute: str, joint: str, source: str, default: float | None = None) -> float | None:
    text = element.get(attribute)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if math.isnan(value):
        raise RobotLoadError(source, f'joint {joint!r}: <{element.tag} {attribute}="{text}"> is not a number')
    return value


def _limit(element, joint: str, source: str) -> URDFLimit | None:
    limit = element.find("limit")
    if limit is None:
        return None
    return URDFLimit(*(_number(limit, a, joint, source) for a in ("lower", "upper", "effort", "velocity")))


def _mimic(element, joint: str, source: str) -> URDFMimic | None:
    mimic = element.find("mimic")
    if mimic is None:
        return None
    if not mimic.get("joint"):
        raise RobotLoadError(source, f"joint {joint!r}: <mimic> names no joint")
    return URDFMimic(
        mimic.get("joint"),
        _number(mimic, "multiplier", joint, source, 1.0),  # type: ignore[arg-type]
        _number(mimic, "offset", joint, source, 0.0),  # type: ignore[arg-type]
    )


def rpy_matrix(rpy) -> np.ndarray:
    """The rotation of URDF roll-pitch-yaw angles [rad]: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = math.cos(rpy[0]), math.sin(rpy[0])
    cp, sp = math.cos(rpy[1]), math.sin(rpy[1])
    cy, sy = math.cos(rpy[2]), math.sin(rpy[2])
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
