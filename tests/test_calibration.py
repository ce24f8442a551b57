"""Identification of the wear (link lengths, zero offsets, the tool offset) from commanded joints
and measured tool samples; the calibrated URDF; the model law of the learning loop."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF

from ilc_pin.calibration import (
    CalibrationError,
    _Model,
    apply_changes,
    calibrate,
    chain_parameters,
    differences,
)
from ilc_pin.cli import main
from ilc_pin.robot import load_robot
from ilc_pin.robots import EXAMPLE_ROBOTS, example_robot_dir, load_example_robot
from ilc_pin.runs.directory import RunDirectory
from ilc_pin.task import PlanarTask, PoseTask, PositionTask
from ilc_pin.wear import WearSpec, patch_urdf, wear_urdf

ARM6 = URDF / "arm6_nominal.urdf"
WEAR = WearSpec(
    scale={"joint3": 1.02, "joint4": 0.985},
    offset={"joint6": (0.003, 0.0, 0.0), "tool_joint": (0.0, 0.002, -0.001)},
    zero_offset={"joint2": 0.004, "joint5": -0.003},
)


@pytest.fixture(scope="module")
def worn(tmp_path_factory):
    path = tmp_path_factory.mktemp("worn") / "arm6_worn.urdf"
    path.write_bytes(wear_urdf(ARM6, WEAR, out_dir=path.parent).xml)
    return load_robot(path, "tool")


NOMINAL = load_robot(ARM6, "tool")


def _random(robot, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(np.maximum(lo, -2.5), np.minimum(hi, 2.5), size=(n, robot.nq))


def _measure(task, robot, theta, sigma=0.0, seed=0):
    y = np.array([task.measure(robot, q) for q in theta])
    if not sigma:
        return y
    rng = np.random.default_rng(seed)
    if isinstance(task, PoseTask):
        return np.array(
            [pin.SE3ToXYZQUAT(pin.XYZQUATToSE3(s) * pin.exp6(rng.normal(0, sigma, 6))) for s in y]
        )
    return y + rng.normal(0, sigma, y.shape)


def _tool_rms(a, b, theta):
    return float(
        np.sqrt(
            np.mean([np.sum((a.placement(q).translation - b.placement(q).translation) ** 2) for q in theta])
        )
    )


# ---------------------------------------------------------------------------- derivatives
@pytest.mark.parametrize(
    ("robot_name", "task"),
    [("arm6", PoseTask()), ("arm6", PositionTask()), ("panda", PoseTask()), ("kinova", PoseTask())],
)
def test_the_residual_jacobian_matches_finite_differences(robot_name, task):
    robot = NOMINAL if robot_name == "arm6" else load_example_robot(robot_name)
    theta = _random(robot, 4, 1)
    work = _Model(robot)
    rng = np.random.default_rng(2)
    p0 = rng.normal(0, 1e-3, len(work.params))  # away from the nominal: the derivative anywhere
    y = np.array([task.measure(robot, q) for q in theta]) if not isinstance(task, PoseTask) else None
    if y is None:  # measured poses near the model's, as in a fit
        y = np.array([pin.SE3ToXYZQUAT(robot.placement(q) * pin.exp6(rng.normal(0, 1e-3, 6))) for q in theta])
    work.set(p0)
    _, jac = work.residuals(task, theta, y, jacobian=True)
    h = 1e-7
    for i in range(len(work.params)):
        dp = np.zeros_like(p0)
        dp[i] = h
        work.set(p0 + dp)
        rp = work.residuals(task, theta, y, jacobian=False)[0]
        work.set(p0 - dp)
        rm = work.residuals(task, theta, y, jacobian=False)[0]
        np.testing.assert_allclose(jac[:, :, i], (rp - rm) / (2 * h), atol=2e-7, err_msg=str(work.params[i]))


# ---------------------------------------------------------------------------- recovery
def test_noise_free_wear_is_recovered_exactly_from_a_joint_space_sweep(worn):
    theta = _random(NOMINAL, 80, 3)
    cal = calibrate(NOMINAL, PoseTask(), [(theta, _measure(PoseTask(), worn, theta))])
    truth = differences(NOMINAL, worn)
    assert cal.rms_before > 1e-3 and cal.rms_after < 1e-12
    assert cal.outliers == 0 and cal.occluded == 0  # round-off residuals are no outliers
    for (param, change, _, ident), want in zip(cal.estimates(), truth, strict=True):
        if ident:  # to first order: joint2's zero offset (4 mrad, not identifiable on its own: it is
            # joint3's x plus its zero offset) shifts joint3's z by 0.45 (1 - cos 0.004) = 3.6 um
            assert change == pytest.approx(want, abs=5e-6), param
    held_out = _random(NOMINAL, 100, 4)
    assert _tool_rms(worn, NOMINAL, held_out) > 5e-3
    assert _tool_rms(worn, cal.robot, held_out) < 1e-10
    # joint 5's zero offset and the tool offset are determined on their own; joint 2's zero offset
    # is not (joints 2 and 3 are parallel: it equals joint 3's x plus its zero offset)
    named = {(p.joint, p.kind): i for p, _, _, i in cal.estimates()}
    assert named[("joint5", "zero")] and named[("tool_joint", "y")] and not named[("joint2", "zero")]


def test_a_continuous_joint_is_calibrated_as_its_angle():
    """FIGAROH puts a continuous joint's angle in the cos slot; here it is one angle."""
    nominal = load_example_robot("kinova")
    src = example_robot_dir() / EXAMPLE_ROBOTS["kinova"].urdf
    spec = WearSpec(scale={"j2s6s200_joint_3": 1.02}, zero_offset={"j2s6s200_joint_4": 0.003})
    worn = load_robot(_written(src, spec), "j2s6s200_end_effector")
    theta = _random(nominal, 60, 5)
    cal = calibrate(nominal, PoseTask(), [(theta, _measure(PoseTask(), worn, theta))])
    assert cal.rms_after < 1e-12
    assert _tool_rms(worn, cal.robot, _random(nominal, 50, 6)) < 1e-10


