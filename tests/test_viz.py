"""The MeshCat viewer without a browser: the scene as the meshcat-server holds it, read back through
meshcat's own client (``Visualizer(zmq_url).static_html()``), and the server processes."""

from __future__ import annotations

import base64
import math
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from conftest import URDF

from ilc_pin.errors import ConfigurationError, OutputError, RobotLoadError
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import evaluate_trial, run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.robots import load_example_robot
from ilc_pin.task import PlanarTask, PositionTask
from ilc_pin.trajectory import circle, figure_eight
from ilc_pin.viz import LiveViewer, MeshcatServer, write_replay_html

TASK = PlanarTask()
NOM4 = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
WORN4 = load_robot(URDF / "planar_4link_worn.urdf", "tool")
NOM2 = load_robot(URDF / "planar_2link_nominal.urdf", "tool")
REF = figure_eight()
ROOT = "/meshcat/ilc_pin"
CAMERA = "/Cameras/default/rotated/<object>"
LEGEND = CAMERA + "/ilc_pin_legend"


@pytest.fixture(scope="module")
def trials():
    """Three real trials of the worn 4-link arm on the figure-eight (joints hit Eq. 23's limits)."""
    result = run_ilc(IKSolver(NOM4, TASK), KinematicPlant(WORN4, TASK), REF, 0.9, tol=0.0, max_trials=3)
    assert any(t.active_mask.any() for t in result.trials)
    return result.trials


def decode_commands(html: str) -> list[dict]:
    """The msgpack drawing commands a meshcat static page replays, in order."""
    return [umsgpack.unpackb(base64.b64decode(b)) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)\"", html)]


def server_commands(zmq_url: str) -> list[dict]:
    import meshcat

    return decode_commands(meshcat.Visualizer(zmq_url=zmq_url).static_html())


def scene_state(commands: list[dict]) -> dict[str, dict]:
    """path -> {'object', 'transform' (4, 4), 'props'}; plus '__animation__' for the last animation."""
    state: dict[str, dict] = {}
    for cmd in commands:
        if cmd["type"] == "set_animation":
            state["__animation__"] = cmd
            continue
        node = state.setdefault(cmd["path"], {"object": None, "transform": None, "props": {}})
        if cmd["type"] == "set_object":
            node["object"] = cmd["object"]
        elif cmd["type"] == "set_transform":
            node["transform"] = np.array(cmd["matrix"], dtype=float).reshape(4, 4).T
        elif cmd["type"] == "set_property":
            node["props"][cmd["property"]] = cmd["value"]
    return state


def points_of(node: dict) -> np.ndarray:
    """Vertex positions (M, 3) of a Points object as sent to the browser."""
    geometry = node["object"]["geometries"][0]
    packed = geometry["data"]["attributes"]["position"]["array"]
    return np.frombuffer(packed.data, dtype=np.float32).reshape(-1, 3).astype(float)


def colors_of(node: dict) -> np.ndarray:
    """Vertex colours (M, 3) of a Points object."""
    packed = node["object"]["geometries"][0]["data"]["attributes"]["color"]["array"]
    return np.frombuffer(packed.data, dtype=np.float32).reshape(-1, 3).astype(float)


def project(camera: list[float], center: np.ndarray, points: np.ndarray, aspect: float = 4 / 3) -> np.ndarray:
    """Normalised device coordinates (N, 2) of world points ``points`` (N, 3) [m] in meshcat's
    view: the scene shifted by ``-center``, the camera at ``camera`` (rotated frame, y up)
    looking at the origin with three.js's up vector +y and a 75 deg vertical field of view."""
    p = np.asarray(camera, float)
    s = np.asarray(points, float) - center
    rel = np.column_stack([s[:, 0], s[:, 2], -s[:, 1]]) - p  # world -> three.js (x, z, -y)
    forward = -p / np.linalg.norm(p)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    depth, t = rel @ forward, math.tan(math.radians(75.0 / 2))
    assert np.all(depth > 0), "behind the camera"
    return np.column_stack([(rel @ right) / (depth * t * aspect), (rel @ up) / (depth * t)])


def legend_parts(state: dict) -> dict[str, dict]:
    """Legend part (``<row>/swatch_<k>``, ``<row>/label``, ``panel``) -> its object."""
    prefix = LEGEND + "/"
    return {
        p[len(prefix) :]: node["object"]
        for p, node in state.items()
        if p.startswith(prefix) and node["object"]
    }


