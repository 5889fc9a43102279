"""Figures of the network of a run: the digraph with the leader, the work/rest timeline with
the law's events, and the traffic per channel.

As everywhere in the figure modules: the Figure when ``path`` is None, else the path written
(PNG, PDF or SVG by its suffix); the time axis ends where the run ended; legends sit right
of the axes; agent i keeps colour C{i-1}.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from armsync.plots import (
    agent_color,
    agent_labels,
    is_intermittent,
    mark_stop,
    new_figure,
    of_a_run,
    outside_legend,
    save_figure,
    set_title,
    time_axis,
)
from armsync.plots_signals import pinned_of
from armsync.result import Result

LEADER = 0  # node of x_d in the drawn graph; agents are 1..N
NODE_SIZE, HALO_SIZE = 900, 1500
PINNED_HALO = "gold"
WORK_COLOR, EVENT_COLOR = "0.55", "C0"
LEADER_STYLE, NEIGHBOUR_STYLE = "-", "--"
MAX_CHANNEL_TICKS = 30  # more channels than this: label every k-th row of the raster
# A sender's channels that send at the same instants (agent j's w_j to all its out-neighbours
# under one event rule) have the same cumulative curve: each is drawn wider by this [pt] per
# later channel it coincides with (up to MAX_CASINGS), so the ones below show as a casing.
COUNT_LW, CASING_LW, MAX_CASINGS = 1.1, 1.4, 4


def edges_of(result: Result, edges) -> list[tuple[int, int]]:
    """(from, to) pairs, 1-based (agent ``to`` receives from ``from``): ``edges``, else
    ``metadata["edges"]``; a ValueError when neither is known or one is out of range."""
    if edges is None:
        edges = (result.metadata or {}).get("edges")
    if edges is None:
        raise ValueError("graph: this run's metadata has no `edges`; pass edges=[[from, to], "
                         "...] (1-based: agent `to` receives from agent `from`)")
    pairs = [(int(e[0]), int(e[1])) for e in edges]
    n = result.n_agents
    bad = [p for p in pairs if not (1 <= p[0] <= n and 1 <= p[1] <= n)]
    if bad:
        raise ValueError(f"edges: {bad} name agents outside 1..{n}")
    return pairs


@of_a_run
def plot_graph(result: Result, path=None, *, title=None, labels=None, edges=None,
               pinned=None):
    """The ``graph`` figure: the communication digraph (networkx). Agents 1..N (or
    ``labels``) on a circle in their colours, an arrow j -> i where agent i receives s_j;
    pinned agents (``pinned``, default ``metadata["pinned"]``) ringed in gold; the leader
    x_d in the centre with dashed arrows to the pinned agents. The Figure, or the path
    written."""
    pairs = edges_of(result, edges)
    pinned = pinned_of(result, pinned)
    n = result.n_agents
    names = [str(i + 1) for i in range(n)] if labels is None else agent_labels(result, labels)
    agents = nx.DiGraph()
    agents.add_nodes_from(range(1, n + 1))
    agents.add_edges_from(pairs)
    # Start at the top and go clockwise, as one reads agent numbers.
    angle = np.pi / 2 - 2 * np.pi * np.arange(n) / n
    pos = {i + 1: np.array([np.cos(a), np.sin(a)]) for i, a in enumerate(angle)}
    pos[LEADER] = np.zeros(2)
    fig, (ax,) = new_figure(figsize=(7.8, 5.8))
    nx.draw_networkx_nodes(agents, pos, nodelist=pinned, node_size=HALO_SIZE,
                           node_color=PINNED_HALO, ax=ax)
    nx.draw_networkx_nodes(agents, pos, nodelist=list(range(1, n + 1)), node_size=NODE_SIZE,
                           node_color=[agent_color(i) for i in range(n)], edgecolors="k",
                           ax=ax)
    leader = nx.DiGraph([(LEADER, i) for i in pinned])
    leader.add_node(LEADER)
    nx.draw_networkx_nodes(leader, pos, nodelist=[LEADER], node_size=NODE_SIZE,
                           node_shape="s", node_color="w", edgecolors="k", ax=ax)
    # Curved arrows: a pair of agents that hear each other gets two distinct arcs.
    nx.draw_networkx_edges(agents, pos, ax=ax, node_size=NODE_SIZE, arrowsize=16, width=1.4,
                           connectionstyle="arc3,rad=0.12", edge_color="0.2")
    nx.draw_networkx_edges(leader, pos, ax=ax, node_size=NODE_SIZE, arrowsize=14, width=1.1,
                           style="dashed", edge_color="0.45")
    nx.draw_networkx_labels(agents, pos, labels=dict(zip(range(1, n + 1), names)), ax=ax,
                            font_size=11, font_color="w", font_weight="bold")
    nx.draw_networkx_labels(leader, pos, labels={LEADER: r"$x_d$"}, ax=ax, font_size=12)
    ax.set_aspect("equal")
    ax.margins(0.12)
    ax.axis("off")
    # Under the observer law the ringed agents are those with a leader channel, and the
    # edges carry the agents' estimates of the leader's state w.
    observer = (result.metadata or {}).get("law") == "observer"
    ringed = "agent with a leader channel" if observer else "pinned agent"
    handles = [
        Line2D([], [], ls="", marker="o", ms=12, color="0.7", mec="k", label="agent"),
        Line2D([], [], ls="", marker="o", ms=15, color=PINNED_HALO, label=f"{ringed} "
               f"({', '.join(map(str, pinned)) or 'none'})"),
        Line2D([], [], ls="", marker="s", ms=12, color="w", mec="k", label=r"leader $x_d$"),
        Line2D([], [], color="0.2", lw=1.4, label="j → i: agent i receives from j"
               + (r" ($w_j$)" if observer else "")),
        Line2D([], [], color="0.45", lw=1.1, ls="--",
               label=r"leader → agent ($w$)" if observer else r"$x_d$ → pinned agent"),
    ]
    outside_legend(fig, handles)
    text = title or (result.metadata or {}).get("scenario") or "Communication graph"
    fig.suptitle(f"{text}: {n} agents, {len(pairs)} edges", fontsize="medium")
    return save_figure(fig, path)


def work_intervals_of(result: Result) -> np.ndarray:
    """(K, 2) work intervals [s] up to the end of the run: the schedule's own, exact
    (``metadata["work_intervals"]``, or the schedule summary when it lists them all), else
    the runs of ``result.work`` on the saved grid (each ends at the first saved instant of
    rest)."""
    end = float(result.t[-1])
    meta = result.metadata or {}
    summary = meta.get("schedule") or {}
    listed = meta.get("work_intervals")
    if listed is None and summary.get("n_work_intervals") == len(summary.get("first_intervals")
                                                                  or ()):
        listed = summary["first_intervals"]
    if listed is not None:
        iv = np.asarray(listed, dtype=float).reshape(-1, 2)
        iv = iv[iv[:, 0] < end]
        return np.column_stack([iv[:, 0], np.minimum(iv[:, 1], end)])
    w = np.asarray(result.work, dtype=bool)
    steps = np.diff(np.concatenate([[0], w.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(steps == 1), np.flatnonzero(steps == -1)
    t = result.t
    return np.array([[t[i], t[min(j, t.size - 1)]] for i, j in zip(starts, stops)],
                    dtype=float).reshape(-1, 2)


@of_a_run
def plot_schedule(result: Result, path=None, *, title=None, labels=None):
    """The ``schedule`` figure: the work/rest timeline (work time as bars: law (9) applies
    its torques and x_d streams then) and, below, the law's own events
    (``result.law_events``, e.g. the triggers of an event-based law) as ticks; the stop
    marked. ``labels`` is accepted for the common signature (nothing here is per agent).
    The Figure, or the path written."""
    del labels
    events = np.asarray(result.law_events, dtype=float)
    rows = ["work time"] + (["law events"] if events.size else [])
    fig, (ax,) = new_figure(figsize=(8.6, 1.9 + 0.7 * len(rows)))
    iv = work_intervals_of(result)
    span = max(float(result.t[-1] - result.t[0]), 1e-300)
    fraction = float(np.sum(iv[:, 1] - iv[:, 0])) / span
    ax.broken_barh([(a, b - a) for a, b in iv], (len(rows) - 1 - 0.35, 0.7),
                   color=WORK_COLOR, label=f"work time ({fraction:.1%} of the run)")
    if events.size:
        total = int(result.stats.get("num_law_events", events.size))
        count = f"{events.size}" if total == events.size else f"{events.size} of {total} listed"
        ax.eventplot(events, lineoffsets=0, linelengths=0.7, colors=EVENT_COLOR, lw=0.8,
                     label=f"law events ({count})")
    mark_stop(ax, result)
    ax.set_yticks(range(len(rows)), rows[::-1])
    ax.set_ylim(-0.6, len(rows) - 0.4)
    time_axis(ax, result)
    ax.grid(True, axis="x", alpha=0.3)
    outside_legend(fig, ax.get_legend_handles_labels()[0]
                   + [Patch(facecolor="w", edgecolor="0.5", label="rest time")])
    set_title(fig, result, title, "Work/rest schedule")
    return save_figure(fig, path)


def schedule_applies(result: Result) -> bool:
    """A timeline says something: the law switches with work/rest, or it has events."""
    return is_intermittent(result) or np.asarray(result.law_events).size > 0


@of_a_run
def plot_traffic(result: Result, path=None, *, title=None, labels=None):
    """The ``traffic`` figure, for a run with a communication log: top, an event raster
    (one row per channel, labelled with its sender, receiving agent and messages sent; a
    tick per message sent, a red 'x' per message lost, a bar where a channel streamed, in
    work time for law (9)); bottom, the cumulative messages per
    channel (log axis), coloured by the receiving agent, solid from the leader and dashed
    between agents; a curve that coincides with later channels' (one sender's messages to
    several agents) is drawn wider, so theirs do not hide it. A streamed second counts as the log's ``rate`` messages, and the first
    message of each channel (at t0, counted by the log, not listed) is included. Only the
    log's channels are drawn: under the observer law the leader has channels to some
    agents only, and those carry its exosystem state w (the neighbours' carry w_j). A
    ValueError for a run without a log. The Figure, or the path written."""
    log = result.communication
    if log is None:
        raise ValueError("traffic: this run has no communication log (result.communication "
                         "is None); laws that report their channels log them")
    names = agent_labels(result, labels)
    channels = log.channels
    sent = np.asarray(log.messages["sent"], dtype=float)
    channel = np.asarray(log.messages["channel"], dtype=int)
    arrived = np.asarray(log.messages["arrived"], dtype=float)
    streamed = np.asarray(log.streamed, dtype=float)
    t = np.asarray(result.t, dtype=float)
    work_iv = work_intervals_of(result)
    work_time = float(np.sum(work_iv[:, 1] - work_iv[:, 0]))
    run_time = float(t[-1] - t[0])
    listed = np.bincount(channel, minlength=len(channels))
    # Message 0 of each message channel, sent at t0: counted by the log, not listed (a
    # streamed channel's count is rate x seconds, nothing unlisted).
    unlisted = np.where(streamed > 0, 0.0,
                        np.clip(np.asarray(log.sent, dtype=float) - listed, 0.0, 1.0))
    # Work time elapsed at each saved instant (exact, from the intervals): streamed channels
    # of law (9) add rate x it.
    work_until = np.clip(t[:, None] - work_iv[None, :, 0], 0.0,
                         (work_iv[:, 1] - work_iv[:, 0])[None, :]).sum(axis=1)

    height = 2.4 + 0.22 * len(channels)
    fig, (ax_r, ax_c) = new_figure(2, 1, figsize=(9.2, height + 3.2), sharex=True,
                                   height_ratios=(height, 3.2))
    for c, ch in enumerate(channels):
        row = len(channels) - 1 - c
        color = agent_color(ch.receiver - 1)
        mine = channel == c
        if streamed[c] > 0:
            span = work_iv if abs(streamed[c] - work_time) <= 1e-6 * max(work_time, 1.0) \
                else np.array([[t[0], t[0] + min(streamed[c], run_time)]])
            ax_r.broken_barh([(a, b - a) for a, b in span], (row - 0.3, 0.6), color=color,
                             alpha=0.45, lw=0)
            cum = log.rate * (work_until if span is work_iv
                              else np.minimum(t - t[0], streamed[c]))
            ax_c.plot(t, np.where(cum > 0, cum, np.nan), color=color,
                      ls=LEADER_STYLE if ch.kind == "leader" else NEIGHBOUR_STYLE, lw=1.1)
        if mine.any() or unlisted[c]:
            times = sent[mine]
            order = np.sort(times)
            same_later = sum(1 for k in range(c + 1, len(channels))
                             if streamed[k] == 0 and unlisted[k] == unlisted[c]
                             and np.array_equal(np.sort(sent[channel == k]), order))
            ax_r.plot(times, np.full(times.size, row), "|", color=color, ms=7, mew=1.2)
            lost = mine & np.isnan(arrived)
            ax_r.plot(sent[lost], np.full(int(lost.sum()), row), "x", color="red", ms=5)
            steps_t = np.concatenate([[t[0]], order, [t[-1]]])
            steps_n = unlisted[c] + np.concatenate([[0], np.arange(1, order.size + 1),
                                                     [order.size]])
            ax_c.step(steps_t, np.where(steps_n > 0, steps_n, np.nan), where="post",
                      color=color, lw=COUNT_LW + CASING_LW * min(same_later, MAX_CASINGS),
                      ls=LEADER_STYLE if ch.kind == "leader" else NEIGHBOUR_STYLE)
    ticks = list(range(len(channels)))
    every = max(1, -(-len(channels) // MAX_CHANNEL_TICKS))
    # Each row says how many messages its channel sent (the log's exact count, message 0
    # included): a channel that sent only message 0 at t0 has no tick to show it.
    rows = [f"{_channel_name(ch)} ({float(n):.0f})" for ch, n in zip(channels, log.sent)]
    ax_r.set_yticks(ticks[::every], rows[::-1][::every], fontsize="x-small")
    ax_r.set_ylim(-0.7, len(channels) - 0.3)
    ax_r.set_ylabel("channel (sender → agent, messages)")
    ax_r.set_title("messages sent per channel", fontsize="small")
    ax_c.set_yscale("log")
    ax_c.set_ylabel("messages sent (cumulative)")
    for ax in (ax_r, ax_c):
        mark_stop(ax, result)
        ax.grid(True, axis="x", alpha=0.3)
    ax_c.grid(True, axis="y", alpha=0.3)
    time_axis(ax_c, result)
    receivers = sorted({ch.receiver for ch in channels})
    leader_payload, neighbour_payload = payload_symbols(result)
    handles = [Line2D([], [], color="0.3", ls=LEADER_STYLE,
                      label=f"from the leader (${leader_payload}$)"),
               Line2D([], [], color="0.3", ls=NEIGHBOUR_STYLE,
                      label=f"from a neighbour (${neighbour_payload}$)"),
               Line2D([], [], ls="", marker="|", ms=8, color="0.3", label="message sent"),
               Line2D([], [], ls="", marker="x", color="red", label="message lost")]
    if (streamed > 0).any():
        handles.append(Patch(color="0.3", alpha=0.45, label=f"streamed ({log.rate:g} Hz)"))
    handles += [Patch(color=agent_color(r - 1), label=f"to {names[r - 1]}") for r in receivers]
    handles += [h for h in ax_c.get_legend_handles_labels()[0] if h.get_label().startswith("stopped")]
    if not log.complete:
        handles.append(Patch(color="w", label="log incomplete: first messages only"))
    outside_legend(fig, handles)
    set_title(fig, result, title, "Traffic")
    return save_figure(fig, path)


def payload_symbols(result: Result) -> tuple[str, str]:
    """What the leader's and a neighbour's channels carry, as TeX symbols: w (the leader's
    exosystem state) and w_j (a neighbour's estimate of it) under the observer law, x_d
    and s_j otherwise (law (9) and its networked variants)."""
    if (result.metadata or {}).get("law") == "observer":
        return "w", "w_j"
    return "x_d", "s_j"


def _channel_name(ch) -> str:
    """'leader → 3' or '2 → 3' (sender → receiving agent), as the log names it."""
    return f"{'leader' if ch.sender == 0 else ch.sender} → {ch.receiver}"
