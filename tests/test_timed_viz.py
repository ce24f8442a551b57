"""What a timed run's views show: the replay and the live viewer play each trial on its sample
times ``t`` (real time) with markers at the measured and the desired tool, and ``--plots`` adds the
error against time and the commanded joint rates against their limits. Untimed views have none of
it.

The trials come from a plant with a known lag: the worn 4-link arm measured ``DELAY`` samples late
(``y_j = FK_worn(theta_{j - DELAY})``), one sample occluded, on uneven sample times. Every value
drawn is compared with Pinocchio's forward kinematics of the commands, the trial records, and
rates computed here another way (quadratic fits through three samples)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import URDF
from run_outputs import (
    TIMED_PLOTS,
    arm6_pose_trials,
    capture_plots,
    check_timed_plots,
    check_timed_replay,
    log3_angle,
)
from test_viz import LEGEND, ROOT, clips, decode_commands, legend_parts, scene_state, server_commands

from ilc_pin.ik import IKSolver
from ilc_pin.ilc import Timing, run_ilc
from ilc_pin.limits import RateLimits
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight
from ilc_pin.viz import LiveViewer, write_replay_html
from ilc_pin.viz.geometry import rgb_int
from ilc_pin.viz.plots import error_time_figure, rates_figure, write_run_plots

TASK = PlanarTask()
NOM4 = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
WORN4 = load_robot(URDF / "planar_4link_worn.urdf", "tool")
REF = figure_eight()  # 61 samples
N = len(REF)
DELAY, OCCLUDED = 3, 20
STEPS = 0.02 * (1.0 + 0.5 * np.sin(np.arange(N - 1)))  # uneven: 10 to 30 ms
TIMES = np.concatenate([[0.0], np.cumsum(STEPS)])  # (N,) [s]


class LateArm:
    """The worn arm measured ``DELAY`` samples late (at rest on ``theta_0`` before), sample
    ``OCCLUDED`` not measured."""

    def execute(self, theta: np.ndarray) -> np.ndarray:
        late = np.maximum(np.arange(len(theta)) - DELAY, 0)
        y = np.array([TASK.measure(WORN4, theta[j]) for j in late])
        y[OCCLUDED] = np.nan
        return y


def lagged_tool(theta: np.ndarray) -> np.ndarray:
    """The oracle of the measured tool (N, 3): Pinocchio's FK of the worn arm ``DELAY`` samples back."""
    late = np.maximum(np.arange(len(theta)) - DELAY, 0)
    tool = np.array([WORN4.placement(theta[j]).translation for j in late])
    tool[OCCLUDED] = np.nan
    return tool


@pytest.fixture(scope="module")
def trials():
    result = run_ilc(IKSolver(NOM4, TASK), LateArm(), REF, 0.5, tol=0.0, max_trials=3)
    assert all(t.unmeasured == 1 for t in result.trials)
    return result.trials


def _positions(samples: np.ndarray) -> np.ndarray:
    return np.column_stack([samples[:, :2], np.zeros(len(samples))])


