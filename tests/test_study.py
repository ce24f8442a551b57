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
import hashlib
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

from ilc_pin.calibration import chain_parameters, differences
from ilc_pin.cli import main
from ilc_pin.robot import load_robot
from ilc_pin.runs.settings import merge
from ilc_pin.studies import COLUMNS, StudyDesign, make_spec, run_batch, twin_changes
from ilc_pin.studies.design import parse_list
from ilc_pin.studies.store import PARTS, RESULTS_FILE, STUDY_FILE
from ilc_pin.studies.summary import groups

STUDY = ["study", "--robots", "3", "--wear-random", "0.005", "--seed", "7", "--gamma", "0.8,1",
         "--noise", "0,1e-3", "--max-trials", "6", "--tol", "1e-3"]  # fmt: skip
TIMEOUT = 180.0  # [s] only a hung process takes that long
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


def _hashes(directory: Path) -> dict[str, str]:
    return {
        str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def _design() -> StudyDesign:
    return StudyDesign(3, 0.005, 0.0, 7, (0.8, 1.0), ("paper",), (0.0, 1e-3))


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("study") / "two"
    code, stdout, stderr = _cli(*STUDY, "--workers", "2", "--out", str(out))
    assert code == 0, stderr
    return out, stdout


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
def test_local_clusters_of_1_and_2_workers_and_this_process_give_the_same_rows(two_workers, tmp_path):
    out2, stdout = two_workers
    rows2 = _rows(out2)
    assert [r["row"] for r in rows2] == list(range(12))
    code, _, stderr = _cli(*STUDY, "--workers", "1", "--out", str(tmp_path / "one"))
    assert code == 0, stderr
    rows1 = _rows(tmp_path / "one")
    # in this process, in another batching
    design = _design()
    spec = make_spec(merge({"max_trials": 6, "tol": 1e-3}), design)
    local = []
    for chunk in (design.rows()[:5], design.rows()[5:]):
        local += run_batch(spec, [(r.index, r.robot, r.gamma, r.law, r.noise) for r in chunk])["rows"]
    assert _stable(rows1) == _stable(rows2)
    for a, b in zip(_stable(local), _stable(rows2), strict=True):
        for key in a:
            if isinstance(a[key], float):
                assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-15), (a["row"], key)
            else:
                assert a[key] == b[key], (a["row"], key)
    # the rows say what happened: noise-free runs converge below tol, noisy ones stop on the
    # plateau or the cap at the noise; no violation anywhere
    for r in rows2:
        assert r["violations"] == 0 and r["trials"] <= 6 and r["wall_s"] > 0
        if r["noise"] == 0:
            assert r["converged"] and r["error_max"] == r["true_max"] < 1e-3 < r["error_first"]
        else:
            assert not r["converged"] and r["error_max"] > 1e-3 and r["status"] in ("plateau", "trial_cap")
        assert r["ik_converged"] + r["ik_unreachable"] + r["ik_iteration_cap"] == 61 * r["trials"]
    # models are built once per worker, not per task
    manifest = json.loads((out2 / STUDY_FILE).read_text())
    last = manifest["invocations"][-1]
    assert last["status"] == "complete" and last["tasks"] > 2
    assert len(last["builds"]) == 2 and set(last["builds"].values()) == {1}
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
def test_rerun_computes_nothing_and_a_changed_setting_is_refused(two_workers):
    out, _ = two_workers
    before = _hashes(out)
    code, stdout, stderr = _cli(*STUDY, "--workers", "2", "--out", str(out))
    assert code == 0, stderr
    assert "every row is stored: nothing to compute" in stdout
    assert _hashes(out)["results.parquet"] == before["results.parquet"]
    snapshot = _hashes(out)
    for change, named in (
        (["--gamma", "0.8"], "design.gammas"),
        (["--seed", "8"], "design.seed"),
        (["--max-trials", "7"], "stopping.max_trials"),
        (["--robot", "panda"], "experiment"),
    ):
        argv = [*STUDY, "--workers", "2", "--out", str(out)]
        for flag, value in zip(change[::2], change[1::2], strict=True):
            if flag in argv:
                argv[argv.index(flag) + 1] = value
            else:
                argv += [flag, value]
        code, _, stderr = _cli(*argv)
        assert code == 2 and named in stderr and stderr.count("\n") == 1, stderr
        assert _hashes(out) == snapshot


def _wait(predicate, proc: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not predicate():
        if proc.poll() is not None:
            pytest.fail(f"the study ended (exit {proc.returncode}) before {what}")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"no {what} within {TIMEOUT} s")
        time.sleep(0.02)