def legend_box(state: dict, aspect: float = 4 / 3) -> tuple[np.ndarray, np.ndarray]:
    """Lower-left and upper-right corners (NDC) of the legend's panel: a plane in the camera's
    frame, at its depth."""
    panel = legend_parts(state)["panel"]
    pose = np.array(panel["object"]["matrix"], float).reshape(4, 4).T
    geometry = panel["geometries"][0]
    x, y, z = pose[:3, 3]
    half = np.array([geometry["width"], geometry["height"]]) / 2
    t = math.tan(math.radians(75.0 / 2))
    scale = np.array([-z * t * aspect, -z * t])
    return (np.array([x, y]) - half) / scale, (np.array([x, y]) + half) / scale


def visual_corners(robot, q) -> np.ndarray:
    """World corners (M, 3) of the bounding boxes of ``robot``'s URDF visuals at ``q``, from
    Pinocchio's geometry (coal's vertices for meshes), the oracle of the framing."""
    geometry = pin.buildGeomFromUrdf(
        robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, package_dirs=list(robot.package_dirs)
    )
    data, gdata = robot.model.createData(), geometry.createData()
    pin.forwardKinematics(robot.model, data, np.asarray(q, float))
    pin.updateGeometryPlacements(robot.model, data, geometry, gdata)
    out = []
    for k, obj in enumerate(geometry.geometryObjects):
        shape = obj.geometry
        name = type(shape).__name__
        if name == "Box":
            half = np.asarray(shape.halfSide)
            lo, hi = -half, half
        elif name == "Sphere":
            lo, hi = -np.full(3, shape.radius), np.full(3, shape.radius)
        elif name in ("Cylinder", "Capsule"):
            hi = np.array([shape.radius, shape.radius, shape.halfLength])
            lo = -hi
        else:
            vertices = np.asarray(shape.vertices())
            lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        corners = np.array([[(lo, hi)[i >> j & 1][j] for j in range(3)] for i in range(8)])
        m = gdata.oMg[k]
        out.append(corners @ m.rotation.T + m.translation)
    return np.vstack(out)


def check_framing(state: dict, robot, postures, reference: np.ndarray, nominal=None) -> None:
    """Every corner of every visual of ``robot`` (and ``nominal``) at each of ``postures``, and
    every reference sample, is in an 800 x 600 picture (5 % from its edges) and outside the
    legend's panel."""
    cam = state["/Cameras/default/rotated/<object>"]["props"]["position"]
    center = -state[ROOT]["transform"][:3, 3]
    lo, hi = legend_box(state)
    ref = np.asarray(reference, float)
    ref = np.column_stack([ref, np.zeros(len(ref))]) if ref.shape[1] == 2 else ref[:, :3]
    bodies = [robot] + ([nominal] if nominal is not None else [])
    points = np.vstack([ref, *[visual_corners(b, q) for b in bodies for q in postures]])
    ndc = project(cam, center, points)
    assert np.all(np.abs(ndc) <= 0.95 + 1e-9), np.abs(ndc).max(axis=0)
    covered = np.all((ndc > lo) & (ndc < hi), axis=1)
    assert not covered.any(), f"{covered.sum()} points under the legend {lo} {hi}"


def leaf(path: str) -> str:
    return path.rsplit("/", 1)[1]


def clips(animation: dict) -> dict[str, dict[str, list]]:
    """path -> track name -> keys of an animation command."""
    out = {}
    for entry in animation["animations"]:
        out[entry["path"]] = {t["name"]: t["keys"] for t in entry["clip"]["tracks"]}
    return out


def pid_gone(pid: int, within: float = 5.0) -> bool:
    deadline = time.monotonic() + within
    while True:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except FileNotFoundError:
            return True
        if stat.rsplit(")", 1)[1].split()[0] == "Z":  # exited, waiting to be reaped
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


