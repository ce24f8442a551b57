"""``ilc-pin run``: learn the joint trajectory that makes the actual robot track a reference.

The IK runs on the nominal model (``--nominal URDF`` or ``--robot NAME``); the trials execute on
the actual robot (``--actual URDF``, or the nominal worn by ``--wear SPEC``). Settings come from
the defaults (:mod:`ilc_pin.runs.experiment`), then ``--config FILE.toml``, then the flags. The
run itself is a :class:`~ilc_pin.runs.session.RunSession`; this module parses, prints, handles
the viewer and signals, and returns the exit code.

Exit codes: 0 converged, 1 stopped without converging (trial cap or divergence; the reason is
printed), 2 bad input (nothing written), 130 interrupted by SIGINT or SIGTERM (finished trials
kept; ``--resume``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError, OutputError
from ..ilc import TrialRecord
from ..runs.directory import THETA_FILE, UNCONVERGED_FILE
from ..runs.experiment import Experiment
from ..runs.interrupts import DeferredInterrupts
from ..runs.measurements import MeasurementError
from ..runs.progress import TrialProgress
from ..runs.session import RunSession
from ..runs.settings import KEYS, load_config, merge, normalise
from ..runs.table import TrialTable
from ..task import SINGULAR, conditioning
from .flags import (
    add_package_dir_argument,
    add_robot_arguments,
    add_stopping_arguments,
    add_task_arguments,
    drawn_robots,
)

__all__ = ["add_arguments", "run"]


# ---------------------------------------------------------------------------- arguments
EPILOG = """\
defaults                  no robot given (paper, Ex. 2)           --nominal / --robot given
  robots                  bundled planar_4link nominal / worn     actual = nominal unless --actual/--wear
  --task                  xy                                      pose
  --reference             figure8: Eq. 24 half size at (1.25, 3)  circle, r 0.05 m around the start tool
  --start                 paper (1e-3 rad)                        auto (home posture / middle of ranges,
                                                                  bent when singular)
  --gamma                 0.9                                     1
  always                  --metric max --tol 1e-6 --max-trials 20

exit codes: 0 converged, 1 not converged (reason printed), 2 bad input, 130 interrupted
(finished trials are kept; continue with --resume DIR)
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    add_robot_arguments(parser)
    add_task_arguments(parser)

    g = parser.add_argument_group("learning")
    g.add_argument(
        "--gamma", metavar="G|paper", help="learning gain: a number, per-component list, or 'paper'"
    )
    add_stopping_arguments(g)
    g.add_argument(
        "--law",
        choices=("paper", "model", "dynamic"),
        help="paper: Eq. 14 (the default of an untimed run); model: identify the robot from the trials so "
        "far and run the IK on the calibrated model, Eq. 14 on top (default gamma 1); dynamic (the default "
        "of a timed run): norm-optimal ILC on the lifted model of a servo identified from the trials",
    )
    g.add_argument(
        "--noise", metavar="SIGMA", help="simulated measurement noise [m per coordinate, rad for orientation]"
    )
    g.add_argument("--seed", metavar="N", help="seed of --noise (default 0)")
    g.add_argument(
        "--gamma-schedule",
        metavar="G1,G2,...",
        help="the gain of each trial, the last one kept (lowers the noise floor)",
    )
    g.add_argument(
        "--max-step",
        metavar="RAD",
        help="trust region: no joint of a command moves farther [rad or m] from the previous trial's at "
        "any sample (default 0.3; inf: no bound)",
    )
    g.add_argument(
        "--allow-unreachable",
        action="store_true",
        default=None,
        help="start even when the nominal model cannot reach some reference samples within its limits",
    )

    g = parser.add_argument_group("a real robot")
    g.add_argument(
        "--plant-cmd",
        metavar="CMD",
        help="each trial runs CMD through the shell; {command} is the CSV of joints to execute, "
        "{measured} the CSV of tool samples it must write",
    )
    g.add_argument("--plant-timeout", metavar="SECONDS", help="the longest one --plant-cmd trial may take")
    g.add_argument(
        "--plant",
        choices=("sim", "manual"),
        help="manual: write the next trial's commands and exit; measure, then 'ilc-pin record RUN FILE'",
    )
    g.add_argument(
        "--plausible",
        metavar="DIST",
        help="refuse a measured sample farther [m] from the nominal's prediction "
        "(default: 5 %% of the chain's length)",
    )
    g.add_argument(
        "--plausible-angle",
        metavar="RAD",
        help="pose task: refuse a measured orientation farther [rad] from the nominal's prediction "
        "(default 0.3)",
    )

    g = parser.add_argument_group("output")
    g.add_argument("--out", metavar="DIR", help="run directory to create (default: runs/<date-time>)")
    g.add_argument("--resume", metavar="DIR", help="continue the run in DIR after its last finished trial")
    g.add_argument("--config", metavar="FILE.toml", help="settings file; flags override it")

    g = parser.add_argument_group("viewer")
    g.add_argument("--viz", action="store_true", default=None, help="live MeshCat viewer on 127.0.0.1")
    g.add_argument("--viz-url", metavar="URL", help="attach to a running meshcat-server (its zmq URL)")
    g.add_argument("--no-ghost", action="store_true", default=None, help="viewer: hide the nominal model")
    g.add_argument("--html", metavar="FILE", help="write a self-contained replay of the trials")
    add_package_dir_argument(g)
    g.add_argument("--plots", metavar="DIR", help="write error and joint plots of the run")


