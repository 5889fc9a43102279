"""A URDF file -> the serial chain armsync simulates (NumPy, off the hot path).

The file is read and checked (a regular file, well-formed XML, every number finite) by
:mod:`armsync.robots.urdf_file` and parsed by yourdfpy (a maintained URDF parser). From the
kinematic tree this module takes the chain from the ``base`` link to the ``tip`` link and
folds every fixed joint in:

- the fixed origins between two moving joints are multiplied into the next moving joint's
  origin, so the chain is n moving joints, each with one constant transform from the frame
  of the previous moving joint (the base frame for the first);
- the links rigidly attached to the child of moving joint k (through fixed joints, on or off
  the chain) are lumped into one rigid body: total mass, centre of mass and inertia about it
  by the parallel-axis theorem, all in the frame of joint k;
- the links rigidly attached to the base (and everything above it) do not move and are
  dropped; those beyond the tip, attached by fixed joints, are lumped into the last body.

``base`` is placed in the world by the arm's ``base_xyz``/``base_rpy``: the links above it
and their joints, moving or fixed, are not part of the model at all.

Refused, each naming the URDF element: what urdf_file refuses, an unknown base or tip
link, a tip that is not below the base, no tip given where the links fixed to the last
moving link end in several leaves (which is the tool is ambiguous), a link with two parents
(a closed loop), a moving joint that leaves the chain (a branch), or one below the tip, more
than ``MAX_DOF`` moving joints, a prismatic joint without both position limits, joint types
other than revolute, continuous, prismatic and fixed, mimic joints, a zero joint axis, and a
moving body without any ``<inertial>``, with a mass <= 0, or with an inertia that is not a
rigid body's (not symmetric positive definite, or principal moments that break the triangle
inequality), and an origin or a lumped body whose numbers overflow.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from armsync.errors import RobotError
from armsync.robots.base import MAX_DOF
from armsync.robots.urdf_file import read_urdf, regular_file

__all__ = ["MOVING_TYPES", "Chain", "load_chain", "rpy_matrix"]

MOVING_TYPES = ("revolute", "continuous", "prismatic")
# Relative slack on the triangle inequality of principal moments (I1 + I2 >= I3): URDF files
# round their inertias to a few digits, so a thin rod's I1 + I2 = I3 may miss by round-off.
INERTIA_SLACK = 1e-9


@dataclasses.dataclass(frozen=True)
class Chain:
    """A serial chain of n moving joints, every array in SI units.

    Attributes:
        source: the URDF file.
        base, tip: link names.
        joint_names: (n,) the moving joints, base to tip.
        joint_types: (n,) "revolute", "continuous" or "prismatic".
        rotations, translations: (n, 3, 3), (n, 3): origin of joint k in the frame of joint
            k-1 (the base link's frame for k = 0), fixed joints folded in.
        axes: (n, 3) unit joint axes in the joint's frame.
        masses: (n,) lumped body masses [kg].
        coms: (n, 3) centres of mass in the joint's frame [m].
        inertias: (n, 3, 3) inertias about the centre of mass, in the joint's frame [kg m^2].
        tip_rotation, tip_translation: the tip link's frame in the last joint's frame.
        lower, upper: (n,) position limits [rad or m], -inf/inf where the URDF has none.
        link_names: (n,) the child link of each moving joint.
    """

    source: str
    base: str
    tip: str
    joint_names: tuple
    joint_types: tuple
    rotations: np.ndarray
    translations: np.ndarray
    axes: np.ndarray
    masses: np.ndarray
    coms: np.ndarray
    inertias: np.ndarray
    tip_rotation: np.ndarray
    tip_translation: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    link_names: tuple

    @property
    def n_dof(self) -> int:
        return len(self.joint_names)


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def load_chain(path: str | os.PathLike, base: str | None, tip: str | None,
               field: str) -> Chain:
    """The chain from ``base`` to ``tip`` of the URDF at ``path`` (see the module docstring).
    ``base`` defaults to the root link, ``tip`` to the one end of the chain below the base.
    Errors are :class:`RobotError` naming ``field`` and the URDF element."""
    info = regular_file(path, field)
    return _load_chain(str(Path(path).resolve()), str(path), info.st_mtime_ns, base, tip,
                       field)


@functools.lru_cache(maxsize=32)
# Overflow is quiet here: finite numbers that overflow once folded or lumped are refused by
# _check_finite, and NumPy's RuntimeWarnings would be raw library output on stderr.
@np.errstate(over="ignore", invalid="ignore")
def _load_chain(path: str, shown: str, mtime: int, base, tip, field: str) -> Chain:
    del mtime  # part of the cache key only: an edited file is read again
    robot = read_urdf(path, shown, field)
    where = f"{field} ({Path(shown).name})"
    joints = {}
    parent_of = {}
    for joint in robot.joints:
        if joint.child in parent_of:
            raise RobotError(
                f"{where}: link {joint.child!r} is the child of both joint "
                f"{parent_of[joint.child].name!r} and joint {joint.name!r}; armsync models a "
                "tree (a closed loop is not a URDF kinematic tree)")
        parent_of[joint.child] = joint
        joints[joint.name] = joint
    links = {link.name: link for link in robot.links}
    for joint in robot.joints:
        for end in (joint.parent, joint.child):
            if end not in links:
                raise RobotError(f"{where}: joint {joint.name!r} names link {end!r}, which "
                                 "the file does not define")
    roots = [name for name in links if name not in parent_of]
    if base is None:
        if len(roots) != 1:
            raise RobotError(f"{where}: {len(roots)} root links ({', '.join(roots)}); "
                             f"set {field}.base")
        base = roots[0]
    for key, name in (("base", base), ("tip", tip)):
        if name is not None and name not in links:
            raise RobotError(f"{field}.{key} = {name!r}: no such link in {Path(path).name}; "
                             f"links: {', '.join(sorted(links))}")
    children = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint)
    if tip is None:
        tip = _default_tip(base, children, where, field)
    path_joints = _path(base, tip, parent_of, where, field)
    moving = [j for j in path_joints if j.type in MOVING_TYPES]
    for joint in path_joints:
        _check_joint(joint, where)
    if not moving:
        raise RobotError(f"{where}: no revolute, continuous or prismatic joint between "
                         f"{base!r} and {tip!r}")
    if len(moving) > MAX_DOF:
        raise RobotError(f"{where}: the chain from {base!r} to {tip!r} has {len(moving)} "
                         f"moving joints; armsync models arms of at most {MAX_DOF} joints "
                         "(MAX_DOF; the closed loop's cost grows as the square of the number "
                         "of joints)")
    _check_off_chain(base, tip, path_joints, children, where)

    # Origins: fold fixed joints into the next moving joint (and the tip's transform).
    rotations, translations, axes, types, lower, upper = [], [], [], [], [], []
    pending = np.eye(4)
    for joint in path_joints:
        pending = pending @ _origin(joint)
        if joint.type in MOVING_TYPES:
            rotations.append(pending[:3, :3])
            translations.append(pending[:3, 3])
            axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0, 0], float)
            if not np.any(axis != 0):
                raise RobotError(f"{where}: joint {joint.name!r} has axis {axis.tolist()}; "
                                 "expected a non-zero vector")
            # Scaled to its largest entry first: the norm of [1e200, 1e200, 0] overflows.
            axis = axis / np.max(np.abs(axis))
            axes.append(axis / np.linalg.norm(axis))
            types.append(joint.type)
            lo, hi = _limits(joint, where)
            lower.append(lo)
            upper.append(hi)
            pending = np.eye(4)
    tip_transform = pending

    # Bodies: each moving joint's child with everything rigidly attached to it.
    masses, coms, inertias = [], [], []
    chain_links = {j.child for j in path_joints}
    for k, joint in enumerate(moving):
        bodies = _rigid_subtree(joint.child, children, links, chain_links, moving, k)
        mass, com, inertia = _lump(bodies, joint.child, where)
        masses.append(mass)
        coms.append(com)
        inertias.append(inertia)
    chain = Chain(source=path, base=base, tip=tip,
                  joint_names=tuple(j.name for j in moving), joint_types=tuple(types),
                  rotations=np.array(rotations), translations=np.array(translations),
                  axes=np.array(axes), masses=np.array(masses), coms=np.array(coms),
                  inertias=np.array(inertias), tip_rotation=tip_transform[:3, :3],
                  tip_translation=tip_transform[:3, 3], lower=np.array(lower),
                  upper=np.array(upper), link_names=tuple(j.child for j in moving))
    _check_finite(chain, where)
    return chain


def _check_finite(chain, where):
    """Every number of the chain finite: the file's numbers are (urdf_file), but folding
    fixed joints and lumping bodies multiplies and adds them, which may overflow."""
    for k, name in enumerate(chain.joint_names):
        if not (np.all(np.isfinite(chain.rotations[k]))
                and np.all(np.isfinite(chain.translations[k]))):
            raise RobotError(f"{where}: joint {name!r} has an origin that is not finite once "
                             "the fixed joints before it are folded in (numbers too large)")
        if not (np.isfinite(chain.masses[k]) and np.all(np.isfinite(chain.coms[k]))
                and np.all(np.isfinite(chain.inertias[k]))):
            raise RobotError(f"{where}: the body joint {name!r} moves (link "
                             f"{chain.link_names[k]!r} and the links fixed to it) has a mass, "
                             "centre of mass or inertia that is not finite once lumped "
                             "(numbers too large)")
    if not (np.all(np.isfinite(chain.tip_rotation))
            and np.all(np.isfinite(chain.tip_translation))):
        raise RobotError(f"{where}: the tip link {chain.tip!r} has a frame that is not finite "
                         "once the fixed joints to it are folded in (numbers too large)")


def _default_tip(base, children, where, field):
    """The end of the chain below ``base``: the child link of the last moving joint (the
    moving joints below the base must form one chain), then on along fixed joints to the
    one leaf of the links fixed to it (a flange, a tool frame). Where those links end in
    several leaves (a flange and a camera frame), which one is the tool is ambiguous: refused,
    naming the candidates."""
    last, stack, ends = None, [base], []
    while stack:
        link = stack.pop()
        moving = [j for j in children.get(link, []) if j.type != "fixed"]
        fixed = [j for j in children.get(link, []) if j.type == "fixed"]
        if len(moving) > 1:
            raise RobotError(f"{where}: link {link!r} has {len(moving)} moving child joints "
                             f"({', '.join(j.name for j in moving)}); set {field}.tip")
        for joint in moving:
            last = joint.child
            ends.append(joint.child)
        stack.extend(j.child for j in moving + fixed)
    # No moving joint: the end of the fixed chain, which load_chain then refuses by name.
    if last is None:
        # No moving joint: the end of the fixed chain, which load_chain then refuses by name.
        tip = base
        while len(children.get(tip, [])) == 1:
            tip = children[tip][0].child
        return tip
    end = ends[-1] if len(ends) == 1 else _deepest(ends, children)
    leaves, stack = [], [end]
    while stack:
        link = stack.pop()
        below = children.get(link, [])
        if not below:
            leaves.append(link)
        stack.extend(j.child for j in below)
    if len(leaves) == 1:
        return leaves[0]
    named = ", ".join(repr(name) for name in [end, *sorted(leaves)])
    raise RobotError(f"{where}: {field}.tip is not set and the links fixed to {end!r} (the "
                     f"last moving link) end in {len(leaves)} leaves, so the tool link is "
                     f"ambiguous; set {field}.tip to one of {named}")


def _deepest(ends, children):
    """Of the moving joints' children, the one with no moving joint below it."""
    for link in ends:
        stack, below = [link], False
        while stack and not below:
            for joint in children.get(stack.pop(), []):
                below = below or joint.type != "fixed"
                stack.append(joint.child)
        if not below:
            return link
    return ends[-1]


def _path(base, tip, parent_of, where, field):
    joints, link = [], tip
    while link != base:
        if link not in parent_of:
            raise RobotError(f"{field}.tip = {tip!r} is not below {field}.base = {base!r} "
                             f"in {where}")
        joint = parent_of[link]
        joints.append(joint)
        link = joint.parent
    return joints[::-1]


def _check_joint(joint, where):
    if joint.type not in (*MOVING_TYPES, "fixed"):
        raise RobotError(f"{where}: joint {joint.name!r} has type {joint.type!r}; armsync "
                         "supports revolute, continuous, prismatic and fixed joints")
    if joint.mimic is not None:
        raise RobotError(f"{where}: joint {joint.name!r} has a <mimic>; armsync models "
                         "independent joints only")


def _check_off_chain(base, tip, path_joints, children, where):
    """No moving joint off the chain below the base: a branch (or joints beyond the tip)
    would move mass the model does not have."""
    on_chain = {j.name for j in path_joints}
    chain_links = [base] + [j.child for j in path_joints]
    seen, stack = set(), list(chain_links)
    while stack:
        link = stack.pop()
        for joint in children.get(link, []):
            if joint.name in on_chain or joint.name in seen:
                continue
            seen.add(joint.name)
            if joint.type != "fixed":
                beyond = "beyond the tip" if link == tip or link not in chain_links else \
                    f"off the chain at link {link!r} (a branch)"
                raise RobotError(f"{where}: joint {joint.name!r} ({joint.type}) moves links "
                                 f"{beyond}; armsync models the serial chain from the base "
                                 "to the tip only (choose another tip, or fix that joint)")
            stack.append(joint.child)


def _origin(joint) -> np.ndarray:
    origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, float)
    return origin


