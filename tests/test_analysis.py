"""ilc_pin.analysis: eigenvalue criteria, the closed-loop linearisation, sweep bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ilc_pin import analysis
from ilc_pin.errors import InvalidGain
from ilc_pin.ik import IKSolver
from ilc_pin.paper import experiments as paper
from ilc_pin.task import PlanarTask

# the paper's Example 1: worn / nominal link lengths (Section 3.1)
L_RATIOS = (0.9 / 1.0, 1.25 / 1.0)

positive = st.floats(0.05, 20.0, allow_nan=False)


def _similar(eigs, seed=0) -> np.ndarray:
    """A non-symmetric 2x2 matrix with the given real eigenvalues."""
    rng = np.random.default_rng(seed)
    basis = rng.normal(size=(2, 2)) + 2 * np.eye(2)
    return basis @ np.diag(eigs) @ np.linalg.inv(basis)


# ---------------------------------------------------------------------------- eigenvalue criteria
@given(a=positive, b=positive)
def test_stable_bound_and_fastest_gain_for_real_eigenvalues(a, b):
    g = _similar([a, b])
    lo, hi = min(a, b), max(a, b)
    assert analysis.stable_gamma_bound(g) == pytest.approx(2 / hi, rel=1e-9)
    gamma, rho = analysis.fastest_gamma(g)
    assert gamma == pytest.approx(2 / (lo + hi), rel=1e-6)
    assert rho == pytest.approx((hi - lo) / (hi + lo), abs=1e-6)


@given(a=positive, b=positive, frac=st.floats(0.01, 0.99))
def test_spectral_radius_is_below_one_exactly_inside_the_stable_range(a, b, frac):
    g = _similar([a, b], seed=1)
    bound = analysis.stable_gamma_bound(g)
    assert analysis.spectral_radius(g, frac * bound) < 1.0
    assert analysis.spectral_radius(g, bound * (1 + frac)) > 1.0


@given(re=positive, im=st.floats(0.01, 10.0))
@pytest.mark.slow
def test_complex_eigenvalues_bound_is_two_re_over_modulus_squared(re, im):
    g = np.array([[re, -im], [im, re]])  # eigenvalues re +- i im
    bound = analysis.stable_gamma_bound(g)
    assert bound == pytest.approx(2 * re / (re * re + im * im), rel=1e-9)
    assert analysis.spectral_radius(g, 0.999 * bound) < 1.0 < analysis.spectral_radius(g, 1.001 * bound)
    assert analysis.oscillation_onset(g) == 0.0  # a rotating error from the smallest gain on
    gamma, rho = analysis.fastest_gamma(g)
    grid = np.linspace(1e-4, bound, 500)
    assert rho <= min(analysis.spectral_radius(g, x) for x in grid) + 1e-9
    assert 0 < gamma < bound


def test_a_non_positive_eigenvalue_leaves_no_stable_gain():
    g = np.diag([1.1, -0.03])  # the paper's diagonal G at Table 1's trial 3
    assert analysis.stable_gamma_bound(g) == 0.0
    assert all(math.isnan(v) for v in analysis.fastest_gamma(g))
    assert analysis.spectral_radius(g, 0.5) > 1.0


def test_iteration_eigenvalues_and_oscillation_onset():
    g = np.diag(L_RATIOS)
    eig = analysis.iteration_eigenvalues(g, [0.5, 1.0, 2.0])
    assert eig.shape == (3, 2)
    np.testing.assert_allclose(np.sort(eig.real, axis=1), [[0.375, 0.55], [-0.25, 0.1], [-1.5, -0.8]])
    assert analysis.oscillation_onset(g) == pytest.approx(0.8)  # 1 / 1.25
    assert analysis.oscillation_onset(np.diag([-1.0, -2.0])) == math.inf


def test_stacks_of_per_sample_g_take_the_worst_sample():
    stack = np.array([np.diag([1.0, 1.0]), np.diag([0.9, 1.25]), np.diag([1.0, 1.1])])
    assert analysis.stable_gamma_bound(stack) == pytest.approx(1.6)
    assert analysis.spectral_radius(stack, 1.0) == pytest.approx(0.25)


@pytest.mark.parametrize("gamma", [0.0, -1.0, math.nan, math.inf])
def test_bad_gains_raise_invalid_gain(gamma):
    with pytest.raises(InvalidGain):
        analysis.iteration_eigenvalues(np.eye(2), [0.5, gamma])
    with pytest.raises(InvalidGain):
        analysis.spectral_radius(np.eye(2), gamma)


def test_bad_shapes_raise_value_error():
    with pytest.raises(ValueError, match="G must be"):
        analysis.stable_gamma_bound(np.ones((2, 3)))
    with pytest.raises(ValueError, match="square"):
        analysis.closed_loop_jacobian(np.ones((2, 4)), np.ones((2, 4)))


# ---------------------------------------------------------------------------- linearisation
def test_fd_jacobian_of_a_linear_loop_is_exact():
    a = np.array([[2.0, 0.5], [0.1, 1.0]])
    b = np.array([[1.0, 0.3], [-0.2, 0.8]])
    g = analysis.closed_loop_jacobian_fd(
        lambda y, _t: np.linalg.solve(a, y), lambda t: b @ t, np.array([0.3, -0.7]), np.zeros(2)
    )
    np.testing.assert_allclose(g, b @ np.linalg.inv(a), atol=1e-9)


@given(
    t1=st.floats(-3.0, 3.0),
    t2=st.one_of(st.floats(-2.8, -0.3), st.floats(0.3, 2.8)),
)
def test_two_link_closed_loop_eigenvalues_are_the_link_length_ratios(t1, t2):
    nominal, worn = paper.two_link_models()
    task = PlanarTask()
    theta = np.array([t1, t2])
    y_des = task.measure(nominal, theta)
    _, j_nom = task.residual(nominal, theta, y_des)
    _, j_worn = task.residual(worn, theta, y_des)
    g = analysis.closed_loop_jacobian(j_worn, j_nom)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(g).real), L_RATIOS, atol=1e-9)


def test_fd_through_the_real_ik_matches_the_analytic_jacobian():
    nominal, worn = paper.two_link_models()
    task = PlanarTask()
    ik = IKSolver(nominal, task)
    theta = np.array([1.05, -1.74])  # near Table 1's converged trial
    y_des = task.measure(nominal, theta)
    theta = ik.solve(y_des, theta).theta
    _, j_nom = task.residual(nominal, theta, y_des)
    _, j_worn = task.residual(worn, theta, y_des)
    g_fd = analysis.closed_loop_jacobian_fd(
        lambda y, t: ik.solve(y, t).theta, lambda t: task.measure(worn, t), y_des, theta
    )
    np.testing.assert_allclose(g_fd, analysis.closed_loop_jacobian(j_worn, j_nom), atol=1e-6)


def test_paper_diagonal_g_flags_undefined_and_uninformative_entries():
    g, usable = analysis.paper_diagonal_g([1.414, 0.0], [1.520, -0.247])
    assert g[0] == pytest.approx(1.520 / 1.414) and math.isnan(g[1])
    assert usable.tolist() == [True, False]
    g, usable = analysis.paper_diagonal_g([1.268, 0.238], [1.412, -0.007], y_ref=[1.414, 0.0])
    assert g[1] == pytest.approx(-0.007 / 0.238)
    assert usable.tolist() == [True, False]  # y_ref = 0: G_yy -> 0 whatever the robot does


# ---------------------------------------------------------------------------- sweep bookkeeping
def test_trials_to_threshold():
    assert analysis.trials_to_threshold([0.3, 0.05, 0.009], 0.01) == 3
    assert analysis.trials_to_threshold([0.3, 0.2], 0.01) is None
    assert analysis.trials_to_threshold([0.3, 0.05, 0.05], 0.05) is None  # strictly below


@given(errors=st.lists(st.floats(1e-6, 10.0), min_size=1, max_size=8), n=st.integers(1, 8))
def test_threshold_interval_gives_exactly_trial_n(errors, n):
    interval = analysis.threshold_interval(errors, n)
    if interval is None:
        assert n > len(errors) or min(errors[: n - 1], default=math.inf) <= errors[n - 1]
        return
    lo, hi = interval
    for tol in (np.nextafter(lo, math.inf), 0.5 * (lo + min(hi, 2 * lo + 1)), hi):
        if math.isfinite(tol):
            assert analysis.trials_to_threshold(errors, tol) == n


def test_contraction_rate_of_a_geometric_sequence():
    assert analysis.contraction_rate([0.5 * 0.3**k for k in range(8)]) == pytest.approx(0.3)
    assert math.isnan(analysis.contraction_rate([0.1]))


def test_sign_changes_ignores_noise_below_the_floor():
    assert analysis.sign_changes(np.array([[0.1, 0.2], [-0.05, 0.1]]))
    assert not analysis.sign_changes(np.array([[0.1, 0.2], [0.05, 0.1], [0.01, 0.02]]))
    assert not analysis.sign_changes(np.array([[1e-13, 0.1], [-1e-13, 0.05]]))


def test_measured_bound_and_fastest_measured():
    gammas = [0.5, 1.0, 1.5, 1.6, 1.7, 2.0]
    trials = [7, 3, 25, None, None, 30]  # a lucky isolated convergence above the edge is ignored
    assert analysis.measured_bound(gammas, trials) == (1.5, 1.6)
    assert analysis.measured_bound([0.5, 1.0], [4, 3]) == (1.0, None)
    assert math.isnan(analysis.measured_bound([0.5], [None])[0])
    gamma, tied = analysis.fastest_measured([0.9, 0.95, 1.0], [4, 3, 3], [0.002, 0.008, 0.009])
    assert gamma == 0.95 and tied == [0.95, 1.0]
    assert analysis.fastest_measured([0.9, 0.95, 1.0], [4, 3, 3]) == (0.95, [0.95, 1.0])
