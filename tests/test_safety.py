"""Safe on a real arm (issue 26): limits given only narrow the URDF's, implausible wear is refused,
the trust region between trials, measurements whose orientation cannot be the robot's, ``ilc-pin
drop``, references out of reach, ``record`` of the command it wrote in any process, and a property
test that nothing a user types or a tracker sends commands a joint outside the URDF's limits or
farther than the trust region from the trial before.

Every refusal is checked for its one line, exit 2 and the run directory byte for byte as before.
The limits the commands are held to are read from the URDF's text here (not from the solver).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF
from hypothesis import given, settings
from hypothesis import strategies as st
from snapshot import one_error_line, snapshot

from ilc_pin.bundled import bundled_urdf
from ilc_pin.cli import main
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import Learner
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.runs.table import TrialTable
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight

ARM6 = URDF / "arm6_nominal.urdf"
WORN = URDF / "arm6_worn.urdf"
JOINTS = [f"joint{k}" for k in range(1, 7)]
STAND_IN = ["--urdf", str(WORN), "--ee", "tool"]


def _urdf_limits(path: Path) -> dict[str, tuple[float, float, float]]:
    """``{joint: (lower, upper, velocity)}`` from the URDF's text (its ``<joint name>`` then
    ``<limit>``) [rad, rad/s]."""
    text = path.read_text()
    out = {}
    for match in re.finditer(r'<joint name="([^"]+)" type="(revolute|prismatic)">(.*?)</joint>', text, re.S):
        limit = re.search(
            r'<limit lower="([^"]+)" upper="([^"]+)" effort="[^"]+" velocity="([^"]+)"', match.group(3)
        )
        out[match.group(1)] = (float(limit.group(1)), float(limit.group(2)), float(limit.group(3)))
    return out


LIMITS = _urdf_limits(ARM6)
LOWER = np.array([LIMITS[j][0] for j in JOINTS])
UPPER = np.array([LIMITS[j][1] for j in JOINTS])
VMAX = np.array([LIMITS[j][2] for j in JOINTS])


def test_the_urdf_text_gives_the_limits_these_tests_hold_commands_to():
    assert LIMITS["joint2"] == (-1.4, 2.0, 2.0) and LIMITS["joint5"] == (-0.6, 3.4, 3.0) and len(LIMITS) == 6


def _quiet(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def _snapshot(root: Path) -> dict[str, str]:
    return snapshot(root) or {}


def _refused(argv, watch: Path, *needles: str) -> str:
    """Exit 2, one line naming every needle, ``watch`` byte for byte as before (absent stays absent)."""
    before = snapshot(watch)
    code, _, err = _quiet(argv)
    assert code == 2, err
    one_error_line(err, "ilc-pin: error: ", *needles)
    assert snapshot(watch) == before
    return err


def _commands(run: Path, times: bool = False) -> list:
    """Every command file of a run, in trial order, as (N, nq) [rad] (with ``times``: ``(t (N,)
    [s] or None, theta)``)."""
    out = []
    for path in sorted((run / "commands").glob("trial_*.csv")):
        lines = path.read_text().splitlines()
        header = lines[0].split(",")
        rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
        theta = rows[:, header.index("joint1") :]
        out.append((rows[:, 0] if header[0] == "t" else None, theta) if times else theta)
    return out


def _check_commands(run: Path, max_step: float) -> int:
    """Every command inside the URDF's text limits (a timed one's speeds too), every joint step
    from one trial's command to the next at most ``max_step``; returns the number of command files."""
    commands = _commands(run)
    for t, theta in _commands(run, times=True):
        assert np.all(theta >= LOWER) and np.all(theta <= UPPER)
        if t is not None:
            assert np.all(np.abs(np.diff(theta, axis=0)) <= VMAX * np.diff(t)[:, None])
    for a, b in zip(commands[:-1], commands[1:], strict=True):
        assert np.abs(b - a).max() <= max_step + 1e-12
    return len(commands)