def _limits(joint, where):
    """(lower, upper) of a moving joint: -inf, inf for a continuous joint and for a revolute
    one without position limits (a side left out is unbounded); a prismatic joint must give
    both (URDF requires them, and a travel armsync chose would be a guess, while the design's
    joint box needs one)."""
    if joint.type == "continuous":
        return -np.inf, np.inf
    lo = hi = None
    if joint.limit is not None:
        lo, hi = joint.limit.lower, joint.limit.upper
    # lower = upper = 0 is URDF's reading of a <limit> that gives only effort and velocity:
    # taken as "no position limits" (a joint locked at 0 would be a fixed joint).
    unlimited = lo is not None and hi is not None and float(lo) == float(hi) == 0.0
    if joint.type == "prismatic" and (lo is None or hi is None or unlimited):
        given = "no <limit>" if joint.limit is None else \
            "no lower limit" if lo is None and hi is not None else \
            "no upper limit" if hi is None and lo is not None else "no position limits"
        raise RobotError(f"{where}: prismatic joint {joint.name!r} has {given}; expected "
                         "<limit lower=... upper=...> [m] (URDF requires both for a "
                         "prismatic joint)")
    if unlimited:
        return -np.inf, np.inf
    lo = -np.inf if lo is None else float(lo)
    hi = np.inf if hi is None else float(hi)
    if not lo < hi:
        raise RobotError(f"{where}: joint {joint.name!r} has <limit lower={lo:g} "
                         f"upper={hi:g}>; expected lower < upper")
    return lo, hi


