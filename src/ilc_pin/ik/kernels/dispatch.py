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

Measured on this 2-core machine (``ilc-pin bench --product`` has the whole-process figures):
importing numba costs about 0.26 s, loading the cached kernels of a trial another 0.25 s (about
0.2 s for numba's first load, then 3-12 ms per kernel) and the batched IK's scipy.sparse 0.14 s,
against about 250 us saved per sample and trial (the compiled batched IK, ~50 us, against the
numpy single-sample IK, ~300 us, on the planar 4-link arm). So a trial of ``n`` samples compiles
when ``n >= COMPILE_FROM`` (:func:`worth_compiling`), or always with
``ILC_PIN_KERNELS=compiled``; ``ILC_PIN_KERNELS=numpy`` never compiles.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

__all__ = ["COMPILE_FROM", "Kernel", "activate", "active", "kernel", "worth_compiling"]

COMPILE_FROM = 600
"""Samples per trial from which a trial runs the compiled batched IK: about 0.65 s of start-up
against ~250 us saved per sample and trial, over the 3-5 trials of a typical run."""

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


def worth_compiling(samples: int) -> bool:
    """Whether a trial of ``samples`` samples should run the compiled batched IK (see the module
    docstring; ``ILC_PIN_KERNELS=compiled`` / ``numpy`` decide for every trial)."""
    mode = os.environ.get("ILC_PIN_KERNELS", "auto").strip().lower()
    if mode == "compiled":
        return True
    if mode == "numpy":
        return False
    return samples >= COMPILE_FROM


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
