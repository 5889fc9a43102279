"""Figures of runs, as in Section 5 of the paper: task-space paths (Figure 3) and tracking
errors ||x_i(t) - x_d(t)|| over time with work time shaded (Figures 4 and 5). 3-D paths and
stick figures of the arms are in :mod:`armsync.plots_arms`.

Every function draws on its own ``matplotlib.figure.Figure`` with the Agg canvas (no pyplot
state), writes the file atomically and returns its path. The format follows the suffix.
The helpers :func:`blank_figure`, :func:`new_figure`, :func:`save_figure`,
:func:`agent_labels`, :func:`figure_title`, :func:`shade_work` and :func:`mark_stop` are
public for the other figure modules.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from armsync.io import atomic_write
from armsync.result import Result

# Log axes cannot show 0 and matplotlib drops nonpositive points, which would cut the curve
# wherever an error is exactly zero (e.g. at t0 when x_i(0) = x_d(0)). 1e-16 is about
# float64 resolution of a metre-sized coordinate, so nothing real is clipped.
LOG_FLOOR = 1e-16
ERROR_LABEL = r"$\|x_i(t) - x_d(t)\|$ [m]"
DPI = 150


def blank_figure(figsize=(6.4, 4.8)) -> Figure:
    """A Figure with the Agg canvas and constrained layout, no axes."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def new_figure(nrows=1, ncols=1, figsize=(6.4, 4.8)):
    """(figure, flat array of its nrows x ncols axes)."""
    fig = blank_figure(figsize)
    return fig, fig.subplots(nrows, ncols, squeeze=False).ravel()


def save_figure(fig: Figure, path) -> Path:
    """Write ``fig`` to ``path`` atomically in the format of its suffix (PNG without one)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"

    def write(tmp):
        fig.savefig(tmp, format=fmt, dpi=DPI)

    return atomic_write(path, write)


def agent_labels(result: Result, labels, prefix: str = "robot") -> list[str]:
    """``labels`` checked against the number of agents, else "PREFIX 1", "PREFIX 2"..."""
    n = result.n_agents
    if labels is None:
        return [f"{prefix} {i + 1}" for i in range(n)]
    labels = list(labels)
    if len(labels) != n:
        raise ValueError(f"`labels` has {len(labels)} entries for {n} agents: {labels!r}.")
    return labels


def figure_title(result: Result, title, default: str) -> str:
    """``title``, else the run's label or scenario name, else ``default``; plus the status
    line when the run stopped early."""
    meta = result.metadata or {}
    text = title or meta.get("label") or meta.get("scenario") or default
    return text if result.status.ok else f"{text}\n{textwrap.fill(_stop_text(result), 64)}"


def _stop_text(result: Result) -> str:
    s = result.status
    who = f", agent {s.agent}" if s.agent is not None else ""
    return f"stopped at t = {s.t:.4g} s ({s.code}{who}): {s.message}"


def _log_axis(ax, err: np.ndarray) -> None:
    """Log y-axis, called after plotting (curves clipped to LOG_FLOOR). The lower limit sits
    a decade under the smallest nonzero error, so exact zeros drop off the axis instead of
    stretching it down 16 decades."""
    ax.set_yscale("log")
    positive = err[np.isfinite(err) & (err > 0)]
    if positive.size:
        ax.set_ylim(bottom=max(LOG_FLOOR, positive.min() / 10))


def shade_work(ax, t: np.ndarray, work: np.ndarray) -> None:
    """Light grey span over each contiguous run of ``work``, one legend entry in all. A run
    ends at the first saved instant out of work time (the switch lies in between)."""
    w = np.asarray(work, dtype=bool)
    if t.size < 2 or not w.any():
        return
    edges = np.diff(np.concatenate([[0], w.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for k, (i, j) in enumerate(zip(starts, stops)):
        ax.axvspan(t[i], t[min(j, t.size - 1)], color="0.88", lw=0, zorder=0,
                   label="work time" if k == 0 else None)


def mark_stop(ax, result: Result) -> None:
    """Vertical red line where an early-stopped run ended."""
    if not result.status.ok:
        ax.axvline(result.status.t, color="red", lw=1.2, ls="--",
                   label=f"stopped ({result.status.code})")


def _draw_errors(ax, result: Result, *, log: bool, labels=None) -> None:
    err = np.maximum(result.error, LOG_FLOOR) if log else result.error
    shade_work(ax, result.t, result.work)
    for i, label in enumerate(agent_labels(result, labels)):
        ax.plot(result.t, err[:, i], lw=1.2, label=label)
    mark_stop(ax, result)
    if log:
        _log_axis(ax, result.error)
    ax.set(xlabel="t [s]", ylabel=ERROR_LABEL, xlim=(result.t_span[0], result.t_span[1]))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", ncols=2 if result.n_agents > 4 else 1)


def plot_paths(result: Result, path, *, title=None, labels=None) -> Path:
    """Task-space paths (coordinates 1 and 2) of every agent and the desired path x_d
    (thick dashed black), starts as circles, ends as squares (Figure 3). An early stop puts
    the status in the title and a red 'x' at each agent's last point."""
    result._need_trajectory("plot_paths")
    if result.x.shape[-1] < 2:
        raise ValueError(f"plot_paths needs m >= 2 task coordinates, got m = {result.x.shape[-1]}.")
    fig, (ax,) = new_figure(figsize=(6.4, 5.6))
    ax.plot(result.xd[:, 0], result.xd[:, 1], "k--", lw=2.5, label=r"desired $x_d$", zorder=3)
    for i, label in enumerate(agent_labels(result, labels)):
        (line,) = ax.plot(result.x[:, i, 0], result.x[:, i, 1], lw=1.2, label=label)
        c = line.get_color()
        ax.plot(*result.x[0, i, :2], "o", color=c, mec="k", ms=6, zorder=4)
        if result.status.ok:
            ax.plot(*result.x[-1, i, :2], "s", color=c, mec="k", ms=6, zorder=4)
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], ls="", marker="o", color="0.6", mec="k", label="start"))
    if result.status.ok:
        handles.append(Line2D([], [], ls="", marker="s", color="0.6", mec="k", label="end"))
    else:
        ax.plot(result.x[-1, :, 0], result.x[-1, :, 1], "x", color="red", ms=9, mew=2, zorder=5)
        handles.append(Line2D([], [], ls="", marker="x", color="red", mew=2, label="stopped"))
    ax.set(xlabel=r"$x_1$ [m]", ylabel=r"$x_2$ [m]", aspect="equal",
           title=figure_title(result, title, "Task-space paths"))
    ax.grid(True, alpha=0.3)
    ax.legend(handles=handles, fontsize="small", loc="best")
    return save_figure(fig, path)


