"""Self-describing result.nc and reading it back (armsync.result_io): round trips field by
field, the scenario rebuilt from the file, the transmission fraction of a stopped run, and
the exports (CSV long and wide, DataFrame, .mat, notebook HTML, write_run)."""

import copy
import dataclasses
import json
import math
import shutil
import tomllib
import warnings

import numpy as np
import pytest
import xarray as xr

from armsync.errors import ArmsyncError
from armsync.metrics import compute_metrics
from armsync.report.run_outputs import write_run
from armsync.result import Result
from armsync.result_io import load_result, read_result_csv, scenario_from_result
from armsync.scenario import load_scenario, run_scenario

ARRAYS = ("t", "effort", "manipulability", "work", "q", "dq", "x", "xd", "u", "coupling",
          "tracking_error", "passage_counts", "law_events")
# The stopped run's fraction against the hand sum of its work time: both are fsum-exact
# sums of a few interval lengths divided by one number, so only a few ulps may differ.
FRACTION_RTOL = 1e-14


def short(name: str, t1: float, **output) -> dict:
    """A built-in's table over [0, t1], T0 at t1 / 2, saved every 0.01 s."""
    raw = copy.deepcopy(load_scenario(name).raw)
    raw["simulation"]["t1"] = t1
    raw["output"] = {**raw.get("output", {}), "save_dt": 0.01, "settle_time": t1 / 2,
                     **output}
    return raw


@pytest.fixture(scope="module")
def fig4(tmp_path_factory):
    """paper-fig4 over 0.8 s (work [0, 0.6], then rest): a run, its folder, its reading."""
    r = run_scenario(load_scenario(short("paper-fig4", 0.8)))
    folder = tmp_path_factory.mktemp("fig4")
    metrics = write_run(r, folder, settle_time=0.4, csv=True, wide_csv=True, mat=True)
    return r, folder, metrics


@pytest.fixture(scope="module")
def net_event(tmp_path_factory):
    r = run_scenario(load_scenario(short("net-event", 0.4)))
    assert r.communication is not None and len(r.communication.messages["sent"]) > 0
    path = r.save_netcdf(tmp_path_factory.mktemp("net") / "run.nc")
    return r, path


@pytest.fixture(scope="module")
def metrics_only(tmp_path_factory):
    r = run_scenario(load_scenario(short("paper-fig4", 0.3, save="metrics")))
    assert not r.has_trajectory
    path = r.save_netcdf(tmp_path_factory.mktemp("metrics") / "result.nc")
    return r, path


def assert_same_result(a: Result, b: Result):
    """Every field of two results equal: arrays exactly (NaN equal to NaN), the rest by ==."""
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:
            assert x is None and y is None, name
        else:
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)
            assert np.asarray(x).shape == np.asarray(y).shape, name
    assert a.work.dtype == b.work.dtype == bool
    for name in ("status", "t_span", "work_fraction", "solver", "stats", "timings", "metadata",
                 "passages", "joint_limits"):
        assert getattr(a, name) == getattr(b, name), name
    assert (a.communication is None) == (b.communication is None)
    if a.communication is not None:
        la, lb = a.communication, b.communication
        assert la.summary() == lb.summary()
        assert la.per_channel() == lb.per_channel()
        assert la.channels == lb.channels
        for key in ("channel", "sent", "arrived"):
            np.testing.assert_array_equal(la.messages[key], lb.messages[key], err_msg=key)
        for name in ("sent", "delivered", "lost", "streamed", "min_interval"):
            x, y = getattr(la, name), getattr(lb, name)
            assert (x is None) == (y is None), name
            if x is not None:
                np.testing.assert_array_equal(x, y, err_msg=name)
        assert (la.rate, la.t0, la.duration, la.complete, la.guarantees) == \
            (lb.rate, lb.t0, lb.duration, lb.complete, lb.guarantees)


# --- round trips --------------------------------------------------------------------------
def test_fig4_round_trip_from_the_run_folder(fig4):
    r, folder, _ = fig4
    back = load_result(folder)
    assert_same_result(r, back)
    assert back.has_trajectory and back.work.any() and not back.work.all()


def test_net_event_round_trip_keeps_the_communication_log(net_event):
    r, path = net_event
    back = load_result(path)
    assert_same_result(r, back)
    assert r.communication.min_interval is not None  # the event rule's spacing came back
    assert back.communication.summary()["neighbour"]["sent"] > 0


def test_metrics_only_round_trip(metrics_only):
    r, path = metrics_only
    back = load_result(path)
    assert_same_result(r, back)
    assert not back.has_trajectory and back.tracking_error.shape == (r.t.size, 6)


