"""Trials to tolerance: the paper's law (Eq. 14) against the identified-model law, side by side.

Cases: the bundled 4-link figure-eight under Eq. 23 (xy), the 2-link Table 1 example (pointing,
xy), the bundled arm6 and a worn Panda on a 5 cm circle (pose), and arm6 on a wide joint-space
sweep (a pose reference through the nominal's forward kinematics of every joint moving over most
of its range: it excites every identifiable direction). Each is run noise-free, counting the
trials to a max error of ``1e-6``, and with a 0.02 mm measurement noise (laser-tracker class: the
``NoisyPlant``, seeded), reporting each law's error floor (the median max error of its last four
of twelve trials) and the trials to reach 1.5 times it. The wide sweep's first noisy trial is
calibrated and its tool error on random in-limit configurations compared with the nominal's.
Each noise-free run also reports the largest joint step between two trials' commands and, where
it exceeds the trust region of ``ilc-pin run`` (:data:`~ilc_pin.trust.DEFAULT_MAX_STEP`), is run
again within it (elsewhere the trust region changes nothing: no plan leaves it).
FIGAROH is not run here (it wants a YAML description and a subclass per robot, and ~1 GB in a
venv of its own): ``scripts/bench_figaroh.py`` runs it beside ``ilc_pin.calibration.calibrate``
on the same recorded data, and docs/tutorials/calibration.md records its table.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..bundled import bundled_urdf
from ..calibration import calibrate
from ..ik import IKSolver
from ..ilc import run_ilc
from ..plant import KinematicPlant, NoisyPlant
from ..robot import Robot, load_robot
from ..robots import EXAMPLE_ROBOTS, example_robot_dir
from ..task import PlanarTask, PoseTask, Task, se3_to_pose
from ..trajectory import circle, figure_eight, joint_sweep
from ..trust import DEFAULT_MAX_STEP
from ..wear import WearSpec, wear_urdf

__all__ = ["CASES", "Case", "bench_laws", "format_laws"]

TOL = 1e-6  # [task units]: the max error the noise-free runs must reach
NOISE = 2e-5  # [m, rad]: a laser tracker
MAX_TRIALS = 12


@dataclass(frozen=True)
class Case:
    name: str
    nominal: Robot
    actual: Robot
    task: Task
    reference: np.ndarray
    start: np.ndarray
    gamma_paper: float  # the paper law's gain (the paper's own for its examples)


def _circle(robot: Robot, start: np.ndarray, radius: float = 0.05, n: int = 100) -> np.ndarray:
    pose = se3_to_pose(robot.placement(start))
    pts = circle(pose[:3], radius, n, "z")
    return np.hstack([pts, np.tile(pose[3:], (n, 1))])


def _sweep(robot: Robot, start: np.ndarray, n: int = 200) -> np.ndarray:
    """Poses of a joint-space sweep (:func:`~ilc_pin.trajectory.joint_sweep`)."""
    q = joint_sweep(start, robot.lower, robot.upper, n)
    return np.array([se3_to_pose(robot.placement(qj)) for qj in q])


def _panda(tmp: str):
    from pathlib import Path

    spec = EXAMPLE_ROBOTS["panda"]
    src = example_robot_dir() / spec.urdf
    worn_spec = WearSpec(
        scale={"panda_joint3": 1.02, "panda_joint5": 0.985},
        offset={"panda_joint7": (0.0, 0.003, 0.0)},
        zero_offset={"panda_joint2": 0.002},
    )
    path = Path(tmp) / "panda_worn.urdf"
    path.write_bytes(wear_urdf(src, worn_spec, absolute_meshes=True).xml)
    nominal = load_robot(src, spec.ee, lock=spec.lock)
    return nominal, load_robot(path, spec.ee, lock=spec.lock), np.array(spec.home)


def cases(tmp: str) -> list[Case]:
    """The benchmark's cases (a worn Panda is written into ``tmp``)."""
    from ..paper.experiments import TABLE1_SEED, TABLE1_TARGET, two_link_models

    out = []
    four_nom = load_robot(bundled_urdf("planar_4link_nominal"), "tool")
    four_worn = load_robot(bundled_urdf("planar_4link_worn"), "tool")
    out.append(Case("4-link figure-eight (xy, Eq. 23)", four_nom, four_worn, PlanarTask(), figure_eight(),
                    four_nom.clip(np.full(4, 1e-3)), 0.9))  # fmt: skip
    two_nom, two_worn = two_link_models()
    out.append(Case("2-link Table 1 (pointing)", two_nom, two_worn, PlanarTask(), np.array([TABLE1_TARGET]),
                    np.array(TABLE1_SEED), 1.0))  # fmt: skip
    arm_nom = load_robot(bundled_urdf("arm6_nominal"), "tool")
    arm_worn = load_robot(bundled_urdf("arm6_worn"), "tool")
    arm_start = arm_nom.clip(np.array([0.0, 0.5, 0.8, 0.0, 0.6, 0.0]))
    out.append(Case("arm6 circle 5 cm (pose)", arm_nom, arm_worn, PoseTask(), _circle(arm_nom, arm_start),
                    arm_start, 1.0))  # fmt: skip
    panda_nom, panda_worn, panda_start = _panda(tmp)
    out.append(Case("Panda circle 5 cm (pose)", panda_nom, panda_worn, PoseTask(),
                    _circle(panda_nom, panda_start), panda_start, 1.0))  # fmt: skip
    out.append(Case("arm6 wide sweep (pose)", arm_nom, arm_worn, PoseTask(), _sweep(arm_nom, arm_start),
                    arm_start, 1.0))  # fmt: skip
    return out


