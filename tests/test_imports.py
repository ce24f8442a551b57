"""Imports on demand: ``ilc-pin --help``, ``info``, ``wear``, bad-input errors and a small run
import none of the heavy libraries that only other commands (or large trials) need, and
``--help`` not even Pinocchio (each case in a fresh interpreter); the default run none of the
modules only other runs use (docs/performance.md, "Whole processes"). Shell processes freeze
their imports out of the GC and keep it on for the run."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import ROOT

HEAVY = ("numba", "scipy", "meshcat", "matplotlib", "yourdfpy", "trimesh")
SMALL_RUN_SKIPS = (
    "importlib.metadata",  # ~20 ms: the versions of run.json are read by ilc_pin.runs.versions
    "numpy.random",  # the generic postures of ilc_pin.task are an R-sequence
    "_hashlib",  # OpenSSL: ilc_pin.files.sha256_hex is CPython's own SHA-256
    "subprocess",  # --plant-cmd's
    "ilc_pin.ik.batch",  # the compiled batched IK's
    "ilc_pin.calibration",  # the model law's
    "ilc_pin.dynamics",  # --servo's
    "ilc_pin.wear",  # --wear's
)

SCRIPT = """
import contextlib, io, json, sys
from ilc_pin.cli import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    code = main(json.loads(sys.argv[1]))
banned = json.loads(sys.argv[2])
heavy = sorted(b for b in banned if any(m == b or m.startswith(b + ".") for m in sys.modules))
print(json.dumps({"code": code, "heavy": heavy}))
"""


@pytest.mark.parametrize(
    "argv, code",
    [
        (["info", "urdf/arm6_nominal.urdf"], 0),
        (["info", "urdf/arm6_nominal.urdf", "--json"], 0),
        (["wear", "urdf/arm6_nominal.urdf", "-o", "{tmp}/w.urdf", "--scale", "joint3=1.02"], 0),
        (["wear", "urdf/arm6_nominal.urdf", "-o", "{tmp}/w.urdf", "--random", "1e-3", "--zero-offset",
          "joint2=0.01"], 0),
        (["info", "missing.urdf"], 2),
        (["wear", "urdf/arm6_nominal.urdf", "-o", "{tmp}/w.urdf", "--scale", "joint9=1.1"], 2),
        (["wear", "urdf/arm6_nominal.urdf", "-o", "{tmp}/w.urdf"], 2),
    ],
    ids=["info", "info-json", "wear", "wear-random", "info-missing", "wear-unknown-joint", "wear-nothing"],
)  # fmt: skip
@pytest.mark.slow
def test_info_and_wear_import_no_heavy_library(argv, code, tmp_path):
    _check(argv, code, HEAVY, tmp_path)


def _fresh(script: str, *args: str) -> dict:
    """What ``script`` prints (one JSON object) run by a fresh interpreter in the checkout."""
    done = subprocess.run(
        [sys.executable, "-c", script, *args], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _check(argv, code, banned, tmp_path) -> None:
    """``ilc-pin ARGV`` in a fresh interpreter exits with ``code`` and loads none of ``banned``."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    result = _fresh(SCRIPT, json.dumps(argv), json.dumps(list(banned)))
    assert result["code"] == code, argv
    assert result["heavy"] == [], f"ilc-pin {' '.join(argv)} imported {result['heavy']}"


@pytest.mark.parametrize(
    "argv, code, also",
    [
        (["--help"], 0, ("pinocchio", "proxsuite", "numpy")),
        (["run", "--help"], 0, ()),
        (["info", "--help"], 0, ("pinocchio",)),
        (["run", "--nominal", "missing.urdf"], 2, ()),
        (["run", "--gamma", "-1"], 2, ()),
        (["run", "--max-trials", "2", "--out", "{tmp}/run"], 1, SMALL_RUN_SKIPS),  # no compiled kernels
        (["run", "--max-trials", "2", "--out", "{tmp}/run", "--law", "model"], 0, ("numba",)),
    ],
    ids=["help", "run-help", "info-help", "run-missing", "run-bad-gain", "run-small", "run-model-law"],
)  # fmt: skip
@pytest.mark.slow
def test_the_command_line_imports_only_what_the_command_needs(argv, code, also, tmp_path):
    """``also``: modules that must not be loaded either (``--help`` loads no Pinocchio, ProxSuite or
    numpy; the model law needs scipy for its least squares but no numba)."""
    banned = [m for m in HEAVY if not (m == "scipy" and "--law" in argv)] + list(also)
    _check(argv, code, banned, tmp_path)


GC_SCRIPT = """
import contextlib, gc, io, json, sys
from ilc_pin.cli import main
argv, from_python = json.loads(sys.argv[1]), sys.argv[2] == "python"
sys.argv = ["ilc-pin", *argv]
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    code = main(argv) if from_python else main()
print(json.dumps({"code": code, "frozen": gc.get_freeze_count(), "enabled": gc.isenabled()}))
"""


@pytest.mark.parametrize("from_python", [False, True], ids=["shell", "python-call"])
@pytest.mark.slow
def test_the_shell_process_freezes_its_imports_and_keeps_collecting(from_python, tmp_path):
    """``ilc-pin`` as the process (``main()``, the console script's call) moves what its imports
    made out of the collector's sight and runs with the GC on; ``main(argv)`` from Python (a test,
    a notebook) leaves the caller's GC as it was."""
    argv = ["run", "--max-trials", "1", "--out", str(tmp_path / "run")]
    result = _fresh(GC_SCRIPT, json.dumps(argv), "python" if from_python else "shell")
    assert result["code"] == 1 and result["enabled"]  # one trial: not converged, the GC back on
    if from_python:
        assert result["frozen"] == 0
    else:
        assert result["frozen"] > 10_000  # numpy's, Pinocchio's and the package's objects
