"""Every robot of example-robot-data, as a new user runs it (issue 28): ``ilc-pin info FILE``
then a short ``ilc-pin run`` on a worn twin (tests/zoo.py says how TOOL, J and K are chosen).

All of the installed version's URDFs in the slow tier (CI), a few that each stood for a problem of
the issue in the default tier. Asserted: no traceback; ``info`` exits 0 on every file with a
movable joint (read from its XML); every converged run's learnt joints are the chain's and put
the worn URDF's tool on the reference by Pinocchio's own forward kinematics; every refusal is one
line naming its cause, with nothing written; a suggested ``--task`` runs; no run stops without
converging or a refusal.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import zoo

CAUSES = {
    "task": re.compile(
        r"the \w+ task asks for \d independent tool motions and the chain to '[^']+' gives only"
    ),
    "reach": re.compile(r"samples are out of the reach of the chain to '[^']+'"),
    "no movable joint": re.compile(r"the URDF has no movable joint"),
    "not a URDF": re.compile(r"the <robot> element has no name"),
}
"""Every refusal the collection gets, by cause: each one-line error matches one of these."""

FAST = {
    "a1_description/urdf/a1.urdf": "converged",  # info once exited 2: its last frame is the IMU
    "romeo_description/urdf/romeo.urdf": "converged",  # mimic leaders after their followers
    "talos_data/robots/talos_full_v2.urdf": "converged",  # the same
    "allegro_hand_description/urdf/allegro_left_hand.urdf": "converged",  # 76 % out of reach before
    "anymal_b_simple_description/robots/anymal.urdf": "converged",  # the straight leg
    "borinot_description/urdf/borinot_flying_arm_2.urdf": "task",  # xz plane tilted by rounding
    "double_pendulum_description/urdf/double_pendulum.urdf": "task",  # both joints frozen
    "ur_description/urdf/ur3.urdf": "not a URDF",  # an empty file
}


def _cause(line: str) -> str:
    found = [name for name, pattern in CAUSES.items() if pattern.search(line)]
    assert len(found) == 1, line
    return found[0]


def check(rel: str) -> str:
    """The assertions of the module docstring on one file; its outcome: ``converged`` or the
    refusal's cause."""
    o = zoo.outcome(rel)
    assert o.tracebacks == 0
    if zoo.has_movable_joint(rel):
        assert o.info_code == 0, o.info_err
    if o.refusal is not None:
        line = o.refusal
        assert line.count("\n") == 0 and line.startswith("ilc-pin: error: "), line
        if o.run is not None:
            assert not o.run.directory.exists()  # nothing written
        return _cause(line)
    assert o.run is not None and o.run.converged, (o.run.code if o.run else None, o.run.err if o.run else "")
    _replays(o)
    return "converged"


def _replays(o: zoo.Outcome) -> None:
    manifest = o.run.manifest
    names, theta = zoo.read_csv(o.run.directory / "theta_learnt.csv")
    _, reference = zoo.read_csv(o.run.directory / "reference.csv")
    assert names == o.chain == manifest["robots"]["nominal"]["joints"]  # the chain's joints, no other
    assert len(theta) == zoo.SAMPLES and sum(t["violations"] for t in manifest["trials"]) == 0
    worn = o.run.directory / "actual.urdf"
    for q, y in zip(theta, reference, strict=True):
        assert np.linalg.norm(zoo.tool_position(worn, o.tool, names, q) - y) < 2e-6


@pytest.mark.parametrize("rel", sorted(FAST))
def test_robots_that_each_stood_for_a_problem_run_as_they_come(rel):
    assert rel in zoo.urdf_files()
    assert check(rel) == FAST[rel]


def test_borinot_is_told_the_plane_it_moves_in_and_that_plane_runs():
    o = zoo.outcome("borinot_description/urdf/borinot_flying_arm_2.urdf")
    assert o.refusal.endswith("use --task position --normal y")
    assert "gives only 2 (2 joints)" in o.refusal


def test_frozen_joints_are_named_with_the_flag_that_frees_them():
    o = zoo.outcome("double_pendulum_description/urdf/double_pendulum.urdf")
    assert "gives only 0 (2 joints, joint1, joint2 frozen by lower = upper limits)" in o.refusal
    assert o.refusal.endswith(
        "widen their limits with --limits joint1=LO:HI (and --allow-wider-limits beyond the URDF's)"
    )


@pytest.mark.slow
def test_every_robot_of_example_robot_data_runs_or_is_refused_in_one_line():
    files = zoo.urdf_files()
    assert len(files) >= 60  # the installed collection (69 files in example-robot-data 6.0.0)
    outcomes = {rel: check(rel) for rel in files}
    for rel, expected in FAST.items():
        assert outcomes[rel] == expected, rel
    for rel, cause in outcomes.items():
        if cause == "task" and zoo.HINT.search(zoo.outcome(rel).refusal):
            run = zoo.hinted(rel)
            assert run.converged, (rel, run.code, run.err)
