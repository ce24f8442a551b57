"""The single-sample IK without compiled kernels: its one-sample numpy forms compute what the
kernels' numpy forms compute, bit for bit, and its solves are the compiled ones (to the solver's
tolerances) on the paper's problem A and on the Panda."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ilc_pin.ik import kernels
from ilc_pin.ik.kernels import single
from ilc_pin.ik.kinematics import _POSE_Q, _VECTOR_Q


def _q_map(tables, dim):
    idx, src, sgn = tables
    used = src < dim
    q_map = np.zeros((dim, 36))
    q_map[src[used], idx[used]] = sgn[used]
    return q_map


def _same(a, b):
    """Equal bit for bit (the sign of a zero and NaNs included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("n, m", [(4, 2), (7, 6), (6, 3), (2, 2), (7, 3)])
def test_one_sample_forms_are_the_numpy_forms_bit_for_bit(n, m):
    """Every one-sample form against the kernel's numpy form on a batch of one (what the solver
    ran before): the same bits, on random, singular, convex and non-convex cases."""
    rng = np.random.default_rng(100 * n + m)
    base = np.diag(2.0 + rng.random(n)) + 1e-9 * np.eye(n)  # a cost Hessian: no -0.0
    for case in range(40):
        j6 = rng.normal(size=(6, n))
        jac = j6[:m].copy() if case % 3 else rng.normal(size=(m, n))
        if case % 7 == 0:
            jac[-1] = 0.0  # J J^T singular
        grad, lam = rng.normal(size=n), rng.normal(size=m) * 10 ** rng.uniform(-3, 2)
        at_lower = rng.random(n) < 0.3
        at_upper = ~at_lower & (rng.random(n) < 0.3)
        # the least-squares multipliers and the KKT certificate
        lam_np, ok = kernels.ls_multipliers.numpy(grad[None], jac[None])
        with np.errstate(invalid="ignore"):  # as in a solve: a failed factorisation is NaNs
            assert _same(single.multipliers(grad, jac), lam_np[0])
            got = single.stationarity(grad, jac, at_lower, at_upper)
        assert ok[0] == (case % 7 != 0)
        want = kernels.ls_stationarity.numpy(grad[None], jac[None], at_lower[None], at_upper[None])[0]
        assert _same(got, want)
        # the Lagrangian Hessian (both tasks' tables) and its convexity on null(J)
        for tables, dim, strict in ((_VECTOR_Q, min(m, 3), False), (_POSE_Q, m, True)):
            q_map, lam_d = _q_map(tables, dim), lam[:dim]
            select = single.symmetric_selection(n)
            zero, out = np.zeros((n, n)), np.empty((1, n, n))
            curv = kernels.lagrangian_hessians.numpy(zero, j6[None], lam_d[None], q_map, strict, out)[0]
            assert _same(single.curvature(j6, lam_d, q_map, strict, select), curv)
            hess = single.hessian(base, j6, lam_d, q_map, strict, select)
            assert _same(hess, base + curv)
            for h in (hess, hess - 40.0 * np.eye(n), base):
                with np.errstate(invalid="ignore"):  # as in a solve: a failed factorisation is NaNs
                    got = single.convex(h, jac)
                assert got == kernels.convex_on_null_space.numpy(h[None], jac[None])[0]


def test_the_forms_are_chosen_by_the_kernels_state():
    """Before activation the one-sample numpy forms; once the kernels are compiled, the compiled
    kernels (run in a fresh process: activation is for the whole process)."""
    code = (
        "from ilc_pin.ik.kernels import activate, single\n"
        "print(single.forms().compiled)\n"
        "activate()\n"
        "print(single.forms().compiled)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "True"]


_SOLVE_BOTH = """
import json, sys
import numpy as np
from ilc_pin.bench.problems import problem_a, problem_b
from ilc_pin.ik import IKSolver, kernels

def sample_to_sample(problem):
    ik = IKSolver(problem.robot, problem.task)
    prev, rows = problem.start, []
    for y in problem.samples:
        r = ik.solve(y, prev)
        prev = r.theta
        rows.append([r.theta.tolist(), r.status, r.residual, list(r.active), r.objective])
    return rows

problems = [problem_a(), problem_b(n_samples=40)]
out = {"numpy": [sample_to_sample(p) for p in problems], "numba_loaded": "numba" in sys.modules}
kernels.activate()
out["compiled"] = [sample_to_sample(p) for p in problems]
paths = []
for p in problems:
    ik = IKSolver(p.robot, p.task)
    b = ik.solve_path(p.samples, p.start)
    paths.append([[t.tolist(), s, float(r), np.flatnonzero(a).tolist(), float(o)]
                  for t, s, r, a, o in zip(b.theta, b.status, b.residual, b.active, b.objective)])
out["path"] = paths
print(json.dumps(out))
"""


def test_numpy_and_compiled_solves_agree_on_problem_a_and_the_panda():
    """Problem A (61 samples, Eq. 23's limits, some joints on a bound) and the Panda's SE(3) circle,
    solved sample to sample by ``solve()`` with the numpy forms, again with the compiled kernels,
    and by the compiled trial path: the same statuses and active joints, every residual below
    the solver's ``tol``, the same joints and objective to what the tolerances leave."""
    done = subprocess.run([sys.executable, "-c", _SOLVE_BOTH], capture_output=True, text=True, check=True)
    out = json.loads(done.stdout)
    assert not out["numba_loaded"]  # the numpy solves ran without numba
    for k in range(2):
        ref = out["numpy"][k]
        assert any(row[3] for row in ref) or k == 1  # A's solutions sit on bounds: the face QPs ran
        for other in (out["compiled"][k], out["path"][k]):
            assert len(other) == len(ref)
            for (th, st, res, act, obj), (th2, st2, res2, act2, obj2) in zip(ref, other, strict=True):
                assert st == st2 == "converged"
                assert act == act2
                assert max(res, res2) <= 1e-10  # IKSolver's default tol
                np.testing.assert_allclose(th, th2, rtol=0, atol=1e-8)
                assert obj == pytest.approx(obj2, abs=1e-8)
