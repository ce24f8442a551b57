"""Worn URDFs from nominal ones: longer or shorter links, offset joints, heavier links, a payload.

A wear specification changes the translation ``t`` of joint origins (the position of a joint's
frame in its parent link's frame, i.e. the preceding link's length and direction)::

    t' = s_J t + d_J + n_J          s_J from --scale JOINT=FACTOR    (dimensionless, default 1)
                                    d_J from --offset JOINT=dx,dy,dz [m], default 0
                                    n_J ~ N(0, SIGMA^2 I_3)          from --random SIGMA [m]
    R' = R Rot(axis_J, z_J)         z_J from --zero-offset JOINT=RAD  (a revolute or continuous
                                    joint's encoder offset: its origin turned about its own axis)

Random wear draws ``n_J`` for every joint of the file in document order, three components per
joint, from ``numpy.random.default_rng(seed)``: the same seed gives the same worn robot. Joint
rotations (``rpy``), axes, limits, meshes and every other element are not changed.

Values beyond what a worn arm plausibly has are refused unless ``--force``
(:func:`check_plausible`, :class:`~ilc_pin.errors.ImplausibleWear`): a zero offset above
:data:`MAX_ZERO_OFFSET` (0.2 rad, 11.5 deg: an encoder is off by milliradians; 2 means degrees
typed for radians), an offset above :data:`MAX_OFFSET` (5 % of the file's longest chain of joint
origins, :func:`chain_length`: the ``--plausible`` default a measurement is held to, so a twin
worn by more could not be measured; 3 means millimetres typed for metres), a scale outside
:data:`SCALE_RANGE` (0.8-1.2: a link 20 % longer or shorter is another robot; 2 means a
percentage typed for a factor), and a ``--random`` sigma whose typical offset ``sqrt(3) sigma``
exceeds :data:`MAX_OFFSET`.

``--mass-scale LINK=F`` and ``--payload KG`` make a dynamically worn twin: heavier links and a
tool load, written into the links' ``<inertial>`` elements by :mod:`ilc_pin.inertials` (where
the formulas are).

:mod:`ilc_pin.urdf_reader` reads the nominal model (joint names, types, axes and origins) from
the file's own XML tree (lxml); the output is that tree with only the changed ``<origin>``
attributes rewritten (``xyz``, and ``rpy`` for a zero offset; and the robot's name, when asked),
so every other element stays as written (a URDF library's writer that re-serialises its model
loses tags: yourdfpy's, measured on example-robot-data 6.0.0, drops ``<transmission>``,
``<gazebo>``, ``<mimic>``, ``<safety_controller>`` and extra ``<dynamics>`` attributes). The
result is checked: read back by the same reader (the intended origins, the same joints, types,
links and axes) and loaded in Pinocchio. Relative mesh paths are rewritten so that they still
resolve from the output file's folder; ``package://`` and absolute URIs are kept as they are.
"""

from __future__ import annotations

import math
import os
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigurationError, ImplausibleWear, JointNotFound, RobotLoadError
from .inertials import LinkChange, check_inertials, wear_inertials
from .urdf_reader import URDFModel, parse_urdf, read_urdf, read_urdf_tree, urdf_model

__all__ = [
    "JointChange",
    "MAX_OFFSET",
    "MAX_ZERO_OFFSET",
    "SCALE_RANGE",
    "UnknownWearJoint",
    "WearSpec",
    "WornURDF",
    "chain_length",
    "check_plausible",
    "load_urdf_model",
    "make_wear_spec",
    "parse_wear_spec",
    "patch_urdf",
    "wear_urdf",
    "write_worn_urdf",
]


MAX_ZERO_OFFSET = 0.2
"""The largest ``--zero-offset`` [rad] accepted without ``--force``."""

MAX_OFFSET = 0.05
"""The largest ``--offset`` (its length), as a fraction of the file's longest chain, accepted
without ``--force``; ``sqrt(3)`` times ``--random``'s sigma is held to it too."""

SCALE_RANGE = (0.8, 1.2)
"""The ``--scale`` factors accepted without ``--force``."""


class UnknownWearJoint(JointNotFound):
    """A ``--scale``/``--offset`` joint that is not in the URDF (any joint type may be worn)."""

    def __init__(self, name: str, joints: Sequence[str], path: str):
        super().__init__(name, joints)
        self.path = path
        self.args = (f"unknown joint {name!r} in {path}; joints of the file: {', '.join(self.joints)}",)