def test_law_events_and_joint_limits_survive(fig4, tmp_path):
    r, _, _ = fig4
    crossing = dict(t=0.25, agent=2, joint=1, name="j1", limit="upper", bound=1.0,
                    extreme=1.5)
    marked = dataclasses.replace(r, law_events=np.array([0.1, 0.2500000000000001]),
                                 joint_limits=[crossing])
    back = load_result(marked.save_netcdf(tmp_path / "marked.nc"))
    np.testing.assert_array_equal(back.law_events, marked.law_events)
    assert back.joint_limits == [crossing]


def test_missing_or_foreign_files_raise_naming_the_path(tmp_path):
    with pytest.raises(ArmsyncError, match="does not exist"):
        load_result(tmp_path / "nowhere.nc")
    with pytest.raises(ArmsyncError, match="without result.nc"):
        load_result(tmp_path)
    foreign = tmp_path / "other.nc"
    xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(foreign, engine="h5netcdf")
    with pytest.raises(ArmsyncError, match=r"other\.nc.*not an armsync result.*status"):
        load_result(foreign)
    text = tmp_path / "text.nc"
    text.write_text("not netcdf")
    with pytest.raises(ArmsyncError, match=r"text\.nc.*not a readable NetCDF"):
        load_result(text)


# --- the scenario in the file -------------------------------------------------------------
def test_rerunning_the_rebuilt_scenario_gives_the_same_result(fig4):
    """The rebuilt scenario is the same table, so the same compiled program on the same
    inputs: XLA on one machine is deterministic, and the arrays are equal exactly."""
    r, folder, _ = fig4
    again = run_scenario(scenario_from_result(folder))
    for name in ("t", "q", "dq", "x", "xd", "u", "coupling", "effort", "manipulability", "work"):
        np.testing.assert_array_equal(getattr(again, name), getattr(r, name), err_msg=name)
    assert again.status == r.status
    assert again.metadata["scenario_toml"] == r.metadata["scenario_toml"]


def test_scenario_from_a_result_without_its_toml_is_refused(fig4):
    r, _, _ = fig4
    bare = dataclasses.replace(r, metadata={"scenario": "old"})
    with pytest.raises(ArmsyncError, match="'old'.*no scenario_toml"):
        scenario_from_result(bare)


def test_a_urdf_path_survives_the_scenario_toml(tmp_path):
    from armsync.robots.urdf import shipped_urdf
    from armsync.scenario.run import run_metadata

    raw = copy.deepcopy(load_scenario("panda-fig4").raw)
    for table in raw["robots"].values():
        del table["model"]
        table["path"] = "arm.urdf"
    shutil.copy(shipped_urdf("panda"), tmp_path / "arm.urdf")
    import tomli_w

    (tmp_path / "s.toml").write_text(tomli_w.dumps(raw))
    scenario = load_scenario(tmp_path / "s.toml")
    meta = run_metadata(scenario)
    again = load_scenario(tomllib.loads(meta["scenario_toml"]))
    for table in again.raw["robots"].values():
        assert table["path"] == str(tmp_path.resolve() / "arm.urdf")
    assert meta["robot_tables"] == again.raw["robots"]
    assert meta["robots"] == list(scenario.robot_names)
    assert meta["manipulability_units"] == "m3"  # 3 positions, revolute joints


def test_metadata_describe_the_run(fig4, net_event):
    r, _, _ = fig4
    m = r.metadata
    assert m["edges"] == [[5, 3], [1, 4], [1, 5], [2, 5], [4, 5], [3, 6], [5, 6]]
    assert m["robots"] == ["arm_a", "arm_b"] * 3
    assert m["q0"][0] == [-0.0905, 1.2416] and m["dq0"] == [[0.0, 0.0]] * 6
    assert m["desired"] == {"kind": "expressions", "x": ["2*sin(3*t + 1)", "cos(2*t + 6)"],
                            "params": {}}
    assert m["singular_threshold"] == r.solver["singular_threshold"] == 1e-3
    assert m["t_span"] == [0.0, 0.8]
    assert m["work_intervals"] == [[0.0, 0.6]]
    assert m["intermittent"] is True  # law (9), rest from 0.6 s
    assert net_event[0].metadata["intermittent"] is False  # no [schedule]: always work


def test_a_horizon_inside_one_work_interval_is_not_intermittent():
    from armsync.scenario.run import run_metadata

    inside = run_metadata(load_scenario(short("paper-fig4", 0.5)))
    continuous = run_metadata(load_scenario(short("paper-continuous", 0.5)))
    assert inside["intermittent"] is False and continuous["intermittent"] is False
    exo = run_metadata(load_scenario("net-model"))
    assert exo["desired"]["kind"] == "exosystem" and set(exo["desired"]) == {
        "kind", "S", "C", "w0", "t0"}


