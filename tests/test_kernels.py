"""The compiled kernels against plain numpy statements of the same formulas, on random data, and
the numpy forms that run before the kernels are compiled against the compiled kernels.

Every test draws from its own seeded generator: its data does not depend on which tests ran before.
"""

import numpy as np
import pytest

from ilc_pin.ik import kernels
from ilc_pin.ik.kernels import dispatch, predict


@pytest.fixture(autouse=True, scope="module")
def _compiled():
    kernels.activate()  # these tests are of the compiled kernels (and compare the numpy forms)
    assert kernels.active()


K, N, M = 23, 5, 2


def _spd(rng, k, n, shift=0.5):
    a = rng.normal(size=(k, n, n))
    return a @ a.transpose(0, 2, 1) + shift * np.eye(n)


def test_convex_on_null_space_is_positive_curvature_on_the_null_space_of_j():
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(K, M, N))
    hess = rng.normal(size=(K, N, N))
    hess = hess + hess.transpose(0, 2, 1)
    hess[:6] += 20.0 * np.eye(N)  # positive definite: convex on any subspace
    hess[6:12] -= 20.0 * np.eye(N)  # negative definite: convex on none
    got = kernels.convex_on_null_space(hess, jac)
    for s in range(K):
        null = np.linalg.svd(jac[s])[2][M:].T  # (N, N - M) basis of null(J)
        reduced = np.linalg.eigvalsh(null.T @ hess[s] @ null)
        assert got[s] == (reduced.min() > 1e-6), (s, reduced)
    assert got[:6].all() and not got[6:12].any()


def test_lagrangian_hessians_symmetrise_j6t_q_j6():
    rng = np.random.default_rng(2)
    j6 = rng.normal(size=(K, 6, N))
    lam = rng.normal(size=(K, M))
    q_map = rng.normal(size=(M, 36))
    base = rng.normal(size=(N, N))
    for strict in (False, True):
        out = kernels.lagrangian_hessians(base, j6, lam, q_map, strict, np.empty((K, N, N)))
        for s in range(K):
            mat = j6[s].T @ (lam[s] @ q_map).reshape(6, 6) @ j6[s]
            upper = np.triu(mat, 1 if strict else 0)
            sym = upper + np.triu(mat, 1).T
            np.testing.assert_allclose(out[s], base + sym, atol=1e-12)


@pytest.mark.slow
def test_held_blocks_move_the_held_steps_to_the_right_hand_side():
    rng = np.random.default_rng(3)
    hess, grad, jac, r = (
        _spd(rng, K, N),
        rng.normal(size=(K, N)),
        rng.normal(size=(K, M, N)),
        rng.normal(size=(K, M)),
    )
    lower, upper = -np.ones(N), np.ones(N)
    theta = rng.uniform(-1, 1, size=(K, N))
    at_lower = rng.random((K, N)) < 0.25
    at_upper = ~at_lower & (rng.random((K, N)) < 0.25)
    theta[at_lower] = -1.0
    theta[at_upper] = 1.0
    h, g, a, b, c = (
        np.empty((K, N, N)),
        np.empty((K, N)),
        np.empty((K, M, N)),
        np.empty((K, M)),
        np.empty((K, N)),
    )
    kernels.held_blocks(hess, grad, jac, r, theta, lower, upper, at_lower, at_upper, h, g, a, b, c)
    for s in range(K):
        fixed = at_lower[s] | at_upper[s]
        free = ~fixed
        cs = np.where(at_lower[s], lower - theta[s], np.where(at_upper[s], upper - theta[s], 0.0))
        np.testing.assert_array_equal(c[s], cs)
        hs = np.where(np.outer(free, free), hess[s], np.diag(fixed.astype(float)))
        np.testing.assert_allclose(h[s], hs, atol=0)
        np.testing.assert_allclose(g[s], np.where(free, grad[s] + hess[s] @ cs, 0.0), atol=1e-13)
        np.testing.assert_allclose(a[s], np.where(free[None, :], jac[s], 0.0), atol=0)
        np.testing.assert_allclose(b[s], -(r[s] + jac[s] @ cs), atol=1e-13)


def _kkt_step(hess, grad, jac, r):
    n, m = len(grad), len(r)
    kkt = np.block([[hess, jac.T], [jac, np.zeros((m, m))]])
    sol = np.linalg.solve(kkt, -np.concatenate([grad, r]))
    return sol[:n], sol[n:]


