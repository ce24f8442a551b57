"""``ilc-pin calibrate`` answers first: on the UR5 with one broken link (wrist_1_joint's origin 3 mm
longer) and one encoder offset (wrist_2_joint, 2 mrad), from a run on a 10 cm square and from a
tracker campaign, the first lines name exactly those two changes in the robot's terms, with their
standard errors; the wording cannot contradict the table or the URDF written (a parameter that
moved is never "no" nor "stays at the nominal"); noise-free data have no outliers."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from ilc_pin.calibration import calibrate, differences
from ilc_pin.cli import main
from ilc_pin.robot import load_robot
from ilc_pin.robots import EXAMPLE_ROBOTS, load_example_robot
from ilc_pin.runs.directory import RunDirectory
from ilc_pin.wear import make_wear_spec, write_worn_urdf

WEAR = {"wrist_1_joint.z": 0.003, "wrist_2_joint.zero": 0.002}  # [m], [rad]
HEADLINE = "changed beyond its uncertainty (3 standard errors):"
FINDING = re.compile(
    r"^  (\S+) (origin [xyz]|zero) ([+-]\d+\.\d{3}) (mm|mrad) \(\+-(\S+)\)   truth ([+-]\d+\.\d{3})"
)
ROW = re.compile(  # joint, param, nominal, estimate, change, unit, std err, determined
    r"^(\S+)\s+(x|y|z|zero)\s+(-?\d+\.\d{4})\s+(-?\d+\.\d{4})\s+([+-]\d+\.\d{4}) (mm|mrad)\s+(\S+)\s+"
    r"(yes|sum|comb|no)\b"
)


@pytest.fixture(scope="module")
def ur5(tmp_path_factory):
    """``(nominal, worn, worn URDF path)``: the UR5 and its twin with :data:`WEAR`."""
    tmp = tmp_path_factory.mktemp("ur5")
    nominal = load_example_robot("ur5")
    spec = make_wear_spec([], ["wrist_1_joint=0,0,0.003"], 0.0, 0, ["wrist_2_joint=0.002"])
    write_worn_urdf(nominal.urdf_path, tmp / "ur5_worn.urdf", spec)
    worn = load_robot(tmp / "ur5_worn.urdf", "tool0", package_dirs=nominal.package_dirs)
    return nominal, worn, tmp / "ur5_worn.urdf"


def square_csv(robot, path, side=0.1, per_side=10):
    """A square of ``side`` [m] around the tool at the home posture, its orientation kept: a pose
    reference CSV of ``4 per_side + 1`` samples."""
    import pinocchio as pin

    home = robot.placement(np.array(EXAMPLE_ROBOTS["ur5"].home))
    corners = 0.5 * side * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]])
    s = np.arange(per_side)[:, None] / per_side
    xy = np.vstack([a + s * (b - a) for a, b in zip(corners[:-1], corners[1:], strict=True)] + [corners[:1]])
    quat = pin.Quaternion(home.rotation).coeffs()
    rows = [[*(home.translation + [x, y, 0.0]), *quat] for x, y in xy]
    path.write_text("x,y,z,qx,qy,qz,qw\n" + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows))
    return path


def parse(out: str):
    """``(findings {param: (value, std error, truth)}, table {param: (change, mark)})`` of
    calibrate's output [mm or mrad]; the findings are the lines between the headline and the table."""
    lines = out.splitlines()
    start = lines.index(HEADLINE)
    findings, k = {}, start + 1
    while lines[k].startswith("  "):
        m = FINDING.match(lines[k])
        assert m, lines[k]
        kind = "zero" if m.group(2) == "zero" else m.group(2)[-1]
        findings[f"{m.group(1)}.{kind}"] = (float(m.group(3)), float(m.group(5)), float(m.group(6)))
        k += 1
    table = {}
    for line in lines[k:]:
        m = ROW.match(line)
        if m:
            table[f"{m.group(1)}.{m.group(2)}"] = (float(m.group(5)), m.group(8))
    return start, findings, table


def urdf_changed_joints(written, nominal_path) -> set[str]:
    """The joints whose ``<origin>`` differs between the two URDFs."""

    def origins(path):
        return {
            j.get("name"): (j.find("origin").get("xyz"), j.find("origin").get("rpy"))
            for j in ET.parse(path).getroot().iter("joint")
            if j.find("origin") is not None
        }

    a, b = origins(written), origins(nominal_path)
    return {name for name in a if a[name] != b.get(name)}


