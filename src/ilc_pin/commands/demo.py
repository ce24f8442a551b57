"""``ilc-pin demo``: the worn 4-link arm learning the figure-eight under Eq. 23's limits."""

from __future__ import annotations

import argparse

from ..bundled import bundled_urdf
from ..console import TrialTable
from ..ik import IKSolver
from ..ilc import make_gain, run_ilc
from ..plant import KinematicPlant
from ..robot import load_robot
from ..task import PlanarTask
from ..trajectory import figure_eight

HELP = "the bundled worn 4-link arm learning the figure-eight under its joint limits"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--gamma", default="0.9", help="learning gain, a number or 'paper' (default: %(default)s)"
    )
    parser.add_argument(
        "--tol", type=float, default=1e-8, help="stop when the Eq. 15 norm is below this [m^2]"
    )
    parser.add_argument("--max-trials", type=int, default=12)


def run(args: argparse.Namespace) -> int:
    task = PlanarTask()
    nominal = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    worn = load_robot(bundled_urdf("planar_4link_worn"), "tool")
    reference = figure_eight()
    print(
        f"nominal model {nominal.name}, actual robot {worn.name}; figure-eight of {len(reference)} samples, "
        "half size, centred at (1.25, 3.0) m; joint limits of Eq. 23 enforced"
    )
    result = run_ilc(
        IKSolver(nominal, task),
        KinematicPlant(worn, task),
        reference,
        make_gain(args.gamma),
        tol=args.tol,
        max_trials=args.max_trials,
        observer=TrialTable(),
    )
    print(f"{result.status}: {result.reason}; limit violations: {result.violations}")
    return 0 if result.converged else 1
