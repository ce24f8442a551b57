"""The README, checked: it cannot drift from the package.

Its first block is the two set-up commands; it stays short (the rest is in docs/, whose pages
are tested by tests/test_docs.py and tests/test_tutorial_*.py); the minimal example runs and
prints what its comments show; the command table lists exactly the parser's commands, with flags
they have; the paper's table is what ``ilc_pin.paper.experiments`` computes; every link points at
a file of the repository. The trials-to-tolerance table is recomputed by
tests/test_calibration.py; the performance table holds recorded benchmark runs (dated).
"""

from __future__ import annotations

import importlib.metadata
import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import ROOT
from mdpage import Page, commands, options

from ilc_pin.paper import experiments as paper

README = Page("README.md")
EQ23_UPPER = np.array([math.pi / 2, math.pi / 2, math.pi / 5, math.pi / 10])  # Eq. 23, symmetric
MAX_LINES = 250


def test_the_readme_is_short_and_opens_with_the_set_up_commands_and_ilc_pin_on_path():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= MAX_LINES
    assert lines[0] == "# ilc_pin" and lines[2] == "```bash" and lines[6] == "```"
    assert [line.split()[0] for line in lines[3:6]] == ["./scripts/demo", "source", "./scripts/test"]
    assert (
        lines[4].split()[:2] == ["source", ".venv/bin/activate"] and "puts ilc-pin on your PATH" in lines[4]
    )
    for script in ("demo", "test", "docs"):  # the scripts it names exist and run
        path = ROOT / "scripts" / script
        assert path.is_file() and path.stat().st_mode & 0o111, path


def test_the_set_up_commands_do_what_their_comments_say():
    (_, first), *_ = README.blocks("bash")
    env = (ROOT / "scripts" / "_env.sh").read_text()
    demo, test = (ROOT / "scripts" / "demo").read_text(), (ROOT / "scripts" / "test").read_text()
    assert "then the worn 4-link arm learns the figure-eight" in first and "exec ilc-pin demo" in demo
    assert "with the test, bench and docs extras, then runs the test suite" in first
    assert '_env.sh" test,bench,dask,docs' in test and "python -m pytest" in test and "-m venv .venv" in env
    # the demo says where ilc-pin is when it is not on the caller's PATH (python -m venv makes
    # bin/activate); pip's and numba's output go to the log, not the terminal
    assert 'echo "$ILC_PIN_HINT"' in demo and "source .venv/bin/activate" in env
    assert env.count('>>"$LOG" 2>&1') == 4 and "| grep" not in env


