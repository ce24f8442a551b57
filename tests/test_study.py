"""``ilc-pin study`` on Dask (issue 16): the twins and the grid, one row per run whatever runs it
(this process, a local cluster of 1 or 2 workers, an existing scheduler with its workers), loss-
free resumption after a kill, a lost worker, a changed setting refused, and bad flags.

The study: the bundled planar 4-link arm (the paper's profile: figure-eight, Eq. 23 limits),
twins worn by N(0, (5 mm)^2) per origin coordinate, gains 0.8 and 1, noise 0 and 1 mm, stop below
1 mm (max) or after 6 trials, so that a row takes a few tens of milliseconds: the noise-free runs
converge (in 4-5 trials), the noisy ones cannot (a max over 61 samples of 1 mm noise).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pyarrow.parquet as pq
import pytest
from snapshot import refused, snapshot, with_flags

from ilc_pin.calibration import chain_parameters, differences
from ilc_pin.cli import main
from ilc_pin.robot import Robot, load_robot
from ilc_pin.runs.settings import merge
from ilc_pin.studies import COLUMNS, StudyDesign, make_spec, run_batch, twin_changes
from ilc_pin.studies.design import parse_list
from ilc_pin.studies.store import PARTS, RESULTS_FILE, STUDY_FILE
from ilc_pin.studies.summary import groups
from ilc_pin.trajectory import figure_eight

STUDY = ["study", "--robots", "3", "--wear-random", "0.005", "--seed", "7", "--gamma", "0.8,1",
         "--noise", "0,1e-3", "--max-trials", "6", "--tol", "1e-3"]  # fmt: skip
TIMEOUT = 180.0  # [s] only a hung process takes that long
EQ23 = np.array([np.pi / 2, np.pi / 2, np.pi / 5, np.pi / 10])  # [rad] the paper's |theta_k| bounds
VOLATILE = ("wall_s",)  # the only column that may differ between identical studies


def _cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _rows(directory: Path) -> list[dict]:
    table = pq.read_table(directory / RESULTS_FILE)
    assert table.column_names == list(COLUMNS)
    return table.to_pylist()


def _stable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


def _design() -> StudyDesign:
    return StudyDesign(3, 0.005, 0.0, 7, (0.8, 1.0), ("paper",), (0.0, 1e-3))


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("study") / "two"
    code, stdout, stderr = _cli(*STUDY, "--workers", "2", "--out", str(out))
    assert code == 0, stderr
    return out, stdout


@pytest.fixture(scope="module")
def rows_here() -> list[dict]:
    """The study's 12 rows run in this process, in one batch: what any way of running it must give
    (the first test below shows that 1 and 2 workers give them, to the bit)."""
    design = _design()
    spec = make_spec(merge({"max_trials": 6, "tol": 1e-3}), design)
    return run_batch(spec, [(r.index, r.robot, r.gamma, r.law, r.noise) for r in design.rows()])["rows"]


# ---------------------------------------------------------------------------- the design
def test_twin_k_is_rebuilt_alone_from_seed_and_k():
    nominal = load_robot(Path(__file__).parents[1] / "urdf" / "planar_4link_nominal.urdf", "tool")
    params = chain_parameters(nominal)
    design = StudyDesign(50, 0.005, 0.002, 7, (1.0,), ("paper",), (0.0,))
    a = twin_changes(params, 0.005, 0.002, 7, 3)
    assert a == twin_changes(params, 0.005, 0.002, 7, 3)  # the same twin, drawn alone
    assert a != twin_changes(params, 0.005, 0.002, 7, 4) and a != twin_changes(params, 0.005, 0.002, 8, 3)
    # the twin's chain differs from the nominal's by exactly the drawn changes: the joints'
    # origins (and zero offsets), and the tool frame's offset in the last link
    twin = design.twin(nominal, params, 3)
    drawn = np.array([a.get(f"{p.joint}.{p.kind}", 0.0) for p in params])
    np.testing.assert_allclose(differences(nominal, twin)[:16], drawn[:16], atol=1e-12)
    assert [p.joint for p in params[16:]] == ["tool_joint"] * 3
    q = np.array([0.3, -0.4, 0.5, 0.2])

    def tool_in_last_link(robot):
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMi[robot.model.njoints - 1].actInv(data.oMf[robot.frame_id]).translation

    np.testing.assert_allclose(tool_in_last_link(twin) - tool_in_last_link(nominal), drawn[16:], atol=1e-12)
    # and the draws have the stated spread: origins N(0, 5 mm^2), zero offsets N(0, 2 mrad^2)
    draws = [twin_changes(params, 0.005, 0.002, 7, k) for k in range(400)]
    origin = np.array([v for d in draws for key, v in d.items() if not key.endswith(".zero")])
    zero = np.array([v for d in draws for key, v in d.items() if key.endswith(".zero")])
    assert len(zero) == 400 * 4 and len(origin) == 400 * 15
    assert abs(origin.std() / 0.005 - 1) < 0.05 and abs(origin.mean()) < 3 * 0.005 / np.sqrt(len(origin))
    assert abs(zero.std() / 0.002 - 1) < 0.06


def test_rows_are_the_product_robot_major():
    design = StudyDesign(2, 0.01, 0.0, 0, (0.5, 1.0), ("paper", "model"), (0.0, 1e-4, 1e-3))
    rows = design.rows()
    assert design.size == len(rows) == 24
    assert [r.index for r in rows] == list(range(24))
    assert [r.robot for r in rows] == [0] * 12 + [1] * 12
    assert {(r.robot, r.gamma, r.law, r.noise) for r in rows} == {
        (k, g, law, s)
        for k in (0, 1)
        for g in (0.5, 1.0)
        for law in ("paper", "model")
        for s in (0, 1e-4, 1e-3)
    }
    # noise is seeded per twin (paired across gains, laws and levels), not by the wear's stream
    assert design.noise_seed(0) == StudyDesign(9, 0.02, 0.0, 0, (1.0,), ("paper",), (0.0,)).noise_seed(0)
    assert design.noise_seed(0) != design.noise_seed(1)


def test_value_lists_are_checked():
    assert parse_list("--gamma", "0.5, 1,1.5", strict=True) == [0.5, 1.0, 1.5]
    for text in ("0.5,x", "1,1", "0,1", "-1", "nan", "inf", ""):
        with pytest.raises(Exception) as info:
            parse_list("--gamma", text, strict=True)
        assert "--gamma" in str(info.value)


# ---------------------------------------------------------------------------- one row, wherever it runs
def _last_commands(monkeypatch) -> dict[int, tuple[Robot, np.ndarray]]:
    """Row index -> (its twin, its last trial's joints), filled by the rows run in this process."""
    from ilc_pin.studies import runner

    seen: dict[int, tuple[Robot, np.ndarray]] = {}
    run_row, learner = runner.run_row, runner.Learner
    current: list = []

    class Spy(learner):
        def result(self):
            result = super().result()
            seen[current[0].index] = (current[1], result.trials[-1].theta.copy())
            return result

    def spied(ctx, row, twin=None):
        twin = twin if twin is not None else ctx.design.twin(ctx.wear_model, ctx.parameters, row.robot)
        current[:] = [row, twin]
        return run_row(ctx, row, twin)

    monkeypatch.setattr(runner, "Learner", Spy)
    monkeypatch.setattr(runner, "run_row", spied)
    return seen


def _fk_xy(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """(N, 2) tool positions [m] by Pinocchio's forward kinematics, sample by sample."""
    data = robot.model.createData()
    out = []
    for q in theta:
        pin.framesForwardKinematics(robot.model, data, q)
        out.append(data.oMf[robot.model.getFrameId("tool")].translation[:2].copy())
    return np.array(out)


@pytest.mark.slow
def test_local_clusters_of_1_and_2_workers_and_this_process_give_the_same_rows(
    two_workers, rows_here, tmp_path, monkeypatch
):
    out2, stdout = two_workers
    rows2 = _rows(out2)
    assert [r["row"] for r in rows2] == list(range(12))
    code, _, stderr = _cli(*STUDY, "--workers", "1", "--out", str(tmp_path / "one"))
    assert code == 0, stderr
    rows1 = _rows(tmp_path / "one")
    # in this process, in another batching
    design = _design()
    spec = make_spec(merge({"max_trials": 6, "tol": 1e-3}), design)
    last = _last_commands(monkeypatch)
    local = []
    for chunk in (design.rows()[:5], design.rows()[5:]):
        local += run_batch(spec, [(r.index, r.robot, r.gamma, r.law, r.noise) for r in chunk])["rows"]
    # the same rows, to the bit (the docs' promise), wherever and however batched
    assert _stable(rows1) == _stable(rows2) == _stable(local) == _stable(rows_here)
    # the rows say what happened: noise-free runs converge below tol, noisy ones stop on the
    # plateau or the cap at the noise; no violation anywhere
    reference = figure_eight()  # the study's default reference: Eq. 24, 61 samples
    assert sorted(last) == list(range(12))
    for r in rows2:
        twin, theta = last[r["row"]]
        assert theta.shape == (61, 4)
        # the last commands inside Eq. 23's limits, and their error on the twin by its own FK
        assert np.all(np.abs(theta) <= EQ23), r["row"]
        true_max = np.linalg.norm(reference - _fk_xy(twin, theta), axis=1).max()
        assert r["true_max"] == pytest.approx(true_max, rel=1e-12, abs=1e-15), r["row"]
        assert r["violations"] == 0 and r["trials"] <= 6 and r["wall_s"] > 0
        if r["noise"] == 0:
            assert r["converged"] and r["error_max"] == r["true_max"] < 1e-3 < r["error_first"]
        else:  # the measured error is the noise's, well above where the tool is
            assert not r["converged"] and r["error_max"] > 1e-3 and r["status"] in ("plateau", "trial_cap")
            assert r["true_max"] < r["error_max"]
        assert r["ik_converged"] + r["ik_unreachable"] + r["ik_iteration_cap"] == 61 * r["trials"]
    # models are built once per worker, not per task
    manifest = json.loads((out2 / STUDY_FILE).read_text())
    last_call = manifest["invocations"][-1]
    assert last_call["status"] == "complete" and last_call["tasks"] > 2
    assert len(last_call["builds"]) == 2 and set(last_call["builds"].values()) == {1}
    assert manifest["identity"]["experiment"]["nominal_sha256"]
    assert not (out2 / PARTS).exists()  # merged into results.parquet


def test_summary_holds_the_groups_of_the_rows(two_workers):
    out, stdout = two_workers
    rows = _rows(out)
    text = (out / "summary.md").read_text()
    for g in groups(rows):
        members = [r for r in rows if (r["law"], r["noise"], r["gamma"]) == (g.law, g.noise, g.gamma)]
        assert g.runs == len(members) == 3
        done = [r["trials"] for r in members if r["converged"]]
        assert g.converged == len(done) / 3
        if done:
            assert g.trials_median == np.median(done)
        assert g.floor == np.median([r["true_max"] for r in members])
        assert f"| {g.law} | {g.noise:g} | {g.gamma:g} | 3 | {100 * g.converged:.0f} % |" in text
    import matplotlib.image as mpimg

    for name in ("trials_vs_gamma", "success_rate", "error_floor"):
        image = mpimg.imread(out / f"{name}.png")
        assert image.shape[0] > 100 and image.shape[1] > 100 and image.std() > 0.05
        assert f"({name}.png)" in text
    assert "12 of 12" in text or "runs: 12 of 12" in text


# ---------------------------------------------------------------------------- resumption
def test_rerun_computes_nothing_and_a_changed_setting_is_refused(two_workers, capsys):
    out, _ = two_workers
    before = snapshot(out)
    code, stdout, stderr = _cli(*STUDY, "--workers", "2", "--out", str(out))
    assert code == 0, stderr
    assert "every row is stored: nothing to compute" in stdout
    assert snapshot(out)["results.parquet"] == before["results.parquet"]
    for change, named in (
        (["--gamma", "0.8"], "design.gammas"),
        (["--seed", "8"], "design.seed"),
        (["--max-trials", "7"], "stopping.max_trials"),
        (["--robot", "panda"], "experiment"),
    ):
        refused(with_flags([*STUDY, "--workers", "2", "--out", str(out)], change), capsys, out, named)


def _wait(predicate, proc: subprocess.Popen, what: str, log: Path) -> None:
    """Wait for ``predicate()``; fail, with the end of the study's ``log``, if the study ends or
    TIMEOUT passes first."""
    deadline = time.monotonic() + TIMEOUT
    while not predicate():
        if proc.poll() is not None:
            pytest.fail(f"the study ended (exit {proc.returncode}) before {what}: {log.read_text()[-2000:]}")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"no {what} within {TIMEOUT} s: {log.read_text()[-2000:]}")
        time.sleep(0.02)


def _stored_rows(out: Path) -> dict[int, dict]:
    rows: dict[int, dict] = {}
    files = ([out / RESULTS_FILE] if (out / RESULTS_FILE).exists() else []) + sorted(
        (out / PARTS).glob("*.parquet")
    )
    for f in files:
        rows.update({r["row"]: r for r in pq.read_table(f).to_pylist()})
    return rows


# a Dask worker preload (``dask worker --preload FILE``, or the config key distributed.worker.preload
# for a local cluster's workers): the first two tasks to start (whichever rows, on whichever worker:
# each claims a slot file, atomically) run; every later one says so in a file
# ``waiting-<row>-<pid>`` beside the gate and waits until the gate file exists. Two rows are then
# stored while the rest are held, so a kill lands in the middle of the study whatever the
# machine's speed and whatever order Dask runs the tasks in.
GATE = """
import os, time
from pathlib import Path

GATE = Path({gate!r})


def _claim_a_slot():
    for k in range(2):
        try:
            os.close(os.open(GATE.parent / f"slot-{{k}}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            return True
        except FileExistsError:
            continue
    return False


def dask_setup(worker):
    from ilc_pin.studies import runner

    run_batch = runner.run_batch

    def gated(spec, rows):
        if not _claim_a_slot():
            (GATE.parent / f"waiting-{{rows[0][0]}}-{{os.getpid()}}").touch()
            deadline = time.monotonic() + {timeout}
            while not GATE.exists() and time.monotonic() < deadline:
                time.sleep(0.02)
        return run_batch(spec, rows)

    runner.run_batch = gated  # the task's function is sent by reference: the worker finds this one
"""


def _gate(directory: Path) -> tuple[Path, Path]:
    """``(preload file, gate file)`` in ``directory``; the gate is closed until it is created."""
    directory.mkdir(parents=True, exist_ok=True)
    gate = directory / "open"
    preload = directory / "gate.py"
    preload.write_text(GATE.format(gate=str(gate), timeout=TIMEOUT))
    return preload, gate


def _waiting(directory: Path) -> list[tuple[int, int]]:
    """``(row, worker pid)`` of the tasks held at the gate."""
    return [tuple(int(v) for v in p.name.split("-")[1:]) for p in directory.glob("waiting-*")]


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGINT])
@pytest.mark.slow
def test_a_killed_study_keeps_its_rows_and_the_rerun_computes_only_the_missing(tmp_path, rows_here, signum):
    out = tmp_path / "killed"
    preload, _ = _gate(tmp_path / "gate")  # never opened: two rows only, then the kill
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__PRELOAD": json.dumps([str(preload)])}
    argv = [sys.executable, "-m", "ilc_pin.cli", *STUDY, "--workers", "1", "--batch", "1", "--out", str(out)]
    log = tmp_path / "study.log"  # a file, not a pipe: a pipe nobody reads can fill and block the study
    with log.open("wb") as sink:
        proc = subprocess.Popen(argv, stdout=sink, stderr=sink, start_new_session=True, env=env)
    try:
        _wait(
            lambda: len(list((out / PARTS).glob("*.parquet"))) >= 2 and _waiting(tmp_path / "gate"),
            proc,
            "two stored rows and a third held",
            log,
        )
        if signum == signal.SIGKILL:
            os.killpg(proc.pid, signal.SIGKILL)  # the study and its cluster, at once
            proc.wait(timeout=30)
        else:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=TIMEOUT)
            stderr = log.read_text()
            assert proc.returncode == 130, stderr
            assert "rows kept in" in stderr and "rerun the same command" in stderr
            assert json.loads((out / STUDY_FILE).read_text())["status"] == "interrupted"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    kept = _stored_rows(out)
    assert len(kept) == 2  # what was stored when the kill came, no more, no less
    code, stdout, stderr = _cli(*STUDY, "--workers", "1", "--out", str(out))  # no gate here
    assert code == 0, stderr
    assert "(2 rows stored, 10 to compute)" in stdout
    manifest = json.loads((out / STUDY_FILE).read_text())
    assert manifest["invocations"][-1]["rows"] == 10
    rows = _rows(out)
    assert [r["row"] for r in rows] == list(range(12))
    for r in rows:  # the kept rows untouched (their wall time too), and every row the study's
        if r["row"] in kept:
            assert r == kept[r["row"]]
    assert _stable(rows) == _stable(rows_here)
    assert not list(out.glob(".*.tmp")) and not (out / PARTS).exists()


