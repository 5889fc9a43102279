"""The control-law interface and its registry.

A law is an equinox Module that subclasses :class:`AbstractLaw` and is registered under its
``[control] law`` name with :func:`register_law`. The engine calls only this surface:

- :meth:`AbstractLaw.torques`: the coupling and control torques of every agent, on rows;
- :meth:`AbstractLaw.inverse_in_use`: which agents' J_i^{-1} enters the right-hand side (the
  singular watch follows it, docs/scenarios.md);
- its own **state** beyond (q, dq): ``state_size`` numbers appended to the solver's flat
  state, with the rate :meth:`AbstractLaw.state_rate` (zero: a held value, changed only at
  the law's events) and a start :meth:`AbstractLaw.initial_state`;
- its **trigger**: :meth:`AbstractLaw.trigger` is a scalar whose up-crossing through zero is
  an event, located by the solver's root finder (not on a grid); at the event
  :meth:`AbstractLaw.on_trigger` maps the law's state to its new value and the solve goes on
  from there (a non-terminal event, in the same compiled program), and
  :meth:`AbstractLaw.log_entry` says what to keep of it (a message log). Known switching
  instants (work/rest) stay the schedule's, and :meth:`AbstractLaw.at_switch` may act on
  them; terminal stops stay the engine's (singular, speed, ...);
- ``VARIABLE``: the parameters a batch may vary, by name, each per agent or shared;
- :attr:`AbstractLaw.jacobian_inverse`: which inverse of J it uses, for checks and messages.

Every method sees the network at one instant as a :class:`LawInputs` and the law's state as
a (state_size,) array ``state``. Every state-dependent
trigger needs a minimum time between events of its own making (a dead band, a dwell time),
so that no run can chatter: the engine counts events against the step budget.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Mapping
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from armsync.registry import register_kind

__all__ = ["LAW_KINDS", "AbstractLaw", "LawContext", "LawInputs", "RunRecord", "register_law"]


class LawInputs(eqx.Module):
    """What a law sees of the network at one instant, on the engine's row layout.

    Attributes:
        t: the time [s]; work: the schedule's flag (1.0 work time, 0.0 rest time).
        q, dq: lists of n arrays of shape (N,), joint angles and speeds.
        x, dx: lists of m arrays of shape (N,), task positions and velocities.
        jac: m lists of n arrays of shape (N,), the task Jacobians.
        xd, dxd: (m,) the leader's x_d and x_d' (the true ones: what a law passes on to the
            agents is its business, e.g. through channels).
        ddxd: (m,) x_d'', or None on the right-hand side (only triggers and events get it).
        coupling: the digraph (:class:`armsync.control.pinning.EdgeCoupling`).
        arms: the stacked arms (:class:`armsync.robots.base.AbstractArm`), for a law that
            evaluates kinematics elsewhere than at q (a measurement with noise).
        held: None (the exact s_j on every edge), or n arrays of shape (E,), zero in
            value: a law with :attr:`AbstractLaw.EDGE_COUPLED` then hears on edge e = (j ->
            i) the value s_j with no derivative through it, plus ``held[.][e]``. The value
            is unchanged; derivatives see agent i's field with its neighbours' s_j held,
            and its dependence on what it hears through ``held`` (the stiff path's
            structured Jacobian, :mod:`armsync.engine.jacobian`).
    """

    t: jnp.ndarray
    work: jnp.ndarray
    q: list
    dq: list
    x: list
    dx: list
    jac: list
    xd: jnp.ndarray
    dxd: jnp.ndarray
    ddxd: jnp.ndarray | None
    coupling: eqx.Module
    arms: eqx.Module | None = None
    held: list | None = None


class AbstractLaw(eqx.Module):
    """One control law for all N agents (gains as arrays with an agent axis)."""

    kind: ClassVar[str]
    # Parameters a batch may vary: attribute name (dotted for a field of a field) ->
    # "agent" ((N,) per run) or "shared" (one value per run).
    VARIABLE: ClassVar[Mapping[str, str]] = {}
    # True when the law has a state-dependent trigger (the engine then watches it).
    TRIGGERED: ClassVar[bool] = False
    # True when the law's events may set the joint speeds (impulses, :meth:`jump`).
    JUMPS: ClassVar[bool] = False
    # True when every agent applies its feedback gain k_i (each agent tracks a reference
    # of its own), not only the pinned ones: ``control.k`` is then > 0 for every agent.
    FEEDBACK_EVERY_AGENT: ClassVar[bool] = False
    # False when the law runs all the time and refuses a work/rest [schedule].
    USES_SCHEDULE: ClassVar[bool] = True
    # True when agent i's torques read another agent j only through s_j on an edge j -> i,
    # and only through the weighted sum of what i hears (sum_j a_ij s_j, taken from
    # what it hears is shifted by ``LawInputs.held`` when that is given): the stiff path then forms the Jacobian from
    # per-agent blocks and the edges (armsync.engine.jacobian) instead of column by column.
    # Inherited like any ClassVar: a subclass that reads its neighbours otherwise (its own
    # torques, a state) must set it to False again, or its stiff-path Jacobian is wrong.
    EDGE_COUPLED: ClassVar[bool] = False

    @abc.abstractmethod
    def torques(self, inputs: LawInputs, state=None, unit=None):
        """(coupling torque, u, s), each a list of n arrays of shape (N,), at one instant;
        ``state`` is the law's state ((state_size,)); ``unit`` a 1.0 that XLA cannot fold
        (:func:`armsync._fastmath.materialize`), for values worth computing once."""

    @abc.abstractmethod
    def inverse_in_use(self, work, coupling, state=None) -> jnp.ndarray:
        """(N,) bool: agents whose J_i^{-1} enters the torques at work flag ``work``."""

    @property
    def jacobian_inverse(self) -> str:
        """Which inverse of J the torques use, ``"exact"`` or ``"damped"``: the start check
        refuses |det J| = 0 only for the exact one, and statuses suggest the damped one."""
        return "exact"

    def reference(self, inputs: LawInputs, state=None):
        """The x_d each agent tracks (m rows of shape (N,)): its own estimate or prediction
        of the leader's, or ``None`` when every agent tracks the true x_d. The engine saves
        it (``Result.reference``) for the estimation error ||x^_d,i - x_d||."""
        return None

    def gravity_compensation(self, inputs: LawInputs, unit=None):
        """The gravity torque the law adds (n rows), from its own model of the arms, or
        ``None`` when it compensates with the plant's own g(q): the two then cancel exactly
        and the engine integrates M ddq + C dq = tau_c + u (the paper's plant)."""
        return None

    def state_size(self, network) -> int:
        """How many numbers of state the law keeps (0: none) for ``network``
        (:class:`armsync.engine.closed_loop.Network`: ``n_agents``, ``n_dof``,
        ``arms.task_dim``, ``coupling``)."""
        return 0

    def initial_state(self, inputs: LawInputs) -> jnp.ndarray:
        """(state_size,) at t0 (``inputs`` at t0, ``ddxd`` given)."""
        return jnp.zeros((0,))

    def state_rate(self, inputs: LawInputs, state) -> jnp.ndarray:
        """d state / dt between events: zero (a held value) unless the law says otherwise."""
        return jnp.zeros_like(state)

    def at_switch(self, inputs: LawInputs, state) -> jnp.ndarray:
        """The law's state on entering a segment of the schedule (``inputs.work`` is the new
        segment's flag): unchanged unless the law acts at the schedule's switching instants."""
        return state

    def trigger(self, inputs: LawInputs, state):
        """A scalar whose up-crossing through 0 is an event (only when ``TRIGGERED``)."""
        raise NotImplementedError(f"{type(self).__name__} has no trigger")

    def on_trigger(self, inputs: LawInputs, state) -> jnp.ndarray:
        """The law's state just after an event at ``inputs.t``."""
        raise NotImplementedError(f"{type(self).__name__} has no trigger")

    def jump(self, inputs: LawInputs, state) -> list:
        """The joint speeds just after an event at ``inputs.t`` (n rows of (N,); only when
        ``JUMPS``), from the law's state before the event: ``inputs.dq`` where nothing
        jumps. q is continuous through it."""
        return inputs.dq

    def log_size(self, network) -> int:
        """Numbers the engine keeps per event (:meth:`log_entry`); 0: only its time."""
        return 0

    def log_entry(self, inputs: LawInputs, before, after) -> jnp.ndarray:
        """(log_size,) to keep for an event at ``inputs.t`` that took the law's state from
        ``before`` to ``after`` (e.g. which channels sent a message)."""
        return jnp.zeros((0,))

    def communication(self, run):
        """What crossed the network in a finished run
        (:class:`armsync.communication.log.CommunicationLog`), or None if the law does not
        say. ``run`` (:class:`RunRecord`) has what the engine kept."""
        return None


@dataclasses.dataclass(frozen=True)
class LawContext:
    """What a law's table may be checked against when it is built from a scenario
    (``from_spec(spec, options, field, context)``): the digraph as an
    :class:`armsync.control.pinning.EdgeCoupling`, the arms' joints and task dimension, x_d
    and the horizon; ``model_arms(overrides, field)`` builds the stacked arms of a
    controller's model (each robot's table with ``overrides[name]`` on top), or is None."""

    coupling: object
    n_dof: int
    task_dim: int
    desired: object
    t_span: tuple[float, float]
    model_arms: object = None


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """What the engine kept of a finished run for :meth:`AbstractLaw.communication`.

    Attributes:
        t0, t_end: where the run started and ended [s]; work_time: seconds of work time
            in [t0, t_end] (the schedule's).
        event_times: (K,) the logged events' times; event_log: (K, log_size) their entries
            (the first ``solver.event_log`` of those with a non-zero entry); events: how
            many such events there were in all.
        final_state: the law's state at t_end.
        coupling: the digraph (:class:`armsync.control.pinning.EdgeCoupling`); task_dim,
            n_dof: the arms' task dimension and joints.
        desired, t1: x_d and the end of the horizon (for bounds over it).
    """

    t0: float
    t_end: float
    work_time: float
    event_times: np.ndarray
    event_log: np.ndarray
    events: int
    final_state: np.ndarray
    coupling: object
    task_dim: int
    n_dof: int
    desired: object = None
    t1: float | None = None


# Registered laws by their [control] law name.
LAW_KINDS: dict[str, type[AbstractLaw]] = {}


def register_law(cls: type[AbstractLaw]) -> type[AbstractLaw]:
    """Class decorator: make ``cls`` the law of ``[control] law = cls.kind``."""
    return register_kind(LAW_KINDS, cls, AbstractLaw)
