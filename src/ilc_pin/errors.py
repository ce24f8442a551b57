"""The one error hierarchy of ilc_pin.

Every error a user can cause derives from :class:`IlcPinError`, carries the offending data as
attributes, and renders as a single line that names the problem (the CLI prints ``str(err)`` and
exits with code 2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = [
    "ConfigurationError",
    "FrameNotFound",
    "IlcPinError",
    "ImplausibleWear",
    "InvalidGain",
    "InvalidLimits",
    "InvalidReference",
    "InvalidTask",
    "JointNotFound",
    "OutputError",
    "RobotLoadError",
    "UnreachableReference",
    "UnsupportedRobot",
    "WiderLimits",
]


class IlcPinError(Exception):
    """Base class of every error raised by ilc_pin on bad input or impossible requests."""


class RobotLoadError(IlcPinError):
    """A robot description could not be loaded (missing file, not XML, not a URDF, ...)."""

    def __init__(self, path: str, reason: str):
        self.path = path
        self.reason = reason
        super().__init__(f"cannot load robot from {path}: {reason}")


class FrameNotFound(IlcPinError):
    """The requested end-effector frame does not exist in the model."""

    def __init__(self, name: str, frames: Sequence[str]):
        self.name = name
        self.frames = list(frames)
        super().__init__(f"unknown frame {name!r}; frames in the model: {', '.join(self.frames)}")


class JointNotFound(IlcPinError):
    """A joint named by the user does not exist (or is not movable) in the model."""

    def __init__(self, name: str, joints: Sequence[str]):
        self.name = name
        self.joints = list(joints)
        super().__init__(f"unknown joint {name!r}; movable joints: {', '.join(self.joints)}")


class InvalidLimits(IlcPinError):
    """Joint limits that are malformed, not finite where required, or with lower > upper."""

    def __init__(self, joint: str, lower: float, upper: float, reason: str = "lower > upper"):
        self.joint = joint
        self.lower = lower
        self.upper = upper
        super().__init__(f"invalid limits for joint {joint!r}: [{lower}, {upper}] ({reason})")


class UnsupportedRobot(IlcPinError):
    """The model uses a feature the package does not handle (e.g. a continuous joint)."""


class InvalidGain(IlcPinError):
    """A learning gain that is not a finite positive number (or vector of them)."""

    def __init__(self, value: object, reason: str = "must be a finite number > 0"):
        self.value = value
        super().__init__(f"invalid learning gain {value!r}: {reason}")


class InvalidReference(IlcPinError):
    """A reference trajectory with the wrong shape, non-finite values or too few samples."""


class InvalidTask(IlcPinError):
    """An unknown task space name or a task incompatible with the robot."""


class ConfigurationError(IlcPinError):
    """A run setting that is inconsistent, or a resumed run whose settings differ."""


class OutputError(IlcPinError):
    """An output location that cannot be written."""


class WiderLimits(ConfigurationError):
    """A joint limit the user gave (``--limits``, ``--velocity-limits``, a ``--config`` file) that
    is wider than the URDF's, without ``--allow-wider-limits``: limits given may only narrow the
    URDF's. ``given`` and ``urdf`` are ``(lower, upper)`` [rad or m] for a position limit and
    ``(None, value)`` [rad/s or m/s] for a velocity limit; ``degrees`` says whether the numbers
    look like degrees (:func:`ilc_pin.robot.looks_like_degrees`: the message then gives them in
    radians)."""

    def __init__(self, flag: str, joint: str, given, urdf, unit: str, degrees: bool = False):
        self.flag, self.joint, self.given, self.urdf, self.unit, self.degrees = (
            flag, joint, tuple(given), tuple(urdf), unit, degrees,
        )  # fmt: skip

        def text(pair) -> str:
            return f"{pair[1]:g}" if pair[0] is None else f"{pair[0]:g}:{pair[1]:g}"

        hint = ""
        if degrees:
            rad = tuple(None if v is None else math.radians(v) for v in self.given)
            what = "degrees per second" if self.given[0] is None else "degrees"
            hint = f" (the numbers look like {what}: in {unit} they are {_text4(rad)})"
        super().__init__(
            f"{flag} {joint}={text(self.given)} is wider than the URDF's {_text4(self.urdf)} [{unit}] for "
            f"joint {joint!r}{hint}; limits you give may only narrow the URDF's: give values inside them, "
            "or add --allow-wider-limits to widen them on purpose"
        )


def _text4(pair) -> str:
    """``(lo, hi)`` as ``"lo:hi"`` (or ``(None, v)`` as ``"v"``), 4 significant digits."""
    return f"{pair[1]:.4g}" if pair[0] is None else f"{pair[0]:.4g}:{pair[1]:.4g}"


class ImplausibleWear(ConfigurationError):
    """A wear value (``--zero-offset``, ``--offset``, ``--scale``, ``--random``) beyond what a worn
    arm plausibly has, without ``--force``: ``flag``, ``joint`` (``None`` for ``--random``), the
    ``value`` given (a number, or the text of an offset), what it does (``what``), the ``bound``
    it exceeds and the likely mistake (``hint``)."""

    def __init__(self, flag: str, joint: str | None, value, what: str, bound: str, hint: str):
        self.flag, self.joint, self.value = flag, joint, value
        self.what, self.bound, self.hint = what, bound, hint
        text = value if isinstance(value, str) else f"{value:g}"
        item = f"{flag} {joint}={text}" if joint is not None else f"{flag} {text}"
        super().__init__(
            f"{item}: {what}, more than a worn arm's ({bound}): {hint} Check the units, or add --force if "
            "you mean it"
        )


class UnreachableReference(InvalidReference):
    """A reference with samples the nominal model cannot reach within its joint limits, found
    before trial 1, without ``--allow-unreachable``: the samples (0-based indices), their times
    [s] (``None`` for an untimed reference), the position miss of the worst one [m] (and its
    orientation miss [rad] for a pose task, else ``None``) and whether it lies beyond the arm's
    reach (``beyond``) or inside it (a hole of the workspace under the limits)."""

    def __init__(
        self, samples, times, total: int, miss: float, angle: float | None, worst: int, beyond: bool
    ):
        self.samples, self.times, self.total = list(samples), times, total
        self.miss, self.angle, self.worst, self.beyond = miss, angle, worst, beyond
        shown = ", ".join(str(j) for j in self.samples[:8]) + (", ..." if len(self.samples) > 8 else "")
        when = ""
        if times is not None:
            when = " at t = " + ", ".join(f"{times[j]:g}" for j in self.samples[:8])
            when += (", ..." if len(self.samples) > 8 else "") + " s"
        where = "beyond the arm's reach" if beyond else "inside its reach but not within the joint limits"
        by = f"{1e3 * miss:.1f} mm" + (f" and {angle:.3g} rad" if angle is not None else "")
        super().__init__(
            f"{len(self.samples)} of {total} reference samples cannot be reached by the nominal model within "
            f"its joint limits (samples {shown}{when}, 0-based); the worst, sample {worst}, misses by {by}, "
            f"{where}: move the reference into the arm's workspace (check its frame and units: metres, the "
            "robot's base frame), or give --allow-unreachable if the actual robot reaches what the "
            "nominal cannot"
        )
