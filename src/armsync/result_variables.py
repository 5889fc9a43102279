"""The variables of result.nc beyond the time series (:meth:`armsync.result.Result.to_xarray`):
the coordinates' CF attributes, the units attributes of joint and task signals, the
passages, the description of the run (graph, gains, initial state, schedule) and the
communication log."""

from __future__ import annotations

import numpy as np

from armsync.units import JOINT_SIGNAL_UNITS, MIXED, common_unit, joint_signal_units

__all__ = ["COORDINATE_ATTRS", "add_communication", "add_description", "add_passages",
           "joint_attrs", "task_attrs"]


# CF attributes of the coordinates (every dimension is a coordinate).
COORDINATE_ATTRS = {
    "time": {"units": "s", "long_name": "time", "standard_name": "time", "axis": "T"},
    "agent": {"units": "1", "long_name": "agent (from 1)"},
    "joint": {"units": "1", "long_name": "joint (from 1)"},
    "task": {"units": "1", "long_name": "task-space coordinate (from 1)"},
    "passage": {"units": "1", "long_name": "passage through det J_i = 0 (from 1)"},
    "law_event": {"units": "1", "long_name": "control-law event (from 1)"},
    "edge": {"units": "1", "long_name": "edge of the digraph (from 1)"},
    "work_interval": {"units": "1", "long_name": "work interval of the schedule (from 1)"},
    "channel": {"units": "1", "long_name": "channel, sender->receiver (leader: x_d)"},
    "message": {"units": "1", "long_name": "logged message (from 1)"},
}


def add_passages(result, coords: dict, data: dict) -> None:
    """The ``passage`` dimension (:attr:`armsync.result.Result.passages`) and ``passage_count``."""
    p = result.passages
    coords["passage"] = np.arange(1, len(p) + 1)
    one = ("passage",)

    def column(key, dtype):
        return np.array([r[key] for r in p], dtype=dtype)

    data.update(
        passage_t=(one, column("t", float), {"units": "s", "long_name": "time of a passage "
                                                                      "through det J_i = 0 "
                                                                      "while unwatched"}),
        passage_agent=(one, column("agent", np.int32), {"units": "1",
                                                        "long_name": "agent (from 1)"}),
        passage_branch_before=(one, column("branch_before", np.int8),
                               {"units": "1", "long_name": "sign of det J_i before"}),
        passage_branch_after=(one, column("branch_after", np.int8),
                              {"units": "1", "long_name": "sign of det J_i after"}),
        passage_work=(one, column("work", np.int8), {"units": "1",
                                                     "long_name": "1 in work time"}),
        passage_inverse_in_use=(one, column("inverse_in_use", np.int8),
                                {"units": "1",
                                 "long_name": "1 if the law used J_i^-1 (watch off)"}),
    )
    if result.passage_counts is not None:
        data["passage_count"] = (("agent",), np.asarray(result.passage_counts, dtype=np.int32),
                                 {"units": "1", "long_name": "passages through det J_i = 0 "
                                                             "while unwatched, all of them"})


def joint_attrs(joint_units, name: str, long_name: str) -> dict:
    """CF attributes of joint signal ``name``: its one unit, or ``units = "mixed"`` with
    ``component_units = "joint_units"`` and the unit per coordinate unit (e.g. "rad: N m;
    m: N") where the joints differ (:mod:`armsync.units`)."""
    units = joint_signal_units(joint_units, name)
    one = common_unit(units)
    attrs = {"units": one, "long_name": long_name}
    if one == MIXED:
        attrs.update(component_units="joint_units", unit_by_joint_unit="; ".join(
            f"{unit}: {signals[name]}" for unit, signals in JOINT_SIGNAL_UNITS.items()))
    return attrs


def task_attrs(task_units, long_name: str) -> dict:
    """CF attributes of a task-space signal: its one unit, or ``units = "mixed"`` with
    ``component_units = "task_units"``."""
    one = common_unit(task_units)
    attrs = {"units": one, "long_name": long_name}
    if one == MIXED:
        attrs["component_units"] = "task_units"
    return attrs


