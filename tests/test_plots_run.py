"""The figures of a run by name (armsync.plots_run): every figure on a finished and on a
stopped run of the paper's network, and the traffic of an event-triggered one. Checked on
the artists: one curve per agent, the marks (bound, T0, threshold, stop, passages), the
time axis ending where the run ended, legends outside the axes, "agent" in every label;
and the files write_figures writes (PNG, PDF, SVG)."""

import copy
import dataclasses

import numpy as np
import pytest
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch
from matplotlib.text import Text

from armsync import plots, plots_run
from armsync.scenario import load_scenario, run_scenario

BOUND = 0.03
STOPPED_T1 = 1.3  # paper-fig4 with the exact inverse stops singular at 1.1669 s
FINISHED_T1 = 0.5
NET_T1 = 0.3
# Figures with a time axis (all but the graph).
TIMED = [name for name in plots_run.FIGURES if name != "graph"]


def short_run(name: str, t1: float):
    """Built-in ``name`` cut at t1 (T0 moved inside), with the graph's edges in the metadata
    (1-based [from, to]) as run_scenario records them."""
    scenario = load_scenario(name)
    raw = copy.deepcopy(scenario.raw)
    raw["name"] = name
    raw["simulation"]["t1"] = t1
    raw.setdefault("output", {})["settle_time"] = t1 / 2
    scenario = load_scenario(raw)
    result = run_scenario(scenario)
    edges = [[a, b] for a, b, _ in scenario.graph.edges()]
    return dataclasses.replace(result, metadata={**result.metadata, "edges": edges})


@pytest.fixture(scope="module")
def finished():
    return short_run("paper-fig4", FINISHED_T1)


@pytest.fixture(scope="module")
def stopped():
    result = short_run("paper-fig4", STOPPED_T1)
    assert result.status.code == "singular" and result.status.agent == 3
    return result


@pytest.fixture(scope="module")
def net():
    result = short_run("net-event", NET_T1)
    assert result.communication is not None and result.law_events.size
    return result


@pytest.fixture(scope="module")
def runs(finished, stopped, net):
    return dict(finished=finished, stopped=stopped, net=net)


def texts(fig: Figure) -> list[str]:
    return [t.get_text() for t in fig.findobj(Text) if t.get_text()]


def agent_lines(ax):
    return [line for line in ax.get_lines() if line.get_label().startswith("agent ")]


def legend_labels(fig: Figure) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def assert_legend_outside(fig: Figure):
    """Every legend lies outside every visible axes' box (drawn, so the layout is final)."""
    fig.canvas.draw()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends, "no legend"
    for legend in legends:
        box = legend.get_window_extent()
        for ax in fig.axes:
            if ax.get_visible() and ax.axison:
                assert not box.overlaps(ax.get_window_extent()), (legend, ax)


@pytest.mark.parametrize("what", list(plots_run.FIGURES))
@pytest.mark.parametrize("which", ["finished", "stopped"])
def test_every_figure_on_finished_and_stopped_runs(runs, what, which):
    result = runs["net" if what == "traffic" and which == "finished" else which]
    if what == "estimation":  # a per-agent reference of its own (the observer law's C w_i)
        result = dataclasses.replace(result, reference=result.x.copy())
    fig = plots_run.draw(result, what)
    assert isinstance(fig, Figure)
    title = fig.get_suptitle()
    assert title and "\n" not in title
    if which == "stopped" and what != "graph":  # the graph is the network's, not the run's
        assert title.endswith("stopped: singular, agent 3, t = 1.167 s")
    assert not [t for t in texts(fig) if "robot" in t.lower()]
    assert_legend_outside(fig)
    if what in TIMED:
        timed = [ax for ax in fig.axes if ax.get_xlabel() == "t [s]"]
        assert timed, "no time axis"
        for ax in timed:
            assert ax.get_xlim() == pytest.approx((result.t[0], result.t[-1]))
        if which == "stopped":
            assert result.t[-1] == pytest.approx(result.status.t)
            assert result.status.t < STOPPED_T1
            stops = [line for ax in fig.axes for line in ax.get_lines()
                     if line.get_label() == "stopped (singular, agent 3)"]
            assert stops and all(np.allclose(s.get_xdata(), result.status.t) for s in stops)


