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
TIMED_PLOTS = ("errors_t.png", "rates.png")  # added for a timed run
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


def _check_motion(nodes: dict, model, trials, n: int, times=None) -> list:
    """Every link's keys: each sample of each trial at ``model``'s pose, then a rest on the last
    sample; the first frame of each trial (the same for every link). Untimed: sample ``j`` at
    frame ``start + j``, the next trial one frame after the rest; timed (``times`` (N,) [s], a
    clip of 1 frame per second): sample ``j`` at ``start + t_j``, the next trial one replay frame
    (1 / :data:`REPLAY_FPS` s) after the rest."""
    assert nodes
    offsets = np.arange(n) if times is None else np.asarray(times, float)
    step = 1 if times is None else 1.0 / REPLAY_FPS
    all_starts = set()
    for link, tracks in nodes.items():
        keys = _pose_keys(tracks)
        assert len(keys) == len(trials) * (n + 1), link  # every sample, and a rest at the end
        starts, start = [], 0
        for k, trial in enumerate(trials):
            starts.append(start)
            for j, q in enumerate(trial.theta):
                frame, pose = keys[k * (n + 1) + j]
                if times is None:
                    assert frame == start + j, (link, trial.index, j)
                else:
                    assert abs(frame - (start + offsets[j])) <= 1e-9, (link, trial.index, j)
                np.testing.assert_allclose(pose, model.link_placements(q)[link].homogeneous, atol=1e-9)
            rest_frame, rest = keys[k * (n + 1) + n]
            assert rest_frame > start + offsets[-1], link
            np.testing.assert_allclose(
                rest, model.link_placements(trial.theta[-1])[link].homogeneous, atol=1e-9
            )
            if k + 1 < len(trials):
                following = keys[(k + 1) * (n + 1)][0]
                assert abs(following - (rest_frame + step)) <= 1e-9, link
                start = following
        all_starts.add(tuple(starts))
    assert len(all_starts) == 1
    return list(all_starts.pop())


def check_replay(path: Path, robot, task, reference, trials, nominal=None, times=None) -> None:
    """The HTML replay at ``path`` animates exactly ``trials``: every link (and ghost link) of every
    sample of every trial at the pose Pinocchio gives for the trial's joints, the limit markers on
    the trial's active bounds, one measured path per trial through the trial's samples, shown from
    the trial's first frame on; a timed run's (``times``) on its sample times, with the tool
    markers (:func:`check_timed_replay`), an untimed one a frame per sample without them."""
    html = path.read_text()
    assert re.search(r"<script[^>]+src=|<link[^>]+href=", html) is None, "no external resources"
    state = scene_state(decode_commands(html))
    command = state["__animation__"]
    anim = clips(command)
    assert {entry["clip"]["fps"] for entry in command["animations"]} == {REPLAY_FPS if times is None else 1}
    n = len(reference)
    starts = _check_motion(_animated(anim, "robot"), robot, trials, n, times)
    if nominal is None:
        assert _animated(anim, "ghost") == {}
    else:
        assert _check_motion(_animated(anim, "ghost"), nominal, trials, n, times) == starts
    tools = {p.rsplit("/", 1)[1]: t for p, t in anim.items() if p.startswith(f"{ROOT}/tool/")}
    if times is None:
        assert tools == {} and not any(p.startswith(f"{ROOT}/tool") for p in state)
    else:
        _check_tools(tools, task, trials, starts, times)
    # the limit markers are on exactly where the trial's joints sit at a bound
    markers = [p for p in anim if re.fullmatch(rf"{re.escape(ROOT)}/robot/[^/]+/limit_[^/]+", p)]
    assert sorted(p.rsplit("/limit_", 1)[1] for p in markers) == sorted(robot.joint_names)
    for p in markers:
        joint = robot.joint_names.index(p.rsplit("/limit_", 1)[1])
        visible = {key["time"]: key["value"] for key in anim[p][".visible"]}
        for start, trial in zip(starts, trials, strict=True):
            at = [start + j for j in range(n)] if times is None else [start + t for t in times]
            shown = [visible[min(visible, key=lambda f, a=a: abs(f - a))] for a in at]
            assert shown == list(trial.active_mask[:, joint]), p
    # one measured path per trial, through the trial's samples, shown from the trial's start on
    drawn = sorted(
        p.rsplit("/", 1)[1] for p in state if re.fullmatch(rf"{re.escape(ROOT)}/paths/trial_\d+", p)
    )
    assert drawn == [f"trial_{t.index:03d}" for t in trials]
    for k, (start, trial) in enumerate(zip(starts, trials, strict=True)):
        name = f"{ROOT}/paths/trial_{trial.index:03d}"
        y, points = _planar(task, trial.y), points_of(state[name])
        if np.isfinite(y).all():
            np.testing.assert_allclose(points[:: viz.POINTS_PER_SEGMENT], y, atol=1e-6)
        else:  # an occluded sample: left out, with its segments; every measured one drawn
            assert np.isfinite(points).all()
            seen = y[np.isfinite(y).all(axis=1)]
            assert np.linalg.norm(seen[:, None] - points[None], axis=2).min(axis=1).max() < 1e-6
        visible = {key["time"]: key["value"] for key in anim[name][".visible"]}
        assert visible[start] is True and (k == 0 or visible[0] is False)
    # and the page rests on the last sample of the last trial
    last = robot.link_placements(trials[-1].theta[-1])
    for link in _animated(anim, "robot"):
        np.testing.assert_allclose(
            state[f"{ROOT}/robot/{link}"]["transform"], last[link].homogeneous, atol=1e-9
        )


