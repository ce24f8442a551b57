"""Signals as a user sends them to a running ``ilc-pin run``: Ctrl-C (SIGINT), ``kill`` (SIGTERM)
and ``kill -9`` (SIGKILL), then ``--resume``.

Independent of the machine's speed: the signal is sent when ``trials/trial_0002.json`` appears,
to a run that has dozens of trials to go then (gain 0.2, tolerance 1e-9, cap 200: about 70 more
trials of 400 samples). A run that ended before the signal fails the test with its exit code.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.runs.directory import RUN_FILE, UNCONVERGED_FILE, RunDirectory

ARGS = ["run", "--nominal", str(URDF / "arm6_nominal.urdf"), "--actual", str(URDF / "arm6_worn.urdf")]
ARGS += ["--samples", "400", "--gamma", "0.2", "--tol", "1e-9", "--max-trials", "200"]
EVENT = "trial_0002.json"
TIMEOUT = 120.0  # [s] generous: only a hung run takes that long


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


@contextlib.contextmanager
def _sigint_not_ignored():
    """A child inherits an ignored SIGINT (pytest started in the background); a user's terminal
    does not ignore it. Python's own handler here is reset to the default in the child."""
    old = signal.getsignal(signal.SIGINT)
    if old is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        if old is signal.SIG_IGN:
            signal.signal(signal.SIGINT, old)


def _run_until_trial_2(out, stderr_path) -> subprocess.Popen:
    """``ilc-pin run`` in a subprocess, returned once trial 2's file exists and it still runs."""
    with _sigint_not_ignored(), open(stderr_path, "wb") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "ilc_pin.cli", *ARGS, "--out", str(out)],
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    event = out / "trials" / EVENT
    deadline = time.monotonic() + TIMEOUT
    while not event.exists():
        if proc.poll() is not None:
            pytest.fail(
                f"the run ended (exit {proc.returncode}) before {EVENT} appeared: {stderr_path.read_text()}"
            )
        if time.monotonic() > deadline:
            proc.kill()
            proc.wait()
            pytest.fail(f"no {EVENT} within {TIMEOUT} s")
        time.sleep(0.01)
    if proc.poll() is not None:
        pytest.fail(f"the run ended (exit {proc.returncode}) before the signal; make it longer")
    return proc