# ---------------------------------------------------------------------------- replay
def test_a_timed_replay_plays_each_trial_at_its_sample_times_with_the_lag_shown(trials, tmp_path):
    fps, hold = 30.0, 0.4
    path = write_replay_html(
        tmp_path / "r.html", WORN4, TASK, REF, trials, nominal=NOM4, fps=fps, hold=hold, times=TIMES
    )
    state = scene_state(decode_commands(path.read_text()))
    command = state["__animation__"]
    anim = clips(command)
    # a clip's key at frame f plays at f / fps s: fps 1, the keys are times in seconds
    assert {entry["clip"]["fps"] for entry in command["animations"]} == {1}
    keys = [k["time"] for k in anim[ROOT + "/robot/link2"][".position"]]
    assert keys[:N] == TIMES.tolist(), "trial 1: sample j at t_j exactly"
    starts = [0.0]
    for k in range(1, len(trials)):  # each later trial: its t from its start, after a hold
        start = keys[k * (N + 1)]
        np.testing.assert_allclose(np.array(keys[k * (N + 1) : k * (N + 1) + N]) - start, TIMES, atol=1e-12)
        rest = keys[k * (N + 1) - 1]
        assert rest - keys[k * (N + 1) - 2] == pytest.approx(hold)
        assert start - rest == pytest.approx(1 / fps)
        starts.append(start)
    check_timed_replay(path, WORN4, TASK, REF, trials, TIMES, nominal=NOM4)

    # the lag: the measured marker on the worn arm's tool DELAY samples back, the desired one on y_des
    for k, trial in enumerate(trials):
        measured = {key["time"]: key["value"] for key in anim[ROOT + "/tool/measured"][".position"]}
        desired = {key["time"]: key["value"] for key in anim[ROOT + "/tool/desired"][".position"]}
        visible = {key["time"]: key["value"] for key in anim[ROOT + "/tool/measured"][".visible"]}
        lagged = lagged_tool(trial.theta)
        for j in range(N):
            key = starts[k] + TIMES[j]
            time = min(measured, key=lambda f: abs(f - key)) if j != OCCLUDED else None
            if j == OCCLUDED:
                assert not any(abs(f - key) < 1e-9 for f in measured), "no position for an unmeasured sample"
                assert visible[min(visible, key=lambda f: abs(f - key))] is False
                continue
            assert time == pytest.approx(key, abs=1e-12)
            np.testing.assert_allclose(measured[time], lagged[j], atol=1e-9)
            assert visible[time] is True
            np.testing.assert_allclose(desired[time], _positions(trial.y_des)[j], atol=1e-12)
        gap = np.linalg.norm(lagged - _positions(trial.y_des), axis=1)
        assert np.nanmax(gap) > 0.05, "the markers are apart where the arm moves: the lag shows"
    # the page rests on the last sample, both markers shown
    last = trials[-1]
    np.testing.assert_allclose(
        state[ROOT + "/tool/measured"]["transform"][:3, 3], lagged_tool(last.theta)[-1]
    )
    np.testing.assert_allclose(state[ROOT + "/tool/desired"]["transform"][:3, 3], _positions(last.y_des)[-1])
    assert state[ROOT + "/tool/measured"]["props"]["visible"] is True
    parts = legend_parts(state)
    labels = {k: v["textures"][0]["text"].strip() for k, v in parts.items() if k.endswith("/label")}
    assert labels["tool_measured/label"] == "measured tool at t"
    assert labels["tool_desired/label"] == "desired tool at t"
    for name in ("measured", "desired"):  # the marker in its legend colour, drawn over everything
        material = state[f"{ROOT}/tool/{name}"]["object"]["materials"][0]
        assert material["color"] == parts[f"tool_{name}/swatch_0"]["materials"][0]["color"]
        assert material["depthTest"] is False and material["transparent"] is True  # after the ghost
    desired_path = state[f"{ROOT}/paths/desired_trial_{trials[0].index:03d}"]["object"]["geometries"][0]
    colour = np.frombuffer(desired_path["data"]["attributes"]["color"]["array"].data, np.float32)[:3]
    assert state[ROOT + "/tool/desired"]["object"]["materials"][0]["color"] == rgb_int(colour)


def test_an_untimed_replay_has_no_clock_and_no_tool_markers(trials, tmp_path):
    path = write_replay_html(tmp_path / "r.html", WORN4, TASK, REF, trials, fps=30.0, hold=0.5)
    state = scene_state(decode_commands(path.read_text()))
    assert not any(p.startswith(ROOT + "/tool") for p in state)
    assert not any("tool_" in p for p in state if p.startswith(LEGEND))
    command = state["__animation__"]
    assert {entry["clip"]["fps"] for entry in command["animations"]} == {30.0}
    keys = [k["time"] for k in clips(command)[ROOT + "/robot/link2"][".position"]]
    assert keys[: N + 2] == [*range(N), N - 1 + 15, N + 15]  # a frame per sample, a hold of 15
    assert all(isinstance(k, int) for k in keys)


def test_timed_replay_refuses_times_that_do_not_fit(trials, tmp_path):
    from ilc_pin.errors import InvalidReference

    with pytest.raises(InvalidReference, match="times"):
        write_replay_html(tmp_path / "r.html", WORN4, TASK, REF, trials, times=TIMES[:-1])
    with pytest.raises(InvalidReference, match="increasing"):
        write_replay_html(tmp_path / "r.html", WORN4, TASK, REF, trials, times=TIMES[::-1] - TIMES[-1])
    assert not (tmp_path / "r.html").exists()