def check_timed_replay(path: Path, robot, task, reference, trials, times, nominal=None) -> None:
    """:func:`check_replay` of a timed run: its sample times ``times`` (N,) [s]."""
    check_replay(path, robot, task, reference, trials, nominal=nominal, times=times)


def _check_tools(tools: dict, task, trials, starts, times) -> None:
    """A timed replay's tool markers: at each sample of each trial (``start + t_j``), the measured
    one at the trial's measured tool position (no key, and hidden, where it was not measured),
    the desired one at ``y_des``; both also at the rest after the trial."""
    assert set(tools) == {"measured", "desired"}
    n = len(times)
    for name, tracks in tools.items():
        keys = sorted(tracks[".position"], key=lambda k: k["time"])
        frames = np.array([k["time"] for k in keys])
        values = np.array([k["value"] for k in keys])
        at = 0
        for start, trial in zip(starts, trials, strict=True):
            points = _planar(task, trial.y if name == "measured" else trial.y_des)
            for j in range(n):
                if np.isnan(points[j]).any():
                    assert np.abs(frames - (start + times[j])).min() > 1e-9, (name, trial.index, j)
                    continue
                assert abs(frames[at] - (start + times[j])) <= 1e-9, (name, trial.index, j)
                np.testing.assert_allclose(values[at], points[j], atol=1e-9)
                at += 1
            if not np.isnan(points[-1]).any():  # the rest on the last sample
                np.testing.assert_allclose(values[at], points[-1], atol=1e-9)
                at += 1
        assert at == len(keys), name


def check_timed_plots(drawn: dict, trials, reference, task, robot, times, velocity, acceleration) -> None:
    """The timed run's two plots were drawn from ``trials`` at ``times`` (N,) [s]: errors_t.png
    each trial's distance to the reference at each sample [mm] (NaN where not measured; for
    poses, the angle [mrad] apart), rates.png the last trial's velocities (the difference
    quotients) and, when any joint has one, accelerations against the limits ``velocity``,
    ``acceleration`` (nq,) (inf: none; red lines at +-limit)."""
    assert set(TIMED_PLOTS) <= set(drawn)
    ref = np.asarray(reference, float)
    width = 2 if task.name == "xy" else 3
    panels = drawn["errors_t.png"].axes
    assert len(panels) == (2 if task.name == "pose" else 1)
    for p, ax in enumerate(panels):
        lines = ax.get_lines()
        assert ax.get_xlabel() == "t [s]" and ax.get_yscale() == "log"
        assert [ln.get_label() for ln in lines] == [f"trial {t.index}" for t in trials]
        for line, trial in zip(lines, trials, strict=True):
            if p == 0:
                expected = 1e3 * np.linalg.norm(trial.y[:, :width] - ref[:, :width], axis=1)
            else:
                expected = 1e3 * np.array(
                    [_angle(a, b) for a, b in zip(trial.y[:, 3:], ref[:, 3:], strict=True)]
                )
            np.testing.assert_array_equal(line.get_xdata(), times)
            np.testing.assert_allclose(
                line.get_ydata(), np.where(expected > 0, expected, np.nan), rtol=1e-7, atol=1e-9
            )
    last = trials[-1].theta
    v = np.diff(last, axis=0) / np.diff(times)[:, None]
    columns = 2 if np.isfinite(acceleration).any() else 1
    axes = drawn["rates.png"].axes
    assert len(axes) == columns * robot.nq
    for j in range(robot.nq):
        ax = axes[j * columns]
        trace = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == len(times) - 1]
        assert len(trace) == 1 and ax.get_ylabel().startswith(robot.joint_names[j])
        np.testing.assert_allclose(trace[0].get_xdata(), times[1:])
        np.testing.assert_allclose(trace[0].get_ydata(), v[:, j], rtol=1e-9, atol=1e-12)
        edges = sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines() if ln not in trace)
        assert edges == ([-velocity[j], velocity[j]] if np.isfinite(velocity[j]) else [])


def arm6_pose_trials(folder: Path) -> tuple[list, np.ndarray]:
    """Two trials of Eq. 14 (gamma 1) of the bundled 6-joint arm, worn by 2 mm and a 3 mrad encoder
    offset (written into ``folder``), on a pose reference of 8 samples of the nominal arm:
    ``(trials, reference)`` for the tests of the pose task's plots."""
    from conftest import URDF

    from ilc_pin.ik import IKSolver
    from ilc_pin.ilc import run_ilc
    from ilc_pin.plant import KinematicPlant
    from ilc_pin.robot import load_robot
    from ilc_pin.task import PoseTask
    from ilc_pin.wear import make_wear_spec, write_worn_urdf

    spec = make_wear_spec([], ["joint3=0,0,0.002"], 0.0, 0, ["joint2=0.003"])
    write_worn_urdf(URDF / "arm6_nominal.urdf", folder / "worn.urdf", spec)
    nominal, worn = load_robot(URDF / "arm6_nominal.urdf", "tool"), load_robot(folder / "worn.urdf", "tool")
    task = PoseTask()
    q = np.linspace(0.2, 0.5, 6) + 0.05 * np.sin(np.linspace(0, 6, 8))[:, None]  # (8, 6)
    ref = np.array([task.measure(nominal, qj) for qj in q])
    plant = KinematicPlant(worn, task)
    trials = run_ilc(IKSolver(nominal, task), plant, ref, 1.0, tol=0.0, max_trials=2, theta0=q[0]).trials
    return trials, ref


def log3_angle(a, b) -> float:
    """The angle [rad] of ``R_a^T R_b`` for two poses (x, y, z, qx, qy, qz, qw), by ``pin.log3``."""
    return float(np.linalg.norm(pin.log3(pin.XYZQUATToSE3(a).rotation.T @ pin.XYZQUATToSE3(b).rotation)))
