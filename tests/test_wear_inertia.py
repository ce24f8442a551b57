"""Dynamically worn URDFs: ``--mass-scale LINK=F`` and ``--payload KG``, checked in Pinocchio.

The oracle is Pinocchio's own model of the worn file: ``model.inertias[joint]`` (each moving
body, fixed children merged into it) against the nominal one scaled by F, or plus a
``pin.Inertia`` point mass at the payload link's origin (Pinocchio's spatial inertia addition
is the parallel-axis theorem); and, on a hand-made link, the closed forms.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF

from ilc_pin.cli import main
from ilc_pin.errors import ConfigurationError, RobotLoadError
from ilc_pin.inertials import UnknownWearLink, payload_link, read_inertial
from ilc_pin.robots import EXAMPLE_ROBOTS, example_robot_dir
from ilc_pin.urdf_reader import read_urdf, rpy_matrix
from ilc_pin.wear import WearSpec, make_wear_spec, parse_wear_spec, wear_urdf

ARM6 = URDF / "arm6_nominal.urdf"
PANDA = example_robot_dir() / EXAMPLE_ROBOTS["panda"].urdf
RPY = (0.3, -0.2, 0.5)
CENTRAL = np.diag([0.02, 0.03, 0.04])  # [kg m^2] in the inertial's frame


def _link_urdf(path, inertial=True):
    """A base, a revolute j1 carrying ``arm`` (1.5 kg at (0.1, 0.2, 0.3), inertial rotated by
    RPY), a fixed ``tool`` 0.5 m out on x (no inertial)."""
    body = (
        f'<inertial><origin xyz="0.1 0.2 0.3" rpy="{" ".join(map(str, RPY))}"/><mass value="1.5"/>'
        '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial>'
        if inertial
        else ""
    )
    path.write_text(
        f"""<robot name="one">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <link name="arm">{body}</link>
  <joint name="tool_joint" type="fixed"><parent link="arm"/><child link="tool"/>
    <origin xyz="0.5 0 0"/></joint>
  <link name="tool"/>
</robot>
"""
    )
    return path


def _model(xml_or_path) -> pin.Model:
    if isinstance(xml_or_path, bytes):
        return pin.buildModelFromXML(xml_or_path.decode())
    return pin.buildModelFromUrdf(str(xml_or_path))


def _same_inertia(a: pin.Inertia, b: pin.Inertia):
    assert a.mass == pytest.approx(b.mass, rel=1e-12)
    np.testing.assert_allclose(a.lever, b.lever, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a.inertia, b.inertia, rtol=1e-10, atol=1e-14)


# ---------------------------------------------------------------------------- --mass-scale
def test_mass_scale_multiplies_the_mass_and_inertia_and_keeps_the_centre(tmp_path):
    nominal = _link_urdf(tmp_path / "one.urdf")
    worn = wear_urdf(nominal, make_wear_spec(mass_scale=["arm=1.7"]))
    before, after = _model(nominal).inertias[1], _model(worn.xml).inertias[1]
    _same_inertia(after, pin.Inertia(1.7 * before.mass, before.lever, 1.7 * before.inertia))
    assert after.mass == pytest.approx(1.7 * 1.5, rel=1e-15)
    (change,) = worn.links
    assert change.link == "arm" and change.mass == pytest.approx((1.5, 2.55))
    assert change.com[0] == change.com[1] == pytest.approx((0.1, 0.2, 0.3))


def test_mass_scale_on_the_panda_changes_only_the_named_links(tmp_path):
    spec = parse_wear_spec("--mass-scale panda_link3=1.2 --mass-scale panda_link7=0.8")
    nominal, worn = _model(PANDA), _model(wear_urdf(PANDA, spec, absolute_meshes=True).xml)
    factors = {"panda_joint3": 1.2, "panda_joint7": 0.8}
    for j in range(1, nominal.njoints):
        f = factors.get(nominal.names[j], 1.0)
        a, b = nominal.inertias[j], worn.inertias[j]
        if nominal.names[j] == "panda_joint7":  # link7 with the hand (and fingers' bodies apart) merged
            link7 = read_inertial(_link_element(PANDA, "panda_link7"))
            scaled = _inertia_in_link(link7, 0.8)
            unscaled = _inertia_in_link(link7, 1.0)
            _same_inertia(b, a - unscaled + scaled)
            continue
        _same_inertia(b, pin.Inertia(f * a.mass, a.lever, f * a.inertia))


def _link_element(path, name):
    from lxml import etree

    return etree.parse(str(path)).getroot().find(f"link[@name='{name}']")


def _inertia_in_link(inertial, factor) -> pin.Inertia:
    """``pin.Inertia`` of ``read_inertial``'s (mass, com, inertia) times ``factor`` (link7's frame is
    its joint's frame)."""
    mass, com, inertia = inertial
    return pin.Inertia(factor * mass, com, factor * inertia)


