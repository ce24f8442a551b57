"""Timed runs from the shell: command files with ``t``, the limits kept through ``--plant-cmd`` on a
robot that lags, the manual loop, resume, ``--duration auto``, a reference too fast, and every bad
input refused with one line and nothing written."""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import solve_samples
from ilc_pin.robots import example_robot_dir, load_example_robot
from ilc_pin.task import PositionTask

PANDA_URDF = example_robot_dir() / "panda_description/urdf/panda.urdf"
PANDA_LOCK = ["--lock", "panda_finger_joint1=0", "panda_finger_joint2=0"]
# panda.urdf (example-robot-data 6.0), as written in the file
PANDA_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
PANDA_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
PANDA_VMAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
PANDA_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
PLANAR_VMAX = 2.0  # planar_4link_nominal.urdf: velocity="2" on every joint


def _snapshot(root: Path) -> dict[str, str] | None:
    if not root.exists():
        return None
    return {
        str(p.relative_to(root)): "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
    }


def _refused(argv: list[str], capsys, watch: Path, *needles: str) -> None:
    """Exit 2, one ``ilc-pin: error:`` line with every needle, ``watch`` byte for byte as before."""
    before = _snapshot(watch)
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("ilc-pin: error: ") and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    assert _snapshot(watch) == before


def _csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in line.split(",")] for line in lines[1:]])


def _last_joints(run: Path) -> np.ndarray:
    """The last trial's joints: theta_learnt.csv of a converged run, theta_not_converged.csv else."""
    name = "theta_learnt.csv" if json.loads((run / "run.json").read_text())["status"] == "converged" else None
    return np.loadtxt(run / (name or "theta_not_converged.csv"), delimiter=",", skiprows=1)


def _worn_dynamic_panda(tmp_path: Path) -> Path:
    worn = tmp_path / "panda_worn.urdf"
    links = [f"panda_link{k}=1.1" for k in range(1, 8)] + ["panda_hand=1.1"]
    argv = ["wear", str(PANDA_URDF), "-o", str(worn), "--scale", "panda_joint3=1.02"]
    argv += ["--offset", "panda_joint5=0,0.003,0", *sum((["--mass-scale", m] for m in links), [])]
    assert main(argv) == 0
    return worn


@pytest.mark.slow
def test_a_fast_panda_circle_through_plant_cmd_keeps_every_limit(tmp_path, capsys):
    """The issue's case: a 10 cm circle in 0.5 s, a stand-in robot with 10 % heavier links under a
    5 Hz servo with a 10 ms delay, through --plant-cmd. The IK's path without the rate limits drives
    panda_joint2 past its 2.175 rad/s; every command file carries the reference's t and keeps the
    position and velocity limits of the URDF's text; the lagging robot's measurements are accepted."""
    worn = _worn_dynamic_panda(tmp_path)
    out = tmp_path / "run"
    stand_in = [sys.executable, "-m", "ilc_pin.cli", "sim-robot", "{command}", "{measured}"]
    stand_in += ["--urdf", str(worn), "--ee", "panda_hand_tcp", "--task", "position", *PANDA_LOCK]
    stand_in += ["--servo", "5,0.7,0.01", "--servo-model", str(PANDA_URDF)]
    argv = ["run", "--robot", "panda", "--task", "position", "--duration", "0.5", "--max-trials", "3"]
    argv += ["--out", str(out), "--plant-cmd", " ".join(stand_in)]
    assert main(argv) in (0, 1)
    capsys.readouterr()
    header, reference = _csv(out / "reference.csv")
    assert header == ["t", "x", "y", "z"] and len(reference) == 51
    np.testing.assert_allclose(reference[:, 0], np.linspace(0, 0.5, 51), rtol=0, atol=1e-15)
    commands = sorted((out / "commands").glob("trial_*.csv"))
    assert len(commands) == 3
    for path in commands:
        header, rows = _csv(path)
        assert header == ["t", *[f"panda_joint{k}" for k in range(1, 8)]]
        np.testing.assert_array_equal(rows[:, 0], reference[:, 0])
        theta = rows[:, 1:]
        assert np.all(theta >= PANDA_LOWER) and np.all(theta <= PANDA_UPPER)
        assert np.all(np.abs(np.diff(theta, axis=0)) <= PANDA_VMAX * np.diff(rows[:, 0])[:, None])
    measured = [_csv(p) for p in sorted((out / "measured").glob("trial_*.csv"))]
    first = measured[0][1]
    lag = np.linalg.norm(first[:, 1:] - reference[:, 1:], axis=1).max()
    assert lag > 0.03  # the robot lags its commands by centimetres, and the measurement was accepted
    panda = load_example_robot("panda")
    free = solve_samples(
        IKSolver(panda, PositionTask(), theta_rest=PANDA_HOME), reference[:, 1:], None, PANDA_HOME
    )[0]
    assert np.abs(np.diff(free, axis=0) / 0.01).max(axis=0)[1] > 2.175  # without the rate limits: too fast
    manifest = json.loads((out / "run.json").read_text())
    assert all(t["violations"] == 0 for t in manifest["trials"])


