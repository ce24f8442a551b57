#!/usr/bin/env python3
"""Trials to tolerance, the paper's law (Eq. 14) against the identified-model law, noise-free and
with 0.02 mm noise: ``ilc-pin bench --laws``.

Usage: ``.venv/bin/python scripts/bench_laws.py [--json laws.json]``. It measures; it asserts
nothing (about 30 s on a 2-core machine).
"""

from __future__ import annotations

import sys

from ilc_pin.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--laws", *sys.argv[1:]]))
