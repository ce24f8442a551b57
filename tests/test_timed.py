"""Timed trials: the quintic time law, the rate boxes, and the IK keeping joint velocity and
acceleration limits as a property (checked against limits and differences written here)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF
from hypothesis import given, settings
from hypothesis import strategies as st

from ilc_pin.errors import InvalidReference
from ilc_pin.ik import IKSolver
from ilc_pin.ik.timed import solve_within_rates
from ilc_pin.ilc import Learner, Timing, solve_samples
from ilc_pin.limits import RateBoxes, RateLimits, make_rate_limits, time_scale_needed
from ilc_pin.robot import load_robot
from ilc_pin.robots import load_example_robot
from ilc_pin.task import PlanarTask, PositionTask
from ilc_pin.timing import check_times, quintic, sample_times

# the planar arm's URDF text: <limit ... velocity="2"/> on every joint, Eq. 23's position limits
PLANAR_VMAX = 2.0
PLANAR_LOWER = np.array([-math.pi / 2, -math.pi / 2, -math.pi / 5, -math.pi / 3])
PLANAR_UPPER = -PLANAR_LOWER
# panda.urdf (example-robot-data 6.0): velocity="2.175" on joints 1-4, "2.61" on 5-7
PANDA_VMAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
PANDA_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def _differences(theta: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities (N-1, nq) and accelerations (N, nq) of a command held before and after."""
    v = np.diff(theta, axis=0) / np.diff(t)[:, None]
    h = np.diff(t)
    hh = np.concatenate([[h[0]], h, [h[-1]]])
    vv = np.vstack([np.zeros(theta.shape[1]), v, np.zeros(theta.shape[1])])
    a = np.diff(vv, axis=0) / (0.5 * (hh[:-1] + hh[1:]))[:, None]
    return v, a


# ---------------------------------------------------------------------------- the time law
def test_the_quintic_law_goes_rest_to_rest():
    tau = np.linspace(0.0, 1.0, 100001)
    s = quintic(tau)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
    ds = np.gradient(s, tau)
    dds = np.gradient(ds, tau)
    assert abs(ds[0]) < 1e-8 and abs(ds[-1]) < 1e-8 and abs(dds[0]) < 1e-3 and abs(dds[-1]) < 1e-3
    assert ds.max() == pytest.approx(15 / 8, rel=1e-8)  # peak speed 15/8 of the mean, at tau = 1/2


def test_sample_times_land_on_the_duration():
    t = sample_times(0.8, 100)
    assert len(t) == 81 and t[0] == 0.0 and t[-1] == 0.8
    np.testing.assert_allclose(np.diff(t), 0.01, rtol=1e-12)
    assert len(sample_times(0.333, 100)) == 34  # rounded to whole steps: 33 steps of 10.09 ms
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InvalidReference, match="--duration must be a finite number > 0"):
            sample_times(bad, 100)
    with pytest.raises(InvalidReference, match="--rate must be a finite number > 0"):
        sample_times(1.0, 0.0)


@pytest.mark.parametrize(
    ("times", "needle"),
    [
        ([0.1, 0.2, 0.3], "t must start at 0 s, the first sample is at t = 0.1 s"),
        ([0.0, 0.2, 0.1], "t decreases at sample 3 (t = 0.1 s after 0.2 s)"),
        ([0.0, 0.2, 0.2], "t repeats at sample 3"),
        ([0.0, math.nan, 0.3], "t of sample 2 is nan, not a finite number"),
        (["0", "x", "1"], "t must be numbers"),
        ([0.0], "at least 2 samples"),
    ],
)
def test_bad_times_are_named(times, needle):
    with pytest.raises(InvalidReference, match="^ref: ") as err:
        check_times(times, where="ref")
    assert needle in str(err.value) and "\n" not in str(err.value)


# ---------------------------------------------------------------------------- the boxes
@st.composite
def _timed_walks(draw):
    """A time grid (not uniform), limits, position bounds and a wild wish for each sample."""
    n = draw(st.integers(3, 40))
    nq = draw(st.integers(1, 3))
    steps = np.array(draw(st.lists(st.floats(0.002, 0.1), min_size=n - 1, max_size=n - 1)))
    t = np.concatenate([[0.0], np.cumsum(steps)])
    vmax = np.array(draw(st.lists(st.floats(0.05, 5.0), min_size=nq, max_size=nq)))
    with_acc = draw(st.booleans())
    amax = np.array(draw(st.lists(st.floats(0.5, 80.0), min_size=nq, max_size=nq))) if with_acc else None
    width = np.array(draw(st.lists(st.floats(0.01, 3.0), min_size=nq, max_size=nq)))
    lower = -width * np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=nq, max_size=nq)))
    upper = lower + width
    start = lower + width * np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=nq, max_size=nq)))
    wishes = np.array(
        draw(st.lists(st.lists(st.floats(-4, 4), min_size=nq, max_size=nq), min_size=n, max_size=n))
    )
    return t, vmax, amax, lower, upper, start, wishes


