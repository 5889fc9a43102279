"""Malformed URDF files and robot tables: each is refused with a RobotError whose message names
the field and the offending URDF element (link, joint, key or file). The bad files are small
string edits of VALID, a 3-joint arm written to tmp_path."""

import os
import re
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest

import armsync  # noqa: F401  (float64)
from armsync.errors import ArmsyncError, RobotError
from armsync.robots import UrdfArm, robot_from_table, urdf_file
from armsync.robots.urdf import shipped_urdf
from armsync.robots.urdf_file import read_bytes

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


def urdf_scenario(urdf: str) -> str:
    """paper-fig4's scenario with its arms as URDF arms: arm_a read from the 2-link file
    ``urdf``, arm_b the shipped paper-2link-b."""
    from armsync.scenario import load_scenario
    from armsync.scenario.edit import export_toml

    tail = 'task = "planar"\ngravity = [0.0, -9.81, 0.0]\n'
    tables = {"arm_a": f'kind = "urdf"\npath = "{urdf}"\n{tail}',
              "arm_b": f'kind = "urdf"\nmodel = "paper-2link-b"\n{tail}'}
    text, count = re.subn(r"\[robots\.(arm_[ab])\]\n(?:[a-z_]+ = .*\n)+",
                          lambda m: f"[robots.{m.group(1)}]\n{tables[m.group(1)]}",
                          export_toml(load_scenario("paper-fig4")))
    assert count == 2
    return text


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
PASSWD = "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n"
SECRET = "hunter2-s3cret"


def message_of(path, **options):
    """The RobotError message of from_file(path) (it must raise)."""
    with pytest.raises(RobotError) as info:
        UrdfArm.from_file(path, field="robots.arm", **options)
    return str(info.value)


@pytest.mark.parametrize("text, expected", [
    ("this is not XML <<<", "is not well-formed XML (line 1, column 1: Start tag expected"),
    ("", "is not well-formed XML (line 1, column 1: Document is empty)"),
    ("<robot><link name='a'>", ("is not well-formed XML (line 1, column 23: Premature end of "
                                "data in tag link line 1)")),
    (VALID.replace("</robot>", ""), ("is not well-formed XML (line 14, column 1: Premature end "
                                     "of data in tag robot line 2)")),
    (edited('<link name="tool"/>', '<link name="tool">'), "Opening and ending tag mismatch"),
    (NOT_URDF, ("is XML whose root element is <foo>: expected a URDF file, whose root element "
                "is <robot>")),
    (edited('<robot name="three">', "<robot>"), "the <robot> element has no name attribute"),
], ids=["not-xml", "empty", "unclosed-F01", "unclosed-robot", "mismatch", "not-urdf",
        "no-robot-name"])
def test_not_a_urdf_file(tmp_path, text, expected):
    """One error naming the field, the file and what is wrong with it (not a missing joint
    for an unclosed <robot><link name='a'>, issue 30 F01)."""
    message = message_of(write(tmp_path, text, name="bad.urdf"))
    assert re.match(r"robots\.arm\.path = '.*bad\.urdf'", message), message
    assert expected in message, message
    assert "joint" not in message


def test_malformed_xml_prints_nothing_else(tmp_path, capfd, caplog):
    """Nothing of libxml2's or yourdfpy's on stdout or stderr, and nothing logged
    (yourdfpy logs the parser's errors, which reach stderr outside pytest, and retries
    with a recovering parser when its strict one fails)."""
    for text in ("<robot><link name='a'>", "", NOT_URDF, "no < xml"):
        message_of(write(tmp_path, text, name="bad.urdf"))
    assert capfd.readouterr() == ("", "")
    assert caplog.records == []


