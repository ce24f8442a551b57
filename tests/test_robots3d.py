"""3-D arms: worn Panda, UR5 and the bundled arm6 learn an SE(3) circle under their URDF limits."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.robots import EXAMPLE_ROBOTS, load_example_robot
from ilc_pin.runs.directory import RunDirectory

# 2 % longer upper arm, 1.5 % shorter forearm, a 3 mm offset at the wrist
WEAR = {
    "panda": "--scale panda_joint3=1.02 --scale panda_joint5=0.985 --offset panda_joint7=0,0.003,0",
    "ur5": "--scale elbow_joint=1.02 --scale wrist_1_joint=0.985 --offset wrist_2_joint=0.003,0,0",
}
# docs/tutorials/own-urdf.md: "The same with an arm from example-robot-data (Panda, ... 4 trials)"
README_TRIALS = {"panda": 4}


def _check_learnt(out, trials: int | None) -> dict:
    """The run converged at the first trial whose error is below the default tol 1e-6 (metric
    ``max``), after ``trials`` trials when the tutorial gives the count, inside the bounds."""
    m = json.loads((out / "run.json").read_text())
    s = m["summary"]
    assert m["status"] == "converged" and s["metric"] == "max" and s["tol"] == 1e-6
    assert s["trials"] == len(s["errors"]) == len(list((out / "trials").glob("trial_*.json")))
    assert trials is None or s["trials"] == trials
    assert s["errors"][-1] < 1e-6 <= min(s["errors"][:-1])  # stopped at the first one below tol
    assert s["max_error"] == s["errors"][-1] and s["violations"] == 0  # max_j ||log6 twist|| on SE(3)
    assert s["errors"][0] > 1e-3  # the wear is a real modelling error
    assert all(b < a for a, b in zip(s["errors"], s["errors"][1:], strict=False))  # strictly decreasing
    lower = np.array(m["robots"]["nominal"]["lower"], dtype=float)
    upper = np.array(m["robots"]["nominal"]["upper"], dtype=float)
    for trial in RunDirectory.open(out).trials():
        assert np.all(trial.theta >= lower) and np.all(trial.theta <= upper)
        assert trial.ik_status == {"converged": 100}
    ref = np.loadtxt(out / "reference.csv", delimiter=",", skiprows=1)
    assert ref.shape == (100, 7)
    np.testing.assert_allclose(ref[:, 3:], np.tile(ref[0, 3:], (100, 1)), atol=1e-15)  # fixed orientation
    np.testing.assert_allclose(np.linalg.norm(ref[:, :3] - ref[:, :3].mean(axis=0), axis=1), 0.05, rtol=1e-12)
    return m


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_worn_example_robot_learns_the_se3_circle_within_6_trials(name, tmp_path, capsys):
    out = tmp_path / name
    argv = ["run", "--robot", name, "--wear", WEAR[name], "--task", "pose", "--reference", "circle"]
    assert main([*argv, "--samples", "100", "--max-trials", "6", "--tol", "1e-6", "--out", str(out)]) == 0
    m = _check_learnt(out, README_TRIALS.get(name))
    assert m["resolved"]["start_from"] == f"{name} home posture"
    assert "package://example-robot-data/" in (out / "actual.urdf").read_text()


def test_bundled_arm6_learns_its_worn_twin(tmp_path, capsys):
    out = tmp_path / "arm6"
    argv = ["run", "--nominal", str(URDF / "arm6_nominal.urdf"), "--actual", str(URDF / "arm6_worn.urdf")]
    assert main([*argv, "--max-trials", "6", "--out", str(out)]) == 0
    _check_learnt(out, 4)  # the robot table of docs/tutorials/own-urdf.md: converged at trial 4


@pytest.mark.parametrize("name", sorted(EXAMPLE_ROBOTS))
def test_home_postures_are_inside_the_limits_and_away_from_singularities(name):
    spec = EXAMPLE_ROBOTS[name]
    robot = load_example_robot(name)
    q = np.array(spec.home)
    assert q.shape == (robot.nq,)
    span = np.where(np.isfinite(robot.upper - robot.lower), robot.upper - robot.lower, 2 * np.pi)
    assert np.all(q - robot.lower >= 0.05 * span) and np.all(robot.upper - q >= 0.05 * span)
    _, jac = robot.placement_and_jacobian(q)
    rows = 3 if spec.task == "position" else 6  # the task's rows of the Jacobian
    assert np.linalg.svd(jac[:rows], compute_uv=False)[-1] > 0.1