def _written(src, spec):
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp()) / "worn.urdf"
    path.write_bytes(wear_urdf(src, spec, absolute_meshes=True).xml)
    return path


@pytest.mark.slow
def test_a_narrow_trajectory_is_never_worse_than_the_nominal_away_from_it(worn):
    """One 5 cm circle at fixed orientation, noise 0.02 mm: the undetermined directions stay."""
    from ilc_pin.trajectory import circle

    start = np.array([0.2, 0.5, 0.6, -0.3, 0.7, 0.1])
    task = PoseTask()
    centre = NOMINAL.placement(start)
    pts = circle(centre.translation, 0.05, 100, "z")
    targets = np.hstack([pts, np.tile(pin.SE3ToXYZQUAT(centre)[3:], (100, 1))])
    from ilc_pin.ik import IKSolver

    theta = IKSolver(NOMINAL, task, theta_rest=start).solve_path(targets, start).theta
    held_out = _random(NOMINAL, 200, 7)
    nominal_error = _tool_rms(worn, NOMINAL, held_out)
    for seed in range(4):
        cal = calibrate(NOMINAL, task, [(theta, _measure(task, worn, theta, 2e-5, seed))])
        assert not cal.complete and cal.determined < len(cal.parameters)
        assert _tool_rms(worn, cal.robot, held_out) < nominal_error  # better on random postures
        near = theta[::10]  # and near the circle it is as good as the noise allows
        assert _tool_rms(worn, cal.robot, near) < 5e-5


@pytest.mark.slow
def test_standard_errors_cover_the_truth_under_noise(worn):
    theta = _random(NOMINAL, 150, 8)
    truth = differences(NOMINAL, worn)
    z = []
    for seed in range(6):
        cal = calibrate(NOMINAL, PoseTask(), [(theta, _measure(PoseTask(), worn, theta, 2e-5, seed))])
        assert cal.noise == pytest.approx(2e-5, rel=0.15)  # the noise level is estimated
        z += [(c - t) / s for (_, c, s, i), t in zip(cal.estimates(), truth, strict=True) if i]
    z = np.array(z)
    assert len(z) > 30
    assert np.mean(np.abs(z) < 2.0) > 0.9 and np.max(np.abs(z)) < 4.5  # ~ N(0, 1)
    # a 0.02 mm tracker on a wide sweep: the calibrated tool within 2 % of the nominal's error
    held_out = _random(NOMINAL, 200, 9)
    assert _tool_rms(worn, cal.robot, held_out) < 0.02 * _tool_rms(worn, NOMINAL, held_out)


