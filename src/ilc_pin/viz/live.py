"""The live viewer: each trial drawn in the browser as it completes."""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import TextIO

import numpy as np

from ..errors import ConfigurationError
from ..ilc import TrialRecord
from ..robot import Robot
from ..task import Task
from .connection import ViewerDisconnected, Window
from .scene import Scene, send_replay
from .server import MeshcatServer, import_meshcat

__all__ = ["LiveViewer"]


class LiveViewer:
    """Watch the learning in a browser: an observer for :func:`ilc_pin.ilc.run_ilc`.

    ``LiveViewer(robot, task, reference, nominal=None, url=None, ghost=True)`` starts a
    meshcat-server on 127.0.0.1 (or, with ``url="tcp://127.0.0.1:6000"``, attaches to a running
    one), draws the worn ``robot`` (the plant), the ``nominal`` model as a translucent ghost at
    the same joints when ``ghost`` is true, the reference path and a legend; the camera frames
    the robot at ``postures`` (N, nq; default: at rest) and the reference. Each call ``viewer(trial)``
    draws the trial's measured path (colour ramp first -> last, the latest highlighted), its
    desired path, sends a browser-side animation of the robot through the trial's samples at
    ``fps`` frames per second (the robot rests at the last sample) and marks the joints at a
    limit. Nothing waits for a browser; when the server stops answering within ``timeout``
    seconds the viewer prints one line to ``stream`` and switches itself off.

    Attributes:
        url: the web page to open (``http://127.0.0.1:<port>/static/``).
        zmq_url: the server's command socket.
    """

    def __init__(
        self,
        robot: Robot,
        task: Task,
        reference: np.ndarray,
        nominal: Robot | None = None,
        url: str | None = None,
        ghost: bool = True,
        *,
        fps: float = 30.0,
        timeout: float = 10.0,
        stream: TextIO | None = None,
        postures: np.ndarray | None = None,
    ):
        mc = import_meshcat()
        if not (fps > 0 and math.isfinite(fps)):
            raise ConfigurationError(f"viewer fps must be a finite number > 0, got {fps}")
        self.fps = float(fps)
        self._stream = stream
        self._trials: list[TrialRecord] = []
        self._alive = False
        self.server: MeshcatServer | None = None
        if url is None:
            self.server = MeshcatServer()
            zmq_url = self.server.zmq_url
        else:
            if not isinstance(url, str) or not url.startswith(("tcp://", "ipc://")):
                raise ConfigurationError(f"meshcat zmq URL must look like tcp://127.0.0.1:6000, got {url!r}")
            zmq_url = url
        try:
            self._window = Window(zmq_url, timeout)
            self.url = self._window.web_url
            self.zmq_url = zmq_url
            self._scene = Scene(
                mc, mc.Visualizer(window=self._window), robot, task, reference, nominal, ghost, postures
            )
            self._alive = True
            self._guard(self._scene.build)
        except BaseException:
            self.close()
            raise

    @property
    def connected(self) -> bool:
        """False once closed, or after the server stopped answering."""
        return self._alive

    def _guard(self, fn, *args) -> None:
        if not self._alive:
            return
        try:
            fn(*args)
        except ViewerDisconnected as exc:
            self._alive = False
            self._window.close()
            print(
                f"ilc-pin: viewer: {exc}; live view stopped, the run goes on", file=self._stream or sys.stderr
            )

    def __call__(self, trial: TrialRecord) -> None:
        """Show a completed trial (the observer interface of :func:`ilc_pin.ilc.run_ilc`)."""
        self._trials.append(trial)
        self._guard(self._show, trial)

    def _show(self, trial: TrialRecord) -> None:
        scene = self._scene
        scene.draw_trials(self._trials)
        anim = self._scene.mc.animation.Animation(default_framerate=self.fps)
        scene.animate_trial(anim, trial, 0)
        scene.vis.set_animation(anim, play=True, repetitions=1)
        scene.set_pose(trial.theta[-1], trial.active_mask[-1])

    def replay(self, trials: Sequence[TrialRecord] | None = None, hold: float = 0.5) -> None:
        """Play every trial (default: those seen so far) one after the other in the browser."""
        trials = list(self._trials if trials is None else trials)
        if trials:
            self._guard(send_replay, self._scene, trials, self.fps, hold)

    def close(self) -> None:
        """Disconnect, and stop the server process if this viewer started it (idempotent)."""
        self._alive = False
        window = getattr(self, "_window", None)
        if window is not None:
            window.close()
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
