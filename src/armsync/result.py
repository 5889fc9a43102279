"""Result of one simulation: time series, status and everything that produced them.

Arrays are NumPy (off the hot path). Shapes: T saved instants, N agents, n joints, m task
coordinates. ``to_xarray`` gives a Dataset with dimensions (time, agent, joint, task);
agents are labelled from 1 as in the paper.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np

from armsync.io import atomic_write

# "interrupted": a run of a block-diagonal batch ("stack" mode) stopped by another run.
STATUS_CODES = ("ok", "singular", "diverged", "desired", "stalled", "max_steps", "failed",
                "interrupted")


@dataclasses.dataclass(frozen=True)
class Status:
    """How a run ended. ``code`` is one of STATUS_CODES; ``t`` is where integration stopped
    [s]; ``agent`` (1-based) is the agent the failure is attributed to, if any."""

    code: str
    message: str
    t: float
    agent: int | None = None

    @property
    def ok(self) -> bool:
        return self.code == "ok"


@dataclasses.dataclass(frozen=True, eq=False)
class Result:
    """Time series and metadata of a run.

    Attributes:
        t: (T,) saved instants [s]; the last is where integration stopped.
        q, dq: (T, N, n) joint angles [rad] and speeds [rad/s].
        effort: (T, N) running integral of |u_i|^2 [N^2 m^2 s].
        x: (T, N, m) end-effector positions; xd: (T, m) desired positions [m].
        u: (T, N, n) pinning control torques; coupling: (T, N, n) coupling torques [N m].
        manipulability: (T, N) |det J_i| (sqrt(det J J^T) for redundant arms).
        work: (T,) True in work time.
        status: how the run ended.
        t_span: the requested (t0, t1).
        work_fraction: fraction of [t0, t1] in work time (from the schedule, exact).
        solver, stats, timings, metadata: what produced the run.
        tracking_error: (T, N) ||x_i - x_d|| when the run saved metrics only
            (``save="metrics"``); q, dq, x, xd, u and coupling are then None.
        passages: passages of agents through a singular configuration (det J_i = 0) where
            nothing watched them, in time order: dicts with ``t`` [s], ``agent`` (1-based),
            ``branch_before`` and ``branch_after`` (the sign of det J_i, +1 or -1),
            ``work`` (in work time) and ``inverse_in_use`` (the law used J_i^{-1} there,
            with the watch off). The first ``armsync.engine.guard.LOG_SIZE`` are listed.
        passage_counts: (N,) every such passage, per agent.
        law_events: times [s] of the control law's own events (its non-terminal triggers;
            the first ``solver.event_log``; ``stats["num_law_events"]`` counts all). Empty
            for a law without a trigger.
        joint_limits: joints that left their (URDF) limits, first crossing of each
            (:func:`armsync.joint_limits.joint_limit_crossings`); empty for arms without
            limits.
        communication: what crossed the network, per channel
            (:class:`armsync.communication.log.CommunicationLog`), or None if the law does
            not say.
    """

    t: np.ndarray
    effort: np.ndarray
    manipulability: np.ndarray
    work: np.ndarray
    status: Status
    t_span: tuple[float, float]
    work_fraction: float
    solver: dict
    stats: dict
    timings: dict
    metadata: dict
    q: np.ndarray | None = None
    dq: np.ndarray | None = None
    x: np.ndarray | None = None
    xd: np.ndarray | None = None
    u: np.ndarray | None = None
    coupling: np.ndarray | None = None
    tracking_error: np.ndarray | None = None
    passages: list = dataclasses.field(default_factory=list)
    passage_counts: np.ndarray | None = None
    law_events: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    communication: object | None = None
    joint_limits: list = dataclasses.field(default_factory=list)

    def __post_init__(self):
        if self.x is None and self.tracking_error is None:
            raise ValueError("Result needs the trajectory (x, xd, ...) or tracking_error")

    @property
    def has_trajectory(self) -> bool:
        """False for a metrics-only run (``save="metrics"``)."""
        return self.x is not None

    @property
    def error(self) -> np.ndarray:
        """(T, N) tracking error norms ||x_i - x_d|| [m]."""
        if self.x is None:
            return self.tracking_error
        return np.linalg.norm(self.x - self.xd[:, None, :], axis=-1)

    @property
    def n_agents(self) -> int:
        return self.manipulability.shape[1]

    def _need_trajectory(self, what: str):
        if self.x is None:
            from armsync.errors import SimulationError

            raise SimulationError(f"{what} needs the trajectory; this run saved metrics only "
                                  "(save = \"metrics\"); rerun with save = \"trajectory\"")

    def to_xarray(self):
        import xarray as xr

        tna = ("time", "agent")
        coords = dict(time=self.t, agent=np.arange(1, self.n_agents + 1))
        data = dict(
            error=(tna, self.error, {"units": "m", "long_name": "||x_i - x_d||"}),
            effort=(tna, self.effort, {"long_name": "int |u_i|^2 dt"}),
            manipulability=(tna, self.manipulability, {"long_name": "|det J_i|"}),
            work=(("time",), self.work.astype(np.int8), {"long_name": "1 in work time"}),
        )
        if self.has_trajectory:
            coords.update(joint=np.arange(1, self.q.shape[-1] + 1),
                          task=np.arange(1, self.x.shape[-1] + 1))
            tnj = ("time", "agent", "joint")
            data.update(
                q=(tnj, self.q, {"units": "rad"}),
                dq=(tnj, self.dq, {"units": "rad/s"}),
                x=(("time", "agent", "task"), self.x, {"units": "m"}),
                xd=(("time", "task"), self.xd, {"units": "m"}),
                u=(tnj, self.u, {"units": "N m"}),
                coupling=(tnj, self.coupling, {"units": "N m"}),
            )
        p = self.passages
        coords["passage"] = np.arange(1, len(p) + 1)
        data.update(
            passage_t=(("passage",), np.array([r["t"] for r in p], dtype=float),
                       {"units": "s", "long_name": "time of a passage through det J_i = 0 "
                                                   "while unwatched"}),
            passage_agent=(("passage",), np.array([r["agent"] for r in p], dtype=np.int32),
                           {"long_name": "agent (from 1)"}),
            passage_branch_before=(("passage",), np.array([r["branch_before"] for r in p],
                                                          dtype=np.int8),
                                   {"long_name": "sign of det J_i before"}),
            passage_branch_after=(("passage",), np.array([r["branch_after"] for r in p],
                                                         dtype=np.int8),
                                  {"long_name": "sign of det J_i after"}),
            passage_work=(("passage",), np.array([r["work"] for r in p], dtype=np.int8),
                          {"long_name": "1 in work time"}),
            passage_inverse_in_use=(("passage",),
                                    np.array([r["inverse_in_use"] for r in p], dtype=np.int8),
                                    {"long_name": "1 if the law used J_i^-1 (watch off)"}),
        )
        if self.passage_counts is not None:
            data["passage_count"] = (("agent",), np.asarray(self.passage_counts, dtype=np.int32),
                                     {"long_name": "passages through det J_i = 0 while "
                                                   "unwatched, all of them"})
        if self.communication is not None:
            _add_communication(self.communication, coords, data)
        attrs = dict(
            status=self.status.code,
            status_message=self.status.message,
            status_t=self.status.t,
            status_agent=-1 if self.status.agent is None else self.status.agent,
            t0=self.t_span[0],
            t1=self.t_span[1],
            work_fraction=self.work_fraction,
            solver=json.dumps(self.solver),
            stats=json.dumps(self.stats),
            timings=json.dumps(self.timings),
            metadata=json.dumps(self.metadata, default=str),
        )
        if self.communication is not None:
            log = self.communication
            attrs.update(communication_rate=float(log.rate),
                         communication_t0=float(log.t0),
                         communication_duration=float(log.duration),
                         communication_complete=int(bool(log.complete)))
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def save_netcdf(self, path) -> Path:
        """Write the Dataset to ``path`` atomically (temporary file, then rename)."""
        ds = self.to_xarray()
        return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))

    def save_csv(self, path) -> Path:
        """Long format, one row per (time, agent): t, agent, x_1..x_m, xd_1..xd_m, error."""
        self._need_trajectory("save_csv")
        m = self.x.shape[-1]
        err = self.error

        def write(tmp):
            with open(tmp, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(
                    ["t", "agent", *[f"x_{k + 1}" for k in range(m)],
                     *[f"xd_{k + 1}" for k in range(m)], "error"]
                )
                for it, t in enumerate(self.t):
                    xd = [repr(float(v)) for v in self.xd[it]]
                    for i in range(self.n_agents):
                        w.writerow(
                            [repr(float(t)), i + 1, *[repr(float(v)) for v in self.x[it, i]],
                             *xd, repr(float(err[it, i]))]
                        )

        return atomic_write(path, write)


def _add_communication(log, coords: dict, data: dict) -> None:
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
                      {"long_name": "leader (x_d) or neighbour (s_j)"}),
        channel_sender=(ch, np.array([c.sender for c in channels], dtype=np.int32),
                        {"long_name": "sender: 0 the leader, agents from 1"}),
        channel_receiver=(ch, np.array([c.receiver for c in channels], dtype=np.int32),
                          {"long_name": "receiving agent (from 1)"}),
        channel_payload=(ch, np.array([c.payload for c in channels], dtype=np.int32),
                         {"long_name": "numbers per message, time stamp excluded"}),
        channel_sent=(ch, np.asarray(log.sent, dtype=float),
                      {"long_name": "messages sent (a streamed second counts as the "
                                    f"reference rate, {rate})"}),
        channel_delivered=(ch, np.asarray(log.delivered, dtype=float),
                           {"long_name": "messages delivered"}),
        channel_lost=(ch, np.asarray(log.lost, dtype=float), {"long_name": "messages lost"}),
        channel_streamed_s=(ch, np.asarray(log.streamed, dtype=float),
                            {"units": "s", "long_name": "time streamed continuously"}),
        channel_bytes=(ch, np.asarray(log.bytes, dtype=float),
                       {"units": "bytes", "long_name": "bytes sent (payload and time stamp, "
                                                       "8 bytes a number)"}),
        channel_traffic=(ch, np.asarray(log.traffic, dtype=float),
                         {"long_name": f"messages as a share of the reference stream at "
                                       f"{rate}"}),
        message_channel=(msg, np.asarray(log.messages["channel"], dtype=np.int32),
                         {"long_name": "index (from 0) into the channel dimension"}),
        message_sent=(msg, np.asarray(log.messages["sent"], dtype=float),
                      {"units": "s", "long_name": "send time"}),
        message_arrived=(msg, np.asarray(log.messages["arrived"], dtype=float),
                         {"units": "s", "long_name": "arrival time (NaN: lost; inf: in "
                                                     "flight at the end)"}),
    )
