"""Beyond the paper: its examples learnt on the identified model (``--law model``) beside Eq. 14."""

from __future__ import annotations

import numpy as np

from ..ilc import run_ilc
from .experiments import (
    FIG8_GAMMA,
    FIG8_TOL,
    TABLE1_SEED,
    FourLinkSetup,
    TwoLinkSetup,
    four_link_setup,
    two_link_setup,
)

__all__ = ["LAWS_MAX_TRIALS", "laws"]


LAWS_MAX_TRIALS = 40


def laws(two: TwoLinkSetup | None = None, four: FourLinkSetup | None = None) -> list[dict]:
    """Beyond the paper: Table 1's example (2-link pointing, gamma 1) and the figure-eight under
    Eq. 23's limits (gamma 0.9) with the paper's law (Eq. 14) and with the identified-model law
    (:mod:`ilc_pin.laws`, gain 1), to the paper's own thresholds (mean L1 below 0.01 and 0.05) and
    to a max error of 1e-6. One row per (case, threshold): trials per law (``None``: not within
    :data:`LAWS_MAX_TRIALS`), the gains, the limit violations of both runs."""
    two = two or two_link_setup()
    four = four or four_link_setup()
    seed = np.array(TABLE1_SEED)
    cases = [
        ("table1", "Table 1's example (2-link pointing)", two.ik, two.plant, two.target, seed, 1.0, 0.01),
        ("fig8", "the 4-link figure-eight under Eq. 23", four.ik_limits, four.plant, four.reference, None,
         FIG8_GAMMA["limits"], FIG8_TOL),
    ]  # fmt: skip
    rows = []
    for key, label, solver, plant, reference, theta0, gamma, paper_tol in cases:
        for metric, tol in (("table1", paper_tol), ("max", 1e-6)):
            row = {
                "case": key,
                "label": label,
                "metric": metric,
                "tol": tol,
                "gamma_paper": gamma,
                "gamma_model": 1.0,
            }
            violations = 0
            for law, g in (("paper", gamma), ("model", 1.0)):
                res = run_ilc(solver, plant, reference, g, tol=tol, metric=metric, max_trials=LAWS_MAX_TRIALS,
                              theta0=theta0, law=law)  # fmt: skip
                row[f"trials_{law}"] = len(res.trials) if res.converged else None
                violations += res.violations
            row["violations"] = violations
            rows.append(row)
    return rows
