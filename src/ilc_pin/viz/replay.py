"""The offline replay: one page with MeshCat's viewer and an animation of every trial."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import ConfigurationError
from ..files import ensure_dir, write_text_atomic
from ..ilc import TrialRecord
from ..robot import Robot
from ..task import Task
from .page import PageRecorder
from .scene import Scene, send_replay
from .server import import_meshcat

__all__ = ["write_replay_html"]


def write_replay_html(
    path: str | Path,
    robot: Robot,
    task: Task,
    reference: np.ndarray,
    trials: Sequence[TrialRecord],
    nominal: Robot | None = None,
    *,
    fps: float = 30.0,
    hold: float = 0.5,
) -> Path:
    """Write a self-contained HTML replay of ``trials`` (MeshCat's static page + animation).

    The page embeds the viewer's JavaScript and every mesh file once (the ghost shares the
    robot's: :mod:`.page`), needs no network and opens from file://; no meshcat-server runs. It
    plays the robot (and the ``nominal`` ghost, when given) through each trial's samples at
    ``fps`` frames per second with ``hold`` seconds between trials, and shows the reference, the
    measured paths (ramp), and the current trial's highlighted and desired paths, with a legend
    of the colours. The camera frames the robot (and ghost) at every sample of every trial and
    the paths, clear of the legend. The MeshCat controls (top right, "Animations") play, pause
    and scrub it.

    Raises:
        ConfigurationError: no trials, or a nominal model with other joints.
        RobotLoadError: a mesh that cannot be found (with the search path).
        OutputError: the file cannot be written.
    """
    trials = list(trials)
    if not trials:
        raise ConfigurationError("no trials to replay")
    if not (fps > 0 and math.isfinite(fps)) or not (hold >= 0 and math.isfinite(hold)):
        raise ConfigurationError(f"replay needs fps > 0 and hold >= 0, got fps={fps}, hold={hold}")
    path = Path(path)
    ensure_dir(path.parent)
    mc = import_meshcat()
    page = PageRecorder()
    postures = np.vstack([t.theta for t in trials])
    vis = mc.Visualizer(window=page)
    scene = Scene(mc, vis, robot, task, reference, nominal, nominal is not None, postures=postures)
    scene.build()
    send_replay(scene, trials, fps, hold)
    return write_text_atomic(path, page.html(f"ilc_pin replay: {robot.name}, {len(trials)} trials"))
