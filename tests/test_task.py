"""Task spaces: Jacobians against finite differences, and the group maps of the pose task."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF
from hypothesis import given
from hypothesis import strategies as st

from ilc_pin.errors import InvalidTask
from ilc_pin.robot import load_robot
from ilc_pin.robots import load_example_robot
from ilc_pin.task import PoseTask, make_task, pose_to_se3, se3_to_pose


def _fd_jacobian(task, robot, q, y_des, h=1e-6):
    cols = []
    for k in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[k] = h
        rp = task.residual(robot, q + dq, y_des)[0]
        rm = task.residual(robot, q - dq, y_des)[0]
        cols.append((rp - rm) / (2 * h))
    return np.array(cols).T


ROBOTS = {
    "planar4": lambda: load_robot(URDF / "planar_4link_worn.urdf", "tool"),
    "ur5": lambda: load_example_robot("ur5"),
    "panda": lambda: load_example_robot("panda"),
}


@pytest.mark.parametrize("robot_name", sorted(ROBOTS))
@pytest.mark.parametrize("task_name", ["xy", "position", "pose"])
def test_task_jacobian_matches_finite_differences(robot_name, task_name):
    robot = ROBOTS[robot_name]()
    task = make_task(task_name)
    rng = np.random.default_rng(7)
    for _ in range(4):
        q = rng.uniform(np.maximum(robot.lower, -2), np.minimum(robot.upper, 2))
        target_q = q + rng.normal(0, 0.3, robot.nq)
        y_des = task.measure(robot, target_q)
        r, jac = task.residual(robot, q, y_des)
        assert r.shape == (task.dim,) and jac.shape == (task.dim, robot.nq)
        np.testing.assert_allclose(jac, _fd_jacobian(task, robot, q, y_des), atol=2e-6, rtol=1e-5)


def test_residual_vanishes_at_the_measured_sample():
    robot = ROBOTS["ur5"]()
    q = np.array([0.3, -1.0, 1.2, -0.5, 0.4, 0.2])
    for name in ("xy", "position", "pose"):
        task = make_task(name)
        r, _ = task.residual(robot, q, task.measure(robot, q))
        assert np.linalg.norm(r) < 1e-12


quats = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda v: np.linalg.norm(v) > 0.1)
vec3 = st.tuples(*[st.floats(-2, 2)] * 3)


@given(p1=vec3, q1=quats, p2=vec3, q2=quats, gamma=st.floats(0.05, 2.0))
def test_pose_correction_is_on_the_group(p1, q1, p2, q2, gamma):
    """``T_y Exp(log(T_y^-1 T_ref)) = T_ref``, and a partial step is ``T_y Exp(gamma e)``."""
    task = PoseTask()
    y = task.validate(np.array([*p1, *q1]))[0]
    ref = task.validate(np.array([*p2, *q2]))[0]
    e = task.error(ref, y)
    back = pose_to_se3(task.correct(y, e))
    assert np.allclose(back.homogeneous, pose_to_se3(ref).homogeneous, atol=1e-9)
    stepped = pose_to_se3(task.correct(y, gamma * e))
    expected = pose_to_se3(y) * pin.exp6(gamma * e)
    assert np.allclose(stepped.homogeneous, expected.homogeneous, atol=1e-9)
    rot = stepped.rotation  # stays a rotation: no drift off SO(3)
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-9)


def test_pose_roundtrip_and_quaternion_sign():
    transform = pin.SE3(pin.rpy.rpyToMatrix(0.3, -1.2, 2.9), np.array([0.1, 0.2, 0.3]))
    pose = se3_to_pose(transform)
    assert pose[6] >= 0
    assert np.allclose(pose_to_se3(pose).homogeneous, transform.homogeneous)


def test_validate_rejects_wrong_shapes_and_zero_quaternions():
    with pytest.raises(InvalidTask, match="3 columns"):
        make_task("position").validate(np.zeros((4, 2)))
    with pytest.raises(InvalidTask, match="quaternion"):
        PoseTask().validate(np.zeros((1, 7)))


def test_unknown_task_name():
    with pytest.raises(InvalidTask, match="xy, position, pose"):
        make_task("joint")
