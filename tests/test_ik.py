"""The constrained IK (Eqs. 8-13): bounds never crossed, optimality, unreachable targets."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from conftest import EQ23, URDF, urdf_limits
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ilc_pin.ik import CONVERGED, UNREACHABLE, IKSolver
from ilc_pin.ik.kinematics import make_kinematics
from ilc_pin.robot import load_robot
from ilc_pin.robots import load_example_robot
from ilc_pin.task import PlanarTask, PoseTask, PositionTask
from ilc_pin.trajectory import circle, figure_eight

NOMINAL4 = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
TASK = PlanarTask()
SOLVER4 = IKSolver(NOMINAL4, TASK)
LOWER4, UPPER4 = urdf_limits(URDF / "planar_4link_nominal.urdf", ["joint1", "joint2", "joint3", "joint4"])


def test_the_4link_urdf_writes_eq23():
    """The limits the bound checks below use: the URDF's text is the paper's Eq. 23."""
    assert np.array_equal(UPPER4, EQ23) and np.array_equal(LOWER4, -UPPER4)


def _in_eq23(theta: np.ndarray) -> bool:
    """Every joint within Eq. 23's bounds as written in the paper (not the solver's robot's)."""
    return bool(np.all(np.abs(theta) <= np.array(EQ23)))


def _kkt_residual(solver: IKSolver, theta: np.ndarray, y_des: np.ndarray) -> float:
    """Stationarity of the Lagrangian on the joints not at a bound, with least-squares multipliers.

    At a KKT point of min sum w (theta - rest)^2 s.t. F(theta) = y_des and the box, the cost
    gradient restricted to the free joints lies in the row space of J restricted to them.
    """
    _, jac = solver.task.residual(solver.robot, theta, y_des)
    grad = 2 * solver.weights * (theta - solver.theta_rest)
    free = (theta - solver.robot.lower > 1e-7) & (solver.robot.upper - theta > 1e-7)
    jf, gf = jac[:, free], grad[free]
    lam, *_ = np.linalg.lstsq(jf.T, -gf, rcond=None)
    # on active joints, the multiplier of the bound must push inwards
    full = grad + jac.T @ lam
    at_lower = theta - solver.robot.lower <= 1e-7
    at_upper = solver.robot.upper - theta <= 1e-7
    sign_ok = np.all(full[at_lower] >= -1e-6) and np.all(full[at_upper] <= 1e-6)
    return float(np.linalg.norm(jf.T @ lam + gf)) if sign_ok else math.inf


joint_box = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)


@settings(max_examples=80)
@given(
    target=st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)),
    start=joint_box,
)
def test_ik_never_returns_joints_outside_bounds(target, start):
    """Any target, reachable or not, any start (even outside the box): theta stays in the box."""
    theta0 = np.array(start) * 3.0  # up to 3 rad: often outside Eq. 23's box
    res = SOLVER4.solve(np.array(target), theta0)
    assert _in_eq23(res.theta)
    assert res.status in (CONVERGED, UNREACHABLE, "iteration_cap")
    assert np.isfinite(res.residual)
    achieved = TASK.measure(NOMINAL4, res.theta)
    assert res.residual == pytest.approx(np.linalg.norm(achieved - np.array(target)), abs=1e-12)


@settings(max_examples=60)
@given(q=joint_box, start=joint_box)
def test_reachable_targets_converge_to_a_kkt_point(q, start):
    """A target made by FK of joints inside the box is met to 1e-9 at a KKT point of Eq. 9."""
    q_true = NOMINAL4.lower + (np.array(q) + 1) / 2 * (NOMINAL4.upper - NOMINAL4.lower)
    y_des = TASK.measure(NOMINAL4, q_true)
    # a target on the outer rim (the stretched arm, J of rank 1) is an isolated feasible point
    # where the constraint qualification fails: KKT theory does not apply there
    assume(np.linalg.norm(y_des) < 3.9)
    theta0 = NOMINAL4.lower + (np.array(start) + 1) / 2 * (NOMINAL4.upper - NOMINAL4.lower)
    res = SOLVER4.solve(y_des, theta0)
    assert res.status == CONVERGED
    assert res.residual < 1e-9
    assert _kkt_residual(SOLVER4, res.theta, y_des) < 1e-6


