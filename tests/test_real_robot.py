"""A robot outside the process (issue 14): ``--plant-cmd``, the manual ``run``/``record`` loop,
``status``, the stand-in robot (``ilc-pin sim-robot``), failing commands, signals in the middle
of a plant call, and every measurement file that must be refused with the run unchanged.

The stand-in is the worn arm6 with a 1 mrad encoder offset on joint 2 and 0.02 mm (2e-5 m, rad)
of Gaussian tracker noise, seeded per trial, tracking the default 100-sample circle to 0.2 mm.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF, urdf_limits
from snapshot import snapshot as _snapshot

from ilc_pin.cli import main
from ilc_pin.robot import load_robot
from ilc_pin.runs.directory import RUN_FILE, RunDirectory
from ilc_pin.runs.measurements import read_command
from ilc_pin.task import PoseTask

NOMINAL = str(URDF / "arm6_nominal.urdf")
WORN = str(URDF / "arm6_worn.urdf")
OFFSET = 0.001  # [rad] joint2's encoder offset
STAND_IN = [
    "--urdf",
    WORN,
    "--ee",
    "tool",
    "--zero-offset",
    f"joint2={OFFSET}",
    "--noise",
    "2e-5",
    "--seed",
    "1",
]
RUN = ["run", "--nominal", NOMINAL, "--tol", "2e-4"]
PYTHON = shlex.quote(sys.executable)
SIM = f"{PYTHON} -m ilc_pin.cli sim-robot {{command}} {{measured}} " + " ".join(STAND_IN)
TIMEOUT = 120.0  # [s] only a hung process takes that long

# a plant that misbehaves in trial 2 as MODE says, and is the stand-in otherwise
PLANT = """
import os, sys, time
from pathlib import Path
from ilc_pin.cli import main
mode, command, measured = sys.argv[1:4]
trial = int(Path(command).stem.split("_")[1])
here = Path(__file__).parent
if trial == 2 and not (here / "healed").exists():
    if mode == "fail":
        print("moving the arm", flush=True)
        print("encoder fault on joint 3", file=sys.stderr)
        sys.exit(3)
    if mode == "nofile":
        sys.exit(0)
    if mode == "hang":  # far longer than any wait of the tests (TIMEOUT): only a kill ends it
        (here / "hang.pid").write_text(str(os.getpid()))
        time.sleep(600)