# ---------------------------------------------------------------------------- an existing cluster
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_study_on_an_existing_scheduler_survives_a_lost_worker(tmp_path, rows_here):
    dask = Path(sys.executable).parent / "dask"
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    preload, gate = _gate(tmp_path / "gate")
    log = open(tmp_path / "cluster.log", "wb")  # noqa: SIM115 - closed below
    scheduler = [str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]
    worker = [str(dask), "worker", address, "--nworkers", "1", "--nthreads", "1", "--host", "127.0.0.1",
              "--no-dashboard", "--no-nanny", "--preload", str(preload)]  # fmt: skip
    procs = [subprocess.Popen(scheduler, stdout=log, stderr=log, start_new_session=True)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(worker, stdout=log, stderr=log, start_new_session=True))
        out = tmp_path / "remote"
        argv = [sys.executable, "-m", "ilc_pin.cli", *STUDY, "--scheduler", address, "--batch", "1", "--out",
                str(out)]  # fmt: skip
        study_log = tmp_path / "study.log"
        with study_log.open("wb") as sink:
            study = subprocess.Popen(argv, stdout=sink, stderr=sink, start_new_session=True)
        try:
            # two rows stored, and both workers hold a row at the gate: the lost worker's row is
            # in flight when it goes, and must be run again by the other
            _wait(
                lambda: (
                    len(list((out / PARTS).glob("*.parquet"))) >= 2
                    and {pid for _, pid in _waiting(tmp_path / "gate")} == {procs[1].pid, procs[2].pid}
                ),
                study,
                "two stored rows and a row held on each worker",
                study_log,
            )
            procs[1].kill()  # a worker lost in the middle of the study, a row in its hands
            procs[1].wait(timeout=30)
            gate.touch()
            study.wait(timeout=TIMEOUT)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(study.pid, signal.SIGKILL)
        assert study.returncode == 0, study_log.read_text()
        lost = [row for row, pid in _waiting(tmp_path / "gate") if pid == procs[1].pid]
        assert lost and all(row in {r["row"] for r in _rows(out)} for row in lost)
        assert _stable(_rows(out)) == _stable(rows_here)
        # nothing was started or stopped there: the scheduler and the other worker still run
        assert procs[0].poll() is None and procs[2].poll() is None
        from distributed import Client

        with Client(address, timeout="10s") as client:
            assert len(client.nthreads()) == 1
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        log.close()
    assert all(p.poll() is not None for p in procs)


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "extra, message",
    [
        (["--robots", "0"], "--robots must be >= 1"),
        (["--wear-random", "-0.001"], "--wear-random must be a finite number >= 0"),
        (["--wear-random", "0"], "the twins would all be the nominal"),
        (["--gamma", "0.5,abc"], "--gamma '0.5,abc': 'abc' is not a number"),
        (["--gamma", "0"], "--gamma '0': every value must be a finite number > 0"),
        (["--law", "paper,fancy"], "--law 'paper,fancy': give one or more of paper, model"),
        (["--noise", "0,-0.001"], "--noise '0,-0.001': every value must be a finite number >= 0"),
        (["--workers", "0"], "--workers must be >= 1"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "give either --workers"),
        (["--scheduler", "127.0.0.1:8786"], "give an address like tcp://HOST:PORT"),
        (["--batch", "0"], "--batch must be >= 1"),
        (["--robot", "nonesuch"], "unknown --robot 'nonesuch'"),
        (["--ee", "nonesuch"], "nonesuch"),
        (["--max-trials", "0"], "--max-trials must be >= 1"),
    ],
)
def test_bad_flags_exit_2_with_one_line_and_write_nothing(tmp_path, extra, message, capsys):
    out = tmp_path / "out"
    argv = [*STUDY, "--out", str(out)]
    for flag, value in zip(extra[::2], extra[1::2], strict=True):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    refused(argv, capsys, tmp_path, message)  # tmp_path/out not made


