"""docs/tutorials/real-robot.md, run: the manual loop and the --plant-cmd loop with the stand-in
robot print what the page shows, and the page's numbers are what they compute."""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import URDF
from mdpage import PLACEHOLDER, Page, cli, in_order

PAGE = Page("docs/tutorials/real-robot.md")
STAND_IN = (
    "'ilc-pin sim-robot {command} {measured} --urdf urdf/arm6_worn.urdf --ee tool --zero-offset joint2=0.001 "
    "--noise 2e-5 --seed 1'"
)
BY_HAND = [
    "ilc-pin run --nominal urdf/arm6_nominal.urdf --plant manual --tol 2e-4 --out runs/bench",
    "ilc-pin sim-robot runs/bench/commands/trial_0001.csv measured.csv --urdf urdf/arm6_worn.urdf --ee tool "
    "--zero-offset joint2=0.001 --noise 2e-5 --seed 1",
    "ilc-pin record runs/bench measured.csv",
    "ilc-pin status runs/bench",
]
WITH_A_COMMAND = [
    f"ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 2e-4 --out runs/arm --plant-cmd {STAND_IN}",
    f"ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 1e-6 --out runs/floor --plant-cmd {STAND_IN}",
    "ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 1e-6 --gamma-schedule 1,0.5,0.25 --out runs/schedule "
    f"--plant-cmd {STAND_IN}",
]


def test_every_command_of_the_page_is_run_here():
    assert PAGE.commands() == BY_HAND + WITH_A_COMMAND


def replayed(run) -> tuple[float, float]:
    """RMS and max [m] over the samples of the tool position error of the learnt joints on the
    stand-in without noise (the worn arm6, joint2 turned by its 1 mrad encoder offset)."""
    from ilc_pin.robot import load_robot
    from ilc_pin.runs.measurements import read_command
    from ilc_pin.task import PoseTask

    worn = load_robot(URDF / "arm6_worn.urdf", "tool")
    learnt = run / "theta_learnt.csv"  # a converged run's; a run stopped on its plateau names its own
    theta = read_command(learnt if learnt.is_file() else run / "theta_not_converged.csv", worn.joint_names)
    theta[:, worn.joint_names.index("joint2")] += 0.001
    ref = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    d = np.array(
        [np.linalg.norm(PoseTask().measure(worn, q)[:3] - r[:3]) for q, r in zip(theta, ref, strict=True)]
    )
    return float(np.sqrt(np.mean(d**2))), float(d.max())


def test_on_a_real_robot_by_hand(stand_in, capsys):
    codes = []
    for command in BY_HAND:
        code, out = cli(command, capsys)
        codes.append(code)
    assert codes == [0, 0, 0, 0]
    shown = PAGE.output_after(BY_HAND[-1])
    assert out.replace(str(stand_in), PLACEHOLDER).splitlines() == shown.splitlines()
    assert f"default 5 % of the chain's length, {_plausible_mm():.1f} mm on arm6" in PAGE.flat()


def _plausible_mm() -> float:
    from ilc_pin.robot import load_robot
    from ilc_pin.runs.external import chain_length

    return 50.0 * chain_length(load_robot(URDF / "arm6_nominal.urdf", "tool"))


@pytest.mark.slow
def test_on_a_real_robot_with_a_command(stand_in, capsys):
    text = PAGE.flat()
    code, out = cli(WITH_A_COMMAND[0], capsys)
    assert code == 0
    assert in_order(PAGE.output_after(WITH_A_COMMAND[0]), out), out
    _, worst = replayed(stand_in / "runs" / "arm")
    assert f"within {1e3 * worst:.3f} mm of the circle" in text and worst < 1.5e-4  # target 0.15 mm
    figures = {}
    for name, command in (("floor", WITH_A_COMMAND[1]), ("schedule", WITH_A_COMMAND[2])):
        code, out = cli(command, capsys)
        assert code == 1 and "plateau: no improvement beyond the noise over the last 3 trials" in out
        run = stand_in / "runs" / name
        trials = len(list((run / "trials").glob("trial_*.json")))
        noise = re.search(r"noise level about (\S+) per coordinate", out).group(1)
        figures[name] = (trials, noise, *(1e3 * v for v in replayed(run)))
    (f, s) = figures["floor"], figures["schedule"]
    assert f"after {f[0]} and {s[0]} trials, estimating the noise at {f[1]} and {s[1]}" in text
    assert (
        f"{f[2]:.3f} mm rms ({f[3]:.3f} max) off the circle at gain 1 and {s[2]:.3f} mm rms ({s[3]:.3f} max)"
        in (text)
    )
    assert s[2] < 0.7 * f[2]  # the schedule lowers the arm's floor
