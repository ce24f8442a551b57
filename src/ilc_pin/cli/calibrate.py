"""``ilc-pin calibrate RUN_DIR -o CALIBRATED.urdf``: what is wrong with the robot, from a run's trials.

Identifies the run's nominal model from the commanded joints and measured tool samples of its
trials (:mod:`ilc_pin.calibration`), prints every parameter of the tool's chain (joint origin
translations [mm], zero offsets [mrad]) with its change, standard error and whether the data
determine it, the residuals before and after, and writes the calibrated URDF by changing only the
``<origin>`` attributes of the nominal file (:func:`ilc_pin.wear.patch_urdf`). ``--truth
WORN.urdf`` (a simulated run) adds the truth and the tool error on random in-limit
configurations for the nominal and the calibrated model. Exit 2 with one line for a run
directory without trials, one whose URDF changed since the run, or unusable data.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ..calibration import Calibration, Finding, Parameter, calibrate, differences
from ..errors import ConfigurationError, OutputError
from ..files import to_jsonable, write_bytes_atomic, write_json_atomic
from ..robot import Robot, load_robot
from ..robots import EXAMPLE_ROBOTS, example_robot_urdf
from ..runs.session import RunSession
from ..wear import patch_urdf
from .flags import pick_trials

__all__ = ["add_arguments", "print_findings", "print_table", "run"]


_CHECK_POSTURES = 200  # random in-limit configurations for the --truth comparison


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", nargs="?", metavar="RUN_DIR", help="a run directory of 'ilc-pin run'")
    parser.add_argument("-o", "--output", required=True, metavar="CALIBRATED.urdf", help="the URDF to write")
    parser.add_argument(
        "--trials", default="all", metavar="all|1,2,...", help="the trials to use (default all; RUN_DIR)"
    )
    parser.add_argument("--truth", metavar="WORN.urdf", help="the true robot, to compare with (simulation)")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    campaign = parser.add_argument_group(
        "from a measurement campaign (instead of RUN_DIR): markers on a link, measured by a tracker"
    )
    campaign.add_argument("--nominal", metavar="URDF", help="the nominal robot description")
    campaign.add_argument(
        "--robot",
        metavar="NAME",
        help="an example-robot-data arm as the nominal: " + ", ".join(EXAMPLE_ROBOTS),
    )
    campaign.add_argument(
        "--data",
        metavar="CAMPAIGN.csv",
        help="x1,y1,z1,...,xK,yK,zK [m] and a column per joint, a row per posture",
    )
    campaign.add_argument("--markers-on", metavar="LINK", help="the link the markers are fixed on")
    campaign.add_argument("--validate", type=int, metavar="K", help="K-fold validation over the postures")
    campaign.add_argument(
        "--base",
        metavar="X,Y,Z,ROLL,PITCH,YAW",
        help="the robot base in the tracker's frame to start from [m, rad]",
    )
    campaign.add_argument(
        "--drop-outliers", action="store_true", help="leave the outlying postures out (default: report them)"
    )


_CAMPAIGN_FLAGS = {"nominal": "--nominal", "data": "--data", "markers_on": "--markers-on"}
_CAMPAIGN_ONLY = {"validate": "--validate", "base": "--base", "drop_outliers": "--drop-outliers"}


def _form(args: argparse.Namespace) -> str:
    """``"run"`` or ``"campaign"``: which of the two forms ``args`` give (one line otherwise)."""
    given = [flag for dest, flag in _CAMPAIGN_FLAGS.items() if getattr(args, dest)]
    extra = [flag for dest, flag in _CAMPAIGN_ONLY.items() if getattr(args, dest) not in (None, False)]
    if args.run_dir is not None:
        if given or extra:
            raise ConfigurationError(
                f"give either RUN_DIR or --nominal URDF --data CAMPAIGN.csv --markers-on LINK, not both "
                f"(RUN_DIR {args.run_dir} with {', '.join(given + extra)})"
            )
        return "run"
    if not given and not extra:
        raise ConfigurationError(
            "nothing to calibrate from: give RUN_DIR (a run's trials) or --nominal URDF --data CAMPAIGN.csv "
            "--markers-on LINK (a tracker's campaign)"
        )
    missing = [flag for dest, flag in _CAMPAIGN_FLAGS.items() if not getattr(args, dest)]
    if missing:
        raise ConfigurationError(
            f"a campaign needs --nominal, --data and --markers-on; missing {', '.join(missing)}"
        )
    if args.trials.strip().lower() != "all":
        raise ConfigurationError("--trials selects a run's trials; a campaign uses all its postures")
    return "campaign"


def _tool_errors(truth: Robot, models: dict[str, Robot], seed: int = 0) -> dict[str, dict[str, float]]:
    """Tool position error [m] against ``truth`` of each model on random in-limit configurations."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(truth.lower), truth.lower, -np.pi)
    hi = np.where(np.isfinite(truth.upper), truth.upper, np.pi)
    qs = rng.uniform(lo, hi, size=(_CHECK_POSTURES, truth.nq))
    out = {}
    for name, robot in models.items():
        err = np.array(
            [np.linalg.norm(robot.placement(q).translation - truth.placement(q).translation) for q in qs]
        )
        out[name] = {"rms": float(np.sqrt(np.mean(err**2))), "max": float(err.max())}
    return out


