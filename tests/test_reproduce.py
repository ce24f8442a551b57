"""``ilc-pin reproduce``: the JSON contract, figures and REPORT.md, and the values against
tolerances (one ``--fast`` run shared by the module, plus direct calls of the experiments).

The figures are checked by content: the run (``conftest.reproduced``) keeps each Figure it
writes, and what each one draws (lines' data, spans, limits) is compared with
``reproduce.json`` and the bundled robots.
"""

from __future__ import annotations

import io
import itertools
import json
import math

import numpy as np
import pytest
from conftest import URDF
from PIL import Image

from ilc_pin import norms
from ilc_pin.cli import reproduce
from ilc_pin.errors import InvalidGain
from ilc_pin.paper import experiments as paper
from ilc_pin.paper import figures as paper_figures
from ilc_pin.paper import report
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight

FIG8_KEYS = {"gamma", "trials", "errors", "violations", "active_bounds"}
WORN_4LINK = (1.25, 0.88, 1.15, 0.92)  # Section 4.1 [m]


@pytest.fixture(scope="module")
def run(reproduced):
    return reproduced[:3]


@pytest.fixture(scope="module")
def figures(reproduced):
    return reproduced[3]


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


def test_the_report_has_every_section_and_explains_the_differences(run):
    out, _, _ = run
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
    """docs/paper.md's promise (render is a pure function of the JSON); what the written report
    says is checked against an oracle elsewhere: its numbers, parsed back, against the JSON's
    (tests/test_report.py, case "written file"), and those against the experiments here."""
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
            assert r["trials"] is not None, g
    # fewer trials towards the fastest gain, more beyond it (the linearised rate |1 - gamma lambda|)
    fastest = data["stability"]["fastest_gamma_measured"]
    converged = sorted((g, r["trials"]) for g, r in rows.items() if r["trials"] is not None)
    for (g1, n1), (g2, n2) in zip(converged, converged[1:], strict=False):
        assert n1 >= n2 if g2 <= fastest else n1 <= n2, (g1, n1, g2, n2)
    assert converged[0][1] > rows[fastest]["trials"] < converged[-1][1]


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


# ---------------------------------------------------------------------------- figures: what they draw
def _line(ax, label: str):
    """The one line of ``ax`` with this legend label."""
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(found) == 1, (label, [ln.get_label() for ln in ax.get_lines()])
    return found[0]


def _xy(line) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)


def _path(line) -> np.ndarray:
    return np.column_stack(_xy(line))  # (N, 2)


def _vertical(ax, label: str) -> float:
    """x of an ``axvline`` (its xdata is (x, x) in data units)."""
    x, _ = _xy(_line(ax, label))
    assert x[0] == x[1], label
    return float(x[0])


def _nan(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], float)


def test_every_figure_file_is_the_figure_drawn(run, figures):
    out, _, _ = run
    assert set(figures) == set(report.FIGURES)
    for name, fig in figures.items():
        image = Image.open(out / name)
        assert image.format == "PNG"
        width, height = fig.get_size_inches()
        assert image.size[0] / image.size[1] == pytest.approx(width / height, rel=0.01), name
        assert len(np.unique(np.asarray(image.convert("L")))) > 20, f"{name} looks blank"


def test_fig3c_plots_trials_per_gain_from_the_json(data, figures):
    ax = figures["fig3c.png"].axes[0]
    rows = data["fig3c"]
    gammas, trials = _xy(_line(ax, "ours"))
    np.testing.assert_array_equal(gammas, [r["gamma"] for r in rows])
    np.testing.assert_array_equal(trials, _nan(r["trials"] for r in rows))
    missed = [r["gamma"] for r in rows if r["trials"] is None]
    assert missed  # the fast grid goes past the edge
    g, t = _xy(_line(ax, "ours: not converged"))
    np.testing.assert_array_equal(g, missed)
    assert set(t) == {paper.FIG3C_MAX_TRIALS + 2}
    assert _vertical(ax, "paper: stable below 1.8") == data["stability"]["paper_claim"]
    assert _vertical(ax, "paper: oscillatory above 0.9") == data["stability"]["paper_oscillatory_above"]


