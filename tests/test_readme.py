"""The README's code, run: it cannot drift from the package.

Every ```python block runs (the blocks that continue the minimal example after it, in one fresh
namespace) and prints what its comments show; every `ilc-pin` command of the ```bash blocks that
runs in seconds runs through ``ilc_pin.cli.main`` in a scratch directory, its output compared to
the output the README shows; the TOML example is a working ``--config`` file; the flags the
README lists are the parser's; the table of the paper's numbers is what ``ilc_pin.paper.experiments``
computes. The few commands not run are listed in ``NOT_RUN`` with the reason.
"""

from __future__ import annotations

import builtins
import io
import json
import math
import os
import re
import shlex
import socket
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, URDF

from ilc_pin.cli import build_parser, main
from ilc_pin.paper import experiments as paper

README = (ROOT / "README.md").read_text()
PLACEHOLDER = "/path/to/ilc_pin"  # the README's stand-in for the directory a command runs in
EQ23_UPPER = np.array([math.pi / 2, math.pi / 2, math.pi / 5, math.pi / 10])  # Eq. 23, symmetric


def _blocks(lang: str) -> list[tuple[int, str]]:
    """``(line number, code)`` of every fenced block of ``lang`` ('' = no language), dedented."""
    out = []
    for m in re.finditer(r"^( *)```(\w*)\n(.*?)^\1```$", README, re.MULTILINE | re.DOTALL):
        if m.group(2) == lang:
            indent = len(m.group(1))
            code = "".join(line[indent:] + "\n" for line in m.group(3).splitlines())
            out.append((README[: m.start()].count("\n") + 1, code))
    return out


