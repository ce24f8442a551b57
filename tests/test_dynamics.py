"""The simulated servo (ilc_pin.dynamics) against what is known without it: a pendulum's static
sag under PD, the second-order step response, the energy of a free pendulum, Pinocchio's RNEA on
the simulated motion, a pure delay, the effort limits, and a Panda tracking slow and fast commands.

The one-link robots are written here with exactly known inertia: a link turning about ``y`` (its
centre of mass on ``x``, so gravity acts) or about ``z`` (gravity along the axis: none acts).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from ilc_pin.dynamics import (
    DEFAULT_DAMPING,
    ServoPlant,
    ServoSettings,
    integration_step,
    parse_servo,
)
from ilc_pin.errors import ConfigurationError, InvalidReference, UnsupportedRobot
from ilc_pin.robot import load_robot
from ilc_pin.robots import EXAMPLE_ROBOTS, load_example_robot
from ilc_pin.task import make_task

G = 9.81  # Pinocchio's default gravity [m/s^2], along -z


def one_link(path, *, mass=2.0, com=0.5, iyy=0.01, izz=0.01, axis="0 1 0", effort=0.0, name="link"):
    """A revolute joint ``j1`` (axis ``axis``) carrying one link: ``mass`` [kg] at ``(com, 0, 0)``
    [m] with the central inertia ``diag(0.01, iyy, izz)`` [kg m^2]; the tool 1 m out on x."""
    path.write_text(
        f"""<robot name="{name}">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="{axis}"/>
    <limit lower="-3.2" upper="3.2" effort="{effort}" velocity="10"/>
  </joint>
  <link name="arm">
    <inertial><origin xyz="{com} 0 0"/><mass value="{mass}"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed"><parent link="arm"/><child link="tool"/><origin xyz="1 0 0"/></joint>
  <link name="tool"/>
</robot>
"""
    )
    return load_robot(path, "tool")


def pendulum_pair(tmp_path, *, mass=2.0, com=0.5, iyy=0.01, nominal_mass=None, nominal_com=None):
    """(nominal, actual, I): the actual pendulum and a nominal of the same inertia about the axis
    ``I = iyy + m com^2`` whose centre of mass is at ``nominal_com`` (default: on the axis, so the
    servo's gravity compensation is off), or of mass ``nominal_mass`` at ``com``."""
    inertia = iyy + mass * com**2
    actual = one_link(tmp_path / "actual.urdf", mass=mass, com=com, iyy=iyy)
    if nominal_mass is not None:
        n_inertia = iyy * nominal_mass / mass
        nominal = one_link(tmp_path / "nominal.urdf", mass=nominal_mass, com=com, iyy=n_inertia)
        return nominal, actual, n_inertia + nominal_mass * com**2
    c = 0.0 if nominal_com is None else nominal_com
    nominal = one_link(tmp_path / "nominal.urdf", mass=mass, com=c, iyy=inertia - mass * c**2)
    return nominal, actual, inertia


def held(q0, t):
    """The command that holds ``q0`` at every sample time."""
    return np.tile(np.atleast_1d(q0), (len(t), 1))


# ---------------------------------------------------------------------------- --servo parsing
def test_parse_servo_reads_bandwidth_damping_and_delay():
    assert parse_servo("10") == ServoSettings(10.0, DEFAULT_DAMPING, 0.0)
    assert parse_servo("5,0.3") == ServoSettings(5.0, 0.3, 0.0)
    assert parse_servo(" 20 , 1 , 0.004 ") == ServoSettings(20.0, 1.0, 0.004)
    assert parse_servo("8,0") == ServoSettings(8.0, 0.0, 0.0)  # an undamped servo is allowed
    settings = ServoSettings(12.5, 0.65, 0.002)
    assert parse_servo(settings.to_text()) == settings
    assert settings.wn == pytest.approx(2 * math.pi * 12.5)


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("", "not numbers"),
        ("fast", "not numbers"),
        ("10,,0.01", "not numbers"),
        ("10hz", "not numbers"),
        ("0", "bandwidth"),
        ("-5", "bandwidth"),
        ("nan", "bandwidth"),
        ("inf", "bandwidth"),
        ("1e999", "bandwidth"),
        ("10,-0.1", "damping"),
        ("10,nan", "damping"),
        ("10,inf", "damping"),
        ("10,0.7,-0.01", "delay"),
        ("10,0.7,inf", "delay"),
        ("10,0.7,0.01,3", "4 fields"),
    ],
)
def test_every_bad_servo_text_is_refused_with_one_line_naming_the_problem(text, names):
    with pytest.raises(ConfigurationError) as err:
        parse_servo(text)
    message = str(err.value)
    assert "\n" not in message and names in message and message.startswith(f"--servo {text!r}")


