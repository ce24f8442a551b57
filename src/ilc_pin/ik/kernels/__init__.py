"""The IK's kernels (compiled by numba on demand: :mod:`.dispatch`), by what they serve:
:mod:`.linalg` (shared: Lagrangian Hessians, convexity on ``null(J)``, least-squares
multipliers and stationarity), :mod:`.rounds` (a batched SQP round, :mod:`ilc_pin.ik.batch`)
and :mod:`.predict` (warm-start predictors of :mod:`ilc_pin.ik.batch` and
:mod:`ilc_pin.ik.path`). Arrays in, arrays out; see :mod:`.linalg` for why they exist and how
numba caches them."""

from .dispatch import WORK_FROM, activate, active, expecting, forced, worth_compiling
from .linalg import convex_on_null_space, lagrangian_hessians, ls_multipliers, ls_stationarity
from .predict import face_step, path_step, predict_steps
from .rounds import (
    accept_steps,
    advance,
    blocks_ok,
    converged,
    face_guesses,
    held_blocks,
    round_blocks,
    round_end,
)

__all__ = [
    "WORK_FROM",
    "accept_steps",
    "activate",
    "active",
    "advance",
    "blocks_ok",
    "converged",
    "convex_on_null_space",
    "expecting",
    "face_guesses",
    "face_step",
    "forced",
    "held_blocks",
    "lagrangian_hessians",
    "ls_multipliers",
    "ls_stationarity",
    "path_step",
    "predict_steps",
    "round_blocks",
    "round_end",
    "worth_compiling",
]