def _flag_settings(args: argparse.Namespace) -> dict[str, Any]:
    return {key: normalise(key, getattr(args, key, None)) for key in KEYS}


def _check_output_file(flag: str, path: str) -> None:
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{flag} {p}: is a directory; give a file name")
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{flag} {p}: {parent} is not a directory")


class _Guarded:
    """An optional observer (the viewer): its first failure is reported and it is dropped."""

    def __init__(self, observer: Callable[[TrialRecord], None], name: str):
        self.observer, self.name, self.failed = observer, name, False

    def __call__(self, record: TrialRecord) -> None:
        if self.failed:
            return
        try:
            self.observer(record)
        except Exception as exc:  # noqa: BLE001 - a viewer must never stop the learning
            self.failed = True
            print(f"ilc-pin: warning: {self.name} failed ({exc}); continuing without it", file=sys.stderr)


def _open_viewer(exp: Experiment, s: dict[str, Any]):
    _require("viz", "--viz")
    from ..viz import LiveViewer

    actual, nominal = drawn_robots(exp, s["package_dir"])
    return LiveViewer(
        actual,
        exp.task,
        exp.reference,
        nominal=nominal,
        url=s["viz_url"],
        ghost=not s["no_ghost"],
        postures=exp.start[None, :],
        times=exp.times,
    )


def _require(module: str, flag: str) -> None:
    """Fail before the run (exit 2) when the optional module behind ``flag`` cannot be imported."""
    import importlib

    try:
        importlib.import_module(f"ilc_pin.{module}")
    except ImportError as exc:
        raise ConfigurationError(f"{flag} needs ilc_pin.{module}, which cannot be imported ({exc})") from None


_METRIC_NAMES = {
    "max": "max error max_j ||e(j)||",
    "eq15": "Eq. 15 norm",
    "table1": "mean L1 norm (Table 1)",
    "rms": "RMS error",
}


def _metric_unit(metric: str, task: str) -> str:
    """The unit of ``--tol`` for ``metric`` on ``task`` (the pose task's error is a twist)."""
    if task == "pose":
        return "(m and rad in one twist norm)" if metric != "eq15" else "(m^2 and rad^2, a twist's)"
    return "m^2" if metric == "eq15" else "m"