# --- the self-describing file -------------------------------------------------------------
def test_every_variable_and_coordinate_has_units_and_a_long_name(fig4, net_event):
    for path in (fig4[1] / "result.nc", net_event[1]):
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            assert ds.attrs["Conventions"] == "CF-1.10"
            for name, var in ds.variables.items():
                assert var.attrs.get("units"), name
                assert var.attrs.get("long_name"), name
            assert ds["effort"].attrs["units"] == "N2 m2 s"
            # |det J_s| is dimensionless; with L = 1 m it is |det J| in m^2 (2 positions,
            # revolute joints).
            assert ds["manipulability"].attrs["units"] == "1"
            assert ds["manipulability"].attrs["singular_length"] == 1.0
            assert ds["time"].attrs["units"] == "s"
            assert ds["work"].attrs["units"] == ds["passage_count"].attrs["units"] == "1"


def test_the_file_holds_the_scenario_graph_gains_and_initial_state(fig4):
    r, folder, _ = fig4
    with xr.open_dataset(folder / "result.nc", engine="h5netcdf") as ds:
        assert ds.attrs["scenario_toml"] == r.metadata["scenario_toml"]
        assert load_scenario(tomllib.loads(ds.attrs["scenario_toml"])).name == "paper-fig4"
        np.testing.assert_array_equal(ds["edge_from"].values, [5, 1, 1, 2, 4, 3, 5])
        np.testing.assert_array_equal(ds["edge_to"].values, [3, 4, 5, 5, 5, 6, 6])
        assert ds["edge_from"].dims == ("edge",)
        np.testing.assert_array_equal(ds["pinned"].values, [1 if i in r.metadata["pinned"]
                                                            else 0 for i in range(1, 7)])
        np.testing.assert_array_equal(ds["k"].values, r.metadata["k"])
        np.testing.assert_array_equal(ds["q0"].values, r.metadata["q0"])
        assert ds["q0"].dims == ("agent", "joint")
        np.testing.assert_array_equal(ds["dq0"].values, np.zeros((6, 2)))
        assert json.loads(ds.attrs["desired"]) == r.metadata["desired"]
        assert json.loads(ds.attrs["robot_tables"])["arm_b"]["link_lengths"] == [1.35, 1.32]
        # Old keys keep their meaning: the horizon's work fraction, the JSON metadata.
        assert ds.attrs["work_fraction"] == r.work_fraction == pytest.approx(0.6 / 0.8)
        assert json.loads(ds.attrs["metadata"]) == r.metadata


# --- transmission over the time simulated ---------------------------------------------------
def test_transmission_fraction_of_a_stopped_run_is_over_the_time_simulated(tmp_path):
    """paper-fig4 with the exact inverse stops singular at 1.1669 s: of [0, t_end], work
    is [0, 0.6] and [1.15, t_end]."""
    raw = short("paper-fig4", 1.3)
    raw["output"]["save_dt"] = 0.05
    r = run_scenario(load_scenario(raw))
    assert r.status.code == "singular" and 1.15 < r.status.t < 1.3
    t_end = float(r.t[-1])
    m = compute_metrics(r, settle_time=0.5)
    expected = math.fsum([0.6, t_end - 1.15]) / t_end
    assert m["transmission_fraction"] == pytest.approx(expected, rel=FRACTION_RTOL)
    assert m["transmission_fraction_horizon"] == r.work_fraction
    assert r.work_fraction == pytest.approx(math.fsum([0.6, 0.15]) / 1.3, rel=FRACTION_RTOL)
    assert m["t_end"] == t_end
    # From the file: the work intervals travel in the metadata.
    back = load_result(r.save_netcdf(tmp_path / "result.nc"))
    assert compute_metrics(back, settle_time=0.5)["transmission_fraction"] == \
        m["transmission_fraction"]


# --- exports ------------------------------------------------------------------------------
def test_write_run_lists_every_file(fig4):
    _, folder, metrics = fig4
    assert set(metrics["files"]) == {"netcdf", "csv", "wide_csv", "mat"}
    names = {k: v.rsplit("/", 1)[-1] for k, v in metrics["files"].items()}
    assert names == {"netcdf": "result.nc", "csv": "result.csv",
                     "wide_csv": "result-wide.csv", "mat": "result.mat"}
    on_disk = json.loads((folder / "metrics.json").read_text())
    assert on_disk["files"] == metrics["files"]
    assert on_disk["transmission_fraction"] == on_disk["transmission_fraction_horizon"] == \
        pytest.approx(0.6 / 0.8)


