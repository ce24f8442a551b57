"""``ilc-pin record RUN MEASURED.csv``: record the pending trial of a run whose robot is driven by
hand (``ilc-pin run --plant manual``), then write the next trial's commands.

The measurement is checked first (:mod:`ilc_pin.runs.measurements`): a file that cannot be
recorded gets exit 2, one line naming the file, the line and the column, and the run directory
is left byte for byte as it was. Recorded: the trial file (atomically, as every trial), the
measurement as it came (``measured/trial_NNNN.csv``), that trial's row of the table; then either
the next trial's ``commands/trial_NNNN.csv`` (exit 0) or, when the run must stop, why (exit 0
converged, 1 otherwise).
"""

from __future__ import annotations

import argparse
import sys
import tempfile

import numpy as np

from ..errors import ConfigurationError
from ..norms import error_parts
from ..runs.external import print_next_step, receive, send
from ..runs.session import RunSession
from ..runs.table import TrialTable

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "run_dir", metavar="RUN", help="the run directory (made by ilc-pin run --plant manual)"
    )
    parser.add_argument("measured", metavar="MEASURED.csv", help="the tool samples the tracker measured")


def run(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="ilc-pin-") as tmp:
        session = RunSession.open({}, tmp, resume=args.run_dir)
        if session.stop is not None:
            raise ConfigurationError(
                f"{session.out}: the run has stopped ({session.stop[0]}: {session.stop[1]}); "
                "nothing to record"
            )
        record = receive(session, args.measured)
        trials = session.trials
        previous = float(np.nanmax(error_parts(trials[-2].e).position)) if len(trials) > 1 else None
        law = session.experiment.law
        TrialTable(law=law != "paper", measured=True, forecast=law == "dynamic", previous=previous)(record)
        if session.stop is None:
            print_next_step(session, send(session))
            return 0
        result = session.finish()
    print(f"{result.status}: {result.reason}; limit violations: {result.violations}")
    if not result.converged:
        print(f"not converged ({result.status}): {result.reason}", file=sys.stderr)
    return 0 if result.converged else 1
