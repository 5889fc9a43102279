"""The per-agent reference x_d,i (``Result.reference``, C w_i under the observer law) in what
a run saves and draws: result.nc round trip, the CSV tables and .mat, the estimation-error
metrics, the ``estimation`` figure, the report's rows, and the ``traffic`` figure of a log
whose leader reaches only some agents. Most tests put a synthetic reference on a short
paper-fig4 run; the last runs the observer law itself."""

import copy
import dataclasses
import io
import json
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest
import scipy.io
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.text import Text

from observer_example import example_text

from armsync import plots_run
from armsync.cli import EXIT_OK, main
from armsync.communication.log import Channel, CommunicationLog
from armsync.metrics import compute_metrics
from armsync.report.html_run import agent_table, metric_rows
from armsync.result import Status
from armsync.result_io import load_result, read_result_csv
from armsync.scenario import load_scenario, run_scenario

T1 = 0.3
SETTLE = 0.15
N_AGENTS = 6  # paper-fig4


@pytest.fixture(scope="module")
def plain():
    """paper-fig4 over [0, 0.3] s, T0 = 0.15 s: a run without a per-agent reference."""
    raw = copy.deepcopy(load_scenario("paper-fig4").raw)
    raw["simulation"]["t1"] = T1
    raw["output"] = {"save_dt": 0.01, "settle_time": SETTLE}
    result = run_scenario(load_scenario(raw))
    assert result.reference is None and result.n_agents == N_AGENTS
    return result


def synthetic_reference(result):
    """x_d plus a decaying offset of its own per agent (agent i: amplitude 0.1 i m)."""
    rng = np.random.default_rng(18)
    direction = rng.normal(size=(N_AGENTS, result.xd.shape[-1]))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    amplitude = 0.1 * np.arange(1, N_AGENTS + 1)
    decay = np.exp(-8.0 * (result.t - result.t[0]))
    offset = decay[:, None, None] * amplitude[None, :, None] * direction[None]
    return result.xd[:, None, :] + offset


@pytest.fixture(scope="module")
def with_reference(plain):
    return dataclasses.replace(plain, reference=synthetic_reference(plain))


def expected_estimation(result):
    return np.linalg.norm(result.reference - result.xd[:, None, :], axis=-1)


# --- result.nc, CSV, .mat -------------------------------------------------------------------
def test_netcdf_writes_the_reference_and_reads_it_back_exactly(plain, with_reference,
                                                              tmp_path):
    path = with_reference.save_netcdf(tmp_path / "ref.nc")
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        var = ds["reference"]
        assert var.dims == ("time", "agent", "task")
        assert var.attrs["units"] == "m" and "C w_i" in var.attrs["long_name"]
    back = load_result(path)
    assert back.reference.dtype == np.float64
    np.testing.assert_array_equal(back.reference, with_reference.reference)
    np.testing.assert_array_equal(back.estimation_error, expected_estimation(with_reference))
    without = load_result(plain.save_netcdf(tmp_path / "plain.nc"))
    assert without.reference is None and without.estimation_error is None
    with xr.open_dataset(tmp_path / "plain.nc", engine="h5netcdf") as ds:
        assert "reference" not in ds.variables


