"""Robot loading: frames, bounds, overrides, and every kind of bad URDF."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.errors import FrameNotFound, InvalidLimits, JointNotFound, RobotLoadError, UnsupportedRobot
from ilc_pin.robot import load_robot, parse_limit_overrides

EQ23_LOWER = [-math.pi / 2, -math.pi / 2, -math.pi / 5, -math.pi / 10]


def test_loads_the_4link_arm_with_eq23_limits_and_tool_frame():
    robot = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    assert robot.nq == 4
    assert robot.joint_names == ["joint1", "joint2", "joint3", "joint4"]
    np.testing.assert_allclose(robot.lower, EQ23_LOWER, atol=1e-15)
    np.testing.assert_allclose(robot.upper, -np.array(EQ23_LOWER), atol=1e-15)
    np.testing.assert_allclose(robot.placement(np.zeros(4)).translation, [4.0, 0, 0], atol=1e-12)


@pytest.mark.parametrize(
    ("name", "lengths"),
    [
        ("planar_2link_nominal", [1, 1]),
        ("planar_2link_worn", [0.9, 1.25]),
        ("planar_4link_nominal", [1, 1, 1, 1]),
        ("planar_4link_worn", [1.25, 0.88, 1.15, 0.92]),
    ],
)
def test_bundled_planar_arms_match_the_paper_link_lengths(name, lengths):
    robot = load_robot(URDF / f"{name}.urdf", "tool")
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-1, 1, robot.nq)
        a = np.cumsum(q)
        expected = [np.dot(lengths, np.cos(a)), np.dot(lengths, np.sin(a)), 0.0]
        np.testing.assert_allclose(robot.placement(q).translation, expected, atol=1e-12)


def test_unknown_frame_lists_the_frames():
    with pytest.raises(FrameNotFound) as err:
        load_robot(URDF / "planar_2link_nominal.urdf", "gripper")
    assert "tool" in err.value.frames and "link2" in err.value.frames
    assert "gripper" in str(err.value) and "tool" in str(err.value)


def test_limit_overrides_and_unknown_joint():
    robot = load_robot(URDF / "planar_4link_nominal.urdf", "tool", limits={"joint1": (0.0, math.pi / 2)})
    assert robot.lower[0] == 0.0 and robot.upper[0] == math.pi / 2
    assert robot.lower[2] == pytest.approx(-math.pi / 5)
    with pytest.raises(JointNotFound) as err:
        robot.with_limits({"joint9": (0, 1)})
    assert err.value.joints == robot.joint_names


def test_limits_with_lower_above_upper_are_refused():
    robot = load_robot(URDF / "planar_2link_nominal.urdf", "tool")
    with pytest.raises(InvalidLimits) as err:
        robot.with_limits({"joint2": (1.0, -1.0)})
    assert err.value.joint == "joint2"


def test_bounds_are_read_only_and_without_limits_is_unbounded():
    robot = load_robot(URDF / "planar_2link_nominal.urdf", "tool")
    with pytest.raises(ValueError):
        robot.lower[0] = 0.0
    free = robot.without_limits()
    assert np.all(np.isinf(free.lower)) and np.all(np.isinf(free.upper))
    assert robot.lower[0] == pytest.approx(-math.pi)  # the original is unchanged


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        (["joint1=0:pi/2"], {"joint1": (0.0, math.pi / 2)}),
        (
            ["joint3=-pi/5:pi/5", "joint4=-0.1:0.2"],
            {"joint3": (-math.pi / 5, math.pi / 5), "joint4": (-0.1, 0.2)},
        ),
        (["j=-2*pi/5:inf"], {"j": (-2 * math.pi / 5, math.inf)}),
    ],
)
def test_parse_limit_overrides(spec, expected):
    got = parse_limit_overrides(spec)
    assert got.keys() == expected.keys()
    for joint, bounds in expected.items():
        assert got[joint] == pytest.approx(bounds)


@pytest.mark.parametrize("spec", ["joint1", "joint1=0", "joint1=a:b", "=0:1", "joint1=1:0", "joint1=nan:1"])
def test_malformed_limit_specs_raise_invalid_limits(spec):
    with pytest.raises(InvalidLimits):
        parse_limit_overrides([spec])


def test_missing_file(tmp_path):
    with pytest.raises(RobotLoadError, match="no such file"):
        load_robot(tmp_path / "nope.urdf")


def test_not_xml(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text("this is not <xml")
    with pytest.raises(RobotLoadError, match="not valid XML"):
        load_robot(path)


def test_xml_that_is_not_a_urdf(tmp_path):
    path = tmp_path / "svg.urdf"
    path.write_text("<svg><rect/></svg>")
    with pytest.raises(RobotLoadError, match="not a URDF"):
        load_robot(path)


def test_urdf_without_movable_joint(tmp_path):
    path = tmp_path / "fixed.urdf"
    path.write_text(
        '<robot name="r"><link name="a"/><link name="b"/>'
        '<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>'
    )
    with pytest.raises(UnsupportedRobot, match="no movable joint"):
        load_robot(path)


def test_locking_a_joint_removes_it_from_the_model():
    robot = load_robot(URDF / "planar_4link_nominal.urdf", "tool", lock={"joint4": 0.3})
    assert robot.joint_names == ["joint1", "joint2", "joint3"]
    assert robot.nq == 3
    a = np.cumsum([0.1, 0.2, 0.3, 0.3])
    np.testing.assert_allclose(
        robot.placement(np.array([0.1, 0.2, 0.3])).translation[:2], [np.cos(a).sum(), np.sin(a).sum()]
    )
    np.testing.assert_allclose(robot.upper, [math.pi / 2, math.pi / 2, math.pi / 5])
