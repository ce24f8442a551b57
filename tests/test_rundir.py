"""Run directories: every finished trial on disk, read back bit-identical, nothing half-written."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import json
import os
import tempfile

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.errors import ConfigurationError, OutputError
from ilc_pin.files import sha256_hex, temporary_target, write_bytes_atomic, write_json_atomic
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import TrialRecord, make_gain, run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.runs.directory import (
    ARRAYS,
    RUN_FILE,
    UNCONVERGED_FILE,
    RunDirectory,
    check_writable,
    csv_text,
    package_versions,
    read_trial,
    sha256_file,
    trial_arrays,
    trial_from_json,
    trial_to_json,
    write_trial,
)
from ilc_pin.runs.versions import PACKAGES, installed_version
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
    lines = (run.path / UNCONVERGED_FILE).read_text().splitlines()
    assert lines[0] == ",".join(JOINTS) and len(lines) == 1 + len(trials[-1].theta)
    np.testing.assert_array_equal(
        np.loadtxt(run.path / UNCONVERGED_FILE, delimiter=",", skiprows=1), trials[-1].theta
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
    for name in PACKAGES:  # what importlib.metadata says, without importing it in a run
        try:
            expected = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            expected = None
        assert versions[name] == expected, name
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
    for name in (RUN_FILE, UNCONVERGED_FILE, "trial_0012.json", "a.b.c"):
        assert temporary_target(_mkstemp_like_a_killed_write(tmp_path, name)) == name
    for other in (
        ".theta_not_converged.csv.tmp",
        "theta_not_converged.csv.abcdefgh.tmp",
        ".run.json.ABCDEFGH.tmp",
        ".x.y",
    ):
        assert temporary_target(other) != UNCONVERGED_FILE and temporary_target(other) != RUN_FILE, other


def test_resume_removes_the_stale_temporaries_of_its_own_files_and_nothing_else(tmp_path, trials):
    run = RunDirectory.create(tmp_path / "run", _manifest(), {"reference.csv": b"x,y\n1,2\n"})
    for record in trials:
        run(record)
    trials_dir = run.path / "trials"
    ours = [
        _mkstemp_like_a_killed_write(run.path, name) for name in (UNCONVERGED_FILE, RUN_FILE, "reference.csv")
    ]
    ours += ["trials/" + _mkstemp_like_a_killed_write(trials_dir, "trial_0004.json")]
    ours += ["trials/" + _mkstemp_like_a_killed_write(trials_dir, "trial_0004.npz")]
    ours += [_mkstemp_like_a_killed_write(run.path, "actual.urdf")]
    (trials_dir / "trial_0004.npz").write_bytes(trial_arrays(trials[2]))  # killed before its JSON
    ours += ["trials/trial_0004.npz"]
    # look-alikes that are not temporaries of this directory's files: kept, byte for byte
    for name, folder in [
        (".notes.txt.abcdefgh.tmp", run.path),  # someone else's file's temporary
        (".theta_not_converged.csv.tmp", run.path),  # no random part
        (".run.json.ABCDEFGH.tmp", run.path),  # not mkstemp's alphabet
        (".trial_0001.json.abcdefgh.tmp", run.path),  # a trial's temporary outside trials/
        (".theta_not_converged.csv.abcdefgh.tmp", trials_dir),  # the CSV's temporary inside trials/
        ("notes.tmp", trials_dir),
        ("trial_0005.npz", run.path),  # an npz without its JSON, but outside trials/
        ("trial_5.npz", trials_dir),  # not a trial's name
        ("notes.npz", trials_dir),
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
        stale = _mkstemp_like_a_killed_write(run.path, UNCONVERGED_FILE)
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
            np.loadtxt(run.path / UNCONVERGED_FILE, delimiter=",", skiprows=1), trials[2].theta
        )
        assert not (run.path / stale).exists()


# ---------------------------------------------------------------------------- trial_NNNN.npz
def _with_unmeasured_rows(record: TrialRecord, rows: list[int]) -> TrialRecord:
    """``record`` with samples ``rows`` not measured (NaN rows of y and e), as an occluded tracker."""
    y, e = record.y.copy(), record.e.copy()
    y[rows], e[rows] = np.nan, np.nan
    return dataclasses.replace(record, y=y, e=e, unmeasured=len(rows))


def test_a_trial_is_a_small_json_and_an_npz_read_back_bit_identical_nan_rows_included(tmp_path, trials):
    run = RunDirectory.create(tmp_path / "run", _manifest())
    stored = [trials[0], _with_unmeasured_rows(trials[1], [0, 5, 12]), trials[2]]
    for record in stored:
        run(record)
    folder = run.path / "trials"
    assert sorted(p.name for p in folder.iterdir()) == [
        f"trial_{k:04d}.{ext}" for k in (1, 2, 3) for ext in ("json", "npz")
    ]
    back = RunDirectory.open(run.path).trials()
    for a, b in zip(back, stored, strict=True):
        _same(a, b)
        assert a.unmeasured == b.unmeasured and a.law == b.law and a.model == b.model
    assert back[1].unmeasured == 3 and np.isnan(back[1].y[[0, 5, 12]]).all()
    assert not np.isnan(back[1].y[[1, 4, 11]]).any() and not np.isnan(back[1].e[6]).any()
    with np.load(folder / "trial_0002.npz") as npz:  # a plain npz: np.load, no pickle
        assert sorted(npz.files) == sorted(ARRAYS)
        np.testing.assert_array_equal(npz["y"], stored[1].y)
        assert npz["theta"].dtype == np.float64 and npz["active_mask"].dtype == bool


def test_the_trial_json_is_a_summary_without_arrays(tmp_path, trials):
    run = RunDirectory.create(tmp_path / "run", _manifest())
    run(trials[2])
    file = run.path / "trials" / "trial_0003.json"
    obj = json.loads(file.read_text())
    assert not set(ARRAYS) & set(obj)
    assert obj["arrays"] == "trial_0003.npz"
    assert obj["arrays_sha256"] == sha256_file(run.path / "trials" / "trial_0003.npz")
    assert obj["shapes"] == {name: list(getattr(trials[2], name).shape) for name in ARRAYS}
    assert obj["norms"] == trials[2].norms and obj["ik_status"] == trials[2].ik_status
    assert obj["active_bounds"] == trials[2].active_bounds and obj["unmeasured"] == 0

    def longest_list(value) -> int:
        if isinstance(value, dict):
            return max((longest_list(v) for v in value.values()), default=0)
        if isinstance(value, list):
            return max([len(value), *(longest_list(v) for v in value)])
        return 0

    assert longest_list({k: v for k, v in obj.items() if k != "shapes"}) <= len(trials[2].gamma)
    assert file.stat().st_size < 2000  # no per-sample data, whatever the samples


def test_a_run_directory_written_before_the_npz_is_still_read_and_resumed(tmp_path, trials):
    """Trial files of the former layout (every array in the JSON, no "arrays" key)."""
    run = RunDirectory.create(tmp_path / "run", _manifest())
    for record in trials[:2]:
        write_json_atomic(run.path / "trials" / f"trial_{record.index:04d}.json", trial_to_json(record))
    old = run.trial_files()
    assert all("theta" in json.loads(f.read_text()) for f in old)
    run = RunDirectory.open(run.path)
    records = run.trials()
    for a, b in zip(records, trials[:2], strict=True):
        _same(a, b)
    before = {f.name: f.read_bytes() for f in old}
    run.resume(records)
    run(trials[2])  # the next trial in the current layout, beside the old ones
    assert {f.name: f.read_bytes() for f in old} == before
    assert sorted(p.name for p in (run.path / "trials").iterdir()) == [
        "trial_0001.json", "trial_0002.json", "trial_0003.json", "trial_0003.npz"
    ]  # fmt: skip
    for a, b in zip(RunDirectory.open(run.path).trials(), trials, strict=True):
        _same(a, b)


def test_ilc_pin_run_resumes_a_run_written_before_the_npz(tmp_path):
    from ilc_pin.cli import main

    old, whole = tmp_path / "old", tmp_path / "whole"
    assert main(["run", "--out", str(old), "--max-trials", "2"]) == 1
    assert main(["run", "--out", str(whole), "--max-trials", "3"]) == 1
    for record in RunDirectory.open(old).trials():  # rewrite them as the former version did
        write_json_atomic(old / "trials" / f"trial_{record.index:04d}.json", trial_to_json(record))
        (old / "trials" / f"trial_{record.index:04d}.npz").unlink()
    assert main(["run", "--resume", str(old), "--max-trials", "3"]) == 1
    assert sorted(p.name for p in (old / "trials").iterdir()) == [
        "trial_0001.json", "trial_0002.json", "trial_0003.json", "trial_0003.npz"
    ]  # fmt: skip
    for a, b in zip(RunDirectory.open(old).trials(), RunDirectory.open(whole).trials(), strict=True):
        _same(a, b)


def test_a_kill_between_a_trials_npz_and_its_json_leaves_no_trial_and_resume_goes_on(
    tmp_path, trials, monkeypatch
):
    import ilc_pin.runs.directory as directory

    run = RunDirectory.create(tmp_path / "run", _manifest())
    for record in trials[:2]:
        run(record)
    real = directory.write_json_atomic

    def killed(path, obj):
        if path.name == "trial_0003.json":
            raise KeyboardInterrupt  # the process dies here, after the npz
        return real(path, obj)

    monkeypatch.setattr(directory, "write_json_atomic", killed)
    with pytest.raises(KeyboardInterrupt):
        run(trials[2])
    monkeypatch.undo()
    npz = run.path / "trials" / "trial_0003.npz"
    assert npz.is_file() and not npz.with_suffix(".json").exists()  # the npz first, then the JSON
    stale = _mkstemp_like_a_killed_write(run.path / "trials", "trial_0004.npz")
    run = RunDirectory.open(run.path)
    records = run.trials()
    assert [t.index for t in records] == [1, 2]  # the orphan npz is no trial
    run.resume(records)
    assert not npz.exists() and not (run.path / "trials" / stale).exists()
    run(trials[2])
    for a, b in zip(RunDirectory.open(run.path).trials(), trials, strict=True):
        _same(a, b)
    assert json.loads((run.path / RUN_FILE).read_text())["trials"][2]["index"] == 3


def test_ilc_pin_run_resumes_over_an_orphan_npz(tmp_path, trials):
    """kill -9 between trial 3's npz and its JSON: resuming ignores it, rewrites it, or removes it."""
    from ilc_pin.cli import main

    part, whole = tmp_path / "part", tmp_path / "whole"
    assert main(["run", "--out", str(part), "--max-trials", "2"]) == 1
    assert main(["run", "--out", str(whole), "--max-trials", "3"]) == 1
    orphan = part / "trials" / "trial_0003.npz"
    wrong = dataclasses.replace(trials[2], index=3)  # another run's arrays: must not be kept
    for cap in ("2", "3"):
        write_bytes_atomic(orphan, trial_arrays(wrong))
        assert main(["run", "--resume", str(part), "--max-trials", cap]) == 1
        kept = RunDirectory.open(part).trials()
        assert len(kept) == int(cap)
        assert orphan.exists() == (cap == "3")  # same cap: nothing computed, the orphan removed
    for a, b in zip(kept, RunDirectory.open(whole).trials(), strict=True):
        _same(a, b)


