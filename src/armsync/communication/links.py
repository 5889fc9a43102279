"""A link: when a sender transmits on its channels, and what the network does to a message.

**When to send** (``rule``), for one sender broadcasting to its receivers:

- ``continuous``: streams all the time; receivers use the exact value (law (28));
- ``schedule``: streams in the schedule's work time and stops in rest time, as the paper's
  law (9); in rest time receivers predict from the value at the end of work;
- ``periodic``: samples at t0 + offset + k ``period``, k = 0, 1, ... (with offset 0 the
  first is message 0 at t0, the next at t0 + period);
- ``event``: sends when the receivers' prediction is off by more than ``threshold`` +
  ``relative`` |x| (the sender runs the receivers' predictor; |.| the Euclidean norm of the
  value, the position part for the leader), never sooner than ``min_interval`` after its
  last message. ``threshold_initial`` and ``threshold_time`` add a decaying part,
  threshold + threshold_initial exp(-(t - t0) / threshold_time) (the time-dependent
  threshold of Seyboth, Dimarogonas and Johansson, Automatica 49(1), 2013): coarse messages
  while a transient decays, fine ones after it. ``refresh`` (s) also sends when that long
  has passed since the last message, whatever the error: without acknowledgements it is
  what repairs a lost message once the sender's own error has stopped growing;
- ``random``: intervals drawn uniformly in [``min_interval``, ``max_interval``] (seeded);
- ``dynamic``: the event rule with an internal variable eta (Girard's dynamic triggering,
  IEEE TAC 2015): eta' = -``beta`` eta + (a + r |x| - |x - x^|), eta(t0) = ``eta0``, and a
  send when eta + ``theta`` (a + r |x| - |x - x^|) reaches 0: the error may exceed the
  threshold for a while, paid for by the budget eta has saved; with theta -> inf it is the
  static rule;
- ``self``: self-triggered, the leader only: at each send the next send time is computed as
  t + max(min_interval, ((p+1)! (a + r |x_d(t)|) / D_{p+1})^(1/(p+1))) with D_{p+1} the
  bound on |x_d^(p+1)| (:mod:`armsync.communication.theory`), so that the receivers' error
  stays below the threshold with no monitoring in between.

Every rule but the two streams keeps a minimum time between messages (``period`` or
``min_interval`` > 0), so no run can chatter (Zeno).

**What the network does**, per receiver and message: a delay, ``delay`` or uniform in
[``delay``, ``delay_max``]; a Bernoulli loss with probability ``loss``, or a two-state
(Gilbert-Elliott) burst loss (``[...burst]``: each receiver channel's state goes good -> bad
with probability ``enter`` and bad -> good with ``leave`` at each message, which is lost
with probability ``loss`` in the good state and ``loss_bad`` in the bad one); the messages listed
in ``drop`` lost (``[agent, number]`` on the leader's channels, ``[sender, receiver,
number]`` on the neighbours'); the payload rounded to multiples of
``quantum``. Message 0 is the value at t0, which every receiver has at t0 (never lost); a
sender numbers its later messages 1, 2, ... A message sent at t_s arrives at t_s + delay and
is used from then on, with its time stamp t_s (an extrapolating predictor makes up for the
delay). A channel holds one message in flight, so the delay must not exceed the minimum
time between messages. Random draws come from a counter-based generator (the seed, the
receiver and the message number), so the same seed gives the same run.

Every time field (period, offset, min_interval, max_interval, delay, delay_max, refresh,
threshold_time) is refused below the horizon's time resolution
(:func:`armsync.validate.time_value`: ``TIME_TOL``, or 2**20 float64 spacings at the
horizon's largest |t|): a shorter period's next instant would fall at or before the instant
just located, where no crossing is ever seen again and the sender stops for good. A period
(and a random rule's mean interval, a refresh) implying more than ``MAX_INSTANTS`` sends on
the horizon is refused too.
"""

from __future__ import annotations

from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync.communication.predictors import PREDICTORS
from armsync.errors import ArmsyncError, ScenarioError
from armsync.validate import is_integral, no_unknown, real, time_value, unknown_keys

