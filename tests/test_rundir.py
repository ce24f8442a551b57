"""Run directories: every finished trial on disk, read back bit-identical, nothing half-written."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.errors import ConfigurationError, OutputError
from ilc_pin.files import temporary_target, write_json_atomic
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import TrialRecord, make_gain, run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.runs.directory import (
    RUN_FILE,
    THETA_FILE,
    RunDirectory,
    check_writable,
    csv_text,
    package_versions,
    sha256_file,
    trial_from_json,
    trial_to_json,
)
from ilc_pin.task import make_task
from ilc_pin.trajectory import figure_eight

JOINTS = ["joint1", "joint2", "joint3", "joint4"]


@pytest.fixture(scope="module")
def trials() -> list[TrialRecord]:
    """Three real trials of the worn 4-link arm on a coarse figure-eight."""
    task = make_task("xy")
    nominal = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    worn = load_robot(URDF / "planar_4link_worn.urdf", "tool")
    result = run_ilc(
        IKSolver(nominal, task), KinematicPlant(worn, task), figure_eight(n_intervals=12), make_gain("0.9"),
        tol=1e-12, max_trials=3, metric="max",
    )  # fmt: skip
    return result.trials


def _manifest() -> dict:
    return {"robots": {"nominal": {"joints": JOINTS}}, "settings": {"gamma": "0.9"}}


def _same(a: TrialRecord, b: TrialRecord) -> None:
    assert a.index == b.index and a.ik_status == b.ik_status and a.violations == b.violations
    assert a.active_bounds == b.active_bounds and a.ik_residual_max == b.ik_residual_max
    for name in ("y_des", "theta", "y", "e", "active_mask"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.gamma, b.gamma)  # NaN == NaN here
    assert a.norms == b.norms


def test_trial_json_round_trip_is_bit_identical(trials):
    for record in trials:
        text = json.dumps(json.loads(json.dumps(_jsonable(trial_to_json(record)))))
        _same(trial_from_json(json.loads(text)), record)
    assert np.all(np.isnan(trials[0].gamma))  # stored as null, read back as NaN


def _jsonable(obj):
    from ilc_pin.files import to_jsonable

    return to_jsonable(obj)


def test_observer_writes_each_trial_and_reloads_them(tmp_path, trials):
    run = RunDirectory.create(tmp_path / "run", _manifest(), {"reference.csv": b"x,y\n1,2\n"})
    assert json.loads((run.path / RUN_FILE).read_text())["status"] == "running"
    assert (run.path / "reference.csv").read_bytes() == b"x,y\n1,2\n"
    for k, record in enumerate(trials, start=1):
        run(record)
        assert len(run.trial_files()) == k
        manifest = json.loads((run.path / RUN_FILE).read_text())
        assert [t["index"] for t in manifest["trials"]] == list(range(1, k + 1))
    reopened = RunDirectory.open(run.path)
    for a, b in zip(reopened.trials(), trials, strict=True):
        _same(a, b)
    lines = (run.path / THETA_FILE).read_text().splitlines()
    assert lines[0] == ",".join(JOINTS) and len(lines) == 1 + len(trials[-1].theta)
    np.testing.assert_array_equal(
        np.loadtxt(run.path / THETA_FILE, delimiter=",", skiprows=1), trials[-1].theta
    )
    assert not list(run.path.rglob(".*.tmp"))  # no temporary file left behind


def test_finish_and_interrupted_record_the_status(tmp_path, trials):
    from ilc_pin.ilc import ILCResult

    run = RunDirectory.create(tmp_path / "run", _manifest())
    assert run.interrupted() == 0
    stored = json.loads((run.path / RUN_FILE).read_text())
    assert stored["status"] == "interrupted" and stored["reason"] == "interrupted after 0 finished trials"
    run.finish(ILCResult(list(trials), "trial_cap", "cap", "max", 1e-12))
    manifest = json.loads((run.path / RUN_FILE).read_text())
    assert manifest["status"] == "trial_cap" and manifest["summary"]["trials"] == 3
    assert manifest["summary"]["errors"] == [t.e_norm for t in trials]


def test_create_refuses_existing_runs_and_files(tmp_path):
    RunDirectory.create(tmp_path / "run", _manifest())
    with pytest.raises(OutputError, match="already holds a run"):
        RunDirectory.create(tmp_path / "run", _manifest())
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(OutputError):
        check_writable(tmp_path / "file.txt" / "out")
    with pytest.raises(OutputError):
        check_writable(tmp_path / "file.txt")
    assert check_writable(tmp_path / "a" / "b") == (tmp_path / "a" / "b").absolute()
    assert not (tmp_path / "a").exists()  # checking creates nothing


def test_create_removes_its_folder_when_writing_fails(tmp_path):
    with pytest.raises(OutputError):
        RunDirectory.create(tmp_path / "run", _manifest(), {"missing/dir/file.bin": b"x"})
    assert not (tmp_path / "run").exists()


def test_open_rejects_what_is_not_a_run(tmp_path, trials):
    with pytest.raises(ConfigurationError, match="no run.json"):
        RunDirectory.open(tmp_path)
    (tmp_path / RUN_FILE).write_text("{not json")
    with pytest.raises(ConfigurationError, match="cannot read"):
        RunDirectory.open(tmp_path)
    (tmp_path / RUN_FILE).write_text('{"format": "something else"}')
    with pytest.raises(ConfigurationError, match="is not an"):
        RunDirectory.open(tmp_path)


def test_damaged_or_missing_trial_files_are_reported(tmp_path, trials):
    run = RunDirectory.create(tmp_path / "run", _manifest())
    for record in trials:
        run(record)
    (run.path / "trials" / "trial_0002.json").unlink()
    with pytest.raises(ConfigurationError, match="not numbered"):
        run.trials()
    (run.path / "trials" / "trial_0002.json").write_text('{"index": 2}')
    with pytest.raises(ConfigurationError, match="damaged"):
        run.trials()


def test_hashes_versions_and_csv(tmp_path):
    path = URDF / "arm6_nominal.urdf"
    assert sha256_file(path) == hashlib.sha256(path.read_bytes()).hexdigest()
    versions = package_versions()
    assert versions["pin"] and versions["proxsuite"] and versions["python"]
    rows = np.array([[0.1, 1 / 3], [-2.5e-17, 7.0]])
    text = csv_text(["a", "b"], rows)
    np.testing.assert_array_equal(np.loadtxt(text.splitlines()[1:], delimiter=","), rows)


def _mkstemp_like_a_killed_write(folder, name: str, data: bytes = b"half a fi") -> str:
    """A temporary exactly as :func:`write_bytes_atomic` makes it, left as ``kill -9`` leaves it."""
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    return os.path.basename(tmp)


def _files(root) -> dict[str, str]:
    """Relative path -> SHA-256 of every file below ``root`` (folders: ``"dir"``, links: target)."""

    def content(p) -> str:
        if p.is_symlink():
            return "-> " + os.readlink(p)
        return "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()

    return {str(p.relative_to(root)): content(p) for p in sorted(root.rglob("*"))}


def test_temporary_target_names_the_file_of_a_real_temporary(tmp_path):
    for name in (RUN_FILE, THETA_FILE, "trial_0012.json", "a.b.c"):
        assert temporary_target(_mkstemp_like_a_killed_write(tmp_path, name)) == name
    for other in (".theta_learnt.csv.tmp", "theta_learnt.csv.abcdefgh.tmp", ".run.json.ABCDEFGH.tmp", ".x.y"):
        assert temporary_target(other) != THETA_FILE and temporary_target(other) != RUN_FILE, other


def test_resume_removes_the_stale_temporaries_of_its_own_files_and_nothing_else(tmp_path, trials):
    run = RunDirectory.create(tmp_path / "run", _manifest(), {"reference.csv": b"x,y\n1,2\n"})
    for record in trials:
        run(record)
    trials_dir = run.path / "trials"
    ours = [_mkstemp_like_a_killed_write(run.path, name) for name in (THETA_FILE, RUN_FILE, "reference.csv")]
    ours += ["trials/" + _mkstemp_like_a_killed_write(trials_dir, "trial_0004.json")]
    ours += [_mkstemp_like_a_killed_write(run.path, "actual.urdf")]
    # look-alikes that are not temporaries of this directory's files: kept, byte for byte
    for name, folder in [
        (".notes.txt.abcdefgh.tmp", run.path),  # someone else's file's temporary
        (".theta_learnt.csv.tmp", run.path),  # no random part
        (".run.json.ABCDEFGH.tmp", run.path),  # not mkstemp's alphabet
        (".trial_0001.json.abcdefgh.tmp", run.path),  # a trial's temporary outside trials/
        (".theta_learnt.csv.abcdefgh.tmp", trials_dir),  # the CSV's temporary inside trials/
        ("notes.tmp", trials_dir),
    ]:
        (folder / name).write_text("user data " + name)
    (run.path / ".run.json.zzzzzzzz.tmp").mkdir()  # a folder, not a file
    os.symlink(run.path / RUN_FILE, trials_dir / ".trial_0009.json.abcdefgh.tmp")
    before = _files(run.path)
    assert all(name in before for name in ours)

    run = RunDirectory.open(run.path)
    run.resume(run.trials())
    after = _files(run.path)
    assert sorted(set(before) - set(after)) == sorted(ours)  # exactly ours are gone
    changed = {k for k in after if after[k] != before[k]}
    assert changed <= {RUN_FILE}  # rewritten (status running); everything else untouched
    manifest = json.loads((run.path / RUN_FILE).read_text())
    assert manifest["status"] == "running" and [t["index"] for t in manifest["trials"]] == [1, 2, 3]
    assert run.remove_temporaries() == []  # nothing of ours left


def test_resume_and_interrupted_catch_run_json_and_the_csv_up_with_the_trial_files(tmp_path, trials):
    """A kill between writing trial 3's file and its CSV / run.json leaves both a trial behind."""
    for stop in ("resume", "interrupted"):
        run = RunDirectory.create(tmp_path / stop, _manifest())
        for record in trials[:2]:
            run(record)
        write_json_atomic(run.path / "trials" / "trial_0003.json", trial_to_json(trials[2]))
        stale = _mkstemp_like_a_killed_write(run.path, THETA_FILE)
        run = RunDirectory.open(run.path)
        assert [t["index"] for t in run.manifest["trials"]] == [1, 2]
        if stop == "resume":
            run.resume(run.trials())
        else:
            assert run.interrupted() == 3
        manifest = json.loads((run.path / RUN_FILE).read_text())
        assert [t["index"] for t in manifest["trials"]] == [1, 2, 3]
        assert manifest["trials"][2]["norms"] == trials[2].norms
        assert manifest["status"] == ("running" if stop == "resume" else "interrupted")
        if stop == "interrupted":
            assert manifest["reason"] == "interrupted after 3 finished trials"
        np.testing.assert_array_equal(
            np.loadtxt(run.path / THETA_FILE, delimiter=",", skiprows=1), trials[2].theta
        )
        assert not (run.path / stale).exists()