def test_read_inertial_applies_the_inertials_rotation(tmp_path):
    path = _link_urdf(tmp_path / "one.urdf")
    mass, com, inertia = read_inertial(_link_element(path, "arm"))
    rotation = rpy_matrix(RPY)
    assert mass == 1.5
    np.testing.assert_allclose(com, (0.1, 0.2, 0.3))
    np.testing.assert_allclose(inertia, rotation @ CENTRAL @ rotation.T, atol=1e-15)
    _same_inertia(_model(path).inertias[1], pin.Inertia(mass, com, inertia))  # Pinocchio reads the same


# ---------------------------------------------------------------------------- --payload
def test_a_payload_combines_with_the_parallel_axis_theorem(tmp_path):
    """2 kg at the arm link's origin: the closed forms ``c' = m c / (m + P)`` and ``I' = I + m S(c -
    c') + P S(c')``, ``S(d) = |d|^2 I_3 - d d^T``, and Pinocchio's sum of spatial inertias."""
    nominal = _link_urdf(tmp_path / "one.urdf")
    worn = wear_urdf(nominal, WearSpec(payload=2.0, payload_link="arm"))
    m, c, payload = 1.5, np.array([0.1, 0.2, 0.3]), 2.0
    rotation = rpy_matrix(RPY)
    centre = m * c / (m + payload)

    def shift(d):
        return float(d @ d) * np.eye(3) - np.outer(d, d)

    expected = rotation @ CENTRAL @ rotation.T + m * shift(c - centre) + payload * shift(centre)
    mass, com, inertia = read_inertial(_link_element_of_xml(worn.xml, "arm"))
    assert mass == pytest.approx(3.5)
    np.testing.assert_allclose(com, centre, rtol=1e-14)
    np.testing.assert_allclose(inertia, expected, rtol=1e-12, atol=1e-15)
    point = pin.Inertia(payload, np.zeros(3), np.zeros((3, 3)))
    _same_inertia(_model(worn.xml).inertias[1], _model(nominal).inertias[1] + point)


def _link_element_of_xml(xml: bytes, name):
    from lxml import etree

    return etree.fromstring(xml).find(f"link[@name='{name}']")


def test_a_payload_on_the_tool_link_sits_at_the_tool_point(tmp_path):
    """The tool link has no inertial: the worn file gives it one, and Pinocchio merges it into the
    arm's body at the tool frame (0.5 m out on x)."""
    nominal = _link_urdf(tmp_path / "one.urdf")
    worn = wear_urdf(nominal, WearSpec(payload=0.8))  # "tool" is the file's only leaf
    assert [c.link for c in worn.links] == ["tool"]
    model = _model(nominal)
    placement = model.frames[model.getFrameId("tool")].placement.translation
    point = pin.Inertia(0.8, placement, np.zeros((3, 3)))
    _same_inertia(_model(worn.xml).inertias[1], model.inertias[1] + point)


