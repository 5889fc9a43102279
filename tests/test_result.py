"""Result files (NetCDF, CSV), atomic writes (armsync.io), the effort integral and
provenance, from one short real run."""

import copy
import csv
import json
import os
from importlib import metadata

import numpy as np
import pytest
import xarray as xr

from armsync.io import atomic_write, write_json, write_text_atomic
from armsync.scenario import load_scenario, run_scenario, scenario_from_dict

# The effort state is integrated at rtol 1e-11; between consecutive saved instants it may
# step back by round-off of that size relative to its value, never by more.
EFFORT_ROUNDOFF_RTOL = 1e-9
# Trapezoid of |u|^2 on the 0.05 s grid against the integrated effort, over stretches of a
# work interval where u is smooth (0.25 s or more after the work start, when the start
# transient has decayed): measured agreement 0.2 %; 1 % is loose, yet a quadrature that
# missed a factor (dt, 2, the sum over joints) or an effort that integrated u instead of
# |u|^2 would fail it by far.
QUADRATURE_RTOL = 0.01
# The CSV holds repr() of float64 values: exact round trip.
CSV_RTOL = 0.0
# ||x - x_d|| recomputed with hypot in the test: a few ulps from numpy's norm.
NORM_RTOL = 1e-14

SAVE_DT = 0.05
T1 = 2.5

CHANNEL_VARIABLES = ("channel_kind", "channel_sender", "channel_receiver", "channel_payload",
                     "channel_sent", "channel_delivered", "channel_lost", "channel_streamed_s",
                     "channel_bytes", "channel_traffic")
MESSAGE_VARIABLES = ("message_channel", "message_sent", "message_arrived")


def short_scenario_dict():
    """paper-fig4 over 2.5 s, slowly moving x_d, saved every 0.05 s (one compile, ~5 s)."""
    data = copy.deepcopy(load_scenario("paper-fig4").raw)
    data["name"] = "short-fig4"
    data["desired"]["x"] = ["1.5 + 0.2*cos(t)", "0.9 + 0.2*sin(t)"]
    data["simulation"]["t1"] = T1
    data["output"] = {"save_dt": SAVE_DT, "settle_time": 1.25}
    return data


@pytest.fixture(scope="module")
def result():
    r = run_scenario(scenario_from_dict(short_scenario_dict()))
    assert r.status.ok, r.status
    return r


@pytest.fixture(scope="module")
def netcdf(result, tmp_path_factory):
    folder = tmp_path_factory.mktemp("nc")
    path = result.save_netcdf(folder / "result.nc")
    with xr.open_dataset(path) as ds:
        yield path, ds.load()


@pytest.fixture(scope="module")
def csv_rows(result, tmp_path_factory):
    folder = tmp_path_factory.mktemp("csv")
    path = result.save_csv(folder / "result.csv")
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return path, rows


# --- NetCDF -------------------------------------------------------------------------------
def test_netcdf_variables_and_dimensions(result, netcdf):
    _, ds = netcdf
    n_t, n_agents, n_dof = result.q.shape
    dims = {
        "q": ("time", "agent", "joint"), "dq": ("time", "agent", "joint"),
        "x": ("time", "agent", "task"), "xd": ("time", "task"),
        "error": ("time", "agent"), "u": ("time", "agent", "joint"),
        "coupling": ("time", "agent", "joint"), "effort": ("time", "agent"),
        "manipulability": ("time", "agent"), "work": ("time",),
        "passage_count": ("agent",),
        **{name: ("passage",) for name in ("passage_t", "passage_agent", "passage_work",
                                           "passage_branch_before", "passage_branch_after",
                                           "passage_inverse_in_use")},
        # The paper's law streams x_d and s_j: its log has channels and no listed message.
        **{name: ("channel",) for name in CHANNEL_VARIABLES},
        **{name: ("message",) for name in MESSAGE_VARIABLES},
        # What produced the run (armsync.scenario.run.run_metadata).
        **{name: ("edge",) for name in ("edge_from", "edge_to", "edge_weight")},
        "pinned": ("agent",), "k": ("agent",), "q0": ("agent", "joint"),
        "dq0": ("agent", "joint"), "law_event_t": ("law_event",),
        "work_start": ("work_interval",), "work_end": ("work_interval",),
        # The unit of each joint and task coordinate (armsync.units).
        "joint_units": ("agent", "joint"), "task_units": ("task",),
    }
    assert set(ds.data_vars) == set(dims)
    for name, d in dims.items():
        assert ds[name].dims == d, name
    assert dict(ds.sizes) == dict(time=n_t, agent=n_agents, joint=n_dof, task=2,
                                  passage=len(result.passages),
                                  channel=len(result.communication.channels), message=0,
                                  edge=7, law_event=0, work_interval=3)
    np.testing.assert_array_equal(ds["agent"].values, np.arange(1, n_agents + 1))
    np.testing.assert_array_equal(ds["joint"].values, [1, 2])
    np.testing.assert_array_equal(ds["task"].values, [1, 2])
    np.testing.assert_array_equal(ds["time"].values, result.t)