@pytest.mark.parametrize("solved", [False, True])
def test_blocks_ok_accepts_kkt_steps_and_refuses_broken_ones(solved):
    rng = np.random.default_rng(4)
    hess, grad, jac = _spd(rng, K, N), rng.normal(size=(K, N)), rng.normal(size=(K, M, N))
    r = 1e-2 * rng.normal(size=(K, M))
    theta = np.zeros((K, N))
    x, y = np.empty((K, N)), np.empty((K, M))
    for s in range(K):
        x[s], y[s] = _kkt_step(hess[s], grad[s], jac[s], r[s])
    lower, upper = np.full(N, -10.0), np.full(N, 10.0)
    none = np.zeros((K, N), dtype=bool)
    args = (lower, upper, 20.0, solved, 1e-10)
    assert kernels.blocks_ok(hess, grad, jac, r, theta, x, y, none, none, *args).all()
    # out of the box, or beyond the trust box: refused whatever the status
    assert not kernels.blocks_ok(hess, grad, jac, r, theta + 10.0 - x + 1e-6, x, y, none, none, *args).any()
    big = np.abs(x).max() * 0.5
    tight = kernels.blocks_ok(hess, grad, jac, r, theta, x, y, none, none, lower, upper, big, solved, 1e-10)
    np.testing.assert_array_equal(tight, np.abs(x).max(axis=1) <= big)
    # a held joint whose bound multiplier points outwards is refused; pointing inwards is fine
    stat = np.einsum("kij,kj->ki", hess, x) + grad + np.einsum("kij,ki->kj", jac, y)  # ~0
    held = np.zeros((K, N), dtype=bool)
    held[:, 0] = True
    grad_out = grad.copy()
    grad_out[:, 0] += 1e-3 - stat[:, 0]  # s_0 = +1e-3: pushes a lower bound inwards, an upper outwards
    lo = kernels.blocks_ok(hess, grad_out, jac, r, theta, x, y, held, none, *args)
    hi = kernels.blocks_ok(hess, grad_out, jac, r, theta, x, y, none, held, *args)
    assert lo.all() and not hi.any()
    if not solved:  # the equality and the free stationarity are checked unless ProxSuite vouched
        assert not kernels.blocks_ok(hess, grad, jac, r + 1e-6, theta, x, y, none, none, *args).any()
        assert not kernels.blocks_ok(hess, grad + 1e-6, jac, r, theta, x, y, none, none, *args).any()


@pytest.mark.slow
def test_converged_and_ls_stationarity_match_numpy():
    rng = np.random.default_rng(5)
    k, n, m = 40, 4, 2
    theta = rng.uniform(-1, 1, size=(k, n))
    jac = rng.normal(size=(k, m, n))
    rest, two_w = np.full(n, 1e-3), np.full(n, 2.0)
    lower, upper = np.full(n, -1.0), np.full(n, 1.0)
    theta[::5, 1] = -1.0
    grad = two_w * (theta - rest)
    # multipliers that make half the samples stationary on their free joints
    y = np.array([-np.linalg.lstsq(jac[s].T, grad[s], rcond=None)[0] for s in range(k)])
    y[1::2] += 0.3
    r = np.where(np.arange(k)[:, None] % 3 == 0, 1e-3, 1e-12) * np.ones((k, m))
    x = np.where(np.arange(k)[:, None] % 4 == 0, 1e-12, 1e-3) * np.ones((k, n))
    res, g_out = np.empty(k), np.empty((k, n))
    conv = kernels.converged(theta, r, jac, y, x, rest, two_w, lower, upper, 1e-10, 1e-9, 1e-9, res, g_out)
    np.testing.assert_allclose(res, np.linalg.norm(r, axis=1))
    np.testing.assert_allclose(g_out, grad)
    at_lo, at_hi = theta <= lower, theta >= upper
    for s in range(k):
        lagr = grad[s] + jac[s].T @ y[s]
        lagr = np.where(at_lo[s], np.minimum(lagr, 0), np.where(at_hi[s], np.maximum(lagr, 0), lagr))
        jf = np.where((at_lo[s] | at_hi[s])[None, :], 0.0, jac[s])
        lam = -np.linalg.solve(jf @ jf.T, jf @ grad[s])
        lagr2 = grad[s] + jac[s].T @ lam
        lagr2 = np.where(at_lo[s], np.minimum(lagr2, 0), np.where(at_hi[s], np.maximum(lagr2, 0), lagr2))
        stat2 = np.abs(lagr2).max()
        ls = kernels.ls_stationarity(grad[s][None], jac[s][None], at_lo[s][None], at_hi[s][None])[0]
        assert ls == pytest.approx(stat2, abs=1e-12)
        want = res[s] <= 1e-10 and (np.abs(x[s]).max() <= 1e-9 or np.abs(lagr).max() <= 1e-9 or stat2 <= 1e-9)
        assert conv[s] == want, s
    assert 0 < conv.sum() < k


