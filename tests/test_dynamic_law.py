"""The dynamic law's pieces against what is known independently: a known delay, the simulator's
finite differences, a linear robot whose contraction is known in closed form, and a robot whose
servo is not the one the law models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilc_pin.dynamics import ServoPlant, ServoSettings
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import Learner, Timing, solve_samples
from ilc_pin.laws.lifted import joint_response
from ilc_pin.laws.servo_fit import estimate_delay, identify_servo
from ilc_pin.limits import make_rate_limits
from ilc_pin.robot import load_robot
from ilc_pin.robots import load_example_robot
from ilc_pin.task import PlanarTask, PositionTask
from ilc_pin.timing import quintic, sample_times

PANDA_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])

# a gantry: two prismatic joints in the horizontal plane, 2 kg and 1 kg: its servo loop is linear
GANTRY = """<?xml version="1.0"?>
<robot name="gantry">
  <link name="base"/>
  <link name="carriage">
    <inertial><origin xyz="0 0 0"/><mass value="2"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="head">
    <inertial><origin xyz="0 0 0"/><mass value="1"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="x" type="prismatic"><parent link="base"/><child link="carriage"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1000" velocity="5"/></joint>
  <joint name="y" type="prismatic"><parent link="carriage"/><child link="head"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1000" velocity="5"/></joint>
  <joint name="t" type="fixed"><parent link="head"/><child link="tool"/><origin xyz="0 0 0.1"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def gantry(tmp_path_factory):
    path = tmp_path_factory.mktemp("gantry") / "gantry.urdf"
    path.write_text(GANTRY)
    return load_robot(path, "tool")


def _circle(t: np.ndarray, centre, radius: float) -> np.ndarray:
    phi = 2 * np.pi * quintic(t / t[-1])
    return np.column_stack([centre[0] + radius * np.cos(phi), centre[1] + radius * np.sin(phi)])


# ---------------------------------------------------------------------------- the delay
@pytest.mark.parametrize("delay", [0.0, 0.013, 0.037, 0.1])
def test_the_estimated_delay_is_a_known_pure_delay(delay):
    """A signal and its copy ``delay`` late (interpolated exactly): the estimate is within a tenth
    of a sample (1 ms at 100 Hz)."""
    t = np.arange(0.0, 1.0, 0.01)

    def signal(s):
        return np.column_stack([np.sin(2 * np.pi * 1.3 * s) * np.exp(-s), np.cos(2 * np.pi * 0.7 * s)])

    estimate = estimate_delay(signal(t), signal(t - delay), t)
    assert abs(estimate - delay) < 1e-3


def test_the_identified_servo_is_the_one_that_ran(gantry):
    """The gantry under a 6 Hz, 0.5, 25 ms servo: the bandwidth, damping and delay identified from
    one trial, and from the change between two, within 2 %, 0.02 and 1 ms."""
    task = PlanarTask()
    t = sample_times(1.0, 100)
    y = _circle(t, (0.1, 0.0), 0.2)
    servo = ServoSettings(6.0, 0.5, 0.025)
    plant = ServoPlant(gantry, gantry, task, t, servo)
    solver = IKSolver(gantry, task)
    theta1 = solve_samples(solver, y, None, None)[0]
    y1 = plant.execute(theta1)
    theta2 = solve_samples(solver, y + 0.3 * (y - y1), theta1, None)[0]
    y2 = plant.execute(theta2)
    for trials in ([(theta1, y1)], [(theta1, y1), (theta2, y2)]):
        fit = identify_servo(gantry, task, t, trials).settings
        assert fit.bandwidth_hz == pytest.approx(6.0, rel=0.02)
        assert fit.damping == pytest.approx(0.5, abs=0.02)
        assert fit.delay == pytest.approx(0.025, abs=1e-3)


# ---------------------------------------------------------------------------- the lifted model
def test_the_lifted_joint_response_is_the_simulators_finite_differences():
    """``Psi[:, :, j, k]`` against the Panda simulator's response to a change of command ``(j, k)``
    (central differences; the gains tuned at a fixed configuration, as the linearisation holds
    them), to 1e-5 of the response."""
    panda = load_example_robot("panda")
    task = PositionTask()
    t = sample_times(0.6, 50)
    centre = panda.placement(PANDA_HOME).translation
    phi = 2 * np.pi * quintic(t / t[-1])
    y = np.column_stack(
        [centre[0] + 0.05 * np.cos(phi), centre[1] + 0.05 * np.sin(phi), np.full(len(t), centre[2])]
    )
    theta = solve_samples(IKSolver(panda, task, theta_rest=PANDA_HOME), y, None, PANDA_HOME)[0]
    servo = ServoSettings(5.0, 0.7, 0.013)
    plant = ServoPlant(panda, panda, task, t, servo, tune_at=PANDA_HOME)
    psi = joint_response(panda.model, plant.simulate(theta), t, servo.delay)
    eps = 1e-6
    for j, k in [(0, 1), (3, 2), (12, 0), (12, 6), (29, 3)]:
        up, down = theta.copy(), theta.copy()
        up[j, k] += eps
        down[j, k] -= eps
        plant.execute(up)
        q_up = plant.last_q.copy()
        plant.execute(down)
        fd = (q_up - plant.last_q) / (2 * eps)
        assert np.abs(psi[:, :, j, k] - fd).max() <= 1e-5 * np.abs(fd).max()
    assert np.abs(psi[:10, :, 20, :]).max() == 0.0  # causal: no answer before the command