def _stored_rows(out: Path) -> dict[int, dict]:
    rows: dict[int, dict] = {}
    files = ([out / RESULTS_FILE] if (out / RESULTS_FILE).exists() else []) + sorted(
        (out / PARTS).glob("*.parquet")
    )
    for f in files:
        rows.update({r["row"]: r for r in pq.read_table(f).to_pylist()})
    return rows


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGINT])
def test_a_killed_study_keeps_its_rows_and_the_rerun_computes_only_the_missing(tmp_path, two_workers, signum):
    out = tmp_path / "killed"
    argv = [sys.executable, "-m", "ilc_pin.cli", *STUDY, "--workers", "1", "--batch", "1", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        _wait(lambda: len(list((out / PARTS).glob("*.parquet"))) >= 2, proc, "two stored rows")
        if signum == signal.SIGKILL:
            os.killpg(proc.pid, signal.SIGKILL)  # the study and its cluster, at once
            proc.wait(timeout=30)
        else:
            proc.send_signal(signal.SIGINT)
            _, stderr = proc.communicate(timeout=60)
            assert proc.returncode == 130, stderr
            assert b"rows kept in" in stderr and b"rerun the same command" in stderr
            assert json.loads((out / STUDY_FILE).read_text())["status"] == "interrupted"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    kept = _stored_rows(out)
    assert 2 <= len(kept) < 12
    code, stdout, stderr = _cli(*STUDY, "--workers", "1", "--out", str(out))
    assert code == 0, stderr
    assert f"({len(kept)} rows stored, {12 - len(kept)} to compute)" in stdout
    manifest = json.loads((out / STUDY_FILE).read_text())
    assert manifest["invocations"][-1]["rows"] == 12 - len(kept)
    rows = _rows(out)
    assert [r["row"] for r in rows] == list(range(12))
    for r in rows:  # the kept rows untouched (their wall time too), and every row the study's
        if r["row"] in kept:
            assert r == kept[r["row"]]
    assert _stable(rows) == _stable(_rows(two_workers[0]))
    assert not list(out.glob(".*.tmp")) and not (out / PARTS).exists()


# ---------------------------------------------------------------------------- an existing cluster
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_study_on_an_existing_scheduler_survives_a_lost_worker(tmp_path, two_workers):
    dask = Path(sys.executable).parent / "dask"
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "cluster.log", "wb")  # noqa: SIM115 - closed below
    procs = [
        subprocess.Popen(
            [str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            stdout=log,
            stderr=log,
            start_new_session=True,
        )  # fmt: skip
    ]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        str(dask),
                        "worker",
                        address,
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--no-nanny",
                    ],
                    stdout=log,
                    stderr=log,
                    start_new_session=True,
                )  # fmt: skip
            )
        out = tmp_path / "remote"
        argv = [sys.executable, "-m", "ilc_pin.cli", *STUDY, "--scheduler", address, "--batch", "1", "--out",
                str(out)]  # fmt: skip
        study = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        try:
            _wait(lambda: len(list((out / PARTS).glob("*.parquet"))) >= 2, study, "two stored rows")
            procs[1].kill()  # a worker lost in the middle of the study
            stdout, stderr = study.communicate(timeout=TIMEOUT)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(study.pid, signal.SIGKILL)
        assert study.returncode == 0, stderr.decode()
        assert _stable(_rows(out)) == _stable(_rows(two_workers[0]))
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
def test_bad_flags_exit_2_with_one_line_and_write_nothing(tmp_path, extra, message):
    out = tmp_path / "out"
    argv = [*STUDY, "--out", str(out)]
    for flag, value in zip(extra[::2], extra[1::2], strict=True):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    code, stdout, stderr = _cli(*argv)
    assert code == 2 and message in stderr and stderr.count("\n") == 1 and "Traceback" not in stderr, stderr
    assert not out.exists()


def test_an_output_that_is_not_a_study_is_refused(tmp_path):
    run = tmp_path / "run"
    assert main(["run", "--max-trials", "1", "--out", str(run)]) in (0, 1)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    afile = tmp_path / "file"
    afile.write_text("x")
    for out, message in ((run, "holds a learning run"), (other, "is not empty"), (afile, "not a directory")):
        before = _hashes(tmp_path)
        code, _, stderr = _cli(*STUDY, "--out", str(out))
        assert code == 2 and message in stderr and stderr.count("\n") == 1, stderr
        assert _hashes(tmp_path) == before


def test_a_scheduler_that_does_not_answer_is_one_line_and_nothing_written(tmp_path):
    port = _free_port()  # nothing listens there
    out = tmp_path / "out"
    code, _, stderr = _cli(*STUDY, "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(out))
    assert code == 2 and f"--scheduler tcp://127.0.0.1:{port}: cannot connect" in stderr, stderr
    assert stderr.count("\n") == 1 and not out.exists()


def test_without_dask_the_study_names_the_install_command(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    code, _, stderr = _cli(*STUDY, "--out", str(tmp_path / "out"))
    assert code == 2 and "pip install 'dask[distributed]' pyarrow" in stderr and stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()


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
