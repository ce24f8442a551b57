"""PNG figures of a run: the files, and what each figure plots (read back from matplotlib).

``ilc-pin run --plots`` and ``ilc-pin demo`` are checked the same way in test_cli_outputs.py and
test_demo.py (``run_outputs.check_plots``)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF
from PIL import Image
from run_outputs import PLOTS, capture_plots, check_plots

from ilc_pin.errors import ConfigurationError, InvalidReference, OutputError
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import evaluate_trial, run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask, PositionTask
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


def test_error_figure_is_log_scale_with_every_norm_per_trial(trials):
    ax = error_figure(trials).axes[0]
    assert ax.get_yscale() == "log"
    lines = ax.get_lines()
    norms = [n for n in trials[0].norms if n != "metric"]
    assert len(lines) == len(norms)
    for line, name in zip(lines, norms, strict=True):
        np.testing.assert_array_equal(line.get_xdata(), [t.index for t in trials])
        np.testing.assert_allclose(line.get_ydata(), [t.norms[name] for t in trials])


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


def test_joints_figure_shades_the_regions_beyond_each_limit(trials):
    fig = joints_figure(trials, WORN4)
    assert len(fig.axes) == WORN4.nq
    for j, ax in enumerate(fig.axes):
        spans = sorted((p.get_y(), p.get_y() + p.get_height()) for p in ax.patches)  # data units in y
        assert len(spans) == 2  # below the lower and above the upper limit
        assert spans[0][1] == pytest.approx(WORN4.lower[j]) and spans[1][0] == pytest.approx(WORN4.upper[j])
        assert all(p.get_facecolor()[:3] == pytest.approx((0.82, 0.82, 0.82)) for p in ax.patches)
        for line, trial in zip(ax.get_lines(), trials, strict=True):
            np.testing.assert_allclose(line.get_ydata(), trial.theta[:, j])
    # the limits are active in this run: some trajectory touches a band
    touching = [
        j
        for j in range(WORN4.nq)
        if any(np.isclose(t.theta[:, j], WORN4.upper[j]).any() for t in trials)
        or any(np.isclose(t.theta[:, j], WORN4.lower[j]).any() for t in trials)
    ]
    assert touching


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