@pytest.mark.parametrize(
    ("hz", "zeta", "delay"), [(0, 0.7, 0), (10, -1, 0), (10, 0.7, -0.1), (math.inf, 1, 0)]
)
def test_servo_settings_refuse_what_the_parser_refuses(hz, zeta, delay):
    with pytest.raises(ConfigurationError, match="invalid servo settings"):
        ServoSettings(hz, zeta, delay)


def _jury(w, z):
    """Semi-implicit Euler's stability bound on ``w h`` for a mode of frequency w, damping z."""
    return 2 * (math.sqrt(z**2 + 1) - z)


def test_the_integration_step_is_at_most_1_ms_and_a_tenth_of_jurys_bound():
    assert integration_step(ServoSettings(5)) == 1e-3  # 0.104 / wn = 3.3 ms: the 1 kHz floor
    wn = 2 * math.pi * 50
    assert integration_step(ServoSettings(50, 0.7)) == pytest.approx(0.1 * _jury(wn, 0.7) / wn)
    assert integration_step(ServoSettings(50, 0.7)) == pytest.approx(0.104 / wn, rel=2e-3)
    assert integration_step(ServoSettings(50, 4.0)) == pytest.approx(0.1 * _jury(wn, 4.0) / wn)
    # an actual robot 16x lighter: its fastest mode at 4 wn with the damping ratio 4 x 0.7
    assert integration_step(ServoSettings(50, 0.7), mu=16) == pytest.approx(
        0.1 * _jury(4 * wn, 2.8) / (4 * wn)
    )
    assert integration_step(ServoSettings(50, 0.7), mu=0.5) == integration_step(ServoSettings(50, 0.7))
    for hz, zeta, mu in ((1, 0, 1), (3, 0.7, 1000), (200, 5, 3), (1e4, 0.7, 1)):
        w, z = 2 * math.pi * hz * math.sqrt(mu), zeta * math.sqrt(mu)
        assert w * integration_step(ServoSettings(hz, zeta), mu) <= 0.1 * _jury(w, z) + 1e-15


def test_the_command_is_the_samples_delayed_and_linearly_interpolated(tmp_path):
    """On uneven sample times: ``r(s) = interp(s - DELAY, t, theta)`` (NumPy's ``interp`` holds the
    first command before t = 0 and the last after the end), ``dr`` its slope (a difference
    quotient here), every sample time a grid point, every step at most the 1 kHz floor."""
    robot = one_link(tmp_path / "p.urdf", axis="0 0 1")
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.0004, 0.03, 40))])
    theta = rng.uniform(-1.0, 1.0, (len(t), 1))
    delay = 0.0137
    run = ServoPlant(robot, robot, make_task("position"), t, ServoSettings(5.0, 0.7, delay)).simulate(theta)
    u = run.s[:-1] - delay
    np.testing.assert_allclose(run.r[:, 0], np.interp(u, t, theta[:, 0]), rtol=0, atol=1e-12)
    eps = 1e-8
    away = np.min(np.abs(u[:, None] - t[None, :]), axis=1) > 10 * eps
    quotient = (np.interp(u + eps, t, theta[:, 0]) - np.interp(u, t, theta[:, 0])) / eps
    np.testing.assert_allclose(run.dr[away, 0], quotient[away], rtol=1e-5, atol=1e-6)
    assert np.all(run.dr[u < 0] == 0) and (u < 0).sum() > 10
    np.testing.assert_array_equal(run.s[run.sample_index], t)
    assert np.diff(run.s).max() <= 1e-3 and np.all(np.diff(run.s) > 0)


# ---------------------------------------------------------------------------- a pendulum
def _fixed_point(f, x=0.0):
    for _ in range(200):
        x = f(x)
    return x


