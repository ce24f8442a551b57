"""The versions a run records (``run.json``'s ``versions``): Python's and those of the packages a
run depends on, read from their installed metadata without :mod:`importlib.metadata`.

:mod:`importlib.metadata` costs ~20 ms of a run's start-up to import (it pulls in :mod:`email`,
:mod:`zipfile`, :mod:`socket`) and ~1 ms a lookup; a run needs eight names. This module does
what it does for them: the first ``NAME-VERSION.dist-info`` (or ``.egg-info``) folder on
:data:`sys.path` whose name normalises to the package's (PEP 503: case and runs of ``-_.``
ignored), and the ``Version:`` field of its ``METADATA`` (``PKG-INFO``). ``tests/test_rundir.py``
checks it against :func:`importlib.metadata.version`.
"""

from __future__ import annotations

import os
import platform
import re
import sys

__all__ = ["PACKAGES", "installed_version", "package_versions"]

PACKAGES = ("ilc_pin", "pin", "proxsuite", "numpy", "numba", "example-robot-data", "meshcat", "lxml")
"""The packages whose versions a run records."""

_SEPARATORS = re.compile(r"[-_.]+")
_SUFFIXES = (".dist-info", ".egg-info")


def _normalise(name: str) -> str:
    return _SEPARATORS.sub("-", name).lower()


def _metadata_version(folder: str) -> str | None:
    """The ``Version:`` header of a metadata folder's ``METADATA`` or ``PKG-INFO`` (``None``: neither
    readable, or no such field before the body)."""
    for file in ("METADATA", "PKG-INFO"):
        try:
            with open(os.path.join(folder, file), encoding="utf-8") as fh:
                for line in fh:
                    if not line.strip():
                        break  # the headers end at the first blank line
                    key, _, value = line.partition(":")
                    if key.strip().lower() == "version":
                        return value.strip()
        except OSError:
            continue
    return None


def _folders(path: list[str]) -> dict[str, str]:
    """Normalised distribution name -> its metadata folder, the first on ``path`` for each name
    (one listing of each entry)."""
    out: dict[str, str] = {}
    for entry in path:
        try:
            names = sorted(os.listdir(entry or "."))
        except OSError:  # a zip file, a missing folder
            continue
        for folder in names:
            if folder.endswith(_SUFFIXES):
                dist = _normalise(folder.rsplit(".", 1)[0].split("-", 1)[0])
                out.setdefault(dist, os.path.join(entry or ".", folder))
    return out


def installed_version(name: str, path: list[str] | None = None) -> str | None:
    """The installed version of the distribution ``name`` (``None``: not installed), searching
    ``path`` (default :data:`sys.path`) in order, as :func:`importlib.metadata.version` does."""
    return _versions([name], sys.path if path is None else path)[name]


def _versions(names, path: list[str]) -> dict[str, str | None]:
    folders = _folders(path)
    out: dict[str, str | None] = {}
    for name in names:
        folder = folders.get(_normalise(name))
        out[name] = None if folder is None else _metadata_version(folder)
    return out


def package_versions() -> dict[str, str | None]:
    """Versions of Python and of :data:`PACKAGES` (``None``: not installed)."""
    return {"python": platform.python_version(), **_versions(PACKAGES, sys.path)}
