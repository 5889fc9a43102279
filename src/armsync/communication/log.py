"""What crossed the network in a run: channels, messages, counts, bytes and traffic.

Every quantity that crosses the network travels on a :class:`Channel` from a sender to a
receiver: the leader (sender 0) sends x_d (and what its receiver's predictor needs) to an
agent; an agent j sends its s_j to an out-neighbour i (one channel per edge j -> i).

Traffic is measured against a **reference stream**: continuous streaming at ``rate``
messages per second (1 kHz by default, the rate of a robot's control loop). A channel that
streams (the paper's law in work time) is counted as ``rate`` messages per second of
streaming (not rounded to whole messages); a channel that sends messages (events, samples)
is counted message by message.
``traffic`` is messages / (rate x duration), so 1.0 is the reference stream and the paper's
intermittent law, streaming 56.5 % of the time, is 0.565. A message carries its payload and
its send time stamp, 8 bytes each (float64).
"""

from __future__ import annotations

import dataclasses

import numpy as np

# The reference stream [messages/s]: a robot's control loop.
DEFAULT_RATE = 1000.0
BYTES_PER_NUMBER = 8
CHANNEL_KINDS = ("leader", "neighbour")


@dataclasses.dataclass(frozen=True)
class Channel:
    """One directed channel: ``sender`` 0 is the leader, agents are numbered from 1."""

    kind: str
    sender: int
    receiver: int
    payload: int  # numbers per message, time stamp excluded

    @property
    def name(self) -> str:
        return f"{'leader' if self.sender == 0 else self.sender}->{self.receiver}"


@dataclasses.dataclass(frozen=True, eq=False)
class CommunicationLog:
    """Counts per channel (exact, whatever the log size) and the logged messages.

    Attributes:
        channels: the channels, in a fixed order (leader channels first).
        rate: the reference stream [messages/s]; duration: t_end - t0 [s]; t0: the start.
        sent, delivered, lost: (C,) messages per channel; a streamed second counts as
            ``rate`` messages, all delivered.
        streamed: (C,) seconds the channel streamed continuously.
        messages: the logged messages, as arrays of one entry per message: ``channel``
            (index into ``channels``), ``sent`` [s], ``arrived`` [s] (NaN: lost). Streamed
            messages are not listed.
        complete: False if the run had more events than the log keeps (solver.event_log).
        min_interval: (C,) the least time between a channel's messages that its rule
            allows (NaN where it has none): sends exactly that far apart are the Zeno guard
            setting the rate (``at_min_interval`` in :meth:`summary`).
        guarantees: what the theory guarantees for the leader's channels
            (:func:`armsync.communication.theory.leader_guarantees`), or None.
    """

    channels: tuple[Channel, ...]
    rate: float
    duration: float
    t0: float
    sent: np.ndarray
    delivered: np.ndarray
    lost: np.ndarray
    streamed: np.ndarray
    messages: dict
    complete: bool = True
    min_interval: np.ndarray | None = None
    guarantees: dict | None = None

    @property
    def bytes(self) -> np.ndarray:
        """(C,) bytes sent per channel (payload plus time stamp, 8 bytes a number)."""
        size = np.array([c.payload + 1 for c in self.channels], dtype=float)
        return self.sent * size * BYTES_PER_NUMBER

    @property
    def traffic(self) -> np.ndarray:
        """(C,) messages as a share of the reference stream over the run."""
        if self.duration <= 0:
            return np.zeros(len(self.channels))
        return self.sent / (self.rate * self.duration)

    def at_min_interval(self) -> np.ndarray:
        """(C,) logged messages sent exactly ``min_interval`` after the channel's previous
        one (within 1e-9 s): each is a send the minimum interval held back."""
        out = np.zeros(len(self.channels))
        if self.min_interval is None:
            return out
        for k in range(len(self.channels)):
            if not np.isfinite(self.min_interval[k]):
                continue
            times = np.sort(self.messages["sent"][self.messages["channel"] == k])
            gaps = np.diff(np.concatenate([[self.t0], times]))
            out[k] = np.sum(np.abs(gaps - self.min_interval[k]) <= 1e-9)
        return out

    def least_gap(self) -> np.ndarray:
        """(C,) the shortest time between two logged messages of each channel (inf: fewer
        than two; message 0 at t0 included)."""
        out = np.full(len(self.channels), np.inf)
        for k in range(len(self.channels)):
            times = np.sort(np.concatenate([[self.t0], self.messages["sent"][
                self.messages["channel"] == k]]))
            if times.size > 1 and self.streamed[k] == 0:
                out[k] = float(np.min(np.diff(times)))
        return out

    def of_kind(self, kind: str) -> np.ndarray:
        return np.array([c.kind == kind for c in self.channels], dtype=bool)

    def summary(self) -> dict:
        """Totals and the mean traffic share of the leader's and the neighbours' channels."""
        out = dict(rate=self.rate, duration=self.duration, complete=self.complete)
        held = self.at_min_interval()
        gaps = self.least_gap()
        for kind in CHANNEL_KINDS:
            mask = self.of_kind(kind)
            share = self.traffic[mask]
            out[kind] = dict(channels=int(mask.sum()), sent=float(self.sent[mask].sum()),
                             delivered=float(self.delivered[mask].sum()),
                             lost=float(self.lost[mask].sum()),
                             bytes=float(self.bytes[mask].sum()),
                             at_min_interval=float(held[mask].sum()),
                             least_gap_s=float(gaps[mask].min()) if mask.any() else None,
                             traffic_mean=float(share.mean()) if share.size else 0.0,
                             traffic_max=float(share.max()) if share.size else 0.0)
        out["leader"]["guarantees"] = self.guarantees
        # All channels together: every message over rate x duration x channels.
        n = len(self.channels)
        out["total"] = dict(channels=n, sent=float(self.sent.sum()),
                            lost=float(self.lost.sum()),
                            traffic=float(self.sent.sum() / (self.rate * self.duration * n))
                            if n and self.duration > 0 else 0.0)
        return out

    def per_channel(self) -> list[dict]:
        return [dict(channel=c.name, kind=c.kind, sender=c.sender, receiver=c.receiver,
                     sent=float(self.sent[k]), delivered=float(self.delivered[k]),
                     lost=float(self.lost[k]), streamed_s=float(self.streamed[k]),
                     bytes=float(self.bytes[k]), traffic=float(self.traffic[k]))
                for k, c in enumerate(self.channels)]

    def to_dict(self) -> dict:
        return dict(summary=self.summary(), channels=self.per_channel(),
                    messages={k: np.asarray(v).tolist() for k, v in self.messages.items()})


