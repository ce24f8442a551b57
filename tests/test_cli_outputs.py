"""``ilc-pin run --html FILE --plots DIR``: the replay and the plots hold the run's trials, as
stored in its run directory (every trial, the resumed ones included), not just some files."""

from __future__ import annotations

import numpy as np
import pytest
from run_outputs import PLOTS, capture_plots, check_plots, check_replay

from ilc_pin.bundled import bundled_urdf
from ilc_pin.cli import main
from ilc_pin.robot import load_robot
from ilc_pin.runs.directory import RunDirectory
from ilc_pin.task import PlanarTask

NOMINAL = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
WORN = load_robot(bundled_urdf("planar_4link_worn"), "tool")


def _check_outputs(run, html, plot_dir, drawn, out) -> None:
    trials = RunDirectory.open(run).trials()
    reference = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    assert f"replay:  {html}" in out and f"plots:   {', '.join(str(plot_dir / n) for n in PLOTS)}" in out
    check_replay(html, WORN, PlanarTask(), reference, trials, nominal=NOMINAL)
    check_plots(drawn, plot_dir, trials, reference, PlanarTask(), WORN)


@pytest.mark.slow
def test_html_and_plots_hold_the_trials_of_the_run_directory(tmp_path, capsys, monkeypatch):
    drawn = capture_plots(monkeypatch)
    run, html, plot_dir = tmp_path / "r", tmp_path / "replay.html", tmp_path / "p"
    extras = ["--html", str(html), "--plots", str(plot_dir)]
    assert main(["run", "--max-trials", "2", "--out", str(run), *extras]) == 1  # not converged in 2
    _check_outputs(run, html, plot_dir, drawn, capsys.readouterr().out)
    assert len(RunDirectory.open(run).trials()) == 2

    # resumed for one more trial: the files are rewritten with all three trials
    drawn.clear()
    assert main(["run", "--resume", str(run), "--max-trials", "3", *extras]) == 1
    _check_outputs(run, html, plot_dir, drawn, capsys.readouterr().out)
    assert [t.index for t in RunDirectory.open(run).trials()] == [1, 2, 3]