def _grid_min_distance(robot, target, n=41):
    """Smallest distance from ``target`` to the workspace, over a joint grid (upper bound)."""
    axes = [np.linspace(lo, hi, n) for lo, hi in zip(robot.lower, robot.upper, strict=True)]
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(robot.nq, -1).T
    ang = np.cumsum(grid, axis=1)
    pts = np.column_stack([np.cos(ang).sum(1), np.sin(ang).sum(1)])
    return float(np.min(np.linalg.norm(pts - target, axis=1)))


def _is_local_ls_minimum(robot, target, theta, res, n=400, radius=1e-3):
    """No feasible point within ``radius`` of ``theta`` (random probes) is closer to the target."""
    rng = np.random.default_rng(3)
    probes = robot.clip(theta + rng.uniform(-radius, radius, (n, robot.nq)))
    dists = [np.linalg.norm(TASK.measure(robot, p) - target) for p in probes]
    return min(dists) >= res - 1e-12


@pytest.mark.parametrize("target", [(5.0, 0.0), (0.0, -4.6), (-4.0, 3.0), (0.0, 0.0), (-3.0, 0.0)])
def test_unreachable_target_gives_nearest_feasible_pose(target):
    """Outside the (limited) workspace: status 'unreachable' and a least-squares minimum.

    From any start the result is a local minimum of the distance under the bounds; from a few
    starts (as a user with no other information would try) the best one is the global minimum
    of a dense joint grid."""
    target = np.array(target)
    results = [
        SOLVER4.solve(target, np.array(s))
        for s in itertools.product([-1.2, 0.0, 1.2], [-1.2, 0.0, 1.2], [0.0], [0.0])
    ]
    for res in results:
        assert res.status == UNREACHABLE
        assert _in_eq23(res.theta)
        assert _is_local_ls_minimum(NOMINAL4, target, res.theta, res.residual)
    best = min(r.residual for r in results)
    assert best > 1e-3
    assert best <= _grid_min_distance(NOMINAL4, target, n=25) + 1e-9


def test_target_reachable_only_across_a_limit_is_unreachable():
    """2-link arm with the elbow limited to [0.5, 1.0] rad: the straight-arm target (2, 0) is
    inside the unlimited workspace but not the limited one; the nearest feasible point is at
    theta2 = 0.5 on the reach circle of radius |(1 + cos 0.5, sin 0.5)|."""
    robot = load_robot(URDF / "planar_2link_nominal.urdf", "tool", limits={"joint2": (0.5, 1.0)})
    solver = IKSolver(robot, TASK)
    res = solver.solve(np.array([2.0, 0.0]), np.array([0.0, 0.7]))
    assert res.status == UNREACHABLE
    reach = math.hypot(1 + math.cos(0.5), math.sin(0.5))
    assert res.theta[1] == pytest.approx(0.5, abs=1e-7)
    assert 1 in res.active
    assert res.residual == pytest.approx(2.0 - reach, abs=1e-6)


def test_warm_start_at_the_solution_stays_there():
    y_des = np.array([1.3, 2.9])
    first = SOLVER4.solve(y_des, np.zeros(4))
    again = SOLVER4.solve(y_des, first.theta)
    assert again.status == CONVERGED
    assert again.iterations <= 2
    np.testing.assert_allclose(again.theta, first.theta, atol=1e-7)


def test_weights_and_rest_posture_shape_the_solution():
    """With a heavy weight on joint 1 and rest posture 0.3 there, the solution keeps theta1 near 0.3."""
    free = NOMINAL4.without_limits()
    y_des = np.array([2.5, 1.5])
    light = IKSolver(free, TASK).solve(y_des, np.zeros(4))
    heavy = IKSolver(
        free, TASK, weights=np.array([100.0, 1, 1, 1]), theta_rest=np.array([0.3, 0, 0, 0])
    ).solve(y_des, np.zeros(4))
    assert light.status == heavy.status == CONVERGED
    assert abs(heavy.theta[0] - 0.3) < abs(light.theta[0] - 0.3)
    assert heavy.objective == pytest.approx(
        100 * (heavy.theta[0] - 0.3) ** 2 + float(np.sum(heavy.theta[1:] ** 2)), rel=1e-12
    )


