"""Any arm a user brings: continuous joints, ambiguous frame names, tree robots, mimic joints,
tasks the arm cannot perform, and a zoo of example-robot-data arms learning from the shell."""

from __future__ import annotations

import csv
import json
import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, URDF
from hypothesis import given
from hypothesis import strategies as st

from ilc_pin.cli import main
from ilc_pin.errors import FrameNotFound, UnsupportedRobot
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import find_frame, load_robot
from ilc_pin.robots import EXAMPLE_ROBOTS, example_robot_dir, load_example_robot
from ilc_pin.task import PlanarTask

ROBOTS = example_robot_dir()


def _link(name):
    return f'<link name="{name}"/>'


def _joint(name, kind, parent, child, xyz="0 0 0", axis="0 0 1", limit=True, extra=""):
    lim = '<limit lower="-2" upper="2" effort="1" velocity="1"/>' if limit else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>{lim}{extra}</joint>'
    )


def _write(tmp_path, name, body):
    path = tmp_path / f"{name}.urdf"
    path.write_text(f'<robot name="{name}">{body}</robot>')
    return path


def _spinner(tmp_path, kind="continuous"):
    """A planar 2-link arm whose base joint is ``kind`` (a tool 1.5 m out, in the xy plane)."""
    return _write(
        tmp_path,
        "spinner",
        _link("base") + _link("l1") + _link("l2") + _link("tool")
        + _joint("spin", kind, "base", "l1", limit=kind != "continuous")
        + _joint("elbow", "revolute", "l1", "l2", xyz="1 0 0")
        + _joint("tool_joint", "fixed", "l2", "tool", xyz="0.5 0 0"),
    )  # fmt: skip


# ---------------------------------------------------------------------------- continuous joints
def test_a_continuous_joint_is_one_unbounded_angle_with_the_continuous_kinematics(tmp_path):
    path = _spinner(tmp_path)
    robot = load_robot(path, "tool")
    assert robot.nq == 2 and robot.continuous == ("spin",)
    assert robot.lower[0] == -np.inf and robot.upper[0] == np.inf and robot.upper[1] == 2.0
    native = pin.buildModelFromUrdf(str(path))  # Pinocchio's own: (cos, sin) and one velocity
    assert (native.nq, native.nv) == (3, 2)
    data, fid = native.createData(), native.getFrameId("tool", pin.FrameType.BODY)
    for angle in (-7.0, -math.pi, -0.3, 0.0, 2.5, math.pi + 0.2, 9.0):  # beyond +-pi too
        q = np.array([angle, 0.4])
        q_native = np.array([math.cos(angle), math.sin(angle), 0.4])
        pin.computeJointJacobians(native, data, q_native)
        pin.updateFramePlacements(native, data)
        placement, jac = robot.placement_and_jacobian(q)
        np.testing.assert_allclose(placement.homogeneous, data.oMf[fid].homogeneous, atol=1e-12)
        want = pin.getFrameJacobian(native, data, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(jac, want, atol=1e-12)
    bounded = robot.with_limits({"spin": (-1.0, 1.0)})  # --limits bounds it like a revolute joint
    assert (
        bounded.lower[0] == -1.0 and bounded.within_bounds([0.5, 0.0]) and not bounded.within_bounds([1.5, 0])
    )


@pytest.fixture(scope="module")
def spin_robot(tmp_path_factory):
    return load_robot(_spinner(tmp_path_factory.mktemp("spin")), "tool")


@given(
    steps=st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=30),
    turns=st.lists(st.integers(-3, 3), min_size=30, max_size=30),
)
def test_unwrap_removes_every_2pi_jump_and_keeps_the_poses(spin_robot, steps, turns):
    robot = spin_robot
    angles = np.cumsum(np.array(steps) * 0.9)  # neighbours less than pi apart
    jumped = angles + 2 * np.pi * np.array(turns[: len(angles)])
    theta = np.column_stack([jumped, np.full(len(angles), 0.3)])
    out = robot.unwrap(theta)
    assert np.all(np.abs(np.diff(out[:, 0])) <= np.pi + 1e-9)
    np.testing.assert_allclose(out[:, 0] - out[0, 0], angles - angles[0], atol=1e-9)
    np.testing.assert_array_equal(out[:, 1], theta[:, 1])  # a bounded joint is never touched
    for a, b in zip(out, theta, strict=True):
        np.testing.assert_allclose(robot.placement(a).homogeneous, robot.placement(b).homogeneous, atol=1e-9)


