"""``ilc-pin calibrate --nominal URDF --data CAMPAIGN.csv --markers-on LINK -o CALIBRATED.urdf``:
the calibrate command's campaign form (markers measured by a tracker in its own frame).

Reads the campaign (:mod:`ilc_pin.runs.campaign_file`), locks the chain's joints that have no
column at their neutral value, calibrates (:func:`ilc_pin.campaign.calibrate_campaign`), prints
the parameter table, the parameters the postures cannot identify, the base and the markers with
their standard errors, the residual rms per marker before (nominal joints; base and markers
fitted) and after (everything fitted), on the postures fitted and, with ``--validate K``, on
held-out ones, and the outlying postures by line; writes the URDF (only ``<origin>`` attributes
changed) and ``--json`` atomically, nothing when anything is wrong.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..calibration import differences, origin_changes
from ..campaign import CampaignCalibration, calibrate_campaign
from ..errors import ConfigurationError, OutputError
from ..files import to_jsonable, write_bytes_atomic, write_json_atomic
from ..robot import Robot, load_robot
from ..runs.campaign_file import CampaignData, read_campaign
from ..wear import patch_urdf
from .calibrate import print_findings, print_table
from .sim_campaign import parse_base

__all__ = ["run_campaign"]


def _outputs(args: argparse.Namespace) -> tuple[Path, Path | None]:
    out = Path(args.output)
    json_path = Path(args.json) if args.json else None
    for path, flag in ((out, "-o"), (json_path, "--json")):
        if path is None:
            continue
        if path.is_dir():
            raise OutputError(f"{flag} {path}: is a directory; give a file name")
        if not path.absolute().parent.is_dir():
            raise OutputError(f"{flag} {path}: the folder {path.absolute().parent} does not exist")
    if out.absolute() == Path(args.nominal).absolute():
        raise ConfigurationError(f"-o {out} would overwrite the nominal URDF; choose another name")
    if json_path is not None and json_path.absolute() == out.absolute():
        raise ConfigurationError(f"--json {json_path} is the URDF's name too; choose another")
    if json_path is not None and json_path.absolute() == Path(args.data).absolute():
        raise ConfigurationError(f"--json {json_path} would overwrite the campaign file")
    return out, json_path


def _robot(args: argparse.Namespace) -> tuple[Robot, CampaignData, list[str]]:
    """The nominal robot to the marker link (joints without a column locked at neutral), the
    campaign with its joint columns in the robot's order, and the notes."""
    full = load_robot(args.nominal, args.markers_on)
    data = read_campaign(args.data, full.joint_names + list(full.off_chain))
    notes = list(data.notes)
    absent = [j for j in full.joint_names if j not in data.joints]
    off = [j for j in data.joints if j not in full.joint_names]
    robot = full
    if absent:
        neutral = full.neutral()
        lock = {j: float(neutral[full.joint_names.index(j)]) for j in absent}
        robot = load_robot(args.nominal, args.markers_on, lock=lock)
        notes.append(
            "joints with no column, locked at neutral: " + ", ".join(f"{j}={v:g}" for j, v in lock.items())
        )
    if off:
        notes.append(f"joints that do not move {args.markers_on}, ignored: {', '.join(off)}")
    order = [data.joints.index(j) for j in robot.joint_names]
    theta = data.theta[:, order]
    outside = ~np.all((theta >= robot.lower - 1e-9) & (theta <= robot.upper + 1e-9), axis=1)
    if outside.any():
        notes.append(
            f"{int(outside.sum())} postures outside the URDF's joint limits (lines "
            f"{', '.join(map(str, data.lines[outside][:5]))}{' ...' if outside.sum() > 5 else ''}): "
            "degrees for radians?"
        )
    return robot, replace(data, theta=theta, joints=tuple(robot.joint_names)), notes


def _mm(values) -> str:
    return " ".join(f"{1e3 * v:8.3f}" for v in values)