@pytest.fixture
def manual(tmp_path):
    """A timed manual run of the planar arm (2.5 s, 10 Hz), its first command waiting."""
    out = tmp_path / "run"
    argv = ["run", "--duration", "2.5", "--rate", "10", "--plant", "manual", "--out", str(out)]
    argv += ["--plausible", "0.5"]  # the paper's worn arm misses by 0.21 m, more than 5 % of its 4 m
    assert main(argv) == 0
    return out


def _measure(run: Path, tmp_path: Path, name: str = "m.csv") -> Path:
    measured = tmp_path / name
    argv = ["sim-robot", str(run / "commands/trial_0001.csv"), str(measured)]
    argv += ["--urdf", str(URDF / "planar_4link_worn.urdf"), "--ee", "tool", "--task", "xy"]
    assert main(argv) == 0
    return measured


def test_the_manual_loop_of_a_timed_run_needs_and_checks_t(manual, tmp_path, capsys):
    header, rows = _csv(manual / "commands/trial_0001.csv")
    assert header == ["t", "joint1", "joint2", "joint3", "joint4"] and len(rows) == 26
    np.testing.assert_allclose(rows[:, 0], np.arange(26) / 10, atol=1e-15)
    measured = _measure(manual, tmp_path)
    text = measured.read_text().splitlines()
    assert text[0] == "t,x,y"
    (tmp_path / "no_t.csv").write_text("\n".join(",".join(r.split(",")[1:]) for r in text) + "\n")
    _refused(["record", str(manual), str(tmp_path / "no_t.csv")], capsys, manual, "needs a t column")
    late = [text[0]] + [f"{float(r.split(',')[0]) + 0.02!r},{r.split(',', 1)[1]}" for r in text[1:]]
    (tmp_path / "late.csv").write_text("\n".join(late) + "\n")
    _refused(["record", str(manual), str(tmp_path / "late.csv")], capsys, manual, "column t", "t = 0.02 s")
    mm = [text[0]] + [
        ",".join([r.split(",")[0], *(repr(1e3 * float(v)) for v in r.split(",")[1:])]) for r in text[1:]
    ]
    (tmp_path / "mm.csv").write_text("\n".join(mm) + "\n")
    _refused(
        ["record", str(manual), str(tmp_path / "mm.csv")], capsys, manual, "from the path the nominal model"
    )
    swapped = ["t,y,x"] + text[1:]
    (tmp_path / "swapped.csv").write_text("\n".join(swapped) + "\n")
    _refused(["record", str(manual), str(tmp_path / "swapped.csv")], capsys, manual, "from the path")
    assert main(["record", str(manual), str(measured)]) in (0, 1)
    capsys.readouterr()
    assert main(["status", str(manual)]) == 0
    shown = capsys.readouterr().out
    assert "timed: 2.5 s, 26 samples; velocity limits [rad/s or m/s]: joint1 2, joint2 2" in shown


