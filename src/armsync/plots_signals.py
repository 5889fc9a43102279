"""Time series of a run beside the tracking errors (:func:`armsync.plots.plot_error_panels`):
|det J_i| with the singular watch and the unwatched passages through det J_i = 0, the
pinning and coupling torques, the joint angles, and the estimation errors of a law whose
agents track their own estimate of x_d (the observer law's C w_i).

As everywhere in the figure modules: each function returns the Figure when ``path`` is
None, else writes the file (PNG, PDF or SVG by its suffix) and returns its path; the time
axis ends where the run ended; legends sit right of the axes; agent i keeps colour C{i-1}.
"""

from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.transforms import blended_transform_factory

from armsync.plots import (
    LOG_FLOOR,
    agent_color,
    agent_labels,
    log_axis,
    mark_settle,
    mark_stop,
    new_figure,
    of_a_run,
    outside_legend,
    save_figure,
    set_title,
    settle_time_of,
    shade_intermittent,
    time_axis,
)
from armsync.result import Result

THRESHOLD_STYLE = dict(color="red", lw=1.0, ls=":")
PANEL_HEIGHT = 1.6  # [in] per joint panel of plot_joints


def singular_threshold_of(result: Result, threshold):
    """``threshold``, else ``metadata["singular_threshold"]`` (None: the watch is off),
    else the solver's ``singular_threshold``; None or 0 means no watch."""
    if threshold is None:
        meta = result.metadata or {}
        threshold = (meta["singular_threshold"] if "singular_threshold" in meta
                     else (result.solver or {}).get("singular_threshold"))
    return float(threshold) if threshold else None


def pinned_of(result: Result, pinned) -> list[int]:
    """1-based pinned agents: ``pinned``, else ``metadata["pinned"]``, else none known."""
    if pinned is None:
        pinned = (result.metadata or {}).get("pinned") or []
    pinned = [int(i) for i in pinned]
    bad = [i for i in pinned if not 1 <= i <= result.n_agents]
    if bad:
        raise ValueError(f"pinned = {pinned!r}: agents {bad} outside 1..{result.n_agents}")
    return pinned


@of_a_run
def plot_manipulability(result: Result, path=None, *, title=None, labels=None,
                        threshold=None):
    """The ``manipulability`` figure: the singular watch's measure |det J_s,i(q_i)| of each
    agent over time (log axis; sqrt(det J_s J_s^T) for a redundant arm; J_s = J scaled by
    ``solver.singular_length`` L, :func:`armsync.engine.closed_loop.jacobian_measure`; with
    L = 1 m it is |det J| in SI units). Marked: the singular watch's ``threshold``
    (default: the run's ``singular_threshold``; it stops the run only where the law uses
    J_i^{-1}), the stop, and every unwatched passage through det J_i = 0 in
    ``result.passages`` (a triangle at the bottom, in the agent's colour: legal, e.g. in rest
    time where law (9) applies no torque). Work time shaded for an intermittent law. The
    Figure, or the path written."""
    fig, (ax,) = new_figure(figsize=(8.6, 4.4))
    shade_intermittent(ax, result)
    det = np.asarray(result.manipulability, dtype=float)
    for i, label in enumerate(agent_labels(result, labels)):
        ax.plot(result.t, np.maximum(det[:, i], LOG_FLOOR), lw=1.2, color=agent_color(i),
                label=label)
    handles = ax.get_legend_handles_labels()[0]
    threshold = singular_threshold_of(result, threshold)
    length = float(result.solver.get("singular_length", 1.0))
    measure = "|det J|" if length == 1.0 else f"|det J_s| (L = {length:g} m)"
    if threshold is not None:
        handles.append(ax.axhline(threshold, **THRESHOLD_STYLE,
                                  label=f"singular watch {measure} = {threshold:g}"))
    mark_stop(ax, result)
    if result.passages:
        # x in data, y in axes: the passages sit on the bottom edge whatever the decades.
        at_bottom = blended_transform_factory(ax.transData, ax.transAxes)
        for p in result.passages:
            ax.plot(p["t"], 0.03, "^", color=agent_color(p["agent"] - 1), mec="k", ms=7,
                    transform=at_bottom, clip_on=False, zorder=5)
        listed = len(result.passages)
        total = listed if result.passage_counts is None else int(np.sum(result.passage_counts))
        count = f"{listed}" if total == listed else f"first {listed} of {total}"
        handles.append(Line2D([], [], ls="", marker="^", color="0.6", mec="k", ms=7,
                              label=f"passage through det J = 0, unwatched ({count})"))
    handles += [h for h in ax.get_legend_handles_labels()[0] if h.get_label() == "work time"
                or h.get_label().startswith("stopped (")]
    log_axis(ax, np.append(det, threshold or np.inf))
    time_axis(ax, result)
    ax.set_ylabel(r"$|\det J_i(q_i)|$" if length == 1.0 else r"$|\det J_{s,i}(q_i)|$")
    ax.grid(True, which="major", alpha=0.3)
    outside_legend(fig, handles)
    set_title(fig, result, title, "Manipulability")
    return save_figure(fig, path)