@pytest.mark.parametrize("nominal_mass", [None, 1.5])
def test_a_pendulum_sags_by_m_g_l_over_kp(tmp_path, nominal_mass):
    """Held horizontal (q = 0: the centre of mass at (l cos q, 0, -l sin q)), the link's gravity
    torque is ``m g l cos q``; the servo compensates the nominal model's share ``m_n g l cos q``
    (none when the nominal centre of mass is on the axis), so at rest ``kp q = (m - m_n) g l cos q``
    with ``kp = I_nom wn^2``: the sag ``(m - m_n) g l / kp`` to first order."""
    mass, com = 2.0, 0.5
    nominal, actual, i_nom = pendulum_pair(tmp_path, mass=mass, com=com, nominal_mass=nominal_mass)
    servo = ServoSettings(5.0, 0.7)
    kp = i_nom * servo.wn**2
    t = np.linspace(0.0, 2.0, 201)
    plant = ServoPlant(nominal, actual, make_task("position"), t, servo)
    plant.execute(held(0.0, t))
    residual = (mass - (nominal_mass or 0.0)) * G * com
    sag = _fixed_point(lambda q: residual * math.cos(q) / kp)
    assert sag == pytest.approx(residual / kp, rel=1e-3)  # the first-order value
    assert plant.last_q[-1, 0] == pytest.approx(sag, rel=1e-9)
    np.testing.assert_allclose(plant.last_dq[-1], 0.0, atol=1e-9)


def test_with_the_exact_model_a_held_pendulum_does_not_move(tmp_path):
    robot = one_link(tmp_path / "p.urdf")
    t = np.linspace(0.0, 1.0, 11)
    plant = ServoPlant(robot, robot, make_task("position"), t, ServoSettings(5.0))
    plant.execute(held(0.3, t))
    np.testing.assert_allclose(plant.last_q, 0.3, atol=1e-13)


def _released_sag(tmp_path, zeta, dt):
    """The pendulum released at rest, gravity uncompensated: ``(t, q, final, servo)``."""
    nominal, actual, inertia = pendulum_pair(tmp_path)
    servo = ServoSettings(5.0, zeta)
    t = np.arange(0.0, 0.6 + 1e-12, dt)
    plant = ServoPlant(nominal, actual, make_task("position"), t, servo)
    plant.execute(held(0.0, t))
    final = _fixed_point(lambda x: 2.0 * G * 0.5 * math.cos(x) / (inertia * servo.wn**2))
    return t, plant.last_q[:, 0], final, servo


def _step_response(t, zeta, wn):
    """The unit step response of ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``."""
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.8])
def test_the_released_sag_is_the_second_order_step_response(tmp_path, zeta):
    """Released at rest with its gravity uncompensated, the link sees a torque step: ``I q'' =
    d - kd q' - kp q`` with ``kp = I wn^2``, ``kd = 2 zeta wn I``, the classic second-order system
    (no zero): overshoot ``exp(-pi zeta / sqrt(1 - zeta^2))`` at ``t_p = pi / wd``, first reaching
    the final value at ``t_r = (pi - acos(zeta)) / wd``, ``wd = wn sqrt(1 - zeta^2)``. The
    gravity torque's change over the 19 mrad sag is 2e-4 of it; semi-implicit Euler's error is of
    order ``wn h`` (6e-3 here), the times are read to a sample (0.2 ms) on a slope."""
    dt = 2e-4
    t, q, final, servo = _released_sag(tmp_path, zeta, dt)
    wnh = servo.wn * dt
    wd = servo.wn * math.sqrt(1 - zeta**2)
    overshoot = (q.max() - final) / final
    assert overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=wnh / 4)
    assert t[np.argmax(q)] == pytest.approx(math.pi / wd, abs=3 * dt)
    assert t[np.argmax(q >= final)] == pytest.approx((math.pi - math.acos(zeta)) / wd, abs=3 * dt)
    assert np.max(np.abs(q - final * _step_response(t, zeta, servo.wn))) <= wnh * final


def test_the_integration_error_is_first_order_in_the_step(tmp_path):
    errors = []
    for dt in (4e-4, 2e-4, 1e-4):
        t, q, final, servo = _released_sag(tmp_path, 0.5, dt)
        errors.append(np.max(np.abs(q - final * _step_response(t, 0.5, servo.wn))))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios


def test_a_commanded_step_follows_pd_with_velocity_feed_forward(tmp_path):
    """A step of A commanded in one 0.1 ms interval (gravity along the axis: none acts): with the
    feed-forward, ``I q'' = kp (r - q) + kd (r' - q')``, so ``q = A (1 - exp(-zeta wn t) (cos wd t
    - zeta wn / wd sin wd t))``: the feed-forward's impulse gives the closed loop a zero."""
    robot = one_link(tmp_path / "p.urdf", axis="0 0 1")
    servo, amp, eps = ServoSettings(5.0, 0.5), 0.2, 1e-4
    t = np.concatenate([[0.0], eps + np.arange(0.0, 0.5, 1e-4)])
    theta = np.full((len(t), 1), amp)
    theta[0] = 0.0
    plant = ServoPlant(robot, robot, make_task("position"), t, servo)
    plant.execute(theta)
    wn, zeta = servo.wn, servo.damping
    wd = wn * math.sqrt(1 - zeta**2)
    s = t - eps / 2  # the ramp's middle
    expected = amp * (1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) - zeta * wn / wd * np.sin(wd * s)))
    assert np.max(np.abs(plant.last_q[1:, 0] - expected[1:])) <= 2 * wn * eps * amp


def test_a_free_pendulum_keeps_its_energy_within_the_integrators_bound(tmp_path):
    """Servo off (``servo=None``, tau = 0), released horizontal: ``E = I v^2 / 2 - m g l sin q``.
    Semi-implicit Euler is symplectic: for ``H = p^2 / 2I + U(q)`` it conserves ``H - (h/2) U'(q)
    v`` up to O(h^2) (exactly, for a harmonic oscillator), so ``|E_k - E_0| <= (h/2) max |U'(q)
    v|`` plus O(h^2), without drift, over any number of swings."""
    mass, com, iyy = 2.0, 0.5, 0.01
    robot = one_link(tmp_path / "p.urdf", mass=mass, com=com, iyy=iyy)
    inertia = iyy + mass * com**2
    h = 1e-3
    t = np.arange(0.0, 20.0 + 1e-9, h)  # about 12 swings
    plant = ServoPlant(robot, robot, make_task("position"), t, None)
    plant.execute(held(0.0, t))
    q, v = plant.last_q[:, 0], plant.last_dq[:, 0]
    assert q.max() > 3.0  # it swings through the bottom to the other horizontal
    energy = inertia * v**2 / 2 - mass * G * com * np.sin(q)
    u_prime = -mass * G * com * np.cos(q)
    bound = h / 2 * np.max(np.abs(u_prime * v))
    assert np.max(np.abs(energy - energy[0])) <= 1.01 * bound
    assert np.max(np.abs(energy - energy[0])) >= 0.5 * bound  # the bound is the error's size
    modified = energy - h / 2 * u_prime * v
    assert np.max(np.abs(modified - modified[0])) <= 0.02 * bound  # O(h^2)


def test_the_integrators_stability_limit_is_jurys_bound(tmp_path):
    """A link 100x lighter than its nominal model (mu = 100; gravity along the axis): its closed
    loop mode runs at ``w = 10 wn`` with the damping ratio ``z = 10 ZETA``. Semi-implicit Euler is
    stable iff ``w h < 2 (sqrt(z^2 + 1) - z)``: 5 % below, a step command settles; 5 % above, the
    simulation diverges (a one-line error naming the time); the default step accounts for mu."""
    nominal = one_link(tmp_path / "n.urdf", mass=2.0, izz=0.01, axis="0 0 1")
    actual = one_link(tmp_path / "a.urdf", mass=0.02, izz=0.0001, axis="0 0 1")
    servo = ServoSettings(2.0, 0.05)
    w, z = servo.wn * 10, servo.damping * 10
    limit = 2 * (math.sqrt(z**2 + 1) - z) / w
    for h in (0.95 * limit, 1.05 * limit, None):
        t = np.arange(0.0, 3.0, h or 1e-3)
        theta = held(0.1, t)
        theta[0] = 0.0
        plant = ServoPlant(nominal, actual, make_task("position"), t, servo, max_step=h)
        if h is not None and h > limit:
            with pytest.raises(
                ConfigurationError, match=r"^the simulated servo diverged before t = [\d.]+ s"
            ) as err:
                plant.execute(theta)
            assert "\n" not in str(err.value)
            continue
        plant.execute(theta)
        error = np.abs(plant.last_q[:, 0] - 0.1)
        assert error[t > 2.5].max() < 1e-9 < error[(t > 0.2) & (t < 0.5)].max()


