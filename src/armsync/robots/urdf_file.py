"""Reading a URDF file: which files armsync reads, and the checks of the XML and of every
number armsync takes from it, done before yourdfpy builds its model (from which
:mod:`armsync.robots.urdf_chain` takes the chain).

- **The file**: a regular file of at most ``MAX_URDF_BYTES``, with at most
  ``MAX_URDF_JOINTS`` joints. A symbolic link is followed; its target must be a regular
  file. A folder, a FIFO, a socket or a device is refused by what it is, from ``stat``,
  without being opened (opening a FIFO waits for a writer). The file is then opened
  non-blocking and checked again on the open descriptor, so that a FIFO put in its place in
  between cannot block either.
- **The XML**: well-formed (libxml2 without recovery; the first error with its line and
  column), no ``<!DOCTYPE>`` (so no entity is ever expanded), a ``<robot>`` root element;
  every ``<link>`` and ``<joint>`` named, each name once, every joint with
  ``<parent link>`` and ``<child link>``.
- **The numbers** of every ``<joint>`` and of every link's ``<inertial>``, on the chain or
  off it (``JOINT_NUMBERS``, ``LINK_NUMBERS``): the right count, each finite, magnitudes
  (effort, velocity, damping, friction) >= 0. A positive mass and a rigid body's inertia
  are checked where they matter, on the moving bodies (:mod:`armsync.robots.urdf_chain`).

No message quotes the file's text. A file that is not a URDF (not XML, or XML whose root is
not ``<robot>``) is described by what it is, or by the parser's line, column and reason,
which names markup at most (a tag, an attribute, an entity). The values quoted are link and
joint names and the attributes above, from a file whose root is ``<robot>``, cut to
``SHOWN_CHARS``.
"""

from __future__ import annotations

import io
import os
import re
import stat

from armsync.errors import RobotError
from armsync.robots.base import MAX_DOF
from armsync.validate import real, vector

__all__ = ["JOINT_NUMBERS", "LINK_NUMBERS", "MAX_URDF_BYTES", "MAX_URDF_JOINTS", "read_bytes",
           "read_urdf", "regular_file"]

# The shipped Panda is 15 kB; URDFs with every mesh inlined run to a few MB. The cap keeps a
# large file named by mistake (a data set, a disk image) from being read whole into memory.
MAX_URDF_BYTES = 64 * 2**20
# The most <joint> elements a file may have, of any type: ten times the longest chain
# (MAX_DOF) leaves room for fixed frames, hands and sensors, and the checks and yourdfpy's
# parse of a file at the cap take about 0.6 s (10,000 joints: 6 s, of a chain refused anyway).
MAX_URDF_JOINTS = 10 * MAX_DOF
# A name or attribute value longer than this is cut in a message.
SHOWN_CHARS = 60
# What a path is when it is not a regular file, by stat's mode tests.
NOT_REGULAR = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
               (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
               (stat.S_ISBLK, "a block device"))
# (element below <joint> or <link>, attribute, entries, lower bound or None). URDF's
# defaults apply where an element or attribute is absent.
JOINT_NUMBERS = (
    ("origin", "xyz", 3, None), ("origin", "rpy", 3, None), ("axis", "xyz", 3, None),
    ("limit", "lower", 1, None), ("limit", "upper", 1, None), ("limit", "effort", 1, 0.0),
    ("limit", "velocity", 1, 0.0), ("dynamics", "damping", 1, 0.0),
    ("dynamics", "friction", 1, 0.0), ("safety_controller", "soft_lower_limit", 1, None),
    ("safety_controller", "soft_upper_limit", 1, None),
    ("safety_controller", "k_position", 1, None), ("safety_controller", "k_velocity", 1, None),
    ("calibration", "rising", 1, None), ("calibration", "falling", 1, None),
    ("mimic", "multiplier", 1, None), ("mimic", "offset", 1, None))