def listening_addresses(port: int) -> set[str]:
    """Local IPv4/IPv6 addresses listening on ``port`` (from /proc/net/tcp*)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            addr, port_hex = fields[1].split(":")
            if int(port_hex, 16) == port and fields[3] == "0A":
                if len(addr) == 8:
                    found.add(socket.inet_ntop(socket.AF_INET, bytes.fromhex(addr)[::-1]))
                else:
                    found.add(f"ipv6:{addr}")
    return found


# ---------------------------------------------------------------------------- server process
def test_server_listens_on_loopback_only_and_stop_kills_it():
    server = MeshcatServer()
    try:
        assert server.web_url.startswith("http://127.0.0.1:")
        assert server.zmq_url.startswith("tcp://127.0.0.1:")
        for url in (server.web_url, server.zmq_url):
            port = int(re.search(r":(\d+)", url.split("//")[1]).group(1))
            assert listening_addresses(port) == {"127.0.0.1"}
        assert server.running
    finally:
        server.stop()
    assert not server.running and pid_gone(server.pid)
    server.stop()  # idempotent


@pytest.mark.parametrize("ending", ["sigterm", "sigkill", "normal_exit"])
@pytest.mark.slow
def test_server_dies_with_its_parent(ending):
    """SIGTERM and SIGKILL kill a Python process without atexit handlers; the server must go too
    (README: "stopped ... when the Python process is killed (even by SIGTERM or SIGKILL)")."""
    script = textwrap.dedent(
        """
        import sys, time
        from ilc_pin.viz import MeshcatServer
        server = MeshcatServer()
        print(server.pid, flush=True)
        if sys.argv[1] != "normal_exit":
            time.sleep(60)
        sys.stdin.read()  # normal exit when the test closes our stdin
        """
    )
    child = subprocess.Popen(
        [sys.executable, "-c", script, ending], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    signals = {"sigterm": signal.SIGTERM, "sigkill": signal.SIGKILL}
    server_pid = None
    try:
        server_pid = int(child.stdout.readline())
        assert not pid_gone(server_pid, within=0.0)
        if ending in signals:
            child.send_signal(signals[ending])
        else:
            child.stdin.close()
        assert child.wait(timeout=10) == (-signals[ending] if ending in signals else 0)
        assert pid_gone(server_pid), f"meshcat-server {server_pid} survived its parent ({ending})"
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        if server_pid is not None and not pid_gone(server_pid, within=0.0):
            os.kill(server_pid, signal.SIGKILL)  # the orphan of a failed check


# ---------------------------------------------------------------------------- live scene
def test_live_scene_holds_robot_ghost_paths_markers_and_the_last_pose(trials):
    out = []
    with LiveViewer(WORN4, TASK, REF, nominal=NOM4) as viewer:
        assert viewer.url.startswith("http://127.0.0.1:")
        for trial in trials:  # no browser is connected: each call must simply return
            viewer(trial)
            out.append(viewer.connected)
        state = scene_state(server_commands(viewer.zmq_url))
        server = viewer.server
    assert out == [True, True, True]
    assert not server.running, "close() must stop the server it started"

    last = trials[-1]
    q = last.theta[-1]
    worn_links, nominal_links = WORN4.link_placements(q), NOM4.link_placements(q)
    robot_links = [p for p in state if re.fullmatch(ROOT + r"/robot/[^/]+", p)]
    ghost_links = [p for p in state if re.fullmatch(ROOT + r"/ghost/[^/]+", p)]
    assert {leaf(p) for p in robot_links} >= {"base", "link1", "link2", "link3", "link4", "tool"}
    assert {leaf(p) for p in ghost_links} == {leaf(p) for p in robot_links}
    for path in robot_links:
        np.testing.assert_allclose(state[path]["transform"], worn_links[leaf(path)].homogeneous, atol=1e-12)
    for path in ghost_links:
        np.testing.assert_allclose(
            state[path]["transform"], nominal_links[leaf(path)].homogeneous, atol=1e-12
        )
    # the worn arm and the model disagree about where the tool is: that is what the ghost shows
    assert np.linalg.norm(worn_links["tool"].translation - nominal_links["tool"].translation) > 1e-3
    # every visual of the URDF is drawn, translucent for the ghost
    geometry = pin.buildGeomFromUrdf(WORN4.model, str(WORN4.urdf_path), pin.GeometryType.VISUAL)
    drawn = [p for p in state if p.startswith(ROOT + "/robot/") and state[p]["object"] and "/limit_" not in p]
    assert len(drawn) == geometry.ngeoms
    ghost_materials = [
        state[p]["object"]["materials"][0]
        for p in state
        if p.startswith(ROOT + "/ghost/") and state[p]["object"]
    ]
    assert ghost_materials and all(m["transparent"] and m["opacity"] < 1 for m in ghost_materials)

    # paths: the reference, one per trial, the latest and the desired one, at their samples
    ref_pts = points_of(state[ROOT + "/paths/reference"])
    np.testing.assert_allclose(ref_pts[::8, :2], REF, atol=1e-6)
    np.testing.assert_allclose(ref_pts[:, 2], 0.0)
    for trial in trials:
        pts = points_of(state[f"{ROOT}/paths/trial_{trial.index:03d}"])
        np.testing.assert_allclose(pts[::8, :2], trial.y, atol=1e-6)
    np.testing.assert_allclose(points_of(state[ROOT + "/paths/latest"])[::8, :2], last.y, atol=1e-6)
    np.testing.assert_allclose(points_of(state[ROOT + "/paths/desired"])[::8, :2], last.y_des, atol=1e-6)
    assert not np.allclose(last.y_des, REF), "trial 3 asks the IK for a corrected path"
    brightness = [colors_of(state[f"{ROOT}/paths/trial_{t.index:03d}"])[0].sum() for t in trials]
    assert brightness == sorted(brightness, reverse=True) and brightness[0] > brightness[-1]  # pale -> dark

    # limit markers: one per joint, visible exactly where the last sample sits at a limit
    for k, joint in enumerate(WORN4.joint_names):
        marker = [p for p in state if p.endswith("/limit_" + joint)]
        assert len(marker) == 1
        assert state[marker[0]]["props"]["visible"] is bool(last.active_mask[-1, k])

    # the browser-side animation of the last trial: every sample, markers switching with the mask
    anim = clips(state["__animation__"])
    for path in robot_links:
        keys = anim[path][".position"]
        assert len(keys) == len(last.theta)
        link = leaf(path)
        for j in (0, len(keys) // 2, len(keys) - 1):
            np.testing.assert_allclose(
                keys[j]["value"], WORN4.link_placements(last.theta[j])[link].translation, atol=1e-12
            )
    for k, joint in enumerate(WORN4.joint_names):
        path = next(p for p in anim if p.endswith("/limit_" + joint))
        assert [key["value"] for key in anim[path][".visible"]] == [bool(v) for v in last.active_mask[:, k]]
    assert any(last.active_mask[:, k].any() for k in range(WORN4.nq))

    # planar arm: the camera looks down z; the scene is shifted so that the orbit target lies in
    # the arm's plane; the robot at rest (every corner of every visual), its base and the
    # reference are in the picture and clear of the legend
    cam = state["/Cameras/default/rotated/<object>"]["props"]["position"]
    assert cam[0] == 0.0 and cam[1] > 0 and abs(cam[2]) <= 1e-3 * cam[1] + 1e-12
    shift = state[ROOT]["transform"]
    center = -shift[:3, 3]
    np.testing.assert_allclose(shift[:3, :3], np.eye(3))
    assert center[2] == 0.0
    check_framing(state, WORN4, [WORN4.neutral()], REF, nominal=NOM4)
    ndc = project(cam, center, np.column_stack([REF, np.zeros(len(REF))]))
    assert np.ptp(ndc[:, 0]) / 2 > 0.1, "and the path is not a speck"
    np.testing.assert_allclose(state["/Grid"]["transform"], shift)
    grid = points_of(state["/Grid"])  # the floor, in the plane of the base
    np.testing.assert_allclose(grid[:, 2], 0.0)
    assert grid[:, :2].min() < -5 and grid[:, :2].max() > 5  # all around the arm (0.5 m cells)

    # the legend names the colour of every path, the limit marker and the ghost, as drawn
    parts = legend_parts(state)
    drawn = {
        "reference": colors_of(state[ROOT + "/paths/reference"])[:1],
        "trials": np.array([colors_of(state[f"{ROOT}/paths/trial_{t.index:03d}"])[0] for t in trials]),
        "latest": colors_of(state[ROOT + "/paths/latest"])[:1],
        "desired": colors_of(state[ROOT + "/paths/desired"])[:1],
    }
    markers = [state[p]["object"]["materials"][0] for p in state if "/limit_" in p and state[p]["object"]]
    ghost = next(m for m in ghost_materials if m["opacity"] < 1)
    for row, label in LEGEND_LABELS.items():
        swatches = sorted(k for k in parts if k.startswith(row + "/swatch_"))
        colors = np.array([_rgb(parts[k]["materials"][0]["color"]) for k in swatches])
        texture = parts[row + "/label"]["textures"][0]
        assert texture["type"] == "_text" and texture["text"].strip() == label, row
        if row in drawn:  # the ramp: its first and last swatch are the first and last trial's colour
            np.testing.assert_allclose(colors[[0, -1]], drawn[row][[0, -1]], atol=1 / 255, err_msg=row)
        elif row == "limit":
            assert colors[0].tolist() == _rgb(markers[0]["color"]).tolist()
        else:
            assert colors[0].tolist() == _rgb(ghost["color"]).tolist()
            assert parts[row + "/swatch_0"]["materials"][0]["opacity"] == ghost["opacity"]
    assert len([k for k in parts if k.startswith("trials/swatch_")]) >= 3
    assert all(obj["materials"][0]["depthTest"] is False for obj in parts.values())  # drawn on top


LEGEND_LABELS = {
    "reference": "reference",
    "trials": "measured, 1st->last",
    "latest": "current trial",
    "desired": "desired (IK input)",
    "limit": "joint at a limit",
    "ghost": "nominal model",
}


def _rgb(color: int) -> np.ndarray:
    return np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255]) / 255


@pytest.mark.slow
def test_replay_on_the_live_viewer_plays_every_trial(trials):
    with LiveViewer(WORN4, TASK, REF, nominal=NOM4) as viewer:
        for trial in trials:
            viewer(trial)
        viewer.replay()
        state = scene_state(server_commands(viewer.zmq_url))
    anim = clips(state["__animation__"])
    assert len(anim[ROOT + "/robot/link2"][".position"]) == len(trials) * (len(REF) + 1)
    assert ROOT + "/paths/latest" not in state and ROOT + "/paths/desired" not in state
    assert all(f"{ROOT}/paths/desired_trial_{t.index:03d}" in anim for t in trials)


def test_ghost_can_be_switched_off(trials):
    with LiveViewer(WORN4, TASK, REF, nominal=NOM4, ghost=False) as viewer:
        viewer(trials[0])
        state = scene_state(server_commands(viewer.zmq_url))
    assert not any(p.startswith(ROOT + "/ghost") for p in state)
    assert any(p.startswith(ROOT + "/robot/link1/") for p in state)


def test_attaches_to_a_running_server_and_leaves_it_running(trials):
    with MeshcatServer() as server:
        viewer = LiveViewer(WORN4, TASK, REF, url=server.zmq_url)
        try:
            assert viewer.url == server.web_url and viewer.server is None
            viewer(trials[0])
        finally:
            viewer.close()
            viewer.close()
        assert server.running
        state = scene_state(server_commands(server.zmq_url))
        assert ROOT + "/paths/trial_001" in state


def test_a_dead_server_switches_the_viewer_off_without_stopping_the_run(trials, capsys):
    server = MeshcatServer()
    viewer = LiveViewer(WORN4, TASK, REF, url=server.zmq_url, timeout=0.3)
    held = socket.socket()
    try:
        server.stop()
        # the dead server's port held, bound but not listening (connections refused): no server
        # of another test worker can take it and answer in its place
        held.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        held.bind(("127.0.0.1", int(server.zmq_url.rsplit(":", 1)[1])))
        viewer(trials[0])  # must return (after the timeout), not raise or hang
        viewer(trials[1])
        assert not viewer.connected
        err = capsys.readouterr().err
        assert err.count("live view stopped") == 1 and server.zmq_url in err
    finally:
        viewer.close()
        held.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bad_viewer_settings_raise_configuration_errors():
    with pytest.raises(ConfigurationError, match="no meshcat-server answers"):
        LiveViewer(WORN4, TASK, REF, url=f"tcp://127.0.0.1:{_free_port()}", timeout=0.2)
    with pytest.raises(ConfigurationError, match="zmq URL"):
        LiveViewer(WORN4, TASK, REF, url="http://127.0.0.1:7000/static/")
    with pytest.raises(ConfigurationError, match="fps"):
        LiveViewer(WORN4, TASK, REF, fps=0.0)
    with pytest.raises(ConfigurationError, match="joints"):
        LiveViewer(WORN4, TASK, REF, nominal=NOM2)


def test_missing_mesh_raises_robot_load_error(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        """<robot name="arm">
          <link name="base"/>
          <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
            <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
          <link name="l1"><visual><geometry><mesh filename="package://nowhere/l1.stl"/></geometry></visual></link>
        </robot>"""
    )
    robot = load_robot(urdf, "l1")
    with pytest.raises(RobotLoadError, match="l1.stl"):
        LiveViewer(robot, TASK, np.zeros((3, 2)))


# ---------------------------------------------------------------------------- 3-D robot, meshes
@pytest.mark.slow
def test_panda_meshes_resolve_and_the_locked_fingers_follow_the_hand():
    panda = load_example_robot("panda")
    task = PositionTask()
    lo, hi = panda.lower, panda.upper
    s = np.linspace(0, 1, 6)[:, None]
    theta = panda.clip(0.5 * (lo + hi) + 0.3 * (hi - lo) * np.sin(2 * math.pi * s) * 0.5)  # (6, 7)
    plant = KinematicPlant(panda, task)
    y = plant.execute(theta)
    trial = evaluate_trial(1, np.full(3, np.nan), y, y, theta, plant, task, lo, hi, "eq15")
    with LiveViewer(panda, task, y) as viewer:
        viewer(trial)
        state = scene_state(server_commands(viewer.zmq_url))

    full = pin.buildModelFromUrdf(str(panda.urdf_path))
    geometry = pin.buildGeomFromUrdf(
        full, str(panda.urdf_path), pin.GeometryType.VISUAL, package_dirs=list(panda.package_dirs)
    )
    q_full = np.zeros(full.nq)
    for name in list(full.names)[1:]:
        idx = full.joints[full.getJointId(name)].idx_q
        q_full[idx] = (
            theta[-1][panda.joint_names.index(name)] if name in panda.joint_names else panda.locked[name]
        )
    data, gdata = full.createData(), geometry.createData()
    pin.forwardKinematics(full, data, q_full)
    pin.updateGeometryPlacements(full, data, geometry, gdata)
    assert geometry.ngeoms == 11
    for k, obj in enumerate(geometry.geometryObjects):
        paths = [p for p in state if p.startswith(ROOT + "/robot/") and p.endswith("/" + obj.name)]
        assert len(paths) == 1, obj.name
        node = state[paths[0]]
        mesh = node["object"]["object"]
        assert mesh["type"] == "_meshfile_object" and mesh["format"] == "dae" and len(mesh["data"]) > 1000
        link = state[paths[0].rsplit("/", 1)[0]]["transform"]
        np.testing.assert_allclose(link @ node["transform"], gdata.oMg[k].homogeneous, atol=1e-12)


@pytest.mark.slow
def test_3d_view_frames_the_whole_arm_and_the_circle_clear_of_the_legend_with_the_floor_under_it():
    """The Panda's 5 cm circle (the CLI's default reference around the home posture's tool), the
    live viewer framing the arm at the home posture: the camera looks from beyond the circle, 30
    deg above, 60 deg right of the direction the arm reaches in, and orbits a point at the
    circle's depth; every corner of every visual and the circle are in an 800 x 600 picture and
    clear of the legend; the circle is not a speck; the floor lies at the base, under the robot."""
    panda, task = load_example_robot("panda"), PositionTask()
    home = panda.clip(np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]))
    start = panda.placement(home).translation
    reference = circle(start, 0.05, n=100)
    with LiveViewer(panda, task, reference, ghost=False, postures=home[None, :]) as viewer:
        state = scene_state(server_commands(viewer.zmq_url))
    camera = state[CAMERA]["props"]["position"]
    shift = state[ROOT]["transform"]
    center = -shift[:3, 3]
    x, up, minus_y = camera
    r = math.sqrt(x * x + up * up + minus_y * minus_y)
    assert math.degrees(math.asin(up / r)) == pytest.approx(30.0)
    middle = 0.5 * (reference.min(axis=0) + reference.max(axis=0))
    heading = math.degrees(math.atan2(middle[1], middle[0]))  # the base is the world origin
    assert math.degrees(math.atan2(-minus_y, x)) == pytest.approx(heading - 60.0)
    view_axis = -np.array([x, -minus_y, up]) / r  # world frame, from the camera to the target
    assert (middle - center) @ view_axis == pytest.approx(0.0, abs=1e-9)  # the circle's depth

    check_framing(state, panda, [home], reference)
    ndc = project(camera, center, reference)
    share = np.ptp(ndc[:, 0]) / 2
    assert share >= 0.08, f"the circle spans {share:.1%} of the width"
    links = panda.link_placements(home)

    np.testing.assert_allclose(state["/Grid"]["transform"], shift)  # the floor moves with the scene
    grid = points_of(state["/Grid"])
    np.testing.assert_allclose(grid[:, 2], links["panda_link0"].translation[2], atol=1e-7)
    assert grid[:, :2].min() <= -1.0 and grid[:, :2].max() >= 1.0  # under the whole reach
    segments = np.linalg.norm(grid[1::2] - grid[::2], axis=1)
    assert segments.max() <= 0.1 + 1e-6, "cut at every cell (long lines vanish near the camera)"
    assert set(legend_parts(state)) >= {"panel", "reference/label", "desired/swatch_0"}
    assert not any(k.startswith("ghost/") for k in legend_parts(state)), "no ghost, no ghost row"


# ---------------------------------------------------------------------------- HTML replay
def test_replay_html_is_self_contained_and_animates_every_trial(trials, tmp_path):
    path = write_replay_html(
        tmp_path / "sub" / "replay.html", WORN4, TASK, REF, trials, nominal=NOM4, fps=30, hold=0.5
    )
    html = path.read_text()
    assert re.search(r"<script[^>]+src=|<link[^>]+href=", html) is None, "no external resources"
    state = scene_state(decode_commands(html))
    anim = clips(state["__animation__"])
    n, hold = len(REF), 15
    link = ROOT + "/robot/link2"
    keys = anim[link][".position"]
    assert len(keys) == len(trials) * (n + 1)  # every sample of every trial, plus the pause key
    for i, trial in enumerate(trials):
        start = i * (n + hold)
        first = next(k for k in keys if k["time"] == start)
        np.testing.assert_allclose(
            first["value"], WORN4.link_placements(trial.theta[0])["link2"].translation, atol=1e-12
        )
    assert ROOT + "/ghost/link2" in anim
    for i, trial in enumerate(trials):
        name = f"trial_{trial.index:03d}"
        visible = {k["time"]: k["value"] for k in anim[f"{ROOT}/paths/{name}"][".visible"]}
        assert visible[i * (n + hold)] is True and (i == 0 or visible[0] is False)
        assert ROOT + f"/paths/desired_{name}" in anim
    assert ROOT + "/paths/reference" in state
    np.testing.assert_allclose(
        state[link]["transform"], WORN4.link_placements(trials[-1].theta[-1])["link2"].homogeneous, atol=1e-12
    )


def test_replay_errors_are_named(trials, tmp_path):
    with pytest.raises(ConfigurationError, match="no trials"):
        write_replay_html(tmp_path / "r.html", WORN4, TASK, REF, [])
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError):
        write_replay_html(blocker / "r.html", WORN4, TASK, REF, trials)
    with pytest.raises(ConfigurationError, match="fps"):
        write_replay_html(tmp_path / "r.html", WORN4, TASK, REF, trials, fps=-1)


@pytest.mark.slow
def test_no_server_is_left_behind(trials, tmp_path):
    """Every way this module starts a server stops it again: a viewer closed by its context
    manager or by close(), viewers and replays whose set-up fails after their server started, a
    replay that succeeds. our_servers() sees a running one (so its empty list means something)."""
    assert our_servers() == []
    with LiveViewer(WORN4, TASK, REF, nominal=NOM4) as viewer:
        assert our_servers() == [viewer.server.pid]
    assert our_servers() == []
    viewer = LiveViewer(WORN4, TASK, REF)
    assert our_servers() == [viewer.server.pid]
    viewer.close()
    assert our_servers() == []
    bad = tmp_path / "arm.urdf"
    bad.write_text(
        """<robot name="arm"><link name="base"/>
          <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
            <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
          <link name="l1"><visual><geometry><mesh filename="package://nowhere/l1.stl"/></geometry></visual></link>
        </robot>"""
    )
    with pytest.raises(RobotLoadError) as failed_mesh:  # held: the viewer is not garbage yet
        LiveViewer(load_robot(bad, "l1"), TASK, np.zeros((3, 2)))
    with pytest.raises(ConfigurationError, match="joints") as failed_nominal:
        LiveViewer(WORN4, TASK, REF, nominal=NOM2)
    with pytest.raises(ConfigurationError, match="joints") as failed_replay:
        write_replay_html(tmp_path / "r.html", WORN4, TASK, REF, trials, nominal=NOM2)
    assert our_servers() == [], (failed_mesh, failed_nominal, failed_replay)
    write_replay_html(tmp_path / "r.html", WORN4, TASK, REF, trials[:1])
    assert our_servers() == []


def our_servers() -> list[int]:
    """meshcat-server processes started by this test process that are still running."""
    children = Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children")
    alive = []
    for pid in children.read_text().split():
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except FileNotFoundError:
            continue
        if b"ZMQWebSocketBridge" in cmdline and not pid_gone(int(pid), within=0.0):
            alive.append(int(pid))
    return alive


@pytest.fixture(autouse=True)
def _each_test_stops_its_servers():
    """After every test of this module: no meshcat-server it started is still running (a leak is
    killed so that it cannot fail the next test too)."""
    before = set(our_servers())
    yield
    left = sorted(set(our_servers()) - before)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"the test left meshcat-server processes running: {left}"


def test_replay_stores_each_mesh_file_once_and_splits_the_multi_material_ones(tmp_path):
    """The UR5 replay with its nominal ghost: each mesh file (or each part of a split one) is
    stored once in the page's table and both the robot and the ghost name the same entries; a
    file whose scene has several meshes, one in several materials (shoulder, upper arm, wrists:
    meshcat's viewer draws nothing of the multi-material one), is sent as one part per mesh
    instance, each with a single mesh, together holding every mesh of the file; the page is the
    mesh files plus the viewer's JavaScript plus at most 0.4 MB."""
    import json
    import xml.etree.ElementTree as ET

    from ilc_pin.viz.server import import_meshcat

    ur5, task = load_example_robot("ur5"), PositionTask()
    home = np.array([0.0, -1.571, 1.571, -1.571, -1.571, 0.0])
    reference = circle(ur5.placement(home).translation, 0.05, n=4)
    plant = KinematicPlant(ur5, task)
    trials = run_ilc(IKSolver(ur5, task), plant, reference, 1.0, tol=0.0, max_trials=1).trials
    html = write_replay_html(tmp_path / "ur5.html", ur5, task, reference, trials, nominal=ur5).read_text()
    geometry = pin.buildGeomFromUrdf(
        ur5.model, str(ur5.urdf_path), pin.GeometryType.VISUAL, package_dirs=list(ur5.package_dirs)
    )
    files = sum(Path(p).stat().st_size for p in {o.meshPath for o in geometry.geometryObjects})
    viewer_js = (Path(import_meshcat().__file__).parent / "viewer" / "dist" / "main.min.js").stat().st_size
    assert len(html.encode()) < files + viewer_js + 400_000, (len(html), files, viewer_js)

    from ilc_pin.viz.page import MESH_REF

    table = json.loads(re.search(r"const meshes = (\[.*?\]);\n", html, re.S).group(1).replace("<\\/", "</"))
    state = scene_state(decode_commands(html))

    def refs(obj: dict) -> list[int]:
        found = [obj["data"]] if isinstance(obj.get("data"), str) else []
        for child in obj.get("children", []):
            found += [f"{MESH_REF}{k}" for k in refs(child)]
        return [int(r[len(MESH_REF) :]) for r in found if r.startswith(MESH_REF)]

    ns = "{http://www.collada.org/2005/11/COLLADASchema}"
    split = set()
    for obj in geometry.geometryObjects:
        link = ur5.model.frames[obj.parentFrame].name
        robot = state[f"{ROOT}/robot/{link}/{obj.name}"]["object"]
        ghost = state[f"{ROOT}/ghost/{link}/{obj.name}"]["object"]
        entries = refs(robot["object"])
        assert entries and entries == [k for g in ghost["geometries"] for k in refs(g)], obj.name
        original = ET.parse(obj.meshPath).getroot()
        meshes = {
            g.get("id")
            for g in original.iter(ns + "geometry")
            if g.find(f"{ns}mesh/{ns}triangles") is not None or g.find(f"{ns}mesh/{ns}polylist") is not None
        }
        if len(entries) == 1:
            assert table[entries[0]] == Path(obj.meshPath).read_text(), obj.name
            continue
        split.add(link)
        found = set()
        for k in entries:
            part = ET.fromstring(table[k])
            assert len(list(part.iter(ns + "instance_geometry"))) == 1, obj.name
            found |= {g.get("id") for g in part.iter(ns + "geometry")}
        assert found == meshes, obj.name
    assert split == {"shoulder_link", "upper_arm_link", "wrist_1_link", "wrist_2_link"}
