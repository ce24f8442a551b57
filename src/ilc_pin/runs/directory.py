"""The run directory of ``ilc-pin run``: everything a run did, written as it happens.

Layout::

    DIR/run.json             settings, robots (URDF paths + SHA-256), reference, package
                             versions, status ("running", "interrupted", "converged",
                             "trial_cap", "diverged", "plateau", "underactuated"), reason,
                             per-trial summary, the pending trial of an external robot
    DIR/trials/trial_0001.json  one small file per completed trial: index, gamma, norms, IK
                             status counts, largest IK residual, active bounds, violations,
                             unmeasured samples, law, model; the name, SHA-256 and shapes of
    DIR/trials/trial_0001.npz   its arrays (``np.load``): y_des, theta, y, e (NaN rows: samples
                             not measured), active_mask (bool) - float64, uncompressed
    DIR/theta_learnt.csv     the learnt joint trajectory (the last trial's theta) of a run that
                             converged, header = joint names, one sample per row [rad or m]
    DIR/theta_not_converged.csv  the same, while the run goes on and when it stopped without
                             converging (never both files: the name says which it is)
    DIR/reference.csv        the reference samples, header = task columns
    DIR/actual.urdf          the worn robot, when it was made with --wear
    DIR/commands/trial_0001.csv  (a robot outside: --plant-cmd, --plant manual) the joints it
                             executes, header = joint names, one row per sample [rad or m]
    DIR/measured/trial_0001.csv  what it measured for that trial, kept as it came
                             (``trial_0001.refused.csv``: a --plant-cmd file that was refused)

Every file is written atomically (:mod:`ilc_pin.files`): a file is either complete or absent,
so a run killed at any moment keeps every trial that finished, and :meth:`RunDirectory.trials`
reads them back into :class:`~ilc_pin.ilc.TrialRecord` s for ``--resume``. A trial is written
npz first, then its JSON: the JSON is the commit point, and a trial counts only when its JSON
is there and its npz has the SHA-256 the JSON records (else :meth:`RunDirectory.trials` reports
the trial file as damaged). The trial files are the truth: a kill between a trial's writes can
leave an npz without its JSON, run.json and theta_not_converged.csv one trial behind and a temporary
``.NAME.XXXXXXXX.tmp`` file; :meth:`RunDirectory.resume` and :meth:`RunDirectory.interrupted`
bring both back in line and remove such npz files and temporaries. The arrays are stored in
binary (``.npy`` inside the npz), so a reloaded trial is bit-identical; the JSON's floats by
Python's shortest round-trip representation, non-finite ones (the NaN gain of trial 1, a
diverged norm) as ``null``. Why npz: numpy's own format (no further dependency, read by
``np.load``), written and read at memory speed: a trial of 6100 samples takes about 4 ms to
write where its arrays as JSON text took 0.2 s (``scripts/bench_records.py``). Run directories
written before (every array inside ``trial_NNNN.json``, no ``"arrays"`` key) are still read.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import re
import shutil
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError, OutputError
from ..files import (
    ensure_dir,
    sha256_hex,
    temporary_target,
    to_jsonable,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)
from ..ilc import ILCResult, TrialRecord
from .versions import package_versions

__all__ = [
    "ACTUAL_FILE",
    "ARRAYS",
    "FORMAT",
    "REFERENCE_FILE",
    "RUN_FILE",
    "RunDirectory",
    "THETA_FILE",
    "UNCONVERGED_FILE",
    "check_writable",
    "csv_text",
    "package_versions",
    "read_trial",
    "sha256_bytes",
    "sha256_file",
    "trial_arrays",
    "trial_from_json",
    "trial_summary",
    "trial_to_json",
    "write_trial",
]

FORMAT = "ilc-pin run v1"
RUN_FILE = "run.json"
TRIALS = "trials"
THETA_FILE = "theta_learnt.csv"
UNCONVERGED_FILE = "theta_not_converged.csv"  # the last trial's joints until the run converges
COMMANDS = "commands"  # commands/trial_NNNN.csv: the joints a robot executes (external plants)
MEASURED = "measured"  # measured/trial_NNNN.csv: what it measured, kept as it came
REFERENCE_FILE = "reference.csv"
ACTUAL_FILE = "actual.urdf"
_OWN_FILES = frozenset({RUN_FILE, THETA_FILE, UNCONVERGED_FILE, REFERENCE_FILE, ACTUAL_FILE})
_TRIAL_NAME = re.compile(r"trial_\d{4,}\.json")
_ARRAYS_NAME = re.compile(r"trial_\d{4,}\.npz")
ARRAYS = ("y_des", "theta", "y", "e", "active_mask")
"""The arrays of a trial, in its ``trial_NNNN.npz``: float64, ``active_mask`` bool."""


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return sha256_hex(Path(path).read_bytes())


sha256_bytes = sha256_hex  # the run directory's name for it (hex SHA-256 of bytes)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def csv_text(columns: Sequence[str], rows: np.ndarray) -> str:
    """A header row and one row per sample, floats in shortest round-trip form."""
    lines = [",".join(columns)]
    lines += [",".join(map(repr, row)) for row in np.atleast_2d(np.asarray(rows, dtype=float)).tolist()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- trials
def _scalars(record: TrialRecord) -> dict[str, Any]:
    """Every field of a trial but its arrays."""
    return {
        "index": record.index,
        "gamma": record.gamma,
        "norms": record.norms,
        "ik_status": record.ik_status,
        "ik_residual_max": record.ik_residual_max,
        "active_bounds": record.active_bounds,
        "violations": record.violations,
        "unmeasured": record.unmeasured,
        "law": record.law,
        "model": record.model,
        **({"forecast": record.forecast} if record.forecast is not None else {}),
    }


def trial_summary(record: TrialRecord, arrays: bytes) -> dict[str, Any]:
    """A trial's JSON file: every field but the arrays, and the name, SHA-256 and shapes of the
    npz ``arrays`` (:func:`trial_arrays`) that holds them."""
    return {
        **_scalars(record),
        "arrays": _arrays_name(record.index),
        "arrays_sha256": sha256_bytes(arrays),
        "shapes": {name: list(np.shape(getattr(record, name))) for name in ARRAYS},
    }


def trial_arrays(record: TrialRecord) -> bytes:
    """The npz file of a trial's :data:`ARRAYS` (``np.savez``, uncompressed)."""
    out = io.BytesIO()
    arrays = {name: np.asarray(getattr(record, name), dtype=float) for name in ARRAYS[:-1]}
    np.savez(out, **arrays, active_mask=np.asarray(record.active_mask, dtype=bool))
    return out.getvalue()