def plot_errors(result: Result, path, *, title=None, log=False, labels=None) -> Path:
    """||x_i(t) - x_d(t)|| of each agent over time, work time shaded (Figures 4 and 5)."""
    fig, (ax,) = new_figure()
    _draw_errors(ax, result, log=log, labels=labels)
    ax.set_title(figure_title(result, title, "Tracking errors"))
    return save_figure(fig, path)


def plot_error_panels(result: Result, path, *, title=None, labels=None) -> Path:
    """Tracking errors on a linear (left) and a log (right) axis in one figure."""
    fig, axes = new_figure(1, 2, figsize=(11, 4.4))
    for ax, log in zip(axes, (False, True)):
        _draw_errors(ax, result, log=log, labels=labels)
        ax.set_title("log scale" if log else "linear scale", fontsize="medium")
    fig.suptitle(figure_title(result, title, "Tracking errors"))
    return save_figure(fig, path)


def plot_comparison(results: Sequence[Result], path, *, labels: Sequence[str], title=None,
                    log=True) -> Path:
    """max_i ||x_i(t) - x_d(t)|| of several runs on one axis; a run that stopped early ends
    in a red 'x' and says so in its legend entry."""
    results, labels = list(results), list(labels)
    if not results or len(labels) != len(results):
        raise ValueError(f"`labels` needs one entry per result: {len(labels)} labels for "
                         f"{len(results)} results ({labels!r}).")
    fig, (ax,) = new_figure()
    for res, label in zip(results, labels):
        err = res.error.max(axis=1)
        if log:
            err = np.maximum(err, LOG_FLOOR)
        if not res.status.ok:
            label = f"{label} (stopped at t = {res.status.t:.4g} s: {res.status.code})"
        ax.plot(res.t, err, lw=1.3, label=label)
        if not res.status.ok and res.t.size:
            ax.plot(res.t[-1], err[-1], "x", color="red", ms=9, mew=2, zorder=5)
    if log:
        _log_axis(ax, np.concatenate([r.error.ravel() for r in results]))
    ax.set(xlabel="t [s]", ylabel=r"$\max_i \|x_i(t) - x_d(t)\|$ [m]",
           title=title or "Tracking error, worst agent")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(fig, path)


