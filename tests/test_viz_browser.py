"""The MeshCat viewer in a real browser: headless Chromium (the first of ``chromium``,
``chromium-browser`` on PATH, else Debian's /usr/bin/chromium) driven by Playwright's Python
package. Checks what a person would see: the live scene while trials come in, link poses against
Pinocchio, pixels that change when the robot is hidden, the offline replay of the planar arm and
of the Panda with its meshes.

Without chromium or Playwright the browser tests skip with the install command; under ``CI=true``
they fail instead (``.ci/run`` installs chromium and sets ``CI=true``)."""

from __future__ import annotations

import io
import os
import shutil
import sys
from pathlib import Path
from typing import NoReturn

import numpy as np
import pytest
from conftest import URDF, in_ci

from ilc_pin.ik import IKSolver
from ilc_pin.ilc import run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight
from ilc_pin.viz import LiveViewer, write_replay_html
from ilc_pin.viz.geometry import rgb_int
from ilc_pin.viz.scene import (
    DESIRED_RGB,
    FIRST_TRIAL_RGB,
    LAST_TRIAL_RGB,
    LATEST_RGB,
    LIMIT_RGB,
    REFERENCE_RGB,
)

CHROMIUM_NAMES = ("chromium", "chromium-browser")  # looked up on PATH, in this order
CHROMIUM_FALLBACK = Path("/usr/bin/chromium")  # Debian's, when PATH does not have it
INSTALL_CHROMIUM = "install it with: apt-get install chromium"
INSTALL_PLAYWRIGHT = (
    "install it with: pip install -e '.[test]' (Playwright's Python package drives the system "
    "chromium: no `playwright install` download)"
)
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",  # WebGL on SwiftShader (--use-gl=swiftshader kills WebGL)
]
VIEWPORT = {"width": 800, "height": 600}
TASK = PlanarTask()
NOM4 = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
WORN4 = load_robot(URDF / "planar_4link_worn.urdf", "tool")
REF = figure_eight()
ROOT = ["meshcat", "ilc_pin"]

# Helpers installed in the page: a scene node by path without creating it (SceneNode.find would
# create missing nodes), and a promise resolved after n animation frames. Playwright's evaluate()
# has no timeout, so nothing evaluated here may wait forever.
JS_HELPERS = """() => {
    window.ilcNode = (path) => {
        let node = viewer.scene_tree;
        for (const name of path) {
            node = node.children[name];
            if (node === undefined) return null;
        }
        return node;
    };
    window.ilcFrames = (n) => new Promise((done) => {  // never hangs: at most 2 s
        setTimeout(done, 2000);
        const step = (k) => (k <= 0 ? done() : requestAnimationFrame(() => step(k - 1)));
        step(n);
    });
}"""


def find_chromium() -> str | None:
    """The chromium executable: the first of :data:`CHROMIUM_NAMES` on PATH, else the fallback."""
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    if CHROMIUM_FALLBACK.is_file() and os.access(CHROMIUM_FALLBACK, os.X_OK):
        return str(CHROMIUM_FALLBACK)
    return None


def browser_unavailable(message: str) -> NoReturn:
    """Fail under CI=true (nothing may skip there), else skip loudly with ``message``."""
    if in_ci():
        pytest.fail(f"{message} -- CI=true: the browser tests must run, not skip", pytrace=False)
    print(f"\n*** SKIPPING BROWSER TESTS: {message} ***", file=sys.stderr)
    pytest.skip(message)


def browser_tools():
    """``(chromium executable, playwright.sync_api.sync_playwright)``, or fail/skip saying why."""
    chromium = find_chromium()
    if chromium is None:
        names = ", ".join(CHROMIUM_NAMES)
        browser_unavailable(f"no chromium on PATH ({names}) nor at {CHROMIUM_FALLBACK}; {INSTALL_CHROMIUM}")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        browser_unavailable(f"Playwright's Python package is not installed; {INSTALL_PLAYWRIGHT}")
    return chromium, sync_playwright


@pytest.fixture(scope="module")
def browser():
    executable, sync_playwright = browser_tools()
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture
def page(browser):
    context = browser.new_context(viewport=VIEWPORT)
    context.set_default_timeout(15_000)  # every wait_for_function, goto, screenshot
    page = context.new_page()
    page.errors = []
    page.on("pageerror", lambda exc: page.errors.append(str(exc)))
    try:
        yield page
    finally:
        context.close()


