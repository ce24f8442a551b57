"""MeshCat views of a learning run: the trials live in a browser, and a self-contained HTML replay.

This module only places geometry; every number it draws comes from the trial records, the robot
models (forward kinematics for link poses) and the reference. meshcat is imported lazily.

Scene layout (MeshCat paths; every pose below ``/meshcat/ilc_pin`` is in the robot's world
frame, the frame of :meth:`ilc_pin.robot.Robot.link_placements`)::

    /meshcat/ilc_pin                       translated by -c (c: centre of the working area)
        robot/<link>                       the worn robot (the plant): one node per link frame,
            robot/<link>/<geometry>        its visuals, fixed relative to the link
            robot/<link>/limit_<joint>     red marker at the joint, visible when it sits at a limit
        ghost/<link>/<geometry>            the nominal model at the same joints, translucent
        paths/reference                    y_ref (green)
        paths/trial_<k>                    y of trial k, colour ramp pale -> dark blue
        paths/latest                       y of the latest trial (orange, larger)
        paths/desired                      y_des of the latest trial: the corrected path the IK got

MeshCat's orbit camera always turns about the three.js origin and meshcat 0.3.2 cannot move its
target, so the scene (with ``/Grid`` and ``/Axes``) is shifted by ``-c`` instead and the camera is
placed relative to the origin: looking down ``z`` for planar arms, a three-quarter view for 3-D
robots.

Server processes: :class:`MeshcatServer` runs meshcat's server listening on 127.0.0.1 only
and stops it on :meth:`~MeshcatServer.stop`, when garbage-collected, at interpreter exit, and (on
Linux, through ``PR_SET_PDEATHSIG``) when the parent dies from a signal such as SIGTERM or SIGKILL.
Nothing here waits for a browser (no ``vis.wait()``, no ``get_image()``); every request to the
server has a timeout, after which the live view switches itself off and the run goes on.
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import subprocess
import sys
import threading
import warnings
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pinocchio as pin

from .errors import ConfigurationError, RobotLoadError, UnsupportedRobot
from .files import ensure_dir, write_text_atomic
from .ilc import TrialRecord
from .robot import Robot
from .task import Task

__all__ = ["LiveViewer", "MeshcatServer", "View", "ViewerDisconnected", "working_area", "write_replay_html"]

ROOT = "ilc_pin"
"""Name of this package's subtree under ``/meshcat``."""

REFERENCE_RGB = (0.10, 0.70, 0.25)  # drawn with larger points: a band the trials converge into
DESIRED_RGB = (0.80, 0.20, 0.80)
LATEST_RGB = (1.00, 0.80, 0.00)
FIRST_TRIAL_RGB = (0.60, 0.75, 0.95)
LAST_TRIAL_RGB = (0.05, 0.15, 0.50)
LIMIT_RGB = (0.90, 0.05, 0.05)
GHOST_RGBA = (0.55, 0.80, 1.00, 0.35)
BACKGROUND_RGB = ((0.97, 0.97, 0.98), (0.72, 0.75, 0.82))  # top, bottom: light, for contrast
REFERENCE_SCALE, LATEST_SCALE = 2.2, 1.4  # point sizes relative to the trial paths
CAMERA_FOV_DEG = 75.0  # meshcat's default perspective camera
POINTS_PER_SEGMENT = 8  # paths are drawn as dense points: WebGL lines are 1 px wide


class ViewerDisconnected(RuntimeError):
    """The meshcat-server did not answer within the timeout (it died or hangs)."""


def _import_meshcat():
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated ioloop module
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat  # noqa: F401
            import meshcat.animation
            import meshcat.geometry
            import umsgpack  # noqa: F401
            import zmq  # noqa: F401
    except ImportError as exc:
        raise ConfigurationError(f"the viewer needs meshcat ({exc}); pip install meshcat") from None
    return meshcat


# ---------------------------------------------------------------------------- server process
def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=5)
    if proc.stdout is not None:
        with contextlib.suppress(OSError):
            proc.stdout.close()