@dataclass(frozen=True)
class WearSpec:
    """How to wear a robot.

    Attributes:
        scale: ``{joint: s}``, factor on the joint origin's translation (dimensionless, > 0).
        offset: ``{joint: (dx, dy, dz)}`` added to the translation, in the parent link frame [m].
        sigma: standard deviation of the random offset of every joint origin [m] (0: none).
        seed: seed of the random offsets.
        zero_offset: ``{joint: z}``, a rotation of a revolute joint's origin about its axis [rad].
        mass_scale: ``{link: F}``, factor on the link's mass and inertia tensor (> 0).
        payload: a point mass [kg] (>= 0) added at the origin of the payload link's frame.
        payload_link: the link that carries the payload (default: see the module's docstring).
        force: accept values beyond what a worn arm plausibly has (:func:`check_plausible`).
    """

    scale: Mapping[str, float] = field(default_factory=dict)
    offset: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    sigma: float = 0.0
    seed: int = 0
    zero_offset: Mapping[str, float] = field(default_factory=dict)
    mass_scale: Mapping[str, float] = field(default_factory=dict)
    payload: float = 0.0
    payload_link: str | None = None
    force: bool = False

    def __post_init__(self) -> None:
        for joint, factor in self.scale.items():
            if not (math.isfinite(factor) and factor > 0):
                raise ConfigurationError(f"--scale {joint}={factor}: the factor must be a finite number > 0")
        for joint, delta in self.offset.items():
            if len(delta) != 3 or not all(math.isfinite(v) for v in delta):
                raise ConfigurationError(f"--offset {joint}={delta}: need three finite numbers dx,dy,dz [m]")
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise ConfigurationError(f"--random {self.sigma}: SIGMA must be a finite number >= 0 [m]")
        for joint, angle in self.zero_offset.items():
            if not math.isfinite(angle):
                raise ConfigurationError(
                    f"--zero-offset {joint}={angle}: the angle must be a finite number [rad]"
                )
        for link, factor in self.mass_scale.items():
            if not (math.isfinite(factor) and factor > 0):
                raise ConfigurationError(
                    f"--mass-scale {link}={factor}: the factor must be a finite number > 0"
                )
        if not (math.isfinite(self.payload) and self.payload >= 0):
            raise ConfigurationError(f"--payload {self.payload}: the mass must be a finite number >= 0 [kg]")

    @property
    def empty(self) -> bool:
        """True when the specification changes nothing."""
        kinematic = self.scale or self.offset or self.sigma != 0 or self.zero_offset
        return not kinematic and not self.mass_scale and self.payload == 0

    def to_args(self) -> list[str]:
        """The specification as ``ilc-pin wear`` flags (a canonical form, for run.json)."""
        out: list[str] = []
        for joint, factor in self.scale.items():
            out += ["--scale", f"{joint}={factor!r}"]
        for joint, (dx, dy, dz) in self.offset.items():
            out += ["--offset", f"{joint}={dx!r},{dy!r},{dz!r}"]
        for joint, angle in self.zero_offset.items():
            out += ["--zero-offset", f"{joint}={angle!r}"]
        if self.sigma:
            out += ["--random", repr(self.sigma), "--seed", str(self.seed)]
        for link, factor in self.mass_scale.items():
            out += ["--mass-scale", f"{link}={factor!r}"]
        if self.payload:
            out += ["--payload", repr(self.payload)]
        if self.payload_link is not None:
            out += ["--payload-link", self.payload_link]
        if self.force:
            out += ["--force"]
        return out

    def __str__(self) -> str:
        return shlex.join(self.to_args())


@dataclass(frozen=True)
class JointChange:
    """One joint origin before and after wear; translations in the parent link frame [m], the
    zero offset about the joint's axis [rad]."""

    joint: str
    before: tuple[float, float, float]
    after: tuple[float, float, float]
    zero: float = 0.0

    @property
    def delta(self) -> float:
        """``||t' - t||`` [m]."""
        return float(np.linalg.norm(np.subtract(self.after, self.before)))