def test_an_output_that_is_not_a_study_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "--max-trials", "1", "--out", str(run)]) in (0, 1)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    afile = tmp_path / "file"
    afile.write_text("x")
    for out, message in ((run, "holds a learning run"), (other, "is not empty"), (afile, "not a directory")):
        refused([*STUDY, "--out", str(out)], capsys, tmp_path, message)


def test_a_scheduler_that_does_not_answer_is_one_line_and_nothing_written(tmp_path, capsys, monkeypatch):
    import distributed

    client = distributed.Client

    def impatient(address, timeout=None, **kwargs):  # the study's 10 s of retries, in 1 s
        return client(address, timeout="1s", **kwargs)

    monkeypatch.setattr(distributed, "Client", impatient)
    port = _free_port()  # nothing listens there
    argv = [*STUDY, "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "out")]
    refused(argv, capsys, tmp_path, f"--scheduler tcp://127.0.0.1:{port}: cannot connect")


def test_without_dask_the_study_names_the_install_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    refused(
        [*STUDY, "--out", str(tmp_path / "out")], capsys, tmp_path, "pip install 'dask[distributed]' pyarrow"
    )


@pytest.mark.slow
def test_the_scaling_benchmark_runs_and_finds_the_same_rows():
    script = Path(__file__).parents[1] / "scripts" / "bench_study.py"
    done = subprocess.run(
        [sys.executable, str(script), "--robots", "2", "--repeats", "1"],
        capture_output=True, text=True, timeout=TIMEOUT,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "study: 4 rows (2 twins x 2 gains), median of 1 repeats" in done.stdout
    assert "speed-up of 2 workers over 1:" in done.stdout
    assert "rows identical with 1 and 2 workers, in every repeat: True" in done.stdout


@pytest.mark.slow
def test_the_local_cluster_listens_on_the_loopback_only():
    import psutil

    from ilc_pin.studies.engine import _connect

    client, cluster = _connect(2, None)
    try:
        me = psutil.Process()
        listening = [
            c.laddr.ip
            for p in [me, *me.children(recursive=True)]
            for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert len(client.nthreads()) == 2
        assert len(listening) >= 3 and set(listening) == {"127.0.0.1"}, listening  # scheduler + workers
    finally:
        client.close()
        cluster.close()


def test_the_plots_keep_equal_series_side_by_side(tmp_path, monkeypatch):
    """Four (law, noise) series with the same values (every run converged in 3 trials): each is
    drawn, with its own marker, at its gains offset sideways by at most 2.5 % of the gain range
    (none on top of another); the values are the groups'."""
    import ilc_pin.studies.summary as summary

    rows = [
        {
            "law": law,
            "noise": noise,
            "gamma": gamma,
            "trials": 3,
            "converged": True,
            "true_max": 1e-7,
            "violations": 0,
        }
        for law in ("paper", "model")
        for noise in (0.0, 2e-5)
        for gamma in (0.8, 1.0, 1.2)
        for _ in range(2)
    ]
    figures = {}
    monkeypatch.setattr(summary, "_save", lambda fig, path: figures.setdefault(path.name, fig) and path)
    summary.write_plots(rows, tmp_path)
    for name in ("trials_vs_gamma.png", "success_rate.png"):
        lines = figures[name].axes[0].get_lines()
        assert len(lines) == 4
        assert len({ln.get_marker() for ln in lines}) == 4
        xs = [tuple(ln.get_xdata()) for ln in lines]
        assert len(set(xs)) == 4  # no two series at the same places
        for x in xs:
            np.testing.assert_allclose(x, [0.8, 1.0, 1.2], atol=0.025 * 0.4 + 1e-12)
        expected = 3.0 if name == "trials_vs_gamma.png" else 100.0
        assert all(np.all(ln.get_ydata() == expected) for ln in lines)
    lines = figures["error_floor.png"].axes[0].get_lines()
    assert len(lines) == 6 and len({tuple(ln.get_xdata()) for ln in lines}) == 6


def test_progress_shows_rows_rate_and_time_left_after_a_few_seconds():
    """Nothing in the first 3 s; then, without a terminal, a line every 10 s: the rows so far
    (before the first: the time waited), the rate over the invocation, the time left at it."""
    import io

    from ilc_pin.cli.study import Progress

    now = [100.0]
    out = io.StringIO()
    progress = Progress(8, 0, stream=out, tty=False, clock=lambda: now[0])
    for t in (101.0, 102.9):
        now[0] = t
        progress.tick()
    assert out.getvalue() == ""
    now[0] = 104.0
    progress.tick()
    assert out.getvalue() == "study: 0/8 rows after 4 s (the workers start up first)\n"
    now[0] = 105.0
    progress(2)
    progress.tick()  # 1 s after the last line: not yet
    now[0] = 115.0
    progress.tick()
    rate = 2 / 15
    left = 6 / rate
    assert out.getvalue().splitlines()[-1] == (
        f"study: 2/8 rows, {rate:.2g} rows/s, {int(left // 60)}:{int(left % 60):02d} left"
    )
    assert len(out.getvalue().splitlines()) == 2
    progress.close()
