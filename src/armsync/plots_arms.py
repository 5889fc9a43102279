"""Figures of arms in space: end-effector paths in 3-D with their coordinates over time (the
3-D form of the paper's Figure 3), and stick figures of every arm at chosen instants.

As in :mod:`armsync.plots`, every function draws on its own Figure with the Agg canvas: it
returns the Figure when ``path`` is None, else writes the file atomically (the format
follows the suffix: PNG, PDF or SVG) and returns its path. Agent i keeps colour
``C{i-1}`` (matplotlib's cycle) in every figure here.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from armsync.plots import (
    agent_color,
    agent_labels,
    blank_figure,
    mark_stop,
    of_a_run,
    save_figure,
    set_title,
    shade_intermittent,
)
from armsync.result import Result
from armsync.robots import AbstractArm, PlanarArm, unstack_arm

COORDINATES = 3
SNAPSHOTS = 4  # default number of instants of plot_arm_snapshots
DESIRED = dict(color="k", ls="--", lw=2.5)
# Axis limits: the data's range plus this share on each side, and at least this share of the
# largest range (a flat path still gets a visible box).
MARGIN, MIN_SPAN = 0.04, 0.08
TICKS = 6  # tick intervals on the longest side of a 3-D box


@of_a_run
def plot_paths_3d(result: Result, path=None, *, title=None, labels=None):
    """End-effector paths of every agent in 3-D beside x_d (thick dashed black), starts as
    circles, ends as squares (a red 'x' at each agent's last point if the run stopped early),
    equal aspect; beside them the three coordinates x_i,k(t) against x_d,k(t) over time, work
    time shaded, up to where the run ended. For a 3-D task (m = 3) or the position part
    (first 3 coordinates) of a 6-D pose task."""
    result.need_trajectory("plot_paths_3d")
    m = result.x.shape[-1]
    if m not in (3, 6):
        raise ValueError(
            f"plot_paths_3d needs a 3-D task space (m = 3, or m = 6 for a pose task whose first "
            f"3 coordinates are the position); this run has m = {m} task coordinates. Use "
            "armsync.plots.plot_paths for a planar task.")
    x, xd, t = result.x[..., :COORDINATES], result.xd[:, :COORDINATES], result.t
    names = agent_labels(result, labels, prefix="agent")
    fig = blank_figure(figsize=(13.0, 6.2))
    grid = fig.add_gridspec(COORDINATES, 2, width_ratios=(1.35, 1.0), wspace=0.08)
    ax = fig.add_subplot(grid[:, 0], projection="3d")
    panels = [fig.add_subplot(grid[k, 1]) for k in range(COORDINATES)]

    ax.plot(*xd.T, **DESIRED, label=r"desired $x_d$", zorder=3)
    for i, name in enumerate(names):
        c = agent_color(i)
        ax.plot(*x[:, i].T, color=c, lw=1.2, label=name)
        ax.plot(*x[0, i, :, None], "o", color=c, mec="k", ms=6)
        if result.status.ok:
            ax.plot(*x[-1, i, :, None], "s", color=c, mec="k", ms=6)
    if not result.status.ok:
        ax.plot(*x[-1].T, "x", color="red", ms=9, mew=2, ls="")
    equal_box(ax, np.concatenate([x.reshape(-1, COORDINATES), xd]))
    ax.set(xlabel=r"$x_1$ [m]", ylabel=r"$x_2$ [m]", zlabel=r"$x_3$ [m]")
    ax.set_title("end-effector paths", fontsize="medium")

    for k, panel in enumerate(panels):
        shade_intermittent(panel, result)  # a continuous law has no rest to tell apart
        for i in range(len(names)):
            panel.plot(t, x[:, i, k], color=agent_color(i), lw=1.0)
        panel.plot(t, xd[:, k], **{**DESIRED, "lw": 2.0}, zorder=3)
        mark_stop(panel, result)
        panel.set_ylabel(rf"$x_{{i,{k + 1}}}$, $x_{{d,{k + 1}}}$ [m]")
        panel.set_xlim(result.t_span[0], t[-1])
        panel.grid(True, alpha=0.3)
        if k < COORDINATES - 1:
            panel.tick_params(labelbottom=False)
        if k:
            panel.sharex(panels[0])
    panels[-1].set_xlabel("t [s]")
    panels[0].set_title("coordinates over time", fontsize="medium")

    handles = [Line2D([], [], **DESIRED, label=r"desired $x_d$")]
    handles += [Line2D([], [], color=agent_color(i), lw=1.5, label=n) for i, n in enumerate(names)]
    handles.append(Line2D([], [], ls="", marker="o", color="0.6", mec="k", label="start"))
    if result.status.ok:
        handles.append(Line2D([], [], ls="", marker="s", color="0.6", mec="k", label="end"))
    else:
        handles.append(Line2D([], [], ls="", marker="x", color="red", mew=2, label="stopped"))
    handles += [h for h in panels[0].get_legend_handles_labels()[0]
                if h.get_label() == "work time" or h.get_label().startswith("stopped (")]
    fig.legend(handles=handles, loc="outside right center", fontsize="small")
    set_title(fig, result, title, "End-effector paths")
    return fig if path is None else save_figure(fig, path)


@of_a_run
def plot_arm_snapshots(result: Result, arms, path=None, *, times=None, title=None,
                       labels=None):
    """Stick figures of every arm (base, joints as dots, tool point as a diamond) at chosen
    instants, one panel per instant, with x_d(t) marked (black star) and the x_d path faint.

    ``arms``: the stacked arms of the network (``build_network(scenario).arms``) or one arm
    per agent (``scenario.arms``). Arms with ``joint_positions(q)`` (e.g. UrdfArm) are drawn
    in 3-D; planar arms (PlanarArm, or a task with m = 2) in the plane, from the base at the
    origin for a PlanarArm. ``times`` [s] snap to the nearest saved instants (default: 4
    spread evenly over the saved times, the first and the last included)."""
    result.need_trajectory("plot_arm_snapshots")
    n_agents, n_dof = result.n_agents, result.q.shape[-1]
    agents = agent_arms(arms, n_agents)
    for i, arm in enumerate(agents):
        if arm.n_dof != n_dof:
            raise ValueError(f"arms: agent {i + 1} has {arm.n_dof} joints, the run {n_dof}")
    index = _snapshot_index(result.t, times)
    planar = result.x.shape[-1] == 2 or all(isinstance(a, PlanarArm) for a in agents)
    dim = 2 if planar else COORDINATES
    # sticks[j][i]: (points, dim) of agent i at instant j
    per_agent = [stick_points(arm, result.q[index, i], i)[..., :dim] for i, arm in enumerate(agents)]
    sticks = [[p[k] for p in per_agent] for k in range(len(index))]
    xd = result.xd[:, :dim]
    names = agent_labels(result, labels, prefix="agent")

    count = len(index)
    ncols = 2 if count == 4 else min(count, 3)
    nrows = -(-count // ncols)
    fig = blank_figure(figsize=(5.2 * ncols + 1.6, 4.6 * nrows + 0.6))
    extra = dict(projection="3d") if dim == 3 else {}
    axes = [fig.add_subplot(nrows, ncols, k + 1, **extra) for k in range(count)]
    everything = np.concatenate([xd, *(p for row in sticks for p in row)])
    for ax, j, row in zip(axes, index, sticks):
        ax.plot(*xd.T, color="k", ls="--", lw=1.0, alpha=0.45)
        for i, points in enumerate(row):
            c = agent_color(i)
            ax.plot(*points.T, "-o", color=c, lw=2.0, ms=3.5, mec=c)
            ax.plot(*points[:1].T, "s", color="0.25", ms=5)
            ax.plot(*points[-1:].T, "D", color=c, mec="k", ms=6)
        ax.plot(*xd[j, :, None], "*", color="k", ms=13, mec="w", mew=0.6, zorder=5)
        phase = "work time" if result.work[j] else "rest time"
        ax.set_title(f"t = {result.t[j]:.6g} s ({phase})", fontsize="medium")
        space_axes(ax, everything, dim)

    handles = [Line2D([], [], color=agent_color(i), lw=2, marker="o", ms=3.5, label=n)
               for i, n in enumerate(names)]
    handles += [Line2D([], [], ls="", marker="s", color="0.25", ms=5, label="base"),
                Line2D([], [], ls="", marker="D", color="0.6", mec="k", ms=6, label="tool point"),
                Line2D([], [], ls="", marker="*", color="k", ms=13, label=r"$x_d(t)$"),
                Line2D([], [], color="k", ls="--", lw=1.0, alpha=0.45, label=r"path of $x_d$")]
    fig.legend(handles=handles, loc="outside right center", fontsize="small")
    set_title(fig, result, title, "Arm configurations")
    return fig if path is None else save_figure(fig, path)


# --- helpers ----------------------------------------------------------------------------
def space_axes(ax, points: np.ndarray, dim: int) -> None:
    """Limits and labels of a workspace axes holding ``points`` (K, dim): an equal 3-D box,
    or equal-aspect planar limits with a grid."""
    if dim == 3:
        equal_box(ax, points)
        ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    else:
        lo, hi = axis_limits(points)
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal",
               xlabel="x [m]", ylabel="y [m]")
        ax.grid(True, alpha=0.3)


def agent_arms(arms, n: int) -> list:
    """One arm per agent from stacked arms or a sequence of arms."""
    if isinstance(arms, AbstractArm):
        leaves = jax.tree_util.tree_leaves(arms)
        if not all(np.ndim(leaf) >= 1 and np.shape(leaf)[0] == n for leaf in leaves):
            raise ValueError(f"arms: expected the stacked arms of {n} agents "
                             "(build_network(scenario).arms) or a sequence of one arm per "
                             f"agent, got {arms.describe()} without an agent axis of {n}")
        return [unstack_arm(arms, i) for i in range(n)]
    if isinstance(arms, Sequence) and not isinstance(arms, str):
        arms = list(arms)
        if len(arms) != n or not all(isinstance(a, AbstractArm) for a in arms):
            raise ValueError(f"arms: expected {n} arm models (one per agent), got "
                             f"{len(arms)} item(s) of {sorted({type(a).__name__ for a in arms})}")
        return arms
    raise ValueError(f"arms: expected stacked arms or a sequence of {n} arms, got a "
                     f"{type(arms).__name__}")


def stick_points(arm, q, i: int) -> np.ndarray:
    """(K, points, 2 or 3): agent i's stick figure (base, joint origins, tool point) [m] at
    each of the K rows of ``q``."""
    q = np.asarray(q, dtype=float)
    if isinstance(arm, PlanarArm):
        phi = np.cumsum(q, axis=-1)
        lengths = np.asarray(arm.link_lengths)[:, None]
        links = lengths * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        return np.concatenate([np.zeros((q.shape[0], 1, 2)), np.cumsum(links, axis=-2)], 1)
    if not callable(getattr(arm, "joint_positions", None)):
        raise ValueError(f"plot_arm_snapshots: agent {i + 1} ({arm.describe()}) has no "
                         "joint_positions(q) to draw it from")
    return np.stack([np.asarray(_joint_positions(arm, row), dtype=float) for row in q])


@eqx.filter_jit
def _joint_positions(arm, q):
    # One compilation serves every agent of a model and any number of instants (the arm
    # is an argument, not a constant; q is one instant).
    return arm.joint_positions(q)


def _snapshot_index(t: np.ndarray, times) -> list[int]:
    """Indices of the saved instants nearest ``times`` (default: SNAPSHOTS spread evenly)."""
    if times is None:
        return sorted(set(np.round(np.linspace(0, t.size - 1, SNAPSHOTS)).astype(int).tolist()))
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if times.ndim != 1 or not times.size or not np.isfinite(times).all():
        raise ValueError(f"times = {times!r}: expected one or more finite instants [s]")
    slack = 1e-9 * max(1.0, abs(t[-1]))
    outside = times[(times < t[0] - slack) | (times > t[-1] + slack)]
    if outside.size:
        raise ValueError(f"times: {outside.tolist()} outside the saved instants "
                         f"[{t[0]:g}, {t[-1]:g}] s")
    return [int(np.argmin(np.abs(t - s))) for s in times]


def axis_limits(points: np.ndarray):
    """(lo, hi) per coordinate over the finite points, with MARGIN and MIN_SPAN."""
    points = points[np.isfinite(points).all(axis=1)]
    if not points.size:
        return np.full(points.shape[1], -1.0), np.full(points.shape[1], 1.0)
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, max(MIN_SPAN * (hi - lo).max(), 1e-6))
    mid = (lo + hi) / 2
    return mid - (0.5 + MARGIN) * span, mid + (0.5 + MARGIN) * span


def equal_box(ax, points: np.ndarray) -> None:
    """Limits of a 3-D axes around ``points``, the box proportional to them (equal aspect)."""
    lo, hi = axis_limits(points)
    span = hi - lo
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]))
    ax.set_box_aspect(tuple(span))
    # Ticks in proportion to each side's length, so that a short side does not crowd.
    for axis, side, pad in zip((ax.xaxis, ax.yaxis, ax.zaxis), span, (8, 8, 4)):
        axis.set_major_locator(MaxNLocator(max(2, round(TICKS * side / span.max())),
                                            steps=(1, 2, 2.5, 5, 10)))
        axis.labelpad = pad
