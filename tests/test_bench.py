"""The benchmark runs on a tiny size and writes its table; speed itself is never asserted."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF

from ilc_pin import bench
from ilc_pin.cli import main
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight

TINY = ["bench", "--repeats", "1", "--samples-a", "6", "--samples-b", "5", "--scaling", "6,9"]


def _slsqp_planar(robot, samples, start):
    """Eqs. 9-13 on the planar arm by SciPy's SLSQP with the analytic Jacobian, written here
    independently of the benchmark: (N, nq) joints, warm-started sample to sample."""
    from scipy.optimize import Bounds, minimize

    model, data, frame = robot.model, robot.model.createData(), robot.frame_id
    out, prev = [], start
    for y in samples:

        def fun(q, y=y):
            pin.framesForwardKinematics(model, data, q)
            return data.oMf[frame].translation[:2] - y

        def jac(q):
            return pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:2]

        res = minimize(
            lambda q: float((q - 1e-3) @ (q - 1e-3)), prev, jac=lambda q: 2 * (q - 1e-3), method="SLSQP",
            bounds=Bounds(robot.lower, robot.upper), constraints=[{"type": "eq", "fun": fun, "jac": jac}],
            options={"ftol": 1e-12, "maxiter": 200},
        )  # fmt: skip
        out.append(res.x)
        prev = res.x
    return np.array(out)


def _check_problem_a(rows):
    """Problem A's reported residuals, objectives and violations against our own solves."""
    robot = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    samples = figure_eight(n_intervals=5)  # 6 samples
    start = IKSolver(robot, PlanarTask()).solve(samples[0]).theta  # sample 0's optimum
    theta = IKSolver(robot, PlanarTask()).solve_path(samples, start).theta
    data = robot.model.createData()
    residual = []
    for q, y in zip(theta, samples, strict=True):
        pin.framesForwardKinematics(robot.model, data, q)
        residual.append(np.linalg.norm(data.oMf[robot.frame_id].translation[:2] - y))
    g_ours = ((theta - 1e-3) ** 2).sum(axis=1)  # Eq. 9 per sample [rad^2]
    g_slsqp = ((_slsqp_planar(robot, samples, start) - 1e-3) ** 2).sum(axis=1)
    ours = rows["ilc_pin"]
    assert ours["residual_max"] == pytest.approx(max(residual), rel=1e-6, abs=1e-15)
    assert ours["objective_sum"] == pytest.approx(g_ours.sum(), rel=1e-12)
    assert rows["slsqp"]["objective_sum"] == pytest.approx(g_slsqp.sum(), abs=1e-9)
    assert ours["objective_gap_max"] == pytest.approx((g_ours - g_slsqp).max(), abs=1e-9)
    outside = (theta < robot.lower) | (theta > robot.upper)
    assert ours["violations"] == int(outside.sum()) == 0


