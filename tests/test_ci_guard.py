"""Under ``CI=true`` nothing skips: ``conftest.py`` turns a skip into a failure, and ``.ci/run``
sets ``CI=true``."""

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


@pytest.mark.parametrize("ci", ["true", ""])
def test_a_skip_fails_under_ci_and_stays_a_skip_outside(ci, tmp_path):
    shutil.copy(ROOT / "tests" / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_skipping.py").write_text(SKIPPING)
    env = {**os.environ, "CI": ci}
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA", str(tmp_path)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    summary = proc.stdout.strip().splitlines()[-1]
    if ci:
        assert proc.returncode == 1, proc.stdout
        assert "1 failed, 1 passed, 1 error" in summary, proc.stdout  # the marker skips at set-up
        assert proc.stdout.count("skipped under CI=true") >= 2
        assert "a dependency is missing" in proc.stdout and "a marker says so" in proc.stdout
    else:
        assert proc.returncode == 0, proc.stdout
        assert "1 passed, 2 skipped" in summary, proc.stdout


def test_ci_run_sets_ci_true_before_the_tests():
    script = (ROOT / ".ci" / "run").read_text().splitlines()
    code = [line.strip() for line in script if line.strip() and not line.lstrip().startswith("#")]
    assert "export CI=true" in code
    assert code.index("export CI=true") < next(k for k, line in enumerate(code) if "./scripts/test" in line)