def test_occluded_samples_and_outliers_are_left_out(worn):
    theta = _random(NOMINAL, 80, 10)
    y = _measure(PositionTask(), worn, theta, 1e-5, 1)
    y[3] = np.nan  # occluded
    y[[7, 21]] += 0.02  # two gross outliers (2 cm)
    cal = calibrate(NOMINAL, PositionTask(), [(theta, y)])
    assert cal.occluded == 1 and cal.outliers == 2 and cal.samples == 77
    assert _tool_rms(worn, cal.robot, _random(NOMINAL, 100, 11)) < 0.02 * _tool_rms(worn, NOMINAL, theta)
    with pytest.raises(CalibrationError, match="no usable sample"):
        calibrate(NOMINAL, PositionTask(), [(theta[:2], np.full((2, 3), np.nan))])
    with pytest.raises(CalibrationError, match="no trials"):
        calibrate(NOMINAL, PositionTask(), [])


def test_planar_xy_measurements_calibrate_the_planar_arm():
    nominal = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    worn = load_robot(URDF / "planar_4link_worn.urdf", "tool")
    theta = _random(nominal, 40, 12)
    cal = calibrate(nominal, PlanarTask(), [(theta, _measure(PlanarTask(), worn, theta))])
    assert cal.rms_after < 1e-12
    np.testing.assert_allclose(
        [worn.placement(q).translation[:2] for q in theta[:5]],
        [cal.robot.placement(q).translation[:2] for q in theta[:5]],
        atol=1e-12,
    )


# ---------------------------------------------------------------------------- the URDF
def test_the_calibrated_urdf_holds_the_estimate(tmp_path, worn):
    theta = _random(NOMINAL, 80, 13)
    cal = calibrate(NOMINAL, PoseTask(), [(theta, _measure(PoseTask(), worn, theta))])
    out = tmp_path / "calibrated.urdf"
    out.write_bytes(patch_urdf(ARM6, cal.origin_changes(), name="arm6_calibrated").xml)
    loaded = load_robot(out, "tool")
    np.testing.assert_allclose(differences(NOMINAL, loaded), cal.change, atol=1e-14)
    for q in theta[:10]:
        np.testing.assert_allclose(
            loaded.placement(q).homogeneous, cal.robot.placement(q).homogeneous, atol=1e-12
        )
    assert "tool_joint" in cal.origin_changes()  # the tool frame is written (FIGAROH leaves it out)
    rebuilt = apply_changes(NOMINAL, {f"{p.joint}.{p.kind}": c for p, c, _, _ in cal.estimates()})
    np.testing.assert_allclose(
        rebuilt.placement(theta[0]).homogeneous, loaded.placement(theta[0]).homogeneous, atol=1e-12
    )


def test_chain_parameters_cover_every_joint_to_the_tool():
    params = chain_parameters(load_example_robot("panda"))
    joints = list(dict.fromkeys(p.joint for p in params))
    assert joints[:7] == [f"panda_joint{k}" for k in range(1, 8)]
    assert joints[7:] == ["panda_joint8", "panda_hand_joint", "panda_hand_tcp_joint"]  # the fixed ones
    assert sum(p.kind == "zero" for p in params) == 7


# ---------------------------------------------------------------------------- the command
def _run(tmp_path, *extra):
    out = tmp_path / "run"
    argv = [
        "run",
        "--nominal",
        str(ARM6),
        "--actual",
        str(URDF / "arm6_worn.urdf"),
        "--out",
        str(out),
        *extra,
    ]
    main(argv)
    return out