@dataclass(frozen=True)
class WornURDF:
    """A worn URDF in memory: its bytes and what changed."""

    xml: bytes
    changes: list[JointChange]
    name: str
    links: list[LinkChange] = field(default_factory=list)


# ---------------------------------------------------------------------------- parsing
def _parse_joint_value(flag: str, text: str, expected: str) -> tuple[str, float]:
    """``JOINT=NUMBER`` -> ``(joint, number)``; the error names ``flag`` and the ``expected`` form."""
    joint, sep, value = text.partition("=")
    try:
        if not sep or not joint:
            raise ValueError
        return joint.strip(), float(value)
    except ValueError:
        raise ConfigurationError(f"{flag} {text!r}: expected {expected}") from None


def _parse_offset(text: str) -> tuple[str, tuple[float, float, float]]:
    joint, sep, value = text.partition("=")
    try:
        parts = [float(v) for v in value.split(",")]
        if not sep or not joint or len(parts) != 3:
            raise ValueError
        return joint.strip(), (parts[0], parts[1], parts[2])
    except ValueError:
        raise ConfigurationError(
            f"--offset {text!r}: expected JOINT=dx,dy,dz in metres, e.g. joint6=0,0,0.003"
        ) from None


def _parse_number(flag: str, text: str, kind: type):
    try:
        return kind(text)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        raise ConfigurationError(f"invalid wear specification: {flag} {text!r} is not {what}") from None


def make_wear_spec(
    scale: Sequence[str] = (),
    offset: Sequence[str] = (),
    sigma: float = 0.0,
    seed: int = 0,
    zero_offset: Sequence[str] = (),
    *,
    mass_scale: Sequence[str] = (),
    payload: float = 0.0,
    payload_link: str | None = None,
    force: bool = False,
) -> WearSpec:
    """A :class:`WearSpec` from ``JOINT=FACTOR``, ``JOINT=DX,DY,DZ``, ``JOINT=RAD`` and
    ``LINK=F`` items (each joint or link once per kind), a payload [kg] and its link, and
    ``force`` (accept implausible values)."""
    scales = _per_joint(
        "--scale", scale, lambda t: _parse_joint_value("--scale", t, "JOINT=FACTOR, e.g. joint3=1.02")
    )
    offsets = _per_joint("--offset", offset, _parse_offset)
    zeros = _per_joint(
        "--zero-offset",
        zero_offset,
        lambda t: _parse_joint_value("--zero-offset", t, "JOINT=RAD, e.g. joint2=0.002"),
    )
    masses = _per_joint(
        "--mass-scale",
        mass_scale,
        lambda t: _parse_joint_value("--mass-scale", t, "LINK=FACTOR, e.g. link7=1.5"),
        "link",
    )
    return WearSpec(
        scales, offsets, float(sigma), int(seed), zeros, masses, float(payload), payload_link, bool(force)
    )


def _per_joint(flag: str, items: Sequence[str], parse, what: str = "joint") -> dict:
    """``{joint: value}`` from ``parse(item) -> (joint, value)`` of each item, each joint (or
    link, ``what``) once."""
    out: dict = {}
    for text in items:
        joint, value = parse(text)
        if joint in out:
            raise ConfigurationError(f"{flag}: {what} {joint!r} given twice")
        out[joint] = value
    return out


_SPEC_FLAGS = (
    "--scale",
    "--offset",
    "--zero-offset",
    "--random",
    "--seed",
    "--mass-scale",
    "--payload",
    "--payload-link",
)