def test_active_bounds_are_reported():
    """A target needing more bend than joint 4 allows: the solution sits on some limit."""
    res = SOLVER4.solve(np.array([1.0, 3.2]), np.zeros(4))
    assert res.status == CONVERGED
    at_bound = [
        k for k in range(4) if min(res.theta[k] - NOMINAL4.lower[k], NOMINAL4.upper[k] - res.theta[k]) < 1e-7
    ]
    assert list(res.active) == at_bound and at_bound


def test_negative_weights_are_refused():
    with pytest.raises(ValueError, match="weights"):
        IKSolver(NOMINAL4, TASK, weights=np.array([1.0, -1, 1, 1]))


# ---------------------------------------------------------------------------- speed paths
PANDA_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.mark.parametrize("task", [PlanarTask(), PositionTask(), PoseTask()], ids=lambda t: t.name)
def test_fast_residual_and_curvature_match_the_task_and_finite_differences(task):
    """The solver's own residual equals ``task.residual``; its Lagrangian curvature term
    ``sum lam_i Hess(r_i)`` equals central differences of ``J^T lam`` (pose: at ``r = 0``)."""
    kin = make_kinematics(NOMINAL4, task)
    q = np.array([0.3, -0.4, 0.5, 0.2])
    y_des = task.measure(NOMINAL4, q) if task.name == "pose" else task.measure(NOMINAL4, q + 0.1)
    r, jac, j6 = kin.residual(q, kin.target(y_des))
    r_ref, jac_ref = task.residual(NOMINAL4, q, y_des)
    np.testing.assert_allclose(r, r_ref, atol=1e-14)
    np.testing.assert_allclose(jac, jac_ref, atol=1e-14)
    lam = np.linspace(-1.0, 1.3, task.dim)
    h = 1e-6

    def jt_lam(qq):
        return task.residual(NOMINAL4, qq, y_des)[1].T @ lam

    fd = np.array([(jt_lam(q + h * e) - jt_lam(q - h * e)) / (2 * h) for e in np.eye(4)]).T
    np.testing.assert_allclose(kin.curvature(j6, lam), fd, atol=1e-7)
    np.testing.assert_allclose(kin.curvature_many(j6[None], lam[None])[0], kin.curvature(j6, lam), atol=1e-15)


def test_path_and_batch_give_the_one_by_one_solutions():
    """solve_path == solving sample after sample from the previous solution; solve_batch ==
    solving each sample from its own start (figure-eight under Eq. 23, joints on limits)."""
    solver = IKSolver(NOMINAL4, TASK)
    ref = figure_eight()
    path = solver.solve_path(ref)
    prev = None
    for y, res in zip(ref, path, strict=True):
        one = SOLVER4.solve(y, prev)
        prev = one.theta
        assert res.status == one.status == CONVERGED
        np.testing.assert_allclose(res.theta, one.theta, atol=1e-8)
        assert res.residual < 1e-9 and res.active == one.active
    assert any(res.active for res in path)
    starts = np.array([res.theta for res in path])
    moved = ref + np.random.default_rng(1).normal(scale=0.02, size=ref.shape)
    for y, t0, res in zip(moved, starts, solver.solve_batch(moved, starts), strict=True):
        one = SOLVER4.solve(y, t0)
        assert res.status == one.status
        np.testing.assert_allclose(res.theta, one.theta, atol=1e-8)
        assert res.objective == pytest.approx(one.objective, abs=1e-9)


def test_path_follows_the_sample_to_sample_branch_where_the_arm_folds_past_its_base():
    """The printed Eq. 24 figure without joint limits passes within reach of the base: the
    solutions change branch along it, and the batched rounds leave a sample unfinished there.
    solve_path must give the sample-to-sample solutions (finishing that sample from where the
    rounds left it had put it on another branch at twice the cost, and four later samples)."""
    free = IKSolver(NOMINAL4.without_limits(), TASK)
    ref = figure_eight(scale=1.0, center=(0.0, 0.0))
    path = free.solve_path(ref)
    prev = None
    for y, res in zip(ref, path, strict=True):
        one = free.solve(y, prev)
        prev = one.theta
        assert res.status == one.status == CONVERGED
        np.testing.assert_allclose(res.theta, one.theta, atol=1e-8)
    steps = np.abs(np.diff(path.theta, axis=0)).max(axis=1)
    assert steps.max() > 1.0  # the solutions do change branch along this path


