"""The paper's worked numbers, computed: Fig. 1(c), Eq. 5, Table 1 and which norm it prints."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ilc_pin import norms
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import run_ilc
from ilc_pin.paper import experiments as paper
from ilc_pin.plant import KinematicPlant
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import pointing

COLUMNS = ("x_des", "y_des", "theta1", "theta2", "x", "y", "e_norm")


# Section 1's printed Fig. 1(c) solution, to the 4 decimals the paper (and the README) prints
FIG1C_PRINTED = ("0.0710", "0.6620", "0.9342", "0.6039")
TABLE1_WITHIN = 7e-4  # the README: every cell of Table 1 within 7e-4 of the paper's


def test_fig1c_constrained_ik_rounds_to_the_papers_four_decimals():
    res = paper.fig1c()
    assert res.status == "converged"
    assert tuple(f"{t:.4f}" for t in res.theta) == FIG1C_PRINTED
    # what rounding to 4 decimals means: within half a unit of the last printed decimal
    np.testing.assert_array_less(np.abs(res.theta - np.array(FIG1C_PRINTED, dtype=float)), 5e-5)
    assert 0.0 <= res.theta[0] <= np.pi / 2
    np.testing.assert_allclose(PlanarTask().measure(paper.fig1_robot(), res.theta), [1.0, 2.5], atol=1e-9)


def test_eq5_arimoto_raw_update_violates_the_limit():
    data = paper.eq5()
    np.testing.assert_allclose(data["theta"], paper.EQ5_THETA, atol=1e-12)
    assert data["violates_limits"] is True


@pytest.mark.parametrize("solver", ["qp", "closed_form"])
def test_table1_three_trials_match_every_cell_within_7e_4(solver):
    result = paper.table1(solver)
    rows = paper.table1_rows(result)
    assert result.converged and len(rows) == 3
    for ours, printed in zip(rows, paper.TABLE1, strict=True):
        for col in COLUMNS:
            assert ours[col] == pytest.approx(printed[col], abs=TABLE1_WITHIN), (ours["i"], col)
    assert rows[-1]["e_norm"] < 0.01 <= rows[-2]["e_norm"]


def test_qp_ik_and_closed_form_agree_on_table1():
    qp = paper.table1_rows(paper.table1("qp"))
    cf = paper.table1_rows(paper.table1("closed_form"))
    for a, b in zip(qp, cf, strict=True):
        for col in COLUMNS:
            assert a[col] == pytest.approx(b[col], abs=1e-9)


def _table1_with(l2: float, metric: str) -> list[dict]:
    """Table 1 rerun with worn second link ``l2`` and stopping norm ``metric``."""
    nominal, worn = paper.two_link_models()
    model = worn.model.copy()
    fid = model.getFrameId("tool")
    model.frames[fid].placement.translation = np.array([l2, 0.0, 0.0])
    worn_l2 = replace(worn, model=model)
    task = PlanarTask()
    result = run_ilc(
        IKSolver(nominal, task), KinematicPlant(worn_l2, task), pointing([1.414, 0.0]), 1.0,
        tol=0.01, metric=metric, theta0=np.array(paper.TABLE1_SEED), max_trials=10,
    )  # fmt: skip
    rows = paper.table1_rows(result)
    for row, trial in zip(rows, result.trials, strict=True):
        row["e_norm"] = trial.norms[metric]
    return rows


def test_table1_is_reproduced_by_l2_1p25_and_the_l1_norm_only():
    """The caption's l2 = 1.2 gives x = 1.485 in trial 1 (printed 1.520); Eq. 15 gives
    0.072 (printed 0.354) and stops after 2 trials; the Euclidean norm gives 0.269."""

    def max_dev(rows):
        if len(rows) != 3:
            return np.inf
        return max(abs(o[c] - p[c]) for o, p in zip(rows, paper.TABLE1, strict=True) for c in COLUMNS)

    assert max_dev(_table1_with(1.25, "table1")) < TABLE1_WITHIN
    assert max_dev(_table1_with(1.2, "table1")) > 0.03
    assert max_dev(_table1_with(1.25, "eq15")) > 0.2
    e1 = np.array([[1.414 - 1.52005, 0.24752]])
    assert norms.table1(e1) == pytest.approx(0.354, abs=1e-3)
    assert norms.eq15(e1) == pytest.approx(0.0728, abs=1e-3)
    assert np.linalg.norm(e1) == pytest.approx(0.269, abs=1e-3)


def test_closed_form_ik_reports_out_of_reach_targets():
    nominal, _ = paper.two_link_models()
    res = paper.TwoLinkClosedFormIK(nominal, 1.0, 1.0).solve(np.array([3.0, 0.0]))
    assert res.status == "unreachable"
    assert res.residual == pytest.approx(1.0, abs=1e-9)
