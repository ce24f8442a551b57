"""Settings of ``ilc-pin run``: one schema for the flags, the ``--config`` TOML file and run.json.

A TOML file holds the same settings as the flags, under the flag names (``max_trials`` or
``max-trials``)::

    robot = "panda"
    wear = "--scale panda_joint3=1.02 --offset panda_joint7=0,0.003,0"
    task = "pose"
    reference = "circle"
    radius = 0.05          # [m]
    gamma = 1.0
    limits = ["panda_joint1=-2:2"]     # or a table: limits = { panda_joint1 = [-2, 2] }
    max_trials = 6

Relative paths in the file are relative to the file's folder. Precedence, lowest first: the
defaults, the file, the flags (a flag given on the command line always wins). Every value is
normalised to one canonical, JSON-friendly form (paths absolute, numbers as floats, lists of
``JOINT=...`` strings), which is what run.json stores and what ``--resume`` compares.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigurationError

__all__ = [
    "KEYS",
    "Key",
    "REFERENCE_NAMES",
    "load_config",
    "merge",
    "normalise",
]

REFERENCE_NAMES = ("figure8", "pointing", "circle", "sweep", "square", "line", "polyline")
"""Built-in references; any other ``reference`` value is the path of a CSV file."""


@dataclass(frozen=True)
class Key:
    """One setting: its kind and whether it changes what the trials compute (``identity``)."""

    kind: str  # path | paths | str | float | int | bool | joints | vector | reference | gamma | duration
    identity: bool = True
    choices: tuple[str, ...] = ()


KEYS: dict[str, Key] = {
    "nominal": Key("path"),
    "robot": Key("str"),
    "actual": Key("path"),
    "wear": Key("str"),
    "ee": Key("str"),
    "task": Key("str", choices=("xy", "position", "pose")),
    "reference": Key("reference"),
    "center": Key("vector", choices=("start", "paper")),
    "radius": Key("float"),
    "size": Key("float"),
    "points": Key("str"),
    "samples": Key("int"),
    "normal": Key("str", choices=("x", "y", "z")),
    "target": Key("vector"),
    "start": Key("vector", choices=("auto", "paper")),
    "gamma": Key("gamma"),
    "limits": Key("joints"),
    "no_limits": Key("bool"),
    "allow_wider_limits": Key("bool", identity=False),
    "lock": Key("joints"),
    "max_trials": Key("int", identity=False),
    "tol": Key("float", identity=False),
    "metric": Key("str", identity=False, choices=("eq15", "table1", "max", "rms")),
    "law": Key("str", choices=("paper", "model", "dynamic")),
    "noise": Key("float"),
    "seed": Key("int"),
    "gamma_schedule": Key("str"),
    "duration": Key("duration"),
    "rate": Key("float"),
    "hold": Key("float"),
    "velocity_limits": Key("joints"),
    "velocity_scale": Key("float"),
    "acceleration_limits": Key("joints"),
    "servo": Key("str"),
    "plant": Key("str", choices=("sim", "manual")),
    "plant_cmd": Key("str", identity=False),
    "plant_timeout": Key("float", identity=False),
    "plausible": Key("float", identity=False),
    "plausible_angle": Key("float", identity=False),
    "max_step": Key("float", identity=False),
    "allow_unreachable": Key("bool", identity=False),
    "out": Key("path", identity=False),
    "viz": Key("bool", identity=False),
    "viz_url": Key("str", identity=False),
    "no_ghost": Key("bool", identity=False),
    "html": Key("path", identity=False),
    "plots": Key("path", identity=False),
    "package_dir": Key("paths", identity=False),
}
"""Every setting of ``ilc-pin run`` (TOML key = flag name with ``_`` for ``-``)."""


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ConfigurationError(f"setting {key!r}: expected a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigurationError(f"setting {key!r}: expected a number, got {value!r}") from None


def _joint_items(key: str, value: Any, sep: str) -> list[str]:
    """``["j=v", ...]`` or ``{j: v}`` / ``{j: [lo, hi]}`` -> ``["j=v", ...]``."""
    if isinstance(value, str):
        return [value]
    if isinstance(value, Mapping):
        out = []
        for joint, v in value.items():
            if isinstance(v, (list, tuple)):
                v = sep.join(str(x) for x in v)
            out.append(f"{joint}={v}")
        return out
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return list(value)
    raise ConfigurationError(
        f"setting {key!r}: expected a list of 'JOINT=...' strings or a table, got {value!r}"
    )


def _absolute(base: Path, value: str | Path) -> str:
    """``value`` relative to ``base``, absolute, with ``..`` folded (symlinks are not resolved)."""
    return os.path.normpath((base / Path(value).expanduser()).absolute())


def normalise(key: str, value: Any, base: Path | None = None) -> Any:
    """The canonical form of ``value`` for setting ``key`` (``None`` stays ``None``).

    ``base`` is the folder relative paths are resolved against (default: the working directory).
    """
    if value is None:
        return None
    if key not in KEYS:
        raise ConfigurationError(f"unknown setting {key!r}; settings: {', '.join(KEYS)}")
    spec = KEYS[key]
    kind = spec.kind
    base = base or Path.cwd()
    if kind == "path":
        if not isinstance(value, (str, Path)) or not str(value):
            raise ConfigurationError(f"setting {key!r}: expected a path, got {value!r}")
        return _absolute(base, value)
    if kind == "paths":
        items = [value] if isinstance(value, (str, Path)) else value
        paths = isinstance(items, (list, tuple)) and all(isinstance(v, (str, Path)) and str(v) for v in items)
        if not paths:
            raise ConfigurationError(f"setting {key!r}: expected a path or a list of paths, got {value!r}")
        return [_absolute(base, v) for v in items]
    if kind == "reference":
        if not isinstance(value, (str, Path)) or not str(value):
            raise ConfigurationError(f"setting {key!r}: expected {', '.join(REFERENCE_NAMES)} or a CSV path")
        if str(value) in REFERENCE_NAMES:
            return str(value)
        return _absolute(base, value)
    if kind == "str":
        if not isinstance(value, str):
            raise ConfigurationError(f"setting {key!r}: expected a string, got {value!r}")
        if spec.choices and value not in spec.choices:
            raise ConfigurationError(f"setting {key!r}: {value!r} is not one of {', '.join(spec.choices)}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigurationError(f"setting {key!r}: expected true or false, got {value!r}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            raise ConfigurationError(f"setting {key!r}: expected an integer, got {value!r}")
        try:
            return int(value)
        except ValueError:
            raise ConfigurationError(f"setting {key!r}: expected an integer, got {value!r}") from None
    if kind == "float":
        number = _number(key, value)
        if math.isnan(number):
            raise ConfigurationError(f"setting {key!r}: not a number")
        return number
    if kind == "duration":  # [s], or "auto": the shortest within the limits
        if isinstance(value, str) and value.strip() == "auto":
            return "auto"
        try:
            number = _number(key, value)
        except ConfigurationError:
            number = math.nan
        if not (math.isfinite(number) and number > 0):
            raise ConfigurationError(f"setting {key!r}: expected a duration > 0 [s] or 'auto', got {value!r}")
        return number
    if kind == "gamma":
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise ConfigurationError(f"setting {key!r}: expected a number or 'paper', got {value!r}")
        return str(value)
    if kind == "joints":
        return _joint_items(key, value, ":" if key == "limits" else "")
    if kind == "vector":
        if isinstance(value, str) and value in spec.choices:
            return value
        items = value.split(",") if isinstance(value, str) else value
        if not isinstance(items, (list, tuple)) or not items:
            choices = f"{' or '.join(spec.choices)} or " if spec.choices else ""
            raise ConfigurationError(
                f"setting {key!r}: expected {choices}comma-separated numbers, got {value!r}"
            )
        numbers = [_number(key, v) for v in items]
        if not all(math.isfinite(v) for v in numbers):
            raise ConfigurationError(f"setting {key!r}: values must be finite, got {value!r}")
        return numbers
    raise AssertionError(kind)  # pragma: no cover


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML settings file: ``{key: canonical value}`` for the keys it sets.

    Raises:
        ConfigurationError: missing or unreadable file, invalid TOML, unknown key, wrong type.
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError:
            raise ConfigurationError("--config needs Python 3.11 or 'pip install tomli'") from None
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigurationError(f"config file {path} does not exist") from None
    except IsADirectoryError:
        raise ConfigurationError(f"config file {path} is a directory") from None
    except OSError as exc:
        raise ConfigurationError(f"cannot read config file {path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"config file {path} is not valid TOML ({exc})") from None
    out: dict[str, Any] = {}
    for raw_key, value in data.items():
        key = raw_key.replace("-", "_")
        if key not in KEYS:
            raise ConfigurationError(
                f"config file {path}: unknown setting {raw_key!r}; settings: {', '.join(KEYS)}"
            )
        try:
            out[key] = normalise(key, value, path.parent.absolute())
        except ConfigurationError as exc:
            raise ConfigurationError(f"config file {path}: {exc}") from None
    return out


def merge(*layers: Mapping[str, Any]) -> dict[str, Any]:
    """Later layers override earlier ones; a ``None`` value means 'not set' and overrides nothing."""
    out: dict[str, Any] = {key: None for key in KEYS}
    for layer in layers:
        for key, value in layer.items():
            if value is not None:
                out[key] = value
    return out
