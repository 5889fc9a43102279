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
  from there (a non-terminal event, in the same compiled program). Known switching instants
  (work/rest) stay the schedule's; terminal stops stay the engine's (singular, speed, ...);
- ``VARIABLE``: the parameters a batch may vary, by name, each per agent or shared;
- :attr:`AbstractLaw.jacobian_inverse`: which inverse of J it uses, for checks and messages.

The torques see the law's state as a (state_size,) array ``state``. Every state-dependent
trigger needs a minimum time between events of its own making (a dead band, a dwell time),
so that no run can chatter: the engine counts events against the step budget.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from armsync.registry import register_kind

__all__ = ["LAW_KINDS", "AbstractLaw", "register_law"]


class AbstractLaw(eqx.Module):
    """One control law for all N agents (gains as arrays with an agent axis)."""

    kind: ClassVar[str]
    # Parameters a batch may vary: attribute name -> "agent" ((N,) per run) or "shared"
    # (one value per run).
    VARIABLE: ClassVar[Mapping[str, str]] = {}
    # True when the law has a state-dependent trigger (the engine then watches it).
    TRIGGERED: ClassVar[bool] = False

    @abc.abstractmethod
    def torques(self, work, x, dx, dq, jac, xd, dxd, coupling, state=None, unit=None):
        """(coupling torque, u, s), each a list of n arrays of shape (N,), at one instant:
        ``work`` the schedule's flag, ``x``/``dx`` m rows of task positions and velocities,
        ``dq`` n rows of joint speeds, ``jac`` m lists of n rows, ``xd``/``dxd`` (m,) the
        desired trajectory, ``coupling`` the digraph
        (:class:`armsync.control.pinning.EdgeCoupling`), ``state`` the law's state."""

    @abc.abstractmethod
    def inverse_in_use(self, work, coupling, state=None) -> jnp.ndarray:
        """(N,) bool: agents whose J_i^{-1} enters the torques at work flag ``work``."""

    @property
    def jacobian_inverse(self) -> str:
        """Which inverse of J the torques use, ``"exact"`` or ``"damped"``: the start check
        refuses |det J| = 0 only for the exact one, and statuses suggest the damped one."""
        return "exact"

    def state_size(self, n_agents: int, task_dim: int) -> int:
        """How many numbers of state the law keeps (0: none)."""
        return 0

    def initial_state(self, t0, x0, xd0, dxd0) -> jnp.ndarray:
        """(state_size,) at t0; ``x0`` m rows of the agents' task positions."""
        return jnp.zeros((0,))

    def state_rate(self, t, x, dx, xd, dxd, state) -> jnp.ndarray:
        """d state / dt between events: zero (a held value) unless the law says otherwise."""
        return jnp.zeros_like(state)

    def trigger(self, t, x, dx, xd, dxd, state):
        """A scalar whose up-crossing through 0 is an event (only when ``TRIGGERED``)."""
        raise NotImplementedError(f"{type(self).__name__} has no trigger")

    def on_trigger(self, t, x, dx, xd, dxd, state) -> jnp.ndarray:
        """The law's state just after an event at t."""
        raise NotImplementedError(f"{type(self).__name__} has no trigger")


# Registered laws by their [control] law name.
LAW_KINDS: dict[str, type[AbstractLaw]] = {}


def register_law(cls: type[AbstractLaw]) -> type[AbstractLaw]:
    """Class decorator: make ``cls`` the law of ``[control] law = cls.kind``."""
    return register_kind(LAW_KINDS, cls, AbstractLaw)
