"""The one error hierarchy of ilc_pin.

Every error a user can cause derives from :class:`IlcPinError`, carries the offending data as
attributes, and renders as a single line that names the problem (the CLI prints ``str(err)`` and
exits with code 2).
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "ConfigurationError",
    "FrameNotFound",
    "IlcPinError",
    "InvalidGain",
    "InvalidLimits",
    "InvalidReference",
    "InvalidTask",
    "JointNotFound",
    "OutputError",
    "RobotLoadError",
    "UnsupportedRobot",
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