_MARK = {"identified": "yes", "sum": "sum", "combination": "comb", "nominal": "no"}


def _name(p: Parameter) -> str:
    return f"{p.joint} zero" if p.kind == "zero" else f"{p.joint} origin {p.kind}"


def _amount(value: float, unit: str) -> str:
    """A change in mm or mrad, 3 decimals: ``+3.000 mm``."""
    return f"{1e3 * value:+.3f} {'mrad' if unit == 'rad' else 'mm'}"


def _error(value: float) -> str:
    """A standard error in mm or mrad: 3 decimals, or 2 digits when it is smaller."""
    return f"{1e3 * value:.3f}" if 1e3 * value >= 5e-4 else f"{1e3 * value:.1e}"


def print_findings(parameters, change, found: list[Finding], truth_change: np.ndarray | None) -> None:
    """The answer first: what changed beyond its uncertainty (3 standard errors), in the robot's
    terms (a joint's origin [mm], a joint's zero [mrad]); parameters determined only together
    said so."""
    if not found:
        print("changed beyond its uncertainty: nothing (the nominal model fits the measurements)")
        return
    print("changed beyond its uncertainty (3 standard errors):")
    for f in found:
        first = parameters[f.members[0]]
        truth = ""
        if f.kind == "parameter":
            if truth_change is not None:
                truth = f"   truth {_amount(truth_change[f.members[0]], first.unit)}"
            print(f"  {_name(first)} {_amount(f.value, first.unit)} (+-{_error(f.std_error)}){truth}")
        elif f.kind == "sum":
            terms = " ".join(
                f"{'+' if sign > 0 else '-'} {_name(parameters[j])}"
                for j, sign in zip(f.members, f.signs, strict=True)
            ).lstrip("+ ")
            if truth_change is not None:
                value = sum(sign * truth_change[j] for j, sign in zip(f.members, f.signs, strict=True))
                truth = f"   truth {_amount(value, first.unit)}"
            print(
                f"  {terms}: {_amount(f.value, first.unit)} (+-{_error(f.std_error)}), only their sum is "
                f"determined (the table splits it){truth}"
            )
        elif len(f.members) == 1:
            print(f"  {_name(first)} {_amount(change[f.members[0]], first.unit)}: only partly determined")
        else:
            largest = sorted(
                f.members, key=lambda j: -abs(change[j]) / (1.0 if parameters[j].unit == "m" else 0.1)
            )
            moved = ", ".join(
                f"{_name(parameters[j])} {_amount(change[j], parameters[j].unit)}" for j in largest[:3]
            )
            more = f" and {len(largest) - 3} others" if len(largest) > 3 else ""
            print(f"  {moved}{more}: only a combination of these is determined (each one's share is not)")


def print_table(parameters, change, std_error, status: list[str], truth_change: np.ndarray | None) -> None:
    """The full parameter table: nominal, estimate, change, standard error and how the data
    determine each (``yes`` identified, ``sum``/``comb`` only together with others, ``no`` not
    determined: it stays at the nominal)."""
    head = (
        f"{'joint':<24} {'param':<5} {'nominal':>10} {'estimate':>10} {'change':>10} {'std err':>9}  "
        f"{'determined':<10}"
    )
    if truth_change is not None:
        head += f" {'truth':>10}"
    print(head)
    for k, p in enumerate(parameters):
        mult, unit = (1e3, "mm") if p.kind != "zero" else (1e3, "mrad")
        nominal, se = p.nominal * mult, std_error[k]
        line = (
            f"{p.joint:<24} {p.kind:<5} {nominal:>10.4f} {nominal + change[k] * mult:>10.4f} "
            f"{change[k] * mult:>+7.4f} {unit:<2} {('-' if not np.isfinite(se) else f'{se * mult:.4f}'):>9}  "
            f"{_MARK[status[k]]:<10}"
        )
        if truth_change is not None:
            line += f" {truth_change[k] * mult:>+10.4f}"
        print(line)
    print("determined: yes = on its own, sum/comb = only with others (see above), no = stays at the nominal")


