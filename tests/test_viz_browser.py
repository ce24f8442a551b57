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


# The pixels each scene node covers, read from WebGL (no screenshot: one takes a second or two
# for an arm's meshes on SwiftShader): the scene rendered, then with each node of ``paths``
# hidden in turn; per node (changed pixels, those in the lower half, left, top, right, bottom).
JS_HIDDEN_DIFF = """(paths) => {
    const renderer = viewer.renderer, gl = renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    viewer.scene.updateMatrixWorld(true);
    const read = () => {
        renderer.render(viewer.scene, viewer.camera);
        const pixels = new Uint8Array(w * h * 4);
        gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
        return pixels;
    };
    const shown = read(), out = [];
    for (const path of paths) {
        const node = ilcNode(path).object;
        node.visible = false;
        const img = read();
        node.visible = true;
        let count = 0, lower = 0, left = w, top = h, right = -1, bottom = -1;
        for (let y = 0; y < h; y++) {
            for (let x = 0; x < w; x++) {
                const i = 4 * (y * w + x);
                const d = Math.max(Math.abs(img[i] - shown[i]), Math.abs(img[i + 1] - shown[i + 1]),
                                   Math.abs(img[i + 2] - shown[i + 2]));
                if (d <= 24) continue;
                const row = h - 1 - y;  // WebGL rows start at the bottom
                count += 1;
                if (row >= h / 2) lower += 1;
                left = Math.min(left, x); right = Math.max(right, x);
                top = Math.min(top, row); bottom = Math.max(bottom, row);
            }
        }
        out.push([count, lower, left, top, right, bottom]);
    }
    viewer.set_dirty();
    return out;
}"""


def hidden_diffs(page, paths: list[list[str]]) -> list[tuple[int, int, int, int, int, int]]:
    """Per scene node of ``paths``: (changed pixels when it is hidden, of them in the lower half,
    left, top, right, bottom) of the picture, rendered in the page (:data:`JS_HIDDEN_DIFF`)."""
    return [tuple(d) for d in page.evaluate(JS_HIDDEN_DIFF, paths)]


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


def check_legend(page, view: dict, rows: list[str], diff: tuple | None = None) -> None:
    """The legend's swatches have the colours of what they name, it sits in the top-left
    quarter of the picture, and it is drawn there (hiding it changes pixels there only; ``diff``:
    :func:`hidden_diffs` of the legend, when already measured)."""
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
    count, _, left, top, right, bottom = diff or hidden_diffs(page, [LEGEND_PATH])[0]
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

    # the planar view: straight down z, orbiting a point in the arm's plane; the figure-eight a
    # fifth of the picture wide; the robot (every vertex, at the sample shown) in the picture
    # and clear of the legend; the floor in the plane z = 0, drawn all over
    view = page.evaluate(JS_VIEW, [ROOT, LEGEND_PATH])
    np.testing.assert_allclose(view["direction"], [0, -1, 0], atol=1e-3)  # three.js: y up
    assert view["target"][2] == pytest.approx(0.0, abs=1e-9)
    lo, hi = visible_paths_box(view)
    assert np.all(lo > -1) and np.all(hi < 1) and (hi[0] - lo[0]) / 2 >= 0.15, (lo, hi)
    drawn = page.evaluate(JS_MESHES, ROOT)
    assert all(min(d["screen_lo"]) > -1 and max(d["screen_hi"]) < 1 for d in drawn.values()), drawn
    panel = view["legend"]["ilc_pin_legend/panel"]
    assert sum(page.evaluate(JS_UNDER, [ROOT, panel["lo"], panel["hi"]]).values()) == 0
    np.testing.assert_allclose(view["grid_z"], [0.0, 0.0], atol=1e-9)
    set_visible(page, ["Grid"], False)
    count, *_ = changed_box(shown, screenshot(page))
    set_visible(page, ["Grid"], True)
    assert count > 3000, count
    check_legend(page, view, ["reference", "trials", "latest", "desired", "limit", "ghost"])
    legend = view["legend"]["ilc_pin_legend/panel"]  # and it does not cover the reference
    ref = view["paths"]["reference"]
    assert legend["hi"][0] < ref["lo"][0] or legend["lo"][1] > ref["hi"][1], (legend, ref)
    assert page.errors == []


