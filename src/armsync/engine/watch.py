"""What stops a run: the margins the engine watches, each > 0 while the run may go on.

- speed: 1 - max |dq| / speed_limit (-1 for a non-finite state), a blow-up of the arms;
- desired: 1 - max(|x_d|, |x_d'|, |x_d''|) / desired_limit (-1 if any is non-finite), a
  trajectory that explodes or has a pole;
- singular: min over the watched agents of sign_i det J_i / threshold - 1, where the watched
  agents are those whose J_i^{-1} the law uses in this segment
  (:meth:`armsync.control.PinningControl.inverse_in_use`) and sign_i is the sign of det J_i
  at the segment's start. The signed determinant catches an arm that steps straight
  through a singular configuration within one solver step (det J changes sign between two
  step ends and never sits near the threshold at one), and taking the sign again at every
  segment start lets an arm change its elbow branch while nothing uses its inverse.

Each margin is continuous in t within a segment, so its downward crossing of 0 is located by
bisection on the solver's interpolant, and it holds as a level at each segment's start
(checked there, before the segment is solved).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from armsync.engine.closed_loop import Segment, desired_derivatives, flat_measures


class Margins(NamedTuple):
    speed: jnp.ndarray
    desired: jnp.ndarray
    singular: jnp.ndarray


def margins(t, v, segment: Segment, *, watch: bool, det=None, desired=None) -> Margins:
    """The three stop margins at (t, flat v) (module docstring), with the limits of
    ``segment.limits``; scalars. ``watch``: the singular watch is on. ``det`` (the agents'
    signed Jacobian measures at v) and ``desired`` ((3, m): x_d, x_d', x_d'' at t), if
    already computed."""
    limits = segment.limits
    speed_limit, desired_limit = limits.speed_limit, limits.desired_limit
    network = segment.problem.network
    m = network.n_agents * network.n_dof
    finite = jnp.all(jnp.isfinite(v[:2 * m]))
    speed = jnp.where(finite, 1.0 - jnp.max(jnp.abs(v[m:2 * m])) / speed_limit, -1.0)
    xd = jnp.stack(desired_derivatives(segment.problem.desired, t)) if desired is None \
        else desired
    desired = jnp.where(jnp.all(jnp.isfinite(xd)), 1.0 - jnp.max(jnp.abs(xd)) / desired_limit,
                        -1.0)
    if watch:
        if det is None:
            det = flat_measures(segment.problem, v)
        per_agent = jnp.where(segment.watched, segment.sign * det / limits.threshold - 1.0,
                              1.0)
        singular = jnp.min(jnp.where(jnp.isnan(per_agent), -1.0, per_agent))
    else:
        singular = jnp.ones((), v.dtype)
    return Margins(speed, desired, singular)


def stop_value(margin: Margins):
    """The event's value: the smallest margin (its first root is the first stop)."""
    return jnp.minimum(jnp.minimum(margin.speed, margin.desired), margin.singular)
