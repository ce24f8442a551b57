"""docs/tutorials/study.md, run: the first study prints what the page shows (but the timings of
its ``dask:`` line), its summary table is the study's summary.md, and the cluster commands are
the ones tests/test_study.py runs on a scheduler it starts."""

from __future__ import annotations

import re

import pytest
from conftest import ROOT
from mdpage import PLACEHOLDER, Page, run_commands

PAGE = Page("docs/tutorials/study.md")
FIRST = (
    "ilc-pin study --robots 4 --wear-random 0.005 --gamma 0.8,1,1.2 --law paper,model --noise 0,2e-5 "
    "--tol 1e-4 --max-trials 10 --out studies/planar"
)
NOT_RUN = {  # long-running servers: tests/test_study.py starts its own on a free port
    "dask scheduler ": "a server; tests/test_study.py starts one",
    "dask worker ": "a server; tests/test_study.py starts workers",
    "ilc-pin study --robots 200 ": "needs that cluster; tests/test_study.py runs a study on its own",
}


def test_every_command_of_the_page_is_run_here_or_by_test_study():
    commands = PAGE.commands()
    assert commands[0] == FIRST and len(commands) == 4
    assert all(any(c.startswith(p) for p in NOT_RUN) for c in commands[1:])


@pytest.mark.slow
def test_the_first_study_prints_what_the_page_shows(checkout, capsys):
    outputs = run_commands(PAGE, capsys, not_run=NOT_RUN)
    # the bundled URDF's folder and the study's directory as the page writes them
    out = outputs[FIRST].replace(str(checkout), PLACEHOLDER).replace(str(ROOT), PLACEHOLDER).splitlines()
    shown = PAGE.output_after(FIRST).splitlines()
    assert len(out) == len(shown)
    for got, want in zip(out, shown, strict=True):
        if want.startswith("dask:"):  # its times [s] and overhead [%] are this machine's
            assert re.sub(r"\d+\.\d", "#", got) == re.sub(r"\d+\.\d", "#", want), (got, want)
        else:
            assert got == want
    summary = (checkout / "studies" / "planar" / "summary.md").read_text()
    table = [line for line in summary.splitlines() if line.startswith("| ")]
    assert table and all(line in PAGE.text for line in table)
