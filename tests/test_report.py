"""REPORT.md's numbers: every number :func:`ilc_pin.paper.report.render` prints is the JSON value it
stands for, rounded as printed.

The tables and sentences of the rendered report are parsed back (a table by its header, a
sentence by its fixed words around ``{}`` placeholders) and each number is compared with the
``reproduce.json`` value it comes from, to half a unit of its last printed digit. Two JSONs are
rendered: the ``--fast`` run's, and a copy in which values the fast run happens to share
(the two Fig. 4 cases, the two Fig. 5 sweeps, the reachability lists) are made different, so that
printing one key in place of another shows (and whose Fig. 5 edges take the report's other
wording).
"""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pytest

from ilc_pin.cli import reproduce
from ilc_pin.paper import experiments as paper
from ilc_pin.paper import report


# ---------------------------------------------------------------------------- parsing
def printed(text: str, value) -> bool:
    """True when ``text`` is ``value`` as the report prints it: ``-`` for None (or not finite),
    else a number within half a unit of its last printed digit (1.50e+00, 0.0317, 26)."""
    text = text.strip()
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return text == "-"
    if isinstance(value, bool):
        return text == str(value)
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    try:
        unit = 10.0 ** (int(exponent or 0) - decimals)
        number = float(text)
    except ValueError:
        return False
    return abs(number - float(value)) <= 0.5 * unit * (1 + 1e-9)


def check(text: str, value, what: str) -> None:
    assert printed(text, value), f"{what}: printed {text!r}, JSON {value!r}"


def check_list(text: str, values, what: str) -> None:
    """A printed ``a, b, c`` (or ``[a, b]``) against a list of values."""
    items = [t for t in re.split(r",\s*", text.strip().strip("[]")) if t]
    assert len(items) == len(values), f"{what}: printed {text!r}, JSON {values!r}"
    for k, (item, value) in enumerate(zip(items, values, strict=True)):
        check(item, value, f"{what}[{k}]")


def check_ranges(text: str, values, grid, what: str) -> None:
    """A printed ``0.25, 0.5, 0.95-1`` (report._ranges, 'none' when empty): the members of
    ``grid`` it covers are exactly ``values``."""
    covered = set()
    if text.strip() != "none":
        for item in text.split(","):
            lo, _, hi = item.strip().partition("-")
            lo_v, hi_v = float(lo), float(hi or lo)
            covered |= {g for g in grid if lo_v - 1e-12 <= g <= hi_v + 1e-12}
    assert covered == set(values), f"{what}: printed {text!r}, JSON {sorted(values)!r}"


def find(text: str, template: str) -> list[str]:
    """The strings in the ``{}`` places of the one sentence of ``text`` that matches ``template``."""
    parts = [re.escape(p) for p in template.split("{}")]
    # a full stop right after a number is not its decimal point
    parts = [parts[0]] + [r"\.(?!\d)" + p[2:] if p.startswith(r"\.") else p for p in parts[1:]]
    pattern = "(.+?)".join(parts)
    found = re.findall(pattern, text)
    assert len(found) == 1, f"{len(found)} matches of {template!r}"
    return [found[0]] if isinstance(found[0], str) else list(found[0])


def section(md: str, heading: str) -> str:
    """The text under ``heading`` (a line starting with it) up to the next heading of its level."""
    level = heading.split(" ")[0]
    lines = md.splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith(heading))
    end = next(
        (k for k in range(start + 1, len(lines)) if re.match(rf"#{{1,{len(level)}}} ", lines[k])),
        len(lines),
    )
    return "\n".join(lines[start:end])


def table(text: str, first_header: str) -> list[dict[str, str]]:
    """Rows of the markdown table whose header starts with ``first_header``: header -> cell."""
    lines = text.splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith(f"| {first_header} |"))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert len(cells) == len(header), line
        rows.append(dict(zip(header, cells, strict=True)))
    return rows


