"""Worn URDFs: the named joint origins change as specified, everything else is kept."""

from __future__ import annotations

import collections
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.errors import ConfigurationError, JointNotFound, RobotLoadError
from ilc_pin.robot import load_robot
from ilc_pin.robots import EXAMPLE_ROBOTS, example_robot_dir
from ilc_pin.wear import (
    UnknownWearJoint,
    WearSpec,
    load_urdf_model,
    parse_wear_spec,
    wear_urdf,
    write_worn_urdf,
)

ARM6 = URDF / "arm6_nominal.urdf"


def _origins(path) -> dict[str, np.ndarray]:
    model = load_urdf_model(path)
    return {j.name: np.array(j.origin) for j in model.robot.joints}


def _elements(path, skip_origin_of=()) -> collections.Counter:
    """Every element with its attributes, except the robot name and the named joints' origins."""
    root = ET.parse(path).getroot()
    out: collections.Counter = collections.Counter()
    for joint in root.iter("joint"):
        if joint.get("name") in skip_origin_of:
            for origin in joint.findall("origin"):
                joint.remove(origin)
    for element in root.iter():
        attrs = dict(element.attrib)
        if element is root:
            attrs.pop("name", None)
        out[(element.tag, tuple(sorted(attrs.items())))] += 1
    return out


def test_round_trip_changes_exactly_the_named_origins(tmp_path):
    spec = parse_wear_spec("--scale joint3=1.02 --scale joint5=0.985 --offset joint6=0.003,0,-0.001")
    out = tmp_path / "worn.urdf"
    worn = write_worn_urdf(ARM6, out, spec)
    before, after = _origins(ARM6), _origins(out)
    assert set(before) == set(after)
    for name in before:
        expected = before[name].copy()
        if name in spec.scale:
            expected[:3, 3] *= spec.scale[name]
        if name in spec.offset:
            expected[:3, 3] += spec.offset[name]
        np.testing.assert_allclose(after[name], expected, rtol=0, atol=1e-15)
    assert {c.joint for c in worn.changes} == {"joint3", "joint5", "joint6"}
    assert worn.changes[0].delta == pytest.approx(0.45 * 0.02)
    # everything else (links, inertials, limits, geometry, materials, other origins) is identical
    assert _elements(out, skip_origin_of=spec.scale.keys() | spec.offset.keys()) == _elements(
        ARM6, skip_origin_of=spec.scale.keys() | spec.offset.keys()
    )
    assert ET.parse(out).getroot().get("name") == "arm6_worn"


def test_worn_file_loads_in_pinocchio_with_the_worn_kinematics(tmp_path):
    out = tmp_path / "worn.urdf"
    write_worn_urdf(ARM6, out, parse_wear_spec(["--scale", "joint3=1.1"]))
    nominal, worn = load_robot(ARM6, "tool"), load_robot(out, "tool")
    assert worn.joint_names == nominal.joint_names
    np.testing.assert_array_equal(worn.lower, nominal.lower)
    np.testing.assert_array_equal(worn.upper, nominal.upper)
    # joint3 sits 0.45 m above joint2 on the upper arm: the worn arm is 0.045 m longer there
    k = nominal.model.getJointId("joint3")
    assert worn.model.jointPlacements[k].translation[2] == pytest.approx(0.495)
    q = np.zeros(6)  # arm upright: the tool rises by exactly the extra length
    dz = worn.placement(q).translation - nominal.placement(q).translation
    np.testing.assert_allclose(dz, [0, 0, 0.045], atol=1e-12)


def test_bundled_arm6_worn_is_this_tool_applied_to_the_nominal(tmp_path):
    spec = parse_wear_spec(
        "--scale joint3=1.02 --scale joint4=0.985 --scale joint5=0.985 --offset joint6=0.003,0,0"
    )
    out = tmp_path / "worn.urdf"
    write_worn_urdf(ARM6, out, spec, name="arm6_worn")
    bundled = _origins(URDF / "arm6_worn.urdf")
    for name, origin in _origins(out).items():
        np.testing.assert_array_equal(origin, bundled[name])


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_example_robot_keeps_package_uris_transmissions_and_mimic(name, tmp_path):
    nominal = example_robot_dir() / EXAMPLE_ROBOTS[name].urdf
    joint = {"panda": "panda_joint3", "ur5": "elbow_joint"}[name]
    out = tmp_path / f"{name}_worn.urdf"
    write_worn_urdf(nominal, out, WearSpec(scale={joint: 1.02}))
    meshes = [m.get("filename") for m in ET.parse(out).getroot().iter("mesh")]
    assert meshes and all(m.startswith("package://example-robot-data/") for m in meshes)
    assert meshes == [m.get("filename") for m in ET.parse(nominal).getroot().iter("mesh")]
    assert _elements(out, skip_origin_of={joint}) == _elements(nominal, skip_origin_of={joint})
    # yourdfpy reads it back with the URIs as written; Pinocchio builds the same joints
    model = yourdfpy.URDF.load(
        str(out), build_scene_graph=False, load_meshes=False, filename_handler=yourdfpy.filename_handler_null
    )
    assert model.robot.links[1].visuals[0].geometry.mesh.filename.startswith("package://")
    assert list(pin.buildModelFromUrdf(str(out)).names) == list(pin.buildModelFromUrdf(str(nominal)).names)