@pytest.mark.slow
def test_a_timed_run_resumed_equals_one_run_at_once(tmp_path, capsys):
    base = ["run", "--duration", "3", "--rate", "10", "--servo", "8,0.7,0.02"]
    assert main([*base, "--max-trials", "4", "--out", str(tmp_path / "once")]) == 1
    assert main([*base, "--max-trials", "1", "--out", str(tmp_path / "twice")]) == 1
    assert main(["run", "--resume", str(tmp_path / "twice"), "--max-trials", "4"]) == 1
    capsys.readouterr()
    done = len(list((tmp_path / "once" / "trials").glob("trial_*.json")))  # Eq. 14 loses this one
    assert done >= 2 and len(list((tmp_path / "twice" / "trials").glob("trial_*.json"))) == done
    for k in range(1, done + 1):
        a = (tmp_path / "once" / "trials" / f"trial_{k:04d}.json").read_text()
        b = (tmp_path / "twice" / "trials" / f"trial_{k:04d}.json").read_text()
        assert json.loads(a)["norms"] == pytest.approx(json.loads(b)["norms"], rel=1e-12)
    _refused(
        ["run", "--resume", str(tmp_path / "twice"), "--servo", "9,0.7,0.02"],
        capsys,
        tmp_path / "twice",
        "servo",
    )


