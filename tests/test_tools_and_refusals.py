"""The defaults and the words a URDF from the wild gets (issue 28), on small robots written here:
the default tool and the tools ``info`` lists, mimic joints Pinocchio cannot build, a plane tilted
by rounding, joints frozen by their limits, a default circle beyond a chain's reach, a ``--scale``
that would change nothing, a file urdfdom refuses. tests/test_zoo.py runs the real collection."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.errors import RobotLoadError, UnsupportedRobot
from ilc_pin.reach import check_reach, reaches_every_sample
from ilc_pin.robot import chain_ends, default_tool, load_robot
from ilc_pin.task import TaskFit, fitting_task, generic_rank, make_task


def _link(name):
    return f'<link name="{name}"/>'


def _joint(name, kind, parent, child, xyz="0 0 0", axis="0 0 1", rpy="0 0 0", limit=(-2, 2), extra=""):
    lim = f'<limit lower="{limit[0]}" upper="{limit[1]}" effort="1" velocity="1"/>' if limit else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{lim}{extra}</joint>'
    )


def _write(tmp_path, name, body, robot=None):
    path = tmp_path / f"{name}.urdf"
    path.write_text(f'<robot name="{robot or name}">{body}</robot>')
    return path


def _legged(tmp_path):
    """A base with a 3-joint leg, a 2-joint leg and, last in the file, an IMU fixed to the base."""
    links = "".join(_link(n) for n in ("base", "a1", "a2", "a3", "foot_a", "b1", "b2", "foot_b", "imu"))
    joints = (
        _joint("a_hip", "revolute", "base", "a1", axis="1 0 0")
        + _joint("a_thigh", "revolute", "a1", "a2", xyz="0 0.1 0", axis="0 1 0")
        + _joint("a_knee", "revolute", "a2", "a3", xyz="0 0 -0.3", axis="0 1 0")
        + _joint("a_foot", "fixed", "a3", "foot_a", xyz="0 0 -0.3", limit=None)
        + _joint("b_thigh", "revolute", "base", "b1", xyz="0.5 0 0", axis="0 1 0")
        + _joint("b_knee", "revolute", "b1", "b2", xyz="0 0 -0.3", axis="0 1 0")
        + _joint("b_foot", "fixed", "b2", "foot_b", xyz="0 0 -0.3", limit=None)
        + _joint("imu_joint", "fixed", "base", "imu", limit=None)
    )
    return _write(tmp_path, "legged", links + joints)


# ---------------------------------------------------------------------------- the default tool
def test_a_sensor_on_the_base_is_no_default_tool_the_longest_chain_is(tmp_path, capsys):
    path = _legged(tmp_path)
    model = pin.buildModelFromUrdf(str(path))
    assert model.frames[len(model.frames) - 1].name == "imu"  # the last frame: no joint moves it
    assert chain_ends(model) == [("foot_a", 3), ("foot_b", 2)]
    robot = load_robot(path)
    assert robot.frame_name == "foot_a" and robot.joint_names == ["a_hip", "a_thigh", "a_knee"]
    assert robot.tools == (("foot_a", 3), ("foot_b", 2))
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "end-effector frame 'foot_a'" in out
    assert "with the joints that move each): foot_a (3), foot_b (2)" in out
    assert main(["info", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["tools"] == [
        {"frame": "foot_a", "joints": 3},
        {"frame": "foot_b", "joints": 2},
    ]


def test_a_tool_no_joint_moves_is_refused_naming_the_tools(tmp_path, capsys):
    path = _legged(tmp_path)
    with pytest.raises(UnsupportedRobot) as refused:
        load_robot(path, "imu")
    assert str(refused.value).endswith(
        "no joint moves 'imu' (it is fixed to the root link 'base'); frames that joints move: "
        "foot_a (3 joints), foot_b (2 joints)"
    )
    assert main(["info", str(path), "--ee", "imu"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    with pytest.raises(
        UnsupportedRobot, match=r"every movable joint of the chain to 'foot_b' is locked \(b_thigh"
    ):
        load_robot(path, "foot_b", lock={"b_thigh": 0.0, "b_knee": 0.1})


def test_a_moving_last_frame_stays_the_default():
    for name, tool in (("arm6_nominal", "tool"), ("planar_4link_nominal", "tool")):
        model = pin.buildModelFromUrdf(str(URDF / f"{name}.urdf"))
        assert default_tool(model) == tool == model.frames[len(model.frames) - 1].name
        assert load_robot(URDF / f"{name}.urdf").frame_name == tool


# ---------------------------------------------------------------------------- mimic joints
def _hand(tmp_path, leader="grip", follower_on="f1"):
    """An arm (2 joints to 'palm') with two fingers: 'f2' mimics ``leader`` (2 x + 0.1) and comes
    in Pinocchio's tree order before it ('f1' and its joint 'grip' are written last)."""
    links = "".join(_link(n) for n in ("base", "l1", "palm", "f2_link", "f2_tip", "f1_link", "f1_tip"))
    mimic = f'<mimic joint="{leader}" multiplier="2" offset="0.1"/>'
    joints = (
        _joint("shoulder", "revolute", "base", "l1")
        + _joint("elbow", "revolute", "l1", "palm", xyz="1 0 0")
        + _joint("f2", "revolute", "palm", "f2_link", xyz="0.2 0.05 0", extra=mimic)
        + _joint("f2_end", "fixed", "f2_link", "f2_tip", xyz="0.1 0 0", limit=None)
        + _joint("grip", "revolute", "palm", "f1_link", xyz="0.2 -0.05 0")
        + _joint("f1_end", "fixed", "f1_link", "f1_tip", xyz="0.1 0 0", limit=None)
    )
    return _write(tmp_path, "hand", links + joints)