def test_a_missing_or_damaged_npz_is_a_damaged_trial(tmp_path, trials):
    run = RunDirectory.create(tmp_path / "run", _manifest())
    for record in trials:
        run(record)
    folder = run.path / "trials"
    json2, npz2 = folder / "trial_0002.json", folder / "trial_0002.npz"
    good_json, good_npz = json2.read_bytes(), npz2.read_bytes()
    summary = json.loads(good_json)

    def damaged(match: str) -> None:
        with pytest.raises(ConfigurationError, match=match) as info:
            RunDirectory.open(run.path).trials()
        assert f"trial file {json2} is damaged" in str(info.value)

    flipped = bytearray(good_npz)
    flipped[len(flipped) // 2] ^= 0x01  # one bit of one float
    npz2.write_bytes(bytes(flipped))
    damaged("trial_0002.npz is not the file it records")
    npz2.unlink()
    damaged("trial_0002.npz is missing")
    not_npz = b"not a zip file at all"
    npz2.write_bytes(not_npz)
    json2.write_text(json.dumps({**summary, "arrays_sha256": hashlib.sha256(not_npz).hexdigest()}))
    damaged("is not an npz file")
    npz2.write_bytes(good_npz)
    json2.write_text(json.dumps({**summary, "shapes": {**summary["shapes"], "theta": [13, 5]}}))
    damaged("theta has shape")
    json2.write_text(json.dumps({**summary, "arrays": "../trials/trial_0002.npz"}))
    damaged("its arrays file is")
    json2.write_text(json.dumps({k: v for k, v in summary.items() if k != "arrays_sha256"}))
    damaged("arrays_sha256")
    # the npz of a damaged trial is no orphan: resuming leaves it for a look
    assert RunDirectory.open(run.path).interrupted() == 3  # the summary's count
    assert npz2.read_bytes() == good_npz
    json2.write_bytes(good_json)
    for a, b in zip(RunDirectory.open(run.path).trials(), trials, strict=True):
        _same(a, b)


def test_read_trial_reads_both_layouts(tmp_path, trials):
    record = _with_unmeasured_rows(trials[1], [3])
    old = write_json_atomic(tmp_path / "trial_0002.json", trial_to_json(record))
    _same(read_trial(old), record)
    (tmp_path / "new").mkdir()
    new = write_trial(tmp_path / "new", record)
    assert new == tmp_path / "new" / "trial_0002.json"
    _same(read_trial(new), record)
    assert read_trial(new).unmeasured == read_trial(old).unmeasured == 1


def test_installed_version_reads_the_first_metadata_folder_on_the_path(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    for folder, version in ((first, "1.2.post3"), (second, "9.9")):
        meta = folder / f"Foo_Bar-{version}.dist-info"
        meta.mkdir(parents=True)
        (meta / "METADATA").write_text(
            f"Metadata-Version: 2.1\nName: Foo-Bar\nVersion: {version}\n\nVersion: 0\n"
        )
    (second / "baz.egg-info").mkdir()
    (second / "baz.egg-info" / "PKG-INFO").write_text("Name: baz\nVersion: 0.3\n")
    (second / "broken-1.0.dist-info").mkdir()  # no METADATA: not a version
    path = [str(tmp_path / "missing"), str(first), str(second)]
    assert installed_version("foo.bar", path) == "1.2.post3"  # PEP 503 names, the first folder wins
    assert installed_version("FOO-BAR", path[2:]) == "9.9"
    assert installed_version("baz", path) == "0.3"
    assert installed_version("broken", path) is None
    assert installed_version("absent", path) is None


@pytest.mark.parametrize("size", [0, 1, 55, 56, 63, 64, 65, 1000, 100_003])
def test_the_runs_sha256_is_hashlibs(size):
    data = np.random.default_rng(size).integers(0, 256, size, dtype=np.uint8).tobytes()
    assert sha256_hex(data) == hashlib.sha256(data).hexdigest()