# ---------------------------------------------------------------------------- 1. limits and wear
@pytest.mark.parametrize(
    ("extra", "needles"),
    [
        (["--limits", "joint2=-170:170"], ["--limits joint2=-170:170", "-1.4:2 [rad]", "look like degrees",
                                           "-2.967:2.967", "--allow-wider-limits"]),
        (["--limits", "joint3=-0.7:3"], ["joint 'joint3'", "-0.6:3 [rad]", "--allow-wider-limits"]),
        (["--no-limits"], ["--no-limits drops the URDF's joint limits", "--allow-wider-limits"]),
        (["--duration", "2", "--velocity-limits", "joint1=120"], ["--velocity-limits joint1=120", "2 [rad/s]",
                                                                 "degrees per second", "2.094"]),
    ],
)  # fmt: skip
def test_limits_wider_than_the_urdf_are_refused_unless_allowed(tmp_path, extra, needles):
    out = tmp_path / "run"
    argv = ["run", "--nominal", ARM6, "--plant", "manual", "--out", out, *extra]
    err = _refused(argv, out, *needles)
    assert "degrees" not in err or "-170" in err or "120" in err
    code, _, err = _quiet([*argv, "--allow-wider-limits"])
    assert code == 0, err
    assert _check_commands_within(out, extra)


def _check_commands_within(run: Path, extra) -> bool:
    """The first command inside the bounds run.json records (the widened ones, given on purpose)."""
    robot = json.loads((run / "run.json").read_text())["robots"]["nominal"]
    lower = np.array([-np.inf if v is None else v for v in robot["lower"]])
    upper = np.array([np.inf if v is None else v for v in robot["upper"]])
    if "--limits" in extra:
        joint, _, rng = extra[1].partition("=")
        k = JOINTS.index(joint)
        assert (lower[k], upper[k]) == tuple(float(v) for v in rng.split(":"))
    (theta,) = _commands(run)
    return bool(np.all(theta >= lower) and np.all(theta <= upper))


def test_a_toml_limit_wider_than_the_urdf_is_refused_and_a_narrower_one_kept(tmp_path):
    config = tmp_path / "c.toml"
    config.write_text(f'nominal = "{ARM6}"\nplant = "manual"\nlimits = {{ joint1 = [-3, 1] }}\n')
    out = tmp_path / "run"
    _refused(["run", "--config", config, "--out", out], out, "--limits joint1=-3:1", "-2.9:2.9")
    config.write_text(f'nominal = "{ARM6}"\nplant = "manual"\nlimits = {{ joint1 = [-2, 1] }}\n')
    assert _quiet(["run", "--config", config, "--out", out])[0] == 0
    (theta,) = _commands(out)
    assert np.all(theta[:, 0] >= -2) and np.all(theta[:, 0] <= 1)


@pytest.mark.parametrize(
    ("flags", "needles"),
    [
        (["--zero-offset", "joint2=2"], ["--zero-offset joint2=2", "114.6 deg", "at most 0.2 rad",
                                         "degrees typed"]),
        (["--offset", "joint3=0,0,3"], ["--offset joint3=0,0,3", "3000.0 mm", "66.5 mm",
                                        "millimetres typed"]),
        (["--scale", "joint4=2"], ["--scale joint4=2", "100 % longer", "0.8 to 1.2"]),
        (["--random", "0.05"], ["--random 0.05", "86.6 mm", "66.5 mm"]),
    ],
)  # fmt: skip
def test_implausible_wear_is_refused_unless_forced(tmp_path, flags, needles):
    worn = tmp_path / "out" / "worn.urdf"
    (tmp_path / "out").mkdir()
    _refused(["wear", ARM6, "-o", worn, *flags], tmp_path / "out", *needles, "--force")
    run = tmp_path / "run"
    _refused(["run", "--nominal", ARM6, "--wear", " ".join(flags), "--out", run], run, *needles)
    assert _quiet(["wear", ARM6, "-o", worn, *flags, "--force"])[0] == 0 and worn.is_file()


def test_the_chain_length_of_the_offset_bound_is_arm6s_joint_origins():
    """5 % of 1.33 m: the sum of arm6's joint-origin distances from its base to the tool."""
    text = ARM6.read_text()
    joints = re.findall(r'<joint name=.*?<origin xyz="([^"]+)"', text, re.S)  # each joint's own origin
    xyz = [np.array(m.split(), dtype=float) for m in joints]
    assert len(xyz) == 7
    assert sum(np.linalg.norm(v) for v in xyz) == pytest.approx(1.33)