def plot_reproduction(result_by_name: Mapping[str, Result], out_dir) -> list[Path]:
    """For each run write ``<name>-paths.png`` and ``<name>-errors.png`` (linear and log
    panels) under ``out_dir``; returns the paths written, in that order."""
    out_dir = Path(out_dir)
    written = []
    for name, result in result_by_name.items():
        title = (result.metadata or {}).get("label") or name
        written.append(plot_paths(result, out_dir / f"{name}-paths.png", title=title))
        written.append(plot_error_panels(result, out_dir / f"{name}-errors.png", title=title))
    return written


def plot_compare(items, path, *, settle_time: float) -> Path:
    """Two panels on a shared time axis: max_i ||x_i - x_d|| (log y) and cumulative
    messages (log y) of each (label, result, (t, messages) or None) in ``items`` (``armsync
    compare``); T0 dashed."""
    fig, (ax_err, ax_msg) = new_figure(2, 1, figsize=(7.6, 7.2))
    ax_msg.sharex(ax_err)
    errors = []
    # Scenarios with the same channels and schedule send the same: the styles keep both seen.
    styles = ("-", "--", ":", "-.")
    for n, (label, result, cum) in enumerate(items):
        err = np.max(result.error, axis=1)
        errors.append(err)
        text = label if result.status.ok else (f"{label} (stopped at t = {result.status.t:.4g}"
                                               f" s: {result.status.code})")
        (line,) = ax_err.plot(result.t, np.maximum(err, LOG_FLOOR), lw=1.3, label=text)
        if not result.status.ok and result.t.size:
            ax_err.plot(result.t[-1], max(err[-1], LOG_FLOOR), "x", color="red", ms=9, mew=2,
                        zorder=5)
        if cum is not None:
            ax_msg.plot(*cum, lw=1.3, color=line.get_color(), ls=styles[n % len(styles)],
                        drawstyle="steps-post", label=label)
    _log_axis(ax_err, np.concatenate(errors) if errors else np.zeros(0))
    for ax in (ax_err, ax_msg):
        ax.axvline(settle_time, color="0.4", lw=1, ls="--",
                   label=f"T0 = {settle_time:g} s" if ax is ax_err else None)
        ax.grid(True, alpha=0.3)
    ax_err.set(ylabel=r"$\max_i \|x_i(t) - x_d(t)\|$ [m]",
               title="Tracking error, worst agent")
    ax_msg.set_yscale("log", nonpositive="mask")
    ax_msg.set(xlabel="t [s]", ylabel="messages sent (cumulative)",
               title="Communication (a streamed channel: rate x time streamed)")
    ax_err.legend(fontsize="small")
    if ax_msg.lines:
        ax_msg.legend(fontsize="small")
    return save_figure(fig, path)


def plot_messages(result: Result, path, *, title=None, bin_s: float = 0.1) -> Path:
    """Per-agent errors (log) with the send instants of the leader's and the neighbours'
    messages marked below the curves, and the traffic over time (messages per second per
    channel, in bins of ``bin_s``), for a run with a message log."""
    log = result.communication
    fig, (ax_err, ax_rate) = new_figure(2, 1, figsize=(7.6, 6.4))
    ax_rate.sharex(ax_err)
    _draw_errors(ax_err, result, log=True)
    kinds = [c.kind for c in log.channels]
    sent, channel = log.messages["sent"], log.messages["channel"]
    low = ax_err.get_ylim()[0]
    edges = np.arange(result.t_span[0], result.t[-1] + bin_s, bin_s)
    for kind, marker, color in (("leader", "|", "black"), ("neighbour", "|", "tab:gray")):
        mine = np.isin(channel, [k for k, c in enumerate(kinds) if c == kind])
        times = np.unique(sent[mine])
        if times.size:
            ax_err.plot(times, np.full(times.size, low * (3 if kind == "leader" else 1.5)),
                        marker, color=color, ms=6, ls="none", label=f"{kind} sends")
        count, _ = np.histogram(sent[mine], bins=edges)
        n = max(1, sum(c == kind for c in kinds))
        ax_rate.step(edges[:-1], count / bin_s / n, where="post", color=color,
                     label=f"{kind} (per channel)")
    ax_err.set(xlim=(result.t_span[0], result.t[-1]))
    ax_err.legend(fontsize="small", loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax_err.set_title(title or result.metadata.get("scenario") or "messages")
    ax_rate.axhline(log.rate, color="0.6", lw=0.8, ls="--", label=f"{log.rate:g} Hz stream")
    ax_rate.set_yscale("log", nonpositive="mask")
    ax_rate.set(xlabel="t [s]", ylabel="messages / s")
    ax_rate.grid(True, alpha=0.3)
    ax_rate.legend(fontsize="small", loc="center left", bbox_to_anchor=(1.01, 0.5))
    return save_figure(fig, path)
