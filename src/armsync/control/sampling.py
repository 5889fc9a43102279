"""Sampled-data control and the plant's limits, for :class:`armsync.control.networked.
NetworkedControl` (``[control.sampling]``, ``control.torque_limit``).

**Sampling.** A real controller computes its torques at a control rate from sampled
measurements and holds them until the next sample. With ``period`` h the law samples at
t0, t0 + h, t0 + 2h, ...: it measures q + n_q and q' + n_dq (zero-mean Gaussian noise with
standard deviations ``noise_q`` [rad] and ``noise_dq`` [rad/s], drawn per sample, agent and
joint from a counter-based generator seeded by ``seed``), computes the coupling and control
torques from the measurement and what its channels hold at that instant, and applies them
unchanged until the next sample (a zero-order hold). In rest time with ``rest = "off"`` the
held torques are not applied. The next sample is due at the scheduled instant plus h (no
drift), so h must exceed the precision of a located instant: a shorter h puts the next
sample at or before the one just taken, where the solver never sees a crossing again and
the first sample's torques are held for the rest of the run. The period is therefore
refused below the horizon's time resolution and above ``MAX_INSTANTS`` samples
(:func:`armsync.validate.time_value`).

**Saturation.** With ``torque_limit`` tau_max each joint's total torque
coupling_ij + u_ij is clipped to [-tau_max, tau_max]; the coupling torque is reported as
computed and u_ij as what is left of the clipped total (so the effort counts what acts).
"""

from __future__ import annotations

from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp

from armsync.communication.links import TIME_TOL
from armsync.errors import ScenarioError
from armsync.validate import is_integral, no_unknown, real, time_value

SAMPLING_KEYS = frozenset({"period", "noise_q", "noise_dq", "seed"})


class Sampler(eqx.Module):
    """Sample period and measurement noise (module docstring)."""

    period: jnp.ndarray
    noise_q: jnp.ndarray
    noise_dq: jnp.ndarray
    key: jnp.ndarray

    @classmethod
    def from_table(cls, table, field: str, t_span=None) -> Sampler:
        """The sampler of ``[control.sampling]``, validated; ``t_span`` the horizon (t0, t1),
        which the period must resolve and not sample more than ``MAX_INSTANTS`` times
        (:func:`armsync.validate.time_value`; None: only ``TIME_TOL`` is checked)."""
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{field} = {table!r}: expected a table")
        no_unknown(table, field, SAMPLING_KEYS, error=ScenarioError)
        if "period" not in table:
            raise ScenarioError(f"{field}.period: missing; the control period [s], e.g. 0.001")
        period = time_value(table["period"], f"{field}.period", t_span=t_span, floor=TIME_TOL,
                            error=ScenarioError, instants="control samples",
                            hint="use a longer period or a shorter horizon")
        noise_q = real(table.get("noise_q", 0.0), f"{field}.noise_q", error=ScenarioError,
                       ge=0)
        noise_dq = real(table.get("noise_dq", 0.0), f"{field}.noise_dq", error=ScenarioError,
                        ge=0)
        seed = table.get("seed", 0)
        if not is_integral(seed) or not 0 <= seed < 2**32:
            raise ScenarioError(f"{field}.seed = {seed!r}: expected an integer in 0..2**32-1")
        return cls(period=jnp.asarray(period), noise_q=jnp.asarray(noise_q),
                   noise_dq=jnp.asarray(noise_dq), key=jax.random.PRNGKey(int(seed)))

    def measure(self, q, dq, count):
        """(q + n_q, dq + n_dq) as rows, for sample number ``count``."""
        key = jax.random.fold_in(self.key, jnp.asarray(count, jnp.int32))
        kq, kdq = jax.random.split(key)
        shape = (len(q), q[0].shape[0])
        nq = self.noise_q * jax.random.normal(kq, shape)
        ndq = self.noise_dq * jax.random.normal(kdq, shape)
        return ([q[j] + nq[j] for j in range(len(q))],
                [dq[j] + ndq[j] for j in range(len(dq))])


def saturate(coupling, u, limit):
    """(coupling, u) with each joint's total clipped to [-limit, limit] (None: no limit)."""
    if limit is None:
        return coupling, u
    clipped = [jnp.clip(c + v, -limit, limit) for c, v in zip(coupling, u, strict=True)]
    return coupling, [total - c for total, c in zip(clipped, coupling, strict=True)]
