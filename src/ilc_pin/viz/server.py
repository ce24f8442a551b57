"""The meshcat-server subprocess: loopback only, and gone with its parent.

:class:`MeshcatServer` runs meshcat's server listening on 127.0.0.1 only and stops it on
:meth:`~MeshcatServer.stop`, when garbage-collected, at interpreter exit, and (on Linux, through
``PR_SET_PDEATHSIG``) when the parent dies from a signal such as SIGTERM or SIGKILL.
"""

from __future__ import annotations

import contextlib
import os
import queue
import subprocess
import sys
import threading
import warnings
import weakref

from ..errors import ConfigurationError

__all__ = ["MeshcatServer", "import_meshcat"]


def import_meshcat():
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated ioloop module
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat  # noqa: F401
            import meshcat.animation
            import meshcat.geometry
            import umsgpack  # noqa: F401
            import zmq  # noqa: F401
    except ImportError as exc:
        raise ConfigurationError(f"the viewer needs meshcat ({exc}); pip install meshcat") from None
    return meshcat


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=5)
    if proc.stdout is not None:
        with contextlib.suppress(OSError):
            proc.stdout.close()


_SERVER_MAIN = """
import ctypes, os, signal, sys

# Die with the parent (Linux): PR_SET_PDEATHSIG = 1. Set here, after exec, rather than in a
# preexec_fn, which can deadlock when the parent has threads (Playwright's, say).
try:
    ctypes.CDLL(None).prctl(1, int(signal.SIGKILL), 0, 0, 0)
except (OSError, AttributeError):
    pass
if os.getppid() != int(sys.argv[1]):  # the parent is already gone
    sys.exit(1)

# meshcat.servers.zmqserver, with its web server bound to 127.0.0.1 as well (meshcat 0.3.2 binds
# the zmq socket to 127.0.0.1 but lets tornado listen on every interface).
from meshcat.servers.zmqserver import ZMQWebSocketBridge

class LoopbackBridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kwargs: listen(port, address=self.host, **kwargs)
        return app

bridge = LoopbackBridge(host="127.0.0.1")
print("zmq_url=" + bridge.zmq_url)
print("web_url=" + bridge.web_url)
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


class MeshcatServer:
    """A meshcat-server subprocess listening on 127.0.0.1 only (ports from 6000 / 7000 upwards).

    The server is meshcat's own ``ZMQWebSocketBridge``; its web server is made to listen on the
    loopback address too (meshcat 0.3.2's binds every interface).

    Attributes:
        zmq_url: where commands go, ``tcp://127.0.0.1:<port>``.
        web_url: the page to open in a browser, ``http://127.0.0.1:<port>/static/``.
        pid: the server's process id.

    The process is stopped by :meth:`stop` (idempotent), by the context manager, when this
    object is garbage-collected, at interpreter exit, and when the parent process dies.
    """

    def __init__(self, timeout: float = 20.0):
        import_meshcat()
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_MAIN, str(os.getpid())],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # Ctrl-C in a terminal goes to us, not to the server
        )
        self._finalizer = weakref.finalize(self, _kill, self._proc)
        lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=_drain, args=(self._proc.stdout, lines), daemon=True).start()
        urls: dict[str, str] = {}
        said: list[str] = []
        try:
            while len(urls) < 2:
                line = lines.get(timeout=timeout)
                if line is None:
                    last = said[-1] if said else "no output"
                    raise ConfigurationError(
                        f"meshcat-server exited at start-up with code {self._proc.wait(timeout=5)} ({last})"
                    )
                said.append(line)
                key, sep, value = line.partition("=")
                if sep and key in ("zmq_url", "web_url"):
                    urls[key] = value
        except queue.Empty:
            self.stop()
            raise ConfigurationError(f"meshcat-server did not report its URLs within {timeout} s") from None
        except BaseException:
            self.stop()
            raise
        self.zmq_url = urls["zmq_url"]
        self.web_url = urls["web_url"]
        self.pid = self._proc.pid

    @property
    def running(self) -> bool:
        return self._proc.poll() is None

    def stop(self) -> None:
        """Kill the server process and reap it (idempotent)."""
        self._finalizer()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _drain(stream, lines: queue.Queue) -> None:
    """Read the server's output to the end (so it never blocks on a full pipe)."""
    try:
        for raw in iter(stream.readline, b""):
            lines.put(raw.decode("utf-8", "replace").strip())
    except (OSError, ValueError):
        pass
    lines.put(None)
