"""A robot outside the process: each trial's joints go out as a file, its measurement comes back
as a file (:mod:`ilc_pin.runs.measurements`).

Two ways, one code path (the same files, the same checks, the same records):

* :class:`CommandPlant` (``--plant-cmd CMD``): for trial ``k`` it writes
  ``RUN/commands/trial_k.csv``, runs ``CMD`` through the shell with ``{command}`` and
  ``{measured}`` replaced by the quoted paths of that file and of the file ``CMD`` must write,
  waits for it (``timeout``), checks the measurement and returns it;
* by hand (``--plant manual``, then ``ilc-pin record``): :func:`send` writes the pending command
  and ends the process; :func:`receive`, hours later, checks the measurement file against the
  pending command and records the trial.

A failing command (non-zero exit, timeout, no file) raises :class:`PlantError`; a measurement
that cannot be recorded raises :class:`~ilc_pin.runs.measurements.MeasurementError` (a refused
file of ``--plant-cmd`` is kept as ``RUN/measured/trial_NNNN.refused.csv`` for a look). Either
way nothing of that trial is recorded (the finished trials are kept; the trial is tried again).
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..calibration import chain_parameters
from ..errors import IlcPinError
from ..files import sha256_hex
from ..ilc import TrialRecord
from .measurements import (
    PLAUSIBLE_ANGLE,
    Measurement,
    MeasurementError,
    read_bytes,
    read_command,
    read_measurement,
)

if TYPE_CHECKING:
    from .session import RunSession

__all__ = [
    "CommandPlant",
    "PlantError",
    "chain_length",
    "check_measurement",
    "plausible_angle",
    "plausible_distance",
    "print_next_step",
    "receive",
    "send",
]


class PlantError(IlcPinError):
    """The external plant failed to execute or measure a trial."""


def chain_length(robot) -> float:
    """The sum of the joint-origin distances along the tool's chain [m] (the arm's size)."""
    origins: dict[str, np.ndarray] = {}
    for param in chain_parameters(robot):
        if param.kind != "zero":
            origins.setdefault(param.joint, np.zeros(3))["xyz".index(param.kind)] = param.nominal
    return float(sum(np.linalg.norm(v) for v in origins.values()))


def plausible_distance(session) -> float:
    """``--plausible`` [m]: given, or 5 % of the chain's length."""
    given = session.experiment.settings.get("plausible")
    return float(given) if given is not None else 0.05 * chain_length(session.experiment.nominal)


def plausible_angle(session) -> float:
    """``--plausible-angle`` [rad]: given, or :data:`~ilc_pin.runs.measurements.PLAUSIBLE_ANGLE`."""
    given = session.experiment.settings.get("plausible_angle")
    return float(given) if given is not None else PLAUSIBLE_ANGLE


def check_measurement(session, path: str | Path, theta: np.ndarray, trial: int) -> Measurement:
    """The measurement file ``path`` of ``trial`` (commanded joints ``theta``), checked against
    the task, the command's sample count, the nominal model's prediction (position and, for a
    pose task, orientation), the reference's times and the earlier trials' measurement files;
    trial 1's also against the reference (:func:`check_first_trial`)."""
    exp = session.experiment
    predicted = np.array([exp.task.measure(exp.nominal, q) for q in theta])
    directory = session.directory or session.stored_directory  # read only: nothing written yet
    earlier = {k: sha for k, sha in directory.measurement_hashes().items() if k < trial} if directory else {}
    plausible = plausible_distance(session)
    checked = read_measurement(
        path, exp.task, len(theta), predicted=predicted, plausible=plausible, reference_t=exp.times,
        earlier=earlier, plausible_angle=plausible_angle(session),
    )  # fmt: skip
    if trial == 1:
        check_first_trial(path, checked.y, exp.reference, predicted, plausible)
    return checked