sys.exit(main(["sim-robot", command, measured, *sys.argv[4:]]) or 0)
"""


def _quiet(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _gone(pid: int, wait: float = 10.0) -> bool:
    """The process ``pid`` has ended (a zombie nobody reaps counts as ended)."""
    deadline = time.monotonic() + wait
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.05)
    return False


def _trials(run: Path):
    return RunDirectory.open(run).trials()


def _same_trials(a: Path, b: Path) -> None:
    ta, tb = _trials(a), _trials(b)
    assert len(ta) == len(tb)
    for x, y in zip(ta, tb, strict=True):
        for name in ("y_des", "theta", "y", "e"):
            np.testing.assert_allclose(  # the README's 1e-12 (numpy's products are not bit for bit)
                getattr(x, name), getattr(y, name), rtol=0, atol=1e-12, err_msg=f"trial {x.index} {name}"
            )


def _replayed_error(run: Path) -> np.ndarray:
    """Per-sample tool position error [m] of the learnt joints on the stand-in without noise."""
    robot = load_robot(WORN, "tool")
    theta = read_command(run / "theta_learnt.csv", robot.joint_names)
    theta[:, robot.joint_names.index("joint2")] += OFFSET
    ref = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    task = PoseTask()
    return np.array(
        [np.linalg.norm(task.measure(robot, q)[:3] - r[:3]) for q, r in zip(theta, ref, strict=True)]
    )


@pytest.fixture(scope="module")
def cmd_run(tmp_path_factory):
    """The stand-in driven by ``--plant-cmd``: ``(run dir, exit code, stdout)``."""
    run = tmp_path_factory.mktemp("cmd") / "run"
    code, out, _ = _quiet([*RUN, "--out", str(run), "--plant-cmd", SIM])
    return run, code, out


@pytest.fixture
def plant(tmp_path):
    """``MODE -> the --plant-cmd`` of :data:`PLANT` in that mode."""
    script = tmp_path / "plant.py"
    script.write_text(PLANT)
    yield (
        lambda mode: (
            f"{PYTHON} {shlex.quote(str(script))} {mode} {{command}} {{measured}} " + " ".join(STAND_IN)
        )
    )
    hang = tmp_path / "hang.pid"  # a test that failed may have left the hanging command: it goes
    if hang.exists():
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(hang.read_text()), signal.SIGKILL)


# ---------------------------------------------------------------------------- converging
@pytest.mark.slow
def test_plant_cmd_converges_to_0_2_mm_and_the_replay_is_within_0_15_mm(cmd_run):
    run, code, out = cmd_run
    assert code == 0, out
    assert "converged: error norm" in out and "limit violations: 0" in out
    trials = _trials(run)
    assert len(trials) == 3 and trials[-1].norms["max"] < 2e-4
    assert trials[0].norms["max"] > 5e-3  # the worn arm and the encoder offset: 10 mm before learning
    manifest = json.loads((run / RUN_FILE).read_text())
    assert manifest["status"] == "converged" and "pending" not in manifest
    robot = load_robot(NOMINAL, "tool")
    lower, upper = urdf_limits(NOMINAL, robot.joint_names)  # as the URDF's text writes them
    for k in range(1, 4):  # every command the robot got: the chain's joints, inside the URDF's limits
        theta = read_command(run / "commands" / f"trial_{k:04d}.csv", robot.joint_names)
        assert theta.shape == (100, 6)
        assert np.all(theta >= lower) and np.all(theta <= upper)
        np.testing.assert_array_equal(theta, trials[k - 1].theta)
        assert (run / "measured" / f"trial_{k:04d}.csv").is_file()
    error = _replayed_error(run)
    assert error.max() < 1.5e-4, error.max()
    assert error.max() < 0.5 * _replayed_error_of_the_nominal(run)  # learning did something


def _replayed_error_of_the_nominal(run: Path) -> float:
    """The largest tool position error [m] of trial 1's joints (the nominal IK's) on the stand-in."""
    worn = load_robot(WORN, "tool")
    theta = _trials(run)[0].theta.copy()
    theta[:, worn.joint_names.index("joint2")] += OFFSET
    ref = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    return max(
        float(np.linalg.norm(PoseTask().measure(worn, q)[:3] - r[:3]))
        for q, r in zip(theta, ref, strict=True)
    )


def test_the_manual_loop_records_the_same_trials_as_plant_cmd(cmd_run, tmp_path):
    run = tmp_path / "run"
    code, out, _ = _quiet([*RUN, "--plant", "manual", "--out", str(run)])
    assert code == 0
    assert f"trial 1: the robot executes {run / 'commands' / 'trial_0001.csv'}" in out
    assert f"ilc-pin record {run} MEASURED.csv" in out
    assert not (run / "trials").exists() or not list((run / "trials").iterdir())
    codes = []
    for k in range(1, 10):
        command = run / "commands" / f"trial_{k:04d}.csv"
        if not command.is_file():
            break
        measured = tmp_path / f"measured_{k}.csv"
        assert main(["sim-robot", str(command), str(measured), *STAND_IN]) == 0
        code, out, _ = _quiet(["record", str(run), str(measured)])
        codes.append(code)
        assert f"{k:>5} " in out and "100/100" in out  # the trial's row, measured samples counted
    assert codes == [0, 0, 0] and "converged: error norm" in out
    assert not (run / "commands" / "trial_0004.csv").exists()  # nothing more to execute
    _same_trials(run, cmd_run[0])
    assert json.loads((run / RUN_FILE).read_text())["status"] == "converged"
    code, _, err = _quiet(["record", str(run), str(measured)])
    assert code == 2 and "the run has stopped (converged" in err


def test_status_shows_the_trials_the_pending_command_and_what_to_do(tmp_path):
    run = tmp_path / "run"
    assert _quiet([*RUN, "--plant", "manual", "--out", str(run)])[0] == 0
    before = _snapshot(run)
    code, out, _ = _quiet(["status", str(run), "--json"])
    assert code == 0
    info = json.loads(out)
    assert info["status"] == "running" and info["trials"] == []
    assert info["pending"]["trial"] == 1 and info["pending"]["command"] == "commands/trial_0001.csv"
    assert info["next"].startswith(f"execute {run / 'commands' / 'trial_0001.csv'}")
    # an occluded sample (a row of empty cells) is recorded as unmeasured
    measured = tmp_path / "m1.csv"
    main(["sim-robot", str(run / "commands" / "trial_0001.csv"), str(measured), *STAND_IN])
    lines = measured.read_text().splitlines()
    lines[10] = ",,,,,,"  # sample 10 (line 11)
    measured.write_text("\n".join(lines) + "\n")
    code, out, _ = _quiet(["record", str(run), str(measured)])
    assert code == 0 and "99/100" in out
    assert _snapshot(run) != before
    before = _snapshot(run)
    code, out, _ = _quiet(["status", str(run), "--json"])
    info = json.loads(out)
    assert [t["index"] for t in info["trials"]] == [1] and info["trials"][0]["unmeasured"] == 1
    assert info["pending"]["trial"] == 2 and info["noise_level"] is None  # one trial: no scatter yet
    code, out, _ = _quiet(["status", str(run)])
    assert code == 0
    assert f"pending: trial 2, {run / 'commands' / 'trial_0002.csv'}" in out and "99/100" in out
    assert f"next: execute {run / 'commands' / 'trial_0002.csv'}" in out
    assert _snapshot(run) == before  # status reads only
    (trial,) = _trials(run)
    assert np.isnan(trial.y[9]).all() and trial.unmeasured == 1
    # the unmeasured sample keeps its desired pose for trial 2; a measured one moved
    nominal = load_robot(NOMINAL, "tool")
    planned = read_command(run / "commands" / "trial_0002.csv", nominal.joint_names)
    np.testing.assert_allclose(planned[9], trial.theta[9], atol=1e-9)
    assert np.abs(planned[10] - trial.theta[10]).max() > 1e-4


# ---------------------------------------------------------------------------- bad measurement files
@pytest.fixture(scope="module")
def waiting(tmp_path_factory):
    """A manual run with trial 1 recorded and trial 2 pending; its good trial-2 measurement."""
    root = tmp_path_factory.mktemp("waiting")
    run = root / "run"
    assert _quiet([*RUN, "--plant", "manual", "--out", str(run)])[0] == 0
    main(["sim-robot", str(run / "commands" / "trial_0001.csv"), str(root / "m1.csv"), *STAND_IN])
    assert _quiet(["record", str(run), str(root / "m1.csv")])[0] == 0
    main(["sim-robot", str(run / "commands" / "trial_0002.csv"), str(root / "m2.csv"), *STAND_IN])
    return run, (root / "m2.csv").read_text()


def _cells(text: str) -> list[list[str]]:
    return [line.split(",") for line in text.splitlines()]


def _join(rows: list[list[str]]) -> str:
    return "\n".join(",".join(r) for r in rows) + "\n"


def _edit(rows, line, column, value):
    rows = [list(r) for r in rows]
    rows[line - 1][rows[0].index(column)] = value
    return rows


def _scaled(rows, factor, lines=None):
    rows = [list(r) for r in rows]
    for i in range(1, len(rows)):
        if lines is None or i + 1 in lines:
            for c in range(3):
                rows[i][c] = repr(float(rows[i][c]) * factor)
    return rows


def _shifted(rows, line, dx):
    rows = [list(r) for r in rows]
    rows[line - 1][0] = repr(float(rows[line - 1][0]) + dx)
    return rows


def _quaternion_scaled(rows, line, factor):
    rows = [list(r) for r in rows]
    for c in range(3, 7):
        rows[line - 1][c] = repr(float(rows[line - 1][c]) * factor)
    return rows


BAD = {  # name: (make the file from the good rows, what the one line must hold)
    "missing column": (lambda r: _join([row[:6] for row in r]), ["line 1", "missing column(s) qw"]),
    "renamed column": (lambda r: _join([["x", "y", "height", *r[0][3:]], *r[1:]]), ["missing column(s) z"]),
    "extra column": (
        lambda r: _join([[*r[0], "temperature"], *[[*row, "21.5"] for row in r[1:]]]),
        ["unexpected column(s) temperature"],
    ),
    "repeated column": (lambda r: _join([[*r[0][:6], "x"], *r[1:]]), ["column 'x' appears twice"]),
    "too few rows": (lambda r: _join(r[:-1]), ["99 sample rows, but the command had 100"]),
    "too many rows": (lambda r: _join([*r, r[-1]]), ["101 sample rows, but the command had 100"]),
    "text": (lambda r: _join(_edit(r, 5, "y", "abc")), ["line 5, column y", "'abc' is not a number"]),
    "inf": (lambda r: _join(_edit(r, 7, "z", "inf")), ["line 7, column z", "'inf' is not a finite number"]),
    "some cells empty": (lambda r: _join(_edit(r, 8, "x", "")), ["line 8, column x", "some cells"]),
    "ragged row": (lambda r: _join([*r[:4], r[4][:5], *r[5:]]), ["line 5", "5 cells, the header has 7"]),
    "empty file": (lambda r: "", ["the file is empty"]),
    "header alone": (lambda r: _join(r[:1]), ["line 1", "a header alone"]),
    "millimetres for metres": (
        lambda r: _join(_scaled(r, 1000.0)),
        ["line 2", "millimetres given for metres"],
    ),
    "tracker glitch": (
        lambda r: _join(_shifted(r, 40, 0.3)),
        ["line 40", "mm from where the nominal model puts the tool"],
    ),
    "not a unit quaternion": (
        lambda r: _join(_quaternion_scaled(r, 3, 1.1)),
        ["line 3, column qw", "the quaternion's norm is 1.1"],
    ),
    "not text": (lambda r: b"\xff\xfe\x00x", ["not a text (UTF-8) CSV file"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_record_refuses_a_bad_measurement_and_leaves_the_run_unchanged(waiting, tmp_path, capsys, case):
    stored, good = waiting
    run = tmp_path / "run"
    shutil.copytree(stored, run)
    make, needles = BAD[case]
    content = make(_cells(good))
    bad = tmp_path / "bad.csv"
    bad.write_bytes(content if isinstance(content, bytes) else content.encode())
    before = _snapshot(run)
    code = main(["record", str(run), str(bad)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith(f"ilc-pin: error: {bad}"), err
    for needle in needles:
        assert needle in err, err
    assert "Traceback" not in err
    assert _snapshot(run) == before
    # and the good file is recorded after it
    (tmp_path / "good.csv").write_text(good)
    assert main(["record", str(run), str(tmp_path / "good.csv")]) == 0
    assert len(_trials(run)) == 2


def test_record_refuses_a_file_sent_twice_and_a_missing_file(waiting, tmp_path, capsys):
    stored, _ = waiting
    run = tmp_path / "run"
    shutil.copytree(stored, run)
    before = _snapshot(run)
    again = tmp_path / "again.csv"
    again.write_bytes((run / "measured" / "trial_0001.csv").read_bytes())
    assert main(["record", str(run), str(again)]) == 2
    err = capsys.readouterr().err
    assert "identical to the measurement of trial 1" in err and err.count("\n") == 1
    assert main(["record", str(run), str(tmp_path / "missing.csv")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'missing.csv'}: no such file" in err and err.count("\n") == 1
    assert main(["record", str(tmp_path / "nowhere"), str(again)]) == 2
    assert "no run.json" in capsys.readouterr().err
    assert _snapshot(run) == before


def test_a_changed_command_file_is_refused(waiting, tmp_path, capsys):
    stored, good = waiting
    run = tmp_path / "run"
    shutil.copytree(stored, run)
    command = run / "commands" / "trial_0002.csv"
    rows = _cells(command.read_text())
    rows[3][1] = repr(float(rows[3][1]) + 0.01)
    command.write_text(_join(rows))
    before = _snapshot(run)
    (tmp_path / "good.csv").write_text(good)
    assert main(["record", str(run), str(tmp_path / "good.csv")]) == 2
    assert "not the command ilc-pin wrote for trial 2" in capsys.readouterr().err
    assert _snapshot(run) == before


def test_a_t_column_must_agree_with_the_reference(tmp_path, capsys):
    """A reference CSV with ``t`` is timed: a measurement's ``t`` must match it (in any column order)."""
    angles = np.linspace(0, 2 * np.pi, 20, endpoint=False)
    ref = tmp_path / "ref.csv"
    xy = [(float(0.62 + 0.03 * np.cos(a)), float(0.03 * np.sin(a))) for a in angles]
    ref.write_text("t,x,y,z\n" + "".join(f"{0.5 * k!r},{x!r},{y!r},0.59\n" for k, (x, y) in enumerate(xy)))
    run = tmp_path / "run"
    argv = ["run", "--nominal", NOMINAL, "--task", "position", "--reference", str(ref), "--plant", "manual"]
    assert _quiet([*argv, "--out", str(run)])[0] == 0
    measured = tmp_path / "m.csv"
    command = run / "commands" / "trial_0001.csv"
    assert main(["sim-robot", str(command), str(measured), *STAND_IN, "--task", "position"]) == 0
    rows = _cells(measured.read_text())  # a timed command: sim-robot writes t [s], then x, y, z
    assert rows[0] == ["t", "x", "y", "z"] and [r[0] for r in rows[1:]] == [repr(0.5 * k) for k in range(20)]
    timed = [["z", "t", "x", "y"]] + [[r[3], repr(0.5 * k), r[1], r[2]] for k, r in enumerate(rows[1:])]
    late = [list(r) for r in timed]
    late[4][1] = "1.6"  # sample 4 (line 5) is at t = 1.5 s
    (tmp_path / "late.csv").write_text(_join(late))
    before = _snapshot(run)
    capsys.readouterr()
    assert main(["record", str(run), str(tmp_path / "late.csv")]) == 2
    err = capsys.readouterr().err
    assert "line 5, column t" in err and "t = 1.6 s, but the reference's sample 4 is at t = 1.5 s" in err
    assert _snapshot(run) == before
    (tmp_path / "timed.csv").write_text(_join(timed))
    assert main(["record", str(run), str(tmp_path / "timed.csv")]) in (0, 1)
    (trial,) = _trials(run)
    np.testing.assert_allclose(trial.y, np.array([r[1:] for r in rows[1:]], dtype=float), rtol=0, atol=0)


