"""``--robot NAME`` (an example-robot-data arm) wherever a command takes a robot description:
``wear``, ``sim-robot``, ``sim-campaign``, ``calibrate``'s campaign form. Each gives what the
same command gives with the arm's URDF path (byte for byte), or, for ``sim-robot``, Pinocchio's
forward kinematics of that URDF; giving both or neither is one line, exit 2, nothing written."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ilc_pin.cli import main
from ilc_pin.robots import EXAMPLE_ROBOTS, load_example_robot
from ilc_pin.runs.directory import csv_text


@pytest.fixture(scope="module")
def ur5_urdf() -> str:
    return str(load_example_robot("ur5").urdf_path)


def _refused(argv: list[str], capsys, fragment: str, written) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ilc-pin: error: ") and fragment in err and "\n" not in err
    assert not written.exists()


def test_wear_takes_robot(ur5_urdf, tmp_path, capsys):
    wear = ["--offset", "wrist_1_joint=0,0,0.003", "--zero-offset", "wrist_2_joint=0.002"]
    assert main(["wear", "--robot", "ur5", "-o", str(tmp_path / "a.urdf"), *wear]) == 0
    assert "found with --robot ur5 as the nominal" in capsys.readouterr().out
    assert main(["wear", ur5_urdf, "-o", str(tmp_path / "b.urdf"), *wear]) == 0
    assert (tmp_path / "a.urdf").read_bytes() == (tmp_path / "b.urdf").read_bytes()
    _refused(
        ["wear", ur5_urdf, "--robot", "ur5", "-o", str(tmp_path / "c.urdf"), *wear],
        capsys,
        "--robot",
        tmp_path / "c.urdf",
    )
    _refused(["wear", "-o", str(tmp_path / "c.urdf"), *wear], capsys, "NOMINAL.urdf", tmp_path / "c.urdf")
    _refused(
        ["wear", "--robot", "ur7", "-o", str(tmp_path / "c.urdf"), *wear],
        capsys,
        "panda",
        tmp_path / "c.urdf",
    )


def test_sim_robot_takes_robot_and_measures_its_tool_frame(ur5_urdf, tmp_path, capsys):
    home = np.array(EXAMPLE_ROBOTS["ur5"].home)
    theta = home + 0.1 * np.sin(np.arange(5))[:, None] * np.ones(6)  # (5, 6)
    names = [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    ]
    command = tmp_path / "trial_0001.csv"
    command.write_text(csv_text(names, theta))
    measured = tmp_path / "m.csv"
    argv = [
        "sim-robot",
        str(command),
        str(measured),
        "--robot",
        "ur5",
        "--zero-offset",
        "wrist_2_joint=0.002",
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith(
        f"wrote {measured}: 5 of 5 samples of 'tool0' (pose) measured on ur5, encoder offsets "
    )
    model = pin.buildModelFromUrdf(ur5_urdf)
    data, frame = model.createData(), model.getFrameId("tool0", pin.FrameType.BODY)
    y = np.loadtxt(measured, delimiter=",", skiprows=1)
    for q, sample in zip(theta, y, strict=True):
        q = q.copy()
        q[4] += 0.002  # the encoder offset: the joint turns to the command plus it
        pin.framesForwardKinematics(model, data, q)
        want = pin.SE3ToXYZQUAT(data.oMf[frame])
        want[3:] *= np.sign(want[3:] @ sample[3:])  # q and -q: the same rotation
        np.testing.assert_allclose(sample, want, atol=1e-12)
    _refused([*argv, "--urdf", ur5_urdf], capsys, "--robot", tmp_path / "nothing")
    _refused(argv[:3] + ["--urdf", ur5_urdf], capsys, "--ee FRAME", tmp_path / "nothing")


def test_sim_campaign_and_calibrate_take_robot(ur5_urdf, tmp_path, capsys):
    common = ["--markers-on", "wrist_3_link", "--postures", "12", "--seed", "3"]
    assert main(["sim-campaign", "--robot", "ur5", *common, "-o", str(tmp_path / "a.csv")]) == 0
    assert main(["sim-campaign", "--actual", ur5_urdf, *common, "-o", str(tmp_path / "b.csv")]) == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    _refused(
        ["sim-campaign", *common, "-o", str(tmp_path / "c.csv")], capsys, "--robot NAME", tmp_path / "c.csv"
    )
    capsys.readouterr()
    data = ["--data", str(tmp_path / "a.csv"), "--markers-on", "wrist_3_link"]
    assert main(["calibrate", "--robot", "ur5", *data, "-o", str(tmp_path / "a.urdf")]) == 0
    by_name = capsys.readouterr().out
    assert main(["calibrate", "--nominal", ur5_urdf, *data, "-o", str(tmp_path / "b.urdf")]) == 0
    by_path = capsys.readouterr().out
    assert by_name.replace("a.urdf", "b.urdf") == by_path
    assert (tmp_path / "a.urdf").read_bytes() == (tmp_path / "b.urdf").read_bytes()
    both = ["calibrate", "--robot", "ur5", "--nominal", ur5_urdf, *data, "-o", str(tmp_path / "c.urdf")]
    _refused(both, capsys, "--robot NAME", tmp_path / "c.urdf")
