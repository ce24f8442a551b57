"""Ctrl-C and ``kill`` that stop a run at a safe point.

Python raises :class:`KeyboardInterrupt` wherever the main thread is when SIGINT arrives; inside
numba's loading of a compiled kernel that surfaced as a ``SystemError`` and a traceback (seen in
``tests/test_signals.py``: exit 1 instead of 130). :class:`DeferredInterrupts` records SIGINT and
SIGTERM instead and raises :class:`KeyboardInterrupt` where :meth:`~DeferredInterrupts.check` is
called: in the IK's progress callback (samples finish every few milliseconds) and after each
trial is saved. A second signal raises at once.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable

__all__ = ["DeferredInterrupts"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class DeferredInterrupts:
    """A context manager: SIGINT and SIGTERM set :attr:`requested`; :meth:`check` raises.

    Outside the main thread (where Python cannot install handlers) it changes nothing.
    """

    def __init__(self) -> None:
        self.requested: int | None = None  # the first signal received
        self._old: dict[int, object] = {}

    def __enter__(self) -> DeferredInterrupts:
        if threading.current_thread() is threading.main_thread():
            for signum in _SIGNALS:
                self._old[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self._old.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]
        self._old.clear()

    def _handle(self, signum, frame) -> None:
        if self.requested is not None:  # the second signal: stop now
            raise KeyboardInterrupt
        self.requested = signum

    def check(self, *args: object) -> None:
        """Raise :class:`KeyboardInterrupt` if a signal arrived (any arguments are ignored, so
        that this is also an observer)."""
        if self.requested is not None:
            raise KeyboardInterrupt

    def progress(self, inner: Callable[[int, int], None] | None) -> Callable[[int, int], None]:
        """A ``progress(done, total)`` callback that checks, then calls ``inner``."""

        def progress(done: int, total: int) -> None:
            self.check()
            if inner is not None:
                inner(done, total)

        return progress
