"""A learning run as a library object: created or resumed from its run directory, advanced one
trial at a time by any plant, every trial saved as it completes.

::

    session = RunSession.open(settings, workdir)          # validates everything, writes nothing
    session.start()                                       # the run directory exists from here on
    while session.stop is None:
        theta = session.plan()                            # (N, nq) joints of the next trial
        session.record(plant.execute(theta))              # trial file, CSV and run.json, atomically
    result = session.finish()

or ``session.run(plant)`` for that loop. ``RunSession.open(settings, workdir, resume=DIR)``
continues a stored run: its settings are the stored ones under the given ones, and it refuses
(:class:`~ilc_pin.errors.ConfigurationError`) when anything that shapes the trials differs
(:attr:`Experiment.identity <ilc_pin.runs.experiment.Experiment.identity>`). ``--max-trials``,
``--tol`` and ``--metric`` may change; the stored trials are then judged by the new metric.
The command line (``ilc-pin run``) adds printing, the viewer, signals and exit codes.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError
from ..files import to_jsonable
from ..ik import IKSolver
from ..ilc import ILCResult, Learner, TrialRecord
from ..plant import KinematicPlant, NoisyPlant, Plant
from ..robot import Robot
from .directory import (
    ACTUAL_FILE,
    REFERENCE_FILE,
    RunDirectory,
    check_writable,
    package_versions,
)
from .experiment import Experiment, build_experiment
from .reach import check_reachable
from .settings import KEYS, merge, normalise
from .timed import check_fast_enough, reference_text

__all__ = ["PER_INVOCATION", "RunSession", "default_out"]

PER_INVOCATION = ("out", "viz", "viz_url", "no_ghost", "html", "plots", "package_dir")
"""Settings that belong to one invocation: not taken over from run.json on resume."""


def default_out() -> Path:
    """``runs/<date-time>`` under the working directory (``-2``, ``-3``, ... when taken)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / stamp
    out, k = base, 2
    while out.exists():
        out, k = base.with_name(f"{stamp}-{k}"), k + 1
    return out.absolute()


def _robot_entry(robot: Robot, urdf: Path, sha: str) -> dict[str, Any]:
    return {
        "name": robot.name,
        "urdf": str(urdf),
        "sha256": sha,
        "package_dirs": list(robot.package_dirs),
        "joints": robot.joint_names,
        "ee": robot.frame_name,
        "lock": dict(robot.locked),
        "lower": robot.lower,
        "upper": robot.upper,
    }


def _manifest(exp: Experiment, out: Path) -> dict[str, Any]:
    """run.json's contents for ``exp`` in the directory ``out`` (without status and trials)."""
    identity = exp.identity
    actual_urdf = out / ACTUAL_FILE if exp.actual_xml is not None else exp.actual_urdf
    settings = {k: v for k, v in exp.settings.items() if k not in PER_INVOCATION[1:]}
    settings["out"] = str(out)
    return to_jsonable(
        {
            "settings": settings,
            "resolved": exp.resolved,
            "identity": identity,
            "robots": {
                "nominal": _robot_entry(exp.nominal, exp.nominal_urdf, identity["nominal_sha256"]),
                "actual": _robot_entry(exp.actual, actual_urdf, identity["actual_sha256"]),
            },
            "reference": {
                "label": exp.reference_label,
                "task": exp.task.name,
                "columns": list(exp.task.columns),
                "samples": len(exp.reference),
                "file": REFERENCE_FILE,
                "sha256": identity["reference_sha256"],
            },
            "versions": package_versions(),
        }
    )


def _short(value: Any, width: int = 60) -> str:
    text = str(value)
    return text if len(text) <= width else text[:width] + "..."