def check_first_trial(
    path: str | Path, y: np.ndarray, reference: np.ndarray, predicted: np.ndarray, plausible: float
) -> None:
    """Refuse a first trial whose tool positions ``y`` (N, size; NaN rows not measured) lie, in
    the rms over the samples the nominal model reaches (``predicted`` within 1e-6 m of
    ``reference``), farther than ``plausible`` [m] from the reference at their own samples: before
    any learning the error is the robot's wear, which ``plausible`` bounds. An untimed trial
    passes whenever each sample passed the check against its prediction; a timed one may lag its
    commands along the path (that check allows it), but not by more than the wear in rms: a
    measurement of another trajectory, or on another clock. Measured: the Panda's 10 cm circle in
    0.5 s on a 5 Hz servo with a 10 ms delay lags by 23.1 mm rms (40.2 mm at most), against its
    71.1 mm."""
    cols = slice(0, min(3, y.shape[1]))
    reached = np.linalg.norm(predicted[:, cols] - reference[:, cols], axis=1) <= 1e-6
    use = reached & ~np.isnan(y).any(axis=1)
    if not use.any():
        return
    rms = float(np.sqrt(np.mean(np.sum((y[use, cols] - reference[use, cols]) ** 2, axis=1))))
    if rms > plausible:
        raise MeasurementError(
            path,
            f"the first trial's tool positions are {1e3 * rms:.1f} mm rms from the reference (at the "
            f"{int(use.sum())} samples the nominal model reaches), far above the plausible wear "
            f"({1e3 * plausible:.1f} mm, --plausible): the measurement of another trajectory, or its t on "
            "another clock?",
        )


class CommandPlant:
    """``--plant-cmd``: a shell command executes each trial and measures it.

    Args:
        session: the :class:`~ilc_pin.runs.session.RunSession` (its directory gets the files).
        template: the command, with ``{command}`` and ``{measured}`` placeholders.
        timeout: the longest a trial may take [s] (``None``: no limit).
        check: called every :attr:`POLL` seconds while the command runs; when it raises (a
            Ctrl-C or ``kill`` recorded by :class:`~ilc_pin.runs.interrupts.DeferredInterrupts`)
            the command is stopped (SIGTERM to its process group, SIGKILL after
            :attr:`GRACE` seconds) and the exception goes on: nothing of that trial is recorded.
    """

    POLL = 0.1  # [s]
    GRACE = 5.0  # [s] between SIGTERM and SIGKILL: a robot's driver may need to stop the arm

    def __init__(
        self,
        session: RunSession,
        template: str,
        timeout: float | None = None,
        check: Callable[[], None] | None = None,
    ):
        if "{command}" not in template or "{measured}" not in template:
            raise IlcPinError(
                f"--plant-cmd {template!r}: give both {{command}} (the joints to execute) and {{measured}} "
                "(the file to write)"
            )
        self.session, self.template, self.timeout, self.check = session, template, timeout, check

    def execute(self, theta: np.ndarray) -> np.ndarray:
        session = self.session
        trial = len(session.trials) + 1
        command = session.start().write_command(trial, theta, session.experiment.times)
        with tempfile.TemporaryDirectory(prefix="ilc-pin-measured-") as tmp:
            measured = Path(tmp) / f"trial_{trial:04d}.csv"
            line = self.template.replace("{command}", shlex.quote(str(command))).replace(
                "{measured}", shlex.quote(str(measured))
            )
            self._call(line, trial)
            if not measured.is_file():
                raise PlantError(
                    f"trial {trial}: --plant-cmd wrote no measurement file ({{measured}} = {measured})"
                )
            try:
                checked = check_measurement(session, measured, theta, trial)
            except MeasurementError as exc:  # kept for a look: the temporary directory goes
                kept = session.start().keep_refused(trial, measured.read_bytes())
                raise exc.at(kept) from None
        session.start().store_measurement(trial, checked.data)
        return checked.y

    def _call(self, line: str, trial: int) -> None:
        proc = subprocess.Popen(
            line, shell=True, stdin=subprocess.DEVNULL, stdout=_stderr_fd(), stderr=subprocess.PIPE,
            start_new_session=True,  # its own process group: a timeout or Ctrl-C stops all of it
        )  # fmt: skip
        deadline = None if self.timeout is None else time.monotonic() + self.timeout
        try:
            while True:
                try:
                    _, err = proc.communicate(timeout=self.POLL)
                    break
                except subprocess.TimeoutExpired:
                    if self.check is not None:
                        self.check()
                    if deadline is not None and time.monotonic() > deadline:
                        raise PlantError(
                            f"trial {trial}: --plant-cmd did not finish within {self.timeout:g} s"
                        ) from None
        except BaseException:  # a timeout, Ctrl-C, kill: the command goes too
            self._stop(proc)
            raise
        if proc.returncode != 0:
            last = next((ln for ln in reversed(err.decode(errors="replace").splitlines()) if ln.strip()), "")
            raise PlantError(
                f"trial {trial}: --plant-cmd exited with code {proc.returncode}"
                + (f": {last.strip()}" if last else "")
            )

    def _stop(self, proc: subprocess.Popen) -> None:
        for signum, wait in ((signal.SIGTERM, self.GRACE), (signal.SIGKILL, None)):
            try:
                os.killpg(proc.pid, signum)
            except (ProcessLookupError, PermissionError):
                pass
            try:
                proc.communicate(timeout=wait)
                return
            except subprocess.TimeoutExpired:
                continue