# ---------------------------------------------------------------------------- live viewer
def test_the_live_viewer_shows_the_measured_tool_behind_the_desired_one_in_real_time(trials):
    with LiveViewer(WORN4, TASK, REF, nominal=NOM4, times=TIMES) as viewer:
        before = scene_state(server_commands(viewer.zmq_url))
        for trial in trials:
            viewer(trial)
        state = scene_state(server_commands(viewer.zmq_url))
    # before any trial the markers are there, hidden
    assert before[ROOT + "/tool/measured"]["props"]["visible"] is False
    assert before[ROOT + "/tool/desired"]["props"]["visible"] is False
    last = trials[-1]
    lagged = lagged_tool(last.theta)
    command = state["__animation__"]
    assert {entry["clip"]["fps"] for entry in command["animations"]} == {1}
    anim = clips(command)
    measured = anim[ROOT + "/tool/measured"][".position"]
    desired = anim[ROOT + "/tool/desired"][".position"]
    assert [k["time"] for k in desired] == TIMES.tolist()
    assert [k["time"] for k in measured] == [t for j, t in enumerate(TIMES) if j != OCCLUDED]
    np.testing.assert_allclose([k["value"] for k in measured], np.delete(lagged, OCCLUDED, axis=0), atol=1e-9)
    np.testing.assert_allclose([k["value"] for k in desired], _positions(last.y_des), atol=1e-12)
    shown = [k["value"] for k in anim[ROOT + "/tool/measured"][".visible"]]
    assert shown == [j != OCCLUDED for j in range(N)]
    # the robot moves on the same clock, at the commands
    link = anim[ROOT + "/robot/link4"][".position"]
    assert [k["time"] for k in link] == TIMES.tolist()
    np.testing.assert_allclose(
        link[OCCLUDED]["value"], WORN4.link_placements(last.theta[OCCLUDED])["link4"].translation
    )
    # and it rests with both markers on the last sample
    np.testing.assert_allclose(state[ROOT + "/tool/measured"]["transform"][:3, 3], lagged[-1], atol=1e-9)
    np.testing.assert_allclose(state[ROOT + "/tool/desired"]["transform"][:3, 3], _positions(last.y_des)[-1])
    assert state[ROOT + "/tool/measured"]["props"]["visible"] is True
    assert state[ROOT + "/tool/desired"]["props"]["visible"] is True


def test_the_untimed_live_viewer_has_no_tool_markers(trials):
    with LiveViewer(WORN4, TASK, REF) as viewer:
        viewer(trials[0])
        state = scene_state(server_commands(viewer.zmq_url))
    assert not any(p.startswith(ROOT + "/tool") for p in state)
    anim = state["__animation__"]
    assert {entry["clip"]["fps"] for entry in anim["animations"]} == {30.0}
    assert [k["time"] for k in clips(anim)[ROOT + "/robot/link4"][".position"]] == list(range(N))


# ---------------------------------------------------------------------------- plots
LIMITS = RateLimits(
    tuple(WORN4.joint_names), np.array([2.0, np.inf, 1.5, 3.0]), np.array([np.inf, 40.0, np.inf, 60.0])
)


