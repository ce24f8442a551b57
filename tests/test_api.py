"""The public surface: ``__all__`` is sorted and every name exists."""

from __future__ import annotations

import importlib
import pkgutil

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


def test_every_modules_all_is_sorted_and_resolves():
    """One test over every module (it was one test per module: 91 one-line cases); every
    problem of every module is listed in the failure."""
    problems = []
    for name in MODULES:
        module = importlib.import_module(name)
        names = getattr(module, "__all__", None)
        if names is None:
            problems.append(f"{name} has no __all__")
            continue
        if names != sorted(names):
            problems.append(f"{name}.__all__ is not sorted")
        missing = [n for n in names if not hasattr(module, n)]
        if missing:
            problems.append(f"{name}.__all__ names missing attributes: {missing}")
    assert len(MODULES) > 80 and not problems, problems


def test_version_is_the_distribution_version():
    from importlib.metadata import version

    assert ilc_pin.__version__ == version("ilc_pin")
