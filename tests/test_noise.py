"""Learning from noisy measurements (issue 14): the error floor, the plateau rule, divergence that
noise alone does not trigger, the noise estimate, gain schedules and unmeasured samples.

Seeded: the worn 4-link arm on the figure-eight (61 samples, xy) measured with 0.1 mm of
Gaussian noise per coordinate (:class:`~ilc_pin.plant.NoisyPlant`, one seed per run).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.errors import InvalidGain
from ilc_pin.gains import ScheduledGain, make_schedule
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import Learner
from ilc_pin.plant import KinematicPlant, NoisyPlant
from ilc_pin.robot import load_robot
from ilc_pin.stopping import CONVERGED, DIVERGED, PLATEAU, noise_level, stop_reason
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight

TASK = PlanarTask()
NOM = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
WORN = load_robot(URDF / "planar_4link_worn.urdf", "tool")
REF = figure_eight()
TRUE = KinematicPlant(WORN, TASK)
THETA0 = np.full(4, 1e-3)
SIGMA = 1e-4  # [m per coordinate]


def _learn(gain, seed, *, trials=30, tol=1e-12, noisy=True, plateau=None, plant=None) -> Learner:
    learner = Learner(
        IKSolver(NOM, TASK), REF, gain, tol=tol, max_trials=trials, metric="max", theta0=THETA0,
        noisy=noisy, plateau=plateau,
    )  # fmt: skip
    plant = plant or NoisyPlant(TRUE, TASK, SIGMA, seed)
    while learner.stop is None:
        learner.learn(plant.execute(learner.plan()))
    return learner


def _predict(theta):
    return np.array([TASK.measure(NOM, q) for q in theta])


@pytest.mark.parametrize("gamma", [1.0, 0.5])
@pytest.mark.slow
def test_the_arms_error_settles_at_sigma_sqrt_gamma_over_2_minus_gamma(gamma):
    """The README's floor: per coordinate ``sigma sqrt(gamma / (2 - gamma))`` for a perfect model
    (the worn arm is not one: measured 1.10 at gamma 1 and 0.62 at 0.5 against 1 and 0.58)."""
    errors = []
    for seed in range(3):
        learner = _learn(gamma, seed)
        errors += [REF - TRUE.execute(t.theta) for t in learner.trials[12:]]  # settled: 12 trials on
    floor = float(np.concatenate(errors).std()) / SIGMA
    assert floor == pytest.approx(math.sqrt(gamma / (2 - gamma)), rel=0.15)


@pytest.mark.slow
def test_noise_level_estimates_sigma_and_reads_high_without_the_model():
    """With the nominal model's prediction the scatter of two trials gives sigma (measured 1.05
    sigma); without, at gain 1, sqrt(3) sigma (the correction between the trials)."""
    with_model, without = [], []
    for seed in range(3):
        trials = _learn(1.0, seed).trials
        for k in range(13, 31):
            with_model.append(noise_level(trials[:k], _predict))
            without.append(noise_level(trials[:k]))
    assert np.mean(with_model) / SIGMA == pytest.approx(1.0, rel=0.12)
    assert np.mean(without) / SIGMA == pytest.approx(math.sqrt((1 + 4 + 1) / 2), rel=0.12)
    assert noise_level(_learn(1.0, 0, trials=1).trials) is None  # one trial: no scatter


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.slow
def test_a_noisy_run_below_its_floor_stops_on_the_plateau_never_as_diverged(seed):
    learner = _learn(1.0, seed, trials=40, tol=1e-9, plateau=0.2)
    status, reason = learner.stop
    assert status == PLATEAU, reason
    assert len(learner.trials) <= 15
    assert reason.startswith("no improvement beyond the noise over the last 3 trials")
    sigma = float(reason.split("noise level about ")[1].split()[0])
    assert sigma == pytest.approx(SIGMA, rel=0.3)
    # the guard matters: read as noise-free, the same measurements look like a divergence
    plain = _learn(1.0, seed, trials=40, tol=1e-9, noisy=False)
    assert plain.stop[0] == DIVERGED


def test_noise_free_runs_keep_converging_under_the_noise_rules():
    """``noisy=True`` on exact measurements: the plateau rule does not cut a converging run."""
    learner = _learn(0.9, 0, trials=20, tol=1e-9, plateau=0.2, plant=TRUE)
    plain = _learn(0.9, 0, trials=20, tol=1e-9, noisy=False, plant=TRUE)
    assert learner.stop[0] == plain.stop[0] == CONVERGED
    assert len(learner.trials) == len(plain.trials) == 10


def test_stop_reason_rules():
    assert stop_reason([1.0, 0.5, 1e-7], 1e-6, 3)[0] == CONVERGED
    assert stop_reason([1.0, 0.5, 1e-7], 1e-6, 3, unmeasured=2) is None  # not while unmeasured
    assert stop_reason([1.0, float("nan")], 1e-6, 3)[0] == DIVERGED
    grew = [1.0, 0.1, 0.11, 0.12, 0.13]
    assert stop_reason(grew, 1e-6, 3)[0] == DIVERGED  # noise-free: 3 trials of growth
    assert stop_reason(grew, 1e-6, 3, noisy=True, plateau=None) is None  # noisy: below 2 x best
    assert stop_reason([1.0, 0.1, 0.15, 0.19, 0.21], 1e-6, 3, noisy=True, plateau=None)[0] == DIVERGED
    flat = [1.0, 0.1, 0.09, 0.095, 0.085]  # 0.085 is not 20 % below 0.1
    assert stop_reason(flat, 1e-6, 3, noisy=True)[0] == PLATEAU
    assert stop_reason(flat, 1e-6, 3) is None  # noise-free: no plateau rule
    assert stop_reason([1.0, 0.1, 0.09, 0.095, 0.079], 1e-6, 3, noisy=True) is None  # 21 % better
    status, reason = stop_reason(flat, 0.087, 3, noisy=True, unmeasured=4)
    assert status == PLATEAU and "below tol, but 4 samples of the last trial were not measured" in reason


@pytest.mark.slow
def test_a_gain_schedule_gives_each_correction_its_gain_and_lowers_the_floor():
    schedule = make_schedule("1, 0.5,0.25")
    assert isinstance(schedule, ScheduledGain)
    values = [float(schedule.value(REF, REF, 2, trial=k)[0]) for k in range(1, 6)]
    assert values == [1.0, 0.5, 0.25, 0.25, 0.25]
    learner = _learn(schedule, 0, trials=12)
    assert [float(t.gamma[0]) for t in learner.trials[1:5]] == [1.0, 0.5, 0.25, 0.25]
    scheduled, fixed = [], []
    for seed in range(3):
        # settled: at gain 0.25 the worn arm's error falls by 0.75 per trial, so 20 trials on
        scheduled += [REF - TRUE.execute(t.theta) for t in _learn(schedule, seed, trials=40).trials[20:]]
        fixed += [REF - TRUE.execute(t.theta) for t in _learn(1.0, seed, trials=40).trials[20:]]
    ratio = float(np.concatenate(scheduled).std() / np.concatenate(fixed).std())
    assert ratio < 0.45  # measured 0.36; sqrt(0.25 / 1.75) = 0.38 for a perfect model
    for bad in ("", " , ", "1,0", "1,x", "1,nan"):
        with pytest.raises(InvalidGain):
            make_schedule(bad)


def test_unmeasured_samples_keep_their_desired_pose_and_block_convergence():
    learner = Learner(IKSolver(NOM, TASK), REF, 1.0, tol=1.0, max_trials=5, metric="max", theta0=THETA0)
    y = TRUE.execute(learner.plan())
    y[[3, 40]] = np.nan  # occluded
    desired = learner.y_des.copy()
    record = learner.learn(y)
    assert record.unmeasured == 2 and np.isfinite(record.norms["max"])
    assert learner.stop is None  # the error is below tol = 1 m, but two samples were not measured
    np.testing.assert_array_equal(learner.y_des[[3, 40]], desired[[3, 40]])
    moved = np.delete(np.arange(len(REF)), [3, 40])
    assert np.abs(learner.y_des[moved] - desired[moved]).max() > 1e-3
    learner.learn(TRUE.execute(learner.plan()))
    assert learner.stop[0] == CONVERGED