def test_csv_tables_and_mat_hold_the_reference_beside_x(plain, with_reference, tmp_path):
    m = with_reference.xd.shape[-1]
    ref = with_reference.reference
    est = expected_estimation(with_reference)
    long_plain = plain.to_dataframe()
    long = read_result_csv(with_reference.save_csv(tmp_path / "long.csv"))
    refs = [f"reference_{k + 1}" for k in range(m)]
    after_xd = list(long.columns).index(f"xd_{m}") + 1
    assert list(long.columns[after_xd:after_xd + m]) == refs
    assert list(long.columns).index("estimation_error") == list(long.columns).index("error") + 1
    assert [c for c in long.columns if c not in refs + ["estimation_error"]] \
        == list(long_plain.columns)
    np.testing.assert_array_equal(long[refs].to_numpy(), ref.reshape(-1, m))
    np.testing.assert_array_equal(long["estimation_error"].to_numpy(), est.reshape(-1))

    wide_plain = plain.to_dataframe(wide=True)
    wide = read_result_csv(with_reference.save_csv(tmp_path / "wide.csv", wide=True))
    columns = list(wide.columns)
    for i in range(N_AGENTS):
        x_last = columns.index(f"x_{i + 1}_{m}")
        assert columns[x_last + 1:x_last + 1 + m] == [f"reference_{i + 1}_{k + 1}"
                                                     for k in range(m)]
        assert columns[columns.index(f"error_{i + 1}") + 1] == f"estimation_error_{i + 1}"
        np.testing.assert_array_equal(
            wide[[f"reference_{i + 1}_{k + 1}" for k in range(m)]].to_numpy(), ref[:, i])
        np.testing.assert_array_equal(wide[f"estimation_error_{i + 1}"].to_numpy(), est[:, i])
    assert [c for c in columns if "reference" not in c and "estimation" not in c] \
        == list(wide_plain.columns)

    mat = scipy.io.loadmat(with_reference.save_mat(tmp_path / "ref.mat"))
    np.testing.assert_array_equal(mat["reference"], ref)
    np.testing.assert_array_equal(mat["estimation_error"], est)
    mat_plain = scipy.io.loadmat(plain.save_mat(tmp_path / "plain.mat"))
    assert "reference" not in mat_plain and "estimation_error" not in mat_plain


# --- metrics.json ---------------------------------------------------------------------------
NEW_AGENT_KEYS = {"max_estimation_error_after_t0", "final_estimation_error"}
NEW_OVERALL_KEYS = NEW_AGENT_KEYS | {"worst_estimation_agent_after_t0"}


def test_estimation_metrics_per_agent_and_overall(plain, with_reference):
    metrics = compute_metrics(with_reference, settle_time=SETTLE)
    est = expected_estimation(with_reference)
    after = with_reference.t >= SETTLE
    for i, agent in enumerate(metrics["agents"]):
        assert agent["max_estimation_error_after_t0"] == float(est[after, i].max())
        assert agent["final_estimation_error"] == float(est[-1, i])
    overall = metrics["overall"]
    assert overall["max_estimation_error_after_t0"] == float(est[after].max())
    # agent 6 has the largest offset, and every offset decays at the same rate
    assert overall["worst_estimation_agent_after_t0"] == N_AGENTS
    assert overall["final_estimation_error"] == float(est[-1].max())
    # everything else is what the run without the reference gives
    base = compute_metrics(plain, settle_time=SETTLE)
    assert {k: v for k, v in overall.items() if k not in NEW_OVERALL_KEYS} == base["overall"]
    for agent, agent_base in zip(metrics["agents"], base["agents"], strict=True):
        assert {k: v for k, v in agent.items() if k not in NEW_AGENT_KEYS} == agent_base
    assert {k: v for k, v in metrics.items() if k not in ("overall", "agents")} \
        == {k: v for k, v in base.items() if k not in ("overall", "agents")}


def test_runs_without_a_reference_have_no_estimation_keys(plain):
    text = json.dumps(compute_metrics(plain, settle_time=SETTLE), default=str)
    assert "estimation" not in text


def test_a_diverged_estimate_wins_and_a_late_settle_time_gives_none(with_reference):
    ref = with_reference.reference.copy()
    ref[-3:, 1] = np.nan  # agent 2's estimate diverged at the end
    broken = dataclasses.replace(with_reference, reference=ref)
    overall = compute_metrics(broken, settle_time=SETTLE)["overall"]
    assert np.isnan(overall["max_estimation_error_after_t0"])
    assert overall["worst_estimation_agent_after_t0"] == 2
    late = compute_metrics(with_reference, settle_time=T1 + 1.0)
    assert late["overall"]["max_estimation_error_after_t0"] is None
    assert late["overall"]["worst_estimation_agent_after_t0"] is None
    assert all(a["max_estimation_error_after_t0"] is None for a in late["agents"])
    assert late["overall"]["final_estimation_error"] is not None