def _plain_pose(path, frame, values):
    """Pinocchio's default parser (mimic joints as plain joints), joints at ``values``, others 0."""
    model = pin.buildModelFromUrdf(str(path))
    data, q = model.createData(), np.zeros(model.nq)
    for name, value in values.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame, pin.FrameType.BODY)].translation


def test_mimic_joints_off_the_chain_do_not_stop_the_arm(tmp_path):
    path = _hand(tmp_path)
    with pytest.raises(ValueError, match="mimic"):  # Pinocchio 4.1 cannot build them as written
        pin.buildModelFromUrdf(str(path), mimic=True)
    arm = load_robot(path, "palm")
    assert arm.joint_names == ["shoulder", "elbow"] and set(arm.off_chain) == {"f2", "grip"}
    for q in ([0.3, -0.7], [1.1, 0.4]):
        want = _plain_pose(path, "palm", dict(zip(arm.joint_names, q, strict=True)))
        np.testing.assert_allclose(arm.placement(q).translation, want, atol=1e-12)


def test_a_follower_on_the_chain_whose_leader_is_off_it_is_locked_where_its_leader_puts_it(tmp_path):
    path = _hand(tmp_path)
    finger = load_robot(path, "f2_tip", lock={"grip": 0.25})
    assert finger.joint_names == ["shoulder", "elbow"] and finger.locked["f2"] == pytest.approx(0.6)
    q = [0.2, 0.5]
    want = _plain_pose(path, "f2_tip", {"shoulder": 0.2, "elbow": 0.5, "grip": 0.25, "f2": 2 * 0.25 + 0.1})
    np.testing.assert_allclose(finger.placement(q).translation, want, atol=1e-12)
    free = load_robot(path, "f2_tip")  # the leader at 0: the follower at the offset
    np.testing.assert_allclose(
        free.placement(q).translation,
        _plain_pose(path, "f2_tip", {"shoulder": 0.2, "elbow": 0.5, "f2": 0.1}),
        atol=1e-12,
    )


