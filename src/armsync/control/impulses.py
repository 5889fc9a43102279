"""Impulsive control for :class:`armsync.control.networked.NetworkedControl`
(``[control.impulses]``).

At the instants t0 + k ``period`` (k = 1, 2, ...) every agent's joint velocity jumps:

    dq_i+ = dq_i - gain b_i s_i + coupling sum_j a_ij (s^_ij - s_i)

with b_i = 1 for a pinned agent, s_i the sliding variable of eq. (6) from the x^_d it has,
and s^_ij what agent i has of s_j. It is the impulse of a torque M_i (dq_i+ - dq_i)
delta(t - t_k): q is continuous, dq jumps. ``gain = 1`` puts a pinned agent's joint
velocity on its reference velocity r_i of eq. (5) at once (s_i+ = 0 with the exact
inverse); ``gain`` in (0, 2) shrinks |s_i| at each impulse. The effort integral counts the
continuous torques only (an impulse has no finite |u|^2). With ``control.continuous_torque
= false`` the impulses are the only control (impulsive control proper); otherwise they add
to law (9)/(28). The period is refused below the horizon's time resolution and above
``MAX_INSTANTS`` impulses (:func:`armsync.validate.time_value`), as a sampling period is
(:mod:`armsync.control.sampling`).

At an instant with messages the order is: arrivals, the leader's sends, the impulse (with
the x_d just received), the agents' sends of s_j (after the jump), the control sample.
"""

from __future__ import annotations

from collections.abc import Mapping

import equinox as eqx
import jax.numpy as jnp

from armsync.communication.links import TIME_TOL
from armsync.errors import ScenarioError
from armsync.validate import no_unknown, real, time_value

IMPULSE_KEYS = frozenset({"period", "gain", "coupling"})


class Impulses(eqx.Module):
    """Impulse instants and gains (module docstring)."""

    period: jnp.ndarray
    gain: jnp.ndarray
    coupling: jnp.ndarray

    @classmethod
    def from_table(cls, table, field: str, t_span=None) -> Impulses:
        """The impulses of ``[control.impulses]``, validated; ``t_span`` the horizon (t0, t1),
        which the period must resolve and not divide into more than ``MAX_INSTANTS``
        impulses (:func:`armsync.validate.time_value`; None: only ``TIME_TOL`` is checked)."""
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{field} = {table!r}: expected a table")
        no_unknown(table, field, IMPULSE_KEYS, error=ScenarioError)
        if "period" not in table:
            raise ScenarioError(f"{field}.period: missing; the time between impulses [s]")
        period = time_value(table["period"], f"{field}.period", t_span=t_span, floor=TIME_TOL,
                            error=ScenarioError, instants="impulses",
                            hint="use a longer period or a shorter horizon")
        gain = real(table.get("gain", 1.0), f"{field}.gain", error=ScenarioError, ge=0)
        if gain >= 2:
            raise ScenarioError(f"{field}.gain = {gain:g}: expected a number in [0, 2) (2 "
                                "and above flip s_i to the other side or further)")
        coupling = real(table.get("coupling", 0.0), f"{field}.coupling",
                        error=ScenarioError, ge=0)
        return cls(period=jnp.asarray(period), gain=jnp.asarray(gain),
                   coupling=jnp.asarray(coupling))

    def jumped(self, dq, s, neighbour_s, pinned, coupling):
        """The joint speeds after an impulse (rows): ``s`` the agents' s (n rows),
        ``neighbour_s`` what each edge's receiver has of its sender's s (n rows of (E,))."""
        out = []
        for j in range(len(dq)):
            consensus = coupling.consensus_of(s[j], neighbour_s[j])
            out.append(dq[j] - self.gain * pinned * s[j] + self.coupling * consensus)
        return out
