"""References: Eq. 24's figure-eight and its reachable placement, pointing, circles, CSV files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.errors import InvalidReference, InvalidTask
from ilc_pin.ik import IKSolver
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask, PoseTask, make_task
from ilc_pin.trajectory import circle, figure_eight, load_reference_csv, minimum_jerk_phase, pointing


def test_phase_is_eq24_minimum_jerk_from_0_to_2pi():
    alpha = minimum_jerk_phase(60)
    assert alpha.shape == (61,)
    assert alpha[0] == 0.0 and alpha[-1] == pytest.approx(2 * math.pi)
    assert np.all(np.diff(alpha) >= 0)
    s = 17 / 60
    assert alpha[17] == pytest.approx(2 * math.pi * (6 * s**5 - 15 * s**4 + 10 * s**3))


def test_literal_eq24_passes_through_the_base():
    ref = figure_eight(scale=1.0, center=(0.0, 0.0))
    alpha = minimum_jerk_phase(60)
    np.testing.assert_allclose(ref[:, 0], np.sin(2 * alpha))
    np.testing.assert_allclose(ref[:, 1], np.sin(alpha + math.pi / 2))
    dense = figure_eight(scale=1.0, center=(0.0, 0.0), n_intervals=6000)
    assert np.min(np.linalg.norm(dense, axis=1)) < 5e-3  # the curve crosses the base joint


def test_default_placement_is_half_size_centred_at_1p25_3():
    ref = figure_eight()
    np.testing.assert_allclose((ref.max(axis=0) + ref.min(axis=0)) / 2, [1.25, 3.0], atol=1e-3)
    np.testing.assert_allclose(np.ptp(ref, axis=0), [1.0, 1.0], atol=1e-3)


@pytest.mark.parametrize("name", ["planar_4link_nominal", "planar_4link_worn"])
def test_every_default_sample_is_reachable_under_eq23_limits(name):
    robot = load_robot(URDF / f"{name}.urdf", "tool")
    solver = IKSolver(robot, PlanarTask())
    theta = None
    for y in figure_eight():
        res = solver.solve(y, theta)
        assert res.status == "converged", y
        assert res.residual < 1e-9
        assert robot.within_bounds(res.theta)
        theta = res.theta


def test_pointing_and_circle_shapes():
    assert pointing([1.414, 0]).shape == (1, 2)
    with pytest.raises(InvalidReference):
        pointing([float("nan"), 0])
    c = circle([0.4, 0.0, 0.5], 0.05, 100, quaternion=[0, 0, 0, 1])
    assert c.shape == (100, 7)
    np.testing.assert_allclose(np.linalg.norm(c[:, :3] - [0.4, 0.0, 0.5], axis=1), 0.05)
    PoseTask().validate(c)


def _write(tmp_path, text):
    path = tmp_path / "ref.csv"
    path.write_text(text)
    return path


def test_csv_with_any_column_order_and_a_time_column(tmp_path):
    path = _write(tmp_path, "t,y,x\n0,1,2\n0.5,3,4\n")
    samples, t = load_reference_csv(path, PlanarTask())
    np.testing.assert_allclose(samples, [[2, 1], [4, 3]])
    np.testing.assert_allclose(t, [0, 0.5])


def test_csv_pose_quaternions_are_normalised(tmp_path):
    path = _write(tmp_path, "x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,2\n")
    samples, t = load_reference_csv(path, make_task("pose"))
    np.testing.assert_allclose(samples[0, 3:], [0, 0, 0, 1])
    assert t is None


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("x,z\n1,2\n", "columns"),
        ("x,y,w\n1,2,3\n", "columns"),
        ("x,y\n1,nan\n", "NaN"),
        ("x,y\n1,abc\n", "non-numeric"),
        ("x,y\n1\n", "expected 2 values"),
        ("x,y\n", "need at least"),
        ("", "empty"),
    ],
)
def test_bad_csv_is_refused_with_a_named_problem(tmp_path, text, match):
    with pytest.raises(InvalidReference, match=match):
        load_reference_csv(_write(tmp_path, text), PlanarTask())


def test_missing_csv_and_zero_quaternion(tmp_path):
    with pytest.raises(InvalidReference, match="does not exist"):
        load_reference_csv(tmp_path / "none.csv", PlanarTask())
    with pytest.raises(InvalidTask, match="quaternion"):
        load_reference_csv(_write(tmp_path, "x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0\n"), make_task("pose"))


def test_bad_figure_eight_parameters():
    with pytest.raises(InvalidReference):
        figure_eight(scale=0.0)
    with pytest.raises(InvalidReference):
        figure_eight(n_intervals=0)
