"""Link inertials of a URDF: read them, scale them, add a point mass (the dynamic side of wear).

A link's ``<inertial>`` gives its mass ``m`` [kg], the centre of mass ``c`` [m] and the inertia
about it [kg m^2] in the frame ``(xyz, rpy)`` of the link frame; read as ``(m, c, R I R^T)`` in
the link frame. ``ilc-pin wear``'s dynamic flags change them::

    m' = F m,  c' = c,  I' = F I             F from --mass-scale LINK=F (> 0; the link must have mass)
    m' = m + P                                P from --payload KG (>= 0), a point mass at the origin
    c' = (m c + P 0) / m'                     of the payload link's frame (for the tool's link, the
    I' = R I R^T + m S(c - c') + P S(0 - c')  tool point); S(d) = |d|^2 I_3 - d d^T: the
                                              parallel-axis theorem

The payload link is ``--payload-link LINK``, else the tool's link when the caller knows it
(``tool_frame``: a link of that name, else the child of a joint of that name), else the file's
only leaf link (a link that is no joint's parent); with several leaves (grippers, fingers) it must
be named. Mass scaling comes first, the payload (unscaled) after. A scaled link keeps its
``<inertial>`` frame; a link with a payload gets ``xyz = c'``, ``rpy = "0 0 0"``. Every other
element and attribute of the file stays as written (the same lxml tree as :mod:`ilc_pin.wear`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import ConfigurationError, RobotLoadError
from .urdf_reader import URDFModel, rpy_matrix

__all__ = [
    "LinkChange",
    "UnknownWearLink",
    "check_inertials",
    "payload_link",
    "read_inertial",
    "wear_inertials",
]

_INERTIA = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}


class UnknownWearLink(ConfigurationError):
    """A ``--mass-scale``/``--payload-link`` link that is not in the URDF."""

    def __init__(self, name: str, links: Sequence[str], path: str, flag: str):
        self.name, self.links, self.path, self.flag = name, list(links), path, flag
        super().__init__(
            f"{flag}: unknown link {name!r} in {path}; links of the file: {', '.join(self.links)}"
        )


@dataclass(frozen=True)
class LinkChange:
    """One link's ``<inertial>`` before and after wear, in the link frame: mass [kg], centre of
    mass [m], inertia about the centre of mass (3, 3) [kg m^2]."""

    link: str
    mass: tuple[float, float]
    com: tuple[tuple[float, float, float], tuple[float, float, float]]
    inertia: tuple[np.ndarray, np.ndarray]


def payload_link(model: URDFModel, link: str | None = None, tool_frame: str | None = None) -> str:
    """The link that carries a payload: ``link`` when given; else the link of ``tool_frame`` (a
    link of that name, else the child link of a joint of that name); else the file's only leaf
    link (no joint's parent).

    Raises:
        UnknownWearLink: the named link (or tool frame) is not in the file.
        ConfigurationError: no link is named and the file has several leaf links.
    """
    links = list(model.links)
    if link is not None:
        if link not in links:
            raise UnknownWearLink(link, links, model.source, "--payload-link")
        return link
    if tool_frame is not None:
        if tool_frame in links:
            return tool_frame
        for joint in model.joints:
            if joint.name == tool_frame:
                return joint.child
        raise UnknownWearLink(tool_frame, links, model.source, "--payload (the tool frame)")
    parents = {j.parent for j in model.joints}
    leaves = [name for name in links if name not in parents]
    if len(leaves) != 1:
        raise ConfigurationError(
            f"--payload: {model.source} has {len(leaves)} leaf links ({', '.join(leaves)}); name the one "
            "that carries the tool with --payload-link LINK"
        )
    return leaves[0]


def _fmt(v: float) -> str:
    v = float(v)
    return repr(0.0 if v == 0 else v)


def _numbers(element, attribute: str, default: str, count: int, link: str, label: str) -> np.ndarray:
    text = element.get(attribute, default) if element is not None else default
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
        if values.shape != (count,) or not np.all(np.isfinite(values)):
            raise ValueError
    except ValueError:
        raise RobotLoadError(
            label, f"link {link!r}: <inertial> {attribute}={text!r} is not {count} finite numbers"
        ) from None
    return values


def read_inertial(link, label: str = "URDF") -> tuple[float, np.ndarray, np.ndarray]:
    """A ``<link>`` element's ``(mass [kg], centre of mass (3,) [m], inertia about it (3, 3)
    [kg m^2])``, both in the link frame (the inertial's ``rpy`` applied: ``R I R^T``); zeros
    without an ``<inertial>``.

    Raises:
        RobotLoadError: a value that is not a number (``label`` names the file).
    """
    name = link.get("name", "")
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    origin = inertial.find("origin")
    com = _numbers(origin, "xyz", "0 0 0", 3, name, label)
    rotation = rpy_matrix(_numbers(origin, "rpy", "0 0 0", 3, name, label))
    (mass,) = _numbers(inertial.find("mass"), "value", "0", 1, name, label)
    element = inertial.find("inertia")
    tensor = np.zeros((3, 3))
    for key, (a, b) in _INERTIA.items():
        tensor[a, b] = tensor[b, a] = _numbers(element, key, "0", 1, name, label)[0]
    return float(mass), com, rotation @ tensor @ rotation.T


def _shift(d: np.ndarray) -> np.ndarray:
    """``|d|^2 I_3 - d d^T``: the inertia of a unit point mass at ``d`` about the origin."""
    return float(d @ d) * np.eye(3) - np.outer(d, d)


def _write_inertial(link, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
    """Set ``link``'s ``<inertial>`` (created if missing) to ``mass`` at ``com`` with ``inertia``
    in the link frame's axes (``rpy="0 0 0"``)."""
    from lxml import etree

    inertial = link.find("inertial")
    if inertial is None:
        inertial = etree.Element("inertial")
        link.insert(0, inertial)
    parts = {}
    for tag in ("origin", "mass", "inertia"):
        parts[tag] = inertial.find(tag)
        if parts[tag] is None:
            parts[tag] = etree.SubElement(inertial, tag)
    parts["origin"].set("xyz", " ".join(_fmt(v) for v in com))
    parts["origin"].set("rpy", "0 0 0")
    parts["mass"].set("value", _fmt(mass))
    for key, (a, b) in _INERTIA.items():
        parts["inertia"].set(key, _fmt(inertia[a, b]))


def _scale(link, factor: float) -> None:
    """Multiply the mass and the six inertia attributes of ``link``'s ``<inertial>`` by ``factor``."""
    inertial = link.find("inertial")
    mass = inertial.find("mass")
    mass.set("value", _fmt(float(mass.get("value")) * factor))
    element = inertial.find("inertia")
    if element is not None:
        for key in _INERTIA:
            element.set(key, _fmt(float(element.get(key, "0")) * factor))


def wear_inertials(
    root,
    model: URDFModel,
    mass_scale: Mapping[str, float],
    payload: float = 0.0,
    link: str | None = None,
    *,
    tool_frame: str | None = None,
) -> list[LinkChange]:
    """Scale the links of ``mass_scale`` ``{link: F}``, then add the point mass ``payload`` [kg] to
    :func:`payload_link` (``link``, ``tool_frame``), in the URDF's lxml ``root`` (in place; the
    formulas: the module's docstring). ``model`` is the file's :class:`URDFModel`. Returns the
    links changed, in file order.

    Raises:
        UnknownWearLink: a link not in the file. ConfigurationError: a link to scale without mass;
        an ambiguous payload link. RobotLoadError: an inertial that is not numbers.
    """
    label = model.source
    elements = {e.get("name"): e for e in root.findall("link")}
    names = list(elements)
    for name in mass_scale:
        if name not in elements:
            raise UnknownWearLink(name, names, label, "--mass-scale")
    target = payload_link(model, link, tool_frame) if payload or link is not None else None
    changed = [*mass_scale, *([target] if target is not None and payload > 0 else [])]
    before = {name: read_inertial(elements[name], label) for name in changed}
    for name, factor in mass_scale.items():
        if before[name][0] <= 0:
            raise ConfigurationError(
                f"--mass-scale {name}={factor}: link {name!r} of {label} has no mass to scale "
                "(no <inertial>, or mass 0)"
            )
        _scale(elements[name], factor)
    if target is not None and payload > 0:
        mass, com, inertia = read_inertial(elements[target], label)
        total = mass + payload
        centre = mass * com / total  # the payload sits at the link frame's origin
        _write_inertial(
            elements[target], total, centre, inertia + mass * _shift(com - centre) + payload * _shift(-centre)
        )
    out = []
    for name in names:
        if name in before:
            mass, com, inertia = read_inertial(elements[name], label)
            m0, c0, i0 = before[name]
            out.append(LinkChange(name, (m0, mass), (_triple(c0), _triple(com)), (i0, inertia)))
    return out


def _triple(v: np.ndarray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def check_inertials(xml: bytes, links: Sequence[LinkChange], label: str) -> None:
    """The worn file ``xml``'s changed ``links`` read back with the intended mass, centre of mass
    and inertia (:class:`RobotLoadError` otherwise)."""
    if not links:
        return
    from lxml import etree

    root = etree.fromstring(xml)
    elements = {e.get("name"): e for e in root.findall("link")}
    for change in links:
        mass, com, inertia = read_inertial(elements[change.link], f"worn {label}")
        if not (  # pragma: no cover - self-check
            math.isclose(mass, change.mass[1], rel_tol=1e-12)
            and np.allclose(com, change.com[1], rtol=1e-12, atol=1e-15)
            and np.allclose(inertia, change.inertia[1], rtol=1e-12, atol=1e-15)
        ):
            raise RobotLoadError(f"worn {label}", f"link {change.link}: its inertial is not the intended one")
