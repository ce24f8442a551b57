"""Learning at speed (``ilc-pin bench --fast``): trials to 0.1 mm and to 0.01 mm, the floor and the
limit violations of each law on robots that lag, on the simulated servo of
:mod:`ilc_pin.dynamics` (part 1's), each part of the dynamic law switched off in turn.

Cases (issue 23's targets):

* ``panda-0.8``: the Panda of example-robot-data, a 10 cm circle (radius 5 cm around its home
  tool) in 0.8 s rest to rest, worn links (``panda_joint3`` 2 % longer, ``panda_joint5`` 3 mm
  off) and every link 10 % heavier, a 5 Hz servo (damping 0.7) with a 10 ms delay;
* ``panda-0.5``: the same once round in 0.5 s, at the velocity limits;
* ``planar-8``: the paper's worn 4-link arm under Eq. 23 with links 10 % heavier, the
  figure-eight (Eq. 24, half size) at ``--duration auto`` (6.02 s: the 2 s the issue names, or
  2.59 s, the shortest the velocity limits allow at the nominal model, leave the learning no room
  and ask for more than the 100 N m its joints have), the same servo.

Laws: ``dynamic`` (the default of a timed run), ``paper`` (Eq. 14 at the same sample, gain 1),
``model`` (Eq. 14 on the identified kinematics), and ``dynamic`` without its delay, without its
servo dynamics (the kinematic coupling ``G = J K`` alone), without the lifted model (one scalar
filter for every joint), and with the zero-phase Q filter. Each run stops at the plateau rule or
after :data:`MAX_TRIALS`.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..laws.dynamic import DynamicLaw, Parts
from ..norms import error_parts

__all__ = ["CASES", "LAWS", "MAX_TRIALS", "bench_fast", "format_fast"]

MAX_TRIALS = 10
TOLERANCES = (2e-4, 1e-4, 5e-5, 1e-5)
"""The errors [m] the table counts the trials to: the targets' 0.2 and 0.05 mm, and 0.1 and 0.01 mm."""
HEAVIER = 1.1
SERVO = "5,0.7,0.01"

_PANDA_LINKS = [f"panda_link{k}" for k in range(1, 8)] + ["panda_hand"]
_PANDA_WEAR = "--scale panda_joint3=1.02 --offset panda_joint5=0,0.003,0 " + " ".join(
    f"--mass-scale {link}={HEAVIER}" for link in _PANDA_LINKS
)
_PLANAR_WEAR = None  # the bundled worn arm with heavier links: written into the case's folder

CASES = {
    "panda-0.8": {"robot": "panda", "task": "position", "duration": 0.8, "wear": _PANDA_WEAR},
    "panda-0.5": {"robot": "panda", "task": "position", "duration": 0.5, "wear": _PANDA_WEAR},
    "planar-8": {"duration": "auto"},
}
"""The run settings of each case (the servo added to all)."""

LAWS = {
    "dynamic": ("dynamic", Parts()),
    "paper": ("paper", None),
    "model": ("model", None),
    "dynamic, no delay": ("dynamic", Parts(delay=False)),
    "dynamic, no servo dynamics": ("dynamic", Parts(dynamics=False)),
    "dynamic, no lifted model": ("dynamic", Parts(lifted=False)),
    "dynamic + Q filter": ("dynamic", Parts(qfilter=True)),
}
"""Each law of the table: the ``--law`` it runs and the dynamic law's parts."""


@dataclass
class FastResult:
    case: str
    law: str
    duration: float
    errors: list[float] = field(default_factory=list)  # the largest position error of each trial [m]
    violations: int = 0
    status: str = ""
    seconds: float = 0.0

    def trials_to(self, tol: float) -> int | None:
        return next((k + 1 for k, e in enumerate(self.errors) if e <= tol), None)

    @property
    def floor(self) -> float:
        return min(self.errors)

    @property
    def worst_rise(self) -> float:
        """The largest ratio of a trial's error to the one before (<= 1.1: "never more than 10 % above")."""
        return max((b / a for a, b in zip(self.errors, self.errors[1:], strict=False) if a > 0), default=0.0)


def _planar_actual(folder: Path) -> str:
    from ..bundled import bundled_urdf
    from ..wear import make_wear_spec, wear_urdf

    spec = make_wear_spec(mass_scale=[f"link{k}={HEAVIER}" for k in range(1, 5)])
    worn = wear_urdf(bundled_urdf("planar_4link_worn"), spec)
    path = folder / "planar_4link_worn_heavier.urdf"
    path.write_bytes(worn.xml)
    return str(path)