def parse_wear_spec(spec: str | Sequence[str]) -> WearSpec:
    """Parse a wear specification written with ``ilc-pin wear``'s flags.

    ``"--scale joint3=1.02 --offset joint6=0,0,0.003"`` (one string, split like a shell does) or
    the same as a list of tokens; ``--scale``, ``--offset``, ``--zero-offset`` and ``--mass-scale``
    repeat, ``--random SIGMA``, ``--seed N``, ``--payload KG`` and ``--payload-link LINK`` once each
    (the last one counts), ``--flag=value`` works too; ``--force`` (no value) accepts implausible
    values.
    """
    try:
        tokens = shlex.split(spec) if isinstance(spec, str) else list(spec)
    except ValueError as exc:
        raise ConfigurationError(f"invalid wear specification: {exc}") from None
    items: dict[str, list[str]] = {flag: [] for flag in _SPEC_FLAGS}
    pos, force = 0, False
    while pos < len(tokens):
        flag, eq, value = tokens[pos].partition("=")
        if flag == "--force" and not eq:
            force, pos = True, pos + 1
            continue
        if flag not in items:
            raise ConfigurationError(
                f"invalid wear specification: unrecognized {tokens[pos]!r}; expected "
                f"{', '.join(_SPEC_FLAGS)}, --force"
            )
        if not eq:
            pos += 1
            if pos == len(tokens) or tokens[pos].startswith("--"):
                raise ConfigurationError(f"invalid wear specification: {flag} needs a value")
            value = tokens[pos]
        items[flag].append(value)
        pos += 1
    sigma = _parse_number("--random", items["--random"][-1], float) if items["--random"] else 0.0
    seed = _parse_number("--seed", items["--seed"][-1], int) if items["--seed"] else 0
    payload = _parse_number("--payload", items["--payload"][-1], float) if items["--payload"] else 0.0
    return make_wear_spec(
        items["--scale"],
        items["--offset"],
        sigma,
        seed,
        items["--zero-offset"],
        mass_scale=items["--mass-scale"],
        payload=payload,
        payload_link=items["--payload-link"][-1] if items["--payload-link"] else None,
        force=force,
    )


# ---------------------------------------------------------------------------- plausible wear
def chain_length(model: URDFModel) -> float:
    """The longest chain of the file [m]: the largest sum of joint-origin distances ``||t_J||``
    from a root link to a leaf."""
    below: dict[str, list] = {}
    for joint in model.joints:
        below.setdefault(joint.parent, []).append(joint)
    children = {joint.child for joint in model.joints}
    reach: dict[str, float] = {}
    order = [link for link in model.links if link not in children]
    stack = [(link, False) for link in order]
    while stack:  # depth first, the children of a link before it
        link, done = stack.pop()
        if done:
            reach[link] = max(
                (float(np.linalg.norm(j.xyz)) + reach.get(j.child, 0.0) for j in below.get(link, [])),
                default=0.0,
            )
            continue
        stack.append((link, True))
        stack += [(j.child, False) for j in below.get(link, []) if j.child not in reach]
    return max((reach.get(link, 0.0) for link in order), default=0.0)


def check_plausible(spec: WearSpec, model: URDFModel) -> None:
    """Refuse (:class:`~ilc_pin.errors.ImplausibleWear`) a value of ``spec`` beyond what a worn arm
    plausibly has (see the module docstring), unless ``spec.force``."""
    if spec.force:
        return
    for joint, angle in spec.zero_offset.items():
        if abs(angle) > MAX_ZERO_OFFSET:
            what = f"an encoder offset of {math.degrees(angle):.1f} deg"
            raise ImplausibleWear("--zero-offset", joint, angle, what, f"at most {MAX_ZERO_OFFSET:g} rad",
                                  "degrees typed for radians?")  # fmt: skip
    length = chain_length(model)
    bound = (
        f"at most {100 * MAX_OFFSET:g} % of the chain's {length:.3g} m, {1e3 * MAX_OFFSET * length:.1f} mm"
    )
    for joint, delta in spec.offset.items():
        size = float(np.linalg.norm(delta))
        if size > MAX_OFFSET * length:
            what = f"the joint's origin moved by {1e3 * size:.1f} mm"
            given = ",".join(f"{v:g}" for v in delta)
            raise ImplausibleWear("--offset", joint, given, what, bound, "millimetres typed for metres?")
    lo, hi = SCALE_RANGE
    for joint, factor in spec.scale.items():
        if not lo <= factor <= hi:
            what = f"the link {100 * abs(factor - 1):.0f} % {'longer' if factor > 1 else 'shorter'}"
            raise ImplausibleWear("--scale", joint, factor, what, f"a factor of {lo:g} to {hi:g}",
                                  "a percentage typed for a factor? 1.02 is 2 % longer.")  # fmt: skip
    if math.sqrt(3) * spec.sigma > MAX_OFFSET * length:
        what = f"each joint origin moved by about {1e3 * math.sqrt(3) * spec.sigma:.1f} mm (sqrt(3) sigma)"
        raise ImplausibleWear("--random", None, spec.sigma, what, bound, "millimetres typed for metres?")


