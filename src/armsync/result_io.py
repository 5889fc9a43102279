"""Results read back and exported: result.nc -> :class:`Result`, the scenario that produced
it, pandas tables (long and wide) and MATLAB files.

:func:`load_result` inverts :meth:`armsync.result.Result.to_xarray`: every field comes back
equal (float64 arrays bit for bit, JSON attributes through ``json``, which writes floats
with ``repr``). :func:`scenario_from_result` rebuilds the scenario from the TOML text the
run's metadata hold (:func:`armsync.scenario.run.run_metadata`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from armsync.communication.log import Channel, CommunicationLog
from armsync.errors import ArmsyncError
from armsync.result import Result, Status, json_default

__all__ = ["column_units", "load_result", "mat_contents", "read_result_csv", "result_dataframe",
           "scenario_from_result"]

RESULT_FILE = "result.nc"
# What every armsync result.nc has (a file without them is something else).
REQUIRED_ATTRS = ("status", "status_message", "status_t", "t0", "t1", "work_fraction",
                  "solver", "stats", "timings", "metadata")
REQUIRED_VARIABLES = ("effort", "manipulability", "work", "error")


def result_path(path) -> Path:
    """The result.nc of ``path``: a run folder (holding result.nc) or a .nc file."""
    path = Path(path)
    if path.is_dir():
        nc = path / RESULT_FILE
        if not nc.is_file():
            raise ArmsyncError(f"{str(path)!r} is a folder without {RESULT_FILE}: expected a "
                               f"run folder (written by `armsync run`) or a .nc file")
        return nc
    if not path.is_file():
        raise ArmsyncError(f"{str(path)!r} does not exist: expected a run folder holding "
                           f"{RESULT_FILE} or an armsync .nc file")
    return path


def load_result(path) -> Result:
    """The :class:`Result` saved at ``path`` (a run folder holding result.nc, or a .nc file
    written by :meth:`Result.save_netcdf`), every field as it was written: arrays, status,
    t_span, work_fraction, solver/stats/timings/metadata, passages, passage_counts,
    law_events, joint_limits, the per-agent reference (when the run has one) and the
    communication log. A metrics-only run
    (``save = "metrics"``) comes back with ``tracking_error`` and no trajectory.

    Raises ArmsyncError naming the path when it is missing or not an armsync result.
    """
    import xarray as xr

    nc = result_path(path)
    try:
        with xr.open_dataset(nc, engine="h5netcdf") as ds:
            ds = ds.load()
    except (OSError, ValueError) as exc:
        raise ArmsyncError(f"{str(nc)!r} is not a readable NetCDF file ({exc}): expected an "
                           "armsync result.nc") from None
    missing = [k for k in REQUIRED_ATTRS if k not in ds.attrs]
    missing += [k for k in REQUIRED_VARIABLES if k not in ds.variables]
    if missing:
        raise ArmsyncError(f"{str(nc)!r} is not an armsync result: it lacks "
                           f"{', '.join(missing)} (expected a file written by "
                           "Result.save_netcdf / `armsync run`)")
    return result_from_dataset(ds)


def result_from_dataset(ds) -> Result:
    """The :class:`Result` of a Dataset made by :meth:`Result.to_xarray`."""
    a = ds.attrs
    agent = int(a["status_agent"])
    series = {}
    if "q" in ds:
        series = {name: ds[name].values for name in ("q", "dq", "x", "xd", "u", "coupling")}
        if "reference" in ds:
            series["reference"] = ds["reference"].values
    else:
        series = dict(tracking_error=ds["error"].values)
    return Result(
        t=ds["time"].values,
        effort=ds["effort"].values,
        manipulability=ds["manipulability"].values,
        work=ds["work"].values.astype(bool),
        status=Status(str(a["status"]), str(a["status_message"]), float(a["status_t"]),
                      None if agent < 0 else agent),
        t_span=(float(a["t0"]), float(a["t1"])),
        work_fraction=float(a["work_fraction"]),
        solver=json.loads(a["solver"]),
        stats=json.loads(a["stats"]),
        timings=json.loads(a["timings"]),
        metadata=json.loads(a["metadata"]),
        passages=_passages(ds),
        passage_counts=ds["passage_count"].values if "passage_count" in ds else None,
        law_events=(ds["law_event_t"].values if "law_event_t" in ds
                    else np.zeros(0)),
        joint_limits=json.loads(a["joint_limits"]) if "joint_limits" in a else [],
        communication=_communication(ds) if "channel" in ds.coords else None,
        **series,
    )


def _passages(ds) -> list[dict]:
    if "passage_t" not in ds:
        return []
    return [dict(t=float(t), agent=int(agent), branch_before=int(before),
                 branch_after=int(after), work=bool(work), inverse_in_use=bool(in_use))
            for t, agent, before, after, work, in_use in zip(
                ds["passage_t"].values, ds["passage_agent"].values,
                ds["passage_branch_before"].values, ds["passage_branch_after"].values,
                ds["passage_work"].values, ds["passage_inverse_in_use"].values, strict=True)]


def _communication(ds) -> CommunicationLog:
    """The :class:`CommunicationLog` of the ``channel`` and ``message`` variables."""
    a = ds.attrs
    channels = tuple(Channel(str(kind), int(sender), int(receiver), int(payload))
                     for kind, sender, receiver, payload in zip(
                         ds["channel_kind"].values, ds["channel_sender"].values,
                         ds["channel_receiver"].values, ds["channel_payload"].values,
                         strict=True))
    guarantees = a.get("communication_guarantees")
    return CommunicationLog(
        channels=channels, rate=float(a["communication_rate"]),
        duration=float(a["communication_duration"]), t0=float(a["communication_t0"]),
        sent=ds["channel_sent"].values, delivered=ds["channel_delivered"].values,
        lost=ds["channel_lost"].values, streamed=ds["channel_streamed_s"].values,
        messages=dict(channel=ds["message_channel"].values.astype(int),
                      sent=ds["message_sent"].values, arrived=ds["message_arrived"].values),
        complete=bool(int(a["communication_complete"])),
        min_interval=(ds["channel_min_interval"].values if "channel_min_interval" in ds
                      else None),
        guarantees=None if guarantees is None else json.loads(guarantees),
    )


def scenario_from_result(result_or_path):
    """The :class:`armsync.scenario.Scenario` that produced a run, rebuilt from the TOML
    text in its metadata (``scenario_toml``) alone. ``result_or_path``: a Result, a run
    folder or a result.nc. Raises ArmsyncError for a result without that text."""
    import tomllib

    # Imported here: the scenario layer sits above results (it runs them).
    from armsync.scenario import scenario_from_dict

    result = (result_or_path if isinstance(result_or_path, Result)
              else load_result(result_or_path))
    text = result.metadata.get("scenario_toml")
    if not isinstance(text, str):
        raise ArmsyncError(
            f"result of {result.metadata.get('scenario', 'an unnamed run')!r}: its metadata "
            "have no scenario_toml; expected a result of run_scenario / `armsync run` (files "
            "written before results carried their scenario cannot rebuild it)")
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ArmsyncError(f"metadata.scenario_toml is not valid TOML: {exc}") from None
    source = result.metadata.get("source", "<dict>")
    return scenario_from_dict(table, source_name=f"{source} (rebuilt from its result)")


# --- exports ------------------------------------------------------------------------------
def result_dataframe(result: Result, *, wide: bool = False):
    """The saved time series as a pandas DataFrame (the run needs its trajectory).

    Long (``wide=False``): one row per (time, agent), columns ``t, agent, x_1..x_m,
    xd_1..xd_m, error, work`` (work 1/0). Wide: one row per saved instant, columns ``t,
    work, xd_1..xd_m`` then per agent i ``x_i_k`` (k = 1..m), ``q_i_j``, ``dq_i_j``,
    ``u_i_j``, ``coupling_i_j`` (j = 1..n) and ``error_i``.

    A pose task (task coordinates in m and rad, :attr:`Result.task_units`) has, after
    ``error`` (``error_i``), ``error_position`` and ``error_orientation``
    (``error_position_i``, ``error_orientation_i``): ||x_p - x_d,p|| [m] and ||x_o -
    x_d,o|| [rad] (:attr:`Result.error_position`); its ``error`` mixes both.

    Units, per column, in ``table.attrs["units"]`` (column -> unit; :func:`column_units`):
    t s; work and agent 1; x_k, xd_k, reference_k the task coordinate's unit (m or rad);
    q_i_j m or rad, dq_i_j m/s or rad/s, u_i_j and coupling_i_j N or N m, by the joint's
    type (:attr:`Result.joint_units`); error and estimation_error m (``mixed`` for the
    error of a pose task); error_position m; error_orientation rad. The CSV files write
    them in the header, ``name [unit]`` (:meth:`Result.save_csv`).

    A run with a per-agent reference (:attr:`Result.reference`, the x_d,i = C w_i each
    agent tracks) has, beside the task-space signals, ``reference_1..reference_m`` after
    ``xd_m`` and ``estimation_error`` (||x_d,i - x_d|| [m]) after ``error`` in the long
    table; ``reference_i_k`` after ``x_i_k`` and ``estimation_error_i`` after ``error_i``
    in the wide one. Runs without it have exactly the columns above.
    """
    import pandas as pd

    n_t, n_agents, n_dof = result.q.shape
    m = result.x.shape[-1]
    err = result.error
    reference, estimation = result.reference, result.estimation_error
    split = None if result.error_position is None else (result.error_position,
                                                        result.error_orientation)
    work = result.work.astype(np.int8)
    if not wide:
        columns = {"t": np.repeat(result.t, n_agents),
                   "agent": np.tile(np.arange(1, n_agents + 1), n_t)}
        for k in range(m):
            columns[f"x_{k + 1}"] = result.x[:, :, k].reshape(-1)
        for k in range(m):
            columns[f"xd_{k + 1}"] = np.repeat(result.xd[:, k], n_agents)
        if reference is not None:
            for k in range(m):
                columns[f"reference_{k + 1}"] = reference[:, :, k].reshape(-1)
        columns["error"] = err.reshape(-1)
        if split is not None:
            columns["error_position"] = split[0].reshape(-1)
            columns["error_orientation"] = split[1].reshape(-1)
        if estimation is not None:
            columns["estimation_error"] = estimation.reshape(-1)
        columns["work"] = np.repeat(work, n_agents)
        return _with_units(pd.DataFrame(columns), result)
    columns = {"t": result.t, "work": work}
    for k in range(m):
        columns[f"xd_{k + 1}"] = result.xd[:, k]
    for i in range(n_agents):
        for k in range(m):
            columns[f"x_{i + 1}_{k + 1}"] = result.x[:, i, k]
        if reference is not None:
            for k in range(m):
                columns[f"reference_{i + 1}_{k + 1}"] = reference[:, i, k]
        for name in ("q", "dq", "u", "coupling"):
            values = getattr(result, name)
            for j in range(n_dof):
                columns[f"{name}_{i + 1}_{j + 1}"] = values[:, i, j]
        columns[f"error_{i + 1}"] = err[:, i]
        if split is not None:
            columns[f"error_position_{i + 1}"] = split[0][:, i]
            columns[f"error_orientation_{i + 1}"] = split[1][:, i]
        if estimation is not None:
            columns[f"estimation_error_{i + 1}"] = estimation[:, i]
    return _with_units(pd.DataFrame(columns), result)


def read_result_csv(path):
    """A CSV written by :meth:`Result.save_csv` as the DataFrame it was written from:
    headers ``name [unit]`` become ``name``, the units go to ``table.attrs["units"]``."""
    import pandas as pd

    table = pd.read_csv(path)
    names, units = {}, {}
    for header in table.columns:
        name, bracket, unit = header.partition(" [")
        names[header] = name
        if bracket:
            units[name] = unit[:-1] if unit.endswith("]") else unit
    table = table.rename(columns=names)
    table.attrs["units"] = units
    return table


def column_units(column: str, result: Result) -> str:
    """The unit of a column of :func:`result_dataframe` (see there)."""
    from armsync.units import MIXED, JOINT_SIGNAL_UNITS, common_unit

    name, *index = column.split("_")
    while index and not index[0].isdigit():  # error_position, estimation_error, ...
        name, index = f"{name}_{index[0]}", index[1:]
    index = [int(k) - 1 for k in index]
    if name == "t":
        return "s"
    if name in ("work", "agent"):
        return "1"
    if name in ("x", "xd", "reference"):
        return result.task_units[index[-1]]
    if name in ("q", "dq", "u", "coupling"):
        return JOINT_SIGNAL_UNITS[result.joint_units[index[0]][index[1]]][name]
    if name == "error":
        return MIXED if common_unit(result.task_units) == MIXED else "m"
    return {"error_orientation": "rad"}.get(name, "m")


def _with_units(table, result: Result):
    table.attrs["units"] = {column: column_units(column, result) for column in table.columns}
    return table


def mat_contents(result: Result) -> dict:
    """What :meth:`Result.save_mat` writes, MATLAB variable by variable: the arrays (t, q,
    dq, x, xd, u, coupling, error, effort, manipulability, work, tracking_error,
    passage_counts, law_events, and for a run with a per-agent reference ``reference``
    (T x N x m) and ``estimation_error`` (T x N); those a run lacks are left out), the
    status fields
    (``status``, ``status_message``, ``status_t``, ``status_agent``: -1 for none),
    ``t_span``, ``work_fraction`` and, as JSON text, solver, stats, timings, metadata,
    passages, joint_limits and communication (its summary, channels and messages)."""
    out = dict(t=result.t, error=result.error, effort=result.effort,
               manipulability=result.manipulability, work=result.work.astype(np.uint8),
               law_events=np.asarray(result.law_events, dtype=float))
    for name in ("q", "dq", "x", "xd", "u", "coupling", "tracking_error", "passage_counts",
                 "reference", "estimation_error"):
        value = getattr(result, name)
        if value is not None:
            out[name] = np.asarray(value)
    status = result.status
    out.update(status=status.code, status_message=status.message, status_t=status.t,
               status_agent=-1 if status.agent is None else status.agent,
               t_span=np.asarray(result.t_span, dtype=float), work_fraction=result.work_fraction)
    for name in ("solver", "stats", "timings", "metadata", "passages", "joint_limits"):
        out[name] = json.dumps(getattr(result, name), default=json_default)
    if result.communication is not None:
        out["communication"] = json.dumps(result.communication.to_dict(), default=json_default)
    return out
