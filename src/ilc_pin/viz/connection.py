"""meshcat's ZeroMQ protocol with timeouts: the viewer's link to a meshcat-server."""

from __future__ import annotations

from ..errors import ConfigurationError

__all__ = ["Raw", "ViewerDisconnected", "Window"]


class ViewerDisconnected(RuntimeError):
    """The meshcat-server did not answer within the timeout (it died or hangs)."""


class Raw:
    """A pre-lowered meshcat command (for object types meshcat-python cannot build)."""

    def __init__(self, data: dict):
        self.data = data

    def lower(self) -> dict:
        return self.data


class Window:
    """meshcat's ZeroMQ protocol (type, path, msgpack) on one REQ socket, with timeouts.

    A drop-in for ``meshcat.visualizer.ViewerWindow`` (``send``, ``get_scene``, ``web_url``) that
    never blocks for longer than ``timeout`` and prints nothing.
    """

    def __init__(self, zmq_url: str, timeout: float):
        import zmq

        self._zmq = zmq
        self.zmq_url = zmq_url
        self.timeout = float(timeout)
        self._socket = None
        probe = self._connect()
        try:
            self.web_url = self._exchange_on(probe, [b"url"]).decode("utf-8")
        except ViewerDisconnected:
            raise ConfigurationError(
                f"no meshcat-server answers at {zmq_url} within {self.timeout:g} s "
                "(start one with `meshcat-server`, or leave out the URL to start one)"
            ) from None
        finally:
            probe.close(linger=0)
        # meshcat's own client reconnects after asking for the URL (the server's receive
        # callback misbehaves otherwise); do the same.
        self._socket = self._connect()

    def _connect(self):
        zmq = self._zmq
        sock = zmq.Context.instance().socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVTIMEO, int(self.timeout * 1000))
        sock.setsockopt(zmq.SNDTIMEO, int(self.timeout * 1000))
        try:
            sock.connect(self.zmq_url)
        except zmq.ZMQError as exc:
            sock.close(linger=0)
            raise ConfigurationError(f"invalid meshcat zmq URL {self.zmq_url!r}: {exc}") from None
        return sock

    def _exchange_on(self, sock, frames: list[bytes]) -> bytes:
        try:
            sock.send_multipart(frames)
            return sock.recv()
        except self._zmq.ZMQError as exc:
            raise ViewerDisconnected(
                f"meshcat-server at {self.zmq_url} did not answer within {self.timeout:g} s ({exc})"
            ) from None

    def _exchange(self, frames: list[bytes]) -> bytes:
        if self._socket is None:
            raise ViewerDisconnected(f"connection to {self.zmq_url} is closed")
        try:
            return self._exchange_on(self._socket, frames)
        except ViewerDisconnected:
            self.close()  # a REQ socket that missed its reply cannot be used again
            raise

    def send(self, command) -> None:
        import umsgpack

        data = command.lower()
        self._exchange([data["type"].encode(), data["path"].encode(), umsgpack.packb(data)])

    def get_scene(self) -> str:
        return self._exchange([b"get_scene"]).decode("utf-8")

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None
