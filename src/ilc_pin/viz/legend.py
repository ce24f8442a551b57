"""The legend: which colour is which path, fixed to the camera in the top-left corner.

MeshCat has no legend widget and its static page has no place for HTML, so the legend is
geometry in the scene: a group under the camera object (``/Cameras/default/rotated/<object>``),
so that it stays put on screen while the view orbits, drawn without depth test after everything
else. Each row is a colour swatch (a plane, or a sphere for the limit marker) and a label: a
MeshCat ``_text`` texture, which the page draws into a 256 x 256 canvas with the browser's own
monospace font (no network, no font file). The canvas centres its text, so every label is padded
to the same length: the rows line up on the left.

Camera-local frame: x right, y up, the camera looks down -z. Sizes are fractions of the half
height of the view at the legend's depth; the left edge assumes the window is at least as wide
as it is tall (wider windows move the legend slightly right of the corner, never off screen).
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .connection import Raw
from .geometry import rgb_int

__all__ = ["LEGEND_DEPTH", "LEGEND_PATH", "LegendRow", "draw_legend", "legend_layout"]

LEGEND_PATH = "/Cameras/default/rotated/<object>/ilc_pin_legend"
"""The legend's group: a child of the camera object, so it moves with the camera."""
LEGEND_DEPTH = 1.0  # [m] in front of the camera; drawn without depth test, so only its size matters
LABEL_CHARS = 20  # every label padded to this many characters (monospace: left-aligned rows)
LABEL_FONT_PX = 20  # font size in the 256 px canvas: 20 characters of 0.6 em fit its width
CANVAS_PX = 256  # meshcat's _text canvas
MONO_EM = 0.6  # advance of a monospace character [em] (DejaVu/Liberation Mono: 0.60)
RENDER_ORDER = 1000  # after the scene: the legend is drawn over the robot and the paths
PANEL_RGBA = (1.0, 1.0, 1.0, 0.8)

# Layout in units of the view's half height at LEGEND_DEPTH (600 px window: 1 unit = 300 px).
MARGIN, ROW_PITCH, TEXT_HEIGHT = 0.04, 0.072, 0.042
SWATCH_WIDTH, SWATCH_HEIGHT, SWATCH_GAP = 0.13, 0.03, 0.035


@dataclass(frozen=True)
class LegendRow:
    """One line of the legend: swatch colours (left to right, a ramp when several), a label."""

    name: str  # node name under the legend group
    label: str
    colors: tuple[tuple[float, float, float], ...]
    opacity: float = 1.0
    sphere: bool = False  # a disc-like sphere (limit markers) instead of a bar


def legend_layout(rows: Sequence[LegendRow], half_fov_deg: float) -> dict[str, np.ndarray]:
    """Node name -> (4, 4) pose in the legend group (the camera frame) of every part.

    Parts: ``panel``; per row ``<name>/swatch_<k>`` and ``<name>/label``. Also returned under
    ``size/<part>``: (width, height) of the part [m], for the drawing and for tests.
    """
    h = LEGEND_DEPTH * math.tan(math.radians(half_fov_deg))
    left, top = -h + MARGIN * h, h - MARGIN * h
    text_left = left + (SWATCH_WIDTH + SWATCH_GAP) * h
    side = TEXT_HEIGHT * h * CANVAS_PX / LABEL_FONT_PX  # label plane: the whole canvas
    text_px = LABEL_CHARS * MONO_EM * LABEL_FONT_PX
    out: dict[str, np.ndarray] = {}

    def put(name: str, x: float, y: float, w: float, hh: float) -> None:
        pose = np.eye(4)
        pose[:3, 3] = (x, y, -LEGEND_DEPTH)
        out[name] = pose
        out["size/" + name] = np.array([w, hh])

    for i, row in enumerate(rows):
        y = top - (i + 0.5) * ROW_PITCH * h
        n = len(row.colors)
        w = SWATCH_WIDTH * h / n
        for k in range(n):
            put(f"{row.name}/swatch_{k}", left + (k + 0.5) * w, y, w, SWATCH_HEIGHT * h)
        # the canvas draws the text centred, baseline at mid height: glyphs sit 0.35 em above it
        x = text_left + 0.5 * side - 0.5 * (CANVAS_PX - text_px) / CANVAS_PX * side
        put(f"{row.name}/label", x, y - 0.35 * LABEL_FONT_PX / CANVAS_PX * side, side, side)
    right = text_left + text_px / CANVAS_PX * side
    bottom = top - len(rows) * ROW_PITCH * h
    pad = 0.5 * MARGIN * h
    put("panel", 0.5 * (left + right), 0.5 * (top + bottom), right - left + 2 * pad, top - bottom + 2 * pad)
    out["panel"][2, 3] -= 1e-3 * LEGEND_DEPTH  # behind the rows (drawn first: lower render order)
    return out


def _mesh(geometry: dict, material: dict, pose: np.ndarray, order: int, texture: dict | None = None) -> dict:
    """A three.js object JSON (what meshcat's ``set_object`` sends) of one unlit overlay mesh."""
    geometry = {"uuid": str(uuid.uuid4()), **geometry}
    material = {
        "uuid": str(uuid.uuid4()),
        "type": "MeshBasicMaterial",
        "transparent": True,
        "depthTest": False,
        "depthWrite": False,
        "side": 2,
        **material,
    }
    textures = []
    if texture is not None:
        textures = [{"uuid": str(uuid.uuid4()), **texture}]
        material["map"] = textures[0]["uuid"]
    return {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": [geometry],
        "materials": [material],
        "textures": textures,
        "images": [],
        "object": {
            "uuid": str(uuid.uuid4()),
            "type": "Mesh",
            "geometry": geometry["uuid"],
            "material": material["uuid"],
            "matrix": list(pose.T.flatten()),  # column-major
            "renderOrder": order,
        },
    }


def draw_legend(vis, rows: Sequence[LegendRow], half_fov_deg: float) -> None:
    """Draw ``rows`` into the legend group under the camera of ``vis`` (replacing an old one)."""
    layout = legend_layout(rows, half_fov_deg)
    group = vis[LEGEND_PATH]
    group.delete()

    def send(name: str, obj: dict) -> None:
        node = group[name]
        node.window.send(Raw({"type": "set_object", "path": node.path.lower(), "object": obj}))

    w, hh = layout["size/panel"]
    plane = {"type": "PlaneGeometry", "width": float(w), "height": float(hh)}
    color = {"color": rgb_int(PANEL_RGBA), "opacity": PANEL_RGBA[3]}
    send("panel", _mesh(plane, color, layout["panel"], RENDER_ORDER))
    for row in rows:
        for k, rgb in enumerate(row.colors):
            part = f"{row.name}/swatch_{k}"
            w, hh = layout["size/" + part]
            if row.sphere:
                shape = {"type": "SphereGeometry", "radius": float(0.5 * hh), "widthSegments": 16}
            else:
                shape = {"type": "PlaneGeometry", "width": float(w), "height": float(hh)}
            color = {"color": rgb_int(rgb), "opacity": float(row.opacity)}
            send(part, _mesh(shape, color, layout[part], RENDER_ORDER + 1))
        part = f"{row.name}/label"
        w, hh = layout["size/" + part]
        text = {
            "type": "_text",
            "text": row.label.ljust(LABEL_CHARS),  # longer labels: the canvas shrinks the font
            "font_size": LABEL_FONT_PX,
            "font_face": "monospace",
        }
        plane = {"type": "PlaneGeometry", "width": float(w), "height": float(hh)}
        send(part, _mesh(plane, {"color": 0xFFFFFF}, layout[part], RENDER_ORDER + 1, text))
