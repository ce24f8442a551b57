"""Checks shared by the tests of what a run writes (``ilc-pin demo``, ``ilc-pin run --html
--plots``): the HTML replay's animation and the plots' drawn data, each against the trial
records it was made from. Not a test module; the tests import it."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
from PIL import Image
from test_viz import ROOT, clips, decode_commands, points_of, scene_state

from ilc_pin import viz
from ilc_pin.viz import plots

PLOTS = ("errors.png", "paths.png", "joints.png")
REPLAY_FPS = inspect.signature(viz.write_replay_html).parameters["fps"].default


def capture_plots(monkeypatch) -> dict:
    """Wrap ``ilc_pin.viz.plots.save``: the returned dict fills with PNG name -> the Figure written."""
    drawn = {}
    save = plots.save

    def keep(fig, path):
        drawn[Path(path).name] = fig
        return save(fig, path)

    monkeypatch.setattr(plots, "save", keep)
    return drawn


def _planar(task, samples: np.ndarray) -> np.ndarray:
    """Task samples as (N, 3) positions (z = 0 for the xy task) [m]."""
    arr = np.asarray(samples, float).reshape(len(samples), -1)
    return np.column_stack([arr[:, :2], np.zeros(len(arr))]) if task.name == "xy" else arr[:, :3]


def check_plots(drawn: dict, directory: Path, trials, reference, task, robot) -> None:
    """The three run plots in ``directory`` were drawn from ``trials``: every line's data."""
    assert set(drawn) == set(PLOTS)
    for name, fig in drawn.items():
        image = Image.open(directory / name)  # the file is that figure: its shape, not blank
        width, height = fig.get_size_inches()
        assert image.format == "PNG" and abs(image.size[0] / image.size[1] - width / height) < 0.01, name
        assert len(np.unique(np.asarray(image.convert("L")))) > 20, f"{name} looks blank"
    index = np.array([t.index for t in trials])
    # errors.png: per trial, the largest and the rms distance of the measured tool position from
    # the reference [mm] (and Table 1's norm [mm]); for poses, the orientation error [mrad] apart
    panels = drawn["errors.png"].axes
    ref = np.asarray(reference, float)
    width = 2 if task.name == "xy" else 3
    dist = np.array([np.linalg.norm(t.y[:, :width] - ref[:, :width], axis=1) for t in trials])
    position = {"max position error [mm]": 1e3 * dist.max(axis=1)}
    position["RMS position error [mm]"] = 1e3 * np.sqrt((dist**2).mean(axis=1))
    expected = [position]
    if task.name == "pose":
        angles = np.array(
            [[_angle(a, b) for a, b in zip(t.y[:, 3:], ref[:, 3:], strict=True)] for t in trials]
        )
        expected.append(
            {
                "max orientation error [mrad]": 1e3 * angles.max(axis=1),
                "RMS orientation error [mrad]": 1e3 * np.sqrt((angles**2).mean(axis=1)),
            }
        )
    else:
        position["Table 1: mean of |e|₁ [mm]"] = 1e3 * np.array(
            [np.abs(t.e).sum(axis=1).mean() for t in trials]
        )
    assert len(panels) == len(expected)
    for ax, series in zip(panels, expected, strict=True):
        lines = ax.get_lines()
        assert [ln.get_label() for ln in lines] == list(series)
        for line, values in zip(lines, series.values(), strict=True):
            np.testing.assert_array_equal(line.get_xdata(), index[values > 0])
            np.testing.assert_allclose(line.get_ydata(), values[values > 0], rtol=1e-9, atol=1e-12)
    # paths.png: each trial's measured path, then the reference
    planes = [(0, 1)] if task.name == "xy" else [(0, 1), (0, 2)]
    axes = drawn["paths.png"].axes
    assert len(axes) == len(planes)
    ref = _planar(task, reference)
    for ax, (a, b) in zip(axes, planes, strict=True):
        lines = ax.get_lines()
        assert len(lines) == len(trials) + 1
        for line, trial in zip(lines, trials, strict=False):
            y = _planar(task, trial.y)
            assert line.get_label() == f"trial {trial.index}"
            np.testing.assert_array_equal(np.column_stack([line.get_xdata(), line.get_ydata()]), y[:, [a, b]])
        np.testing.assert_array_equal(
            np.column_stack([lines[-1].get_xdata(), lines[-1].get_ydata()]), ref[:, [a, b]]
        )
    # joints.png: one panel per joint, each trial's joint values per sample, the panel scaled to
    # the joint's motion (no flat traces: they span a fifth of it or more), a limit in view a line
    axes = drawn["joints.png"].axes
    assert len(axes) == robot.nq
    for j, ax in enumerate(axes):
        assert ax.get_ylabel() == robot.joint_names[j]
        lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == len(trials[0].theta)]
        assert len(lines) == len(trials)
        for line, trial in zip(lines, trials, strict=True):
            np.testing.assert_array_equal(line.get_xdata(), np.arange(len(trial.theta)))
            np.testing.assert_array_equal(line.get_ydata(), trial.theta[:, j])
        values = np.concatenate([t.theta[:, j] for t in trials])
        bottom, top = ax.get_ylim()
        assert bottom <= values.min() and values.max() <= top
        assert np.ptp(values) >= 0.2 * (top - bottom) or top - bottom <= 0.06, (
            robot.joint_names[j],
            bottom,
            top,
        )
        limit_lines = {float(ln.get_ydata()[0]) for ln in ax.get_lines() if ln not in lines}
        for limit in (robot.lower[j], robot.upper[j]):
            assert (limit in limit_lines) == bool(np.isfinite(limit) and bottom <= limit <= top)