def test_netcdf_values_equal_the_result(result, netcdf):
    _, ds = netcdf
    for name in ("q", "dq", "x", "xd", "u", "coupling", "effort", "manipulability"):
        np.testing.assert_array_equal(ds[name].values, getattr(result, name), err_msg=name)
    np.testing.assert_array_equal(ds["error"].values, result.error)
    np.testing.assert_array_equal(ds["work"].values.astype(bool), result.work)
    assert result.work.any() and not result.work.all()  # both modes are in the file


def test_netcdf_attributes_are_json(result, netcdf):
    _, ds = netcdf
    assert ds.attrs["status"] == "ok"
    assert ds.attrs["status_t"] == pytest.approx(T1)
    assert json.loads(ds.attrs["solver"]) == result.solver
    assert json.loads(ds.attrs["stats"]) == result.stats
    assert json.loads(ds.attrs["timings"]) == pytest.approx(result.timings)
    meta = json.loads(ds.attrs["metadata"])
    assert meta["scenario"] == "short-fig4"
    assert meta["versions"] == result.metadata["versions"]
    assert ds.attrs["work_fraction"] == result.work_fraction


# --- CSV ----------------------------------------------------------------------------------
def test_csv_header_and_one_row_per_time_and_agent(result, csv_rows):
    _, rows = csv_rows
    # The first columns as before work was added; each header names its unit.
    assert rows[0] == ["t [s]", "agent [1]", "x_1 [m]", "x_2 [m]", "xd_1 [m]", "xd_2 [m]",
                       "error [m]", "work [1]"]
    body = rows[1:]
    assert len(body) == result.t.size * result.n_agents
    agents = [int(r[1]) for r in body]
    assert agents == list(range(1, result.n_agents + 1)) * result.t.size


def test_csv_values_equal_the_arrays(result, csv_rows):
    _, rows = csv_rows
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    n_t, n_agents = result.t.size, result.n_agents
    data = data.reshape(n_t, n_agents, 8)
    np.testing.assert_array_equal(data[:, 0, 7].astype(bool), result.work)
    np.testing.assert_allclose(data[:, 0, 0], result.t, rtol=CSV_RTOL)
    np.testing.assert_allclose(data[..., 0], np.repeat(result.t[:, None], n_agents, 1),
                               rtol=CSV_RTOL)
    np.testing.assert_allclose(data[..., 2:4], result.x, rtol=CSV_RTOL)
    np.testing.assert_allclose(data[..., 4:6], np.broadcast_to(result.xd[:, None], result.x.shape),
                               rtol=CSV_RTOL)
    x, xd, err = data[..., 2:4], data[..., 4:6], data[..., 6]
    np.testing.assert_allclose(err, np.hypot(*np.moveaxis(x - xd, -1, 0)), rtol=NORM_RTOL)
    assert err.max() > 0.1  # the start is 0.3 m away: the check is not on zeros


# --- atomic writes ------------------------------------------------------------------------
def _listing(folder):
    return sorted(os.listdir(folder))


def test_writes_leave_no_temporary_files_and_usual_permissions(result, tmp_path):
    result.save_netcdf(tmp_path / "result.nc")
    result.save_csv(tmp_path / "result.csv")
    write_text_atomic(tmp_path / "note.txt", "hello\n")
    write_json(tmp_path / "note.json", {"a": 1})
    assert _listing(tmp_path) == ["note.json", "note.txt", "result.csv", "result.nc"]
    umask = os.umask(0)
    os.umask(umask)
    for name in _listing(tmp_path):  # not mkstemp's 0600
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~umask