def test_the_set_up_script_shows_only_its_own_lines(tmp_path):
    """scripts/_env.sh with a pip that prints setuptools' banners and warnings: the terminal shows
    the script's own lines; the noise is in .venv/setup.log; a failure shows the log's tail."""
    import shutil
    import subprocess

    root = tmp_path / "checkout"
    (root / "scripts").mkdir(parents=True)
    shutil.copy(ROOT / "scripts" / "_env.sh", root / "scripts" / "_env.sh")
    (root / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    fake = root / ".venv" / "bin"
    fake.mkdir(parents=True)
    (fake / "python").write_text(
        "#!/bin/sh\n"
        'case "$*" in *"pip install"*) echo "  !!"; echo "   ****** Please be careful ******"; '
        'echo "WARNING: Location ignored" >&2; [ -n "$FAIL" ] && exit 1; exit 0;; esac\nexit 0\n'
    )
    (fake / "python").chmod(0o755)
    script = f'source "{root}/scripts/_env.sh" ""; echo "PATH-HINT: $ILC_PIN_HINT"'
    done = subprocess.run(
        ["bash", "-c", script], capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"}
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines()[:2] == [
        "installing ilc_pin and its dependencies (pip)...",
        "compiling the IK kernels (numba, once per installation)...",
    ]
    assert "!!" not in done.stderr + done.stdout and "WARNING" not in done.stderr
    assert "!!" in (root / ".venv" / "setup.log").read_text()
    assert "source .venv/bin/activate" in done.stdout
    (root / ".venv" / ".ilc_pin_installed").unlink()
    failed = subprocess.run(
        ["bash", "-c", script], capture_output=True, text=True, env={"PATH": "/usr/bin:/bin", "FAIL": "1"}
    )
    assert failed.returncode == 1 and "pip install -e '.' failed; the last lines of" in failed.stderr
    assert "Please be careful" in failed.stderr  # the log's tail, when it matters


def test_every_relative_link_and_image_of_the_readme_exists():
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README.text)
    assert targets
    for target in targets:
        assert not target.startswith("http"), target
        assert (ROOT / target).exists(), target
    assert (ROOT / "docs" / "images" / "demo_paths.png").read_bytes().startswith(b"\x89PNG")


def test_the_readme_has_the_sections_the_issue_lists_in_order():
    headings = re.findall(r"^## (.+)$", README.text, re.MULTILINE)
    assert headings == [
        "Install",
        "What it solves",
        "Minimal example",
        "Command line",
        "Performance",
        "The paper's numbers",
        "Limitations",
        "Citation",
        "Documentation",
    ]


def test_minimal_example_converges_and_prints_status_and_eq15_per_trial():
    ns, printed = README.run_python("worn = load_robot(bundled_urdf(")
    assert [b for _, b in README.blocks("python")] == [README.python_block("worn = load_robot(")[1]]
    assert README.print_comments("worn = load_robot(") == ["converged, Eq. 15 norm per trial"]
    result = ns["result"]
    # Eq. 15: the mean over samples of the squared error, computed here from each trial's errors
    eq15 = [float(np.mean(np.sum(t.e**2, axis=1))) for t in result.trials]
    np.testing.assert_allclose(result.errors, eq15, rtol=1e-12)
    assert printed == [f"converged {result.errors}"]
    assert result.errors[-1] < 1e-8 <= min(result.errors[:-1])  # tol=1e-8: stopped when first below
    shape = re.search(r"^theta = result.theta  # \((\d+), (\d+)\) learnt .* inside Eq. 23's limits$",
                      README.python_block("worn = load_robot(")[1], re.MULTILINE)  # fmt: skip
    assert shape, "the comment on theta changed: update this test"
    theta = ns["theta"]
    assert theta.shape == (int(shape.group(1)), int(shape.group(2)))
    np.testing.assert_array_equal(theta, result.trials[-1].theta)
    assert np.all(np.abs(theta) <= EQ23_UPPER)


# ---------------------------------------------------------------------------- the command table
def test_the_command_table_lists_every_command_with_flags_it_has():
    rows = README.table("| command | what it does |")
    listed = {}
    for row in rows:
        words = row["command"].split()
        assert words[0] == "ilc-pin"
        listed[words[1]] = set(re.findall(r"(?<![\w-])--?[a-z][\w-]*", row["command"]))
    assert set(listed) == set(commands())
    for command, flags in listed.items():
        assert flags <= options(command), (command, flags - options(command))
    assert listed["demo"] == options("demo")  # the demo's flags are only documented here


# ---------------------------------------------------------------------------- the paper's numbers
def _paper_row(result: str) -> list[str]:
    (row,) = [r for r in README.section("The paper's numbers").splitlines() if r.startswith(f"| {result}")]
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


def test_the_performance_table_is_the_recorded_run_its_ratios_computed_from_its_times():
    rows = README.table("| what | ilc_pin | peer |")
    assert len(rows) == 7
    for row in rows:
        ours, theirs = (float(row[k].split()[0]) for k in ("ilc_pin", "peer's time"))
        ratio = float(row["ratio"].split("x")[0])  # "23.4x faster": theirs / ours; "0.20x": ours / theirs
        computed = theirs / ours if row["ratio"].endswith("faster") else ours / theirs
        assert abs(computed - ratio) <= 0.051 * max(1.0, ratio / 10), (row, computed)
    section = README.section("Performance")
    assert "2026-12-16" in section and "2026-12-18" in section  # dated (the IK, the processes)


@pytest.mark.slow
def test_the_robot_table_counts_what_the_collection_does():
    """Every count of the example-robot-data table, from tests/zoo.py's pass over the installed
    collection (one per process, shared with tests/test_zoo.py)."""
    import zoo
    from test_zoo import check

    version = importlib.metadata.version("example-robot-data")
    table = README.table("| example-robot-data")
    rows = {r[f"example-robot-data {version}"].replace("`", ""): int(r["URDF files"]) for r in table}
    files = zoo.urdf_files()
    outcomes = {rel: check(rel) for rel in files}
    refused = [rel for rel, cause in outcomes.items() if cause == "task"]
    hinted = [zoo.hinted(rel) for rel in refused]
    assert rows == {
        "in the collection": len(files),
        "ilc-pin info FILE exits 0": sum(zoo.outcome(rel).info_code == 0 for rel in files),
        "the worn twin converges; its learnt joints put the worn tool on the reference": sum(
            cause == "converged" for cause in outcomes.values()
        ),
        "refused before trial 1 in one line: the chain cannot do the task": len(refused),
        "of these, the --task position --normal y the refusal suggests converges": sum(
            run is not None and run.converged and "--normal" in run.flags for run in hinted
        ),
        "refused in one line: no movable joint, or no robot name (ur3.urdf is empty)": sum(
            cause in ("no movable joint", "not a URDF") for cause in outcomes.values()
        ),
        "stopped without converging": sum(
            zoo.outcome(rel).run is not None and zoo.outcome(rel).run.code == 1 for rel in files
        ),
    }
    empty = ET.parse(zoo.ROBOTS / "ur_description" / "urdf" / "ur3.urdf").getroot()
    assert empty.tag == "robot" and len(empty) == 0  # "ur3.urdf is empty": no link, no joint
