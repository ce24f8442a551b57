"""``ilc-pin status RUN [--json]``: a run's trials so far, its pending command, what to do next.

Reads the run directory only (nothing is written). The noise level is estimated from the last
two trials (:func:`ilc_pin.stopping.noise_level`).
"""

from __future__ import annotations

import argparse
import json
import tempfile

import numpy as np

from ..errors import IlcPinError
from ..files import to_jsonable
from ..runs.directory import RunDirectory
from ..runs.session import RunSession
from ..runs.table import TrialTable
from ..stopping import noise_level

__all__ = ["add_arguments", "run"]


def _next_step(run: RunDirectory) -> str:
    settings = run.manifest.get("settings", {})
    status = run.manifest.get("status")
    pending = run.pending
    if status not in ("running", "interrupted", "plant_failed"):
        return f"nothing: the run stopped ({status})"
    if settings.get("plant") == "manual":
        if pending:
            return (
                f"execute {run.path / pending['command']} on the robot, measure the tool, then: "
                f"ilc-pin record {run.path} MEASURED.csv"
            )
        return f"write the next commands: ilc-pin run --resume {run.path}"
    return f"continue: ilc-pin run --resume {run.path}"


def _noise(directory: RunDirectory, trials) -> float | None:
    """The noise level of the last two trials, their motion between them taken out with the
    nominal model (:func:`~ilc_pin.stopping.noise_level`; without it when the run's robot can no
    longer be loaded: a moved URDF)."""
    if len(trials) < 2:
        return None
    with tempfile.TemporaryDirectory(prefix="ilc-pin-") as tmp:
        try:
            exp = RunSession.open({}, tmp, resume=directory.path).experiment  # reads only
        except IlcPinError:
            return noise_level(trials)
        return noise_level(trials, lambda theta: np.array([exp.task.measure(exp.nominal, q) for q in theta]))


def _timed(manifest) -> dict | None:
    """A timed run's duration [s], sample count and rate limits (``None``: no limit), or ``None``."""
    resolved = manifest.get("resolved", {})
    if resolved.get("duration") is None:
        return None
    acc = resolved.get("acceleration_limits") or []
    return {
        "duration": float(resolved["duration"]),
        "samples": manifest.get("reference", {}).get("samples"),
        "velocity_limits": resolved.get("velocity_limits"),
        "acceleration_limits": acc,
    }


def run(args: argparse.Namespace) -> int:
    directory = RunDirectory.open(args.run_dir)
    trials = directory.trials()
    manifest = directory.manifest
    external = manifest.get("settings", {}).get("plant") == "manual" or bool(
        manifest.get("settings", {}).get("plant_cmd")
    )
    info = {
        "run": str(directory.path),
        "status": manifest.get("status"),
        "reason": manifest.get("reason"),
        "trials": [
            {
                "index": t.index,
                "norms": t.norms,
                "unmeasured": t.unmeasured,
                "gamma": None if np.all(np.isnan(t.gamma)) else float(np.mean(t.gamma)),
                "violations": t.violations,
                "law": t.law,
                "ik_status": t.ik_status,
            }
            for t in trials
        ],
        "timed": _timed(manifest),
        "noise_level": _noise(directory, trials) if external else None,
        "pending": directory.pending,
        "next": _next_step(directory),
    }
    if args.json:
        print(json.dumps(to_jsonable(info), indent=2))
        return 0
    print(f"run {directory.path}: {info['status']}" + (f" ({info['reason']})" if info["reason"] else ""))
    if info["timed"] is not None:
        timed = info["timed"]
        joints = manifest.get("robots", {}).get("nominal", {}).get("joints", [])

        def listed(values) -> str:
            pairs = [f"{j} {v:.4g}" for j, v in zip(joints, values or [], strict=False) if v is not None]
            return ", ".join(pairs) or "none"

        print(
            f"timed: {timed['duration']:g} s, {timed['samples']} samples; velocity limits [rad/s or m/s]: "
            f"{listed(timed['velocity_limits'])}; acceleration limits [rad/s^2 or m/s^2]: "
            f"{listed(timed['acceleration_limits'])}"
        )
    table = TrialTable(
        law=any(t.law != "paper" for t in trials),
        measured=external,
        forecast=any(t.forecast is not None for t in trials),
    )
    for record in trials:
        table(record)
    if not trials:
        print("no finished trial yet")
    if info["noise_level"] is not None:
        print(f"noise level: about {info['noise_level']:.3g} per coordinate (scatter of the last two trials)")
    if directory.pending:
        print(f"pending: trial {directory.pending['trial']}, {directory.path / directory.pending['command']}")
    print(f"next: {info['next']}")
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", metavar="RUN", help="the run directory")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead")
