"""Only some agents hear the leader: a distributed observer of the leader's exosystem, and
each agent tracks its own estimate (``[control] law = "observer"``).

The leader is the exosystem w' = S w, x_d = C w (``[desired] kind = "exosystem"``,
:mod:`armsync.exosystem`). Agent i keeps an estimate w_i of w, the law's own state, driven
by what it has of its in-neighbours' estimates and, for the agents with a leader channel
(``control.pinned``), of the leader's w, as in cooperative output regulation (Su and Huang,
IEEE TAC 57(4), 2012):

    w_i' = S w_i + mu (sum_j a_ij (w^_ij - w_i) + b_i (w^_0i - w_i))

with w^_ij what receiver i has of w_j, w^_0i what it has of w (each the exact value when
its bank streams, else its prediction from the last message: ``"model"`` runs
w^' = S w^ from the message, ``"hold"`` keeps it), b_i = ``leader_weight`` > 0 for the
agents with a leader channel and 0 for the others. Every agent tracks its own estimate with
the paper's law, eqs. (6) and (9), on x_d,i = C w_i and x_d,i' = C S w_i:

    s_i = J_i^{-1} (x_i' - C S w_i + lambda (x_i - C w_i))
    u_i = -k_i s_i - lambda J_i^T (x_i - C w_i)                          (every agent)

There is no coupling through s_j (``control.c = 0``): the agents are coupled through their
estimates alone. The messages go over two banks of channels
(:mod:`armsync.communication.bank`): ``[control.leader]`` from the leader to each agent with
a leader channel, carrying w (or (w, S w[, S^2 w]) for a Taylor predictor), and
``[control.neighbours]``, one channel per edge j -> i carrying w_j. Their rules, network
and traffic are those of docs/communication.md; an event rule compares ||v - v^|| over the
k entries of w.

Every agent must be reachable from an agent with a leader channel (else it cannot learn
x_d, and the scenario is refused naming it). The estimate error then decays at the rate
mu min Re eig(L + diag(b)) (:mod:`armsync.design.observer`). mu is bounded by
:func:`check_observer_gain`: the fastest mode's time constant 1 / (mu max|eig(H)|) must be
resolved on the horizon and fit in it at most ``MAX_INSTANTS`` times.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync.communication import predictors
from armsync.communication.bank import Bank, pack, size_of, unpack
from armsync.communication.bank_log import banks_log
from armsync.communication.links import RULES, TIME_TOL, Link
from armsync.communication.log import DEFAULT_RATE, network_channels
from armsync.control.base import register_law
from armsync.control.pinning import PinningControl
from armsync.errors import ScenarioError
from armsync.graph import Digraph
from armsync.validate import MAX_INSTANTS, Problems, no_unknown, real, time_resolution, vector

OBSERVER_KEYS = frozenset({"mu", "leader_weight", "initial"})
INITIAL_ESTIMATES = ("position", "zero", "leader")
# The rules a bank of estimates may use: no work/rest stream (the law runs all the time)
# and no self-triggering (it needs a bound on the sender's derivatives).
OBSERVER_RULES = tuple(r for r in RULES if r not in ("schedule", "self"))
NEIGHBOUR_PREDICTORS = ("model", "hold")
BANKS = ("leader", "neighbours")


def check_observer_gain(mu: float, H: np.ndarray, t_span, field: str) -> None:
    """Refuse an observer gain whose fastest mode the solver cannot follow on the horizon.

    The estimate error obeys w~' = (I kron S - mu H kron I) w~ (docs/observer.md), so its
    fastest mode has the time constant tau = 1 / (mu max|eig(H)|), H = L + diag(b). Like
    any time value (:func:`armsync.validate.time_value`) tau must be at least the horizon's
    time resolution, and the horizon may hold at most ``MAX_INSTANTS`` of it: an explicit
    solver's stable step is a few tau (Dopri5's stability interval is 3.3 tau), so more
    cannot be integrated within the default step budget (2e6 steps). Without this, a large
    mu stalls the solve at t0 (the step collapses below solver.dt_min) or spends the budget
    in the first hundredths of a second, under a status that blames the arms.
    """
    rho = float(np.max(np.abs(np.linalg.eigvals(H)))) if H.size else 0.0
    if rho == 0:
        return
    t0, t1 = (float(t) for t in t_span)
    least = time_resolution(t_span, TIME_TOL)
    bound = min(1.0 / (rho * least), MAX_INSTANTS / ((t1 - t0) * rho))
    if mu > bound:
        tau = (1.0 / mu) / rho  # mu * rho may overflow
        raise ScenarioError(
            f"{field} = {mu!r}: the observer's fastest mode has the time constant "
            f"1 / (mu max|eig(H)|) = {tau:.3g} s (H = L + diag(b), max|eig(H)| = {rho:g}); "
            f"on the horizon [{t0:g}, {t1:g}] s it must be at least the time resolution "
            f"{least:.3g} s and fit at most {MAX_INSTANTS:,} times (a solver step per few "
            f"time constants); expected mu <= {bound:.3g} 1/s")


@register_law
class ObserverControl(PinningControl):
    """The distributed observer and local tracking (module docstring).

    Attributes (beyond :class:`PinningControl`'s, whose ``pinned`` is every agent here:
    each tracks its own estimate):
        leader, neighbours: the banks of channels (leader -> agents with a leader channel;
            agent j -> i per edge), each carrying estimates of w.
        S, C: the exosystem (k x k, m x k); exosystem: the leader's
            (:class:`armsync.exosystem.Exosystem`), for w(t).
        mu: the observer gain > 0.
        leader_weight: (N,) b_i, > 0 for the agents with a leader channel, else 0.
        hearing: (L,) int, the 0-based agents with a leader channel (the leader bank's
            receiver channels, in order).
        initial: how w_i(t0) is chosen (``"position"``, ``"zero"``, ``"leader"``).
        rate: the reference stream [messages/s] that traffic is measured against.
    """

    leader: Bank = None
    neighbours: Bank = None
    S: jnp.ndarray = None
    C: jnp.ndarray = None
    exosystem: eqx.Module = None
    mu: jnp.ndarray = None
    leader_weight: jnp.ndarray = None
    hearing: jnp.ndarray = None
    initial: str = eqx.field(static=True, default="position")
    rate: float = eqx.field(static=True, default=DEFAULT_RATE)

    kind: ClassVar[str] = "observer"
    TRIGGERED: ClassVar[bool] = True
    FEEDBACK_EVERY_AGENT: ClassVar[bool] = True
    # Its torques read held, predicted or observed values from its own state.
    EDGE_COUPLED: ClassVar[bool] = False
    USES_SCHEDULE: ClassVar[bool] = False
    TABLE_KEYS: ClassVar[frozenset] = (frozenset({"observer", "rate"} | set(BANKS))
                                       | PinningControl.TABLE_KEYS)
    VARIABLE: ClassVar[dict] = {
        "k": "agent", "lam": "shared", "mu": "shared", "leader_weight": "agent",
        **{f"{bank}.link.{name}": "shared" for bank in BANKS
           for name in ("period", "threshold", "relative", "min_interval", "loss", "delay",
                        "delay_max", "quantum")}}

    @classmethod
    def from_spec(cls, spec, options, field: str = "control", context=None):
        if context is None:
            raise ScenarioError(f"{field}.law = 'observer' needs the scenario's network")
        exo = context.desired
        if not hasattr(exo, "S"):
            raise ScenarioError(f"{field}.law = 'observer' estimates the leader's exosystem: "
                                "it needs [desired] kind = 'exosystem' (write one with "
                                "`armsync exosystem`)")
        # Each key and subtable is checked on its own: one error lists every problem.
        problems = Problems()
        if spec.c != 0:
            problems.add([f"{field}.c = {spec.c:g}: the observer law couples the agents "
                          "through their estimates of w, not through s_j; expected 0"])
        coupling = context.coupling
        n = coupling.n_agents
        hearing = np.flatnonzero(np.asarray(spec.pinned))
        graph = Digraph(n, np.asarray(coupling.senders), np.asarray(coupling.receivers),
                        np.asarray(coupling.weights))
        unreached = graph.unreached_from(hearing)
        if unreached.size:
            who = ", ".join(str(i + 1) for i in unreached)
            problems.add([
                f"{field}.pinned = {[int(i) + 1 for i in hearing]}: agent"
                f"{'s' if unreached.size > 1 else ''} {who} cannot learn the trajectory: no "
                "agent with a leader channel reaches "
                f"{'them' if unreached.size > 1 else 'it'} through the graph; give "
                f"{'them' if unreached.size > 1 else 'it'} a leader channel (control.pinned) "
                "or add edges from an agent that has one"])
        observed = problems.attempt(_observer_table, options.get("observer"),
                                    f"{field}.observer", spec, graph, hearing, context)
        rate = problems.attempt(real, options.get("rate", DEFAULT_RATE), f"{field}.rate",
                                error=ScenarioError, gt=0)
        k = exo.state_dim
        S, C = jnp.asarray(exo.S), jnp.asarray(exo.C)
        lead = problems.attempt(
            _model_link, options.get("leader"), f"{field}.leader",
            n_receivers=len(hearing), receiver_names={(int(i) + 1,): r
                                                      for r, i in enumerate(hearing)},
            t_span=context.t_span, rules=OBSERVER_RULES)
        edges = list(zip(np.asarray(coupling.senders).tolist(),
                         np.asarray(coupling.receivers).tolist(), strict=True))
        hear = problems.attempt(
            _model_link, options.get("neighbours"), f"{field}.neighbours",
            n_receivers=len(edges), predictors=NEIGHBOUR_PREDICTORS, rules=OBSERVER_RULES,
            receiver_names={(j + 1, i + 1): e for e, (j, i) in enumerate(edges)},
            t_span=context.t_span)
        base = problems.attempt(PinningControl.from_spec, spec, options, field, context)
        problems.raise_if_any(error=ScenarioError)
        mu, b, initial = observed
        # Both banks carry estimates of w: the "position" a predictor extrapolates is w
        # itself (C = I), and the model runs S.
        eye = jnp.eye(k)
        leader = Bank(link=lead, source=jnp.zeros(len(hearing), jnp.int32), n_senders=1,
                      dim=k, payload_size=predictors.payload_size(lead.predictor, k, k),
                      S=S if lead.predictor == "model" else None,
                      C=eye if lead.predictor == "model" else None)
        neighbours = Bank(link=hear, source=jnp.asarray(coupling.senders, jnp.int32),
                          n_senders=n, dim=k, payload_size=k,
                          S=S if hear.predictor == "model" else None,
                          C=eye if hear.predictor == "model" else None)
        values = {f.name: getattr(base, f.name) for f in dataclasses.fields(PinningControl)}
        values["pinned"] = jnp.ones(n)  # every agent tracks its own estimate
        return cls(**values, leader=leader, neighbours=neighbours, S=S, C=C, exosystem=exo,
                   mu=jnp.asarray(mu), leader_weight=jnp.asarray(b),
                   hearing=jnp.asarray(hearing, jnp.int32), initial=initial, rate=rate)

    # -- the state: the estimates, then the two banks --------------------------------------

    def _layout(self):
        n, k = self.leader_weight.shape[0], self.S.shape[0]
        return ([("w", (n, k))] + [("leader." + f, s) for f, s in self.leader.layout]
                + [("neighbours." + f, s) for f, s in self.neighbours.layout])

    def state_size(self, network) -> int:
        return size_of(self._layout())

    def unpack_state(self, state):
        """(the estimates (N, k), the leader bank's state, the neighbour bank's state)."""
        n, k = self.leader_weight.shape[0], self.S.shape[0]
        w = state[:n * k].reshape(n, k)
        lead, rest = unpack(state[n * k:], self.leader.layout)
        hear, _ = unpack(rest, self.neighbours.layout)
        return w, lead, hear

    def _pack(self, w, lead, hear):
        return jnp.concatenate([jnp.ravel(w), pack(lead, self.leader.layout),
                                pack(hear, self.neighbours.layout)])

    def _leader_value(self, t):
        """(1, k): the leader's w(t)."""
        return self.exosystem.state(t)[None, :]

    def _leader_payload(self, t):
        w = self.exosystem.state(t)
        sw = self.S @ w
        return predictors.payload(self.leader.link.predictor, (w, sw, self.S @ sw), w)[None, :]

    # -- what the agents use ---------------------------------------------------------------

    def _heard(self, bank: Bank, state, t, exact):
        """What each receiver channel has of its sender's w: ``exact`` (the value now,
        (C_r, k)) where the bank streams, else its prediction from the last message."""
        if bank.link.streams:
            return exact
        return bank.received(state, t)[0]

    def _estimate_rate(self, t, w, lead, hear, coupling):
        """w_i' = S w_i + mu (sum_j a_ij (w^_ij - w_i) + b_i (w^_0i - w_i)), (N, k)."""
        if self.leader.link.streams:
            from_leader = jnp.broadcast_to(self._leader_value(t), (self.hearing.shape[0],
                                                                    w.shape[1]))
        else:
            from_leader = self._heard(self.leader, lead, t, None)
        heard = self._heard(self.neighbours, hear, t, w[self.neighbours.source])
        into = jax.ops.segment_sum(coupling.weights[:, None] * heard, coupling.receivers,
                                   num_segments=w.shape[0], indices_are_sorted=True)
        agreement = into - coupling.in_degree[:, None] * w
        pull = jnp.zeros_like(w).at[self.hearing].add(
            self.leader_weight[self.hearing, None] * (from_leader - w[self.hearing]))
        return w @ self.S.T + self.mu * (agreement + pull)

    def reference(self, inputs, state=None):
        """x_d,i = C w_i of every agent (m rows of (N,))."""
        w = self.unpack_state(state)[0]
        x = w @ self.C.T
        return [x[:, r] for r in range(x.shape[1])]

    def torques(self, inputs, state=None, unit=None):
        w = self.unpack_state(state)[0]
        xd, dxd = w @ self.C.T, w @ (self.C @ self.S).T
        m = xd.shape[1]
        return self.torques_from(jnp.ones_like(inputs.work), inputs.x, inputs.dx, inputs.dq,
                                 inputs.jac, [xd[:, r] for r in range(m)],
                                 [dxd[:, r] for r in range(m)], inputs.coupling, unit=unit,
                                 q=inputs.q)

    # -- the engine's hooks ----------------------------------------------------------------

    def _initial_estimates(self, inputs):
        x = jnp.stack(inputs.x, axis=-1)  # (N, m)
        position = x @ jnp.linalg.pinv(self.C).T  # the least-norm w with C w = x_i(t0)
        if self.initial == "zero":
            return jnp.zeros_like(position)
        if self.initial == "leader":
            return position.at[self.hearing].set(self._leader_value(inputs.t)[0])
        return position

    def initial_state(self, inputs):
        t = inputs.t
        w = self._initial_estimates(inputs)
        lead = self.leader.initial(t, self._leader_payload(t))
        hear = self.neighbours.initial(t, w)
        return self._pack(w, lead, hear)

    def state_rate(self, inputs, state):
        w, lead, hear = self.unpack_state(state)
        t = inputs.t
        return self._pack(self._estimate_rate(t, w, lead, hear, inputs.coupling),
                          self.leader.rate(lead, t, self._leader_value(t)),
                          self.neighbours.rate(hear, t, w))

    def trigger(self, inputs, state):
        w, lead, hear = self.unpack_state(state)
        t = inputs.t
        return jnp.maximum(self.leader.trigger(lead, t, self._leader_value(t)),
                           self.neighbours.trigger(hear, t, w))

    def _fire(self, inputs, state):
        """(state after the event, the log entry): arrivals, then the leader's sends, then
        the agents' sends of their estimates (continuous: nothing jumps)."""
        t = inputs.t
        level = self.trigger(inputs, state)
        w, lead, hear = self.unpack_state(state)
        lead, lead_in = self.leader.deliver(lead, t)
        lead, lead_out = self.leader.send(lead, t, self._leader_value(t),
                                          self._leader_payload(t), level)
        hear, hear_in = self.neighbours.deliver(hear, t)
        hear, hear_out = self.neighbours.send(hear, t, w, w, level)
        entry = jnp.concatenate([lead_out, lead_in, hear_out, hear_in]).astype(float)
        return self._pack(w, lead, hear), entry

    def on_trigger(self, inputs, state):
        return self._fire(inputs, state)[0]

    def log_size(self, network) -> int:
        return 2 * (self.leader.n_channels + self.neighbours.n_channels)

    def log_entry(self, inputs, before, after):
        return self._fire(inputs, before)[1]

    def communication(self, run):
        """Counts from the final state (exact), messages from the event log; channels
        leader -> i for the agents with a leader channel, then j -> i per edge."""
        coupling = run.coupling
        channels = network_channels(
            coupling.n_agents, coupling.senders, coupling.receivers, run.task_dim, run.n_dof,
            self.leader.payload_size, leader_receivers=np.asarray(self.hearing),
            neighbour_payload=self.neighbours.payload_size)
        _, lead, hear = self.unpack_state(jnp.asarray(run.final_state))
        return banks_log((self.leader, self.neighbours), (lead, hear), channels, self.rate,
                         run)


