"""The benchmark runs on a tiny size and writes its table; speed itself is never asserted."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pinocchio as pin
import pytest
from conftest import EQ23, URDF, urdf_limits
from snapshot import refused

from ilc_pin import bench
from ilc_pin.cli import main
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight

TINY = ["bench", "--repeats", "1", "--samples-a", "6", "--samples-b", "5", "--scaling", "6,9"]


def _slsqp_planar(robot, samples, start, ftol=1e-12):
    """Eqs. 9-13 on the planar arm by SciPy's SLSQP with the analytic Jacobian, written here
    independently of the benchmark: (N, nq) joints, warm-started sample to sample. ``ftol`` is
    also SLSQP's accuracy on the constraint: 1e-12 (the benchmark's) leaves residuals up to ~1e-8
    on some samples, 1e-14 meets them to ~1e-14 (run again from its answer moved off the bounds
    when it did not: from a start that differs in its last bits, SLSQP stopped 6e-9 from sample
    23's pose, its joints 3 and 4 at their upper bounds)."""
    from scipy.optimize import Bounds, minimize

    model, data, frame = robot.model, robot.model.createData(), robot.frame_id
    out, prev = [], start
    for y in samples:

        def fun(q, y=y):
            pin.framesForwardKinematics(model, data, q)
            return data.oMf[frame].translation[:2] - y

        def jac(q):
            return pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:2]

        x = prev
        for _ in range(3):  # again, from its answer moved 0.01 rad off the bounds, while it misses the pose
            res = minimize(
                lambda q: float((q - 1e-3) @ (q - 1e-3)), x, jac=lambda q: 2 * (q - 1e-3), method="SLSQP",
                bounds=Bounds(robot.lower, robot.upper), constraints=[{"type": "eq", "fun": fun, "jac": jac}],
                options={"ftol": ftol, "maxiter": 500},
            )  # fmt: skip
            if ftol >= 1e-12 or np.linalg.norm(fun(res.x)) <= 1e-13:
                break
            x = np.clip(res.x, robot.lower + 0.01, robot.upper - 0.01)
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
    outside = np.abs(theta) > np.array(EQ23)  # the paper's limits, not the solver's robot's
    assert ours["violations"] == int(outside.sum()) == 0


def _objective(theta: np.ndarray) -> np.ndarray:
    """Eq. 9 per sample with the benchmark's rest posture: sum_i (theta_i - 1e-3)^2 [rad^2]."""
    return ((np.asarray(theta) - 1e-3) ** 2).sum(axis=-1)


@pytest.mark.slow
def test_the_ik_matches_slsqp_within_the_readme_gap_on_all_61_samples_of_problem_a():
    """The README: "ilc_pin's optima match SLSQP's (objective within 1.5e-11 on A), every residual
    is below 1e-9 and no joint leaves its limits" (problem A: Eq. 24's 61 samples under Eq. 23).
    The SLSQP here meets each pose to 1e-12 (so its objective is not bought with slack in the
    constraint); 1.5e-11 is the benchmark's ``+.1e`` print, so a gap that prints as it holds the
    claim (measured: 1.52e-11 at sample 19)."""
    robot = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    samples = figure_eight(n_intervals=60)
    start = IKSolver(robot, PlanarTask()).solve(samples[0]).theta  # sample 0's optimum
    theta = IKSolver(robot, PlanarTask()).solve_path(samples, start).theta
    slsqp = _slsqp_planar(robot, samples, start, ftol=1e-14)
    data = robot.model.createData()

    def residual(q, y):
        pin.framesForwardKinematics(robot.model, data, q)
        return np.linalg.norm(data.oMf[robot.frame_id].translation[:2] - y)

    assert max(residual(q, y) for q, y in zip(slsqp, samples, strict=True)) < 1e-12
    assert max(residual(q, y) for q, y in zip(theta, samples, strict=True)) < 1e-9
    gap = _objective(theta) - _objective(slsqp)
    assert len(gap) == 61 and gap.max() < 1.55e-11, (int(gap.argmax()), gap.max())  # prints as <= 1.5e-11
    assert np.all(np.abs(theta) <= np.array(EQ23))


PANDA_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)  # [rad] panda.urdf's text
PANDA_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)