def test_fig3d_plots_the_eigenvalues_and_rates_of_the_json(data, figures):
    ax, bx = figures["fig3d.png"].axes
    st = data["stability"]
    lam = np.asarray(st["linearised_eigenvalues"], float)
    assert np.all(np.asarray(st["linearised_eigenvalues_imag"]) == 0)
    curves = [ln for ln in ax.get_lines() if ln.get_label().startswith("linearised: ")]
    assert sorted(ln.get_label() for ln in curves) == sorted(f"linearised: 1 - gamma {v:.3g}" for v in lam)
    gammas = np.asarray(curves[0].get_xdata(), float)
    drawn = np.sort([np.asarray(ln.get_ydata(), float) for ln in curves], axis=0)
    np.testing.assert_allclose(drawn, np.sort(1 - np.outer(lam, gammas), axis=0), atol=1e-9)
    diag = [(k, v) for k, v in enumerate(st["paper_diag_G"]) if v is not None]
    assert diag
    for k, value in diag:
        (line,) = [
            ln for ln in ax.get_lines() if ln.get_label().startswith(f"paper's diagonal G_{'xyz'[k] * 2} =")
        ]
        np.testing.assert_allclose(line.get_ydata(), 1 - gammas * value, atol=1e-12)
    assert _vertical(ax, f"measured edge {st['measured_bound']:g}") == st["measured_bound"]
    assert _vertical(ax, "paper: stable below 1.8") == st["paper_claim"]
    g, rho = _xy(_line(bx, "linearised: max |1 - gamma lambda|"))
    np.testing.assert_allclose(rho, np.abs(1 - np.outer(g, lam)).max(axis=1), atol=1e-9)
    g, measured = _xy(_line(bx, "measured rate e_(i+1) / e_i"))
    np.testing.assert_array_equal(g, [r["gamma"] for r in st["rates"]])
    np.testing.assert_array_equal(measured, _nan(r["measured"] for r in st["rates"]))


def test_fig4_draws_trial_1_and_the_converged_trial_of_each_case(data, figures):
    fig = figures["fig4.png"]
    worn = load_robot(URDF / "planar_4link_worn.urdf", "tool")
    nominal = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    plant = KinematicPlant(worn, PlanarTask())
    nq = nominal.nq
    assert len(fig.axes) == 2 * (1 + nq)
    for row, case in enumerate(("no_limits", "limits")):
        summary = data["fig8"][case]
        n = summary["trials"]
        assert n == len(summary["errors"])
        paths, joints = fig.axes[row * (1 + nq)], fig.axes[row * (1 + nq) + 1 : (row + 1) * (1 + nq)]
        assert f"gamma {summary['gamma']:g}: {n} trials" in paths.get_title()
        ref = _path(_line(paths, "reference"))
        np.testing.assert_allclose(ref, paper.four_link_setup().reference, atol=0)
        first, conv = _path(_line(paths, "trial 1")), _path(_line(paths, f"trial {n} (converged)"))
        # the drawn paths are the trials whose mean L1 errors the JSON holds
        assert norms.table1(first - ref) == pytest.approx(summary["errors"][0], rel=1e-12)
        assert norms.table1(conv - ref) == pytest.approx(summary["errors"][-1], rel=1e-12)
        # the joint panels: trial 1 dashed, the converged trial solid; the worn arm at the drawn
        # converged joints is at the drawn converged path; the grey band is Eq. 23's range
        theta = {}
        for k, ax in enumerate(joints):
            dashed, solid = ax.get_lines()[-2:]
            assert dashed.get_linestyle() == "--" and solid.get_linestyle() == "-"
            theta.setdefault("first", []).append(dashed.get_ydata())
            theta.setdefault("conv", []).append(solid.get_ydata())
            (band,) = ax.patches
            assert band.get_y() == pytest.approx(nominal.lower[k])
            assert band.get_y() + band.get_height() == pytest.approx(nominal.upper[k])
        first_q, conv_q = (np.asarray(theta[key], float).T for key in ("first", "conv"))  # (N, nq)
        np.testing.assert_allclose(plant.execute(first_q), first, atol=1e-12)
        np.testing.assert_allclose(plant.execute(conv_q), conv, atol=1e-12)
        if case == "limits":
            at_bound = (conv_q - nominal.lower <= 1e-7) | (nominal.upper - conv_q <= 1e-7)
            assert int(at_bound.sum()) == summary["active_bounds"] > 0
            assert list(at_bound.sum(axis=0)) == summary["active_by_joint"]
            assert nominal.within_bounds(first_q) and nominal.within_bounds(conv_q)