def test_ls_stationarity_is_infinite_when_the_free_jacobian_is_singular():
    jac = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    held = np.array([[False, True, False]])  # the only column with the second row held
    out = kernels.ls_stationarity(np.ones((1, 3)), jac, held, np.zeros((1, 3), dtype=bool))
    assert out[0] == np.inf


def test_face_guesses_hold_the_pushed_out_joints_and_release_the_pulled_off_ones():
    rng = np.random.default_rng(6)
    k, n, m = 60, 4, 2
    hess, grad, jac = _spd(rng, k, n), rng.normal(size=(k, n)), rng.normal(size=(k, m, n))
    y = rng.normal(size=(k, m))
    lower, upper = -np.ones(n), np.ones(n)
    theta = rng.uniform(-1, 1, size=(k, n))
    at_lower = rng.random((k, n)) < 0.3
    at_upper = ~at_lower & (rng.random((k, n)) < 0.3)
    theta[at_lower], theta[at_upper] = -1.0, 1.0
    x = rng.normal(scale=0.4, size=(k, n))
    rows = np.arange(0, k, 2)
    trust, push = 0.8, 1e-10
    g_lo, g_hi, face = kernels.face_guesses(
        hess, grad, jac, theta, x, y, at_lower, at_upper, lower, upper, trust, push, rows
    )
    # the same in numpy
    new = theta[rows] + x[rows]
    below, above = new < lower, new > upper
    stat = (
        np.einsum("kij,kj->ki", hess[rows], x[rows])
        + grad[rows]
        + np.einsum("kij,ki->kj", jac[rows], y[rows])
    )
    off_lo, off_hi = at_lower[rows] & (stat < -push), at_upper[rows] & (stat > push)
    want_lo, want_hi = (at_lower[rows] & ~off_lo) | below, (at_upper[rows] & ~off_hi) | above
    want = (below | above | off_lo | off_hi).any(axis=1)
    want &= np.abs(x[rows]).max(axis=1) <= trust
    want &= (~(want_lo | want_hi)).sum(axis=1) >= m
    np.testing.assert_array_equal(g_lo, want_lo)
    np.testing.assert_array_equal(g_hi, want_hi)
    np.testing.assert_array_equal(face, want)
    assert 0 < face.sum() < len(rows)


def test_ls_multipliers_make_the_lagrangian_gradient_orthogonal_to_the_rows_of_j():
    rng = np.random.default_rng(7)
    grad, jac = rng.normal(size=(K, N)), rng.normal(size=(K, M, N))
    jac[3] = 0.0  # singular J J^T: flagged, multipliers 0
    lam, ok = kernels.ls_multipliers(grad, jac)
    assert not ok[3] and (lam[3] == 0).all() and ok[np.arange(K) != 3].all()
    for s in np.flatnonzero(ok):
        np.testing.assert_allclose(jac[s] @ (grad[s] + jac[s].T @ lam[s]), 0.0, atol=1e-10)
        np.testing.assert_allclose(lam[s], -np.linalg.solve(jac[s] @ jac[s].T, jac[s] @ grad[s]), rtol=1e-10)


def test_kernels_still_compile_where_numba_cannot_cache():
    """A function numba finds no cache location for (here: no source file) is compiled in memory."""
    namespace: dict = {}
    exec("def double(a):\n    return 2.0 * a\n", namespace)  # noqa: S102 - a function without a file
    compiled = dispatch._jit(namespace["double"])
    assert compiled(1.25) == 2.5
    assert compiled.__class__.__name__ == "CPUDispatcher"


def _arms():
    from conftest import URDF

    from ilc_pin.robot import load_robot
    from ilc_pin.robots import load_example_robot

    return [load_robot(URDF / "planar_4link_nominal.urdf", "tool"), load_example_robot("panda")]


