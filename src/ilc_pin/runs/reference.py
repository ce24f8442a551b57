"""The reference a run's settings describe: a CSV file, a figure-eight, circle or pointing
target placed by the settings ``center``, ``radius``, ``samples``, ``normal`` and ``target``, or
a workspace sweep for calibration (the nominal's tool along
:func:`~ilc_pin.trajectory.joint_sweep` around the start, ``samples`` of them).

Timed: a CSV with a ``t`` column, or a built-in reference with ``duration`` [s] (and ``rate``
[Hz], default :data:`~ilc_pin.timing.DEFAULT_RATE`): sampled at :func:`~ilc_pin.timing.sample_times`
and moving along its path by the quintic rest-to-rest law :func:`~ilc_pin.timing.quintic` (the
circle once round from its first sample back to it, the figure-eight's Eq. 24 phase, the sweep's
sinusoids)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigurationError, InvalidReference
from ..files import to_jsonable
from ..robot import Robot
from ..task import PLANE_AXES, Task, se3_to_pose
from ..timing import DEFAULT_RATE, check_times, quintic, sample_times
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


def _timed(s: dict[str, Any], kind: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(t (N,) [s], path parameter (N,) in [0, 1])`` of a built-in reference with a
    ``duration`` (the quintic law), or ``(None, None)`` for an untimed one."""
    if s.get("duration") is None:
        if s.get("rate") is not None:
            raise ConfigurationError("--rate needs --duration (the time of one pass of the reference)")
        return None, None
    if kind == "pointing":
        raise ConfigurationError(
            "--duration: the pointing reference is one sample; a timed reference has two or more"
        )
    if s.get("samples") is not None:
        raise ConfigurationError("give either --samples or --duration (with --rate), not both")
    rate = s["rate"] if s.get("rate") is not None else DEFAULT_RATE
    t = sample_times(float(s["duration"]), rate)
    return t, quintic(t / t[-1])


def reference_from_settings(
    s: dict[str, Any],
    defaults: dict[str, Any],
    profile: str,
    task: Task,
    nominal: Robot,
    start: np.ndarray,
    r: dict[str, Any],
) -> tuple[np.ndarray, str, np.ndarray | None]:
    """The reference samples (N, task.size), a one-line description and the sample times (N,)
    [s] of a timed reference (``None``: untimed), from the settings ``s`` (``defaults`` for the
    unset ``reference`` and ``normal``), the nominal tool pose at ``start`` (the centre and
    orientation of ``center = "start"``); fills ``r`` (the resolved settings)."""
    kind = s["reference"] or defaults["reference"]
    r["reference"] = kind
    tool = nominal.placement(start)
    pose0 = se3_to_pose(tool)  # (7,)
    if kind not in REFERENCE_NAMES:
        if s.get("duration") is not None or s.get("rate") is not None:
            raise ConfigurationError(
                f"--duration and --rate are for the built-in references; {kind} sets its times "
                "in its t column"
            )
        samples, times = load_reference_csv(kind, task, min_rows=2)
        if times is not None:
            times = check_times(times, len(samples), f"reference file {kind}")
            r["reference_t"] = to_jsonable(times)  # [s]: a measurement's t column must agree
        return samples, f"{kind} ({len(samples)} samples)", times
    times, phase = _timed(s, kind)
    timed = (
        ""
        if times is None
        else f" in {times[-1]:g} s ({len(times) - 1} steps of {1e3 * times[1]:g} ms, quintic)"
    )
    if kind == "sweep":
        n = s["samples"] if s["samples"] is not None else SAMPLES[kind]
        if times is not None:
            n = len(times)
        if n < 2:
            raise InvalidReference(f"--samples must be >= 2 for sweep, got {n}")
        r["samples"] = n
        q = joint_sweep(start, nominal.lower, nominal.upper, n, phase=phase)
        samples = np.array([task.measure(nominal, qj) for qj in q])
        return (
            task.validate(samples),
            (
                f"workspace sweep of {n} samples{timed} (every joint a sinusoid of its own frequency "
                "around the start, a fifth of its range: for ilc-pin calibrate)"
            ),
            times,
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
    if times is not None:
        n = len(times)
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
        samples, label = _pointing(s, task, tool, quat, radius, r)
        return samples, label, None
    if n < 2:
        raise InvalidReference(f"--samples must be >= 2 for {kind}, got {n}")
    r["samples"] = n
    u, v = PLANE_AXES[normal]
    if kind == "circle":
        pts = circle(c, radius, n, normal, phase=phase)
        label = f"circle of {n} samples{timed}, radius {radius:g} m {where}, normal {normal}"
    else:
        alpha = minimum_jerk_phase(n - 1) if phase is None else 2 * math.pi * phase
        if task.name == "xy":
            pts = np.column_stack([np.zeros(n), np.zeros(n), np.zeros(n)])
            pts[:, :2] = figure_eight(radius, (c[0], c[1]), n - 1, alpha=alpha)
        else:
            pts = np.tile(c, (n, 1))
            pts[:, u] += radius * np.sin(2 * alpha)
            pts[:, v] += radius * np.sin(alpha + math.pi / 2)
        label = (
            f"figure-eight (Eq. 24) of {n} samples{timed}, half-width {radius:g} m {where}, normal {normal}"
        )
    if task.name == "xy":
        samples = pts[:, :2]
    elif task.name == "position":
        samples = pts
    else:
        samples = np.hstack([pts, np.tile(quat, (n, 1))])
        label += ", orientation fixed at the start tool orientation"
    return task.validate(samples), label, times


def _pointing(s, task: Task, tool, quat, radius: float, r: dict[str, Any]) -> tuple[np.ndarray, str]:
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
