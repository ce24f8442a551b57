"""Shared test settings: deterministic hypothesis runs, the repository's paths, one
``ilc-pin reproduce --fast`` run for the tests of its JSON, figures and report, and no skips in CI.

Under ``CI=true`` (``.ci/run`` sets it) a skipped test is reported as failed, a module skipped while
it is collected (a module-level ``pytest.importorskip``) as a collection error, and an xfail
(xfailed or xpassed) as failed: CI installs every dependency of the suite, so a skip there means a
broken set-up, and an expected failure is a known bug that must not pass as green.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from pathlib import Path

import numpy as np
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
EQ23 = (math.pi / 2, math.pi / 2, math.pi / 5, math.pi / 10)
"""The paper's Eq. 23: ``|theta_k| <= EQ23[k]`` [rad] on the planar 4-link arm's joints 1..4."""


def urdf_limits(path: Path, joints) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` [rad or m] of ``joints`` as the URDF's text writes them (the ``<limit>``
    of each ``<joint>``), read with ElementTree: independent of Pinocchio and of ilc_pin's loader,
    so a test that compares commanded joints with them catches a wrong source of limits."""
    import xml.etree.ElementTree as ET

    found = {j.get("name"): j.find("limit") for j in ET.parse(path).getroot().iter("joint")}
    lower = [float(found[name].get("lower")) for name in joints]
    upper = [float(found[name].get("upper")) for name in joints]
    return np.array(lower), np.array(upper)


def in_ci() -> bool:
    """True when the environment variable ``CI`` is ``true`` (or ``1``)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1")


def _reason(longrepr) -> str:
    return longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Under CI: a skip (in the body, at set-up by a marker) and an xfail (xfailed, or xpassed)
    fail the test."""
    outcome = yield
    report = outcome.get_result()
    if not in_ci():
        return
    if hasattr(report, "wasxfail"):
        reason = report.wasxfail
        del report.wasxfail  # else the terminal still counts it as xfailed / xpassed
        report.outcome = "failed"
        report.longrepr = f"an xfail under CI=true, where every test must pass: {reason}"
    elif report.skipped:
        report.outcome = "failed"
        report.longrepr = f"skipped under CI=true, where nothing may skip: {_reason(report.longrepr)}"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    """Under CI: a module that skips while it is imported (a module-level ``importorskip``) is a
    collection error, not a skipped module."""
    outcome = yield
    report = outcome.get_result()
    if in_ci() and report.skipped:
        report.outcome = "failed"
        report.longrepr = (
            f"{collector.nodeid} skipped at collection under CI=true, where nothing may skip: "
            f"{_reason(report.longrepr)}"
        )


def pytest_configure(config):
    # pytest-xdist registers it; without the plugin (-p no:xdist) the mark is still ours to add
    config.addinivalue_line("markers", "xdist_group(name): run on the worker of the group (pytest-xdist)")


SLOW_FIXTURES = frozenset({"reproduced", "two_workers", "cmd_run", "browser"})
"""Fixtures of several seconds (``reproduce --fast``; a study on a 2-worker cluster; a run whose
plant is a command; Chromium): a test that uses one is in the slow tier, whatever its own time,
and in a parallel run the tests that use one run on one worker, so that it is computed once."""


@pytest.hookimpl(tryfirst=True)  # before ``-m`` deselects by marker
def pytest_collection_modifyitems(config, items):
    """The slow tier: the tests marked ``slow`` and those that use a fixture of
    :data:`SLOW_FIXTURES` (``./scripts/test -m "not slow"`` runs the rest).

    For a parallel run (``./scripts/test``: pytest-xdist, ``--dist loadgroup``): a test that uses
    one of :data:`SLOW_FIXTURES` joins its ``xdist_group`` (one ``ilc-pin reproduce --fast``, one
    study, one ``--plant-cmd`` run, one Chromium per run). Cheaper fixtures of module scope are
    computed again on each worker that needs them, which balances the workers better; and the
    workers take the slow tier first."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        used = sorted(SLOW_FIXTURES & set(info.names_closure)) if info is not None else []
        if used:
            item.add_marker(pytest.mark.slow)
            item.add_marker(pytest.mark.xdist_group(used[0]))
    if hasattr(config, "workerinput"):  # a pytest-xdist worker: the slow tier first (in order), so
        items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # no long test starts last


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

    from ilc_pin.ik import IKSolver

    def counted(name, size):
        method = getattr(IKSolver, name)

        def wrapper(self, y, *args, **kwargs):
            REPRODUCED_WORK[name] += size(y)
            return method(self, y, *args, **kwargs)

        return wrapper

    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(console):
        patch.setattr(paper_figures, "save", keep)
        for name in REPRODUCED_WORK:  # the samples the IK solves, one by one or batched
            patch.setattr(IKSolver, name, counted(name, (lambda y: 1) if name == "solve" else len))
        code = main(["reproduce", "--out", str(out), "--fast"])
    return out, code, console.getvalue(), drawn


REPRODUCED_WORK = {"solve": 0, "solve_batch": 0, "solve_path": 0}
"""What :func:`reproduced`'s IK solved: single samples, and the samples of batched trials."""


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