def _describe(exp: Experiment, out: Path, resuming: bool) -> None:
    nom, act = exp.nominal, exp.actual
    print(f"nominal: {nom.name} ({exp.nominal_urdf}), {nom.nq} joints, end-effector {nom.frame_name!r}")
    if exp.plant == "cmd":
        print(f"actual:  your robot, through --plant-cmd {exp.settings['plant_cmd']!r}")
    elif exp.plant == "manual":
        print("actual:  your robot, by hand (--plant manual: each trial's commands, then ilc-pin record)")
    elif exp.actual_xml is not None:
        print(f"actual:  {act.name}, the nominal worn by --wear {exp.settings['wear']}")
    elif exp.actual_urdf == exp.nominal_urdf:
        print("actual:  the nominal itself (no --actual or --wear: no modelling error to learn)")
    else:
        print(f"actual:  {act.name} ({exp.actual_urdf})")
    if exp.settings["no_limits"]:
        limits = "not enforced (--no-limits)"
    else:
        bounded = int(np.count_nonzero(np.isfinite(nom.lower) | np.isfinite(nom.upper)))
        limits = f"{bounded} of {nom.nq} joints bounded (URDF" + (
            ", --limits overrides)" if exp.settings["limits"] else ")"
        )
    print(f"limits:  {limits}; locked: {', '.join(f'{k}={v:g}' for k, v in nom.locked.items()) or 'none'}")
    if nom.off_chain:
        names = ", ".join(nom.off_chain[:6]) + (", ..." if len(nom.off_chain) > 6 else "")
        print(
            f"chain:   {nom.nq} joints move {nom.frame_name!r}; {len(nom.off_chain)} others do not and are "
            f"locked ({names})"
        )
    k = {joint: i for i, joint in enumerate(nom.joint_names)}
    unbounded = [j for j in nom.continuous if np.isinf(nom.lower[k[j]]) and np.isinf(nom.upper[k[j]])]
    if unbounded:  # a continuous joint given --limits is bounded like a revolute joint
        print(f"continuous: {', '.join(unbounded)} (unbounded angles [rad], unwrapped along samples)")
    print(f"task:    {exp.task.name}; reference: {exp.reference_label}")
    if exp.timing is not None:
        rates, scale = exp.rates, exp.settings["velocity_scale"]
        source = "URDF" + (", --velocity-limits" if exp.settings["velocity_limits"] else "")
        source += f", x {scale:g}" if scale else ""
        print(
            f"timed:   {exp.times[-1]:g} s, {len(exp.times)} samples; velocity limits [rad/s or m/s] "
            f"({source}): {rates.describe(rates.velocity)}; acceleration limits [rad/s^2 or m/s^2]: "
            f"{rates.describe(rates.acceleration)}"
        )
    print(f"start:   {exp.resolved['start_from']}: {np.round(exp.start, 4).tolist()}")
    metric = _METRIC_NAMES.get(exp.metric, exp.metric)
    law = {
        "paper": "",
        "model": "Eq. 14 on the model identified from the trials so far, ",
        "dynamic": "norm-optimal ILC on the lifted model of a servo identified from the trials (the "
        "dynamic law), ",
    }[exp.law]
    print(
        f"learn:   {law}gamma {exp.resolved['gamma']}; stop when the {metric} < {exp.tol:g} "
        f"{_metric_unit(exp.metric, exp.task.name)} or after {exp.max_trials} trials"
    )
    if exp.servo is not None:
        servo = exp.servo
        print(
            f"servo:   the actual robot's dynamics (Pinocchio ABA) under a joint servo of "
            f"{servo.bandwidth_hz:g} Hz, damping {servo.damping:g}, command delay {servo.delay:g} s, "
            "tuned on the nominal inertia"
        )
    if exp.noise:
        print(f"noise:   {exp.noise:g} [m per coordinate, rad for orientation], seed {exp.seed}")
    print(f"{'resume' if resuming else 'run dir'}: {out}", flush=True)


def _singularity_warning(exp: Experiment) -> None:
    value = conditioning(exp.task, exp.nominal, exp.start)
    if value < SINGULAR:
        print(
            f"ilc-pin: warning: the start configuration is near a singularity (smallest singular value "
            f"{value:.1e}, per unit of reach); choose another with --start",
            file=sys.stderr,
        )


def _check_outputs(exp: Experiment, settings: dict[str, Any]) -> None:
    """``--html`` and ``--plots`` can be written and their modules import, and the meshes the
    viewer and the replay draw are found (before anything runs: a missing one is refused with
    the search path)."""
    if settings["html"]:
        _check_output_file("--html", settings["html"])
        _require("viz", "--html")
    if settings["html"] or settings["viz"] or settings["viz_url"]:
        from ..viz.geometry import load_visuals

        for robot in drawn_robots(exp, settings["package_dir"]):
            if robot is not None:
                load_visuals(robot)
    if settings["plots"]:
        _require("viz.plots", "--plots")
        check_plots = Path(settings["plots"])
        if check_plots.exists() and not check_plots.is_dir():
            raise OutputError(f"--plots {check_plots}: exists and is not a directory")
        _check_output_file("--plots", str(check_plots / "x"))


