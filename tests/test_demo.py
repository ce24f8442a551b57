"""``ilc-pin demo`` (what ./scripts/demo runs): live viewer URL, per-trial table, replay and plots,
and a clean exit without a terminal. The outputs are checked by content against the demo's run,
recomputed here with the settings it prints (bundled arms, figure-eight, gamma 0.9, Eq. 23)."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
from run_outputs import capture_plots, check_plots, check_replay
from snapshot import refused
from test_viz import our_servers

from ilc_pin.bundled import bundled_urdf
from ilc_pin.cli import main
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight


@pytest.mark.slow
def test_demo_prints_the_url_and_table_and_writes_the_replay_and_plots_of_its_trials(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.setattr("sys.stdin", io.StringIO())  # not a terminal: must not wait for Enter
    drawn = capture_plots(monkeypatch)
    code = main(["demo", "--out", str(tmp_path / "demo"), "--max-trials", "2"])
    out = capsys.readouterr().out
    assert code == 1  # two trials do not reach tol 1e-8: "finished without success"
    assert re.search(r"live viewer: http://127\.0\.0\.1:\d+/static/", out), out
    assert our_servers() == [], "the viewer's server must be stopped"

    task, reference = PlanarTask(), figure_eight()
    nominal = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    worn = load_robot(bundled_urdf("planar_4link_worn"), "tool")
    result = run_ilc(
        IKSolver(nominal, task), KinematicPlant(worn, task), reference, 0.9, tol=1e-8, max_trials=2
    )
    trials = result.trials
    assert len(trials) == 2 and any(t.active_mask.any() for t in trials)  # the limits are hit

    # the table: one row per trial, with that trial's numbers in mm: the largest and the rms
    # distance of the tool from the reference, Table 1's mean L1 norm
    assert "trial   gamma   max [mm]   rms [mm] mean L1 [mm] active viol  IK status" in out
    rows = re.findall(r"^ +(\d+) +(\S+) +(\S+) +(\S+) +(\S+) +(\d+) +(\d+)  ", out, re.M)
    assert [int(r[0]) for r in rows] == [t.index for t in trials]
    for row, t in zip(rows, trials, strict=True):
        gamma = "-" if np.all(np.isnan(t.gamma)) else f"{np.mean(t.gamma):.3g}"
        distance = np.linalg.norm(t.y - reference, axis=1)  # [m]
        mm = [1e3 * distance.max(), 1e3 * np.sqrt(np.mean(distance**2)), 1e3 * t.norms["table1"]]
        assert row[1] == gamma and row[5:] == (str(t.active_bounds), str(t.violations)), row
        np.testing.assert_allclose([float(v) for v in row[2:5]], mm, rtol=5e-4)
        assert all(len(v.replace(".", "").lstrip("0")) == 4 for v in row[2:5]), row  # 4 digits
    assert f"{result.status}: {result.reason}; limit violations: {result.violations}" in out

    html = tmp_path / "demo" / "replay.html"
    assert f"open {html.resolve().as_uri()}" in out
    check_replay(html, worn, task, reference, trials, nominal=nominal)
    check_plots(drawn, tmp_path / "demo" / "plots", trials, reference, task, worn)


def test_demo_bad_settings_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for argv, fragment in (
        (["--max-trials", "0"], "--max-trials"),
        (["--tol", "nan"], "--tol"),
        (["--gamma", "-1"], "gain"),
        (["--viz-url", "http://localhost:7000"], "zmq URL"),
    ):
        refused(
            ["demo", "--out", str(tmp_path / "demo"), *argv],
            capsys,
            tmp_path,
            fragment,
            start="ilc-pin: error: ",
        )
