"""When the IK's kernels are compiled: on demand, because compiling costs what it saves only on
a large enough work (a long run, a sweep of many runs, a study).

Every kernel of :mod:`ilc_pin.ik.kernels` is written once, as a plain Python function on numpy
arrays (loops over samples, joints and rows), and decorated with :func:`kernel`. Until
:func:`activate` runs, a kernel call runs that Python function, or, for the kernels the
single-sample IK calls (:meth:`~ilc_pin.ik.IKSolver.solve`), an equivalent numpy statement
given as ``numpy=`` (the same formula, vectorised: the loops in CPython cost about 300 us per
sample). :func:`activate` imports numba and swaps every kernel for its ``numba.njit`` form
(machine code cached on disk: ``cache=True``); the globals of the package's modules are rebound
to them, so that compiled kernels call compiled kernels and the solvers call them without a
wrapper (a module imported later calls them through its :class:`Kernel`).

The choice is by the work: compiling pays once per process (numba's cached machine code:
about 0.3-0.6 s of start-up, the batched IK's scipy.sparse another 0.14 s) and saves on every
sample after it (the compiled batched IK ~50 us a sample against ~130 us for the numpy
single-sample IK on the planar 4-link arm). So a trial runs the compiled batched IK
(:func:`worth_compiling`) when the work reaches :data:`WORK_FROM` samples:

* a run's own work: the samples of its trials before this one and this trial's. This is the
  rent-or-buy rule (compile once the numpy IK has cost about what compiling costs, so a run
  never pays much more than twice the better choice's start-up), counted from the run's own
  trials, not from the process's history, so a resumed run chooses as the uninterrupted one did
  (and plans the same joints): a small run (``ilc-pin run``'s default, a few hundred samples; the
  1221-sample figure-eight's 4 trials) never pays numba;
* the work a process declares up front (:func:`expecting`: ``ilc-pin reproduce``'s sweeps of
  small runs, ~3.4e4 samples, compile from their first trial on; ``reproduce --fast``'s ~4.5e3
  do not).

A study compiles on every worker (:mod:`ilc_pin.studies.runner`: thousands of trials).

``ILC_PIN_KERNELS=compiled`` compiles for every trial, ``ILC_PIN_KERNELS=numpy`` never
(:func:`forced`; ``scripts/bench_kernels.py`` times the three side by side). Which kernels
solve a trial changes its optimum only within the IK's tolerances (``tests/test_numpy_ik.py``;
a command file read back is checked by its SHA-256, not re-planned:
:meth:`ilc_pin.ilc.Learner.replace_planned`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = [
    "Kernel",
    "MODES",
    "WORK_FROM",
    "activate",
    "active",
    "expecting",
    "forced",
    "kernel",
    "worth_compiling",
]

WORK_FROM = 6000
"""Samples of work from which a trial compiles: ~0.75 s of the numpy single-sample IK (~130 us
a sample on the planar 4-link arm), about the compiled kernels' start-up (~0.75 s with
scipy.sparse, which then save ~100 us a sample; ``scripts/bench_kernels.py`` measured both on
2026-12-18)."""

_EXPECTED = 0  # the work this process declared (expecting), in samples

_KERNELS: list[Kernel] = []
_ACTIVE = False


class Kernel:
    """A kernel: ``py`` (the plain function numba compiles), the ``numpy`` form run before
    activation (``None``: ``py`` itself), and the compiled form once :func:`activate` ran."""

    def __init__(self, py: Callable, numpy: Callable | None = None):
        self.py, self.numpy = py, numpy
        self.__name__, self.__doc__, self.__module__ = py.__name__, py.__doc__, py.__module__
        self.__wrapped__ = py
        self.compiled: Callable | None = None
        self.impl: Callable = numpy or py

    def __call__(self, *args):
        return self.impl(*args)

    def __repr__(self) -> str:
        return f"<kernel {self.__module__}.{self.__name__} ({'compiled' if self.compiled else 'python'})>"


def kernel(fn: Callable | None = None, *, numpy: Callable | None = None):
    """Register ``fn`` as a kernel (``@kernel`` or ``@kernel(numpy=vectorised_form)``)."""

    def register(py: Callable) -> Kernel:
        k = Kernel(py, numpy)
        _KERNELS.append(k)
        return k

    return register(fn) if fn is not None else register


def active() -> bool:
    """Whether the kernels are compiled (in this process)."""
    return _ACTIVE


MODES = ("auto", "compiled", "numpy")
"""The values of ``ILC_PIN_KERNELS`` (any case; unset: ``auto``)."""


def forced() -> str | None:
    """``"compiled"`` or ``"numpy"`` when ``ILC_PIN_KERNELS`` decides for every trial, else
    ``None`` (``auto`` or unset: the work decides). Another value is a
    :class:`~ilc_pin.errors.ConfigurationError` (a typo must not pass for a choice)."""
    raw = os.environ.get("ILC_PIN_KERNELS", "auto")
    mode = raw.strip().lower()
    if mode not in MODES:
        from ...errors import ConfigurationError

        raise ConfigurationError(f"ILC_PIN_KERNELS={raw!r}: expected one of {', '.join(MODES)}")
    return None if mode == "auto" else mode


def worth_compiling(samples: int, done: int = 0) -> bool:
    """Whether a trial of ``samples`` samples, after ``done`` samples of its run's earlier
    trials, should run the compiled batched IK: ``done + samples`` or the work the process
    declared (:func:`expecting`) reaches :data:`WORK_FROM`, unless ``ILC_PIN_KERNELS`` decides."""
    mode = forced()
    if mode is not None:
        return mode == "compiled"
    return max(_EXPECTED, done + samples) >= WORK_FROM


@contextmanager
def expecting(samples: int) -> Iterator[None]:
    """Within the block, this process expects to solve about ``samples`` samples (a sweep of
    many small runs): :func:`worth_compiling` weighs that work from the first trial on."""
    global _EXPECTED
    before = _EXPECTED
    _EXPECTED = max(before, int(samples))
    try:
        yield
    finally:
        _EXPECTED = before


def _jit(py: Callable) -> Callable:
    from numba import njit

    try:
        return njit(cache=True)(py)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return njit(py)


def activate() -> None:
    """Compile every kernel (load it from numba's cache): import numba, make each kernel's
    ``njit`` form and rebind the kernel modules' globals to them. Idempotent."""
    global _ACTIVE
    if _ACTIVE:
        return
    for k in _KERNELS:
        k.compiled = _jit(k.py)
    by_id = {id(k): k for k in _KERNELS}
    root = __package__.split(".")[0] + "."
    for name, module in list(sys.modules.items()):
        # every module of the package that holds a kernel by name calls the compiled form
        # directly (no wrapper call); the kernels package itself keeps the Kernel objects
        if not name.startswith(root) or name == __package__ or module is None:
            continue
        for attr, value in list(vars(module).items()):
            k = by_id.get(id(value))
            if k is not None:
                setattr(module, attr, k.compiled)  # compiled kernels call compiled kernels
    for k in _KERNELS:
        k.impl = k.compiled
    _ACTIVE = True
