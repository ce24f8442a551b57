"""One study run, and a batch of them, wherever they execute (a Dask worker, or this process).

A worker receives the study's *spec* (plain data: the run settings and the design, see
:func:`make_spec`) and a batch of rows. It builds the :class:`StudyContext` (the experiment:
nominal robot, task, reference, start; the chain's parameters) once per process and spec, and
keeps it for every later batch (:func:`context`), so robot models are loaded once per worker, not
per task. Each row then builds its twin (:meth:`StudyDesign.twin`), a fresh
:class:`~ilc_pin.ik.IKSolver` on the nominal and a :class:`~ilc_pin.ilc.Learner`, and learns
until the stopping rule says stop: a row's result depends on its row only, not on the rows a
worker ran before it (the test compares 1 worker, 2 workers and this process row by row).

Every trial of a study runs the compiled batched IK (:meth:`~ilc_pin.ik.IKSolver.solve_path` /
:meth:`~ilc_pin.ik.IKSolver.solve_batch`, whatever the trial's size): numba's start-up (~0.7 s)
is paid once per worker and a study runs thousands of trials. ``ILC_PIN_KERNELS=numpy`` runs
every trial on the numpy single-sample IK instead. One choice for the whole study, so a row's
result never depends on the rows before it.

A row's result (:func:`run_row`) is a flat dict, one column each: see :data:`COLUMNS`.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..calibration import Parameter, chain_parameters
from ..dynamics import ServoPlant
from ..files import to_jsonable
from ..gains import FixedGain
from ..ik import IKSolver
from ..ik.kernels import activate, forced
from ..ilc import Learner
from ..norms import NORMS
from ..plant import KinematicPlant, NoisyPlant
from ..robot import Robot
from ..runs.experiment import Experiment, build_experiment
from ..runs.settings import merge
from .design import Row, StudyDesign

__all__ = ["COLUMNS", "StudyContext", "context", "make_spec", "run_batch", "run_row", "spec_digest"]

COLUMNS: dict[str, str] = {
    "row": "the row's place in the design (robot-major, then gamma, law, noise)",
    "robot": "the twin's index k (drawn from seed (S, k))",
    "seed": "the study's seed S",
    "gamma": "the learning gain",
    "law": "paper (Eq. 14) or model (Eq. 14 on the identified model)",
    "noise": "measurement noise sigma [m per coordinate, rad for orientation]",
    "trials": "trials run",
    "status": "converged, plateau, diverged or trial_cap",
    "converged": "whether the stopping metric went below tol",
    "reason": "why the learning stopped",
    **{f"error_{name}": f"the last trial's {name} norm of the measured error" for name in NORMS},
    "error_first": "the first trial's stopping metric (the nominal model's error)",
    "error_best": "the smallest stopping metric over the trials",
    "true_max": "the last trial's max_j ||e(j)|| without the measurement noise [task units]",
    "violations": "commanded joint values outside the bounds, over every trial (0 expected)",
    "active_bounds": "(sample, joint) pairs at a bound in the last trial",
    "ik_converged": "IK samples converged, over every trial",
    "ik_unreachable": "IK samples unreachable (nearest feasible pose), over every trial",
    "ik_iteration_cap": "IK samples stopped at the iteration cap, over every trial",
    "wall_s": "the row's wall time [s] (the only column that differs between identical studies)",
}
"""The columns of ``results.parquet``, in order, with their meaning."""


def make_spec(settings: dict[str, Any], design: StudyDesign) -> dict[str, Any]:
    """What a worker needs to run any row: plain JSON-friendly data."""
    return to_jsonable({"settings": dict(settings), "design": design.as_dict()})


def spec_digest(spec: dict[str, Any]) -> str:
    """A short hash of ``spec`` (the key of a worker's cached context)."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class StudyContext:
    """What every row of a study shares, built once per process."""

    experiment: Experiment
    design: StudyDesign
    parameters: list[Parameter]
    wear_model: Robot  # the nominal with the URDF's bounds (the twins are made from it)
    batched: bool = True  # every trial on the compiled batched IK (unless ILC_PIN_KERNELS=numpy)

    @classmethod
    def build(cls, spec: dict[str, Any]) -> StudyContext:
        d = spec["design"]
        design = StudyDesign(
            robots=int(d["robots"]),
            wear_sigma=float(d["wear_sigma"]),
            zero_offset_sigma=float(d["zero_offset_sigma"]),
            seed=int(d["seed"]),
            gammas=tuple(float(g) for g in d["gammas"]),
            laws=tuple(d["laws"]),
            noises=tuple(float(s) for s in d["noises"]),
        )
        with tempfile.TemporaryDirectory(prefix="ilc-pin-study-") as tmp:
            exp = build_experiment(merge(spec["settings"]), Path(tmp))
        return cls(exp, design, chain_parameters(exp.actual), exp.actual, forced() != "numpy")


_CONTEXTS: dict[str, StudyContext] = {}
_BUILDS = 0  # contexts built by this process (reported, so a test can check "once per worker")
_SETUP_S = 0.0  # the time they took [s]


def context(spec: dict[str, Any]) -> StudyContext:
    """The study's context in this process, built on first use (with the compiled kernels)."""
    global _BUILDS, _SETUP_S
    key = spec_digest(spec)
    ctx = _CONTEXTS.get(key)
    if ctx is None:
        t0 = time.perf_counter()
        ctx = StudyContext.build(spec)
        if ctx.batched:
            activate()  # numba's start-up, once per process: a study runs thousands of trials
        _CONTEXTS.clear()  # one study at a time per worker: drop a previous study's models
        _CONTEXTS[key] = ctx
        _BUILDS += 1
        _SETUP_S += time.perf_counter() - t0
    return ctx


def run_row(ctx: StudyContext, row: Row, twin: Robot | None = None) -> dict[str, Any]:
    """Learn row ``row`` on its twin (built here unless given); the result's columns are
    :data:`COLUMNS`."""
    t0 = time.perf_counter()
    exp, design = ctx.experiment, ctx.design
    twin = twin if twin is not None else design.twin(ctx.wear_model, ctx.parameters, row.robot)
    task = exp.task
    plant = (
        ServoPlant(exp.nominal, twin, task, exp.times, exp.servo) if exp.servo else KinematicPlant(twin, task)
    )
    measure = plant if row.noise == 0 else NoisyPlant(plant, task, row.noise, design.noise_seed(row.robot))
    learner = Learner(
        IKSolver(exp.nominal, task, theta_rest=exp.start),
        exp.reference,
        FixedGain(row.gamma),
        tol=exp.tol,
        max_trials=exp.max_trials,
        metric=exp.metric,
        theta0=exp.start,
        law=row.law,
        noisy=row.noise > 0,
        batched=ctx.batched,
        timing=exp.timing,
    )
    while learner.stop is None:
        learner.learn(measure.execute(learner.plan()))
    result = learner.result()
    trials = result.trials
    last = trials[-1]
    counts: Counter[str] = Counter()
    for t in trials:
        counts.update(t.ik_status)
    # the noise-free error of the last commands: the measured one when there is no noise
    true_max = (
        float(last.norms["max"])
        if row.noise == 0
        else float(NORMS["max"](task.errors(exp.reference, plant.execute(last.theta))))
    )
    return {
        "row": row.index,
        "robot": row.robot,
        "seed": design.seed,
        "gamma": row.gamma,
        "law": row.law,
        "noise": row.noise,
        "trials": len(trials),
        "status": result.status,
        "converged": result.converged,
        "reason": result.reason,
        **{f"error_{name}": float(last.norms[name]) for name in NORMS},
        "error_first": float(trials[0].e_norm),
        "error_best": float(min(t.e_norm for t in trials)),
        "true_max": true_max,
        "violations": int(result.violations),
        "active_bounds": int(last.active_bounds),
        "ik_converged": int(counts.get("converged", 0)),
        "ik_unreachable": int(counts.get("unreachable", 0)),
        "ik_iteration_cap": int(counts.get("iteration_cap", 0)),
        "wall_s": time.perf_counter() - t0,
    }


def run_batch(spec: dict[str, Any], rows: list[tuple]) -> dict[str, Any]:
    """Run ``rows`` (``(index, robot, gamma, law, noise)`` tuples) of the study ``spec``; the
    task a Dask worker executes. Returns ``{"rows": [result, ...], "pid": ..., "builds": ...,
    "setup_s": ..., "compute_s": ...}`` (the process, how many contexts it built so far, the
    time this task spent building one [s], the time in rows [s])."""
    setup = _SETUP_S
    ctx = context(spec)
    setup = _SETUP_S - setup
    out, twin, twin_k = [], None, None
    t0 = time.perf_counter()
    for item in rows:
        row = Row(*item)
        if row.robot != twin_k:  # consecutive rows of a twin share its model
            twin = ctx.design.twin(ctx.wear_model, ctx.parameters, row.robot)
            twin_k = row.robot
        out.append(run_row(ctx, row, twin))
    return {
        "rows": out,
        "pid": os.getpid(),
        "builds": _BUILDS,
        "setup_s": setup,
        "compute_s": time.perf_counter() - t0,
    }
