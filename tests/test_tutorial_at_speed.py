"""docs/tutorials/at-speed.md, run: a too fast reference refused with the shortest duration, Eq. 14
stalling on a robot that lags, the dynamic law converging to its floor with its predictions beside
the measured errors, calibrate refusing the run; the page's numbers are what they compute."""

from __future__ import annotations

import re
import shlex

import pytest
from mdpage import Page

from ilc_pin.cli import main

PAGE = Page("docs/tutorials/at-speed.md")
WEAR = (
    "--scale panda_joint3=1.02 --offset panda_joint5=0,0.003,0 "
    + " ".join(f"--mass-scale panda_link{k}=1.1" for k in range(1, 8))
    + " --mass-scale panda_hand=1.1"
)
COMMANDS = [
    "ilc-pin run --robot panda --task position --duration 0.35 --out runs/too-fast",
    "ilc-pin run --robot panda --task position --duration 0.8 --servo 5,0.7,0.01 --law paper --max-trials 4 "
    f'--wear "{WEAR}" --out runs/eq14',
    "ilc-pin run --robot panda --task position --duration 0.8 --servo 5,0.7,0.01 "
    f'--wear "{WEAR}" --out runs/at-speed',
    "ilc-pin calibrate runs/at-speed -o calibrated.urdf",
]


def test_every_command_of_the_page_is_run_here():
    assert PAGE.commands() == COMMANDS


def _run(command: str, capsys) -> tuple[int, str, str]:
    code = main(shlex.split(command)[1:])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _rows(text: str) -> list[list[str]]:
    """The trial rows of a table: the cells of every line starting with a trial number."""
    return [line.split() for line in text.splitlines() if re.match(r"^\s+\d+\s", line)]


def _same_rows(shown: str, printed: str) -> None:
    """Every trial row the page shows is the printed one: text cells equal, numbers to 1e-3."""
    want, got = _rows(shown), _rows(printed)
    assert len(want) == len(got) and want
    for a, b in zip(want, got, strict=True):
        assert len(a) == len(b), (a, b)
        for x, y in zip(a, b, strict=True):
            numbers = re.fullmatch(r"([\d.e+-]+)/([\d.e+-]+)", x), re.fullmatch(r"([\d.e+-]+)/([\d.e+-]+)", y)
            if all(numbers):
                for u, v in zip(numbers[0].groups(), numbers[1].groups(), strict=True):
                    assert float(u) == pytest.approx(float(v), rel=1e-3), (a, b)
            elif re.fullmatch(r"[\d.e+-]+", x) and x not in ("-",):
                assert float(x) == pytest.approx(float(y), rel=1e-3), (a, b)
            else:
                assert x == y, (a, b)


@pytest.mark.slow
def test_the_page_at_speed(checkout, capsys):
    code, _, err = _run(COMMANDS[0], capsys)
    assert code == 2 and err.strip() == PAGE.output_after(COMMANDS[0].split(" --out")[0]).strip()
    assert not (checkout / "runs" / "too-fast").exists()

    code, out, _ = _run(COMMANDS[1], capsys)
    assert code == 1
    _same_rows(PAGE.output_after("--law paper --max-trials 4"), out)
    eq14 = [float(r[2]) for r in _rows(out)]
    flat = PAGE.flat("A robot that lags")
    assert f"Trial 1 misses by {eq14[0]:.1f} mm" in flat and eq14[-1] > 0.2 * eq14[0]

    code, out, _ = _run(COMMANDS[2], capsys)
    assert code == 1
    shown = PAGE.output_after("--out runs/at-speed")
    _same_rows(shown, out)
    assert shown.splitlines()[-1] in out  # the plateau line
    errors = [float(r[2]) for r in _rows(out)]
    assert all(b <= a for a, b in zip(errors, errors[1:], strict=False))  # never above the trial before
    flat = PAGE.flat("Learning at speed")
    said = f"From {errors[0]:.1f} mm to {errors[1]:.2f} mm in one correction, {errors[2]:.3f} mm in two"
    assert said in flat
    ratio = float(_rows(out)[2][-2].split("/")[1])
    assert f"shrink {round(1 / ratio)}-fold" in flat
    assert all(int(r[6]) == 0 for r in _rows(out))  # viol

    code, _, err = _run(COMMANDS[3], capsys)
    assert code == 2 and err.strip() == PAGE.output_after(COMMANDS[3]).strip()
    assert not (checkout / "calibrated.urdf").exists()