def test_malformed_xml_through_the_cli(tmp_path):
    """`armsync show` in a process of its own: exit 2 and one line of error, nothing raw."""
    import subprocess
    import sys

    write(tmp_path, "<robot><link name='a'>", name="f01.urdf")
    (tmp_path / "s.toml").write_text(urdf_scenario("f01.urdf"))
    done = subprocess.run([sys.executable, "-m", "armsync.cli", "show", "s.toml"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [(
        f"armsync: error: robots.arm_a.path = '{tmp_path / 'f01.urdf'}' is not well-formed "
        "XML (line 1, column 23: Premature end of data in tag link line 1): expected a URDF "
        "file")], done.stderr


@pytest.mark.parametrize("text", [PASSWD, f"<config><password>{SECRET}</password></confi>",
                                  f'<config><password value="{SECRET}"/></config>',
                                  f"<robot><link>{SECRET}"],
                         ids=["passwd", "bad-xml", "other-xml", "bad-urdf"])
def test_no_message_quotes_the_file(tmp_path, text):
    """A file that is not a URDF is described, never quoted, directly or through a
    symbolic link (which is followed, and which the message names, not its target)."""
    target = write(tmp_path, text, name="secret.txt")
    link = tmp_path / "arm.urdf"
    link.symlink_to(target)
    for path in (target, link):
        message = message_of(path)
        assert SECRET not in message and "root:" not in message and "daemon" not in message
        assert "not well-formed XML" in message or "root element is <config>" in message
    assert "secret.txt" not in message_of(link)


@pytest.mark.parametrize("entity, expected", [
    (f'"{SECRET}"', "has a <!DOCTYPE>: expected a URDF file without one"),
    ('SYSTEM "secret.txt"', ("not well-formed XML (line 3, column 18: Attribute references "
                             "external entity 'x')"))], ids=["internal", "external"])
def test_doctype_is_refused(tmp_path, entity, expected):
    """No entity is expanded: an external one would put another file's text in names."""
    text = (f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x {entity}>]>'
            + VALID.replace('<?xml version="1.0"?>\n', "").replace('"base"', '"&x;"'))
    write(tmp_path, SECRET, name="secret.txt")
    message = message_of(write(tmp_path, text))
    assert expected in message, message
    assert SECRET not in message


def test_symbolic_link_to_a_urdf_is_read(tmp_path):
    (tmp_path / "link.urdf").symlink_to(write(tmp_path, VALID))
    assert UrdfArm.from_file(tmp_path / "link.urdf").n_dof == 3


def test_broken_symbolic_link(tmp_path):
    (tmp_path / "arm.urdf").symlink_to(tmp_path / "gone.urdf")
    assert message_of(tmp_path / "arm.urdf").endswith(
        "arm.urdf': no such file (a symbolic link to a missing file)")


def test_folder(tmp_path):
    message = message_of(tmp_path)
    assert message == (f"robots.arm.path = '{tmp_path}' is a folder: expected a URDF file (a "
                       "regular file)")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifo_is_refused_without_opening_it(tmp_path):
    """Opening a FIFO for reading waits for a writer: from_file must answer at once. Run
    in a daemon thread, so that a hang fails the test instead of stopping the run."""
    fifo = tmp_path / "arm.urdf"
    os.mkfifo(fifo)
    outcome = []

    def load():
        try:
            UrdfArm.from_file(fifo, field="robots.arm")
        except RobotError as exc:
            outcome.append(str(exc))

    worker = threading.Thread(target=load, daemon=True)
    worker.start()
    worker.join(timeout=30)
    assert not worker.is_alive(), "from_file blocked on a FIFO"
    assert outcome == [(f"robots.arm.path = '{fifo}' is a FIFO (named pipe): expected a URDF "
                        "file (a regular file)")]
    # A FIFO that takes the file's place after the stat: refused on the open descriptor,
    # which is opened non-blocking.
    with pytest.raises(RobotError, match="is a FIFO"):
        read_bytes(str(fifo), "arm.urdf", "robots.arm")


@pytest.mark.skipif(not Path("/dev/null").exists(), reason="no /dev/null")
def test_device_is_refused():
    assert "'/dev/null' is a character device: expected a URDF file" in message_of("/dev/null")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="file permissions do not stop root")
def test_unreadable_file(tmp_path):
    path = write(tmp_path, VALID)
    path.chmod(0)
    assert "cannot be read (Permission denied)" in message_of(path)


def test_file_too_large(tmp_path, monkeypatch):
    monkeypatch.setattr(urdf_file, "MAX_URDF_BYTES", 100)
    assert "is larger than" in message_of(write(tmp_path, VALID))


@pytest.mark.parametrize("old, new, expected", [
    ('<link name="tool"/>', '<link/>', "the <link> at line 7 has no name attribute"),
    ('<link name="tool"/>', '<link name="link1"/>',
     "two <link> elements are named 'link1' (the second at line 7)"),
    ('name="joint2"', 'name="joint1"', "two <joint> elements are named 'joint1'"),
    ('<parent link="link3"/>', "", "joint 'tool_joint' has no <parent link=\"...\">"),
    ('<child link="tool"/>', '<child/>', "joint 'tool_joint' has no <child link=\"...\">"),
], ids=["no-name", "two-links", "two-joints", "no-parent", "no-child-link"])
def test_links_and_joints_named_and_joined(tmp_path, old, new, expected):
    message = message_of(write(tmp_path, edited(old, new)))
    assert message.startswith("robots.arm (arm.urdf): ") and expected in message, message