# ---------------------------------------------------------------------------- the Panda
HOME = np.array(EXAMPLE_ROBOTS["panda"].home)


@pytest.fixture(scope="module")
def panda():
    return load_example_robot("panda")


@pytest.fixture(scope="module")
def heavy_panda(tmp_path_factory):
    """The Panda with a 1.5x link 4, a 0.7x link 6 and 2 kg at the TCP, loaded like ``--robot panda``."""
    from ilc_pin.robots import example_robot_dir
    from ilc_pin.wear import parse_wear_spec, wear_urdf

    spec = parse_wear_spec("--mass-scale panda_link4=1.5 --mass-scale panda_link6=0.7 --payload 2")
    src = example_robot_dir() / EXAMPLE_ROBOTS["panda"].urdf
    path = tmp_path_factory.mktemp("panda") / "heavy.urdf"
    path.write_bytes(wear_urdf(src, spec, absolute_meshes=True, tool_frame="panda_hand_tcp").xml)
    return load_robot(path, "panda_hand_tcp", lock=EXAMPLE_ROBOTS["panda"].lock)


def _joint_motion(t, amplitude, hz):
    """A rest-to-rest joint motion about HOME: ``amplitude (1 - cos(2 pi hz t)) / 2`` [rad] on
    every joint, with its largest second derivative ``amplitude (2 pi hz)^2 / 2``."""
    return HOME + amplitude * (1 - np.cos(2 * np.pi * hz * t))[:, None] / 2 * np.ones(7)


def test_the_applied_torques_are_rnea_of_the_simulated_motion(panda, heavy_panda):
    """From the simulated joints alone (velocities and accelerations as the differences that
    semi-implicit Euler makes), Pinocchio's RNEA on the actual model gives back the torques the
    servo applied: the trajectory obeys the actual robot's equations of motion."""
    t = np.linspace(0.0, 0.5, 51)
    plant = ServoPlant(panda, heavy_panda, make_task("pose"), t, ServoSettings(10.0, 0.7, 0.003))
    run = plant.simulate(_joint_motion(t, 0.3, 2.0))
    h = np.diff(run.s)
    dq = np.diff(run.q, axis=0) / h[:, None]  # dq[k] = dq at s[k+1]
    ddq = np.diff(dq, axis=0) / h[1:, None]  # over the step from s[k+1]
    model, data = heavy_panda.model, heavy_panda.model.createData()
    rnea = np.array([pin.rnea(model, data, run.q[k + 1], dq[k], ddq[k]) for k in range(len(ddq))])
    applied = run.tau[1:]
    scale = np.abs(applied).max(axis=0)
    assert np.all(scale > 0.1)  # the motion needs torque on every joint
    assert np.any(scale == heavy_panda.model.effortLimit)  # some at the limit
    np.testing.assert_allclose(rnea, applied, rtol=0, atol=1e-6 * scale.max())
    assert np.abs(run.dq[1:] - np.vstack([dq])).max() < 1e-9  # the velocities it reports


def test_simulate_and_execute_agree(panda, heavy_panda):
    t = np.linspace(0.0, 0.3, 31)
    plant = ServoPlant(panda, heavy_panda, make_task("pose"), t, ServoSettings(10.0))
    theta = _joint_motion(t, 0.2, 2.0)
    measured = plant.execute(theta)
    run = plant.simulate(theta)
    np.testing.assert_array_equal(run.q[run.sample_index], plant.last_q)
    np.testing.assert_array_equal(run.s[run.sample_index], t)
    task = make_task("pose")
    np.testing.assert_allclose(measured, [task.measure(heavy_panda, q) for q in plant.last_q], atol=1e-15)
    np.testing.assert_allclose(run.kp, plant.gains(theta[0])[0])


