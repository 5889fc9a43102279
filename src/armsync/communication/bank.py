"""A bank of channels: one group of senders broadcasting to their receivers over a
:class:`armsync.communication.links.Link`, as a state the solver carries and events that
change it.

The leader's bank has one sender (the leader) and one receiver channel per agent; the
neighbours' bank has one sender per agent and one receiver channel per edge j -> i. Per
sender the state keeps the last payload sent, its time stamp, the message count and the
next scheduled send; per receiver channel the payload it uses and its time stamp, one
message in flight (payload, time stamp, arrival time; inf: none), and counts of messages
delivered and lost. :data:`FIELDS` lists them; :func:`pack`/:func:`unpack` turn them into
the law's flat state and back.

An event (:meth:`Bank.fire`) first delivers the messages due, then lets every sender whose
trigger has reached the event's level send: all the senders due at one instant send at that
instant (time rules share their instants; state rules cross alone).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from armsync.communication import predictors
from armsync.communication.links import TIME_TOL, TIMED, Link

# What each send does on a receiver channel, as kept in the message log.
NOTHING, DELIVERED, IN_FLIGHT, LOST = 0, 1, 2, 3
# A state trigger at or above -TRIGGER_TOL at an event counts as reached (its crossing is
# located to ~1e-10 s, so its value there is of that order times its rate).
TRIGGER_TOL = 1e-9


def fields(n_senders: int, n_channels: int, payload: int, *, dynamic=False, burst=False):
    """(name, shape) of a bank's state, in order: the dynamic rule's eta and the burst
    states only where used (every entry of the state enters the solver's RMS error norm)."""
    return ((("sent", (n_senders, payload)), ("sent_t", (n_senders,)),
             ("count", (n_senders,)), ("next_t", (n_senders,)))
            + ((("eta", (n_senders,)),) if dynamic else ())
            + ((("bad", (n_channels,)),) if burst else ())
            + (
            ("heard", (n_channels, payload)), ("heard_t", (n_channels,)),
            ("flight", (n_channels, payload)), ("flight_t", (n_channels,)),
            ("flight_at", (n_channels,)), ("delivered", (n_channels,)),
            ("lost", (n_channels,))))


def size_of(layout) -> int:
    total = 0
    for _, shape in layout:
        count = 1
        for d in shape:
            count *= d
        total += count
    return total


def unpack(vector, layout, prefix: str = "") -> dict:
    """The named arrays of ``layout`` from the start of ``vector``; also returns the rest."""
    out, at = {}, 0
    for name, shape in layout:
        count = size_of(((name, shape),))
        out[prefix + name] = vector[at:at + count].reshape(shape)
        at += count
    return out, vector[at:]


def pack(state: dict, layout, prefix: str = "") -> jnp.ndarray:
    return jnp.concatenate([jnp.ravel(state[prefix + name]) for name, _ in layout])


class Bank(eqx.Module):
    """Senders, their receiver channels (``source[r]``: the sender of channel r) and the
    link. ``dim`` is the size of the value sent (its position part for the leader), S and
    C the receivers' exosystem model for ``predictor = "model"``."""

    link: Link
    source: jnp.ndarray
    n_senders: int = eqx.field(static=True)
    dim: int = eqx.field(static=True)
    payload_size: int = eqx.field(static=True)
    S: jnp.ndarray | None = None
    C: jnp.ndarray | None = None

    @property
    def n_channels(self) -> int:
        return int(self.source.shape[0])

    @property
    def layout(self):
        return fields(self.n_senders, self.n_channels, self.payload_size,
                      dynamic=self.link.rule == "dynamic", burst=self.link.burst)

    def initial(self, t0, payload) -> dict:
        """Message 0: every receiver has the senders' value at t0."""
        payload = self.link.quantise(payload)
        cs, cr = self.n_senders, self.n_channels
        t = jnp.full((cs,), t0)
        link = self.link
        # Samples at t0 + offset + k period; one at t0 itself is message 0.
        if link.rule == "periodic":
            first = t + jnp.where(link.offset > 0, link.offset, link.period)
        elif link.rule == "self":
            first = t + link.self_interval(self._size(payload))
        else:
            first = link.next_after(t, jnp.arange(cs), jnp.zeros(cs))
        extra = {}
        if link.rule == "dynamic":
            extra["eta"] = jnp.full((cs,), 1.0) * link.eta0
        if link.burst:
            extra["bad"] = jnp.zeros(cr)
        return dict(sent=payload, sent_t=t, count=jnp.zeros(cs), next_t=first, **extra,
                    heard=payload[self.source], heard_t=jnp.full((cr,), t0),
                    flight=jnp.zeros((cr, self.payload_size)), flight_t=jnp.zeros(cr),
                    flight_at=jnp.full((cr,), jnp.inf), delivered=jnp.zeros(cr),
                    lost=jnp.zeros(cr))

    def believed(self, state, t):
        """(x^, x^') the senders know their receivers use (from what they last sent)."""
        return predictors.predict(self.link.predictor, state["sent"], state["sent_t"], t,
                                  self.dim, self.S, self.C)

    def received(self, state, t):
        """(x^, x^') each receiver channel uses at t, each (C_r, dim)."""
        return predictors.predict(self.link.predictor, state["heard"], state["heard_t"], t,
                                  self.dim, self.S, self.C)

    def _size(self, payload):
        """|x| of each sender's value from its payload (the position part)."""
        return jnp.sqrt(jnp.sum(payload[..., :self.dim] ** 2, axis=-1))

    def budget(self, state, t, value):
        """(C_s,) threshold + relative |x| - |x - x^|: what the error may still grow."""
        link = self.link
        guess, _ = self.believed(state, t)
        error = jnp.sqrt(jnp.sum((value - guess) ** 2, axis=-1))
        size = jnp.sqrt(jnp.sum(value**2, axis=-1))
        return link.threshold_at(t) + link.relative * size - error

    def send_values(self, state, t, value):
        """(C_s,) send triggers; a sender sends when its value reaches 0 (-inf: never).
        ``value``: (C_s, dim) the senders' values now."""
        link = self.link
        if link.streams:
            return jnp.full((self.n_senders,), -jnp.inf)
        dwell = t - state["sent_t"] - link.min_interval
        if link.rule in TIMED:
            g = t - state["next_t"]
        elif link.rule == "dynamic":
            g = jnp.minimum(-(state["eta"] + link.theta * self.budget(state, t, value)),
                            dwell)
        else:
            g = jnp.minimum(-self.budget(state, t, value), dwell)
        if link.refresh is not None and link.rule not in TIMED:
            g = jnp.maximum(g, t - state["sent_t"] - link.refresh)
        # A sender with no receiver channel (an agent without out-edges) has nobody to
        # tell: its rule would only restart the solve.
        heard_by = jnp.zeros(self.n_senders, bool).at[self.source].set(True)
        return jnp.where(heard_by, g, -jnp.inf)

    def arrival_values(self, state, t):
        """(C_r,) t - arrival time of the message in flight (-inf: none)."""
        return t - state["flight_at"]

    def trigger(self, state, t, value):
        """The bank's scalar trigger: its first send or arrival crosses 0 upwards."""
        return jnp.maximum(jnp.max(self.send_values(state, t, value), initial=-jnp.inf),
                           jnp.max(self.arrival_values(state, t), initial=-jnp.inf))

    def deliver(self, state, t):
        """Messages due at t delivered. Returns (state, (C_r,) arrived flags)."""
        arrived = self.arrival_values(state, t) >= -TIME_TOL
        new = dict(state)
        new["heard"] = jnp.where(arrived[:, None], state["flight"], state["heard"])
        new["heard_t"] = jnp.where(arrived, state["flight_t"], state["heard_t"])
        new["flight_at"] = jnp.where(arrived, jnp.inf, state["flight_at"])
        new["delivered"] = state["delivered"] + arrived
        return new, arrived

    def send(self, state, t, value, payload, level):
        """Senders whose trigger is at or above ``min(level, 0)`` (``level``: the event's
        highest trigger over all banks) send ``payload`` (C_s, P) now. Returns (state,
        (C_r,) codes: NOTHING, DELIVERED, IN_FLIGHT or LOST)."""
        link = self.link
        g = self.send_values(state, t, value)
        tol = TIME_TOL if link.rule in TIMED else TRIGGER_TOL
        fired = (g >= jnp.minimum(level, 0.0) - tol) & jnp.isfinite(g)
        payload = link.quantise(payload)
        count = state["count"] + fired
        new = dict(state)
        new["count"] = count
        new["sent"] = jnp.where(fired[:, None], payload, state["sent"])
        new["sent_t"] = jnp.where(fired, t, state["sent_t"])
        if link.rule == "self":  # computed from the state at the send
            following = t + link.self_interval(self._size(payload))
        else:
            following = link.next_after(state["next_t"], jnp.arange(self.n_senders), count)
        new["next_t"] = jnp.where(fired, following, state["next_t"])
        receiver = jnp.arange(self.n_channels)
        number = count[self.source]
        sent = fired[self.source]
        lost, bad = link.lost(receiver, number, state.get("bad"))
        lost = sent & lost
        if link.burst:
            new["bad"] = jnp.where(sent, bad, state["bad"])
        delay = link.delays(receiver, number)
        now = sent & ~lost & (delay <= 0)
        later = sent & ~lost & (delay > 0)
        mine = payload[self.source]
        new["heard"] = jnp.where(now[:, None], mine, state["heard"])
        new["heard_t"] = jnp.where(now, t, state["heard_t"])
        new["delivered"] = state["delivered"] + now
        new["flight"] = jnp.where(later[:, None], mine, state["flight"])
        new["flight_t"] = jnp.where(later, t, state["flight_t"])
        new["flight_at"] = jnp.where(later, t + delay, state["flight_at"])
        new["lost"] = state["lost"] + lost
        codes = jnp.where(now, DELIVERED, jnp.where(later, IN_FLIGHT,
                                                    jnp.where(lost, LOST, NOTHING)))
        return new, codes

    def restart_stream(self, state, t, payload):
        """The stream stops (rest time): receivers keep predicting from its last value."""
        payload = self.link.quantise(payload)
        new = dict(state)
        new["sent"], new["sent_t"] = payload, jnp.full((self.n_senders,), t)
        new["heard"] = payload[self.source]
        new["heard_t"] = jnp.full((self.n_channels,), t)
        return new

    def rate(self, state, t=None, value=None) -> dict:
        """d state / dt: the copies of w run the exosystem (``model``), the dynamic rule's
        eta' = -beta eta + budget (needs ``t`` and the senders' ``value``), the rest is
        held."""
        out = {k: jnp.zeros_like(v) for k, v in state.items()}
        if self.link.predictor == "model":
            for k in ("sent", "heard", "flight"):
                out[k] = predictors.copy_rate("model", state[k], self.S)
        if self.link.rule == "dynamic":
            out["eta"] = -self.link.beta * state["eta"] + self.budget(state, t, value)
        return out