def test_errors_marks_bound_settle_time_and_work(stopped):
    fig = plots_run.draw(stopped, "errors", bound=BOUND, settle_time=0.9)
    linear, log = fig.axes
    assert linear.get_yscale() == "linear" and log.get_yscale() == "log"
    for ax in (linear, log):
        lines = agent_lines(ax)
        assert [line.get_label() for line in lines] == [f"agent {i}" for i in range(1, 7)]
        np.testing.assert_array_equal(lines[2].get_ydata(), stopped.error[:, 2])
        (bound,) = [line for line in ax.get_lines() if line.get_label() == f"bound {BOUND:g} m"]
        assert np.allclose(bound.get_ydata(), BOUND)
        (t0,) = [line for line in ax.get_lines() if line.get_label() == "T0 = 0.9 s"]
        assert np.allclose(t0.get_xdata(), 0.9)
        # law (9) rests in [0.6, 1.15]: two work spans
        assert len(ax.patches) == 2
    assert {"bound 0.03 m", "T0 = 0.9 s", "work time"} <= set(legend_labels(fig))


def test_errors_default_settle_time_and_no_shading_for_a_continuous_law(stopped):
    fig = plots_run.draw(stopped, "errors")
    assert f"T0 = {STOPPED_T1 / 2:g} s" in legend_labels(fig)
    assert not any(line.get_label().startswith("bound") for line in fig.axes[0].get_lines())
    # the run's own flag decides; without one, a law named "continuous" has no rest
    flagged = dataclasses.replace(stopped, metadata={**stopped.metadata, "intermittent": False})
    fig = plots_run.draw(flagged, "errors", bound=BOUND)
    assert not fig.axes[0].patches and "work time" not in legend_labels(fig)
    meta = {k: v for k, v in stopped.metadata.items() if k != "intermittent"}
    unflagged = dataclasses.replace(stopped, metadata=meta)
    assert len(plots_run.draw(unflagged, "errors").axes[0].patches) == 2
    continuous = dataclasses.replace(stopped, metadata={**meta, "law": "continuous"})
    assert not plots_run.draw(continuous, "errors").axes[0].patches
    with pytest.raises(ValueError, match="bound"):
        plots_run.draw(stopped, "errors", bound=-1.0)


def test_manipulability_marks_threshold_stop_and_passages(stopped):
    assert stopped.passages, "the run coasts through det J = 0 in its first rest"
    fig = plots_run.draw(stopped, "manipulability")
    (ax,) = fig.axes
    assert ax.get_yscale() == "log"
    lines = agent_lines(ax)
    assert len(lines) == 6
    np.testing.assert_array_equal(lines[0].get_ydata(), stopped.manipulability[:, 0])
    (watch,) = [line for line in ax.get_lines() if line.get_label().startswith("singular watch")]
    assert np.allclose(watch.get_ydata(), stopped.solver["singular_threshold"])
    marks = [line for line in ax.get_lines() if line.get_marker() == "^"]
    assert sorted(float(m.get_xdata()[0]) for m in marks) == sorted(p["t"] for p in stopped.passages)
    labels = legend_labels(fig)
    assert f"passage through det J = 0, unwatched ({len(stopped.passages)})" in labels
    assert sum(stopped.passage_counts) == len(stopped.passages)
    off = dataclasses.replace(stopped, metadata={**stopped.metadata, "singular_threshold": None})
    ax = plots_run.draw(off, "manipulability").axes[0]
    assert not [line for line in ax.get_lines() if line.get_label().startswith("singular watch")]
    ax = plots_run.draw(off, "manipulability", threshold=0.01).axes[0]
    (watch,) = [line for line in ax.get_lines() if line.get_label().startswith("singular watch")]
    assert np.allclose(watch.get_ydata(), 0.01)


