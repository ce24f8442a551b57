"""The reference a run's settings describe: a CSV file, a figure-eight, circle or pointing
target placed by the settings ``center``, ``radius``, ``samples``, ``normal`` and ``target``, or
a workspace sweep for calibration (the nominal's tool along
:func:`~ilc_pin.trajectory.joint_sweep` around the start, ``samples`` of them)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigurationError, InvalidReference
from ..files import to_jsonable
from ..robot import Robot
from ..task import PLANE_AXES, Task, se3_to_pose
from ..trajectory import (
    DEFAULT_FIGURE8_CENTER,
    DEFAULT_FIGURE8_SCALE,
    circle,
    figure_eight,
    joint_sweep,
    load_reference_csv,
    minimum_jerk_phase,
    pointing,
)
from .settings import REFERENCE_NAMES

__all__ = ["RADIUS_3D", "SAMPLES", "centre_setting", "reference_from_settings"]

SAMPLES = {"figure8": 61, "circle": 100, "pointing": 1, "sweep": 200}
RADIUS_3D = 0.05
"""Default size [m] of the circle / figure-eight around the start tool position."""


def centre_setting(s: dict[str, Any], profile: str, task: Task, kind: str) -> Any:
    """The centre a reference of ``kind`` is drawn around: ``s["center"]``, else ``"paper"`` for
    the paper profile's xy figure-eight and ``"start"`` (the start tool position) otherwise."""
    paper_default = profile == "paper" and task.name == "xy" and kind == "figure8"
    return s["center"] or ("paper" if paper_default else "start")


def reference_from_settings(
    s: dict[str, Any],
    defaults: dict[str, Any],
    profile: str,
    task: Task,
    nominal: Robot,
    start: np.ndarray,
    r: dict[str, Any],
) -> tuple[np.ndarray, str]:
    """The reference samples (N, task.size) and a one-line description, from the settings ``s``
    (``defaults`` for the unset ``reference`` and ``normal``), the nominal tool pose at ``start``
    (the centre and orientation of ``center = "start"``); fills ``r`` (the resolved settings)."""
    kind = s["reference"] or defaults["reference"]
    r["reference"] = kind
    tool = nominal.placement(start)
    pose0 = se3_to_pose(tool)  # (7,)
    if kind not in REFERENCE_NAMES:
        samples, times = load_reference_csv(kind, task, min_rows=2)
        if times is not None:
            r["reference_t"] = to_jsonable(times)  # [s]: a measurement's t column must agree
        return samples, f"{kind} ({len(samples)} samples)"
    if kind == "sweep":
        n = s["samples"] if s["samples"] is not None else SAMPLES[kind]
        if n < 2:
            raise InvalidReference(f"--samples must be >= 2 for sweep, got {n}")
        r["samples"] = n
        q = joint_sweep(start, nominal.lower, nominal.upper, n)
        samples = np.array([task.measure(nominal, qj) for qj in q])
        return task.validate(samples), (
            f"workspace sweep of {n} samples (every joint a sinusoid of its own frequency around the start, "
            "a fifth of its range: for ilc-pin calibrate)"
        )
    normal = s["normal"] or defaults["normal"]
    center = centre_setting(s, profile, task, kind)
    if center == "paper":
        if task.name != "xy" or kind != "figure8":
            raise ConfigurationError(
                "--center paper is the xy figure-eight's (1.25, 3.0) m; give X,Y[,Z] or start"
            )
        c = np.array([*DEFAULT_FIGURE8_CENTER, 0.0])
    elif center == "start":
        c = tool.translation.copy()
    else:
        need = 2 if task.name == "xy" else 3
        if len(center) != need:
            raise ConfigurationError(
                f"--center needs {need} numbers for the {task.name} task, got {len(center)}"
            )
        c = np.array([*center, 0.0][:3], dtype=float)
    radius = (
        s["radius"]
        if s["radius"] is not None
        else (DEFAULT_FIGURE8_SCALE if center == "paper" else RADIUS_3D)
    )
    if not (math.isfinite(radius) and radius > 0):
        raise InvalidReference(f"--radius must be a finite number > 0 [m], got {radius}")
    n = s["samples"] if s["samples"] is not None else SAMPLES[kind]
    r.update(center=to_jsonable(c[: 2 if task.name == "xy" else 3]), radius=radius, normal=normal)
    if task.name == "xy" and normal != "z" and kind != "pointing":
        raise ConfigurationError(
            f"the xy task draws in the plane normal to z; --normal {normal} needs a 3-D task"
        )
    quat = pose0[3:]
    where = (
        "around the start tool position" if center == "start" else f"centred at {np.round(c, 4).tolist()} m"
    )
    if kind == "pointing":
        r["samples"] = 1
        if s["target"] is not None:
            target = np.asarray(s["target"], dtype=float)
            if task.name == "pose" and len(target) == 3:
                target = np.concatenate([target, quat])
            if len(target) != task.size:
                raise ConfigurationError(
                    f"--target needs {task.size} numbers ({', '.join(task.columns)}) for the {task.name} task"
                    + (" or 3 (position, start orientation)" if task.name == "pose" else "")
                )
        else:
            target = np.concatenate([tool.translation + [radius, 0.0, 0.0], quat])[: task.size]
            if task.name == "xy":
                target = target[:2]
        r["target"] = to_jsonable(target)
        return task.validate(pointing(target)), f"pointing at {np.round(target, 4).tolist()}"
    if n < 2:
        raise InvalidReference(f"--samples must be >= 2 for {kind}, got {n}")
    r["samples"] = n
    u, v = PLANE_AXES[normal]
    if kind == "circle":
        pts = circle(c, radius, n, normal)
        label = f"circle of {n} samples, radius {radius:g} m {where}, normal {normal}"
    else:
        alpha = minimum_jerk_phase(n - 1)
        if task.name == "xy":
            pts = np.column_stack([np.zeros(n), np.zeros(n), np.zeros(n)])
            pts[:, :2] = figure_eight(radius, (c[0], c[1]), n - 1)
        else:
            pts = np.tile(c, (n, 1))
            pts[:, u] += radius * np.sin(2 * alpha)
            pts[:, v] += radius * np.sin(alpha + math.pi / 2)
        label = f"figure-eight (Eq. 24) of {n} samples, half-width {radius:g} m {where}, normal {normal}"
    if task.name == "xy":
        samples = pts[:, :2]
    elif task.name == "position":
        samples = pts
    else:
        samples = np.hstack([pts, np.tile(quat, (n, 1))])
        label += ", orientation fixed at the start tool orientation"
    return task.validate(samples), label
