"""``--start auto`` without a home posture: the middle of each joint range, bent away from a
singularity when the middle is one (the planar arms from their files are straight there), and the
one measure of "near a singularity" (:func:`ilc_pin.task.conditioning`) the CLI's warning uses."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF
from hypothesis import given, settings
from hypothesis import strategies as st

from ilc_pin.cli import main
from ilc_pin.errors import ConfigurationError
from ilc_pin.robot import load_robot
from ilc_pin.runs.experiment import _middle_start, build_experiment
from ilc_pin.runs.settings import merge, normalise
from ilc_pin.task import SINGULAR, WELL_CONDITIONED, conditioning, make_task

PLANAR = URDF / "planar_4link_nominal.urdf"
PLANAR_WORN = URDF / "planar_4link_worn.urdf"
ARM6 = URDF / "arm6_nominal.urdf"
EQ23 = np.array([math.pi / 2, math.pi / 2, math.pi / 5, math.pi / 10])  # the planar arm's URDF limits
BENT = "middle of each joint range, bent away from a singularity"
NEAR = "near a singularity"


def _experiment(**settings):
    with tempfile.TemporaryDirectory() as tmp:
        return build_experiment(merge({k: normalise(k, v) for k, v in settings.items()}), Path(tmp))


def _straightened(tmp_path: Path, scale: float = 1.0, kind: str = "revolute") -> Path:
    """The planar 4-link with every link ``scale`` times as long and its joints of ``kind``."""
    text = PLANAR.read_text().replace('xyz="1 0 0"', f'xyz="{scale:g} 0 0"')
    path = tmp_path / f"planar_{scale:g}_{kind}.urdf"
    path.write_text(text.replace('type="revolute"', f'type="{kind}"'))
    return path


# ---------------------------------------------------------------------------- the measure
@pytest.mark.parametrize("task", ["xy", "position", "pose"])
def test_a_straight_arm_is_singular_and_a_bent_one_is_not(task):
    robot, t = load_robot(PLANAR, "tool"), make_task(task)
    assert conditioning(t, robot, np.zeros(4)) < 1e-12
    assert conditioning(t, robot, np.array([0.0, 0.5, 0.5, 0.3])) > WELL_CONDITIONED


def test_the_planar_arms_missing_z_motion_is_no_singularity():
    """The position task's z row is zero at every posture: the measure is the xy task's."""
    robot = load_robot(PLANAR, "tool")
    q = np.array([0.3, 0.4, 0.3, 0.2])
    assert conditioning(make_task("position"), robot, q) == pytest.approx(
        conditioning(make_task("xy"), robot, q)
    )
    assert conditioning(make_task("xy"), robot, q) > WELL_CONDITIONED


def test_the_measure_is_relative_to_the_arms_size(tmp_path):
    q = np.array([0.2, 0.3, 0.2, 0.1])
    small = load_robot(_straightened(tmp_path, 0.01), "tool")  # a 4 cm arm
    large = load_robot(PLANAR, "tool")  # the 4 m arm
    for task in ("xy", "pose"):
        a, b = conditioning(make_task(task), small, q), conditioning(make_task(task), large, q)
        assert a == pytest.approx(b, rel=1e-9) and a > SINGULAR


def test_the_papers_start_is_not_a_singularity_but_a_straight_arm_is():
    """The paper's start (1e-3 rad per joint) converges in the paper: no warning for it."""
    robot = load_robot(PLANAR, "tool")
    for task in ("xy", "position", "pose"):
        assert conditioning(make_task(task), robot, np.full(4, 1e-3)) > SINGULAR
        assert conditioning(make_task(task), robot, np.zeros(4)) < SINGULAR
    assert SINGULAR < WELL_CONDITIONED


# ---------------------------------------------------------------------------- the start
@pytest.mark.parametrize("task", ["xy", "position", "pose"])
def test_the_planar_arm_from_its_file_starts_bent_inside_its_bounds(task):
    exp = _experiment(nominal=str(PLANAR), actual=str(PLANAR_WORN), task=task)
    start = np.asarray(exp.start)
    assert exp.resolved["start_from"] == f"{BENT} (by 25 % of each range)"
    np.testing.assert_allclose(start, EQ23 / 2)  # the middle (0) + half of each half-range, all one way
    assert conditioning(exp.task, exp.nominal, start) >= WELL_CONDITIONED
    assert conditioning(exp.task, exp.nominal, np.zeros(4)) < WELL_CONDITIONED  # the middle: straight
    span = exp.nominal.upper - exp.nominal.lower
    assert np.all(start - exp.nominal.lower >= span / 4 - 1e-12)
    assert np.all(exp.nominal.upper - start >= span / 4 - 1e-12)
    again = _experiment(nominal=str(PLANAR), actual=str(PLANAR_WORN), task=task)
    np.testing.assert_array_equal(again.start, start)  # deterministic


@pytest.mark.parametrize("task", [None, "position", "xy"])
def test_arm6_keeps_the_middle_of_its_ranges(task):
    """arm6's middle is well conditioned (0.155 in the pose task): the README's runs start there."""
    exp = _experiment(nominal=str(ARM6), task=task)
    assert exp.resolved["start_from"] == "middle of each joint range"
    np.testing.assert_allclose(exp.start, [0.0, 0.3, 1.2, 0.0, 1.4, 0.0], rtol=0, atol=1e-15)


