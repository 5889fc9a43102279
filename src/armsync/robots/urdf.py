"""Serial arms from URDF files: M(q), C(q, dq) dq, g(q), h(q) and J(q) in JAX.

``[robots.NAME] kind = "urdf"``. The chain from ``base`` to ``tip`` (fixed joints folded in,
:mod:`armsync.robots.urdf_chain`) is n moving joints; joint k has a constant origin
(R_o,k, t_o,k) in the frame of joint k-1, a unit axis a_k, and moves the lumped body k
(mass m_k, centre of mass c_k, inertia I_k about it, all in joint k's frame).

Forward kinematics in the world frame, from the base placement (R_b, t_b):

    R_j,k = R_{k-1} R_o,k,    o_k = p_{k-1} + R_{k-1} t_o,k,    z_k = R_j,k a_k
    revolute:  R_k = R_j,k Rot(a_k, q_k),  p_k = o_k
    prismatic: R_k = R_j,k,                p_k = o_k + z_k q_k

The Jacobians of body k's centre of mass c_k^w = p_k + R_k c_k are, for joints j <= k,
Jv_k[:, j] = z_j x (c_k^w - o_j) and Jw_k[:, j] = z_j (revolute), z_j and 0 (prismatic).
Then, with I_k^w = R_k I_k R_k^T and gravity g0 (a vector in the world frame),

    M(q)       = sum_k m_k Jv_k^T Jv_k + Jw_k^T I_k^w Jw_k
    C(q,dq) dq = sum_k m_k Jv_k^T (dJv_k dq) + Jw_k^T (I_k^w dJw_k dq + w_k x I_k^w w_k)
    g(q)       = -sum_k m_k Jv_k^T g0

(Newton-Euler's velocity terms, with w_k = Jw_k dq and dJ dq in closed form). This C dq is the Lagrangian one; the matrix C(q, dq) recovered from it by
:meth:`AbstractArm.coriolis` is the Christoffel one, so Mdot - 2C is skew (Property 3.1).

Task spaces (``task``), of the tool point p = p_n + R_n t_tool:

- ``"position"``: x = p in the world frame (m = 3), J = Jv of the tool point;
- ``"pose"``: x = (p, phi) (m = 6) with phi = log(R_ref^T R_tool), the exponential
  coordinates of the tool's orientation relative to ``orientation_reference`` (a chart of
  SO(3), valid while the rotation from R_ref stays below pi). J = dh/dq exactly:
  dphi = J_r(phi)^{-1} R_tool^T Jw dq (J_r the right Jacobian of SO(3)). The error
  e = phi - phi_d vanishes exactly when R_tool = R_d; for angles well below pi it is the
  rotation vector of R_d^T R_tool to first order. See docs/robots.md.
- ``"planar"``: x = (p_x, p_y) for an arm whose revolute axes are all along the world z
  axis (checked); the paper's Section 5 arm written as a URDF.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync.errors import RobotError
from armsync.robots.base import AbstractArm, register_robot
from armsync.robots.urdf_chain import load_chain, rpy_matrix
from armsync.validate import no_unknown, real, vector

TASKS = {"position": 3, "pose": 6, "planar": 2}
STANDARD_GRAVITY = (0.0, 0.0, -9.81)  # m/s^2, URDF's convention: z up
SHIPPED = ("paper-2link", "paper-2link-b", "ur5", "panda")
# |axis . z| below 1 - this is not "along z" for the planar task (URDF files give axes to a
# few digits).
PLANAR_AXIS_TOLERANCE = 1e-9
# Below this rotation angle [rad] the SO(3) log and its Jacobian use their Taylor series
# (the closed forms divide by sin(theta) and theta^2).
SMALL_ANGLE = 1e-4
# Within this of pi [rad] the rotation vector's axis is lost in round-off (the skew part
# vanishes): the chart's edge, where the "pose" task coordinates are NaN, so that a run
# there stops as non-finite instead of going on with a wrong orientation.
CHART_EDGE = 1e-6


def shipped_urdf(name: str) -> Path:
    """The file of an arm shipped with armsync (``model = NAME``)."""
    return Path(__file__).parent / "data" / f"{name}.urdf"


def joint_names(table, field: str) -> tuple:
    """The moving joints' names of the chain a ``[robots.NAME]`` table of kind "urdf"
    describes (the file is parsed once and cached)."""
    path = shipped_urdf(table["model"]) if "model" in table else Path(table["path"])
    return load_chain(path, table.get("base"), table.get("tip"), field).joint_names


@register_robot
class UrdfArm(AbstractArm):
    """A serial arm read from a URDF file (see the module docstring for the equations).

    Every array has a leading agent axis when N arms are stacked (:func:`stack_arms`):
    arms with the same number of joints and task stack, whatever their URDF.
    """

    rotations: jnp.ndarray        # (n, 3, 3) joint origins, fixed joints folded in
    translations: jnp.ndarray     # (n, 3)
    axes: jnp.ndarray             # (n, 3) unit axes in the joint frames
    prismatic: jnp.ndarray        # (n,) 1.0 for a prismatic joint, 0.0 for a revolute one
    masses: jnp.ndarray           # (n,) [kg]
    coms: jnp.ndarray             # (n, 3) [m] in the joint frames
    inertias: jnp.ndarray         # (n, 3, 3) [kg m^2] about the centre of mass
    tool_rotation: jnp.ndarray    # (3, 3) the tool frame in the last joint's frame
    tool_translation: jnp.ndarray  # (3,)
    base_rotation: jnp.ndarray    # (3, 3) the base link in the world frame
    base_translation: jnp.ndarray  # (3,)
    gravity: jnp.ndarray          # (3,) g0 in the world frame [m/s^2]
    lower: jnp.ndarray            # (n,) joint limits (-inf/inf where none)
    upper: jnp.ndarray
    reference: jnp.ndarray        # (3, 3) R_ref of the "pose" task
    task: str = eqx.field(static=True, default="position")

    kind: ClassVar[str] = "urdf"
    TABLE_KEYS: ClassVar[frozenset] = frozenset(
        {"path", "model", "base", "tip", "tool", "task", "gravity", "base_xyz", "base_rpy",
         "orientation_reference", "mass_scale"})

    # --- construction ----------------------------------------------------------------
    @classmethod
    def from_table(cls, table: Mapping, field: str) -> UrdfArm:
        """``[robots.NAME]`` with ``path`` (the URDF, relative to the scenario file) or
        ``model`` (a shipped arm: paper-2link, paper-2link-b, ur5, panda); optional ``base``,
        ``tip`` (link names), ``tool`` ([x, y, z] on the tip link), ``task``, ``gravity``
        ([x, y, z] in the world frame), ``base_xyz``/``base_rpy`` (the base's placement) and
        ``orientation_reference`` (roll, pitch, yaw of R_ref for ``task = "pose"``) and
        ``mass_scale`` (every body's mass and inertia times this: a controller's model that
        over- or underestimates the arm, in ``[control.model.NAME]``)."""
        no_unknown(table, field, cls.TABLE_KEYS, error=RobotError)
        if ("path" in table) == ("model" in table):
            raise RobotError(f"{field}: give exactly one of path (a URDF file) or model "
                             f"(one of {', '.join(SHIPPED)})")
        if "model" in table:
            if table["model"] not in SHIPPED:
                raise RobotError(f"{field}.model = {table['model']!r}: expected one of "
                                 f"{', '.join(SHIPPED)}")
            path = shipped_urdf(table["model"])
        else:
            if not isinstance(table["path"], str):
                raise RobotError(f"{field}.path = {table['path']!r}: expected a file name")
            path = Path(table["path"])
        for key in ("base", "tip"):
            if key in table and not isinstance(table[key], str):
                raise RobotError(f"{field}.{key} = {table[key]!r}: expected a link name")
        return cls.from_file(
            path, base=table.get("base"), tip=table.get("tip"),
            tool=table.get("tool", (0.0, 0.0, 0.0)), task=table.get("task", "position"),
            gravity=table.get("gravity", STANDARD_GRAVITY),
            base_xyz=table.get("base_xyz", (0.0, 0.0, 0.0)),
            base_rpy=table.get("base_rpy", (0.0, 0.0, 0.0)),
            orientation_reference=table.get("orientation_reference", (0.0, 0.0, 0.0)),
            mass_scale=table.get("mass_scale", 1.0), field=field)

    @classmethod
    def from_file(cls, path, *, base=None, tip=None, tool=(0.0, 0.0, 0.0), task="position",
                  gravity=STANDARD_GRAVITY, base_xyz=(0.0, 0.0, 0.0), base_rpy=(0.0, 0.0, 0.0),
                  orientation_reference=(0.0, 0.0, 0.0), mass_scale=1.0,
                  field="robot") -> UrdfArm:
        """Read and check the URDF at ``path`` (see :meth:`from_table` for the options)."""
        if task not in TASKS:
            raise RobotError(f"{field}.task = {task!r}: expected one of {', '.join(TASKS)}")
        tool = vector(tool, f"{field}.tool", 3, error=RobotError, what="x, y, z")
        gravity = vector(gravity, f"{field}.gravity", 3, error=RobotError, what="x, y, z")
        base_xyz = vector(base_xyz, f"{field}.base_xyz", 3, error=RobotError, what="x, y, z")
        base_rpy = vector(base_rpy, f"{field}.base_rpy", 3, error=RobotError,
                          what="roll, pitch, yaw")
        reference = vector(orientation_reference, f"{field}.orientation_reference", 3,
                           error=RobotError, what="roll, pitch, yaw")
        scale = real(mass_scale, f"{field}.mass_scale", error=RobotError, gt=0)
        chain = load_chain(path, base, tip, field)
        n = chain.n_dof
        if n < TASKS[task]:
            raise RobotError(f"{field}: a {n}-joint chain cannot move in the "
                             f"{TASKS[task]}-dimensional task {task!r}")
        base_rotation = rpy_matrix(base_rpy)
        arm = cls(
            rotations=jnp.asarray(chain.rotations), translations=jnp.asarray(chain.translations),
            axes=jnp.asarray(chain.axes),
            prismatic=jnp.asarray([t == "prismatic" for t in chain.joint_types], float),
            masses=jnp.asarray(scale * chain.masses), coms=jnp.asarray(chain.coms),
            inertias=jnp.asarray(scale * chain.inertias),
            tool_rotation=jnp.asarray(chain.tip_rotation),
            tool_translation=jnp.asarray(chain.tip_translation + chain.tip_rotation @ tool),
            base_rotation=jnp.asarray(base_rotation), base_translation=jnp.asarray(base_xyz),
            gravity=jnp.asarray(gravity), lower=jnp.asarray(chain.lower),
            upper=jnp.asarray(chain.upper), reference=jnp.asarray(rpy_matrix(reference)),
            task=task)
        if task == "planar":
            arm._check_planar(chain, field)
        return arm

    def _check_planar(self, chain, field):
        axes = self.base_rotation @ self._frames(jnp.zeros(self.n_dof))[0].T
        for k in range(self.n_dof):
            along = abs(float(axes[2, k]))
            revolute = chain.joint_types[k] != "prismatic"
            if (revolute and along < 1 - PLANAR_AXIS_TOLERANCE) or \
                    (not revolute and along > PLANAR_AXIS_TOLERANCE):
                raise RobotError(
                    f"{field}.task = 'planar': joint {chain.joint_names[k]!r} has the world "
                    f"axis {np.round(np.asarray(axes[:, k]), 6).tolist()}; the planar task "
                    "needs every revolute axis along z and every prismatic axis in the x-y "
                    "plane")

    def describe(self) -> str:
        return f"a {self.n_dof}-joint URDF arm with task {self.task!r}"

    # --- sizes -------------------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return self.masses.shape[-1]

    @property
    def task_dim(self) -> int:
        return TASKS[self.task]

    @property
    def task_name(self) -> str:
        return self.task

    def task_units(self) -> tuple[str, ...]:
        """Per task coordinate: "m" for the tool point's (x, y, z) or (x, y), "rad" for
        the three exponential coordinates phi of the ``"pose"`` task."""
        return ("m",) * 3 + ("rad",) * 3 if self.task == "pose" else ("m",) * TASKS[self.task]

    def prismatic_joints(self):
        """(n,) (or (N, n) stacked) 1.0 for a URDF ``prismatic`` joint [m], 0.0 for a
        ``revolute`` or ``continuous`` one [rad]."""
        return self.prismatic

    def joint_box(self):
        """(lower, upper) per joint for searches over the joint space: the URDF limits, and
        [-pi, pi) for a revolute joint without limits."""
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        return lo, hi

    def reach(self):
        """An upper bound on the distance of the tool point from the base origin [m]
        (the sum of the origin offsets; prismatic travel added)."""
        travel = jnp.where(self.prismatic > 0, jnp.maximum(jnp.abs(self.lower),
                                                           jnp.abs(self.upper)), 0.0)
        return (jnp.sum(jnp.linalg.norm(self.translations, axis=-1), axis=-1)
                + jnp.linalg.norm(self.tool_translation, axis=-1) + jnp.sum(travel, axis=-1))

    # --- one arm (arrays) ---------------------------------------------------------------
    # Small products are broadcasts and sums (_mm, _mv), not matmul or einsum: on the CPU,
    # XLA fuses them with their neighbours, and the right-hand side of six 7-joint arms
    # costs about 40 % less than with dot kernels (docs/robots.md, "Speed").
    def _frames(self, q):
        """(z, o, R, p) in the base frame: (n, 3) joint axes and origins, (n, 3, 3) and
        (n, 3) the bodies' frames, one arm. The local transforms (origin times joint
        motion) of all joints are built at once; then R_k = R_{k-1} A_k, p_k = p_{k-1} +
        R_{k-1} t_k."""
        slide = self.prismatic * q
        local_rot = _mm(self.rotations, _axis_rotations(self.axes, (1.0 - self.prismatic) * q))
        local_pos = self.translations + _mv(self.rotations, self.axes) * slide[:, None]
        rot, pos = local_rot[0], local_pos[0]
        rots, points = [rot], [pos]
        for k in range(1, self.n_dof):
            pos = pos + _mv(rot, local_pos[k])
            rot = _mm(rot, local_rot[k])
            rots.append(rot)
            points.append(pos)
        rots, pos = jnp.stack(rots), jnp.stack(points)
        z = _mv(rots, self.axes)
        return z, pos - z * slide[:, None], rots, pos

    def _bodies(self, q):
        """(frames, centres of mass (n, 3), Jv (n, 3, n), Jw (n, 3, n)), base frame: body
        k's Jacobians have zero columns for the joints after k."""
        z, o, rots, pos = self._frames(q)
        coms = pos + _mv(rots, self.coms)
        n = self.n_dof
        rev = 1.0 - self.prismatic
        cross = jnp.cross(z[None, :, :], coms[:, None, :] - o[None, :, :])       # (k, j, 3)
        below = (jnp.arange(n)[None, :] <= jnp.arange(n)[:, None]).astype(q.dtype)
        cols = (rev[None, :, None] * cross + self.prismatic[None, :, None] * z[None]) \
            * below[:, :, None]
        jv = jnp.swapaxes(cols, 1, 2)
        jw = jnp.swapaxes(rev[None, :, None] * z[None] * below[:, :, None], 1, 2)
        return (z, o, rots, pos), coms, jv, jw

    def _tool(self, frames):
        """(p, R, Jv, Jw) of the tool point in the base frame."""
        z, o, rots, pos = frames
        tool = pos[-1] + _mv(rots[-1], self.tool_translation)
        rev = 1.0 - self.prismatic
        jv = (rev[:, None] * jnp.cross(z, tool[None, :] - o) + self.prismatic[:, None] * z).T
        return tool, _mm(rots[-1], self.tool_rotation), jv, (rev[:, None] * z).T

    def _task(self, frames):
        """(x, J) in the world frame."""
        tool, tool_rot, jv, jw = self._tool(frames)
        x = _mv(self.base_rotation, tool) + self.base_translation
        jac = jnp.sum(self.base_rotation[:, :, None] * jv[None, :, :], axis=1)
        if self.task == "position":
            return x, jac
        if self.task == "planar":
            return x[:2], jac[:2]
        phi = so3_log(self.reference.T @ self.base_rotation @ tool_rot)
        # dphi = J_r(phi)^{-1} R_tool^T w, w and R_tool in the same (base) frame.
        jphi = right_jacobian_inverse(phi) @ (tool_rot.T @ jw)
        return jnp.concatenate([x, phi]), jnp.concatenate([jac, jphi])

    def _inertia_world(self, rots):
        """I_k^w = R_k I_k R_k^T, (n, 3, 3)."""
        return _mm(_mm(rots, self.inertias), jnp.swapaxes(rots, -1, -2))

    def _mass(self, jv, jw, inertia_w):
        """M = sum_k m_k Jv_k^T Jv_k + Jw_k^T I_k^w Jw_k."""
        linear = jnp.sum(self.masses[:, None, None, None] * jv[:, :, :, None]
                         * jv[:, :, None, :], axis=(0, 1))
        iw_jw = jnp.sum(inertia_w[:, :, :, None] * jw[:, None, :, :], axis=2)   # (k, 3, n)
        return linear + jnp.sum(jw[:, :, :, None] * iw_jw[:, :, None, :], axis=(0, 1))

    def _gravity(self, jv):
        """g = -sum_k m_k Jv_k^T g0, g0 in the base frame."""
        g0 = _mv(self.base_rotation.T, self.gravity)
        return -jnp.sum(self.masses[:, None, None] * jv * g0[None, :, None], axis=(0, 1))

    def _jacobian_rates(self, frames, coms, jv, dq):
        """(dJv_k dq, dJw_k dq, w_k) of every body, (n, 3) each, in closed form: column j
        of Jv_k is r_j z_j x (c_k - o_j) + (1 - r_j) z_j with z_j and o_j fixed in body
        j - 1, so z_j' = w_{j-1} x z_j and
        d/dt column = r_j (z_j' x (c_k - o_j) + z_j x (c_k' - o_j')) + (1 - r_j) z_j';
        the columns of Jw_k are r_j z_j."""
        z, o, _, _ = frames
        n = self.n_dof
        rev = 1.0 - self.prismatic
        spin = (rev * dq)[:, None] * z                                 # r_j dq_j z_j
        before = (jnp.arange(n)[None, :] < jnp.arange(n)[:, None]).astype(dq.dtype)
        upto = (jnp.arange(n)[None, :] <= jnp.arange(n)[:, None]).astype(dq.dtype)
        w_before = jnp.sum(before[:, :, None] * spin[None], axis=1)    # w_{j-1}
        z_rate = jnp.cross(w_before, z)
        # o_j' = sum_{i < j} dq_i (r_i z_i x (o_j - o_i) + (1 - r_i) z_i)
        lever = jnp.cross(z[None, :, :], o[:, None, :] - o[None, :, :])  # (j, i, 3)
        o_rate = jnp.sum(before[:, :, None] * dq[None, :, None]
                         * (rev[None, :, None] * lever + self.prismatic[None, :, None]
                            * z[None]), axis=1)
        c_rate = jnp.sum(jv * dq, axis=-1)                             # (k, 3)
        term = (rev[None, :, None] * (jnp.cross(z_rate[None], coms[:, None] - o[None])
                                      + jnp.cross(z[None], c_rate[:, None] - o_rate[None]))
                + self.prismatic[None, :, None] * z_rate[None])        # (k, j, 3)
        dv = jnp.sum(upto[:, :, None] * dq[None, :, None] * term, axis=1)
        dw = jnp.sum(upto[:, :, None] * (rev * dq)[None, :, None] * z_rate[None], axis=1)
        w = jnp.sum(upto[:, :, None] * spin[None], axis=1)
        return dv, dw, w

    def full_dynamics(self, q, dq):
        """(x, J, M, C dq, g) of one arm in one pass. M and g from the bodies' Jacobians;
        C dq = sum_k m_k Jv_k^T dJv_k dq + Jw_k^T (I_k^w dJw_k dq + w_k x I_k^w w_k)
        (module docstring), dJ dq in closed form (:meth:`_jacobian_rates`)."""
        frames, coms, jv, jw = self._bodies(q)
        dv, dw, w = self._jacobian_rates(frames, coms, jv, dq)
        inertia_w = self._inertia_world(frames[2])
        angular = _mv(inertia_w, dw) + jnp.cross(w, _mv(inertia_w, w))
        cdq = (jnp.sum(self.masses[:, None, None] * jv * dv[:, :, None], axis=(0, 1))
               + jnp.sum(jw * angular[:, :, None], axis=(0, 1)))
        x, jac = self._task(frames)
        return x, jac, self._mass(jv, jw, inertia_w), cdq, self._gravity(jv)

    def task_map(self, q):
        """(x, J) of one arm: x = h(q) (m,), J = dh/dq (m, n)."""
        return self._task(self._frames(q))

    def mass_matrix(self, q):
        """M(q) (n, n) [kg m^2]."""
        frames, _, jv, jw = self._bodies(q)
        return self._mass(jv, jw, self._inertia_world(frames[2]))

    def coriolis_force(self, q, dq):
        """C(q, dq) dq (n,) [N m] (Newton-Euler's velocity terms, :meth:`full_dynamics`)."""
        return self.full_dynamics(q, dq)[3]

    def gravity_torque(self, q):
        """g(q) = dU/dq (n,) [N m], U = -sum_k m_k g0 . c_k."""
        return self._gravity(self._bodies(q)[2])

    def potential_energy(self, q):
        """U(q) = -sum_k m_k g0 . c_k [J] (zero at the base origin's height)."""
        coms = self._bodies(q)[1]
        return -jnp.sum(self.masses * (coms @ _mv(self.base_rotation.T, self.gravity)))

    def joint_positions(self, q):
        """(n + 2, 3) points of a stick figure of one arm [m], world frame: the base, every
        moving joint's origin and the tool point."""
        frames = self._frames(q)
        points = jnp.concatenate([jnp.zeros((1, 3)), frames[1], self._tool(frames)[0][None]])
        return points @ self.base_rotation.T + self.base_translation

    def tool_pose(self, q):
        """(p, R) of the tool frame of one arm in the world frame."""
        tool, rot, _, _ = self._tool(self._frames(q))
        return self.base_rotation @ tool + self.base_translation, self.base_rotation @ rot

    def position(self, q):
        return self.task_map(q)[0]

    def jacobian(self, q):
        return self.task_map(q)[1]

    def dynamics(self, q, dq):
        return self.full_dynamics(q, dq)[:4]

    def kinetic_energy(self, q, dq):
        return 0.5 * dq @ self.mass_matrix(q) @ dq

    # --- rows (the engine's layout): the one-arm functions vmapped over agents -----------
    def kinematics_rows(self, q, unit=None):
        x, jac = _per_agent(self, lambda arm, qa: arm.task_map(qa), q)
        return _rows_vector(x), _rows_matrix(jac)

    def dynamics_rows(self, q, dq, unit=None):
        x, jac, mass, cdq = _per_agent(
            self, lambda arm, qa, dqa: arm.full_dynamics(qa, dqa)[:4], q, dq)
        return _rows_vector(x), _rows_matrix(jac), _rows_matrix(mass), _rows_vector(cdq)

    def gravity_rows(self, q, unit=None):
        return _rows_vector(_per_agent(self, lambda arm, qa: arm.gravity_torque(qa), q))