LINK_NUMBERS = (
    ("inertial/origin", "xyz", 3, None), ("inertial/origin", "rpy", 3, None),
    ("inertial/mass", "value", 1, None),
    *(("inertial/inertia", key, 1, None) for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")))
ENTRIES = {"xyz": "x, y, z", "rpy": "roll, pitch, yaw"}


def cut(text: str) -> str:
    """``text`` cut to ``SHOWN_CHARS`` for a message."""
    return text if len(text) <= SHOWN_CHARS else text[:SHOWN_CHARS] + "..."


def regular_file(path: os.PathLike, field: str) -> os.stat_result:
    """``stat`` of ``path`` (symbolic links followed), refused unless a regular file: a
    missing file, a broken link, a folder, a FIFO, a socket or a device each say so."""
    shown = f"{field}.path = {str(path)!r}"
    try:
        info = os.stat(path)
    except FileNotFoundError:
        broken = os.path.islink(path)
        raise RobotError(f"{shown}: no such file" + (" (a symbolic link to a missing file)"
                                                     if broken else "")) from None
    except OSError as exc:
        raise RobotError(f"{shown} cannot be read ({exc.strerror}): expected a readable "
                         "URDF file") from None
    refuse_irregular(info.st_mode, shown)
    return info


def refuse_irregular(mode: int, shown: str):
    """Refuse a file mode other than a regular file's, naming what it is."""
    if stat.S_ISREG(mode):
        return
    what = next((name for test, name in NOT_REGULAR if test(mode)), "not a regular file")
    raise RobotError(f"{shown} is {what}: expected a URDF file (a regular file)")


def read_bytes(path: str, shown: str, field: str) -> bytes:
    """The content of the regular file ``path``, opened without blocking and checked again
    on the descriptor (a FIFO swapped in after :func:`regular_file` is refused, not read)."""
    named = f"{field}.path = {shown!r}"
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise RobotError(f"{named} cannot be read ({exc.strerror}): expected a readable "
                         "URDF file") from None
    with os.fdopen(fd, "rb") as file:
        refuse_irregular(os.fstat(fd).st_mode, named)
        try:
            data = file.read(MAX_URDF_BYTES + 1)
        except OSError as exc:
            raise RobotError(f"{named} cannot be read ({exc.strerror}): expected a "
                             "readable URDF file") from None
    if len(data) > MAX_URDF_BYTES:
        raise RobotError(f"{named} is larger than {MAX_URDF_BYTES // 2**20} MiB: expected a "
                         "URDF file")
    return data


def parse_xml(data: bytes, shown: str, field: str):
    """The root element of ``data``, refused unless well-formed XML without a DTD whose
    root is ``<robot>``."""
    from lxml import etree  # deferred, as yourdfpy is: only URDF scenarios pay for it

    named = f"{field}.path = {shown!r}"
    # A fresh parser each time: a parser's error log keeps the errors of earlier files.
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    try:
        tree = etree.parse(io.BytesIO(data), parser)
    except etree.XMLSyntaxError as exc:
        line, column = exc.position
        reason = re.sub(r", line \d+, column \d+$", "", exc.msg or "")
        # Older libxml2 end an encoding error with the bytes found: file content, dropped.
        reason = cut(re.sub(r"\s*Bytes:.*$", "", reason, flags=re.DOTALL))
        raise RobotError(f"{named} is not well-formed XML (line {line}, column {column}: "
                         f"{reason}): expected a URDF file") from None
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise RobotError(f"{named} has a <!DOCTYPE>: expected a URDF file without one "
                         "(armsync expands no XML entities)")
    root = tree.getroot()
    if root.tag != "robot":
        raise RobotError(f"{named} is XML whose root element is <{cut(str(root.tag))}>: "
                         "expected a URDF file, whose root element is <robot>")
    if not root.get("name"):
        raise RobotError(f"{named}: the <robot> element has no name attribute (URDF "
                         "requires one)")
    return root


def check_structure(root, where: str):
    """Names of links and joints present and unique; every joint with both ends."""
    for tag in ("link", "joint"):
        seen = set()
        for element in root.findall(tag):
            name = element.get("name")
            if not name:
                raise RobotError(f"{where}: the <{tag}> at line {element.sourceline} has no "
                                 "name attribute")
            if name in seen:
                raise RobotError(f"{where}: two <{tag}> elements are named {cut(name)!r} "
                                 f"(the second at line {element.sourceline}); expected "
                                 "unique names")
            seen.add(name)
    for joint in root.findall("joint"):
        for end in ("parent", "child"):
            element = joint.find(end)
            if element is None or not element.get("link"):
                raise RobotError(f"{where}: joint {cut(joint.get('name'))!r} has no "
                                 f'<{end} link="...">')


def check_numbers(root, where: str):
    """Every attribute of ``JOINT_NUMBERS`` and ``LINK_NUMBERS`` that the file gives: its
    count of numbers, each finite and above its bound."""
    for tag, specs in (("joint", JOINT_NUMBERS), ("link", LINK_NUMBERS)):
        for element in root.findall(tag):
            owner = f"{tag} {cut(element.get('name'))!r}"
            for below, attribute, count, lower in specs:
                holder = element.find(below)
                text = None if holder is None else holder.get(attribute)
                if text is not None:
                    tags = "><".join(below.split("/"))
                    number(text, f"{where}: {owner} <{tags} {attribute}>", count, lower,
                           ENTRIES.get(attribute, ""))


def number(text: str, field: str, count: int, lower, entries: str):
    """Check one attribute's text: ``count`` numbers, finite, >= ``lower`` where given."""
    try:
        values = [float(token) for token in text.split()]
    except ValueError:
        values = None
    if values is None or len(values) != count:
        expected = "a number" if count == 1 else f"{count} numbers ({entries})"
        raise RobotError(f"{field} = {cut(text)!r}: expected {expected}")
    if count == 1:
        real(values[0], field, error=RobotError, ge=lower)
    else:
        vector(values, field, count, error=RobotError, ge=lower, what=entries)


def read_urdf(path: str, shown: str, field: str):
    """yourdfpy's robot (``URDF.robot``) of the URDF at ``path`` (a regular file, see
    :func:`regular_file`; ``shown`` is the path as the user gave it, for messages), after
    every check of the module docstring. Errors are :class:`RobotError` naming ``field``."""
    import yourdfpy  # deferred: only URDF scenarios pay for importing the parser

    data = read_bytes(path, shown, field)
    root = parse_xml(data, shown, field)
    where = f"{field} ({os.path.basename(shown)})"
    count = len(root.findall("joint"))
    if count > MAX_URDF_JOINTS:
        raise RobotError(f"{where}: the file has {count} <joint> elements; armsync reads URDF "
                         f"files of at most {MAX_URDF_JOINTS} joints (MAX_URDF_JOINTS) and "
                         f"chains of at most {MAX_DOF} moving joints")
    check_structure(root, where)
    check_numbers(root, where)
    try:
        # The bytes checked above: well-formed, so yourdfpy's parser never falls back to
        # its recovering one (which logs lxml's errors to stderr).
        urdf = yourdfpy.URDF.load(io.BytesIO(data), build_scene_graph=False,
                                  load_meshes=False, build_collision_scene_graph=False,
                                  load_collision_meshes=False)
    except Exception as exc:  # yourdfpy raises many types (a <visual>'s bad number...)
        raise RobotError(f"{field}.path = {shown!r}: not a URDF file armsync can read "
                         f"({type(exc).__name__}: {cut(str(exc))})") from exc
    return urdf.robot