def test_batch_mixes_far_unreachable_and_reachable_samples():
    """Far starts (least-squares phase), unreachable targets and starts outside the box in one
    batch: each result is what solve() gives from the same start, and never outside the box."""
    targets = np.array([[1.3, 2.9], [5.0, 0.0], [0.5, 3.5], [1.0, 3.2], [0.0, 0.0], [2.0, 2.0]])
    starts = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.2, 0.1], [3.0, -3.0, 1.0, 1.0]] * 2)
    batch = SOLVER4.solve_batch(targets, starts)
    for y, t0, res in zip(targets, starts, batch, strict=True):
        one = SOLVER4.solve(y, t0)
        assert _in_eq23(res.theta)
        assert res.status == one.status
        assert res.residual == pytest.approx(one.residual, abs=1e-9)


def test_panda_pose_path_converges_to_the_one_by_one_solutions():
    panda = load_example_robot("panda")
    task = PoseTask()
    solver = IKSolver(panda, task)
    pose = task.measure(panda, PANDA_Q)
    ref = circle(pose[:3], 0.05, 24, "z", pose[3:])
    prev = PANDA_Q
    for y, res in zip(ref, solver.solve_path(ref, PANDA_Q), strict=True):
        one = solver.solve(y, prev)
        prev = one.theta
        assert res.status == CONVERGED and res.residual < 1e-9
        np.testing.assert_allclose(res.theta, one.theta, atol=1e-8)


def test_custom_task_without_curvature_uses_bfgs_and_still_converges():
    """A Task subclass overriding residual gets the BFGS Hessian; results are the same optimum."""

    class Shifted(PlanarTask):
        def residual(self, robot, q, y_des):
            return super().residual(robot, q, np.asarray(y_des) + 0.0)

    y_des = np.array([1.3, 2.9])
    custom = IKSolver(NOMINAL4, Shifted()).solve(y_des, np.zeros(4))
    exact = SOLVER4.solve(y_des, np.zeros(4))
    assert custom.status == exact.status == CONVERGED
    np.testing.assert_allclose(custom.theta, exact.theta, atol=1e-7)
    # whole trials too: a path, then a batch from its solutions (an ILC trial 2)
    ref = figure_eight()[:8]
    solver = IKSolver(NOMINAL4, Shifted())
    path = solver.solve_path(ref)
    batch = solver.solve_batch(ref + 0.01, path.theta)
    for y, t0, res in zip(ref + 0.01, path.theta, batch, strict=True):
        one = SOLVER4.solve(y, t0)
        assert res.status == one.status == CONVERGED
        np.testing.assert_allclose(res.theta, one.theta, atol=1e-7)


def test_path_through_an_unreachable_sample_equals_sample_to_sample_solves():
    """After a sample that does not converge, solve_path goes on from that sample's result."""
    ref = figure_eight()[:20].copy()
    ref[8] = (5.0, 0.0)  # out of reach
    prev = None
    for y, res in zip(ref, IKSolver(NOMINAL4, TASK).solve_path(ref), strict=True):
        one = SOLVER4.solve(y, prev)
        prev = one.theta
        assert res.status == one.status
        np.testing.assert_allclose(res.theta, one.theta, atol=1e-8)
    assert IKSolver(NOMINAL4, TASK).solve_path(ref)[8].status == UNREACHABLE


