"""``ilc-pin demo`` (what ./scripts/demo runs): live viewer URL, per-trial table, replay and plots,
and a clean exit without a terminal."""

from __future__ import annotations

import io
import re

from test_viz import our_servers

from ilc_pin.cli import main


def test_demo_prints_the_url_writes_replay_and_plots_and_exits(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO())  # not a terminal: must not wait for Enter
    code = main(["demo", "--out", str(tmp_path / "demo"), "--max-trials", "2"])
    out = capsys.readouterr().out
    assert code == 1  # two trials do not reach tol 1e-8: "finished without success"
    assert re.search(r"live viewer: http://127\.0\.0\.1:\d+/static/", out), out
    assert re.search(r"^\s+1\s+-\s+4\.\d+e-02", out, re.M) and re.search(r"^\s+2\s+0\.9\s", out, re.M)
    assert "trial_cap" in out
    html = tmp_path / "demo" / "replay.html"
    assert html.stat().st_size > 100_000 and f"open {html.resolve().as_uri()}" in out
    for name in ("errors.png", "paths.png", "joints.png"):
        assert (tmp_path / "demo" / "plots" / name).stat().st_size > 1000
    assert our_servers() == [], "the viewer's server must be stopped"


def test_demo_bad_settings_exit_2_with_one_line(tmp_path, capsys):
    for argv, fragment in (
        (["--max-trials", "0"], "--max-trials"),
        (["--tol", "nan"], "--tol"),
        (["--gamma", "-1"], "gain"),
        (["--viz-url", "http://localhost:7000"], "zmq URL"),
    ):
        assert main(["demo", "--out", str(tmp_path), *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("ilc-pin: error: ") and fragment in err and "\n" not in err
