"""``ilc-pin``, the command line: :func:`main` and one module per sub-command (``run``, ``info``,
``wear``, ``demo``, ``reproduce``, ``bench``), each parsing its flags, calling the library,
printing and returning the exit code."""

from .main import COMMANDS, build_parser, main

__all__ = ["COMMANDS", "build_parser", "main"]