def _angle(q_a, q_b) -> float:
    """The angle [rad] of the rotation between two unit quaternions (x, y, z, w)."""
    cos = abs(float(np.dot(q_a, q_b))) / float(np.linalg.norm(q_a) * np.linalg.norm(q_b))
    return 2.0 * float(np.arccos(min(1.0, cos)))


def _rotation(quaternion_xyzw) -> np.ndarray:
    x, y, z, w = quaternion_xyzw
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def _pose_keys(tracks: dict) -> list[tuple[int, np.ndarray]]:
    """(frame, 4x4 pose) of each key of a node's position and quaternion tracks."""
    pos = sorted(tracks[".position"], key=lambda k: k["time"])
    quat = sorted(tracks[".quaternion"], key=lambda k: k["time"])
    assert [k["time"] for k in pos] == [k["time"] for k in quat]
    out = []
    for p, q in zip(pos, quat, strict=True):
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = _rotation(q["value"]), p["value"]
        out.append((p["time"], pose))
    return out


def _animated(anim: dict, group: str) -> dict[str, dict]:
    """link -> tracks of the animated link nodes ``ROOT/<group>/<link>``."""
    depth = ROOT.count("/") + 2
    return {
        p.rsplit("/", 1)[1]: t
        for p, t in anim.items()
        if p.startswith(f"{ROOT}/{group}/") and p.count("/") == depth
    }


def _check_motion(nodes: dict, model, trials, n: int) -> list[int]:
    """Every link's keys: each sample of each trial at ``model``'s pose, then a rest on the last
    sample; the first frame of each trial (the same for every link)."""
    assert nodes
    all_starts = set()
    for link, tracks in nodes.items():
        keys = _pose_keys(tracks)
        assert len(keys) == len(trials) * (n + 1), link  # every sample, and a rest at the end
        starts, start = [], 0
        for k, trial in enumerate(trials):
            starts.append(start)
            for j, q in enumerate(trial.theta):
                frame, pose = keys[k * (n + 1) + j]
                assert frame == start + j, (link, trial.index, j)
                np.testing.assert_allclose(pose, model.link_placements(q)[link].homogeneous, atol=1e-9)
            rest_frame, rest = keys[k * (n + 1) + n]
            assert rest_frame > start + n - 1, link
            np.testing.assert_allclose(
                rest, model.link_placements(trial.theta[-1])[link].homogeneous, atol=1e-9
            )
            start = rest_frame + 1
        all_starts.add(tuple(starts))
    assert len(all_starts) == 1
    return list(all_starts.pop())


def check_replay(path: Path, robot, task, reference, trials, nominal=None) -> None:
    """The HTML replay at ``path`` animates exactly ``trials``: every link (and ghost link) of every
    sample of every trial at the pose Pinocchio gives for the trial's joints, the limit markers on
    the trial's active bounds, one measured path per trial through the trial's samples, shown from
    the trial's first frame on."""
    html = path.read_text()
    assert re.search(r"<script[^>]+src=|<link[^>]+href=", html) is None, "no external resources"
    state = scene_state(decode_commands(html))
    command = state["__animation__"]
    anim = clips(command)
    assert {entry["clip"]["fps"] for entry in command["animations"]} == {REPLAY_FPS}
    n = len(reference)
    starts = _check_motion(_animated(anim, "robot"), robot, trials, n)
    if nominal is None:
        assert _animated(anim, "ghost") == {}
    else:
        assert _check_motion(_animated(anim, "ghost"), nominal, trials, n) == starts
    # the limit markers are on exactly where the trial's joints sit at a bound
    markers = [p for p in anim if re.fullmatch(rf"{re.escape(ROOT)}/robot/[^/]+/limit_[^/]+", p)]
    assert sorted(p.rsplit("/limit_", 1)[1] for p in markers) == sorted(robot.joint_names)
    for p in markers:
        joint = robot.joint_names.index(p.rsplit("/limit_", 1)[1])
        visible = {key["time"]: key["value"] for key in anim[p][".visible"]}
        for start, trial in zip(starts, trials, strict=True):
            assert [visible[start + j] for j in range(n)] == list(trial.active_mask[:, joint]), p
    # one measured path per trial, through the trial's samples, shown from the trial's start on
    drawn = sorted(
        p.rsplit("/", 1)[1] for p in state if re.fullmatch(rf"{re.escape(ROOT)}/paths/trial_\d+", p)
    )
    assert drawn == [f"trial_{t.index:03d}" for t in trials]
    for k, (start, trial) in enumerate(zip(starts, trials, strict=True)):
        name = f"{ROOT}/paths/trial_{trial.index:03d}"
        np.testing.assert_allclose(
            points_of(state[name])[:: viz.POINTS_PER_SEGMENT], _planar(task, trial.y), atol=1e-6
        )
        visible = {key["time"]: key["value"] for key in anim[name][".visible"]}
        assert visible[start] is True and (k == 0 or visible[0] is False)
    # and the page rests on the last sample of the last trial
    last = robot.link_placements(trials[-1].theta[-1])
    for link in _animated(anim, "robot"):
        np.testing.assert_allclose(
            state[f"{ROOT}/robot/{link}"]["transform"], last[link].homogeneous, atol=1e-9
        )