def test_batched_boxed_qp_is_the_dense_boxed_qp():
    """The boxed sparse QP of a batch round (joint and trust box as inequality rows): every block
    it accepts is the minimiser that the dense boxed QP of solve() finds, inside the box, with
    some steps on its faces."""
    solver = IKSolver(NOMINAL4, TASK)
    rng = np.random.default_rng(3)
    lower, upper = NOMINAL4.lower, NOMINAL4.upper
    theta = rng.uniform(lower, upper, size=(24, 4))
    theta[::3, 2] = upper[2]  # some joints start on a bound
    targets = np.array([NOMINAL4.placement(q).translation[:2] for q in theta])
    targets += rng.normal(scale=0.05, size=targets.shape)
    r, jac, _ = solver.kinematics.residuals(theta, targets)
    grad = (2.0 * solver.weights) * (theta - solver.theta_rest)
    hess = np.repeat(solver.cost_hessian[None], len(theta), axis=0)  # strictly convex: one minimiser
    dense = []
    for j in range(len(theta)):
        lo, hi = solver.steps.box(theta[j])
        res = solver.steps._boxed.solve(hess[j], grad[j], jac[j], -r[j], None, None, None, lo, hi)
        dense.append(np.clip(res.x, lo, hi))
    dense = np.array(dense)
    # the linearised target met inside the box (an infeasible block stalls the whole sparse QP)
    feasible = np.abs(np.einsum("kij,kj->ki", jac, dense) + r).max(axis=1) < 1e-9
    assert feasible.sum() >= 8
    k = np.flatnonzero(feasible)
    x, _, ok = solver._batch.blocks.boxed(hess[k], grad[k], jac[k], r[k], theta[k])
    assert ok.sum() >= len(k) // 2
    on_face = 0
    for i in np.flatnonzero(ok):
        lo, hi = solver.steps.box(theta[k[i]])
        assert np.all(x[i] >= lo) and np.all(x[i] <= hi)
        np.testing.assert_allclose(jac[k[i]] @ x[i], -r[k[i]], atol=1e-9)
        np.testing.assert_allclose(x[i], dense[k[i]], atol=1e-7)
        on_face += bool(np.any(np.isclose(x[i], lo, atol=1e-9) | np.isclose(x[i], hi, atol=1e-9)))
    assert on_face >= 2


def test_batch_with_trial_sized_corrections_gives_the_one_by_one_solutions():
    """Corrections of ~0.2 m from the converged path (the size of a learning trial 2 on the worn
    arm) under Eq. 23: SQP steps from the start (``sqp_switch``), steps leaving the box re-solved
    in the batch; each result is solve()'s from the same start, inside the box."""
    ref = figure_eight()
    starts = np.array([res.theta for res in SOLVER4.solve_path(ref)])
    moved = ref + np.random.default_rng(7).normal(scale=0.12, size=ref.shape)
    batch = IKSolver(NOMINAL4, TASK).solve_batch(moved, starts)
    converged = 0
    for y, t0, res in zip(moved, starts, batch, strict=True):
        one = SOLVER4.solve(y, t0)
        assert _in_eq23(res.theta)
        assert res.status == one.status
        if one.status == CONVERGED:
            converged += 1
            np.testing.assert_allclose(res.theta, one.theta, atol=1e-8)
            assert res.objective == pytest.approx(one.objective, abs=1e-9)
    assert converged >= len(ref) // 2


def test_face_step_releases_a_held_joint_its_multiplier_pulls_off_the_bound():
    """A joint held on its upper bound whose bound multiplier has the wrong sign (the cost pulls
    it inwards) is released by the next guess, and the SQP step is then the dense boxed QP's
    minimiser, with that joint moving off the bound."""
    solver = IKSolver(NOMINAL4, TASK)
    lower, upper = NOMINAL4.lower, NOMINAL4.upper
    theta = 0.5 * (lower + upper)
    theta[2] = upper[2]
    target = NOMINAL4.placement(theta).translation[:2] + np.array([0.02, -0.01])
    r, jac = TASK.residual(NOMINAL4, theta, target)
    grad = (2.0 * solver.weights) * (theta - solver.theta_rest)
    hess = solver.cost_hessian.copy()
    at_lower, at_upper = np.zeros(4, dtype=bool), np.arange(4) == 2
    step, mult, guess = solver.steps.face(hess, grad, jac, r, theta.copy(), at_lower, at_upper)
    assert step is None and mult is None
    assert not guess[0].any() and not guess[1].any()  # joint 2 released, none added
    step, _, _ = solver.steps.sqp(hess, grad, jac, r, theta, (at_lower, at_upper))
    lo, hi = solver.steps.box(theta)
    dense = np.clip(solver.steps._boxed.solve(hess, grad, jac, -r, None, None, None, lo, hi).x, lo, hi)
    np.testing.assert_allclose(step, dense, atol=1e-7)
    np.testing.assert_allclose(jac @ step, -r, atol=1e-9)
    assert step[2] < -1e-3