def test_torques_and_joints(finished):
    top, bottom = plots_run.draw(finished, "torques").axes
    pinned = finished.metadata["pinned"]
    assert [line.get_label() for line in agent_lines(top)] == [f"agent {i}" for i in pinned]
    assert len(agent_lines(bottom)) == 6
    np.testing.assert_allclose(agent_lines(bottom)[5].get_ydata(),
                               np.linalg.norm(finished.coupling[:, 5], axis=-1))
    assert plots_run.draw(finished, "torques", pinned=[6]).axes[0].get_lines()[0].get_label() \
        == "agent 6"
    axes = plots_run.draw(finished, "joints", labels=list("abcdef")).axes
    assert len(axes) == finished.q.shape[-1]
    for k, ax in enumerate(axes):
        lines = ax.get_lines()
        assert [line.get_label() for line in lines] == list("abcdef")
        np.testing.assert_array_equal(lines[4].get_ydata(), finished.q[:, 4, k])


def test_paths_draws_the_coordinates_and_one_panel_per_agent(stopped):
    fig = plots_run.draw(stopped, "paths")
    coordinates = [ax for ax in fig.axes if ax.get_ylabel().startswith("$x_{i,")]
    planes = [ax for ax in fig.axes if ax.get_title().startswith("agent ")]
    assert len(coordinates) == 2 and len(planes) == 6
    for k, ax in enumerate(coordinates):
        assert len(agent_lines(ax)) == 6
        (desired,) = [line for line in ax.get_lines() if "x_d" in line.get_label()]
        np.testing.assert_array_equal(desired.get_ydata(), stopped.xd[:, k])
    for i, ax in enumerate(planes):  # each panel: x_d, then the agent's path
        xd, path = ax.get_lines()[:2]
        np.testing.assert_array_equal(path.get_xydata(), stopped.x[:, i, :2])
        np.testing.assert_array_equal(xd.get_xydata(), stopped.xd[:, :2])
    shared = plots_run.draw(stopped, "paths", small_multiples=False)
    assert not [ax for ax in shared.axes if ax.get_title().startswith("agent ")]


def test_graph_draws_agents_leader_and_pinning(finished):
    edges, pinned = finished.metadata["edges"], finished.metadata["pinned"]
    fig = plots_run.draw(finished, "graph")
    (ax,) = fig.axes
    arrows = [p for p in ax.patches if isinstance(p, FancyArrowPatch)]
    assert len(arrows) == len(edges) + len(pinned)  # agent edges and x_d -> pinned agents
    nodes = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert [len(c.get_offsets()) for c in nodes] == [len(pinned), 6, 1]  # halos, agents, x_d
    assert {str(i) for i in range(1, 7)} | {"$x_d$"} <= set(texts(fig))
    other = plots_run.draw(finished, "graph", edges=[[1, 2]], pinned=[1])
    assert len([p for p in other.axes[0].patches if isinstance(p, FancyArrowPatch)]) == 2
    bare = dataclasses.replace(finished, metadata={k: v for k, v in finished.metadata.items()
                                                   if k != "edges"})
    with pytest.raises(ValueError, match="edges"):
        plots_run.draw(bare, "graph")
    with pytest.raises(ValueError, match="outside 1..6"):
        plots_run.draw(finished, "graph", edges=[[1, 7]])


def test_schedule_and_traffic(stopped, net):
    (ax,) = plots_run.draw(stopped, "schedule").axes
    (bars,) = [c for c in ax.collections if c.get_label().startswith("work time (")]
    starts = sorted(p.vertices[:, 0].min() for p in bars.get_paths())
    assert starts == pytest.approx([0.0, 1.15])
    (events,) = [c for c in plots_run.draw(net, "schedule").axes[0].collections
                 if c.get_label().startswith("law events")]
    np.testing.assert_allclose(events.get_positions(), net.law_events)
    raster, cumulative = plots_run.draw(net, "traffic").axes
    channels = net.communication.channels
    assert len(raster.get_yticks()) == len(channels)
    ticks = [line for line in raster.get_lines() if line.get_marker() == "|"]
    assert sum(line.get_xdata().size for line in ticks) == len(net.communication.messages["sent"])
    assert cumulative.get_yscale() == "log"
    silent = dataclasses.replace(net, communication=None)
    with pytest.raises(ValueError, match="communication log"):
        plots_run.draw(silent, "traffic")


