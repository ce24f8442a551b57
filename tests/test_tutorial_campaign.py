"""docs/tutorials/campaign.md, run: a simulated tracker campaign calibrated as the page shows, to
every printed digit, and the page's figures what the JSON report holds."""

from __future__ import annotations

import json

import pytest
from mdpage import Page, cli

PAGE = Page("docs/tutorials/campaign.md")
COMMANDS = [
    "ilc-pin wear urdf/arm6_worn.urdf -o arm6_tracked.urdf --name arm6_tracked --zero-offset joint2=0.003 "
    "--zero-offset joint5=-0.002",
    "ilc-pin sim-campaign --actual arm6_tracked.urdf --markers-on link6 --postures 60 --seed 1 "
    "-o campaign.csv",
    "ilc-pin calibrate --nominal urdf/arm6_nominal.urdf --data campaign.csv --markers-on link6 -o "
    "arm6_from_tracker.urdf --validate 5 --json campaign.json --truth arm6_tracked.urdf",
]


def test_every_command_of_the_page_is_run_here():
    assert PAGE.commands() == COMMANDS


@pytest.mark.slow
def test_the_campaign_commands_print_and_write_what_the_page_shows(checkout, capsys):
    text = PAGE.flat()
    for command in COMMANDS:
        code, out = cli(command, capsys)
        assert code == 0, command
    assert out.splitlines() == PAGE.output_after(COMMANDS[-1]).splitlines()  # to every printed digit
    report = json.loads((checkout / "campaign.json").read_text())
    assert f"stays at {report['rms_heldout_calibrated_mm']:.3f} mm" in text
    assert f"against the nominal's {report['rms_heldout_nominal_mm']:.1f} mm" in text
    assert (checkout / "arm6_from_tracker.urdf").is_file()
    truth = {
        (p["joint"], p["kind"]): t for p, t in zip(report["parameters"], report["truth_change"], strict=True)
    }
    z = [
        abs(p["change"] - truth[(p["joint"], p["kind"])]) / p["std_error"]
        for p in report["parameters"]
        if p["identified"]
    ]
    assert max(z) < 2.3 and "within 2.3 standard errors of the truth" in text