def test_random_wear_is_reproducible_and_moves_every_joint(tmp_path):
    a = wear_urdf(ARM6, WearSpec(sigma=1e-3, seed=7))
    b = wear_urdf(ARM6, WearSpec(sigma=1e-3, seed=7))
    c = wear_urdf(ARM6, WearSpec(sigma=1e-3, seed=8))
    assert a.xml == b.xml and a.xml != c.xml
    assert len(a.changes) == 7  # 6 revolute joints and the fixed tool joint
    deltas = np.array([ch.delta for ch in a.changes])
    assert np.all(deltas > 0) and np.all(deltas < 6 * np.sqrt(3) * 1e-3)


def test_unit_scale_leaves_the_kinematics_unchanged(tmp_path):
    out = tmp_path / "same.urdf"
    write_worn_urdf(ARM6, out, WearSpec(scale={"joint2": 1.0}))
    a, b = load_robot(ARM6, "tool"), load_robot(out, "tool")
    rng = np.random.default_rng(0)
    for q in rng.uniform(a.lower, a.upper, (5, 6)):
        assert a.placement(q).isApprox(b.placement(q), 1e-15)


def test_relative_mesh_paths_still_resolve_from_the_output_folder(tmp_path):
    src = tmp_path / "robot" / "urdf"
    (src.parent / "meshes").mkdir(parents=True)
    src.mkdir()
    (src.parent / "meshes" / "link.stl").write_text("solid x\nendsolid x\n")
    text = ARM6.read_text().replace(
        '<geometry><box size="0.24 0.24 0.10"/></geometry><material',
        '<geometry><mesh filename="../meshes/link.stl"/></geometry><material',
    )
    (src / "r.urdf").write_text(text)
    out_dir = tmp_path / "elsewhere" / "deep"
    out_dir.mkdir(parents=True)
    write_worn_urdf(src / "r.urdf", out_dir / "w.urdf", WearSpec(scale={"joint3": 1.01}))
    meshes = [m.get("filename") for m in ET.parse(out_dir / "w.urdf").getroot().iter("mesh")]
    assert (
        len(meshes) == 1 and (out_dir / meshes[0]).resolve() == (src.parent / "meshes" / "link.stl").resolve()
    )


def test_spec_text_round_trips():
    spec = parse_wear_spec("--scale a=1.5 --offset b=0.1,0,-0.2 --random 0.002 --seed 4")
    assert parse_wear_spec(str(spec)) == spec
    assert spec.scale == {"a": 1.5} and spec.offset == {"b": (0.1, 0.0, -0.2)} and spec.seed == 4


@pytest.mark.parametrize(
    "text",
    [
        "--scale joint3",
        "--scale joint3=abc",
        "--scale joint3=0",
        "--scale joint3=-1",
        "--offset joint3=1,2",
        "--offset joint3=a,b,c",
        "--scale joint3=1.1 --scale joint3=1.2",
        "--random -1",
        "--bogus",
    ],
)
def test_malformed_specs_raise_configuration_error(text):
    with pytest.raises(ConfigurationError):
        parse_wear_spec(text)


def test_unknown_joint_lists_every_joint_of_the_file():
    with pytest.raises(UnknownWearJoint) as info:
        wear_urdf(ARM6, WearSpec(scale={"elbow": 1.1}))
    assert isinstance(info.value, JointNotFound)
    assert "tool_joint" in info.value.joints and "elbow" in str(info.value)


def test_bad_nominal_files(tmp_path):
    (tmp_path / "bad.urdf").write_text("<robot><link")
    with pytest.raises(RobotLoadError, match="no such file"):
        wear_urdf(tmp_path / "missing.urdf", WearSpec(scale={"j": 1.1}))
    with pytest.raises(RobotLoadError, match="not valid XML"):
        wear_urdf(tmp_path / "bad.urdf", WearSpec(scale={"j": 1.1}))


def test_wear_command(tmp_path, capsys):
    out = tmp_path / "w.urdf"
    assert main(["wear", str(ARM6), "-o", str(out), "--scale", "joint3=1.02", "--name", "mine"]) == 0
    text = capsys.readouterr().out
    assert "joint3" in text and "9.000 mm" in text
    assert ET.parse(out).getroot().get("name") == "mine"
    assert main(["wear", str(ARM6), "-o", str(tmp_path / "x.urdf")]) == 2  # nothing to wear
    assert main(["wear", str(ARM6), "-o", str(ARM6), "--scale", "joint3=1.1"]) == 2  # would overwrite
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "Traceback" not in err
    assert not (tmp_path / "x.urdf").exists()
