#!/usr/bin/env python3
"""FIGAROH against ``ilc_pin.calibration.calibrate``, side by side on the same recorded data.

A benchmark, like ``scripts/bench_records.py``: it measures and asserts nothing, and no test
runs it. It imports FIGAROH (PyPI ``figaroh``, geometric calibration of Pinocchio models), which
is ~1 GB with its 60 dependencies, so it runs only in a venv of its own::

    python3 -m venv /work/figaroh-venv && /work/figaroh-venv/bin/pip install figaroh
    /work/figaroh-venv/bin/pip install -e .
    /work/figaroh-venv/bin/python scripts/bench_figaroh.py

Without FIGAROH it exits 2 with one line naming those commands.

Each case simulates position measurements of a worn robot (the truth) with the package itself
(seeded Gaussian noise of ``--noise`` per coordinate, default 0.1 mm), then calibrates the
nominal URDF from them twice:

* FIGAROH 1.0.x as its documentation runs it: a unified YAML configuration and a CSV (columns
  ``x1, y1, z1`` and one per joint) written into a temporary folder, a ``BaseCalibration``
  subclass whose cost is the position residual, ``calibration_level: full_params`` (6 placement
  offsets per joint), the base frame known and the tool point unknown (``pEE*``, so a tool
  offset can be seen at all), ``solve()`` with its defaults (LM, outlier removal), and its URDF
  export (``export_urdf`` of ``joint_corrections()``). The robot is Pinocchio's model of the URDF
  (``pin.buildModelFromUrdf``, as FIGAROH's loader builds it).
* ``ilc_pin.calibration.calibrate`` on a :class:`~ilc_pin.task.PositionTask`, its URDF written by
  :func:`ilc_pin.wear.patch_urdf` (what ``ilc-pin calibrate -o`` writes).

Errors are rms tool-position errors [mm]: on the data against the measurements (noise
included), and on ``--held-out`` random in-limit configurations (continuous joints in
``[-pi, pi]``) against the noise-free truth. FIGAROH's calibrated model is reported twice: as it
fits (its joint corrections with its tool point ``pEE``, evaluated by its own forward
kinematics ``calc_updated_fkm``) and as its exported URDF (what a user loads afterwards).

Cases: (a) the bundled planar 4-link, nominal against worn (every link and the tool), 60 random
configurations; (b) the Panda of example-robot-data worn (two link scales, an offset, a 2 mrad
zero offset: the worn Panda of ``ilc_pin.bench.laws``) measured along one ILC-style path, the
nominal's IK of a 5 cm circle at its home posture; (c) arm6 with a tool-frame error only
(``tool_joint`` moved by (4, -3, 10) mm), 60 random configurations; (d) the Kinova of
example-robot-data (joints 1, 4 and 6 continuous) with a 10 mrad zero offset on the continuous
joint 4, 60 random configurations.

Usage: ``/work/figaroh-venv/bin/python scripts/bench_figaroh.py [--noise 1e-4] [--held-out 200]
[--seed 0]`` (about 60 s on a 2-core machine, most of it FIGAROH on the Panda).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata as md
import io
import logging
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

INSTALL = (
    "bench_figaroh needs FIGAROH in its own venv: python3 -m venv /work/figaroh-venv && "
    "/work/figaroh-venv/bin/pip install figaroh && /work/figaroh-venv/bin/pip install -e ."
)
SAMPLES = 60  # random configurations of cases (a), (c), (d)


@dataclass(frozen=True)
class Case:
    """One calibration problem: the nominal and true URDFs, and the configurations measured."""

    name: str
    data: str  # what the data is, for the table
    nominal_urdf: Path
    truth_urdf: Path
    ee: str
    lock: dict
    theta: np.ndarray  # (N, nq) the configurations measured [rad]


@dataclass(frozen=True)
class Outcome:
    """rms tool-position errors [m] of one calibration, or what went wrong."""

    data: float = float("nan")
    held_out: float = float("nan")
    urdf_held_out: float = float("nan")
    note: str = ""
    seconds: float = float("nan")


def _random_in_limits(robot, n: int, rng: np.random.Generator) -> np.ndarray:
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(lo, hi, size=(n, robot.nq))  # (n, nq)


def _positions(robot, theta: np.ndarray) -> np.ndarray:
    return np.array([robot.placement(q).translation for q in theta])  # (N, 3)


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def _cases(tmp: Path, rng: np.random.Generator) -> list[Case]:
    from ilc_pin.bundled import bundled_urdf
    from ilc_pin.ik import IKSolver
    from ilc_pin.robot import load_robot
    from ilc_pin.robots import EXAMPLE_ROBOTS, example_robot_dir
    from ilc_pin.task import PoseTask, se3_to_pose
    from ilc_pin.trajectory import circle
    from ilc_pin.wear import WearSpec, wear_urdf

    def worn(src: Path, spec: WearSpec, name: str) -> Path:
        path = tmp / f"{name}.urdf"
        path.write_bytes(wear_urdf(src, spec, absolute_meshes=True).xml)
        return path

    out = []
    four = Path(bundled_urdf("planar_4link_nominal"))
    four_robot = load_robot(four, "tool")
    out.append(Case("(a) planar 4-link, every link", f"{SAMPLES} random configurations", four,
                    Path(bundled_urdf("planar_4link_worn")), "tool", {},
                    _random_in_limits(four_robot, SAMPLES, rng)))  # fmt: skip

    panda = EXAMPLE_ROBOTS["panda"]
    panda_src = example_robot_dir() / panda.urdf
    panda_worn = worn(panda_src, WearSpec(scale={"panda_joint3": 1.02, "panda_joint5": 0.985},
                                          offset={"panda_joint7": (0.0, 0.003, 0.0)},
                                          zero_offset={"panda_joint2": 0.002}), "panda_worn")  # fmt: skip
    nominal = load_robot(panda_src, panda.ee, lock=panda.lock)
    start = np.array(panda.home)
    pose = se3_to_pose(nominal.placement(start))
    reference = np.hstack([circle(pose[:3], 0.05, 100, "z"), np.tile(pose[3:], (100, 1))])
    path = IKSolver(nominal, PoseTask(), theta_rest=start).solve_path(reference, start).theta
    out.append(Case("(b) Panda, links and a zero offset", "one 5 cm circle (100 samples)", panda_src,
                    panda_worn, panda.ee, dict(panda.lock), path))  # fmt: skip

    arm6 = Path(bundled_urdf("arm6_nominal"))
    arm6_tool = worn(arm6, WearSpec(offset={"tool_joint": (0.004, -0.003, 0.010)}), "arm6_tool")
    out.append(Case("(c) arm6, tool frame only", f"{SAMPLES} random configurations", arm6, arm6_tool,
                    "tool", {}, _random_in_limits(load_robot(arm6, "tool"), SAMPLES, rng)))  # fmt: skip

    kinova = EXAMPLE_ROBOTS["kinova"]
    kinova_src = example_robot_dir() / kinova.urdf
    kinova_worn = worn(kinova_src, WearSpec(zero_offset={"j2s6s200_joint_4": 0.010}), "kinova_worn")
    kinova_robot = load_robot(kinova_src, kinova.ee, lock=kinova.lock)
    out.append(Case("(d) Kinova, continuous joint 4 zero", f"{SAMPLES} random configurations", kinova_src,
                    kinova_worn, kinova.ee, dict(kinova.lock),
                    _random_in_limits(kinova_robot, SAMPLES, rng)))  # fmt: skip
    return out


# ----------------------------------------------------------------------------- ilc_pin


def _ilc_pin(case: Case, y: np.ndarray, held_out: np.ndarray, truth_held: np.ndarray, tmp: Path) -> Outcome:
    from ilc_pin.calibration import calibrate
    from ilc_pin.robot import load_robot
    from ilc_pin.task import PositionTask
    from ilc_pin.wear import patch_urdf

    nominal = load_robot(case.nominal_urdf, case.ee, lock=case.lock)
    t0 = time.perf_counter()
    cal = calibrate(nominal, PositionTask(), [(case.theta, y)])
    seconds = time.perf_counter() - t0
    path = tmp / f"ilc_pin_{case.name[1]}.urdf"
    path.write_bytes(patch_urdf(case.nominal_urdf, cal.origin_changes(), name="calibrated",
                                absolute_meshes=True).xml)  # fmt: skip
    written = load_robot(path, case.ee, lock=case.lock)
    return Outcome(
        data=_rms(_positions(cal.robot, case.theta), y),
        held_out=_rms(_positions(cal.robot, held_out), truth_held),
        urdf_held_out=_rms(_positions(written, held_out), truth_held),
        note=f"{cal.determined} of {len(cal.parameters)} directions determined",
        seconds=seconds,
    )


# ----------------------------------------------------------------------------- FIGAROH


def _figaroh_config(case: Case, model, csv: Path, n: int) -> str:
    """The minimal unified YAML FIGAROH 1.0 reads: one marker, position measured."""
    import yaml

    chain = [model.names[j] for j in model.supports[model.frames[model.getFrameId(case.ee)].parentJoint]][1:]
    config = {
        "robot": {"name": model.name},
        "tasks": {
            "calibration": {
                "kinematics": {"base_frame": "universe", "tool_frame": case.ee},
                "measurements": {
                    "markers": [{"reference_joint": chain[-1], "measurable_dof": [True] * 3 + [False] * 3}]
                },
                "parameters": {"calibration_level": "full_params"},
                "data": {"source_file": str(csv), "number_of_samples": n},
            }
        },
    }
    return yaml.safe_dump(config)


def _figaroh_class():
    from figaroh.calibration.base_calibration import BaseCalibration
    from figaroh.calibration.calibration_tools import calc_updated_fkm

    class PositionCalibration(BaseCalibration):
        """The position residual (measured - predicted), weighted by FIGAROH's own rule."""

        def cost_function(self, var):
            predicted = calc_updated_fkm(self.model, self.data, var, self.q_measured, self.calib_config)
            return self.apply_measurement_weighting(predicted - self.PEE_measured)

    return PositionCalibration


