"""The built-in square, line and polyline references: on their edges, through their vertices, at
rest at every vertex when timed, and their bad settings refused in one line."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF
from snapshot import refused

from ilc_pin.cli import main
from ilc_pin.trajectory import line_vertices, polyline, square_vertices, stopping_at_vertices

ARM6 = str(URDF / "arm6_nominal.urdf")


def _distance_to_polyline(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    a, b = vertices[:-1], vertices[1:]
    ab = b - a
    rel = points[:, None, :] - a[None]
    u = np.clip(np.einsum("nsd,sd->ns", rel, ab) / np.einsum("sd,sd->s", ab, ab), 0, 1)
    return np.linalg.norm(rel - u[..., None] * ab[None], axis=2).min(axis=1)


def test_the_square_is_closed_with_its_corners_at_the_quarters():
    corners = square_vertices([1.0, 2.0, 3.0], 0.1, "z")
    np.testing.assert_allclose(corners[0], [0.95, 1.95, 3.0])
    np.testing.assert_allclose(corners[2], [1.05, 2.05, 3.0])
    np.testing.assert_array_equal(corners[0], corners[-1])
    pts = polyline(corners, np.linspace(0, 1, 101))
    np.testing.assert_allclose(pts[[0, 25, 50, 75, 100]], corners, atol=1e-15)
    assert _distance_to_polyline(pts, corners).max() < 1e-15
    np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), 0.4 / 100, rtol=1e-12)
    ends = line_vertices([0.0, 0.0, 0.0], 0.2, "x")  # the plane normal to x: y first
    np.testing.assert_allclose(ends, [[0, -0.1, 0], [0, 0.1, 0]])


def test_a_timed_polyline_rests_at_every_vertex():
    corners = square_vertices([0, 0, 0], 0.1, "z")
    tau = np.linspace(0, 1, 4001)
    fraction = stopping_at_vertices(tau, corners)
    assert np.all(np.diff(fraction) >= 0) and fraction[0] == 0 and fraction[-1] == 1
    speed = np.gradient(fraction, tau)
    for k in range(5):  # the quarters of the time are the vertices: at rest there
        assert speed[k * 1000] < 1e-5
    assert speed[500] == pytest.approx(15 / 8, rel=1e-4)  # the quintic's peak in each side


def test_the_run_draws_the_square_line_and_polyline_it_says(tmp_path, capsys):
    for ref, extra in (
        ("square", ["--size", "0.06"]),
        ("line", []),
        ("polyline", ["--points", "0.04,0,0;0.04,0.03,0.01"]),
    ):
        out = tmp_path / ref
        argv = [
            "run",
            "--nominal",
            ARM6,
            "--task",
            "position",
            "--reference",
            ref,
            *extra,
            "--max-trials",
            "1",
        ]
        assert main([*argv, "--out", str(out)]) in (0, 1)
        printed = capsys.readouterr().out
        samples = np.loadtxt(out / "reference.csv", delimiter=",", skiprows=1)
        start = (
            samples[0] - {"square": [-0.03, -0.03, 0], "line": [-0.05, 0, 0], "polyline": [0.04, 0, 0]}[ref]
        )
        vertices = {
            "square": square_vertices(start, 0.06, "z"),
            "line": line_vertices(start, 0.1, "z"),
            "polyline": start + np.array([[0.04, 0, 0], [0.04, 0.03, 0.01]]),
        }[ref]
        assert _distance_to_polyline(samples, vertices).max() < 1e-12
        np.testing.assert_allclose(samples[-1], vertices[-1], atol=1e-12)
        assert {
            "square": "square of side 0.06 m",
            "line": "line of 0.1 m",
            "polyline": "polyline of 2 vertices",
        }[ref] in printed


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--reference", "polyline"], "needs --points"),
        (["--reference", "polyline", "--points", "0.1,0"], "'0.1,0' is not 3 numbers [m] (X,Y,Z)"),
        (["--reference", "polyline", "--points", "0.1,0,0;0.1,0,0"], "each apart from the one before"),
        (["--reference", "polyline", "--points", "0.1,0,0", "--size", "0.1"], "a polyline has --points"),
        (["--reference", "square", "--size", "0"], "--size must be a finite number > 0 [m]"),
        (["--reference", "line", "--size", "-1"], "--size must be a finite number > 0 [m]"),
    ],
)
def test_bad_shapes_are_refused_in_one_line(tmp_path, capsys, extra, needle):
    refused(
        ["run", "--nominal", ARM6, "--task", "position", *extra, "--out", str(tmp_path / "o")],
        capsys,
        tmp_path,
        needle,
    )