def _differences(stored: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    out = []
    for key in sorted(set(stored) | set(now)):
        a, b = stored.get(key), now.get(key)
        if a != b:
            out.append(f"{key}: stored {_short(a)}, now {_short(b)}")
    return out


def _resumed_history(directory: RunDirectory, exp: Experiment) -> list[TrialRecord]:
    """The stored trials, checked against ``exp`` (identity, shapes) and judged by its metric."""
    diff = _differences(directory.manifest.get("identity", {}), exp.identity)
    if diff:
        raise ConfigurationError(
            f"--resume {directory.path}: settings differ from the stored run ({'; '.join(diff)})"
        )
    history = directory.trials()
    n, nq = len(exp.reference), exp.nominal.nq
    for t in history:
        if t.theta.shape != (n, nq) or t.y_des.shape != (n, exp.task.size):
            raise ConfigurationError(
                f"--resume {directory.path}: trial {t.index} does not fit this run's shapes"
            )
        if exp.metric not in t.norms:
            raise ConfigurationError(f"--resume {directory.path}: trial {t.index} has no {exp.metric} norm")
        t.norms["metric"] = t.norms[exp.metric]  # the metric may differ from the stored run's
    return history


class RunSession:
    """A learning run and its run directory (see the module docstring).

    Attributes:
        experiment: the validated settings, robots, task and reference.
        out: the run directory's path.
        resumed: whether the session continues a stored run.
        learner: the learning loop (:class:`~ilc_pin.ilc.Learner`) on the nominal model's IK.
        observers: called with each recorded trial after it is saved (a table, a viewer).
        directory: the :class:`~ilc_pin.runs.directory.RunDirectory`, once :meth:`start` ran.
    """

    def __init__(
        self, experiment: Experiment, out: Path, history: list[TrialRecord], stored: RunDirectory | None
    ):
        exp = experiment
        self.experiment, self.out, self.resumed = exp, out, stored is not None
        self.directory: RunDirectory | None = None
        self._stored = stored
        self.learner = Learner(
            IKSolver(exp.nominal, exp.task, theta_rest=exp.start), exp.reference, exp.gain,
            tol=exp.tol, max_trials=exp.max_trials, metric=exp.metric, theta0=exp.start, history=history,
            law=exp.law, noisy=exp.noisy, timing=exp.timing, max_step=exp.max_step, stop_held=True,
        )  # fmt: skip
        self.observers: list[Callable[[TrialRecord], None]] = []

    @classmethod
    def open(cls, settings: Mapping[str, Any], workdir: str | Path, *, resume: str | Path | None = None):
        """Validate ``settings`` (the keys of :data:`~ilc_pin.runs.settings.KEYS` with the values a
        TOML file or the flags would give, e.g. ``{"nominal": "arm.urdf", "wear": "--scale
        j3=1.02", "max_trials": 8}``; on resume, over the stored run's) into an
        :class:`~ilc_pin.runs.experiment.Experiment`, and check the output directory, or the
        stored trials when resuming. Writes nothing but the worn URDF of a ``wear`` setting, into
        ``workdir`` (a temporary folder the caller owns)."""
        settings = {key: normalise(key, value) for key, value in settings.items()}
        if resume is None:
            exp = build_experiment(merge(settings), Path(workdir))
            out = check_writable(exp.settings["out"]) if exp.settings["out"] else default_out()
            session = cls(exp, out, [], None)
            check_reachable(exp, session.learner)  # trial 1 planned here, kept for the run
            if exp.timing is not None:
                check_fast_enough(exp, session.learner)
            return session
        if settings.get("out"):
            raise ConfigurationError("--resume continues in its own directory; drop --out")
        stored = RunDirectory.open(resume)
        kept = {
            k: v
            for k, v in stored.manifest.get("settings", {}).items()
            if k in KEYS and k not in PER_INVOCATION
        }
        exp = build_experiment(merge(kept, settings), Path(workdir))
        return cls(exp, stored.path, _resumed_history(stored, exp), stored)

    # ------------------------------------------------------------------ state
    @property
    def trials(self) -> list[TrialRecord]:
        """Every recorded trial, resumed ones first."""
        return self.learner.trials

    @property
    def stop(self) -> tuple[str, str] | None:
        """``(status, reason)`` once the learning must stop, else ``None``."""
        return self.learner.stop

    # ------------------------------------------------------------------ writing
    @property
    def stored_directory(self) -> RunDirectory | None:
        """The stored run's directory when resuming (read it; :meth:`start` before writing)."""
        return self._stored

    def start(self, mark_resumed: bool = True) -> RunDirectory:
        """Create the run directory (run.json, reference.csv, actual.urdf of a worn twin), or,
        resuming, remove what a killed process left half-written and catch run.json and the
        learnt CSV up with the trial files (and, with ``mark_resumed``, note the resumption: not
        for ``ilc-pin record``, which continues the run by design)."""
        if self.directory is not None:
            return self.directory
        exp = self.experiment
        manifest = _manifest(exp, self.out)
        if self._stored is None:
            files = {REFERENCE_FILE: reference_text(exp).encode()}
            if exp.actual_xml is not None:
                files[ACTUAL_FILE] = exp.actual_xml
            self.directory = RunDirectory.create(self.out, manifest, files)
        else:
            directory = self._stored
            directory.manifest.update({k: manifest[k] for k in ("settings", "resolved", "versions")})
            if mark_resumed:
                resumed = list(directory.manifest.get("resumed", []))
                resumed.append(_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
                directory.manifest["resumed"] = resumed
            directory.resume(self.trials)
            self.directory = directory
        return self.directory

    def plan(self, progress: Callable[[int, int], None] | None = None) -> np.ndarray:
        """The joints of the next trial (N, nq) [rad or m], inside the IK model's bounds."""
        return self.learner.plan(progress)

    def record(self, measured: np.ndarray, commanded: np.ndarray | None = None) -> TrialRecord:
        """Learn from the measured tool samples of the planned trial (N, size; NaN rows: not
        measured); the trial is saved (atomically) before the observers see it. ``commanded``:
        the joints the robot executed, when they came back from a file (within 1e-9 of the plan)."""
        directory = self.start(mark_resumed=False)
        if commanded is not None:
            self.learner.replace_planned(commanded)
        record = self.learner.learn(measured)
        directory(record)
        for observer in self.observers:
            observer(record)
        return record

    def step(self, plant: Plant | None = None, progress=None) -> TrialRecord:
        """One trial on ``plant`` (default: the experiment's actual robot, simulated)."""
        plant = plant if plant is not None else self.simulated_plant()
        return self.record(plant.execute(self.plan(progress)))

    def run(self, plant: Plant | None = None, progress=None) -> ILCResult:
        """Trials until the learning stops; the directory records the outcome (:meth:`finish`)."""
        plant = plant if plant is not None else self.simulated_plant()
        self.start()
        while self.stop is None:
            self.step(plant, progress)
        return self.finish()

    def simulated_plant(self) -> Plant:
        """The experiment's actual (worn) robot as a simulated plant (its kinematics, or with
        ``servo`` its dynamics under the joint servo: :class:`~ilc_pin.dynamics.ServoPlant`), with
        the ``noise`` setting's measurement noise (seeded per trial: a resumed run measures what an
        uninterrupted one would have)."""
        exp = self.experiment
        if exp.servo is not None:  # the actual URDF's dynamics under the joint servo, on its clock
            from ..dynamics import ServoPlant  # imported by the runs that simulate a servo

            plant = ServoPlant(exp.nominal, exp.actual, exp.task, exp.times, exp.servo)
        else:
            plant = KinematicPlant(exp.actual, exp.task)
        if exp.noise:
            return NoisyPlant(plant, exp.task, exp.noise, exp.seed, first_trial=len(self.trials) + 1)
        return plant

    def finish(self) -> ILCResult:
        """The result, with its status written to run.json."""
        result = self.learner.result()
        self.start().finish(result)
        return result

    def interrupted(self) -> int:
        """Mark the run interrupted (resumable); returns the number of finished trials kept."""
        return self.start().interrupted()