_SERVER_MAIN = """
import ctypes, os, signal, sys

# Die with the parent (Linux): PR_SET_PDEATHSIG = 1. Set here, after exec, rather than in a
# preexec_fn, which can deadlock when the parent has threads (Playwright's, say).
try:
    ctypes.CDLL(None).prctl(1, int(signal.SIGKILL), 0, 0, 0)
except (OSError, AttributeError):
    pass
if os.getppid() != int(sys.argv[1]):  # the parent is already gone
    sys.exit(1)

# meshcat.servers.zmqserver, with its web server bound to 127.0.0.1 as well (meshcat 0.3.2 binds
# the zmq socket to 127.0.0.1 but lets tornado listen on every interface).
from meshcat.servers.zmqserver import ZMQWebSocketBridge

class LoopbackBridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kwargs: listen(port, address=self.host, **kwargs)
        return app

bridge = LoopbackBridge(host="127.0.0.1")
print("zmq_url=" + bridge.zmq_url)
print("web_url=" + bridge.web_url)
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


class MeshcatServer:
    """A meshcat-server subprocess listening on 127.0.0.1 only (ports from 6000 / 7000 upwards).

    The server is meshcat's own ``ZMQWebSocketBridge``; its web server is made to listen on the
    loopback address too (meshcat 0.3.2's binds every interface).

    Attributes:
        zmq_url: where commands go, ``tcp://127.0.0.1:<port>``.
        web_url: the page to open in a browser, ``http://127.0.0.1:<port>/static/``.
        pid: the server's process id.

    The process is stopped by :meth:`stop` (idempotent), by the context manager, when this
    object is garbage-collected, at interpreter exit, and when the parent process dies.
    """

    def __init__(self, timeout: float = 20.0):
        _import_meshcat()
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_MAIN, str(os.getpid())],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # Ctrl-C in a terminal goes to us, not to the server
        )
        self._finalizer = weakref.finalize(self, _kill, self._proc)
        lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=_drain, args=(self._proc.stdout, lines), daemon=True).start()
        urls: dict[str, str] = {}
        said: list[str] = []
        try:
            while len(urls) < 2:
                line = lines.get(timeout=timeout)
                if line is None:
                    last = said[-1] if said else "no output"
                    raise ConfigurationError(
                        f"meshcat-server exited at start-up with code {self._proc.wait(timeout=5)} ({last})"
                    )
                said.append(line)
                key, sep, value = line.partition("=")
                if sep and key in ("zmq_url", "web_url"):
                    urls[key] = value
        except queue.Empty:
            self.stop()
            raise ConfigurationError(f"meshcat-server did not report its URLs within {timeout} s") from None
        except BaseException:
            self.stop()
            raise
        self.zmq_url = urls["zmq_url"]
        self.web_url = urls["web_url"]
        self.pid = self._proc.pid

    @property
    def running(self) -> bool:
        return self._proc.poll() is None

    def stop(self) -> None:
        """Kill the server process and reap it (idempotent)."""
        self._finalizer()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _drain(stream, lines: queue.Queue) -> None:
    """Read the server's output to the end (so it never blocks on a full pipe)."""
    try:
        for raw in iter(stream.readline, b""):
            lines.put(raw.decode("utf-8", "replace").strip())
    except (OSError, ValueError):
        pass
    lines.put(None)


# ---------------------------------------------------------------------------- zmq connection
class _Raw:
    """A pre-lowered meshcat command (for object types meshcat-python cannot build)."""

    def __init__(self, data: dict):
        self.data = data

    def lower(self) -> dict:
        return self.data


class _Window:
    """meshcat's ZeroMQ protocol (type, path, msgpack) on one REQ socket, with timeouts.

    A drop-in for ``meshcat.visualizer.ViewerWindow`` (``send``, ``get_scene``, ``web_url``) that
    never blocks for longer than ``timeout`` and prints nothing.
    """

    def __init__(self, zmq_url: str, timeout: float):
        import zmq

        self._zmq = zmq
        self.zmq_url = zmq_url
        self.timeout = float(timeout)
        self._socket = None
        probe = self._connect()
        try:
            self.web_url = self._exchange_on(probe, [b"url"]).decode("utf-8")
        except ViewerDisconnected:
            raise ConfigurationError(
                f"no meshcat-server answers at {zmq_url} within {self.timeout:g} s "
                "(start one with `meshcat-server`, or leave out the URL to start one)"
            ) from None
        finally:
            probe.close(linger=0)
        # meshcat's own client reconnects after asking for the URL (the server's receive
        # callback misbehaves otherwise); do the same.
        self._socket = self._connect()

    def _connect(self):
        zmq = self._zmq
        sock = zmq.Context.instance().socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVTIMEO, int(self.timeout * 1000))
        sock.setsockopt(zmq.SNDTIMEO, int(self.timeout * 1000))
        try:
            sock.connect(self.zmq_url)
        except zmq.ZMQError as exc:
            sock.close(linger=0)
            raise ConfigurationError(f"invalid meshcat zmq URL {self.zmq_url!r}: {exc}") from None
        return sock

    def _exchange_on(self, sock, frames: list[bytes]) -> bytes:
        try:
            sock.send_multipart(frames)
            return sock.recv()
        except self._zmq.ZMQError as exc:
            raise ViewerDisconnected(
                f"meshcat-server at {self.zmq_url} did not answer within {self.timeout:g} s ({exc})"
            ) from None

    def _exchange(self, frames: list[bytes]) -> bytes:
        if self._socket is None:
            raise ViewerDisconnected(f"connection to {self.zmq_url} is closed")
        try:
            return self._exchange_on(self._socket, frames)
        except ViewerDisconnected:
            self.close()  # a REQ socket that missed its reply cannot be used again
            raise

    def send(self, command) -> None:
        import umsgpack

        data = command.lower()
        self._exchange([data["type"].encode(), data["path"].encode(), umsgpack.packb(data)])

    def get_scene(self) -> str:
        return self._exchange([b"get_scene"]).decode("utf-8")

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None