# --- the estimation figure ------------------------------------------------------------------
def test_estimation_figure_draws_each_agent_in_its_colour(with_reference):
    fig = plots_run.draw(with_reference, "estimation", settle_time=SETTLE)
    assert isinstance(fig, Figure)
    title = fig.get_suptitle()
    assert title and "\n" not in title
    est = expected_estimation(with_reference)
    linear, log = fig.axes
    assert linear.get_yscale() == "linear" and log.get_yscale() == "log"
    for ax in (linear, log):
        lines = [line for line in ax.get_lines() if line.get_label().startswith("agent ")]
        assert [line.get_label() for line in lines] == [f"agent {i + 1}"
                                                        for i in range(N_AGENTS)]
        assert [line.get_color() for line in lines] == [f"C{i}" for i in range(N_AGENTS)]
        np.testing.assert_allclose(lines[-1].get_xdata(), with_reference.t)
        assert ax.get_xlim() == pytest.approx((with_reference.t[0], with_reference.t[-1]))
        assert ax.get_xlabel() == "t [s]"
        assert any(line.get_label() == f"T0 = {SETTLE:g} s" for line in ax.get_lines())
    np.testing.assert_array_equal(
        np.column_stack([line.get_ydata() for line in linear.get_lines()[:N_AGENTS]]), est)
    # one legend, outside the axes
    fig.canvas.draw()
    (legend,) = fig.legends
    for ax in fig.axes:
        assert not legend.get_window_extent().overlaps(ax.get_window_extent())
    assert not [t.get_text() for t in fig.findobj(Text) if "robot" in t.get_text().lower()]


def test_estimation_figure_of_a_stopped_run_ends_at_the_stop(with_reference):
    stop_t = float(with_reference.t[-1])
    stopped = dataclasses.replace(with_reference,
                                  status=Status("singular", "det J = 0", stop_t, 3))
    fig = plots_run.draw(stopped, "estimation")
    assert fig.get_suptitle().endswith(f"stopped: singular, agent 3, t = {stop_t:.4g} s")
    for ax in fig.axes:
        stops = [line for line in ax.get_lines()
                 if line.get_label() == "stopped (singular, agent 3)"]
        assert stops and np.allclose(stops[0].get_xdata(), stop_t)


def test_estimation_applies_only_with_a_reference(plain, with_reference, tmp_path):
    assert "estimation" in plots_run.applicable(with_reference)
    assert "estimation" not in plots_run.applicable(plain)
    assert "per-agent reference" in plots_run.why_not(plain, "estimation")
    metrics_only = dataclasses.replace(plain, q=None, dq=None, x=None, xd=None, u=None,
                                       coupling=None, tracking_error=plain.error)
    assert "trajectory" in plots_run.why_not(metrics_only, "estimation")
    with pytest.raises(ValueError, match="no per-agent reference"):
        plots_run.draw(plain, "estimation")
    with pytest.raises(ValueError, match="'estimation' does not apply"):
        plots_run.write_figures(plain, tmp_path / "none", what="estimation")


