"""Animations of a run: stick figures of every arm moving, as a GIF or an MP4 file.

:func:`animate_run` draws every agent's arm (planar arms in the plane, URDF arms in 3-D, as
:func:`armsync.plots_arms.plot_arm_snapshots` does) at evenly spaced saved instants, with
the desired point x_d(t), each end effector's trail up to that instant, the time, the work
or rest state of an intermittent law, the passages through singular configurations
(``Result.passages``) as they happen and where the run stopped (``Result.status``). Below
the arms a time line shows the tracking errors with work time shaded, the passages as ticks
and a cursor at the frame's time.

The frames are drawn with matplotlib's Agg canvas (no pyplot state) through
``matplotlib.animation.FuncAnimation``; ``.gif`` files are written by ``PillowWriter``,
``.mp4`` files by ``FFMpegWriter`` where ffmpeg is installed. The file is written
atomically (:func:`armsync.io.atomic_write`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.lines import Line2D

from armsync.errors import ArmsyncError, SimulationError
from armsync.io import atomic_write
from armsync.plots import as_result, blank_figure, mark_stop, shade_work
from armsync.plots_arms import agent_arms, agent_color, space_axes, stick_points
from armsync.result import Result
from armsync.robots import PlanarArm
from armsync.validate import is_integral, real

__all__ = ["FORMATS", "animate_run", "frame_indices"]

# Suffix -> matplotlib writer name.
FORMATS = {".gif": "pillow", ".mp4": "ffmpeg"}
MAX_FRAMES = 200  # default cap on the frames of one animation
DPI = 80          # default resolution: a 7.6 x 6.8 in figure is 608 x 544 pixels
PASSAGE = dict(ls="", marker="o", ms=11, mfc="none", mec="darkorange", mew=2.0)
STOP = dict(ls="", marker="X", ms=14, color="red", mec="k", mew=0.8)
WORK_BOX = dict(boxstyle="round", fc="#d9f0d9", ec="0.5")
REST_BOX = dict(boxstyle="round", fc="0.92", ec="0.5")


def frame_indices(n_saved: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Indices of the saved instants an animation shows, increasing and distinct: every
    instant when there are at most ``max_frames``, else ``max_frames`` of them spread
    evenly, the first and the last included. Its length is the animation's frame count."""
    if n_saved <= max_frames:
        return np.arange(n_saved)
    # Spacing (n_saved - 1) / (max_frames - 1) >= 1, so the floors are distinct; the small
    # shift keeps an exact integer such as the last index from flooring one below.
    return np.floor(np.linspace(0, n_saved - 1, max_frames) + 1e-9).astype(int)