def _report(cal: CampaignCalibration, data: CampaignData, truth_change) -> list[str]:
    """The printed lines after the table."""
    lines = []
    nominal = {
        p for p, status in zip(cal.parameters, cal.determination(), strict=True) if status == "nominal"
    }
    redundant = [f"{p.joint}.{p.kind}" for p in cal.redundant if p in nominal]
    weak = [f"{p.joint}.{p.kind}" for p in cal.weak if p in nominal]
    if redundant:
        lines.append(
            "stay at the nominal, not identifiable from these postures (redundant with the base, the markers "
            f"or other parameters): {', '.join(redundant)}"
        )
    if weak:
        lines.append(
            "stay at the nominal, identifiable but below 3 noise levels in these postures: " + ", ".join(weak)
        )
    b = cal.base
    rpy = pin.rpy.matrixToRpy(b.rotation)
    lines.append(
        f"base in the tracker's frame: xyz {_mm(b.translation)} mm, rpy {_mm(rpy)} mrad "
        f"(std err {_mm(cal.base_std[:3])} mm, {_mm(cal.base_std[3:])} mrad; {cal.registration} registration)"
    )
    for k, (m, se) in enumerate(zip(cal.markers, cal.markers_std, strict=True)):
        lines.append(f"marker {data.markers[k]} in the link's frame: {_mm(m)} mm (std err {_mm(se)} mm)")
    names = " ".join(f"{'m' + str(n):>8}" for n in data.markers)
    lines.append(f"residual rms [mm]                  {names}      all")
    rows = [("fit, nominal joints", cal.fit_nominal, cal.rms_fit_nominal),
            ("fit, calibrated", cal.fit_calibrated, cal.rms_fit_calibrated)]  # fmt: skip
    v = cal.validation
    if v is not None:
        rows += [(f"held out ({v.folds}-fold), nominal", v.nominal, v.rms_nominal),
                 (f"held out ({v.folds}-fold), calibrated", v.calibrated, v.rms_calibrated)]  # fmt: skip
    for label, per, total in rows:
        lines.append(f"  {label:<32} {_mm(per)} {1e3 * total:8.3f}")
    lines.append(
        f"{int(cal.used.sum())} postures fitted; {cal.determined} joint parameter directions moved; "
        f"noise level {1e3 * cal.noise:.4f} mm per coordinate"
    )
    if v is None:
        lines.append("(--validate K scores both models on postures held out of their fit)")
    elif v.dropped:
        lines.append(
            "the calibrated model was worse than the nominal on held-out postures "
            f"({1e3 * v.first_calibrated:.3f} mm vs {1e3 * v.rms_nominal:.3f} mm rms with its {v.available} "
            "directions): "
            + (f"kept the {v.kept} strongest" if v.kept else "the joint parameters stay nominal")
        )
    if cal.outliers:
        median = float(np.nanmedian(cal.per_posture[cal.used]))
        shown = ", ".join(
            f"line {data.lines[j]} ({1e3 * cal.per_posture[j]:.2f} mm)" for j in cal.outliers[:10]
        )
        lines.append(
            f"outlying postures (residual far above the median {1e3 * median:.3f} mm): {shown}"
            + (": left out (--drop-outliers)" if cal.dropped else "; --drop-outliers leaves them out")
        )
    return lines


