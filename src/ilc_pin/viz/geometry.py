"""A robot's visual geometry (Pinocchio's, from its URDF) as meshcat objects.

Meshes are sent as their files (COLLADA with its own materials, STL, OBJ); the browser parses
them. One trap of meshcat 0.3.2's viewer: a COLLADA file whose scene holds several meshes, one of
which has several materials (UR5's ``shoulder.dae``: a body in one colour, a two-colour ring),
is merged into one geometry whose material list nests the multi-material mesh's list, and three.js
draws nothing of that mesh (the UR5's joint rings: 4190 of the shoulder's 13492 triangles, 8380 of
the upper arm's 29436, 3380 of each wrist's 14074). :func:`dae_parts` splits such a file into one
document per mesh instance; each part is a single mesh, which the viewer keeps with its own
materials, and the parts of one visual are drawn together as one three.js group.
"""

from __future__ import annotations

import contextlib
import copy
import os
import re
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError, UnsupportedRobot
from ..robot import Robot
from .connection import Raw

__all__ = ["Visual", "dae_parts", "load_visuals", "mesh_object", "node_name", "rgb_int", "search_path"]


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
    corners: np.ndarray  # (8, 3) corners of the geometry's bounding box in the link frame [m]


_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
"""Rotation about x by +90 deg: three.js cylinders run along y, URDF cylinders along z."""


def node_name(name: str) -> str:
    return name.replace("/", "_") or "_"


