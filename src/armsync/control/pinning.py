"""Pinning control of a network of arms in task space: law (9) and its continuous form (28).

For agent i with x_i = h_i(q_i), dx_i = J_i dq_i, e_i = x_i - x_d and de_i = dx_i - dx_d:

    s_i = J_i^{-1} (de_i + lambda e_i)                                   eq. (6)
    coupling_i = c(t) sum_j a_ij (s_j - s_i) = -c(t) sum_j l_ij s_j        eqs. (7)-(8)
    u_i = -k_i s_i - lambda J_i^T e_i   if i is pinned and t is work time  eq. (9)
    u_i = 0                             otherwise

with c(t) = c in work time and 0 in rest time. The continuous law (28) is the same law with
work time everywhere (an always-on schedule). The plant, with gravity compensated, is
M_i(q_i) ddq_i + C_i(q_i, dq_i) dq_i = coupling_i + u_i.

J^{-1} is ``"exact"`` (the paper's: a linear solve with J, or the right pseudo-inverse
J^T (J J^T)^{-1} for a redundant arm) or ``"damped"`` (damped least squares,
J^T (J J^T + mu^2 I)^{-1}), which stays bounded through singular configurations.

With the exact inverse of a square J the two forms of eq. (6),

    s_i = J_i^{-1} (de_i + lambda e_i)                     ``sliding = "error"``
    s_i = dq_i - r_i,  r_i = J_i^{-1} (dx_d - lambda e_i)   ``sliding = "reference"`` (eq. (5))

are the same vector. With an inexact inverse J# (damped, or the pseudo-inverse of a
redundant arm) they are not: they differ by (I - J# J) dq_i, which is small far from a
singular configuration and of the size of dq_i near one (J# J -> rank deficient). The
"reference" form keeps the joint velocity in s_i whole, so the feedback -k s_i damps every
joint motion, the motion the damped inverse cannot see among it.

The law uses J_i^{-1} only where it computes an s_i that something reads
(:meth:`PinningControl.inverse_in_use`): for a pinned agent in work time, and for an agent
with an edge while the coupling is on. The singular watch of the engine follows that.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync._fastmath import (gram_rows, materialize, solve_rows, solve_spd_rows,
                               transpose_times_rows)
from armsync.communication.log import network_channels, streamed_log
from armsync.control.base import LAW_KINDS, AbstractLaw, register_law
from armsync.errors import ScenarioError, SimulationError
from armsync.validate import Problems, real, vector

INVERSES = ("exact", "damped")
SLIDING_FORMS = ("error", "reference")


class EdgeCoupling(eqx.Module):
    """The communication digraph as an edge list, for the hot path (segment sums, no N x N).

    Edge e carries information from ``senders[e]`` (j) to ``receivers[e]`` (i) with weight
    ``weights[e]`` = a_ij > 0. Indices are 0-based. Build with :meth:`from_edges` or
    :meth:`from_digraph`: they sort the edges by receiver and precompute the in-degrees
    d_i = sum_j a_ij that :meth:`consensus` relies on.
    """

    senders: jnp.ndarray
    receivers: jnp.ndarray
    weights: jnp.ndarray
    in_degree: jnp.ndarray
    out_degree: jnp.ndarray
    n_agents: int = eqx.field(static=True)

    def __check_init__(self):
        r = self.receivers
        if not isinstance(r, jax.core.Tracer) and np.any(np.diff(np.asarray(r)) < 0):
            raise ValueError("EdgeCoupling: receivers must be sorted (consensus sums them in "
                             "sorted order); build it with EdgeCoupling.from_edges")

    @classmethod
    def from_edges(cls, senders, receivers, weights, n_agents: int) -> EdgeCoupling:
        senders = np.asarray(senders, dtype=np.int32).reshape(-1)
        receivers = np.asarray(receivers, dtype=np.int32).reshape(-1)
        weights = np.asarray(weights, dtype=float).reshape(-1)
        order = np.argsort(receivers, kind="stable")
        return cls(
            senders=jnp.asarray(senders[order]),
            receivers=jnp.asarray(receivers[order]),
            weights=jnp.asarray(weights[order]),
            in_degree=jnp.asarray(np.bincount(receivers, weights, minlength=n_agents)),
            out_degree=jnp.asarray(np.bincount(senders, weights, minlength=n_agents)),
            n_agents=int(n_agents),
        )

    @classmethod
    def from_digraph(cls, graph) -> EdgeCoupling:
        return cls.from_edges(graph.senders, graph.receivers, graph.weights, graph.n_agents)

    @property
    def connected(self) -> jnp.ndarray:
        """(N,) True for an agent with an in- or out-edge: its s_i enters some coupling."""
        return (self.in_degree > 0) | (self.out_degree > 0)

    def consensus(self, s: jnp.ndarray) -> jnp.ndarray:
        """sum_j a_ij (s_j - s_i) = (A s)_i - d_i s_i for every agent i, eq. (8); ``s`` has
        shape (N,) (one joint of every agent) or (N, n).

        Written as A s - D s rather than per-edge differences: one gather (senders) instead
        of two, and a segment sum over receivers in sorted order: about 17 % less time for the
        whole right-hand side at N = 10,000 (benchmarks/README.md).
        """
        trailing = (1,) * (s.ndim - 1)
        flow = self.weights.reshape(-1, *trailing) * s[self.senders]
        into = jax.ops.segment_sum(flow, self.receivers, num_segments=self.n_agents,
                                   indices_are_sorted=True)
        return into - self.in_degree.reshape(-1, *trailing) * s

    def consensus_of(self, s: jnp.ndarray, heard: jnp.ndarray) -> jnp.ndarray:
        """sum_j a_ij (heard_ij - s_i): eq. (8) with what receiver i has of s_j on edge
        e = (j -> i) (``heard``, shape (E,), in this coupling's edge order) in place of s_j."""
        into = jax.ops.segment_sum(self.weights * heard, self.receivers,
                                   num_segments=self.n_agents, indices_are_sorted=True)
        return into - self.in_degree * s


@register_law
class PinningControl(AbstractLaw):
    """Gains of law (9)/(28): ``[control] law = "intermittent"`` (with a work/rest
    schedule) or ``"continuous"`` (law (28), always working).

    Attributes:
        k: (N,) feedback gains k_i; only pinned agents use theirs.
        pinned: (N,) 1.0 for pinned agents, 0.0 otherwise (the paper's first l agents).
        lam: lambda > 0, the sliding-variable slope and task-space stiffness.
        c: coupling strength c >= 0 in work time.
        inverse: ``"exact"`` or ``"damped"``.
        damping: mu [m] of the damped inverse (ignored for ``"exact"``).
        sliding: ``"error"`` or ``"reference"``, the form of eq. (6) (module docstring).
        posture, posture_gain: an optional null-space posture term for redundant arms
            (m < n): u_i += -k_p (I - J_i^+ J_i)(q_i - q_bar) for every agent whose control
            is on (work time), with q_bar = ``posture`` (n,) and k_p = ``posture_gain``.
            It acts in the null space of J_i only (no task-space force to first order),
            so it leaves e_i' = -lambda e_i + J_i s_i alone; None: no such term.
    """

    k: jnp.ndarray
    pinned: jnp.ndarray
    lam: jnp.ndarray
    c: jnp.ndarray
    damping: jnp.ndarray
    inverse: str = eqx.field(static=True, default="exact")
    sliding: str = eqx.field(static=True, default="error")
    posture: jnp.ndarray | None = None
    posture_gain: jnp.ndarray | None = None

    kind: ClassVar[str] = "intermittent"
    VARIABLE: ClassVar[dict] = {"k": "agent", "lam": "shared", "c": "shared"}
    # Agent i reads s_j only through c sum_j a_ij (s_j - s_i), eq. (8).
    EDGE_COUPLED: ClassVar[bool] = True
    # Keys of [control] beyond the family's common ones (armsync.scenario.schema.ControlSpec).
    TABLE_KEYS: ClassVar[frozenset] = frozenset({"posture", "posture_gain"})

    @classmethod
    def from_spec(cls, spec, options, field: str = "control", context=None):
        """The law of a validated ``[control]`` table (``spec``, the common fields of the
        pinning family) and its own extra keys (``options``, validated here); ``context``
        (:class:`armsync.control.base.LawContext`) is the scenario's network and x_d."""
        law = cls.build(k=spec.k, pinned=spec.pinned, lam=spec.lam, c=spec.c,
                        inverse=spec.inverse, damping=spec.damping, sliding=spec.sliding)
        if ("posture" in options) != ("posture_gain" in options):
            raise ScenarioError(f"{field}: posture and posture_gain go together (the "
                                "null-space posture term needs both)")
        if "posture" not in options:
            return law
        n, m = context.n_dof, context.task_dim
        if m >= n:
            raise ScenarioError(f"{field}.posture: the arms have {n} joints for a {m}-D task; "
                                "a null-space posture term needs a redundant arm (m < n)")
        problems = Problems()  # both are reported
        posture = problems.attempt(vector, options["posture"], f"{field}.posture", n,
                                   error=ScenarioError, what="one angle per joint")
        gain = problems.attempt(real, options["posture_gain"], f"{field}.posture_gain",
                                error=ScenarioError, ge=0)
        problems.raise_if_any(error=ScenarioError)
        return dataclasses.replace(law, posture=jnp.asarray(posture),
                                   posture_gain=jnp.asarray(gain))

    @classmethod
    def build(cls, *, k, pinned, lam, c, inverse="exact", damping=0.0,
              sliding="error") -> PinningControl:
        pinned = np.asarray(pinned, dtype=float)
        k = np.broadcast_to(np.asarray(k, dtype=float), pinned.shape)
        if inverse not in INVERSES:
            raise SimulationError(f"inverse = {inverse!r}: expected one of {', '.join(INVERSES)}")
        if inverse == "damped" and not damping > 0:
            raise SimulationError(f"damping = {damping!r}: the damped inverse needs damping > 0")
        if sliding not in SLIDING_FORMS:
            raise SimulationError(f"sliding = {sliding!r}: expected one of "
                                  f"{', '.join(SLIDING_FORMS)}")
        return cls(
            k=jnp.asarray(k),
            pinned=jnp.asarray(pinned),
            lam=jnp.asarray(float(lam)),
            c=jnp.asarray(float(c)),
            damping=jnp.asarray(float(damping)),
            inverse=inverse,
            sliding=sliding,
        )

    @property
    def jacobian_inverse(self) -> str:
        return self.inverse

    def inverse_in_use(self, work, coupling: EdgeCoupling, state=None) -> jnp.ndarray:
        """(N,) bool: agents whose J_i^{-1} enters the right-hand side at work flag ``work``.

        s_i is computed for every agent, but it acts only through u_i = -k_i s_i (a pinned
        agent in work time) and through the coupling c(t) sum_j a_ij (s_j - s_i), which
        reads s_i when agent i has an in- or out-edge and c(t) = c > 0 (work time). In rest
        time nothing reads it: the plant is M ddq + C dq = 0 (eq. (12)).
        """
        on = jnp.asarray(work) > 0
        coupled = (self.c > 0) & coupling.connected
        return on & ((self.pinned > 0) | coupled)

    def solve_jacobian(self, jac, v):
        """J^{-1} v (exact, pseudo- or damped inverse) on rows: ``jac`` is m lists of n
        arrays, ``v`` a list of m arrays (see :func:`armsync._fastmath.solve_rows`)."""
        m, n = len(jac), len(jac[0])
        if self.inverse == "damped":
            jjt = gram_rows(jac)
            for i in range(m):
                jjt[i][i] = jjt[i][i] + self.damping**2
            return transpose_times_rows(jac, solve_spd_rows(jjt, v))
        if m == n:
            return solve_rows(jac, v)
        return transpose_times_rows(jac, solve_spd_rows(gram_rows(jac), v))

    def torques(self, inputs, state=None, unit=None):
        """Coupling and control torques of all agents at one instant, on rows, from
        ``inputs`` (:class:`armsync.control.base.LawInputs`): the work flag, x, dx, dq, J,
        x_d, x_d' and the digraph. ``unit``: if given, s is computed once and stored
        (:func:`armsync._fastmath.materialize`) rather than once per edge.

        Returns:
            (coupling_torque, u, s), each a list of n arrays of shape (N,).
        """
        held, senders = inputs.held, inputs.coupling.senders

        def hold(s):  # LawInputs.held: s_j held on each edge, plus the offset
            return [jax.lax.stop_gradient(sj)[senders] + dh for sj, dh in zip(s, held,
                                                                              strict=True)]

        return self.torques_from(inputs.work, inputs.x, inputs.dx, inputs.dq, inputs.jac,
                                 inputs.xd, inputs.dxd, inputs.coupling, unit=unit,
                                 neighbour_s=None if held is None else hold, q=inputs.q)

    def sliding_variable(self, x, dx, dq, jac, xd, dxd):
        """s_i of eq. (6) of every agent (n rows), in the form ``self.sliding``, from the
        x_d and x_d' the agents use (``xd``/``dxd``: (m,), or m rows of (N,) when each agent
        uses its own value, e.g. its prediction of the leader's)."""
        m = len(jac)
        e = [x[i] - xd[i] for i in range(m)]
        if self.sliding == "reference":
            r = self.solve_jacobian(jac, [dxd[i] - self.lam * e[i] for i in range(m)])
            return [dq[j] - r[j] for j in range(len(r))]
        return self.solve_jacobian(jac, [dx[i] - dxd[i] + self.lam * e[i] for i in range(m)])

    def torques_from(self, work, x, dx, dq, jac, xd, dxd, coupling: EdgeCoupling, unit=None,
                     neighbour_s=None, q=None):
        """:meth:`torques` on explicit arguments: ``x``, ``dx`` m rows, ``dq`` n rows, ``jac``
        m lists of n rows, ``xd``/``dxd`` the values the agents use (as in
        :meth:`sliding_variable`). ``neighbour_s``: if given, a function from the agents' s
        (n rows) to what each receiver has of its in-neighbours' s_j, per edge (n arrays of
        shape (E,)); by default the exact s_j (law (9)). ``q`` (n rows) feeds the
        null-space posture term, where the law has one."""
        m, n = len(jac), len(jac[0])
        e = [x[i] - xd[i] for i in range(m)]
        s = self.sliding_variable(x, dx, dq, jac, xd, dxd)
        if unit is not None:
            stored = materialize(jnp.stack(s), unit)
            s = [stored[j] for j in range(n)]
        # Where, not a product with the work flag: a term the law does not apply must not
        # reach the plant even where it is not finite (the exact inverse at a singular
        # configuration in rest time, or of an agent nothing reads).
        on = jnp.asarray(work) > 0
        coupled = on & (self.c > 0) & coupling.connected
        if neighbour_s is None:
            sums = [coupling.consensus(sj) for sj in s]
        else:
            sums = [coupling.consensus_of(sj, heard) for sj, heard in zip(s, neighbour_s(s),
                                                                          strict=True)]
        tau_coupling = [jnp.where(coupled, self.c * total, 0.0) for total in sums]
        pinned = on & (self.pinned > 0)
        jt_e = transpose_times_rows(jac, e)
        u = [jnp.where(pinned, -self.k * s[j] - self.lam * jt_e[j], 0.0) for j in range(n)]
        if self.posture is not None and q is not None:
            null = self.null_space_posture(q, jac)
            u = [u[j] + jnp.where(on, null[j], 0.0) for j in range(n)]
        return tau_coupling, u, s

    def null_space_posture(self, q, jac):
        """-k_p (I - J^+ J)(q - q_bar) on rows (J^+ = J^T (J J^T)^{-1})."""
        v = [q[j] - self.posture[j] for j in range(len(q))]
        task = [sum(row[j] * v[j] for j in range(len(v))) for row in jac]
        back = transpose_times_rows(jac, solve_spd_rows(gram_rows(jac), task))
        return [-self.posture_gain * (v[j] - back[j]) for j in range(len(v))]

    def communication(self, run):
        """Law (9) streams: the leader's x_d to every agent and each s_j over its edges, in
        work time (all the time for law (28)), and nothing in rest time."""
        coupling = run.coupling
        channels = network_channels(coupling.n_agents, coupling.senders, coupling.receivers,
                                    run.task_dim, run.n_dof)
        return streamed_log(channels, run.work_time, run.t_end - run.t0, run.t0)


# Law (28) is law (9) working at all times: the same module under its own name.
LAW_KINDS["continuous"] = PinningControl
