"""A study's design: worn twins of one nominal robot, and the grid of runs over them (pure).

Twin ``k`` (0-based) of a nominal robot is the nominal with every parameter of its chain
(:func:`~ilc_pin.calibration.chain_parameters`: each joint origin's translation, fixed joints and
the tool frame included) perturbed, drawn from ``numpy.random.default_rng((seed, k))``::

    dx, dy, dz ~ N(0, wear_sigma^2)          per origin coordinate [m]
    zero       ~ N(0, zero_offset_sigma^2)   per revolute joint, its zero offset [rad]

in the chain's order (a zero offset drawn only when ``zero_offset_sigma > 0``, after all the
translations), so that any twin, and any row of a study, can be rebuilt on its own.

The runs are the product ``robots x gamma x law x noise``, robot-major: row ``i`` has a fixed
place in :meth:`StudyDesign.rows`, which is what a resumed study counts on. A noisy run's
measurement noise is seeded per twin (:meth:`StudyDesign.noise_seed`), the same for every gain,
law and noise level of that twin: the runs of one twin see the same draws, scaled by sigma (a
paired comparison).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..calibration import Parameter, apply_changes
from ..errors import ConfigurationError
from ..robot import Robot

__all__ = ["LAWS", "Row", "StudyDesign", "parse_list", "twin_changes"]

LAWS = ("paper", "model", "dynamic")
"""The learning laws a study may sweep (:mod:`ilc_pin.laws`; ``dynamic``: timed runs only)."""


@dataclass(frozen=True)
class Row:
    """One learning run of a study: twin ``robot`` learning with gain ``gamma``, law ``law`` and
    measurement noise ``noise`` [m per coordinate, rad for orientation]."""

    index: int
    robot: int
    gamma: float
    law: str
    noise: float


def parse_list(flag: str, text: str, *, low: float = 0.0, strict: bool = False) -> list[float]:
    """``"0.5,1,1.5"`` -> ``[0.5, 1.0, 1.5]``: finite numbers ``>= low`` (``> low`` when
    ``strict``), each once; a one-line :class:`ConfigurationError` naming ``flag`` otherwise."""
    items = [item.strip() for item in str(text).split(",")]
    out: list[float] = []
    for item in items:
        try:
            value = float(item)
        except ValueError:
            raise ConfigurationError(f"{flag} {text!r}: {item!r} is not a number") from None
        if not math.isfinite(value) or value < low or (strict and value == low):
            raise ConfigurationError(
                f"{flag} {text!r}: every value must be a finite number {'>' if strict else '>='} {low:g}, "
                f"got {item}"
            )
        if value in out:
            raise ConfigurationError(f"{flag} {text!r}: {item} is given twice")
        out.append(value)
    return out


def twin_changes(
    parameters: Sequence[Parameter], wear_sigma: float, zero_offset_sigma: float, seed: int, k: int
) -> dict[str, float]:
    """The parameter changes ``{"joint.kind": value}`` [m, rad] of twin ``k`` (module docstring)."""
    rng = np.random.default_rng((int(seed), int(k)))
    translations = [p for p in parameters if p.kind != "zero"]
    zeros = [p for p in parameters if p.kind == "zero"]
    changes = dict(
        zip(
            (f"{p.joint}.{p.kind}" for p in translations),
            rng.normal(0.0, wear_sigma, len(translations)).tolist(),
            strict=True,
        )
    )
    if zero_offset_sigma > 0:
        changes.update(
            zip(
                (f"{p.joint}.zero" for p in zeros),
                rng.normal(0.0, zero_offset_sigma, len(zeros)).tolist(),
                strict=True,
            )
        )
    return changes


@dataclass(frozen=True)
class StudyDesign:
    """The twins and the sweep axes of a study.

    Attributes:
        robots: number of worn twins, >= 1.
        wear_sigma: standard deviation of each origin coordinate's change [m].
        zero_offset_sigma: standard deviation of each revolute joint's zero offset [rad] (0: none).
        seed: the study's seed ``S`` (twin ``k`` from ``(S, k)``).
        gammas, laws, noises: the sweep axes (gains; ``paper``/``model``/``dynamic``; noise levels [m, rad]).
    """

    robots: int
    wear_sigma: float
    zero_offset_sigma: float
    seed: int
    gammas: tuple[float, ...]
    laws: tuple[str, ...]
    noises: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.robots < 1:
            raise ConfigurationError(f"--robots must be >= 1, got {self.robots}")
        for flag, value in (
            ("--wear-random", self.wear_sigma),
            ("--zero-offset-random", self.zero_offset_sigma),
        ):
            if not (math.isfinite(value) and value >= 0):
                raise ConfigurationError(f"{flag} must be a finite number >= 0, got {value:g}")
        if self.wear_sigma == 0 and self.zero_offset_sigma == 0:
            raise ConfigurationError(
                "the twins would all be the nominal: give --wear-random SIGMA [m] (and/or "
                "--zero-offset-random SIGMA [rad]) > 0"
            )
        unknown = [law for law in self.laws if law not in LAWS]
        if unknown or not self.laws or len(set(self.laws)) != len(self.laws):
            raise ConfigurationError(
                f"--law {','.join(self.laws)!r}: give one or more of {', '.join(LAWS)}, each once"
            )
        if not self.gammas or not self.noises:
            raise ConfigurationError("--gamma and --noise need at least one value each")

    @property
    def size(self) -> int:
        """The number of runs."""
        return self.robots * len(self.gammas) * len(self.laws) * len(self.noises)

    def rows(self) -> list[Row]:
        """Every run, robot-major (then gamma, law, noise), numbered from 0."""
        out = []
        for k in range(self.robots):
            for gamma in self.gammas:
                for law in self.laws:
                    for noise in self.noises:
                        out.append(Row(len(out), k, gamma, law, noise))
        return out

    def noise_seed(self, k: int) -> int:
        """The seed of twin ``k``'s measurement noise (:class:`~ilc_pin.plant.NoisyPlant` draws
        trial ``t`` from ``(noise_seed, t)``): independent of the wear's stream ``(seed, k)``."""
        return int(np.random.SeedSequence((int(self.seed), int(k), 1)).generate_state(1)[0])

    def twin(self, nominal: Robot, parameters: Sequence[Parameter], k: int) -> Robot:
        """Worn twin ``k`` of ``nominal`` (same joints, bounds and tool frame)."""
        return apply_changes(
            nominal, twin_changes(parameters, self.wear_sigma, self.zero_offset_sigma, self.seed, k)
        )

    def as_dict(self) -> dict:
        """The design as JSON-friendly values (what study.json stores and a resume compares)."""
        return {
            "robots": self.robots,
            "wear_sigma": self.wear_sigma,
            "zero_offset_sigma": self.zero_offset_sigma,
            "seed": self.seed,
            "gammas": list(self.gammas),
            "laws": list(self.laws),
            "noises": list(self.noises),
        }