def search_path(robot: Robot) -> str:
    """Where ``package://NAME/...`` mesh URIs of ``robot`` are looked up, in words: its package
    dirs (each must hold the folder ``NAME``), then the folders of ``ROS_PACKAGE_PATH``, which
    Pinocchio reads itself."""
    dirs = ", ".join(robot.package_dirs) or "no package dirs"
    ros = os.environ.get("ROS_PACKAGE_PATH", "")
    return f"{dirs}; ROS_PACKAGE_PATH {ros!r}" if ros else f"{dirs}; ROS_PACKAGE_PATH not set"


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of the box ``[lo, hi]``."""
    return np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)], dtype=float)


def load_visuals(robot: Robot) -> list[Visual]:
    """The visual geometry of ``robot``'s URDF, attached to the reduced model's link frames.

    Pinocchio builds the geometry directly on a reduced model (locked joints): it resolves each
    URDF link to its frame, whose placement already contains the locked joint values.

    Raises:
        RobotLoadError: a mesh that cannot be found (the message names it and the search path:
            the robot's package dirs and ``ROS_PACKAGE_PATH``) or read.
        UnsupportedRobot: a visual of a kind that cannot be drawn.
    """
    if robot.urdf_path is None:
        return []
    try:
        geom = pin.buildGeomFromUrdf(
            robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, package_dirs=list(robot.package_dirs)
        )
    except (RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        package = re.search(r"package://([^/\s]+)/", first)
        where = f"DIR/{package.group(1)} must exist" if package else "the folder holding the URI's package"
        raise RobotLoadError(
            str(robot.urdf_path),
            f"visual geometry failed to load ({first.rstrip('.')}; searched {search_path(robot)}); "
            f"give --package-dir DIR ({where}) or set ROS_PACKAGE_PATH",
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
            half = np.asarray(shape.halfSide, float)
        elif kind_name == "Sphere":
            kind, size, intrinsic = "sphere", (float(shape.radius),), np.eye(4)
            half = np.full(3, float(shape.radius))
        elif kind_name in ("Cylinder", "Capsule"):  # a capsule is drawn as its cylinder
            kind, size, intrinsic = "cylinder", (2.0 * float(shape.halfLength), float(shape.radius)), _Y_TO_Z
            half = np.array([shape.radius, shape.radius, shape.halfLength], dtype=float)
        elif Path(mesh_path).suffix.lower() in (".dae", ".stl", ".obj"):
            if not Path(mesh_path).is_file():
                raise RobotLoadError(
                    str(robot.urdf_path),
                    f"mesh {mesh_path} of {obj.name!r} not found (searched {search_path(robot)})",
                )
            kind, size, intrinsic = "mesh", (), np.eye(4)
        else:
            raise UnsupportedRobot(
                f"{robot.urdf_path}: visual {obj.name!r} of type {kind_name} ({mesh_path or 'no file'}) "
                "cannot be drawn; supported: box, sphere, cylinder, .dae/.stl/.obj meshes"
            )
        if kind == "mesh":  # coal's vertices carry the mesh scale already
            vertices = np.asarray(shape.vertices(), dtype=float).reshape(-1, 3)
            local = _box_corners(vertices.min(axis=0), vertices.max(axis=0))
        else:
            local = _box_corners(-half, half)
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
                corners=local @ link_to_geom[:3, :3].T + link_to_geom[:3, 3],
            )
        )
    return out


_MESH_PRIMITIVES = ("triangles", "polylist", "polygons", "trifans", "tristrips")
"""COLLADA primitives that three.js's loader turns into one mesh per geometry (lines are not)."""


def dae_parts(text: str) -> list[str]:
    """A COLLADA document as the documents meshcat's viewer can draw: ``[text]`` itself, or, when
    its scene instances several meshes and one of them has several primitives (materials), one
    document per mesh instance (the scene's other instances and the unused geometries removed;
    the node transforms, materials and the rest kept). Unparsable files and files with instanced
    nodes are returned whole."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return [text]
    ns = root.tag[: root.tag.index("}") + 1] if root.tag.startswith("{") else ""
    scenes, library = root.find(f"{ns}library_visual_scenes"), root.find(f"{ns}library_geometries")
    if scenes is None or library is None or root.find(f".//{ns}instance_node") is not None:
        return [text]

    def primitives(geometry_id: str) -> int:
        mesh = library.find(f"{ns}geometry[@id='{geometry_id}']/{ns}mesh")
        return 0 if mesh is None else sum(1 for e in mesh if e.tag[len(ns) :] in _MESH_PRIMITIVES)

    instances = [i.get("url", "").lstrip("#") for i in scenes.iter(f"{ns}instance_geometry")]
    meshes = [k for k, ref in enumerate(instances) if primitives(ref) > 0]
    if len(meshes) < 2 or max(primitives(instances[k]) for k in meshes) < 2:
        return [text]
    parts = []
    for keep in meshes:
        doc = copy.deepcopy(root)
        parents = {child: parent for parent in doc.iter() for child in parent}
        for k, inst in enumerate(list(doc.find(f"{ns}library_visual_scenes").iter(f"{ns}instance_geometry"))):
            if k != keep:
                parents[inst].remove(inst)
        lib = doc.find(f"{ns}library_geometries")
        for geometry in list(lib):
            if geometry.get("id") != instances[keep]:
                lib.remove(geometry)
        if ns:  # the COLLADA namespace as the default one, as in the file (no ns0: prefixes)
            for element in doc.iter():
                if isinstance(element.tag, str) and element.tag.startswith(ns):
                    element.tag = element.tag[len(ns) :]
            doc.set("xmlns", ns[1:-1])
        parts.append(ET.tostring(doc, encoding="unicode"))
    return parts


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
    own = rgba is None and visual.own_material
    parts = dae_parts(geometry.contents) if suffix == ".dae" else []
    if len(parts) > 1:
        return Raw(_parts_object(visual, parts, None if own else material.lower({"materials": []})))
    if own and suffix in (".dae", ".obj"):
        return Raw(_mesh_file_object(visual, geometry.contents, suffix[1:]))
    return geometry, material


def _parts_object(visual: Visual, parts: list[str], material: dict | None) -> dict:
    """One three.js group of the COLLADA ``parts`` of ``visual``: each a ``_meshfile_object``
    with its own materials, or (with ``material``, a lowered meshcat material) a mesh of that
    material on the part's ``_meshfile_geometry``."""
    identity = list(np.eye(4).flatten())
    geometries, children = [], []
    for text in parts:
        if material is None:
            children.append(_mesh_file_object(visual, text, "dae")["object"])
            continue
        geometry = {"uuid": str(uuid.uuid4()), "type": "_meshfile_geometry", "format": "dae", "data": text}
        geometries.append(geometry)
        children.append(
            {
                "uuid": str(uuid.uuid4()),
                "type": "Mesh",
                "geometry": geometry["uuid"],
                "material": material["uuid"],
                "matrix": identity,
            }
        )
    return {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": geometries,
        "materials": [] if material is None else [material],
        "object": {"uuid": str(uuid.uuid4()), "type": "Group", "matrix": identity, "children": children},
    }


def _mesh_file_object(visual: Visual, contents: str, fmt: str) -> dict:
    """meshcat's ``_meshfile_object``: the file's own materials, textures embedded as data URIs."""
    import base64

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
            "uuid": str(uuid.uuid4()),
            "type": "_meshfile_object",
            "format": fmt,
            "data": contents,
            "resources": resources,
            "matrix": list(np.eye(4).flatten()),
        },
    }
