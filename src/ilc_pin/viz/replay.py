"""The offline replay: MeshCat's static page with an animation of every trial."""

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
from .connection import Window
from .scene import Scene, send_replay
from .server import MeshcatServer, import_meshcat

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

    The page embeds the viewer's JavaScript and every mesh, needs no network and opens from
    file://. It plays the robot (and the ``nominal`` ghost, when given) through each trial's
    samples at ``fps`` frames per second with ``hold`` seconds between trials, and shows the
    reference, the measured paths (ramp), and the current trial's highlighted and desired paths,
    with a legend of the colours.
    The MeshCat controls (top right, "Animations") play, pause and scrub it.

    Raises:
        ConfigurationError: no trials, or a nominal model with other joints.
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
    with MeshcatServer() as server:
        window = Window(server.zmq_url, timeout=30.0)
        try:
            scene = Scene(
                mc, mc.Visualizer(window=window), robot, task, reference, nominal, nominal is not None
            )
            scene.build()
            send_replay(scene, trials, fps, hold)
            html = window.get_scene()
        finally:
            window.close()
    return write_text_atomic(path, html)