# ---------------------------------------------------------------------------- wearing
def load_urdf_model(path: str | Path) -> URDFModel:
    """The links and joints of a URDF file (:func:`ilc_pin.urdf_reader.read_urdf`).

    Raises:
        RobotLoadError: missing file, not XML, not a URDF, or a malformed link or joint.
    """
    return read_urdf(path)


def _fmt(v: float) -> str:
    v = float(v)
    return repr(0.0 if v == 0 else v)


def _rebase_mesh_paths(root, source_dir: Path, target_dir: Path | None) -> None:
    """Relative mesh/texture paths: relative to ``target_dir`` instead, or absolute (``None``)."""
    if target_dir is not None and source_dir.resolve() == target_dir.resolve():
        return
    for element in root.iter("mesh", "texture"):
        fname = element.get("filename")
        if not fname or "://" in fname or os.path.isabs(fname):
            continue
        full = (source_dir / fname).absolute()
        element.set(
            "filename", str(full) if target_dir is None else os.path.relpath(full, target_dir.absolute())
        )


def wear_urdf(
    nominal: str | Path,
    spec: WearSpec,
    *,
    name: str | None = None,
    out_dir: str | Path | None = None,
    absolute_meshes: bool = False,
    tool_frame: str | None = None,
) -> WornURDF:
    """The worn URDF of ``nominal`` under ``spec``, in memory (nothing is written).

    Args:
        nominal: path of the nominal URDF.
        spec: the wear to apply.
        name: the worn robot's name (default: ``<nominal name>_worn``).
        out_dir: the folder the result will be written to (relative mesh paths are rebased).
        absolute_meshes: make relative mesh paths absolute instead (the result can then be
            written anywhere).
        tool_frame: the tool's frame (a link, or a joint whose child link carries the tool), where
            ``spec.payload`` goes when ``spec.payload_link`` is not given
            (:func:`ilc_pin.inertials.payload_link`).

    Raises:
        RobotLoadError: the nominal file is missing, not XML, not a URDF, has a malformed joint
            or inertial, or the result does not read back as intended or does not load in Pinocchio.
        UnknownWearJoint: a joint of ``spec`` is not in the file (a :class:`JointNotFound` that
            lists every joint of the file, fixed ones included).
        UnknownWearLink: a link of ``spec`` is not in the file (the line lists its links; a
            :class:`ConfigurationError`).
        ImplausibleWear: a value beyond what a worn arm plausibly has, without ``spec.force``
            (:func:`check_plausible`; a :class:`ConfigurationError`).
        ConfigurationError: a link to mass-scale without mass; a payload whose link is ambiguous.
        ConfigurationError: a ``--scale`` joint whose origin has no translation (scaling it would
            change nothing), naming the joints of its branch that have one.
    """
    path = Path(nominal)
    tree = read_urdf_tree(path)
    model = urdf_model(tree.getroot(), str(path))
    joints = {j.name: j for j in model.joints}
    names = [j.name for j in model.joints]
    for joint in list(spec.scale) + list(spec.offset) + list(spec.zero_offset):
        if joint not in joints:
            raise UnknownWearJoint(joint, names, str(path))
    for joint, factor in spec.scale.items():
        if not np.any(joints[joint].xyz):
            raise ConfigurationError(
                f"--scale {joint}={factor:g}: the origin of {joint!r} is at its parent link's frame (xyz 0 0 "
                "0), so scaling it changes nothing; joints of its branch with a link to scale: "
                f"{', '.join(_branch_links(model, joint)) or 'none'}"
            )
    check_plausible(spec, model)
    rng = np.random.default_rng(spec.seed)
    noise = {j: rng.normal(0.0, spec.sigma, 3) for j in names} if spec.sigma > 0 else {}
    changes: dict[str, tuple[np.ndarray, float]] = {}
    for joint in names:
        if (
            joint not in spec.scale
            and joint not in spec.offset
            and joint not in noise
            and joint not in spec.zero_offset
        ):
            continue
        before = joints[joint].xyz
        after = spec.scale.get(joint, 1.0) * before + np.asarray(spec.offset.get(joint, (0.0, 0.0, 0.0)))
        after = after + noise.get(joint, np.zeros(3))
        changes[joint] = (after - before, float(spec.zero_offset.get(joint, 0.0)))
    worn_name = name or f"{tree.getroot().get('name', path.stem)}_worn"
    links = wear_inertials(
        tree.getroot(), model, spec.mass_scale, spec.payload, spec.payload_link, tool_frame=tool_frame
    )
    return _patch(path, tree, model, changes, worn_name, out_dir, absolute_meshes, links)