def _per_agent(arm: UrdfArm, fn, *rows):
    """``fn(one_arm, q, ...)`` over the broadcast shape of the rows and the arm's agent axis
    (vmapped over the flattened shape), from rows (lists of n arrays)."""
    stacked = [jnp.stack(jnp.broadcast_arrays(*r), axis=-1) for r in rows]
    arm_shape = arm.masses.shape[:-1]
    shape = jnp.broadcast_shapes(arm_shape, *(s.shape[:-1] for s in stacked))
    if not shape:
        return fn(arm, *stacked)
    size = math.prod(shape)

    def flat_leaf(leaf):
        core = leaf.shape[len(arm_shape):]
        return jnp.broadcast_to(leaf, shape + core).reshape((size,) + core)

    arms = jax.tree_util.tree_map(flat_leaf, arm)
    flat = [jnp.broadcast_to(s, shape + s.shape[-1:]).reshape(size, -1) for s in stacked]
    out = jax.vmap(fn)(arms, *flat)
    return jax.tree_util.tree_map(lambda a: a.reshape(shape + a.shape[1:]), out)


def _rows_vector(v):
    return [v[..., i] for i in range(v.shape[-1])]


def _rows_matrix(a):
    return [[a[..., i, j] for j in range(a.shape[-1])] for i in range(a.shape[-2])]


