"""``ilc-pin drop RUN [--trial N]``: undo the last ``ilc-pin record`` (or every trial from N on):
the run as it was before that trial was recorded.

Removed: the trial's files, its measurement (``measured/trial_NNNN.csv``), the commands planned
from it (``commands/`` of the trials after it) and the trials after it; run.json goes back to
running with the summary of the trials kept, the learnt-trajectory CSV to the last kept trial's
(``theta_not_converged.csv``; none when no trial is kept). A robot outside the process (``--plant
manual``, ``--plant-cmd``) gets the dropped trial's command file back as the pending trial, the
bytes ilc-pin wrote for it: execute it again and ``ilc-pin record`` the new measurement. Refused
(exit 2, nothing changed) when the run has no trial, or ``N`` is not one of its trials.
"""

from __future__ import annotations

import argparse
import tempfile

from ..errors import ConfigurationError
from ..runs.external import print_next_step
from ..runs.session import RunSession

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", metavar="RUN", help="the run directory")
    parser.add_argument(
        "--trial",
        type=int,
        metavar="N",
        help="drop trial N and every trial after it (default: the last one)",
    )


def run(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="ilc-pin-") as tmp:
        session = RunSession.open({}, tmp, resume=args.run_dir)  # the stored run, checked
        trials = session.trials
        if not trials:
            raise ConfigurationError(f"{session.out}: no recorded trial to drop")
        first = len(trials) if args.trial is None else args.trial
        if not 1 <= first <= len(trials):
            raise ConfigurationError(
                f"--trial {first}: {session.out} has trials 1 to {len(trials)}; drop one of them"
            )
        exp = session.experiment
        directory = session.stored_directory
        assert directory is not None  # opened with resume
        command = (trials[first - 1].theta, exp.times) if exp.external else None
        directory.drop(trials[: first - 1], command)
        dropped = f"trial {first}" if first == len(trials) else f"trials {first} to {len(trials)}"
        print(f"dropped {dropped} of {session.out}: {first - 1} trials kept, status running")
        if command is not None:
            reopened = RunSession.open({}, tmp, resume=args.run_dir)
            print_next_step(reopened, directory.path / f"commands/trial_{first:04d}.csv")
    return 0