def test_given_paper_and_home_starts_are_unchanged():
    assert _experiment(nominal=str(PLANAR), start=[0.0, 0.0, 0.0, 0.0]).start.tolist() == [0.0] * 4
    assert _experiment(nominal=str(PLANAR), start="paper").start.tolist() == [1e-3] * 4
    panda = _experiment(robot="panda")
    assert panda.resolved["start_from"] == "panda home posture"
    np.testing.assert_array_equal(panda.start, [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def test_no_limits_bends_inside_the_urdf_bounds():
    exp = _experiment(nominal=str(PLANAR), task="xy", no_limits=True)
    np.testing.assert_allclose(exp.start, EQ23 / 2)
    assert np.isinf(exp.nominal.upper).all()  # the IK's model is unbounded; the start is not


def test_continuous_joints_are_bent_too(tmp_path):
    exp = _experiment(nominal=str(_straightened(tmp_path, kind="continuous")), ee="tool", task="xy")
    assert np.isinf(exp.nominal.lower).all() and exp.resolved["start_from"].startswith(BENT)
    assert conditioning(exp.task, exp.nominal, exp.start) >= WELL_CONDITIONED
    assert np.all(np.abs(exp.start) <= math.pi / 2 + 1e-12)  # at most half of pi from 0


def test_a_tool_that_cannot_move_keeps_the_middle_and_its_circle_is_refused(tmp_path):
    """Nothing to gain by bending (every joint pinned): the middle, labelled as today; and a
    circle the pinned chain cannot draw is refused before trial 1, naming the pinned joints."""
    pins = {f"joint{k}": (0.1, 0.1) for k in range(1, 5)}
    robot = load_robot(PLANAR, "tool", limits=pins)
    start, label = _middle_start(make_task("xy"), robot, robot)
    assert label == "middle of each joint range"
    np.testing.assert_allclose(start, 0.1)
    with pytest.raises(ConfigurationError) as refused:
        _experiment(nominal=str(PLANAR), task="xy", limits=[f"{j}=0.1:0.1" for j in pins])
    assert "gives only 0 (4 joints, joint1, joint2, joint3, joint4 frozen by lower = upper limits)" in str(
        refused.value
    )


joint_bounds = st.tuples(
    st.one_of(st.just(0.0), st.floats(-1.5, 1.5)),  # centre: often the straight arm's
    st.floats(1e-3, 1.5),  # half-width
)


@settings(max_examples=40)
@given(bounds=st.lists(joint_bounds, min_size=4, max_size=4))
def test_the_start_is_inside_any_bounds_and_no_worse_than_the_middle(bounds):
    limits = [f"joint{k + 1}={c - w!r}:{c + w!r}" for k, (c, w) in enumerate(bounds)]
    # a circle at a given centre: the start is the conditioning's alone (none is fitted to its reach)
    exp = _experiment(
        nominal=str(PLANAR), task="xy", limits=limits, center=[1.0, 1.0], allow_wider_limits=True
    )
    lower, upper = exp.nominal.lower, exp.nominal.upper
    np.testing.assert_allclose(lower, [c - w for c, w in bounds])
    start = np.asarray(exp.start)
    span = upper - lower
    assert np.all(start - lower >= span / 4 - 1e-12) and np.all(upper - start >= span / 4 - 1e-12)
    middle = (lower + upper) / 2
    assert conditioning(exp.task, exp.nominal, start) >= conditioning(exp.task, exp.nominal, middle)
    bent = exp.resolved["start_from"] != "middle of each joint range"
    assert bent == (not np.array_equal(start, middle))
    if conditioning(exp.task, exp.nominal, middle) >= WELL_CONDITIONED:
        assert not bent  # a well-conditioned middle is kept


# ---------------------------------------------------------------------------- the command line
def test_the_planar_arm_from_its_file_runs_without_the_singularity_warning(tmp_path, capsys):
    argv = [
        "run",
        "--nominal",
        str(PLANAR),
        "--actual",
        str(PLANAR_WORN),
        "--task",
        "xy",
        "--max-trials",
        "2",
    ]
    main([*argv, "--out", str(tmp_path / "bent")])
    captured = capsys.readouterr()
    assert NEAR not in captured.err
    assert f"start:   {BENT} (by 25 % of each range): [0.7854, 0.7854, 0.3142, 0.1571]" in captured.out
    straight = ["--start", "0,0,0,0", "--allow-unreachable"]  # the old start: warned
    main([*argv, *straight, "--out", str(tmp_path / "straight")])
    assert "singularity (smallest singular value 0.0e+00, per unit of reach)" in capsys.readouterr().err


@pytest.mark.parametrize("task", ["xy", "position", "pose"])
@pytest.mark.slow
def test_the_papers_run_does_not_warn(tmp_path, capsys, task):
    """The paper's start is bent by 1e-3 rad; the position task's z row is no singularity."""
    main(["run", "--task", task, "--max-trials", "1", "--out", str(tmp_path / "run")])
    assert NEAR not in capsys.readouterr().err


@pytest.mark.slow
def test_the_planar_pose_task_stalls_from_a_straight_start_and_converges_bent(tmp_path, capsys):
    """From the straight arm half the circle is out of reach (refused unless allowed) and learning
    cannot win it back; bent, the arm does the (degenerate but consistent) planar pose task at
    trial 1."""
    argv = ["run", "--nominal", str(PLANAR), "--ee", "tool", "--task", "pose"]
    assert main([*argv, "--start", "0,0,0,0", "--out", str(tmp_path / "refused")]) == 2
    assert "51 of 100 reference samples cannot be reached" in capsys.readouterr().err
    straight = ["--start", "0,0,0,0", "--allow-unreachable"]
    assert main([*argv, *straight, "--out", str(tmp_path / "straight")]) == 1
    captured = capsys.readouterr()
    assert "underactuated" in captured.out and NEAR in captured.err
    assert main([*argv, "--out", str(tmp_path / "bent")]) == 0
    captured = capsys.readouterr()
    assert "converged" in captured.out and NEAR not in captured.err