# ---------------------------------------------------------------------------- failing plants
@pytest.mark.parametrize(
    ("mode", "extra", "code", "needles"),
    [
        ("fail", [], 1, ["trial 2: --plant-cmd exited with code 3: encoder fault on joint 3"]),
        ("nofile", [], 1, ["trial 2: --plant-cmd wrote no measurement file"]),
        ("hang", ["--plant-timeout", "3"], 1, ["trial 2: --plant-cmd did not finish within 3 s"]),
    ],
)
@pytest.mark.slow
def test_a_failing_plant_stops_the_run_and_resume_retries_the_trial(
    cmd_run, plant, tmp_path, mode, extra, code, needles, monkeypatch
):
    run = tmp_path / "run"
    if mode == "hang":
        # the plant's clock, faked: it stands still (every call of the plant, however slow this
        # machine, is within its 3 s) until trial 2's command hangs, then jumps an hour ahead
        from ilc_pin.runs import external

        def monotonic() -> float:
            hanging = (tmp_path / "hang.pid").exists() and not (tmp_path / "healed").exists()
            return 3600.0 if hanging else 0.0

        monkeypatch.setattr(external, "time", types.SimpleNamespace(monotonic=monotonic))
    got, out, err = _quiet([*RUN, "--out", str(run), "--plant-cmd", plant(mode), *extra])
    assert got == code, err
    assert "ilc-pin: the plant failed: " in err
    for needle in needles:
        assert needle in err, err
    assert f"1 finished trials kept in {run}; retry with: ilc-pin run --resume {run}" in err
    assert len(_trials(run)) == 1
    manifest = json.loads((run / RUN_FILE).read_text())
    assert manifest["status"] == "plant_failed" and manifest["pending"]["trial"] == 2
    if mode == "hang":  # the command was stopped, not left running
        pid = int((tmp_path / "hang.pid").read_text())
        assert _gone(pid)
    (tmp_path / "healed").touch()
    assert _quiet(["run", "--resume", str(run)])[0] == 0  # the same --plant-cmd, now working
    _same_trials(run, cmd_run[0])