def _figaroh_q(cfg: dict, q0: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Configurations as FIGAROH's data loader builds them from a CSV of joint values: ``q0``
    with each active joint's value at its ``idx_q``."""
    q = np.tile(q0, (len(theta), 1))
    q[:, cfg["config_idx"]] = theta
    return q


def _figaroh_fk(model, cfg: dict, var: np.ndarray, q: np.ndarray) -> np.ndarray:
    from figaroh.calibration.calibration_tools import calc_updated_fkm

    flat = calc_updated_fkm(model, model.createData(), var, q, dict(cfg, NbSample=len(q)))
    return flat.reshape(3, len(q)).T  # (N, 3): FIGAROH's order is component-major


def _figaroh(case: Case, y: np.ndarray, held_out: np.ndarray, truth_held: np.ndarray, tmp: Path) -> Outcome:
    import pandas as pd
    import pinocchio as pin
    from figaroh.tools.urdf_exporter import export_urdf

    from ilc_pin.robot import load_robot

    model = pin.buildModelFromUrdf(str(case.nominal_urdf))
    robot = type("FigarohRobot", (), {"model": model, "data": model.createData(), "q0": pin.neutral(model)})()
    csv, config = tmp / f"figaroh_{case.name[1]}.csv", tmp / f"figaroh_{case.name[1]}.yaml"
    config.write_text(_figaroh_config(case, model, csv, len(y)))
    calib = _figaroh_class()(robot, str(config))
    joints = [model.names[j] for j in calib.calib_config["actJoint_idx"]]
    columns = {"x1": y[:, 0], "y1": y[:, 1], "z1": y[:, 2]}
    ours = load_robot(case.nominal_urdf, case.ee, lock=case.lock).joint_names
    columns.update({j: case.theta[:, ours.index(j)] for j in joints})  # one value per joint, as measured
    pd.DataFrame(columns).to_csv(csv, index=False)
    calib.calib_config["known_baseframe"] = True  # the world frame is the robot's base
    calib.calib_config["known_tipframe"] = False  # the tool point is estimated (pEEx_1, ...)
    sink = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(sink), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        calib.initialize()
        calib.solve(enable_logging=False)
    seconds = time.perf_counter() - t0
    cfg, var = calib.calib_config, np.asarray(calib.var_)
    note = f"status {calib.STATUS}, {len(var)} parameters"
    if calib.STATUS != "CALIBRATED":
        note += f" ({calib.LM_result.message.rstrip('.')})"
    path = tmp / f"figaroh_{case.name[1]}.urdf"
    try:
        with contextlib.redirect_stdout(sink):
            corrections = calib.joint_corrections()
    except Exception as exc:  # noqa: BLE001 - reported in the table: what FIGAROH does
        note += f"; its export refuses ({type(exc).__name__}), URDF from allow_failed_fit=True"
        with contextlib.redirect_stdout(sink):
            corrections = calib.joint_corrections(allow_failed_fit=True)
    export_urdf(case.nominal_urdf, corrections, output_path=path)
    left_out = sorted(calib.metrology_frames())
    if left_out:
        note += f"; not in its URDF: {', '.join(left_out)}"
    return Outcome(
        data=_rms(_figaroh_fk(model, cfg, var, calib.q_measured), y),
        held_out=_rms(_figaroh_fk(model, cfg, var, _figaroh_q(cfg, robot.q0, held_out)), truth_held),
        urdf_held_out=_rms(_positions(load_robot(path, case.ee, lock=case.lock), held_out), truth_held),
        note=note,
        seconds=seconds,
    )


def _guarded(run, *args) -> Outcome:
    try:
        return run(*args)
    except Exception as exc:  # noqa: BLE001 - reported in the table: what each tool does
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        return Outcome(note=f"raised {type(exc).__name__}: {text[:120]}")


# ----------------------------------------------------------------------------- main


def _mm(x: float) -> str:
    return "-" if np.isnan(x) else f"{1e3 * x:.3f}"


def bench(noise: float, n_held: int, seed: int, log=print) -> list[str]:
    from ilc_pin.robot import load_robot

    rng = np.random.default_rng(seed)
    lines = [
        f"FIGAROH {md.version('figaroh')} against ilc_pin {md.version('ilc_pin')} (pin {md.version('pin')}), "
        f"position measurements, noise {1e3 * noise:g} mm per coordinate (seed {seed}); rms tool error "
        f"[mm] on the data (against the measurements) and on {n_held} held-out random in-limit "
        "configurations (against the truth)",
        "",
        "| case | data | nominal data / held-out | FIGAROH fit data / held-out | FIGAROH URDF held-out "
        "| ilc_pin data / held-out | ilc_pin URDF held-out |",
        "|---|---|---|---|---|---|---|",
    ]
    notes = []
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        for case in _cases(tmp, rng):
            t0 = time.perf_counter()
            truth = load_robot(case.truth_urdf, case.ee, lock=case.lock)
            nominal = load_robot(case.nominal_urdf, case.ee, lock=case.lock)
            y = _positions(truth, case.theta) + rng.normal(0.0, noise, size=(len(case.theta), 3))
            held_out = _random_in_limits(truth, n_held, rng)
            truth_held = _positions(truth, held_out)
            fig = _guarded(_figaroh, case, y, held_out, truth_held, tmp)
            ours = _guarded(_ilc_pin, case, y, held_out, truth_held, tmp)
            lines.append(
                f"| {case.name} | {case.data} | {_mm(_rms(_positions(nominal, case.theta), y))} / "
                f"{_mm(_rms(_positions(nominal, held_out), truth_held))} | {_mm(fig.data)} / "
                f"{_mm(fig.held_out)} | {_mm(fig.urdf_held_out)} | {_mm(ours.data)} / {_mm(ours.held_out)} | "
                f"{_mm(ours.urdf_held_out)} |"
            )
            notes.append(
                f"{case.name}: FIGAROH {fig.seconds:.2f} s, {fig.note}; "
                f"ilc_pin {ours.seconds:.2f} s, {ours.note}"
            )
            log(f"bench-figaroh: {case.name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return lines + [""] + notes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, default=1e-4, help="measurement noise per coordinate [m]")
    parser.add_argument("--held-out", type=int, default=200, help="held-out random configurations")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        import figaroh  # noqa: F401
    except ImportError:
        print(INSTALL, file=sys.stderr)
        return 2
    logging.getLogger("figaroh").setLevel(logging.ERROR)
    t0 = time.perf_counter()
    print("\n".join(bench(args.noise, args.held_out, args.seed)))
    print(f"\n{time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
