"""PNG figures of a run: the files, and what each figure plots (read back from matplotlib).

``ilc-pin run --plots`` and ``ilc-pin demo`` are checked the same way in test_cli_outputs.py and
test_demo.py (``run_outputs.check_plots``)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF
from PIL import Image
from run_outputs import PLOTS, arm6_pose_trials, capture_plots, check_plots, log3_angle

from ilc_pin.errors import ConfigurationError, InvalidReference, OutputError
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import evaluate_trial, run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask, PoseTask, PositionTask
from ilc_pin.trajectory import figure_eight
from ilc_pin.viz.plots import error_figure, joints_figure, paths_figure, write_run_plots

TASK = PlanarTask()
NOM4 = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
WORN4 = load_robot(URDF / "planar_4link_worn.urdf", "tool")
REF = figure_eight()


@pytest.fixture(scope="module")
def trials():
    result = run_ilc(IKSolver(NOM4, TASK), KinematicPlant(WORN4, TASK), REF, 0.9, tol=0.0, max_trials=3)
    return result.trials


def test_write_run_plots_writes_the_three_figures_of_the_trials(trials, tmp_path, monkeypatch):
    drawn = capture_plots(monkeypatch)
    paths = write_run_plots(tmp_path / "plots", trials, REF, TASK, WORN4)
    assert paths == [tmp_path / "plots" / name for name in PLOTS]
    check_plots(drawn, tmp_path / "plots", trials, REF, TASK, WORN4)  # each file's drawn data
    for path in paths:
        pixels = np.asarray(Image.open(path).convert("L"))
        assert pixels.shape[0] > 300 and pixels.shape[1] > 400


def test_error_figure_is_log_scale_in_mm_with_the_distances_to_the_reference(trials):
    ax = error_figure(trials).axes[0]
    assert ax.get_yscale() == "log" and ax.get_ylabel() == "position error [mm]"
    distance = np.array([np.linalg.norm(t.y - REF, axis=1) for t in trials])  # [m]
    expected = {
        "max position error [mm]": 1e3 * distance.max(axis=1),
        "RMS position error [mm]": 1e3 * np.sqrt(np.mean(distance**2, axis=1)),
        "Table 1: mean of |e|₁ [mm]": 1e3 * np.array([np.abs(t.y - REF).sum(axis=1).mean() for t in trials]),
    }
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == list(expected)
    for line, values in zip(lines, expected.values(), strict=True):
        np.testing.assert_array_equal(line.get_xdata(), [t.index for t in trials])
        np.testing.assert_allclose(line.get_ydata(), values, rtol=1e-9)


def test_the_pose_task_plots_position_in_mm_and_orientation_in_mrad_apart(tmp_path):
    """A 6-joint arm with a 3 mrad encoder offset on a pose reference: two panels, the distance of
    the tool positions [mm] and the rotation angle between the orientations [mrad], from the
    samples themselves."""
    trials, ref = arm6_pose_trials(tmp_path)
    task = PoseTask()
    position, orientation = error_figure(trials, task).axes
    assert position.get_ylabel() == "position error [mm]"
    assert orientation.get_ylabel() == "orientation error [mrad]"
    dist = np.array([np.linalg.norm(t.y[:, :3] - ref[:, :3], axis=1) for t in trials])
    angles = np.array([[log3_angle(a, b) for a, b in zip(t.y, ref, strict=True)] for t in trials])
    for ax, values, unit in ((position, dist, "mm"), (orientation, angles, "mrad")):
        largest, rms = ax.get_lines()
        np.testing.assert_allclose(largest.get_ydata(), 1e3 * values.max(axis=1), rtol=1e-9, atol=1e-7)
        np.testing.assert_allclose(
            rms.get_ydata(), 1e3 * np.sqrt(np.mean(values**2, axis=1)), rtol=1e-9, atol=1e-7
        )
        assert unit in largest.get_label() and unit in rms.get_label()
    assert 1e3 * angles[0].max() > 1.0  # the offset shows: more than 1 mrad in trial 1


def test_paths_figure_draws_the_reference_and_each_trial(trials):
    ax = paths_figure(trials, REF, TASK).axes[0]
    lines = ax.get_lines()
    assert len(lines) == len(trials) + 1
    for line, trial in zip(lines, trials, strict=False):
        np.testing.assert_allclose(np.column_stack([line.get_xdata(), line.get_ydata()]), trial.y)
    np.testing.assert_allclose(np.column_stack([lines[-1].get_xdata(), lines[-1].get_ydata()]), REF)
    assert lines[len(trials) - 1].get_linewidth() > lines[0].get_linewidth()  # the last trial stands out


def test_paths_figure_adds_an_x_z_view_for_3d_tasks(trials):
    task = PositionTask()
    y3 = np.column_stack([REF, np.linspace(0, 0.2, len(REF))])
    theta = trials[0].theta
    plant = KinematicPlant(WORN4, task)  # z of the planar arm is 0; the reference has a slope
    trial = evaluate_trial(
        1, np.full(3, np.nan), y3, y3, theta, plant, task, WORN4.lower, WORN4.upper, "eq15"
    )
    fig = paths_figure([trial], y3, task)
    assert len(fig.axes) == 2
    np.testing.assert_allclose(fig.axes[1].get_lines()[-1].get_ydata(), y3[:, 2])


def test_joints_figure_draws_the_limits_in_view_and_shades_beyond_them(trials):
    fig = joints_figure(trials, WORN4)
    assert len(fig.axes) == WORN4.nq
    # the limits are active in this run: some trajectories run along a limit
    touching = [
        j
        for j in range(WORN4.nq)
        if any(np.isclose(t.theta[:, j], [[WORN4.lower[j]], [WORN4.upper[j]]]).any() for t in trials)
    ]
    assert touching
    for j, ax in enumerate(fig.axes):
        bottom, top = ax.get_ylim()
        traces = ax.get_lines()[-len(trials) :]
        for line, trial in zip(traces, trials, strict=True):
            np.testing.assert_allclose(line.get_ydata(), trial.theta[:, j])
        drawn = sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines()[: -len(trials)])
        shown = [v for v in (WORN4.lower[j], WORN4.upper[j]) if bottom <= v <= top]
        assert drawn == pytest.approx(sorted(shown))  # a red line at each limit in view ...
        assert len(ax.patches) == len(shown)  # ... and the region beyond it grey
        assert all(p.get_facecolor()[:3] == pytest.approx((0.82, 0.82, 0.82)) for p in ax.patches)
        if j in touching:
            assert shown, j


def test_each_joint_panel_is_scaled_to_its_motion_not_to_its_limits():
    """The UR5's joints turn by a few tenths of a radian within limits of +-2 pi: each panel spans
    its joint's motion (padded), the far limits are written, not drawn."""
    from ilc_pin.robots import load_example_robot

    ur5, task = load_example_robot("ur5"), PositionTask()
    home = np.array([0.0, -1.571, 1.571, -1.571, -1.571, 0.0])
    s = np.linspace(0, 2 * np.pi, 12)
    ref = ur5.placement(home).translation + 0.05 * np.column_stack([np.cos(s), np.sin(s), np.zeros(12)])
    solver = IKSolver(ur5, task, theta_rest=home)
    trials = run_ilc(solver, KinematicPlant(ur5, task), ref, 1.0, tol=0.0, max_trials=1, theta0=home).trials
    fig = joints_figure(trials, ur5)
    for j, ax in enumerate(fig.axes):
        values = trials[0].theta[:, j]
        bottom, top = ax.get_ylim()
        assert bottom <= values.min() and values.max() <= top
        assert top - bottom <= 1.3 * np.ptp(values) + 0.02 + 1e-12, (ur5.joint_names[j], bottom, top)
        assert len(ax.get_lines()) == 1 and not ax.patches  # no limit in view
        assert "out of view" in ax.texts[0].get_text()


def test_unbounded_joints_get_no_band(trials):
    fig = joints_figure(trials, WORN4.without_limits())
    assert all(len(ax.patches) == 0 for ax in fig.axes)


def test_bad_plot_inputs_raise_named_errors(trials, tmp_path):
    with pytest.raises(ConfigurationError, match="no trials"):
        write_run_plots(tmp_path, [], REF, TASK, WORN4)
    with pytest.raises(InvalidReference, match="samples"):
        write_run_plots(tmp_path, trials, REF[:10], TASK, WORN4)
    with pytest.raises(ConfigurationError, match="joints"):
        write_run_plots(tmp_path, trials, REF, TASK, load_robot(URDF / "planar_2link_worn.urdf", "tool"))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError):
        write_run_plots(blocker, trials, REF, TASK, WORN4)