@pytest.mark.slow
def test_calibrate_command_writes_the_urdf_and_reports_the_truth(tmp_path, capsys):
    run = _run(tmp_path)
    capsys.readouterr()
    out, report = tmp_path / "cal.urdf", tmp_path / "cal.json"
    argv = [
        "calibrate",
        str(run),
        "-o",
        str(out),
        "--truth",
        str(URDF / "arm6_worn.urdf"),
        "--json",
        str(report),
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "parameter directions determined" in text and "valid near the recorded trajectory" in text
    data = json.loads(report.read_text())
    assert data["tool_error"]["calibrated"]["rms"] < 1e-3 * data["tool_error"]["nominal"]["rms"]
    row = next(p for p in data["parameters"] if p["joint"] == "joint3" and p["kind"] == "z")
    assert row["change"] == pytest.approx(0.009, abs=1e-9) and row["identified"]
    assert load_robot(out, "tool").nq == 6


def test_calibrate_refuses_bad_run_directories_in_one_line(tmp_path, capsys):
    nominal = tmp_path / "arm.urdf"
    nominal.write_bytes(ARM6.read_bytes())
    run = tmp_path / "run"
    main(
        [
            "run",
            "--nominal",
            str(nominal),
            "--actual",
            str(URDF / "arm6_worn.urdf"),
            "--max-trials",
            "1",
            "--out",
            str(run),
        ]
    )
    capsys.readouterr()
    nominal.write_text(nominal.read_text().replace('xyz="0 0 0.45"', 'xyz="0 0 0.46"'))
    for argv, needle in [
        (["calibrate", str(tmp_path), "-o", str(tmp_path / "c.urdf")], "no run.json"),
        (["calibrate", str(run), "-o", str(tmp_path / "c.urdf")], "nominal_sha256"),
    ]:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err and "Traceback" not in err
    assert not (tmp_path / "c.urdf").exists()


# ---------------------------------------------------------------------------- the model law
def test_the_model_law_needs_fewer_trials_and_keeps_the_limits(tmp_path):
    """The bundled 4-link figure-eight under Eq. 23's limits (active bounds): 2 trials, not 7."""
    paper, model = tmp_path / "paper", tmp_path / "model"
    assert main(["run", "--out", str(paper)]) == 0
    assert main(["run", "--law", "model", "--out", str(model)]) == 0
    p, m = (json.loads((d / "run.json").read_text()) for d in (paper, model))
    assert len(m["trials"]) == 2 < len(p["trials"]) == 7
    trials = RunDirectory.open(model).trials()
    assert [t.law for t in trials] == ["paper", "model"]
    assert trials[0].model is None and trials[1].model["joint2.x"] == pytest.approx(0.25, abs=1e-9)
    assert sum(t.violations for t in trials) == 0 and trials[1].active_bounds > 0


@pytest.mark.slow
def test_the_model_law_resumes_by_reidentifying(tmp_path):
    whole, part = tmp_path / "whole", tmp_path / "part"
    args = [
        "--nominal",
        str(ARM6),
        "--actual",
        str(URDF / "arm6_worn.urdf"),
        "--law",
        "model",
        "--tol",
        "1e-12",
    ]
    args += ["--noise", "1e-5", "--seed", "3"]  # noise: no trial reaches 1e-12; it is seeded per trial
    assert main(["run", *args, "--max-trials", "3", "--out", str(whole)]) == 1
    assert main(["run", *args, "--max-trials", "2", "--out", str(part)]) == 1
    assert main(["run", "--resume", str(part), "--max-trials", "3"]) == 1
    a, b = RunDirectory.open(whole).trials(), RunDirectory.open(part).trials()
    assert len(a) == len(b) == 3
    for x, y in zip(a, b, strict=True):
        assert x.law == y.law
        np.testing.assert_allclose(x.theta, y.theta, atol=1e-12)


def test_noise_is_seeded_per_trial(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    args = [
        "--nominal",
        str(ARM6),
        "--actual",
        str(URDF / "arm6_worn.urdf"),
        "--noise",
        "2e-5",
        "--max-trials",
        "2",
    ]
    main(["run", *args, "--out", str(a)])
    main(["run", *args, "--out", str(b), "--seed", "1"])
    first = [RunDirectory.open(d).trials()[0] for d in (a, b)]
    ya, yb = (t.y for t in first)
    worn = load_robot(URDF / "arm6_worn.urdf", "tool")
    clean = np.array([PoseTask().measure(worn, q) for q in first[0].theta])
    d = ya[:, :3] - clean[:, :3]
    assert 1.5e-5 < d.std() < 2.5e-5 and not np.allclose(ya, yb)


@pytest.mark.slow
def test_the_readme_laws_table_is_the_benchmark():
    """Every number of the README's trials-to-tolerance table (shown in docs/ as a snippet), and of
    what docs/tutorials/calibration.md says about it, recomputed (``ilc-pin bench --laws``)."""
    import re

    from conftest import ROOT

    from ilc_pin.bench.laws import bench_laws

    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("--8<-- [start:laws]") : readme.index("--8<-- [end:laws]")]
    rows = [line for line in table.splitlines() if line.startswith("| ") and "mm |" in line]
    tutorial = (ROOT / "docs" / "tutorials" / "calibration.md").read_text()
    section = tutorial[tutorial.index("## Trials to tolerance") :]
    report = bench_laws()
    assert len(rows) == len(report["cases"])
    for line, row in zip(rows, report["cases"], strict=True):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == row["case"] and int(cells[1]) == row["samples"]
        paper, model = row["paper"], row["model"]
        assert cells[2].split()[0] == (str(paper["trials"]) if paper["trials"] else ">12")
        assert cells[3] == (str(model["trials"]) if model["trials"] else ">12")
        assert cells[4] == f"{1e3 * paper['noise_floor']:.4f} mm" and cells[5] == str(
            paper["noise_trials_to_1p5_floor"]
        )
        assert cells[6] == f"{1e3 * model['noise_floor']:.4f} mm" and cells[7] == str(
            model["noise_trials_to_1p5_floor"]
        )
        assert int(cells[8]) == paper["violations"] + model["violations"] == 0
        # the targets: at least one trial fewer than Eq. 14
        assert model["trials"] is not None and (paper["trials"] is None or model["trials"] < paper["trials"])
    calibration = report["cases"][-1]["calibration"]
    share = calibration["tool_rms_calibrated"] / calibration["tool_rms_nominal"]
    assert share < 0.02
    assert f"{1e3 * calibration['tool_rms_calibrated']:.3f} mm rms" in section
    assert f"({100 * share:.2f} %; target <= 2 %)" in section
    assert re.search(r"2\s+trials on the sweep", section) and report["cases"][-1]["model"]["trials"] == 2
    # the trust region's table (ilc-pin run's --max-step): every row the benchmark's, the same trials
    # where no step left the region, and no command beyond it or outside the limits
    from ilc_pin.bench.laws import format_laws

    printed = format_laws(report)
    trust = printed[printed.index("| case | Eq. 14: largest step") :].split("\n\n")[0].splitlines()
    assert len(trust) == 2 + len(report["cases"])
    for line in trust:
        assert line in section, line
    for row in report["cases"]:
        for law in ("paper", "model"):
            within = row[law]["trust_region"]
            assert within["largest_step"] <= report["max_step"] + 1e-12 and within["violations"] == 0
            if row[law]["largest_step"] <= report["max_step"]:
                assert within["trials"] == row[law]["trials"] and within["errors"] == row[law]["errors"]


def test_more_bad_input_gets_one_line_and_exit_2(tmp_path, capsys):
    from ilc_pin.runs.session import RunSession

    empty = tmp_path / "empty"
    RunSession.open({"nominal": str(ARM6), "out": str(empty)}, tmp_path).start()  # a run with no trial
    run = _run(tmp_path, "--max-trials", "1")
    capsys.readouterr()
    cases = [
        (["calibrate", str(empty), "-o", str(tmp_path / "c.urdf")], "no finished trial"),
        (["calibrate", str(run), "-o", str(tmp_path / "c.urdf"), "--trials", "1,x"], "--trials"),
        (["calibrate", str(run), "-o", str(tmp_path / "c.urdf"), "--trials", "7"], "no trial 7"),
        (["calibrate", str(run), "-o", str(tmp_path)], "is a directory"),
        (["calibrate", str(run), "-o", str(ARM6)], "overwrite the nominal"),
        (["wear", str(ARM6), "-o", str(tmp_path / "w.urdf"), "--zero-offset", "joint2"], "JOINT=RAD"),
        (
            ["wear", str(ARM6), "-o", str(tmp_path / "w.urdf"), "--zero-offset", "tool_joint=0.1"],
            "does not rotate",
        ),
        (["wear", str(ARM6), "-o", str(tmp_path / "w.urdf"), "--zero-offset", "elbow=0.1"], "elbow"),
        (["run", "--noise", "-1", "--out", str(tmp_path / "n")], "--noise"),
        (["run", "--law", "fast", "--out", str(tmp_path / "n")], "--law"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err
    assert not (tmp_path / "c.urdf").exists() and not (tmp_path / "w.urdf").exists()
    assert not (tmp_path / "n").exists()


def test_wear_zero_offset_is_the_encoder_offset(tmp_path, capsys):
    out = tmp_path / "z.urdf"
    assert (
        main(
            [
                "wear",
                str(ARM6),
                "-o",
                str(out),
                "--zero-offset",
                "joint2=0.01",
                "--zero-offset",
                "joint5=-0.02",
            ]
        )
        == 0
    )
    assert "turned +10.000 mrad about its axis" in capsys.readouterr().out
    worn = load_robot(out, "tool")
    for q in _random(NOMINAL, 10, 14):
        shifted = q + np.array([0, 0.01, 0, 0, -0.02, 0])
        np.testing.assert_allclose(
            worn.placement(q).homogeneous, NOMINAL.placement(shifted).homogeneous, atol=1e-14
        )
