"""Figures of runs, as in Section 5 of the paper: task-space paths (Figure 3) and tracking
errors ||x_i(t) - x_d(t)|| over time, work time shaded (Figures 4 and 5), and comparisons of
runs. The other figures of a run are in :mod:`armsync.plots_signals` (|det J_i|, torques,
joint angles), :mod:`armsync.plots_paths`, :mod:`armsync.plots_network` (graph, schedule,
traffic) and :mod:`armsync.plots_arms` (3-D paths, stick figures); :mod:`armsync.plots_run`
names them all.

Every function draws on its own ``matplotlib.figure.Figure`` with the Agg canvas (no pyplot
state). With ``path=None`` (the default) it returns the Figure (it shows in a notebook);
with a path it writes the file atomically in the format of the suffix (PNG, PDF or SVG) and
returns the path. Every function of one run takes a :class:`Result` or the path of a saved
run (a run folder or its result.nc, read by :func:`armsync.result_io.load_result`). The helpers below the constants are public for the other figure modules.

Common rules: the time axis ends where the run ended (``result.t[-1]``); a title is one
line (the run's label, and where and why it stopped); legends sit outside the data, right
of the axes; agents are "agent 1", "agent 2"... and keep colour ``C{i-1}`` in every figure.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from armsync.io import atomic_write, file_component, path_inside
from armsync.result import Result

# Log axes cannot show 0 and matplotlib drops nonpositive points, which would cut the curve
# wherever an error is exactly zero (e.g. at t0 when x_i(0) = x_d(0)). 1e-16 is about
# float64 resolution of a metre-sized coordinate, so nothing real is clipped.
LOG_FLOOR = 1e-16
ERROR_LABEL = r"$\|x_i(t) - x_d(t)\|$ [m]"
WORST_ERROR_LABEL = r"$\max_i \|x_i(t) - x_d(t)\|$ [m]"
DPI = 150
FORMATS = ("png", "pdf", "svg")
STOP_STYLE = dict(color="red", lw=1.2, ls="--")
BOUND_STYLE = dict(color="k", lw=1.3, ls=":")
SETTLE_STYLE = dict(color="0.35", lw=1.0, ls="-.")
DESIRED_STYLE = dict(color="k", ls="--", lw=2.2)


def as_result(result_or_path) -> Result:
    """A Result as it is, or the run saved at a path (a run folder or its result.nc)."""
    if isinstance(result_or_path, Result):
        return result_or_path
    from armsync.result_io import load_result

    return load_result(result_or_path)


def of_a_run(plot):
    """``plot(result, ...)`` that also takes the path of a saved run in place of the Result."""

    @functools.wraps(plot)
    def plot_run(result_or_path, *args, **kwargs):
        return plot(as_result(result_or_path), *args, **kwargs)

    return plot_run


def blank_figure(figsize=(6.4, 4.8)) -> Figure:
    """A Figure with the Agg canvas and constrained layout, no axes."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def new_figure(nrows=1, ncols=1, figsize=(6.4, 4.8), **subplots):
    """(figure, flat array of its nrows x ncols axes)."""
    fig = blank_figure(figsize)
    return fig, fig.subplots(nrows, ncols, squeeze=False, **subplots).ravel()


def save_figure(fig: Figure, path):
    """Write ``fig`` to ``path`` atomically in the format of its suffix (``.png``, ``.pdf``
    or ``.svg``; PNG without one) and return the path; with ``path`` None return ``fig``
    itself (for notebooks)."""
    if path is None:
        return fig
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    if fmt not in FORMATS:
        raise ValueError(f"figure path {str(path)!r}: suffix .{fmt}, expected one of "
                         f"{', '.join('.' + f for f in FORMATS)}")

    def write(tmp):
        fig.savefig(tmp, format=fmt, dpi=DPI)

    return atomic_write(path, write)


def agent_color(i: int) -> str:
    """Colour of agent i (0-based), the same in every figure of a run."""
    return f"C{i % 10}"


def agent_labels(result: Result, labels, prefix: str = "agent") -> list[str]:
    """``labels`` checked against the number of agents, else "agent 1", "agent 2"..."""
    n = result.n_agents
    if labels is None:
        return [f"{prefix} {i + 1}" for i in range(n)]
    labels = list(labels)
    if len(labels) != n:
        raise ValueError(f"`labels` has {len(labels)} entries for {n} agents: {labels!r}.")
    return labels


