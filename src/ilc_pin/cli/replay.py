"""``ilc-pin replay RUN --html FILE``: the offline replay of any run directory's trials.

Reads the run (nothing in it is written): its robots, reference and finished trials, and writes
the self-contained page of :func:`ilc_pin.viz.write_replay_html`, the same as ``ilc-pin run
--html``. A simulated run draws its actual robot with the nominal model as the ghost; a run on a
real robot (``--plant manual``, ``--plant-cmd``) draws the nominal model at the commanded joints,
with the measured paths. Exit 2 with one line for a directory that is not a run, a run without
finished trials, a mesh that cannot be found (give ``--package-dir`` or set
``ROS_PACKAGE_PATH``), or a file that cannot be written.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from ..errors import ConfigurationError, OutputError
from ..runs.session import RunSession
from .flags import add_package_dir_argument, drawn_robots, pick_trials

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", metavar="RUN", help="a run directory of 'ilc-pin run'")
    parser.add_argument("--html", required=True, metavar="FILE", help="the replay page to write")
    parser.add_argument(
        "--trials", default="all", metavar="all|1,2,...", help="the trials to replay (default all)"
    )
    parser.add_argument("--no-ghost", action="store_true", help="leave the nominal model's ghost out")
    add_package_dir_argument(parser)


def run(args: argparse.Namespace) -> int:
    from ..viz import write_replay_html

    out = Path(args.html)
    if out.is_dir():
        raise OutputError(f"--html {out}: is a directory; give a file name")
    with tempfile.TemporaryDirectory(prefix="ilc-pin-") as tmp:
        session = RunSession.open({}, tmp, resume=args.run_dir)  # the stored run, checked; reads only
        exp = session.experiment
        trials = pick_trials(session.trials, args.trials)
        if not trials:
            raise ConfigurationError(f"{args.run_dir}: the run has no finished trial to replay")
        robot, nominal = drawn_robots(exp, args.package_dir)
        written = write_replay_html(
            out, robot, exp.task, exp.reference, trials, nominal=None if args.no_ghost else nominal
        )
    drawn = (
        f"the nominal model {robot.name} at the commanded joints, the measured paths"
        if exp.external
        else f"{robot.name}"
        + ("" if nominal is None or args.no_ghost else f", the nominal {nominal.name} as a ghost")
    )
    count = f"{len(trials)} trial{'s' if len(trials) != 1 else ''}"
    print(f"replay:  {written} ({count} of {args.run_dir}: {drawn})")
    print(f"open:    {written.resolve().as_uri()}")
    return 0
