"""The public surface: ``__all__`` is sorted and every name exists."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import ilc_pin

MODULES = [
    "ilc_pin",
    "ilc_pin.errors",
    "ilc_pin.robot",
    "ilc_pin.robots",
    "ilc_pin.task",
    "ilc_pin.ik",
    "ilc_pin.kernels",
    "ilc_pin.plant",
    "ilc_pin.trajectory",
    "ilc_pin.norms",
    "ilc_pin.ilc",
    "ilc_pin.arimoto",
    "ilc_pin.paper",
    "ilc_pin.files",
    "ilc_pin.console",
    "ilc_pin.bundled",
    "ilc_pin.wear",
    "ilc_pin.rundir",
    "ilc_pin.config",
    "ilc_pin.progress",
    "ilc_pin.viz",
    "ilc_pin.plots",
    "ilc_pin.analysis",
    "ilc_pin.paper_figures",
    "ilc_pin.report",
    "ilc_pin.bench",
    "ilc_pin.cli",
]


def test_every_library_module_is_checked():
    """Every module of the package except the CLI's sub-command modules is in MODULES."""
    found = {m.name for m in pkgutil.walk_packages(ilc_pin.__path__, "ilc_pin.")}
    library = {n for n in found if n.split(".")[1] != "commands"}
    assert library == set(MODULES) - {"ilc_pin"}


@pytest.mark.parametrize("name", MODULES)
def test_all_is_sorted_and_resolves(name):
    module = importlib.import_module(name)
    names = getattr(module, "__all__", None)
    assert names is not None, f"{name} has no __all__"
    assert names == sorted(names), f"{name}.__all__ is not sorted"
    missing = [n for n in names if not hasattr(module, n)]
    assert not missing, f"{name}.__all__ names missing attributes: {missing}"


def test_version_is_the_distribution_version():
    from importlib.metadata import version

    assert ilc_pin.__version__ == version("ilc_pin")
