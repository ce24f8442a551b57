"""``ilc-pin``: the command line. ``build_parser()`` and ``main(argv) -> int``; nothing else
in the package reads ``argv``.

Each sub-command lives in ``ilc_pin.cli.<name>`` and provides ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Exit codes: 0 success (converged), 1 finished
without success (not converged), 2 bad input (one line on stderr, no traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import IlcPinError

__all__ = ["COMMANDS", "build_parser", "main"]

COMMANDS = ("reproduce", "demo", "info", "wear", "run", "record", "status", "calibrate", "sim-robot", "bench")
"""Sub-commands, in the order ``--help`` lists them (modules under ``ilc_pin.cli``)."""


class _Parser(argparse.ArgumentParser):
    """argparse with exit code 2 and a one-line message for usage errors (its default too)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="ilc-pin",
        description="Task-space iterative learning control for manipulators with kinematic "
        "modelling errors and joint limits (Pinocchio + ProxSuite).",
    )
    parser.add_argument("--version", action="version", version=f"ilc-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"ilc_pin.cli.{name.replace('-', '_')}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ilc-pin`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0)
    try:
        return int(args._run(args))
    except IlcPinError as exc:
        print(f"ilc-pin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ilc-pin: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
