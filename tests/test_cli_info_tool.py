"""``ilc-pin info`` says where the tool is at the start posture ``ilc-pin run`` takes (to write a
reference around it) and at the URDF's zero: the printed pose is Pinocchio's forward kinematics
of the URDF at the printed joints, and those joints are the run's start."""

from __future__ import annotations

import json
import re
import tempfile

import numpy as np
import pinocchio as pin
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.robots import EXAMPLE_ROBOTS, load_example_robot
from ilc_pin.runs.session import RunSession
from ilc_pin.runs.settings import merge, normalise

LINE = re.compile(
    r"^tool '(\S+)' at (the start of 'ilc-pin run' \((.*?): |the URDF's zero \()([-\d., e]+)\): "
    r"xyz (\S+) (\S+) (\S+) m, quaternion x y z w (\S+) (\S+) (\S+) (\S+)$"
)


def _poses(out: str) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(frame, q, x y z qx qy qz qw)`` of each tool line."""
    found = []
    for line in out.splitlines():
        m = LINE.match(line)
        if m:
            q = np.array([float(v) for v in m.group(4).split(",")])
            found.append((m.group(1), q, np.array([float(v) for v in m.groups()[4:]])))
    return found


def _fk(urdf: str, frame: str, q: np.ndarray) -> np.ndarray:
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return pin.SE3ToXYZQUAT(data.oMf[model.getFrameId(frame)])


def _check(out: str, urdf: str, start: np.ndarray) -> None:
    (frame, q0, at_start), (frame_z, qz, at_zero) = _poses(out)
    np.testing.assert_allclose(q0, start, atol=5e-4)  # printed to 4 digits
    np.testing.assert_array_equal(qz, np.zeros_like(start))
    for q, pose in ((start, at_start), (qz, at_zero)):
        want = _fk(urdf, frame, q)
        want[3:] *= np.sign(want[3:] @ pose[3:])  # q and -q: the same rotation
        np.testing.assert_allclose(pose, want, atol=6e-5)


def test_info_gives_the_tool_pose_at_the_ur5_home_posture_and_at_zero(capsys):
    assert main(["info", "--robot", "ur5"]) == 0
    out = capsys.readouterr().out
    assert "(ur5 home posture: " in out
    _check(out, str(load_example_robot("ur5").urdf_path), np.array(EXAMPLE_ROBOTS["ur5"].home))
    assert main(["info", "--robot", "ur5", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    want = _fk(str(load_example_robot("ur5").urdf_path), "tool0", np.array(EXAMPLE_ROBOTS["ur5"].home))
    np.testing.assert_allclose(info["tool_at_start"]["xyz"], want[:3], atol=1e-12)


def test_info_gives_the_tool_pose_at_the_start_run_takes_for_a_urdf(capsys):
    urdf = str(URDF / "arm6_nominal.urdf")
    assert main(["info", urdf]) == 0
    out = capsys.readouterr().out
    with tempfile.TemporaryDirectory() as tmp:
        settings = merge({"nominal": normalise("nominal", urdf)})
        start = RunSession.open(settings, tmp).experiment.start
    _check(out, urdf, start)
