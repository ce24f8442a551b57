"""Under ``CI=true`` nothing skips and nothing is an expected failure: ``conftest.py`` turns a skip
(in a test, by a marker, or of a whole module at collection) and an xfail (xfailed or xpassed) into
a failure, and ``.ci/run`` sets ``CI=true``."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT

SKIPPING = """
import pytest

def test_skips_in_its_body():
    pytest.skip("a dependency is missing")

@pytest.mark.skipif(True, reason="a marker says so")
def test_skipped_by_a_marker():
    pass

def test_passes():
    assert True
"""

MODULE_SKIP = """
import pytest

nonesuch = pytest.importorskip("ilc_pin_a_module_that_is_not_installed")

def test_never_collected():
    pass
"""

XFAIL = """
import pytest

@pytest.mark.xfail(reason="a known bug, marked")
def test_marked_xfail_that_fails():
    assert False

def test_xfail_in_its_body():
    pytest.xfail("a known bug, in the body")

@pytest.mark.xfail(reason="a known bug that passes")
def test_marked_xfail_that_passes():
    assert True

def test_passes():
    assert True
"""

# file -> (summary under CI=true, what its output must hold; summary outside CI)
CASES = {
    "test_skipping.py": (
        "1 failed, 1 passed, 1 error",  # the marker skips at set-up: an error
        ["skipped under CI=true", "a dependency is missing", "a marker says so"],
        "1 passed, 2 skipped",
    ),
    "test_module_skip.py": (
        "1 error",
        ["skipped at collection under CI=true", "ilc_pin_a_module_that_is_not_installed"],
        "1 passed, 1 skipped",  # test_other.py's test passes beside it
    ),
    "test_xfail.py": (
        "3 failed, 1 passed",
        [
            "an xfail under CI=true",
            "a known bug, marked",
            "a known bug, in the body",
            "a known bug that passes",
        ],
        "1 passed, 2 xfailed, 1 xpassed",
    ),
}
SOURCES = {
    "test_skipping.py": {"test_skipping.py": SKIPPING},
    "test_module_skip.py": {
        "test_module_skip.py": MODULE_SKIP,
        "test_other.py": "def test_passes():\n    pass\n",
    },
    "test_xfail.py": {"test_xfail.py": XFAIL},
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("ci", ["true", ""])
@pytest.mark.slow
def test_a_skip_or_an_xfail_fails_under_ci_and_stays_what_it_is_outside(ci, name, tmp_path):
    shutil.copy(ROOT / "tests" / "conftest.py", tmp_path / "conftest.py")
    for file, text in SOURCES[name].items():
        (tmp_path / file).write_text(text)
    env = {**os.environ, "CI": ci}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-p",
            "no:xdist",
            "-rA",
            str(tmp_path),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    summary = proc.stdout.strip().splitlines()[-1]
    in_ci, needles, outside = CASES[name]
    if ci:
        assert proc.returncode != 0, proc.stdout
        assert in_ci in summary and "skipped" not in summary and "xfail" not in summary, proc.stdout
        for needle in needles:
            assert needle in proc.stdout, (needle, proc.stdout)
    else:
        assert proc.returncode == 0, proc.stdout
        assert outside in summary, proc.stdout


def test_ci_run_sets_ci_true_before_the_tests():
    script = (ROOT / ".ci" / "run").read_text().splitlines()
    code = [line.strip() for line in script if line.strip() and not line.lstrip().startswith("#")]
    assert "export CI=true" in code
    assert code.index("export CI=true") < next(k for k, line in enumerate(code) if "./scripts/test" in line)


def test_the_suite_runs_in_parallel_ci_runs_both_tiers_and_the_fast_tier_is_documented():
    script = (ROOT / "scripts" / "test").read_text()
    assert "parallel=(-n auto --dist loadgroup)" in script and '"${parallel[@]}" "$@"' in script
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    (call,) = [line for line in ci if line.startswith("./scripts/test")]
    assert " -m " not in f" {call} " and "slow" not in call  # every tier
    page = (ROOT / "docs" / "howto" / "docs.md").read_text()
    assert './scripts/test -m "not slow"' in page and "SLOW_FIXTURES" in page
    import tomllib

    markers = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]["markers"]
    assert any(m.startswith("slow:") for m in markers)