def test_a_panda_payload_goes_to_the_tool_frame_given_by_the_caller():
    """``ilc-pin run --robot panda --wear '--payload 2'`` passes its tool frame (panda_hand_tcp):
    2 kg at the TCP, 0.2104 m out along link7's z axis, on the panda_joint7 body."""
    spec = parse_wear_spec("--payload 2")
    with pytest.raises(ConfigurationError, match=r"has 3 leaf links .*--payload-link LINK$"):
        wear_urdf(PANDA, spec)
    worn = wear_urdf(PANDA, spec, absolute_meshes=True, tool_frame="panda_hand_tcp")
    nominal = _model(PANDA)
    tcp = nominal.frames[nominal.getFrameId("panda_hand_tcp")]
    j7 = nominal.getJointId("panda_joint7")
    assert tcp.parentJoint == j7
    point = pin.Inertia(2.0, tcp.placement.translation, np.zeros((3, 3)))
    worn_model = _model(worn.xml)
    _same_inertia(worn_model.inertias[j7], nominal.inertias[j7] + point)
    for j in range(1, nominal.njoints):
        if j != j7:
            _same_inertia(worn_model.inertias[j], nominal.inertias[j])


def test_payload_link_resolves_a_tool_frame_that_is_a_joint():
    model = read_urdf(PANDA)
    assert payload_link(model, tool_frame="panda_hand_tcp_joint") == "panda_hand_tcp"
    assert payload_link(model, "panda_hand", tool_frame="panda_hand_tcp") == "panda_hand"
    assert payload_link(read_urdf(ARM6)) == "tool"


def test_mass_scale_then_payload_and_the_flags_read_back(tmp_path):
    nominal = _link_urdf(tmp_path / "one.urdf")
    spec = parse_wear_spec("--mass-scale arm=2 --payload 1 --payload-link arm")
    assert parse_wear_spec(str(spec)) == spec and not spec.empty
    worn = wear_urdf(nominal, spec)
    base = _model(nominal).inertias[1]
    scaled = pin.Inertia(2 * base.mass, base.lever, 2 * base.inertia)
    _same_inertia(_model(worn.xml).inertias[1], scaled + pin.Inertia(1.0, np.zeros(3), np.zeros((3, 3))))
    assert worn.links[0].mass == pytest.approx((1.5, 4.0))


def test_only_the_inertials_change(tmp_path):
    """Joints, origins, limits and every other link element are kept: the kinematics are equal."""
    worn = wear_urdf(ARM6, parse_wear_spec("--mass-scale link3=1.3 --payload 0.5"))
    assert worn.changes == []
    a, b = _model(ARM6), _model(worn.xml)
    q = np.linspace(-0.5, 0.5, a.nq)
    da, db = a.createData(), b.createData()
    pin.framesForwardKinematics(a, da, q)
    pin.framesForwardKinematics(b, db, q)
    for fa, fb in zip(da.oMf, db.oMf, strict=True):
        np.testing.assert_array_equal(fa.homogeneous, fb.homogeneous)
    np.testing.assert_array_equal(a.effortLimit, b.effortLimit)
    assert [j.name for j in read_urdf(ARM6).joints] == [j.name for j in read_urdf_bytes(worn.xml).joints]


def read_urdf_bytes(xml: bytes):
    from ilc_pin.urdf_reader import parse_urdf

    return parse_urdf(xml, "worn")


# ---------------------------------------------------------------------------- bad values
@pytest.mark.parametrize(
    ("spec", "error", "text"),
    [
        (
            "--mass-scale elbow=2",
            UnknownWearLink,
            "--mass-scale: unknown link 'elbow' in .*; links of the file: base,",
        ),
        ("--payload 1 --payload-link hand", UnknownWearLink, "--payload-link: unknown link 'hand'"),
        ("--mass-scale link3=0", ConfigurationError, "the factor must be a finite number > 0"),
        ("--mass-scale link3=-1", ConfigurationError, "the factor must be a finite number > 0"),
        ("--mass-scale link3=nan", ConfigurationError, "the factor must be a finite number > 0"),
        ("--mass-scale link3", ConfigurationError, "expected LINK=FACTOR"),
        ("--mass-scale tool=2", ConfigurationError, "link 'tool' of .* has no mass to scale"),
        ("--payload -1", ConfigurationError, r"--payload -1.0: the mass must be a finite number >= 0 \[kg\]"),
        ("--payload nan", ConfigurationError, "the mass must be a finite number >= 0"),
        ("--payload inf", ConfigurationError, "the mass must be a finite number >= 0"),
        ("--payload heavy", ConfigurationError, "--payload 'heavy' is not a number"),
        ("--mass-scale link3=2 --mass-scale link3=3", ConfigurationError, "link 'link3' given twice"),
    ],
)
def test_bad_dynamic_wear_is_refused_with_one_line(spec, error, text):
    with pytest.raises(error, match=text) as err:
        wear_urdf(ARM6, parse_wear_spec(spec))
    assert "\n" not in str(err.value)