# ---------------------------------------------------------------------------- 2. the trust region
def test_the_trust_region_holds_every_step_and_the_learning_still_converges():
    """The paper's worn 4-link arm on the figure-eight asks for a 0.14 rad first correction; held to
    0.05 rad a trial the learning takes it in steps (every sample of trials 2-3 at the bound, their
    desired poses the nominal FK of their commands) and converges in 5 trials instead of 4."""
    nominal = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    worn = load_robot(bundled_urdf("planar_4link_worn"), "tool")
    task, plant = PlanarTask(), KinematicPlant(worn, PlanarTask())
    learner = Learner(IKSolver(nominal, task), figure_eight(), 0.9, tol=1e-6, metric="eq15", max_step=0.05)
    table = io.StringIO()
    show = TrialTable(table)
    model = nominal.model.copy()
    data, tool = model.createData(), model.getFrameId("tool")
    while learner.stop is None:
        theta = learner.plan()
        limited = np.flatnonzero([status == "limited" for status in learner.plan_status])
        record = learner.learn(plant.execute(theta))
        show(record)
        if len(learner.trials) > 1:
            assert np.abs(theta - learner.trials[-2].theta).max() <= 0.05 + 1e-12
        for j in limited:  # its desired pose: where the nominal model puts the tool for the command
            pin.framesForwardKinematics(model, data, theta[j])
            np.testing.assert_allclose(record.y_des[j], data.oMf[tool].translation[:2], rtol=0, atol=1e-12)
    result = learner.result()
    assert result.converged and len(result.trials) == 5 and result.violations == 0
    assert [t.ik_status.get("limited", 0) for t in result.trials] == [0, 61, 61, 0, 0]
    assert "lim 61" in table.getvalue()


# ---------------------------------------------------------------------------- 3. measurements
@pytest.fixture(scope="module")
def pending(tmp_path_factory):
    """A manual arm6 run (a 30-sample circle), trial 1 pending; the stand-in's good measurement."""
    root = tmp_path_factory.mktemp("pending")
    run = root / "run"
    assert _quiet(["run", "--nominal", ARM6, "--samples", "30", "--plant", "manual", "--out", run])[0] == 0
    good = root / "good.csv"
    assert _quiet(["sim-robot", run / "commands" / "trial_0001.csv", good, *STAND_IN])[0] == 0
    return run, good.read_text()


def _rows(text: str) -> tuple[list[str], np.ndarray]:
    lines = text.splitlines()
    return lines[0].split(","), np.array([[float(v) for v in line.split(",")] for line in lines[1:]])


def _text(header, rows) -> str:
    return ",".join(header) + "\n" + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in rows)


def _turned(rows: np.ndarray, offset: np.ndarray, tool_side: bool) -> np.ndarray:
    """The quaternions of ``rows`` (columns 3-6, x y z w) times the rotation ``offset`` (x y z w)."""
    out = rows.copy()
    for row in out:
        q = pin.Quaternion(row[6], *row[3:6])
        o = pin.Quaternion(offset[3], *offset[:3])
        r = q * o if tool_side else o * q
        row[3:7] = [r.x, r.y, r.z, r.w]
    return out


QUARTER_Z = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])  # 90 deg about z