def _check_fig5(fig, rows, fig8) -> None:
    ax = fig.axes[0]
    for key, label in (("limits", "limits"), ("no_limits", "no limits")):
        gammas, trials = _xy(_line(ax, label))
        np.testing.assert_array_equal(gammas, [r["gamma"] for r in rows])
        np.testing.assert_array_equal(trials, _nan(r[f"trials_{key}"] for r in rows))
        missed = [r["gamma"] for r in rows if r[f"trials_{key}"] is None]
        if missed:
            np.testing.assert_array_equal(_xy(_line(ax, f"{label}: not converged"))[0], missed)
        bound = fig8[key]["linearised_bound"]
        assert _vertical(ax, f"linearised bound ({key}) {bound:.2f}") == bound


def test_fig5_plots_both_sweeps_and_the_linearised_bounds(data, figures):
    _check_fig5(figures["fig5.png"], data["fig5"], data["fig8"])


def test_fig5_keeps_the_two_sweeps_apart(data):
    # on the fast grid both sweeps happen to need the same trials: give them different ones
    rows = [
        {**r, "trials_limits": None if k == 0 else 3 + k, "trials_no_limits": 10 + k}
        for k, r in enumerate(data["fig5"])
    ]
    _check_fig5(paper_figures.fig5(rows, data["fig8"]), rows, data["fig8"])


def test_literal_eq24_draws_the_runs_and_radii_of_the_json(data, figures):
    lit = data["literal_eq24"]
    axes = figures["literal_eq24.png"].axes
    for ax, summary in ((axes[0], lit), (axes[1], lit["partial"])):
        ref = _path(_line(ax, "reference"))
        assert len(ref) == lit["n_samples"]
        errors = summary["errors"]
        first = _path(_line(ax, "trial 1"))
        last = _path(_line(ax, f"trial {len(errors)}"))
        assert norms.table1(first - ref) == pytest.approx(errors[0], rel=1e-12)
        assert norms.table1(last - ref) == pytest.approx(errors[-1], rel=1e-12)
        for name in ("nominal_min_radius", "worn_min_radius"):
            r = lit[name]
            circle = _path(_line(ax, f"closest approach {name[:4]} {r:.2f} m"))
            np.testing.assert_allclose(np.hypot(*circle.T), r, rtol=1e-12)
        unreachable = summary["unreachable_samples"]
        np.testing.assert_array_equal(_path(_line(ax, "unreachable samples")), ref[unreachable])
    ref = _path(_line(axes[0], "reference"))
    assert np.hypot(*ref.T).max() == pytest.approx(lit["reference_max_radius"], rel=1e-12)
    np.testing.assert_array_equal(ref, figure_eight(scale=1.0, center=(0.0, 0.0)))  # Eq. 24 as printed
    centre = lit["partial"]["center"]
    full = figure_eight(scale=lit["partial"]["scale"], center=tuple(centre))
    np.testing.assert_array_equal(_path(_line(axes[1], "reference")), full)
    assert f"({centre[0]:g}, {centre[1]:g})" in axes[1].get_title()
    bx = axes[2]
    for label, errors in (
        ("Eq. 24 as printed", lit["errors"]),
        (f"full size at ({centre[0]:g}, {centre[1]:g})", lit["partial"]["errors"]),
    ):
        trial, values = _xy(_line(bx, label))
        np.testing.assert_array_equal(trial, np.arange(1, len(errors) + 1))
        np.testing.assert_allclose(values, errors, rtol=1e-12)
    assert bx.get_title().endswith(f"limit violations: {lit['violations']}")


def test_arimoto_figure_plots_each_variant_of_the_json(data, figures):
    ax, bx = figures["arimoto.png"].axes
    for variant in ("raw", "clamped"):
        rows = [r for r in data["arimoto"] if r["variant"] == variant]
        gammas = [r["gamma"] for r in rows]
        g, final = _xy(_line(ax, f"{variant}: after the last trial"))
        np.testing.assert_array_equal(g, gammas)
        np.testing.assert_array_equal(final, _nan(r["final_error"] for r in rows))
        g, best = _xy(_line(ax, f"{variant}: smallest over the trials"))
        np.testing.assert_array_equal(best, _nan(r["min_error"] for r in rows))
        converged = [r["gamma"] for r in rows if r["converged"]]
        stars = [ln for ln in ax.get_lines() if ln.get_label() == f"{variant}: converged"]
        assert [list(ln.get_xdata()) for ln in stars] == ([converged] if converged else [])
        g, violations = _xy(_line(bx, variant))
        np.testing.assert_array_equal(g, gammas)
        np.testing.assert_array_equal(violations, [r["violations"] for r in rows])
    _, threshold = _xy(_line(ax, f"threshold {paper.FIG8_TOL:g}"))
    assert set(threshold) == {paper.FIG8_TOL}