def run(args: argparse.Namespace) -> int:
    flags = _flag_settings(args)
    settings = merge(load_config(args.config) if args.config else {}, flags)
    with tempfile.TemporaryDirectory(prefix="ilc-pin-") as tmp:
        session = RunSession.open(settings, tmp, resume=args.resume)
        exp = session.experiment
        _check_outputs(exp, exp.settings)
        viewer = None
        with DeferredInterrupts() as interrupts:
            try:
                if exp.settings["viz"] or exp.settings["viz_url"]:
                    viewer = _open_viewer(exp, exp.settings)
                    print(f"viewer:  {viewer.url}", flush=True)
                session.start()
                _describe(exp, session.out, resuming=session.resumed)
                _singularity_warning(exp)
                session.observers.append(
                    TrialTable(law=exp.law != "paper", measured=exp.external, forecast=exp.law == "dynamic")
                )
                if viewer is not None:
                    session.observers.append(_Guarded(viewer, "viewer"))
                for record in session.trials:  # the resumed trials, shown again (not written again)
                    for observer in session.observers:
                        observer(record)
                session.observers.append(interrupts.check)  # a signal stops the run after a saved trial
                progress = interrupts.progress(TrialProgress(first_trial=len(session.trials) + 1))
                if exp.plant == "manual" and session.stop is None:
                    from ..runs.external import print_next_step, send  # the robot's runs only

                    command = send(session)
                    print_next_step(session, command)
                    return 0
                plant, failures = None, (MeasurementError,)
                if exp.plant == "cmd":
                    from ..runs.external import CommandPlant, PlantError  # subprocess: the robot's runs only

                    failures = (PlantError, MeasurementError)
                    plant = CommandPlant(
                        session,
                        exp.settings["plant_cmd"],
                        exp.settings["plant_timeout"],
                        check=interrupts.check,
                    )
                try:
                    interrupts.check()
                    result = session.run(plant, progress=progress)
                except failures as exc:
                    session.start().mark("plant_failed", str(exc))
                    refused = isinstance(exc, MeasurementError)
                    what = "refused the measurement" if refused else "the plant failed"
                    print(f"ilc-pin: {what}: {exc}", file=sys.stderr)
                    print(
                        f"ilc-pin: {len(session.trials)} finished trials kept in {session.out}; retry with: "
                        f"ilc-pin run --resume {session.out}",
                        file=sys.stderr,
                    )
                    return 2 if refused else 1
                except KeyboardInterrupt:
                    done = session.interrupted()
                    print(
                        f"ilc-pin: stopped; {done} finished trials kept in {session.out}; continue with: "
                        f"ilc-pin run --resume {session.out}",
                        file=sys.stderr,
                    )
                    raise
            finally:
                if viewer is not None:
                    viewer.close()
        _extras(exp, exp.settings, result.trials)
    print(f"{result.status}: {result.reason}; limit violations: {result.violations}")
    if result.trials:
        size = f"({len(exp.reference)} samples x {exp.nominal.nq} joints)"
        if result.converged:
            print(f"learnt joint trajectory: {session.out / THETA_FILE} {size}")
        else:
            print(f"last trial's joints (not converged): {session.out / UNCONVERGED_FILE} {size}")
    if not result.converged:
        print(f"not converged ({result.status}): {result.reason}", file=sys.stderr)
    return 0 if result.converged else 1


def _extras(exp: Experiment, s: dict[str, Any], trials: list[TrialRecord]) -> None:
    if s["html"] and trials:
        from ..viz import write_replay_html

        actual, nominal = drawn_robots(exp, s["package_dir"])
        path = write_replay_html(
            Path(s["html"]), actual, exp.task, exp.reference, trials, nominal=nominal, times=exp.times
        )
        print(f"replay:  {path} (open {path.resolve().as_uri()})")
    if s["plots"] and trials:
        from ..viz.plots import write_run_plots

        paths = write_run_plots(Path(s["plots"]), trials, exp.reference, exp.task, exp.actual, exp.timing)
        print(f"plots:   {', '.join(str(p) for p in paths)}")