def quadratic_rates(theta: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The oracle of the commanded rates, not by the limits' formulas: the slope and twice the
    curvature of the parabola through three samples (numpy's polyfit), the robot at rest before
    the first sample and after the last (``theta_0`` one step before ``t_0``, ``theta_{N-1}``
    one step after ``t_{N-1}``). Velocities: the chord slope of samples j-1, j (j >= 1)."""
    velocity = np.diff(theta, axis=0) / np.diff(t)[:, None]
    ts = np.concatenate([[t[0] - (t[1] - t[0])], t, [t[-1] + (t[-1] - t[-2])]])
    th = np.vstack([theta[:1], theta, theta[-1:]])
    acceleration = np.array(
        [[2.0 * np.polyfit(ts[j : j + 3] - ts[j + 1], th[j : j + 3, k], 2)[0] for k in range(theta.shape[1])]
         for j in range(len(t))]
    )  # fmt: skip
    return velocity, acceleration


def test_the_oracle_of_the_rates_is_exact_on_a_parabola():
    t = TIMES
    theta = np.column_stack([3.0 * t**2 - t, -0.5 * t**2])  # constant accelerations 6 and -1
    v, a = quadratic_rates(theta, t)
    np.testing.assert_allclose(a[1:-1], [[6.0, -1.0]] * (N - 2), rtol=1e-6)
    np.testing.assert_allclose(v[:, 0], 3.0 * (t[1:] + t[:-1]) - 1.0, rtol=1e-9)


def test_error_against_time_draws_each_trials_distance_at_each_sample(trials):
    ax = error_time_figure(trials, TIMES).axes[0]
    assert (
        ax.get_yscale() == "log" and ax.get_xlabel() == "t [s]" and ax.get_ylabel() == "position error [mm]"
    )
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == [f"trial {t.index}" for t in trials]
    for line, trial in zip(lines, trials, strict=True):
        np.testing.assert_array_equal(line.get_xdata(), TIMES)
        expected = 1e3 * np.linalg.norm(lagged_tool(trial.theta)[:, :2] - REF, axis=1)
        np.testing.assert_allclose(line.get_ydata(), expected, rtol=1e-9)  # NaN at the occluded one
        assert math.isnan(line.get_ydata()[OCCLUDED])


def test_rates_figure_draws_the_last_trials_velocities_and_accelerations_against_their_limits(trials):
    last = trials[-1]
    fig = rates_figure(last, Timing(TIMES, LIMITS), WORN4)
    velocity, acceleration = quadratic_rates(last.theta, TIMES)
    axes = np.array(fig.axes).reshape(WORN4.nq, 2)
    for j in range(WORN4.nq):
        for c, (values, x, limit) in enumerate(
            ((velocity, TIMES[1:], LIMITS.velocity[j]), (acceleration, TIMES, LIMITS.acceleration[j]))
        ):
            ax = axes[j, c]
            if c == 1 and not np.isfinite(limit):
                assert not ax.axison and not ax.get_lines(), "no acceleration limit: a blank panel"
                continue
            trace = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == len(x)]
            assert len(trace) == 1
            np.testing.assert_allclose(trace[0].get_xdata(), x)
            np.testing.assert_allclose(trace[0].get_ydata(), values[:, j], rtol=1e-6, atol=1e-9)
            edges = sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines() if ln not in trace)
            if np.isfinite(limit):
                assert edges == [-limit, limit] and len(ax.patches) == 2
                bottom, top = ax.get_ylim()
                assert bottom < -limit and limit < top
            else:
                assert edges == [] and "no velocity limit" in ax.texts[0].get_text()
    assert np.abs(velocity).max() > 0.1, "the arm moves"


def test_write_run_plots_adds_the_timed_figures_only_for_a_timed_run(trials, tmp_path, monkeypatch):
    drawn = capture_plots(monkeypatch)
    paths = write_run_plots(tmp_path / "p", trials, REF, TASK, WORN4, Timing(TIMES, LIMITS))
    assert [p.name for p in paths] == ["errors.png", "paths.png", "joints.png", *TIMED_PLOTS]
    check_timed_plots(drawn, trials, REF, TASK, WORN4, TIMES, LIMITS.velocity, LIMITS.acceleration)
    drawn.clear()
    paths = write_run_plots(tmp_path / "q", trials, REF, TASK, WORN4)
    assert [p.name for p in paths] == ["errors.png", "paths.png", "joints.png"]
    assert sorted(p.name for p in (tmp_path / "q").iterdir()) == ["errors.png", "joints.png", "paths.png"]


# ---------------------------------------------------------------------------- the commands
@pytest.mark.slow
def test_run_and_replay_of_a_timed_run_play_on_the_t_of_reference_csv(tmp_path, capsys, monkeypatch):
    """``ilc-pin run --duration ... --servo ... --html --plots`` and ``ilc-pin replay``: the page
    plays on the ``t`` column of the run's reference.csv, the plots add the error against time and
    the rates against run.json's limits, all from the trials stored in the run directory."""
    import json

    from ilc_pin.bundled import bundled_urdf
    from ilc_pin.cli import main
    from ilc_pin.runs.directory import RunDirectory

    nominal = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    worn = load_robot(bundled_urdf("planar_4link_worn"), "tool")
    drawn = capture_plots(monkeypatch)
    run, html, plots = tmp_path / "run", tmp_path / "r.html", tmp_path / "p"
    argv = ["run", "--duration", "3", "--rate", "10", "--servo", "8,0.7,0.02", "--max-trials", "2"]
    assert main([*argv, "--out", str(run), "--html", str(html), "--plots", str(plots)]) == 1
    out = capsys.readouterr().out
    assert "errors_t.png" in out and "rates.png" in out
    table = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    times, reference = table[:, 0], table[:, 1:]
    assert len(times) == 31 and times[-1] == 3.0
    trials = RunDirectory.open(run).trials()
    check_timed_replay(html, worn, TASK, reference, trials, times, nominal=nominal)
    resolved = json.loads((run / "run.json").read_text())["resolved"]
    velocity = np.array([np.inf if v is None else v for v in resolved["velocity_limits"]])
    acceleration = np.array([np.inf if v is None else v for v in resolved["acceleration_limits"]])
    assert np.isfinite(velocity).all()
    check_timed_plots(drawn, trials, reference, TASK, worn, times, velocity, acceleration)

    again = tmp_path / "again.html"
    assert main(["replay", str(run), "--html", str(again)]) == 0
    assert "in real time (3 s a trial), the measured tool behind the desired one" in capsys.readouterr().out
    check_timed_replay(again, worn, TASK, reference, trials, times, nominal=nominal)


def test_the_live_viewer_of_a_timed_run_gets_its_sample_times(tmp_path, capsys, monkeypatch):
    """``ilc-pin run --viz`` on a timed run hands the viewer the t column of reference.csv."""
    import ilc_pin.viz
    from ilc_pin.cli import main

    seen = {}

    class FakeViewer:
        url = "http://127.0.0.1:7999/static/"

        def __init__(self, *args, times=None, **kwargs):
            seen["times"] = times

        def __call__(self, trial):
            seen.setdefault("trials", []).append(trial.index)

        def close(self):
            pass

    monkeypatch.setattr(ilc_pin.viz, "LiveViewer", FakeViewer)
    run = tmp_path / "run"
    argv = ["run", "--viz", "--duration", "3", "--rate", "10", "--max-trials", "1", "--out", str(run)]
    assert main(argv) in (0, 1)
    capsys.readouterr()
    table = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(seen["times"], table[:, 0])
    assert seen["trials"] == [1]


def test_the_pose_tasks_error_against_time_has_an_orientation_panel_in_mrad(tmp_path):
    """A 6-joint arm with a 3 mrad encoder offset on a pose reference of 8 samples at uneven times:
    a position panel [mm] and an orientation panel [mrad], each trial's values at each sample
    from the samples themselves (the distance, and the angle of ``R_y^T R_ref`` by ``pin.log3``)."""
    trials, ref = arm6_pose_trials(tmp_path)
    times = np.array([0.0, 0.1, 0.15, 0.3, 0.32, 0.5, 0.6, 0.9])
    position, orientation = error_time_figure(trials, times).axes
    assert position.get_ylabel() == "position error [mm]"
    assert orientation.get_ylabel() == "orientation error [mrad]"
    for k, trial in enumerate(trials):
        dist = 1e3 * np.linalg.norm(trial.y[:, :3] - ref[:, :3], axis=1)
        angles = 1e3 * np.array([log3_angle(a, b) for a, b in zip(trial.y, ref, strict=True)])
        for ax, values in ((position, dist), (orientation, angles)):
            line = ax.get_lines()[k]
            np.testing.assert_array_equal(line.get_xdata(), times)
            np.testing.assert_allclose(line.get_ydata(), values, rtol=1e-9, atol=1e-7)
    assert np.nanmax(orientation.get_lines()[0].get_ydata()) > 1.0  # the offset shows in trial 1