@pytest.mark.slow
def test_on_a_linear_robot_the_contraction_is_the_one_the_law_predicts(gantry):
    """The gantry's servo loop is linear, so the lifted model is exact once the servo is
    identified: each trial's error is the law's prediction ``(I - G L) e`` (its largest sample
    norm to 1e-3 relative, above the integrator's round-off), and it falls monotonically."""
    task = PlanarTask()
    t = sample_times(0.8, 50)
    y = _circle(t, (0.1, 0.0), 0.2)
    plant = ServoPlant(gantry, gantry, task, t, ServoSettings(4.0, 0.7, 0.02))
    limits = make_rate_limits(gantry)
    learner = Learner(
        IKSolver(gantry, task), y, 1.0, timing=Timing(t, limits), law="dynamic", max_trials=5, tol=1e-12
    )
    errors, predicted = [], []
    while learner.stop is None:
        record = learner.learn(plant.execute(learner.plan()))
        errors.append(float(np.linalg.norm(record.e, axis=1).max()))
        predicted.append(record.forecast["predicted"] if record.forecast else None)
    assert len(errors) >= 3 and all(b < a for a, b in zip(errors, errors[1:], strict=False))
    for got, want in zip(errors[1:3], predicted[1:3], strict=True):
        assert got == pytest.approx(want, rel=1e-3, abs=1e-9)
    assert errors[2] < 1e-3 * errors[0]


@pytest.mark.slow
# ---------------------------------------------------------------------------- at speed
def test_the_dynamic_law_converges_where_eq14_at_the_same_sample_stalls(gantry):
    """The gantry, 30 % heavier than its model, behind a 3 Hz servo with a 40 ms delay: after four
    trials the dynamic law's error is a hundredth of Eq. 14's at the same sample."""
    task = PlanarTask()
    t = sample_times(0.8, 50)
    y = _circle(t, (0.1, 0.0), 0.2)
    heavy = gantry.model.copy()
    for inertia in heavy.inertias:
        inertia.mass *= 1.3
    from dataclasses import replace

    actual = replace(gantry, model=heavy)
    limits = make_rate_limits(gantry)
    finals = {}
    for law in ("paper", "dynamic"):
        plant = ServoPlant(gantry, actual, task, t, ServoSettings(3.0, 0.7, 0.04))
        learner = Learner(
            IKSolver(gantry, task), y, 1.0, timing=Timing(t, limits), law=law, max_trials=4, tol=1e-12
        )
        while learner.stop is None:
            record = learner.learn(plant.execute(learner.plan()))
        finals[law] = float(np.linalg.norm(record.e, axis=1).max())
    assert finals["dynamic"] < 0.01 * finals["paper"]


@pytest.mark.slow
def test_with_noise_and_occluded_samples_the_law_settles_at_the_noise_floor(gantry):
    """The gantry behind its servo, measured with 0.05 mm of noise and 5 samples of every trial
    occluded (NaN): the occluded samples do not count and do not break the model, the error falls
    to the noise floor (a few sigma) and the plateau rule stops the run."""
    from ilc_pin.plant import NoisyPlant

    task = PlanarTask()
    t = sample_times(0.8, 50)
    y = _circle(t, (0.1, 0.0), 0.2)
    sigma = 5e-5
    servo = ServoPlant(gantry, gantry, task, t, ServoSettings(4.0, 0.7, 0.02))
    noisy = NoisyPlant(servo, task, sigma, seed=3)
    limits = make_rate_limits(gantry)
    learner = Learner(
        IKSolver(gantry, task), y, 1.0, timing=Timing(t, limits), law="dynamic", max_trials=12, tol=1e-9,
        noisy=True,
    )  # fmt: skip
    errors = []
    while learner.stop is None:
        measured = noisy.execute(learner.plan())
        measured[[5, 17, 18, 30, 36]] = np.nan
        record = learner.learn(measured)
        assert record.unmeasured == 5
        errors.append(float(np.nanmax(np.linalg.norm(record.e, axis=1))))
    assert learner.stop[0] == "plateau"
    assert errors[0] > 0.02 and min(errors) < 6 * sigma * math.sqrt(2)


@pytest.mark.slow
def test_the_readme_at_speed_table_is_the_benchmark():
    """Every row of the README's at-speed table, recomputed (``ilc-pin bench --fast``'s runs)."""
    from conftest import ROOT

    from ilc_pin.bench.fast import bench_fast, markdown_rows

    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("--8<-- [start:fast]") : readme.index("--8<-- [end:fast]")]
    shown = [line for line in table.splitlines() if line.startswith("| Panda")]
    results = bench_fast(("panda-0.8", "panda-0.5"), ("dynamic", "paper"))
    assert shown == markdown_rows(results)
    dynamic = {r.case: r for r in results if r.law == "dynamic"}
    # the targets: 0.05 mm within 5 trials at 0.8 s, 0.2 mm within 8 at 0.5 s, never 10 % worse
    assert dynamic["panda-0.8"].trials_to(5e-5) <= 5 and dynamic["panda-0.5"].trials_to(2e-4) <= 8
    assert all(r.worst_rise <= 1.1 and r.violations == 0 for r in dynamic.values())