@pytest.mark.slow
def test_a_refused_measurement_from_the_command_is_kept_and_exits_2(cmd_run, tmp_path):
    script = tmp_path / "mm.py"
    script.write_text(
        "import sys\nfrom ilc_pin.cli import main\n"
        "code = main(['sim-robot', *sys.argv[1:]])\n"
        "if sys.argv[1].endswith('trial_0002.csv'):\n"
        "    rows = [l.split(',') for l in open(sys.argv[2]).read().splitlines()]\n"
        "    rows[1:] = [[repr(1000 * float(v)) for v in r[:3]] + r[3:] for r in rows[1:]]\n"
        "    open(sys.argv[2], 'w').write('\\n'.join(','.join(r) for r in rows) + '\\n')\n"
        "sys.exit(code)\n"
    )
    run = tmp_path / "run"
    cmd = f"{PYTHON} {shlex.quote(str(script))} {{command}} {{measured}} " + " ".join(STAND_IN)
    code, _, err = _quiet([*RUN, "--out", str(run), "--plant-cmd", cmd])
    assert code == 2, err
    kept = run / "measured" / "trial_0002.refused.csv"
    assert (
        f"ilc-pin: refused the measurement: {kept}, line 2: " in err and "millimetres given for metres" in err
    )
    assert kept.is_file() and len(_trials(run)) == 1
    assert not (run / "measured" / "trial_0002.csv").exists()
    assert _quiet(["run", "--resume", str(run), "--plant-cmd", SIM])[0] == 0  # a fixed command
    _same_trials(run, cmd_run[0])


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.slow
def test_a_signal_during_a_plant_call_stops_it_and_resume_continues(cmd_run, plant, tmp_path, signum):
    run = tmp_path / "run"
    old = signal.getsignal(signal.SIGINT)
    if old is signal.SIG_IGN:  # a background pytest: the child would inherit an ignored SIGINT
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "ilc_pin.cli", *RUN, "--out", str(run), "--plant-cmd", plant("hang")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
    finally:
        if old is signal.SIG_IGN:
            signal.signal(signal.SIGINT, old)
    deadline = time.monotonic() + TIMEOUT
    while not (tmp_path / "hang.pid").exists():  # trial 2's command is running
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "the plant call never started"
        time.sleep(0.05)
    pid = int((tmp_path / "hang.pid").read_text())
    proc.send_signal(signum)
    try:  # the command sleeps 600 s: only stopping it lets the run end within TIMEOUT
        _, err = proc.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()  # the command itself goes at the plant fixture's teardown
        raise
    assert proc.returncode == 130, err.decode()
    assert f"stopped; 1 finished trials kept in {run}" in err.decode()
    assert _gone(pid)  # the command went with it
    assert json.loads((run / RUN_FILE).read_text())["status"] == "interrupted"
    assert len(_trials(run)) == 1
    (tmp_path / "healed").touch()
    assert _quiet(["run", "--resume", str(run)])[0] == 0
    _same_trials(run, cmd_run[0])


