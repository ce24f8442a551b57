"""``ilc-pin demo``: the worn 4-link arm learning the figure-eight under Eq. 23's limits.

Learns as ``ilc-pin run`` does: within the trust region between trials (``--max-step``'s
default, :mod:`ilc_pin.trust`; the demo's steps stay below it: 0.14 rad at most).
Prints the per-trial table, shows the trials live in MeshCat (the URL is printed first), and
writes ``replay.html`` (self-contained, opens from file://) and ``plots/*.png`` under ``--out``.
Run from a terminal, it then replays all trials in the live viewer and waits for Enter; without a
terminal on stdin (CI, pipes) it exits as soon as the files are written.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..bundled import bundled_urdf
from ..errors import ConfigurationError
from ..ik import IKSolver
from ..ilc import make_gain, run_ilc
from ..plant import KinematicPlant
from ..robot import load_robot
from ..runs.table import TrialTable
from ..task import PlanarTask
from ..trajectory import figure_eight
from ..trust import DEFAULT_MAX_STEP

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--gamma", default="0.9", help="learning gain, a number or 'paper' (default: %(default)s)"
    )
    parser.add_argument(
        "--tol", type=float, default=1e-8, help="stop when the Eq. 15 norm is below this [m^2]"
    )
    parser.add_argument("--max-trials", type=int, default=12)
    parser.add_argument(
        "--out",
        default="out/demo",
        metavar="DIR",
        help="where replay.html and plots/ go (default: %(default)s)",
    )
    parser.add_argument("--no-viz", action="store_true", help="no live MeshCat viewer")
    parser.add_argument("--viz-url", metavar="URL", help="attach to a running meshcat-server (its zmq URL)")


def _interactive() -> bool:
    try:
        return sys.stdin is not None and sys.stdin.isatty()
    except (AttributeError, ValueError):
        return False


def run(args: argparse.Namespace) -> int:
    from ..files import ensure_dir
    from ..viz import LiveViewer, write_replay_html
    from ..viz.plots import write_run_plots

    if args.max_trials < 1:
        raise ConfigurationError(f"--max-trials must be >= 1, got {args.max_trials}")
    if not (math.isfinite(args.tol) and args.tol >= 0):
        raise ConfigurationError(f"--tol must be a finite number >= 0, got {args.tol}")
    task = PlanarTask()
    nominal = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    worn = load_robot(bundled_urdf("planar_4link_worn"), "tool")
    reference = figure_eight()
    gain = make_gain(args.gamma)
    viewer = None
    try:
        if not args.no_viz:  # first: a bad --viz-url is refused before --out is made
            viewer = LiveViewer(worn, task, reference, nominal=nominal, url=args.viz_url)
        out = ensure_dir(Path(args.out))
        if viewer is not None:
            print(f"live viewer: {viewer.url}", flush=True)
        print(
            f"nominal model {nominal.name}, actual robot {worn.name}; "
            f"figure-eight of {len(reference)} samples, half size, centred at (1.25, 3.0) m; "
            "joint limits of Eq. 23 enforced"
        )
        table = TrialTable()

        def observe(trial):
            table(trial)
            if viewer is not None:
                viewer(trial)

        result = run_ilc(
            IKSolver(nominal, task),
            KinematicPlant(worn, task),
            reference,
            gain,
            tol=args.tol,
            max_trials=args.max_trials,
            observer=observe,
            max_step=DEFAULT_MAX_STEP,
        )
        print(f"{result.status}: {result.reason}; limit violations: {result.violations}")
        html = write_replay_html(out / "replay.html", worn, task, reference, result.trials, nominal=nominal)
        print(f"replay:  {html} (open {html.resolve().as_uri()})")
        plots = write_run_plots(out / "plots", result.trials, reference, task, worn)
        print(f"plots:   {', '.join(str(p) for p in plots)}")
        if viewer is not None and viewer.connected and _interactive():
            viewer.replay(result.trials)
            print(f"replaying all trials at {viewer.url}; press Enter to quit", flush=True)
            try:
                input()
            except EOFError:
                pass
    finally:
        if viewer is not None:
            viewer.close()
    return 0 if result.converged else 1
