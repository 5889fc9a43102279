"""Pinning control over a real network: what each agent has of x_d and of its neighbours'
s_j comes through channels (``[control] law = "networked"``).

Two banks of channels (:mod:`armsync.communication.bank`): the leader sends x_d (and what
the receivers' predictor needs) to every agent, since every agent's s_i needs it (eq. (6));
every agent j sends s_j to its out-neighbours. Each bank has its own rule, predictor, delay,
loss and quantisation (``[control.leader]``, ``[control.neighbours]``,
:mod:`armsync.communication.links`). Agent i uses, at time t,

    x^_d,i, x^_d,i'      its prediction of x_d from the leader's last message,
    s_i = J_i^{-1} (x_i' - x^_d,i' + lambda (x_i - x^_d,i))                   eq. (6)
    coupling_i = c sum_j a_ij (s^_ij - s_i)                                   eq. (8)
    u_i = -k_i s_i - lambda J_i^T (x_i - x^_d,i)      (pinned agents)         eq. (9)

with s^_ij what i has of s_j. A stream (``send = "continuous"``, or ``"schedule"`` in work
time) gives the exact value. ``rest`` says what the law does in the schedule's rest time:
``"off"``, the paper's (no torque, eq. (12)), or ``"on"``: control goes on with the
predicted values (intermittent communication, continuous control).

So ``send = "continuous"`` on both banks is law (28), and ``send = "schedule"`` with
``rest = "off"`` under the paper's schedule is law (9).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from armsync.communication import predictors
from armsync.communication.bank import Bank, pack, size_of, unpack
from armsync.communication.bank_log import banks_log
from armsync.communication.links import RULES, TIME_TOL, Link
from armsync.communication.theory import derivative_sup, leader_guarantees
from armsync.communication.log import DEFAULT_RATE, CommunicationLog, network_channels
from armsync.control.base import register_law
from armsync.control.pinning import PinningControl
from armsync.control.impulses import Impulses
from armsync.control.sampling import Sampler, saturate
from armsync.errors import ScenarioError
from armsync.validate import FAILED, Problems, real

REST_MODES = ("off", "on")
TABLE_KEYS = frozenset({"leader", "neighbours", "rest", "rate", "sampling", "torque_limit",
                        "impulses", "continuous_torque", "model"})
BANKS = ("leader", "neighbours")


@register_law
class NetworkedControl(PinningControl):
    """Law (9)/(28) with x_d and s_j received over channels (module docstring).

    Attributes (beyond :class:`PinningControl`'s):
        leader, neighbours: the two banks of channels.
        rest: ``"off"`` or ``"on"``.
        rate: the reference stream [messages/s] that traffic is measured against.
        exosystem: the leader's exosystem (:class:`armsync.exosystem.Exosystem`) when the
            leader's predictor is ``"model"`` (it sends w), else None.
        sampler: sampled-data control with measurement noise
            (:class:`armsync.control.sampling.Sampler`), or None: torques in continuous time.
        torque_limit: each joint's total torque is clipped to this [N m] (None: no limit).
        impulses: impulsive control (:class:`armsync.control.impulses.Impulses`), or None.
        continuous_torque: False when the impulses are the only control.
        model_arms: the controller's model of the arms (stacked), when it differs from
            the plant (``[control.model.NAME]``: robot fields on top of ``[robots.NAME]``);
            the law computes x_i = h_i(q_i) and J_i from it. None: the plant's.
    """

    leader: Bank = None
    neighbours: Bank = None
    rest: str = eqx.field(static=True, default="off")
    rate: float = eqx.field(static=True, default=DEFAULT_RATE)
    exosystem: object = None
    sampler: Sampler | None = None
    torque_limit: jnp.ndarray | None = None
    impulses: Impulses | None = None
    continuous_torque: bool = eqx.field(static=True, default=True)
    model_arms: eqx.Module | None = None

    kind: ClassVar[str] = "networked"
    TRIGGERED: ClassVar[bool] = True
    JUMPS: ClassVar[bool] = True
    # Its torques read held, predicted or observed values from its own state.
    EDGE_COUPLED: ClassVar[bool] = False
    TABLE_KEYS: ClassVar[frozenset] = TABLE_KEYS | PinningControl.TABLE_KEYS
    VARIABLE: ClassVar[dict] = {
        **PinningControl.VARIABLE,
        **{f"{bank}.link.{name}": "shared" for bank in BANKS
           for name in ("period", "threshold", "relative", "min_interval", "loss", "delay",
                        "delay_max", "quantum")}}

    @classmethod
    def from_spec(cls, spec, options: Mapping, field: str = "control", context=None):
        if context is None:
            raise ScenarioError(f"{field}.law = 'networked' needs the scenario's network")
        # Each key and subtable is checked on its own: one error lists every problem.
        problems = Problems()
        base = problems.attempt(PinningControl.from_spec, spec, options, field, context)
        rest = options.get("rest", "off")
        if rest not in REST_MODES:
            problems.add([f"{field}.rest = {rest!r}: expected one of "
                          f"{', '.join(REST_MODES)}"])
        rate = problems.attempt(real, options.get("rate", DEFAULT_RATE), f"{field}.rate",
                                error=ScenarioError, gt=0)
        coupling = context.coupling
        n, m, d = coupling.n_agents, context.task_dim, context.n_dof
        lead = problems.attempt(
            Link.from_table, options.get("leader"), f"{field}.leader", n_receivers=n,
            receiver_names={(i + 1,): i for i in range(n)}, t_span=context.t_span,
            derivative_bound=lambda k: derivative_sup(context.desired, k, *context.t_span))
        edges = list(zip(np.asarray(coupling.senders).tolist(),
                         np.asarray(coupling.receivers).tolist(), strict=True))
        hear = problems.attempt(
            Link.from_table, options.get("neighbours"), f"{field}.neighbours",
            n_receivers=len(edges), predictors=("hold",),
            rules=tuple(r for r in RULES if r != "self"),
            receiver_names={(j + 1, i + 1): e for e, (j, i) in enumerate(edges)},
            t_span=context.t_span)
        exo = None
        if lead is not FAILED and lead.predictor == "model":
            exo = context.desired
            if not hasattr(exo, "S"):
                problems.add([f"{field}.leader.predictor = 'model' runs the leader's "
                              "exosystem: it needs [desired] kind = 'exosystem'"])
        sampler = (problems.attempt(Sampler.from_table, options["sampling"],
                                    f"{field}.sampling", t_span=context.t_span)
                   if "sampling" in options else None)
        limit = (problems.attempt(real, options["torque_limit"], f"{field}.torque_limit",
                                  error=ScenarioError, gt=0)
                 if "torque_limit" in options else None)
        impulses = (problems.attempt(Impulses.from_table, options["impulses"],
                                     f"{field}.impulses", t_span=context.t_span)
                    if "impulses" in options else None)
        continuous = options.get("continuous_torque", True)
        if not isinstance(continuous, bool):
            problems.add([f"{field}.continuous_torque = {continuous!r}: expected true or "
                          "false"])
        elif not continuous and impulses is None:
            problems.add([f"{field}.continuous_torque = false leaves no control: add "
                          f"[{field}.impulses]"])
        model = None
        if "model" in options:
            if context.model_arms is None:
                problems.add([f"{field}.model needs the scenario's robot tables"])
            else:
                model = problems.attempt(context.model_arms, options["model"],
                                         f"{field}.model")
        problems.raise_if_any(error=ScenarioError)
        if limit is not None:
            limit = jnp.asarray(limit)
        size = predictors.payload_size(lead.predictor, m, exo.state_dim if exo else 0)
        leader = Bank(link=lead, source=jnp.zeros(n, jnp.int32), n_senders=1, dim=m,
                      payload_size=size, S=None if exo is None else exo.S,
                      C=None if exo is None else exo.C)
        neighbours = Bank(link=hear, source=jnp.asarray(coupling.senders, jnp.int32),
                          n_senders=n, dim=d, payload_size=d)
        values = {f.name: getattr(base, f.name) for f in dataclasses.fields(PinningControl)}
        return cls(**values, leader=leader, neighbours=neighbours, rest=rest, rate=rate,
                   exosystem=exo, sampler=sampler, torque_limit=limit, impulses=impulses,
                   continuous_torque=continuous, model_arms=model)

    # -- the state ------------------------------------------------------------------------

    def _held_layout(self):
        """The sampler's state: the held torques (n rows of N), the next sample time and
        the sample count."""
        if self.sampler is None:
            return []
        n, d = self.leader.n_channels, self.neighbours.dim
        return [("coupling", (d, n)), ("u", (d, n)), ("next", ()), ("count", ())]

    def _impulse_layout(self):
        return [] if self.impulses is None else [("next", ()), ("count", ())]

    def _layout(self):
        return ([("leader." + k, s) for k, s in self.leader.layout]
                + [("neighbours." + k, s) for k, s in self.neighbours.layout]
                + [("held." + k, s) for k, s in self._held_layout()]
                + [("impulse." + k, s) for k, s in self._impulse_layout()])

    def state_size(self, network) -> int:
        return size_of(self._layout())

    def unpack_state(self, state):
        """(leader bank, neighbour bank, sampler) state dicts of the flat ``state``."""
        return self._unpack(state)

    def _unpack(self, state):
        lead, rest = unpack(state, self.leader.layout)
        hear, rest = unpack(rest, self.neighbours.layout)
        held, rest = unpack(rest, self._held_layout())
        # The impulses' clock rides with the sampler's dict (keys "impulse_next", ...).
        imp, _ = unpack(rest, self._impulse_layout(), prefix="impulse_")
        return lead, hear, {**held, **imp}

    def _pack(self, lead, hear, held):
        parts = [pack(lead, self.leader.layout), pack(hear, self.neighbours.layout)]
        if self.sampler is not None:
            parts.append(pack(held, self._held_layout()))
        if self.impulses is not None:
            parts.append(pack(held, self._impulse_layout(), prefix="impulse_"))
        return jnp.concatenate(parts)

    def _leader_payload(self, inputs):
        w = None if self.exosystem is None else self.exosystem.state(inputs.t)
        p = predictors.payload(self.leader.link.predictor,
                               (inputs.xd, inputs.dxd, inputs.ddxd), w)
        return p[None, :]

    # -- what the agents use --------------------------------------------------------------

    def _streaming(self, bank: Bank, work):
        """True where the bank's receivers have the exact value now."""
        if bank.link.rule == "continuous":
            return jnp.ones((), bool)
        if bank.link.rule == "schedule":
            return jnp.asarray(work) > 0
        return jnp.zeros((), bool)

    def _desired_used(self, inputs, lead):
        """(x^_d, x^_d') of every agent, each a list of m rows of shape (N,)."""
        xh, dxh = self.leader.received(lead, inputs.t)
        exact = self._streaming(self.leader, inputs.work)
        m = xh.shape[-1]
        return ([jnp.where(exact, inputs.xd[i], xh[:, i]) for i in range(m)],
                [jnp.where(exact, inputs.dxd[i], dxh[:, i]) for i in range(m)])

    def gravity_compensation(self, inputs, unit=None):
        """g(q) from the controller's model of the arms, where it has one (else the plant's
        own, which cancels exactly: ``None``)."""
        if self.model_arms is None:
            return None
        return self.model_arms.gravity_rows(inputs.q, unit=unit)

    def _kinematics(self, inputs, q, dq):
        """(x, dx, J) as the controller sees them at joint states (q, dq) (rows): from the
        plant's values when it measures them exactly and has the plant's model."""
        if q is inputs.q and dq is inputs.dq and self.model_arms is None:
            return inputs.x, inputs.dx, inputs.jac
        # A measurement with noise, or the controller's own model of the arms.
        arms = inputs.arms if self.model_arms is None else self.model_arms
        x, jac = arms.kinematics_rows(q)
        dx = [sum(jac[i][j] * dq[j] for j in range(len(dq))) for i in range(len(jac))]
        return x, dx, jac

    def _sliding(self, inputs, lead):
        xd, dxd = self._desired_used(inputs, lead)
        x, dx, jac = self._kinematics(inputs, inputs.q, inputs.dq)
        return self.sliding_variable(x, dx, inputs.dq, jac, xd, dxd)

    def _live_torques(self, inputs, lead, hear, q, dq, unit=None):
        """(coupling, u, s) from joint states ``q``, ``dq`` (rows) and what the channels
        hold at inputs.t, saturated; computed whatever the work flag."""
        x, dx, jac = self._kinematics(inputs, q, dq)
        xd, dxd = self._desired_used(inputs, lead)
        exact = self._streaming(self.neighbours, inputs.work)
        heard, _ = self.neighbours.received(hear, inputs.t)  # (E, n)

        def neighbour_s(s):
            return [jnp.where(exact, s[j][self.neighbours.source], heard[:, j])
                    for j in range(len(s))]

        coupling, u, s = self.torques_from(jnp.ones_like(inputs.work), x, dx, dq, jac, xd,
                                           dxd, inputs.coupling, unit=unit,
                                           neighbour_s=neighbour_s, q=q)
        coupling, u = saturate(coupling, u, self.torque_limit)
        return coupling, u, s

    def torques(self, inputs, state=None, unit=None):
        lead, hear, held = self._unpack(state)
        if self.sampler is None:
            coupling, u, s = self._live_torques(inputs, lead, hear, inputs.q, inputs.dq, unit)
        else:
            coupling = [held["coupling"][j] for j in range(held["coupling"].shape[0])]
            u = [held["u"][j] for j in range(held["u"].shape[0])]
            s = self._sliding(inputs, lead)
        on = (jnp.asarray(inputs.work) > 0) if self.rest == "off" else jnp.ones((), bool)
        on = on & self.continuous_torque
        return ([jnp.where(on, c, 0.0) for c in coupling], [jnp.where(on, v, 0.0) for v in u],
                s)

    def _sample(self, inputs, lead, hear, count, at):
        """The held torques of sample number ``count`` at inputs.t (noisy measurement);
        ``at`` is its scheduled instant (the next is ``at + period``: no drift)."""
        q, dq = self.sampler.measure(inputs.q, inputs.dq, count)
        coupling, u, _ = self._live_torques(inputs, lead, hear, q, dq)
        return dict(coupling=jnp.stack(coupling), u=jnp.stack(u),
                    next=at + self.sampler.period, count=jnp.asarray(count, float))

    def inverse_in_use(self, work, coupling, state=None):
        on = work if self.rest == "off" else jnp.ones_like(jnp.asarray(work, float))
        return super().inverse_in_use(on, coupling, state)

    # -- the engine's hooks ---------------------------------------------------------------

    def initial_state(self, inputs):
        t = inputs.t
        lead = self.leader.initial(t, self._leader_payload(inputs))
        s = jnp.stack(self._sliding(inputs, lead), axis=-1)  # (N, n)
        hear = self.neighbours.initial(t, s)
        held = {} if self.sampler is None else self._sample(inputs, lead, hear, 0, t)
        if self.impulses is not None:
            held = {**held, "impulse_next": t + self.impulses.period,
                    "impulse_count": jnp.zeros(())}
        return self._pack(lead, hear, held)

    def state_rate(self, inputs, state):
        lead, hear, held = self._unpack(state)
        s = None
        if self.neighbours.link.rule == "dynamic":  # its eta integrates s_j's error
            s = jnp.stack(self._sliding(inputs, lead), axis=-1)
        return self._pack(self.leader.rate(lead, inputs.t, inputs.xd[None, :]),
                          self.neighbours.rate(hear, inputs.t, s),
                          {k: jnp.zeros_like(v) for k, v in held.items()})

    def at_switch(self, inputs, state):
        """Entering rest time, a stream stops: its receivers go on from its last value."""
        lead, hear, held = self._unpack(state)
        rest = jnp.asarray(inputs.work) <= 0
        if self.leader.link.rule == "schedule":
            stopped = self.leader.restart_stream(lead, inputs.t, self._leader_payload(inputs))
            lead = {k: jnp.where(rest, stopped[k], v) for k, v in lead.items()}
        if self.neighbours.link.rule == "schedule":
            s = jnp.stack(self._sliding(inputs, lead), axis=-1)
            stopped = self.neighbours.restart_stream(hear, inputs.t, s)
            hear = {k: jnp.where(rest, stopped[k], v) for k, v in hear.items()}
        return self._pack(lead, hear, held)

    def trigger(self, inputs, state):
        lead, hear, held = self._unpack(state)
        s = jnp.stack(self._sliding(inputs, lead), axis=-1)
        value = jnp.maximum(self.leader.trigger(lead, inputs.t, inputs.xd[None, :]),
                            self.neighbours.trigger(hear, inputs.t, s))
        if self.sampler is not None:
            value = jnp.maximum(value, inputs.t - held["next"])
        if self.impulses is not None:
            value = jnp.maximum(value, inputs.t - held["impulse_next"])
        return value

    def _fire(self, inputs, state):
        """(state after the event, the log entry): arrivals, then the leader's sends, then
        the agents' sends with s_j from the x_d they now have."""
        t = inputs.t
        level = self.trigger(inputs, state)
        lead, hear, held = self._unpack(state)
        lead, lead_in = self.leader.deliver(lead, t)
        lead, lead_out = self.leader.send(lead, t, inputs.xd[None, :],
                                          self._leader_payload(inputs), level)
        hear, hear_in = self.neighbours.deliver(hear, t)
        if self.impulses is not None:  # the jump first: the agents then send the new s_j
            due, dq = self._impulse(inputs, lead, hear, held)
            dx = [sum(inputs.jac[i][j] * dq[j] for j in range(len(dq)))
                  for i in range(len(inputs.jac))]
            inputs = dataclasses.replace(inputs, dq=dq, dx=dx)
            held = dict(held, impulse_next=jnp.where(
                due, held["impulse_next"] + self.impulses.period, held["impulse_next"]),
                impulse_count=held["impulse_count"] + due)
        s = jnp.stack(self._sliding(inputs, lead), axis=-1)
        hear, hear_out = self.neighbours.send(hear, t, s, s, level)
        entry = jnp.concatenate([lead_out, lead_in, hear_out, hear_in]).astype(float)
        if self.sampler is not None:
            # A sample due now is taken after the messages, with what they brought.
            due = t - held["next"] >= -TIME_TOL
            new = self._sample(inputs, lead, hear, held["count"] + 1, held["next"])
            held = {k: jnp.where(due, new[k], v) for k, v in held.items()}
        return self._pack(lead, hear, held), entry

    def on_trigger(self, inputs, state):
        return self._fire(inputs, state)[0]

    def _impulse(self, inputs, lead, hear, held):
        """(due, joint speeds after the impulse if due, else as they are) at inputs.t,
        from what the channels hold after this instant's messages."""
        due = inputs.t - held["impulse_next"] >= -TIME_TOL
        s = self._sliding(inputs, lead)
        exact = self._streaming(self.neighbours, inputs.work)
        heard, _ = self.neighbours.received(hear, inputs.t)
        neighbour_s = [jnp.where(exact, s[j][self.neighbours.source], heard[:, j])
                       for j in range(len(s))]
        jumped = self.impulses.jumped(inputs.dq, s, neighbour_s, self.pinned,
                                      inputs.coupling)
        return due, [jnp.where(due, a, b) for a, b in zip(jumped, inputs.dq, strict=True)]

    def jump(self, inputs, state):
        if self.impulses is None:
            return inputs.dq
        t = inputs.t
        lead, hear, held = self._unpack(state)
        lead, _ = self.leader.deliver(lead, t)
        lead, _ = self.leader.send(lead, t, inputs.xd[None, :], self._leader_payload(inputs),
                                   self.trigger(inputs, state))
        hear, _ = self.neighbours.deliver(hear, t)
        return self._impulse(inputs, lead, hear, held)[1]

    def log_size(self, network) -> int:
        return 2 * (self.leader.n_channels + self.neighbours.n_channels)

    def log_entry(self, inputs, before, after):
        return self._fire(inputs, before)[1]

    def communication(self, run) -> CommunicationLog:
        return communication_log(self, run)


def communication_log(law: NetworkedControl, run) -> CommunicationLog:
    """Counts from the law's final state (exact), messages from the event log."""
    coupling = run.coupling
    channels = network_channels(coupling.n_agents, coupling.senders, coupling.receivers,
                                run.task_dim, run.n_dof, law.leader.payload_size)
    lead, hear, _ = law.unpack_state(jnp.asarray(run.final_state))
    guarantees = None
    if run.desired is not None and run.t1 is not None:
        guarantees = leader_guarantees(law.leader.link, run.desired, (run.t0, run.t1))
    return banks_log((law.leader, law.neighbours), (lead, hear), channels, law.rate, run,
                     guarantees)
