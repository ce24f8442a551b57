#!/usr/bin/env python3
"""Time the package's constrained IK beside SciPy SLSQP and pink: ``ilc-pin bench``.

Usage: ``.venv/bin/python scripts/bench_ik.py [--repeats 5] [--json bench.json] [...]``
(every option of ``ilc-pin bench --help``). Needs ``pip install -e '.[bench]'``.
It measures; it asserts nothing.
"""

from __future__ import annotations

import sys

from ilc_pin.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