RULES = ("continuous", "schedule", "periodic", "event", "random", "dynamic", "self")
STREAMS = ("continuous", "schedule")
LINK_KEYS = frozenset({"send", "predictor", "period", "offset", "threshold", "relative",
                       "min_interval", "max_interval", "delay", "delay_max", "loss", "drop",
                       "quantum", "seed", "beta", "theta", "eta0", "burst",
                       "threshold_initial", "threshold_time", "refresh"})
BURST_KEYS = frozenset({"enter", "leave", "loss_bad"})
# Rules whose next send instant is a time (the others cross a state threshold).
TIMED = ("periodic", "random", "self")
# The coarsest quantisation: the payload is rounded to multiples of quantum, so a value
# below quantum / 2 is sent as 0. x_d beyond solver.desired_limit (1e6 by default) stops a
# run, so a quantum above it zeroes nearly every message a run can carry (1e300 zeroed all).
QUANTUM_MAX = 1e6
# Two instants closer than this are one (the event location is good to ~1e-10 s).
TIME_TOL = 1e-9


class Link(eqx.Module):
    """The rule, predictor and network of one group of channels (module docstring)."""

    rule: str = eqx.field(static=True)
    predictor: str = eqx.field(static=True)
    period: jnp.ndarray
    offset: jnp.ndarray
    threshold: jnp.ndarray
    relative: jnp.ndarray
    min_interval: jnp.ndarray
    max_interval: jnp.ndarray
    delay: jnp.ndarray
    delay_max: jnp.ndarray
    loss: jnp.ndarray
    drop: jnp.ndarray          # (K, 2) int: (receiver index, message number) lost
    quantum: jnp.ndarray
    key: jnp.ndarray           # uint32 (2,), from the seed
    beta: jnp.ndarray = None   # dynamic rule
    theta: jnp.ndarray = None
    eta0: jnp.ndarray = None
    bound: jnp.ndarray = None  # self rule: D_{p+1}
    order: int = eqx.field(static=True, default=0)
    burst: bool = eqx.field(static=True, default=False)
    enter: jnp.ndarray = None  # burst loss: good -> bad, bad -> good, loss when bad
    leave: jnp.ndarray = None
    loss_bad: jnp.ndarray = None
    threshold_initial: jnp.ndarray = None  # decaying part of the threshold, and its time
    threshold_time: jnp.ndarray = None
    t0: jnp.ndarray = None
    refresh: jnp.ndarray = None  # event rules: send at least this often [s] (None: never)

    @property
    def streams(self) -> bool:
        return self.rule in STREAMS

    def threshold_at(self, t):
        """threshold + threshold_initial exp(-(t - t0) / threshold_time)."""
        if self.threshold_initial is None:
            return self.threshold
        return self.threshold + self.threshold_initial * jnp.exp(
            -(t - self.t0) / self.threshold_time)

    def draw(self, stream: int, who, number):
        """Uniform [0, 1) numbers for (``who``, ``number``) pairs, reproducible per seed."""
        base = jax.random.fold_in(self.key, stream)

        def one(w, k):
            return jax.random.uniform(jax.random.fold_in(jax.random.fold_in(base, w), k))

        return jax.vmap(one)(jnp.asarray(who, jnp.int32), jnp.asarray(number, jnp.int32))

    def next_after(self, t, sender, count):
        """The next send instant of a periodic or random sender after the one scheduled at
        ``t`` (the schedule's instant, not where the event was located: no drift)."""
        if self.rule == "periodic":
            return t + self.period
        u = self.draw(3, sender, count)
        return t + self.min_interval + (self.max_interval - self.min_interval) * u

    def quantise(self, payload):
        return jnp.where(self.quantum > 0, self.quantum * jnp.round(payload / jnp.where(
            self.quantum > 0, self.quantum, 1.0)), payload)

    def lost(self, receiver, number, bad):
        """((C_r,) bool: is message ``number`` to each ``receiver`` lost?, the channels'
        burst states after it; ``bad`` the states before)."""
        listed = jnp.any((self.drop[:, 0][None, :] == receiver[:, None])
                         & (self.drop[:, 1][None, :] == number[:, None]), axis=1)
        if not self.burst:
            return listed | (self.draw(1, receiver, number) < self.loss), bad
        move = self.draw(4, receiver, number)
        bad = jnp.where(bad > 0, move >= self.leave, move < self.enter)
        p = jnp.where(bad, self.loss_bad, self.loss)
        return listed | (self.draw(1, receiver, number) < p), bad.astype(float)

    def self_interval(self, size):
        """The self-triggered rule's wait after a send, with |x| = ``size``."""
        budget = self.threshold + self.relative * size
        fact = float(np.prod(np.arange(1, self.order + 2)))
        wait = (fact * budget / jnp.maximum(self.bound, 1e-300)) ** (1.0 / (self.order + 1))
        return jnp.maximum(wait, self.min_interval)

    def delays(self, receiver, number):
        return self.delay + (self.delay_max - self.delay) * self.draw(2, receiver, number)

    @classmethod
    def from_table(cls, table, field: str, *, n_receivers: int, receiver_names,
                   predictors=PREDICTORS, t_span=None, rules=RULES,
                   derivative_bound=None) -> Link:
        """A link from its TOML table (``[control.leader]`` or ``[control.neighbours]``),
        validated, every message naming the field. ``receiver_names`` turns a ``drop``
        entry's receiver (as the user writes it) into a receiver index."""
        if table is None:
            table = {}
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{field} = {table!r}: expected a table")
        unknown = unknown_keys(table, field, LINK_KEYS)
        if unknown:  # report the other keys' first problem with them
            known = {key: value for key, value in table.items() if key in LINK_KEYS}
            try:
                cls.from_table(known, field, n_receivers=n_receivers,
                               receiver_names=receiver_names, predictors=predictors,
                               t_span=t_span, rules=rules, derivative_bound=derivative_bound)
            except ArmsyncError as exc:
                unknown += exc.errors
            raise ScenarioError.listing(unknown)
        rule = table.get("send", "continuous")
        if rule not in rules:
            raise ScenarioError(f"{field}.send = {rule!r}: expected one of {', '.join(rules)}")
        predictor = table.get("predictor", "hold")
        if predictor not in predictors:
            raise ScenarioError(f"{field}.predictor = {predictor!r}: expected one of "
                                f"{', '.join(predictors)}")

        def number(key, default=0.0, **bounds):
            if key not in table:
                return float(default)
            return real(table[key], f"{field}.{key}", error=ScenarioError, **bounds)

        needs = {"periodic": ("period",), "event": ("threshold",), "self": ("threshold",),
                 "random": ("min_interval", "max_interval"),
                 "dynamic": ("threshold", "beta", "theta")}.get(rule, ())
        for key in needs:
            if key not in table:
                raise ScenarioError(f"{field}.{key}: missing; send = {rule!r} needs it")
        allowed = {"continuous": set(), "schedule": set(), "periodic": {"period", "offset"},
                   "event": {"threshold", "relative", "min_interval", "threshold_initial",
                             "threshold_time", "refresh"},
                   "self": {"threshold", "relative", "min_interval"},
                   "dynamic": {"threshold", "relative", "min_interval", "beta", "theta",
                               "eta0", "threshold_initial", "threshold_time", "refresh"},
                   "random": {"min_interval", "max_interval"}}[rule]
        for key in ("period", "offset", "threshold", "relative", "min_interval",
                    "max_interval", "beta", "theta", "eta0", "threshold_initial",
                    "threshold_time", "refresh"):
            if key in table and key not in allowed:
                raise ScenarioError(f"{field}.{key}: does not apply to send = {rule!r}")

        def timed(key, default, **checks):
            """A time field, checked against the horizon's resolution (and a count of the
            instants it implies): the default's too, named as such."""
            name = f"{field}.{key}" if key in table else f"{field}.{key} (default)"
            return time_value(table.get(key, default), name, t_span=t_span, floor=TIME_TOL,
                              error=ScenarioError, **checks)

        period = (timed("period", 1.0, instants="sends", hint="use a longer period or a "
                        "shorter horizon") if rule == "periodic" else 1.0)
        offset = timed("offset", 0.0, zero=True)
        threshold = number("threshold", 0.0, ge=0)
        relative = number("relative", 0.0, ge=0)
        # 1 ms, the reference stream's period, unless given: the least time between events.
        min_interval = (timed("min_interval", 1e-3) if rule not in ("continuous", "schedule",
                                                                    "periodic") else 1e-3)
        max_interval = number("max_interval", min_interval, gt=0)
        if rule == "random" and not max_interval >= min_interval:
            raise ScenarioError(f"{field}.max_interval = {max_interval:g}: expected >= "
                                f"min_interval = {min_interval:g}")
        if rule == "random":  # intervals uniform in [min, max]: the mean sets the count
            timed("max_interval", min_interval, instants="sends on average (intervals "
                  "uniform in [min_interval, max_interval])",
                  interval=0.5 * (min_interval + max_interval),
                  hint="use longer intervals or a shorter horizon")
        delay = timed("delay", 0.0, zero=True)
        delay_max = timed("delay_max", delay, zero=True)
        # The key the user wrote for the longest delay, for the messages about it.
        longest = "delay_max" if "delay_max" in table else "delay"
        if delay_max < delay:
            raise ScenarioError(f"{field}.delay_max = {delay_max:g}: expected >= delay = "
                                f"{delay:g}")
        loss = number("loss", 0.0, ge=0, le=1)
        quantum = number("quantum", 0.0, ge=0)
        if quantum > QUANTUM_MAX:
            raise ScenarioError(f"{field}.quantum = {quantum:g}: expected at most "
                                f"{QUANTUM_MAX:g} (it rounds every value below half of it to "
                                "0: every message would be 0)")
        beta = number("beta", 1.0, gt=0)
        theta = number("theta", 1.0, gt=0)
        eta0 = number("eta0", 0.0, ge=0)
        if ("threshold_initial" in table) != ("threshold_time" in table):
            raise ScenarioError(f"{field}: threshold_initial and threshold_time go together "
                                "(the decaying part of the threshold needs both)")
        decaying = "threshold_initial" in table
        threshold_initial = number("threshold_initial", 0.0, ge=0)
        threshold_time = timed("threshold_time", 1.0) if decaying else 1.0
        refresh = (timed("refresh", 1.0, instants="refresh sends at least",
                         hint="use a longer refresh or a shorter horizon")
                   if "refresh" in table else None)
        if refresh is not None and refresh < min_interval:
            raise ScenarioError(f"{field}.refresh = {refresh:g} s: expected >= min_interval "
                                f"= {min_interval:g} s")
        burst = _burst(table.get("burst"), f"{field}.burst")
        if burst is not None and not 0.0 <= loss <= 1.0:
            raise ScenarioError(f"{field}.loss = {loss}: expected in [0, 1]")
        bound, order = None, 0
        if rule == "self":
            if predictor == "model":
                raise ScenarioError(f"{field}.send = 'self' computes the next send from a "
                                    "Taylor predictor's error bound; predictor = 'model' "
                                    "needs no sends")
            from armsync.communication.predictors import ORDER
            order = ORDER[predictor]
            bound = float(derivative_bound(order + 1))
        drop = _drops(table.get("drop", []), f"{field}.drop", receiver_names)
        if rule in STREAMS and (delay_max > 0 or loss > 0 or len(drop) or quantum > 0
                                or burst is not None):
            raise ScenarioError(f"{field}: send = {rule!r} streams the exact value; delay, "
                                "loss, drop and quantum apply to messages (send = 'periodic' "
                                "with period = 0.001 is the 1 kHz stream as messages)")
        spacing = period if rule == "periodic" else min_interval
        if rule not in STREAMS and delay_max > spacing + TIME_TOL:
            raise ScenarioError(f"{field}.{longest} = {delay_max:g} s: longer than the least "
                                f"time between messages ({spacing:g} s); a channel holds one "
                                "message in flight")
        if t_span is not None and delay_max >= t_span[1] - t_span[0]:
            raise ScenarioError(f"{field}.{longest} = {delay_max:g} s: not shorter than the "
                                f"horizon ({t_span[1] - t_span[0]:g} s)")
        seed = table.get("seed", 0)
        if not is_integral(seed) or not 0 <= seed < 2**32:
            raise ScenarioError(f"{field}.seed = {seed!r}: expected an integer in 0..2**32-1")
        as_array = jnp.asarray
        return cls(rule=rule, predictor=predictor, period=as_array(period),
                   offset=as_array(offset), threshold=as_array(threshold),
                   relative=as_array(relative), min_interval=as_array(min_interval),
                   max_interval=as_array(max_interval), delay=as_array(delay),
                   delay_max=as_array(delay_max), loss=as_array(loss),
                   drop=jnp.asarray(drop, jnp.int32).reshape(-1, 2),
                   quantum=as_array(quantum), key=jax.random.PRNGKey(int(seed)),
                   beta=as_array(beta), theta=as_array(theta), eta0=as_array(eta0),
                   bound=as_array(bound if bound is not None else 0.0), order=order,
                   burst=burst is not None,
                   enter=as_array(burst["enter"] if burst else 0.0),
                   leave=as_array(burst["leave"] if burst else 1.0),
                   loss_bad=as_array(burst["loss_bad"] if burst else 1.0),
                   threshold_initial=as_array(threshold_initial) if decaying else None,
                   threshold_time=as_array(threshold_time) if decaying else None,
                   t0=as_array(t_span[0] if t_span is not None else 0.0) if decaying
                   else None,
                   refresh=as_array(refresh) if refresh is not None else None)