def test_a_payload_sags_the_panda_by_kp_inverse_times_the_gravity_mismatch(panda, heavy_panda):
    """Held at HOME, the servo compensates the nominal gravity only: at rest ``Kp (q0 - q) =
    g_act(q) - g_nom(q)``, solved here by a fixed point on Pinocchio's gravity torques."""
    t = np.linspace(0.0, 2.0, 21)
    servo = ServoSettings(5.0, 0.9)
    plant = ServoPlant(panda, heavy_panda, make_task("position"), t, servo)
    plant.execute(held(HOME, t))
    kp = plant.gains(HOME)[0]
    gn, ga = panda.model.createData(), heavy_panda.model.createData()

    def step(q):
        mismatch = pin.computeGeneralizedGravity(heavy_panda.model, ga, q) - pin.computeGeneralizedGravity(
            panda.model, gn, q
        )
        return HOME - np.linalg.solve(kp, mismatch)

    rest = _fixed_point(step, HOME)
    assert np.abs(rest - HOME).max() > 1e-3  # a visible sag
    np.testing.assert_allclose(plant.last_q[-1], rest, atol=1e-9)


def test_a_delay_shifts_the_response_by_the_delay(panda):
    """The robot waits at rest at the first command until DELAY, then does what it did
    undelayed: ``q_D(t) = q_0(t - D)``, on the samples for D a multiple of their spacing and on
    the integration grid for D = 1.5 samples."""
    t = np.linspace(0.0, 0.6, 61)  # 10 ms samples, 1 ms steps
    theta = _joint_motion(t, 0.3, 2.0)
    task = make_task("position")
    base = ServoPlant(panda, panda, task, t, ServoSettings(10.0, 0.7, 0.0)).simulate(theta)
    for delay in (0.03, 0.015):
        run = ServoPlant(panda, panda, task, t, ServoSettings(10.0, 0.7, delay)).simulate(theta)
        shift = round(delay / 1e-3)
        np.testing.assert_allclose(run.q[: shift + 1], held(HOME, range(shift + 1)), atol=1e-12)
        np.testing.assert_allclose(run.q[shift:], base.q[: len(base.q) - shift], atol=1e-9)
        assert np.abs(run.q[shift:] - base.q[shift:]).max() > 1e-3  # the shift matters


def test_a_continuous_joint_without_limit_is_unlimited_and_unwrapped(tmp_path):
    """ilc_pin loads a continuous joint as an unbounded revolute one (one angle) and gives it
    ``effort="0"`` when it has no ``<limit>``: no effort limit, and an angle driven past pi
    keeps going (no wrapping)."""
    path = tmp_path / "c.urdf"
    one_link(path, axis="0 0 1")
    text = path.read_text().replace('type="revolute"', 'type="continuous"')
    text = text.replace('<limit lower="-3.2" upper="3.2" effort="0.0" velocity="10"/>', "")
    assert "<limit" not in text
    path.write_text(text)
    robot = load_robot(path, "tool")
    assert robot.continuous == ("j1",)
    t = np.linspace(0.0, 2.0, 201)
    theta = (4.0 * t / 2.0)[:, None]  # to 4 rad, past pi
    plant = ServoPlant(robot, robot, make_task("position"), t, ServoSettings(5.0))
    assert np.isinf(plant.tau_max).all()
    plant.execute(theta)
    assert plant.last_q[-1, 0] > 3.5


def test_torques_are_clipped_to_the_effort_limit(tmp_path):
    """A 0.5 rad step on a link limited to 2 N m (gravity along its axis): the servo asks for
    more, the link accelerates at exactly ``2 / I`` while saturated (``q_k = (E / I) h^2 k (k + 1)
    / 2`` for semi-implicit Euler), and never sees more than 2 N m. Without the limit (effort 0:
    unlimited) the same servo applies far more."""
    limited = one_link(tmp_path / "l.urdf", axis="0 0 1", effort=2.0)
    free = one_link(tmp_path / "f.urdf", axis="0 0 1", effort=0.0)
    inertia = 0.01 + 2.0 * 0.5**2
    t = 1e-3 * np.arange(0, 2000)
    theta = np.full((len(t), 1), 0.5)
    theta[0] = 0.0
    servo = ServoSettings(5.0, 0.7)
    run = ServoPlant(limited, limited, make_task("position"), t, servo).simulate(theta)
    assert np.abs(run.tau).max() == pytest.approx(2.0, rel=1e-12)
    assert run.q[-1, 0] == pytest.approx(0.5, abs=0.01)  # it gets there, later
    saturated = int(np.flatnonzero(run.tau[:, 0] < 2.0)[0])  # accelerating at the limit until then
    assert saturated > 100
    k = np.arange(saturated + 1)
    np.testing.assert_allclose(run.q[: saturated + 1, 0], 2.0 / inertia * 1e-6 * k * (k + 1) / 2, rtol=1e-9)
    unlimited = ServoPlant(free, free, make_task("position"), t, servo).simulate(theta)
    assert np.abs(unlimited.tau).max() > 10.0
    assert np.isinf(ServoPlant(free, free, make_task("position"), t, servo).tau_max).all()