def _json(cal: CampaignCalibration, data: CampaignData, args, truth_change, written: Path) -> dict[str, Any]:
    v = cal.validation
    quat = pin.Quaternion(cal.base.rotation)
    return {
        "nominal": str(args.nominal),
        "data": str(args.data),
        "markers_on": args.markers_on,
        "rms_fit_nominal_mm": 1e3 * cal.rms_fit_nominal,
        "rms_fit_calibrated_mm": 1e3 * cal.rms_fit_calibrated,
        "rms_heldout_nominal_mm": None if v is None else 1e3 * v.rms_nominal,
        "rms_heldout_calibrated_mm": None if v is None else 1e3 * v.rms_calibrated,
        "rms_per_marker_mm": {
            "markers": list(data.markers),
            "fit_nominal": 1e3 * cal.fit_nominal,
            "fit_calibrated": 1e3 * cal.fit_calibrated,
            "heldout_nominal": None if v is None else 1e3 * v.nominal,
            "heldout_calibrated": None if v is None else 1e3 * v.calibrated,
        },
        "base": {
            "xyz": cal.base.translation,
            "quaternion": [quat.x, quat.y, quat.z, quat.w],
            "rpy": pin.rpy.matrixToRpy(cal.base.rotation),
            "std_error_xyz": cal.base_std[:3],
            "std_error_rotation": cal.base_std[3:],
            "registration": cal.registration,
        },
        "markers": cal.markers,
        "markers_std_error": cal.markers_std,
        "marker_numbers": list(data.markers),
        "parameters": [
            {
                "joint": p.joint,
                "kind": p.kind,
                "nominal": p.nominal,
                "change": c,
                "std_error": se,
                "identified": bool(i),
                "determined": status,
            }
            for p, c, se, i, status in zip(
                cal.parameters, cal.change, cal.std_error, cal.identified, cal.determination(), strict=True
            )
        ],  # fmt: skip
        "not_identifiable": [f"{p.joint}.{p.kind}" for p in cal.redundant],
        "not_determined_at_this_noise": [f"{p.joint}.{p.kind}" for p in cal.weak],
        "determined": cal.determined,
        "validation": None
        if v is None
        else {
            "folds": v.folds,
            "available": v.available,
            "kept": v.kept,
            "rms_heldout_calibrated_all_directions_mm": 1e3 * v.first_calibrated,
        },  # fmt: skip
        "noise_mm": 1e3 * cal.noise,
        "postures": {
            "rows": data.rows,
            "read": len(data.lines),
            "fitted": int(cal.used.sum()),
            "outlier_lines": [int(data.lines[j]) for j in cal.outliers],
            "outliers_dropped": cal.dropped,
        },
        "notes": list(data.notes),
        "truth_change": truth_change,
        "urdf": str(written),
    }


def run_campaign(args: argparse.Namespace) -> int:
    out, json_path = _outputs(args)
    if args.validate is not None and args.validate < 2:
        raise ConfigurationError(f"--validate {args.validate}: K must be at least 2 (5 is usual)")
    base = parse_base(args.base) if args.base else None
    robot, data, notes = _robot(args)
    truth_change = None
    if args.truth:
        truth = load_robot(args.truth, args.markers_on, lock=dict(robot.locked))
        truth_change = differences(robot, truth)
    cal = calibrate_campaign(
        robot, data.theta, data.y, base=base, folds=args.validate or 0, drop_outliers=args.drop_outliers
    )
    name = f"{robot.name}_calibrated"
    urdf = patch_urdf(args.nominal, origin_changes(cal.parameters, cal.change), name=name, out_dir=out.parent)
    print(
        f"calibrating {robot.name} ({args.nominal}) from {args.data}: {len(data.lines)} postures, "
        f"{len(data.markers)} markers on {args.markers_on} (positions only), joints "
        f"{', '.join(robot.joint_names)}"
    )
    for note in notes:
        print(f"note: {note}")
    print_findings(cal.parameters, cal.change, cal.findings(), truth_change)
    print_table(cal.parameters, cal.change, cal.std_error, cal.determination(), truth_change)
    for line in _report(cal, data, truth_change):
        print(line)
    written = write_bytes_atomic(out, urdf.xml)
    print(f"wrote {written}: {len(urdf.changes)} joint origins changed")
    if json_path is not None:
        write_json_atomic(json_path, to_jsonable(_json(cal, data, args, truth_change, written)))
        print(f"wrote {json_path}")
    return 0