@pytest.fixture
def viewer():
    live = LiveViewer(WORN4, TASK, REF, nominal=NOM4, fps=120.0)  # 61 samples: a 0.5 s animation
    try:
        yield live
    finally:
        live.close()
    assert not live.server.running


def screenshot(page) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.locator("canvas").screenshot())).convert("RGB"), dtype=int)


def changed_pixels(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.count_nonzero(np.abs(a - b).max(axis=2) > 24))


def set_visible(page, path: list[str], visible: bool) -> None:
    """Show or hide the scene node at ``path`` and wait for the picture to follow."""
    page.evaluate(
        """async ([path, visible]) => {
            ilcNode(path).object.visible = visible;
            viewer.set_dirty();
            await ilcFrames(3);
        }""",
        [path, visible],
    )


def set_robot_visible(page, visible: bool) -> None:
    set_visible(page, [*ROOT, "robot"], visible)


def changed_box(a: np.ndarray, b: np.ndarray) -> tuple[int, int, int, int, int]:
    """``(count, left, top, right, bottom)`` of the pixels that differ between two screenshots."""
    rows, cols = np.nonzero(np.abs(a - b).max(axis=2) > 24)
    if len(rows) == 0:
        return 0, 0, 0, 0, 0
    return len(rows), int(cols.min()), int(rows.min()), int(cols.max()), int(rows.max())


LEGEND_PATH = ["Cameras", "default", "rotated", "<object>", "ilc_pin_legend"]

# What the camera sees, from the page's own three.js camera: per path node its visibility and the
# box of its points in normalised device coordinates (-1..1, y up), the same for every link
# origin and legend part (with its colour), the floor grid's vertex heights in the ilc_pin root
# frame (the robot's world frame), the orbit target in that frame and the view direction.
JS_VIEW = """([root, legend]) => {
    viewer.scene.updateMatrixWorld(true);
    const cam = viewer.camera;
    cam.updateMatrixWorld(true);
    const rootNode = ilcNode(root).object;
    const toRoot = rootNode.matrixWorld.clone().invert();
    const v = rootNode.position.clone();
    const box = (obj) => {
        const lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
        obj.traverse((o) => {
            const pos = o.geometry && o.geometry.attributes.position;
            if (!pos) return;
            for (let i = 0; i < pos.count; i++) {
                v.fromBufferAttribute(pos, i).applyMatrix4(o.matrixWorld).project(cam);
                lo[0] = Math.min(lo[0], v.x); lo[1] = Math.min(lo[1], v.y);
                hi[0] = Math.max(hi[0], v.x); hi[1] = Math.max(hi[1], v.y);
            }
        });
        return {lo: lo, hi: hi};
    };
    const paths = {};
    for (const [name, node] of Object.entries(ilcNode([...root, "paths"]).children)) {
        paths[name] = {visible: node.object.visible, ...box(node.children["<object>"].object)};
    }
    const links = {};
    for (const [name, node] of Object.entries(ilcNode([...root, "robot"]).children)) {
        v.setFromMatrixPosition(node.object.matrixWorld).project(cam);
        links[name] = [v.x, v.y, v.z];
    }
    const parts = {}, legendNode = ilcNode(legend);
    if (legendNode) legendNode.object.traverse((o) => {
        if (!o.isMesh) return;
        const name = o.parent.parent.name + "/" + o.parent.name;  // <row>/<part>, or .../panel
        parts[name] = {color: o.material.color.getHex(), texture: !!o.material.map, ...box(o)};
    });
    const grid = ilcNode(["Grid", "<object>"]).object, pos = grid.geometry.attributes.position;
    const z = [Infinity, -Infinity];
    for (let i = 0; i < pos.count; i++) {
        v.fromBufferAttribute(pos, i).applyMatrix4(grid.matrixWorld).applyMatrix4(toRoot);
        z[0] = Math.min(z[0], v.z); z[1] = Math.max(z[1], v.z);
    }
    const target = rootNode.position.clone().set(0, 0, 0).applyMatrix4(toRoot);
    const dir = rootNode.position.clone();
    cam.getWorldDirection(dir);
    return {paths: paths, links: links, legend: parts, grid_z: z, target: [target.x, target.y, target.z],
            direction: [dir.x, dir.y, dir.z]};
}"""


def visible_paths_box(view: dict) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner (NDC) of every visible path's points."""
    shown = [p for p in view["paths"].values() if p["visible"]]
    return np.min([p["lo"] for p in shown], axis=0), np.max([p["hi"] for p in shown], axis=0)


