"""The peer of ``ilc-pin bench --product``: the same learning run written with SciPy SLSQP.

``python -m ilc_pin.bench.slsqp_ilc --samples N --trials T --out DIR`` does what
``ilc-pin run --samples N --max-trials T --out DIR`` does with its defaults (the paper's Example
2: the worn planar 4-link arm learning the figure-eight of Eq. 24 under Eq. 23's limits, task
``xy``, gain 0.9, the paper's start of 1e-3 rad per joint), with each sample's IK (Eqs. 9-13) by
SciPy SLSQP (:func:`~ilc_pin.bench.peers.slsqp_solver`: ``--jacobian fd``, the default, the
benchmark's ``slsqp`` with a finite-difference task Jacobian as the paper gives none;
``--jacobian analytic`` its ``slsqp+jac``): trial 1 warm-started sample to sample, later trials
from the previous trial's joints (sample 0 of trial 1 from its optimum, as in the benchmark's
problem A: from the paper's straight start SLSQP ends on a bound, 1.5 m off the target),
``y_des <- y_des + gamma (y_ref - y)`` (Eq. 14); it writes the learnt joints
(``DIR/theta_learnt.csv``) and the per-trial max error (``DIR/errors.json``: the same as
``ilc-pin run``'s to four digits). A process as a user of the paper would write it: imports,
robot loading and files included.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ilc_pin.bench.slsqp_ilc")
    parser.add_argument("--samples", type=int, default=61)
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--gamma", type=float, default=0.9)
    parser.add_argument("--jacobian", choices=("fd", "analytic"), default="fd")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)

    from ..bundled import bundled_urdf
    from ..ik import IKSolver
    from ..plant import KinematicPlant
    from ..robot import load_robot
    from ..task import PlanarTask
    from ..trajectory import figure_eight
    from .peers import slsqp_solver
    from .problems import REST, Problem

    task = PlanarTask()
    nominal = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    plant = KinematicPlant(load_robot(bundled_urdf("planar_4link_worn"), "tool"), task)
    ref = figure_eight(n_intervals=args.samples - 1)
    start = np.full(nominal.nq, REST)
    solve = slsqp_solver(
        Problem("A", "slsqp ilc", nominal, task, ref, start), analytic=args.jacobian == "analytic"
    )
    first = IKSolver(nominal, task).solve(ref[0], start).theta  # sample 0's optimum
    y_des, theta, errors = ref.copy(), None, []
    for _ in range(args.trials):
        rows, prev = [], first
        for j, y in enumerate(y_des):
            q, _ = solve(y, theta[j] if theta is not None else prev)
            rows.append(q)
            prev = q
        theta = np.array(rows)
        e = ref - plant.execute(theta)
        errors.append(float(np.linalg.norm(e, axis=1).max()))
        y_des = y_des + args.gamma * e
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = [",".join(nominal.joint_names)] + [",".join(repr(float(v)) for v in q) for q in theta]
    (out / "theta_learnt.csv").write_text("\n".join(lines) + "\n")
    (out / "errors.json").write_text(json.dumps({"max_error": errors}))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