def _rigid_subtree(link, children, links, chain_links, moving, k):
    """(link, transform in the frame of moving joint k) of the body moved by joint k: its
    child and every link reached from it through fixed joints (not the next moving joint)."""
    bodies, stack = [], [(link, np.eye(4))]
    next_joint = moving[k + 1].name if k + 1 < len(moving) else None
    while stack:
        name, pose = stack.pop()
        bodies.append((links[name], pose))
        for joint in children.get(name, []):
            if joint.name == next_joint or joint.type != "fixed":
                continue
            stack.append((joint.child, pose @ _origin(joint)))
    return bodies


def _lump(bodies, child, where):
    """Mass, centre of mass and inertia about it (frame of the joint) of rigid links."""
    parts = []
    for link, pose in bodies:
        inertial = link.inertial
        if inertial is None:
            continue
        mass = inertial.mass
        if mass is None or not np.isfinite(mass) or mass <= 0:
            raise RobotError(f"{where}: link {link.name!r} has <mass value={mass}>; "
                             "expected a finite mass > 0")
        if inertial.inertia is None:
            raise RobotError(f"{where}: link {link.name!r} has an <inertial> without "
                             "<inertia>")
        inertia = np.asarray(inertial.inertia, float)
        _check_inertia(inertia, link.name, where)
        frame = pose @ (np.eye(4) if inertial.origin is None else np.asarray(inertial.origin))
        parts.append((float(mass), frame[:3, 3], frame[:3, :3] @ inertia @ frame[:3, :3].T))
    if not parts:
        raise RobotError(f"{where}: link {child!r} moves but has no <inertial> (nor does any "
                         "link fixed to it); every moving body needs a mass and an inertia")
    mass = sum(p[0] for p in parts)
    com = sum(p[0] * p[1] for p in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in parts:
        d = c - com
        inertia += i + m * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


def _check_inertia(inertia, name, where):
    shown = (f"ixx={inertia[0, 0]:g} iyy={inertia[1, 1]:g} izz={inertia[2, 2]:g} "
             f"ixy={inertia[0, 1]:g} ixz={inertia[0, 2]:g} iyz={inertia[1, 2]:g}")
    if not np.all(np.isfinite(inertia)):
        raise RobotError(f"{where}: link {name!r} has <inertia {shown}>; expected finite values")
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if moments[0] <= 0:
        raise RobotError(f"{where}: link {name!r} has <inertia {shown}> with principal moment "
                         f"{moments[0]:g}; a rigid body's inertia is positive definite")
    if moments[0] + moments[1] < moments[2] * (1 - INERTIA_SLACK):
        raise RobotError(f"{where}: link {name!r} has <inertia {shown}>: principal moments "
                         f"{moments[0]:g} + {moments[1]:g} < {moments[2]:g} break the "
                         "triangle inequality no rigid body can break")