def write_trial(folder: str | Path, record: TrialRecord) -> Path:
    """Write ``trial_NNNN.npz`` then ``trial_NNNN.json`` (the commit point) into ``folder``, each
    atomically; returns the JSON file."""
    folder = Path(folder)
    arrays = trial_arrays(record)
    write_bytes_atomic(folder / _arrays_name(record.index), arrays)
    return write_json_atomic(folder / _trial_name(record.index), trial_summary(record, arrays))


def read_trial(file: str | Path) -> TrialRecord:
    """A trial file and its npz (:func:`write_trial`), or a trial file written before the npz
    (:func:`trial_to_json`); ``OSError``/``ValueError``/``KeyError``/``TypeError`` when either is
    missing, malformed or the npz is not the one the JSON records (SHA-256, shapes)."""
    file = Path(file)
    obj = json.loads(file.read_text())
    if not isinstance(obj, dict):
        raise TypeError("not a JSON object")
    if "arrays" not in obj:  # written before trial_NNNN.npz: the arrays are in the JSON
        return trial_from_json(obj)
    name = obj["arrays"]
    if name != file.with_suffix(".npz").name:
        raise ValueError(f"its arrays file is {name!r}, not {file.with_suffix('.npz').name}")
    try:
        data = (file.parent / name).read_bytes()
    except FileNotFoundError:
        raise ValueError(f"its arrays file {name} is missing") from None
    if sha256_bytes(data) != obj["arrays_sha256"]:
        raise ValueError(f"{name} is not the file it records (SHA-256 differs)")
    try:
        if not data.startswith(b"PK\x03\x04"):  # np.load would try it as an .npy or a pickle
            raise zipfile.BadZipFile("no zip header")
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in ARRAYS}
    except (zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{name} is not an npz file ({exc})") from None
    for key, value in arrays.items():
        if list(value.shape) != list(obj["shapes"][key]):
            raise ValueError(f"{name}: {key} has shape {value.shape}, not {obj['shapes'][key]}")
    return trial_from_json({**obj, **arrays})


def trial_to_json(record: TrialRecord) -> dict[str, Any]:
    """A trial as one JSON-able dict, arrays as nested lists: the trial file written before
    :func:`write_trial` (still read by :func:`read_trial`)."""
    return {**_scalars(record), **{name: getattr(record, name) for name in ARRAYS}}


def _floats(value: Any) -> np.ndarray:
    """Nested lists with ``None`` for non-finite numbers -> float array with NaN."""
    return np.array(value if not isinstance(value, list) else _none_to_nan(value), dtype=float)


def _none_to_nan(value: Any) -> Any:
    if isinstance(value, list):
        return [_none_to_nan(v) for v in value]
    return float("nan") if value is None else value


def trial_from_json(obj: Mapping[str, Any]) -> TrialRecord:
    """Inverse of :func:`trial_to_json` (the arrays as nested lists or numpy arrays);
    ``ValueError``/``KeyError``/``TypeError`` when malformed."""
    theta = _floats(obj["theta"])
    y = _floats(obj["y"])
    record = TrialRecord(
        index=int(obj["index"]),
        gamma=np.atleast_1d(_floats(obj["gamma"])),
        y_des=_floats(obj["y_des"]),
        theta=theta,
        y=y,
        e=_floats(obj["e"]),
        norms={k: float("nan") if v is None else float(v) for k, v in obj["norms"].items()},
        ik_status={str(k): int(v) for k, v in obj["ik_status"].items()},
        ik_residual_max=float("nan") if obj["ik_residual_max"] is None else float(obj["ik_residual_max"]),
        active_bounds=int(obj["active_bounds"]),
        active_mask=np.array(obj["active_mask"], dtype=bool).reshape(theta.shape),
        violations=int(obj["violations"]),
        law=str(obj.get("law", "paper")),  # files written before the laws: Eq. 14
        model={str(k): float(v) for k, v in obj["model"].items()} if obj.get("model") else None,
        unmeasured=int(np.count_nonzero(np.isnan(y).any(axis=1))) if y.ndim == 2 else 0,  # NaN rows
        forecast=dict(obj["forecast"]) if obj.get("forecast") else None,
    )
    n = len(theta)
    if theta.ndim != 2 or len(record.y_des) != n or len(record.y) != n or len(record.e) != n:
        raise ValueError("arrays of different lengths")
    return record


# ---------------------------------------------------------------------------- the directory
def check_writable(path: str | Path) -> Path:
    """Check, without creating anything, that a run directory can be made at ``path``.

    Raises:
        OutputError: ``path`` is a file, already holds a run, or its nearest existing parent is
            not a writable folder.
    """
    import os

    path = Path(path).absolute()
    if path.exists():
        if not path.is_dir():
            raise OutputError(f"output {path} exists and is not a directory")
        if (path / RUN_FILE).exists() or (path / TRIALS).exists():
            raise OutputError(
                f"output directory {path} already holds a run; continue it with --resume {path}"
            )
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f"output directory {path} is not writable")
        return path
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"cannot create output directory {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot create output directory {path}: {parent} is not writable")
    return path


