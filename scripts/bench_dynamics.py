#!/usr/bin/env python3
"""What the simulated servo costs: a simulated second of the Panda against a bare loop of ABA calls.

The Panda of example-robot-data (7 joints, fingers locked, as ``--robot panda``) as both the
nominal and the actual robot, a :class:`~ilc_pin.dynamics.ServoPlant` with ``--servo`` (10 Hz,
damping 0.7, no delay: a 1 ms integration step, 1 kHz), its command a 5 cm circle of the tool
around its home position with a quintic rest-to-rest time law, solved by the IK once (the IK is
not timed), sampled at ``--rate`` Hz. Timed side by side in this process, interleaved:

* ``bare aba`` - a Python loop of as many ``pin.aba(model, data, q, v, tau)`` calls as the plant
  takes integration steps (what Pinocchio's forward dynamics alone costs from Python);
* ``execute`` - :meth:`ServoPlant.execute` of the 1 s command: the set-up of the trial (gains,
  the delayed, interpolated command), the integration loop (per step: the nominal gravity, the
  PD law, the clip, ABA, the update) and the measurement (the tool at every sample);
* ``measure`` - the measurement alone (the task's forward kinematics at every sample), included
  in ``execute``.

The bar: ``execute`` costs at most 3x ``bare aba``. Each time is the median of ``--repeats``
interleaved runs after one untimed run (the minima are printed too: what other jobs on a shared
machine disturb least); ``--rounds`` such measurements show the spread. Last, what 100 timed
trials of a 0.8 s circle cost in simulation alone, and on 2 workers.

Usage: ``.venv/bin/python scripts/bench_dynamics.py [--rate 100] [--repeats 21] [--rounds 5]``.
It measures and prints; it asserts nothing (about 10 s).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ilc_pin.dynamics import ServoPlant, parse_servo
from ilc_pin.ik import IKSolver
from ilc_pin.robots import EXAMPLE_ROBOTS, load_example_robot
from ilc_pin.task import make_task

BAR = 3.0


def _times_s(runs: dict[str, Callable[[], object]], repeats: int) -> dict[str, tuple[float, float]]:
    """``(median, min)`` time [s] of each callable, repeats interleaved, one untimed run first (the
    minimum is what a busy machine disturbs least)."""
    for run in runs.values():
        run()
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
    return {name: (float(np.median(t)), float(np.min(t))) for name, t in times.items()}


def circle_command(robot, duration: float, rate: float, radius: float = 0.05):
    """``(t, theta)``: the tool on a circle of ``radius`` [m] through its home position, one turn
    in ``duration`` [s] with the quintic phase ``10 s^3 - 15 s^4 + 6 s^5``, sampled at ``rate`` [Hz];
    the joints by the IK, sample after sample."""
    task = make_task("position")
    home = np.array(EXAMPLE_ROBOTS["panda"].home)
    t = np.linspace(0.0, duration, int(round(duration * rate)) + 1)
    s = t / duration
    phase = 2 * np.pi * (10 * s**3 - 15 * s**4 + 6 * s**5)
    start = task.measure(robot, home)
    points = start + radius * np.stack([np.cos(phase) - 1, np.sin(phase), 0 * phase], axis=1)
    solver, theta, q = IKSolver(robot, task, theta_rest=home), [], home
    for y in points:
        q = solver.solve(y, q).theta
        theta.append(q)
    return t, np.array(theta)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=100.0, help="samples of the command per second (100)")
    parser.add_argument("--servo", default="10,0.7,0", help="HZ,ZETA,DELAY of the servo (10,0.7,0)")
    parser.add_argument("--repeats", type=int, default=21, help="timed repeats of each, per round (21)")
    parser.add_argument("--rounds", type=int, default=5, help="measurements, to show the spread (5)")
    args = parser.parse_args()

    servo = parse_servo(args.servo)
    robot = load_example_robot("panda")
    task = make_task("position")
    t, theta = circle_command(robot, 1.0, args.rate)
    plant = ServoPlant(robot, robot, task, t, servo)
    steps = len(plant.simulate(theta).tau)
    model, data = robot.model, robot.model.createData()
    q, v, tau = theta[0].copy(), np.zeros(model.nv), np.zeros(model.nv)

    def bare() -> None:
        for _ in range(steps):
            pin.aba(model, data, q, v, tau)

    def measure() -> None:
        for row in plant.last_q:
            task.measure(robot, row)

    print(
        f"Panda ({model.nq} joints), servo {servo.bandwidth_hz:g} Hz, damping {servo.damping:g}, delay "
        f"{servo.delay:g} s: {steps} integration steps per simulated second "
        f"({steps / t[-1]:.0f} Hz), a 5 cm circle sampled at {args.rate:g} Hz ({len(t)} samples)"
    )
    ratios, best = [], []
    for k in range(args.rounds):
        runs = {"bare": bare, "execute": lambda: plant.execute(theta), "measure": measure}
        times = _times_s(runs, args.repeats)
        ratios.append(times["execute"][0] / times["bare"][0])
        best.append(times["execute"][1] / times["bare"][1])
        print(
            f"  round {k + 1}: medians: bare aba x{steps} {1e3 * times['bare'][0]:.2f} ms, execute "
            f"{1e3 * times['execute'][0]:.2f} ms (measure {1e3 * times['measure'][0]:.2f} ms of it): "
            f"{ratios[-1]:.2f}x; minima: {1e3 * times['bare'][1]:.2f} ms, "
            f"{1e3 * times['execute'][1]:.2f} ms: {best[-1]:.2f}x"
        )
    verdict = "within" if np.median(ratios) <= BAR else "ABOVE"
    print(
        f"execute / bare aba: median {np.median(ratios):.2f}x, spread {min(ratios):.2f}x-"
        f"{max(ratios):.2f}x over {args.rounds} rounds ({verdict} the {BAR:g}x bar); ratio of the minima "
        f"{min(best):.2f}x-{max(best):.2f}x"
    )

    t8, theta8 = circle_command(robot, 0.8, args.rate)
    plant8 = ServoPlant(robot, robot, task, t8, servo)
    ((trial, _),) = _times_s({"trial": lambda: plant8.execute(theta8)}, args.repeats).values()
    print(
        f"100 timed trials of a 0.8 s circle ({len(t8)} samples): {1e3 * trial:.1f} ms each, "
        f"{100 * trial:.2f} s in simulation alone ({50 * trial:.2f} s on 2 workers)"
    )


if __name__ == "__main__":
    main()