def stop_text(result: Result) -> str:
    """"stopped: singular, agent 3, t = 1.167 s" for a run that stopped early, else ""."""
    s = result.status
    if s.ok:
        return ""
    who = f", agent {s.agent}" if s.agent is not None else ""
    return f"stopped: {s.code}{who}, t = {s.t:.4g} s"


def figure_title(result: Result, title, default: str) -> str:
    """One line: ``title``, else the run's label or scenario name, else ``default``; plus
    where and why the run stopped when it stopped early. (The full status message is in
    ``result.status.message`` and metrics.json.)"""
    meta = result.metadata or {}
    text = title or meta.get("label") or meta.get("scenario") or default
    return text if result.status.ok else f"{text} — {stop_text(result)}"


def set_title(fig: Figure, result: Result, title, default: str) -> None:
    """The one-line title of a figure (:func:`figure_title`), medium size."""
    fig.suptitle(figure_title(result, title, default), fontsize="medium")


def time_axis(ax, result: Result) -> None:
    """x from the start of the run to where it ended (``result.t[-1]``), labelled."""
    t0 = float(result.t[0]) if result.t.size else float(result.t_span[0])
    t1 = float(result.t[-1]) if result.t.size else float(result.t_span[1])
    ax.set_xlim(t0, t1 if t1 > t0 else t0 + 1e-9)
    ax.set_xlabel("t [s]")


def outside_legend(fig: Figure, handles, *, ncols: int | None = None):
    """One legend for the whole figure, right of the axes (never over the data)."""
    handles = _unique(handles)
    # The curves first, the shading (drawn first, under them) at the end.
    handles = ([h for h in handles if h.get_label() != "work time"]
               + [h for h in handles if h.get_label() == "work time"])
    if ncols is None:
        ncols = 1 if len(handles) <= 14 else 2
    # "center", not "upper": an upper legend would share the row of the suptitle.
    return fig.legend(handles=handles, loc="outside right center", fontsize="small",
                      ncols=ncols, frameon=False)


def _unique(handles):
    seen, out = set(), []
    for h in handles:
        label = h.get_label()
        if label and not label.startswith("_") and label not in seen:
            seen.add(label)
            out.append(h)
    return out


def is_intermittent(result: Result) -> bool:
    """Whether the law's torque is switched by work/rest: ``metadata["intermittent"]`` when
    the run says so, else True when the work flag switches during the run and the law is
    not "continuous"."""
    meta = result.metadata or {}
    if meta.get("intermittent") is not None:
        return bool(meta["intermittent"])
    w = np.asarray(result.work, dtype=bool)
    return meta.get("law") != "continuous" and w.size > 0 and bool(w.any() != w.all())


