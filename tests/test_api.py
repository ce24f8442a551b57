"""The public surface: ``__all__`` is sorted and every name exists."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import ilc_pin

MODULES = sorted(
    ["ilc_pin"]
    + [
        m.name
        for m in pkgutil.walk_packages(ilc_pin.__path__, "ilc_pin.")
        if not m.name.endswith(".__main__")  # importing it runs the command line
    ]
)


def test_every_library_module_is_checked():
    """The discovery above sees the package's subpackages and their modules."""
    assert {"ilc_pin.ik", "ilc_pin.ik.solver", "ilc_pin.ik.kernels.rounds", "ilc_pin.robot"} <= set(MODULES)
    assert {"ilc_pin.cli.run", "ilc_pin.runs.directory", "ilc_pin.viz.live", "ilc_pin.paper.report"} <= set(
        MODULES
    )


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
