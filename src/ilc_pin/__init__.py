"""ilc_pin: task-space iterative learning control with a joint-limited IK (Pinocchio + ProxSuite).

The learning law corrects the desired end-effector poses trial by trial,
``y_des <- y_des (+) gamma (y_ref (-) y)``, and a constrained inverse kinematics (the paper's
Eqs. 8-13, solved as ProxSuite QPs) maps them to joints that never leave their bounds.
"""

from .errors import (
    ConfigurationError,
    FrameNotFound,
    IlcPinError,
    InvalidGain,
    InvalidLimits,
    InvalidReference,
    InvalidTask,
    JointNotFound,
    OutputError,
    RobotLoadError,
    UnsupportedRobot,
)

# The rest is imported on first use (PEP 562): ``import ilc_pin`` and ``ilc-pin --help`` stay
# light (no Pinocchio, ProxSuite or numba until a name that needs them is used).
_LAZY = {
    "IKBatch": "ik",
    "IKResult": "ik",
    "IKSolver": "ik",
    "AdaptiveGain": "ilc",
    "FixedGain": "ilc",
    "Gain": "ilc",
    "ILCResult": "ilc",
    "TrialRecord": "ilc",
    "make_gain": "ilc",
    "run_ilc": "ilc",
    "KinematicPlant": "plant",
    "Plant": "plant",
    "ServoPlant": "dynamics",
    "ServoSettings": "dynamics",
    "parse_servo": "dynamics",
    "Robot": "robot",
    "load_robot": "robot",
    "PlanarTask": "task",
    "PoseTask": "task",
    "PositionTask": "task",
    "Task": "task",
    "make_task": "task",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'ilc_pin' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.1.0"

__all__ = [
    "AdaptiveGain",
    "ConfigurationError",
    "FixedGain",
    "FrameNotFound",
    "Gain",
    "IKBatch",
    "IKResult",
    "IKSolver",
    "ILCResult",
    "IlcPinError",
    "InvalidGain",
    "InvalidLimits",
    "InvalidReference",
    "InvalidTask",
    "JointNotFound",
    "KinematicPlant",
    "OutputError",
    "PlanarTask",
    "Plant",
    "PoseTask",
    "PositionTask",
    "Robot",
    "RobotLoadError",
    "ServoPlant",
    "ServoSettings",
    "Task",
    "TrialRecord",
    "UnsupportedRobot",
    "__version__",
    "load_robot",
    "make_gain",
    "make_task",
    "parse_servo",
    "run_ilc",
]