def test_a_malformed_inertial_is_a_load_error(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text(_link_urdf(tmp_path / "one.urdf").read_text().replace('value="1.5"', 'value="heavy"'))
    with pytest.raises(RobotLoadError, match=r"link 'arm': <inertial> value='heavy' is not 1 finite numbers"):
        wear_urdf(path, WearSpec(mass_scale={"arm": 2.0}))


# ---------------------------------------------------------------------------- the command
def test_the_wear_command_writes_a_heavier_twin(tmp_path, capsys):
    out = tmp_path / "heavy.urdf"
    code = main(["wear", str(ARM6), "-o", str(out), "--mass-scale", "link6=2", "--payload", "1.5"])
    printed = capsys.readouterr().out.splitlines()
    assert code == 0
    assert printed[0] == f"wrote {out} (robot 'arm6_worn'): 0 joint origins changed, 2 link inertials changed"
    assert printed[1].startswith("  link6: mass 0.3 -> 0.6 kg, centre of mass")
    assert printed[2] == "  tool: mass 0 -> 1.5 kg, centre of mass +0.000000 +0.000000 +0.000000 m"
    a, b = _model(ARM6), _model(out)
    j6 = a.getJointId("joint6")
    tool = a.frames[a.getFrameId("tool")].placement.translation
    link6 = a.inertias[j6] - _tool_inertia(a)
    expected = pin.Inertia(2 * link6.mass, link6.lever, 2 * link6.inertia) + _tool_inertia(a)
    _same_inertia(b.inertias[j6], expected + pin.Inertia(1.5, tool, np.zeros((3, 3))))


def _tool_inertia(model) -> pin.Inertia:
    """The tool link's own inertia as merged into joint6's body (from the nominal file)."""
    mass, com, inertia = read_inertial(_link_element(ARM6, "tool"))
    placement = model.frames[model.getFrameId("tool")].placement
    return placement.act(pin.Inertia(mass, com, inertia))


@pytest.mark.parametrize(
    "flags",
    [
        ["--mass-scale", "nowhere=2"],
        ["--mass-scale", "link3=0"],
        ["--payload", "-2"],
        ["--payload", "1", "--payload-link", "x"],
    ],
)
def test_the_wear_command_refuses_bad_dynamic_flags_and_writes_nothing(tmp_path, capsys, flags):
    out = tmp_path / "w.urdf"
    assert main(["wear", str(ARM6), "-o", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ilc-pin: error: ") and "\n" not in err
    assert not out.exists()


def test_a_zero_payload_changes_nothing():
    assert WearSpec(payload=0.0).empty and not WearSpec(payload=1e-3).empty
    assert math.isclose(parse_wear_spec("--payload=2.5").payload, 2.5)


def test_run_with_a_payload_wear_puts_it_at_the_tool_frame(tmp_path, capsys):
    """``ilc-pin run --robot panda --wear '--payload 2'``: the run's actual.urdf carries 2 kg at the
    tool frame (panda_hand_tcp), although the Panda's URDF has three leaf links."""
    out = tmp_path / "r"
    argv = ["run", "--robot", "panda", "--task", "position", "--wear", "--payload 2", "--max-trials", "1"]
    assert main([*argv, "--samples", "8", "--out", str(out)]) in (0, 1)
    nominal, worn = _model(PANDA), _model(out / "actual.urdf")
    tcp = nominal.frames[nominal.getFrameId("panda_hand_tcp")]
    point = pin.Inertia(2.0, tcp.placement.translation, np.zeros((3, 3)))
    _same_inertia(worn.inertias[tcp.parentJoint], nominal.inertias[tcp.parentJoint] + point)
