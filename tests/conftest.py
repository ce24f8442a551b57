"""Shared test settings: deterministic hypothesis runs, the repository's paths."""

from __future__ import annotations

from pathlib import Path

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ilc_pin",
    derandomize=True,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("ilc_pin")

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf"