CASES = ("4-link figure-eight", "2-link Table 1", "arm6 circle", "Panda circle", "arm6 wide sweep")


def _run(case: Case, law: str, noise: float, seed: int, tol: float, max_trials: int, max_step=None):
    plant = KinematicPlant(case.actual, case.task)
    if noise:
        plant = NoisyPlant(plant, case.task, noise, seed)
    gamma = case.gamma_paper if law == "paper" else 1.0
    solver = IKSolver(case.nominal, case.task, theta_rest=case.start)
    t0 = time.perf_counter()
    result = run_ilc(solver, plant, case.reference, gamma, tol=tol, max_trials=max_trials, metric="max",
                     theta0=case.start, law=law, max_step=max_step)  # fmt: skip
    return result, time.perf_counter() - t0


def _largest_step(result) -> float:
    """The largest change of a joint between two trials' commands [rad or m]."""
    thetas = [t.theta for t in result.trials]
    return max(
        (float(np.abs(b - a).max()) for a, b in zip(thetas[:-1], thetas[1:], strict=True)), default=0.0
    )


def _trusted(case: Case, law: str, clean, seed: int) -> dict:
    """The noise-free run within the trust region: the same as ``clean`` when no step of it left
    the region, else run again."""
    if _largest_step(clean) <= DEFAULT_MAX_STEP:
        result = clean
    else:
        result = _run(case, law, 0.0, seed, TOL, MAX_TRIALS, DEFAULT_MAX_STEP)[0]
    return {
        "trials": len(result.trials) if result.converged else None,
        "status": result.status,
        "errors": [t.norms["max"] for t in result.trials],
        "limited": result.trials[-1].ik_status.get("limited", 0),  # samples held back in the last trial
        "largest_step": _largest_step(result),
        "violations": result.violations,
    }


def _tool_rms(truth: Robot, model: Robot, n: int = 200, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(truth.lower), truth.lower, -np.pi)
    hi = np.where(np.isfinite(truth.upper), truth.upper, np.pi)
    qs = rng.uniform(lo, hi, size=(n, truth.nq))
    err = [np.linalg.norm(model.placement(q).translation - truth.placement(q).translation) for q in qs]
    return float(np.sqrt(np.mean(np.square(err))))


