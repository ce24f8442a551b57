"""Calibration from a measurement campaign (markers on a link seen by a tracker in its own frame):
derivatives, recovery of the base, the markers and the identifiable joint parameters within their
standard errors on simulated campaigns, held-out scores, a narrow campaign no worse than the
nominal, outliers, and every bad input through the command line (one line, exit 2, nothing
written)."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF
from snapshot import refused, snapshot, with_flags

from ilc_pin.calibration import CalibrationError, differences
from ilc_pin.campaign import (
    RegistrationError,
    _Markers,
    calibrate_campaign,
    kabsch,
    predict_markers,
    random_postures,
)
from ilc_pin.cli import main
from ilc_pin.robot import load_robot
from ilc_pin.runs.campaign_file import read_campaign, write_campaign
from ilc_pin.wear import WearSpec, wear_urdf

ARM6 = URDF / "arm6_nominal.urdf"
LINK = "link6"
SIGMA = 1e-4  # [m] tracker noise per coordinate
# wear on every parameter that neither the base nor the markers can take (the first joint's
# origin, the second's height and the last joint's zero offset and height would be theirs), so
# that every direction the postures determine carries a signal: link lengths, millimetre offsets,
# encoder offsets
WEAR = WearSpec(
    scale={"joint3": 1.02, "joint4": 0.985},
    offset={
        "joint2": (0.001, -0.0015, 0.0),
        "joint3": (0.002, 0.001, 0.0),
        "joint4": (-0.0015, 0.002, 0.0),
        "joint5": (0.001, 0.0015, 0.002),
        "joint6": (0.003, -0.002, 0.0),
    },
    zero_offset={"joint2": 0.003, "joint3": -0.002, "joint4": 0.0025, "joint5": -0.002},
)
BASE = pin.SE3(pin.rpy.rpyToMatrix(0.05, -0.04, 0.1), np.array([0.4, -0.3, 0.2]))  # decimetres, degrees
MARKERS = np.array([[0.05, 0.0, 0.02], [-0.03, 0.04, 0.03], [0.0, -0.05, 0.06]])  # [m] in link6
NOMINAL = load_robot(ARM6, LINK)


@pytest.fixture(scope="module")
def worn_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("worn") / "arm6_worn.urdf"
    path.write_bytes(wear_urdf(ARM6, WEAR, out_dir=path.parent).xml)
    return path


@pytest.fixture(scope="module")
def worn(worn_path):
    return load_robot(worn_path, LINK)


def _campaign(robot, theta, seed, sigma=SIGMA):
    rng = np.random.default_rng(seed)
    y = predict_markers(robot, theta, BASE, MARKERS)
    return y + rng.normal(0.0, sigma, y.shape)


def _model_error(model, base, markers, truth, theta) -> float:
    """rms distance [m] between where a model puts the markers and where they are."""
    d = predict_markers(model, theta, base, markers) - predict_markers(truth, theta, BASE, MARKERS)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=2))))


@pytest.fixture(scope="module")
def wide(worn):
    theta = random_postures(NOMINAL, 60, np.random.default_rng(1))
    return theta, calibrate_campaign(NOMINAL, theta, _campaign(worn, theta, 2), folds=5)


# ---------------------------------------------------------------------------- derivatives
def test_the_marker_residual_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    theta = random_postures(NOMINAL, 4, rng)
    y = _campaign(NOMINAL, theta, 4)
    y[1, 2] = np.nan  # a marker not measured: no rows for it
    model = _Markers(NOMINAL, theta, y)
    rows = np.arange(len(theta))
    p = rng.normal(0, 1e-3, model.n_par)
    delta = rng.normal(0, 1e-2, 6)
    markers = MARKERS + rng.normal(0, 1e-2, MARKERS.shape)

    def at(x):
        return model.residuals(
            x[: model.n_par],
            BASE,
            x[model.n_par + 6 :].reshape(-1, 3),
            rows,
            delta=x[model.n_par : model.n_par + 6],
        )[0]

    x0 = np.concatenate([p, delta, markers.reshape(-1)])
    _, jac = model.residuals(p, BASE, markers, rows, delta=delta, jacobian=True)
    assert jac.shape == (3 * 11, model.n_par + 6 + 9)
    h = 1e-7
    for i in range(len(x0)):
        dx = np.zeros_like(x0)
        dx[i] = h
        np.testing.assert_allclose(
            jac[:, i], (at(x0 + dx) - at(x0 - dx)) / (2 * h), atol=1e-6, err_msg=str(i)
        )


def test_kabsch_recovers_a_rigid_transform_and_reports_the_scale():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(20, 3))
    found, scale, _ = kabsch(x, x @ BASE.rotation.T + BASE.translation)
    assert np.allclose(found.homogeneous, BASE.homogeneous, atol=1e-12) and scale == pytest.approx(1.0)
    _, scale, _ = kabsch(x, 1000 * x)  # millimetres for metres
    assert scale == pytest.approx(1000.0)


# ---------------------------------------------------------------------------- recovery
def test_base_markers_and_identifiable_joints_are_recovered_within_their_standard_errors(wide, worn):
    _, cal = wide
    truth = differences(NOMINAL, worn)
    z_joints = [
        (c - t) / s for c, t, s, i in zip(cal.change, truth, cal.std_error, cal.identified, strict=True) if i
    ]
    z_base = pin.log6(cal.base.inverse() * BASE).vector / cal.base_std  # the error in the base's axes
    z_markers = ((MARKERS - cal.markers) / cal.markers_std).reshape(-1)
    z = np.concatenate([z_joints, z_base, z_markers])
    assert cal.determined == 12 and len(z_joints) == 7 and np.isfinite(z).all()
    assert np.max(np.abs(z)) < 4.0 and np.mean(np.abs(z) < 2.0) > 0.85  # ~ N(0, 1)
    named = {f"{p.joint}.{p.kind}": i for p, i in zip(cal.parameters, cal.identified, strict=True)}
    assert named["joint3.z"] and named["joint6.x"] and named["joint5.zero"]  # the wear the data see
    redundant = {f"{p.joint}.{p.kind}" for p in cal.redundant}
    # the examples: the last joint's zero offset only turns the markers, the first joint's
    # origin is the base's
    assert {"joint6.zero", "joint1.x", "joint1.y", "joint1.z", "joint1.zero"} <= redundant
    assert all(cal.change[k] == 0 for k, p in enumerate(cal.parameters) if f"{p.joint}.{p.kind}" in redundant
               and p.joint in ("joint1", "joint6") and p.kind in ("zero", "z"))  # fmt: skip


def test_the_fit_and_held_out_errors_are_the_noise_and_the_nominal_is_far_worse(wide, worn):
    theta, cal = wide
    v = cal.validation
    noise3d = SIGMA * np.sqrt(3)  # the rms distance of a point with SIGMA per coordinate
    assert cal.noise == pytest.approx(SIGMA, rel=0.15)
    assert cal.rms_fit_calibrated < noise3d and cal.rms_fit_calibrated > 0.8 * noise3d
    assert noise3d < v.rms_calibrated < 1.25 * noise3d  # held out: a little above the noise
    assert v.rms_nominal > 20 * v.rms_calibrated and cal.rms_fit_nominal > 20 * cal.rms_fit_calibrated
    assert v.kept == v.available == cal.determined  # nothing to drop
    assert v.nominal.shape == v.calibrated.shape == (3,) and np.all(v.calibrated < 1.3 * noise3d)
    # away from the campaign: the model (joints, base, markers) against the truth
    far = random_postures(NOMINAL, 100, np.random.default_rng(9))
    calibrated = _model_error(cal.robot, cal.base, cal.markers, worn, far)
    nominal = _model_error(NOMINAL, cal.base_nominal, cal.markers_nominal, worn, far)
    assert calibrated < 0.5 * SIGMA and nominal > 5e-3


def test_random_wear_everywhere_is_absorbed_where_redundant_and_the_model_is_right(tmp_path):
    worn_path = tmp_path / "random.urdf"
    spec = WearSpec(sigma=0.002, seed=4, zero_offset={"joint1": 0.004, "joint6": -0.003, "joint3": 0.002})
    worn_path.write_bytes(wear_urdf(ARM6, spec, out_dir=tmp_path).xml)
    worn = load_robot(worn_path, LINK)
    theta = random_postures(NOMINAL, 50, np.random.default_rng(6))
    cal = calibrate_campaign(NOMINAL, theta, _campaign(worn, theta, 7))
    far = random_postures(NOMINAL, 100, np.random.default_rng(8))
    # the base and the markers differ from the truth by what they took; the model does not
    assert _model_error(cal.robot, cal.base, cal.markers, worn, far) < 0.6 * SIGMA
    assert _model_error(NOMINAL, cal.base_nominal, cal.markers_nominal, worn, far) > 20 * SIGMA


def test_a_given_base_reaches_the_same_fit_as_the_registration(wide, worn):
    theta, cal = wide
    y = _campaign(worn, theta, 2)
    start = BASE * pin.exp6(np.array([0.02, -0.01, 0.03, 0.02, 0.01, -0.03]))  # cm and degrees off
    given = calibrate_campaign(NOMINAL, theta, y, base=start)
    assert given.registration == "given" and cal.registration == "closed form"
    assert np.allclose(given.base.homogeneous, cal.base.homogeneous, atol=1e-9)
    assert np.allclose(given.change, cal.change, atol=1e-9)


@pytest.mark.slow
def test_a_narrow_campaign_gives_no_worse_a_model_than_the_nominal(worn):
    rng = np.random.default_rng(10)
    middle = NOMINAL.neutral() + np.array([0.3, 0.4, 0.8, 0.2, 0.6, 0.1])
    theta = middle + rng.uniform(-0.03, 0.03, size=(30, 6))  # +- 1.7 degrees around one posture
    cal = calibrate_campaign(NOMINAL, theta, _campaign(worn, theta, 11), folds=5)
    assert cal.determined < 12 and sum(cal.identified) < 7  # the wide campaign: 12 and 7 (below)
    # away from the campaign, against the true robot: no worse than the nominal, no slack
    far = random_postures(NOMINAL, 100, np.random.default_rng(12))
    calibrated = _model_error(cal.robot, cal.base, cal.markers, worn, far)
    nominal = _model_error(NOMINAL, cal.base_nominal, cal.markers_nominal, worn, far)
    assert calibrated <= nominal
    near = middle + rng.uniform(-0.03, 0.03, size=(50, 6))
    assert _model_error(cal.robot, cal.base, cal.markers, worn, near) <= _model_error(
        NOMINAL, cal.base_nominal, cal.markers_nominal, worn, near
    )


@pytest.mark.slow
def test_held_out_worse_than_nominal_drops_directions_until_it_is_not():
    """A right nominal model, few postures and an error the model does not have (a common offset of
    each posture's markers, 0.3 mm: tracker drift): the rule moves directions that fit it, and the
    held-out postures take them back."""
    found = []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        theta = random_postures(NOMINAL, 10, rng)
        y = predict_markers(NOMINAL, theta, BASE, MARKERS)
        y = y + rng.normal(0.0, SIGMA, y.shape) + rng.normal(0.0, 3e-4, (10, 1, 3))
        cal = calibrate_campaign(NOMINAL, theta, y, folds=5)
        v = cal.validation
        # never worse than the nominal away from the campaign, against the true robot (the
        # nominal here), no slack
        far = random_postures(NOMINAL, 100, np.random.default_rng(100 + seed))
        calibrated = _model_error(cal.robot, cal.base, cal.markers, NOMINAL, far)
        assert calibrated <= _model_error(NOMINAL, cal.base_nominal, cal.markers_nominal, NOMINAL, far)
        assert cal.determined == v.kept <= v.available
        if v.dropped:
            assert v.first_calibrated > v.rms_nominal
            found.append(seed)
        if v.kept == 0:
            assert not cal.change.any()  # the nominal joints: nothing unsupported is written
    assert found, "no campaign here made the calibrated model worse held out: the case is not exercised"


# ---------------------------------------------------------------------------- outliers, failures
@pytest.mark.slow
def test_an_outlying_posture_is_reported_and_dropped_only_when_asked(wide, worn):
    theta, _ = wide
    y = _campaign(worn, theta, 2)
    y[17, [0, 1]] = y[17, [1, 0]]  # a marker swap at one posture
    reported = calibrate_campaign(NOMINAL, theta, y)
    assert reported.outliers == (17,) and not reported.dropped and reported.used.all()
    dropped = calibrate_campaign(NOMINAL, theta, y, drop_outliers=True)
    assert dropped.outliers == (17,) and dropped.dropped and not dropped.used[17]
    assert dropped.rms_fit_calibrated < 0.2 * reported.rms_fit_calibrated
    assert dropped.rms_fit_calibrated < 1.1 * SIGMA * np.sqrt(3)


def test_registrations_that_fail_say_so(wide, worn):
    theta, _ = wide
    y = _campaign(worn, theta, 2)
    with pytest.raises(RegistrationError, match=r"spread 1.0\d*e\+03 times .*millimetres for metres"):
        calibrate_campaign(NOMINAL, theta, 1000 * y)
    with pytest.raises(RegistrationError, match="residual is .* mm rms"):
        calibrate_campaign(NOMINAL.with_frame("link4"), theta, y)  # the markers are not on link4
    same = np.repeat(theta[:1], 5, axis=0)
    with pytest.raises(RegistrationError, match="lie on a line"):
        calibrate_campaign(NOMINAL, same, _campaign(worn, same, 3))
    with pytest.raises(CalibrationError, match="at least 3"):
        calibrate_campaign(NOMINAL, theta[:2], y[:2])
    with pytest.raises(CalibrationError, match="--validate 99"):
        calibrate_campaign(NOMINAL, theta, y, folds=99)


# ---------------------------------------------------------------------------- the command line
@pytest.fixture(scope="module")
def files(tmp_path_factory, worn_path):
    d = tmp_path_factory.mktemp("campaign")
    code = main(["sim-campaign", "--actual", str(worn_path), "--markers-on", LINK, "--postures", "40",
                 "--seed", "3", "-o", str(d / "campaign.csv")])  # fmt: skip
    assert code == 0
    return d


def _calibrate(d, data, *extra):
    return main(["calibrate", "--nominal", str(ARM6), "--data", str(data), "--markers-on", LINK,
                 "-o", str(d / "out.urdf"), "--json", str(d / "out.json"), *extra])  # fmt: skip


def test_sim_campaign_and_calibrate_write_the_urdf_and_the_json(files, worn_path, capsys):
    code = _calibrate(files, files / "campaign.csv", "--validate", "4", "--truth", str(worn_path))
    out = capsys.readouterr().out
    assert code == 0
    report = json.loads((files / "out.json").read_text())
    for key in ("rms_fit_nominal_mm", "rms_fit_calibrated_mm", "rms_heldout_nominal_mm",
                "rms_heldout_calibrated_mm", "base", "markers", "parameters"):  # fmt: skip
        assert report[key] is not None, key
    assert len(report["base"]["xyz"]) == 3 and len(report["base"]["quaternion"]) == 4
    assert np.allclose(report["base"]["xyz"], BASE.translation, atol=1e-4)  # sim-campaign's default base
    assert np.allclose(report["markers"], MARKERS, atol=2e-4)  # and markers
    assert report["rms_heldout_calibrated_mm"] < 0.25 < 5 < report["rms_heldout_nominal_mm"]
    assert f"{report['rms_heldout_calibrated_mm']:8.3f}" in out and "held out (4-fold), calibrated" in out
    # the URDF: the nominal's origins plus the changes, read back
    written = load_robot(files / "out.urdf", LINK)
    changes = np.array([p["change"] for p in report["parameters"]])
    assert np.allclose(differences(NOMINAL, written), changes, atol=1e-9)
    assert "not identifiable from these postures" in out and "joint6.zero" in out


def test_missing_values_extra_and_absent_columns_are_reported_not_fatal(files, worn, capsys):
    theta = random_postures(NOMINAL, 40, np.random.default_rng(30))
    theta[:, 5] = 0.0  # joint6 at its neutral value throughout: its column may be left out
    write_campaign(files / "full.csv", NOMINAL.joint_names, theta, _campaign(worn, theta, 31))
    header, *rows = (files / "full.csv").read_text().splitlines()
    cols = header.split(",")
    rows = [r.split(",") for r in rows]
    rows[2][cols.index("y2")] = ""  # a partly empty marker: left out at that posture
    rows[3][:3] = ["", "", ""]  # marker 1 occluded
    rows[4][cols.index("joint3")] = "nan"  # a posture without a joint value: left out
    cols += ["t", "phix1"]
    rows = [r + [str(i), "0.1"] for i, r in enumerate(rows)]
    keep = [i for i, c in enumerate(cols) if c != "joint6"]  # joint6 absent: locked at neutral
    text = "\n".join(",".join(r[i] for i in keep) for r in [cols, *rows]) + "\n"
    (files / "messy.csv").write_text(text)
    code = _calibrate(files, files / "messy.csv")
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "ignored columns (not a marker position nor a joint of the URDF): t, phix1" in out
    assert "2 marker measurements empty (occluded)" in out and "line 4 marker 2" in out
    assert "postures with an empty joint cell, left out: lines 6" in out
    assert "joints with no column, locked at neutral: joint6=0" in out
    data = read_campaign(files / "messy.csv", NOMINAL.joint_names)
    assert len(data.lines) == 39 and np.isnan(data.y[2, 1]).all() and np.isnan(data.y[3, 0]).all()


def test_write_and_read_a_campaign_round_trip(tmp_path):
    theta = random_postures(NOMINAL, 5, np.random.default_rng(0))
    y = _campaign(NOMINAL, theta, 1)
    y[2, 1] = np.nan
    write_campaign(tmp_path / "c.csv", NOMINAL.joint_names, theta, y)
    data = read_campaign(tmp_path / "c.csv", NOMINAL.joint_names)
    assert data.joints == tuple(NOMINAL.joint_names) and data.markers == (1, 2, 3)
    assert np.array_equal(data.theta, theta) and np.array_equal(np.isnan(data.y), np.isnan(y))
    assert np.array_equal(data.y[~np.isnan(y)], y[~np.isnan(y)])


def _bad(files, header_edit=None, row_edit=None, name="bad.csv"):
    header, *rows = (files / "campaign.csv").read_text().splitlines()
    if header_edit:
        header = header_edit(header)
    if row_edit:
        rows = row_edit(rows)
    (files / name).write_text("\n".join([header, *rows]) + "\n")
    return files / name


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("duplicate", "column 'x2' appears twice"),
        ("incomplete", "marker 3 has x3, y3 but no z3"),
        ("no-markers", "no marker column"),
        ("no-joints", "no joint column"),
        ("text", "line 5, column joint2: 'abc' is not a number"),
        ("cells", "line 3: 13 cells, the header has 15"),
        ("empty", "the file is empty"),
        ("millimetres", "millimetres for metres"),
        ("absent-moving", "registration failed: with the nominal joints"),
        ("missing", "no such file"),
        ("both", "give either RUN_DIR or --nominal"),
        ("neither", "nothing to calibrate from"),
        ("trials", "--trials selects a run's trials"),
        ("validate", "--validate 1: K must be at least 2"),
        ("base", "--base X,Y,Z,ROLL,PITCH,YAW '1,2,3': expected 6 finite numbers"),
        ("link", "unknown frame 'link9'"),
        ("nominal-out", "would overwrite the nominal URDF"),
    ],
)
def test_every_bad_input_is_one_line_exit_2_and_writes_nothing(files, case, message, capsys, tmp_path):
    def mm(rows):
        out = []
        for r in rows:
            cells = r.split(",")
            out.append(",".join([repr(1000 * float(c)) for c in cells[:9]] + cells[9:]))
        return out

    edits = {
        "duplicate": dict(header_edit=lambda h: h.replace("x3", "x2")),
        "incomplete": dict(header_edit=lambda h: h.replace("z3", "w3")),
        "no-markers": dict(header_edit=lambda h: ",".join(f"c{i}" if i < 9 else c
                                                          for i, c in enumerate(h.split(",")))),
        "no-joints": dict(header_edit=lambda h: h.replace("joint", "axis")),
        "text": dict(row_edit=lambda rows: rows[:3] + [rows[3].replace(rows[3].split(",")[10], "abc")]
                     + rows[4:]),
        "cells": dict(row_edit=lambda rows: rows[:1] + [",".join(rows[1].split(",")[:13])] + rows[2:]),
        "millimetres": dict(row_edit=mm),
        "absent-moving": dict(header_edit=lambda h: h.replace("joint6", "angle6")),  # joint6 moved
    }  # fmt: skip
    out = tmp_path / "out.urdf"
    common = ["-o", str(out), "--json", str(tmp_path / "out.json")]
    data = files / "campaign.csv"
    if case in edits:
        data = _bad(files, **edits[case], name=f"{case}.csv")
    if case == "empty":
        data = files / "empty.csv"
        data.write_text("")
    if case == "missing":
        data = files / "absent.csv"
    argv = ["calibrate", "--nominal", str(ARM6), "--data", str(data), "--markers-on", LINK, *common]
    if case == "both":
        argv = ["calibrate", str(files), *argv[1:]]
    elif case == "neither":
        argv = ["calibrate", *common]
    elif case == "trials":
        argv += ["--trials", "1"]
    elif case == "validate":
        argv += ["--validate", "1"]
    elif case == "base":
        argv += ["--base", "1,2,3"]
    elif case == "link":
        argv[argv.index(LINK)] = "link9"
    elif case == "nominal-out":
        argv[argv.index(str(out))] = str(ARM6)
    nominal = snapshot(ARM6)
    refused(argv, capsys, tmp_path, message, start="ilc-pin: error:")  # out.urdf, out.json not written
    assert snapshot(ARM6) == nominal


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--postures", "2"], "--postures 2: a campaign needs at least 3 postures"),
        (["--postures", "x"], "argument --postures: invalid int value: 'x'"),
        (["--noise", "-1"], "--noise -1.0: SIGMA must be a finite number >= 0 [m]"),
        (["--noise", "nan"], "--noise nan: SIGMA must be a finite number >= 0 [m]"),
        (["--base", "1,2,3"], "--base X,Y,Z,ROLL,PITCH,YAW '1,2,3': expected 6 finite numbers"),
        (["--marker", "1,2"], "--marker X,Y,Z '1,2': expected 3 finite numbers"),
        (["--markers-on", "link9"], "unknown frame 'link9'; frames in the model: universe, base"),
        (["--actual", "missing.urdf"], "cannot load robot from missing.urdf: no such file"),
        (["-o", "file.txt/c.csv"], "cannot write file.txt/c.csv: Not a directory"),
    ],
)
def test_sim_campaign_bad_input_is_one_line_exit_2_and_writes_nothing(
    extra, message, tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file.txt").write_text("a regular file")
    (tmp_path / "c.csv").write_text("x1,y1,z1\n")  # an earlier campaign there: left as it was
    argv = with_flags(["sim-campaign", "--actual", str(ARM6), "--markers-on", LINK, "-o", "c.csv"], extra)
    refused(argv, capsys, tmp_path, message)