def test_a_follower_on_the_chain_of_a_leader_the_file_lacks_is_refused_naming_both(tmp_path, capsys):
    path = _hand(tmp_path, leader="thumb")
    assert load_robot(path, "palm").nq == 2  # off the chain it stops nothing
    with pytest.raises(RobotLoadError, match="the mimic joint 'f2' on the chain to 'f2_tip' follows 'thumb'"):
        load_robot(path, "f2_tip")
    assert main(["run", "--nominal", str(path), "--ee", "f2_tip", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a joint of the file" in err and not (tmp_path / "run").exists()


# ---------------------------------------------------------------------------- planes and ranks
def _xz_arm(tmp_path, tilt=0.0):
    """Two links of 0.3 m turning about world y (rpy rounded: axes off y by ``tilt`` rad), so the
    tool moves in the xz plane."""
    rpy = f"{math.pi / 2 + tilt} 0 0"  # turns the joint's z axis onto -y
    body = "".join(_link(n) for n in ("base", "l1", "l2", "tool")) + (
        _joint("j1", "revolute", "base", "l1", rpy=rpy)
        + _joint("j2", "revolute", "l1", "l2", xyz="0.3 0 0")
        + _joint("tool_joint", "fixed", "l2", "tool", xyz="0.3 0 0", limit=None)
    )
    return _write(tmp_path, "xz_arm", body)


@pytest.mark.parametrize("tilt", [0.0, 7e-6])
def test_a_chain_moving_in_xz_is_told_the_plane_even_tilted_by_rounding(tmp_path, capsys, tilt):
    robot = load_robot(_xz_arm(tmp_path, tilt), "tool")
    _, jac = robot.placement_and_jacobian(np.array([0.4, 0.8]))
    assert np.abs(jac[1]).max() <= 0.6 * math.sin(tilt) + 1e-15  # the y row: the tilt, at most
    assert (np.abs(jac[1]).max() > 1e-7) == (tilt > 0)
    ranks = {name: generic_rank(make_task(name), robot) for name in ("xy", "position", "pose")}
    assert ranks == {"xy": 1, "position": 2, "pose": 2}  # x and z; y only by the tilt
    assert fitting_task(make_task("position"), robot) == TaskFit("position", "y")
    assert fitting_task(make_task("pose"), robot).flags == "--task position --normal y"
    argv = ["run", "--nominal", str(_xz_arm(tmp_path, tilt)), "--samples", "12"]
    assert main([*argv, "--task", "position", "--out", str(tmp_path / "xy")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.rstrip().endswith("use --task position --normal y")
    assert "gives only 2 (2 joints)" in err and not (tmp_path / "xy").exists()
    out = tmp_path / "xz"
    assert main([*argv, "--task", "position", "--normal", "y", "--out", str(out)]) == 0  # the hint runs
    ref = np.loadtxt(out / "reference.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(ref[:, 1], ref[0, 1])  # a circle in the plane y = const


def test_a_chain_whose_plane_turns_with_it_gets_no_plane(tmp_path, capsys):
    """A turn about z with the tool 0.3 m out, then a slide along z: the tool moves on a vertical
    cylinder, whose tangent plane turns with the first joint (no x-y motion plane either)."""
    body = "".join(_link(n) for n in ("base", "l1", "l2", "tool")) + (
        _joint("turn", "revolute", "base", "l1")
        + _joint("lift", "prismatic", "l1", "l2", xyz="0.3 0 0", limit=(-0.5, 0.5))
        + _joint("tool_joint", "fixed", "l2", "tool", limit=None)
    )
    path = _write(tmp_path, "turn_lift", body)
    robot = load_robot(path, "tool")
    assert generic_rank(make_task("position"), robot) == 2 and generic_rank(make_task("xy"), robot) == 1
    assert fitting_task(make_task("position"), robot) is None
    assert main(["run", "--nominal", str(path), "--task", "position", "--out", str(tmp_path / "r")]) == 2
    assert (
        capsys.readouterr()
        .err.rstrip()
        .endswith(
            "no built-in task fits it: give --reference FILE with samples along its motions, or another --ee"
        )
    )


def test_joints_frozen_by_their_limits_are_named_with_the_flag_that_frees_them(tmp_path, capsys):
    body = "".join(_link(n) for n in ("base", "l1", "l2", "l3", "tool")) + (
        _joint("j1", "revolute", "base", "l1")
        + _joint("j2", "revolute", "l1", "l2", xyz="0.3 0 0", limit=(0, 0))  # no lower/upper: 0, 0
        + _joint("j3", "revolute", "l2", "l3", xyz="0.3 0 0", limit=(0, 0))
        + _joint("tool_joint", "fixed", "l3", "tool", xyz="0.3 0 0", limit=None)
    )
    path = _write(tmp_path, "frozen", body)
    robot = load_robot(path, "tool")
    assert robot.frozen == ["j2", "j3"] and generic_rank(make_task("xy"), robot) == 1  # j1 only
    assert main(["run", "--nominal", str(path), "--task", "xy", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "gives only 1 (3 joints, j2, j3 frozen by lower = upper limits)" in err
    widen = "widen their limits with --limits j2=LO:HI (and --allow-wider-limits beyond the URDF's)"
    assert err.rstrip().endswith(widen) and err.count("\n") == 1
    freed = ["--limits", "j2=-1:1", "--limits", "j3=-1:1", "--samples", "12"]
    code = main(["run", "--nominal", str(path), "--task", "xy", *freed, "--out", str(tmp_path / "f")])
    assert code == 2 and "is wider than the URDF's 0:0 [rad] for joint 'j2'" in capsys.readouterr().err
    freed.append("--allow-wider-limits")  # the URDF's own limits are 0 and 0: widened on purpose
    assert main(["run", "--nominal", str(path), "--task", "xy", *freed, "--out", str(tmp_path / "f")]) == 0


# ---------------------------------------------------------------------------- reach
def _finger(tmp_path, length=0.04, limit=(-0.2, 1.6)):
    """A planar finger of three ``length`` m links with knuckle-like limits [rad]."""
    body = "".join(_link(n) for n in ("base", "l1", "l2", "l3", "tip")) + (
        _joint("k1", "revolute", "base", "l1", limit=limit)
        + _joint("k2", "revolute", "l1", "l2", xyz=f"{length} 0 0", limit=limit)
        + _joint("k3", "revolute", "l2", "l3", xyz=f"{length} 0 0", limit=limit)
        + _joint("tip_joint", "fixed", "l3", "tip", xyz=f"{length} 0 0", limit=None)
    )
    return _write(tmp_path, "finger", body)


def test_a_finger_gets_a_circle_it_can_reach(tmp_path, capsys):
    path = _finger(tmp_path)
    out = tmp_path / "run"
    assert main(["run", "--nominal", str(path), "--task", "xy", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    manifest = json.loads((out / "run.json").read_text())
    radius = manifest["resolved"]["radius"]
    assert (
        radius in (0.05 / 2, 0.05 / 4, 0.05 / 8)
        and "(the default 0.05 m is beyond the chain's reach)" in printed
    )
    assert manifest["status"] == "converged"
    ref = np.loadtxt(out / "reference.csv", delimiter=",", skiprows=1)
    assert np.linalg.norm(ref, axis=1).max() <= 0.12  # every sample within the links' 12 cm
    assert math.hypot(*(ref.max(axis=0) - ref.min(axis=0))) == pytest.approx(
        2 * math.sqrt(2) * radius, rel=1e-3
    )
    table = printed.splitlines()
    assert table[[line.startswith("trial") for line in table].index(True) + 1].endswith("ok 100")  # trial 1


def test_a_default_circle_no_default_start_can_reach_is_refused_saying_what_to_give(tmp_path, capsys):
    path = _finger(tmp_path, length=1.0, limit=(-0.004, 0.004))  # 8 mrad of travel at 1-3 m
    out = tmp_path / "run"
    assert main(["run", "--nominal", str(path), "--task", "xy", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and not out.exists()
    assert "samples are out of the reach of the chain to 'tip'" in err
    assert err.rstrip().endswith(
        "at every radius down to 0.00625 m; give --radius, --start or --reference FILE "
        "(or --allow-unreachable)"
    )
    # allowed, the run starts at the default (and stops as unreachable: learning cannot bring it in)
    code = main(["run", "--nominal", str(path), "--task", "xy", "--allow-unreachable", "--out", str(out)])
    assert code == 1 and "not converged (unreachable)" in capsys.readouterr().err


def test_check_reach_measures_each_sample_by_forward_kinematics():
    robot = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    task = make_task("xy")
    start = np.full(4, 0.3)
    near = robot.placement(start).translation[:2]
    targets = np.array([near, near + [0.01, 0.0], [10.0, 0.0]])  # the last: beyond the 4 m arm
    reach = check_reach(robot, task, targets, start, 1e-6)
    assert reach.unreachable.tolist() == [2] and reach.share == pytest.approx(1 / 3) and not reach.ok
    for q, y, r in zip(reach.theta, targets, reach.residual, strict=True):
        assert r == pytest.approx(np.linalg.norm(robot.placement(q).translation[:2] - y), abs=1e-12)
    assert reach.residual[2] >= 10.0 - 4.0 - 1e-9  # no posture comes closer than 6 m
    assert reaches_every_sample(robot, task, targets[:2], start, 1e-6)
    assert not reaches_every_sample(robot, task, targets, start, 1e-6)


# ---------------------------------------------------------------------------- small words
def test_scaling_a_joint_whose_origin_is_zero_is_refused_naming_the_links_to_scale(tmp_path, capsys):
    path = _legged(tmp_path)  # a_hip sits at the base's frame (xyz 0 0 0)
    out = tmp_path / "worn.urdf"
    assert main(["wear", str(path), "-o", str(out), "--scale", "a_hip=1.02"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and not out.exists()
    assert "--scale a_hip=1.02: the origin of 'a_hip' is at its parent link's frame (xyz 0 0 0)" in err
    assert err.rstrip().endswith(
        "joints of its branch with a link to scale: a_thigh (0.1 m), a_knee (0.3 m), a_foot (0.3 m)"
    )


def test_a_robot_without_a_name_or_a_missing_link_gets_one_line_and_no_parser_noise(tmp_path, capfd):
    nameless = tmp_path / "nameless.urdf"
    nameless.write_text('<?xml version="1.0"?><robot><!-- autogenerated --></robot>')
    dangling = _write(tmp_path, "dangling", _link("base") + _joint("j", "revolute", "base", "ghost"))
    for path, words in (
        (nameless, "the <robot> element has no name"),
        (dangling, "joint 'j': child link 'ghost'"),
    ):
        for argv in (["info", str(path)], ["run", "--nominal", str(path), "--out", str(tmp_path / "r")]):
            assert main(argv) == 2
            captured = capfd.readouterr()  # file descriptor 2 too: urdfdom prints there
            assert captured.err.count("\n") == 1 and words in captured.err, captured.err