# --- numbers -------------------------------------------------------------------------------
LINK2_INERTIAL = inertial()


@pytest.mark.parametrize("old, new, expected", [
    ('<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>', '<origin xyz="nan 0 0"/><axis xyz="0 0 1"/>',
     "joint 'joint2' <origin xyz>[1] = nan: expected a finite number"),
    ('<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>',
     '<origin xyz="0.3 0 0" rpy="0 inf 0"/><axis xyz="0 0 1"/>',
     "joint 'joint2' <origin rpy>[2] = inf: expected a finite number"),
    ('<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>',
     '<origin xyz="0.3 0 0" rpy="0 0"/><axis xyz="0 0 1"/>',
     "joint 'joint2' <origin rpy> = '0 0': expected 3 numbers (roll, pitch, yaw)"),
    ('<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>', '<origin xyz="0.3 0 0"/><axis xyz="0 0 NaN"/>',
     "joint 'joint2' <axis xyz>[3] = nan: expected a finite number"),
    ('<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>', '<origin xyz="0.3 0 0"/><axis xyz="z"/>',
     "joint 'joint2' <axis xyz> = 'z': expected 3 numbers (x, y, z)"),
    (limit(), limit(lower="-inf"), "joint 'joint2' <limit lower> = -inf: expected a finite"),
    (limit(), limit(upper="1e999"), "joint 'joint2' <limit upper> = inf: expected a finite"),
    (limit(), limit().replace('effort="10"', 'effort="-10"'),
     "joint 'joint2' <limit effort> = -10.0: expected a number >= 0"),
    (limit(), limit().replace('velocity="1"', 'velocity="fast"'),
     "joint 'joint2' <limit velocity> = 'fast': expected a number"),
    (limit(), limit() + '<dynamics damping="nan" friction="0"/>',
     "joint 'joint2' <dynamics damping> = nan: expected a finite number"),
    (limit(), limit() + '<dynamics friction="-0.5"/>',
     "joint 'joint2' <dynamics friction> = -0.5: expected a number >= 0"),
    (LINK2_INERTIAL, LINK2_INERTIAL.replace('xyz="0.1 0 0"', 'xyz="0.1 inf 0"'),
     "link 'link2' <inertial><origin xyz>[2] = inf: expected a finite number"),
    (LINK2_INERTIAL, LINK2_INERTIAL.replace('<origin xyz="0.1 0 0"/>',
                                            '<origin xyz="0.1 0 0" rpy="nan 0 0"/>'),
     "link 'link2' <inertial><origin rpy>[1] = nan: expected a finite number"),
    (LINK2_INERTIAL, inertial(mass="heavy"),
     "link 'link2' <inertial><mass value> = 'heavy': expected a number"),
    (LINK2_INERTIAL, inertial(inertia=INERTIA.replace('ixy="0"', 'ixy="inf"')),
     "link 'link2' <inertial><inertia ixy> = inf: expected a finite number"),
], ids=["origin-xyz", "origin-rpy", "origin-rpy-count", "axis", "axis-text", "lower", "upper",
        "effort", "velocity", "damping", "friction", "inertial-xyz", "inertial-rpy", "mass",
        "inertia"])
def test_numbers_are_finite(tmp_path, old, new, expected):
    """Every number armsync reads is checked at load time, naming the joint or link and
    the attribute (a NaN origin used to load, and the run to fail as 'singular')."""
    element = JOINT2 if old in JOINT2 else LINK2
    text = VALID.replace(element, edited(old, new, element))
    message = message_of(write(tmp_path, text))
    assert message.startswith("robots.arm (arm.urdf): ") and expected in message, message


def test_numbers_off_the_chain_are_checked(tmp_path):
    """A joint the chain does not use (above the chosen base) is checked all the same."""
    text = edited('<origin xyz="0 0 0.1"/>', '<origin xyz="0 0 nan"/>')
    message = message_of(write(tmp_path, text), base="link1")
    assert "joint 'joint1' <origin xyz>[3] = nan" in message


def test_numbers_that_overflow_once_lumped(tmp_path):
    """Finite numbers whose lumped body is not: a tool of mass 1e308 at 1e308 m."""
    text = edited('<link name="tool"/>', f'<link name="tool">{inertial(mass="1e308")}</link>')
    text = edited('<origin xyz="0.2 0 0"/></joint>', '<origin xyz="1e308 0 0"/></joint>', text)
    message = message_of(write(tmp_path, text))
    assert "the body joint 'joint3' moves (link 'link3'" in message
    assert "not finite once lumped" in message


