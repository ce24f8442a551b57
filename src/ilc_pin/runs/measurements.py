"""The files a real robot exchanges with a run: the commanded joints it executes and the tool
samples it measured, checked before anything is recorded.

Command file (written by ilc-pin): a header naming the chain's joints, then one row per sample
[rad or m], floats in shortest round-trip form. Measurement file (written by the user's robot and
tracker): a header with the task's columns in any order (``x,y`` / ``x,y,z`` /
``x,y,z,qx,qy,qz,qw``) and optionally ``t`` [s], one row per commanded sample: the tool frame's
position [m] (and orientation, a unit quaternion) in the robot's base frame.

What a measurement file may and may not hold (:func:`read_measurement`): a row whose cells are
all empty (or ``nan``) is a sample not measured (an occlusion: it keeps its desired pose for the
next trial); anything else that is not a finite number, a missing, renamed, extra or repeated
column, too few or too many rows, an empty file, a header alone, a file identical to an earlier
trial's measurement, a quaternion that is not a unit one, a ``t`` that disagrees with the
reference's (or is missing in a timed run), a sample farther from the nominal model's
prediction for the commanded joints than ``plausible`` [m] (millimetres given for metres, a
tracker glitch; in a timed run, farther from the predicted *path*: the robot lags its commands),
and a tool orientation farther from the predicted one than ``plausible_angle`` [rad] (in a timed
run, from the nearest predicted orientation along the path: a lagging robot's orientation lags
too; the line names the likely cause: a scalar-first quaternion, the inverse rotation, a
constant rotation of another tool or tracker frame) is refused with one line naming the file,
the line and the column.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import IlcPinError, InvalidReference
from ..files import sha256_hex
from ..task import Task
from ..timing import check_times

__all__ = [
    "Measurement",
    "MeasurementError",
    "PLAUSIBLE_ANGLE",
    "command_times",
    "read_bytes",
    "read_command",
    "read_measurement",
]

_MISSING = ("", "nan")
_QUATERNION_TOL = 1e-3  # |q| may differ from 1 by this much (rounded output); it is then normalised

PLAUSIBLE_ANGLE = 0.3
"""The default largest angle [rad] between a measured tool orientation and the nominal model's
prediction (``--plausible-angle``): above the largest encoder offset a worn twin may have
without ``--force`` (0.2 rad, :mod:`ilc_pin.wear`), far below what a quaternion in another order,
the inverse rotation or another frame give (typically 1-3 rad)."""


class MeasurementError(IlcPinError):
    """A measurement (or command) file that cannot be recorded; the message names the file, the
    line and the column."""

    def __init__(self, path: str | Path, reason: str, line: int | None = None, column: str | None = None):
        where = "".join(
            [f", line {line}" if line is not None else "", f", column {column}" if column is not None else ""]
        )
        super().__init__(f"{path}{where}: {reason}")
        self.path, self.reason, self.line, self.column = str(path), reason, line, column

    def at(self, path: str | Path) -> MeasurementError:
        """The same error, for the file kept at ``path``."""
        return MeasurementError(path, self.reason, self.line, self.column)


@dataclass(frozen=True)
class Measurement:
    """A checked measurement: ``y`` (N, size) with NaN rows for the samples not measured."""

    y: np.ndarray
    unmeasured: int
    sha256: str
    data: bytes


def _rows(path: Path, data: bytes) -> tuple[list[str], list[list[str]]]:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise MeasurementError(path, "not a text (UTF-8) CSV file") from None
    rows = [row for row in csv.reader(io.StringIO(text))]
    while rows and not any(cell.strip() for cell in rows[-1]):
        rows.pop()  # blank lines at the end
    if not rows:
        raise MeasurementError(path, "the file is empty; expected a header row and one row per sample")
    header = [cell.strip() for cell in rows[0]]
    if len(rows) == 1:
        raise MeasurementError(path, "a header alone: no sample rows", line=1)
    return header, rows[1:]


def read_bytes(path: Path) -> bytes:
    """The bytes of a file ilc-pin reads; a missing or unreadable one is a
    :class:`MeasurementError` naming it."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise MeasurementError(path, "no such file") from None
    except OSError as exc:
        raise MeasurementError(path, exc.strerror or str(exc)) from None