def check_legend(page, view: dict, rows: list[str], shown: np.ndarray) -> None:
    """The legend's swatches have the colours of what they name, it sits in the top-left
    quarter of the picture, and it is drawn there (hiding it changes pixels there only)."""
    parts = view["legend"]
    assert parts, "no legend in the scene"
    expected = {
        "reference/swatch_0": REFERENCE_RGB,
        "trials/swatch_0": FIRST_TRIAL_RGB,
        "trials/swatch_3": LAST_TRIAL_RGB,
        "latest/swatch_0": LATEST_RGB,
        "desired/swatch_0": DESIRED_RGB,
        "limit/swatch_0": LIMIT_RGB,
    }
    for part, rgb in expected.items():
        assert parts[part]["color"] == rgb_int(rgb), part
    assert {name.split("/")[0] for name in parts if name.endswith("/label")} == set(rows)
    assert all(parts[f"{row}/label"]["texture"] for row in rows)
    solid = [p for name, p in parts.items() if not name.endswith("/label")]  # labels: mostly clear canvas
    lo = np.min([p["lo"] for p in solid], axis=0)
    hi = np.max([p["hi"] for p in solid], axis=0)
    assert lo[0] > -1 and hi[1] < 1 and hi[0] < 0 and lo[1] > 0, (lo, hi)  # top-left quarter
    set_visible(page, LEGEND_PATH, False)
    count, left, top, right, bottom = changed_box(shown, screenshot(page))
    set_visible(page, LEGEND_PATH, True)
    width, height = VIEWPORT["width"], VIEWPORT["height"]
    assert count > 2000 and right < width / 2 and bottom < height / 2, (count, left, top, right, bottom)


@pytest.mark.slow
def test_live_viewer_in_chromium(page, viewer):
    page.goto(viewer.url)
    page.evaluate(JS_HELPERS)
    page.wait_for_function("() => viewer.connection && viewer.connection.readyState === 1")
    page.wait_for_function("(p) => ilcNode(p) !== null", arg=[*ROOT, "paths", "reference", "<object>"])

    def observe(trial):  # the browser must show each trial as it completes
        viewer(trial)
        page.wait_for_function("(p) => ilcNode(p) !== null", arg=[*ROOT, "paths", f"trial_{trial.index:03d}"])

    result = run_ilc(
        IKSolver(NOM4, TASK), KinematicPlant(WORN4, TASK), REF, 0.9, tol=0.0, max_trials=3, observer=observe
    )
    last = result.trials[-1]
    page.wait_for_function("() => viewer.animator.actions.length > 0 && !viewer.animator.playing")

    # the robot (every link with its geometry), the ghost and all paths are in the scene
    tree = page.evaluate(
        """(root) => {
            const names = (path) => Object.keys(ilcNode(path).children);
            const robot = {};
            for (const link of names([...root, "robot"])) robot[link] = names([...root, "robot", link]);
            return {robot: robot, ghost: names([...root, "ghost"]), paths: names([...root, "paths"])};
        }""",
        ROOT,
    )
    assert {"base", "link1", "link2", "link3", "link4", "tool"} <= set(tree["robot"])
    assert any(child.startswith("link2_") for child in tree["robot"]["link2"])
    assert set(tree["ghost"]) >= {"link1", "link2", "link3", "link4"}
    assert {"reference", "trial_001", "trial_002", "trial_003", "latest", "desired"} <= set(tree["paths"])
    ref_points = page.evaluate(
        "(p) => Array.from(ilcNode(p).object.geometry.attributes.position.array)",
        [*ROOT, "paths", "reference", "<object>"],
    )
    ref_points = np.array(ref_points).reshape(-1, 3)
    np.testing.assert_allclose(ref_points[::8, :2], REF, atol=1e-6)

    # each link's pose in the browser (relative to the ilc_pin root, the robot's world frame)
    # is Pinocchio's for the last configuration shown
    matrices = page.evaluate(
        """(root) => {
            viewer.scene.updateMatrixWorld(true);
            const out = {__root__: ilcNode(root).object.matrixWorld.elements.slice()};
            const robot = ilcNode([...root, "robot"]);
            for (const [name, node] of Object.entries(robot.children)) {
                out[name] = node.object.matrixWorld.elements.slice();
            }
            return out;
        }""",
        ROOT,
    )
    world = np.linalg.inv(np.array(matrices.pop("__root__")).reshape(4, 4).T)
    expected = WORN4.link_placements(last.theta[-1])
    for name, elements in matrices.items():
        pose = world @ np.array(elements).reshape(4, 4).T
        np.testing.assert_allclose(pose, expected[name].homogeneous, atol=1e-6, err_msg=name)

    # the robot is really drawn: hiding it changes pixels, showing it again restores them
    shown = screenshot(page)
    set_robot_visible(page, False)
    hidden = screenshot(page)
    set_robot_visible(page, True)
    again = screenshot(page)
    assert changed_pixels(shown, hidden) > 300
    assert changed_pixels(shown, again) < 0.1 * changed_pixels(shown, hidden)
    assert page.errors == []