@of_a_run
def plot_torques(result: Result, path=None, *, title=None, labels=None, pinned=None):
    """The ``torques`` figure: the norm per agent of the pinning torque ||u_i(t)|| (top) and
    of the coupling torque (bottom), log axes [N m].

    Norms per agent rather than per-joint panels: with 6 agents of 2 to 7 joints, per-joint
    panels are 12 to 42 curves in up to 7 panels, and their scale hides which agent works
    hard; a norm keeps one curve per agent, one colour per agent, for any number of joints
    (the per-joint torques are in result.nc). Log axes because the torques near a singular
    J^{-1} grow by decades before a stop; instants of zero torque (rest time of law (9),
    an agent that is not pinned) leave gaps. Only pinned agents (``pinned``, default
    ``metadata["pinned"]``) are drawn in the top panel when they are known. The Figure,
    or the path written."""
    result.need_trajectory("plot_torques")
    names = agent_labels(result, labels)
    pinned = pinned_of(result, pinned)
    fig, (ax_u, ax_c) = new_figure(2, 1, figsize=(8.6, 6.0), sharex=True)
    u = np.linalg.norm(result.u, axis=-1)
    c = np.linalg.norm(result.coupling, axis=-1)
    for ax, values, what in ((ax_u, u, "pinning"), (ax_c, c, "coupling")):
        shade_intermittent(ax, result)
        for i, name in enumerate(names):
            if what == "pinning" and pinned and i + 1 not in pinned:
                continue
            ax.plot(result.t, np.where(values[:, i] > 0, values[:, i], np.nan), lw=1.1,
                    color=agent_color(i), label=name)
        mark_stop(ax, result)
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    ax_u.set_ylabel(r"$\|u_i(t)\|$ [N m]")
    ax_c.set_ylabel("norm [N m]")
    who = f" (pinned agents {', '.join(map(str, pinned))})" if pinned else ""
    ax_u.set_title(f"pinning torque{who}", fontsize="small")
    ax_c.set_title("coupling torque", fontsize="small")
    time_axis(ax_c, result)
    handles = [Line2D([], [], color=agent_color(i), lw=1.5, label=n) for i, n in enumerate(names)]
    outside_legend(fig, handles + ax_c.get_legend_handles_labels()[0])
    set_title(fig, result, title, "Torques")
    return save_figure(fig, path)


@of_a_run
def plot_joints(result: Result, path=None, *, title=None, labels=None):
    """The ``joints`` figure: joint angles q_{i,k}(t) [rad], one panel per joint k, one
    curve per agent; work time shaded for an intermittent law, the stop marked. The Figure,
    or the path written."""
    result.need_trajectory("plot_joints")
    names = agent_labels(result, labels)
    n_dof = result.q.shape[-1]
    fig, axes = new_figure(n_dof, 1, figsize=(8.6, 1.2 + PANEL_HEIGHT * n_dof), sharex=True)
    for k, ax in enumerate(axes):
        shade_intermittent(ax, result)
        for i, name in enumerate(names):
            ax.plot(result.t, result.q[:, i, k], lw=1.1, color=agent_color(i), label=name)
        mark_stop(ax, result)
        ax.set_ylabel(rf"$q_{{i,{k + 1}}}$ [rad]")
        ax.grid(True, alpha=0.3)
    time_axis(axes[-1], result)
    outside_legend(fig, axes[0].get_legend_handles_labels()[0])
    set_title(fig, result, title, "Joint angles")
    return save_figure(fig, path)


def estimation_label(result: Result) -> str:
    """The y label of the estimation errors: ||C w_i - x_d|| under the observer law (its
    estimate w_i of the leader's exosystem state), ||x_d,i - x_d|| for another law that
    gives each agent its own x_d."""
    if (result.metadata or {}).get("law") == "observer":
        return r"$\|C w_i(t) - x_d(t)\|$ [m]"
    return r"$\|x_{d,i}(t) - x_d(t)\|$ [m]"


def draw_estimation_errors(ax, result: Result, *, log: bool, labels=None,
                           settle_time=None) -> list:
    """One axes of per-agent estimation errors ||x_d,i(t) - x_d(t)||
    (:attr:`armsync.result.Result.estimation_error`), as
    :func:`armsync.plots.draw_errors` draws the tracking errors: work time shaded for an
    intermittent law, T0 and the stop marked. Returns the legend handles."""
    error = result.estimation_error
    shade_intermittent(ax, result)
    for i, label in enumerate(agent_labels(result, labels)):
        ax.plot(result.t, np.maximum(error[:, i], LOG_FLOOR) if log else error[:, i],
                lw=1.2, color=agent_color(i), label=label)
    settle = mark_settle(ax, result, settle_time_of(result, settle_time))
    mark_stop(ax, result)
    if log:
        log_axis(ax, error)
    else:
        ax.set_ylim(bottom=0)
    time_axis(ax, result)
    ax.set_ylabel(estimation_label(result))
    ax.grid(True, alpha=0.3)
    return ax.get_legend_handles_labels()[0] + ([] if settle is None else [settle])


@of_a_run
def plot_estimation(result: Result, path=None, *, title=None, labels=None, settle_time=None):
    """The ``estimation`` figure: the estimation error ||C w_i(t) - x_d(t)|| of each agent
    (how far the x_d it tracks, ``result.reference``, is from the leader's) on a linear
    (left) and a log (right) axis, T0 (``settle_time``, default ``metadata["settle_time"]``)
    and the stop marked. A ValueError for a run without a per-agent reference. The
    Figure, or the path written."""
    if result.estimation_error is None:
        raise ValueError("estimation: this run has no per-agent reference (result.reference "
                         "is None): every agent tracks the true x_d; laws that give each "
                         "agent its own estimate (law = \"observer\") save it")
    fig, axes = new_figure(1, 2, figsize=(11.5, 4.2))
    handles = []
    for ax, log in zip(axes, (False, True)):
        handles = draw_estimation_errors(ax, result, log=log, labels=labels,
                                         settle_time=settle_time)
        ax.set_title("log scale" if log else "linear scale", fontsize="small")
    axes[1].sharex(axes[0])
    outside_legend(fig, handles)
    set_title(fig, result, title, "Estimation errors")
    return save_figure(fig, path)