def test_long_csv_keeps_its_columns_first_and_adds_work(fig4):
    import pandas as pd

    r, folder, _ = fig4
    header = pd.read_csv(folder / "result.csv", nrows=0).columns.tolist()
    assert header == ["t [s]", "agent [1]", "x_1 [m]", "x_2 [m]", "xd_1 [m]", "xd_2 [m]",
                      "error [m]", "work [1]"]  # units in the header (issue 27 item 4)
    table = read_result_csv(folder / "result.csv")
    assert table.attrs["units"] == r.to_dataframe().attrs["units"]
    assert list(table.columns) == ["t", "agent", "x_1", "x_2", "xd_1", "xd_2", "error", "work"]
    assert len(table) == r.t.size * 6
    np.testing.assert_array_equal(table["x_2"].values.reshape(-1, 6), r.x[:, :, 1])
    np.testing.assert_array_equal(table["error"].values.reshape(-1, 6), r.error)
    np.testing.assert_array_equal(table["work"].values.reshape(-1, 6)[:, 3], r.work)
    pd.testing.assert_frame_equal(table, r.to_dataframe(), check_dtype=False)


def test_wide_csv_has_one_row_per_instant(fig4):
    import pandas as pd

    r, folder, _ = fig4
    table = read_result_csv(folder / "result-wide.csv")
    assert len(table) == r.t.size
    assert list(table.columns[:4]) == ["t", "work", "xd_1", "xd_2"]
    agent_3 = [c for c in table.columns if c.split("_")[1:2] == ["3"]]
    assert agent_3 == ["x_3_1", "x_3_2", "q_3_1", "q_3_2", "dq_3_1", "dq_3_2", "u_3_1",
                       "u_3_2", "coupling_3_1", "coupling_3_2", "error_3"]
    np.testing.assert_array_equal(table["coupling_4_2"].values, r.coupling[:, 3, 1])
    np.testing.assert_array_equal(table["dq_6_1"].values, r.dq[:, 5, 0])
    np.testing.assert_array_equal(table["error_5"].values, r.error[:, 4])
    np.testing.assert_array_equal(table["work"].values.astype(bool), r.work)
    assert len(table.columns) == 4 + 6 * (2 + 4 * 2 + 1)
    pd.testing.assert_frame_equal(table, r.to_dataframe(wide=True), check_dtype=False)


def test_mat_file_holds_the_arrays_status_and_metadata(fig4):
    import scipy.io

    r, folder, _ = fig4
    mat = scipy.io.loadmat(folder / "result.mat")
    for name in ("q", "dq", "x", "u", "coupling", "effort", "manipulability"):
        np.testing.assert_array_equal(mat[name], getattr(r, name), err_msg=name)
    np.testing.assert_array_equal(mat["t"].ravel(), r.t)
    np.testing.assert_array_equal(mat["work"].ravel().astype(bool), r.work)
    assert str(mat["status"][0]) == "ok"
    assert float(mat["status_t"][0, 0]) == r.status.t and int(mat["status_agent"][0, 0]) == -1
    assert json.loads(str(mat["metadata"][0])) == r.metadata
    assert json.loads(str(mat["communication"][0]))["summary"]["rate"] == 1000.0


def test_tables_of_a_metrics_only_run_are_refused(metrics_only, tmp_path):
    from armsync.errors import SimulationError

    r, _ = metrics_only
    with pytest.raises(SimulationError, match="metrics only"):
        r.save_csv(tmp_path / "x.csv", wide=True)
    # The .mat file needs no trajectory.
    import scipy.io

    path = r.save_mat(tmp_path / "m.mat")
    np.testing.assert_array_equal(scipy.io.loadmat(path)["tracking_error"], r.tracking_error)


def test_notebook_summary_is_escaped_html(fig4, net_event):
    r, _, _ = fig4
    text = r._repr_html_()
    assert "ok: completed" in text and "[0, 0.8] s" in text
    assert "worst error after T0" in text and "agent" in text
    named = dataclasses.replace(r, metadata={**r.metadata, "label": "<b>fig4</b>"})
    assert "&lt;b&gt;fig4&lt;/b&gt;" in named._repr_html_()
    assert "leader: " in net_event[0]._repr_html_() and "% of the 1000 Hz stream" in \
        net_event[0]._repr_html_()


def test_plot_draws_through_plots_run(fig4, tmp_path):
    r, _, _ = fig4
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path = r.plot("errors", tmp_path / "errors.png")
    assert path.stat().st_size > 0
