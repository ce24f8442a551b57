"""``ilc-pin`` itself: help, version, usage errors, one-line errors, exit codes."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ilc_pin import __version__
from ilc_pin.cli import COMMANDS, build_parser, main


def test_every_command_is_registered_with_help():
    parser = build_parser()
    text = parser.format_help()
    for name in COMMANDS:
        assert name in text


def test_version(capsys):
    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out


def test_no_command_and_unknown_command_exit_2(capsys):
    assert main([]) == 2
    assert main(["fly"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "invalid choice" in err


def test_unwritable_out_is_one_line_and_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert main(["reproduce", "--out", str(blocker / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ilc-pin: error:") and "\n" not in err and "Traceback" not in err


def test_console_script_module_runs():
    out = subprocess.run(
        [sys.executable, "-m", "ilc_pin.cli", "--help"], capture_output=True, text=True, check=False
    )
    assert out.returncode == 0 and "reproduce" in out.stdout


@pytest.mark.parametrize("argv", [["demo", "--max-trials", "x"], ["demo", "--gamma", "-1"]])
def test_bad_demo_arguments(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1