def _burst(table, field: str):
    """The Gilbert-Elliott table ``{enter, leave, loss_bad}`` (probabilities), or None."""
    if table is None:
        return None
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{field} = {table!r}: expected a table (enter, leave, loss_bad)")
    no_unknown(table, field, BURST_KEYS, error=ScenarioError)
    for key in ("enter", "leave"):
        if key not in table:
            raise ScenarioError(f"{field}.{key}: missing; the probability of going "
                                f"{'good -> bad' if key == 'enter' else 'bad -> good'} at a "
                                "message")
    return {key: real(table.get(key, 1.0), f"{field}.{key}", error=ScenarioError, ge=0, le=1)
            for key in ("enter", "leave", "loss_bad")}


def _drop_shape(receiver_names, field: str) -> tuple[int, str]:
    """(how many integers name a channel, the shape of one ``drop`` entry for messages):
    ``[agent, message]`` on the leader's channels (named by the receiving agent),
    ``[sender, receiver, message]`` on the neighbours' (named by the edge). With no channel
    to go by, the bank's name (``....leader.drop``) says which."""
    keys = list(receiver_names)
    leader = len(keys[0]) == 1 if keys else field.split(".")[-2:-1] == ["leader"]
    if leader:
        return 1, ("[agent, message number] (the leader's message number, from 1, lost on "
                   "its channel to that agent; e.g. [2, 5])")
    return 2, ("[sender, receiver, message number] (the sender's message number, from 1, "
               "lost on the edge sender -> receiver; e.g. [1, 4, 5])")