def _stop(proc: subprocess.Popen, signum: int, stderr_path) -> str:
    proc.send_signal(signum)
    try:
        proc.wait(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail(f"signal {signum} did not stop the run within {TIMEOUT} s")
    return stderr_path.read_text()


def _theta_csv(path) -> tuple[list[str], np.ndarray]:
    with (path / UNCONVERGED_FILE).open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _temporaries(path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob(".*.tmp"))


def _check_kept(out, done: int, csv_of: tuple[int, ...] | None = None) -> RunDirectory:
    """Trials 1..done on disk, each complete; the CSV is the joints of the last one (or of one of
    the trials ``csv_of``: a kill can land between a trial's file and its CSV)."""
    run = RunDirectory.open(out)
    trials = run.trials()  # every file complete and valid, numbered 1..n
    assert [t.index for t in trials] == list(range(1, done + 1))
    header, theta = _theta_csv(out)
    assert header == [f"joint{k}" for k in range(1, 7)] and theta.shape == (400, 6)
    assert any(np.array_equal(theta, trials[k - 1].theta) for k in csv_of or (done,))
    return run


def _resume_to_the_uninterrupted_result(tmp_path, out, done: int) -> None:
    """Resume to ``done + 2`` trials; an uninterrupted run to the same cap gives the same trials."""
    cap = str(done + 2)
    assert main(["run", "--resume", str(out), "--max-trials", cap]) == 1  # trial cap
    full = tmp_path / "full"
    assert main([*ARGS, "--max-trials", cap, "--out", str(full)]) == 1
    a, b = RunDirectory.open(full).trials(), RunDirectory.open(out).trials()
    assert len(a) == len(b) == done + 2
    for x, y in zip(a, b, strict=True):  # the README's promise: within 1e-12 rad (not bit for bit)
        np.testing.assert_allclose(y.theta, x.theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(y.y_des, x.y_des, rtol=0, atol=1e-12)
    m = json.loads((out / RUN_FILE).read_text())
    assert m["status"] == "trial_cap" and [t["index"] for t in m["trials"]] == list(range(1, done + 3))
    assert _temporaries(out) == []
    np.testing.assert_array_equal(_theta_csv(out)[1], b[-1].theta)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.slow
def test_sigint_and_sigterm_keep_the_finished_trials_exit_130_and_resume(tmp_path, signum):
    out, stderr_path = tmp_path / "run", tmp_path / "stderr.txt"
    proc = _run_until_trial_2(out, stderr_path)
    err = _stop(proc, signum, stderr_path)
    assert proc.returncode == 130, f"exit {proc.returncode}, not 130 (interrupted): {err}"
    done = len(RunDirectory.open(out).trial_files())
    assert done >= 2
    assert f"ilc-pin: stopped; {done} finished trials kept in {out}; continue with: " in err, err
    assert f"ilc-pin run --resume {out}\n" in err and "Traceback" not in err, err
    run = _check_kept(out, done)
    assert run.manifest["status"] == "interrupted"
    assert run.manifest["reason"] == f"interrupted after {done} finished trials"
    assert [t["index"] for t in run.manifest["trials"]] == list(range(1, done + 1))
    assert _temporaries(out) == []  # the interrupted write removed its temporary
    _resume_to_the_uninterrupted_result(tmp_path, out, done)


def _leave_a_temporary(folder, name: str) -> str:
    """A temporary as :func:`ilc_pin.files.write_bytes_atomic` makes it, cut short as kill -9 does."""
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
    with os.fdopen(fd, "wb") as fh:
        fh.write(b"joint1,joint2\n0.1,")
    return os.path.basename(tmp)


@pytest.mark.slow
def test_sigkill_keeps_the_finished_trials_and_resume_clears_what_it_left(tmp_path):
    out, stderr_path = tmp_path / "run", tmp_path / "stderr.txt"
    proc = _run_until_trial_2(out, stderr_path)
    _stop(proc, signal.SIGKILL, stderr_path)
    assert proc.returncode == -signal.SIGKILL, (
        f"the run ended before it was killed: {stderr_path.read_text()}"
    )
    done = len(RunDirectory.open(out).trial_files())
    assert done >= 2
    run = _check_kept(out, done, csv_of=(done - 1, done))
    assert run.manifest["status"] == "running"  # SIGKILL: nothing could mark it

    # what a kill during trial `done`'s writes leaves: the temporaries of its CSV, of run.json and
    # of the next trial's file, and run.json one trial behind (killed before it was rewritten).
    # The kill above, right after trial 2's file appeared, often left one of these already.
    stale = _temporaries(out)
    stale += [_leave_a_temporary(out, UNCONVERGED_FILE), _leave_a_temporary(out, RUN_FILE)]
    stale.append("trials/" + _leave_a_temporary(out / "trials", f"trial_{done + 1:04d}.json"))
    manifest = json.loads((out / RUN_FILE).read_text())
    manifest["trials"] = manifest["trials"][: done - 1]
    (out / RUN_FILE).write_text(json.dumps(manifest))
    mine = {"notes.txt": "my notes", ".notes.txt.abcdefgh.tmp": "my editor's", "trials/keep.tmp": "mine"}
    for name, text in mine.items():
        (out / name).write_text(text)
    assert sorted(stale) == sorted(set(_temporaries(out)) - set(mine))

    # resuming at the same cap computes nothing and leaves the directory as a finished run
    assert main(["run", "--resume", str(out), "--max-trials", str(done)]) == 1
    assert _temporaries(out) == [".notes.txt.abcdefgh.tmp"]  # ours removed, the user's kept
    for name, text in mine.items():
        assert (out / name).read_text() == text
    run = _check_kept(out, done)
    assert [t["index"] for t in run.manifest["trials"]] == list(range(1, done + 1))
    assert run.manifest["status"] == "trial_cap"
    for name in mine:
        (out / name).unlink()
    _resume_to_the_uninterrupted_result(tmp_path, out, done)


def test_deferred_interrupts_raise_only_where_checked_and_at_once_on_a_second_signal():
    """The first SIGINT or SIGTERM is recorded, not raised (a KeyboardInterrupt raised inside
    numba's loading of a kernel came out as a SystemError and exit 1); check() raises it."""
    from ilc_pin.runs.interrupts import DeferredInterrupts

    seen = []
    before = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    for signum in (signal.SIGINT, signal.SIGTERM):
        with DeferredInterrupts() as interrupts:
            os.kill(os.getpid(), signum)
            time.sleep(0.05)  # delivered: nothing raised here
            assert interrupts.requested == signum
            progress = interrupts.progress(lambda done, total: seen.append(done))
            with pytest.raises(KeyboardInterrupt):
                progress(1, 10)
            assert seen == []  # checked before the inner callback
            with pytest.raises(KeyboardInterrupt):
                os.kill(os.getpid(), signum)
                time.sleep(0.05)  # the second signal raises at once
    assert {signum: signal.getsignal(signum) for signum in before} == before  # restored
