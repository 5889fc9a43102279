"""The ``paths`` figure of a run: the task coordinates x_i,k(t) against x_d,k(t) over time
(the paper's Figure 3) beside the path in the plane, one panel per agent when there are
many (small multiples: six paths on one axes are a tangle). A 3-D task goes to
:func:`armsync.plots_arms.plot_paths_3d`.

As everywhere in the figure modules: the Figure when ``path`` is None, else the path
written (PNG, PDF or SVG by its suffix); the time axis ends where the run ended.
"""

from __future__ import annotations

import numpy as np

from armsync.plots import (
    DESIRED_STYLE,
    agent_color,
    agent_labels,
    blank_figure,
    mark_stop,
    of_a_run,
    outside_legend,
    path_markers,
    save_figure,
    set_title,
    shade_intermittent,
    time_axis,
)
from armsync.result import Result

# Up to this many agents share one plane; more get one panel each.
SHARED_PLANE_AGENTS = 3
MULTIPLE_COLUMNS = 3
MARGIN = 0.06  # share of the range added around the small multiples' common limits


@of_a_run
def plot_task_paths(result: Result, path=None, *, title=None, labels=None,
                    small_multiples: bool | None = None):
    """Left: x_i,k(t) of every agent against x_d,k(t) (dashed black), one panel per task
    coordinate (the first three of a longer task). Right: the path of coordinates 1 and 2
    in the plane beside x_d, starts as circles, ends as squares (a red 'x' where a stopped
    run ended); one panel per agent when ``small_multiples`` (default: more than
    SHARED_PLANE_AGENTS agents). A 3-D task (m = 3, or a 6-D pose) is drawn by
    :func:`armsync.plots_arms.plot_paths_3d`. The Figure, or the path written."""
    result.need_trajectory("plot_task_paths")
    m = result.x.shape[-1]
    if m in (3, 6):
        from armsync.plots_arms import plot_paths_3d

        return plot_paths_3d(result, path, title=title, labels=labels)
    names = agent_labels(result, labels)
    if small_multiples is None:
        small_multiples = result.n_agents > SHARED_PLANE_AGENTS
    shown = min(m, 3)
    if m < 2:
        fig = blank_figure(figsize=(8.6, 1.4 + 1.8 * shown))
        left, right = fig, None
    else:
        wide = small_multiples and result.n_agents > 1
        fig = blank_figure(figsize=(15.0 if wide else 12.5, 6.2))
        left, right = fig.subfigures(1, 2, width_ratios=(1.0, 1.25 if wide else 1.0))
    panels = left.subplots(shown, 1, sharex=True, squeeze=False).ravel()
    for k, ax in enumerate(panels):
        shade_intermittent(ax, result)
        for i, name in enumerate(names):
            ax.plot(result.t, result.x[:, i, k], lw=1.1, color=agent_color(i), label=name)
        ax.plot(result.t, result.xd[:, k], **DESIRED_STYLE, zorder=3, label=r"desired $x_d$")
        mark_stop(ax, result)
        ax.set_ylabel(rf"$x_{{i,{k + 1}}}$, $x_{{d,{k + 1}}}$ [m]")
        ax.grid(True, alpha=0.3)
    time_axis(panels[-1], result)
    panels[0].set_title("coordinates over time", fontsize="small")
    handles = panels[0].get_legend_handles_labels()[0]
    if right is not None:
        if small_multiples:
            _draw_small_multiples(right, result, names)
        else:
            _draw_plane(right.subplots(), result, range(result.n_agents))
        handles += path_markers(result)
    outside_legend(fig, handles)
    set_title(fig, result, title, "Task-space paths")
    return save_figure(fig, path)


def _draw_plane(ax, result: Result, agents) -> None:
    """x_d and the paths of ``agents`` (0-based) in coordinates 1 and 2."""
    ax.plot(result.xd[:, 0], result.xd[:, 1], **{**DESIRED_STYLE, "lw": 1.6}, zorder=3)
    for i in agents:
        c = agent_color(i)
        xi = result.x[:, i, :2]
        ax.plot(xi[:, 0], xi[:, 1], lw=1.2, color=c)
        ax.plot(*xi[0], "o", color=c, mec="k", ms=6, zorder=4)
        if result.status.ok:
            ax.plot(*xi[-1], "s", color=c, mec="k", ms=6, zorder=4)
        else:
            ax.plot(*xi[-1], "x", color="red", ms=9, mew=2, zorder=5)
    ax.set(xlabel=r"$x_1$ [m]", ylabel=r"$x_2$ [m]", aspect="equal")
    ax.grid(True, alpha=0.3)


def _draw_small_multiples(subfig, result: Result, names) -> None:
    """One panel per agent with x_d, all on the same limits (the panels compare)."""
    n = result.n_agents
    ncols = min(n, MULTIPLE_COLUMNS)
    nrows = -(-n // ncols)
    axes = subfig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    points = np.concatenate([result.x[..., :2].reshape(-1, 2), result.xd[:, :2]])
    points = points[np.isfinite(points).all(axis=1)]
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = MARGIN * max(float((hi - lo).max()), 1e-6)
    for i, ax in enumerate(axes):
        if i >= n:
            ax.set_visible(False)
            continue
        _draw_plane(ax, result, [i])
        ax.set_title(names[i], fontsize="small", color=agent_color(i))
        ax.set(xlim=(lo[0] - pad, hi[0] + pad), ylim=(lo[1] - pad, hi[1] + pad))
        if i % ncols:
            ax.set_ylabel("")
        if i < n - ncols:
            ax.set_xlabel("")
