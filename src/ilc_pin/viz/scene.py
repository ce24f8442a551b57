"""The scene of a learning run in a meshcat Visualizer, shared by the live viewer and the replay.

Scene layout (MeshCat paths; every pose below ``/meshcat/ilc_pin`` is in the robot's world
frame, the frame of :meth:`ilc_pin.robot.Robot.link_placements`)::

    /meshcat/ilc_pin                       translated by -c (c: centre of the working area)
        robot/<link>                       the worn robot (the plant): one node per link frame,
            robot/<link>/<geometry>        its visuals, fixed relative to the link
            robot/<link>/limit_<joint>     red marker at the joint, visible when it sits at a limit
        ghost/<link>/<geometry>            the nominal model at the same joints, translucent
        paths/reference                    y_ref (green)
        paths/trial_<k>                    y of trial k, colour ramp pale -> dark blue
        paths/latest                       y of the latest trial (yellow, larger)
        paths/desired                      y_des of the latest trial: the corrected path the IK got
    /Grid                                  the floor at the base's height, translated by -c too
    /Cameras/default/rotated/<object>/ilc_pin_legend   the legend, fixed to the camera (.legend)

MeshCat's orbit camera always turns about the three.js origin and meshcat 0.3.2 cannot move its
target, so the scene (with ``/Grid`` and ``/Axes``) is shifted by ``-c`` instead and the camera is
placed relative to the origin: looking down ``z`` for planar arms; for 3-D robots a three-quarter
view from beyond the paths, so that the arm reaches towards the camera. The camera frames the
whole robot (and ghost) with the paths, clear of the legend (:func:`frame`): at rest for the
live viewer (or at the postures it is given), at every sample of every trial for the replay.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ConfigurationError
from ..ilc import TrialRecord
from ..robot import Robot
from ..task import Task
from .connection import Raw
from .geometry import Visual, load_visuals, mesh_object, node_name, rgb_int
from .legend import LEGEND_DEPTH, LegendRow, draw_legend, legend_layout

__all__ = [
    "POINTS_PER_SEGMENT",
    "ROOT",
    "Scene",
    "View",
    "floor_grid",
    "frame",
    "framed_points",
    "send_replay",
    "view_direction",
    "working_area",
]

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
CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG = 60.0, 30.0  # 3-D: right of the reach direction, above
ASPECT = 4 / 3  # the narrowest window (width / height) the framing assumes: 800 x 600
FRAME_MARGIN = 0.05  # share of the half height kept free at the picture's edges
LEGEND_GAP = 0.03  # share of the half height between the legend's panel and what is framed
POINTS_PER_SEGMENT = 8  # paths are drawn as dense points: WebGL lines are 1 px wide
PATH_ORDER = {"reference": 10, "trial": 11, "desired": 12, "latest": 13}  # three.js renderOrder
GRID_CELLS = 15  # floor cells on each side of the base
GRID_RGB = (0.53, 0.53, 0.53)  # meshcat's grid lines


def positions(task: Task, samples: np.ndarray) -> np.ndarray:
    """Task samples -> tool positions, shape (N, 3) [m]; ``xy`` samples are drawn at z = 0."""
    arr = np.asarray(samples, dtype=float).reshape(len(samples), -1)
    if task.name == "xy" or arr.shape[1] == 2:
        return np.column_stack([arr[:, :2], np.zeros(len(arr))])
    return arr[:, :3].copy()


def densify(points: np.ndarray, per_segment: int = POINTS_PER_SEGMENT) -> np.ndarray:
    """Points along the polyline: ``per_segment`` evenly spaced per segment, plus the last one."""
    if len(points) < 2:
        return points.copy()
    s = np.arange(per_segment) / per_segment
    seg = points[:-1, None, :] + s[None, :, None] * (points[1:] - points[:-1])[:, None, :]
    return np.vstack([seg.reshape(-1, 3), points[-1:]])


def ramp(k: int, count: int) -> tuple[float, float, float]:
    """Colour of the ``k``-th of ``count`` trials (0-based): linear from pale (first) to dark (last)."""
    t = 1.0 if count <= 1 else k / (count - 1)
    a, b = np.array(FIRST_TRIAL_RGB), np.array(LAST_TRIAL_RGB)
    return tuple(float(v) for v in a + t * (b - a))  # type: ignore[return-value]


@dataclass(frozen=True)
class View:
    """Where the camera is, what it looks at and where the floor lies, in the world frame [m].

    ``center`` (3,) is the orbit target (the scene is shifted by ``-center``), ``camera`` (3,)
    the camera's position relative to it, ``half_height`` half the visible height at the
    target's depth (it sizes the points and markers), ``base`` (3,) the robot's base (the
    floor's centre and height), ``reach`` the half-diagonal of the box around everything framed
    (it sets the floor's cells).
    """

    center: np.ndarray  # (3,)
    camera: np.ndarray  # (3,)
    half_height: float
    planar: bool
    base: np.ndarray  # (3,)
    reach: float

    def camera_position(self) -> list[float]:
        """The camera in meshcat's ``/Cameras/default/rotated`` frame (y up): world ``(x, y, z)``
        is ``(x, z, -y)`` there [m]."""
        x, y, z = (float(v) for v in self.camera)
        return [x, z, -y]


def view_direction(planar: bool, center: np.ndarray, base: np.ndarray, reach: float) -> np.ndarray:
    """Unit vector (3,) from the camera towards what it frames, world frame.

    Planar arms: straight down z, tilted by 1e-3 so that world +y is up on screen. 3-D robots:
    from elevation 30 deg and azimuth ``a - 60`` deg, ``a`` the heading of ``center`` seen from
    the base (0 when it is above the base): the camera stands beyond the paths, off to the side,
    and looks back at the arm reaching towards them.
    """
    if planar:
        u = np.array([0.0, -1e-3, 1.0])
    else:
        dx, dy = (center - base)[:2]
        heading = math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-3 * reach else 0.0
        az, el = heading - math.radians(CAMERA_AZIMUTH_DEG), math.radians(CAMERA_ELEVATION_DEG)
        u = np.array([math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)])
    return -u / np.linalg.norm(u)


def _fit(points: np.ndarray, axes: np.ndarray, box: tuple[float, float, float, float]):
    """The camera position closest to ``points`` (M, 3) along the view direction that sees every
    point inside ``box`` = ``(x0, x1, y0, y1)`` (image-plane coordinates over depth, the screen's
    half height being ``tan(fov / 2)``), with ``axes`` rows right, up, forward; and how close it
    is (larger: nearer, a bigger picture).

    With the camera at ``a r + b u + c f``, a point ``(p_r, p_u, p_f)`` is inside when
    ``x0 (p_f - c) <= p_r - a <= x1 (p_f - c)`` and the same for ``u``: linear in ``(a, b, c)``.
    The largest ``c`` is ``-(max(x0 p_f - p_r) + max(p_r - x1 p_f)) / (x1 - x0)`` (the smaller of
    the two axes'); ``a`` and ``b`` are then the middle of their feasible intervals, which centres
    the points in the box.
    """
    x0, x1, y0, y1 = box
    pr, pu, pf = (points @ axes.T).T
    mx0, mx1 = float(np.max(x0 * pf - pr)), float(np.max(pr - x1 * pf))
    my0, my1 = float(np.max(y0 * pf - pu)), float(np.max(pu - y1 * pf))
    c = min(-(mx0 + mx1) / (x1 - x0), -(my0 + my1) / (y1 - y0))
    a = 0.5 * ((mx1 + x1 * c) + (x0 * c - mx0))
    b = 0.5 * ((my1 + y1 * c) + (y0 * c - my0))
    return a * axes[0] + b * axes[1] + c * axes[2], c


def frame(
    points: np.ndarray, direction: np.ndarray, legend: tuple[float, float], focus: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """``(center, camera offset, half height)``: the camera looking along ``direction`` (3,) that
    sees all ``points`` (M, 3) [m] as large as possible in a window of aspect :data:`ASPECT` (or
    wider), :data:`FRAME_MARGIN` from its edges, and clear of the legend's panel (``legend``: its
    right and bottom edges in image-plane units at unit depth, the legend sitting top left):
    either below the panel or right of it, whichever gives the larger picture (:func:`_fit`).
    The orbit target ``center`` is on the camera's axis at the depth of ``focus`` (3,).
    """
    t = math.tan(math.radians(CAMERA_FOV_DEG / 2))
    right = np.cross(direction, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    axes = np.array([right, np.cross(right, direction), direction])
    xm, ym = ASPECT * t * (1 - FRAME_MARGIN), t * (1 - FRAME_MARGIN)
    gap = LEGEND_GAP * t
    boxes = [(-xm, xm, -ym, legend[1] - gap), (legend[0] + gap, xm, -ym, ym)]  # below it, right of it
    camera, _ = max((_fit(points, axes, box) for box in boxes), key=lambda fit: fit[1])
    distance = float((focus - camera) @ direction)
    center = camera + distance * direction
    return center, camera - center, distance * t


def framed_points(
    bodies: Sequence[tuple[Robot, Sequence[Visual]]], postures: np.ndarray, reference: np.ndarray
) -> np.ndarray:
    """What the camera must see, (M, 3) [m]: the reference positions, and for each ``(robot,
    visuals)`` at every posture (N, nq) the corners of each visual's bounding box and every link
    frame's origin."""
    out = [np.asarray(reference, float).reshape(-1, 3)]
    for robot, visuals in bodies:
        for q in np.asarray(postures, float).reshape(-1, robot.nq):
            placements = robot.link_placements(q)
            out.append(np.array([m.translation for m in placements.values()]))
            for visual in visuals:
                m = placements[visual.link]
                out.append(visual.corners @ m.rotation.T + m.translation)
    return np.vstack(out)


def working_area(
    robot: Robot,
    task: Task,
    reference: np.ndarray,
    postures: np.ndarray | None = None,
    bodies: Sequence[tuple[Robot, Sequence[Visual]]] | None = None,
    legend: tuple[float, float] | None = None,
) -> View:
    """The view of a run: :func:`frame` of the reference and of ``bodies`` (default: ``robot``
    without visuals) at ``postures`` (default: the robot at rest), along :func:`view_direction`.

    Planar arms (every frame origin in z = 0 at two configurations, rest and a probe 0.3 rad / m
    off it clipped to the bounds, and the reference in z = 0) are seen from above; 3-D robots
    from beyond the paths, 30 deg up; the camera orbits the reference's centre (its depth).
    ``legend`` (right and bottom edges of the legend's panel in image-plane units at unit depth)
    defaults to a panel that covers nothing.
    """
    ref = positions(task, reference)
    probe = robot.clip(robot.neutral() + 0.3)
    frames = [
        np.array([p.translation for p in robot.link_placements(q).values()]) for q in (robot.neutral(), probe)
    ]
    extent = float(np.ptp(np.vstack([ref, *frames]), axis=0).max())
    tol = 1e-9 + 1e-6 * extent
    planar = bool(np.all(np.abs(np.vstack(frames)[:, 2]) <= tol) and np.all(np.abs(ref[:, 2]) <= tol))
    base = robot.link_placements(robot.neutral())[robot.model.frames[0].name].translation.copy()
    postures = robot.neutral()[None, :] if postures is None else np.asarray(postures, float)
    points = np.vstack([framed_points(bodies or [(robot, [])], postures, ref), base[None, :]])
    lo, hi = points.min(axis=0), points.max(axis=0)
    reach = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
    t = math.tan(math.radians(CAMERA_FOV_DEG / 2))
    focus = 0.5 * (ref.min(axis=0) + ref.max(axis=0))
    direction = view_direction(planar, focus, base, reach)
    center, camera, half_height = frame(points, direction, legend or (-ASPECT * t, t), focus)
    if planar:  # the target in the plane of the arm (off it by the 1e-3 tilt times the offset)
        center[2] = base[2]
    return View(center=center, camera=camera, half_height=half_height, planar=planar, base=base, reach=reach)


def floor_grid(view: View) -> np.ndarray:
    """The floor: a square grid in the plane z = base z, centred on the base, world frame.

    Returns the end points of its segments, shape (2 M, 3) [m]. The cell is the largest 1-2-5
    step [m] not above ``reach / 3`` (0.5 m for the planar 4-link arm, as meshcat's own grid;
    0.1 m for the Panda), :data:`GRID_CELLS` cells on each side of the base. Every line is cut
    at each cell: chromium's software renderer (SwiftShader, no GPU) drops a whole line segment
    that passes behind the camera, so the long lines of meshcat's own 20 m grid vanish around a
    camera close to the robot and only the far edge of the floor was left, a band near the top.
    """
    target = max(view.reach, 1e-3) / 3
    exponent = math.floor(math.log10(target))
    step = max(m * 10.0**exponent for m in (1, 2, 5) if m * 10.0**exponent <= target * (1 + 1e-9))
    ticks = step * np.arange(-GRID_CELLS, GRID_CELLS + 1)  # (L,)
    cuts = np.stack([ticks[:-1], ticks[1:]], axis=1)  # (L - 1, 2): each cell's ends
    seg = np.zeros((2, len(ticks), len(cuts), 2, 3))  # (direction, line, cell, end, xyz)
    seg[0, :, :, :, 0] = cuts  # lines along x, one per y tick
    seg[0, :, :, :, 1] = ticks[:, None, None]
    seg[1, :, :, :, 1] = cuts  # lines along y, one per x tick
    seg[1, :, :, :, 0] = ticks[:, None, None]
    return seg.reshape(-1, 3) + view.base


class Scene:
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
        postures: np.ndarray | None = None,
    ):
        """``postures`` (N, nq): the joints the camera must frame the robot at (default: at rest)."""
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
        self.visuals = load_visuals(robot)
        self.ghost_visuals = load_visuals(self.nominal) if self.nominal is not None else []
        bodies = [(robot, self.visuals)]
        if self.nominal is not None:
            bodies.append((self.nominal, self.ghost_visuals))
        self.view = working_area(robot, task, self.reference, postures, bodies, self.legend_box())
        self.point_size = 0.008 * self.view.half_height
        self.marker_radius = float(np.clip(0.03 * self.view.half_height, 0.02, 0.15))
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
        floor = mg.LineSegments(
            mg.PointsGeometry(floor_grid(self.view).T.astype(np.float32)),
            mg.LineBasicMaterial(color=rgb_int(GRID_RGB)),
        ).lower()
        floor["object"]["renderOrder"] = -1  # first: /Axes, on the same lines, stays visible
        self.vis["/Grid"].window.send(Raw({"type": "set_object", "path": "/Grid", "object": floor}))
        self.vis["/Grid"].set_transform(shift)
        self.vis["/Axes"].set_transform(shift)
        self.vis["/Background"].set_property("top_color", list(BACKGROUND_RGB[0]))
        self.vis["/Background"].set_property("bottom_color", list(BACKGROUND_RGB[1]))
        camera = self.vis["/Cameras/default/rotated/<object>"]
        camera.set_property("position", self.view.camera_position())
        far = max(100.0, 20.0 * self.view.half_height)
        camera.set_property("far", far)
        camera.set_property("near", far * 1e-4)
        draw_legend(self.vis, self.legend_rows(), CAMERA_FOV_DEG / 2)
        for visual in self.visuals:
            self._draw_visual("robot", visual, None)
        for visual in self.ghost_visuals:
            self._draw_visual("ghost", visual, GHOST_RGBA)
        for joint, (host, offset) in self.markers.items():
            node = self.vis[self.path("robot", node_name(host), "limit_" + node_name(joint))]
            # drawn over everything (no depth test): a joint sits inside its link's geometry
            marker = mg.MeshPhongMaterial(color=rgb_int(LIMIT_RGB), opacity=0.8, depthTest=False)
            node.set_object(mg.Sphere(self.marker_radius), marker)
            node.set_transform(offset)
            node.set_property("visible", False)
        self.draw_path("reference", positions(self.task, self.reference), REFERENCE_RGB, REFERENCE_SCALE)
        self.set_pose(self.robot.neutral(), None)

    def legend_box(self) -> tuple[float, float]:
        """The legend panel's right and bottom edges in image-plane units at unit depth."""
        layout = legend_layout(self.legend_rows(), CAMERA_FOV_DEG / 2)
        (x, y), (w, h) = layout["panel"][:2, 3], layout["size/panel"]
        return float(x + 0.5 * w) / LEGEND_DEPTH, float(y - 0.5 * h) / LEGEND_DEPTH

    def legend_rows(self) -> list[LegendRow]:
        """What the legend lists: every path's colour, the limit marker and (when drawn) the ghost."""
        rows = [
            LegendRow("reference", "reference", (REFERENCE_RGB,)),
            LegendRow("trials", "measured, 1st->last", tuple(ramp(k, 4) for k in range(4))),
            LegendRow("latest", "current trial", (LATEST_RGB,)),
            LegendRow("desired", "desired (IK input)", (DESIRED_RGB,)),
            LegendRow("limit", "joint at a limit", (LIMIT_RGB,), sphere=True),
        ]
        if self.nominal is not None:
            rows.append(LegendRow("ghost", "nominal model", (GHOST_RGBA[:3],), opacity=GHOST_RGBA[3]))
        return rows

    def _draw_visual(self, group: str, visual: Visual, rgba) -> None:
        node = self.vis[self.path(group, node_name(visual.link), node_name(visual.name))]
        obj = mesh_object(self.mc, visual, rgba)
        if isinstance(obj, Raw):
            obj.data = {"type": "set_object", "path": node.path.lower(), "object": obj.data}
            node.window.send(obj)
        else:
            node.set_object(*obj)
        node.set_transform(visual.transform)

    def draw_path(self, name: str, points: np.ndarray, rgb: Sequence[float], scale: float = 1.0) -> None:
        """Points along ``points`` (N, 3) [m], drawn over the robot (no depth test).

        The robot's hand sits on the path it traces and would hide most of it from a close
        camera; paths draw in the order reference, trials, desired, latest (``PATH_ORDER``).
        """
        mg = self.mc.geometry
        dense = densify(np.asarray(points, float))
        color = np.tile(np.asarray(rgb, np.float32)[:, None], (1, len(dense)))
        obj = mg.Points(
            mg.PointsGeometry(dense.T.astype(np.float32), color=color),
            mg.PointsMaterial(size=self.point_size * scale),
        ).lower()
        obj["materials"][0]["depthTest"] = False
        obj["object"]["renderOrder"] = PATH_ORDER[name.split("_", 1)[0]]
        node = self.vis[self.path("paths", name)]
        node.window.send(Raw({"type": "set_object", "path": node.path.lower(), "object": obj}))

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
            self.vis[self.path("robot", node_name(link))].set_transform(pose)
        if self.nominal is not None:
            for link, pose in self.ghost_poses(q).items():
                self.vis[self.path("ghost", node_name(link))].set_transform(pose)
        if active is not None:
            for k, (joint, (host, _)) in enumerate(self.markers.items()):
                node = self.vis[self.path("robot", node_name(host), "limit_" + node_name(joint))]
                node.set_property("visible", bool(active[k]))

    def draw_trials(self, trials: Sequence[TrialRecord]) -> None:
        """Every trial's measured path (ramp), the latest highlighted, the latest desired path."""
        count = len(trials)
        for k, trial in enumerate(trials):
            self.draw_path(f"trial_{trial.index:03d}", positions(self.task, trial.y), ramp(k, count))
        last = trials[-1]
        self.draw_path("latest", positions(self.task, last.y), LATEST_RGB, LATEST_SCALE)
        self.draw_path("desired", positions(self.task, last.y_des), DESIRED_RGB)

    def animate_trial(self, anim, trial: TrialRecord, start: int) -> int:
        """Key frames ``start .. start + N - 1``: the robot (and ghost) through trial's samples."""
        for j, q in enumerate(trial.theta):
            frame = anim.at_frame(self.vis, start + j)
            for link, pose in self.link_poses(q).items():
                frame[self.path("robot", node_name(link))].set_transform(pose)
            if self.nominal is not None:
                for link, pose in self.ghost_poses(q).items():
                    frame[self.path("ghost", node_name(link))].set_transform(pose)
            for k, (joint, (host, _)) in enumerate(self.markers.items()):
                node = frame[self.path("robot", node_name(host), "limit_" + node_name(joint))]
                node.set_property("visible", "boolean", bool(trial.active_mask[j, k]))
        return start + len(trial.theta)


def send_replay(scene: Scene, trials: Sequence[TrialRecord], fps: float, hold: float) -> None:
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
        scene.draw_path(name, positions(scene.task, trial.y), ramp(k, count))
        scene.draw_path("latest_" + name, positions(scene.task, trial.y), LATEST_RGB, LATEST_SCALE)
        scene.draw_path("desired_" + name, positions(scene.task, trial.y_des), DESIRED_RGB)
    starts = []
    frame = 0
    for trial in trials:
        starts.append(frame)
        end = scene.animate_trial(anim, trial, frame)
        last = anim.at_frame(scene.vis, end + hold_frames - 1)  # rest on the final sample
        for link, pose in scene.link_poses(trial.theta[-1]).items():
            last[scene.path("robot", node_name(link))].set_transform(pose)
        if scene.nominal is not None:
            for link, pose in scene.ghost_poses(trial.theta[-1]).items():
                last[scene.path("ghost", node_name(link))].set_transform(pose)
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