# ---------------------------------------------------------------------------- example arms' meshes
def urdf_visuals(robot, q) -> dict[str, tuple[str, int, np.ndarray, np.ndarray]]:
    """Visual name -> (link, triangles, lower and upper corner of its world bounding box [m]) at
    ``q``, from the URDF's meshes as Pinocchio (coal, through assimp) loads them: the oracle of
    what the browser draws. coal's vertices carry the mesh scale."""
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
        vertices = np.asarray(obj.geometry.vertices())  # (V, 3) in the mesh frame
        world = vertices @ gdata.oMg[k].rotation.T + gdata.oMg[k].translation
        link = robot.model.frames[obj.parentFrame].name
        out[obj.name] = (link, int(obj.geometry.num_tris), world.min(axis=0), world.max(axis=0))
    return out


# Per drawn visual under robot/<link>/<name>: triangles of its three.js meshes, their vertices'
# bounding box in the ilc_pin root frame (the robot's world frame) and on screen (NDC), and the
# materials three.js would draw each group with that are not materials (a list nested in the
# list: what meshcat's merge of a multi-material COLLADA file made, whose group three.js skips).
JS_MESHES = """(root) => {
    viewer.scene.updateMatrixWorld(true);
    const cam = viewer.camera;
    cam.updateMatrixWorld(true);
    const toRoot = ilcNode(root).object.matrixWorld.clone().invert();
    const out = {};
    for (const [link, node] of Object.entries(ilcNode([...root, "robot"]).children)) {
        for (const [name, child] of Object.entries(node.children)) {
            const holder = child.children["<object>"];
            if (name.startsWith("limit_") || !holder || !holder.object) continue;
            const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
            const slo = [Infinity, Infinity], shi = [-Infinity, -Infinity];
            const v = holder.object.position.clone();
            let triangles = 0, meshes = 0, broken = 0;
            holder.object.traverse((o) => {
                if (!o.isMesh) return;
                meshes += 1;
                const pos = o.geometry.attributes.position;
                triangles += (o.geometry.index ? o.geometry.index.count : pos.count) / 3;
                const groups = o.geometry.groups.length ? o.geometry.groups : [{materialIndex: 0}];
                for (const g of groups) {
                    const m = Array.isArray(o.material) ? o.material[g.materialIndex] : o.material;
                    if (!(m && m.isMaterial)) broken += 1;
                }
                const e = toRoot.clone().multiply(o.matrixWorld).elements;  // column-major
                for (let i = 0; i < pos.count; i++) {
                    const x = pos.getX(i), y = pos.getY(i), z = pos.getZ(i);
                    for (let r = 0; r < 3; r++) {
                        const val = e[r] * x + e[4 + r] * y + e[8 + r] * z + e[12 + r];
                        lo[r] = Math.min(lo[r], val);
                        hi[r] = Math.max(hi[r], val);
                    }
                    v.set(x, y, z).applyMatrix4(o.matrixWorld).project(cam);
                    slo[0] = Math.min(slo[0], v.x); slo[1] = Math.min(slo[1], v.y);
                    shi[0] = Math.max(shi[0], v.x); shi[1] = Math.max(shi[1], v.y);
                }
            });
            out[name] = {link: link, meshes: meshes, triangles: triangles, broken: broken, lo: lo, hi: hi,
                         screen_lo: slo, screen_hi: shi};
        }
    }
    return out;
}"""

# Per drawn visual: how many of its vertices project inside the box (NDC) given.
JS_UNDER = """([root, lo, hi]) => {
    viewer.scene.updateMatrixWorld(true);
    const cam = viewer.camera;
    const out = {};
    for (const node of Object.values(ilcNode([...root, "robot"]).children)) {
        for (const [name, child] of Object.entries(node.children)) {
            const holder = child.children["<object>"];
            if (name.startsWith("limit_") || !holder || !holder.object) continue;
            let count = 0;
            const v = holder.object.position.clone();
            holder.object.traverse((o) => {
                if (!o.isMesh) return;
                const pos = o.geometry.attributes.position;
                for (let i = 0; i < pos.count; i++) {
                    v.fromBufferAttribute(pos, i).applyMatrix4(o.matrixWorld).project(cam);
                    if (v.x > lo[0] && v.x < hi[0] && v.y > lo[1] && v.y < hi[1]) count += 1;
                }
            });
            out[name] = count;
        }
    }
    return out;
}"""


