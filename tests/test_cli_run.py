"""``ilc-pin run``: exit codes, the per-trial table, the run directory, settings files, resume."""

from __future__ import annotations

import csv
import json
import math
import shutil

import numpy as np
import pytest
from conftest import URDF
from run_outputs import PLOTS, capture_plots, check_plots, check_replay

from ilc_pin.cli import main
from ilc_pin.robot import load_robot
from ilc_pin.robots import load_example_robot
from ilc_pin.runs.directory import RUN_FILE, THETA_FILE, UNCONVERGED_FILE, RunDirectory, sha256_file
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight

ARM6 = str(URDF / "arm6_nominal.urdf")
ARM6_WORN = str(URDF / "arm6_worn.urdf")
PLANAR = load_robot(URDF / "planar_4link_nominal.urdf", "tool")  # the default run's arm, Eq. 23's limits


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default run directory lands in tmp_path/runs


def _manifest(path) -> dict:
    return json.loads((path / RUN_FILE).read_text())


def _theta_csv(path) -> tuple[list[str], np.ndarray]:
    """The last trial's joints: theta_learnt.csv of a converged run, theta_not_converged.csv of
    any other (never both)."""
    converged = _manifest(path)["status"] == "converged"
    name, other = (THETA_FILE, UNCONVERGED_FILE) if converged else (UNCONVERGED_FILE, THETA_FILE)
    assert not (path / other).exists()
    with (path / name).open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _joints_within_bounds(path, lower, upper) -> tuple[int, int]:
    """Every trial's joints and theta_learnt.csv within ``[lower, upper]`` (both bounds, the
    robot's, given independently of run.json) and run.json's bounds equal to them; returns the
    numbers of (sample, joint) pairs of the learnt trajectory at its lower and at its upper bound
    (within 1e-7)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    robot = _manifest(path)["robots"]["nominal"]
    assert robot["lower"] == lower.tolist() and robot["upper"] == upper.tolist()
    _, learnt = _theta_csv(path)
    for name, theta in [("theta_learnt.csv", learnt)] + [
        (f"trial {t.index}", t.theta) for t in RunDirectory.open(path).trials()
    ]:
        assert theta.shape[1] == len(lower), name
        below, above = theta < lower, theta > upper
        assert not below.any() and not above.any(), (
            f"{name}: joints below their lower bound at {np.argwhere(below)[:3].tolist()}, "
            f"above their upper bound at {np.argwhere(above)[:3].tolist()}"
        )
    return int(np.count_nonzero(learnt - lower <= 1e-7)), int(np.count_nonzero(upper - learnt <= 1e-7))


def test_default_run_is_example_2_and_writes_the_run_directory(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "trial   gamma" in text and "converged:" in text
    m = _manifest(out)
    assert m["status"] == "converged" and m["resolved"]["gamma"] == "0.9" and m["resolved"]["task"] == "xy"
    assert m["robots"]["nominal"]["sha256"] == sha256_file(URDF / "planar_4link_nominal.urdf")
    assert m["robots"]["actual"]["sha256"] == sha256_file(URDF / "planar_4link_worn.urdf")
    assert m["versions"]["pin"] and m["versions"]["proxsuite"]
    n = m["summary"]["trials"]
    assert len(list((out / "trials").glob("trial_*.json"))) == n and m["summary"]["violations"] == 0
    assert (
        m["summary"]["final_error"] < 1e-6 and m["summary"]["errors"] == sorted(m["summary"]["errors"])[::-1]
    )
    # the reference is Eq. 24 at half size around (1.25, 3.0); the learnt CSV is the last trial's theta
    ref = np.loadtxt(out / "reference.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(ref, figure_eight())
    header, theta = _theta_csv(out)
    assert header == ["joint1", "joint2", "joint3", "joint4"] and theta.shape == (61, 4)
    last = RunDirectory.open(out).trials()[-1]
    np.testing.assert_array_equal(theta, last.theta)
    assert (
        _joints_within_bounds(out, PLANAR.lower, PLANAR.upper)[1] > 0
    )  # joints 3 and 4 on their upper bounds


def test_learnt_joints_hold_a_lower_bound_that_binds(tmp_path, capsys):
    """The default run presses joints against upper bounds only; a raised lower bound of joint1
    (-0.1 rad) binds too. The trajectory stays on it (the reference is then out of reach: allowed)."""
    out = tmp_path / "r"
    argv = ["run", "--limits", "joint1=-0.1:1.5707963267948966", "--max-trials", "2", "--allow-unreachable"]
    assert main([*argv, "--out", str(out)]) == 1
    lower = PLANAR.lower.copy()
    lower[0] = -0.1
    at_lower, at_upper = _joints_within_bounds(out, lower, PLANAR.upper)
    assert at_lower > 0 and at_upper > 0


def test_trial_cap_exits_1_and_says_why(tmp_path, capsys):
    assert main(["run", "--out", str(tmp_path / "r"), "--max-trials", "2"]) == 1
    captured = capsys.readouterr()
    assert "not converged (trial_cap)" in captured.err and "Traceback" not in captured.err
    assert _manifest(tmp_path / "r")["status"] == "trial_cap"


def test_divergence_exits_1(tmp_path, capsys):
    assert main(["run", "--out", str(tmp_path / "r"), "--gamma", "2.5", "--max-trials", "12"]) == 1
    assert "not converged (diverged)" in capsys.readouterr().err


def _compare_runs(a, b) -> None:
    """Run ``b`` (resumed) equals ``a`` (uninterrupted); both are the default planar run."""
    for path in (a, b):
        _joints_within_bounds(path, PLANAR.lower, PLANAR.upper)
    ta, tb = RunDirectory.open(a).trials(), RunDirectory.open(b).trials()
    assert len(ta) == len(tb)
    for x, y in zip(ta, tb, strict=True):
        # README: resumed trials match an uninterrupted run to within 1e-12 rad
        np.testing.assert_allclose(y.theta, x.theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(y.y_des, x.y_des, rtol=0, atol=1e-12)
    assert _manifest(a)["status"] == _manifest(b)["status"]


@pytest.mark.slow
def test_resume_continues_to_the_uninterrupted_result(tmp_path, capsys):
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["run", "--out", str(full)]) == 0
    assert main(["run", "--out", str(part), "--max-trials", "3"]) == 1
    assert main(["run", "--resume", str(part)]) == 1  # same cap: stops at once, adds nothing
    assert len(RunDirectory.open(part).trials()) == 3
    assert main(["run", "--resume", str(part), "--max-trials", "20"]) == 0
    _compare_runs(full, part)
    first = [RunDirectory.open(d).trials()[:3] for d in (full, part)]
    for x, y in zip(*first, strict=True):  # trials computed before the stop are identical
        np.testing.assert_array_equal(x.theta, y.theta)
    assert len(_manifest(part)["resumed"]) == 2
    assert main(["run", "--resume", str(part)]) == 0  # converged runs stay converged


@pytest.mark.slow
def test_resume_takes_a_new_max_trials_tol_and_metric(tmp_path, capsys):
    """README: ``--max-trials``, ``--tol`` and ``--metric`` may change on resume; each takes effect."""
    part = tmp_path / "part"
    assert main(["run", "--out", str(part), "--max-trials", "3"]) == 1  # metric max, tol 1e-6
    stored = RunDirectory.open(part).trials()
    last = stored[-1].norms
    trial_bytes = [f.read_bytes() for f in RunDirectory.open(part).trial_files()]

    def resume(name: str, *argv: str) -> tuple[int, dict, list]:
        copy = tmp_path / name
        if not copy.exists():
            shutil.copytree(part, copy)
        code = main(["run", "--resume", str(copy), *argv])
        run = RunDirectory.open(copy)
        assert [f.read_bytes() for f in run.trial_files()[:3]] == trial_bytes  # the stored trials stay
        return code, _manifest(copy), run.trials()

    # a higher cap continues a run stopped at its cap, up to the new cap
    code, m, trials = resume("cap", "--max-trials", "5")
    assert code == 1 and m["status"] == "trial_cap" and len(trials) == 5 and m["resolved"]["max_trials"] == 5
    # a tolerance above trial 3's error: converged at once, nothing added
    code, m, trials = resume("tol", "--tol", repr(1.01 * last["max"]))
    assert code == 0 and m["status"] == "converged" and len(trials) == 3
    assert m["summary"]["tol"] == 1.01 * last["max"]
    # ... and a lower one makes the converged run learn on, until the first trial below it
    code, m, trials = resume("tol", "--tol", "1e-9", "--max-trials", "20")
    errors = [t.norms["max"] for t in trials]
    assert code == 0 and m["status"] == "converged" and len(trials) > 3
    assert errors[-1] < 1e-9 and min(errors[:-1]) >= 1e-9
    # another metric judges every trial, the stored ones too: eq15 of trial 3 is below tol, max is not
    tol = math.sqrt(last["eq15"] * last["max"])
    assert last["eq15"] < tol < last["max"]
    code, m, trials = resume("metric", "--metric", "eq15", "--tol", repr(tol))
    assert code == 0 and m["status"] == "converged" and len(trials) == 3
    assert m["summary"]["metric"] == "eq15" and m["summary"]["errors"] == [t.norms["eq15"] for t in stored]
    assert [t["norms"]["metric"] for t in m["trials"]] == [t.norms["eq15"] for t in stored]
    # with max it would not have stopped
    code, m, trials = resume("metric_max", "--tol", repr(tol), "--max-trials", "4")
    assert code == 1 and m["status"] == "trial_cap" and len(trials) == 4


@pytest.mark.slow
def test_ctrl_c_keeps_finished_trials_and_resume_finishes(tmp_path, capsys, monkeypatch):
    import ilc_pin.cli.run as run_cmd

    class Interrupting(run_cmd.TrialTable):
        def __call__(self, trial):
            super().__call__(trial)
            if trial.index == 2:
                raise KeyboardInterrupt

    out = tmp_path / "r"
    monkeypatch.setattr(run_cmd, "TrialTable", Interrupting)
    assert main(["run", "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert f"--resume {out}" in err and "Traceback" not in err
    assert _manifest(out)["status"] == "interrupted"
    assert [t.index for t in RunDirectory.open(out).trials()] == [1, 2]
    monkeypatch.undo()
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--resume", str(out)]) == 0
    assert main(["run", "--out", str(tmp_path / "full")]) == 0
    _compare_runs(tmp_path / "full", out)


def test_config_file_with_flags_overriding_it(tmp_path, capsys):
    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "exp.toml").write_text(
        f'nominal = "{ARM6}"\nactual = "../arm6_worn_copy.urdf"\n'
        'gamma = 0.8\nmax-trials = 3\ntask = "position"\n'
    )
    (tmp_path / "arm6_worn_copy.urdf").write_bytes((URDF / "arm6_worn.urdf").read_bytes())
    out = tmp_path / "r"
    code = main(
        ["run", "--config", str(tmp_path / "cfg" / "exp.toml"), "--max-trials", "2", "--out", str(out)]
    )
    assert code == 1
    m = _manifest(out)
    assert (
        m["resolved"]["gamma"] == "0.8"
        and m["resolved"]["max_trials"] == 2
        and m["resolved"]["task"] == "position"
    )
    assert m["robots"]["actual"]["urdf"] == str(tmp_path / "arm6_worn_copy.urdf")
    assert len(RunDirectory.open(out).trials()) == 2


def test_csv_reference_with_time_column(tmp_path, capsys):
    samples = figure_eight(scale=0.3, n_intervals=30)
    rows = ["t,y,x"] + [f"{0.1 * k},{float(y)!r},{float(x)!r}" for k, (x, y) in enumerate(samples)]
    (tmp_path / "ref.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "r"
    # the law is not the point here (the file's columns are): Eq. 14 keeps it quick
    assert main(["run", "--reference", str(tmp_path / "ref.csv"), "--law", "paper", "--out", str(out)]) == 0
    # a reference with a t column is timed: reference.csv keeps its times first, in the task's order
    assert (out / "reference.csv").read_text().splitlines()[0] == "t,x,y"
    stored = np.loadtxt(out / "reference.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(stored[:, 0], [0.1 * k for k in range(len(samples))])
    np.testing.assert_array_equal(stored[:, 1:], samples)


def test_position_task_with_a_locked_joint_and_limit_overrides(tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["run", "--nominal", ARM6, "--actual", ARM6_WORN, "--task", "position", "--lock", "joint6=0"]
    argv += ["--limits", "joint1=-1:1", "--reference", "circle", "--radius", "0.03", "--out", str(out)]
    assert main(argv) == 0
    m = _manifest(out)
    assert m["robots"]["nominal"]["joints"] == [f"joint{k}" for k in range(1, 6)]
    arm = load_robot(ARM6, "tool")
    lower, upper = arm.lower[:5].copy(), arm.upper[:5].copy()
    lower[0], upper[0] = -1.0, 1.0  # --limits joint1=-1:1
    _joints_within_bounds(out, lower, upper)
    header, theta = _theta_csv(out)
    assert header == [f"joint{k}" for k in range(1, 6)] and theta.shape == (100, 5)
    ref = np.loadtxt(out / "reference.csv", delimiter=",", skiprows=1)
    assert ref.shape == (100, 3)
    np.testing.assert_allclose(np.linalg.norm(ref - ref.mean(axis=0), axis=1), 0.03)


def test_no_limits_and_pointing(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--no-limits", "--reference", "pointing", "--target", "2,2", "--out", str(out)]) == 0
    m = _manifest(out)
    assert m["robots"]["nominal"]["lower"] == [None] * 4  # -inf: not enforced
    assert m["resolved"]["target"] == [2.0, 2.0] and m["reference"]["samples"] == 1


def test_wear_spec_on_an_example_robot_is_saved_in_the_run(tmp_path, capsys):
    out = tmp_path / "r"
    argv = [
        "run",
        "--robot",
        "ur5",
        "--wear",
        "--scale elbow_joint=1.02",
        "--max-trials",
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 1
    worn = (out / "actual.urdf").read_text()
    assert 'name="ur5_worn"' in worn and "package://example-robot-data/" in worn
    m = _manifest(out)
    assert m["robots"]["actual"]["sha256"] == sha256_file(out / "actual.urdf")
    assert m["robots"]["nominal"]["name"] == "ur5"
    ur5 = load_example_robot("ur5")
    _joints_within_bounds(out, ur5.lower, ur5.upper)


# ---------------------------------------------------------------------------- the viewer flags
def test_viewer_flags_call_the_viewer_api(tmp_path, capsys, monkeypatch):
    import ilc_pin.viz
    import ilc_pin.viz.plots

    calls: dict = {"trials": [], "closed": 0}

    class FakeViewer:
        url = "http://127.0.0.1:7999/static/"

        def __init__(
            self, robot, task, reference, nominal=None, url=None, ghost=True, postures=None, times=None
        ):
            calls["init"] = dict(
                robot=robot,
                task=task,
                reference=reference,
                nominal=nominal,
                url=url,
                ghost=ghost,
                times=times,
            )

        def __call__(self, trial):
            calls["trials"].append(trial.index)

        def close(self):
            calls["closed"] += 1

    def fake_html(path, robot, task, reference, trials, nominal=None, times=None):
        calls["html"] = (path, robot.name, len(trials), nominal, times)
        path.write_text("<html></html>")
        return path

    def fake_plots(directory, trials, reference, task, robot, timing=None):
        calls["plots"] = (directory, len(trials), task.name, robot.name, timing)
        return []

    monkeypatch.setattr(ilc_pin.viz, "LiveViewer", FakeViewer)
    monkeypatch.setattr(ilc_pin.viz, "write_replay_html", fake_html)
    monkeypatch.setattr(ilc_pin.viz.plots, "write_run_plots", fake_plots)
    argv = ["run", "--viz-url", "tcp://127.0.0.1:6123", "--no-ghost", "--html", str(tmp_path / "replay.html")]
    assert main([*argv, "--plots", str(tmp_path / "plots"), "--out", str(tmp_path / "r")]) == 0
    assert FakeViewer.url in capsys.readouterr().out
    init = calls["init"]
    assert init["robot"].name == "planar_4link_worn" and init["nominal"].name == "planar_4link_nominal"
    assert init["url"] == "tcp://127.0.0.1:6123" and init["ghost"] is False and init["task"].name == "xy"
    assert init["times"] is None  # an untimed run: a frame per sample, no tool markers
    n = _manifest(tmp_path / "r")["summary"]["trials"]
    assert calls["trials"] == list(range(1, n + 1)) and calls["closed"] == 1
    assert calls["html"][1:3] == ("planar_4link_worn", n) and calls["html"][3].name == "planar_4link_nominal"
    assert calls["html"][4] is None
    assert calls["plots"][1:] == (n, "xy", "planar_4link_worn", None)


def test_viewer_is_closed_when_the_run_is_interrupted(tmp_path, capsys, monkeypatch):
    import ilc_pin.viz

    closed = []

    class FakeViewer:
        url = "http://x"

        def __init__(self, *args, **kwargs):
            pass

        def __call__(self, trial):
            raise KeyboardInterrupt

        def close(self):
            closed.append(True)

    monkeypatch.setattr(ilc_pin.viz, "LiveViewer", FakeViewer)
    assert main(["run", "--viz", "--out", str(tmp_path / "r")]) == 130
    assert closed == [True] and len(RunDirectory.open(tmp_path / "r").trials()) == 1


@pytest.mark.slow
def test_html_and_plots_of_a_one_sample_run_hold_its_trials(tmp_path, capsys, monkeypatch):
    """The pointing task (one sample): the replay animates each trial's joints at Pinocchio's
    poses and the plots draw each trial's values (``run_outputs``), as stored in the run."""
    drawn = capture_plots(monkeypatch)
    html, plot_dir, run = tmp_path / "replay.html", tmp_path / "p", tmp_path / "r"
    argv = ["run", "--reference", "pointing", "--allow-unreachable"]  # the worn arm reaches it
    argv += ["--html", str(html), "--plots", str(plot_dir)]
    assert main([*argv, "--out", str(run)]) == 0
    trials = RunDirectory.open(run).trials()
    reference = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1, ndmin=2)
    assert reference.shape == (1, 2) and len(trials) > 1
    worn = load_robot(URDF / "planar_4link_worn.urdf", "tool")
    check_replay(html, worn, PlanarTask(), reference, trials, nominal=PLANAR)
    check_plots(drawn, plot_dir, trials, reference, PlanarTask(), worn)
    assert sorted(p.name for p in plot_dir.iterdir()) == sorted(PLOTS)