# ---------------------------------------------------------------------------- the stand-in itself
def test_the_stand_in_adds_the_offset_the_noise_and_the_drops_seeded(tmp_path):
    robot = load_robot(WORN, "tool")
    rng = np.random.default_rng(5)
    theta = robot.clip(rng.uniform(robot.lower, robot.upper, (400, robot.nq)))
    command = tmp_path / "trial_0007.csv"
    command.write_text(_join([robot.joint_names, *[[repr(float(v)) for v in q] for q in theta]]))
    exact, noisy, again = tmp_path / "exact.csv", tmp_path / "noisy.csv", tmp_path / "again.csv"
    stand_in = ["--urdf", WORN, "--ee", "tool", "--zero-offset", "joint2=0.001"]
    main(["sim-robot", str(command), str(exact), *stand_in])
    flags = [*stand_in, "--noise", "2e-5", "--drop", "0.1"]
    main(["sim-robot", str(command), str(noisy), *flags, "--seed", "4"])
    main(["sim-robot", str(command), str(again), *flags, "--seed", "4"])
    assert noisy.read_bytes() == again.read_bytes()  # seeded by (--seed, trial 7)
    y0 = np.genfromtxt(exact, delimiter=",", skip_header=1)
    y1 = np.genfromtxt(noisy, delimiter=",", skip_header=1)
    shifted = theta.copy()
    shifted[:, 1] += 0.001
    np.testing.assert_allclose(y0, [PoseTask().measure(robot, q) for q in shifted], atol=1e-15)
    dropped = np.isnan(y1).all(axis=1)
    assert 0.05 < dropped.mean() < 0.15 and not np.isnan(y1[~dropped]).any()
    d = y1[~dropped, :3] - y0[~dropped, :3]
    assert 1.7e-5 < d.std() < 2.3e-5 and abs(d.mean()) < 4e-6  # 0.02 mm per coordinate


def test_sim_robot_bad_input(tmp_path, capsys):
    command = tmp_path / "trial_0001.csv"
    command.write_text("a,b\n0,0\n")
    assert main(["sim-robot", str(command), str(tmp_path / "m.csv"), "--urdf", WORN, "--ee", "tool"]) == 2
    assert "is not the chain's joints" in capsys.readouterr().err
    assert main(["sim-robot", str(command), str(tmp_path / "m.csv"), "--urdf", WORN, "--ee", "tool",
                 "--noise", "-1"]) == 2  # fmt: skip
    assert "--noise must be >= 0" in capsys.readouterr().err
    assert not (tmp_path / "m.csv").exists()