def test_learning_turns_a_continuous_joint_past_pi_without_a_jump(tmp_path):
    """A full circle around the base: the base angle runs over 2 pi, continuously."""
    nominal = load_robot(_spinner(tmp_path), "tool")
    worn_path = tmp_path / "worn.urdf"
    worn_path.write_text(_spinner(tmp_path).read_text().replace('xyz="0.5 0 0"', 'xyz="0.52 0 0"'))
    worn = load_robot(worn_path, "tool")
    task = PlanarTask()
    t = np.linspace(0.0, 2 * np.pi, 81)
    ref = np.column_stack([1.3 * np.cos(t + 0.2), 1.3 * np.sin(t + 0.2)])
    result = run_ilc(IKSolver(nominal, task), KinematicPlant(worn, task), ref, 1.0, tol=1e-9, metric="max")
    assert result.converged and result.violations == 0
    spin = result.theta[:, 0]
    assert np.all(np.abs(np.diff(spin)) < 0.5) and np.ptp(spin) > 2 * np.pi - 0.5
    for q, y in zip(result.theta, ref, strict=True):  # the worn arm is on the circle
        np.testing.assert_allclose(worn.placement(q).translation[:2], y, atol=1e-8)


def test_locked_continuous_joints_are_locked_at_valid_rotations():
    free = load_example_robot("kinova")
    locked = load_example_robot("kinova", lock={"j2s6s200_joint_6": 0.5})
    assert free.continuous == ("j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6")
    assert locked.nq == 5 and locked.continuous == ("j2s6s200_joint_1", "j2s6s200_joint_4")
    q = np.array(EXAMPLE_ROBOTS["kinova"].home)
    want = free.placement(np.r_[q[:5], 0.5]).homogeneous
    np.testing.assert_allclose(locked.placement(q[:5]).homogeneous, want, atol=1e-12)
    rot = locked.placement(q[:5]).rotation
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)  # a rotation, not cos = sin = 0


def test_info_lists_continuous_joints_as_unbounded(capsys):
    assert main(["info", "--robot", "kinova"]) == 0
    rows = [
        line for line in capsys.readouterr().out.splitlines() if "j2s6s200_joint_" in line and "axis" in line
    ]
    kinds = {row.split()[1]: (row.split()[2], row.split()[-1]) for row in rows}
    assert kinds["j2s6s200_joint_1"] == ("continuous", "unbounded")
    assert kinds["j2s6s200_joint_2"][0] == "revolute" and kinds["j2s6s200_joint_2"][1].endswith("]")


def test_wear_keeps_continuous_joints_and_changes_their_origins(tmp_path, capsys):
    src = ROBOTS / EXAMPLE_ROBOTS["kinova"].urdf
    out = tmp_path / "worn.urdf"
    assert main(["wear", str(src), "-o", str(out), "--scale", "j2s6s200_joint_4=1.05"]) == 0
    joint = next(j for j in ET.parse(out).getroot().iter("joint") if j.get("name") == "j2s6s200_joint_4")
    assert joint.get("type") == "continuous"
    a, b = load_robot(src, "j2s6s200_end_effector"), load_robot(out, "j2s6s200_end_effector")
    q = np.array(EXAMPLE_ROBOTS["kinova"].home)
    assert b.continuous == a.continuous
    assert np.linalg.norm(a.placement(q).translation - b.placement(q).translation) > 1e-3


# ---------------------------------------------------------------------------- frames and chains
def test_a_frame_named_like_a_joint_is_the_body_frame():
    robot = load_example_robot("z1")  # joint and link 'gripperStator'
    frames = [f for f in robot.model.frames if f.name == "gripperStator"]
    assert len(frames) == 2
    assert robot.model.frames[robot.frame_id].type == pin.FrameType.BODY
    assert find_frame(robot.model, "gripperStator") == robot.frame_id
    with pytest.raises(FrameNotFound) as info:
        find_frame(robot.model, "gripper_stator")
    assert "gripperStator" in info.value.frames


