"""The robot-model interface, its registry and stacking of heterogeneous agents.

A robot model is an equinox Module that subclasses :class:`AbstractArm` (the way a diffrax
solver subclasses ``AbstractSolver``) and is registered under its TOML ``kind`` with
:func:`register_robot`. Its small abstract surface is what the engine evaluates on its fast
row layout: the task map x = h(q) with its Jacobian J(q) (eq. (3)), and the plant terms
M(q) and C(q, dq) dq of M q'' + C q' = tau - g (eq. (1), gravity compensated exactly, so g
never enters the closed loop). Everything else, one-arm matrices, kinetic energy and
stacking, is a default method built from those rows.

Rows: ``q`` is a list of n arrays, joint a of every agent (shape (N,) for a network, () for
one arm); results are lists in the same layout: ``x`` a list of m arrays, ``J`` m lists of n
arrays, ``M`` n lists of n. The arm's array fields broadcast against them: scalars (or
(n,)-vectors indexed by joint) for one arm, a leading agent axis of length N for stacked
arms. Written entry by entry so that, over N agents, the closed loop compiles to a few
elementwise kernels on agent-long arrays (docs/architecture.md, "The hot path").
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from armsync.errors import RobotError
from armsync.registry import register_kind

__all__ = ["MAX_DOF", "ROBOT_KINDS", "AbstractArm", "register_robot", "robot_from_table",
           "stack_arms", "unstack_arm"]

# The most joints an arm may have. The engine's row layout writes M, J and C dq entry by
# entry (n^2 kernels), so the cost of loading a scenario (the initial Jacobian check) and of
# compiling its loop grows as n^2: measured `armsync show` of one planar arm, 2-core x86_64,
# 3.5 s of it importing: 100 joints 4.1 s, 200 joints 5.4 s, 2,000 joints 84 s; a URDF chain
# of 1,000 joints 25 s. Built arms have at most a few dozen joints (the Panda 7).
MAX_DOF = 100


class AbstractArm(eqx.Module):
    """One robot model, or N agents of one model stacked (every array field then has a
    leading agent axis; see :func:`stack_arms`).

    Subclasses set the class attribute ``kind`` (the TOML ``[robots.NAME] kind``) and
    implement ``n_dof``, ``task_dim``, :meth:`kinematics_rows`, :meth:`dynamics_rows`,
    :meth:`from_table` and :meth:`describe`. Optional hooks, ``None`` when a model has no
    closed form: :meth:`reach`, :meth:`inverse_kinematics`.
    """

    kind: ClassVar[str]
    # True when M(q) and the singular values of J(q) do not depend on q_1 (the chain turns
    # as a whole about a base axis that is also a task axis, as for a planar arm): the design
    # layer's joint-space bounds then search over q_2..q_n only.
    FIRST_JOINT_SYMMETRY: ClassVar[bool] = False

    # --- the abstract surface ----------------------------------------------------------
    @property
    @abc.abstractmethod
    def n_dof(self) -> int:
        """Number of joints n (static)."""

    @property
    @abc.abstractmethod
    def task_dim(self) -> int:
        """Task-space dimension m (static)."""

    @abc.abstractmethod
    def kinematics_rows(self, q, unit=None):
        """(x, J) on rows: x = h(q) (m arrays), J = dh/dq (m lists of n arrays). ``unit``
        (see :func:`armsync._fastmath.materialize`) may be ignored by models that have no
        use for it."""

    @abc.abstractmethod
    def dynamics_rows(self, q, dq, unit=None):
        """(x, J, M, C dq) on rows; M symmetric positive definite, and C the matrix of a
        Christoffel-consistent factorisation, so that Mdot - 2C is skew (Property 3.1 of the
        paper), and :meth:`coriolis` recovers C from C dq."""

    @classmethod
    @abc.abstractmethod
    def from_table(cls, table: Mapping, field: str) -> AbstractArm:
        """Build and validate one arm from its TOML table (without ``kind``); errors are
        :class:`armsync.errors.RobotError` naming ``field`` and the key."""

    @abc.abstractmethod
    def describe(self) -> str:
        """A short phrase for messages, e.g. "a 2-link arm with task 'position'"."""

    # --- optional hooks -----------------------------------------------------------------
    def gravity_rows(self, q, unit=None):
        """g(q) = dU/dq on rows (n arrays) [N m], or ``None`` for a model without gravity.
        The plant feels it; a law that compensates with the plant's model cancels it
        exactly (:meth:`armsync.control.base.AbstractLaw.gravity_compensation`)."""
        return None

    def joint_box(self):
        """(lower, upper) per joint, the box design searches sample: [-pi, pi) by default;
        a model with joint limits narrows it."""
        import numpy as np

        return np.full(self.n_dof, -np.pi), np.full(self.n_dof, np.pi)

    def reach(self):
        """Distance from the base beyond which no task point is reachable, or ``None``."""
        return None

    def inverse_kinematics(self, x):
        """Closed-form inverse kinematics, or ``None`` when the model has none (the design
        layer then solves it numerically, one solution per sign of det J). Otherwise
        ``(qs, solved, reachable)``: qs (2, n) the solutions with det J > 0 and det J < 0,
        solved (2,) bool, reachable () bool. Traceable (called under jit and vmap)."""
        return None

    @property
    def task_name(self) -> str:
        """The task space in words, for reports."""
        return f"{self.task_dim}-D"

    def task_units(self) -> tuple[str, ...]:
        """The unit of each task coordinate, ``"m"`` (a position) or ``"rad"`` (an
        angle), m entries (static: it depends on the task only). Default: every coordinate
        a position; a model whose task has angles says which."""
        return ("m",) * self.task_dim

    def prismatic_joints(self):
        """1.0 for a prismatic joint (its coordinate in m), 0.0 for a revolute one (rad):
        shape (n,), or (N, n) for stacked arms. Traceable. Default: every joint revolute
        (the planar arms); a model with sliding joints says which."""
        return jnp.zeros(self.n_dof)

    def joint_units(self) -> list:
        """``"rad"`` or ``"m"`` per joint (:meth:`prismatic_joints`): a list of n for one
        arm, N such lists for stacked arms. The joint speeds are then rad/s or m/s, the
        joint torques N m or forces N (:data:`armsync.units.JOINT_SIGNAL_UNITS`)."""
        import numpy as np

        flags = np.broadcast_to(np.asarray(self.prismatic_joints(), dtype=float),
                                (*self.batch_shape, self.n_dof))
        return np.where(flags > 0, "m", "rad").tolist()

    def task_difference(self, x, y):
        """x - y in the task space, angles wrapped where the task has any (for residuals of
        inverse kinematics; the laws use the plain difference, as eq. (6) does)."""
        return x - y

    @property
    def batch_shape(self) -> tuple:
        """() for one arm, (N,) for N stacked agents: the shape the parameters give the
        rows at scalar joint angles (they broadcast against the rows). Shapes only, nothing
        is evaluated."""
        zero = [jnp.zeros(())] * self.n_dof
        rows = jax.eval_shape(lambda: self.dynamics_rows(zero, zero))
        return tuple(jnp.broadcast_shapes(*(leaf.shape for leaf in jax.tree_util.tree_leaves(
            rows))))

    # --- defaults built from the rows ---------------------------------------------------
    def _rows(self, q):
        return [q[a] for a in range(self.n_dof)]

    def position(self, q: jnp.ndarray) -> jnp.ndarray:
        """h(q), shape (m,)."""
        return jnp.stack(self.kinematics_rows(self._rows(q))[0])

    def jacobian(self, q: jnp.ndarray) -> jnp.ndarray:
        """J(q) = dh/dq, shape (m, n)."""
        return jnp.stack([jnp.stack(row) for row in self.kinematics_rows(self._rows(q))[1]])

    def dynamics(self, q: jnp.ndarray, dq: jnp.ndarray):
        """(h(q), J(q), M(q), C(q, dq) dq) of one arm as arrays."""
        x, jac, mass, cdq = self.dynamics_rows(self._rows(q), self._rows(dq))
        return (jnp.stack(x), jnp.stack([jnp.stack(r) for r in jac]),
                jnp.stack([jnp.stack(r) for r in mass]), jnp.stack(cdq))

    def mass_matrix(self, q: jnp.ndarray) -> jnp.ndarray:
        """M(q), shape (n, n) [kg m^2]."""
        return self.dynamics(q, jnp.zeros_like(q))[2]

    def coriolis_force(self, q: jnp.ndarray, dq: jnp.ndarray) -> jnp.ndarray:
        """C(q, dq) dq, shape (n,) [N m]."""
        return self.dynamics(q, dq)[3]

    def coriolis(self, q: jnp.ndarray, dq: jnp.ndarray) -> jnp.ndarray:
        """The Christoffel matrix C(q, dq), shape (n, n). Its symbols c_ijk are symmetric in
        j, k, so C(q, a) b = C(q, b) a and the force F(v) = C(q, v) v polarises:
        C(q, dq) r = (F(dq + r) - F(dq - r)) / 4, linear in r; C is its Jacobian in r."""
        def product(r):
            return 0.25 * (self.coriolis_force(q, dq + r) - self.coriolis_force(q, dq - r))
        return jax.jacfwd(product)(jnp.zeros_like(dq))

    def kinetic_energy(self, q: jnp.ndarray, dq: jnp.ndarray) -> jnp.ndarray:
        """1/2 dq^T M(q) dq [J]."""
        return 0.5 * dq @ self.mass_matrix(q) @ dq


# Registered robot models by TOML kind. Add one with @register_robot on its class.
ROBOT_KINDS: dict[str, type[AbstractArm]] = {}


def register_robot(cls: type[AbstractArm]) -> type[AbstractArm]:
    """Class decorator: make ``cls`` the model of ``[robots.NAME] kind = cls.kind``."""
    return register_kind(ROBOT_KINDS, cls, AbstractArm)


def robot_from_table(table: Mapping, field: str) -> AbstractArm:
    """The arm described by one ``[robots.NAME]`` table (``kind`` defaults to "planar")."""
    if not isinstance(table, Mapping):
        raise RobotError(f"{field} = {table!r}: expected a table")
    kind = table.get("kind", "planar")
    if kind not in ROBOT_KINDS:
        raise RobotError(f"{field}.kind = {kind!r}: expected one of "
                         f"{', '.join(repr(k) for k in sorted(ROBOT_KINDS))}")
    return ROBOT_KINDS[kind].from_table({k: v for k, v in table.items() if k != "kind"}, field)


def stack_arms(arms: Sequence[AbstractArm]) -> AbstractArm:
    """N arms of one model, the same number of joints and task space, as one pytree whose
    array fields have a leading agent axis (so the closed loop runs on agent-long rows)."""
    if not arms:
        raise RobotError("at least one robot is needed")
    first = arms[0]
    shape = _structure(first)
    for i, arm in enumerate(arms):
        if _structure(arm) != shape:
            raise RobotError(
                f"agents[{i + 1}] has {arm.describe()}; all agents of one network must share "
                f"the model, number of joints and task space ({first.describe()}) because the "
                "coupling adds their joint-space sliding variables")
    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *arms)


def unstack_arm(arms: AbstractArm, i: int) -> AbstractArm:
    """Agent i's arm (0-based) from a stacked pytree."""
    return jax.tree_util.tree_map(lambda leaf: leaf[i], arms)


def _structure(arm: AbstractArm):
    if not isinstance(arm, AbstractArm):
        raise RobotError(f"{arm!r} is not a robot model (an AbstractArm)")
    leaves, treedef = jax.tree_util.tree_flatten(arm)
    return type(arm), treedef, tuple(jnp.shape(leaf) for leaf in leaves)
