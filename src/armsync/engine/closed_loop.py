"""The closed loop of a network of arms under pinning control, on the fast row layout.

    M_i(q_i) ddq_i = coupling_i + u_i - C_i(q_i, dq_i) dq_i          eqs. (7)-(9)

with gravity compensated exactly, or, where the law compensates from its own model of the
arms, plus ghat_i(q_i) - g_i(q_i) (:meth:`AbstractLaw.gravity_compensation`). :class:`Problem` is what one run integrates; a
:class:`Segment` adds what is constant between two switching instants of the schedule: the
work flag, which agents' J_i^{-1} the law uses (and the watch follows), and the sign of
det J_i at the segment's start (the reference of the singular watch).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from armsync._fastmath import (det_rows, gram_rows, materialize, matvec_rows, solve_spd_rows,
                               unit_like)
from armsync.control.base import AbstractLaw, LawInputs
from armsync.control.pinning import EdgeCoupling
from armsync.engine.layout import joint_matrix, law_state_of, state_rows
from armsync.schedules import work_indicator


class Network(eqx.Module):
    """N arms (one stacked pytree, leading agent axis) and the digraph that couples them."""

    arms: eqx.Module
    coupling: EdgeCoupling

    @property
    def n_agents(self) -> int:
        return self.coupling.n_agents

    @property
    def n_dof(self) -> int:
        return self.arms.n_dof


class Problem(eqx.Module):
    """One run's inputs on the hot path: the network, the law, x_d and the work intervals
    (as :meth:`armsync.schedules.Schedule.as_arrays`)."""

    network: Network
    control: AbstractLaw
    desired: eqx.Module
    starts: jnp.ndarray
    ends: jnp.ndarray
    # L [m] of the singular watch's scaled Jacobian (:func:`jacobian_measure`); static, so
    # the default 1 m compiles to the plain det J and a change recompiles.
    singular_length: float = eqx.field(static=True, default=1.0)


class Segment(eqx.Module):
    """A :class:`Problem` between two switching instants.

    Attributes:
        work: scalar, 1.0 if the segment is work time, 0.0 if rest time.
        in_use: (N,) bool, agents whose J_i^{-1} the law uses here (``inverse_in_use``).
        watched: (N,) bool, agents whose |det J_i| stops the run at the threshold: in use
            and the watch on.
        sign: (N,) +-1, the sign of det J_i at the segment's start.
        limits: the stop limits (:class:`armsync.engine.options.Limits`), or None.
    """

    problem: Problem
    work: jnp.ndarray
    in_use: jnp.ndarray
    watched: jnp.ndarray
    sign: jnp.ndarray
    limits: eqx.Module | None = None


def jacobian_measure(jac, arms=None, length: float = 1.0):
    """The singular watch's measure of J (rows): det J_s (signed) for a square J,
    sqrt(|det(J_s J_s^T)|) >= 0 for a redundant arm (m < n), of the dimensionless scaled
    Jacobian

        J_s = S_x^{-1} J S_q,   S_x = diag(L or 1),  S_q = diag(L or 1),

    with L for a task coordinate in m and 1 for one in rad
    (:meth:`~armsync.robots.base.AbstractArm.task_units`), L for a prismatic joint and 1 for
    a revolute one (:meth:`~armsync.robots.base.AbstractArm.prismatic_joints`).
    ``length`` is L [m] (``solver.singular_length``), a Python float; ``arms`` the model
    (needed when L != 1). With L = 1 m, J_s equals J entry for entry in SI units and no
    arithmetic is done (so |det J_s| is the old |det J| bit for bit)."""
    if length != 1.0:
        jac = scaled_jacobian_rows(jac, arms, length)
    m, n = len(jac), len(jac[0])
    if m == n:
        return det_rows(jac)
    return jnp.sqrt(jnp.abs(det_rows(gram_rows(jac))))


def scaled_jacobian_rows(jac, arms, length: float):
    """J_s = S_x^{-1} J S_q on rows (see :func:`jacobian_measure`): a row of a position
    coordinate divided by L, a column of a prismatic joint multiplied by L."""
    rows = [1.0 / length if unit == "m" else 1.0 for unit in arms.task_units()]
    prismatic = arms.prismatic_joints()
    cols = [1.0 + (length - 1.0) * prismatic[..., j] for j in range(len(jac[0]))]
    return [[entry * rows[r] * cols[j] for j, entry in enumerate(row)]
            for r, row in enumerate(jac)]


def jacobian_measures(arms, q, length: float = 1.0):
    """(..., N) measure of every agent at joint angles ``q`` of shape (..., N, n)
    (:func:`jacobian_measure` with L = ``length`` [m])."""
    return jacobian_measure(arms.kinematics_rows([q[..., a] for a in range(q.shape[-1])])[1],
                            arms, length)


def flat_measures(problem: Problem, v):
    """(N,) signed measure of every agent at the flat state ``v``."""
    n_agents, n_dof = problem.network.n_agents, problem.network.n_dof
    q = state_rows(v, n_agents, n_dof)[0]
    arms = problem.network.arms
    return jacobian_measure(arms.kinematics_rows(q)[1], arms, problem.singular_length)


def desired_state(desired, t):
    """(x_d(t), x_d'(t)) by one forward-mode derivative."""
    return jax.jvp(desired.position, (t,), (jnp.ones_like(t),))


def desired_derivatives(desired, t):
    """(x_d, x_d', x_d'') at ``t``, each of shape (m,)."""
    def state(tt):
        return desired_state(desired, tt)
    (xd, dxd), (_, ddxd) = jax.jvp(state, (t,), (jnp.ones_like(t),))
    return xd, dxd, ddxd


def closed_loop_rows(t, q, dq, problem: Problem, work=None, unit=None, law_state=None,
                     held=None):
    """The closed loop on rows: ``q`` and ``dq`` are lists of n arrays of shape (N,), one per
    joint. ``work`` defaults to the schedule's indicator at ``t`` (closed intervals);
    ``law_state`` is the law's own state (none for the paper's law); ``held``: the
    neighbours' s_j held on the edges (:attr:`armsync.control.base.LawInputs.held`), or None.
    Returns (ddq as a list of n arrays, the effort rate |u_i|^2, the signals)."""
    n = len(q)
    network = problem.network
    x, jac, mass, cdq = network.arms.dynamics_rows(q, dq, unit=unit)
    dx = matvec_rows(jac, dq)
    xd, dxd = desired_state(problem.desired, t)
    if unit is not None:
        # Else XLA recomputes x_d(t) (libm sin/cos) for every element of the kernels that
        # read it: 1 ms of the 1.2 ms right-hand side inside the solver at N = 10,000.
        xd, dxd = materialize(xd, unit), materialize(dxd, unit)
    if work is None:
        work = work_indicator(t, problem.starts, problem.ends)
    inputs = LawInputs(t=t, work=work, q=q, dq=dq, x=x, dx=dx, jac=jac, xd=xd, dxd=dxd,
                       ddxd=None, coupling=network.coupling, arms=network.arms, held=held)
    tau_c, u, s = problem.control.torques(inputs, state=law_state, unit=unit)
    forces = [tau_c[j] + u[j] - cdq[j] for j in range(n)]
    compensation = problem.control.gravity_compensation(inputs, unit=unit)
    if compensation is not None:  # the law's model of g(q) is not the plant's
        plant = network.arms.gravity_rows(q, unit=unit)
        if plant is not None:
            compensation = [compensation[j] - plant[j] for j in range(n)]
        forces = [forces[j] + compensation[j] for j in range(n)]
    ddq = solve_spd_rows(mass, forces)
    effort = sum(uj**2 for uj in u)
    signals = dict(x=x, dx=dx, xd=xd, dxd=dxd, u=u, coupling=tau_c, s=s, ddq=ddq,
                   manip=jnp.abs(jacobian_measure(jac, network.arms,
                                                  problem.singular_length)),
                   work=work, inputs=inputs)
    reference = problem.control.reference(inputs, law_state)
    if reference is not None:  # the x_d each agent tracks, where it is not the leader's
        signals["reference"] = reference
    return ddq, effort, signals


def closed_loop(t, y, problem: Problem, work=None, law_state=None):
    """Right-hand side of the closed loop, and the signals at (t, y).

    ``y`` is (q, dq, effort) with q and dq of shape (N, n). ``work`` overrides the schedule
    (used by independent reference integrations that set the mode per interval). Returns
    (dy, signals) with signals a dict of per-agent arrays.
    """
    q, dq, _ = y
    n = q.shape[-1]
    ddq, effort, sig = closed_loop_rows(t, [q[..., a] for a in range(n)],
                                        [dq[..., a] for a in range(n)], problem, work=work,
                                        law_state=law_state)
    signals = {k: joint_matrix(v) if isinstance(v, list) else v for k, v in sig.items()
               if k != "inputs"}
    return (dq, joint_matrix(ddq), effort), signals


def flat_field(t, v, segment: Segment):
    """The vector field on the flat state of one segment (work flag fixed): diffrax's
    per-step work (stage sums, error norm, interpolation) then runs on one array instead of
    three, about half the step cost. sin/cos and s are computed once per evaluation
    (:func:`armsync._fastmath.materialize`)."""
    return flat_field_and_s(t, v, segment)[0]


def flat_field_and_s(t, v, segment: Segment, held=None):
    """(:func:`flat_field` at (t, v), the agents' s_i as n rows of shape (N,)); ``held``:
    see :func:`closed_loop_rows`."""
    problem = segment.problem
    n, d = problem.network.n_agents, problem.network.n_dof
    q, dq, _ = state_rows(v, n, d)
    law = problem.control
    state = law_state_of(v, n, d)
    unit = unit_like(t)
    ddq, effort, sig = closed_loop_rows(t, q, dq, problem, work=segment.work, unit=unit,
                                        law_state=state, held=held)
    # Written row by row into the output (in place) rather than concatenated: XLA fuses a
    # concatenation with the computation of its operands into one kernel that computes
    # element by element behind a branch on the output index, unvectorised.
    rows = (*dq, *ddq, effort)
    out = jnp.zeros(v.shape, v.dtype)
    for k, row in enumerate(rows):
        out = jax.lax.dynamic_update_slice_in_dim(out, row, k * n, axis=-1)
    if state.shape[-1]:
        rate = law.state_rate(sig["inputs"], state)
        out = jax.lax.dynamic_update_slice_in_dim(out, rate, len(rows) * n, axis=-1)
    return out, sig["s"]


def law_inputs(t, v, problem: Problem, work) -> LawInputs:
    """What the law's trigger and events read at (t, flat v) with the work flag ``work``:
    kinematics and x_d, x_d', x_d'' (:class:`armsync.control.base.LawInputs`)."""
    n, d = problem.network.n_agents, problem.network.n_dof
    q, dq, _ = state_rows(v, n, d)
    x, jac = problem.network.arms.kinematics_rows(q)
    dx = matvec_rows(jac, dq)
    xd, dxd, ddxd = desired_derivatives(problem.desired, t)
    return LawInputs(t=t, work=work, q=q, dq=dq, x=x, dx=dx, jac=jac, xd=xd, dxd=dxd,
                     ddxd=ddxd, coupling=problem.network.coupling, arms=problem.network.arms)


def metric_signals(t, v, problem: Problem):
    """(||x_i - x_d||, |det J_i|, E_i) of every agent at (t, flat v): what
    :func:`armsync.metrics.compute_metrics` reads, without the torques and joint states."""
    q, _, effort = state_rows(v, problem.network.n_agents, problem.network.n_dof)
    x, jac = problem.network.arms.kinematics_rows(q)
    xd = problem.desired.position(t)
    err = jnp.sqrt(sum((x[i] - xd[i]) ** 2 for i in range(len(x))))
    return err, jnp.abs(jacobian_measure(jac, problem.network.arms,
                                         problem.singular_length)), effort