def test_failing_csv_writer_leaves_the_existing_file(result, tmp_path, monkeypatch):
    import pandas as pd

    path = result.save_csv(tmp_path / "result.csv")
    before = path.read_bytes()

    def breaks(self, target, *args, **kwargs):
        with open(target, "w") as fh:
            fh.write("t,agent\n0.0,1\n")
        raise OSError("disk full")

    monkeypatch.setattr(pd.DataFrame, "to_csv", breaks)
    with pytest.raises(OSError, match="disk full"):
        result.save_csv(path)
    assert path.read_bytes() == before
    assert _listing(tmp_path) == ["result.csv"]


def test_failing_netcdf_writer_leaves_the_existing_file(result, tmp_path, monkeypatch):
    path = result.save_netcdf(tmp_path / "result.nc")
    before = path.read_bytes()

    real_to_netcdf = xr.Dataset.to_netcdf

    def breaks(self, *args, **kwargs):  # the netCDF bytes are made, then the disk is full
        real_to_netcdf(self, *args, **kwargs)
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", breaks)
    with pytest.raises(OSError, match="disk full"):
        result.save_netcdf(path)
    assert path.read_bytes() == before
    assert _listing(tmp_path) == ["result.nc"]


def test_atomic_write_creates_missing_folders_and_returns_the_path(tmp_path):
    path = atomic_write(str(tmp_path / "a" / "b" / "x.bin"),
                        lambda tmp: open(tmp, "wb").write(b"data"))
    assert path == tmp_path / "a" / "b" / "x.bin"
    assert path.read_bytes() == b"data"
    assert _listing(path.parent) == ["x.bin"]


def test_failing_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = write_text_atomic(tmp_path / "note.txt", "old\n")

    def breaks(tmp):
        with open(tmp, "w") as fh:
            fh.write("partial")
        raise KeyboardInterrupt  # BaseException too: the temporary file still goes

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, breaks)
    assert path.read_text() == "old\n"
    assert _listing(tmp_path) == ["note.txt"]


def test_write_json_is_strict_and_refuses_what_it_cannot_write(tmp_path):
    path = write_json(tmp_path / "m.json", {"x": np.array([1.0, np.nan]), "inf": np.inf})
    assert path.read_text() == '{\n  "x": [\n    1.0,\n    null\n  ],\n  "inf": null\n}\n'
    with pytest.raises(TypeError):
        write_json(path, {"bad": object()})
    assert json.loads(path.read_text()) == {"x": [1.0, None], "inf": None}
    assert _listing(tmp_path) == ["m.json"]


# --- effort, timings, provenance ----------------------------------------------------------
def test_effort_is_non_decreasing(result):
    steps = np.diff(result.effort, axis=0)
    assert np.all(steps >= -EFFORT_ROUNDOFF_RTOL * result.effort[1:])
    assert np.all(result.effort[0] == 0.0)
    pinned = np.asarray(result.metadata["k"]) > 0
    assert np.all(result.effort[-1, pinned] > 0) and np.all(result.effort[-1, ~pinned] == 0)


@pytest.mark.parametrize("window", [(0.4, 0.55), (1.45, 1.75)])
def test_effort_matches_trapezoid_of_u_squared_inside_work_intervals(result, window):
    # Over the whole run a trapezoid on the saved 0.05 s grid is useless: u jumps from 0 at
    # each work start and |u|^2 (~1e7 at t = 0 with k = 335) decays within a few ms, far
    # below the grid spacing, so the quadrature overestimates the integral many times over.
    # Inside a work interval, once that transient has gone, u is smooth and the two agree.
    t = result.t
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    assert result.work[sel].all() and sel.sum() >= 4
    u2 = np.sum(result.u[sel] ** 2, axis=-1)
    pinned = np.asarray(result.metadata["k"]) > 0
    quad = np.trapezoid(u2, t[sel], axis=0)
    gained = result.effort[sel][-1] - result.effort[sel][0]
    np.testing.assert_allclose(gained[pinned], quad[pinned], rtol=QUADRATURE_RTOL)


def test_effort_is_flat_in_rest_time(result):
    # u = 0 in rest time: the effort does not grow over [0.65, 1.1] (rest is (0.6, 1.15)).
    sel = (result.t > 0.6 + 1e-9) & (result.t < 1.15 - 1e-9)
    assert not result.work[sel].any()
    np.testing.assert_array_equal(result.u[sel], 0.0)
    e = result.effort[sel]
    np.testing.assert_allclose(e[-1], e[0], rtol=EFFORT_ROUNDOFF_RTOL)


