"""``ilc-pin info``: joints, limits, frames and link lengths of a URDF."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.robot import load_robot


def _info(capsys, *argv) -> dict:
    assert main(["info", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_arm6_facts_match_the_model(capsys):
    info = _info(capsys, str(URDF / "arm6_nominal.urdf"))
    robot = load_robot(URDF / "arm6_nominal.urdf")
    assert info["dof"] == 6 and info["ee"] == "tool"
    assert [j["name"] for j in info["joints"]] == robot.joint_names
    assert {j["type"] for j in info["joints"]} == {"revolute"}
    np.testing.assert_array_equal([j["lower"] for j in info["joints"]], robot.lower)
    np.testing.assert_array_equal([j["upper"] for j in info["joints"]], robot.upper)
    assert [f["name"] for f in info["frames"]] == robot.frame_names
    assert info["fixed_joints"] == ["tool_joint"]
    # the chain's lengths are the joint origins: 0.1 + 0.2 + upper arm 0.45 + forearm 0.4 + 0.08 + tool 0.1
    assert [c["joint"] for c in info["chain"]] == [*robot.joint_names, "tool_joint"]
    assert info["reach"] == pytest.approx(1.33)
    # and the tool really is that far from the base with the arm upright
    assert np.linalg.norm(robot.placement(np.zeros(6)).translation) == pytest.approx(info["reach"])
    axes = {tuple(j["axis"]) for j in info["joints"]}
    assert len(axes) >= 2  # not all parallel


def test_text_output_lists_frames_and_lengths(capsys):
    assert main(["info", str(URDF / "planar_4link_worn.urdf")]) == 0
    out = capsys.readouterr().out
    assert "4 DoF" in out and "frames (--ee candidates):" in out and "tool" in out
    assert "length 1.2500 m" in out  # the worn second link of Example 2


def test_example_robot_with_locked_fingers(capsys):
    info = _info(capsys, "--robot", "panda")
    assert info["dof"] == 7 and info["ee"] == "panda_hand_tcp"
    assert set(info["locked"]) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert info["chain"][-1]["joint"] == "panda_hand_tcp_joint"


def test_chain_stops_at_a_chosen_frame(capsys):
    info = _info(capsys, str(URDF / "arm6_nominal.urdf"), "--ee", "link3")
    assert [c["joint"] for c in info["chain"]] == ["joint1", "joint2", "joint3"]


@pytest.mark.parametrize(
    "argv",
    [
        ["info"],
        ["info", "missing.urdf"],
        ["info", "--robot", "nao"],
        ["info", str(URDF / "arm6_nominal.urdf"), "--ee", "x"],
    ],
)
def test_bad_info_input_exits_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ilc-pin: error:") and "Traceback" not in err
