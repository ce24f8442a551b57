"""``ilc-pin`` itself: help, version, usage errors, one-line errors, exit codes."""

from __future__ import annotations

import subprocess
import sys

import pytest
from snapshot import one_error_line, refused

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


def test_no_command_and_unknown_command_exit_2_with_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    refused([], capsys, tmp_path, "the following arguments are required: COMMAND", start="ilc-pin: error:")
    err = refused(["fly"], capsys, tmp_path, "invalid choice: 'fly'", start="ilc-pin: error:")
    one_error_line(err, *(f"'{name}'" for name in COMMANDS))  # the valid names listed


def test_unwritable_out_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    refused(
        ["reproduce", "--out", str(blocker / "out")], capsys, tmp_path, "file.txt", start="ilc-pin: error:"
    )


def test_console_script_module_runs():
    out = subprocess.run(
        [sys.executable, "-m", "ilc_pin.cli", "--help"], capture_output=True, text=True, check=False
    )
    assert out.returncode == 0 and "reproduce" in out.stdout


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["demo", "--max-trials", "x"], "argument --max-trials: invalid int value: 'x'"),
        (["demo", "--gamma", "-1"], "invalid learning gain -1.0"),
    ],
)
def test_bad_demo_arguments_are_one_line_and_write_nothing(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the demo's default --out is out/demo, here
    refused(argv, capsys, tmp_path, needle)
    assert not (tmp_path / "out").exists()
