"""The offline page: meshcat's drawing commands kept in memory, written with meshcat's viewer into
one self-contained HTML file, every mesh file stored once.

:class:`PageRecorder` stands in for the viewer's window (a ``meshcat.Visualizer(window=...)``): it
keeps the scene as meshcat-server does (per path the last object, its properties, the last
transform and animation; ``delete`` drops the subtree) and :meth:`PageRecorder.html` writes
what meshcat-server's ``get_scene`` would, with one difference: the text (or bytes) of each mesh
file is stored once in a table at the top of the page and each drawing command names its entry
(``ilc_pin:mesh:<k>``), so that the nominal ghost and the robot share their meshes, and so do two
links that draw the same file. A few lines of JavaScript put the files back into the commands
before the viewer reads them, in the order they were sent.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

__all__ = ["MESH_REF", "PageRecorder"]

MESH_REF = "ilc_pin:mesh:"
"""Prefix of a mesh file's entry number, in place of the file in a drawing command."""

_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title></head>
<body>
<div id="meshcat-pane"></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  const meshes = {meshes};
  const commands = {commands};
  const REF = {ref};
  const bytes = (b64) => Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  const file = (k) => (typeof meshes[k] === "string" ? meshes[k] : bytes(meshes[k].b64));
  const resolve = (o) => {{
    if (!o) return;
    if (typeof o.data === "string" && o.data.startsWith(REF)) o.data = file(+o.data.slice(REF.length));
    (o.children || []).forEach(resolve);
  }};
  const handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = (cmd) => {{
    if (cmd.type === "set_object") {{
      resolve(cmd.object.object);
      (cmd.object.geometries || []).forEach(resolve);
    }}
    handle(cmd);
  }};
  for (const c of commands) viewer.handle_command_bytearray(bytes(c.slice(c.indexOf(",") + 1)));
}})();
</script>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</body>
</html>
"""


class _Node:
    __slots__ = ("animation", "children", "object", "properties", "transform")

    def __init__(self) -> None:
        self.children: dict[str, _Node] = {}
        self.object: dict | None = None
        self.properties: list[dict] = []
        self.transform: dict | None = None
        self.animation: dict | None = None

    def walk(self):
        yield self
        for child in self.children.values():
            yield from child.walk()


def _viewer_js() -> str:
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")


def _script_json(value: Any) -> str:
    """``value`` as JSON that cannot end the ``<script>`` it sits in."""
    return json.dumps(value).replace("</", "<\\/")


class PageRecorder:
    """A meshcat window that records the scene for :meth:`html` (see the module docstring)."""

    web_url = "file:"  # what meshcat.Visualizer asks a window for; a page has no server

    def __init__(self) -> None:
        self._root = _Node()

    def _node(self, path: str, create: bool = True) -> _Node | None:
        node = self._root
        for name in (p for p in path.split("/") if p):
            if name not in node.children:
                if not create:
                    return None
                node.children[name] = _Node()
            node = node.children[name]
        return node

    def send(self, command) -> None:
        """Apply one meshcat command (``set_object``, ``set_transform``, ``set_property``,
        ``set_animation``, ``delete``) as meshcat-server does."""
        data = command.lower()
        kind, path = data["type"], data["path"]
        if kind == "delete":
            names = [p for p in path.split("/") if p]
            parent = self._node("/".join(names[:-1]), create=False) if names else None
            if not names:
                self._root = _Node()
            elif parent is not None:
                parent.children.pop(names[-1], None)
            return
        node = self._node(path)
        assert node is not None
        if kind == "set_object":
            node.object, node.properties = data, []
        elif kind == "set_transform":
            node.transform = data
        elif kind == "set_property":
            node.properties.append(data)
        elif kind == "set_animation":
            node.animation = data
        else:
            raise ValueError(f"unknown meshcat command {kind!r}")

    def commands(self) -> list[dict]:
        """The scene as drawing commands, in meshcat-server's order (depth first: each node's
        object, properties, transform, animation)."""
        out: list[dict] = []
        for node in self._root.walk():
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            for last in (node.transform, node.animation):
                if last is not None:
                    out.append(last)
        return out

    def html(self, title: str) -> str:
        """The page: meshcat's viewer, the mesh table and the commands (see the module docstring)."""
        import umsgpack

        table: list[Any] = []
        index: dict[str | bytes, int] = {}

        def ref(data):
            if not isinstance(data, (str, bytes)) or len(data) < 1024:  # a file, not a reference
                return data
            if data not in index:
                index[data] = len(table)
                table.append(data if isinstance(data, str) else {"b64": base64.b64encode(data).decode()})
            return f"{MESH_REF}{index[data]}"

        def shared(obj: dict) -> dict:
            obj = dict(obj)
            if obj.get("type") in ("_meshfile_object", "_meshfile_geometry", "_meshfile") and "data" in obj:
                obj["data"] = ref(obj["data"])
            if "children" in obj:
                obj["children"] = [shared(child) for child in obj["children"]]
            return obj

        encoded = []
        for command in self.commands():
            if command["type"] == "set_object":
                scene = dict(command["object"])
                scene["object"] = shared(scene["object"])
                scene["geometries"] = [shared(g) for g in scene.get("geometries", [])]
                command = {**command, "object": scene}
            packed = base64.b64encode(umsgpack.packb(command)).decode()
            encoded.append(f"data:application/octet-binary;base64,{packed}")
        return _PAGE.format(
            title=html.escape(title),
            viewer_js=_viewer_js(),
            meshes=_script_json(table),
            commands=_script_json(encoded),
            ref=json.dumps(MESH_REF),
        )
