"""The paper's constrained inverse kinematics (Eqs. 8-13) on ProxSuite.

Where things are: :mod:`.solver` (:class:`IKSolver`: the problem and the single-sample SQP),
:mod:`.step` (the QPs of one SQP iteration), :mod:`.batch` (batched rounds over a trial,
``solve_batch``), :mod:`.path` (the trial-1 path predictor, ``solve_path``), :mod:`.blocks` (many
samples' steps as one sparse QP), :mod:`.kinematics` (residuals, Jacobians, curvature),
:mod:`.qp` (the reused ProxSuite QPs), :mod:`.kernels` (compiled loops), :mod:`.results`.
"""

from .results import CONVERGED, ITERATION_CAP, UNREACHABLE, IKBatch, IKResult
from .solver import IKSolver, warm_up

__all__ = ["CONVERGED", "IKBatch", "IKResult", "IKSolver", "ITERATION_CAP", "UNREACHABLE", "warm_up"]