def test_bench_runs_on_a_tiny_size_and_reports_what_it_measured(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main([*TINY, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    report = json.loads(out.read_text())
    assert set(report["problems"]) == {"A", "B"}
    for name, samples in (("A", 6), ("B", 5)):
        prob = report["problems"][name]
        assert prob["samples"] == samples and prob["label"] in printed
        rows = prob["solvers"]
        assert list(rows) == list(bench.SOLVERS)
        ours = rows["ilc_pin"]
        # the package reaches SLSQP's optimum, to the residual the benchmark asks for, in the box
        assert ours["residual_max"] < 1e-9 and ours["reached_1e-9"] == 1.0
        assert ours["objective_gap_max"] <= 1e-6
        assert ours["violations"] == 0
        # ilc_pin's per-sample time is the trial's time / N: with one repeat, median = p90 = mean
        assert ours["median_us"] == pytest.approx(ours["mean_us"], rel=1e-12)
        assert ours["p90_us"] == pytest.approx(ours["mean_us"], rel=1e-12)
        slsqp = rows["slsqp"]
        for solver, row in rows.items():
            # every solver has its printed row, with the median and the largest residual of the JSON
            pattern = rf"^  {re.escape(solver)} +{row['median_us']:.1f} .* {row['residual_max']:.1e} "
            assert re.search(pattern, printed, re.MULTILINE), solver
            assert row["iterations_median"] >= 1  # the warm starts are not already solutions
            # the share below 1e-9 is all of them exactly when the largest residual is below 1e-9
            assert (row["reached_1e-9"] == 1.0) == (row["residual_max"] < 1e-9)
            if solver != "slsqp":  # the mean of the per-sample gaps lies between their extremes
                mean_gap = (row["objective_sum"] - slsqp["objective_sum"]) / samples
                assert row["objective_gap_min"] - 1e-15 <= mean_gap <= row["objective_gap_max"] + 1e-15
                assert (row["objective_worse_1e-6"] > 0) == (row["objective_gap_max"] > 1e-6)
            if solver != "ilc_pin":
                assert row["speedup_of_ilc_pin"] == pytest.approx(row["median_us"] / ours["median_us"])
            if not solver.startswith("ilc_pin"):  # the same ratio against solve() sample by sample
                one = rows["ilc_pin.solve"]["median_us"]
                assert row["speedup_of_ilc_pin_solve"] == pytest.approx(row["median_us"] / one)
        assert "x solve()" in printed
    _check_problem_a(report["problems"]["A"]["solvers"])
    learning = report["learning"]
    assert [row["samples"] for row in learning] == [6, 9]
    for row in learning:
        n = row["samples"]
        # the run the benchmark timed is the loop's run with its documented settings
        task = PlanarTask()
        nominal = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
        worn = KinematicPlant(load_robot(URDF / "planar_4link_worn.urdf", "tool"), task)
        run = run_ilc(
            IKSolver(nominal, task), worn, figure_eight(n_intervals=n - 1), 0.9, tol=1e-8, max_trials=12
        )
        assert row["trials"] == len(run.trials) and row["status"] == run.status == "converged"
        assert (
            row["final_error"] == pytest.approx(run.trials[-1].e_norm, rel=1e-9) and row["final_error"] < 1e-8
        )
        assert row["violations"] == sum(t.violations for t in run.trials) == 0
        warm = row["warm_trials_ms"]
        assert len(warm) == row["trials"] - 1
        assert row["warm_trial_ms_median"] == pytest.approx(np.median(warm))
        assert row["warm_trial_ms_max"] == pytest.approx(max(warm))
        # the footnote: IK us/sample = the run's IK time over all trials / (samples x trials)
        ik_ms = row["first_trial_ms"] + sum(warm)
        assert row["ik_us_per_sample_amortised"] == pytest.approx(ik_ms * 1e3 / (n * row["trials"]))
        assert row["run_us_per_sample"] == pytest.approx(row["run_ms"] * 1e3 / (n * row["trials"]))
        line = rf"^ +{n} +{row['trials']} +{row['first_trial_ms']:.2f} .* {row['run_ms']:.1f} "
        assert re.search(line, printed, re.MULTILINE), n
    assert "Learning on A" in printed


def test_bench_without_peers_or_learning_needs_neither(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pink", None)  # any import of pink now fails
    out = tmp_path / "b.json"
    code = main(["bench", "--repeats", "1", "--samples-a", "3", "--samples-b", "3", "--solvers",
                 "ilc_pin,ilc_pin.solve", "--no-learning", "--json", str(out)])  # fmt: skip
    assert code == 0
    report = json.loads(out.read_text())
    assert "learning" not in report
    assert list(report["problems"]["A"]["solvers"]) == ["ilc_pin", "ilc_pin.solve"]


def test_missing_peer_fails_with_the_install_command(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pink", None)
    code = main(["bench", "--repeats", "1", "--samples-a", "3", "--samples-b", "3", "--solvers", "pink",
                 "--no-learning"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert "pin-pink" in err and "pip install" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["--solvers", "ilc_pin,simplex"],
        ["--solvers", ","],
        ["--repeats", "0"],
        ["--samples-a", "1"],
        ["--scaling", "6,x"],
    ],
)
def test_bad_bench_options_exit_2_with_one_line(argv, capsys):
    assert main(["bench", "--no-learning", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ilc-pin") and len(err.strip().splitlines()) == 1


def test_bench_json_to_an_unwritable_place_is_an_output_error(tmp_path, capsys):
    target = tmp_path / "missing-dir" / "b.json"
    code = main(["bench", "--repeats", "1", "--samples-a", "3", "--samples-b", "3", "--solvers", "ilc_pin",
                 "--no-learning", "--json", str(target)])  # fmt: skip
    assert code == 2
    assert "cannot write" in capsys.readouterr().err


def test_product_bench_times_whole_processes_and_judges_each_goal(monkeypatch, capsys, tmp_path):
    """``bench --product`` with stand-in commands: every process runs (each once untimed, then
    ``repeats`` times), the medians, ratios and goals are what the times say, the JSON is written."""
    from ilc_pin.bench import product

    slow = ["-c", "import time; time.sleep(0.3)"]
    fast = ["-c", "pass"]
    rows = (
        ("fast vs slow floor", fast, slow, "sleep 0.3", ("<=", 1.0)),  # met: faster than the floor
        ("slow vs fast floor", slow, fast, "pass", ("<=", 1.0)),  # not met
        ("fast vs slow peer", fast, slow, "sleep 0.3", (">=", 2.0)),  # met: several times faster
    )
    monkeypatch.setattr(product, "ROWS", rows)
    monkeypatch.setattr(product, "_ilc_pin", lambda: [sys.executable])
    out = tmp_path / "product.json"
    assert main(["bench", "--product", "--repeats", "2", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["repeats"] == 2 and [r["met"] for r in report["rows"]] == [True, False, True]
    for row in report["rows"]:
        assert len(row["ours_all_s"]) == len(row["peer_all_s"]) == 2
        assert row["ours_s"] == pytest.approx(float(np.median(row["ours_all_s"])))
    first = report["rows"][0]
    assert first["peer_s"] > 0.3 and first["value"] == pytest.approx(first["ours_s"] / first["peer_s"])
    text = capsys.readouterr().out
    assert "medians of 2 interleaved repeats" in text and "NO" in text


def test_the_slsqp_ilc_is_the_same_learning_run(tmp_path, capsys):
    """The product bench's peer learns what ``ilc-pin run`` learns (the same errors per trial)."""
    from ilc_pin.bench.slsqp_ilc import main as slsqp_main

    assert slsqp_main(["--samples", "31", "--trials", "3", "--out", str(tmp_path / "peer")]) == 0
    assert main(["run", "--samples", "31", "--max-trials", "3", "--out", str(tmp_path / "ours")]) == 1
    peer = json.loads((tmp_path / "peer" / "errors.json").read_text())["max_error"]
    ours = json.loads((tmp_path / "ours" / "run.json").read_text())["summary"]["errors"]
    np.testing.assert_allclose(peer, ours, rtol=1e-4)
    theta = np.loadtxt(tmp_path / "peer" / "theta_learnt.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(
        theta, np.loadtxt(tmp_path / "ours" / "theta_not_converged.csv", delimiter=",", skiprows=1), atol=1e-4
    )