# ---------------------------------------------------------------------------- the JSONs
def distinct(data: dict) -> dict:
    """A copy of the run's JSON in which values the fast run shares between keys differ."""
    d = copy.deepcopy(data)
    for k, row in enumerate(d["table1"]):  # ours off the printed cells
        row["theta1"] += 0.01 * (k + 1)
    d["fig1c"]["theta"] = [v + 0.01 * (k + 1) for k, v in enumerate(d["fig1c"]["theta"])]
    d["eq5"]["theta"] = [v - 0.01 * (k + 1) for k, v in enumerate(d["eq5"]["theta"])]
    free, lim = d["fig8"]["no_limits"], d["fig8"]["limits"]
    lim["trials"], free["trials"] = 4, 3
    lim["violations"], free["violations"] = 0, 7
    free["active_bounds"] = 5
    lim["trials_by_norm"] = {k: (None if v is None else v + 2) for k, v in lim["trials_by_norm"].items()}
    free["errors_by_norm"]["eq15"][0] *= 0.5
    free["fastest_gamma_predicted"] = 0.8125
    # bounds within 0.1 of the measured edges (the fast run's are not): the other wording of Fig. 5
    for key, extra in (("no_limits", 0.0625), ("limits", 0.09375)):
        edge = max(r["gamma"] for r in d["fig5"] if r[f"trials_{key}"] is not None)
        d["fig8"][key]["linearised_bound"] = edge + extra
    for k, r in enumerate(d["fig5"]):
        if r["trials_no_limits"] is not None:
            r["trials_no_limits"] += 10 + k
        r["final_error_no_limits"] = 0.5 + k
    lit = d["literal_eq24"]
    n = lit["n_samples"]
    lit["worn_unreachable_samples"] = list(range(0, n, 2))
    lit["nominal_unreachable_samples"] = list(range(n // 2))
    lit["partial"]["worn_unreachable_samples"] = list(range(3, 9))
    for k, r in enumerate(d["arimoto"]):
        r["violations"] += 3 * k
    for variant in ("raw", "clamped"):  # the smallest final error at the last gain
        [r for r in d["arimoto"] if r["variant"] == variant][-1]["final_error"] = 1e-3
    return d


@pytest.fixture(scope="module")
def fast_data(reproduced):
    out, code, _, _ = reproduced
    assert code == 0
    return json.loads((out / "reproduce.json").read_text())


@pytest.fixture(scope="module", params=["fast run", "distinct values", "written file"])
def case(request, fast_data, reproduced):
    """``(JSON, its report)``: rendered here from the run's JSON, from the JSON with every value
    made distinct, and the REPORT.md the run wrote (its numbers parsed back against its JSON)."""
    if request.param == "written file":
        return fast_data, (reproduced[0] / "REPORT.md").read_text()
    data = fast_data if request.param == "fast run" else distinct(fast_data)
    return data, report.render(data, fast=True)


# ---------------------------------------------------------------------------- Table 1, Fig. 1(c), Eq. 5
def test_table1_numbers(case):
    data, md = case
    text = section(md, "## Table 1")
    rows = table(text, "i")
    cols = ("x_des", "y_des", "theta1", "theta2", "x", "y", "e_norm")
    assert len(rows) == len(data["table1"])
    dev, worst = 0.0, None
    for row, ours, printed_row in zip(rows, data["table1"], paper.TABLE1, strict=False):
        check(row["i"], ours["i"], "i")
        for c in cols:
            mine, theirs = row[f"{c} (ours / paper)"].split(" / ")
            check(mine, ours[c], f"table1 trial {ours['i']} {c}")
            check(theirs, printed_row[c], f"paper's table1 trial {ours['i']} {c}")
            if abs(ours[c] - printed_row[c]) > dev:
                dev, worst = abs(ours[c] - printed_row[c]), (c, ours["i"], ours[c], printed_row[c])
    (n,) = find(text, "Trials: {} (paper 3)")
    check(n, len(data["table1"]), "trials")
    got = find(text, "Largest deviation from a printed cell: {}, in {} of trial {} (ours {}, printed {})")
    check(got[0], dev, "largest deviation")
    assert got[1] == worst[0]
    check(got[2], worst[1], "its trial")
    check(got[3], worst[2], "ours")
    check(got[4], worst[3], "printed")
    first = paper.TABLE1[0]
    e = (first["x_des"] - first["x"], first["y_des"] - first["y"])
    got = find(
        text,
        "trial 1's error ({}, {}) gives {} by Eq. 15 but {} by the mean L1 norm sum_k |e_k| (printed {})",
    )
    for text_value, value, what in zip(
        got,
        (*e, e[0] ** 2 + e[1] ** 2, abs(e[0]) + abs(e[1]), first["e_norm"]),
        ("e_x", "e_y", "eq15", "L1", "e_norm"),
        strict=True,
    ):
        check(text_value, value, what)
    x, y = find(text, "not the printed ({}, {})")
    check(x, first["x"], "x")
    check(y, first["y"], "y")


def test_fig1c_and_eq5_numbers(case):
    data, md = case
    text = section(md, "## Fig. 1(c)")
    ours, theirs, dev, verdict = find(
        text, "ours ({}), paper ({}); largest difference {} rad ({} to the 4 printed"
    )
    check_list(ours, data["fig1c"]["theta"], "fig1c theta")
    check_list(theirs, paper.FIG1C_THETA, "paper's fig1c theta")
    diff = max(abs(a - b) for a, b in zip(data["fig1c"]["theta"], paper.FIG1C_THETA, strict=True))
    check(dev, diff, "fig1c difference")
    assert verdict == ("agrees" if diff <= 5e-4 else "differs")
    ours, theirs, violates = find(
        text, "Eq. 5, Arimoto's raw update: ours ({}), paper ({}); violates 0 <= theta1: {}."
    )
    check_list(ours, data["eq5"]["theta"], "eq5 theta")
    check_list(theirs, paper.EQ5_THETA, "paper's eq5 theta")
    check(violates, data["eq5"]["violates_limits"], "violates")


# ---------------------------------------------------------------------------- Fig. 3(c), 3(d)
def test_fig3c_numbers(case):
    data, md = case
    rows = data["fig3c"]
    text = section(md, "## Fig. 3(c)")
    grid = [r["gamma"] for r in rows]
    n, lo, hi, conv, at1 = find(
        text,
        "Fig. 3(c): {} gains from {} to {}, at most 40 trials, Table 1's rule (mean L1 < 0.01). "
        "Converged for gamma in {}; trials at gamma = 1: {} (paper: 3).",
    )
    check(n, len(rows), "gains")
    check(lo, grid[0], "first gain")
    check(hi, grid[-1], "last gain")
    check_ranges(conv, [r["gamma"] for r in rows if r["trials"] is not None], grid, "converged gains")
    check(at1, next(r["trials"] for r in rows if r["gamma"] == 1.0), "trials at 1")
    printed_rows = table(text, "gamma")
    assert len(printed_rows) == len(rows)
    for row, r in zip(printed_rows, rows, strict=True):
        check(row["gamma"], r["gamma"], "gamma")
        check(row["trials"], r["trials"], f"trials at {r['gamma']}")
        check(row["error after 40 trials"], r["final_error"], f"final error at {r['gamma']}")
        check(row["measured rate"], r["rate"], f"rate at {r['gamma']}")
        assert row["sign flips"] == ("yes" if r["oscillatory"] else "no")


def test_fig3d_numbers(case):
    data, md = case
    st = data["stability"]
    text = section(md, "### Fig. 3(d)")
    trial, g0, g1, t0, t1 = find(
        text,
        "(trial {} of Table 1's run): G = diag({}, {}). At trial 1, y_des = y_ref = (1.414, 0): "
        "G_yy = y / 0 is undefined (G = diag({}, {})).",
    )
    check(trial, st["converged_trial"], "converged trial")
    check_list(f"{g0}, {g1}", st["paper_diag_G"], "paper_diag_G")
    check_list(f"{t0}, {t1}", st["paper_diag_G_trial1"], "paper_diag_G_trial1")
    (here,) = find(text, "(here {} at gamma = 1,")
    check(here, 1 - st["paper_diag_G"][1], "1 - G_yy")
    bound, onset = find(
        text, "stable for gamma < 2 / G_xx = {}, oscillatory (1 - gamma G_xx < 0) above 1 / G_xx = {}."
    )
    check(bound, st["paper_diag_bound"], "paper_diag_bound")
    check(onset, st["paper_diag_oscillation_onset"], "paper_diag_oscillation_onset")
    got = find(
        text,
        "G = J_worn J_nominal^-1 = [[{}, {}], [{}, {}]] (finite differences through the real ProxSuite IK "
        "and plant agree to {}).",
    )
    check_list(", ".join(got[:4]), [v for row in st["linearised_G"] for v in row], "linearised_G")
    check(got[4], st["linearised_fd_deviation"], "linearised_fd_deviation")
    lam = st["linearised_eigenvalues"]
    check_list(", ".join(find(text, "Its eigenvalues are {} and {}")), lam, "linearised eigenvalues")
    (per_trial,) = find(text, "(per trial: {}).")
    by_trial = st["linearised_eigenvalues_by_trial"]
    check_list(per_trial.replace(";", ","), [v for e in by_trial for v in e], "eigenvalues by trial")
    got = find(
        text,
        "Stable for gamma < 2 / {} = {}; fastest at 2 / ({} + {}) = {} (spectral radius {}); one "
        "eigenvalue of I - gamma G is negative above 1 / {} = {}.",
    )
    for k, (value, what) in enumerate(
        [
            (lam[1], "lambda 2"),
            (st["linearised_bound"], "linearised_bound"),
            (lam[0], "lambda 1"),
            (lam[1], "lambda 2"),
            (st["fastest_gamma_predicted"], "fastest_gamma_predicted"),
            (st["rho_at_fastest_predicted"], "rho_at_fastest_predicted"),
            (lam[1], "lambda 2"),
            (st["linearised_oscillation_onset"], "linearised_oscillation_onset"),
        ]
    ):
        check(got[k], value, what)
    rows = {r["quantity"]: r for r in table(text, "quantity")}
    stable, osc, fast = rows["stable for gamma below"], rows["oscillatory above"], rows["fastest gamma"]
    check(stable["paper"], st["paper_claim"], "paper_claim")
    check(stable["diagonal G (a)"], st["paper_diag_bound"], "paper_diag_bound")
    check(stable["linearised (b)"], st["linearised_bound"], "linearised_bound")
    up, nxt = find(stable["measured"] + ".", "converges within 40 trials up to {} (not at {}).")
    check(up, st["measured_bound"], "measured_bound")
    check(nxt, st["measured_bound_next"], "measured_bound_next")
    check(osc["paper"], st["paper_oscillatory_above"], "paper_oscillatory_above")
    check(osc["diagonal G (a)"], st["paper_diag_oscillation_onset"], "paper_diag_oscillation_onset")
    check(osc["linearised (b)"], st["linearised_oscillation_onset"], "linearised_oscillation_onset")
    (flips,) = find(osc["measured"] + ".", "sign flips from {}.")
    check(flips, st["measured_oscillation_onset"], "measured_oscillation_onset")
    check(fast["diagonal G (a)"], st["fastest_gamma_predicted_diag"], "fastest_gamma_predicted_diag")
    check(fast["linearised (b)"], st["fastest_gamma_predicted"], "fastest_gamma_predicted")
    best, ties = find(fast["measured"] + ".", "{} (fewest trials at {}).")
    check(best, st["fastest_gamma_measured"], "fastest_gamma_measured")
    check_list(ties, st["fastest_gammas_measured"], "fastest_gammas_measured")
    rates = [r for r in st["rates"] if r["measured"] is not None]
    n, lin, diag = find(
        text,
        "over the {} converging gains: largest difference {} for the linearisation, {} for the diagonal G",
    )
    check(n, len(rates), "converging gains")
    check(lin, max(abs(r["measured"] - r["linearised"]) for r in rates), "worst linearised rate")
    check(diag, max(abs(r["measured"] - r["paper_diag"]) for r in rates), "worst diagonal rate")
    (edge,) = find(text, "the last gain converging within 40 trials is {};")
    check(edge, st["measured_bound"], "measured_bound")


# ---------------------------------------------------------------------------- Example 2
def test_fig8_numbers(case):
    data, md = case
    f8 = data["fig8"]
    text = section(md, "## Example 2")
    rows = {r["case"]: r for r in table(text, "case")}
    for key, name in (("no_limits", "no limits"), ("limits", "limits (Eq. 23)")):
        row, c = rows[name], f8[key]
        check(row["gamma"], c["gamma"], f"{key} gamma")
        check(row["paper trials"], c["paper_trials"], f"{key} paper trials")
        check(row["our trials"], c["trials"], f"{key} trials")
        check_list(row["mean L1 per trial"], c["errors"], f"{key} errors")
        check(row["active bounds"], c["active_bounds"], f"{key} active bounds")
        check(row["violations"], c["violations"], f"{key} violations")
        by_norm = dict(item.rsplit(" ", 1) for item in row["trials by norm (< 0.05)"].split(", "))
        assert set(by_norm) == set(c["trials_by_norm"])
        for norm, value in c["trials_by_norm"].items():
            check(by_norm[norm], value, f"{key} trials by {norm}")
    lim, free = f8["limits"], f8["no_limits"]
    active, joints, violations, residual = find(
        text,
        "With the limits, {} (sample, joint) pairs of the converged trial sit at a bound (per joint: {}); "
        "the limits bind, and no commanded joint value leaves them in any trial (violations: {}). "
        "The IK solved every sample to {} m.",
    )
    check(active, lim["active_bounds"], "active bounds")
    assert [j.split(" ")[0] for j in joints.split(", ")] == [
        f"theta{k + 1}" for k in range(len(lim["active_by_joint"]))
    ]
    check_list(
        ", ".join(j.split(" ")[1] for j in joints.split(", ")), lim["active_by_joint"], "active_by_joint"
    )
    check(violations, lim["violations"], "violations")
    check(residual, lim["ik_residual_max"], "ik_residual_max")
    e_free, e_lim = find(
        text,
        "Eq. 15 as printed (mean of squared errors) is {} (no limits) and {} (limits) already in trial 1",
    )
    check(e_free, free["errors_by_norm"]["eq15"][0], "eq15 trial 1, no limits")
    check(e_lim, lim["errors_by_norm"]["eq15"][0], "eq15 trial 1, limits")
    n_free, n_lim = find(
        text, "our runs converge in {} (no limits, paper 2) and {} (limits, paper 4) trials."
    )
    check(n_free, free["trials"], "trials, no limits")
    check(n_lim, lim["trials"], "trials, limits")
    iv = find(
        text, "with the limits only for a threshold in ({}, {}], trial 2 without limits only in ({}, {}]:"
    )
    check_list(", ".join(iv[:2]), lim["paper_trials_tol_interval"]["table1"], "limits interval")
    check_list(", ".join(iv[2:]), free["paper_trials_tol_interval"]["table1"], "no-limits interval")
    l1_lim, l1_free = find(text, "(mean L1 in trial 2: {} vs {})")
    check(l1_lim, lim["errors_by_norm"]["table1"][1], "L1 trial 2, limits")
    check(l1_free, free["errors_by_norm"]["table1"][1], "L1 trial 2, no limits")
    got = find(
        text,
        "stable for gamma < {} (no limits) and {} (limits), fastest at {} and {}. Eigenvalues of the "
        "per-sample G with the limits: {}..{}",
    )
    for text_value, value, what in zip(
        got,
        (
            free["linearised_bound"],
            lim["linearised_bound"],
            free["fastest_gamma_predicted"],
            lim["fastest_gamma_predicted"],
            *lim["eigenvalue_range"],
        ),
        ("bound, no limits", "bound, limits", "fastest, no limits", "fastest, limits", "eig min", "eig max"),
        strict=True,
    ):
        check(text_value, value, what)


def test_fig5_numbers(case):
    data, md = case
    rows, f8 = data["fig5"], data["fig8"]
    grid = [r["gamma"] for r in rows]
    text = section(md, "## Fig. 5")
    summary = {r["case"]: r for r in table(text, "case")}
    edges = {}
    for key, name in (("no_limits", "no limits"), ("limits", "limits")):
        row = summary[name]
        trials = {r["gamma"]: r[f"trials_{key}"] for r in rows}
        conv = [g for g, t in trials.items() if t is not None]
        best = min(t for t in trials.values() if t is not None)
        count, at = row["fewest trials (ours)"].split(" at ")
        check(count, best, f"{key} fewest trials")
        check_ranges(at, [g for g, t in trials.items() if t == best], grid, f"{key} fastest gains")
        check_ranges(row["converges for gamma"], conv, grid, f"{key} converging gains")
        edges[key] = max(conv)
        check(row["first failing gamma above"], min((g for g in grid if g > edges[key]), default=None), key)
        check(row["linearised bound"], f8[key]["linearised_bound"], f"{key} linearised bound")
    bounds = {key: f8[key]["linearised_bound"] for key in edges}
    match = all(abs(edges[key] - bounds[key]) <= 0.1 for key in edges)
    free, lim, b_free, b_lim = find(
        text,
        "We measure convergence up to gamma {} without limits and {} with them"
        + (
            ", the edges the linearisation predicts ({} and {}); "
            if match
            else " (the linearisation predicts {} and {}); "
        ),
    )
    check(free, edges["no_limits"], "edge, no limits")
    check(lim, edges["limits"], "edge, limits")
    check(b_free, bounds["no_limits"], "bound, no limits")
    check(b_lim, bounds["limits"], "bound, limits")
    printed_rows = table(text, "gamma")
    assert len(printed_rows) == len(rows)
    for row, r in zip(printed_rows, rows, strict=True):
        check(row["gamma"], r["gamma"], "gamma")
        for key, name in (("limits", "limits"), ("no_limits", "no limits")):
            check(row[f"trials, {name}"], r[f"trials_{key}"], f"trials_{key} at {r['gamma']}")
            check(
                row[f"final error, {name}"], r.get(f"final_error_{key}"), f"final_error_{key} at {r['gamma']}"
            )


def test_literal_eq24_numbers(case):
    data, md = case
    lit, part = data["literal_eq24"], data["literal_eq24"]["partial"]
    samples = range(lit["n_samples"])
    text = section(md, "## Eq. 24 as printed")
    got = find(
        text,
        "stays within {} m of the base. Under Eq. 23's limits the nominal arm's tool comes no closer to its "
        "base than {} m, the worn arm's than {} m",
    )
    check(got[0], lit["reference_max_radius"], "reference_max_radius")
    check(got[1], lit["nominal_min_radius"], "nominal_min_radius")
    check(got[2], lit["worn_min_radius"], "worn_min_radius")
    n, total, unr, nominal, counts, worn = find(
        text,
        "out of reach: {} of {} samples are unreachable (samples {}); the nominal IK reports "
        "'unreachable' for {} (status counts {}); the worn robot could not reach samples {} either.",
    )
    check(n, len(lit["unreachable_samples"]), "unreachable count")
    check(total, lit["n_samples"], "n_samples")
    check_ranges(unr, lit["unreachable_samples"], samples, "unreachable_samples")
    check(nominal.split(" ")[0], len(lit["nominal_unreachable_samples"]), "nominal unreachable count")
    assert counts == str(lit["nominal_status_counts"])
    check_ranges(worn, lit["worn_unreachable_samples"], samples, "worn_unreachable_samples")
    got = find(
        text,
        "(gamma {}, {} trials): the error stays bounded (mean L1 per trial {} m; largest sample error {} m)",
    )
    check(got[0], lit["gamma"], "gamma")
    check(got[1], lit["trials_run"], "trials_run")
    check_list(got[2], lit["errors"], "errors")
    check(got[3], lit["final_max_error"], "final_max_error")
    (violations,) = find(text, "no commanded joint leaves the limits (violations: {}).")
    check(violations, lit["violations"], "violations")
    (drift,) = find(text, "(largest |y_des - y_ref| per trial: {} m)")
    check_list(drift, lit["y_des_drift"], "y_des_drift")
    (free,) = find(text, "Without the limits the printed figure is reachable and learnt in {} trials")
    check(free, lit["no_limits"]["trials"], "no_limits trials")
    got = find(
        text,
        "the full-size figure centred at ({}, {}) has {} unreachable samples ({}; the worn robot itself "
        "cannot reach {}). After {} trials the error on the samples the worn arm can reach is at most {} m, "
        "on the others {} m (mean L1 per trial {}); violations: {}.",
    )
    check_list(", ".join(got[:2]), part["center"], "partial center")
    check(got[2], len(part["unreachable_samples"]), "partial unreachable count")
    check_ranges(got[3], part["unreachable_samples"], samples, "partial unreachable_samples")
    check_ranges(got[4], part["worn_unreachable_samples"], samples, "partial worn_unreachable_samples")
    check(got[5], len(part["errors"]), "partial trials")
    check(got[6], part["final_max_error_reachable"], "final_max_error_reachable")
    check(got[7], part["final_max_error_unreachable"], "final_max_error_unreachable")
    check_list(got[8], part["errors"], "partial errors")
    check(got[9], part["violations"], "partial violations")


def test_arimoto_numbers(case):
    data, md = case
    rows = data["arimoto"]
    text = section(md, "## Arimoto")
    gammas = sorted({r["gamma"] for r in rows})
    n, lo, hi = find(text, "; {} gains from {} to {}. 'raw' commands")
    check(n, len(gammas), "gains")
    check(lo, gammas[0], "first gain")
    check(hi, gammas[-1], "last gain")
    summary = {r["variant"]: r for r in table(text, "variant")}
    for variant in ("raw", "clamped"):
        mine = [r for r in rows if r["variant"] == variant]
        conv = [r for r in mine if r["converged"]]
        row = summary[variant]
        check_ranges(row["converges for gamma"], [r["gamma"] for r in conv], gammas, f"{variant} converging")
        check(row["fewest trials"], min((r["trials"] for r in conv), default=None), f"{variant} fewest")
        check(
            row["violations in converging runs"],
            sum(r["violations"] for r in conv) if conv else None,
            variant,
        )
        best = min(mine, key=lambda r: math.inf if r["final_error"] is None else r["final_error"])
        error, at = row["smallest final error"].split(" at ")
        check(error, best["final_error"], f"{variant} smallest final error")
        check(at, best["gamma"], f"{variant} its gain")
    conv_any = [r for r in rows if r["converged"]]
    if conv_any:
        bound, rho = find(
            text, "stable only for gamma < {}, and even there the spectral radius is at least {} on our grid"
        )
        check(bound, rows[0]["linearised_bound"], "linearised_bound")
        check(
            rho, min(r["predicted_rho"] for r in rows if r.get("predicted_rho") is not None), "predicted_rho"
        )
        (fewest,) = find(text, "slowly (at best {} trials, against the ILC's 2)")
        check(fewest, min(r["trials"] for r in conv_any), "fewest trials")
    printed_rows = table(text, "gamma")
    assert len(printed_rows) == len(rows)
    for row, r in zip(printed_rows, rows, strict=True):
        what = f"{r['variant']} at {r['gamma']}"
        check(row["gamma"], r["gamma"], what)
        assert row["variant"] == r["variant"] and row["converged"] == ("yes" if r["converged"] else "no")
        check(row["trials"], r["trials"], f"trials, {what}")
        check(row["final error"], r["final_error"], f"final error, {what}")
        check(row["violations (all trials)"], r["violations"], f"violations, {what}")


# ---------------------------------------------------------------------------- the written file
def test_the_written_report_lists_the_figures_and_the_printed_run_times(reproduced):
    out, _, console, _ = reproduced
    md = (out / "REPORT.md").read_text()
    listed = re.findall(r"^\* `([^`]+)`: (.+)$", section(md, "## Figures"), re.M)
    assert listed == [(name, title) for name, title in report.FIGURES.items()]
    assert all((out / name).is_file() for name, _ in listed)
    # the run-time table holds the times printed after each experiment
    printed_times = [float(t) for t in re.findall(r"^    \((\d+\.\d+) s\)$", console, re.M)]
    rows = table(section(md, "## Run time"), "experiment")
    assert [r["experiment"] for r in rows] == [key for key, _, _ in reproduce.EXPERIMENTS]
    np.testing.assert_array_equal([float(r["seconds"]) for r in rows], printed_times)
    (total,) = find(md, "Total {} s.")
    assert float(total) == pytest.approx(sum(printed_times), abs=0.05 + 0.005 * len(rows))


def test_printed_checks_catch_a_rounding_or_a_wrong_value():
    assert printed("0.0317", 0.031749) and not printed("0.0317", 0.03176)
    assert printed("1.50e+00", 1.504) and not printed("1.50e+00", 1.506)
    assert printed("26", 26) and not printed("26", 27) and printed("-", None) and not printed("0", None)
    assert printed("True", True) and not printed("False", True)


def test_the_beyond_the_paper_section_prints_the_laws_json(reproduced):
    out, code, _, _ = reproduced
    assert code == 0
    rows = json.loads((out / "reproduce.json").read_text())["laws"]
    text = (out / "REPORT.md").read_text()
    section = text[text.index("## Beyond the paper") :].split("\n## ")[0]
    table = [line for line in section.splitlines() if line.startswith("| ") and "<" in line]
    assert len(table) == len(rows) == 4
    for line, row in zip(table, rows, strict=True):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == row["label"]
        assert cells[1].endswith(f"< {row['tol']:g}") and ("mean L1" in cells[1]) == (
            row["metric"] == "table1"
        )
        assert cells[2] == f"{row['trials_paper']} ({row['gamma_paper']:g})"
        assert cells[3] == f"{row['trials_model']} ({row['gamma_model']:g})"
        assert cells[4] == str(row["violations"]) == "0"
    # the model law is never slower, and faster to 1e-6 on both examples (run here, not copied)
    for row in rows:
        assert row["trials_model"] <= row["trials_paper"]
        if row["metric"] == "max":
            assert row["trials_model"] < row["trials_paper"]
