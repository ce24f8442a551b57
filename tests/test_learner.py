"""The learning loop one trial at a time (``Learner``): the same trials as ``run_ilc``, with the
plant anywhere between ``plan`` and ``learn``."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.ik import IKSolver
from ilc_pin.ilc import Learner, run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight

TASK = PlanarTask()
NOMINAL = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
WORN = load_robot(URDF / "planar_4link_worn.urdf", "tool")
REF = figure_eight(n_intervals=20)


def _same(a, b) -> None:
    assert a.index == b.index and a.ik_status == b.ik_status
    for name in ("y_des", "theta", "y", "e"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_stepping_by_hand_gives_the_trials_of_run_ilc():
    plant = KinematicPlant(WORN, TASK)
    whole = run_ilc(IKSolver(NOMINAL, TASK), plant, REF, 0.9, tol=1e-7, max_trials=10, metric="max")
    learner = Learner(IKSolver(NOMINAL, TASK), REF, 0.9, tol=1e-7, max_trials=10, metric="max")
    commands = []
    while learner.stop is None:
        theta = learner.plan()
        commands.append(theta.copy())
        measured = plant.execute(theta)  # the plant is not the learner's business
        learner.learn(measured)
    result = learner.result()
    assert (result.status, result.reason) == (whole.status, whole.reason) == ("converged", whole.reason)
    assert len(result.trials) == len(whole.trials) == len(commands) >= 3
    for a, b, theta in zip(result.trials, whole.trials, commands, strict=True):
        _same(a, b)
        np.testing.assert_array_equal(a.theta, theta)
    np.testing.assert_array_equal(result.next_gamma, whole.next_gamma)
    # each trial from its parts: the IK of its y_des (trial 1 along the path, later ones from the
    # previous trial's joints), the plant's measurement, Eq. 14 for the next y_des
    check = IKSolver(NOMINAL, TASK)
    for k, rec in enumerate(result.trials):
        ik = (
            check.solve_path(rec.y_des)
            if k == 0
            else check.solve_batch(rec.y_des, result.trials[k - 1].theta)
        )
        np.testing.assert_allclose(rec.theta, ik.theta, atol=1e-12)
        np.testing.assert_array_equal(rec.y, plant.execute(rec.theta))
        if k:
            prev = result.trials[k - 1]
            np.testing.assert_allclose(rec.y_des, prev.y_des + 0.9 * (REF - prev.y), atol=1e-15)
    assert result.trials[-1].e_norm < 1e-7 <= result.trials[-2].e_norm


def test_next_desired_poses_follow_eq14():
    learner = Learner(IKSolver(NOMINAL, TASK), REF, 0.5, tol=1e-12, max_trials=5)
    np.testing.assert_array_equal(learner.y_des, REF)  # y_des^1 = y_ref
    assert np.isnan(learner.gamma).all()
    record = learner.learn(KinematicPlant(WORN, TASK).execute(learner.plan()))
    np.testing.assert_allclose(learner.y_des, record.y_des + 0.5 * (REF - record.y), atol=1e-15)
    np.testing.assert_array_equal(learner.warm, record.theta)


def test_a_resumed_learner_continues_where_the_history_ends():
    plant = KinematicPlant(WORN, TASK)
    whole = run_ilc(IKSolver(NOMINAL, TASK), plant, REF, 0.9, tol=1e-12, max_trials=4)
    learner = Learner(IKSolver(NOMINAL, TASK), REF, 0.9, tol=1e-12, max_trials=4, history=whole.trials[:2])
    assert learner.stop is None and len(learner.trials) == 2
    np.testing.assert_allclose(learner.y_des, whole.trials[2].y_des, atol=1e-15)
    while learner.stop is None:
        learner.learn(plant.execute(learner.plan()))
    assert [t.index for t in learner.trials] == [1, 2, 3, 4]
    np.testing.assert_allclose(learner.trials[3].theta, whole.trials[3].theta, atol=1e-9)
    assert learner.result().status == "trial_cap"


def test_a_history_at_the_cap_is_stopped_before_any_trial():
    whole = run_ilc(IKSolver(NOMINAL, TASK), KinematicPlant(WORN, TASK), REF, 0.9, tol=1e-12, max_trials=2)
    learner = Learner(IKSolver(NOMINAL, TASK), REF, 0.9, tol=1e-12, max_trials=2, history=whole.trials)
    assert learner.stop is not None and learner.stop[0] == "trial_cap"
    with pytest.raises(RuntimeError, match="stopped"):
        learner.plan()


def test_learn_without_a_planned_trial_and_result_too_early_are_refused():
    learner = Learner(IKSolver(NOMINAL, TASK), REF, 0.9)
    with pytest.raises(RuntimeError, match="plan"):
        learner.learn(REF)
    with pytest.raises(RuntimeError, match="not stopped"):
        learner.result()
    theta = learner.plan()
    learner.learn(KinematicPlant(WORN, TASK).execute(theta))
    with pytest.raises(RuntimeError, match="plan"):
        learner.learn(REF)  # each planned trial is learnt once
