"""``ilc-pin run --html FILE --plots DIR``: the replay and the plots hold the run's trials, as
stored in its run directory (every trial, the resumed ones included), not just some files."""

from __future__ import annotations

import re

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


def _tree(path) -> dict:
    """Every file under ``path`` -> its bytes."""
    return {p.relative_to(path): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def test_replay_writes_the_page_of_a_simulated_run_and_of_a_manual_one_reading_only(tmp_path, capsys):
    """``ilc-pin replay RUN --html FILE``: the run's trials as ``run --html`` draws them (the worn
    arm, the nominal ghost); for a run on a robot driven by hand, the nominal model at the
    commanded joints with the measured paths; the run directory is left byte for byte as it was."""
    run, html = tmp_path / "sim", tmp_path / "sim.html"
    assert main(["run", "--max-trials", "2", "--out", str(run)]) == 1
    before = _tree(run)
    capsys.readouterr()
    assert main(["replay", str(run), "--html", str(html)]) == 0
    out = capsys.readouterr().out
    assert f"replay:  {html} (2 trials of {run}: planar_4link_worn, the nominal planar_4link_nominal" in out
    reference = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    check_replay(html, WORN, PlanarTask(), reference, RunDirectory.open(run).trials(), nominal=NOMINAL)
    assert _tree(run) == before

    manual = tmp_path / "manual"
    assert main(["run", "--plant", "manual", "--plausible", "1", "--out", str(manual)]) == 0
    measured = tmp_path / "m1.csv"
    urdf, command = str(bundled_urdf("planar_4link_worn")), str(manual / "commands" / "trial_0001.csv")
    assert main(["sim-robot", command, str(measured), "--urdf", urdf, "--ee", "tool", "--task", "xy"]) == 0
    assert main(["record", str(manual), str(measured)]) == 0
    before = _tree(manual)
    capsys.readouterr()
    assert main(["replay", str(manual), "--html", str(tmp_path / "manual.html")]) == 0
    out = capsys.readouterr().out
    assert "1 trial of" in out and "the nominal model planar_4link_nominal at the commanded joints" in out
    trials = RunDirectory.open(manual).trials()
    np.testing.assert_allclose(trials[0].y, np.loadtxt(measured, delimiter=",", skiprows=1))
    check_replay(tmp_path / "manual.html", NOMINAL, PlanarTask(), reference, trials)
    assert _tree(manual) == before
    for argv, fragment in (
        ([str(tmp_path / "nowhere"), "--html", str(tmp_path / "x.html")], "nowhere"),
        ([str(run), "--html", str(tmp_path)], "is a directory"),
        ([str(run), "--html", str(tmp_path / "x.html"), "--trials", "7"], "no trial 7"),
    ):
        assert main(["replay", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("ilc-pin: error: ") and fragment in err and "\n" not in err
        assert not (tmp_path / "x.html").exists()


def test_a_missing_mesh_is_refused_before_trial_1_with_the_search_path(tmp_path, capsys, monkeypatch):
    """A URDF copied away from its meshes: ``run --html`` stops before anything is written (exit
    2, one line naming the mesh, the folders searched and --package-dir); ``--package-dir`` or
    ``ROS_PACKAGE_PATH`` finds it; so does ``replay``."""
    import struct

    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    packages = tmp_path / "packages"
    (packages / "arm_meshes").mkdir(parents=True)
    with open(packages / "arm_meshes" / "disc.stl", "wb") as fh:  # one triangle, binary STL
        fh.write(
            b"\0" * 80
            + struct.pack("<I", 1)
            + struct.pack("<12fH", 0, 0, 1, 0, 0, 0, 0.1, 0, 0, 0, 0.1, 0, 0)
        )
    text = bundled_urdf("planar_4link_nominal").read_text()
    box = '<geometry><box size="0.2 0.2 0.1"/></geometry>'
    assert box in text
    urdf = tmp_path / "copy" / "arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(
        text.replace(box, '<geometry><mesh filename="package://arm_meshes/disc.stl"/></geometry>', 1)
    )
    run, html = tmp_path / "r", tmp_path / "replay.html"
    argv = [
        "run",
        "--nominal",
        str(urdf),
        "--task",
        "xy",
        "--max-trials",
        "1",
        "--out",
        str(run),
        "--html",
        str(html),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "package://arm_meshes/disc.stl" in err and f"searched {urdf.parent}" in err
    assert "ROS_PACKAGE_PATH not set" in err and "--package-dir DIR (DIR/arm_meshes must exist)" in err
    assert not run.exists() and not html.exists()

    assert main([*argv, "--package-dir", str(packages)]) in (0, 1)
    assert html.is_file() and len(RunDirectory.open(run).trials()) == 1
    html.unlink()
    assert main(["replay", str(run), "--html", str(html)]) == 2
    assert "disc.stl" in capsys.readouterr().err
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(packages))
    assert main(["replay", str(run), "--html", str(html)]) == 0 and html.is_file()


def test_the_pose_table_gives_position_in_mm_and_orientation_in_mrad_as_status_does(tmp_path, capsys):
    """``run`` and ``status`` on the pose task: the largest and the rms distance of the measured
    tool from the reference [mm] and the rotation between them [mrad], each trial's, from the
    trial files' samples (4 significant digits)."""
    import pinocchio as pin

    from ilc_pin.wear import make_wear_spec, write_worn_urdf

    nominal = bundled_urdf("planar_4link_nominal").parent / "arm6_nominal.urdf"
    spec = make_wear_spec([], ["joint3=0,0,0.002"], 0.0, 0, ["joint2=0.003"])
    write_worn_urdf(nominal, tmp_path / "worn.urdf", spec)
    run = tmp_path / "r"
    argv = ["run", "--nominal", str(nominal), "--actual", str(tmp_path / "worn.urdf"), "--max-trials", "2"]
    assert main([*argv, "--out", str(run)]) == 1
    shown = capsys.readouterr().out
    assert main(["status", str(run)]) == 0
    status = capsys.readouterr().out
    header = "trial   gamma pos max [mm] pos rms [mm] rot max [mrad] rot rms [mrad] active viol  IK status"
    reference = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    trials = RunDirectory.open(run).trials()
    for out in (shown, status):
        assert header in out.splitlines()
        rows = re.findall(r"^ +(\d+) +\S+ +(\S+) +(\S+) +(\S+) +(\S+) +\d+ +\d+  ", out, re.M)
        assert [int(r[0]) for r in rows] == [1, 2]
        for row, t in zip(rows, trials, strict=True):
            dist = np.linalg.norm(t.y[:, :3] - reference[:, :3], axis=1)
            angle = np.array(
                [
                    np.linalg.norm(pin.log3(pin.XYZQUATToSE3(a).rotation.T @ pin.XYZQUATToSE3(b).rotation))
                    for a, b in zip(t.y, reference, strict=True)
                ]
            )
            want = 1e3 * np.array(
                [dist.max(), np.sqrt(np.mean(dist**2)), angle.max(), np.sqrt(np.mean(angle**2))]
            )
            for shown, value in zip(row[1:], want, strict=True):  # "<1e-06": below 1 nm or 1 nrad
                assert value < 1e-6 if shown == "<1e-06" else float(shown) == pytest.approx(value, rel=5e-4)
    assert 1e3 * np.sqrt(np.mean(angle**2)) < 1e3 * 0.003  # trial 2 learnt most of the 3 mrad