@pytest.mark.slow
def test_replay_html_renders_offline_from_file(page, tmp_path):
    result = run_ilc(IKSolver(NOM4, TASK), KinematicPlant(WORN4, TASK), REF, 0.9, tol=0.0, max_trials=2)
    fps, hold = 120.0, 0.2  # trial 2 starts at (61 + 24) / 120 = 0.71 s
    path = write_replay_html(
        tmp_path / "replay.html", WORN4, TASK, REF, result.trials, nominal=NOM4, fps=fps, hold=hold
    )
    requests = []
    page.on("request", lambda request: requests.append(request.url))
    page.context.set_offline(True)
    page.goto(path.resolve().as_uri())
    page.evaluate(JS_HELPERS)
    page.wait_for_function(
        "(p) => ilcNode(p) !== null && viewer.animator.actions.length > 0",
        arg=[*ROOT, "robot", "link2", "link2_0", "<object>"],
    )
    assert [u for u in requests if not u.startswith(("file:", "data:"))] == []
    nodes = page.evaluate("(p) => Object.keys(ilcNode(p).children)", [*ROOT, "paths"])
    assert {"reference", "trial_001", "trial_002", "desired_trial_002"} <= set(nodes)
    # the replay plays: its clock moves on, through the first trial into the second
    page.wait_for_function("(t) => viewer.animator.time > t", arg=(len(REF) + hold * fps) / fps + 0.05)
    # not a blank canvas: the robot shows up in the pixels
    page.wait_for_function("() => !viewer.animator.playing")
    shown = screenshot(page)
    assert len(np.unique(shown.reshape(-1, 3), axis=0)) > 50
    set_robot_visible(page, False)
    assert changed_pixels(shown, screenshot(page)) > 300
    set_robot_visible(page, True)

    # the planar view as before: straight down z at the box around the reference and the base,
    # the figure-eight a fifth of the picture wide; the floor in the plane z = 0, drawn all over
    view = page.evaluate(JS_VIEW, [ROOT, LEGEND_PATH])
    np.testing.assert_allclose(view["direction"], [0, -1, 0], atol=1e-3)  # three.js: y up
    box = np.vstack([REF, [[0.0, 0.0]]])  # the reference and the base
    np.testing.assert_allclose(view["target"], [*(0.5 * (box.min(axis=0) + box.max(axis=0))), 0.0], atol=1e-6)
    lo, hi = visible_paths_box(view)
    assert np.all(lo > -1) and np.all(hi < 1) and (hi[0] - lo[0]) / 2 >= 0.15, (lo, hi)
    assert all(np.all(np.abs(p[:2]) < 1) for p in view["links"].values())
    np.testing.assert_allclose(view["grid_z"], [0.0, 0.0], atol=1e-9)
    set_visible(page, ["Grid"], False)
    count, *_ = changed_box(shown, screenshot(page))
    set_visible(page, ["Grid"], True)
    assert count > 3000, count
    check_legend(page, view, ["reference", "trials", "latest", "desired", "limit", "ghost"], shown)
    legend = view["legend"]["ilc_pin_legend/panel"]  # and it does not cover the reference
    ref = view["paths"]["reference"]
    assert legend["hi"][0] < ref["lo"][0] or legend["lo"][1] > ref["hi"][1], (legend, ref)
    assert page.errors == []


