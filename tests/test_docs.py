"""The docs site: built with warnings as errors (offline, into a temporary directory), every page
in the nav, every tutorial with its test, every error class on the troubleshooting page and its
examples run, every module in the API reference, the command-line page's flags the parser's, the
paper page's numbers what ``ilc-pin reproduce`` computes.

To add a page: docs/howto/docs.md ("Adding a tutorial").
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import re
import shlex
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT
from mdpage import PLACEHOLDER, Page, cli, commands, options

import ilc_pin
from ilc_pin.cli import main
from ilc_pin.errors import IlcPinError

DOCS = ROOT / "docs"
CLI_PAGE = Page("docs/howto/cli.md")
TROUBLE = Page("docs/howto/troubleshooting.md")


def _nav_pages() -> list[str]:
    """Every page the nav of mkdocs.yml lists (``- Title: path.md`` lines), in order."""
    return re.findall(r"^ *- [^:\n]+: (\S+\.md)$", (ROOT / "mkdocs.yml").read_text(), re.MULTILINE)


# ---------------------------------------------------------------------------- the build
@pytest.mark.slow
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("mkdocs", reason="the docs extra: pip install -e '.[docs]'")
    pytest.importorskip("mkdocstrings_handlers.python", reason="the docs extra: pip install -e '.[docs]'")
    site = tmp_path / "site"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "-f",
            str(ROOT / "mkdocs.yml"),
            "-d",
            str(site),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "WARNING" not in done.stderr, done.stderr[-3000:]
    for page in _nav_pages():
        assert (site / page.replace(".md", ".html")).is_file(), page
    api = (site / "api" / "ik.html").read_text()
    assert 'id="ilc_pin.ik.solver.IKSolver"' in api  # the reference is generated, not empty
    assert "https://" not in (site / "index.html").read_text().split("<body")[0]  # nothing from a CDN


def test_every_page_is_in_the_nav_and_every_nav_entry_is_a_page():
    pages = sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md"))
    assert sorted(_nav_pages()) == pages


def test_every_tutorial_has_its_test_and_every_tutorial_test_its_page():
    pages = {p.stem.replace("-", "_") for p in (DOCS / "tutorials").glob("*.md")}
    tests = {p.stem.removeprefix("test_tutorial_") for p in (ROOT / "tests").glob("test_tutorial_*.py")}
    assert pages == tests, (pages - tests, tests - pages)
    for name in pages:  # and the test opens its page
        text = (ROOT / "tests" / f"test_tutorial_{name}.py").read_text()
        assert f'Page("docs/tutorials/{name.replace("_", "-")}.md")' in text, name


# ---------------------------------------------------------------------------- the API reference
def _modules() -> list[str]:
    names = ["ilc_pin"]
    for info in pkgutil.walk_packages(ilc_pin.__path__, "ilc_pin."):
        names.append(info.name)
    return sorted(n for n in names if not n.endswith("__main__"))


def test_every_module_is_in_the_api_reference_except_the_sub_commands():
    documented = set()
    for page in (DOCS / "api").glob("*.md"):
        documented |= set(re.findall(r"^::: ([\w.]+)$", page.read_text(), re.MULTILINE))
    sub_commands = {f"ilc_pin.cli.{name.replace('-', '_')}" for name in commands()}
    wanted = set(_modules()) - sub_commands - {"ilc_pin", "ilc_pin.cli"}
    assert documented == wanted, (wanted - documented, documented - wanted)
    index = Page("docs/api/index.md").text  # the top-level names, each in the overview's table
    for name in ilc_pin.__all__:
        value = getattr(ilc_pin, name)
        if name != "__version__" and not (isinstance(value, type) and issubclass(value, IlcPinError)):
            assert f"`{name}`" in index, name


# ---------------------------------------------------------------------------- troubleshooting
def _error_classes() -> set[type]:
    for name in _modules():
        importlib.import_module(name)
    found, todo = set(), [IlcPinError]
    while todo:
        cls = todo.pop()
        found.add(cls)
        todo.extend(cls.__subclasses__())
    return {c for c in found if c.__module__.startswith("ilc_pin")}


def test_the_troubleshooting_page_has_a_section_for_every_error_class():
    headings = re.findall(r"^## (\w+)$", TROUBLE.text, re.MULTILINE)
    names = {c.__name__ for c in _error_classes()}
    assert len(names) >= 15 and names <= set(headings), names - set(headings)
    assert set(headings) - names == set(), set(headings) - names  # no section for a class that is gone
    # every class the source raises is one of them (a raise site of a new class fails here)
    raised = set()
    for path in (ROOT / "src" / "ilc_pin").rglob("*.py"):
        raised |= set(
            re.findall(
                r"raise (\w+(?:Error|NotFound|Robot|Gain|Limits|Reference|Task|Joint))\(", path.read_text()
            )
        )
    raised -= {"ValueError", "KeyError", "RuntimeError", "AssertionError", "AttributeError", "TypeError"}
    assert raised <= names, raised - names


@pytest.mark.slow
def test_every_example_on_the_troubleshooting_page_prints_the_line_it_shows(checkout, capsys, monkeypatch):
    monkeypatch.setenv("PATH", f"{sys.executable.rsplit('/', 1)[0]}:/usr/bin:/bin")
    shown_after = {}
    for line, code in TROUBLE.blocks("bash"):
        later = [b for b in TROUBLE.blocks("") if b[0] > line]
        last = code.strip().splitlines()[-1]
        shown_after[" ".join(last.split())] = later[0][1] if later else None
    checked = 0
    for command in TROUBLE.commands():
        code = main(shlex.split(command)[1:])
        err = capsys.readouterr().err.replace(str(checkout), PLACEHOLDER)
        shown = shown_after.get(command)
        if shown is None or not err:
            assert code == 0 and not err, (command, code, err)
            continue
        assert err.splitlines() == shown.splitlines(), command
        assert code == (1 if "the plant failed" in err else 2), (command, code)
        checked += 1
    assert checked >= 14


# ---------------------------------------------------------------------------- the command-line page
def test_the_run_flag_table_documents_exactly_the_run_flags():
    rows = CLI_PAGE.table("| flag | meaning |")
    flags = {f for row in rows for f in re.findall(r"(--[a-z][\w-]*)", row["flag"])}
    assert flags == options("run")


def test_the_bench_options_are_the_bench_flags():
    perf = Page("docs/performance.md").section("Method")
    listed = set(re.findall(r"`(--[a-z][\w-]*)", perf.split("Options:")[1].split("\n\n")[0]))
    assert listed | {"--json"} == options("bench")
    assert "`--json FILE` writes the same table" in perf


@pytest.mark.slow
def test_the_toml_example_is_a_config_file_that_runs(checkout, capsys, monkeypatch):
    (_, toml), _ = CLI_PAGE.blocks("toml")
    (checkout / "exp.toml").write_text(toml)
    (checkout / "elsewhere").mkdir()
    monkeypatch.chdir(checkout / "elsewhere")  # its paths are relative to the file, not to here
    code, _ = cli(f"ilc-pin run --config {checkout / 'exp.toml'} --out {checkout / 'runs' / 'cfg'}", capsys)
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
    code, _ = cli(
        f"ilc-pin run --config ../exp.toml --out {checkout / 'runs' / 'cfg2'} --max-trials 1", capsys
    )
    assert code == 1  # stopped by the trial cap: not converged
    assert json.loads((checkout / "runs" / "cfg2" / "run.json").read_text())["resolved"]["max_trials"] == 1


# ---------------------------------------------------------------------------- the paper page
@pytest.mark.slow
def test_the_paper_page_states_what_reproduce_computes(reproduced):
    out, code, _, _ = reproduced
    assert code == 0
    data = json.loads((out / "reproduce.json").read_text())
    text = Page("docs/paper.md").flat()
    st = data["stability"]
    assert "stable below 2 / 1.25 = 1.6" in text and st["linearised_bound"] == pytest.approx(1.6, abs=1e-3)
    assert "fastest at 2 / (0.9 + 1.25) = 0.93" in text
    assert st["fastest_gamma_predicted"] == pytest.approx(2 / 2.15, abs=1e-3)
    assert st["paper_claim"] == 1.8 and round(st["paper_diag_bound"], 1) == 1.8
    eig = sorted(np.ravel(st["linearised_eigenvalues"]))
    np.testing.assert_allclose(eig, [0.9, 1.25], atol=1e-6)
    fig8 = data["fig8"]
    assert (fig8["no_limits"]["trials"], fig8["limits"]["trials"]) == (2, 2)
    assert (fig8["no_limits"]["paper_trials"], fig8["limits"]["paper_trials"]) == (2, 4)
    assert "converges in 2 trials with and without Eq. 23's limits (paper: 2 and 4)" in text
    literal = data["literal_eq24"]
    assert len(literal["unreachable_samples"]) == literal["n_samples"] and literal["violations"] == 0
    assert "every sample is out of reach under Eq. 23's limits" in text


def test_the_timed_toml_example_is_a_config_file_that_runs(checkout, capsys):
    _, (_, toml) = CLI_PAGE.blocks("toml")
    (checkout / "timed.toml").write_text(toml)
    code, printed = cli(
        f"ilc-pin run --config {checkout / 'timed.toml'} --out {checkout / 'runs' / 'timed'}", capsys
    )
    assert code == 1  # three trials of Eq. 14 on a lagging robot do not converge
    resolved = json.loads((checkout / "runs" / "timed" / "run.json").read_text())["resolved"]
    assert resolved["duration"] == 0.8 and resolved["servo"] == "5.0,0.7,0.01" and resolved["max_trials"] == 3
    assert resolved["velocity_limits"] == pytest.approx([0.9 * v for v in (2.175,) * 4 + (2.61,) * 3])
    assert resolved["acceleration_limits"][:2] == [15.0, 40.0]
    assert "timed:   0.8 s, 81 samples" in printed and "joint servo of 5 Hz, damping 0.7" in printed
