"""A measurement campaign's file: one row per static posture, marker positions in the tracker's
frame and the robot's joints (FIGAROH's layout).

Columns, in any order (a header row, then one row per posture):

* ``x1,y1,z1, ..., xK,yK,zK``: marker ``k``'s position in the tracker's frame [m] (upper case read
  as lower case; the numbers need not be consecutive: ``x1..z1,x3..z3`` is markers 1 and 3);
* one column per joint, named as the URDF's joints [rad, or m for a prismatic joint]; a joint
  with no column is locked at its neutral value (zero, projected onto its limits);
* anything else (a time stamp, a marker's orientation ``phix1,phiy1,phiz1`` or quaternion: only
  positions are used) is ignored, with a note.

What is refused, with one line naming the file, the line and the column (:class:`MeasurementError`):
an unreadable, empty or header-only file, a column that appears twice, a marker with some of its
``x,y,z`` columns but not all, no marker or no joint column, a row with another number of cells
than the header, a cell that is not a number (or not finite). What is left out, with a note: a
marker whose cells are empty (``""`` or ``nan``) at a posture (occluded; partly empty counts as not
measured), a posture with an empty joint cell or no marker measured.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files import write_text_atomic
from .measurements import MeasurementError, _rows, read_bytes

__all__ = ["CampaignData", "read_campaign", "write_campaign"]

_MARKER = re.compile(r"([xyz])(\d+)")
_MISSING = ("", "nan")


@dataclass(frozen=True)
class CampaignData:
    """A campaign as read: the postures kept.

    Attributes:
        joints: the joint columns (URDF names), in the file's order.
        theta: (N, len(joints)) [rad or m].
        markers: the marker numbers (``k`` of ``xk``), ascending.
        y: (N, K, 3) [m], NaN where a marker was not measured.
        lines: (N,) the file's line of each posture (the header is line 1).
        rows: how many posture rows the file has.
        notes: what was ignored or left out, one sentence each.
    """

    joints: tuple[str, ...]
    theta: np.ndarray
    markers: tuple[int, ...]
    y: np.ndarray
    lines: np.ndarray
    rows: int
    notes: tuple[str, ...]


def _columns(path: Path, header: list[str], joint_names: Sequence[str]):
    seen: dict[str, int] = {}
    for i, name in enumerate(header):
        key = name.lower() if _MARKER.fullmatch(name.lower()) else name
        if key in seen:
            raise MeasurementError(
                path, f"column {name!r} appears twice (columns {seen[key] + 1} and {i + 1})", 1
            )
        seen[key] = i
    markers: dict[int, dict[str, int]] = {}
    for key, i in seen.items():
        m = _MARKER.fullmatch(key)
        if m:
            markers.setdefault(int(m.group(2)), {})[m.group(1)] = i
    for k, axes in sorted(markers.items()):
        if len(axes) < 3:
            missing = ", ".join(f"{a}{k}" for a in "xyz" if a not in axes)
            have = ", ".join(f"{a}{k}" for a in "xyz" if a in axes)
            raise MeasurementError(path, f"marker {k} has {have} but no {missing}", 1)
    if not markers:
        raise MeasurementError(
            path, "no marker column: expected x1,y1,z1 (and x2,y2,z2, ...) [m] in the tracker's frame", 1
        )
    joints = [(name, i) for name, i in seen.items() if name in joint_names]
    if not joints:
        raise MeasurementError(
            path,
            f"no joint column: expected columns named as the URDF's joints ({', '.join(joint_names)})",
            1,
        )
    used = {i for axes in markers.values() for i in axes.values()} | {i for _, i in joints}
    ignored = [header[i] for i in range(len(header)) if i not in used]
    return markers, joints, ignored


def _cell(path: Path, text: str, line: int, column: str) -> float:
    """A cell's number; NaN for an empty one."""
    if text.strip().lower() in _MISSING:
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise MeasurementError(path, f"{text.strip()!r} is not a number", line, column) from None
    if not math.isfinite(value):
        raise MeasurementError(path, f"{text.strip()!r} is not a finite number", line, column)
    return value