def _hand_arm(tmp_path):
    """A planar 3-link arm whose last joint is named like the link it moves from ('hand')."""
    return _write(
        tmp_path,
        "hand",
        _link("base") + _link("upper") + _link("hand") + _link("finger") + _link("tip")
        + _joint("shoulder", "revolute", "base", "upper")
        + _joint("elbow", "revolute", "upper", "hand", xyz="1 0 0")
        + _joint("hand", "revolute", "hand", "finger", xyz="0.5 0 0")
        + _joint("tip_joint", "fixed", "finger", "tip", xyz="0.2 0 0"),
    )  # fmt: skip


def _full_pose(urdf, ee, values) -> pin.SE3:
    """The BODY frame ``ee`` by Pinocchio on the URDF as written, joints at ``values`` (others 0)."""
    model = pin.buildModelFromUrdf(str(urdf))
    data, q = model.createData(), np.zeros(model.nq)
    for name, value in values.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(model, data, q)
    return pin.SE3(data.oMf[model.getFrameId(ee, pin.FrameType.BODY)])


@pytest.mark.parametrize(("ee", "lock"), [("hand", {}), ("tip", {"hand": 0.4}), ("finger", {"hand": -0.3})])
def test_a_locked_joint_named_like_a_link_is_locked_and_every_frame_keeps_its_name(tmp_path, ee, lock):
    """Pinocchio's buildReducedModel looks frames up by name alone ("Several frames match")."""
    path = _hand_arm(tmp_path)
    robot = load_robot(path, ee, lock=lock)
    assert robot.joint_names == ["shoulder", "elbow"]
    assert robot.off_chain == (() if lock else ("hand",)) and dict(robot.locked) == lock
    full = pin.buildModelFromUrdf(str(path))
    assert sorted(robot.frame_names) == sorted(f.name for f in full.frames)  # no temporary name left
    kinds = sorted(str(f.type) for f in robot.model.frames if f.name == "hand")
    assert kinds == ["BODY", "FIXED_JOINT"]  # the link, and the joint now fixed
    tool = robot.model.frames[robot.frame_id]
    assert tool.name == ee and tool.type == pin.FrameType.BODY
    for q in ([0.0, 0.0], [0.3, -1.1], [-1.9, 1.7]):
        want = _full_pose(path, ee, {"shoulder": q[0], "elbow": q[1], **lock})
        np.testing.assert_allclose(robot.placement(q).homogeneous, want.homogeneous, atol=1e-12)
    with pytest.raises(FrameNotFound) as info:
        robot.with_frame("palm")
    assert sorted(info.value.frames) == sorted(f.name for f in full.frames)


SO100 = ROBOTS / "so_arm_description" / "urdf" / "so100.urdf"  # link and joint 'gripper'


@pytest.mark.parametrize(
    ("ee", "off_chain"), [("gripper", ("gripper",)), ("wrist", ("wrist_roll", "gripper"))]
)
def test_so100_upstream_of_its_gripper_joint_loads_with_its_own_frame_names(ee, off_chain):
    robot = load_robot(SO100, ee)
    assert robot.off_chain == off_chain and robot.nq == 6 - len(off_chain)
    full = pin.buildModelFromUrdf(str(SO100))
    assert sorted(robot.frame_names) == sorted(f.name for f in full.frames)
    assert robot.model.frames[robot.frame_id].name == ee
    q = np.array([-0.34, 1.2, -0.31, 1.14, 0.67][: robot.nq])
    want = _native_tool_pose(SO100, ee, robot.joint_names, q)
    np.testing.assert_allclose(robot.placement(q).homogeneous, want.homogeneous, atol=1e-12)


@pytest.mark.parametrize("ee", ["gripper", "wrist"])
def test_so100_learns_a_circle_from_its_file(tmp_path, capsys, ee):
    argv = ["run", "--nominal", str(SO100), "--ee", ee, "--task", "position"]
    manifest = _zoo_run(tmp_path, [*argv, "--wear", "--scale elbow_flex=1.02"], "position")
    assert manifest["robots"]["nominal"]["ee"] == ee and len(manifest["trials"]) == 4
    assert f"end-effector {ee!r}" in capsys.readouterr().out


