"""Malformed URDF files and robot tables: each is refused with a RobotError whose message names
the field and the offending URDF element (link, joint, key or file). The bad files are small
string edits of VALID, a 3-joint arm written to tmp_path."""

import re
import shutil
from pathlib import Path

import pytest

import armsync  # noqa: F401  (float64)
from armsync.errors import ArmsyncError, RobotError
from armsync.robots import UrdfArm, robot_from_table
from armsync.robots.urdf import shipped_urdf

INERTIA = '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>'


def inertial(mass="1.0", inertia=INERTIA):
    return f'<inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>{inertia}</inertial>'


def limit(lower="-2", upper="2"):
    return f'<limit lower="{lower}" upper="{upper}" effort="10" velocity="1"/>'


def joint(name, parent, child, kind="revolute", xyz="0.3 0 0", axis="0 0 1", extra=None):
    extra = limit() if extra is None else extra
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}"/><axis xyz="{axis}"/>{extra}</joint>')


LINK2 = f'<link name="link2">{inertial()}</link>'
JOINT2 = joint("joint2", "link1", "link2")
VALID = f"""<?xml version="1.0"?>
<robot name="three">
  <link name="base"/>
  <link name="link1">{inertial()}</link>
  {LINK2}
  <link name="link3">{inertial()}</link>
  <link name="tool"/>
  {joint("joint1", "base", "link1", xyz="0 0 0.1")}
  {JOINT2}
  {joint("joint3", "link2", "link3")}
  <joint name="tool_joint" type="fixed"><parent link="link3"/><child link="tool"/>
    <origin xyz="0.2 0 0"/></joint>
</robot>
"""


def edited(old, new, text=VALID):
    """VALID with one exact occurrence of ``old`` replaced (the edit must apply)."""
    assert text.count(old) == 1, old
    return text.replace(old, new)


