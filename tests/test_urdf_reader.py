"""The URDF reader (``ilc_pin.urdf_reader``): the same joints as yourdfpy on every URDF the tests
reach, URDF's roll-pitch-yaw, and one-line errors naming the file and the joint."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.errors import RobotLoadError
from ilc_pin.robots import EXAMPLE_ROBOTS, example_robot_dir
from ilc_pin.urdf_reader import parse_urdf, read_urdf, rpy_matrix
from ilc_pin.wear import WearSpec, wear_urdf

ARM6 = URDF / "arm6_nominal.urdf"
FILES = sorted(URDF.glob("*.urdf")) + [example_robot_dir() / r.urdf for r in EXAMPLE_ROBOTS.values()]


def test_the_files_cross_checked_are_the_bundled_and_the_example_robots():
    assert len(FILES) == 6 + len(EXAMPLE_ROBOTS) and all(p.is_file() for p in FILES)


def _yourdfpy(path) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(
        str(path),
        build_scene_graph=False,
        load_meshes=False,
        build_collision_scene_graph=False,
        load_collision_meshes=False,
        filename_handler=yourdfpy.filename_handler_null,
    )


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_the_reader_reads_what_yourdfpy_reads(path):
    ours, theirs = read_urdf(path), _yourdfpy(path).robot
    assert ours.name == theirs.name
    assert list(ours.links) == [link.name for link in theirs.links]
    assert [j.name for j in ours.joints] == [j.name for j in theirs.joints]
    for mine, want in zip(ours.joints, theirs.joints, strict=True):
        assert (mine.type, mine.parent, mine.child) == (want.type, want.parent, want.child), mine.name
        origin = np.eye(4) if want.origin is None else want.origin
        np.testing.assert_allclose(mine.origin, origin, rtol=0, atol=1e-12, err_msg=mine.name)
        np.testing.assert_array_equal(mine.axis, want.axis, err_msg=mine.name)
        if want.limit is None:
            assert mine.limit is None, mine.name
        else:
            got = (mine.limit.lower, mine.limit.upper, mine.limit.effort, mine.limit.velocity)
            assert got == (want.limit.lower, want.limit.upper, want.limit.effort, want.limit.velocity)
        if want.mimic is None:
            assert mine.mimic is None, mine.name
        else:
            assert (mine.mimic.joint, mine.mimic.multiplier, mine.mimic.offset) == (
                want.mimic.joint,
                want.mimic.multiplier,
                want.mimic.offset,
            )


def test_the_cross_check_sees_every_kind_of_joint_it_compares():
    """The files above hold what the comparison must cover (a check on nothing passes)."""
    joints = [j for path in FILES for j in read_urdf(path).joints]
    assert {"revolute", "continuous", "prismatic", "fixed"} <= {j.type for j in joints}
    assert any(j.mimic is not None for j in joints)
    assert any(j.limit is None for j in joints) and any(j.limit is not None for j in joints)
    assert any(not np.allclose(j.origin[:3, :3], np.eye(3)) for j in joints)  # rpy in use


def test_rpy_is_urdfs_convention():
    rng = np.random.default_rng(3)
    for rpy in rng.uniform(-np.pi, np.pi, (20, 3)):
        np.testing.assert_allclose(rpy_matrix(rpy), pin.rpy.rpyToMatrix(*rpy), rtol=0, atol=1e-15)


def test_defaults_absent_origin_axis_and_limit_attributes():
    model = parse_urdf(
        b'<robot name="r"><link name="a"/><link name="b"/>'
        b'<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        b'<limit lower="-1" upper="1"/><mimic joint="k"/></joint></robot>',
        "r.urdf",
    )
    (j,) = model.joints
    np.testing.assert_array_equal(j.origin, np.eye(4))
    np.testing.assert_array_equal(j.axis, [1, 0, 0])
    assert (j.limit.lower, j.limit.upper, j.limit.effort, j.limit.velocity) == (-1, 1, None, None)
    assert (j.mimic.joint, j.mimic.multiplier, j.mimic.offset) == ("k", 1.0, 0.0)
    assert model.links == ("a", "b") and model.joint("j") is j
    with pytest.raises(ValueError):
        j.origin[0, 3] = 1.0  # read-only: the model is what the file says


def _arm6_with(tmp_path, old: str, new: str):
    text = ARM6.read_text()
    assert text.count(old) == 1
    path = tmp_path / "bad.urdf"
    path.write_text(text.replace(old, new))
    return path


JOINT3_ORIGIN = '<origin xyz="0 0 0.45" rpy="0 0 0"/>'


@pytest.mark.parametrize(
    "origin, shown",
    [
        ('<origin xyz="0 zero 0.45" rpy="0 0 0"/>', '<origin xyz="0 zero 0.45">'),
        ('<origin xyz="0 0.45" rpy="0 0 0"/>', '<origin xyz="0 0.45">'),
        ('<origin xyz="0 0 nan" rpy="0 0 0"/>', '<origin xyz="0 0 nan">'),
        ('<origin xyz="0 0 0.45" rpy="0 0 pi"/>', '<origin rpy="0 0 pi">'),
        ('<origin xyz="0,0,0.45"/>', '<origin xyz="0,0,0.45">'),
    ],
)
def test_a_malformed_origin_is_one_line_naming_the_file_and_the_joint(tmp_path, capsys, origin, shown):
    path = _arm6_with(tmp_path, JOINT3_ORIGIN, origin)
    with pytest.raises(RobotLoadError, match="not three finite numbers") as info:
        read_urdf(path)
    assert str(path) in str(info.value) and "'joint3'" in str(info.value) and shown in str(info.value)
    for argv in (
        ["info", str(path)],
        ["wear", str(path), "-o", str(tmp_path / "w.urdf"), "--random", "1e-3"],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err == f"ilc-pin: error: {info.value}\n"
    assert not (tmp_path / "w.urdf").exists()


J3 = '<joint name="joint3" type="revolute">'
J3_LIMIT = '<limit lower="-0.6" upper="3.0"'


@pytest.mark.parametrize(
    "old, new, message",
    [
        (J3, '<joint name="joint3" type="hinge">', "joint 'joint3': type 'hinge' is not one of revolute,"),
        (J3, '<joint type="revolute">', "a <joint> without a name"),
        (J3, '<joint name="joint2" type="revolute">', "two joints named 'joint2'"),
        ('<parent link="link2"/>', "", "joint 'joint3': no <parent link=...>"),
        (J3_LIMIT, '<limit lower="low" upper="3.0"', "joint 'joint3': <limit lower=\"low\"> is not a number"),
        (
            f'<axis xyz="0 1 0"/>\n    {J3_LIMIT}',
            f'<axis xyz="0 y 0"/>\n    {J3_LIMIT}',
            '<axis xyz="0 y 0">',
        ),
    ],
)
def test_other_malformed_joints_are_named(tmp_path, old, new, message):
    path = _arm6_with(tmp_path, old, new)
    with pytest.raises(RobotLoadError, match="^cannot load robot from .*bad.urdf: ") as info:
        wear_urdf(path, WearSpec(sigma=1e-3))
    assert message in str(info.value)


def test_the_worn_files_self_check_reads_what_was_written(monkeypatch):
    """The written bytes are read back: a writer that moved another joint is caught."""
    from ilc_pin import wear

    serialise = wear._serialise

    def sloppy(tree):
        tree.getroot().find("joint[@name='joint4']/origin").set("xyz", "0 0 0.21")
        return serialise(tree)

    assert wear_urdf(ARM6, WearSpec(scale={"joint3": 1.02})).changes
    monkeypatch.setattr(wear, "_serialise", sloppy)
    with pytest.raises(RobotLoadError, match="worn .*: joint joint4: its origin changed"):
        wear_urdf(ARM6, WearSpec(scale={"joint3": 1.02}))