@pytest.mark.parametrize(
    ("make", "needles"),
    [
        (lambda r: r[:, [0, 1, 2, 6, 3, 4, 5]], ["looks scalar-first (w, x, y, z)", "reorder them"]),
        (lambda r: np.column_stack([r[:, :3], -r[:, 3:6], r[:, 6:]]), ["the inverse rotation"]),
        (lambda r: _turned(r, QUARTER_Z, True), ["the same rotation of 90.0 deg at every sample",
                                                 "a tool frame other than the URDF's"]),
        (lambda r: _turned(r, QUARTER_Z, False), ["the same rotation of 90.0 deg",
                                                  "a rotated tracker frame"]),
    ],
    ids=["scalar first", "inverse", "tool frame", "tracker frame"],
)  # fmt: skip
def test_an_orientation_that_cannot_be_the_robots_is_refused_naming_the_cause(
    pending, tmp_path, make, needles
):
    stored, good = pending
    run = tmp_path / "run"
    shutil.copytree(stored, run)
    header, rows = _rows(good)
    bad = tmp_path / "bad.csv"
    bad.write_text(_text(header, make(rows)))
    _refused(["record", run, bad], run, f"{bad}, line ", "column qw", "deg from the orientation the nominal",
             "(plausible: 17.2 deg)", *needles)  # fmt: skip
    (tmp_path / "good.csv").write_text(good)
    assert _quiet(["record", run, tmp_path / "good.csv"])[0] == 0  # and the right one is recorded


def test_angles_in_degrees_for_a_quaternion_are_refused_saying_so(pending, tmp_path):
    stored, good = pending
    run = tmp_path / "run"
    shutil.copytree(stored, run)
    header, rows = _rows(good)
    rows[:, 3:7] = [180.0, 0.0, 45.0, 0.0]  # roll, pitch, yaw [deg] where the quaternion goes
    bad = tmp_path / "bad.csv"
    bad.write_text(_text(header, rows))
    _refused(["record", run, bad], run, "line 2, column qw", "the quaternion's norm is 185.54, not 1",
             "angles, in degrees")  # fmt: skip


@pytest.fixture(scope="module")
def timed(tmp_path_factory):
    """A timed manual arm6 run (a 10 cm pose circle in 2 s at 10 Hz), trial 1 pending."""
    root = tmp_path_factory.mktemp("timed")
    run = root / "run"
    argv = ["run", "--nominal", ARM6, "--radius", "0.1", "--duration", "2", "--rate", "10"]
    assert _quiet([*argv, "--plant", "manual", "--out", run])[0] == 0
    good = root / "good.csv"
    assert _quiet(["sim-robot", run / "commands" / "trial_0001.csv", good, *STAND_IN])[0] == 0
    return run, good.read_text()


def test_a_timed_measurement_is_checked_along_the_path_and_against_the_reference(timed, tmp_path):
    """A lagging robot's samples lie along the path, late: accepted. A scalar-first quaternion is
    refused against the nearest orientation along the path; the samples in reverse order lie on
    the path too, but trial 1's error at their own times is far above the plausible wear."""
    stored, good = timed
    header, rows = _rows(good)
    assert header == ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]
    cases = {
        "lag": (np.column_stack([rows[:, :1], np.vstack([rows[:1, 1:], rows[:-1, 1:]])]), None),
        "scalar first": (rows[:, [0, 1, 2, 3, 7, 4, 5, 6]], ["nearest orientation along the path",
                                                              "looks scalar-first"]),
        "reversed": (np.column_stack([rows[:, :1], rows[::-1, 1:]]), ["the first trial's tool positions",
                                                                       "mm rms from the reference",
                                                                       "far above the plausible wear"]),
    }  # fmt: skip
    for name, (values, needles) in cases.items():
        run = tmp_path / name
        shutil.copytree(stored, run)
        path = tmp_path / f"{name}.csv"
        path.write_text(_text(header, values))
        if needles is None:
            assert _quiet(["record", run, path])[0] in (0, 1), name
        else:
            _refused(["record", run, path], run, *needles)


# ---------------------------------------------------------------------------- 4. drop
def _same_run(a: Path, b: Path) -> None:
    """Every file of ``a`` and ``b`` byte for byte, run.json but for its time of update."""
    sa, sb = _snapshot(a), _snapshot(b)
    assert sa.keys() == sb.keys()
    assert {k: v for k, v in sa.items() if k != "run.json"} == {
        k: v for k, v in sb.items() if k != "run.json"
    }
    ja, jb = (json.loads((p / "run.json").read_text()) for p in (a, b))
    ja["updated"] = jb["updated"]
    assert ja == jb
    text = (
        (a / "run.json")
        .read_text()
        .replace(json.loads((a / "run.json").read_text())["updated"], jb["updated"])
    )
    assert text == (b / "run.json").read_text()