class RunDirectory:
    """A run directory; also the observer that saves each trial as it completes.

    Create one with :meth:`create` (a new run: the folder is made only then) or :meth:`open`
    (``--resume``). Calling the instance with a :class:`TrialRecord` writes the trial file, the
    last trial's joints (``theta_not_converged.csv``, until :meth:`finish` names them
    ``theta_learnt.csv`` for a converged run) and the updated run.json, in that order, each
    atomically (the trial file: its npz, then its JSON).
    """

    def __init__(self, path: Path, manifest: dict[str, Any]):
        self.path = path
        self.manifest = manifest

    # -------------------------------------------------------------- construction
    @classmethod
    def create(
        cls, path: str | Path, manifest: Mapping[str, Any], files: Mapping[str, bytes] | None = None
    ) -> RunDirectory:
        """Make the folder, write ``files`` (name -> bytes) and then run.json (status running).

        The manifest needs ``robots.nominal.joints`` (the CSV header). When writing fails, a
        folder this call created is removed again.
        """
        path = check_writable(path)
        existed = path.exists()
        ensure_dir(path)
        try:
            ensure_dir(path / TRIALS)
            for name, data in (files or {}).items():
                write_bytes_atomic(path / name, data)
            run = cls(path, {"format": FORMAT, **manifest, "status": "running", "reason": ""})
            run.manifest.setdefault("created", _now())
            run.manifest["trials"] = []
            run._write_manifest()
        except BaseException:
            if not existed:
                shutil.rmtree(path, ignore_errors=True)
            raise
        return run

    @classmethod
    def open(cls, path: str | Path) -> RunDirectory:
        """An existing run directory (for ``--resume``).

        Raises:
            ConfigurationError: no run.json, or one that is not a run of this format.
        """
        path = Path(path).absolute()
        file = path / RUN_FILE
        if not file.is_file():
            raise ConfigurationError(f"--resume {path}: no {RUN_FILE} there (not a run directory)")
        try:
            manifest = json.loads(file.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigurationError(f"--resume {path}: cannot read {RUN_FILE} ({exc})") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise ConfigurationError(f"--resume {path}: {RUN_FILE} is not an '{FORMAT}' file")
        return cls(path, manifest)

    # -------------------------------------------------------------- reading
    @property
    def joint_names(self) -> list[str]:
        return list(self.manifest["robots"]["nominal"]["joints"])

    def trial_files(self) -> list[Path]:
        return sorted((self.path / TRIALS).glob("trial_*.json"))

    def trials(self) -> list[TrialRecord]:
        """The completed trials, in order.

        Raises:
            ConfigurationError: a trial file that cannot be read, or a gap in the numbering.
        """
        records = []
        for k, file in enumerate(self.trial_files(), start=1):
            try:
                record = read_trial(file)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise ConfigurationError(f"trial file {file} is damaged ({exc})") from None
            if record.index != k or file.name != _trial_name(k):
                raise ConfigurationError(
                    f"trial files in {self.path / TRIALS} are not numbered 1..n ({file.name})"
                )
            records.append(record)
        return records

    # -------------------------------------------------------------- writing
    def _write_manifest(self) -> None:
        self.manifest["updated"] = _now()
        write_json_atomic(self.path / RUN_FILE, self.manifest)

    def __call__(self, record: TrialRecord) -> None:
        write_trial(self.path / TRIALS, record)
        self._write_theta(record.theta, converged=False)
        self.manifest["trials"] = [t for t in self.manifest.get("trials", []) if t["index"] < record.index]
        self.manifest["trials"].append(_summary(record))
        self.manifest["status"] = "running"
        self._drop_pending(record.index)
        self._write_manifest()

    # -------------------------------------------------------------- a robot executing the trials
    def write_command(self, trial: int, theta: np.ndarray, times: np.ndarray | None = None) -> Path:
        """Write ``commands/trial_NNNN.csv`` (the chain's joint names, one row per sample [rad or
        m]; a timed run's ``t`` [s] first) and record it in run.json as the pending trial (with
        the file's SHA-256); returns the file."""
        ensure_dir(self.path / COMMANDS)
        if times is None:
            text = csv_text(self.joint_names, theta)
        else:
            text = csv_text(("t", *self.joint_names), np.column_stack([times, theta]))
        path = write_text_atomic(self.path / COMMANDS / _csv_name(trial), text)
        self.manifest["pending"] = {
            "trial": trial,
            "command": f"{COMMANDS}/{_csv_name(trial)}",
            "sha256": sha256_bytes(text.encode()),
        }
        self._write_manifest()
        return path

    @property
    def pending(self) -> dict[str, Any] | None:
        """The trial whose command was written and whose measurement is awaited, if any."""
        return self.manifest.get("pending")

    def _drop_pending(self, recorded: int) -> None:
        """Forget the pending trial once trial ``recorded`` (or a later one) is in its file."""
        pending = self.manifest.get("pending")
        if pending is not None and pending.get("trial", 0) <= recorded:
            del self.manifest["pending"]

    def store_measurement(self, trial: int, data: bytes) -> Path:
        """Keep the measurement file of ``trial`` as it came (``measured/trial_NNNN.csv``)."""
        ensure_dir(self.path / MEASURED)
        return write_bytes_atomic(self.path / MEASURED / _csv_name(trial), data)

    def keep_refused(self, trial: int, data: bytes) -> Path:
        """Keep a measurement file that was refused (``measured/trial_NNNN.refused.csv``): not a
        trial's record, the run goes on without it."""
        ensure_dir(self.path / MEASURED)
        return write_bytes_atomic(self.path / MEASURED / f"trial_{trial:04d}.refused.csv", data)

    def measurement_hashes(self) -> dict[int, str]:
        """``{trial: sha256}`` of the stored measurement files."""
        out = {}
        for file in sorted((self.path / MEASURED).glob("trial_*.csv")):
            if not _is_csv_name(file.name):
                continue  # a refused file
            try:
                out[int(file.stem.split("_")[1])] = sha256_file(file)
            except (ValueError, OSError):
                continue
        return out

    def remove_temporaries(self) -> list[Path]:
        """Remove what a killed write left of this directory's own files; returns those files.

        Only ``.NAME.XXXXXXXX.tmp`` files (:func:`ilc_pin.files.temporary_target`) of run.json,
        theta_learnt.csv, theta_not_converged.csv, reference.csv, actual.urdf (in the directory)
        and of trial files (in trials/), and the ``trial_NNNN.npz`` files in trials/ without their
        ``trial_NNNN.json`` (killed before it was written: not a trial) are removed; anything else
        is left alone.
        """
        removed = self._remove_orphan_arrays()
        folders = (
            (self.path, _OWN_FILES.__contains__),
            (self.path / TRIALS, _is_trial_name),
            (self.path / COMMANDS, _is_csv_name),
            (self.path / MEASURED, _is_measured_name),
        )
        for folder, ours in folders:
            if not folder.is_dir():
                continue
            for file in sorted(folder.iterdir()):
                target = temporary_target(file.name)
                if target is None or not ours(target) or file.is_symlink() or not file.is_file():
                    continue
                removed.append(_remove(file))
        return removed

    def _remove_orphan_arrays(self) -> list[Path]:
        removed = []
        folder = self.path / TRIALS
        for file in sorted(folder.glob("trial_*.npz")) if folder.is_dir() else ():
            if not _ARRAYS_NAME.fullmatch(file.name) or file.with_suffix(".json").exists():
                continue
            if file.is_symlink() or not file.is_file():
                continue
            removed.append(_remove(file))
        return removed

    def _write_theta(self, theta: np.ndarray, converged: bool) -> None:
        """The last trial's joints as ``theta_learnt.csv`` (``converged``) or
        ``theta_not_converged.csv`` (unchanged files are not rewritten), the other name removed."""
        keep, drop = (THETA_FILE, UNCONVERGED_FILE) if converged else (UNCONVERGED_FILE, THETA_FILE)
        text = csv_text(self.joint_names, theta)
        csv = self.path / keep
        if not csv.is_file() or csv.read_text() != text:
            write_text_atomic(csv, text)
        other = self.path / drop
        if other.is_file() and not other.is_symlink():
            _remove(other)

    def _agree_with(self, records: Sequence[TrialRecord]) -> None:
        """run.json's per-trial summary and theta_not_converged.csv from ``records`` (the trial
        files)."""
        self.manifest["trials"] = [_summary(r) for r in records]
        self._drop_pending(len(records))
        if records:
            self._write_theta(records[-1].theta, converged=False)

    def drop(
        self, keep: Sequence[TrialRecord], command: tuple[np.ndarray, np.ndarray | None] | None
    ) -> list[Path]:
        """Undo the trials after ``keep`` (the first trials, as :meth:`trials` read them): remove
        their trial files (the last first), their measurements, the refused measurements of the
        trials after the first one dropped and the command files planned from them; bring run.json
        (status running, the summary of ``keep``) and the learnt-trajectory CSV (that of ``keep``'s
        last trial, ``theta_not_converged.csv``) back to what they were before the first dropped
        trial was recorded, with ``command = (theta, times)`` (its commanded joints (N, nq) and a
        timed run's times) written again as the pending trial (:meth:`write_command`: the same
        bytes), or no pending trial. Returns the files removed."""
        n = len(keep)
        removed: list[Path] = []
        for file in reversed(self.trial_files()):  # a kill in between leaves trials 1..k: resumable
            k = _index(file.name)
            if k is not None and k > n:
                removed += [_remove(file), _remove(file.with_suffix(".npz"))]
        for folder, first in ((MEASURED, n + 1), (COMMANDS, n + 2)):
            for file in (
                sorted((self.path / folder).glob("trial_*.csv")) if (self.path / folder).is_dir() else ()
            ):
                k = _index(file.name)
                refused = file.name.endswith(".refused.csv")
                if k is not None and (k > first or (k == first and not refused)) and not file.is_symlink():
                    removed.append(_remove(file))
        measured = self.path / MEASURED
        if measured.is_dir() and not measured.is_symlink() and not any(measured.iterdir()):
            measured.rmdir()  # made by the first record
        self.manifest.pop("summary", None)
        self.manifest.pop("pending", None)
        self.manifest["status"], self.manifest["reason"] = "running", ""
        self._agree_with(keep)
        if not keep:
            for name in (THETA_FILE, UNCONVERGED_FILE):
                if (self.path / name).is_file():
                    removed.append(_remove(self.path / name))
        if command is not None:
            self.write_command(n + 1, *command)
        else:
            self._write_manifest()
        return removed

    def resume(self, records: Sequence[TrialRecord]) -> None:
        """Prepare the directory to continue after ``records`` (its trials, as :meth:`trials` read
        them): stale temporaries removed, run.json's per-trial summary and theta_learnt.csv
        rebuilt from the records (a kill can leave them a trial behind), status running."""
        self.remove_temporaries()
        self._agree_with(records)
        self.manifest["status"] = "running"
        self.manifest["reason"] = ""
        self._write_manifest()

    def finish(self, result: ILCResult) -> None:
        """Record why the run stopped and the summary of the whole run; the last trial's joints
        are ``theta_learnt.csv`` when it converged, ``theta_not_converged.csv`` otherwise."""
        self.manifest["status"] = result.status
        self.manifest["reason"] = result.reason
        last = result.trials[-1] if result.trials else None
        if last is not None:
            self._write_theta(last.theta, converged=result.converged)
        self.manifest["summary"] = {
            "trials": len(result.trials),
            "metric": result.metric,
            "tol": result.tol,
            "errors": result.errors,
            "final_error": last.e_norm if last else None,
            "max_error": last.norms["max"] if last else None,
            "violations": result.violations,
            "learnt_trajectory": THETA_FILE if last and result.converged else None,
            "last_trajectory": (THETA_FILE if result.converged else UNCONVERGED_FILE) if last else None,
        }
        self._write_manifest()

    def mark(self, status: str, reason: str) -> None:
        """Record that the run stopped for ``reason`` without a result (``plant_failed``): its
        finished trials are kept and ``--resume`` tries again."""
        self.manifest["status"], self.manifest["reason"] = status, reason
        self._write_manifest()

    def interrupted(self) -> int:
        """Mark the run as interrupted; returns the number of finished trials it keeps.

        The interruption may have landed between a trial's writes, so the summary and the CSV
        are brought in line with the trial files first (as :meth:`resume` does).
        """
        try:
            records: list[TrialRecord] | None = self.trials()
        except ConfigurationError:  # pragma: no cover - a trial file damaged by something else
            records = None
        done = len(records) if records is not None else len(self.manifest.get("trials", []))
        self.manifest["status"] = "interrupted"
        self.manifest["reason"] = f"interrupted after {done} finished trials"
        try:
            self.remove_temporaries()
            if records is not None:
                self._agree_with(records)
            self._write_manifest()
        except OutputError:  # pragma: no cover - the disk went away while stopping
            pass
        return done


def _remove(file: Path) -> Path:
    """Delete ``file`` (a temporary or an orphan of this directory's); returns it."""
    try:
        file.unlink(missing_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot remove {file}: {exc.strerror or exc}") from None
    return file


def _summary(record: TrialRecord) -> dict[str, Any]:
    """A trial's line in run.json."""
    return {
        "index": record.index,
        "gamma": to_jsonable(np.atleast_1d(record.gamma)[:1])[0],
        "norms": record.norms,
        "ik_status": record.ik_status,
        "active_bounds": record.active_bounds,
        "violations": record.violations,
    }


def _index(name: str) -> int | None:
    """The trial number of a ``trial_NNNN.*`` file name, or ``None``."""
    match = re.fullmatch(r"trial_(\d{4,})(\..+)", name)
    return int(match.group(1)) if match else None


def _is_trial_name(name: str) -> bool:
    """A trial's JSON or npz file name."""
    return _TRIAL_NAME.fullmatch(name) is not None or _ARRAYS_NAME.fullmatch(name) is not None


def _trial_name(index: int) -> str:
    return f"trial_{index:04d}.json"


def _arrays_name(index: int) -> str:
    return f"trial_{index:04d}.npz"


def _csv_name(index: int) -> str:
    return f"trial_{index:04d}.csv"


def _is_csv_name(name: str) -> bool:
    return re.fullmatch(r"trial_\d{4,}\.csv", name) is not None


def _is_measured_name(name: str) -> bool:
    return re.fullmatch(r"trial_\d{4,}(\.refused)?\.csv", name) is not None
