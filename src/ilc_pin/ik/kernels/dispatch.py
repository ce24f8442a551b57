"""When the IK's kernels are compiled: on demand, because compiling costs what it saves only on
large trials.

Every kernel of :mod:`ilc_pin.ik.kernels` is written once, as a plain Python function on numpy
arrays (loops over samples, joints and rows), and decorated with :func:`kernel`. Until
:func:`activate` runs, a kernel call runs that Python function, or, for the kernels the
single-sample IK calls (:meth:`~ilc_pin.ik.IKSolver.solve`), an equivalent numpy statement
given as ``numpy=`` (the same formula, vectorised: the loops in CPython cost about 300 us per
sample). :func:`activate` imports numba and swaps every kernel for its ``numba.njit`` form
(machine code cached on disk: ``cache=True``); the globals of the package's modules are rebound
to them, so that compiled kernels call compiled kernels and the solvers call them without a
wrapper (a module imported later calls them through its :class:`Kernel`).

The choice is the process's, by its work: compiling pays once per process (numba's cached
machine code: about 0.3-0.6 s of start-up, the batched IK's scipy.sparse another 0.14 s) and
saves on every sample after it (the compiled batched IK ~50 us a sample against ~150 us for the
numpy single-sample IK on the planar 4-link arm, ``ilc-pin bench``). So a trial runs the
compiled batched IK (:func:`worth_compiling`) when

* the kernels are compiled already (the start-up is paid), or
* the process's work is large: the samples it solved one by one so far (:func:`solved`,
  counted as it goes) with this trial's reach :data:`WORK_FROM`. This is the rent-or-buy rule:
  a process compiles once the numpy IK has cost it about what compiling costs, so it never pays
  much more than twice the better choice's start-up; a process that keeps solving small trials
  (``ilc-pin reproduce``'s sweeps) compiles early in its work, a small run (``ilc-pin run``'s
  default, a few hundred samples; the 1221-sample figure-eight's 4 trials) never pays numba.

Where the work is known up front, :func:`compiles_for` decides once for all of it (a study:
rows x trials x samples).

``ILC_PIN_KERNELS=compiled`` compiles for every trial, ``ILC_PIN_KERNELS=numpy`` never
(``ilc-pin bench --kernels`` times the three side by side). Which kernels solve a trial changes
its optimum only within the IK's tolerances (``tests/test_numpy_ik.py``; a command file read
back is checked by its SHA-256, not re-planned: :meth:`ilc_pin.ilc.Learner.replace_planned`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

__all__ = ["WORK_FROM", "Kernel", "activate", "active", "compiles_for", "kernel", "solved", "worth_compiling"]

WORK_FROM = 6000
"""Samples a process solves one by one before its next trial compiles: ~0.75 s of the numpy
single-sample IK (~125 us a sample on the planar 4-link arm), about the compiled kernels'
start-up (~0.75 s with scipy.sparse, which then save ~100 us a sample; ``scripts/bench_kernels.py``
measured both on 2026-12-18)."""

_SOLVED = 0  # samples this process solved with the numpy single-sample IK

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


def _mode() -> str:
    return os.environ.get("ILC_PIN_KERNELS", "auto").strip().lower()


def worth_compiling(samples: int) -> bool:
    """Whether a trial of ``samples`` samples should run the compiled batched IK in this process:
    see the module docstring (``ILC_PIN_KERNELS=compiled`` / ``numpy`` decide for every
    trial)."""
    mode = _mode()
    if mode in ("compiled", "numpy"):
        return mode == "compiled"
    return _ACTIVE or _SOLVED + samples >= WORK_FROM


def compiles_for(work: int) -> bool:
    """Whether a process that will solve ``work`` samples, known up front (a study's rows x
    trials x samples), should compile for all of them: ``work >= WORK_FROM``, unless
    ``ILC_PIN_KERNELS`` decides. A function of the work only, not of what the process did
    before (a study's rows must not depend on the rows a worker ran before them)."""
    mode = _mode()
    if mode in ("compiled", "numpy"):
        return mode == "compiled"
    return work >= WORK_FROM


def solved(samples: int) -> None:
    """Count ``samples`` solved by the numpy single-sample IK in this process (the work
    :func:`worth_compiling` weighs)."""
    global _SOLVED
    _SOLVED += samples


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
