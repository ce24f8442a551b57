"""Learning at speed from the shell: the dynamic law by default, on a robot whose servo it does not
model (through --plant-cmd), and calibrate refusing to sell a servo's lag as link lengths."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF
from snapshot import snapshot

from ilc_pin.cli import main

# a robot the law does not model: every joint a first-order lag of 40 ms behind its command, which
# arrives 20 ms late (no servo loop, no dynamics), on the worn arm6; written as a user would
STAND_IN = """
import sys
import numpy as np
from ilc_pin.robot import load_robot
from ilc_pin.task import PositionTask

command, measured, urdf = sys.argv[1:4]
rows = np.loadtxt(command, delimiter=",", skiprows=1)
t, theta = rows[:, 0], rows[:, 1:]
robot = load_robot(urdf, "tool")
fine = np.arange(0.0, t[-1] + 1e-12, 1e-4)
cmd = np.array([np.interp(fine - 0.02, t, theta[:, k]) for k in range(theta.shape[1])]).T
q = np.empty_like(cmd)
q[0] = theta[0]
for i in range(1, len(fine)):
    q[i] = q[i - 1] + (1e-4 / 0.04) * (cmd[i - 1] - q[i - 1])
at = np.array([np.interp(t, fine, q[:, k]) for k in range(q.shape[1])]).T
y = [PositionTask().measure(robot, x) for x in at]
with open(measured, "w") as f:
    for_rows = zip(t, y)
    f.write("t,x,y,z\\n" + "".join(f"{float(a)!r},{float(p[0])!r},{float(p[1])!r},{float(p[2])!r}\\n"
                                     for a, p in for_rows))
"""


@pytest.mark.slow
def test_a_robot_we_did_not_model_converges_with_the_default_settings(tmp_path, capsys):
    """The default law of a timed run, no tuning flag, a robot that is not a PD servo: the error
    falls from tens of millimetres to below 0.1 mm, no trial more than 10 % above the one before."""
    script = tmp_path / "stand_in.py"
    script.write_text(STAND_IN)
    out = tmp_path / "run"
    plant = f"{sys.executable} {script} {{command}} {{measured}} {URDF / 'arm6_worn.urdf'}"
    argv = ["run", "--nominal", str(URDF / "arm6_nominal.urdf"), "--task", "position", "--duration", "1"]
    code = main([*argv, "--tol", "1e-4", "--max-trials", "8", "--out", str(out), "--plant-cmd", plant])
    printed = capsys.readouterr().out
    assert code == 0, printed
    manifest = json.loads((out / "run.json").read_text())
    errors = [t["norms"]["max"] for t in manifest["trials"]]
    assert errors[0] > 0.02 and errors[-1] < 1e-4 and len(errors) <= 8
    assert all(b <= 1.1 * a for a, b in zip(errors, errors[1:], strict=False))
    assert manifest["resolved"]["law"] == "dynamic"
    assert "predicted [mm] ratio pred/meas" in printed


def _timed_panda(tmp_path: Path, name: str, servo: bool) -> Path:
    out = tmp_path / name
    argv = ["run", "--robot", "panda", "--task", "position", "--duration", "0.8", "--max-trials", "2"]
    argv += ["--wear", "--scale panda_joint3=1.02 --offset panda_joint5=0,0.003,0", "--out", str(out)]
    assert main(argv + (["--servo", "5,0.7,0.01"] if servo else [])) in (0, 1)
    return out


def test_calibrate_refuses_a_lagging_run_and_calibrates_a_timed_run_that_reaches_its_commands(
    tmp_path, capsys
):
    lagging = _timed_panda(tmp_path, "lagging", servo=True)
    capsys.readouterr()
    before = snapshot(tmp_path)
    code = main(["calibrate", str(lagging), "-o", str(tmp_path / "cal.urdf")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "lags its commands" in err and "no calibration from them tells link lengths apart" in err
    assert "calibrate from a slow trial" in err
    assert snapshot(tmp_path) == before  # nothing written
    steady = _timed_panda(tmp_path, "steady", servo=False)
    truth = tmp_path / "truth.urdf"
    from ilc_pin.robots import example_robot_dir

    panda = example_robot_dir() / "panda_description/urdf/panda.urdf"
    assert (
        main(
            [
                "wear",
                str(panda),
                "-o",
                str(truth),
                "--scale",
                "panda_joint3=1.02",
                "--offset",
                "panda_joint5=0,0.003,0",
            ]
        )
        == 0
    )
    capsys.readouterr()
    report = tmp_path / "cal.json"
    assert (
        main(
            [
                "calibrate",
                str(steady),
                "-o",
                str(tmp_path / "cal.urdf"),
                "--truth",
                str(truth),
                "--json",
                str(report),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "a timed run whose robot reaches its commands: calibrated as a quasi-static one" in printed
    errors = json.loads(report.read_text())["tool_error"]
    assert errors["calibrated"]["rms"] < 1e-6 < errors["nominal"]["rms"]
    np.testing.assert_array_less(0, errors["nominal"]["max"])