def animate_run(result_or_path, out, *, arms=None, fps: float = 25, max_frames: int = MAX_FRAMES,
                dpi: float = DPI, title=None) -> Path:
    """Write an animation of the run's arms to ``out`` (``.gif`` or ``.mp4``); returns the
    path.

    Args:
        result_or_path: a :class:`~armsync.result.Result` with its trajectory, or a saved
            run (a run folder holding result.nc, or the .nc file).
        out: the file to write; its suffix picks the format (``.gif``: Pillow; ``.mp4``:
            ffmpeg, which must be installed).
        arms: the agents' robot models (``scenario.arms`` or the stacked arms of
            ``build_network(scenario).arms``); default: rebuilt from the scenario saved in
            the result (:func:`armsync.result_io.scenario_from_result`).
        fps: frames per second of the file.
        max_frames: at most this many frames: the saved instants are sampled evenly (the
            first and last kept), so the file holds ``len(frame_indices(T, max_frames))``
            = min(T, max_frames) frames for T saved instants, and plays the run at
            (t_end - t0) / (frames / fps) times real time.
        dpi: pixels per inch of the frames.
        title: the figure's title (default: the run's label or scenario name).

    Raises ArmsyncError for an unknown suffix, ``.mp4`` without ffmpeg, or a bad option;
    SimulationError for a run saved without its trajectory.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ArmsyncError(f"out = {str(out)!r}: expected a .gif or .mp4 file, not "
                           f"{suffix or 'no suffix'!r}")
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise ArmsyncError(f"out = {str(out)!r}: writing .mp4 needs ffmpeg, which matplotlib "
                           "cannot find; install ffmpeg (e.g. apt-get install ffmpeg) or "
                           "write a .gif")
    fps = real(fps, "fps", error=ArmsyncError, gt=0)
    dpi = real(dpi, "dpi", error=ArmsyncError, gt=0)
    if not is_integral(max_frames) or max_frames < 2:
        raise ArmsyncError(f"max_frames = {max_frames!r}: expected an integer >= 2")
    result = as_result(result_or_path)
    if not result.has_trajectory:
        raise SimulationError("animate_run needs the trajectory; this run saved metrics only "
                              "(save = \"metrics\"); rerun with save = \"trajectory\"")
    if arms is None:
        from armsync.result_io import scenario_from_result

        arms = scenario_from_result(result).arms
    scene = _Scene(result, arms, frame_indices(result.t.size, int(max_frames)), title)
    movie = animation.FuncAnimation(scene.fig, scene.update, frames=len(scene.index),
                                    init_func=lambda: scene.artists, blit=False,
                                    interval=1000.0 / fps, repeat=False)
    writer = (animation.PillowWriter(fps=fps) if suffix == ".gif"
              else animation.FFMpegWriter(fps=fps))

    def write(tmp):
        # The writers infer the container from the file name, so write to a name with the
        # right suffix beside the temporary file, then move it over the temporary file.
        named = f"{tmp}{suffix}"
        try:
            movie.save(named, writer=writer, dpi=dpi)
            os.replace(named, tmp)
        finally:
            if os.path.exists(named):
                os.unlink(named)

    return atomic_write(out, write)


class _FrameCanvas(FigureCanvasAgg):
    """An Agg canvas whose ``draw_idle`` does nothing. While saving, FuncAnimation asks for
    an idle redraw after every frame, which on Agg is a full render that nobody sees (the
    writer renders the frame itself): skipping it cuts the cost of an animation by 45 %."""

    def draw_idle(self, *args, **kwargs):
        pass


class _Scene:
    """The figure of an animation and the artists each frame moves."""

    def __init__(self, result: Result, arms, index: np.ndarray, title):
        self.result, self.index = result, index
        n_agents, n_dof = result.n_agents, result.q.shape[-1]
        try:
            agents = agent_arms(arms, n_agents)
        except ValueError as exc:  # plots_arms says what is wrong; here it is bad input
            raise ArmsyncError(str(exc)) from None
        for i, arm in enumerate(agents):
            if arm.n_dof != n_dof:
                raise ArmsyncError(f"arms: agent {i + 1} has {arm.n_dof} joints, the run "
                                   f"{n_dof}")
        planar = result.x.shape[-1] == 2 or all(isinstance(a, PlanarArm) for a in agents)
        self.dim = dim = 2 if planar else 3
        # (N, frames, points, dim): agent i's stick figure at each frame [m]
        self.sticks = np.stack([stick_points(arm, result.q[index, i], i)[..., :dim]
                                for i, arm in enumerate(agents)])
        self.x, self.xd = result.x[..., :dim], result.xd[:, :dim]
        self.passages = [(p, int(np.argmin(np.abs(result.t - p["t"])))) for p in result.passages]
        self.intermittent = not np.all(result.work)
        self._layout(title)

    # --- drawing ----------------------------------------------------------------------
    def _layout(self, title) -> None:
        result, dim = self.result, self.dim
        fig = self.fig = blank_figure(figsize=(7.6, 6.8))
        _FrameCanvas(fig)
        grid = fig.add_gridspec(2, 1, height_ratios=(4.2, 1.0))
        ax = self.ax = fig.add_subplot(grid[0], **({"projection": "3d"} if dim == 3 else {}))
        line = self.line = fig.add_subplot(grid[1])
        everything = np.concatenate([self.xd, self.x.reshape(-1, dim),
                                     self.sticks.reshape(-1, dim)])
        space_axes(ax, everything, dim)
        empty = np.zeros(0)
        ax.plot(*self.xd.T, color="k", ls="--", lw=1.0, alpha=0.35)
        self.target, = ax.plot(*[empty] * dim, "*", color="k", ms=14, mec="w", mew=0.6,
                               zorder=6)
        self.arm_lines, self.tools, self.trails, self.bases = [], [], [], []
        for i in range(result.n_agents):
            c = agent_color(i)
            self.trails.append(ax.plot(*[empty] * dim, color=c, lw=1.0, alpha=0.55)[0])
            self.arm_lines.append(ax.plot(*[empty] * dim, "-o", color=c, lw=2.2, ms=3.5,
                                          mec=c)[0])
            self.bases.append(ax.plot(*[empty] * dim, "s", color="0.25", ms=5)[0])
            self.tools.append(ax.plot(*[empty] * dim, "D", color=c, mec="k", ms=6)[0])
        self.passage_marks, = ax.plot(*[empty] * dim, **PASSAGE, zorder=7)
        self.stop_mark, = ax.plot(*[empty] * dim, **STOP, zorder=8)
        place = dict(transform=ax.transAxes)
        text = ax.text2D if dim == 3 else ax.text  # 3-D axes place 2-D text with text2D
        self.clock = text(0.02, 0.97, "", va="top", ha="left", fontsize="large",
                          family="monospace", **place)
        self.phase = text(0.98, 0.97, "", va="top", ha="right", fontsize="medium", **place)
        self.note = text(0.02, 0.03, "", va="bottom", ha="left", fontsize="small",
                         color="darkred", **place)

        t = result.t
        if self.intermittent:
            shade_work(line, t, result.work)
        for i in range(result.n_agents):
            line.plot(t, result.error[:, i], color=agent_color(i), lw=0.9)
        for p, _ in self.passages:
            line.axvline(p["t"], ymin=0.0, ymax=0.18, color="darkorange", lw=1.5)
        mark_stop(line, result)
        self.cursor = line.axvline(t[0], color="k", lw=1.0)
        # The time line ends where the run ended (a stop at 1.17 s of a 10 s horizon is
        # not drawn 88 % empty), as every figure's time axis does.
        line.set(xlim=(t[0], t[-1] if t[-1] > t[0] else result.t_span[1]), xlabel="t [s]",
                 ylabel=r"$\|x_i - x_d\|$ [m]")
        line.grid(True, alpha=0.3)

        handles = [Line2D([], [], color=agent_color(i), lw=2, marker="o", ms=3.5,
                          label=f"agent {i + 1}") for i in range(result.n_agents)]
        handles += [Line2D([], [], ls="", marker="*", color="k", ms=12, label=r"$x_d(t)$"),
                    Line2D([], [], ls="", marker="D", color="0.6", mec="k", ms=6,
                           label="tool point")]
        if self.passages:
            handles.append(Line2D([], [], **{**PASSAGE, "ms": 9},
                                  label="singular passage"))
        if not result.status.ok:
            handles.append(Line2D([], [], **{**STOP, "ms": 10}, label="stop"))
        if self.intermittent:
            handles.append(Line2D([], [], lw=6, color="0.88", label="work time"))
        fig.legend(handles=handles, loc="outside right upper", fontsize="small")
        meta = result.metadata or {}
        heading = title or meta.get("label") or meta.get("scenario") or "Arms"
        if not result.status.ok:
            s = result.status
            who = "" if s.agent is None else f", agent {s.agent}"
            heading += f"\nstops at t = {s.t:.4f} s ({s.code}{who})"
        fig.suptitle(heading, fontsize="medium")
        shown = len(self.index)
        fig.text(0.995, 0.005, f"{shown} frames of {t.size} saved instants"
                 + ("" if shown == t.size else " (evenly sampled)"),
                 ha="right", va="bottom", fontsize="x-small", color="0.4")
        self.artists = [self.target, *self.arm_lines, *self.tools, *self.trails, *self.bases,
                        self.passage_marks, self.stop_mark, self.clock, self.phase, self.note,
                        self.cursor]
        # Lay the figure out once: constrained layout on every frame would cost time and
        # could shift the axes from one frame to the next as the texts change.
        self.update(len(self.index) - 1)
        fig.canvas.draw()
        fig.set_layout_engine("none")

    def _set(self, artist, points: np.ndarray) -> None:
        """Put (K, dim) ``points`` into a 2-D or 3-D line."""
        if self.dim == 3:
            artist.set_data_3d(points[:, 0], points[:, 1], points[:, 2])
        else:
            artist.set_data(points[:, 0], points[:, 1])

    def update(self, frame: int):
        """Draw frame ``frame`` (0-based); returns the artists it changed."""
        result = self.result
        j = int(self.index[frame])
        t = result.t[j]
        self._set(self.target, self.xd[j:j + 1])
        for i in range(result.n_agents):
            points = self.sticks[i, frame]
            self._set(self.arm_lines[i], points)
            self._set(self.bases[i], points[:1])
            self._set(self.tools[i], points[-1:])
            self._set(self.trails[i], self.x[:j + 1, i])
        seen = [(p, k) for p, k in self.passages if p["t"] <= t]
        self._set(self.passage_marks, np.array([self.x[k, p["agent"] - 1] for p, k in seen])
                  .reshape(-1, self.dim))
        self.clock.set_text(f"t = {t:8.4f} s")
        if self.intermittent:
            work = bool(result.work[j])
            self.phase.set_text("work time" if work else "rest time")
            self.phase.set_bbox(WORK_BOX if work else REST_BOX)
        else:
            self.phase.set_text("always work time")
            self.phase.set_bbox(WORK_BOX)
        lines = []
        if seen:
            last, _ = seen[-1]
            where = "work" if last["work"] else "rest"
            lines.append(f"{len(seen)} singular passage(s); last: agent {last['agent']} at "
                         f"t = {last['t']:.4f} s ({where} time)")
        stopped = not result.status.ok and j == result.t.size - 1
        if stopped:
            s = result.status
            who = "" if s.agent is None else f", agent {s.agent}"
            lines.append(f"stopped at t = {s.t:.4f} s ({s.code}{who})")
            agents = [s.agent - 1] if s.agent is not None else range(result.n_agents)
            self._set(self.stop_mark, np.array([self.x[j, i] for i in agents]))
        else:
            self._set(self.stop_mark, np.zeros((0, self.dim)))
        self.note.set_text("\n".join(lines))
        self.cursor.set_xdata([t, t])
        return self.artists
