"""The step-size controller of armsync's solves: diffrax's PID controller, plus three jobs
that need to see every step.

- **The step budget** across segments: a solve is split at the switching instants, and the
  budget ``max_steps`` holds for the whole run, not per piece.
- **A collapsing step size** stops the run (diffrax result ``dt_min_reached``, status
  ``stalled``) as soon as the controller asks for a step smaller than the one it just made
  and below ``dt_min`` or ``ROUNDOFF_ULPS`` units in the last place of t, where t + dt can
  no longer be told from t. Against a pole of the closed loop (a singular Jacobian with the
  watch off, a torque that overflows) the step size falls by orders of magnitude within a
  few hundred steps, then creeps along at round-off for the rest of the budget; this stops
  it at the start of the creep. A step size that is small because it starts small (the
  starting-step estimate of a stiff start can be 1e-14 s) and grows is not a collapse.
- **Passages through singular configurations** of the agents that are not watched (the law
  does not use their J^{-1} now, or the watch is off): det J_i changing sign between two
  accepted step ends. Each is logged with its step's bracket and the agent's joint state
  at both ends, from which :func:`refine_passages` locates the crossing after the solve;
  every passage is counted per agent, the first ``LOG_SIZE`` are logged.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync.engine.closed_loop import Segment, flat_measures, jacobian_measure
from armsync.engine.layout import joint_matrix, state_rows

# Passages logged per run with their times (all are counted); the log of a block-diagonal
# batch ("stack" mode) is shared by its runs.
LOG_SIZE = 64
# A step below this many ulps of t is no step: t + dt is t to three digits.
ROUNDOFF_ULPS = 1024.0
# Bisection halvings of a logged step's bracket: 2^-50 of a step, far below the Hermite
# interpolant's own error.
REFINE_ITERATIONS = 50


class PassageLog(eqx.Module):
    """Passages of unwatched agents through det J = 0. Entry p happened within the
    accepted step [t0[p], t1[p]] of agent ``agent[p]`` (0-based; -1 for an empty slot), whose
    det J had the sign ``before[p]`` at t0[p]; q0/dq0 and q1/dq1 are its joint angles and
    speeds at both ends. ``work`` and ``in_use`` are the segment's work flag and whether the
    law used the agent's J^{-1} there. ``seen`` counts every passage, ``counts`` per
    agent."""

    t0: jnp.ndarray
    t1: jnp.ndarray
    agent: jnp.ndarray
    before: jnp.ndarray
    q0: jnp.ndarray
    dq0: jnp.ndarray
    q1: jnp.ndarray
    dq1: jnp.ndarray
    work: jnp.ndarray
    in_use: jnp.ndarray
    seen: jnp.ndarray
    counts: jnp.ndarray

    @classmethod
    def empty(cls, n_agents: int, n_dof: int, size: int = LOG_SIZE) -> PassageLog:
        nan = jnp.full((size,), jnp.nan)
        joints = jnp.full((size, n_dof), jnp.nan)
        return cls(t0=nan, t1=nan, agent=jnp.full((size,), -1, jnp.int32), before=nan,
                   q0=joints, dq0=joints, q1=joints, dq1=joints, work=nan,
                   in_use=jnp.zeros((size,), bool), seen=jnp.zeros((), jnp.int32),
                   counts=jnp.zeros((n_agents,), jnp.int32))

    @property
    def full(self):
        return self.seen >= self.t0.shape[0]

    def count(self, crossed) -> PassageLog:
        """Count the agents ``crossed`` ((N,) bool) of one step, without listing them."""
        return eqx.tree_at(lambda log: (log.seen, log.counts), self,
                           (self.seen + jnp.sum(crossed, dtype=jnp.int32),
                            self.counts + crossed.astype(jnp.int32)))

    def record(self, crossed, t0, t1, y0, y1, before, segment: Segment) -> PassageLog:
        """List and count the agents ``crossed`` ((N,) bool) of one accepted step [t0, t1]
        from y0 to y1 (flat states); ``before``: (N,) the signs of det J at t0."""
        network = segment.problem.network
        n_agents, n_dof = network.n_agents, network.n_dof
        size = self.t0.shape[0]
        rank = self.seen + jnp.cumsum(crossed.astype(jnp.int32)) - 1
        # Slot `size` is out of range: mode="drop" discards agents that did not cross and
        # passages beyond the log's size.
        slot = jnp.where(crossed & (rank < size), rank, size)

        def put(buffer, values):
            return buffer.at[slot].set(values, mode="drop")

        def joints(v):
            q, dq, _ = state_rows(v, n_agents, n_dof)
            return joint_matrix(q), joint_matrix(dq)

        (q0, dq0), (q1, dq1) = joints(y0), joints(y1)
        every = jnp.ones((n_agents,))
        logged = PassageLog(
            t0=put(self.t0, t0 * every), t1=put(self.t1, t1 * every),
            agent=put(self.agent, jnp.arange(n_agents, dtype=jnp.int32)),
            before=put(self.before, before), q0=put(self.q0, q0), dq0=put(self.dq0, dq0),
            q1=put(self.q1, q1), dq1=put(self.dq1, dq1),
            work=put(self.work, segment.work * every), in_use=put(self.in_use, segment.in_use),
            seen=self.seen, counts=self.counts)
        return logged.count(crossed)


class GuardState(eqx.Module):
    inner: object
    steps: jnp.ndarray
    next_dt: jnp.ndarray
    sign: jnp.ndarray    # (N,) sign of det J at the last accepted step end
    log: PassageLog


class StepGuard(diffrax.AbstractAdaptiveStepSizeController):
    """``controller`` (a PID controller) with the budget, the collapse stop and the passage
    log of the module docstring. ``steps_left``: steps this solve may take; ``log``: the
    passages of the run so far."""

    controller: diffrax.PIDController
    steps_left: jnp.ndarray
    dt_min: jnp.ndarray
    log: PassageLog

    @property
    def rtol(self):
        return self.controller.rtol

    @property
    def atol(self):
        return self.controller.atol

    @property
    def norm(self):  # pyright: ignore[reportIncompatibleMethodOverride]
        return self.controller.norm

    def wrap(self, direction):
        return eqx.tree_at(lambda g: g.controller, self, self.controller.wrap(direction))

    def init(self, terms, t0, t1, y0, dt0, args: Segment, func, error_order):
        first_t1, inner = self.controller.init(terms, t0, t1, y0, dt0, args, func, error_order)
        state = GuardState(inner=inner, steps=jnp.zeros((), jnp.int32),
                           next_dt=jnp.asarray(first_t1 - t0), sign=args.sign, log=self.log)
        return first_t1, state

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args: Segment, y_error, error_order,
                        controller_state: GuardState):
        keep, next_t0, next_t1, made_jump, inner, result = self.controller.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state.inner)
        steps = controller_state.steps + 1
        dt = next_t1 - next_t0
        floor = jnp.maximum(self.dt_min,
                            ROUNDOFF_ULPS * jnp.finfo(jnp.result_type(dt)).eps * jnp.abs(next_t0))
        ok = diffrax.is_okay(result)
        collapsing = (dt < floor) & (dt < t1 - t0)
        result = diffrax.RESULTS.where(ok & collapsing, diffrax.RESULTS.dt_min_reached, result)
        ok = diffrax.is_okay(result)
        result = diffrax.RESULTS.where(ok & (steps >= self.steps_left),
                                       diffrax.RESULTS.max_steps_reached, result)

        old = controller_state
        # The sign of det J at every step end; where it changed, the crossing agents' joint
        # states at both ends of the step. The crossing time is found after the solve from
        # them, so the compiled program holds no second copy of the kinematics.
        det = flat_measures(args.problem, y1_candidate)
        after = jnp.where(det > 0, 1.0, jnp.where(det < 0, -1.0, old.sign))
        crossed = keep & (after != old.sign) & ~args.watched
        # Once the log is full, passages are only counted.
        log = jax.lax.cond(
            jnp.any(crossed) & ~old.log.full,
            lambda: old.log.record(crossed, t0, t1, y0, y1_candidate, old.sign, args),
            lambda: old.log.count(crossed))
        state = GuardState(inner=inner, steps=steps, next_dt=dt,
                           sign=jnp.where(keep, after, old.sign), log=log)
        return keep, next_t0, next_t1, made_jump, state, result


def refine_passages(log, arms) -> np.ndarray:
    """Crossing times of the passages in ``log`` (a :class:`PassageLog`; any leading run
    axes), in its shape: the zero of det J along the cubic Hermite interpolant of the
    agent's joint angles over its step (values and velocities at both ends), by bisection.
    NaN for empty slots. The interpolant's error is O(h^4 q^(4)) over a step of length h
    (1.6e-10 s against scipy's event location on paper-fig4, tests). A small program of its
    own, compiled once per arm model and log size, so the solve holds no second copy of the
    kinematics. ``arms``: the network's stacked arms."""
    agent = np.asarray(log.agent)
    if not np.any(agent >= 0):
        return np.full(agent.shape, np.nan)
    n_dof = np.shape(log.q0)[-1]

    def flat(a, *tail):
        return jnp.asarray(np.asarray(a, dtype=float).reshape(-1, *tail))

    times = _refine(flat(log.t0), flat(log.t1), jnp.asarray(agent.reshape(-1)),
                    flat(log.before), flat(log.q0, n_dof), flat(log.dq0, n_dof),
                    flat(log.q1, n_dof), flat(log.dq1, n_dof), arms)
    return np.asarray(times).reshape(agent.shape)


@jax.jit
def _refine(t0, t1, agent, before, q0, dq0, q1, dq1, arms):
    arm = jax.tree_util.tree_map(lambda leaf: leaf[jnp.maximum(agent, 0)]
                                 if jnp.ndim(leaf) else leaf, arms)
    h = jnp.where(agent >= 0, t1 - t0, 1.0)
    n_dof = q0.shape[-1]

    def signed_det(t):
        s = ((t - t0) / h)[:, None]
        q = ((2 * s**3 - 3 * s**2 + 1) * q0 + (s**3 - 2 * s**2 + s) * h[:, None] * dq0
             + (-2 * s**3 + 3 * s**2) * q1 + (s**3 - s**2) * h[:, None] * dq1)
        jac = arm.kinematics_rows([q[:, j] for j in range(n_dof)])[1]
        # Unscaled: J_s of the watch (solver.singular_length) scales rows and columns by
        # positive numbers, which moves neither the zero of det J nor its sign.
        return before * jacobian_measure(jac)

    def halve(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        positive = signed_det(mid) > 0
        return jnp.where(positive, mid, lo), jnp.where(positive, hi, mid)

    lo, hi = jax.lax.fori_loop(0, REFINE_ITERATIONS, halve, (t0, t0 + h))
    return jnp.where(agent >= 0, 0.5 * (lo + hi), jnp.nan)