@settings(max_examples=300, deadline=None)
@given(_timed_walks())
def test_the_boxes_are_never_empty_and_keep_every_limit(case):
    """Each sample projected onto its box (whatever it wished): position, velocity and (when
    given) acceleration limits hold at every sample, the robot at rest before and after; the
    braking room at a position bound and at the end is enough, whatever the time grid."""
    t, vmax, amax, lower, upper, start, wishes = case
    nq = len(vmax)
    limits = RateLimits(
        tuple(f"j{k}" for k in range(nq)), vmax, amax if amax is not None else np.full(nq, np.inf)
    )
    boxes = RateBoxes(t, lower, upper, limits)
    theta = [start]
    v = np.zeros(nq)
    for j in range(1, len(t)):
        lo, hi = boxes.box(j, theta[-1], v)
        assert np.all(lo <= hi)
        theta.append(np.clip(wishes[j], lo, hi))
        v = (theta[-1] - theta[-2]) / (t[j] - t[j - 1])
    theta = np.array(theta)
    vel, acc = _differences(theta, t)
    assert np.all(theta >= lower) and np.all(theta <= upper)
    assert np.all(np.abs(np.diff(theta, axis=0)) <= vmax * np.diff(t)[:, None])
    if amax is not None:
        assert np.all(np.abs(acc) <= amax)


def test_a_trajectory_inside_its_boxes_is_left_alone():
    t = sample_times(1.0, 50)
    limits = RateLimits(("a",), np.array([1.0]), np.array([np.inf]))
    boxes = RateBoxes(t, np.array([-1.0]), np.array([1.0]), limits)
    slow = 0.3 * np.sin(np.pi * t)[:, None]  # peak 0.94 rad/s
    assert boxes.first_outside(slow) is None
    fast = 0.4 * np.sin(np.pi * t)[:, None]  # peak 1.26 rad/s near t = 0
    assert boxes.first_outside(fast) == 1
    assert time_scale_needed(fast, t, limits) == pytest.approx(0.4 * 50 * math.sin(math.pi / 50), rel=1e-12)


def test_urdf_velocity_limits_are_read_and_a_scale_and_overrides_apply():
    panda = load_example_robot("panda")
    np.testing.assert_array_equal(make_rate_limits(panda).velocity, PANDA_VMAX)
    rates = make_rate_limits(panda, {"panda_joint2": 1.0}, 0.5, {"panda_joint7": 9.0})
    np.testing.assert_array_equal(rates.velocity, 0.5 * np.where(np.arange(7) == 1, 1.0, PANDA_VMAX))
    np.testing.assert_array_equal(rates.acceleration, np.where(np.arange(7) == 6, 9.0, np.inf))


# ---------------------------------------------------------------------------- the IK
ARM = load_robot(URDF / "planar_4link_nominal.urdf", "tool")


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(
    st.floats(0.2, 0.7),  # radius [m]
    st.floats(0.2, 3.0),  # duration [s]
    st.floats(-0.4, 0.4),  # centre offset [m]
    st.one_of(st.none(), st.floats(2.0, 60.0)),  # acceleration limit [rad/s^2]
)
def test_timed_plans_never_leave_the_limits_of_the_urdf(radius, duration, offset, acc):
    """A circle of any size and speed (often too fast or out of reach), planned by the learner of a
    timed run: every command within Eq. 23's position limits and the URDF's velocity limit (the
    numbers of the file, written above), and the acceleration limit when given."""
    t = sample_times(duration, 25)
    phi = 2 * np.pi * quintic(t / duration)
    y = np.column_stack([1.25 + offset + radius * np.cos(phi), 3.0 + radius * np.sin(phi)])
    limits = make_rate_limits(ARM, acceleration={j: acc for j in ARM.joint_names} if acc else None)
    learner = Learner(IKSolver(ARM, PlanarTask()), y, 0.9, timing=Timing(t, limits), max_trials=2)
    theta = learner.plan()
    vel, accel = _differences(theta, t)
    assert np.all(theta >= PLANAR_LOWER) and np.all(theta <= PLANAR_UPPER)
    assert np.all(np.abs(np.diff(theta, axis=0)) <= PLANAR_VMAX * np.diff(t)[:, None])
    if acc:
        assert np.all(np.abs(accel) <= acc)
    record = learner.learn(np.array([PlanarTask().measure(ARM, q) for q in theta]))
    assert record.violations == 0


def _panda_circle(duration: float):
    panda = load_example_robot("panda")
    centre = panda.placement(PANDA_HOME).translation
    t = sample_times(duration, 100)
    phi = 2 * np.pi * quintic(t / duration)
    y = np.tile(centre, (len(t), 1))
    y[:, 0] += 0.05 * np.cos(phi)
    y[:, 1] += 0.05 * np.sin(phi)
    return panda, t, y


def test_the_panda_uses_its_redundancy_to_run_a_10_cm_circle_in_0_45_s():
    """Without the rate limits the IK's path drives panda_joint2 past 2.175 rad/s; the samples solved
    one by one inside their boxes leave some unreachable; solved together they all reach the
    reference (an independent Pinocchio FK) at exactly the limit."""
    panda, t, y = _panda_circle(0.45)
    solver = IKSolver(panda, PositionTask(), theta_rest=PANDA_HOME)
    theta, status, residual = solve_samples(solver, y, None, PANDA_HOME)
    assert np.abs(np.diff(theta, axis=0) / np.diff(t)[:, None]).max(axis=0)[1] > 2.5  # joint 2
    boxes = RateBoxes(t, panda.lower, panda.upper, make_rate_limits(panda))
    timed, status_t, _, _ = solve_within_rates(solver, y, theta, status, residual, boxes)
    assert status_t.count("unreachable") == 0
    speeds = np.abs(np.diff(timed, axis=0)) / np.diff(t)[:, None]
    assert np.all(speeds <= PANDA_VMAX) and speeds[:, 1].max() == pytest.approx(2.175, rel=1e-6)
    model = panda.model.copy()
    data = model.createData()
    frame = model.getFrameId("panda_hand_tcp", pin.FrameType.BODY)
    for q, target in zip(timed, y, strict=True):
        pin.framesForwardKinematics(model, data, q)
        assert np.linalg.norm(data.oMf[frame].translation - target) < 1e-9