def bench_laws(seed: int = 0, log=None, noisy: bool = True) -> dict:
    """Run every case with both laws, noise-free and (``noisy``) with noise; the numbers as a dict."""
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases(tmp):
            row: dict = {"case": case.name, "samples": len(case.reference), "gamma_paper": case.gamma_paper}
            for law in ("paper", "model"):
                clean, seconds = _run(case, law, 0.0, seed, TOL, MAX_TRIALS)
                errors, floor, reach = [], math.nan, None
                if noisy:
                    noisy_run, _ = _run(case, law, NOISE, seed, 1e-300, MAX_TRIALS)
                    errors = [t.norms["max"] for t in noisy_run.trials]
                    floor = float(np.median(errors[-4:]))
                    reach = next((k + 1 for k, e in enumerate(errors) if e < 1.5 * floor), None)
                row[law] = {
                    "trials": len(clean.trials) if clean.converged else None,
                    "status": clean.status,
                    "errors": [t.norms["max"] for t in clean.trials],
                    "violations": clean.violations,
                    "seconds": seconds,
                    "laws": [t.law for t in clean.trials],
                    "noise_floor": floor,
                    "noise_trials_to_1p5_floor": reach,
                    "noise_errors": errors,
                    "largest_step": _largest_step(clean),
                    "trust_region": _trusted(case, law, clean, seed),
                }
            if noisy and case.name.startswith("arm6 wide"):
                first = _run(case, "paper", NOISE, seed, 1e-300, 1)[0].trials[0]
                cal = calibrate(case.nominal, case.task, [(first.theta, first.y)])
                row["calibration"] = {
                    "tool_rms_nominal": _tool_rms(case.actual, case.nominal),
                    "tool_rms_calibrated": _tool_rms(case.actual, cal.robot),
                    "determined": cal.determined,
                    "parameters": len(cal.parameters),
                }
            rows.append(row)
            if log is not None:
                log(f"bench-laws: {case.name} done")
    try:
        import figaroh  # noqa: F401

        figaroh_note = "installed; compared on the same data by scripts/bench_figaroh.py (run it here)"
    except ImportError:
        figaroh_note = (
            "not installed (~1 GB, 60 packages); scripts/bench_figaroh.py compares it on the same data, "
            "in a venv of its own (its docstring says how)"
        )
    return {
        "tol": TOL, "noise": NOISE, "max_trials": MAX_TRIALS, "max_step": DEFAULT_MAX_STEP, "cases": rows,
        "figaroh": figaroh_note,
    }  # fmt: skip


def format_laws(report: dict) -> str:
    """The report as a markdown table and the calibration line."""
    lines = [
        f"Trials to a max error of {report['tol']:g} (noise-free), and with {1e3 * report['noise']:g} mm "
        "noise: the error floor and the trials to reach 1.5 x it",
        "",
        "| case | samples | paper (Eq. 14) | model | paper floor | trials | model floor | trials "
        "| violations |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in report["cases"]:
        p, m = row["paper"], row["model"]
        lines.append(
            f"| {row['case']} | {row['samples']} | {p['trials'] or '>' + str(report['max_trials'])} "
            f"(gamma {row['gamma_paper']:g}) | {m['trials'] or '>' + str(report['max_trials'])} | "
            f"{1e3 * p['noise_floor']:.4f} mm | {p['noise_trials_to_1p5_floor']} | "
            f"{1e3 * m['noise_floor']:.4f} mm | {m['noise_trials_to_1p5_floor']} | "
            f"{p['violations'] + m['violations']} |"
        )
    lines += [
        "",
        f"Within the trust region between trials (--max-step {report['max_step']:g} rad, ilc-pin run's "
        "default): the largest joint step of each noise-free run, then its trials to tolerance within it",
        "",
        "| case | Eq. 14: largest step | within it | model law: largest step | within it |",
        "|---|---|---|---|---|",
    ]
    for row in report["cases"]:
        cells = []
        for law in ("paper", "model"):
            trust = row[law]["trust_region"]
            held = f"{trust['status']} at {1e3 * trust['errors'][-1]:.3g} mm, {trust['limited']} samples held"
            within = str(trust["trials"]) if trust["trials"] else held
            cells += [f"{row[law]['largest_step']:.3g} rad", within]
        lines.append(f"| {row['case']} | " + " | ".join(cells) + " |")
    for row in report["cases"]:
        c = row.get("calibration")
        if c:
            lines += [
                "",
                f"{row['case']}, calibrated from its first noisy trial ({c['determined']} of "
                f"{c['parameters']} directions): tool error on 200 random in-limit configurations "
                f"{1e3 * c['tool_rms_calibrated']:.4f} mm rms against the nominal's "
                f"{1e3 * c['tool_rms_nominal']:.3f} mm "
                f"({100 * c['tool_rms_calibrated'] / c['tool_rms_nominal']:.2f} %)",
            ]
    lines += ["", f"FIGAROH: {report['figaroh']}"]
    return "\n".join(lines)