def shade_work(ax, t: np.ndarray, work: np.ndarray) -> None:
    """Light grey span over each contiguous run of ``work``, one legend entry in all. A run
    ends at the first saved instant out of work time (the switch lies in between)."""
    w = np.asarray(work, dtype=bool)
    if t.size < 2 or not w.any():
        return
    edges = np.diff(np.concatenate([[0], w.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for k, (i, j) in enumerate(zip(starts, stops)):
        ax.axvspan(t[i], t[min(j, t.size - 1)], color="0.9", lw=0, zorder=0,
                   label="work time" if k == 0 else None)


def shade_intermittent(ax, result: Result) -> None:
    """Work time shaded, for an intermittent law only (a continuous law has no rest)."""
    if is_intermittent(result):
        shade_work(ax, result.t, result.work)


def mark_stop(ax, result: Result) -> None:
    """Vertical red line where an early-stopped run ended."""
    if not result.status.ok:
        who = f", agent {result.status.agent}" if result.status.agent is not None else ""
        ax.axvline(result.status.t, **STOP_STYLE, label=f"stopped ({result.status.code}{who})")


def settle_time_of(result: Result, settle_time):
    """``settle_time``, else ``metadata["settle_time"]`` (T0 [s]), else None."""
    if settle_time is None:
        settle_time = (result.metadata or {}).get("settle_time")
    return None if settle_time is None else float(settle_time)


def mark_settle(ax, result: Result, settle_time, *, label=True) -> Line2D | None:
    """Dash-dot line at T0 ("errors after the transient" are measured from it). A T0 after
    the end of the run cannot be drawn; its legend entry says so. Returns the legend
    handle (None without a T0)."""
    if settle_time is None:
        return None
    end = float(result.t[-1]) if result.t.size else float(result.t_span[1])
    text = f"T0 = {settle_time:g} s"
    if settle_time <= end:
        ax.axvline(settle_time, **SETTLE_STYLE, label=text if label else None)
        return Line2D([], [], **SETTLE_STYLE, label=text)
    return Line2D([], [], **SETTLE_STYLE, alpha=0.4, label=f"{text} (after the end)")


def mark_bound(ax, bound, *, label: str | None = None) -> Line2D | None:
    """Horizontal dotted line at the claim's error bound [m], labelled with its value."""
    if bound is None:
        return None
    bound = float(bound)
    if not (np.isfinite(bound) and bound > 0):
        raise ValueError(f"bound = {bound!r}: expected a positive error bound [m]")
    text = label or f"bound {bound:g} m"
    ax.axhline(bound, **BOUND_STYLE, label=text, zorder=4)
    return Line2D([], [], **BOUND_STYLE, label=text)


def log_axis(ax, values: np.ndarray) -> None:
    """Log y-axis, called after plotting (curves clipped to LOG_FLOOR). The lower limit sits
    a decade under the smallest positive value, so exact zeros drop off the axis instead of
    stretching it down 16 decades."""
    ax.set_yscale("log")
    values = np.asarray(values, dtype=float)
    positive = values[np.isfinite(values) & (values > 0)]
    if positive.size:
        ax.set_ylim(bottom=max(LOG_FLOOR, positive.min() / 10))


def draw_errors(ax, result: Result, *, log: bool, labels=None, bound=None, bound_label=None,
                settle_time=None) -> list:
    """One axes of per-agent errors (eq. (3)'s e_i = x_i - x_d, norm), work time shaded for an
    intermittent law, the bound, T0 and the stop marked. Returns the legend handles."""
    err = np.maximum(result.error, LOG_FLOOR) if log else result.error
    shade_intermittent(ax, result)
    for i, label in enumerate(agent_labels(result, labels)):
        ax.plot(result.t, err[:, i], lw=1.2, color=agent_color(i), label=label)
    extra = [mark_bound(ax, bound, label=bound_label),
             mark_settle(ax, result, settle_time_of(result, settle_time))]
    mark_stop(ax, result)
    if log:
        values = result.error if bound is None else np.append(result.error, bound)
        log_axis(ax, values)
    else:
        ax.set_ylim(bottom=0)
    time_axis(ax, result)
    ax.set_ylabel(ERROR_LABEL)
    ax.grid(True, alpha=0.3)
    handles = ax.get_legend_handles_labels()[0]
    return handles + [h for h in extra if h is not None]


@of_a_run
def plot_errors(result: Result, path=None, *, title=None, log=False, labels=None, bound=None,
                bound_label=None, settle_time=None):
    """||x_i(t) - x_d(t)|| of each agent over time on one axis (Figures 4 and 5): work time
    shaded for an intermittent law, the claim's ``bound`` [m] and T0 (``settle_time``,
    default ``metadata["settle_time"]``) marked. The Figure, or the path written."""
    fig, (ax,) = new_figure(figsize=(7.4, 4.4))
    outside_legend(fig, draw_errors(ax, result, log=log, labels=labels, bound=bound,
                                    bound_label=bound_label, settle_time=settle_time))
    set_title(fig, result, title, "Tracking errors")
    return save_figure(fig, path)


@of_a_run
def plot_error_panels(result: Result, path=None, *, title=None, labels=None, bound=None,
                      bound_label=None, settle_time=None):
    """The ``errors`` figure: tracking errors ||x_i(t) - x_d(t)|| on a linear (left) and a
    log (right) axis, as :func:`plot_errors`. The Figure, or the path written."""
    fig, axes = new_figure(1, 2, figsize=(11.5, 4.2))
    handles = []
    for ax, log in zip(axes, (False, True)):
        handles = draw_errors(ax, result, log=log, labels=labels, bound=bound,
                              bound_label=bound_label, settle_time=settle_time)
        ax.set_title("log scale" if log else "linear scale", fontsize="small")
    axes[1].sharex(axes[0])
    outside_legend(fig, handles)
    set_title(fig, result, title, "Tracking errors")
    return save_figure(fig, path)


@of_a_run
def plot_paths(result: Result, path=None, *, title=None, labels=None):
    """Task-space paths (coordinates 1 and 2) of every agent and the desired path x_d
    (thick dashed black) on one axes, starts as circles, ends as squares, a red 'x' at each
    agent's last point if the run stopped (Figure 3's plane). For many agents
    :func:`armsync.plots_paths.plot_task_paths` draws small multiples. The Figure, or the
    path written."""
    result.need_trajectory("plot_paths")
    if result.x.shape[-1] < 2:
        raise ValueError(f"plot_paths needs m >= 2 task coordinates, got m = {result.x.shape[-1]}.")
    fig, (ax,) = new_figure(figsize=(7.2, 5.4))
    ax.plot(result.xd[:, 0], result.xd[:, 1], **DESIRED_STYLE, label=r"desired $x_d$", zorder=3)
    for i, label in enumerate(agent_labels(result, labels)):
        c = agent_color(i)
        ax.plot(result.x[:, i, 0], result.x[:, i, 1], lw=1.2, color=c, label=label)
        ax.plot(*result.x[0, i, :2], "o", color=c, mec="k", ms=6, zorder=4)
        if result.status.ok:
            ax.plot(*result.x[-1, i, :2], "s", color=c, mec="k", ms=6, zorder=4)
    handles = ax.get_legend_handles_labels()[0] + path_markers(result)
    if not result.status.ok:
        ax.plot(result.x[-1, :, 0], result.x[-1, :, 1], "x", color="red", ms=9, mew=2, zorder=5)
    ax.set(xlabel=r"$x_1$ [m]", ylabel=r"$x_2$ [m]", aspect="equal")
    ax.grid(True, alpha=0.3)
    outside_legend(fig, handles)
    set_title(fig, result, title, "Task-space paths")
    return save_figure(fig, path)


def path_markers(result: Result) -> list:
    """Legend handles of the start, end (or stop) markers of path plots."""
    handles = [Line2D([], [], ls="", marker="o", color="0.6", mec="k", label="start")]
    if result.status.ok:
        return handles + [Line2D([], [], ls="", marker="s", color="0.6", mec="k", label="end")]
    return handles + [Line2D([], [], ls="", marker="x", color="red", mew=2,
                             label="last point (stopped)")]


def plot_comparison(results: Sequence[Result], path=None, *, labels: Sequence[str], title=None,
                    log=True, bound=None, bound_label=None, settle_time=None):
    """max_i ||x_i(t) - x_d(t)|| of several runs on one axis; a run that stopped early ends
    in a red 'x' and says so in its legend entry; ``bound`` [m] and T0 (``settle_time``)
    marked when given. The time axis ends where the longest run ended. The Figure, or the
    path written."""
    results, labels = list(results), list(labels)
    if not results or len(labels) != len(results):
        raise ValueError(f"`labels` needs one entry per result: {len(labels)} labels for "
                         f"{len(results)} results ({labels!r}).")
    fig, (ax,) = new_figure(figsize=(8.4, 5.0))
    styles = ("-", "--", ":", "-.")
    worst = []
    for n, (res, label) in enumerate(zip(results, labels)):
        err = res.error.max(axis=1)
        worst.append(err)
        if log:
            err = np.maximum(err, LOG_FLOOR)
        if not res.status.ok:
            label = f"{label} — {stop_text(res)}"
        ax.plot(res.t, err, lw=1.3, ls=styles[n % len(styles)], color=f"C{n}", label=label)
        if not res.status.ok and res.t.size:
            ax.plot(res.t[-1], err[-1], "x", color="red", ms=9, mew=2, zorder=5)
    longest = max(results, key=lambda r: r.t[-1] if r.t.size else -np.inf)
    extra = [mark_bound(ax, bound, label=bound_label),
             mark_settle(ax, longest, None if settle_time is None else float(settle_time))]
    if log:
        log_axis(ax, np.concatenate(worst + ([] if bound is None else [[float(bound)]])))
    time_axis(ax, longest)
    ax.set_ylabel(WORST_ERROR_LABEL)
    ax.grid(True, alpha=0.3)
    handles = ax.get_legend_handles_labels()[0] + [h for h in extra if h is not None]
    fig.legend(handles=_unique(handles), loc="outside lower center", fontsize="small",
               frameon=False, ncols=1)
    fig.suptitle(title or "Tracking error, worst agent", fontsize="medium")
    return save_figure(fig, path)


def plot_reproduction(result_by_name: Mapping[str, Result], out_dir) -> list[Path]:
    """For each run write ``<name>-paths.png`` (:func:`plot_paths`) and ``<name>-errors.png``
    (:func:`plot_error_panels`) under ``out_dir``; returns the paths written, in that order.
    (``armsync reproduce paper`` writes more: :mod:`armsync.report.reproduce`.)"""
    out_dir = Path(out_dir)
    written = []
    for name, result in result_by_name.items():
        title = (result.metadata or {}).get("label") or name
        stem = file_component(name)  # a run's name is user text: never a path
        written.append(plot_paths(result, path_inside(out_dir, f"{stem}-paths.png"),
                                  title=title))
        written.append(plot_error_panels(result, path_inside(out_dir, f"{stem}-errors.png"),
                                         title=title))
    return written


def plot_compare(items, path=None, *, settle_time: float):
    """Two panels on a shared time axis: max_i ||x_i - x_d|| (log y) and cumulative
    messages (log y) of each (label, result, (t, messages) or None) in ``items`` (``armsync
    compare``); T0 dashed. The Figure, or the path written."""
    fig, (ax_err, ax_msg) = new_figure(2, 1, figsize=(9.2, 7.2))
    ax_msg.sharex(ax_err)
    errors = []
    # Scenarios with the same channels and schedule send the same: the styles keep both seen.
    styles = ("-", "--", ":", "-.")
    end = 0.0
    for n, (label, result, cum) in enumerate(items):
        err = np.max(result.error, axis=1)
        errors.append(err)
        end = max(end, float(result.t[-1]) if result.t.size else 0.0)
        text = label if result.status.ok else f"{label} — {stop_text(result)}"
        (line,) = ax_err.plot(result.t, np.maximum(err, LOG_FLOOR), lw=1.3, label=text,
                              ls=styles[n % len(styles)])
        if not result.status.ok and result.t.size:
            ax_err.plot(result.t[-1], max(err[-1], LOG_FLOOR), "x", color="red", ms=9, mew=2,
                        zorder=5)
        if cum is not None:
            ax_msg.plot(*cum, lw=1.3, color=line.get_color(), ls=styles[n % len(styles)],
                        drawstyle="steps-post")
    log_axis(ax_err, np.concatenate(errors) if errors else np.zeros(0))
    for ax in (ax_err, ax_msg):
        ax.axvline(settle_time, **SETTLE_STYLE,
                   label=f"T0 = {settle_time:g} s" if ax is ax_err else None)
        ax.grid(True, alpha=0.3)
    start = min((float(r.t[0]) for _, r, _ in items if r.t.size), default=0.0)
    ax_err.set_xlim(start, max(end, start + 1e-9))
    ax_err.set(ylabel=WORST_ERROR_LABEL)
    ax_err.set_title("Tracking error, worst agent", fontsize="small")
    ax_msg.set_yscale("log", nonpositive="mask")
    ax_msg.set(xlabel="t [s]", ylabel="messages sent (cumulative)")
    ax_msg.set_title("Communication (a streamed channel: rate x time streamed)",
                     fontsize="small")
    outside_legend(fig, ax_err.get_legend_handles_labels()[0])
    return save_figure(fig, path)


@of_a_run
def plot_messages(result: Result, path=None, *, title=None, bin_s: float = 0.1):
    """Per-agent errors (log) with the send instants of the leader's and the neighbours'
    messages marked below the curves, and the traffic over time (messages per second per
    channel, in bins of ``bin_s``), for a run with a message log. The Figure, or the path
    written."""
    log = result.communication
    if log is None:
        raise ValueError("plot_messages needs a run with a communication log "
                         "(result.communication is None)")
    fig, (ax_err, ax_rate) = new_figure(2, 1, figsize=(8.6, 6.4))
    ax_rate.sharex(ax_err)
    handles = draw_errors(ax_err, result, log=True)
    kinds = [c.kind for c in log.channels]
    sent, channel = log.messages["sent"], log.messages["channel"]
    low = ax_err.get_ylim()[0]
    edges = np.arange(result.t[0], result.t[-1] + bin_s, bin_s)
    for kind, color in (("leader", "black"), ("neighbour", "tab:gray")):
        mine = np.isin(channel, [k for k, c in enumerate(kinds) if c == kind])
        times = np.unique(sent[mine])
        if times.size:
            (h,) = ax_err.plot(times, np.full(times.size, low * (3 if kind == "leader" else 1.5)),
                               "|", color=color, ms=6, ls="none", label=f"{kind} sends")
            handles.append(h)
        count, _ = np.histogram(sent[mine], bins=edges)
        n = max(1, sum(c == kind for c in kinds))
        handles.append(ax_rate.step(edges[:-1], count / bin_s / n, where="post", color=color,
                                    label=f"{kind} messages / s (per channel)")[0])
    handles.append(ax_rate.axhline(log.rate, color="0.6", lw=0.8, ls="--",
                                   label=f"{log.rate:g} Hz stream"))
    ax_rate.set_yscale("log", nonpositive="mask")
    ax_rate.set(ylabel="messages / s")
    ax_rate.grid(True, alpha=0.3)
    time_axis(ax_rate, result)
    ax_err.set_xlabel("")
    outside_legend(fig, handles)
    set_title(fig, result, title, "Messages")
    return save_figure(fig, path)