def _branch_links(model: URDFModel, joint: str, most: int = 6) -> list[str]:
    """Up to ``most`` joints above and below ``joint`` in the tree whose origin has a translation
    (what ``--scale`` can lengthen), nearest first: ``'LF_KFE (0.285 m)'``."""
    by_child = {j.child: j for j in model.joints}
    below: dict[str, list] = {}
    for j in model.joints:
        below.setdefault(j.parent, []).append(j)
    start = next(j for j in model.joints if j.name == joint)
    found = []
    up = by_child.get(start.parent)
    frontier = list(below.get(start.child, []))
    while (up is not None or frontier) and len(found) < most:
        for j in ([up] if up is not None else []) + frontier:
            if np.any(j.xyz) and len(found) < most:
                found.append(f"{j.name} ({float(np.linalg.norm(j.xyz)):.3g} m)")
        up = by_child.get(up.parent) if up is not None else None
        frontier = [k for j in frontier for k in below.get(j.child, [])]
    return found


def _rpy(rotation: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw of ``rotation`` (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    import pinocchio as pin

    return np.asarray(pin.rpy.matrixToRpy(rotation), dtype=float)


def patch_urdf(
    nominal: str | Path,
    changes: Mapping[str, tuple[Sequence[float], float]],
    *,
    name: str,
    out_dir: str | Path | None = None,
    absolute_meshes: bool = False,
) -> WornURDF:
    """``nominal``'s URDF with joint origins changed, in memory: ``changes[joint] = (dxyz, zero)``
    adds ``dxyz`` [m] to the origin's translation (parent link frame) and turns the origin by
    ``zero`` [rad] about the joint's axis (``R' = R Rot(axis, zero)``, written as ``rpy``). Only
    those attributes of the original XML are rewritten (and the robot's name); the result is
    read back (the intended origins, nothing else changed) and loaded in Pinocchio.

    Raises:
        RobotLoadError: the file is missing or unreadable, or the result does not load.
        UnknownWearJoint: a joint is not in the file.
        ConfigurationError: a zero offset for a joint that does not rotate.
    """
    path = Path(nominal)
    tree = read_urdf_tree(path)
    return _patch(path, tree, urdf_model(tree.getroot(), str(path)), changes, name, out_dir, absolute_meshes)


def _patch(
    path: Path, tree, model: URDFModel, changes, name: str, out_dir, absolute_meshes: bool, links=()
) -> WornURDF:
    """:func:`patch_urdf` on the file's parsed XML ``tree`` and its ``model`` (whose link
    inertials the :class:`LinkChange` ``links`` already changed)."""
    from lxml import etree

    joints = {j.name: j for j in model.joints}
    names = [j.name for j in model.joints]
    for joint in changes:
        if joint not in joints:
            raise UnknownWearJoint(joint, names, str(path))
    root = tree.getroot()
    elements = {e.get("name"): e for e in root.findall("joint")}
    done = []
    for joint in names:
        if joint not in changes:
            continue
        dxyz, zero = changes[joint]
        origin_now = joints[joint].origin
        before = origin_now[:3, 3].copy()
        after = before + np.asarray(dxyz, dtype=float)
        element = elements[joint]
        origin = element.find("origin")
        if origin is None:
            origin = etree.SubElement(element, "origin", rpy="0 0 0")
        origin.set("xyz", " ".join(_fmt(v) for v in after))
        if zero:
            if joints[joint].type not in ("revolute", "continuous"):
                raise ConfigurationError(
                    f"--zero-offset {joint}: a {joints[joint].type} joint does not rotate; zero offsets "
                    "are for revolute and continuous joints"
                )
            axis = _unit(joints[joint].axis, joint, str(path))
            turned = origin_now[:3, :3] @ _rotation(axis, zero)
            origin.set("rpy", " ".join(_fmt(v) for v in _rpy(turned)))
        done.append(JointChange(joint, tuple(before.tolist()), tuple(after.tolist()), float(zero)))  # type: ignore[arg-type]
    root.set("name", name)
    if absolute_meshes:
        _rebase_mesh_paths(root, path.parent, None)
    elif out_dir is not None:
        _rebase_mesh_paths(root, path.parent, Path(out_dir))
    xml = _serialise(tree)
    _check_result(xml, done, str(path), model)
    check_inertials(xml, links, str(path))
    return WornURDF(xml, done, name, list(links))


def _unit(axis: np.ndarray, joint: str, label: str) -> np.ndarray:
    """``axis`` normalised (a zero axis cannot be turned about)."""
    norm = float(np.linalg.norm(axis))
    if norm == 0:
        raise RobotLoadError(label, f"joint {joint!r}: its <axis xyz> is zero")
    return axis / norm


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    x = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * x + (1 - math.cos(angle)) * (x @ x)


def _serialise(tree) -> bytes:
    """The document as bytes, with the comments around the root element kept on their own lines."""
    from lxml import etree

    root = tree.getroot()
    encoding = tree.docinfo.encoding or "UTF-8"
    parts = [f"<?xml version='1.0' encoding='{encoding}'?>".encode()]
    parts += [
        etree.tostring(node, encoding=encoding, with_tail=False) for node in root.itersiblings(preceding=True)
    ][::-1]
    parts.append(etree.tostring(root, encoding=encoding, with_tail=False))
    parts += [etree.tostring(node, encoding=encoding, with_tail=False) for node in root.itersiblings()]
    return b"\n".join(parts) + b"\n"


def _check_result(xml: bytes, changes: Sequence[JointChange], label: str, nominal: URDFModel) -> None:
    """The worn file must read back with the intended origins and nothing else changed (the same
    joints, types, links and axes), and load in Pinocchio."""
    import pinocchio as pin

    worn = parse_urdf(xml, f"worn {label}")
    _same_joints(worn, nominal, f"worn {label}")
    changed = {c.joint: c for c in changes}
    for want, got in zip(nominal.joints, worn.joints, strict=True):
        change = changed.get(want.name)
        if change is None:
            if not np.array_equal(got.origin, want.origin):  # pragma: no cover - self-check
                raise RobotLoadError(f"worn {label}", f"joint {want.name}: its origin changed")
            continue
        if not np.allclose(got.xyz, change.after, rtol=0, atol=1e-15):  # pragma: no cover - self-check
            raise RobotLoadError(
                f"worn {label}", f"joint {want.name} origin is {got.xyz}, not {change.after}"
            )
        rotation = want.origin[:3, :3]
        if change.zero:
            rotation = rotation @ _rotation(_unit(want.axis, want.name, label), change.zero)
        if not np.allclose(got.origin[:3, :3], rotation, rtol=0, atol=1e-12):  # pragma: no cover
            raise RobotLoadError(f"worn {label}", f"joint {want.name}: the rotation is not the intended one")
    try:
        pin.buildModelFromXML(xml.decode())
    except Exception as exc:  # noqa: BLE001 - pinocchio raises bare RuntimeError
        raise RobotLoadError(f"worn {label}", f"Pinocchio could not parse the result ({exc})") from None


def _same_joints(worn: URDFModel, nominal: URDFModel, label: str) -> None:
    """Wearing changes origins only: the same links, and joints of the same names, types, links
    and axes, in the same order."""

    def shape(model: URDFModel):
        return model.links, [(j.name, j.type, j.parent, j.child, tuple(j.axis)) for j in model.joints]

    if shape(worn) != shape(nominal):  # pragma: no cover - self-check
        raise RobotLoadError(label, "its links or joints differ from the nominal's beyond the origins")


def write_worn_urdf(
    nominal: str | Path, out: str | Path, spec: WearSpec, *, name: str | None = None
) -> WornURDF:
    """Wear ``nominal`` under ``spec`` and write the result to ``out`` atomically."""
    from .files import write_bytes_atomic

    out = Path(out)
    if out.is_dir():
        raise ConfigurationError(f"output {out} is a directory; give a file name such as {out / 'worn.urdf'}")
    worn = wear_urdf(nominal, spec, name=name, out_dir=out.parent)
    write_bytes_atomic(out, worn.xml)
    return worn
