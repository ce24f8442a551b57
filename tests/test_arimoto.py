"""Arimoto's joint-space update (Eq. 2): raw leaves the limits, clamped does not."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.ik import IKSolver
from ilc_pin.ilc import solve_trial
from ilc_pin.paper.arimoto import arimoto_step, run_arimoto
from ilc_pin.plant import KinematicPlant
from ilc_pin.robot import load_robot
from ilc_pin.task import PlanarTask
from ilc_pin.trajectory import figure_eight

TASK = PlanarTask()
NOM4 = load_robot(URDF / "planar_4link_nominal.urdf", "tool")
WORN4 = load_robot(URDF / "planar_4link_worn.urdf", "tool")


def test_step_is_theta_plus_gamma_jt_e():
    theta = np.array([0.2, 0.3, -0.1, 0.05])
    y_ref = np.array([2.0, 2.5])
    y = TASK.measure(NOM4, theta)
    step = arimoto_step(NOM4, TASK, theta, y_ref, y, 0.7)
    _, jac = TASK.residual(NOM4, theta, y_ref)
    np.testing.assert_allclose(step.theta, theta + 0.7 * jac.T @ (y_ref - y))


@pytest.mark.slow
def test_raw_variant_counts_violations_and_clamped_has_none():
    ref = figure_eight()
    theta0, _, _ = solve_trial(IKSolver(NOM4, TASK), ref, None, None)
    plant = KinematicPlant(WORN4, TASK)
    raw = run_arimoto(NOM4, plant, TASK, ref, theta0, 1.5, variant="raw", tol=1e-9, max_trials=5)
    clamped = run_arimoto(NOM4, plant, TASK, ref, theta0, 1.5, variant="clamped", tol=1e-9, max_trials=5)
    assert raw.violations > 0  # the raw update walks through Eq. 23's limits
    assert clamped.violations == 0
    for t in clamped.trials:
        assert NOM4.within_bounds(t.theta)
    # trial 1 is the same commanded trajectory for both
    np.testing.assert_allclose(raw.trials[0].theta, clamped.trials[0].theta)
