"""What crossed two banks of channels in a finished run (:class:`CommunicationLog`), from
the law's final state (exact counts) and its event log (the messages).

Shared by the laws that carry their messages on a leader's bank and a neighbours' bank
(:mod:`armsync.control.networked`, :mod:`armsync.control.observer`). Each event's log entry
is ``[leader sends, leader arrivals, neighbour sends, neighbour arrivals]``, one code per
receiver channel (:data:`armsync.communication.bank.DELIVERED` and so on).
"""

from __future__ import annotations

import numpy as np

from armsync.communication.bank import DELIVERED, IN_FLIGHT, LOST
from armsync.communication.log import CommunicationLog

# Rules that send at a crossing (event, dynamic) or a computed time (self) but never sooner
# than min_interval after the last message: a send exactly that far apart was held back.
HELD_RULES = ("event", "dynamic", "self")


def banks_log(banks, states, channels, rate: float, run, guarantees=None) -> CommunicationLog:
    """The log of ``banks`` (leader's, neighbours') with their final ``states`` (dicts of
    :meth:`armsync.communication.bank.Bank.initial`'s fields) on ``channels`` (the leader's
    receiver channels first, in the banks' order), against a stream of ``rate``
    messages/s. ``run`` is the engine's :class:`armsync.control.base.RunRecord`."""
    duration = run.t_end - run.t0
    sent, delivered, lost, streamed, spacing = [], [], [], [], []
    for bank, st in zip(banks, states, strict=True):
        rule = bank.link.rule
        seconds = duration if rule == "continuous" else run.work_time if rule == "schedule" \
            else 0.0
        count = np.asarray(st["count"])[np.asarray(bank.source)]
        # Message 0 (the value at t0) counts; a stream counts rate messages a second.
        n_sent = seconds * rate if bank.link.streams else count + 1
        sent.append(np.broadcast_to(n_sent, (bank.n_channels,)).astype(float))
        delivered.append(sent[-1] if bank.link.streams
                         else np.asarray(st["delivered"]) + 1)
        lost.append(np.zeros(bank.n_channels) if bank.link.streams else np.asarray(st["lost"]))
        streamed.append(np.full(bank.n_channels, seconds if bank.link.streams else 0.0))
        # The rules whose sends min_interval holds back (at_min_interval counts them).
        spacing.append(np.full(bank.n_channels, float(bank.link.min_interval)
                               if rule in HELD_RULES else np.nan))
    messages = bank_messages([bank.n_channels for bank in banks], run)
    return CommunicationLog(channels=tuple(channels), rate=rate, duration=duration,
                            t0=run.t0, min_interval=np.concatenate(spacing),
                            guarantees=guarantees, sent=np.concatenate(sent),
                            delivered=np.concatenate(delivered), lost=np.concatenate(lost),
                            streamed=np.concatenate(streamed), messages=messages,
                            complete=run.events <= len(run.event_times))


def bank_messages(sizes, run) -> dict:
    """The logged messages, in time order: ``channel`` (index into the log's channels, the
    banks' receiver channels in order), ``sent`` [s], ``arrived`` [s] (NaN: lost; inf:
    still in flight at the end). ``sizes``: receiver channels per bank."""
    times = np.asarray(run.event_times, dtype=float)
    width = 2 * sum(sizes)
    log = np.asarray(run.event_log).reshape(-1, width)[:len(times)]
    sends, arrivals, at = [], [], 0
    for size in sizes:  # each bank's entry: [its sends, its arrivals]
        sends.append(log[:, at:at + size])
        arrivals.append(log[:, at + size:at + 2 * size])
        at += 2 * size
    sends = np.concatenate(sends, axis=1)
    arrivals = np.concatenate(arrivals, axis=1)
    channel, sent, arrived = [], [], []
    in_flight = {}
    for k, t in enumerate(times):
        for c in np.flatnonzero(arrivals[k] > 0):
            if c in in_flight:
                arrived[in_flight.pop(c)] = float(t)
        for c in np.flatnonzero(sends[k] > 0):
            code = int(sends[k, c])
            channel.append(int(c))
            sent.append(float(t))
            arrived.append(float(t) if code == DELIVERED else np.nan if code == LOST
                           else np.inf)
            if code == IN_FLIGHT:
                in_flight[c] = len(arrived) - 1
    return dict(channel=np.asarray(channel, dtype=int), sent=np.asarray(sent),
                arrived=np.asarray(arrived))