def test_streamed_channels_of_law_9_stream_in_work_time_up_to_the_stop(stopped):
    # paper-fig4 streams every channel in work time: [0, 0.6] and [1.15, stop] before its
    # singular stop at ~1.1669 s. Bars and counts follow those intervals, not one block.
    raster, cumulative = plots_run.draw(stopped, "traffic").axes
    end = stopped.t[-1]
    for bars in raster.collections:
        spans = sorted((p.vertices[:, 0].min(), p.vertices[:, 0].max())
                       for p in bars.get_paths())
        np.testing.assert_allclose(spans, [(0.0, 0.6), (1.15, end)], atol=1e-12)
    rate, work = stopped.communication.rate, 0.6 + (end - 1.15)
    counts = [line for line in cumulative.get_lines()
              if not line.get_label().startswith("stopped")]
    assert len(counts) == len(stopped.communication.channels)  # leader and neighbour
    finals = [line.get_ydata()[-1] for line in counts]
    assert finals == pytest.approx([rate * work] * len(counts), rel=1e-12)


def test_write_figures_formats_and_choices(finished, tmp_path):
    silent = dataclasses.replace(finished, communication=None)
    written = plots_run.write_figures(silent, tmp_path / "all", formats="png", bound=BOUND)
    # traffic (no log) and schedule (all work time, no events) do not apply: skipped
    assert [p.name for p in written] == [f"{name}.png" for name in plots_run.FIGURES
                                         if name not in ("traffic", "schedule", "estimation")]
    written = plots_run.write_figures(silent, tmp_path / "three", what=["errors", "graph"],
                                      formats=("png", "pdf", "svg"), bound=BOUND)
    assert [p.name for p in written] == ["errors.png", "errors.pdf", "errors.svg",
                                         "graph.png", "graph.pdf", "graph.svg"]
    magic = {".png": b"\x89PNG", ".pdf": b"%PDF", ".svg": b"<?xml"}
    for path in written:
        assert path.read_bytes()[:len(magic[path.suffix])] == magic[path.suffix], path
    with pytest.raises(ValueError, match="'traffic' does not apply.*errors"):
        plots_run.write_figures(silent, tmp_path / "t", what="traffic")
    with pytest.raises(ValueError, match="'speed'.*errors, manipulability"):
        plots_run.write_figures(finished, tmp_path / "t", what=["errors", "speed"])
    with pytest.raises(ValueError, match="bund"):
        plots_run.write_figures(finished, tmp_path / "t", what="errors", bund=BOUND)
    with pytest.raises(ValueError, match="formats"):
        plots_run.write_figures(finished, tmp_path / "t", what="errors", formats=("jpg",))
    assert not (tmp_path / "t").exists()
    (svg,) = plots_run.write_figures(finished, tmp_path, what="errors", formats="svg", stem="r-")
    assert svg == tmp_path / "r-errors.svg" and b"<svg" in svg.read_bytes()[:2000]
    path = plots_run.draw(finished, "joints", tmp_path / "joints.pdf")
    assert path == tmp_path / "joints.pdf" and path.read_bytes()[:4] == b"%PDF"
    with pytest.raises(ValueError, match="unknown option"):
        plots_run.draw(finished, "joints", bound=BOUND)


def test_every_figure_function_takes_the_path_of_a_saved_run(stopped, tmp_path):
    folder = tmp_path / "run"
    stopped.save_netcdf(folder / "result.nc")
    for what, plot in plots_run.FIGURES.items():
        if plots_run.why_not(stopped, what) is None:
            assert isinstance(plot(folder), Figure), what
            assert isinstance(plot(folder / "result.nc"), Figure), what
    assert isinstance(plots.plot_errors(folder, log=True), Figure)