def _impulse_l1(zeta, wn):
    """``int_0^inf |g(t)| dt`` for ``g`` the impulse response of ``1 / (s^2 + 2 zeta wn s + wn^2)``:
    the peak error of ``e'' + 2 zeta wn e' + wn^2 e = f`` is at most it times ``max |f|``."""
    s = np.linspace(0.0, 20.0 / (zeta * wn), 200001)
    wd = wn * math.sqrt(1 - zeta**2)
    return float(np.trapezoid(np.abs(np.exp(-zeta * wn * s) * np.sin(wd * s) / wd), s))


def test_the_panda_tracks_a_slow_command_closely_and_a_fast_one_with_a_lag(panda):
    """With the exact model and the gains tuned at the start, each joint's error obeys ``e'' +
    2 zeta wn e' + wn^2 e = r''`` to the extent that ``M(q)`` stays ``M(q0)``: its peak is at most
    ``L1 max |r''|`` (``L1`` the impulse response's integral), allowed twice that for the inertia's
    change along the motion. A fast command with a 20 ms delay lags: the joints are ``D max |r'|``
    behind the command, give or take that servo error, and within it of the command 20 ms late."""
    servo = ServoSettings(10.0, 0.7, 0.0)
    l1 = _impulse_l1(servo.damping, servo.wn)
    task = make_task("position")
    slow_t = np.linspace(0.0, 4.0, 201)
    slow = _joint_motion(slow_t, 0.2, 0.25)
    plant = ServoPlant(panda, panda, task, slow_t, servo)
    plant.execute(slow)
    servo_error = 2 * l1 * 0.2 * (2 * np.pi * 0.25) ** 2 / 2
    assert np.abs(plant.last_q - slow).max() <= servo_error < 2e-4

    delay, hz = 0.02, 1.5
    fast_t = np.linspace(0.0, 1.0, 1001)
    fast = _joint_motion(fast_t, 0.2, hz)
    lagging = ServoPlant(panda, panda, task, fast_t, ServoSettings(10.0, 0.7, delay))
    lagging.execute(fast)
    servo_error = 2 * l1 * 0.2 * (2 * np.pi * hz) ** 2 / 2
    behind = delay * 0.2 * (2 * np.pi * hz) / 2  # D max |r'|: 18.8 mrad
    lag_error = np.abs(lagging.last_q - fast).max(axis=0)
    assert np.all(np.abs(lag_error - behind) <= servo_error), (lag_error, behind, servo_error)
    late = np.vstack([np.tile(fast[0], (20, 1)), fast[:-20]])  # the command 20 ms late
    assert np.abs(lagging.last_q - late).max() <= servo_error < 0.3 * behind


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("t", "text"),
    [
        ([0.0, 0.1, 0.1, 0.2], r"must increase strictly: t\[2\] = 0.1 after t\[1\] = 0.1"),
        ([0.0, 0.2, 0.1], r"must increase strictly: t\[2\] = 0.1 after t\[1\] = 0.2"),
        ([0.1, 0.2, 0.3], r"must start at 0 s, got t\[0\] = 0.1"),
        ([0.0, np.nan, 0.3], "must be finite numbers"),
        ([[0.0, 0.1]], "must be a non-empty vector"),
        ([], "must be a non-empty vector"),
    ],
)
def test_bad_sample_times_are_refused_with_one_line(tmp_path, t, text):
    robot = one_link(tmp_path / "p.urdf")
    with pytest.raises(InvalidReference, match=text) as err:
        ServoPlant(robot, robot, make_task("position"), t, ServoSettings(5.0))
    assert "\n" not in str(err.value)