# Per drawn visual: the triangles three.js's renderer draws (renderer.info) when that visual is
# the only thing shown; a group whose material is not a material is skipped, and so is an object
# outside the camera's view.
JS_RENDERED = """(root) => {
    const renderer = viewer.renderer;
    const visuals = [];
    for (const node of Object.values(ilcNode([...root, "robot"]).children)) {
        for (const [name, child] of Object.entries(node.children)) {
            if (!name.startsWith("limit_") && child.children["<object>"]) visuals.push([name, child.object]);
        }
    }
    const legend = ["Cameras", "default", "rotated", "<object>", "ilc_pin_legend"];
    const hidden = [ilcNode([...root, "ghost"]), ilcNode([...root, "paths"]), ilcNode(["Grid"]),
                    ilcNode(["Axes"]), ilcNode(legend)];
    const saved = hidden.map((n) => n && n.object.visible);
    hidden.forEach((n) => { if (n) n.object.visible = false; });
    const count = (shown) => {
        for (const [name, obj] of visuals) obj.visible = name === shown;
        renderer.render(viewer.scene, viewer.camera);
        return renderer.info.render.triangles;
    };
    const base = count(null), out = {};
    for (const [name] of visuals) out[name] = count(name) - base;
    for (const [, obj] of visuals) obj.visible = true;
    hidden.forEach((n, k) => { if (n) n.object.visible = saved[k]; });
    viewer.set_dirty();
    return out;
}"""


def arm_run(name: str, tmp_path):
    """``(robot drawn, nominal ghost or None, task, reference, trials)``: two short trials of an
    example arm. The Panda runs on itself around a 5 cm circle; the UR5 on a worn twin
    (wrist_1_joint's origin 3 mm longer, wrist_2_joint's zero 2 mrad off) around a 10 cm square,
    the nominal drawn as the ghost."""
    from ilc_pin.robots import EXAMPLE_ROBOTS, load_example_robot
    from ilc_pin.task import PositionTask
    from ilc_pin.trajectory import circle
    from ilc_pin.wear import make_wear_spec, write_worn_urdf

    nominal, task = load_example_robot(name), PositionTask()
    if name == "panda":
        centre = nominal.placement(nominal.clip(0.5 * (nominal.lower + nominal.upper))).translation
        reference, actual, ghost = circle(centre, 0.05, n=8), nominal, None
    else:
        centre = nominal.placement(np.array(EXAMPLE_ROBOTS[name].home)).translation
        corners = np.array([[-1, -1], [0, -1], [1, -1], [1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0]])
        reference = centre + np.column_stack([0.05 * corners, np.zeros(len(corners))])
        spec = make_wear_spec([], ["wrist_1_joint=0,0,0.003"], 0.0, 0, ["wrist_2_joint=0.002"])
        worn = write_worn_urdf(nominal.urdf_path, tmp_path / "worn.urdf", spec)
        actual = load_robot(tmp_path / "worn.urdf", nominal.frame_name, package_dirs=nominal.package_dirs)
        ghost = nominal
        assert len(worn.changes) == 2
    result = run_ilc(
        IKSolver(nominal, task), KinematicPlant(actual, task), reference, 1.0, tol=0.0, max_trials=2
    )
    return actual, ghost, task, reference, result.trials


