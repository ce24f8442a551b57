"""Bad input to ``ilc-pin run``: one line naming the problem, exit code 2, no traceback, and no
run directory left behind."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF
from snapshot import assert_unchanged, one_error_line
from snapshot import snapshot as _snapshot

from ilc_pin.cli import main
from ilc_pin.runs.directory import RUN_FILE

ARM6 = str(URDF / "arm6_nominal.urdf")
ARM6_WORN = str(URDF / "arm6_worn.urdf")


@pytest.fixture
def files(tmp_path):
    """Broken inputs, written into tmp_path."""
    (tmp_path / "notxml.urdf").write_text("this is <not xml")
    (tmp_path / "sdf.urdf").write_text('<?xml version="1.0"?><sdf version="1.6"><model name="m"/></sdf>')
    (tmp_path / "fixed.urdf").write_text(
        '<robot name="r"><link name="a"/><link name="b"/>'
        '<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>'
    )
    (tmp_path / "cols.csv").write_text("x,z\n1,2\n3,4\n")
    (tmp_path / "nan.csv").write_text("x,y\n1,2\n1,nan\n")
    (tmp_path / "short.csv").write_text("x,y\n1.2,3.0\n")
    (tmp_path / "file.txt").write_text("a regular file")
    return tmp_path


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a default runs/<date-time> would land in tmp_path


def _target(argv: list[str], default: Path) -> Path:
    """The run directory the command was given: ``--resume DIR``, else ``--out DIR``, else ours."""
    for flag in ("--resume", "--out"):
        if flag in argv:
            return Path(argv[argv.index(flag) + 1]).absolute()
    return default


def _fails(argv, capsys, tmp_path, *needles: str) -> str:
    """Run ``argv``; check exit 2, one error line holding ``needles``, and nothing written: the
    directory given (``--out``/``--resume``, else tmp_path/out) absent when it was new and
    byte-for-byte unchanged when it existed, and nothing else changed in tmp_path (the cwd)."""
    default = tmp_path / "out"
    given = _target(argv, default)
    before, before_all = _snapshot(given), _snapshot(tmp_path)
    code = main(["run", *argv, "--out", str(default)] if given == default else ["run", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    one_error_line(err, *needles, start="ilc-pin: error: ")
    assert_unchanged(given, before)
    assert _snapshot(tmp_path) == before_all, "something was written beside it"
    return err


def test_missing_file(files, capsys):
    _fails(["--nominal", str(files / "missing.urdf")], capsys, files, "missing.urdf", "no such file")


def test_not_xml(files, capsys):
    _fails(["--nominal", str(files / "notxml.urdf")], capsys, files, "not valid XML")


def test_xml_that_is_not_a_urdf(files, capsys):
    _fails(["--nominal", str(files / "sdf.urdf")], capsys, files, "not a URDF", "<sdf>")


def test_urdf_without_movable_joint(files, capsys):
    _fails(["--nominal", str(files / "fixed.urdf")], capsys, files, "no movable joint")


def test_unknown_ee_lists_the_frames(files, capsys):
    err = _fails(["--nominal", ARM6, "--ee", "gripper"], capsys, files, "'gripper'")
    assert "tool, " in err or err.rstrip().endswith("tool")
    assert "link3" in err and "joint6" in err


def test_nominal_and_actual_with_different_joints(files, capsys):
    _fails(["--actual", ARM6], capsys, files, "different joints", "joint5", "joint6")


def test_malformed_limits(files, capsys):
    _fails(["--limits", "joint1=1"], capsys, files, "expected JOINT=LO:HI")
    _fails(["--limits", "joint1=low:high"], capsys, files, "must be numbers")


def test_limits_with_lower_above_upper(files, capsys):
    _fails(["--limits", "joint2=1:0.5"], capsys, files, "joint2", "lower > upper")


def test_limits_for_an_unknown_joint(files, capsys):
    _fails(["--limits", "elbow=0:1"], capsys, files, "elbow", "joint1")


def test_csv_with_wrong_columns(files, capsys):
    _fails(["--reference", str(files / "cols.csv")], capsys, files, "columns x,z", "expected x,y")


def test_csv_with_nan(files, capsys):
    _fails(["--reference", str(files / "nan.csv")], capsys, files, "line 3", "NaN")


def test_csv_with_too_few_rows(files, capsys):
    _fails(["--reference", str(files / "short.csv")], capsys, files, "1 sample rows", "at least 2")


@pytest.mark.parametrize("gamma", ["0", "-0.5"])
def test_gamma_not_positive(files, capsys, gamma):
    _fails(["--gamma", gamma], capsys, files, "learning gain", "> 0")


@pytest.mark.parametrize("gamma", ["fast", "nan"])
def test_gamma_not_a_number(files, capsys, gamma):
    _fails(["--gamma", gamma], capsys, files, "learning gain")


def test_gamma_with_the_wrong_number_of_components(files, capsys):
    _fails(["--gamma", "1,1,1"], capsys, files, "needs 1 or 2 components")


def test_unwritable_out(files, capsys):
    _fails(["--out", str(files / "file.txt" / "out")], capsys, files, "file.txt is not a directory")


def test_out_that_already_holds_a_run(files, capsys):
    assert main(["run", "--max-trials", "1", "--out", str(files / "run")]) == 1
    capsys.readouterr()
    _fails(["--out", str(files / "run")], capsys, files, "already holds a run", "--resume")


def test_resume_whose_settings_differ(files, capsys):
    run = files / "run"
    assert main(["run", "--max-trials", "2", "--out", str(run)]) == 1
    capsys.readouterr()
    before = (run / RUN_FILE).read_bytes()
    _fails(
        ["--resume", str(run), "--gamma", "0.5", "--max-trials", "5"],
        capsys,
        files,
        "settings differ",
        "gamma",
    )
    _fails(["--resume", str(run), "--task", "position"], capsys, files, "settings differ", "task")
    _fails(["--resume", str(run), "--limits", "joint1=-1:1"], capsys, files, "settings differ", "lower")
    assert (run / RUN_FILE).read_bytes() == before  # the stored run is untouched
    assert len(list((run / "trials").glob("trial_*.json"))) == 2


def test_resume_of_a_changed_urdf(files, capsys):
    nominal = files / "arm.urdf"
    nominal.write_bytes((URDF / "arm6_nominal.urdf").read_bytes())
    run = files / "run"
    assert (
        main(["run", "--nominal", str(nominal), "--max-trials", "1", "--out", str(run)]) == 0
    )  # actual = nominal
    capsys.readouterr()
    nominal.write_text(nominal.read_text().replace('xyz="0 0 0.45"', 'xyz="0 0 0.46"'))
    _fails(["--resume", str(run)], capsys, files, "nominal_sha256")


_STORED = ["--task", "position", "--center", "0.55,0,0.6", "--samples", "12", "--max-trials", "1"]
"""The stored run of the refusal cases: arm6 copies, a circle of 12 samples at a fixed centre (so
that a different tool frame or start changes nothing else)."""


def _edit_urdf(path: Path) -> None:
    path.write_text(path.read_text().replace('xyz="0 0 0.2"', 'xyz="0 0 0.201"', 1))


def _edit_csv(path: Path) -> None:
    path.write_text(path.read_text().replace("0.61", "0.611"))


@pytest.mark.parametrize(
    ("stored", "change", "edit", "keys"),
    [
        # joints and locks
        ([], ["--lock", "joint6=0"], None, {"joints", "lock", "lower", "upper", "start"}),
        (["--lock", "joint6=0"], ["--lock", "joint6=0.1"], None, {"lock"}),
        # end-effector
        ([], ["--ee", "link6"], None, {"ee"}),
        # limits
        ([], ["--limits", "joint1=-1:1"], None, {"lower", "upper"}),
        ([], ["--no-limits"], None, {"lower", "upper"}),
        # task
        ([], ["--task", "pose"], None, {"task", "reference_sha256"}),
        # the reference: its hash
        ([], ["--radius", "0.04"], None, {"reference_sha256"}),
        ([], ["--samples", "13"], None, {"reference_sha256", "samples"}),
        ([], ["--center", "0.55,0,0.61"], None, {"reference_sha256"}),
        ([], ["--normal", "x"], None, {"reference_sha256"}),
        ([], ["--reference", "figure8"], None, {"reference_sha256"}),
        (["--reference", "ref.csv"], [], _edit_csv, {"reference_sha256"}),
        (["--reference", "pointing"], ["--target", "0.5,0.1,0.6"], None, {"reference_sha256"}),
        # start
        ([], ["--start", "0,0.3,1.2,0,1.4,0.1"], None, {"start"}),
        # gain
        ([], ["--gamma", "0.5"], None, {"gamma"}),
        (["--gamma", "1"], ["--gamma", "paper"], None, {"gamma"}),
        # wear spec
        (
            ["--wear", "--scale joint3=1.02"],
            ["--wear", "--scale joint3=1.03"],
            None,
            {"wear", "actual_sha256"},
        ),
        # URDF contents
        ([], [], "nominal", {"nominal_sha256"}),
        ([], [], "actual", {"actual_sha256"}),
    ],
    ids=[
        "lock-joint",
        "lock-value",
        "ee",
        "limits",
        "no-limits",
        "task",
        "radius",
        "samples",
        "center",
        "normal",
        "reference",
        "csv-contents",
        "target",
        "start",
        "gamma",
        "gamma-paper",
        "wear",
        "nominal-urdf",
        "actual-urdf",
    ],
)
def test_resume_refuses_whatever_shapes_the_trials(files, capsys, stored, change, edit, keys):
    """README: resuming refuses (exit 2, nothing written) when URDF contents, joints, locks, limits,
    end-effector, task, reference samples, start, gain or wear differ; the error names exactly the
    stored identity keys that differ."""
    nominal, actual, run = files / "arm.urdf", files / "arm_worn.urdf", files / "run"
    nominal.write_bytes((URDF / "arm6_nominal.urdf").read_bytes())
    actual.write_bytes((URDF / "arm6_worn.urdf").read_bytes())
    ref = np.array([[0.55 + 0.05 * np.cos(a), 0.05 * np.sin(a), 0.61] for a in np.linspace(0, 6, 12)])
    (files / "ref.csv").write_text("x,y,z\n" + "".join(f"{float(x)!r},{float(y)!r},{z}\n" for x, y, z in ref))
    robots = ["--nominal", str(nominal)] + ([] if "--wear" in stored else ["--actual", str(actual)])
    stored = [str(files / a) if a == "ref.csv" else a for a in stored]
    assert main(["run", *robots, *_STORED, *stored, "--out", str(run)]) == 1  # trial cap 1
    capsys.readouterr()
    if edit == "nominal":
        _edit_urdf(nominal)
    elif edit == "actual":
        _edit_urdf(actual)
    elif edit is not None:
        edit(files / "ref.csv")
    err = _fails(["--resume", str(run), *change], capsys, files, "settings differ from the stored run")
    assert set(re.findall(r"(\w+): stored ", err)) == keys, err
    assert len(list((run / "trials").glob("trial_*.json"))) == 1


def test_resume_accepts_what_does_not_shape_the_trials(files, capsys):
    """The same run resumes when only the nominal URDF's path differs (same contents, moved) and
    the start is given as the values ``auto`` chose: what is compared is what the trials see."""
    nominal = files / "a" / "arm.urdf"
    nominal.parent.mkdir()
    nominal.write_bytes((URDF / "arm6_nominal.urdf").read_bytes())
    run = files / "run"
    assert main(["run", "--nominal", str(nominal), "--actual", ARM6_WORN, *_STORED, "--out", str(run)]) == 1
    capsys.readouterr()
    moved = files / "b" / "arm.urdf"
    moved.parent.mkdir()
    moved.write_bytes(nominal.read_bytes())
    nominal.unlink()
    argv = [
        "run",
        "--resume",
        str(run),
        "--nominal",
        str(moved),
        "--start",
        "0,0.30000000000000004,1.2,0,1.4,0",
    ]
    assert main([*argv, "--max-trials", "2"]) == 1, capsys.readouterr().err
    assert len(list((run / "trials").glob("trial_*.json"))) == 2


def test_resume_of_what_is_not_a_run(files, capsys):
    _fails(["--resume", str(files)], capsys, files, "no run.json")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--robot", "nao"], "unknown --robot 'nao'"),
        (["--nominal", ARM6, "--robot", "ur5"], "not both"),
        (["--wear", "--scale joint9=1.1"], "joint9"),
        (["--wear", "--scale joint2=zero"], "JOINT=FACTOR"),
        (["--start", "9,0,0,0"], "outside its limits"),
        (["--start", "0,0"], "needs 4 values"),
        (["--lock", "joint1"], "JOINT=VALUE"),
        (["--tol", "0"], "--tol"),
        (["--max-trials", "0"], "--max-trials"),
        (["--radius", "-1"], "--radius"),
        (["--task", "pose", "--center", "paper"], "--center paper"),
        (["--config", "missing.toml"], "does not exist"),
        (["--plant-cmd", "my_robot run.csv"], "give both {command} (the joints to execute) and {measured}"),
        (
            ["--plant-cmd", "r {command} {measured}", "--actual", ARM6_WORN, "--nominal", ARM6],
            "drop --actual",
        ),
        (["--plant-cmd", "r {command} {measured}", "--plant", "manual"], "not both"),
        (
            ["--plant-cmd", "r {command} {measured}", "--plant-timeout", "-1"],
            "--plant-timeout must be a number > 0",
        ),
        (["--plant", "manual", "--plausible", "0"], "--plausible must be a number > 0 [m]"),
        (["--plausible", "0.1"], "for a real robot"),
        (["--plant", "manual", "--noise", "1e-5"], "--noise simulates a tracker on the built-in plant"),
        (["--gamma", "1", "--gamma-schedule", "1,0.5"], "either --gamma or --gamma-schedule"),
        (["--gamma-schedule", "1,0"], "invalid learning gain"),
        (["--reference", "sweep", "--samples", "1"], "--samples must be >= 2 for sweep"),
    ],
)
def test_other_bad_settings(files, capsys, argv, needle):
    _fails(argv, capsys, files, needle)


def test_html_under_a_regular_file(files, capsys):
    _fails(["--html", str(files / "file.txt" / "replay.html")], capsys, files, "--html")
