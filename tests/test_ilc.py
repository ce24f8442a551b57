"""The learning loop: gains, stop rules, SE(3) corrections, records, observers, resume."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import EQ23, URDF, urdf_limits

from ilc_pin.errors import InvalidGain
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import AdaptiveGain, FixedGain, make_gain, paper_gain, run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask, PoseTask, pose_to_se3
from ilc_pin.trajectory import figure_eight, pointing

TASK = PlanarTask()
NOM2 = load_robot(URDF / "planar_2link_nominal.urdf", "tool")
WORN2 = load_robot(URDF / "planar_2link_worn.urdf", "tool")
NOM4 = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
WORN4 = load_robot(URDF / "planar_4link_worn.urdf", "tool")
SEED2 = np.array([0.5, -1.0])


def _pointing(gamma, **kw):
    kw.setdefault("max_trials", 40)
    return run_ilc(
        IKSolver(NOM2, TASK), KinematicPlant(WORN2, TASK), pointing([1.414, 0.0]), gamma, theta0=SEED2, **kw
    )


def test_first_trial_uses_the_reference_and_the_law_is_eq14():
    result = _pointing(0.7, tol=1e-12, max_trials=4)
    trials = result.trials
    np.testing.assert_allclose(trials[0].y_des, [[1.414, 0.0]])
    for prev, cur in zip(trials, trials[1:], strict=False):
        np.testing.assert_allclose(
            cur.y_des, prev.y_des + 0.7 * (np.array([[1.414, 0.0]]) - prev.y), atol=1e-12
        )
        np.testing.assert_allclose(cur.gamma, [0.7, 0.7])
    for t in trials:  # executed on the worn robot (links 0.9 and 1.25 m in its URDF): its closed form
        q1, q2 = t.theta[0]
        tool = [0.9 * np.cos(q1) + 1.25 * np.cos(q1 + q2), 0.9 * np.sin(q1) + 1.25 * np.sin(q1 + q2)]
        np.testing.assert_allclose(t.y, [tool], atol=1e-12)
        np.testing.assert_allclose(t.e, np.array([[1.414, 0.0]]) - t.y, atol=1e-15)


def test_error_decreases_strictly_for_a_stable_gain_and_converges():
    result = _pointing(0.5, tol=1e-8, metric="max")
    assert result.status == "converged"
    errs = result.errors
    assert all(b < a for a, b in zip(errs, errs[1:], strict=False))
    assert errs[-1] < 1e-8
    assert result.violations == 0
    lower, upper = urdf_limits(URDF / "planar_2link_nominal.urdf", ["joint1", "joint2"])
    assert np.array_equal(upper, [np.pi, np.pi]) and np.array_equal(lower, -upper)  # the URDF's text
    for t in result.trials:
        assert np.all(t.theta >= lower) and np.all(t.theta <= upper)


def test_a_huge_gain_diverges_with_a_clear_status():
    result = _pointing(3.0, tol=1e-8, metric="max")
    assert result.status == "diverged" and "grew for 3 trials in a row" in result.reason
    # stopped at the first trial that ends 3 growing trials (the default patience), not later
    errs = result.errors
    grew = [b > a for a, b in zip(errs, errs[1:], strict=False)]
    assert grew[-3:] == [True, True, True]
    assert not any(all(grew[k : k + 3]) for k in range(len(grew) - 3))


def test_trial_cap_status():
    result = _pointing(0.05, tol=1e-12, max_trials=3)
    assert result.status == "trial_cap" and len(result.trials) == 3
    assert "3" in result.reason


def test_zero_update_when_the_target_is_already_met():
    """Nominal model = plant: trial 1 is already exact, nothing to learn."""
    result = run_ilc(
        IKSolver(NOM4, TASK), KinematicPlant(NOM4, TASK), figure_eight(), 1.0, tol=0.0, max_trials=2
    )
    assert result.trials[0].norms["max"] < 1e-9
    np.testing.assert_allclose(result.trials[1].y_des, result.trials[0].y_des, atol=1e-9)


def test_per_component_gain_scales_each_component():
    result = _pointing((1.0, 0.5), tol=1e-12, max_trials=2)
    t1, t2 = result.trials
    np.testing.assert_allclose(t2.y_des - t1.y_des, np.array([[1.0, 0.5]]) * t1.e, atol=1e-12)


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf"), "abc", "", "1,,2"])
def test_nonsensical_gains_raise_invalid_gain(bad):
    with pytest.raises(InvalidGain):
        make_gain(bad) if isinstance(bad, str) else FixedGain(bad)


def test_gain_with_wrong_number_of_components():
    with pytest.raises(InvalidGain, match="1 or 2"):
        _pointing((1.0, 0.5, 0.2), max_trials=2, tol=1e-12)


def test_paper_gain_is_one_over_max_ratio_and_guards_zero_components():
    y_des = np.array([[2.0, 1.0], [1.0, 1e-9]])
    y = np.array([[2.2, 0.5], [0.9, 5.0]])  # the 5.0 / 1e-9 ratio must be ignored
    assert paper_gain(y_des, y) == pytest.approx(1 / 1.1)
    assert paper_gain(np.zeros((1, 2)), np.ones((1, 2))) == 1.0  # nothing usable: fall back to 1
    assert paper_gain(np.array([[1.0, 1.0]]), np.array([[-1.0, -2.0]])) == 1.0  # max G <= 0


def test_adaptive_gain_on_the_pointing_task_converges_and_records_gamma():
    result = _pointing(AdaptiveGain(), tol=0.01, metric="table1")
    assert result.converged
    t1 = result.trials[0]
    # y_des = (1.414, 0): the y component is guarded, G = x / x_des = 1.520 / 1.414
    expected = 1.414 / t1.y[0, 0]
    np.testing.assert_allclose(result.trials[1].gamma, [expected, expected], rtol=1e-12)


def test_records_hold_everything_and_the_observer_sees_each_trial():
    seen = []
    result = run_ilc(
        IKSolver(NOM4, TASK),
        KinematicPlant(WORN4, TASK),
        figure_eight(),
        0.9,
        tol=1e-6,
        max_trials=10,
        observer=seen.append,
    )
    assert [t.index for t in seen] == list(range(1, len(result.trials) + 1))
    assert seen == result.trials
    for t in result.trials:
        assert (
            t.y_des.shape == (61, 2)
            and t.theta.shape == (61, 4)
            and t.y.shape == (61, 2)
            and t.e.shape == (61, 2)
        )
        assert set(t.norms) >= {"eq15", "table1", "max", "rms", "metric"}
        assert sum(t.ik_status.values()) == 61
        assert t.violations == 0
        assert np.all(np.abs(t.theta) <= np.array(EQ23))  # the paper's limits, not the solver's robot's
        assert t.active_bounds == int(t.active_mask.sum())
    assert result.converged
    assert result.trials[-1].active_bounds > 0  # the limits really bind on this task


def test_resume_from_history_equals_an_uninterrupted_run_to_1e_12():
    """The README: resumed trials match an uninterrupted run to about 1e-12 rad (measured: 0 here)."""
    ref = figure_eight()
    full = run_ilc(IKSolver(NOM4, TASK), KinematicPlant(WORN4, TASK), ref, 0.9, tol=1e-9, max_trials=6)
    first = run_ilc(IKSolver(NOM4, TASK), KinematicPlant(WORN4, TASK), ref, 0.9, tol=1e-9, max_trials=2)
    resumed = run_ilc(  # a new solver and plant, as a resumed process has
        IKSolver(NOM4, TASK),
        KinematicPlant(WORN4, TASK),
        ref,
        0.9,
        tol=1e-9,
        max_trials=6,
        history=first.trials,
    )
    assert len(resumed.trials) == len(full.trials) > 2 and resumed.status == full.status == "converged"
    assert resumed.trials[:2] == first.trials  # the history is kept as given
    for a, b in zip(resumed.trials, full.trials, strict=True):
        np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.y_des, b.y_des, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.e, b.e, rtol=0, atol=1e-12)
        assert a.e_norm == pytest.approx(b.e_norm, rel=1e-9, abs=1e-15)


def test_progress_callback_counts_samples():
    calls = []
    run_ilc(
        IKSolver(NOM4, TASK), KinematicPlant(WORN4, TASK), figure_eight(), 0.9, tol=1.0, max_trials=1,
        progress=lambda done, n: calls.append((done, n)),
    )  # fmt: skip
    # called as samples finish: batched rounds report several at once
    done = [d for d, _ in calls]
    assert {n for _, n in calls} == {61}
    assert done[0] == 1 and done[-1] == 61
    assert all(b > a for a, b in zip(done, done[1:], strict=False))


def test_se3_learning_applies_the_correction_on_the_group():
    """Pose task on the planar arm with a rotated target: T_des^{i+1} = T_des^i Exp(gamma e)."""
    task = PoseTask()
    q_ref = np.array([0.3, 0.4, 0.2, 0.1])
    ref = np.array([task.measure(WORN4, q_ref)])
    result = run_ilc(
        IKSolver(NOM4, task), KinematicPlant(WORN4, task), ref, 0.8, tol=1e-10, metric="max", max_trials=30
    )
    for prev, cur in zip(result.trials, result.trials[1:], strict=False):
        expected = pose_to_se3(prev.y_des[0]) * pin.exp6(0.8 * prev.e[0])
        assert np.allclose(pose_to_se3(cur.y_des[0]).homogeneous, expected.homogeneous, atol=1e-10)
    assert result.converged and result.trials[-1].norms["max"] < 1e-10