# ---------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class _Visual:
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


def _node_name(name: str) -> str:
    return name.replace("/", "_") or "_"


def _visuals(robot: Robot) -> list[_Visual]:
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
            _Visual(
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


def _rgb_int(rgb: Sequence[float]) -> int:
    r, g, b = (min(255, max(0, int(round(255 * c)))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def _mesh_object(mc, visual: _Visual, rgba: Sequence[float] | None) -> tuple[Any, Any] | _Raw:
    """A meshcat geometry + material for ``visual``; a raw object when the mesh keeps its colours."""
    mg = mc.geometry
    color = rgba if rgba is not None else visual.rgba
    material = mg.MeshPhongMaterial(color=_rgb_int(color), opacity=float(color[3]))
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
        return _Raw(_mesh_file_object(visual, geometry.contents, suffix[1:]))
    return geometry, material


def _mesh_file_object(visual: _Visual, contents: str, fmt: str) -> dict:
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


# ---------------------------------------------------------------------------- the scene
def _positions(task: Task, samples: np.ndarray) -> np.ndarray:
    """Task samples -> tool positions, shape (N, 3) [m]; ``xy`` samples are drawn at z = 0."""
    arr = np.asarray(samples, dtype=float).reshape(len(samples), -1)
    if task.name == "xy" or arr.shape[1] == 2:
        return np.column_stack([arr[:, :2], np.zeros(len(arr))])
    return arr[:, :3].copy()


def _densify(points: np.ndarray, per_segment: int = POINTS_PER_SEGMENT) -> np.ndarray:
    """Points along the polyline: ``per_segment`` evenly spaced per segment, plus the last one."""
    if len(points) < 2:
        return points.copy()
    s = np.arange(per_segment) / per_segment
    seg = points[:-1, None, :] + s[None, :, None] * (points[1:] - points[:-1])[:, None, :]
    return np.vstack([seg.reshape(-1, 3), points[-1:]])


def _ramp(k: int, count: int) -> tuple[float, float, float]:
    """Colour of the ``k``-th of ``count`` trials (0-based): linear from pale (first) to dark (last)."""
    t = 1.0 if count <= 1 else k / (count - 1)
    a, b = np.array(FIRST_TRIAL_RGB), np.array(LAST_TRIAL_RGB)
    return tuple(float(v) for v in a + t * (b - a))  # type: ignore[return-value]


@dataclass(frozen=True)
class View:
    """Where the camera looks: the working area's centre [m], its radius [m], planar or not."""

    center: np.ndarray  # (3,), world frame
    radius: float
    planar: bool

    def camera_position(self) -> list[float]:
        """Camera position in meshcat's ``/Cameras/default/rotated`` frame (y up) [m].

        The scene is shifted by ``-center``, so the camera sits at ``d u`` from the origin with
        ``u = (0, -1e-3, 1)`` (down the z axis, world +y up on screen) for planar arms and
        ``u`` at azimuth -45 deg, elevation 35 deg (three-quarter view) otherwise; ``d`` fits a
        sphere of ``radius`` into the 75 deg field of view with a 20 % margin. World ``(x, y, z)``
        is ``(x, z, -y)`` in the rotated frame.
        """
        half_fov = math.radians(CAMERA_FOV_DEG / 2)
        if self.planar:
            d = 1.2 * self.radius / math.tan(half_fov)
            u = np.array([0.0, -1e-3, 1.0])
        else:
            d = 1.2 * self.radius / math.sin(half_fov)
            az, el = math.radians(-45.0), math.radians(35.0)
            u = np.array([math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)])
        x, y, z = d * u / np.linalg.norm(u)
        return [float(x), float(z), float(-y)]


def working_area(robot: Robot, task: Task, reference: np.ndarray) -> View:
    """The region the camera frames: the box around the reference path and the robot's base
    (plus, for 3-D robots, its frames at rest, so that a standing arm is in view).

    Planar when every frame origin lies in z = 0 at two configurations (rest and a probe
    configuration 0.3 rad / m off it, clipped to the bounds) and the reference has z = 0.
    """
    ref = _positions(task, reference)
    probe = robot.clip(robot.neutral() + 0.3)
    frames = [
        np.array([p.translation for p in robot.link_placements(q).values()]) for q in (robot.neutral(), probe)
    ]
    extent = float(np.ptp(np.vstack([ref, *frames]), axis=0).max())
    tol = 1e-9 + 1e-6 * extent
    planar = bool(np.all(np.abs(np.vstack(frames)[:, 2]) <= tol) and np.all(np.abs(ref[:, 2]) <= tol))
    base = robot.link_placements(robot.neutral())[robot.model.frames[0].name].translation
    pts = np.vstack([ref, base[None, :]] if planar else [ref, base[None, :], frames[0]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    radius = max(0.2, 0.5 * float(np.linalg.norm(hi - lo)))
    return View(center=0.5 * (lo + hi), radius=radius, planar=planar)


class _Scene:
    """Draws a run into a meshcat Visualizer (shared by the live viewer and the replay)."""

    def __init__(
        self,
        mc,
        vis,
        robot: Robot,
        task: Task,
        reference: np.ndarray,
        nominal: Robot | None,
        ghost: bool,
    ):
        self.mc = mc
        self.vis = vis
        self.robot = robot
        self.task = task
        self.reference = task.validate(reference)
        self.nominal = nominal if ghost else None
        if self.nominal is not None and self.nominal.joint_names != robot.joint_names:
            raise ConfigurationError(
                f"the nominal model's joints ({', '.join(self.nominal.joint_names)}) differ from the "
                f"robot's ({', '.join(robot.joint_names)}); the ghost needs the same joints"
            )
        self.view = working_area(robot, task, self.reference)
        self.point_size = 0.012 * self.view.radius
        self.marker_radius = float(np.clip(0.045 * self.view.radius, 0.02, 0.15))
        self.visuals = _visuals(robot)
        self.ghost_visuals = _visuals(self.nominal) if self.nominal is not None else []
        self.markers = self._marker_hosts(robot)
        self.links = sorted({v.link for v in self.visuals} | {host for host, _ in self.markers.values()})
        self.ghost_links = sorted({v.link for v in self.ghost_visuals})

    # -- static parts
    @staticmethod
    def _marker_hosts(robot: Robot) -> dict[str, tuple[str, np.ndarray]]:
        """joint name -> (child link frame, joint-origin offset in that frame (4, 4))."""
        hosts = {}
        model = robot.model
        for joint in robot.joint_names:
            jid = model.getJointId(joint)
            for frame in model.frames:
                if frame.parentJoint == jid and frame.type == pin.FrameType.BODY:
                    hosts[joint] = (frame.name, frame.placement.inverse().homogeneous)
                    break
            else:  # no body frame on this joint: use the joint frame itself
                hosts[joint] = (joint, np.eye(4))
        return hosts

    def path(self, *parts: str) -> str:
        return "/".join((ROOT, *parts))

    def build(self) -> None:
        """Camera, scene shift, robot, ghost, limit markers and the reference path."""
        mg = self.mc.geometry
        shift = np.eye(4)
        shift[:3, 3] = -self.view.center
        self.vis[ROOT].delete()
        self.vis[ROOT].set_transform(shift)
        self.vis["/Grid"].set_transform(shift)
        self.vis["/Axes"].set_transform(shift)
        self.vis["/Background"].set_property("top_color", list(BACKGROUND_RGB[0]))
        self.vis["/Background"].set_property("bottom_color", list(BACKGROUND_RGB[1]))
        camera = self.vis["/Cameras/default/rotated/<object>"]
        camera.set_property("position", self.view.camera_position())
        far = max(100.0, 20.0 * self.view.radius)
        camera.set_property("far", far)
        camera.set_property("near", far * 1e-4)
        for visual in self.visuals:
            self._draw_visual("robot", visual, None)
        for visual in self.ghost_visuals:
            self._draw_visual("ghost", visual, GHOST_RGBA)
        for joint, (host, offset) in self.markers.items():
            node = self.vis[self.path("robot", _node_name(host), "limit_" + _node_name(joint))]
            # drawn over everything (no depth test): a joint sits inside its link's geometry
            marker = mg.MeshPhongMaterial(color=_rgb_int(LIMIT_RGB), opacity=0.8, depthTest=False)
            node.set_object(mg.Sphere(self.marker_radius), marker)
            node.set_transform(offset)
            node.set_property("visible", False)
        self.draw_path("reference", _positions(self.task, self.reference), REFERENCE_RGB, REFERENCE_SCALE)
        self.set_pose(self.robot.neutral(), None)

    def _draw_visual(self, group: str, visual: _Visual, rgba) -> None:
        node = self.vis[self.path(group, _node_name(visual.link), _node_name(visual.name))]
        obj = _mesh_object(self.mc, visual, rgba)
        if isinstance(obj, _Raw):
            obj.data = {"type": "set_object", "path": node.path.lower(), "object": obj.data}
            node.window.send(obj)
        else:
            node.set_object(*obj)
        node.set_transform(visual.transform)

    def draw_path(self, name: str, points: np.ndarray, rgb: Sequence[float], scale: float = 1.0) -> None:
        mg = self.mc.geometry
        dense = _densify(np.asarray(points, float))
        color = np.tile(np.asarray(rgb, np.float32)[:, None], (1, len(dense)))
        self.vis[self.path("paths", name)].set_object(
            mg.PointsGeometry(dense.T.astype(np.float32), color=color),
            mg.PointsMaterial(size=self.point_size * scale),
        )

    # -- per trial
    def link_poses(self, q: np.ndarray) -> dict[str, np.ndarray]:
        placements = self.robot.link_placements(q)
        return {link: placements[link].homogeneous for link in self.links}

    def ghost_poses(self, q: np.ndarray) -> dict[str, np.ndarray]:
        assert self.nominal is not None
        placements = self.nominal.link_placements(q)
        return {link: placements[link].homogeneous for link in self.ghost_links}

    def set_pose(self, q: np.ndarray, active: np.ndarray | None) -> None:
        """Show joints ``q`` on the robot (and the ghost); mark the joints flagged in ``active``."""
        for link, pose in self.link_poses(q).items():
            self.vis[self.path("robot", _node_name(link))].set_transform(pose)
        if self.nominal is not None:
            for link, pose in self.ghost_poses(q).items():
                self.vis[self.path("ghost", _node_name(link))].set_transform(pose)
        if active is not None:
            for k, (joint, (host, _)) in enumerate(self.markers.items()):
                node = self.vis[self.path("robot", _node_name(host), "limit_" + _node_name(joint))]
                node.set_property("visible", bool(active[k]))

    def draw_trials(self, trials: Sequence[TrialRecord]) -> None:
        """Every trial's measured path (ramp), the latest highlighted, the latest desired path."""
        count = len(trials)
        for k, trial in enumerate(trials):
            self.draw_path(f"trial_{trial.index:03d}", _positions(self.task, trial.y), _ramp(k, count))
        last = trials[-1]
        self.draw_path("latest", _positions(self.task, last.y), LATEST_RGB, LATEST_SCALE)
        self.draw_path("desired", _positions(self.task, last.y_des), DESIRED_RGB)

    def animate_trial(self, anim, trial: TrialRecord, start: int) -> int:
        """Key frames ``start .. start + N - 1``: the robot (and ghost) through trial's samples."""
        for j, q in enumerate(trial.theta):
            frame = anim.at_frame(self.vis, start + j)
            for link, pose in self.link_poses(q).items():
                frame[self.path("robot", _node_name(link))].set_transform(pose)
            if self.nominal is not None:
                for link, pose in self.ghost_poses(q).items():
                    frame[self.path("ghost", _node_name(link))].set_transform(pose)
            for k, (joint, (host, _)) in enumerate(self.markers.items()):
                node = frame[self.path("robot", _node_name(host), "limit_" + _node_name(joint))]
                node.set_property("visible", "boolean", bool(trial.active_mask[j, k]))
        return start + len(trial.theta)


# ---------------------------------------------------------------------------- live viewer
class LiveViewer:
    """Watch the learning in a browser: an observer for :func:`ilc_pin.ilc.run_ilc`.

    ``LiveViewer(robot, task, reference, nominal=None, url=None, ghost=True)`` starts a
    meshcat-server on 127.0.0.1 (or, with ``url="tcp://127.0.0.1:6000"``, attaches to a running
    one), draws the worn ``robot`` (the plant), the ``nominal`` model as a translucent ghost at
    the same joints when ``ghost`` is true, and the reference path. Each call ``viewer(trial)``
    draws the trial's measured path (colour ramp first -> last, the latest highlighted), its
    desired path, sends a browser-side animation of the robot through the trial's samples at
    ``fps`` frames per second (the robot rests at the last sample) and marks the joints at a
    limit. Nothing waits for a browser; when the server stops answering within ``timeout``
    seconds the viewer prints one line to ``stream`` and switches itself off.

    Attributes:
        url: the web page to open (``http://127.0.0.1:<port>/static/``).
        zmq_url: the server's command socket.
    """

    def __init__(
        self,
        robot: Robot,
        task: Task,
        reference: np.ndarray,
        nominal: Robot | None = None,
        url: str | None = None,
        ghost: bool = True,
        *,
        fps: float = 30.0,
        timeout: float = 10.0,
        stream: TextIO | None = None,
    ):
        mc = _import_meshcat()
        if not (fps > 0 and math.isfinite(fps)):
            raise ConfigurationError(f"viewer fps must be a finite number > 0, got {fps}")
        self.fps = float(fps)
        self._stream = stream
        self._trials: list[TrialRecord] = []
        self._alive = False
        self.server: MeshcatServer | None = None
        if url is None:
            self.server = MeshcatServer()
            zmq_url = self.server.zmq_url
        else:
            if not isinstance(url, str) or not url.startswith(("tcp://", "ipc://")):
                raise ConfigurationError(f"meshcat zmq URL must look like tcp://127.0.0.1:6000, got {url!r}")
            zmq_url = url
        try:
            self._window = _Window(zmq_url, timeout)
            self.url = self._window.web_url
            self.zmq_url = zmq_url
            self._scene = _Scene(
                mc, mc.Visualizer(window=self._window), robot, task, reference, nominal, ghost
            )
            self._alive = True
            self._guard(self._scene.build)
        except BaseException:
            self.close()
            raise

    @property
    def connected(self) -> bool:
        """False once closed, or after the server stopped answering."""
        return self._alive

    def _guard(self, fn, *args) -> None:
        if not self._alive:
            return
        try:
            fn(*args)
        except ViewerDisconnected as exc:
            self._alive = False
            self._window.close()
            print(
                f"ilc-pin: viewer: {exc}; live view stopped, the run goes on", file=self._stream or sys.stderr
            )

    def __call__(self, trial: TrialRecord) -> None:
        """Show a completed trial (the observer interface of :func:`ilc_pin.ilc.run_ilc`)."""
        self._trials.append(trial)
        self._guard(self._show, trial)

    def _show(self, trial: TrialRecord) -> None:
        scene = self._scene
        scene.draw_trials(self._trials)
        anim = self._scene.mc.animation.Animation(default_framerate=self.fps)
        scene.animate_trial(anim, trial, 0)
        scene.vis.set_animation(anim, play=True, repetitions=1)
        scene.set_pose(trial.theta[-1], trial.active_mask[-1])

    def replay(self, trials: Sequence[TrialRecord] | None = None, hold: float = 0.5) -> None:
        """Play every trial (default: those seen so far) one after the other in the browser."""
        trials = list(self._trials if trials is None else trials)
        if trials:
            self._guard(_send_replay, self._scene, trials, self.fps, hold)

    def close(self) -> None:
        """Disconnect, and stop the server process if this viewer started it (idempotent)."""
        self._alive = False
        window = getattr(self, "_window", None)
        if window is not None:
            window.close()
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _send_replay(scene: _Scene, trials: Sequence[TrialRecord], fps: float, hold: float) -> None:
    """One animation of all trials: the motion of trial k, a pause of ``hold`` seconds, trial k+1.

    Path nodes switch on and off with the trial being played: trial k's measured path appears
    when trial k starts and stays, the highlighted copy and its desired path show only during
    trial k. The animation ends on the last trial's final sample.
    """
    mc = scene.mc
    anim = mc.animation.Animation(default_framerate=fps)
    hold_frames = max(1, int(round(hold * fps)))
    count = len(trials)
    scene.vis[scene.path("paths", "latest")].delete()  # the live viewer's static copies
    scene.vis[scene.path("paths", "desired")].delete()
    for k, trial in enumerate(trials):
        name = f"trial_{trial.index:03d}"
        scene.draw_path(name, _positions(scene.task, trial.y), _ramp(k, count))
        scene.draw_path("latest_" + name, _positions(scene.task, trial.y), LATEST_RGB, LATEST_SCALE)
        scene.draw_path("desired_" + name, _positions(scene.task, trial.y_des), DESIRED_RGB)
    starts = []
    frame = 0
    for trial in trials:
        starts.append(frame)
        end = scene.animate_trial(anim, trial, frame)
        last = anim.at_frame(scene.vis, end + hold_frames - 1)  # rest on the final sample
        for link, pose in scene.link_poses(trial.theta[-1]).items():
            last[scene.path("robot", _node_name(link))].set_transform(pose)
        if scene.nominal is not None:
            for link, pose in scene.ghost_poses(trial.theta[-1]).items():
                last[scene.path("ghost", _node_name(link))].set_transform(pose)
        frame = end + hold_frames
    for i, trial in enumerate(trials):
        name = f"trial_{trial.index:03d}"
        stop = starts[i + 1] if i + 1 < count else None
        for node, visible_until in ((name, None), ("latest_" + name, stop), ("desired_" + name, stop)):
            path = scene.path("paths", node)
            if starts[i] > 0:
                anim.at_frame(scene.vis, 0)[path].set_property("visible", "boolean", False)
            anim.at_frame(scene.vis, starts[i])[path].set_property("visible", "boolean", True)
            if visible_until is not None:
                anim.at_frame(scene.vis, visible_until)[path].set_property("visible", "boolean", False)
    scene.vis.set_animation(anim, play=True, repetitions=1)
    last = trials[-1]
    scene.set_pose(last.theta[-1], last.active_mask[-1])


# ---------------------------------------------------------------------------- HTML replay
def write_replay_html(
    path: str | Path,
    robot: Robot,
    task: Task,
    reference: np.ndarray,
    trials: Sequence[TrialRecord],
    nominal: Robot | None = None,
    *,
    fps: float = 30.0,
    hold: float = 0.5,
) -> Path:
    """Write a self-contained HTML replay of ``trials`` (MeshCat's static page + animation).

    The page embeds the viewer's JavaScript and every mesh, needs no network and opens from
    file://. It plays the robot (and the ``nominal`` ghost, when given) through each trial's
    samples at ``fps`` frames per second with ``hold`` seconds between trials, and shows the
    reference, the measured paths (ramp), and the current trial's highlighted and desired paths.
    The MeshCat controls (top right, "Animations") play, pause and scrub it.

    Raises:
        ConfigurationError: no trials, or a nominal model with other joints.
        OutputError: the file cannot be written.
    """
    trials = list(trials)
    if not trials:
        raise ConfigurationError("no trials to replay")
    if not (fps > 0 and math.isfinite(fps)) or not (hold >= 0 and math.isfinite(hold)):
        raise ConfigurationError(f"replay needs fps > 0 and hold >= 0, got fps={fps}, hold={hold}")
    path = Path(path)
    ensure_dir(path.parent)
    mc = _import_meshcat()
    with MeshcatServer() as server:
        window = _Window(server.zmq_url, timeout=30.0)
        try:
            scene = _Scene(
                mc, mc.Visualizer(window=window), robot, task, reference, nominal, nominal is not None
            )
            scene.build()
            _send_replay(scene, trials, fps, hold)
            html = window.get_scene()
        finally:
            window.close()
    return write_text_atomic(path, html)
