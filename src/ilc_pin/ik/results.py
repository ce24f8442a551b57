"""What an IK solve returns: :class:`IKResult` (one sample) and :class:`IKBatch` (many, as arrays),
and the three statuses."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

__all__ = ["CONVERGED", "IKBatch", "IKResult", "ITERATION_CAP", "UNREACHABLE", "statuses"]

CONVERGED = "converged"
UNREACHABLE = "unreachable"
ITERATION_CAP = "iteration_cap"
STATUS_NAMES = (None, CONVERGED, UNREACHABLE, ITERATION_CAP)  # by the int8 codes of the batch arrays
STATUS_CODES = {name: code for code, name in enumerate(STATUS_NAMES) if name}  # 0: not finished


@dataclass(frozen=True)
class IKResult:
    """Outcome of one constrained IK solve.

    Attributes:
        theta: joint values, shape (nq,), always within the robot's bounds [rad or m].
        status: ``"converged"``, ``"unreachable"`` (nearest feasible pose returned) or
            ``"iteration_cap"``.
        residual: ``||F_hat(theta) (-) y_des||_2`` [task units].
        iterations: outer (SQP / least-squares) iterations.
        active: indices of joints at a bound (within ``active_tol``).
        objective: ``g(theta) = sum w (theta - theta_rest)^2`` [rad^2].
    """

    theta: np.ndarray
    status: str
    residual: float
    iterations: int
    active: tuple[int, ...]
    objective: float

    @property
    def converged(self) -> bool:
        return self.status == CONVERGED


@dataclass(frozen=True, eq=False)
class IKBatch:
    """Outcomes of many solves (:meth:`IKSolver.solve_batch`, :meth:`IKSolver.solve_path`) as
    arrays, one row per sample; also a sequence of :class:`IKResult` (``batch[j]``, ``len``,
    iteration), built on demand.

    Attributes:
        theta: (N, nq) joint values, always within the robot's bounds [rad or m].
        status: the N statuses (as :attr:`IKResult.status`).
        residual: (N,) ``||F_hat(theta) (-) y_des||_2`` [task units].
        iterations: (N,) outer iterations.
        active: (N, nq) bool, the joints within ``active_tol`` of a bound.
        objective: (N,) ``g(theta)`` of Eq. 9 [rad^2].
    """

    theta: np.ndarray
    status: tuple[str, ...]
    residual: np.ndarray
    iterations: np.ndarray
    active: np.ndarray
    objective: np.ndarray

    def __len__(self) -> int:
        return len(self.status)

    def __getitem__(self, j):
        if isinstance(j, slice):
            return [self[i] for i in range(len(self))[j]]
        return IKResult(
            self.theta[j],
            self.status[j],
            float(self.residual[j]),
            int(self.iterations[j]),
            tuple(np.flatnonzero(self.active[j]).tolist()),
            float(self.objective[j]),
        )

    def __iter__(self):
        return (self[j] for j in range(len(self)))

    @property
    def converged(self) -> np.ndarray:
        """(N,) bool: the samples whose status is ``converged``."""
        return np.array([st == CONVERGED for st in self.status], dtype=bool)

    def counts(self) -> dict[str, int]:
        """How many samples ended with each status."""
        return dict(Counter(self.status))


def statuses(codes: np.ndarray) -> tuple[str, ...]:
    """The status names of the int8 ``codes`` (N,) of :data:`STATUS_CODES` (no 0 among them)."""
    if (codes == STATUS_CODES[CONVERGED]).all():
        return (CONVERGED,) * len(codes)
    return tuple(STATUS_NAMES[c] for c in codes.tolist())
