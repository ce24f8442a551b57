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
from .ik import IKBatch, IKResult, IKSolver
from .ilc import AdaptiveGain, FixedGain, Gain, ILCResult, TrialRecord, make_gain, run_ilc
from .plant import KinematicPlant, Plant
from .robot import Robot, load_robot
from .task import PlanarTask, PoseTask, PositionTask, Task, make_task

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
    "Task",
    "TrialRecord",
    "UnsupportedRobot",
    "__version__",
    "load_robot",
    "make_gain",
    "make_task",
    "run_ilc",
]
