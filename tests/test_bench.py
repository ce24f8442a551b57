"""The benchmark runs on a tiny size and writes its table; speed itself is never asserted."""

from __future__ import annotations

import json
import sys

import pytest

from ilc_pin import bench
from ilc_pin.cli import main

TINY = ["bench", "--repeats", "1", "--samples-a", "6", "--samples-b", "5", "--scaling", "6,9"]


def test_bench_runs_on_a_tiny_size_and_writes_its_table(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main([*TINY, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    report = json.loads(out.read_text())
    assert set(report["problems"]) == {"A", "B"}
    for name, samples in (("A", 6), ("B", 5)):
        prob = report["problems"][name]
        assert prob["samples"] == samples and prob["label"] in printed
        rows = prob["solvers"]
        assert list(rows) == list(bench.SOLVERS)
        ours = rows["ilc_pin"]
        # the package reaches SLSQP's optimum, to the residual the benchmark asks for, in the box
        assert ours["residual_max"] < 1e-9 and ours["reached_1e-9"] == 1.0
        assert ours["objective_gap_max"] <= 1e-6
        assert ours["violations"] == 0
        for solver, row in rows.items():
            assert row["median_us"] > 0 and row["p90_us"] >= row["median_us"]
            assert row["iterations_median"] >= 1
            if solver != "ilc_pin":
                assert row["speedup_of_ilc_pin"] == pytest.approx(row["median_us"] / ours["median_us"])
            if not solver.startswith("ilc_pin"):  # the same ratio against solve() sample by sample
                one = rows["ilc_pin.solve"]["median_us"]
                assert row["speedup_of_ilc_pin_solve"] == pytest.approx(row["median_us"] / one)
        assert "slsqp" in printed and "pink" in printed and "x solve()" in printed
    learning = report["learning"]
    assert [row["samples"] for row in learning] == [6, 9]
    for row in learning:
        assert row["status"] == "converged" and row["violations"] == 0
        assert row["trials"] >= 2 and len(row["warm_trials_ms"]) == row["trials"] - 1
        assert row["first_trial_ms"] > 0 and row["run_ms"] > row["first_trial_ms"]
    assert "Learning on A" in printed


def test_bench_without_peers_or_learning_needs_neither(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pink", None)  # any import of pink now fails
    out = tmp_path / "b.json"
    code = main(["bench", "--repeats", "1", "--samples-a", "3", "--samples-b", "3", "--solvers",
                 "ilc_pin,ilc_pin.solve", "--no-learning", "--json", str(out)])  # fmt: skip
    assert code == 0
    report = json.loads(out.read_text())
    assert "learning" not in report
    assert list(report["problems"]["A"]["solvers"]) == ["ilc_pin", "ilc_pin.solve"]


def test_missing_peer_fails_with_the_install_command(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pink", None)
    code = main(["bench", "--repeats", "1", "--samples-a", "3", "--samples-b", "3", "--solvers", "pink",
                 "--no-learning"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert "pin-pink" in err and "pip install" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["--solvers", "ilc_pin,simplex"],
        ["--solvers", ","],
        ["--repeats", "0"],
        ["--samples-a", "1"],
        ["--scaling", "6,x"],
    ],
)
def test_bad_bench_options_exit_2_with_one_line(argv, capsys):
    assert main(["bench", "--no-learning", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ilc-pin") and len(err.strip().splitlines()) == 1


def test_bench_json_to_an_unwritable_place_is_an_output_error(tmp_path, capsys):
    target = tmp_path / "missing-dir" / "b.json"
    code = main(["bench", "--repeats", "1", "--samples-a", "3", "--samples-b", "3", "--solvers", "ilc_pin",
                 "--no-learning", "--json", str(target)])  # fmt: skip
    assert code == 2
    assert "cannot write" in capsys.readouterr().err
