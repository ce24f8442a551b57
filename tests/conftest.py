"""Shared test settings: deterministic hypothesis runs, the repository's paths, one
``ilc-pin reproduce --fast`` run for the tests of its JSON, figures and report, and no skips in CI.

Under ``CI=true`` (``.ci/run`` sets it) a skipped test is reported as failed: CI installs every
dependency of the suite, so a skip there means a broken set-up, never a pass.
"""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ilc_pin",
    derandomize=True,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("ilc_pin")

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf"


def in_ci() -> bool:
    """True when the environment variable ``CI`` is ``true`` (or ``1``)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.skipped and in_ci() and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = "failed"
        report.longrepr = f"skipped under CI=true, where nothing may skip: {reason}"


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory):
    """One ``ilc-pin reproduce --fast`` run: ``(out dir, exit code, console text, figures)``,
    ``figures`` mapping each PNG name to the matplotlib Figure written to it (``paper_figures.save``
    is wrapped during the run)."""
    from ilc_pin.cli import main
    from ilc_pin.paper import figures as paper_figures

    out = tmp_path_factory.mktemp("reproduce")
    console = io.StringIO()
    drawn = {}
    save = paper_figures.save

    def keep(fig, path):
        drawn[Path(path).name] = fig
        return save(fig, path)

    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(console):
        patch.setattr(paper_figures, "save", keep)
        code = main(["reproduce", "--out", str(out), "--fast"])
    return out, code, console.getvalue(), drawn


@pytest.fixture
def checkout(tmp_path, monkeypatch):
    """A scratch directory that looks like the checkout to the pages' relative paths (``urdf/``)."""
    (tmp_path / "urdf").symlink_to(URDF)
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def stand_in(checkout, monkeypatch):
    """The checkout, with ``ilc-pin`` on PATH for the shell that runs ``--plant-cmd``."""
    import sys

    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    return checkout