def network_channels(n_agents: int, senders, receivers, task_dim: int, n_dof: int,
                     leader_payload: int | None = None, *, leader_receivers=None,
                     neighbour_payload: int | None = None) -> tuple[Channel, ...]:
    """The leader's channel to every agent (x_d: every agent's s_i needs it, eq. (6)), or
    to the 0-based ``leader_receivers`` only (the observer law's leader-connected agents),
    then one channel per edge j -> i carrying s_j (``neighbour_payload`` numbers: n_dof by
    default; 0-based ``senders``/``receivers``)."""
    hearing = range(n_agents) if leader_receivers is None else leader_receivers
    lead = tuple(Channel("leader", 0, int(i) + 1, leader_payload or task_dim)
                 for i in hearing)
    edges = tuple(Channel("neighbour", int(j) + 1, int(i) + 1, neighbour_payload or n_dof)
                  for j, i in zip(np.asarray(senders), np.asarray(receivers), strict=True))
    return lead + edges


def streamed_log(channels, seconds, duration: float, t0: float = 0.0,
                 rate: float = DEFAULT_RATE):
    """The log of channels that stream for ``seconds`` (scalar or (C,)), sending nothing
    else: law (9) streams x_d and s_j in work time, law (28) all the time."""
    seconds = np.broadcast_to(np.asarray(seconds, dtype=float), (len(channels),)).copy()
    sent = seconds * rate  # message equivalents: a stream is not cut into whole messages
    return CommunicationLog(channels=tuple(channels), rate=float(rate),
                            duration=float(duration), t0=float(t0), sent=sent, delivered=sent.copy(),
                            lost=np.zeros(len(channels)), streamed=seconds,
                            messages=dict(channel=np.zeros(0, int), sent=np.zeros(0),
                                          arrived=np.zeros(0)))