def _stderr_fd() -> int:
    """Where the command's own output goes: ilc-pin's stderr (the table on stdout stays clean)."""
    try:
        return sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stream without a descriptor
        return subprocess.DEVNULL


def send(session) -> Path:
    """Plan the next trial and write its command file (the pending trial); returns the file."""
    theta = session.plan()
    return session.start(mark_resumed=False).write_command(
        len(session.trials) + 1, theta, session.experiment.times
    )


def print_next_step(session, command: Path, stream=None) -> None:
    """Say which file the robot executes and how to record what it measured."""
    stream = stream or sys.stdout
    exp = session.experiment
    columns = ",".join(exp.task.columns)
    timed = exp.times is not None
    when = f" over {exp.times[-1]:g} s: t [s], then" if timed else " x"
    print(
        f"trial {len(session.trials) + 1}: the robot executes {command} ({len(exp.reference)} samples{when} "
        f"{exp.nominal.nq} joints: {', '.join(exp.nominal.joint_names)} [rad or m])",
        file=stream,
    )
    print(
        f"then record what the tracker measured: ilc-pin record {session.out} MEASURED.csv  "
        f"(columns {'t [s] on the robot clock, ' if timed else ''}{columns} [m], the tool frame "
        f"{exp.nominal.frame_name!r} in the robot's base frame; an empty row: not measured)",
        file=stream,
        flush=True,
    )


def receive(session, measured: str | Path) -> TrialRecord:
    """Record the pending trial with the measurement file ``measured`` (checked first: nothing is
    written when it cannot be recorded). The commands recorded are the pending file's, which must
    be the bytes ilc-pin wrote (their SHA-256, recorded in run.json when the file was written):
    the trial is re-planned here for its IK statuses (the same plan in every process that runs
    the same kernels, :mod:`ilc_pin.ik.qp`), never compared number by number with the file."""
    directory = session.stored_directory
    pending = directory.pending if directory is not None else None
    trial = len(session.trials) + 1
    if not pending or pending.get("trial") != trial:
        raise IlcPinError(
            f"{session.out}: no trial is waiting for a measurement"
            + (f" (the pending one is trial {pending.get('trial')})" if pending else "")
            + "; start one with ilc-pin run --resume ... --plant manual"
        )
    exp = session.experiment
    command = session.out / pending["command"]
    if sha256_hex(read_bytes(command)) != pending.get("sha256"):
        raise IlcPinError(
            f"{command}: not the command ilc-pin wrote for trial {trial} (its SHA-256 is not the one "
            f"run.json recorded: the file was changed); ilc-pin run --resume {session.out} --plant manual "
            "writes it again"
        )
    commanded = read_command(command, exp.nominal.joint_names, exp.times is not None)
    session.plan()
    checked = check_measurement(session, measured, commanded, trial)
    session.start(mark_resumed=False).store_measurement(trial, checked.data)  # first: kept if killed
    return session.record(checked.y, commanded=commanded)
