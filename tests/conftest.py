"""Shared test settings: deterministic hypothesis runs, the repository's paths, and no skips in CI.

Under ``CI=true`` (``.ci/run`` sets it) a skipped test is reported as failed: CI installs every
dependency of the suite, so a skip there means a broken set-up, never a pass.
"""

from __future__ import annotations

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