@pytest.mark.slow
def test_drop_undoes_a_wrong_record_to_the_same_bytes(pending, tmp_path):
    stored, good = pending
    run, never = tmp_path / "run", tmp_path / "never"
    shutil.copytree(stored, run)
    (tmp_path / "m1.csv").write_text(good)
    assert _quiet(["record", run, tmp_path / "m1.csv"])[0] == 0  # trial 1; trial 2 pending
    shutil.copytree(run, never)  # the run that never records the wrong file
    command = run / "commands" / "trial_0002.csv"
    wrong = tmp_path / "wrong.csv"  # another robot's measurement: plausible, recorded
    assert _quiet(["sim-robot", command, wrong, *STAND_IN, "--zero-offset", "joint3=0.01"])[0] == 0
    assert _quiet(["record", run, wrong])[0] == 0
    assert (run / "trials" / "trial_0002.json").is_file() and (run / "commands" / "trial_0003.csv").is_file()
    code, out, err = _quiet(["drop", run])
    assert code == 0, err
    assert f"dropped trial 2 of {run}: 1 trials kept" in out and f"the robot executes {command}" in out
    _same_run(run, never)
    right = tmp_path / "right.csv"
    assert _quiet(["sim-robot", command, right, *STAND_IN])[0] == 0
    for path in (run, never):
        assert _quiet(["record", path, right])[0] == 0
    for name in ("trials/trial_0002.json", "trials/trial_0002.npz", "commands/trial_0003.csv"):
        assert (run / name).read_bytes() == (never / name).read_bytes(), name


def test_drop_refuses_when_nothing_can_be_dropped(pending, tmp_path):
    _, good = pending
    run, fresh = tmp_path / "run", tmp_path / "fresh"
    assert _quiet(["run", "--nominal", ARM6, "--samples", "30", "--plant", "manual", "--out", run])[0] == 0
    shutil.copytree(run, fresh)  # trial 1 pending, as made
    _refused(["drop", run], run, "no recorded trial to drop")
    (tmp_path / "m1.csv").write_text(good)
    assert _quiet(["record", run, tmp_path / "m1.csv"])[0] == 0
    _refused(["drop", run, "--trial", "2"], run, "--trial 2", "has trials 1 to 1")
    _refused(["drop", tmp_path / "nowhere"], tmp_path / "nowhere", "no run.json")
    assert _quiet(["drop", run, "--trial", "1"])[0] == 0
    _same_run(run, fresh)


# ---------------------------------------------------------------------------- 5. out of reach
def _square(tmp_path: Path, shift, side_only: bool = False) -> Path:
    """A 10 cm square of 20 positions around arm6's default tool position, moved by ``shift`` [m]
    (only its last side with ``side_only``)."""
    home = np.array([0.62, 0.0, 0.59])
    corners = home + np.array([[-0.05, -0.05, 0], [0.05, -0.05, 0], [0.05, 0.05, 0], [-0.05, 0.05, 0]])
    points = np.vstack([np.linspace(corners[k], corners[(k + 1) % 4], 5, endpoint=False) for k in range(4)])
    points[15 if side_only else 0 :] += shift
    path = tmp_path / f"square_{'side' if side_only else 'all'}.csv"
    path.write_text("x,y,z\n" + "".join(",".join(repr(float(v)) for v in p) + "\n" for p in points))
    return path


@pytest.mark.slow
def test_a_reference_out_of_reach_is_refused_and_allowed_ends_unreachable(tmp_path):
    out = tmp_path / "run"
    base = ["run", "--nominal", ARM6, "--task", "position", "--plant-cmd"]
    base += [
        f"{sys.executable} -m ilc_pin.cli sim-robot {{command}} {{measured}} --task position "
        + " ".join(STAND_IN)
    ]
    far = _square(tmp_path, [1.0, 0.0, 0.0])
    _refused([*base, "--reference", far, "--out", out], out, "20 of 20 reference samples cannot be reached",
             "samples 0, 1, 2, 3, 4, 5, 6, 7, ..., 0-based", "beyond the arm's reach",
             "--allow-unreachable")  # fmt: skip
    side = _square(tmp_path, [0.0, 0.0, 1.0], side_only=True)
    _refused([*base, "--reference", side, "--out", out], out, "5 of 20 reference samples",
             "(samples 15, 16, 17, 18, 19, 0-based)", "the worst, sample")  # fmt: skip
    code, printed, err = _quiet([*base, "--reference", far, "--allow-unreachable", "--out", out])
    assert code == 1 and "not converged (unreachable): 20 of 20 samples of trial 2" in err, err
    assert "diverged" not in err
    assert "last trial's joints (not converged)" in printed
    assert (out / "theta_not_converged.csv").is_file() and not (out / "theta_learnt.csv").exists()
    assert json.loads((out / "run.json").read_text())["status"] == "unreachable"
    assert _check_commands(out, 0.3) == 2