def check_answer(out: str, nominal, worn, written) -> None:
    """The findings are the two worn parameters, at the truth within 3 standard errors (and the
    printed 0.001); every parameter that moved is marked yes/sum/comb, every "no" did not move,
    and the URDF changed exactly the joints with a parameter that moved."""
    start, findings, table = parse(out)
    assert start == 1, out.splitlines()[:3]  # the answer first, right after what is calibrated
    truth = dict(
        zip((f"{p.joint}.{p.kind}" for p in _params(nominal)), differences(nominal, worn) * 1e3, strict=True)
    )
    assert set(findings) == set(WEAR), findings
    for name, (value, se, printed_truth) in findings.items():
        assert (
            printed_truth == pytest.approx(1e3 * WEAR[name], abs=5e-4) == pytest.approx(truth[name], abs=5e-4)
        )
        assert abs(value - truth[name]) <= 3 * se + 1e-3, (name, value, se)
    assert len(table) == len(truth)
    moved = {name for name, (change, mark) in table.items() if mark != "no"}
    assert all(change == 0.0 for name, (change, mark) in table.items() if mark == "no")
    assert all(table[name][1] == "yes" for name in findings)
    changed = urdf_changed_joints(written, nominal.urdf_path)
    assert changed == {name.rsplit(".", 1)[0] for name in moved}, (changed, moved)


def _params(robot):
    from ilc_pin.calibration import chain_parameters

    return chain_parameters(robot)


@pytest.fixture(scope="module")
def square_run(ur5, tmp_path_factory):
    """A run of ``ilc-pin run --robot ur5 --actual WORN`` on a 10 cm square of 101 samples: 3
    noise-free trials."""
    import contextlib
    import io

    _, _, worn_path = ur5
    tmp = tmp_path_factory.mktemp("square")
    ref, run = square_csv(load_example_robot("ur5"), tmp / "square.csv", per_side=25), tmp / "run"
    argv = ["run", "--robot", "ur5", "--actual", str(worn_path), "--reference", str(ref), "--out", str(run)]
    with contextlib.redirect_stdout(io.StringIO()):
        assert main([*argv, "--max-trials", "3"]) in (0, 1)
    return run


def test_calibrate_from_the_ur5_square_leads_with_the_broken_link_and_the_encoder(
    ur5, square_run, tmp_path, capsys
):
    nominal, worn, worn_path = ur5
    written = tmp_path / "calibrated.urdf"
    assert main(["calibrate", str(square_run), "-o", str(written), "--truth", str(worn_path)]) == 0
    out = capsys.readouterr().out
    check_answer(out, nominal, worn, written)
    assert "303 samples (0 occluded, 0 outliers left out)" in out  # noise-free: none


def test_noise_free_trials_have_no_outliers_however_unequal_their_round_off(ur5, square_run):
    """The UR5's first trial on the square (unlearnt) fits to 1e-9 m, the others to 5e-10 m: five
    robust deviations apart, far below five noise levels: no outlier. A 2 mm glitch is one."""
    from ilc_pin.task import PoseTask

    nominal, _, _ = ur5
    trials = RunDirectory.open(square_run).trials()
    cal = calibrate(nominal, PoseTask(), [(t.theta, t.y) for t in trials])
    assert cal.outliers == 0 and cal.samples == 303
    glitch = [(t.theta, t.y.copy()) for t in trials]
    glitch[1][1][7, 0] += 0.002  # 2 mm on one sample of trial 2
    assert calibrate(nominal, PoseTask(), glitch).outliers == 1


def test_the_campaign_form_leads_with_the_same_answer_and_never_contradicts_itself(ur5, tmp_path, capsys):
    nominal, worn, worn_path = ur5
    campaign = tmp_path / "campaign.csv"
    assert (
        main(
            ["sim-campaign", "--actual", str(worn_path), "--markers-on", "wrist_3_link", "-o", str(campaign)]
        )
        == 0
    )
    nominal_urdf = tmp_path / "ur5.urdf"
    nominal_urdf.write_text(nominal.urdf_path.read_text())
    capsys.readouterr()
    written = tmp_path / "from_tracker.urdf"
    argv = [
        "calibrate",
        "--nominal",
        str(nominal_urdf),
        "--data",
        str(campaign),
        "--markers-on",
        "wrist_3_link",
    ]
    assert main([*argv, "-o", str(written), "--truth", str(worn_path)]) == 0
    out = capsys.readouterr().out
    markers = load_robot(nominal.urdf_path, "wrist_3_link", package_dirs=nominal.package_dirs)
    worn_markers = load_robot(worn_path, "wrist_3_link", package_dirs=nominal.package_dirs)
    check_answer(out, markers, worn_markers, written)
    stays = [line for line in out.splitlines() if "stay at the nominal" in line]
    _, _, table = parse(out)
    for line in stays:  # only parameters that did not move
        for name in line.split(": ", 1)[1].split(", "):
            assert table[name][1] == "no" and table[name][0] == 0.0, (name, table[name])