def test_huge_axis_is_a_direction(tmp_path):
    """An axis whose norm overflows is still a direction (it used to become zero)."""
    text = edited(JOINT2, joint("joint2", "link1", "link2", axis="1e200 0 1e200"))
    arm = UrdfArm.from_file(write(tmp_path, text))
    assert np.allclose(np.asarray(arm.axes[1]), [2**-0.5, 0.0, 2**-0.5])


def test_nan_origin_through_show(tmp_path, monkeypatch, capsys):
    """`armsync show` refuses it with exit 2 and the message (issue 30: it was shown)."""
    from armsync.cli import main

    text = shipped_urdf("paper-2link").read_text()
    write(tmp_path, text.replace('<origin xyz="1.5 0 0"', '<origin xyz="nan 0 0"'),
          name="nan.urdf")
    (tmp_path / "s.toml").write_text(urdf_scenario("nan.urdf"))
    monkeypatch.chdir(tmp_path)
    assert main(["show", "s.toml"]) == 2
    err = capsys.readouterr().err
    assert "robots.arm_a (nan.urdf): joint 'joint2' <origin xyz>[1] = nan: expected a finite " \
           "number" in err
    assert "Traceback" not in err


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


# --- issue 27: the default tip, prismatic limits, the size of a chain ---------------------------
CAMERA = ('<link name="camera"/><joint name="camera_joint" type="fixed"><parent link="link3"/>'
          '<child link="camera"/><origin xyz="0 0.04 0"/></joint></robot>')


def test_default_tip_with_several_leaves_is_refused(tmp_path):
    """A massless camera frame beside the tool on the last moving link: the tool point would
    move 0.04 m with the choice, so no tip is guessed; the message names the candidates and
    the key to set."""
    text = edited("</robot>", CAMERA)
    message = refused(tmp_path, text, "link3", "tool", "camera")
    assert "robots.arm.tip is not set" in message and "set robots.arm.tip to one of" in message
    for tip in ("tool", "camera", "link3"):
        assert UrdfArm.from_file(tmp_path / "arm.urdf", tip=tip).n_dof == 3


def test_default_tip_follows_one_chain_of_fixed_joints(tmp_path):
    """flange -> tool frame (one leaf): the tip is the leaf, as before."""
    flange = ('<link name="flange"/><joint name="flange_joint" type="fixed">'
              '<parent link="tool"/><child link="flange"/><origin xyz="0 0 0.05"/></joint>'
              '</robot>')
    arm = UrdfArm.from_file(write(tmp_path, edited("</robot>", flange)))
    np.testing.assert_allclose(arm.tool_translation, [0.2, 0.0, 0.05])


@pytest.mark.parametrize("extra, given", [
    ("", "no <limit>"), ('<limit effort="10" velocity="1"/>', "no position limits"),
    ('<limit lower="-0.1" effort="10" velocity="1"/>', "no upper limit"),
    ('<limit upper="0.1" effort="10" velocity="1"/>', "no lower limit")])
def test_prismatic_joint_needs_both_limits(tmp_path, extra, given):
    text = edited(JOINT2, joint("joint2", "link1", "link2", kind="prismatic", axis="1 0 0",
                                extra=extra))
    message = refused(tmp_path, text, "joint2")
    assert f"prismatic joint 'joint2' has {given}; expected <limit lower=... upper=...>" \
        in message


def test_revolute_joint_without_limits_is_unbounded(tmp_path):
    text = edited(JOINT2, joint("joint2", "link1", "link2", extra=""))
    arm = UrdfArm.from_file(write(tmp_path, text))
    assert np.isinf(arm.lower[1]) and np.isinf(arm.upper[1])


def long_chain(n_moving, n_fixed=0):
    """A URDF of n_moving revolute joints in a row, then n_fixed fixed ones."""
    links = [f'<link name="l{k}">{inertial()}</link>' for k in range(1, n_moving + n_fixed + 1)]
    joints = [joint(f"j{k}", f"l{k - 1}", f"l{k}", kind="revolute" if k <= n_moving else
                    "fixed") for k in range(1, n_moving + n_fixed + 1)]
    return '<robot name="long"><link name="l0"/>' + "".join(links + joints) + "</robot>"