def call(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def test_armsync_plot_draws_estimation_of_a_saved_run(with_reference, tmp_path):
    folder = tmp_path / "run"
    with_reference.save_netcdf(folder / "result.nc")
    code, out, err = call("plot", folder, "--what", "estimation", "--format", "png")
    assert code == EXIT_OK, err
    png = folder / "figures" / "estimation.png"
    assert png.read_bytes()[:4] == b"\x89PNG" and str(png) in out


def test_report_rows_show_the_estimation_errors(plain, with_reference):
    metrics = compute_metrics(with_reference, settle_time=SETTLE)
    rows = {r["label"]: r["value"] for r in metric_rows(metrics, with_reference)}
    assert rows["max estimation error after T0"].endswith(f"(agent {N_AGENTS})")
    assert "final estimation error" in rows
    table = agent_table(metrics)
    column = table["header"].index("estimation error after T0 [m]")
    assert len(table["rows"]) == N_AGENTS and all(len(r) == len(table["header"])
                                                  for r in table["rows"])
    assert "final estimation error [m]" in table["header"]
    assert table["rows"][0][column] != "n/a"
    base = compute_metrics(plain, settle_time=SETTLE)
    assert not [r for r in metric_rows(base, plain) if "estimation" in r["label"]]
    assert not [h for h in agent_table(base)["header"] if "estimation" in h]


# --- traffic with a leader that reaches some agents -----------------------------------------
LEADER_RECEIVERS = (1, 2, 3, 4, 5)  # not agent 6
EDGES = ((1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (1, 6))


def subset_log(t0: float, t_end: float) -> CommunicationLog:
    """Leader channels to agents 1..5 only, then one channel per edge j -> i; channel c
    (0-based) lists c + 1 messages (the last of leader->2 lost), message 0 at t0 unlisted."""
    channels = tuple(Channel("leader", 0, i, 3) for i in LEADER_RECEIVERS) + tuple(
        Channel("neighbour", j, i, 3) for j, i in EDGES)
    index, sent, arrived = [], [], []
    for c in range(len(channels)):
        times = np.linspace(t0, t_end, c + 3)[1:-1]
        index += [c] * times.size
        sent += list(times)
        arrived += list(times + 1e-3)
    arrived = np.array(arrived)
    arrived[np.flatnonzero(np.array(index) == 1)[-1]] = np.nan
    listed = np.bincount(index, minlength=len(channels)).astype(float)
    lost = np.zeros(len(channels))
    lost[1] = 1.0
    return CommunicationLog(
        channels=channels, rate=1000.0, duration=t_end - t0, t0=t0, sent=listed + 1.0,
        delivered=listed + 1.0 - lost, lost=lost, streamed=np.zeros(len(channels)),
        messages=dict(channel=np.array(index), sent=np.array(sent), arrived=arrived))


def test_traffic_with_leader_channels_to_some_agents(plain):
    log = subset_log(float(plain.t[0]), float(plain.t[-1]))
    run = dataclasses.replace(plain, communication=log,
                              metadata={**plain.metadata, "law": "observer"})
    raster, cumulative = plots_run.draw(run, "traffic").axes
    names = [label.get_text() for label in raster.get_yticklabels()]
    expected = [f"leader → {i} ({c + 2})" for c, i in enumerate(LEADER_RECEIVERS)] + [
        f"{j} → {i} ({c + 2 + len(LEADER_RECEIVERS)})" for c, (j, i) in enumerate(EDGES)]
    assert names == expected[::-1]  # the first channel on the top row, with its count
    assert not [n for n in names if n.startswith("leader → 6")]
    ticks = [line for line in raster.get_lines() if line.get_marker() == "|"]
    assert len(ticks) == len(log.channels)
    for c, line in enumerate(ticks):
        assert set(line.get_ydata()) == {len(log.channels) - 1 - c}  # its own row
        np.testing.assert_array_equal(line.get_xdata(),
                                      log.messages["sent"][log.messages["channel"] == c])
    (lost,) = [line for line in raster.get_lines()
               if line.get_marker() == "x" and line.get_xdata().size]
    assert set(lost.get_ydata()) == {len(log.channels) - 2}  # leader -> 2
    counts = [line for line in cumulative.get_lines()
              if not line.get_label().startswith("stopped")]
    assert [line.get_ydata()[-1] for line in counts] == list(log.sent)  # message 0 included
    assert [line.get_color() for line in counts] == [f"C{ch.receiver - 1}"
                                                    for ch in log.channels]
    assert [line.get_linestyle() for line in counts] == ["-"] * 5 + ["--"] * len(EDGES)
    fig = cumulative.figure
    legend = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert "from the leader ($w$)" in legend and "from a neighbour ($w_j$)" in legend
    assert [f"to agent {i}" for i in range(1, N_AGENTS + 1)] == [
        t for t in legend if t.startswith("to agent")]
    summary = log.summary()
    assert summary["leader"]["channels"] == 5 and summary["neighbour"]["channels"] == 6


def test_traffic_keeps_channels_that_send_together_visible(plain):
    # Agent 1 sends w_1 to agents 2 and 3 at the same instants (one rule, one value): the
    # curve drawn first is wider, so the one drawn over it does not hide it.
    t0, t_end = float(plain.t[0]), float(plain.t[-1])
    times = np.linspace(t0, t_end, 7)[1:-1]
    channels = (Channel("leader", 0, 1, 3), Channel("neighbour", 1, 2, 3),
                Channel("neighbour", 1, 3, 3), Channel("neighbour", 2, 3, 3))
    index = np.repeat([1, 2, 3], times.size)
    sent = np.concatenate([times, times, times[::2]])
    counts = np.array([1.0, 1 + times.size, 1 + times.size, 1 + times[::2].size])
    log = CommunicationLog(channels=channels, rate=1000.0, duration=t_end - t0, t0=t0,
                           sent=counts, delivered=counts, lost=np.zeros(4),
                           streamed=np.zeros(4),
                           messages=dict(channel=np.concatenate([index[:2 * times.size],
                                                                 np.full(3, 3)]),
                                         sent=sent, arrived=sent + 1e-3))
    run = dataclasses.replace(plain, communication=log)
    _, cumulative = plots_run.draw(run, "traffic").axes
    counts_drawn = [line for line in cumulative.get_lines()
                    if not line.get_label().startswith("stopped")]
    widths = [line.get_linewidth() for line in counts_drawn]
    assert widths[1] > widths[2] == widths[3] == widths[0]
    np.testing.assert_array_equal(counts_drawn[1].get_ydata(), counts_drawn[2].get_ydata())


# --- a real observer run --------------------------------------------------------------------
OBSERVER_TOML = example_text(t1=0.5)


@pytest.mark.slow  # about 20 s: the observer law's compile and the CLI's run
def test_a_saved_observer_run_has_its_reference_metrics_and_figure(tmp_path):
    pytest.importorskip("armsync.control.observer")
    scenario = tmp_path / "observer.toml"
    scenario.write_text(OBSERVER_TOML)
    folder = tmp_path / "run"
    code, _, err = call("run", scenario, "--out", folder)
    assert code == EXIT_OK, err
    result = load_result(folder)
    assert result.reference is not None and result.reference.shape == result.x.shape == (
        result.t.size, 3, 2)
    # initial = "position": w_i(0) = pinv(C) x_i(0), and C pinv(C) = I for this C (rank 2)
    np.testing.assert_allclose(result.reference[0], result.x[0], atol=1e-12)
    metrics = json.loads((folder / "metrics.json").read_text())
    est = result.estimation_error
    after = result.t >= metrics["settle_time"]
    for i, agent in enumerate(metrics["agents"]):
        assert agent["max_estimation_error_after_t0"] == pytest.approx(est[after, i].max(),
                                                                       rel=1e-12)
        assert agent["final_estimation_error"] == pytest.approx(est[-1, i], rel=1e-12)
    assert metrics["overall"]["max_estimation_error_after_t0"] == pytest.approx(
        est[after].max(), rel=1e-12)
    code, out, err = call("plot", folder, "--what", "estimation,traffic", "--format", "png")
    assert code == EXIT_OK, err
    assert (folder / "figures" / "estimation.png").read_bytes()[:4] == b"\x89PNG"
    again = load_result(folder)
    np.testing.assert_array_equal(again.reference, result.reference)
    assert {ch.name for ch in result.communication.channels
            if ch.kind == "leader"} == {"leader->1"}