def test_duration_auto_picks_the_shortest_duration_with_room_for_the_corrections(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--robot", "panda", "--task", "position", "--duration", "auto", "--max-trials", "1"]
    assert main([*argv, "--out", str(out)]) in (0, 1)
    capsys.readouterr()
    resolved = json.loads((out / "run.json").read_text())["resolved"]
    duration = resolved["duration"]
    assert resolved["duration_from"] == "auto" and math.isclose(duration * 100, round(duration * 100))
    theta = _last_joints(out)  # trial 1's commands
    speed = np.abs(np.diff(theta, axis=0)) / 0.01
    assert np.all(speed <= 0.9 * PANDA_VMAX + 1e-9)  # 10 % of each limit left to the learning
    shorter = ["run", "--robot", "panda", "--task", "position", "--duration", f"{duration - 0.01:.2f}"]
    assert main([*shorter, "--max-trials", "1", "--out", str(tmp_path / "s")]) in (0, 1)  # fits, less room
    capsys.readouterr()
    free = _last_joints(tmp_path / "s")
    assert (np.abs(np.diff(free, axis=0)) / 0.01 > 0.9 * PANDA_VMAX).any()


@pytest.mark.slow
def test_a_reference_too_fast_is_refused_with_the_shortest_duration_that_fits(tmp_path, capsys):
    out = tmp_path / "fast"
    argv = ["run", "--robot", "panda", "--task", "position", "--duration", "0.35", "--out", str(out)]
    _refused(
        argv, capsys, out, "too fast for the joint limits at the nominal model", "panda_joint2 needs",
        "its velocity limit is 2.175 rad/s", "the shortest duration that fits is 0.39 s (--duration 0.39",
    )  # fmt: skip
    argv = ["run", "--robot", "panda", "--task", "position", "--duration", "0.39", "--max-trials", "1"]
    assert main([*argv, "--out", str(out)]) in (0, 1)
    capsys.readouterr()
    theta = _last_joints(out)
    assert np.all(np.abs(np.diff(theta, axis=0)) <= PANDA_VMAX * 0.01)


def _reference(tmp_path: Path, times) -> str:
    path = tmp_path / "ref.csv"
    rows = [f"{t},{1.25 + 0.3 * math.cos(k / 3)},{3.0 + 0.3 * math.sin(k / 3)}" for k, t in enumerate(times)]
    path.write_text("t,x,y\n" + "\n".join(rows) + "\n")
    return str(path)


@pytest.mark.parametrize(
    ("times", "needle"),
    [
        ([0.0, 0.1, 0.05, 0.3], "t decreases at sample 3"),
        ([0.0, 0.1, 0.1, 0.3], "t repeats at sample 3"),
        ([0.2, 0.3, 0.4, 0.5], "t must start at 0 s"),
        ([0.0, "nan", 0.2, 0.3], "NaN or infinite value"),
        ([0.0, "soon", 0.2, 0.3], "non-numeric value"),
    ],
)
def test_bad_times_in_a_reference_are_refused(tmp_path, capsys, times, needle):
    out = tmp_path / "out"
    _refused(["run", "--reference", _reference(tmp_path, times), "--out", str(out)], capsys, tmp_path, needle)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--duration", "0"], "expected a duration > 0 [s] or 'auto'"),
        (["--duration", "soon"], "expected a duration > 0 [s] or 'auto'"),
        (["--duration", "1", "--rate", "0"], "--rate must be a finite number > 0 [Hz]"),
        (["--rate", "50"], "--rate needs --duration"),
        (["--duration", "1", "--samples", "30"], "either --samples or --duration"),
        (["--duration", "1", "--reference", "pointing"], "the pointing reference is one sample"),
        (["--velocity-limits", "joint1=1"], "are for a timed reference"),
        (
            ["--duration", "1", "--velocity-limits", "joint1=0"],
            "--velocity-limits joint1=0: expected JOINT=VALUE",
        ),
        (["--duration", "1", "--velocity-limits", "joint1=-2"], "with a number > 0 [rad/s or m/s]"),
        (["--duration", "1", "--velocity-limits", "nojoint=1"], "unknown joint 'nojoint'"),
        (["--duration", "1", "--acceleration-limits", "joint2=fast"], "--acceleration-limits joint2=fast"),
        (["--duration", "1", "--velocity-scale", "0"], "--velocity-scale must be a number in (0, 1]"),
        (["--duration", "1", "--velocity-scale", "1.5"], "--velocity-scale must be a number in (0, 1]"),
        (["--duration", "1", "--servo", "0"], "the bandwidth HZ must be a finite number > 0"),
        (["--duration", "1", "--servo", "5,-0.1"], "the damping ratio ZETA must be a finite number >= 0"),
        (["--duration", "1", "--servo", "5,0.7,-0.01"], "the delay DELAY must be a finite number >= 0"),
        (["--servo", "5"], "--servo needs a timed reference"),
    ],
)
def test_bad_timed_settings_are_refused_and_nothing_is_written(tmp_path, capsys, extra, needle):
    _refused(["run", *extra, "--out", str(tmp_path / "out")], capsys, tmp_path, needle)


def test_a_csv_reference_with_t_takes_no_duration(tmp_path, capsys):
    ref = _reference(tmp_path, [0.1 * k for k in range(10)])
    _refused(
        ["run", "--reference", ref, "--duration", "2", "--out", str(tmp_path / "o")],
        capsys,
        tmp_path,
        "sets its times",
    )


def test_a_toml_config_holds_the_timed_settings(tmp_path, capsys):
    config = tmp_path / "timed.toml"
    config.write_text('duration = 3\nrate = 10\nservo = "8,0.7,0.02"\nvelocity_scale = 0.8\nmax_trials = 2\n')
    out = tmp_path / "run"
    assert main(["run", "--config", str(config), "--out", str(out)]) == 1
    printed = capsys.readouterr().out
    assert "servo:   the actual robot's dynamics (Pinocchio ABA) under a joint servo of 8 Hz" in printed
    resolved = json.loads((out / "run.json").read_text())["resolved"]
    assert resolved["duration"] == 3 and resolved["velocity_limits"] == [1.6, 1.6, 1.6, 1.6]
    theta = _last_joints(out)
    assert len(theta) == 31  # 3 s at 10 Hz
    assert np.all(np.abs(np.diff(theta, axis=0)) <= 0.8 * PLANAR_VMAX * 0.1)
