"""Planar n-link revolute arm: closed-form M(q), C(q, dq), g(q), h(q), J(q).

The arm moves in a vertical plane; joint k rotates link k about the end of link k-1, and the
absolute angle of link k is phi_k = q_1 + ... + q_k. Link k has length l_k, mass m_k, centre
of mass at distance lc_k from its joint and inertia I_k about its centre of mass.

Closed form used throughout. With T[i, a] = 1 if a >= i (upper-triangular ones) and the
constant symmetric matrix

    G[a, b] = sum_{k >= max(a, b)} m_k r_{k,a} r_{k,b},   r_{k,a} = l_a (a < k), lc_k (a = k),

the inertia matrix is

    M(q) = T (G o cos(phi_a - phi_b)) T^T + Ibar,   Ibar[i, j] = sum_{k >= max(i, j)} I_k,

and its partial derivatives are dM/dq_k = -T (G o sin(phi_a - phi_b) o D_k) T^T with
D_k[a, b] = [k <= a] - [k <= b]. C is built from them with Christoffel symbols of the first
kind, so that Mdot - 2C is skew-symmetric (the paper's Property 3.1). For n = 2 this is exactly
the paper's Section 5 model with theta_1 = I_1 + I_2 + m_1 lc_1^2 + m_2 (l_1^2 + lc_2^2),
theta_2 = m_2 l_1 lc_2, theta_3 = I_2 + m_2 lc_2^2.

Task space: ``"position"`` is the end-effector point (x, y) (paper eq. (3)); ``"pose"`` adds
the end-effector orientation phi_n, so a 3-link arm has a square Jacobian. With more joints
than task coordinates the arm is redundant and armsync uses a pseudo-inverse of J.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from armsync._fastmath import materialize, sincos, stack_matrix
from armsync.errors import RobotError
from armsync.robots.base import MAX_DOF, AbstractArm, register_robot
from armsync.validate import no_unknown, real, required, vector

TASK_SPACES = ("position", "pose")
STANDARD_GRAVITY = 9.81  # m/s^2
# |cos q2| up to 1 + this is taken as reachable (and clipped) in the closed-form IK: a
# trajectory designed to touch the workspace boundary must not be reported unreachable
# because of round-off in l1^2 + l2^2.
REACH_SLACK = 1e-12


@register_robot
class PlanarArm(AbstractArm):
    """A planar revolute arm with n links (``[robots.NAME] kind = "planar"``).

    Array fields have shape ``(n,)`` for one arm, or ``(N, n)`` when N heterogeneous arms of
    the same family are stacked into one pytree (see :func:`stack_arms`); the methods below
    take one arm's ``q`` and are vmapped over agents by the simulator.

    Attributes:
        link_lengths: l_k [m].
        link_masses: m_k [kg].
        com_distances: lc_k, from joint k to the centre of mass of link k [m].
        inertias: I_k about the centre of mass [kg m^2].
        gravity: g [m/s^2], acting along -y in the plane of the arm.
        task: ``"position"`` (x, y) or ``"pose"`` (x, y, phi).
    """

    link_lengths: jnp.ndarray
    link_masses: jnp.ndarray
    com_distances: jnp.ndarray
    inertias: jnp.ndarray
    gravity: jnp.ndarray
    task: str = eqx.field(static=True, default="position")

    kind: ClassVar[str] = "planar"
    FIRST_JOINT_SYMMETRY: ClassVar[bool] = True  # M and |J| depend on q_2..q_n only
    TABLE_KEYS: ClassVar[frozenset] = frozenset(
        {"link_lengths", "link_masses", "com_distances", "inertias", "gravity", "task"})

    @classmethod
    def from_table(cls, table: Mapping, field: str) -> PlanarArm:
        """``[robots.NAME]`` with ``link_lengths``, ``link_masses``, ``com_distances``
        (required), ``inertias``, ``gravity`` and ``task`` (optional)."""
        no_unknown(table, field, cls.TABLE_KEYS | {"kind"}, error=RobotError)
        required(table, ("link_lengths", "link_masses", "com_distances"), field,
                 error=RobotError)
        return cls.from_parameters(
            link_lengths=table["link_lengths"], link_masses=table["link_masses"],
            com_distances=table["com_distances"], inertias=table.get("inertias"),
            gravity=table.get("gravity", STANDARD_GRAVITY), task=table.get("task", "position"),
            field=field)

    def describe(self) -> str:
        return f"a {self.n_dof}-link arm with task {self.task!r}"

    @property
    def task_name(self) -> str:
        return self.task

    def task_units(self) -> tuple[str, ...]:
        """("m", "m") for ``"position"``, ("m", "m", "rad") for ``"pose"`` (x, y, phi)."""
        return ("m", "m", "rad") if self.task == "pose" else ("m", "m")

    def task_difference(self, x, y):
        """x - y, the orientation phi_n of the "pose" task wrapped into [-pi, pi)."""
        d = x - y
        if self.task == "pose":
            d = d.at[2].set(jnp.mod(d[2] + jnp.pi, 2 * jnp.pi) - jnp.pi)
        return d

    @classmethod
    def from_parameters(
        cls,
        *,
        link_lengths: Sequence[float],
        link_masses: Sequence[float],
        com_distances: Sequence[float],
        inertias: Sequence[float] | None = None,
        gravity: float = STANDARD_GRAVITY,
        task: str = "position",
        field: str = "robot",
    ) -> PlanarArm:
        """Build and validate one arm. ``inertias`` defaults to I_k = m_k lc_k^2 / 3, the
        paper's choice (Section 5)."""
        lengths = _positive_vector(link_lengths, f"{field}.link_lengths")
        n = lengths.size
        if n > MAX_DOF:
            raise RobotError(f"{field}.link_lengths has {n} entries: armsync models arms of "
                             f"at most {MAX_DOF} links (MAX_DOF; the closed loop's cost grows "
                             "as the square of the number of joints)")
        masses = _positive_vector(link_masses, f"{field}.link_masses", n)
        lc = _positive_vector(com_distances, f"{field}.com_distances", n)
        for k in range(n):
            if lc[k] > lengths[k]:
                raise RobotError(
                    f"{field}.com_distances[{k + 1}] = {lc[k]:g} exceeds the link length "
                    f"{lengths[k]:g}; the centre of mass must lie on the link"
                )
        if inertias is None:
            inert = masses * lc**2 / 3.0
        else:
            inert = _positive_vector(inertias, f"{field}.inertias", n, allow_zero=True)
        gravity = real(gravity, f"{field}.gravity", error=RobotError, ge=0)
        if task not in TASK_SPACES:
            raise RobotError(f"{field}.task = {task!r}: expected one of {', '.join(TASK_SPACES)}")
        _check_float_range(lengths, masses, inert, gravity, field)
        task_dim = 2 if task == "position" else 3
        if n < task_dim:
            raise RobotError(
                f"{field}: a {n}-link arm cannot reach a {task_dim}-dimensional task space "
                f"({task!r}); it needs at least {task_dim} links"
            )
        return cls(
            link_lengths=jnp.asarray(lengths),
            link_masses=jnp.asarray(masses),
            com_distances=jnp.asarray(lc),
            inertias=jnp.asarray(inert),
            gravity=jnp.asarray(float(gravity)),
            task=task,
        )

    # --- sizes -------------------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return self.link_lengths.shape[-1]

    @property
    def task_dim(self) -> int:
        return 2 if self.task == "position" else 3

    # --- constant parts of the closed form ---------------------------------------------
    def _lever_arms(self) -> jnp.ndarray:
        """r[k, a]: lever of link a in the position of the centre of mass of link k."""
        n = self.n_dof
        a = jnp.arange(n)
        below = a[None, :] < a[:, None]
        on = a[None, :] == a[:, None]
        return jnp.where(below, self.link_lengths[None, :], 0.0) + jnp.where(
            on, self.com_distances[:, None], 0.0
        )

    def _gram(self) -> jnp.ndarray:
        """G[a, b] = sum_k m_k r[k, a] r[k, b] (r[k, a] = 0 for a > k)."""
        r = self._lever_arms()
        return jnp.einsum("k,ka,kb->ab", self.link_masses, r, r)

    def _gram_entries(self) -> list[list[jnp.ndarray]]:
        """G of :meth:`_gram` entry by entry: G[a][b] = sum_{k >= max(a, b)} m_k r_ka r_kb;
        each entry has the shape of one parameter (a scalar, or (N,) for stacked arms)."""
        n = self.n_dof
        m, l, lc = self.link_masses, self.link_lengths, self.com_distances

        def r(k, a):
            return lc[..., k] if a == k else l[..., a]

        g = [[None] * n for _ in range(n)]
        for a in range(n):
            for b in range(a, n):
                g[a][b] = g[b][a] = sum(m[..., k] * r(k, a) * r(k, b) for k in range(b, n))
        return g

    def _inertia_offset(self) -> jnp.ndarray:
        """Ibar[i, j] = sum_{k >= max(i, j)} I_k."""
        tail = jnp.cumsum(self.inertias[::-1])[::-1]
        n = self.n_dof
        idx = jnp.maximum(jnp.arange(n)[:, None], jnp.arange(n)[None, :])
        return tail[idx]

    # --- dynamics ----------------------------------------------------------------------
    def mass_matrix(self, q: jnp.ndarray) -> jnp.ndarray:
        """M(q), shape (n, n), symmetric positive definite [kg m^2]."""
        phi = jnp.cumsum(q)
        diff = phi[:, None] - phi[None, :]
        tri = _upper_ones(self.n_dof)
        return tri @ (self._gram() * jnp.cos(diff)) @ tri.T + self._inertia_offset()

    def mass_matrix_derivatives(self, q: jnp.ndarray) -> jnp.ndarray:
        """dM[i, j, k] = dM_ij / dq_k, shape (n, n, n)."""
        n = self.n_dof
        phi = jnp.cumsum(q)
        diff = phi[:, None] - phi[None, :]
        tri = _upper_ones(n)
        # D[k, a, b] = [k <= a] - [k <= b]
        reach = (jnp.arange(n)[:, None] <= jnp.arange(n)[None, :]).astype(q.dtype)
        d = reach[:, :, None] - reach[:, None, :]
        inner = -self._gram()[None] * jnp.sin(diff)[None] * d
        return jnp.einsum("ia,kab,jb->ijk", tri, inner, tri)

    def mass_matrix_dot(self, q: jnp.ndarray, dq: jnp.ndarray) -> jnp.ndarray:
        """Mdot = sum_k dM/dq_k dq_k, shape (n, n)."""
        return self.mass_matrix_derivatives(q) @ dq

    def coriolis(self, q: jnp.ndarray, dq: jnp.ndarray) -> jnp.ndarray:
        """C(q, dq) from Christoffel symbols, shape (n, n):
        C_ij = 1/2 sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k."""
        dm = self.mass_matrix_derivatives(q)
        christoffel = 0.5 * (dm + jnp.swapaxes(dm, 1, 2) - jnp.transpose(dm, (2, 1, 0)))
        return christoffel @ dq

    def coriolis_force(self, q: jnp.ndarray, dq: jnp.ndarray) -> jnp.ndarray:
        """C(q, dq) dq, shape (n,) [N m]."""
        return self.coriolis(q, dq) @ dq

    def gravity_torque(self, q: jnp.ndarray) -> jnp.ndarray:
        """g(q) = dU/dq with U = sum_k m_k g y_k (gravity along -y), shape (n,) [N m]."""
        phi = jnp.cumsum(q)
        # y-coordinate of the centre of mass of link k depends on phi_a through r[k, a].
        lever = self.gravity * (self.link_masses @ self._lever_arms())  # sum_k m_k g r[k, a]
        return _upper_ones(self.n_dof) @ (lever * jnp.cos(phi))

    def gravity_rows(self, q, unit=None):
        """g(q) of :meth:`gravity_torque` on rows: g_i = sum_{a >= i} G_a cos(phi_a) with
        G_a = g (m_a lc_a + l_a sum_{k > a} m_k)."""
        n = self.n_dof
        phi, _, c = self._angles(q, unit)
        m, l, lc = self.link_masses, self.link_lengths, self.com_distances
        terms = []
        for a in range(n):
            lever = m[..., a] * lc[..., a] + sum(m[..., k] * l[..., a] for k in range(a + 1, n))
            terms.append(self.gravity * lever * c[a])
        return [_tail(terms, i) for i in range(n)]

    def kinetic_energy(self, q: jnp.ndarray, dq: jnp.ndarray) -> jnp.ndarray:
        """1/2 dq^T M(q) dq [J]."""
        return 0.5 * dq @ self.mass_matrix(q) @ dq

    # --- kinematics --------------------------------------------------------------------
    def position(self, q: jnp.ndarray) -> jnp.ndarray:
        """h(q): end-effector (x, y) [m], with the orientation phi_n [rad] for ``"pose"``."""
        phi = jnp.cumsum(q)
        xy = jnp.stack([self.link_lengths @ jnp.cos(phi), self.link_lengths @ jnp.sin(phi)])
        if self.task == "pose":
            return jnp.concatenate([xy, phi[-1:]])
        return xy

    def jacobian(self, q: jnp.ndarray) -> jnp.ndarray:
        """J(q) = dh/dq, shape (task_dim, n). Column j: sum_{a >= j} l_a (-sin phi_a, cos phi_a)."""
        phi = jnp.cumsum(q)
        tri = _upper_ones(self.n_dof)
        jx = -tri @ (self.link_lengths * jnp.sin(phi))
        jy = tri @ (self.link_lengths * jnp.cos(phi))
        rows = [jx, jy]
        if self.task == "pose":
            rows.append(jnp.ones_like(q))
        return jnp.stack(rows)

    def dynamics(self, q: jnp.ndarray, dq: jnp.ndarray):
        """(h(q), J(q), M(q), C(q, dq) dq) of one arm at once: :meth:`dynamics_rows` on the
        entries of ``q`` and ``dq``, stacked. Equal to :meth:`position`, :meth:`jacobian`,
        :meth:`mass_matrix` and :meth:`coriolis_force` (tests)."""
        n = self.n_dof
        x, jac, mass, cdq = self.dynamics_rows([q[a] for a in range(n)],
                                               [dq[a] for a in range(n)])
        return jnp.stack(x), stack_matrix(jac), stack_matrix(mass), jnp.stack(cdq)

    def kinematics_rows(self, q, unit=None):
        """(h(q), J(q)) on rows: ``q`` is a list of n arrays (joint k of every agent), the
        result a list of task_dim arrays and task_dim lists of n arrays. The arm's
        parameters broadcast against them: scalars for one arm, shape (N,) for stacked arms.
        ``unit`` (see :func:`armsync._fastmath.materialize`) has sin/cos computed once."""
        phi, s, c = self._angles(q, unit)
        return self._task_rows(phi, s, c)

    def dynamics_rows(self, q, dq, unit=None):
        """(h(q), J(q), M(q), C(q, dq) dq) on rows (as :meth:`kinematics_rows`), sharing
        one sin/cos per link.

        In absolute angles phi = T^T q the inertia is H(phi) = G o cos(phi_a - phi_b) +
        diag(I) with M = T H T^T, and the Coriolis/centrifugal force is
        C(q, dq) dq = T (G o sin(phi_a - phi_b)) dphi^2 (a planar chain has no Coriolis
        terms in absolute angles), dphi = T^T dq; column j of J is
        sum_{a >= j} l_a (-sin phi_a, cos phi_a). cos/sin of the differences come from the
        angle-sum identities, so this costs n sines and n cosines. Written entry by entry
        (n is static and small), so that over agents it compiles to a few elementwise
        kernels on agent-long arrays instead of many small matrix products.
        """
        n = self.n_dof
        phi, s, c = self._angles(q, unit)
        dphi = [dq[0]]
        for a in range(1, n):
            dphi.append(dphi[-1] + dq[a])
        gram = self._gram_entries()
        # H[a][b] (symmetric) and centrifugal force in absolute angles.
        h = [[None] * n for _ in range(n)]
        f = []
        for a in range(n):
            fa = 0.0
            for b in range(n):
                if a == b:
                    h[a][b] = gram[a][a] + self.inertias[..., a]
                    continue
                cos_ab = c[a] * c[b] + s[a] * s[b]
                sin_ab = s[a] * c[b] - c[a] * s[b]
                h[a][b] = gram[a][b] * cos_ab
                fa = fa + gram[a][b] * sin_ab * dphi[b] * dphi[b]
            f.append(fa)
        # M = T H T^T: M[i][j] = sum_{a >= i, b >= j} H[a][b].
        row_tails = [[_tail([h[a][b] for b in range(n)], j) for j in range(n)]
                     for a in range(n)]
        mass = [[_tail([row_tails[a][j] for a in range(n)], i) for j in range(n)]
                for i in range(n)]
        cdq = [_tail(f, i) for i in range(n)]
        x, jac = self._task_rows(phi, s, c)
        return x, jac, mass, cdq

    def _angles(self, q, unit):
        """Absolute angles phi_a = q_1 + ... + q_a and their sines and cosines, as rows."""
        phi = [q[0]]
        for a in range(1, self.n_dof):
            phi.append(phi[-1] + q[a])
        s, c = sincos(jnp.stack(phi))
        if unit is not None:
            s, c = materialize(s, unit), materialize(c, unit)
        return phi, [s[a] for a in range(self.n_dof)], [c[a] for a in range(self.n_dof)]

    def _task_rows(self, phi, s, c):
        n = self.n_dof
        lc = [self.link_lengths[..., a] * c[a] for a in range(n)]
        ls = [self.link_lengths[..., a] * s[a] for a in range(n)]
        jac = [[-_tail(ls, j) for j in range(n)], [_tail(lc, j) for j in range(n)]]
        x = [_tail(lc, 0), _tail(ls, 0)]
        if self.task == "pose":
            jac.append([jnp.ones_like(phi[-1])] * n)
            x.append(phi[-1])
        return x, jac

    def inverse_kinematics(self, x):
        """Closed form for 2 links and task "position" (law of cosines), else ``None``.
        det J = l1 l2 sin q2, so the branch det J > 0 is the elbow q2 in (0, pi)."""
        if self.n_dof != 2 or self.task != "position":
            return None
        l1, l2 = self.link_lengths[..., 0], self.link_lengths[..., 1]
        cos2 = (x[0] ** 2 + x[1] ** 2 - l1**2 - l2**2) / (2 * l1 * l2)
        reachable = jnp.abs(cos2) <= 1.0 + REACH_SLACK
        elbow = jnp.arccos(jnp.clip(cos2, -1.0, 1.0))
        qs = []
        for sign in (1.0, -1.0):
            q2 = sign * elbow
            q1 = jnp.arctan2(x[1], x[0]) - jnp.arctan2(l2 * jnp.sin(q2), l1 + l2 * jnp.cos(q2))
            qs.append(jnp.stack([q1, q2]))
        return jnp.stack(qs), jnp.broadcast_to(reachable, (2,)), reachable

    def reach(self) -> jnp.ndarray:
        """Sum of link lengths [m]: no task-space point farther than this is reachable."""
        return jnp.sum(self.link_lengths, axis=-1)


