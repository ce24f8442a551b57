"""The MeshCat viewer in a real browser: headless Chromium (Debian's /usr/bin/chromium) driven by
Playwright's Python package. Checks what a person would see: the live scene while trials come in,
link poses against Pinocchio, pixels that change when the robot is hidden, the offline replay."""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.ik import IKSolver
from ilc_pin.ilc import run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight
from ilc_pin.viz import LiveViewer, write_replay_html

CHROMIUM = Path("/usr/bin/chromium")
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


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        message = f"{CHROMIUM} not found: the browser tests need Debian's chromium (apt-get install chromium)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message + " -- .ci/run installs it; refusing to skip in CI")
        print(f"\n*** SKIPPING BROWSER TESTS: {message} ***", file=sys.stderr)
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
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


def set_robot_visible(page, visible: bool) -> None:
    page.evaluate(
        """async ([path, visible]) => {
            ilcNode(path).object.visible = visible;
            viewer.set_dirty();
            await ilcFrames(3);
        }""",
        [[*ROOT, "robot"], visible],
    )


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
    assert page.errors == []
