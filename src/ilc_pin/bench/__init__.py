"""How fast the package's constrained IK is, measured beside what a user of the paper would use.

Two problems (:func:`problem_a`, :func:`problem_b`):

* **A** the paper's problem: the nominal 4-link planar arm with Eq. 23's limits, the figure-eight
  of Eq. 24 at the default placement (61 samples), task ``xy``;
* **B** the Panda arm, task ``pose`` (SE(3)), a circle of 5 cm radius at fixed orientation
  (100 samples) around the tool pose at the arm's ``ready`` configuration.

Every solver solves the same samples, warm-started sample to sample from its own previous
solution (as in the first trial of an ILC run), all from the same start for sample 0: the
optimum of sample 0 (computed once, untimed). Solvers (:data:`SOLVERS`):

* ``ilc_pin`` - :meth:`ilc_pin.ik.IKSolver.solve_path`, what :func:`ilc_pin.ilc.solve_trial`
  runs for a trial: its per-sample cost is the amortised cost of the whole trial (the
  trajectory's time divided by N; its median is that mean);
* ``ilc_pin.solve`` - :meth:`~ilc_pin.ik.IKSolver.solve` called sample by sample (a per-call
  time, like the peers'; ``x solve()`` in the report is the peers' ratio to it);
* ``slsqp`` - SciPy's SLSQP on the paper's problem (Eqs. 9-13): cost ``sum (theta - 1e-3)^2``
  with its gradient, the task equality written with Pinocchio (finite-difference Jacobian, as
  the paper gives none), the joint bounds; ``ftol = 1e-12`` so that it reaches 1e-9;
* ``slsqp+jac`` - the same with the analytic constraint Jacobian (a stronger SLSQP);
* ``pink`` - pink's ``FrameTask`` (position, plus orientation for B) and a light
  ``PostureTask`` (cost 1e-3, target the rest posture) with ``ConfigurationLimit`` on proxqp,
  integrated until the residual is below 1e-9 or stalls (under 10 % progress in an iteration),
  at most 50 iterations.

Reported per solver: median and 90th percentile of the time per sample [us] over every sample
of every repeat, the mean (amortised) time per sample, iterations (median), the largest
residual, the share of samples below 1e-9, the objective reached against SLSQP's
(``max_j g_solver(j) - g_slsqp(j)`` [rad^2]: positive means worse than SLSQP), joint-limit
violations (sample-joint pairs outside the bounds), and the speed-up of ``ilc_pin`` over each
peer (ratio of medians). Every solver runs once untimed first (imports, compiled kernels, QP
structures). Repeats are interleaved (every repeat runs every solver on both
problems, in a rotating order), so that the ratios come from the same machine state.

Then the learning loop on A (worn arm as the plant, gain 0.9, tol 1e-8, at most 12 trials):
the IK time of trial 1 (:meth:`~ilc_pin.ik.IKSolver.solve_path`) and of each warm-started
trial (:meth:`~ilc_pin.ik.IKSolver.solve_batch` from the previous trial), the run's trials
replayed in order with one solver as the loop runs them, each also sample by sample, the whole
learning run, and all of it for 61, 610 and 6100 samples.

The peers are imported only here, lazily; a missing one raises
:class:`~ilc_pin.errors.ConfigurationError` with the install command.
"""

from .peers import PEERS
from .problems import PANDA_READY, Problem, problem_a, problem_b
from .runner import SOLVERS, bench_learning, bench_problems, format_report, run_benchmark

__all__ = [
    "PANDA_READY",
    "PEERS",
    "Problem",
    "SOLVERS",
    "bench_learning",
    "bench_problems",
    "format_report",
    "problem_a",
    "problem_b",
    "run_benchmark",
]
