"""The robots bundled with ilc_pin (the top-level ``urdf/`` folder, shipped in the wheel)."""

from __future__ import annotations

from pathlib import Path

from .errors import RobotLoadError

__all__ = ["bundled_urdf", "bundled_urdf_dir", "bundled_urdfs"]


def bundled_urdf_dir() -> Path:
    """The folder of the bundled URDFs: ``ilc_pin/urdf`` in a wheel, ``<repo>/urdf`` in a checkout."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "urdf", here.parents[1] / "urdf"):
        if candidate.is_dir() and any(candidate.glob("*.urdf")):
            return candidate
    raise RobotLoadError(str(here / "urdf"), "the bundled URDF folder is missing from the install")


def bundled_urdfs() -> list[str]:
    """Names (file stems) of the bundled URDFs."""
    return sorted(p.stem for p in bundled_urdf_dir().glob("*.urdf"))


def bundled_urdf(name: str) -> Path:
    """Path of the bundled URDF ``name`` (with or without the ``.urdf`` suffix)."""
    stem = name[:-5] if name.endswith(".urdf") else name
    path = bundled_urdf_dir() / f"{stem}.urdf"
    if not path.exists():
        raise RobotLoadError(name, f"no bundled URDF of that name; bundled: {', '.join(bundled_urdfs())}")
    return path