def write(tmp_path, text, name="arm.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def refused(tmp_path, text, *names, **options):
    """from_file of ``text`` raises a RobotError naming the field and every one of ``names``
    (quoted as the message quotes URDF elements); returns the message."""
    path = write(tmp_path, text)
    with pytest.raises(RobotError) as info:
        UrdfArm.from_file(path, field="robots.arm", **options)
    message = str(info.value)
    assert "robots.arm" in message, message
    for name in names:
        assert f"'{name}'" in message, (name, message)
    return message


# --- the valid file, so that every failure below is the edit's -----------------------------
def test_valid_file_loads(tmp_path):
    path = write(tmp_path, VALID)
    arm = UrdfArm.from_file(path)
    assert arm.n_dof == 3 and arm.task_dim == 3
    assert UrdfArm.from_file(path, task="planar").task_dim == 2
    assert UrdfArm.from_file(path, base="link1", tip="link3", task="planar").n_dof == 2


# --- the file itself ----------------------------------------------------------------------
NOT_URDF = '<?xml version="1.0"?><foo><bar/></foo>'


@pytest.mark.parametrize("text", ["this is not XML <<<", "", NOT_URDF],
                         ids=["not-xml", "empty", "not-urdf"])
def test_not_a_urdf_file(tmp_path, text):
    path = write(tmp_path, text, name="bad.urdf")
    with pytest.raises(RobotError, match=r"robots\.arm\.path = .*bad\.urdf.*not a readable URDF"):
        UrdfArm.from_file(path, field="robots.arm")


def test_missing_file(tmp_path):
    with pytest.raises(RobotError, match=r"robots\.arm\.path = .*nothere\.urdf.*no such file"):
        UrdfArm.from_file(tmp_path / "nothere.urdf", field="robots.arm")
    with pytest.raises(RobotError, match=r"robots\.arm\.path = .*nothere\.urdf.*no such file"):
        UrdfArm.from_table({"path": str(tmp_path / "nothere.urdf")}, "robots.arm")


def test_missing_file_through_a_scenario(tmp_path):
    """A scenario's path is resolved next to the scenario file; the error names the field."""
    (tmp_path / "s.toml").write_text('[robots.arm]\nkind = "urdf"\npath = "nothere.urdf"\n'
                                     '[[agents]]\nrobot = "arm"\nq0 = [0, 0, 0]\n')
    from armsync.scenario import load_scenario

    with pytest.raises(ArmsyncError, match=r"robots\.arm\.path = .*nothere\.urdf"):
        load_scenario(tmp_path / "s.toml")


# --- inertials -------------------------------------------------------------------------------
def test_moving_link_without_inertial(tmp_path):
    message = refused(tmp_path, edited(LINK2, '<link name="link2"/>'), "link2")
    assert "<inertial>" in message


def test_inertial_without_inertia(tmp_path):
    text = edited(LINK2, f'<link name="link2">{inertial(inertia="")}</link>')
    assert "<inertia>" in refused(tmp_path, text, "link2")


@pytest.mark.parametrize("mass", ["0", "-1.5", "nan"])
def test_mass_not_positive(tmp_path, mass):
    text = edited(LINK2, f'<link name="link2">{inertial(mass=mass)}</link>')
    assert "<mass" in refused(tmp_path, text, "link2")


@pytest.mark.parametrize("inertia", [
    '<inertia ixx="0.01" ixy="0.05" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>',  # indefinite
    '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>',              # zero
    '<inertia ixx="-0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>',     # negative
], ids=["indefinite", "zero", "negative"])
def test_inertia_not_positive_definite(tmp_path, inertia):
    text = edited(LINK2, f'<link name="link2">{inertial(inertia=inertia)}</link>')
    assert "positive definite" in refused(tmp_path, text, "link2")


def test_inertia_breaks_the_triangle_inequality(tmp_path):
    inertia = '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.05"/>'
    text = edited(LINK2, f'<link name="link2">{inertial(inertia=inertia)}</link>')
    assert "triangle inequality" in refused(tmp_path, text, "link2")


def test_thin_rod_inertia_is_accepted(tmp_path):
    """I1 + I2 = I3 up to the file's rounding (a thin rod or disc) is a rigid body."""
    inertia = '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/>'
    text = edited(LINK2, f'<link name="link2">{inertial(inertia=inertia)}</link>')
    assert UrdfArm.from_file(write(tmp_path, text)).n_dof == 3


# --- tree structure -----------------------------------------------------------------------
BRANCH = (f'<link name="extra">{inertial()}</link>'
          + joint("side", "link1", "extra", axis="1 0 0") + "</robot>")


def test_branch_off_the_chain(tmp_path):
    text = edited("</robot>", BRANCH)
    assert "branch" in refused(tmp_path, text, "side", "link1", tip="tool")


def test_fixed_branch_is_lumped(tmp_path):
    """The same side link on a fixed joint is part of link1's body: accepted."""
    text = edited("</robot>", BRANCH.replace('type="revolute"', 'type="fixed"'))
    assert UrdfArm.from_file(write(tmp_path, text), tip="tool").n_dof == 3


def test_moving_joint_beyond_the_tip(tmp_path):
    assert "beyond the tip" in refused(tmp_path, VALID, "joint3", tip="link2")


def test_link_with_two_parents(tmp_path):
    """A closed loop: yourdfpy parses it; armsync refuses it, naming the link and both
    joints."""
    loop = '<joint name="loop" type="fixed"><parent link="link1"/><child link="link3"/></joint>'
    message = refused(tmp_path, edited("</robot>", loop + "</robot>"),
                      "link3", "joint3", "loop")
    assert "closed loop" in message


def test_joint_naming_an_undefined_link(tmp_path):
    text = edited('<child link="tool"/>', '<child link="nolink"/>')
    refused(tmp_path, text, "tool_joint", "nolink")


@pytest.mark.parametrize("key", ["base", "tip"])
def test_unknown_base_or_tip(tmp_path, key):
    message = refused(tmp_path, VALID, "nosuch", **{key: "nosuch"})
    assert f"robots.arm.{key} = 'nosuch'" in message
    assert "link1" in message  # the links the file has


def test_tip_not_below_base(tmp_path):
    message = refused(tmp_path, VALID, "link1", "link2", base="link2", tip="link1")
    assert "not below" in message


def test_no_moving_joint_between_base_and_tip(tmp_path):
    refused(tmp_path, VALID.replace('type="revolute"', 'type="fixed"'), "base", "tool")


# --- joints -----------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_floating_or_planar_joint(tmp_path, kind):
    text = edited(JOINT2, joint("joint2", "link1", "link2", kind=kind))
    assert kind in refused(tmp_path, text, "joint2")


def test_mimic_joint(tmp_path):
    mimic = limit() + '<mimic joint="joint1" multiplier="1" offset="0"/>'
    text = edited(JOINT2, joint("joint2", "link1", "link2", extra=mimic))
    assert "<mimic>" in refused(tmp_path, text, "joint2")


def test_zero_axis(tmp_path):
    text = edited(JOINT2, joint("joint2", "link1", "link2", axis="0 0 0"))
    assert "axis" in refused(tmp_path, text, "joint2")


@pytest.mark.parametrize("lower, upper", [("2", "-2"), ("1", "1")])
def test_limits_not_increasing(tmp_path, lower, upper):
    text = edited(JOINT2, joint("joint2", "link1", "link2", extra=limit(lower, upper)))
    assert "<limit" in refused(tmp_path, text, "joint2")


def test_planar_task_needs_axes_along_z(tmp_path):
    text = edited(JOINT2, joint("joint2", "link1", "link2", axis="0 1 0"))
    assert UrdfArm.from_file(write(tmp_path, text), task="position").n_dof == 3
    message = refused(tmp_path, text, "joint2", task="planar")
    assert "robots.arm.task = 'planar'" in message


def test_planar_task_refuses_a_tilted_base(tmp_path):
    """Axes along the base's z are not along the world's z once the base is tilted."""
    message = refused(tmp_path, VALID, "joint1", task="planar", base_rpy=(0.3, 0, 0))
    assert "planar" in message


# --- options and tables -------------------------------------------------------------------------
def test_task_needs_enough_joints(tmp_path):
    assert "6-dimensional" in refused(tmp_path, VALID, task="pose")


@pytest.mark.parametrize("options, field", [
    ({"task": "joint"}, "task"), ({"tool": (1.0, 2.0)}, "tool"),
    ({"gravity": (0.0, -9.81)}, "gravity"), ({"base_xyz": (0.0, "x", 0.0)}, "base_xyz"),
    ({"base_rpy": (0.0, 0.0)}, "base_rpy"),
    ({"orientation_reference": (0.0, float("nan"), 0.0)}, "orientation_reference"),
])
def test_bad_options(tmp_path, options, field):
    path = write(tmp_path, VALID)
    with pytest.raises(RobotError, match=rf"robots\.arm\.{field}\b"):
        UrdfArm.from_file(path, field="robots.arm", **options)


@pytest.mark.parametrize("table", [{"model": "panda", "path": "panda.urdf"}, {}],
                         ids=["both", "neither"])
def test_path_xor_model(table):
    with pytest.raises(RobotError, match=r"robots\.arm: give exactly one of path .* or model"):
        UrdfArm.from_table(table, "robots.arm")


def test_unknown_model():
    with pytest.raises(RobotError, match=r"robots\.arm\.model = 'kuka'.*panda"):
        UrdfArm.from_table({"model": "kuka"}, "robots.arm")


def test_unknown_table_key():
    with pytest.raises(RobotError, match=r"robots\.arm\.colour: unknown field"):
        UrdfArm.from_table({"model": "panda", "colour": "red"}, "robots.arm")
    with pytest.raises(RobotError, match=r"robots\.arm\.colour: unknown field"):
        robot_from_table({"kind": "urdf", "model": "panda", "colour": "red"}, "robots.arm")


@pytest.mark.parametrize("table, key", [({"path": 3}, "path"),
                                        ({"model": "panda", "base": 3}, "base"),
                                        ({"model": "panda", "tip": ["a"]}, "tip")])
def test_table_value_types(table, key):
    with pytest.raises(RobotError, match=rf"robots\.arm\.{key} = "):
        UrdfArm.from_table(table, "robots.arm")


def test_path_in_a_table_is_read(tmp_path):
    """The happy path of a table with ``path`` (relative paths are resolved by the scenario
    loader, tests/test_urdf.py): same arm as the shipped model."""
    shutil.copy(shipped_urdf("ur5"), tmp_path / "ur5.urdf")
    arm = UrdfArm.from_table({"path": str(tmp_path / "ur5.urdf"), "tip": "tool0"}, "robots.arm")
    assert arm.n_dof == 6
    assert re.search("6-joint", arm.describe())


def test_edited_file_is_read_again(tmp_path):
    """The parsed chain is cached by file and modification time: an edit is seen."""
    import os

    path = write(tmp_path, VALID)
    assert UrdfArm.from_file(path).n_dof == 3
    path.write_text(edited(JOINT2, joint("joint2", "link1", "link2", kind="fixed")))
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    assert UrdfArm.from_file(path, task="planar").n_dof == 2


def test_errors_are_value_errors():
    assert issubclass(RobotError, ValueError) and issubclass(RobotError, ArmsyncError)
    assert Path(shipped_urdf("panda")).is_file()