def read_campaign(path: str | Path, joint_names: Sequence[str]) -> CampaignData:
    """Read and check a campaign file (see the module docstring); ``joint_names``: the URDF's
    movable joints (the names a joint column may have).

    Raises:
        MeasurementError: anything the module docstring lists as refused.
    """
    path = Path(path)
    data = read_bytes(path)
    header, rows = _rows(path, data)
    markers, joints, ignored = _columns(path, header, joint_names)
    numbers = sorted(markers)
    theta, y, lines = [], [], []
    occluded, partial, no_joint, no_marker = 0, [], [], []
    for j, row in enumerate(rows):
        line = j + 2
        if not any(cell.strip() for cell in row):
            continue  # a blank line
        if len(row) != len(header):
            raise MeasurementError(path, f"{len(row)} cells, the header has {len(header)}", line)
        q = [_cell(path, row[i], line, name) for name, i in joints]
        points = np.array(
            [[_cell(path, row[markers[k][a]], line, f"{a}{k}") for a in "xyz"] for k in numbers]
        )
        empty = np.isnan(points)
        partial += [f"line {line} marker {numbers[k]}" for k in np.flatnonzero(empty.any(1) & ~empty.all(1))]
        points[empty.any(axis=1)] = np.nan
        occluded += int(np.count_nonzero(empty.any(axis=1)))
        if any(math.isnan(v) for v in q):
            no_joint.append(line)
        elif np.isnan(points).all():
            no_marker.append(line)
        else:
            theta.append(q)
            y.append(points)
            lines.append(line)
    notes = []
    if ignored:
        notes.append(f"ignored columns (not a marker position nor a joint of the URDF): {', '.join(ignored)}")
    if numbers != list(range(1, len(numbers) + 1)):
        notes.append(f"markers {', '.join(map(str, numbers))} (the numbers need not be consecutive)")
    if occluded:
        notes.append(f"{occluded} marker measurements empty (occluded): left out")
    if partial:
        notes.append(
            f"partly empty markers, left out: {', '.join(partial[:5])}{' ...' if len(partial) > 5 else ''}"
        )
    if no_joint:
        notes.append(f"postures with an empty joint cell, left out: lines {_lines(no_joint)}")
    if no_marker:
        notes.append(f"postures with no marker measured, left out: lines {_lines(no_marker)}")
    if not theta:
        raise MeasurementError(path, "no usable posture (every row lacks a joint value or a marker)")
    return CampaignData(
        joints=tuple(name for name, _ in joints),
        theta=np.array(theta, dtype=float),
        markers=tuple(numbers),
        y=np.array(y, dtype=float),
        lines=np.array(lines, dtype=int),
        rows=sum(1 for row in rows if any(cell.strip() for cell in row)),
        notes=tuple(notes),
    )


def _lines(lines: Sequence[int]) -> str:
    shown = ", ".join(map(str, lines[:8]))
    return shown + (f" and {len(lines) - 8} more" if len(lines) > 8 else "")


def write_campaign(path: str | Path, joints: Sequence[str], theta: np.ndarray, y: np.ndarray) -> Path:
    """Write a campaign file atomically: ``x1,y1,z1,...`` then the ``joints``; ``theta`` (N, J),
    ``y`` (N, K, 3) [m] (NaN written as an empty cell); floats in shortest round-trip form."""
    n_markers = y.shape[1]
    out = io.StringIO()
    out.write(",".join([f"{a}{k + 1}" for k in range(n_markers) for a in "xyz"] + list(joints)) + "\n")
    for q, points in zip(theta, y, strict=True):
        cells = ["" if math.isnan(v) else repr(float(v)) for v in points.reshape(-1)]
        out.write(",".join(cells + [repr(float(v)) for v in q]) + "\n")
    return write_text_atomic(path, out.getvalue())