def _drops(value, field: str, receiver_names) -> np.ndarray:
    """``drop = [[receiver..., number], ...]`` -> (K, 2) (receiver index, message number):
    ``[agent, number]`` on the leader's bank, ``[sender, receiver, number]`` on the
    neighbours' (:func:`_drop_shape`)."""
    arity, shape = _drop_shape(receiver_names, field)
    if not isinstance(value, list):
        raise ScenarioError(f"{field} = {value!r}: expected a list of entries, each "
                            f"{shape}")
    rows = []
    for k, entry in enumerate(value, start=1):
        if (not isinstance(entry, list) or len(entry) != arity + 1
                or not all(is_integral(v) for v in entry)):
            raise ScenarioError(f"{field}[{k}] = {entry!r}: expected {arity + 1} integers "
                                f"{shape}")
        *who, index = entry
        receiver = receiver_names.get(tuple(int(w) for w in who))
        if receiver is None:
            names = ", ".join("->".join(map(str, n)) for n in receiver_names) or "none"
            kind = "agents with a leader channel" if arity == 1 else "edges"
            raise ScenarioError(f"{field}[{k}] = {entry!r}: no channel "
                                f"{'leader->' if arity == 1 else ''}"
                                f"{'->'.join(str(w) for w in who)}; expected {shape}, with "
                                f"one of the {kind}: {names}")
        if index < 1:
            raise ScenarioError(f"{field}[{k}] = {entry!r}: message numbers start at 1 "
                                f"(message 0, the value at t0, is never lost); expected "
                                f"{shape}")
        rows.append((receiver, int(index)))
    return np.asarray(rows, dtype=np.int64).reshape(-1, 2)