def test_position_second_order_term_matches_finite_differences():
    rng = np.random.default_rng(8)
    import pinocchio as pin

    for robot in _arms():
        for _ in range(3):
            q = rng.uniform(np.maximum(robot.lower, -2), np.minimum(robot.upper, 2))
            d = rng.normal(size=robot.nq)

            def pos(qq, robot=robot):
                pin.framesForwardKinematics(robot.model, robot.data, qq)
                return robot.data.oMf[robot.frame_id].translation.copy()

            pin.computeJointJacobians(robot.model, robot.data, q)
            pin.updateFramePlacement(robot.model, robot.data, robot.frame_id)
            j6 = pin.getFrameJacobian(robot.model, robot.data, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
            out = np.empty(3)
            predict._position_second_order(j6, d, 3, out)
            h = 1e-4
            fd = (pos(q + h * d) + pos(q - h * d) - 2 * pos(q)) / h**2
            np.testing.assert_allclose(out, fd, atol=2e-5 * (1 + np.abs(fd).max()))


def test_predicted_steps_corrected_to_second_order_land_nearer_the_targets():
    """predict_steps on the 4-link arm: targets 0.1 m from the current tool positions; with two
    second-order corrections the predictions' residuals are far below a plain SQP step's, the
    predictions stay in the box, and rows not asked for are left alone."""
    rng = np.random.default_rng(9)
    from conftest import URDF

    from ilc_pin.ik import IKSolver
    from ilc_pin.ik.step import PUSH_TOL, SNAP
    from ilc_pin.robot import load_robot
    from ilc_pin.task import PlanarTask

    robot = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
    solver = IKSolver(robot, PlanarTask())
    kin = solver.kinematics
    k = 30
    theta = rng.uniform(robot.lower * 0.8, robot.upper * 0.8, size=(k, robot.nq))
    pos, _, _ = kin.residuals(theta, np.zeros((k, 2)))
    angle = rng.uniform(0, 2 * np.pi, k)
    targets = pos + 0.1 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    r, jac, j6 = kin.residuals(theta, targets)
    grad = (2.0 * solver.weights) * (theta - solver.theta_rest)
    lam, _ = kernels.ls_multipliers(grad, jac)
    hess = kin.curvature_many(j6, lam, solver.cost_hessian)
    use = kernels.convex_on_null_space(hess, jac)
    use[:3] = False
    residual = {}
    for corrections in (0, 2):
        pred, mult = theta.copy(), lam.copy()
        found = kernels.predict_steps(
            hess,
            grad,
            jac,
            r,
            theta,
            j6,
            robot.lower,
            robot.upper,
            0.5,
            SNAP,
            PUSH_TOL,
            corrections,
            use,
            pred,
            mult,
        )
        assert not found[:3].any()
        np.testing.assert_array_equal(pred[~found], theta[~found])
        assert ((pred >= robot.lower) & (pred <= robot.upper)).all()
        residual[corrections] = np.linalg.norm(kin.residuals(pred, targets)[0], axis=1)[found]
        assert found.sum() >= 8, (use.sum(), found.sum())  # 13 of the 18 convex ones here
    assert np.median(residual[2]) < 0.2 * np.median(residual[0])


@pytest.mark.slow
def test_fused_round_kernels_compose_the_tested_ones():
    """advance, accept_steps and round_end are the tested kernels chained (same numbers)."""
    rng = np.random.default_rng(10)
    k, n, m = 30, 4, 2
    lower, upper = -np.ones(n), np.ones(n)
    new = rng.uniform(-1.2, 1.2, size=(k, n))
    theta_all, iters = np.zeros((40, n)), np.zeros(40, dtype=int)
    idx = rng.choice(40, size=k, replace=False)
    th = kernels.advance(new, lower, upper, idx, theta_all, iters)
    np.testing.assert_array_equal(th, np.clip(new, lower, upper))
    np.testing.assert_array_equal(theta_all[idx], th)
    assert iters.sum() == k and (iters[idx] == 1).all()

    hess, grad, jac = _spd(rng, k, n), rng.normal(size=(k, n)), rng.normal(size=(k, m, n))
    r, y = 1e-3 * rng.normal(size=(k, m)), rng.normal(size=(k, m))
    at_lower = rng.random((k, n)) < 0.2
    at_upper = ~at_lower & (rng.random((k, n)) < 0.2)
    c, x_qp = rng.normal(scale=0.1, size=(k, n)), rng.normal(scale=0.1, size=(k, n))
    x, stepped, ok = kernels.accept_steps(
        x_qp, c, hess, grad, jac, r, th, y, at_lower, at_upper, lower, upper, 0.5, False, 1e-10
    )
    np.testing.assert_array_equal(x, np.where(at_lower | at_upper, c, x_qp))
    np.testing.assert_array_equal(stepped, th + x)
    want = kernels.blocks_ok(
        hess, grad, jac, r, th, x, y, at_lower, at_upper, lower, upper, 0.5, False, 1e-10
    )
    np.testing.assert_array_equal(ok, want)

    j6 = rng.normal(size=(k, 6, n))
    q_map = rng.normal(size=(m, 36))
    rest, two_w, hess0 = np.full(n, 1e-3), np.full(n, 2.0), 2.0 * np.eye(n)
    r[::3] *= 1e-9  # some samples within tol, with a step below step_tol: converged
    x = x.copy()
    x[::3] = 0.0
    args = (rest, two_w, lower, upper, 1e-10, 1e-9, 1e-9)
    conv, keep, hess_next, res, g = kernels.round_end(th, r, jac, j6, y, x, *args, 0.3, hess0, q_map, False)
    res_ref, g_ref = np.empty(k), np.empty((k, n))
    np.testing.assert_array_equal(conv, kernels.converged(th, r, jac, y, x, *args, res_ref, g_ref))
    np.testing.assert_array_equal(res, res_ref)
    np.testing.assert_array_equal(g, g_ref)
    full = kernels.lagrangian_hessians(hess0, j6, y, q_map, False, np.empty((k, n, n)))
    open_ = ~conv & (res <= 0.3)
    np.testing.assert_array_equal(keep, open_ & kernels.convex_on_null_space(full, jac))
    np.testing.assert_allclose(hess_next[open_], full[open_], atol=0)
    assert 0 < conv.sum() < k and 0 < keep.sum() < open_.sum()  # every branch taken


@pytest.mark.slow
def test_path_step_is_the_hessian_and_the_face_step():
    rng = np.random.default_rng(11)
    k, n, m = 10, 4, 2
    hess0 = 2.0 * np.eye(n)
    two_w, rest = np.full(n, 2.0), np.full(n, 1e-3)
    lower, upper = -np.ones(n), np.ones(n)
    q_map = 0.1 * rng.normal(size=(m, 36))
    found_any = False
    for _ in range(k):
        theta = rng.uniform(-0.9, 0.9, n)
        j6, lam = rng.normal(size=(6, n)), rng.normal(size=m)
        jac, r = rng.normal(size=(m, n)), 0.05 * rng.normal(size=m)
        out = np.empty(n + m)
        found, hess, grad = kernels.path_step(
            hess0, q_map, False, two_w, rest, j6, lam, jac, r, theta, lower, upper, 0.5, 1e-9, 1e-10, out
        )
        want_h = kernels.lagrangian_hessians(hess0, j6[None], lam[None], q_map, False, np.empty((1, n, n)))[0]
        np.testing.assert_array_equal(hess, want_h)
        np.testing.assert_array_equal(grad, two_w * (theta - rest))
        step, mult = np.empty(n), np.empty(m)
        want = kernels.face_step(hess, grad, jac, r, theta, lower, upper, 0.5, 1e-9, 1e-10, step, mult)
        assert found == want
        if found:
            found_any = True
            np.testing.assert_array_equal(out[:n], np.clip(theta + step, lower, upper))
            np.testing.assert_array_equal(out[n:], mult)
    assert found_any


def test_the_numpy_forms_are_the_compiled_kernels():
    """What the single-sample IK runs before compiling (``numpy=`` of :func:`dispatch.kernel`)
    computes what the compiled kernels do, singular cases included."""
    rng = np.random.default_rng(11)
    for n, m in ((4, 2), (7, 6), (6, 3)):
        k = 9
        j6, lam = rng.normal(size=(k, 6, n)), rng.normal(size=(k, m))
        q_map, base = rng.normal(size=(m, 36)), rng.normal(size=(n, n))
        for strict in (False, True):
            want = kernels.lagrangian_hessians.compiled(base, j6, lam, q_map, strict, np.empty((k, n, n)))
            got = kernels.lagrangian_hessians.numpy(base, j6, lam, q_map, strict, np.empty((k, n, n)))
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        hess = rng.normal(size=(k, n, n))
        hess = hess + hess.transpose(0, 2, 1)
        hess[:3] += 20 * np.eye(n)
        hess[3:6] -= 20 * np.eye(n)
        jac = rng.normal(size=(k, m, n))
        jac[7] = 0.0  # singular
        got, want = (
            kernels.convex_on_null_space.numpy(hess, jac),
            kernels.convex_on_null_space.compiled(hess, jac),
        )
        for s in range(k):  # where the curvature on null(J) is clearly positive or negative
            null = np.linalg.svd(jac[s])[2][m:].T if jac[s].any() else np.eye(n)
            reduced = np.linalg.eigvalsh(null.T @ hess[s] @ null).min()
            if abs(reduced) > 1e-3:
                assert got[s] == want[s] == (reduced > 0), (n, m, s, reduced)
        grad = rng.normal(size=(k, n))
        (lam_n, ok_n), (lam_c, ok_c) = (
            f(grad, jac) for f in (kernels.ls_multipliers.numpy, kernels.ls_multipliers.compiled)
        )
        np.testing.assert_array_equal(ok_n, ok_c)
        assert not ok_n[7]
        np.testing.assert_allclose(lam_n, lam_c, rtol=1e-10, atol=1e-12)
        at_lower = rng.random((k, n)) < 0.25
        at_upper = ~at_lower & (rng.random((k, n)) < 0.25)
        got = kernels.ls_stationarity.numpy(grad, jac, at_lower, at_upper)
        want = kernels.ls_stationarity.compiled(grad, jac, at_lower, at_upper)
        for s in range(k):
            free = jac[s][:, ~(at_lower[s] | at_upper[s])]
            sigma = np.linalg.svd(free, compute_uv=False) if free.size else np.zeros(1)
            if len(sigma) == m and sigma.min() > 1e-6:  # full row rank: the same certificate
                assert got[s] == pytest.approx(want[s], rel=1e-9, abs=1e-12), (n, m, s)
            else:  # rank deficient: the numpy form says so; neither certifies a KKT point
                assert got[s] == np.inf and not want[s] <= 1e-6, (n, m, s, want[s])


@pytest.mark.slow
def test_kernels_compile_on_demand_only():
    """Importing the IK loads no numba; a trial below WORK_FROM samples does not compile, one of
    WORK_FROM samples does."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from ilc_pin.ik import IKSolver, kernels\n"
        "from ilc_pin.ilc import solve_trial\n"
        "from ilc_pin.robot import load_robot\n"
        "from ilc_pin.task import PlanarTask\n"
        "from ilc_pin.bundled import bundled_urdf\n"
        "from ilc_pin.trajectory import figure_eight\n"
        "s = IKSolver(load_robot(bundled_urdf('planar_4link_nominal'), 'tool'), PlanarTask())\n"
        "solve_trial(s, figure_eight(), None, np.full(4, 1e-3))\n"
        "print('numba' in sys.modules, 'scipy' in sys.modules, kernels.active())\n"
        "solve_trial(s, figure_eight(n_intervals=kernels.WORK_FROM), None, np.full(4, 1e-3))\n"
        "print('numba' in sys.modules, kernels.active())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False", "False", "True", "True"]


def test_the_work_decides_when_to_compile(monkeypatch):
    """Rent or buy, by the run's own work: a trial compiles once the samples of its run's trials
    so far and its own reach WORK_FROM (so a resumed run chooses as the uninterrupted one), or
    within a declared workload (reproduce's sweeps); ILC_PIN_KERNELS decides at once."""
    monkeypatch.delenv("ILC_PIN_KERNELS", raising=False)
    work = dispatch.WORK_FROM
    assert dispatch.forced() is None
    assert not dispatch.worth_compiling(61) and dispatch.worth_compiling(work)
    assert dispatch.worth_compiling(61, done=work - 61) and not dispatch.worth_compiling(61, done=work - 62)
    # the 1221-sample figure-eight: trials 1-4 in numpy, trial 5 compiled
    assert [dispatch.worth_compiling(1221, done=1221 * k) for k in range(5)] == [False] * 4 + [True]
    with dispatch.expecting(work):
        assert dispatch.worth_compiling(61)
        with dispatch.expecting(10):  # a smaller declaration inside keeps the larger one
            assert dispatch.worth_compiling(61)
        assert dispatch.worth_compiling(61)
    assert not dispatch.worth_compiling(61)  # the declaration ends with its block
    for mode, want in (("numpy", False), ("compiled", True)):
        monkeypatch.setenv("ILC_PIN_KERNELS", f" {mode.upper()} ")
        assert dispatch.forced() == mode
        assert dispatch.worth_compiling(61) is want and dispatch.worth_compiling(10**6) is want
        with dispatch.expecting(10**6):
            assert dispatch.worth_compiling(61) is want
    monkeypatch.setenv("ILC_PIN_KERNELS", "auto")
    assert dispatch.forced() is None and not dispatch.worth_compiling(61)


def test_an_unknown_kernel_mode_is_refused_before_anything_runs(monkeypatch, tmp_path, capsys):
    """A typo in ILC_PIN_KERNELS must not pass for a choice: the library raises, the CLI refuses
    in one line (exit 2) before it writes anything; the modes' case does not matter."""
    import importlib

    from ilc_pin.errors import ConfigurationError

    cli = importlib.import_module("ilc_pin.cli.main")
    assert cli.KERNEL_MODES == dispatch.MODES
    monkeypatch.setenv("ILC_PIN_KERNELS", "compield")
    with pytest.raises(ConfigurationError, match="compield"):
        dispatch.forced()
    out = tmp_path / "run"
    assert cli.main(["run", "--max-trials", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "ILC_PIN_KERNELS='compield'" in err and "auto, compiled, numpy" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []
    monkeypatch.setenv("ILC_PIN_KERNELS", "NumPy")
    assert dispatch.forced() == "numpy"


def test_reproduce_declares_its_work_and_a_study_compiles_unless_told_numpy(monkeypatch, tmp_path):
    """What the CLI page says of `auto`: reproduce's experiments run inside a declared workload
    (their small trials compile), which ends with it; a study's workers compile unless
    ILC_PIN_KERNELS=numpy."""
    import argparse
    import importlib

    from ilc_pin.paper import report
    from ilc_pin.runs.settings import merge
    from ilc_pin.studies.design import StudyDesign
    from ilc_pin.studies.runner import StudyContext, make_spec

    monkeypatch.delenv("ILC_PIN_KERNELS", raising=False)
    reproduce = importlib.import_module("ilc_pin.cli.reproduce")
    seen = []

    def probe(ctx):
        seen.append(dispatch.worth_compiling(61))
        return {}, []

    monkeypatch.setattr(reproduce, "EXPERIMENTS", [("probe", "the kernel choice inside reproduce", probe)])
    monkeypatch.setattr(report, "write_report", lambda out, *a, **k: out / "REPORT.md")
    parser = argparse.ArgumentParser()
    reproduce.add_arguments(parser)
    assert reproduce.run(parser.parse_args(["--out", str(tmp_path / "rep")])) == 0
    assert seen == [True] and not dispatch.worth_compiling(61)
    spec = make_spec(merge({"max_trials": 2}), StudyDesign(1, 0.005, 0.0, 7, (1.0,), ("paper",), (0.0,)))
    assert StudyContext.build(spec).batched is True
    monkeypatch.setenv("ILC_PIN_KERNELS", "numpy")
    assert StudyContext.build(spec).batched is False


def test_reproduce_declares_the_work_it_does(reproduced):
    """``reproduce --fast`` solves about the samples it declares (within 20 %), under
    ``WORK_FROM``: sample by sample, no trial batched (numba's start-up would cost more than it
    saves); the full ``reproduce`` declares more than ``WORK_FROM`` (its trials compile)."""
    from conftest import REPRODUCED_WORK

    from ilc_pin.cli.reproduce import REPRODUCE_WORK

    assert reproduced[1] == 0
    declared = REPRODUCE_WORK[True]
    assert 0.8 <= REPRODUCED_WORK["solve"] / declared <= 1.2, REPRODUCED_WORK
    assert REPRODUCED_WORK["solve_batch"] == REPRODUCED_WORK["solve_path"] == 0
    assert declared < dispatch.WORK_FROM <= REPRODUCE_WORK[False]
