"""``ilc-pin reproduce``: the JSON contract, figures and REPORT.md, and the values against
tolerances (one ``--fast`` run shared by the module, plus direct calls of the experiments).
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import math

import numpy as np
import pytest

from ilc_pin import paper, report
from ilc_pin.cli import main
from ilc_pin.commands import reproduce
from ilc_pin.errors import InvalidGain

FIG8_KEYS = {"gamma", "trials", "errors", "violations", "active_bounds"}
PNG = b"\x89PNG\r\n\x1a\n"
WORN_4LINK = (1.25, 0.88, 1.15, 0.92)  # Section 4.1 [m]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    console = io.StringIO()
    with contextlib.redirect_stdout(console):
        code = main(["reproduce", "--out", str(out), "--fast"])
    return out, code, console.getvalue()


@pytest.fixture(scope="module")
def data(run):
    out, code, _ = run
    assert code == 0
    return json.loads((out / "reproduce.json").read_text())


# ---------------------------------------------------------------------------- contract
def test_json_has_every_experiment_key(data):
    assert {key for key, _, _ in reproduce.EXPERIMENTS} == set(data)
    assert {"table1", "fig1c", "eq5", "fig3c", "stability", "fig5", "fig8", "literal_eq24", "arimoto"} <= set(
        data
    )


def test_json_entries_have_the_documented_keys(data):
    assert all({"gamma", "trials"} <= set(r) for r in data["fig3c"])
    assert {
        "paper_diag_bound",
        "linearised_bound",
        "measured_bound",
        "paper_claim",
        "fastest_gamma_measured",
        "fastest_gamma_predicted",
    } <= set(data["stability"])
    assert data["stability"]["paper_claim"] == 1.8
    assert all({"gamma", "trials_limits", "trials_no_limits"} <= set(r) for r in data["fig5"])
    assert FIG8_KEYS <= set(data["fig8"]["limits"]) and FIG8_KEYS <= set(data["fig8"]["no_limits"])
    assert {"unreachable_samples", "final_error", "violations"} <= set(data["literal_eq24"])
    rows = data["arimoto"]
    assert all({"gamma", "variant", "converged", "final_error", "violations"} <= set(r) for r in rows)
    assert {r["variant"] for r in rows} == {"raw", "clamped"}


def test_every_figure_and_the_report_are_written(run):
    out, _, _ = run
    for name in report.FIGURES:
        blob = (out / name).read_bytes()
        assert blob.startswith(PNG) and len(blob) > 10_000, name
    text = (out / "REPORT.md").read_text()
    for heading in (
        "## Table 1",
        "## Fig. 3(c)",
        "### Fig. 3(d)",
        "## Example 2",
        "## Fig. 5",
        "## Eq. 24",
        "## Arimoto",
    ):
        assert heading in text
    # the differences the report must explain
    for phrase in ("1.25 m", "mean L1", "needs + l2^2", "theta2 < 0", "Fast mode"):
        assert phrase in text, phrase


def test_report_is_rebuilt_from_the_json_alone(run, data):
    out, _, _ = run
    text = (out / "REPORT.md").read_text()
    rebuilt = report.render(data, fast=True, figures=list(report.FIGURES))
    assert rebuilt.rstrip() == text.split("## Run time")[0].rstrip()


def test_progress_is_printed_per_experiment_and_per_sweep(run):
    _, _, console = run
    n = len(reproduce.EXPERIMENTS)
    for k, (_, title, _) in enumerate(reproduce.EXPERIMENTS, start=1):
        assert f"[{k}/{n}] {title}" in console
    assert console.count(" s)\n") >= n  # each experiment reports its time
    assert f"gamma {len(reproduce.FAST_FIG5)}/{len(reproduce.FAST_FIG5)}" in console  # sweep progress


def test_sweep_progress_prints_four_lines_when_not_a_terminal():
    stream = io.StringIO()
    progress = reproduce.SweepProgress("gamma", stream)
    for k in range(1, 41):
        progress(k, 40)
    lines = stream.getvalue().splitlines()
    assert [line.split()[1] for line in lines] == ["10/40", "20/40", "30/40", "40/40"]


def test_report_renders_partial_results():
    text = report.render({"table1": [], "fig1c": {"theta": list(paper.FIG1C_THETA)}})
    assert "## Table 1" in text and "## Fig. 5" not in text


# ---------------------------------------------------------------------------- values: Example 1
def test_fig3c_matches_the_paper_at_gamma_1_and_fails_above_the_linearised_edge(data):
    rows = {r["gamma"]: r for r in data["fig3c"]}
    assert rows[1.0]["trials"] == 3  # Fig. 3(c) / Table 1
    edge = data["stability"]["linearised_bound"]
    for g, r in rows.items():
        if g > edge + 0.1:
            assert r["trials"] is None, g
        if 0.2 <= g < edge - 0.2:
            assert r["trials"] is not None and r["trials"] <= 40, g


def test_stability_bounds(data):
    st = data["stability"]
    assert st["linearised_bound"] == pytest.approx(2 / max(0.9, 1.25), abs=1e-6)
    assert st["fastest_gamma_predicted"] == pytest.approx(2 / (0.9 + 1.25), abs=1e-4)
    # the paper's diagonal G from Table 1's printed trial 3: G_xx = x / x_des
    g_xx = paper.TABLE1[2]["x"] / paper.TABLE1[2]["x_des"]
    assert st["paper_diag_bound"] == pytest.approx(2 / g_xx, abs=0.01)
    assert st["paper_diag_bound"] == pytest.approx(st["paper_claim"], abs=0.01)
    assert st["paper_diag_bound_all_elements"] == 0.0  # G_yy < 0 at trial 3: no stable gain
    assert st["linearised_fd_deviation"] < 1e-6
    assert st["measured_bound"] <= st["linearised_bound"]


def test_measured_rates_follow_the_linearisation(data):
    rates = [r for r in data["stability"]["rates"] if r["measured"] is not None]
    assert len(rates) >= 4
    for r in rates:
        assert r["measured"] == pytest.approx(r["linearised"], abs=0.02), r["gamma"]


# ---------------------------------------------------------------------------- values: Example 2
def test_fig8_converges_within_the_limits_and_the_limits_bind(data):
    for key in ("limits", "no_limits"):
        c = data["fig8"][key]
        assert c["gamma"] == paper.FIG8_GAMMA[key]
        assert c["trials"] is not None and c["trials"] == len(c["errors"])
        assert c["errors"][-1] < 0.05 <= min(c["errors"][:-1])
        assert all(b < a for a, b in itertools.pairwise(c["errors"]))
        assert c["violations"] == 0
    assert data["fig8"]["limits"]["active_bounds"] > 20  # ~48 pairs at this placement
    assert data["fig8"]["no_limits"]["active_bounds"] == 0
    # the report's argument: Eq. 15 is already below 0.05 before any learning
    assert data["fig8"]["limits"]["errors_by_norm"]["eq15"][0] < 0.05


def test_fig5_agrees_with_the_linearised_edges(data):
    for key in ("limits", "no_limits"):
        bound = data["fig8"][key]["linearised_bound"]
        for r in data["fig5"]:
            if r["gamma"] > bound + 0.15:
                assert r[f"trials_{key}"] is None, (key, r["gamma"])
            elif r["gamma"] < bound - 0.15:
                assert r[f"trials_{key}"] is not None, (key, r["gamma"])


def _min_reach(lengths, lower, upper, n=21) -> float:
    """Brute force over a joint grid: the tool's closest approach to the base [m]."""
    grids = [np.linspace(lo, hi, n) for lo, hi in zip(lower, upper, strict=True)]
    th = np.array(np.meshgrid(*grids, indexing="ij")).reshape(len(lengths), -1).T
    ang = np.cumsum(th, axis=1)
    x = (np.asarray(lengths) * np.cos(ang)).sum(axis=1)
    y = (np.asarray(lengths) * np.sin(ang)).sum(axis=1)
    return float(np.min(np.hypot(x, y)))