def add_description(metadata: dict, coords: dict, data: dict, joint_units=None) -> None:
    """What produced the run, from the metadata :func:`armsync.scenario.run.run_metadata`
    writes (each part only when the metadata have it): the digraph (``edge``), pinned
    agents and gains k_i, q0 and dq0, the schedule's work intervals."""
    if "edges" in metadata:
        edges = np.asarray(metadata["edges"], dtype=np.int32).reshape(-1, 2)
        coords["edge"] = np.arange(1, edges.shape[0] + 1)
        data.update(
            edge_from=(("edge",), edges[:, 0], {"units": "1", "long_name": "sender agent j "
                                                                           "(from 1)"}),
            edge_to=(("edge",), edges[:, 1], {"units": "1", "long_name": "receiving agent i "
                                                                         "(from 1): i hears j"}),
        )
        if "edge_weights" in metadata:
            data["edge_weight"] = (("edge",), np.asarray(metadata["edge_weights"], float),
                                   {"units": "1", "long_name": "edge weight a_ij"})
    n = len(coords["agent"])
    if "pinned" in metadata:
        pinned = np.zeros(n, np.int8)
        pinned[np.asarray(metadata["pinned"], dtype=int) - 1] = 1
        data["pinned"] = (("agent",), pinned, {"units": "1", "long_name": "1 if agent i is "
                                                                          "pinned (hears x_d)"})
    if "k" in metadata:
        data["k"] = (("agent",), np.asarray(metadata["k"], float),
                     {"units": "N m s/rad", "long_name": "pinning gain k_i (on s_i, eq. (9))"})
    for key, signal, what in (("q0", "q", "initial joint coordinates"),
                              ("dq0", "dq", "initial joint speeds")):
        if key in metadata:
            data[key] = (("agent", "joint"), np.asarray(metadata[key], float),
                         joint_attrs(joint_units, signal, what))
    if "work_intervals" in metadata:
        iv = np.asarray(metadata["work_intervals"], float).reshape(-1, 2)
        coords["work_interval"] = np.arange(1, iv.shape[0] + 1)
        data.update(
            work_start=(("work_interval",), iv[:, 0], {"units": "s", "long_name":
                                                       "start of a work interval (exact)"}),
            work_end=(("work_interval",), iv[:, 1], {"units": "s", "long_name":
                                                     "end of a work interval (exact)"}),
        )


def add_communication(log, coords: dict, data: dict) -> None:
    """The ``channel`` and ``message`` dimensions of a
    :class:`armsync.communication.log.CommunicationLog` (into ``coords`` and ``data``)."""
    channels = log.channels
    # Fixed-width unicode: h5netcdf writes it as a variable-length string.
    coords["channel"] = np.array([c.name for c in channels], dtype=str)
    coords["message"] = np.arange(1, len(log.messages["sent"]) + 1)
    ch, msg = ("channel",), ("message",)
    rate = f"{log.rate:g} Hz"
    data.update(
        channel_kind=(ch, np.array([c.kind for c in channels], dtype=str),
                      {"units": "1", "long_name": "leader (x_d) or neighbour (s_j)"}),
        channel_sender=(ch, np.array([c.sender for c in channels], dtype=np.int32),
                        {"units": "1", "long_name": "sender: 0 the leader, agents from 1"}),
        channel_receiver=(ch, np.array([c.receiver for c in channels], dtype=np.int32),
                          {"units": "1", "long_name": "receiving agent (from 1)"}),
        channel_payload=(ch, np.array([c.payload for c in channels], dtype=np.int32),
                         {"units": "1", "long_name": "numbers per message, time stamp "
                                                     "excluded"}),
        channel_sent=(ch, np.asarray(log.sent, dtype=float),
                      {"units": "1", "long_name": "messages sent (a streamed second counts "
                                                  f"as the reference rate, {rate})"}),
        channel_delivered=(ch, np.asarray(log.delivered, dtype=float),
                           {"units": "1", "long_name": "messages delivered"}),
        channel_lost=(ch, np.asarray(log.lost, dtype=float),
                      {"units": "1", "long_name": "messages lost"}),
        channel_streamed_s=(ch, np.asarray(log.streamed, dtype=float),
                            {"units": "s", "long_name": "time streamed continuously"}),
        channel_bytes=(ch, np.asarray(log.bytes, dtype=float),
                       {"units": "bytes", "long_name": "bytes sent (payload and time stamp, "
                                                       "8 bytes a number)"}),
        channel_traffic=(ch, np.asarray(log.traffic, dtype=float),
                         {"units": "1", "long_name": f"messages as a share of the reference "
                                                     f"stream at {rate}"}),
        message_channel=(msg, np.asarray(log.messages["channel"], dtype=np.int32),
                         {"units": "1", "long_name": "index (from 0) into the channel "
                                                     "dimension"}),
        message_sent=(msg, np.asarray(log.messages["sent"], dtype=float),
                      {"units": "s", "long_name": "send time"}),
        message_arrived=(msg, np.asarray(log.messages["arrived"], dtype=float),
                         {"units": "s", "long_name": "arrival time (NaN: lost; inf: in "
                                                     "flight at the end)"}),
    )
    if log.min_interval is not None:
        data["channel_min_interval"] = (ch, np.asarray(log.min_interval, dtype=float),
                                        {"units": "s", "long_name": "least time between "
                                                                    "messages its rule allows "
                                                                    "(NaN: none)"})