def test_the_ik_reaches_a_kkt_point_on_every_sample_of_the_panda_pose_problem():
    """Problem B (the Panda, SE(3) pose on a 5 cm circle): each solution meets its pose to 1e-9 and
    is stationary for Eq. 9 (min sum (theta - 1e-3)^2 s.t. pose(theta) = T_des and the box): the
    cost's gradient on the free joints lies in the row space of the pose Jacobian (Pinocchio's,
    in the tool frame), with bound multipliers of the right sign; and inside panda.urdf's limits."""
    from ilc_pin.bench.problems import problem_b
    from ilc_pin.robots import example_robot_dir
    from ilc_pin.task import pose_to_se3

    problem = problem_b(100)
    robot = problem.robot
    urdf = example_robot_dir() / "panda_description" / "urdf" / "panda.urdf"
    lower, upper = urdf_limits(urdf, robot.joint_names)
    assert lower.tolist() == list(PANDA_LOWER) and upper.tolist() == list(PANDA_UPPER)
    theta = IKSolver(robot, problem.task).solve_path(problem.samples, problem.start).theta
    model, data, frame = robot.model, robot.model.createData(), robot.frame_id
    worst = 0.0
    for q, y in zip(theta, problem.samples, strict=True):
        assert np.all(q >= lower) and np.all(q <= upper)
        pin.framesForwardKinematics(model, data, q)
        assert np.linalg.norm(pin.log6(data.oMf[frame].inverse() * pose_to_se3(y)).vector) < 1e-9
        jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL)  # (6, 7)
        grad = 2 * (q - 1e-3)
        at_lower, at_upper = q - lower <= 1e-9, upper - q <= 1e-9
        free = ~(at_lower | at_upper)
        lam, *_ = np.linalg.lstsq(jac[:, free].T, -grad[free], rcond=None)
        stationarity = np.linalg.norm(jac[:, free].T @ lam + grad[free]) / np.linalg.norm(grad)
        full = grad + jac.T @ lam  # on a joint at a bound, what the bound's multiplier must take
        assert np.all(full[at_lower] >= -1e-6) and np.all(full[at_upper] <= 1e-6)
        worst = max(worst, stationarity)
    assert worst < 1e-9, worst  # measured: 1.7e-14


@pytest.mark.slow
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
def test_bad_bench_options_exit_2_with_one_line_and_write_nothing(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    refused(["bench", "--no-learning", *argv, "--json", str(tmp_path / "b.json")], capsys, tmp_path)


def test_bench_json_to_an_unwritable_place_is_an_output_error(tmp_path, capsys):
    target = tmp_path / "missing-dir" / "b.json"
    code = main(["bench", "--repeats", "1", "--samples-a", "3", "--samples-b", "3", "--solvers", "ilc_pin",
                 "--no-learning", "--json", str(target)])  # fmt: skip
    assert code == 2
    assert "cannot write" in capsys.readouterr().err


def test_product_bench_times_whole_processes_and_judges_each_goal(monkeypatch, capsys, tmp_path):
    """``bench --product`` on a fake clock: every process runs (each once untimed, then ``repeats``
    times, in a rotating order), each taking the time its command names; the medians, ratios and
    goals are what those times say (a goal met exactly is met), the JSON is written. Nothing here
    depends on this machine's speed: the times are binary fractions, exact in any sum."""
    import subprocess

    from ilc_pin.bench import product

    now = [0.0]
    calls: list[list[str]] = []

    def run(argv, **kwargs):  # the n-th run of a command takes the n-th of the seconds it names
        calls.append(argv)
        now[0] += [float(v) for v in argv[-1].split(",")][calls.count(argv) - 1]
        return subprocess.CompletedProcess(argv, 0, b"", b"")

    monkeypatch.setattr(product.time, "perf_counter", lambda: now[0])
    monkeypatch.setattr(product.subprocess, "run", run)
    monkeypatch.setattr(product, "_ilc_pin", lambda: ["ilc-pin"])

    def cmd(name, untimed, *timed):
        return [name, ",".join(str(t) for t in (untimed, *timed))]

    # medians of the 3 timed runs: ours 0.125, the others 0.5, 0.0625, 0.5 and 0.25 [s]
    rows = tuple(
        (label, cmd(f"ours-{k}", 1, 0.125, 0.25, 0.0625), other, "peer", goal)
        for k, (label, other, goal) in enumerate(
            (
                ("a slower floor", cmd("slow", 1, 0.5, 0.75, 0.25), ("<=", 1.0)),  # 0.25: met
                ("a faster floor", cmd("quick", 1, 0.0625, 0.03125, 0.125), ("<=", 1.0)),  # 2: not met
                ("a peer 4x slower", cmd("slower", 1, 0.5, 0.25, 0.75), (">=", 4.0)),  # 4: met, exactly
                ("a peer 2x slower", cmd("fast", 1, 0.25, 0.125, 0.5), (">=", 2.5)),  # 2: not met
            )
        )
    )
    monkeypatch.setattr(product, "ROWS", rows)
    out = tmp_path / "product.json"
    assert main(["bench", "--product", "--repeats", "3", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["repeats"] == 3 and [r["met"] for r in report["rows"]] == [True, False, True, False]
    for row, peer_s, value in zip(
        report["rows"], (0.5, 0.0625, 0.5, 0.25), (0.25, 2.0, 4.0, 2.0), strict=True
    ):
        assert row["ours_s"] == 0.125 and row["peer_s"] == peer_s and row["value"] == value
        assert sorted(row["ours_all_s"]) == [0.0625, 0.125, 0.25] and len(row["peer_all_s"]) == 3
    # 8 commands, each once untimed (in the rows' order), then 3 rounds in a rotating order
    jobs = [c for _, ours, peer, _, _ in rows for c in (["ilc-pin", *ours], [sys.executable, *peer])]
    assert calls[:8] == jobs
    assert calls[8:] == jobs + jobs[1:] + jobs[:1] + jobs[2:] + jobs[:2]
    text = capsys.readouterr().out
    assert "medians of 3 interleaved repeats" in text and "NO" in text


@pytest.mark.slow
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
