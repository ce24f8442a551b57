"""``ilc-pin reproduce``: the paper's worked examples beside the printed values.

Writes ``DIR/reproduce.json``. Each experiment is an entry of :data:`EXPERIMENTS`: a key of the
JSON file, a title, and a function returning ``(data, lines)`` -- the JSON value and the text
printed beside the paper's numbers.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from .. import paper
from ..files import ensure_dir, write_json_atomic

HELP = "reproduce the paper's numbers (Table 1, Fig. 1(c), Eq. 5) and write reproduce.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", default="out/reproduce", type=Path, help="output directory (default: %(default)s)"
    )


def _table1() -> tuple[object, list[str]]:
    rows = paper.table1_rows(paper.table1("qp"))
    cross = paper.table1_rows(paper.table1("closed_form"))
    cols = ("x_des", "y_des", "theta1", "theta2", "x", "y", "e_norm")
    lines = ["   i  " + "  ".join(f"{c:>15}" for c in cols) + "   (ours / paper)"]
    for ours, printed in zip(rows, paper.TABLE1, strict=False):
        cells = "  ".join(f"{ours[c]:>7.3f}/{printed[c]:<7.3f}" for c in cols)
        lines.append(f"{ours['i']:>4}  {cells}")
    dev = max(abs(o[c] - p[c]) for o, p in zip(rows, paper.TABLE1, strict=False) for c in cols)
    dev_cf = max(abs(o[c] - p[c]) for o, p in zip(cross, paper.TABLE1, strict=False) for c in cols)
    lines.append(
        f"trials: {len(rows)} (paper 3); max deviation {dev:.2e} (ProxSuite IK), "
        f"{dev_cf:.2e} (closed form, Eqs. 21-22)"
    )
    return rows, lines


def _fig1c() -> tuple[object, list[str]]:
    res = paper.fig1c()
    theta = [float(v) for v in res.theta]
    lines = [
        "theta ours : "
        + ", ".join(f"{v:.4f}" for v in theta)
        + f"   ({res.status}, residual {res.residual:.1e})",
        "theta paper: " + ", ".join(f"{v:.4f}" for v in paper.FIG1C_THETA),
    ]
    return {"theta": theta}, lines


def _eq5() -> tuple[object, list[str]]:
    data = paper.eq5()
    lines = [
        "theta ours : "
        + ", ".join(f"{v:.4f}" for v in data["theta"])
        + f"   violates 0 <= theta1: {data['violates_limits']}",
        "theta paper: " + ", ".join(f"{v:.4f}" for v in paper.EQ5_THETA) + "   violates: True",
    ]
    return data, lines


EXPERIMENTS: list[tuple[str, str, Callable[[], tuple[object, list[str]]]]] = [
    ("table1", "Table 1: 2-link pointing task, gamma = 1", _table1),
    ("fig1c", "Fig. 1(c): constrained IK, 0 <= theta1 <= pi/2", _fig1c),
    ("eq5", "Eq. 5: Arimoto's raw update", _eq5),
]


def run(args: argparse.Namespace) -> int:
    out = ensure_dir(args.out)
    results: dict[str, object] = {}
    total = time.perf_counter()
    for k, (key, title, fn) in enumerate(EXPERIMENTS, start=1):
        print(f"[{k}/{len(EXPERIMENTS)}] {title}", flush=True)
        start = time.perf_counter()
        data, lines = fn()
        results[key] = data
        for line in lines:
            print("    " + line)
        print(f"    ({time.perf_counter() - start:.2f} s)", flush=True)
    path = write_json_atomic(out / "reproduce.json", results)
    print(f"wrote {path} in {time.perf_counter() - total:.1f} s")
    sys.stdout.flush()
    return 0
