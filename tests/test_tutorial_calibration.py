"""docs/tutorials/calibration.md, run: calibrate prints what the page says, and calibrating first
from one noisy sweep of the stand-in robot makes the circle converge in 1 trial."""

from __future__ import annotations

import re

import pytest
from mdpage import Page, cli
from test_tutorial_real_robot import PAGE as REAL_ROBOT
from test_tutorial_real_robot import WITH_A_COMMAND, replayed

PAGE = Page("docs/tutorials/calibration.md")
STAND_IN = (
    "'ilc-pin sim-robot {command} {measured} --urdf urdf/arm6_worn.urdf --ee tool --zero-offset joint2=0.001 "
    "--noise 2e-5 --seed "
)
FROM_ONE_RUN = [
    "ilc-pin run --actual urdf/arm6_worn.urdf --nominal urdf/arm6_nominal.urdf --out runs/cal",
    "ilc-pin calibrate runs/cal -o arm6_calibrated.urdf --truth urdf/arm6_worn.urdf",
]
CALIBRATE_FIRST = [
    "ilc-pin run --nominal urdf/arm6_nominal.urdf --reference sweep --max-trials 1 --out runs/sweep "
    f"--plant-cmd {STAND_IN}3'",
    "ilc-pin wear urdf/arm6_worn.urdf --zero-offset joint2=0.001 -o arm6_true.urdf",
    "ilc-pin calibrate runs/sweep -o arm6_calibrated.urdf --truth arm6_true.urdf",
    f"ilc-pin run --nominal arm6_calibrated.urdf --tol 2e-4 --out runs/calibrated --plant-cmd {STAND_IN}1'",
]


def test_every_command_of_the_page_is_run_here():
    assert PAGE.commands() == FROM_ONE_RUN + CALIBRATE_FIRST


def test_the_calibration_commands_print_what_the_page_says(checkout, capsys):
    section = PAGE.section("From one run")
    code, _ = cli(FROM_ONE_RUN[0], capsys)
    assert code == 0
    code, out = cli(FROM_ONE_RUN[1], capsys)
    assert code == 0
    found = re.search(r"(\d+) of (\d+) parameter directions determined", out)
    assert f"({found.group(1)} of {found.group(2)} directions;" in section
    assert "valid near the recorded trajectory; record a wider one for a full calibration" in out
    # the answer first: the lines the page quotes, right after what is calibrated
    answer = out.splitlines()[
        1 : out.splitlines().index(
            "joint                    param    nominal   estimate     change   std err  determined      truth"
        )
    ]
    assert answer[0] == "changed beyond its uncertainty (3 standard errors):"
    flat = PAGE.flat("From one run")
    for quoted in re.findall(r"`(joint\d [^`]*mm)`", flat):
        assert any(line.startswith(f"  {quoted}") for line in answer), (quoted, answer)
    assert len(re.findall(r"`(joint\d [^`]*mm)`", flat)) == 3
    error = re.search(r"nominal rms ([\d.]+) mm .* calibrated rms ([\d.]+) mm", out)
    nominal, calibrated = float(error.group(1)), float(error.group(2))
    assert f"{nominal:.1f} mm -> {calibrated:.3f} mm" in section
    assert (checkout / "arm6_calibrated.urdf").exists()


@pytest.mark.slow
def test_calibrate_first_then_fewer_trials(stand_in, capsys):
    section = PAGE.flat("Calibrate first: fewer trials")
    code, _ = cli(CALIBRATE_FIRST[0], capsys)
    assert code == 1  # the trial cap of 1: one trial to calibrate from
    assert len(list((stand_in / "runs" / "sweep" / "trials").glob("trial_*.json"))) == 1
    assert cli(CALIBRATE_FIRST[1], capsys)[0] == 0
    code, out = cli(CALIBRATE_FIRST[2], capsys)
    assert code == 0
    m = re.search(r"nominal rms ([\d.]+) mm .*calibrated rms ([\d.]+) mm", out)
    nominal, calibrated = float(m.group(1)), float(m.group(2))
    assert calibrated < 0.02 * nominal  # the target: within 2 % of the nominal's error
    assert (
        f"within {m.group(2)} mm rms of the stand-in on 200 random in-limit configurations, against the "
        f"nominal's {m.group(1)} mm ({100 * calibrated / nominal:.2f} %; target 2 %)"
    ) in section
    code, out = cli(CALIBRATE_FIRST[3], capsys)
    assert code == 0 and re.search(r"^converged: .* at trial 1;", out, re.MULTILINE)
    shown = REAL_ROBOT.output_after(WITH_A_COMMAND[0])  # the same circle without calibrating first
    assert "at trial 3;" in shown and "converges in 1 trial instead of 3" in section
    _, worst = replayed(stand_in / "runs" / "calibrated")
    assert f"(replayed without noise: {1e3 * worst:.3f} mm)" in section