def test_compile_and_run_times_are_reported_apart(result):
    timings = result.timings
    assert timings["compile_s"] > 0
    assert timings["run_s"] > 0
    assert timings["compile_s"] != timings["run_s"]


def test_metadata_names_the_scenario_and_versions(result):
    meta = result.metadata
    assert meta["scenario"] == "short-fig4"
    assert meta["inverse"] == "exact"
    versions = meta["versions"]
    for package in ("armsync", "jax", "jaxlib", "diffrax", "equinox", "numpy"):
        assert versions[package] == metadata.version(package), package
    assert "python" in versions


# --- the communication log in result.nc ---------------------------------------------------
def _networked_text():
    """tests/test_networked.py's 3-arm scenario over 0.97 s: x_d sampled every 0.05 s, sent
    with a 0.03 s delay and lost by an explicit pattern; neighbours event-triggered."""
    from test_networked import scenario_text  # tests/ is on sys.path (pytest's rootdir)

    text = scenario_text('send = "periodic"\nperiod = 0.05\ndelay = 0.03\n'
                         'drop = [[2, 3], [1, 5]]',
                         'send = "event"\nthreshold = 0.05\nmin_interval = 0.01')
    return text.replace("t1 = 2.01", "t1 = 0.97")  # the send at 0.95 s is in flight at t1


@pytest.fixture(scope="module")
def networked(tmp_path_factory):
    import tomllib

    r = run_scenario(load_scenario(tomllib.loads(_networked_text())))
    assert r.status.ok, r.status
    path = r.save_netcdf(tmp_path_factory.mktemp("networked") / "result.nc")
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        yield r, ds.load()


def test_netcdf_holds_the_channels_of_a_networked_run(networked):
    r, ds = networked
    log = r.communication
    assert list(ds["channel"].values) == [c.name for c in log.channels]
    assert "leader->3" in ds["channel"].values and "1->2" in ds["channel"].values
    assert list(ds["channel_kind"].values) == [c.kind for c in log.channels]
    np.testing.assert_array_equal(ds["channel_sender"].values, [c.sender for c in log.channels])
    np.testing.assert_array_equal(ds["channel_receiver"].values,
                                  [c.receiver for c in log.channels])
    for name, value in (("sent", log.sent), ("delivered", log.delivered), ("lost", log.lost),
                        ("streamed_s", log.streamed), ("bytes", log.bytes),
                        ("traffic", log.traffic)):
        np.testing.assert_array_equal(ds[f"channel_{name}"].values, value, err_msg=name)
    assert ds["channel_streamed_s"].attrs["units"] == "s"
    assert "reference stream at 1000 Hz" in ds["channel_traffic"].attrs["long_name"]
    assert ds.attrs["communication_rate"] == log.rate == 1000.0
    assert log.lost.sum() > 0  # the drop pattern bites


def test_netcdf_holds_the_messages_with_nan_for_lost_and_inf_in_flight(networked):
    r, ds = networked
    m = r.communication.messages
    assert ds.sizes["message"] == len(m["sent"]) > 0
    np.testing.assert_array_equal(ds["message_channel"].values, m["channel"])
    np.testing.assert_array_equal(ds["message_sent"].values, m["sent"])
    # assert_array_equal treats NaN as equal to NaN and inf to inf.
    np.testing.assert_array_equal(ds["message_arrived"].values, m["arrived"])
    arrived = ds["message_arrived"].values
    assert np.isnan(arrived).any() and np.isinf(arrived).any()  # lost, and in flight at t1
    assert ds["message_sent"].attrs["units"] == ds["message_arrived"].attrs["units"] == "s"


def test_metrics_carry_the_communication_summary_and_channels(networked):
    from armsync.metrics import compute_metrics

    r, _ = networked
    m = compute_metrics(r, settle_time=0.5)
    comm = m["communication"]
    assert comm["summary"] == r.communication.summary()
    assert comm["channels"] == r.communication.per_channel()
    assert [c["channel"] for c in comm["channels"]][:3] == ["leader->1", "leader->2",
                                                            "leader->3"]
    assert comm["summary"]["leader"]["lost"] == 2  # the two dropped messages
    # Still the schedule's work fraction (no [schedule]: work all the time), not the traffic.
    assert m["transmission_fraction"] == r.work_fraction == 1.0