def _model_link(table, field: str, **kwargs) -> Link:
    """A bank's link (:meth:`Link.from_table`), the predictor ``"model"`` unless given."""
    if table is not None and not isinstance(table, Mapping):
        raise ScenarioError(f"{field} = {table!r}: expected a table")
    return Link.from_table({"predictor": "model", **(table or {})}, field, **kwargs)


def _observer_table(table, where: str, spec, graph: Digraph, hearing, context):
    """``[control.observer]`` checked: (mu, the leader weights b (N,), initial)."""
    n = graph.n_agents
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: missing; the observer law needs "
                            "[control.observer] with mu (the observer gain)")
    no_unknown(table, where, OBSERVER_KEYS, error=ScenarioError)
    if "mu" not in table:
        raise ScenarioError(f"{where}.mu: missing; give the observer gain (> 0, 1/s)")
    mu = real(table["mu"], f"{where}.mu", error=ScenarioError, gt=0)
    weight = table.get("leader_weight", 1.0)
    if isinstance(weight, list):
        weight = vector(weight, f"{where}.leader_weight", n, error=ScenarioError,
                        what="one weight per agent")
    else:
        weight = np.full(n, real(weight, f"{where}.leader_weight", error=ScenarioError,
                                 gt=0))
    for i in hearing:
        if not weight[i] > 0:
            raise ScenarioError(f"{where}.leader_weight[{i + 1}] = {weight[i]:g}: "
                                "expected > 0 (agent has a leader channel)")
    b = np.where(np.asarray(spec.pinned), weight, 0.0)
    check_observer_gain(mu, graph.laplacian() + np.diag(b), context.t_span, f"{where}.mu")
    initial = table.get("initial", "position")
    if initial not in INITIAL_ESTIMATES:
        raise ScenarioError(f"{where}.initial = {initial!r}: expected one of "
                            f"{', '.join(INITIAL_ESTIMATES)}")
    return mu, b, initial