def test_chain_of_more_than_max_dof_joints_is_refused(tmp_path):
    from armsync.robots.base import MAX_DOF

    message = refused(tmp_path, long_chain(MAX_DOF + 1), "l0", f"l{MAX_DOF + 1}")
    assert f"has {MAX_DOF + 1} moving joints; armsync models arms of at most {MAX_DOF}" \
        in message
    assert UrdfArm.from_file(write(tmp_path, long_chain(MAX_DOF), "ok.urdf")).n_dof == MAX_DOF


def test_file_of_more_than_max_urdf_joints_is_refused_before_parsing(tmp_path, monkeypatch):
    """A 10,000-link file is refused from its count of <joint> elements, before the number
    checks and yourdfpy's parse (which take seconds there)."""
    from armsync.robots.urdf_file import MAX_URDF_JOINTS

    def no_parse(*args, **kwargs):
        raise AssertionError("parsed")

    monkeypatch.setattr(urdf_file, "check_numbers", no_parse)
    message = refused(tmp_path, long_chain(1, MAX_URDF_JOINTS))
    assert f"the file has {MAX_URDF_JOINTS + 1} <joint> elements; armsync reads URDF files " \
           f"of at most {MAX_URDF_JOINTS} joints" in message


def test_planar_arm_of_more_than_max_dof_links_is_refused():
    from armsync.robots import PlanarArm
    from armsync.robots.base import MAX_DOF

    n = MAX_DOF + 1
    with pytest.raises(RobotError, match=rf"robots\.arm\.link_lengths has {n} entries: "
                                         rf"armsync models arms of at most {MAX_DOF} links"):
        PlanarArm.from_parameters(link_lengths=[0.1] * n, link_masses=[1.0] * n,
                                  com_distances=[0.05] * n, field="robots.arm")


# --- issue 27 item 5: what docs/robots.md says each key does ------------------------------------
def test_mass_scale_scales_every_mass_and_inertia_not_the_centres(tmp_path):
    path = write(tmp_path, VALID)
    plain, heavy = UrdfArm.from_file(path), UrdfArm.from_file(path, mass_scale=1.7)
    np.testing.assert_allclose(heavy.masses, 1.7 * plain.masses, rtol=1e-15)
    np.testing.assert_allclose(heavy.inertias, 1.7 * plain.inertias, rtol=1e-15)
    np.testing.assert_array_equal(heavy.coms, plain.coms)
    q, dq = np.array([0.3, -0.7, 1.1]), np.array([0.5, 0.2, -0.4])
    np.testing.assert_allclose(heavy.mass_matrix(q), 1.7 * plain.mass_matrix(q), rtol=1e-13)
    np.testing.assert_allclose(heavy.gravity_torque(q), 1.7 * plain.gravity_torque(q),
                               rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(heavy.coriolis_force(q, dq), 1.7 * plain.coriolis_force(q, dq),
                               rtol=1e-13, atol=1e-14)


def test_default_gravity_is_minus_z_of_the_world_whatever_the_base_turn(tmp_path):
    from armsync.robots.urdf import STANDARD_GRAVITY

    assert STANDARD_GRAVITY == (0.0, 0.0, -9.81)
    arm = UrdfArm.from_file(write(tmp_path, VALID), base_rpy=(0.4, 0.2, 0.1))
    np.testing.assert_array_equal(arm.gravity, [0.0, 0.0, -9.81])


def test_rpy_is_rz_ry_rx():
    from armsync.robots.urdf_chain import rpy_matrix

    def about(axis, angle):
        c, s = np.cos(angle), np.sin(angle)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        rot = np.eye(3)
        rot[i, i] = rot[j, j] = c
        rot[i, j], rot[j, i] = -s, s
        return rot

    r, p, y = 0.3, -0.5, 1.2
    np.testing.assert_allclose(rpy_matrix((r, p, y)), about(2, y) @ about(1, p) @ about(0, r),
                               atol=1e-15)


def test_base_below_a_moving_joint_ignores_everything_above_it(tmp_path):
    """base = link1: joint1 (moving, above) and link1's place in the file do not matter; the
    arm is the one of a file that starts at link1."""
    path = write(tmp_path, VALID)
    cut = edited('<link name="base"/>', "", text=edited(
        joint("joint1", "base", "link1", xyz="0 0 0.1"), ""))
    from_middle = UrdfArm.from_file(path, base="link1", task="planar")
    alone = UrdfArm.from_file(write(tmp_path, cut, "cut.urdf"), task="planar")
    q = np.array([0.4, -0.9])
    np.testing.assert_array_equal(from_middle.position(q), alone.position(q))
    np.testing.assert_array_equal(from_middle.mass_matrix(q), alone.mass_matrix(q))