def test_least_squares_multipliers_certify_kkt_points_only():
    """kernels.ls_stationarity: <= kkt_tol at solve()'s optima (with and without an active bound), and
    of the size of the reduced gradient at a feasible point moved along the null space of J."""
    from ilc_pin.ik.kernels import ls_stationarity

    lower, upper = NOMINAL4.lower, NOMINAL4.upper
    results = SOLVER4.solve_path(figure_eight())
    with_bound = 0
    for y, res in zip(figure_eight(), results, strict=True):
        assert res.converged
        _, jac = TASK.residual(NOMINAL4, res.theta, y)
        grad = (2.0 * SOLVER4.weights) * (res.theta - SOLVER4.theta_rest)
        at_lower = res.theta - lower <= SOLVER4.active_tol
        at_upper = upper - res.theta <= SOLVER4.active_tol
        with_bound += bool(at_lower.any() or at_upper.any())
        kkt = ls_stationarity(grad[None], jac[None], at_lower[None], at_upper[None])[0]
        assert kkt <= 1e-8
        assert _kkt_residual(SOLVER4, res.theta, y) <= 1e-7
    assert with_bound >= 5
    # off the optimum along the constraint manifold (to first order): clearly not stationary
    y, theta = figure_eight()[10], results[10].theta
    _, jac = TASK.residual(NOMINAL4, theta, y)
    null = np.linalg.svd(jac)[2][-1]
    moved = theta + 0.05 * null
    _, jac_m = TASK.residual(NOMINAL4, moved, y)
    grad_m = (2.0 * SOLVER4.weights) * (moved - SOLVER4.theta_rest)
    none = np.zeros((1, 4), dtype=bool)
    assert ls_stationarity(grad_m[None], jac_m[None], none, none)[0] > 1e-3


def test_unreachable_sample_ends_at_its_least_squares_minimum_quickly():
    """A sample of the printed Eq. 24 figure (out of reach under Eq. 23): joints the residual
    pushes onto a bound stay there, so the least-squares phase reaches its stationary point in
    a few dozen steps instead of inflating Levenberg-Marquardt's damping (68 before) or
    running into the iteration cap."""
    solver = IKSolver(NOMINAL4, TASK, restarts=False)
    target = figure_eight(scale=1.0, center=(0.0, 0.0))[10]
    res = solver.solve(target, None)
    assert res.status == UNREACHABLE
    assert res.iterations <= 12  # 36 with Newton refused by the held joints' couplings, 68 before
    assert _is_local_ls_minimum(NOMINAL4, target, res.theta, res.residual)


def test_the_whole_unreachable_figure_ends_at_least_squares_minima_without_iteration_caps():
    """Every sample of the printed Eq. 24 figure under Eq. 23 (all out of reach), solved along the
    path as a first trial does: 'unreachable' (no iteration cap; there were 2), each a local
    least-squares minimum, in few iterations per start (a sample that starts next to a maximum of
    the residual along its free joint took 127 with Gauss-Newton steps)."""
    solver = IKSolver(NOMINAL4, TASK)
    ref = figure_eight(scale=1.0, center=(0.0, 0.0))
    path = solver.solve_path(ref)
    assert path.counts() == {UNREACHABLE: len(ref)}
    assert np.median(path.iterations) <= 20  # all three starts (the first and two restarts)
    one = IKSolver(NOMINAL4, TASK, restarts=False)
    prev = None
    for y, res in zip(ref, path, strict=True):
        assert _is_local_ls_minimum(NOMINAL4, y, res.theta, res.residual, n=60)
        first = one.solve(y, prev)  # the first start alone
        assert first.iterations <= 20
        prev = res.theta