def _print(cal: Calibration, task: str, truth_change: np.ndarray | None) -> None:
    print_findings(cal.parameters, cal.change, cal.findings(), truth_change)
    print_table(cal.parameters, cal.change, cal.std_error, cal.determination(), truth_change)
    units = "m" if task != "pose" else "m and rad (twist)"
    print(
        f"residual per sample [{units}]: rms {cal.rms_before:.3e} -> {cal.rms_after:.3e}, "
        f"max {cal.max_before:.3e} -> {cal.max_after:.3e}; noise level {cal.noise:.2e}"
    )
    print(
        f"{cal.samples} samples ({cal.occluded} occluded, {cal.outliers} outliers left out); "
        f"{cal.determined} of {len(cal.parameters)} parameter directions determined"
    )
    if not cal.complete:
        print(
            "the trajectory does not excite every direction: valid near the recorded trajectory; "
            "record a wider one for a full calibration"
        )


def run(args: argparse.Namespace) -> int:
    if args.robot is not None:  # the campaign form's nominal, by name
        if args.nominal is not None or args.run_dir is not None:
            raise ConfigurationError(
                "--robot NAME names a campaign's nominal: give it instead of --nominal URDF, without RUN_DIR"
            )
        args.nominal = str(example_robot_urdf(args.robot)[0])
    if _form(args) == "campaign":
        from .calibrate_campaign import run_campaign

        return run_campaign(args)
    out = Path(args.output)
    if out.is_dir():
        raise OutputError(f"-o {out}: is a directory; give a file name")
    with tempfile.TemporaryDirectory(prefix="ilc-pin-") as tmp:
        session = RunSession.open({}, tmp, resume=args.run_dir)  # the stored run, checked
        exp = session.experiment
        trials = pick_trials(session.trials, args.trials)
        if not trials:
            raise ConfigurationError(f"{args.run_dir}: the run has no finished trial to calibrate from")
        if Path(out).absolute() == exp.nominal_urdf.absolute():
            raise ConfigurationError(f"-o {out} would overwrite the nominal URDF; choose another name")
        cal = calibrate(exp.nominal, exp.task, [(t.theta, t.y) for t in trials])
        truth_change = None
        report: dict[str, Any] = {}
        if args.truth:
            truth = load_robot(args.truth, exp.nominal.frame_name, lock=dict(exp.nominal.locked))
            truth_change = differences(exp.nominal, truth)
            report["tool_error"] = _tool_errors(truth, {"nominal": exp.nominal, "calibrated": cal.robot})
        print(
            f"calibrating {exp.nominal.name} ({exp.nominal_urdf}) from {len(trials)} trials of "
            f"{args.run_dir} ({exp.task.name} measurements of {exp.nominal.frame_name!r})"
        )
        _print(cal, exp.task.name, truth_change)
        name = f"{exp.nominal.name}_calibrated"
        urdf = patch_urdf(exp.nominal_urdf, cal.origin_changes(), name=name, out_dir=out.parent)
        written = write_bytes_atomic(out, urdf.xml)
    if "tool_error" in report:
        e = report["tool_error"]
        print(
            f"tool position error on {_CHECK_POSTURES} random in-limit configurations: nominal rms "
            f"{1e3 * e['nominal']['rms']:.3f} mm (max {1e3 * e['nominal']['max']:.3f}), calibrated rms "
            f"{1e3 * e['calibrated']['rms']:.3f} mm (max {1e3 * e['calibrated']['max']:.3f})"
        )
    print(f"wrote {written}: {len(urdf.changes)} joint origins changed")
    if args.json:
        report.update(
            run=str(args.run_dir),
            trials=[t.index for t in trials],
            determined=cal.determined,
            parameters=[
                {"joint": p.joint, "kind": p.kind, "nominal": p.nominal, "change": c, "std_error": se,
                 "identified": i, "determined": status}
                for (p, c, se, i), status in zip(cal.estimates(), cal.determination(), strict=True)
            ],
            truth_change=truth_change,
            residual={"rms_before": cal.rms_before, "rms_after": cal.rms_after, "max_before": cal.max_before,
                      "max_after": cal.max_after, "noise": cal.noise},
            samples={"used": cal.samples, "occluded": cal.occluded, "outliers": cal.outliers},
            urdf=str(written),
        )  # fmt: skip
        write_json_atomic(args.json, to_jsonable(report))
    sys.stdout.flush()
    return 0