def _tail(values, i):
    """sum_{a >= i} values[a], i.e. (T v)_i."""
    out = values[-1]
    for a in range(len(values) - 2, i - 1, -1):
        out = out + values[a]
    return out


def _upper_ones(n: int) -> jnp.ndarray:
    """T[i, a] = 1 if a >= i."""
    return jnp.triu(jnp.ones((n, n)))


# The largest reach [m], mass-matrix bound [kg m^2] and gravity torque bound [N m] an arm
# may have: a billion times beyond any built arm (a Panda: 0.85 m, about 3 kg m^2), and
# small enough that the design's products of bounds (Mbar^2, Jbar^2, Mbar Jbar ...) and the
# squares in norms stay finite in float64 (1.8e308). Beyond them the bounds and the
# dynamics overflow (inf, then NaN) and fail far from the input.
ARM_SIZE_MAX = 1e100


def _check_float_range(lengths, masses, inertias, gravity, field: str):
    """Refuse an arm whose reach, mass matrix or gravity torque exceeds ARM_SIZE_MAX."""
    with np.errstate(over="ignore"):
        reach = float(np.sum(lengths))
        mass_bound = float(np.sum(inertias + masses * np.cumsum(lengths) ** 2))
        torque_bound = float(gravity * np.sum(masses) * reach)
    for what, value, unit in (("reach", reach, "m"), ("mass matrix", mass_bound, "kg m^2"),
                              ("gravity torque", torque_bound, "N m")):
        if not value <= ARM_SIZE_MAX:
            shown = f"{value:.3g}" if np.isfinite(value) else "more than float64 holds"
            raise RobotError(f"{field}: link_lengths, link_masses and inertias give a "
                             f"{what} of {shown} {unit}; expected at most "
                             f"{ARM_SIZE_MAX:g} {unit} (a physical arm; beyond it float64 "
                             "overflows in the dynamics and the design bounds)")


def _positive_vector(values, field: str, n: int | None = None, *, allow_zero: bool = False):
    bound = {"ge": 0.0} if allow_zero else {"gt": 0.0}
    return vector(values, field, n, error=RobotError, what="one per link", **bound)


def paper_arms() -> tuple[PlanarArm, PlanarArm]:
    """The two arms of the paper's Section 5: robots 1, 3, 5 and robots 2, 4, 6.

    Robot 2's parameters are robot 1's scaled by (0.9, 1.1) for masses and lengths and by
    (0.95, 1.05) for the centre-of-mass distances; inertias are m lc^2 / 3.
    """
    m1, m2, l1, l2, lc1, lc2 = 2.2, 1.8, 1.5, 1.2, 0.6, 0.5
    first = PlanarArm.from_parameters(
        link_lengths=[l1, l2], link_masses=[m1, m2], com_distances=[lc1, lc2]
    )
    second = PlanarArm.from_parameters(
        link_lengths=[0.9 * l1, 1.1 * l2],
        link_masses=[0.9 * m1, 1.1 * m2],
        com_distances=[0.95 * lc1, 1.05 * lc2],
    )
    return first, second