def test_batch_result_arrays_are_the_per_sample_results():
    """IKBatch: arrays row by row equal to the IKResult it yields; statuses counted; a sample out
    of reach keeps its own status among converged ones."""
    ref = figure_eight()[:12].copy()
    ref[5] = (6.0, 0.0)  # beyond the arm's reach (4 m)
    starts = np.tile(SOLVER4.theta_rest, (len(ref), 1))
    batch = IKSolver(NOMINAL4, TASK).solve_batch(ref, starts)
    assert len(batch) == 12 and batch.theta.shape == (12, 4)
    assert batch.counts() == {CONVERGED: 11, UNREACHABLE: 1}
    np.testing.assert_array_equal(batch.converged, [j != 5 for j in range(12)])
    for j, res in enumerate(batch):
        np.testing.assert_array_equal(res.theta, batch.theta[j])
        assert res.status == batch.status[j] and res.residual == batch.residual[j]
        assert res.iterations == batch.iterations[j]
        assert res.active == tuple(np.flatnonzero(batch.active[j]))
        assert res.objective == pytest.approx(SOLVER4.objective(res.theta), abs=1e-15)
    assert batch[5].residual == pytest.approx(2.0, abs=1e-6)  # 6 m away, 4 m of arm
    assert [r.status for r in batch[-2:]] == [CONVERGED, CONVERGED]


def test_a_batch_from_the_last_solutions_reuses_their_kinematics_and_solves_the_same():
    """The next ILC trial starts from the last batch's solutions: the solver takes their
    kinematics from that batch instead of a Pinocchio pass (vector tasks), with the same results
    as a fresh solver; rows that differ from the last solutions are evaluated afresh."""
    ref = figure_eight()
    warm = IKSolver(NOMINAL4, TASK)
    first = warm.solve_path(ref)
    kept = warm._batch.last_kinematics
    assert kept is not None and kept[4][1:].all() and not kept[4][0]
    moved = ref + 0.05 * np.array([np.cos(np.arange(len(ref))), np.sin(np.arange(len(ref)))]).T
    starts = first.theta.copy()
    starts[7] += 1e-3  # not a last solution: evaluated by Pinocchio
    value = warm._batch.last_kinematics[1].copy()
    again = warm.solve_batch(moved, starts)
    fresh = IKSolver(NOMINAL4, TASK).solve_batch(moved, starts)
    assert again.status == fresh.status and again.counts() == {CONVERGED: len(ref)}
    np.testing.assert_allclose(again.theta, fresh.theta, atol=1e-12)
    np.testing.assert_allclose(value[1:], ref[1:], atol=1e-10)  # the kept task values: F(theta)
    # the cache is used once and replaced by the new batch's kinematics
    np.testing.assert_array_equal(warm._batch.last_kinematics[0], again.theta)
    assert warm._batch.last_kinematics[4].all()


def test_cached_kinematics_equal_a_fresh_evaluation():
    ref = figure_eight()
    solver = IKSolver(NOMINAL4, TASK)
    starts = solver.solve_path(ref).theta.copy()
    starts[[3, 20]] += 2e-3  # two rows not among the last solutions
    moved = ref[::-1].copy()
    r, jac, j6 = solver._batch._cached_kinematics(starts, moved)
    r_ref, jac_ref, j6_ref = solver.kinematics.residuals(starts, moved)
    np.testing.assert_allclose(r, r_ref, atol=1e-12)
    np.testing.assert_allclose(jac, jac_ref, atol=1e-15)
    np.testing.assert_allclose(j6, j6_ref, atol=1e-15)
    assert solver._batch._cached_kinematics(starts, moved) is None  # used once
    # the returned joints belong to the caller: changing them in place cannot fool the cache
    batch = solver.solve_batch(moved, starts)
    batch.theta[:] += 1e-3
    assert solver._batch._cached_kinematics(batch.theta, ref) is None  # no row is a last solution
    pose = IKSolver(NOMINAL4, PoseTask())
    assert pose.kinematics.cacheable is False


def test_a_start_that_is_already_a_solution_is_returned_as_is():
    """solve() from its own optimum (with joints on Eq. 23's limits): converged in 0 iterations,
    the same joints; from a point 1e-6 rad away it iterates."""
    ref = figure_eight()
    path = SOLVER4.solve_path(ref)
    on_bound = next(j for j, res in enumerate(path) if res.active)
    for j in (0, on_bound):
        again = SOLVER4.solve(ref[j], path[j].theta)
        assert again.status == CONVERGED and again.iterations == 0
        np.testing.assert_array_equal(again.theta, path[j].theta)
    moved = SOLVER4.solve(ref[0], path[0].theta + 1e-6)
    assert moved.status == CONVERGED and moved.iterations >= 1