# ---------------------------------------------------------------------------- the Panda's meshes
def panda_visuals(robot, q) -> dict[str, tuple[int, np.ndarray, np.ndarray]]:
    """Visual name -> (triangles, lower and upper corner of its world bounding box [m]) at ``q``,
    from the URDF's meshes as Pinocchio (coal) loads them."""
    import pinocchio as pin

    geometry = pin.buildGeomFromUrdf(
        robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, package_dirs=list(robot.package_dirs)
    )
    data, gdata = robot.model.createData(), geometry.createData()
    pin.forwardKinematics(robot.model, data, np.asarray(q, float))
    pin.updateGeometryPlacements(robot.model, data, geometry, gdata)
    out = {}
    for k, obj in enumerate(geometry.geometryObjects):
        assert obj.meshPath.endswith(".dae"), obj.meshPath  # a real mesh, not a primitive
        vertices = np.asarray(obj.geometry.vertices()) * np.asarray(obj.meshScale)  # (V, 3) in the mesh
        world = vertices @ gdata.oMg[k].rotation.T + gdata.oMg[k].translation
        out[obj.name] = (int(obj.geometry.num_tris), world.min(axis=0), world.max(axis=0))
    return out


# Per drawn visual under robot/<link>/<name>: triangles of its three.js meshes and their vertices'
# bounding box in the ilc_pin root frame (the robot's world frame).
JS_MESHES = """(root) => {
    viewer.scene.updateMatrixWorld(true);
    const toRoot = ilcNode(root).object.matrixWorld.clone().invert();
    const out = {};
    for (const [link, node] of Object.entries(ilcNode([...root, "robot"]).children)) {
        for (const [name, child] of Object.entries(node.children)) {
            const holder = child.children["<object>"];
            if (name.startsWith("limit_") || !holder || !holder.object) continue;
            const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
            let triangles = 0;
            holder.object.traverse((o) => {
                if (!o.isMesh) return;
                const pos = o.geometry.attributes.position;
                triangles += (o.geometry.index ? o.geometry.index.count : pos.count) / 3;
                const e = toRoot.clone().multiply(o.matrixWorld).elements;  // column-major
                for (let i = 0; i < pos.count; i++) {
                    const x = pos.getX(i), y = pos.getY(i), z = pos.getZ(i);
                    for (let r = 0; r < 3; r++) {
                        const v = e[r] * x + e[4 + r] * y + e[8 + r] * z + e[12 + r];
                        lo[r] = Math.min(lo[r], v);
                        hi[r] = Math.max(hi[r], v);
                    }
                }
            });
            out[name] = {link: link, triangles: triangles, lo: lo, hi: hi};
        }
    }
    return out;
}"""


@pytest.mark.slow
def test_panda_replay_draws_its_meshes_offline(browser, tmp_path):
    from ilc_pin.robots import load_example_robot
    from ilc_pin.task import PositionTask
    from ilc_pin.trajectory import circle

    panda, task = load_example_robot("panda"), PositionTask()
    centre = panda.placement(panda.clip(0.5 * (panda.lower + panda.upper))).translation
    reference = circle(centre, 0.05, n=8)  # 8 samples, 2 trials: a short replay
    result = run_ilc(
        IKSolver(panda, task), KinematicPlant(panda, task), reference, 1.0, tol=0.0, max_trials=2
    )
    path = write_replay_html(tmp_path / "panda.html", panda, task, reference, result.trials, hold=0.1)

    # the network is off, and every request that is not a local file is aborted and recorded
    context = browser.new_context(viewport=VIEWPORT, offline=True)
    context.set_default_timeout(30_000)
    requests = []

    def route(r):
        requests.append(r.request.url)
        if r.request.url.startswith(("file:", "data:")):
            r.continue_()
        else:
            r.abort()

    context.route("**/*", route)
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("requestfailed", lambda request: errors.append(f"request failed: {request.url[:80]}"))
    try:
        page.goto(path.resolve().as_uri())
        page.evaluate(JS_HELPERS)
        page.wait_for_function("() => viewer.animator.actions.length > 0 && !viewer.animator.playing")
        assert requests == [path.resolve().as_uri()]  # the page itself, nothing else
        drawn = page.evaluate(JS_MESHES, ROOT)

        # every visual of the URDF is a mesh in the browser, posed at the replay's last sample
        expected = panda_visuals(panda, result.trials[-1].theta[-1])
        assert len(expected) == 11 and set(drawn) == set(expected)
        for name, (triangles, lo, hi) in expected.items():
            mesh = drawn[name]  # coal's loader drops a few degenerate triangles: 0.1 %
            assert mesh["triangles"] == pytest.approx(triangles, rel=1e-3), name
            np.testing.assert_allclose(mesh["lo"], lo, atol=1e-6, err_msg=name)
            np.testing.assert_allclose(mesh["hi"], hi, atol=1e-6, err_msg=name)

        # and the meshes are rendered: hiding the robot changes the pixels
        shown = screenshot(page)
        set_robot_visible(page, False)
        assert changed_pixels(shown, screenshot(page)) > 1000
        set_robot_visible(page, True)
        check_panda_view(page, reference, shown)
        assert errors == []
    finally:
        context.close()