def run_case(case: str, law: str, max_trials: int = MAX_TRIALS) -> FastResult:
    """One case under one law of :data:`LAWS`."""
    from ..runs.session import RunSession

    name, parts = LAWS[law]
    with tempfile.TemporaryDirectory(prefix="ilc-pin-fast-") as tmp:
        settings = {**CASES[case], "servo": SERVO, "law": name, "max_trials": max_trials, "tol": 1e-9}
        settings["gamma"] = "1"
        if case.startswith("planar"):
            settings["actual"] = _planar_actual(Path(tmp))
        settings["out"] = str(Path(tmp) / "run")
        session = RunSession.open(settings, tmp)
        exp = session.experiment
        if parts is not None:
            session.learner.law = DynamicLaw(exp.times, parts)
        plant = session.simulated_plant()
        result = FastResult(case, law, float(exp.times[-1]))
        t0 = time.perf_counter()
        learner = session.learner
        while learner.stop is None:
            record = learner.learn(plant.execute(learner.plan()))
            result.errors.append(float(np.nanmax(error_parts(record.e).position)))
            result.violations += record.violations
        result.status = learner.stop[0]
        result.seconds = time.perf_counter() - t0
    return result


def bench_fast(
    cases=tuple(CASES), laws=tuple(LAWS), max_trials: int = MAX_TRIALS, log=None
) -> list[FastResult]:
    """Every case under every law (``log(line)`` as each finishes)."""
    out = []
    for case in cases:
        for law in laws:
            result = run_case(case, law, max_trials)
            out.append(result)
            if log is not None:
                log(f"{case:18} {law:28} {_row(result)}")
    return out


def _fmt_trials(n: int | None) -> str:
    return "-" if n is None else str(n)


def _row(r: FastResult) -> str:
    reached = " ".join(f"{_fmt_trials(r.trials_to(tol)):>6}" for tol in TOLERANCES)
    return (
        f"{1e3 * r.errors[0]:9.3g} {reached} {1e3 * r.floor:9.3g} {r.worst_rise:6.2f} {len(r.errors):>6} "
        f"{r.violations:>4}  {r.status} ({r.seconds:.0f} s)"
    )


def format_fast(results: list[FastResult]) -> str:
    """The table: per case and law, trial 1's error [mm], trials to each of :data:`TOLERANCES`, the
    floor (the best trial's error) [mm], the largest rise from one trial to the next, the trials
    run, the limit violations."""
    lines = [
        f"servo {SERVO} (HZ,ZETA,DELAY [s]); links {HEAVIER:g}x heavier; errors: the largest position "
        "error [mm]",
        f"{'case':18} {'law':28} {'trial 1':>9} "
        + " ".join(f"{f'{1e3 * tol:g} mm':>6}" for tol in TOLERANCES)
        + f" {'floor':>9} {'rise':>6} {'trials':>6} {'viol':>4}",
    ]
    for r in results:
        lines.append(f"{r.case + f' ({r.duration:g} s)':18} {r.law:28} {_row(r)}")
    return "\n".join(lines)


CASE_NAMES = {
    "panda-0.8": "Panda circle in 0.8 s",
    "panda-0.5": "Panda circle in 0.5 s (at the velocity limits)",
    "planar-8": "the paper's 4-link figure-eight (auto, 6.02 s)",
}
LAW_NAMES = {"dynamic": "dynamic", "paper": "Eq. 14"}


def _length(value: float) -> str:
    """[m] in mm: 4 decimals below 1 mm, 4 significant digits above."""
    mm = 1e3 * value
    return f"{mm:.4f} mm" if mm < 1 else f"{mm:.4g} mm"


def markdown_rows(results: list[FastResult]) -> list[str]:
    """The README's rows (``| case | law | trial 1 | to 0.2 mm | to 0.05 mm | floor | largest rise |
    violations |``) of ``results``."""
    rows = []
    for r in results:
        to = [_fmt_trials(r.trials_to(tol)) for tol in (2e-4, 5e-5)]
        law = LAW_NAMES.get(r.law, r.law)
        rows.append(
            f"| {CASE_NAMES[r.case]} | {law} | {_length(r.errors[0])} | {to[0]} | {to[1]} | "
            f"{_length(r.floor)} | {r.worst_rise:.2f} | {r.violations} |"
        )
    return rows