def read_measurement(
    path: str | Path,
    task: Task,
    samples: int,
    *,
    predicted: np.ndarray | None = None,
    plausible: float | None = None,
    reference_t: np.ndarray | None = None,
    earlier: Mapping[int, str] | None = None,
    plausible_angle: float | None = None,
) -> Measurement:
    """Read and check the measurement file of one trial (see the module docstring).

    Args:
        path: the file.
        task: the task whose columns it must hold.
        samples: the number of commanded samples.
        predicted: (samples, size) the nominal model's prediction for the commanded joints, for
            the plausibility check (position distance).
        plausible: the largest distance [m] a measured position may lie from ``predicted``.
        reference_t: the reference's times [s], when it has a ``t`` column.
        earlier: ``{trial: sha256}`` of the earlier trials' measurement files.
        plausible_angle: for a pose task, the largest angle [rad] between a measured orientation
            and ``predicted``'s (``None``: not checked).

    Raises:
        MeasurementError: anything listed in the module docstring.
    """
    path = Path(path)
    data = read_bytes(path)
    sha = sha256_hex(data)
    for trial, other in sorted((earlier or {}).items()):
        if other == sha:
            raise MeasurementError(path, f"identical to the measurement of trial {trial}: a file sent twice?")
    header, rows = _rows(path, data)
    header = [name.lower() for name in header]  # X,Y,Z read as x,y,z, as the reference's header
    wanted = list(task.columns)
    seen = set()
    for name in header:
        if name in seen:
            raise MeasurementError(path, f"column {name!r} appears twice", line=1)
        seen.add(name)
    missing = [c for c in wanted if c not in header]
    if missing:
        raise MeasurementError(
            path,
            f"missing column(s) {', '.join(missing)}; the {task.name} task needs {','.join(wanted)} [and t]",
            line=1,
        )
    extra = [c for c in header if c not in wanted and c != "t"]
    if extra:
        raise MeasurementError(
            path, f"unexpected column(s) {', '.join(extra)}; expected {','.join(wanted)} [and t]", line=1
        )
    if len(rows) != samples:
        raise MeasurementError(path, f"{len(rows)} sample rows, but the command had {samples} samples")
    columns = [header.index(c) for c in wanted]
    y = np.full((samples, task.size), np.nan)
    times = np.full(samples, np.nan)
    for j, row in enumerate(rows):
        line = j + 2
        if len(row) != len(header):
            raise MeasurementError(path, f"{len(row)} cells, the header has {len(header)}", line=line)
        cells = [cell.strip() for cell in row]
        values = [cells[k] for k in columns]
        if all(v.lower() in _MISSING for v in values):
            continue  # not measured (occluded)
        for name, text in zip(wanted, values, strict=True):
            if text.lower() in _MISSING:
                raise MeasurementError(
                    path, "some cells of this sample are empty: leave all of them empty (not measured) "
                    "or none", line=line, column=name,
                )  # fmt: skip
            y[j, wanted.index(name)] = _number(path, text, line, name)
        if "t" in header:
            times[j] = _number(path, cells[header.index("t")], line, "t")
    measured = ~np.isnan(y).any(axis=1)
    if not measured.any():
        raise MeasurementError(path, "no sample measured: every row is empty")
    if task.name == "pose":
        _check_quaternions(path, y, measured)
    if reference_t is not None:
        if "t" not in header:
            raise MeasurementError(
                path, "a timed run's measurement needs a t column [s]: the time of each sample on the "
                "robot's clock, from the start of the trial", line=1,
            )  # fmt: skip
        _check_times(path, times, np.asarray(reference_t, float), measured)
    if predicted is not None and plausible is not None:
        check = _check_plausible if reference_t is None else _check_on_path
        check(path, y, np.asarray(predicted, float), plausible, measured)
    if predicted is not None and plausible_angle is not None and task.name == "pose":
        _check_orientation(
            path, y, np.asarray(predicted, float), plausible_angle, measured, reference_t is not None
        )
    return Measurement(y, int(np.count_nonzero(~measured)), sha, data)