def _mm(a, b):
    """a @ b for (..., 3, 3) matrices, as a broadcast and a sum."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def _mv(a, v):
    """a @ v for (..., 3, 3) and (..., 3)."""
    return jnp.sum(a * v[..., None, :], axis=-1)


def _skew(v):
    zero = jnp.zeros_like(v[0])
    return jnp.array([[zero, -v[2], v[1]], [v[2], zero, -v[0]], [-v[1], v[0], zero]])


def _axis_rotations(axes, angles):
    """Rot(a_k, theta_k) = cos I + sin [a_k]x + (1 - cos) a_k a_k^T for (n, 3) unit axes."""
    c, s = jnp.cos(angles)[:, None, None], jnp.sin(angles)[:, None, None]
    zero = jnp.zeros_like(axes[:, 0])
    skew = jnp.stack([jnp.stack([zero, -axes[:, 2], axes[:, 1]], -1),
                      jnp.stack([axes[:, 2], zero, -axes[:, 0]], -1),
                      jnp.stack([-axes[:, 1], axes[:, 0], zero], -1)], 1)
    return c * jnp.eye(3) + s * skew + (1.0 - c) * axes[:, :, None] * axes[:, None, :]


def so3_log(rot):
    """phi with Exp(phi) = rot, |phi| <= pi: the axis from the skew part and the angle from
    atan2 (accurate at small and large angles alike); Taylor below SMALL_ANGLE. Smooth (and
    differentiable) except at |phi| = pi, the edge of the chart, where it is NaN (within
    CHART_EDGE)."""
    skew = jnp.stack([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    sin2 = jnp.sqrt(jnp.sum(skew**2) + 1e-300)            # 2 sin(theta)
    cos2 = jnp.trace(rot) - 1.0                           # 2 cos(theta)
    theta = jnp.arctan2(sin2, cos2)
    small = theta < SMALL_ANGLE
    scale = jnp.where(small, 0.5 + theta**2 / 12.0, theta / jnp.where(small, 1.0, sin2))
    return jnp.where(theta > jnp.pi - CHART_EDGE, jnp.nan, scale * skew)


def right_jacobian_inverse(phi):
    """J_r(phi)^{-1} = I + [phi]x / 2 + (1/theta^2 - (1 + cos theta)/(2 theta sin theta))
    [phi]x^2, so that dphi/dt = J_r^{-1}(phi) w_body for R = R_ref Exp(phi)."""
    theta2 = jnp.sum(phi**2)
    theta = jnp.sqrt(theta2 + 1e-300)
    small = theta < SMALL_ANGLE
    safe = jnp.where(small, 1.0, theta)
    coef = jnp.where(small, 1.0 / 12.0 + theta2 / 720.0,
                     1.0 / safe**2 - (1.0 + jnp.cos(safe)) / (2.0 * safe * jnp.sin(safe)))
    k = _skew(phi)
    return jnp.eye(3) + 0.5 * k + coef * (k @ k)