def _section(title: str) -> str:
    start = README.index(f"\n## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start : end if end > 0 else None]


# ---------------------------------------------------------------------------- python blocks
# how to recognise each block, and the block whose names it continues to use
PYTHON_BLOCKS = {
    "minimal": ("worn = load_robot(bundled_urdf(", None),
    "ik": ("ik = IKSolver(nominal, task)", "minimal"),
    "session": ("RunSession.open(settings, work)", None),
    "viewer": ("LiveViewer(", "minimal"),  # "task, nominal, worn: the minimal example above"
}


def _python_block(name: str) -> tuple[int, str]:
    marker = PYTHON_BLOCKS[name][0]
    (found,) = [b for b in _blocks("python") if marker in b[1]]
    return found


def _run_python(name: str) -> tuple[dict, list[str]]:
    """Run block ``name`` after the block it continues, in a fresh namespace; what it printed."""
    printed: list[str] = []

    def record(*args, **kwargs):
        buffer = io.StringIO()
        builtins.print(*args, **{**kwargs, "file": buffer})
        printed.append(buffer.getvalue().rstrip("\n"))

    namespace: dict = {"__name__": "readme", "print": record}
    chain = [name]
    while PYTHON_BLOCKS[chain[0]][1] is not None:
        chain.insert(0, PYTHON_BLOCKS[chain[0]][1])
    for step in chain:
        del printed[:]  # only the last block's prints are its own
        line, code = _python_block(step)
        exec(compile(code, f"README.md, block at line {line}", "exec"), namespace)  # noqa: S102
    return namespace, printed


def _print_comments(name: str) -> list[str]:
    """The comments after the block's ``print(...)`` calls: what the README says they print."""
    return re.findall(r"^print\(.*\)  # (.*)$", _python_block(name)[1], re.MULTILINE)


def test_every_python_block_of_the_readme_is_one_of_those_tested():
    names = []
    for _, code in _blocks("python"):
        matches = [n for n, (marker, _) in PYTHON_BLOCKS.items() if marker in code]
        assert len(matches) == 1, f"a README python block this file does not know:\n{code}"
        names.append(matches[0])
    assert names == list(PYTHON_BLOCKS)  # each once, in README order


def test_minimal_example_converges_and_prints_status_and_eq15_per_trial():
    ns, printed = _run_python("minimal")
    assert _print_comments("minimal") == ["converged, Eq. 15 norm per trial"]
    result = ns["result"]
    # Eq. 15: the mean over samples of the squared error, computed here from each trial's errors
    eq15 = [float(np.mean(np.sum(t.e**2, axis=1))) for t in result.trials]
    np.testing.assert_allclose(result.errors, eq15, rtol=1e-12)
    assert printed == [f"converged {result.errors}"]
    assert result.errors[-1] < 1e-8 <= min(result.errors[:-1])  # tol=1e-8: stopped when first below
    # theta = result.theta  # (61, 4) learnt joint trajectory, inside Eq. 23's limits
    shape = re.search(r"^theta = result.theta  # \((\d+), (\d+)\) learnt .* inside Eq. 23's limits$",
                      _python_block("minimal")[1], re.MULTILINE)  # fmt: skip
    assert shape, "the comment on theta changed: update this test"
    theta = ns["theta"]
    assert theta.shape == (int(shape.group(1)), int(shape.group(2)))
    np.testing.assert_array_equal(theta, result.trials[-1].theta)
    assert np.all(np.abs(theta) <= EQ23_UPPER)


def test_session_block_runs_trial_by_trial_into_its_run_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns, printed = _run_python("session")
    result = ns["result"]
    assert _print_comments("session") == [f"{result.status} {len(result.trials)}"] == printed
    assert result.status == "converged"
    run = tmp_path / "runs" / "lib"
    stored = sorted(p.name for p in (run / "trials").iterdir())
    assert stored == [
        f"trial_{k:04d}.{ext}" for k in range(1, len(result.trials) + 1) for ext in ("json", "npz")
    ]
    assert json.loads((run / "run.json").read_text())["status"] == "converged"
    shape = re.search(r"theta = session.plan\(\)  # \((\d+), (\d+)\) joints", _python_block("session")[1])
    assert shape and ns["theta"].shape == (int(shape.group(1)), int(shape.group(2)))


def test_constrained_ik_block_prints_what_its_comment_shows():
    ns, printed = _run_python("ik")
    (shown,) = _print_comments("ik")  # {'converged': 61} (61, 4) (2, 3)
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


def test_viewer_block_serves_on_loopback_writes_the_replay_and_plots_and_stops(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the block writes replay.html and plots/ where it runs
    ns, printed = _run_python("viewer")
    (url,) = printed  # print(viewer.url): "a URL such as http://127.0.0.1:7000/static/"
    m = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/static/", url)
    assert m, url
    assert ns["result"].converged
    # "it embeds the viewer and every mesh, needs no network ... (about 1.7 MB for the planar arm)"
    html = (tmp_path / "replay.html").read_text()
    assert "<script" in html and not re.search(r"""(?:src|href)=["']?(?:https?:)?//""", html)
    assert len(html.encode()) == pytest.approx(1.7e6, rel=0.1)
    for png in ("errors.png", "paths.png", "joints.png"):  # the plots the README names
        assert (tmp_path / "plots" / png).read_bytes().startswith(b"\x89PNG")
    # "It is stopped by close()": leaving the with block closed it, nothing listens any more
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", int(m.group(1))), timeout=2):
        pass


# ---------------------------------------------------------------------------- bash blocks
NOT_RUN = {
    "./scripts/demo": "sets up .venv, then the demo (tests/test_demo.py runs it)",
    "./scripts/test": "sets up .venv, then the whole suite, this file included",
    "python3 -m venv .venv && .venv/bin/pip install -e .": "a network install: the venv running this",
    ".venv/bin/pip install -e '.[test]'": "a network install: the venv running this",
    "ilc-pin study --robots 20 --wear-random 0.005 --gamma 0.8,1,1.2 --law paper,model --noise 0,2e-5 "
    "--tol 1e-4 --max-trials 10 --out studies/planar": "240 runs, about a minute on 2 cores; "
    "tests/test_study.py runs small studies through the same code",
    "dask scheduler --host 127.0.0.1 --port 8786": "a long-running server; tests/test_study.py starts "
    "one on a free port",
    "dask worker tcp://127.0.0.1:8786 --nworkers 2 --nthreads 1": "a long-running server; "
    "tests/test_study.py starts workers",
    "ilc-pin study --robots 200 --wear-random 0.005 --gamma 0.8,1 --scheduler tcp://127.0.0.1:8786 "
    "--out studies/big": "needs the cluster above; tests/test_study.py runs a study on the one it starts",
}


def _bash_commands() -> list[str]:
    """Every command of the ```bash blocks, continuation lines joined, comments dropped."""
    commands = []
    for _, code in _blocks("bash"):
        for command in code.replace("\\\n", " ").splitlines():
            command = re.sub(r"\s+#.*$", "", command).strip()
            if command:
                commands.append(" ".join(command.split()))
    return commands


def _cli(argv: str, capsys) -> tuple[int, str]:
    words = shlex.split(argv)
    assert words[0] == "ilc-pin"
    code = main(words[1:])
    return code, capsys.readouterr().out


@pytest.fixture
def checkout(tmp_path, monkeypatch):
    """A scratch directory that looks like the checkout to the README's relative paths."""
    (tmp_path / "urdf").symlink_to(URDF)
    monkeypatch.chdir(tmp_path)
    return tmp_path


_STAND_IN = (
    "'ilc-pin sim-robot {command} {measured} --urdf urdf/arm6_worn.urdf --ee tool --zero-offset joint2=0.001 "
    "--noise 2e-5 --seed "
)
_REAL_ROBOT = {  # "On a real robot", run by the tests below
    "ilc-pin run --nominal urdf/arm6_nominal.urdf --plant manual --tol 2e-4 --out runs/bench",
    "ilc-pin sim-robot runs/bench/commands/trial_0001.csv measured.csv --urdf urdf/arm6_worn.urdf --ee tool "
    "--zero-offset joint2=0.001 --noise 2e-5 --seed 1",
    "ilc-pin record runs/bench measured.csv",
    "ilc-pin status runs/bench",
    f"ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 2e-4 --out runs/arm --plant-cmd {_STAND_IN}1'",
    f"ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 1e-6 --out runs/floor --plant-cmd {_STAND_IN}1'",
    "ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 1e-6 --gamma-schedule 1,0.5,0.25 --out runs/schedule "
    f"--plant-cmd {_STAND_IN}1'",
    "ilc-pin run --nominal urdf/arm6_nominal.urdf --reference sweep --max-trials 1 --out runs/sweep "
    f"--plant-cmd {_STAND_IN}3'",
    "ilc-pin wear urdf/arm6_worn.urdf --zero-offset joint2=0.001 -o arm6_true.urdf",
    "ilc-pin calibrate runs/sweep -o arm6_calibrated.urdf --truth arm6_true.urdf",
    f"ilc-pin run --nominal arm6_calibrated.urdf --tol 2e-4 --out runs/calibrated --plant-cmd {_STAND_IN}1'",
}


_TRACKER = (  # "Calibrating from tracker data", run by the test below
    "ilc-pin wear urdf/arm6_worn.urdf -o arm6_tracked.urdf --name arm6_tracked --zero-offset joint2=0.003 "
    "--zero-offset joint5=-0.002",
    "ilc-pin sim-campaign --actual arm6_tracked.urdf --markers-on link6 --postures 60 --seed 1 "
    "-o campaign.csv",
    "ilc-pin calibrate --nominal urdf/arm6_nominal.urdf --data campaign.csv --markers-on link6 -o "
    "arm6_from_tracker.urdf --validate 5 --json campaign.json --truth arm6_tracked.urdf",
)


def test_every_bash_command_is_run_here_or_listed_as_not_run():
    run_here = {
        "ilc-pin info urdf/arm6_nominal.urdf",
        "ilc-pin wear urdf/arm6_nominal.urdf -o my_arm_worn.urdf --name arm6_worn --scale joint3=1.02 "
        "--scale joint4=0.985 --scale joint5=0.985 --offset joint6=0.003,0,0",
        "ilc-pin run --nominal urdf/arm6_nominal.urdf --actual my_arm_worn.urdf --out runs/arm6",
        'ilc-pin run --robot panda --wear "--scale panda_joint3=1.02 --scale panda_joint5=0.985 '
        '--offset panda_joint7=0,0.003,0"',
        "ilc-pin run --actual urdf/arm6_worn.urdf --nominal urdf/arm6_nominal.urdf --out runs/cal",
        "ilc-pin calibrate runs/cal -o arm6_calibrated.urdf --truth urdf/arm6_worn.urdf",
        *_TRACKER,
        *_REAL_ROBOT,
    }
    assert sorted(_bash_commands()) == sorted(run_here | set(NOT_RUN))


def _command(prefix: str) -> str:
    (found,) = [c for c in _bash_commands() if c.startswith(prefix)]
    return found


def test_your_own_robot_steps_print_and_write_what_the_readme_shows(checkout, capsys):
    # 1. info: DoF, the limits and chain lengths of the URDF (read here from the file), the frames
    code, out = _cli(_command("ilc-pin info "), capsys)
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
    command = _command("ilc-pin wear urdf/arm6_nominal.urdf")
    code, out = _cli(command, capsys)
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

    # 3. run: the output shown in the README, line for line (the same numbers to every printed digit)
    command = _command("ilc-pin run --nominal urdf/arm6_nominal.urdf --actual")
    code, out = _cli(command, capsys)
    assert code == 0
    shown = _output_block_after(command)
    assert out.replace(str(checkout), PLACEHOLDER).splitlines() == shown.splitlines()

    # 4. the learnt trajectory: one row per sample, a column per joint, named by the header
    csv = checkout / "runs" / "arm6" / "theta_learnt.csv"
    header = csv.read_text().splitlines()[0].split(",")
    assert header == [j.get("name") for j in movable]
    assert np.loadtxt(csv, delimiter=",", skiprows=1).shape == (100, 6)


def _output_block_after(command: str) -> str:
    """The output the README shows for ``command``: the first no-language block after its own."""
    (start,) = [
        line for line, code in _blocks("bash") if command in " ".join(code.replace("\\\n", " ").split())
    ]
    return min(block for block in _blocks("") if block[0] > start)[1]


def test_worn_panda_command_converges_in_4_trials(checkout, capsys):
    """ "The same with an arm from example-robot-data (Panda, worn as in step 2, converges in 4 trials)"."""
    code, out = _cli(_command("ilc-pin run --robot panda"), capsys)
    assert code == 0
    assert re.search(r"^converged: .* at trial 4; limit violations: 0$", out, re.MULTILINE)
    (run_dir,) = (checkout / "runs").iterdir()  # the default runs/<date-time>
    assert len(list((run_dir / "trials").glob("trial_*.json"))) == 4
    assert "package://example-robot-data/" in (run_dir / "actual.urdf").read_text()


def test_the_calibration_commands_print_what_the_readme_says(checkout, capsys):
    section = _section("What is wrong with the robot: calibration from the trials")
    code, _ = _cli(_command("ilc-pin run --actual urdf/arm6_worn.urdf"), capsys)
    assert code == 0
    code, out = _cli(_command("ilc-pin calibrate runs/cal"), capsys)
    assert code == 0
    found = re.search(r"(\d+) of (\d+) parameter directions determined", out)
    assert f"({found.group(1)} of {found.group(2)} directions;" in section
    assert "valid near the recorded trajectory; record a wider one for a full calibration" in out
    error = re.search(r"nominal rms ([\d.]+) mm .* calibrated rms ([\d.]+) mm", out)
    nominal, calibrated = float(error.group(1)), float(error.group(2))
    assert f"{nominal:.1f} mm -> {calibrated:.3f} mm" in section
    assert (checkout / "arm6_calibrated.urdf").exists()


def test_the_tracker_campaign_commands_print_and_write_what_the_readme_shows(checkout, capsys):
    section = _section("Calibrating from tracker data")
    for command in _TRACKER:
        code, out = _cli(command, capsys)
        assert code == 0, command
    assert out.splitlines() == _output_block_after(_TRACKER[-1]).splitlines()  # to every printed digit
    report = json.loads((checkout / "campaign.json").read_text())
    assert f"stays at {report['rms_heldout_calibrated_mm']:.3f} mm" in section
    assert f"against the nominal's {report['rms_heldout_nominal_mm']:.1f} mm" in section
    assert (checkout / "arm6_from_tracker.urdf").is_file()
    truth = {
        (p["joint"], p["kind"]): t for p, t in zip(report["parameters"], report["truth_change"], strict=True)
    }
    z = [abs(p["change"] - truth[(p["joint"], p["kind"])]) / p["std_error"] for p in report["parameters"]
         if p["identified"]]  # fmt: skip
    assert max(z) < 2.3 and "within 2.3 standard errors of the truth" in section


# ---------------------------------------------------------------------------- TOML example
def test_the_toml_example_is_a_config_file_that_runs(checkout, capsys, monkeypatch):
    ((_, toml),) = _blocks("toml")
    (checkout / "exp.toml").write_text(toml)
    (checkout / "elsewhere").mkdir()
    monkeypatch.chdir(checkout / "elsewhere")  # its paths are relative to the file, not to here
    code, _ = _cli(f"ilc-pin run --config {checkout / 'exp.toml'} --out {checkout / 'runs' / 'cfg'}", capsys)
    assert code == 0
    run = json.loads((checkout / "runs" / "cfg" / "run.json").read_text())
    resolved = run["resolved"]
    # every setting of the file, as resolved (paths relative to the file)
    assert resolved["nominal"] == str(checkout / "urdf" / "arm6_nominal.urdf")
    assert resolved["wear"] == "--scale joint3=1.02 --offset joint6=0.003,0,0"
    assert resolved["reference"] == "figure8" and resolved["radius"] == 0.08 and resolved["samples"] == 200
    assert (
        resolved["limits"] == ["joint1=-1.5:1.5"] and resolved["max_trials"] == 8 and resolved["tol"] == 1e-7
    )
    assert run["robots"]["nominal"]["lower"][0] == -1.5 and run["robots"]["nominal"]["upper"][0] == 1.5
    assert (checkout / "runs" / "cfg" / "actual.urdf").is_file()  # the actual robot came from wear
    ref = np.loadtxt(checkout / "runs" / "cfg" / "reference.csv", delimiter=",", skiprows=1)
    assert ref.shape[0] == 200
    # "flags given on the command line override it"
    code, _ = _cli(
        f"ilc-pin run --config ../exp.toml --out {checkout / 'runs' / 'cfg2'} --max-trials 1", capsys
    )
    assert code == 1  # stopped by the trial cap: not converged
    assert json.loads((checkout / "runs" / "cfg2" / "run.json").read_text())["resolved"]["max_trials"] == 1


# ---------------------------------------------------------------------------- flags
def _options(command: str) -> set[str]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    return {o for a in sub.choices[command]._actions for o in a.option_strings} - {"-h", "--help"}


def _commands() -> set[str]:
    (sub,) = [a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction"]
    return set(sub.choices)


def test_the_command_synopsis_lists_every_command_with_flags_it_has():
    (synopsis,) = [code for _, code in _blocks("") if code.startswith("ilc-pin info ")]
    listed: dict[str, set[str]] = {}
    command = None
    for line in synopsis.splitlines():
        if line.startswith("ilc-pin "):
            command = line.split()[1]
            listed[command] = set()
        usage = line.split("   ")[0] if line.startswith("ilc-pin ") else line.strip().split("   ")[0]
        listed[command] |= set(re.findall(r"(?<![\w-])--?[a-z][\w-]*", usage))
    assert set(listed) == _commands()
    for command, flags in listed.items():
        assert flags <= _options(command), (command, flags - _options(command))
    assert listed["demo"] == _options("demo")  # the demo's flags are only documented here


def test_the_run_flag_table_documents_exactly_the_run_flags():
    table = _section("Command line").split("| flag | meaning |")[1].split("\n\n")[0]
    first_column = [re.split(r"(?<!\\)\|", row)[1] for row in table.splitlines()[2:]]  # \| is a cell's |
    flags = {f for cell in first_column for f in re.findall(r"`(--[a-z][\w-]*)", cell)}
    assert flags == _options("run")


def test_the_bench_options_are_the_bench_flags():
    perf = _section("Performance")
    options = set(re.findall(r"`(--[a-z][\w-]*)", perf.split("Options:")[1].split("\n\n")[0]))
    assert options | {"--json"} == _options("bench")
    assert "`--json FILE` writes the same table" in perf


# ---------------------------------------------------------------------------- the paper's numbers
def _paper_row(result: str) -> list[str]:
    (row,) = [r for r in _section("The paper's numbers").splitlines() if r.startswith(f"| {result}")]
    return [cell.strip() for cell in row.strip("|").split("|")]


def test_the_papers_numbers_table_is_what_the_package_computes():
    _, printed, ours = _paper_row("Fig. 1(c)")
    assert ours == printed == ", ".join(f"{t:.4f}" for t in paper.fig1c().theta)
    _, printed, ours = _paper_row("Eq. 5")
    m = re.fullmatch(r"\((.*)\), violates 0 <= theta1", printed)
    assert m and ours == "the same, flagged"
    theta = [float(v) for v in m.group(1).replace("pi/2", str(math.pi / 2)).split(",")]
    data = paper.eq5()
    np.testing.assert_allclose(data["theta"], theta, atol=1e-12)
    assert data["violates_limits"] is True and data["theta"][0] < 0  # below 0 <= theta1
    _, printed, ours = _paper_row("Table 1")
    m = re.fullmatch(r"(\d) trials, ([\d.]+), ([\d.]+), ([\d.]+) \(every cell within ([\de.-]+)\)", ours)
    assert m, ours
    assert printed == f"{m.group(1)} trials, e_norm {m.group(2)}, {m.group(3)}, {m.group(4)}"
    rows = paper.table1_rows(paper.table1())
    assert len(rows) == int(m.group(1))
    assert [f"{r['e_norm']:.3f}" for r in rows] == [m.group(2), m.group(3), m.group(4)]
    within = float(m.group(5))
    cells = ("x_des", "y_des", "theta1", "theta2", "x", "y", "e_norm")
    assert max(abs(o[c] - p[c]) for o, p in zip(rows, paper.TABLE1, strict=True) for c in cells) <= within


# ---------------------------------------------------------------------------- on a real robot
@pytest.fixture
def stand_in(checkout, monkeypatch):
    """The checkout, with ``ilc-pin`` on PATH for the shell that runs ``--plant-cmd``."""
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    return checkout


def _replayed(run) -> tuple[float, float]:
    """RMS and max [m] over the samples of the tool position error of the learnt joints on the
    stand-in without noise (the worn arm6, joint2 turned by its 1 mrad encoder offset)."""
    from ilc_pin.robot import load_robot
    from ilc_pin.runs.measurements import read_command
    from ilc_pin.task import PoseTask

    worn = load_robot(URDF / "arm6_worn.urdf", "tool")
    theta = read_command(run / "theta_learnt.csv", worn.joint_names)
    theta[:, worn.joint_names.index("joint2")] += 0.001
    ref = np.loadtxt(run / "reference.csv", delimiter=",", skiprows=1)
    d = np.array(
        [np.linalg.norm(PoseTask().measure(worn, q)[:3] - r[:3]) for q, r in zip(theta, ref, strict=True)]
    )
    return float(np.sqrt(np.mean(d**2))), float(d.max())


def _in_order(shown: str, out: str) -> bool:
    lines = iter(out.splitlines())
    return all(any(line == got for got in lines) for line in shown.splitlines())


def test_on_a_real_robot_by_hand(stand_in, capsys):
    codes = []
    for command in sorted(_REAL_ROBOT, key=list(_bash_commands()).index)[:4]:
        code, out = _cli(command, capsys)
        codes.append(code)
    assert codes == [0, 0, 0, 0]
    status = _command("ilc-pin status runs/bench")
    assert out.replace(str(stand_in), PLACEHOLDER).splitlines() == _output_block_after(status).splitlines()
    section = " ".join(_section("On a real robot").split())
    assert f"default 5 % of the chain's length, {_plausible_mm():.1f} mm on arm6" in section


def _plausible_mm() -> float:
    from ilc_pin.robot import load_robot
    from ilc_pin.runs.external import chain_length

    return 50.0 * chain_length(load_robot(URDF / "arm6_nominal.urdf", "tool"))


def test_on_a_real_robot_with_a_command(stand_in, capsys):
    section = " ".join(_section("On a real robot").split())
    command = _command("ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 2e-4 --out runs/arm")
    code, out = _cli(command, capsys)
    assert code == 0
    assert _in_order(_output_block_after(command), out), out
    _, worst = _replayed(stand_in / "runs" / "arm")
    assert f"within {1e3 * worst:.3f} mm of the circle" in section and worst < 1.5e-4  # target 0.15 mm
    figures = {}
    for name, flags in (("floor", "--out runs/floor"), ("schedule", "--gamma-schedule 1,0.5,0.25")):
        code, out = _cli(_command(f"ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 1e-6 {flags}"), capsys)
        assert code == 1 and "plateau: no improvement beyond the noise over the last 3 trials" in out
        run = stand_in / "runs" / name
        trials = len(list((run / "trials").glob("trial_*.json")))
        noise = re.search(r"noise level about (\S+) per coordinate", out).group(1)
        figures[name] = (trials, noise, *(1e3 * v for v in _replayed(run)))
    (f, s) = figures["floor"], figures["schedule"]
    assert f"after {f[0]} and {s[0]} trials, estimating the noise at {f[1]} and {s[1]}" in section
    assert (
        f"{f[2]:.3f} mm rms ({f[3]:.3f} max) off the circle at gain 1 and {s[2]:.3f} mm rms ({s[3]:.3f} max)"
        in (section)
    )
    assert s[2] < 0.7 * f[2]  # the schedule lowers the arm's floor


def test_on_a_real_robot_calibrate_first(stand_in, capsys):
    section = " ".join(_section("On a real robot").split())
    code, _ = _cli(_command("ilc-pin run --nominal urdf/arm6_nominal.urdf --reference sweep"), capsys)
    assert code == 1  # the trial cap of 1: one trial to calibrate from
    assert len(list((stand_in / "runs" / "sweep" / "trials").glob("trial_*.json"))) == 1
    assert _cli(_command("ilc-pin wear urdf/arm6_worn.urdf --zero-offset"), capsys)[0] == 0
    code, out = _cli(_command("ilc-pin calibrate runs/sweep"), capsys)
    assert code == 0
    m = re.search(r"nominal rms ([\d.]+) mm .*calibrated rms ([\d.]+) mm", out)
    nominal, calibrated = float(m.group(1)), float(m.group(2))
    assert calibrated < 0.02 * nominal  # the target: within 2 % of the nominal's error
    assert (
        f"within {m.group(2)} mm rms of the stand-in on 200 random in-limit configurations, against the "
        f"nominal's {m.group(1)} mm ({100 * calibrated / nominal:.2f} %; target 2 %)"
    ) in section
    code, out = _cli(_command("ilc-pin run --nominal arm6_calibrated.urdf"), capsys)
    assert code == 0 and re.search(r"^converged: .* at trial 1;", out, re.MULTILINE)
    shown = _output_block_after(
        _command("ilc-pin run --nominal urdf/arm6_nominal.urdf --tol 2e-4 --out runs/arm")
    )
    assert "at trial 3;" in shown and "converges in 1 trial instead of 3" in section
    _, worst = _replayed(stand_in / "runs" / "calibrated")
    assert f"(replayed without noise: {1e3 * worst:.3f} mm)" in section