def _number(path: Path, text: str, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise MeasurementError(path, f"{text!r} is not a number", line=line, column=column) from None
    if not math.isfinite(value):
        raise MeasurementError(path, f"{text!r} is not a finite number", line=line, column=column)
    return value


def _check_quaternions(path: Path, y: np.ndarray, measured: np.ndarray) -> None:
    for j in np.flatnonzero(measured):
        norm = float(np.linalg.norm(y[j, 3:7]))
        if abs(norm - 1.0) > _QUATERNION_TOL:
            hint = " (angles, in degrees, in the quaternion's columns?)" if norm > 2.0 else ""
            raise MeasurementError(
                path, f"the quaternion's norm is {norm:.6g}, not 1{hint}", line=int(j) + 2, column="qw"
            )
        y[j, 3:7] /= norm


def _check_times(path: Path, times: np.ndarray, reference: np.ndarray, measured: np.ndarray) -> None:
    for j in np.flatnonzero(measured):
        if abs(times[j] - reference[j]) > 1e-6 * max(1.0, abs(reference[j])):
            raise MeasurementError(
                path, f"t = {times[j]:g} s, but the reference's sample {j + 1} is at t = {reference[j]:g} s",
                line=int(j) + 2, column="t",
            )  # fmt: skip


def _check_plausible(
    path: Path, y: np.ndarray, predicted: np.ndarray, limit: float, measured: np.ndarray
) -> None:
    cols = slice(0, min(3, y.shape[1]))
    dist = np.linalg.norm(y[:, cols] - predicted[:, cols], axis=1)
    bad = np.flatnonzero(measured & (dist > limit))
    if bad.size:
        j = int(bad[0])
        raise MeasurementError(
            path,
            f"{1e3 * dist[j]:.1f} mm from where the nominal model puts the tool for the commanded joints "
            f"(plausible: {1e3 * limit:.1f} mm; millimetres given for metres? a tracker glitch?); "
            f"{bad.size} such samples",
            line=j + 2,
        )


def _check_on_path(
    path: Path, y: np.ndarray, predicted: np.ndarray, limit: float, measured: np.ndarray
) -> None:
    """A timed trial: the robot lags its commands (tens of millimetres at speed), so a measured
    position is compared with the whole path the nominal model predicts for the commands (its
    distance to the nearest segment between two predicted samples), not with the prediction at
    its own time. A lag along the path passes; a unit (millimetres for metres), frame (an offset
    or rotation of the tracker) or column mistake (swapped or mirrored axes) moves the samples
    off the path and is refused."""
    cols = slice(0, min(3, y.shape[1]))
    points, nodes = y[measured][:, cols], predicted[:, cols]
    a, b = nodes[:-1], nodes[1:]
    ab = b - a  # (S, d)
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    dist = np.empty(len(points))
    for first in range(0, len(points), 256):  # (256, S, d) at a time: bounded memory
        rel = points[first : first + 256, None, :] - a[None, :, :]
        u = np.clip(np.einsum("msd,sd->ms", rel, ab) / length2, 0.0, 1.0)
        dist[first : first + 256] = np.linalg.norm(rel - u[..., None] * ab[None, :, :], axis=2).min(axis=1)
    bad = np.flatnonzero(dist > limit)
    if bad.size:
        j = int(np.flatnonzero(measured)[bad[0]])
        raise MeasurementError(
            path,
            f"{1e3 * dist[bad[0]]:.1f} mm from the path the nominal model predicts for the commanded joints "
            f"(plausible: {1e3 * limit:.1f} mm; millimetres given for metres? another frame? swapped "
            f"columns?); {bad.size} such samples",
            line=j + 2,
        )


def _conjugate(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) as ``(x, y, z, w)``, conjugated."""
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def _product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a b`` of quaternions (..., 4) ``(x, y, z, w)``."""
    av, aw, bv, bw = a[..., :3], a[..., 3:], b[..., :3], b[..., 3:]
    return np.concatenate(
        [aw * bv + bw * av + np.cross(av, bv), aw * bw - np.sum(av * bv, -1, keepdims=True)], -1
    )


def _angles(measured: np.ndarray, predicted: np.ndarray, along_path: bool) -> np.ndarray:
    """The rotation angle [rad] from each predicted orientation to the measured one (M, 4) each,
    ``2 acos |<q_m, q_p>|``; ``along_path``: to the nearest of all ``predicted`` (S, 4)."""
    if not along_path:
        return 2.0 * np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", measured, predicted)), 0.0, 1.0))
    out = np.empty(len(measured))
    for first in range(0, len(measured), 256):  # (256, S) at a time: bounded memory
        dots = np.abs(measured[first : first + 256] @ predicted.T).max(axis=1)
        out[first : first + 256] = 2.0 * np.arccos(np.clip(dots, 0.0, 1.0))
    return out


def _orientation_cause(measured: np.ndarray, predicted: np.ndarray, limit: float, along_path: bool) -> str:
    """The likely cause of measured orientations (M, 4) far from the predicted ones (M, 4, or the
    path's (S, 4)): the first of these that brings every one within ``limit``, else a guess."""
    scalar_first = measured[:, [1, 2, 3, 0]]  # columns qx,qy,qz,qw holding w,x,y,z
    if (_angles(scalar_first, predicted, along_path) <= limit).all():
        return (
            "the quaternion looks scalar-first (w, x, y, z): ilc-pin reads the columns qx,qy,qz,qw with "
            "w last; reorder them"
        )
    if (_angles(_conjugate(measured), predicted, along_path) <= limit).all():
        return "it is the inverse rotation (the base in the tool's frame?): conjugate the quaternions"
    if not along_path:  # the same rotation at every sample, on the tool's side or the tracker's
        frames = []
        for frame, offsets in (
            ("a tool frame other than the URDF's", _product(_conjugate(predicted), measured)),
            ("a rotated tracker frame", _product(measured, _conjugate(predicted))),
        ):
            if (_angles(offsets, np.broadcast_to(offsets[0], offsets.shape), False) <= 0.1 * limit).all():
                frames.append(frame)
                angle = float(np.degrees(_angles(offsets[:1], np.array([[0.0, 0.0, 0.0, 1.0]]), False)[0]))
        if frames:
            return f"the same rotation of {angle:.1f} deg at every sample: {' or '.join(frames)}?"
    return "another quaternion convention, another frame, or a tracker glitch?"


def _check_orientation(
    path: Path, y: np.ndarray, predicted: np.ndarray, limit: float, measured: np.ndarray, along_path: bool
) -> None:
    """A pose task: every measured orientation within ``limit`` [rad] of the nominal model's
    prediction for the commanded joints at its sample, or, in a timed trial (the robot lags its
    commands, its orientation too), of the nearest predicted orientation along the path."""
    q_meas = y[measured][:, 3:7]
    q_pred = predicted[:, 3:7] if along_path else predicted[measured][:, 3:7]
    angle = _angles(q_meas, q_pred, along_path)
    bad = np.flatnonzero(angle > limit)
    if bad.size:
        j = int(np.flatnonzero(measured)[bad[0]])
        where = "the nearest orientation along the path" if along_path else "the orientation"
        cause = _orientation_cause(q_meas, q_pred, limit, along_path)
        raise MeasurementError(
            path,
            f"{np.degrees(angle[bad[0]]):.1f} deg from {where} the nominal model predicts for the commanded "
            f"joints (plausible: {np.degrees(limit):.1f} deg); {cause}; {bad.size} such samples",
            line=j + 2,
            column="qw",
        )


def read_command(path: str | Path, joints: Sequence[str], timed: bool | None = False) -> np.ndarray:
    """The commanded joints (N, nq) of a command file written by ilc-pin (header: ``joints``; for
    a timed run ``t`` first, and the times are dropped: (N, nq) either way; ``timed=None``: either,
    by the header). :func:`command_times` reads the times."""
    path = Path(path)
    try:
        header, rows = _rows(path, path.read_bytes())
    except FileNotFoundError:
        raise MeasurementError(path, "no such file (the pending command)") from None
    if timed is None:
        timed = bool(header) and header[0] == "t"
    expected = ["t", *joints] if timed else list(joints)
    if header != expected:
        raise MeasurementError(
            path, f"header {','.join(header)} is not the chain's joints {','.join(expected)}", line=1
        )
    try:
        values = np.array([[float(v) for v in row] for row in rows], dtype=float)
    except ValueError:
        raise MeasurementError(path, "not the numbers ilc-pin wrote: the command file was changed") from None
    return values[:, 1:] if timed else values


def command_times(path: str | Path) -> np.ndarray | None:
    """The ``t`` column [s] of a command file (checked: from 0, strictly increasing), or
    ``None`` for an untimed one."""
    path = Path(path)
    header, rows = _rows(path, read_bytes(path))
    if not header or header[0] != "t":
        return None
    try:
        values = [float(row[0]) for row in rows]
    except (ValueError, IndexError):
        raise MeasurementError(path, "a t that is not a number", column="t") from None
    try:
        return check_times(values, where=str(path))
    except InvalidReference as exc:
        raise MeasurementError(path, str(exc).removeprefix(f"{path}: "), column="t") from None
