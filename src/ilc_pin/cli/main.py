"""``ilc-pin``: the command line. ``build_parser()`` and ``main(argv) -> int``; nothing else
in the package reads ``argv``.

Each sub-command lives in ``ilc_pin.cli.<name>`` and provides ``add_arguments(parser)`` and
``run(args) -> int``; its one-line help is in :data:`COMMANDS`, so that ``ilc-pin --help``
imports no sub-command. Exit codes: 0 success (converged), 1 finished
without success (not converged), 2 bad input (one line on stderr, no traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import IlcPinError

__all__ = ["COMMANDS", "build_parser", "main"]

COMMANDS = {
    "reproduce": "run the paper's experiments (Table 1, Figs. 1, 3-5, Arimoto): reproduce.json, figures, "
    "REPORT.md",
    "demo": "the bundled worn 4-link arm learning the figure-eight under its joint limits",
    "info": "show a URDF's joints, limits, frames (the --ee candidates) and link lengths",
    "wear": "write a worn URDF: scaled links, offset joints, random wear (everything else kept)",
    "run": "learn a joint trajectory for any robot: URDFs or example-robot-data arms, worn models, run dirs",
    "record": "record the measurement of a run's pending trial (a robot driven by hand), write the next "
    "commands",
    "status": "show a run's trials, its pending command and what to do next",
    "drop": "undo the last 'ilc-pin record' of a run (or every trial from N on): its pending command "
    "comes back",
    "replay": "write the self-contained HTML replay of a run directory's trials (any plant: simulated, "
    "manual, command)",
    "calibrate": "identify link-length and zero-offset errors from a run's trials or a tracker's campaign; "
    "write a calibrated URDF",
    "study": "many learning runs on Dask: worn twins x gains x laws x noise; results.parquet, summary, plots",
    "sim-robot": "a stand-in robot for --plant-cmd: a worn URDF, encoder offsets, tracker noise, occlusions",
    "sim-campaign": "a simulated calibration campaign: markers on a link seen by a tracker, as a CSV for "
    "calibrate --data",
    "bench": "time the constrained IK beside SciPy SLSQP and pink (problems A and B), and the learning loop",
}
"""Sub-commands and their one-line help, in the order ``--help`` lists them (the modules
``ilc_pin.cli.<name>``, dashes as underscores)."""


class _Parser(argparse.ArgumentParser):
    """argparse with exit code 2 and a one-line message for usage errors (its default too)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every sub-command, or, with ``only``, of that one (the others listed with
    their help but not imported: ``ilc-pin --help`` and each command import only what they use)."""
    parser = _Parser(
        prog="ilc-pin",
        description="Task-space iterative learning control for manipulators with kinematic "
        "modelling errors and joint limits (Pinocchio + ProxSuite).",
    )
    parser.add_argument("--version", action="version", version=f"ilc-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, text in COMMANDS.items():
        p = sub.add_parser(name, help=text, description=text)
        if only is None or name == only:
            module = importlib.import_module(f"ilc_pin.cli.{name.replace('-', '_')}")
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


KERNEL_MODES = ("auto", "compiled", "numpy")
"""``ilc_pin.ik.kernels.dispatch.MODES``, checked here before any sub-command runs (importing
the IK would cost ``--help`` Pinocchio)."""


def _command(argv: Sequence[str]) -> str | None:
    """The sub-command ``argv`` names (its first word that is one), if any."""
    return next((word for word in argv if word in COMMANDS), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ilc-pin`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    from_shell = argv is None  # the console script's call: this process is ilc-pin
    argv = list(sys.argv[1:] if argv is None else argv)
    if from_shell:
        gc.disable()  # the imports make no garbage worth 60 collections (~10 ms)
    try:
        parser = build_parser(only=_command(argv) or "")
    finally:
        if from_shell:
            # The modules and the parser live until exit: moved out of the collector's sight, the
            # run's collections skip them and the interpreter's last one has nothing to walk (~0.1
            # s of a 0.45 s default run, docs/performance.md). A call from Python keeps its GC.
            gc.freeze()
            gc.enable()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0)
    kernels = os.environ.get("ILC_PIN_KERNELS")
    if kernels is not None and kernels.strip().lower() not in KERNEL_MODES:  # before anything runs
        expected = ", ".join(KERNEL_MODES)
        print(f"ilc-pin: error: ILC_PIN_KERNELS={kernels!r}: expected one of {expected}", file=sys.stderr)
        return 2
    try:
        return int(args._run(args))
    except IlcPinError as exc:
        print(f"ilc-pin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ilc-pin: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # ilc-pin info ... | head: the reader left, nothing to report
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - the interpreter flushes it at exit
        except OSError:  # pragma: no cover
            pass
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