def test_literal_eq24_is_out_of_reach_bounded_and_violation_free(data):
    lit = data["literal_eq24"]
    setup = paper.four_link_setup()
    lo, hi = setup.nominal.lower, setup.nominal.upper
    brute_nominal, brute_worn = _min_reach((1, 1, 1, 1), lo, hi), _min_reach(WORN_4LINK, lo, hi)
    assert lit["nominal_min_radius"] == pytest.approx(brute_nominal, abs=0.02)
    assert lit["worn_min_radius"] == pytest.approx(brute_worn, abs=0.02)
    # every sample of the printed figure lies closer to the base than either arm can reach
    assert lit["reference_max_radius"] < min(brute_nominal, brute_worn)
    assert lit["unreachable_samples"] == list(range(lit["n_samples"]))
    assert lit["violations"] == 0 and lit["partial"]["violations"] == 0
    reach = sum(WORN_4LINK) + lit["reference_max_radius"]
    assert all(0 < e <= reach for e in lit["errors"])
    assert not lit["converged"]
    part = lit["partial"]
    assert 0 < len(part["unreachable_samples"]) < lit["n_samples"]
    assert part["final_max_error_reachable"] < part["final_max_error_unreachable"]


def test_arimoto_rows_are_consistent(data):
    for r in data["arimoto"]:
        if r["variant"] == "clamped":
            assert r["violations"] == 0
        if r["converged"]:
            assert r["final_error"] < 0.05
        if r["gamma"] > 2 * r["linearised_bound"]:
            assert not r["converged"]
            if r["variant"] == "raw":
                assert r["violations"] > 0


# ---------------------------------------------------------------------------- direct calls
def test_experiment_functions_on_a_coarse_grid():
    two = paper.two_link_setup()
    rows = paper.fig3c([0.5, 1.0, 1.9], setup=two)
    assert [r["trials"] is not None for r in rows] == [True, True, False]
    assert rows[1]["trials"] == 3
    st = paper.stability(rows, two)
    assert st["measured_bound"] == 1.0 and st["measured_bound_next"] == 1.9


def test_arimoto_linearisation_predicts_its_measured_edge():
    four = paper.four_link_setup()
    theta0 = paper.ilc_first_trial(four)
    g = paper.arimoto_linearised(four, theta0)["raw"]
    from ilc_pin import analysis

    bound = analysis.stable_gamma_bound(g)
    rows = paper.arimoto_sweep(theta0, [0.5 * bound, 3 * bound], setup=four, max_trials=15)
    assert not any(r["converged"] for r in rows if r["gamma"] > bound)
    above = [r for r in rows if r["gamma"] > bound]
    assert all(r["final_error"] is None or r["final_error"] > r["min_error"] for r in above)


@pytest.mark.parametrize("gamma", [0.0, -0.5, math.inf])
def test_sweeps_reject_bad_gains(gamma):
    with pytest.raises(InvalidGain):
        paper.fig3c([gamma], setup=paper.two_link_setup())
    with pytest.raises(InvalidGain):
        paper.fig5([gamma], setup=paper.four_link_setup())
