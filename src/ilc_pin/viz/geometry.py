"""A robot's visual geometry (Pinocchio's, from its URDF) as meshcat objects."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError, UnsupportedRobot
from ..robot import Robot
from .connection import Raw

__all__ = ["Visual", "load_visuals", "mesh_object", "node_name", "rgb_int"]


@dataclass(frozen=True)
class Visual:
    """One visual of a link: what to draw and where, relative to the link frame."""

    link: str  # frame name (node robot/<link>)
    name: str  # geometry object name (node robot/<link>/<name>)
    kind: str  # "box" | "sphere" | "cylinder" | "mesh"
    size: tuple[float, ...]  # box (x, y, z) lengths, sphere (r,), cylinder (length, r) [m]
    mesh_path: str
    rgba: tuple[float, float, float, float]
    own_material: bool  # mesh keeps the colours of its file (URDF gave no material)
    transform: np.ndarray  # (4, 4) link -> drawn object, including the mesh scale


_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
"""Rotation about x by +90 deg: three.js cylinders run along y, URDF cylinders along z."""


def node_name(name: str) -> str:
    return name.replace("/", "_") or "_"


def load_visuals(robot: Robot) -> list[Visual]:
    """The visual geometry of ``robot``'s URDF, attached to the reduced model's link frames.

    Pinocchio builds the geometry directly on a reduced model (locked joints): it resolves each
    URDF link to its frame, whose placement already contains the locked joint values.
    """
    if robot.urdf_path is None:
        return []
    try:
        geom = pin.buildGeomFromUrdf(
            robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, package_dirs=list(robot.package_dirs)
        )
    except (RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        dirs = ", ".join(robot.package_dirs) or "none"
        raise RobotLoadError(
            str(robot.urdf_path), f"visual geometry failed to load ({first}; package dirs: {dirs})"
        ) from None
    out = []
    for obj in geom.geometryObjects:
        frame = robot.model.frames[obj.parentFrame]
        if frame.parentJoint != obj.parentJoint:
            raise UnsupportedRobot(
                f"{robot.urdf_path}: visual {obj.name!r} is attached to joint {obj.parentJoint} "
                f"but to frame {frame.name!r} of joint {frame.parentJoint}"
            )
        link_to_geom = (frame.placement.inverse() * obj.placement).homogeneous
        scale = np.diag(np.append(np.asarray(obj.meshScale, float), 1.0))
        shape = obj.geometry
        kind_name = type(shape).__name__
        rgba = tuple(float(c) for c in obj.meshColor)
        mesh_path = str(obj.meshPath or "")
        own = not obj.overrideMaterial
        if kind_name == "Box":
            kind, size, intrinsic = "box", tuple(2.0 * np.asarray(shape.halfSide, float)), np.eye(4)
        elif kind_name == "Sphere":
            kind, size, intrinsic = "sphere", (float(shape.radius),), np.eye(4)
        elif kind_name in ("Cylinder", "Capsule"):  # a capsule is drawn as its cylinder
            kind, size, intrinsic = "cylinder", (2.0 * float(shape.halfLength), float(shape.radius)), _Y_TO_Z
        elif Path(mesh_path).suffix.lower() in (".dae", ".stl", ".obj"):
            if not Path(mesh_path).is_file():
                raise RobotLoadError(str(robot.urdf_path), f"mesh {mesh_path} of {obj.name!r} not found")
            kind, size, intrinsic = "mesh", (), np.eye(4)
        else:
            raise UnsupportedRobot(
                f"{robot.urdf_path}: visual {obj.name!r} of type {kind_name} ({mesh_path or 'no file'}) "
                "cannot be drawn; supported: box, sphere, cylinder, .dae/.stl/.obj meshes"
            )
        out.append(
            Visual(
                link=frame.name,
                name=obj.name,
                kind=kind,
                size=size,
                mesh_path=mesh_path,
                rgba=rgba,  # type: ignore[arg-type]
                own_material=own and kind == "mesh",
                transform=link_to_geom @ scale @ intrinsic,
            )
        )
    return out


def rgb_int(rgb: Sequence[float]) -> int:
    r, g, b = (min(255, max(0, int(round(255 * c)))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def mesh_object(mc, visual: Visual, rgba: Sequence[float] | None) -> tuple[Any, Any] | Raw:
    """A meshcat geometry + material for ``visual``; a raw object when the mesh keeps its colours."""
    mg = mc.geometry
    color = rgba if rgba is not None else visual.rgba
    material = mg.MeshPhongMaterial(color=rgb_int(color), opacity=float(color[3]))
    if visual.kind == "box":
        return mg.Box(list(visual.size)), material
    if visual.kind == "sphere":
        return mg.Sphere(visual.size[0]), material
    if visual.kind == "cylinder":
        return mg.Cylinder(visual.size[0], visual.size[1]), material
    suffix = Path(visual.mesh_path).suffix.lower()
    if suffix == ".stl":
        geometry = mg.StlMeshGeometry.from_file(visual.mesh_path)
    else:
        text = Path(visual.mesh_path).read_text(errors="replace")
        geometry = mg.MeshGeometry(text, suffix[1:])
    if rgba is None and visual.own_material and suffix in (".dae", ".obj"):
        return Raw(_mesh_file_object(visual, geometry.contents, suffix[1:]))
    return geometry, material


def _mesh_file_object(visual: Visual, contents: str, fmt: str) -> dict:
    """meshcat's ``_meshfile_object``: the file's own materials, textures embedded as data URIs."""
    import base64
    import uuid
    import xml.etree.ElementTree as ET

    resources: dict[str, str] = {}
    if fmt == "dae":
        with contextlib.suppress(ET.ParseError):
            for node in ET.fromstring(contents).iter():
                if node.tag.endswith("init_from") and node.text and not node.text.startswith("#"):
                    image = Path(visual.mesh_path).parent / node.text.strip()
                    if image.is_file():
                        mime = "jpeg" if image.suffix.lower() in (".jpg", ".jpeg") else "png"
                        data = base64.b64encode(image.read_bytes()).decode()
                        resources[node.text.strip()] = f"data:image/{mime};base64,{data}"
    return {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": [],
        "materials": [],
        "object": {
            "uuid": str(uuid.uuid1()),
            "type": "_meshfile_object",
            "format": fmt,
            "data": contents,
            "resources": resources,
            "matrix": list(np.eye(4).flatten()),
        },
    }
