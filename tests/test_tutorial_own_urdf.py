"""docs/tutorials/own-urdf.md, run: info, wear and run print and write what the page shows; the
Panda converges as it says; the python blocks print what their comments show. (The page's table
of the arms ``--robot`` knows is run row by row by tests/test_any_urdf.py.)"""

from __future__ import annotations

import json
import re
import shlex
import xml.etree.ElementTree as ET

import numpy as np
from conftest import URDF
from mdpage import PLACEHOLDER, Page, cli

PAGE = Page("docs/tutorials/own-urdf.md")
IK, SESSION = "ik = IKSolver(nominal, task)", "RunSession.open(settings, work)"


def test_every_command_of_the_page_is_run_here():
    assert sorted(PAGE.commands()) == sorted(
        [
            "ilc-pin info urdf/arm6_nominal.urdf",
            "ilc-pin wear urdf/arm6_nominal.urdf -o my_arm_worn.urdf --name arm6_worn --scale joint3=1.02 "
            "--scale joint4=0.985 --scale joint5=0.985 --offset joint6=0.003,0,0",
            "ilc-pin run --nominal urdf/arm6_nominal.urdf --actual my_arm_worn.urdf --out runs/arm6",
            'ilc-pin run --robot panda --wear "--scale panda_joint3=1.02 --scale panda_joint5=0.985 '
            '--offset panda_joint7=0,0.003,0"',
        ]
    )
    assert [[m for m in (IK, SESSION) if m in code] for _, code in PAGE.blocks("python")] == [[IK], [SESSION]]


def test_your_own_robot_steps_print_and_write_what_the_page_shows(checkout, capsys):
    # 1. info: DoF, the limits and chain lengths of the URDF (read here from the file), the frames
    code, out = cli(PAGE.command("ilc-pin info "), capsys)
    assert code == 0
    root = ET.parse(URDF / "arm6_nominal.urdf").getroot()
    movable = [j for j in root.iter("joint") if j.get("type") != "fixed"]
    assert f"{len(movable)} DoF, end-effector frame 'tool'" in out
    for joint in root.iter("joint"):
        xyz = np.array(joint.find("origin").get("xyz").split(), dtype=float)
        assert re.search(rf"^  {joint.get('name')} .* length {np.linalg.norm(xyz):.4f} m", out, re.MULTILINE)
        if joint.get("type") != "fixed":
            limit = joint.find("limit")
            lo, hi = float(limit.get("lower")), float(limit.get("upper"))
            bounds = re.escape(f"[{lo:+.4f}, {hi:+.4f}]")
            assert re.search(rf"^ +\d+  {joint.get('name')} .* {bounds}$", out, re.MULTILINE)
    assert "frames (--ee candidates):" in out and out.rstrip().endswith(", tool")

    # 2. wear: "this writes exactly urdf/arm6_worn.urdf", and says how far each origin moved
    command = PAGE.command("ilc-pin wear urdf/arm6_nominal.urdf")
    code, out = cli(command, capsys)
    assert code == 0
    assert (checkout / "my_arm_worn.urdf").read_bytes() == (URDF / "arm6_worn.urdf").read_bytes()
    origins = {
        j.get("name"): np.array(j.find("origin").get("xyz").split(), dtype=float) for j in root.iter("joint")
    }
    words = shlex.split(command)
    for flag, spec in zip(words, words[1:], strict=False):
        joint, value = spec.split("=") if flag in ("--scale", "--offset") else (None, None)
        if flag == "--scale":  # t' = FACTOR t
            moved = abs(float(value) - 1) * np.linalg.norm(origins[joint])
        elif flag == "--offset":  # t' = t + (dx, dy, dz)
            moved = np.linalg.norm(np.array(value.split(","), dtype=float))
        else:
            continue
        assert re.search(rf"^  {joint}: .*\(moved {moved * 1e3:.3f} mm\)$", out, re.MULTILINE), joint

    # 3. run: the output shown on the page, line for line (the same numbers to every printed digit)
    command = PAGE.command("ilc-pin run --nominal urdf/arm6_nominal.urdf --actual")
    code, out = cli(command, capsys)
    assert code == 0
    shown = PAGE.output_after(command)
    assert out.replace(str(checkout), PLACEHOLDER).splitlines() == shown.splitlines()

    # 4. the learnt trajectory: one row per sample, a column per joint, named by the header
    csv = checkout / "runs" / "arm6" / "theta_learnt.csv"
    header = csv.read_text().splitlines()[0].split(",")
    assert header == [j.get("name") for j in movable]
    assert np.loadtxt(csv, delimiter=",", skiprows=1).shape == (100, 6)


def test_worn_panda_command_converges_in_4_trials(checkout, capsys):
    """ "The same with an arm from example-robot-data (Panda, worn as in step 2, converges in 4 trials)"."""
    assert "(Panda, worn as in step 2, converges in 4 trials)" in PAGE.flat()
    code, out = cli(PAGE.command("ilc-pin run --robot panda"), capsys)
    assert code == 0
    assert re.search(r"^converged: .* at trial 4; limit violations: 0$", out, re.MULTILINE)
    (run_dir,) = (checkout / "runs").iterdir()  # the default runs/<date-time>
    assert len(list((run_dir / "trials").glob("trial_*.json"))) == 4
    assert "package://example-robot-data/" in (run_dir / "actual.urdf").read_text()


def test_constrained_ik_block_prints_what_its_comment_shows():
    ns, printed = PAGE.run_python(IK)
    (shown,) = PAGE.print_comments(IK)  # {'converged': 61} (61, 4) (2, 3)
    assert printed == [shown]
    one, path, again = ns["one"], ns["path"], ns["again"]
    # one = ik.solve(...)  # IKResult: theta, status, residual, iterations, active, objective
    fields = ("theta", "status", "residual", "iterations", "active", "objective")
    assert type(one).__name__ == "IKResult" and all(hasattr(one, f) for f in fields)
    assert one.status == "converged" and one.residual < 1e-9
    # "IKBatch holds arrays (...) and the tuple of statuses (status), one row per sample, and is
    # also a sequence of IKResult"
    for batch in (path, again):
        assert type(batch).__name__ == "IKBatch" and len(batch) == 61
        arrays = [f for f in fields if f != "status"]
        assert all(isinstance(getattr(batch, f), np.ndarray) and len(getattr(batch, f)) == 61 for f in arrays)
        assert isinstance(batch.status, tuple) and all(isinstance(s, str) for s in batch.status)
        assert type(batch[22]).__name__ == "IKResult"
        np.testing.assert_array_equal(batch[22].theta, batch.theta[22])


def test_session_block_runs_trial_by_trial_into_its_run_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns, printed = PAGE.run_python(SESSION)
    result = ns["result"]
    assert PAGE.print_comments(SESSION) == [f"{result.status} {len(result.trials)}"] == printed
    assert result.status == "converged"
    run = tmp_path / "runs" / "lib"
    stored = sorted(p.name for p in (run / "trials").iterdir())
    assert stored == [
        f"trial_{k:04d}.{ext}" for k in range(1, len(result.trials) + 1) for ext in ("json", "npz")
    ]
    assert json.loads((run / "run.json").read_text())["status"] == "converged"
    shape = re.search(r"theta = session.plan\(\)  # \((\d+), (\d+)\) joints", PAGE.python_block(SESSION)[1])
    assert shape and ns["theta"].shape == (int(shape.group(1)), int(shape.group(2)))