def test_commands_of_the_wrong_shape_or_not_finite_are_refused(tmp_path):
    robot = one_link(tmp_path / "p.urdf")
    plant = ServoPlant(robot, robot, make_task("position"), [0.0, 0.1, 0.2], ServoSettings(5.0))
    with pytest.raises(ConfigurationError, match=r"commands of shape \(2, 1\), expected \(3, 1\)"):
        plant.execute(np.zeros((2, 1)))
    with pytest.raises(ConfigurationError, match="not finite"):
        plant.execute(np.array([[0.0], [np.nan], [0.0]]))


def test_robots_with_different_joints_or_a_mimic_joint_are_refused(tmp_path, panda):
    robot = one_link(tmp_path / "p.urdf")
    with pytest.raises(ConfigurationError, match="the same joints in the same order: j1 vs panda_joint1"):
        ServoPlant(robot, panda, make_task("position"), [0.0, 0.1], ServoSettings(5.0))
    mimic = tmp_path / "mimic.urdf"
    text = (tmp_path / "p.urdf").read_text()
    mimic.write_text(
        text.replace(
            '<link name="tool"/>',
            '<link name="tool"/><joint name="j2" type="revolute"><parent link="tool"/><child link="tip"/>'
            '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>'
            '<mimic joint="j1" multiplier="2"/></joint><link name="tip"/>',
        )
    )
    follower = load_robot(mimic, "tip")
    with pytest.raises(UnsupportedRobot, match=r"mimic joint\(s\) j2 on the chain; .*lock them") as err:
        ServoPlant(follower, follower, make_task("position"), [0.0, 0.1], ServoSettings(5.0))
    assert "\n" not in str(err.value)


def test_a_single_sample_is_the_robot_at_rest(tmp_path):
    robot = one_link(tmp_path / "p.urdf")
    plant = ServoPlant(robot, robot, make_task("position"), [0.0], ServoSettings(5.0))
    measured = plant.execute([[0.4]])
    np.testing.assert_allclose(measured[0], make_task("position").measure(robot, [0.4]))


def test_the_docs_example_prints_what_its_comment_says():
    """docs/howto/simulated-servo.md's example: 10 ms behind a command moving at most 0.314 rad/s,
    give or take the servo's error (``2 L1 max |r''|``)."""
    from mdpage import Page

    page = Page("docs/howto/simulated-servo.md")
    namespace, printed = page.run_python("ServoPlant(panda")
    assert printed == page.print_comments("ServoPlant(panda")
    assert namespace["measured"].shape == (101, 3)
    behind = 0.01 * 0.1 * np.pi  # DELAY max |r'|
    servo_error = 2 * _impulse_l1(0.7, 2 * np.pi * 10) * 0.1 * (2 * np.pi) ** 2 / 2
    assert abs(namespace["lag"] - behind) <= servo_error


def test_the_gains_are_the_nominal_inertia_at_the_tuning_point(panda, heavy_panda):
    """``Kp = M_nom(q_t) wn^2`` and ``Kd = M_nom(q_t) 2 zeta wn`` (Pinocchio's CRBA, its upper
    triangle mirrored), at the first command or at ``tune_at``; ``mu`` the largest eigenvalue of
    ``M_act^-1 M_nom`` there."""
    servo = ServoSettings(8.0, 0.6)
    t = np.linspace(0.0, 0.1, 11)
    theta = _joint_motion(t, 0.1, 2.0) + 0.2
    for tune_at in (None, HOME):
        plant = ServoPlant(panda, heavy_panda, make_task("position"), t, servo, tune_at=tune_at)
        run = plant.simulate(theta)
        q_t = theta[0] if tune_at is None else HOME
        m = pin.crba(panda.model, panda.model.createData(), q_t)
        m = np.triu(m) + np.triu(m, 1).T
        np.testing.assert_allclose(run.kp, m * servo.wn**2, rtol=1e-12)
        np.testing.assert_allclose(run.kd, m * 2 * 0.6 * servo.wn, rtol=1e-12)
        m_act = pin.crba(heavy_panda.model, heavy_panda.model.createData(), q_t)
        m_act = np.triu(m_act) + np.triu(m_act, 1).T
        mu = max(np.linalg.eigvals(np.linalg.solve(m_act, m)).real)
        assert plant.gains(q_t)[2] == pytest.approx(mu, rel=1e-12)
        assert 1.0 < mu < 1.2  # the lighter link 6 speeds a mode up (mu = 1.08 at HOME)