def test_no_frame_lookup_without_a_frame_type_in_the_package():
    calls = []
    for path in (ROOT / "src" / "ilc_pin").rglob("*.py"):
        for m in re.finditer(r"getFrameId\(([^()]*)\)", path.read_text()):
            if m.group(1).count(",") < 1:
                calls.append(f"{path.name}: {m.group(0)}")
    assert calls == []


def test_a_tree_robot_keeps_the_tool_chain_only():
    baxter = load_example_robot("baxter_left")
    assert baxter.joint_names == ["left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2"]
    assert {"head_pan", "right_s0", "right_w2"} <= set(baxter.off_chain)
    full = pin.buildModelFromUrdf(str(ROBOTS / EXAMPLE_ROBOTS["baxter_left"].urdf))
    data = full.createData()
    q = np.array(EXAMPLE_ROBOTS["baxter_left"].home)
    q_full = np.zeros(full.nq)
    for name, value in zip(baxter.joint_names, q, strict=True):
        q_full[full.joints[full.getJointId(name)].idx_q] = value
    for name in baxter.off_chain:  # locked at zero projected onto their bounds
        k = full.joints[full.getJointId(name)].idx_q
        q_full[k] = min(max(0.0, full.lowerPositionLimit[k]), full.upperPositionLimit[k])
    pin.framesForwardKinematics(full, data, q_full)
    want = data.oMf[full.getFrameId("left_gripper", pin.FrameType.BODY)]
    np.testing.assert_allclose(baxter.placement(q).homogeneous, want.homogeneous, atol=1e-12)
    tiago = load_example_robot("tiago_arm")
    assert tiago.joint_names == ["torso_lift_joint"] + [f"arm_{k}_joint" for k in range(1, 8)]
    assert "wheel_left_joint" in tiago.off_chain and tiago.continuous == ()


MIMIC = '<mimic joint="lead" multiplier="2" offset="0.1"/>'