@pytest.mark.slow
def test_a_run_that_starts_in_reach_and_leaves_it_stops_unreachable(tmp_path):
    """The paper's arm pointing 1 cm inside its 4 m reach; its twin's last link is 10 % shorter:
    the learning pushes the desired pose out of the nominal's reach and the error stays."""
    out = tmp_path / "run"
    argv = ["run", "--reference", "pointing", "--target", "3.99,0.0", "--wear", "--scale tool_joint=0.9"]
    code, _, err = _quiet([*argv, "--out", out])
    assert code == 1 and "not converged (unreachable)" in err and "of 1 samples of trial" in err, err


# ---------------------------------------------------------------------------- 6. the same plan everywhere
CHILD = """
import hashlib, sys, tempfile
import numpy as np
keep = [np.empty(n) for n in range(1, 8 * int(sys.argv[2]) + 2, 7)]  # another heap in each process
from ilc_pin.runs.directory import csv_text
from ilc_pin.runs.session import RunSession
with tempfile.TemporaryDirectory() as tmp:
    session = RunSession.open({}, tmp, resume=sys.argv[1])
    theta = session.plan()
    print(hashlib.sha256(csv_text(session.experiment.nominal.joint_names, theta).encode()).hexdigest())
"""


@pytest.mark.slow
def test_a_plan_with_an_unreachable_sample_is_the_same_in_20_fresh_processes(tmp_path):
    """The issue's case: a 150-pose joint-space sweep of arm6 (pose task), sample 41 pushed 0.8 m out
    of reach. Re-planned in 20 fresh processes (each with another heap before the IK's QPs are
    made), the plan's text has the SHA-256 that run.json recorded for the command file (with
    ProxSuite's AVX-512 build 10 of 20 differed, and record refused the command it wrote). The
    record, in this process, accepts the command file by its hash whichever kernels it runs."""
    base = tmp_path / "base"
    assert _quiet(["run", "--nominal", ARM6, "--reference", "sweep", "--samples", "150", "--plant", "manual",
                   "--out", base])[0] == 0  # fmt: skip
    lines = (base / "reference.csv").read_text().splitlines()
    cells = lines[42].split(",")
    lines[42] = ",".join([repr(float(cells[0]) + 0.8), *cells[1:]])
    (tmp_path / "ref.csv").write_text("\n".join(lines) + "\n")
    run = tmp_path / "run"
    argv = ["run", "--nominal", ARM6, "--reference", tmp_path / "ref.csv", "--plant", "manual", "--out", run]
    _refused(argv, run, "1 of 150 reference samples", "(samples 41, 0-based)")
    # written by a fresh process too (this one may have compiled the IK's kernels for another test)
    written = subprocess.run([sys.executable, "-m", "ilc_pin.cli", *map(str, argv), "--allow-unreachable"],
                             capture_output=True, text=True, timeout=300)  # fmt: skip
    assert written.returncode == 0, written.stderr
    recorded = json.loads((run / "run.json").read_text())["pending"]["sha256"]
    assert hashlib.sha256((run / "commands" / "trial_0001.csv").read_bytes()).hexdigest() == recorded
    (tmp_path / "child.py").write_text(CHILD)
    procs = [
        subprocess.Popen(
            [sys.executable, str(tmp_path / "child.py"), str(run), str(k)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        for k in range(1, 21)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    assert [out.strip() for out, _ in outputs] == [recorded] * 20, [err for _, err in outputs]
    measured = tmp_path / "m.csv"
    assert _quiet(["sim-robot", run / "commands" / "trial_0001.csv", measured, *STAND_IN])[0] == 0
    assert _quiet(["record", run, measured])[0] == 0  # the untouched command file is accepted


# ---------------------------------------------------------------------------- 7. the property
def _measurement(command: Path, out: Path, offsets, kind: str, scale: float) -> None:
    """What a robot (arm6_worn with encoder ``offsets``) and a tracker send back for ``command``:
    its pose samples, spoilt as ``kind`` says (none, noise, a glitch, scalar-first quaternions,
    millimetres, a frame turned by ``scale`` rad)."""
    argv = ["sim-robot", command, out, *STAND_IN]
    for joint, value in zip(JOINTS, offsets, strict=True):
        argv += ["--zero-offset", f"{joint}={value!r}"]
    assert _quiet(argv)[0] == 0
    header, rows = _rows(out.read_text())
    first = 1 if header[0] == "t" else 0
    p, q = slice(first, first + 3), slice(first + 3, first + 7)
    if kind == "noise":
        rows[:, p] += np.random.default_rng(len(rows)).normal(0, 1e-3 * scale, rows[:, p].shape)
    elif kind == "glitch":
        rows[len(rows) // 2, first] += scale
    elif kind == "scalar first":
        rows[:, q] = rows[:, q][:, [3, 0, 1, 2]]
    elif kind == "millimetres":
        rows[:, p] *= 1000.0
    elif kind == "frame":
        turn = np.array([0.0, 0.0, math.sin(scale / 2), math.cos(scale / 2)])
        rows = np.column_stack([rows[:, :first], _turned(rows[:, first:], turn, True)])
    out.write_text(_text(header, rows))


@pytest.mark.slow
@settings(max_examples=20, deadline=None)
@given(
    st.lists(st.floats(-0.4, 1.2), min_size=2, max_size=2),  # how far joint2's limits move in [rad]
    st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6),  # the robot's encoder offsets [rad]
    st.floats(0.005, 0.4),  # --max-step [rad]
    st.lists(
        st.sampled_from(["none", "noise", "glitch", "scalar first", "millimetres", "frame"]),
        min_size=3,
        max_size=3,
    ),  # fmt: skip
    st.floats(0.0, 1.0),  # the spoiling's size
    st.booleans(),  # timed
)
def test_nothing_typed_or_measured_commands_a_joint_outside_the_urdf_or_beyond_the_step(
    tmp_path_factory, move, offsets, max_step, kinds, scale, timed
):
    root = tmp_path_factory.mktemp("prop")
    run = root / "run"
    lo, hi = LIMITS["joint2"][0] + move[0], LIMITS["joint2"][1] - move[1]
    argv = ["run", "--nominal", ARM6, "--radius", "0.03", "--plant", "manual"]
    argv += ["--limits", f"joint2={lo!r}:{hi!r}", "--max-step", repr(max_step), "--out", run]
    argv += ["--duration", "1.2", "--rate", "10"] if timed else ["--samples", "12"]
    code, _, err = _quiet(argv)
    wider = lo < LIMITS["joint2"][0] or hi > LIMITS["joint2"][1]
    if wider:  # refused, nothing written
        assert code == 2 and "--allow-wider-limits" in err and not run.exists()
        return
    if code == 2:  # the narrowed limits leave the circle out of reach (or too fast): refused
        assert ("cannot be reached" in err or "too fast" in err) and not run.exists(), err
        return
    assert code == 0, err
    for k, kind in enumerate(kinds, start=1):
        command = run / "commands" / f"trial_{k:04d}.csv"
        if not command.is_file():
            break  # the run stopped
        measured = root / f"m{k}.csv"
        _measurement(command, measured, offsets, kind, scale)
        before = _snapshot(run)
        code, _, err = _quiet(["record", run, measured])
        if code == 2:  # refused: the run as it was
            assert _snapshot(run) == before
            break
    assert _check_commands(run, max_step) >= 1
    for theta in _commands(run):
        assert np.all(theta[:, 1] >= lo) and np.all(theta[:, 1] <= hi)