def check_panda_view(page, reference: np.ndarray, shown: np.ndarray) -> None:
    """The 5 cm circle fills a good part of the picture, drawn over the hand; the arm is in view;
    the floor is at the base, drawn under the robot (not a far-off band); the legend. ``shown``:
    a screenshot of the page as it is."""
    width, height = VIEWPORT["width"], VIEWPORT["height"]
    view = page.evaluate(JS_VIEW, [ROOT, LEGEND_PATH])
    centre = 0.5 * (reference.min(axis=0) + reference.max(axis=0))
    np.testing.assert_allclose(view["target"], centre, atol=1e-6)  # the camera orbits the paths
    lo, hi = visible_paths_box(view)
    share = (hi[0] - lo[0]) / 2  # of the picture's width
    assert np.all(lo > -1) and np.all(hi < 1) and share >= 0.15, (lo, hi, share)
    links = [name for name, (x, y, z) in view["links"].items() if abs(x) < 1 and abs(y) < 1 and abs(z) < 1]
    assert "panda_hand" in links and len(links) >= 4, links  # the arm reaching to the circle

    set_visible(page, [*ROOT, "paths"], False)  # the paths are seen, not hidden behind the hand
    count, left, top, right, bottom = changed_box(shown, screenshot(page))
    set_visible(page, [*ROOT, "paths"], True)
    assert count > 500 and right - left >= 0.9 * share * width, (count, left, right, share)

    # the floor: at the height of the base (the world origin: panda_link0), drawn in the lower
    # half of the picture, under the robot
    np.testing.assert_allclose(view["grid_z"], [0.0, 0.0], atol=1e-6)
    set_visible(page, ["Grid"], False)
    hidden = screenshot(page)
    set_visible(page, ["Grid"], True)
    lower = slice(height // 2, height)
    count = changed_pixels(shown[lower], hidden[lower])
    assert count > 3000, f"{count} floor pixels in the lower half"
    check_legend(page, view, ["reference", "trials", "latest", "desired", "limit"], shown)


# ---------------------------------------------------------------------------- finding the browser
def test_chromium_is_looked_up_on_path_before_the_debian_fallback(tmp_path, monkeypatch):
    bins = tmp_path / "bin"
    bins.mkdir()
    monkeypatch.setenv("PATH", str(bins))
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM_FALLBACK", tmp_path / "absent")
    assert find_chromium() is None
    fallback = tmp_path / "fallback-chromium"
    fallback.write_text("#!/bin/sh\n")
    fallback.chmod(0o755)
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM_FALLBACK", fallback)
    assert find_chromium() == str(fallback)
    for name in ("chromium-browser", "chromium"):  # each one found wins over the ones before
        exe = bins / name
        exe.write_text("#!/bin/sh\n")
        exe.chmod(0o755)
        assert find_chromium() == str(exe)


def outcome(fn) -> tuple[str, str]:
    """``("fail" | "skip" | "ok", message)`` of calling ``fn`` (a skip must not skip this test)."""
    try:
        fn()
    except pytest.fail.Exception as exc:
        return "fail", str(exc)
    except pytest.skip.Exception as exc:
        return "skip", str(exc)
    return "ok", ""


@pytest.mark.parametrize("missing", ["chromium", "playwright"])
def test_a_missing_browser_fails_under_ci_and_skips_outside_with_the_install_command(
    missing, tmp_path, monkeypatch
):
    if missing == "chromium":
        monkeypatch.setenv("PATH", str(tmp_path))
        monkeypatch.setattr(sys.modules[__name__], "CHROMIUM_FALLBACK", tmp_path / "absent")
        install = INSTALL_CHROMIUM
    else:
        monkeypatch.setitem(sys.modules, "playwright.sync_api", None)  # import raises ImportError
        monkeypatch.setattr(sys.modules[__name__], "find_chromium", lambda: "/bin/true")
        install = INSTALL_PLAYWRIGHT
    monkeypatch.setenv("CI", "true")
    kind, message = outcome(browser_tools)
    assert kind == "fail" and "CI=true" in message and install in message
    monkeypatch.delenv("CI")
    kind, message = outcome(browser_tools)
    assert kind == "skip" and install in message