def test_mimic_joints_on_the_chain_follow_their_leader(tmp_path):
    path = _write(
        tmp_path,
        "mimic",
        _link("base") + _link("l1") + _link("l2") + _link("tool")
        + _joint("lead", "revolute", "base", "l1")
        + _joint("follow", "revolute", "l1", "l2", xyz="1 0 0", extra=MIMIC)
        + _joint("tool_joint", "fixed", "l2", "tool", xyz="1 0 0"),
    )  # fmt: skip
    robot = load_robot(path, "tool")
    assert robot.joint_names == ["lead"] and robot.nq == 1
    a = 0.3
    np.testing.assert_allclose(
        robot.placement([a]).translation[:2],
        [math.cos(a) + math.cos(3 * a + 0.1), math.sin(a) + math.sin(3 * a + 0.1)],
    )
    _, jac = robot.placement_and_jacobian(np.array([a]))
    h = 1e-6
    fd = (robot.placement([a + h]).translation - robot.placement([a - h]).translation) / (2 * h)
    np.testing.assert_allclose(jac[:3, 0], fd, atol=1e-8)


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_a_floating_or_planar_joint_on_the_chain_is_refused_in_one_line(tmp_path, capsys, kind):
    path = _write(
        tmp_path,
        "odd",
        _link("base") + _link("l1") + _link("tool")
        + _joint("free", kind, "base", "l1", limit=False)
        + _joint("tool_joint", "revolute", "l1", "tool", xyz="1 0 0"),
    )  # fmt: skip
    with pytest.raises(UnsupportedRobot, match="free"):
        load_robot(path, "tool")
    assert main(["run", "--nominal", str(path), "--ee", "tool", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "more than one coordinate" in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_a_floating_joint_off_the_chain_is_locked(tmp_path):
    path = _write(
        tmp_path,
        "side",
        _link("base") + _link("l1") + _link("tool") + _link("drone")
        + _joint("arm", "revolute", "base", "l1")
        + _joint("tool_joint", "fixed", "l1", "tool", xyz="1 0 0")
        + _joint("hover", "floating", "base", "drone", limit=False),
    )  # fmt: skip
    robot = load_robot(path, "tool")
    assert robot.joint_names == ["arm"] and robot.off_chain == ("hover",)


def test_the_settings_call_a_continuous_joint_given_limits_bounded(tmp_path, capsys):
    path = str(_spinner(tmp_path))
    argv = ["run", "--nominal", path, "--ee", "tool", "--task", "xy", "--max-trials", "1"]
    main([*argv, "--out", str(tmp_path / "free")])
    assert "continuous: spin (unbounded angles [rad]" in capsys.readouterr().out
    main([*argv, "--limits", "spin=-3:3", "--out", str(tmp_path / "bounded")])
    out = capsys.readouterr().out
    assert "continuous:" not in out and "--limits overrides" in out


def test_a_continuous_joint_given_limits_is_bounded_in_the_ik(tmp_path):
    robot = load_robot(_spinner(tmp_path), "tool", limits={"spin": (-0.5, 0.5)})
    solver = IKSolver(robot, PlanarTask())
    result = solver.solve(np.array([0.0, 1.4]))  # needs spin ~ pi/2: beyond the bound
    assert result.theta[0] == pytest.approx(0.5) and result.status == "unreachable"


# ---------------------------------------------------------------------------- tasks that do not fit
def test_a_pose_task_the_chain_cannot_perform_is_refused_before_trial_1(tmp_path, capsys):
    assert main(["run", "--robot", "so101", "--task", "pose", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "pose task asks for 6 independent tool motions" in err and "gives only 5 (5 joints)" in err
    assert "use --task position" in err and not (tmp_path / "run").exists()


def test_the_motions_a_chain_gives_are_its_generic_rank_not_its_joint_count(tmp_path, capsys):
    from ilc_pin.task import TaskFit, fitting_task, generic_rank, make_task

    planar = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    arm6 = load_robot(URDF / "arm6_nominal.urdf", "tool")
    ranks = {name: generic_rank(make_task(name), planar) for name in ("xy", "position", "pose")}
    assert ranks == {"xy": 2, "position": 2, "pose": 3}  # x, y (and yaw): 4 joints, no z
    assert generic_rank(make_task("pose"), arm6) == 6
    assert fitting_task(make_task("pose"), planar) == TaskFit("xy") and fitting_task(
        make_task("position"), planar
    ) == TaskFit("xy")
    assert fitting_task(make_task("pose"), arm6) == TaskFit("position")
    # 4 joints >= 3 position coordinates, yet no z: a circle across z is refused before trial 1
    out = tmp_path / "run"
    code = main(["run", "--task", "position", "--normal", "x", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and not out.exists(), err
    assert "position task asks for 3 independent tool motions" in err and "gives only 2 (4 joints)" in err
    assert err.rstrip().endswith("use --task xy")


@pytest.mark.slow
def test_a_stalling_underactuated_run_stops_with_the_reason(tmp_path, capsys):
    """The planar 4-link from its file with the pose task started straight (singular: nothing is
    known before trial 1); half the circle is out of reach and learning cannot win it back."""
    out = tmp_path / "run"
    argv = ["run", "--nominal", str(URDF / "planar_4link_nominal.urdf"), "--ee", "tool", "--task", "pose"]
    argv += ["--start", "0,0,0,0"]  # straight: the default bends it away (tests/test_start.py)
    argv += ["--allow-unreachable"]  # half the circle: refused before trial 1 otherwise
    assert main([*argv, "--out", str(out)]) == 1
    captured = capsys.readouterr()
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "underactuated" and len(manifest["trials"]) == 2
    assert "the pose task asks for 6 independent tool motions" in captured.err
    assert "gives only 3 (4 joints); the xy task fits it" in captured.err  # x, y, yaw; no z


@pytest.mark.slow
def test_a_degenerate_but_consistent_pose_task_still_converges(tmp_path, capsys):
    """The paper's planar arm with the pose task: its out-of-plane coordinates never change. The
    figure-eight's orientation is the start's, which 34 of its 61 samples cannot have at the
    nominal model: refused before trial 1 unless allowed, and then learnt: in 11 trials within the
    trust region between trials (trials 2-3 hold every sample 0.3 rad from the trial before), in
    10 without it."""
    assert main(["run", "--task", "pose", "--out", str(tmp_path / "refused")]) == 2
    assert "34 of 61 reference samples cannot be reached" in capsys.readouterr().err
    for max_step, trials in (("0.3", 11), ("inf", 10)):
        out = tmp_path / f"run_{max_step}"
        assert (
            main(["run", "--task", "pose", "--allow-unreachable", "--max-step", max_step, "--out", str(out)])
            == 0
        )
        manifest = json.loads((out / "run.json").read_text())
        assert manifest["status"] == "converged" and len(manifest["trials"]) == trials


# ---------------------------------------------------------------------------- the zoo
def _robot_table() -> dict[str, dict[str, str]]:
    """The table of the arms ``--robot`` knows (docs/tutorials/own-urdf.md), by name."""
    text = (ROOT / "docs" / "tutorials" / "own-urdf.md").read_text()
    start = text.index("| `--robot` | tool frame |")
    lines = text[start:].split("\n\n")[0].splitlines()
    header = [c.strip().strip("`") for c in lines[0].strip("|").split("|")]
    rows = [[c.strip().strip("`") for c in line.strip("|").split("|")] for line in lines[2:]]
    return {row[0]: dict(zip(header, row, strict=True)) for row in rows}


ZOO = _robot_table()


def test_the_robot_table_lists_every_robot():
    assert sorted(ZOO) == sorted(EXAMPLE_ROBOTS)
    for name, row in ZOO.items():
        robot = load_example_robot(name)
        assert row["tool frame"] == EXAMPLE_ROBOTS[name].ee and int(row["joints"]) == robot.nq
        assert int(row["continuous"]) == len(robot.continuous)
        assert int(row["locked off the chain"]) == len(robot.off_chain)
        assert row["task"] == (EXAMPLE_ROBOTS[name].task or "pose")


def _native_tool_pose(urdf, ee, names, q) -> pin.SE3:
    """The tool pose by Pinocchio on the URDF as written (continuous joints as cos/sin, every joint
    not in ``names`` at zero projected onto its bounds): independent of ilc_pin's loader."""
    model = pin.buildModelFromUrdf(str(urdf), mimic=True)
    data = model.createData()
    q_full = pin.neutral(model)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 1:
            k = jm.idx_q
            q_full[k] = min(max(0.0, model.lowerPositionLimit[k]), model.upperPositionLimit[k])
    for name, value in zip(names, q, strict=True):
        jm = model.joints[model.getJointId(name)]
        if jm.nq == 2:  # continuous: (cos, sin)
            q_full[jm.idx_q : jm.idx_q + 2] = math.cos(value), math.sin(value)
        else:
            q_full[jm.idx_q] = value
    pin.framesForwardKinematics(model, data, q_full)
    return pin.SE3(data.oMf[model.getFrameId(ee, pin.FrameType.BODY)])


def _zoo_run(tmp_path, argv, task):
    out = tmp_path / "run"
    assert main([*argv, "--max-trials", "6", "--out", str(out)]) == 0, "did not converge within 6 trials"
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "converged" and manifest["summary"]["errors"][-1] < 1e-6
    assert sum(t["violations"] for t in manifest["trials"]) == 0
    with (out / "theta_learnt.csv").open() as fh:
        rows = list(csv.reader(fh))
    names, theta = rows[0], np.array(rows[1:], dtype=float)
    with (out / "reference.csv").open() as fh:
        ref = np.array(list(csv.reader(fh))[1:], dtype=float)
    nominal = manifest["robots"]["nominal"]
    assert names == nominal["joints"]
    lo = np.array([-np.inf if v is None else v for v in nominal["lower"]])  # JSON: null for infinite
    hi = np.array([np.inf if v is None else v for v in nominal["upper"]])
    assert np.all(theta >= lo) and np.all(theta <= hi)
    assert np.all(np.abs(np.diff(theta, axis=0)) < 1.0)  # a trajectory a robot can follow: no jumps
    urdf = out / "actual.urdf"
    for q, y in zip(theta[::9], ref[::9], strict=True):  # replayed on the actual URDF
        pose = _native_tool_pose(urdf, nominal["ee"], names, q)
        assert np.linalg.norm(pose.translation - y[:3]) < 2e-6
        if task == "pose":
            target = pin.XYZQUATToSE3(y)
            assert np.linalg.norm(pin.log3(pose.rotation.T @ target.rotation)) < 2e-6
    return manifest


@pytest.mark.parametrize("name", sorted(ZOO))
@pytest.mark.slow
def test_the_zoo_learns_a_5cm_circle_from_the_shell(tmp_path, capsys, name):
    """Each row of the robot table (docs/tutorials/own-urdf.md), run as it says, gives its numbers."""
    row = ZOO[name]
    wear = f"--scale {row['J (scaled)']}=1.02 --offset {row['K (offset)']}=0.003,0,0"
    manifest = _zoo_run(tmp_path, ["run", "--robot", name, "--wear", wear], row["task"])
    assert manifest["reference"]["samples"] == 100 and manifest["resolved"]["radius"] == 0.05
    assert manifest["resolved"]["task"] == row["task"]
    assert len(manifest["trials"]) == int(row["trials"])
    assert manifest["summary"]["errors"][-1] == pytest.approx(float(row["final max error"]), rel=0.05)
    assert sum(t["violations"] for t in manifest["trials"]) == int(row["violations"])
    out = capsys.readouterr().out
    robot = load_example_robot(name)
    if robot.off_chain:  # the settings printout says how many joints were locked, and why
        ee = row["tool frame"]
        assert (
            f"chain:   {robot.nq} joints move {ee!r}; {len(robot.off_chain)} others do not and are locked"
            in out
        )
    if robot.continuous:
        assert f"continuous: {', '.join(robot.continuous)} (unbounded angles [rad]" in out


def test_a_ur3_with_a_continuous_wrist_learns_from_its_file(tmp_path):
    text = (ROBOTS / EXAMPLE_ROBOTS["ur3"].urdf).read_text()
    root = ET.fromstring(text)
    wrist = next(j for j in root.iter("joint") if j.get("name") == "wrist_3_joint")
    wrist.set("type", "continuous")
    wrist.remove(wrist.find("limit"))
    path = tmp_path / "ur3_continuous.urdf"
    path.write_bytes(ET.tostring(root))
    start = ",".join(str(v) for v in EXAMPLE_ROBOTS["ur3"].home)
    argv = ["run", "--nominal", str(path), "--ee", "tool0", "--start", start]
    argv += ["--wear", "--scale elbow_joint=1.02 --offset wrist_3_joint=0.003,0,0"]
    manifest = _zoo_run(tmp_path, argv, "pose")
    k = manifest["robots"]["nominal"]["joints"].index("wrist_3_joint")
    assert manifest["robots"]["nominal"]["lower"][k] is None  # -inf: unbounded (JSON null)


@pytest.mark.slow
def test_a_chain_of_one_joint_solves(tmp_path):
    """Pinocchio hands back a single joint's Jacobian as a (6,) vector; the IK needs (6, 1)."""
    robot = load_robot(
        URDF / "planar_4link_nominal.urdf", "tool", lock={"joint2": 0, "joint3": 0, "joint4": 0}
    )
    assert robot.nq == 1 and robot.placement_and_jacobian(np.zeros(1))[1].shape == (6, 1)
    solver = IKSolver(robot, PlanarTask())
    t = np.linspace(0.1, 1.0, 10)
    path = solver.solve_path(4.0 * np.column_stack([np.cos(t), np.sin(t)]))
    assert path.counts() == {"converged": 10}
    np.testing.assert_allclose(path.theta[:, 0], t, atol=1e-9)
    again = solver.solve_batch(4.0 * np.column_stack([np.cos(t + 0.05), np.sin(t + 0.05)]), path.theta)
    np.testing.assert_allclose(again.theta[:, 0], t + 0.05, atol=1e-9)


@pytest.mark.slow
def test_the_viewer_draws_an_arm_with_continuous_joints_and_a_tree_robot_arm():
    from ilc_pin.viz.geometry import load_visuals

    kinova = load_visuals(load_example_robot("kinova"))
    assert {f"j2s6s200_link_{k}" for k in range(1, 7)} <= {v.link for v in kinova}
    assert {v.kind for v in kinova} == {"mesh"}
    baxter = load_example_robot("baxter_left")
    links = {v.link for v in load_visuals(baxter)}
    assert {"left_upper_shoulder", "left_lower_forearm", "right_upper_shoulder"} <= links  # the whole robot
    assert links <= set(baxter.frame_names)