@pytest.mark.parametrize("arm", ["panda", "ur5"])
def test_replay_of_an_example_arm_draws_every_visual_framed_and_clear_of_the_legend(arm, browser, tmp_path):
    """Each URDF visual of the arm is drawn as its mesh (triangles and world bounding box as
    Pinocchio loads them; every part with a real material; hiding it changes pixels), the camera
    sees every vertex of the robot and the paths, and the legend covers none of them. The UR5's
    shoulder, upper arm and wrists are COLLADA files with several meshes, one of them in two
    materials (meshcat's viewer used to draw nothing of that mesh: the joint rings)."""
    robot, ghost, task, reference, trials = arm_run(arm, tmp_path)
    path = tmp_path / f"{arm}.html"
    write_replay_html(path, robot, task, reference, trials, nominal=ghost, hold=0.1)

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
        expected = urdf_visuals(robot, trials[-1].theta[-1])
        assert len(expected) == {"panda": 11, "ur5": 7}[arm] and set(drawn) == set(expected)
        for name, (link, triangles, lo, hi) in expected.items():
            mesh = drawn[name]  # coal's loader drops a few degenerate triangles: 0.1 %
            assert mesh["link"] == link and mesh["broken"] == 0, (name, mesh["broken"], mesh["meshes"])
            assert mesh["triangles"] == pytest.approx(triangles, rel=1e-3), name
            np.testing.assert_allclose(mesh["lo"], lo, atol=1e-6, err_msg=name)
            np.testing.assert_allclose(mesh["hi"], hi, atol=1e-6, err_msg=name)
            # nothing cut off at the window's edges
            assert min(mesh["screen_lo"]) > -1 and max(mesh["screen_hi"]) < 1, (name, mesh)

        # and each is rendered: three.js draws all its triangles when it is the only one shown
        # (the ghost and the paths hidden, so that they cannot stand in for a missing part), and
        # hiding the robot changes the pixels
        rendered = page.evaluate(JS_RENDERED, ROOT)
        for name, (_, triangles, _, _) in expected.items():
            assert rendered[name] == pytest.approx(triangles, rel=1e-3), (name, rendered[name], triangles)
        check_arm_view(page, reference, ghost is not None)
        assert errors == []
    finally:
        context.close()


def check_arm_view(page, reference: np.ndarray, ghost: bool) -> None:
    """The camera orbits a point at the paths' depth, the robot is drawn, the paths are in view
    and drawn over the hand, no vertex of the robot lies under the legend's panel, the floor is at
    the base, drawn under the robot; the legend."""
    width = VIEWPORT["width"]
    view = page.evaluate(JS_VIEW, [ROOT, LEGEND_PATH])
    centre = 0.5 * (reference.min(axis=0) + reference.max(axis=0))
    direction = np.array(view["direction"])  # three.js (x, y, z) = world (x, z, -y)
    forward = np.array([direction[0], -direction[2], direction[1]])
    assert (centre - np.array(view["target"])) @ forward == pytest.approx(0.0, abs=1e-6)
    lo, hi = visible_paths_box(view)
    share = (hi[0] - lo[0]) / 2  # of the picture's width
    assert np.all(lo > -1) and np.all(hi < 1) and share >= 0.05, (lo, hi, share)
    panel = view["legend"]["ilc_pin_legend/panel"]
    under = page.evaluate(JS_UNDER, [ROOT, panel["lo"], panel["hi"]])
    assert sum(under.values()) == 0, under
    assert all(p["hi"][0] < panel["lo"][0] or p["hi"][1] < panel["lo"][1] or p["lo"][1] > panel["hi"][1]
               or p["lo"][0] > panel["hi"][0] for p in view["paths"].values() if p["visible"])  # fmt: skip

    # the robot is drawn; the paths are seen, not hidden behind the hand; the floor: at the
    # height of the base (the world origin), drawn in the lower half of the picture, under the
    # robot (the pixels of each, hidden in turn, in one pass: each rendering takes a second here)
    nodes = [[*ROOT, "robot"], [*ROOT, "paths"], ["Grid"], LEGEND_PATH]
    robot, paths, grid, legend = hidden_diffs(page, nodes)
    assert robot[0] > 3000, robot
    count, _, left, _, right, _ = paths
    assert count > 100 and right - left >= 0.9 * share * width, (count, left, right, share)
    np.testing.assert_allclose(view["grid_z"], [0.0, 0.0], atol=1e-6)
    assert grid[1] > 3000, f"{grid[1]} floor pixels in the lower half"
    rows = ["reference", "trials", "latest", "desired", "limit"] + (["ghost"] if ghost else [])
    check_legend(page, view, rows, legend)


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
