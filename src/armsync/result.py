"""Result of one simulation: time series, status and everything that produced them.

Arrays are NumPy (off the hot path). Shapes: T saved instants, N agents, n joints, m task
coordinates. ``to_xarray`` gives a self-describing Dataset (CF-1.10 units and long names on
every variable, the scenario's TOML, the graph, gains and initial state) with dimensions
(time, agent, joint, task, ...); agents are labelled from 1 as in the paper.
:func:`armsync.result_io.load_result` reads it back into a Result.
"""

from __future__ import annotations

import dataclasses
import html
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
        reference: (T, N, m) the x_d each agent tracks, where the law gives every agent
            its own (its estimate C w_i of the leader's exosystem state under the observer
            law, :meth:`armsync.control.base.AbstractLaw.reference`); None: every agent
            tracks the true x_d.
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
    reference: np.ndarray | None = None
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
    def estimation_error(self) -> np.ndarray | None:
        """(T, N) estimation errors ||reference_i - x_d|| [m]: how far the x_d each agent
        tracks (C w_i under the observer law) is from the true x_d; None for a run without
        a per-agent reference (every agent tracks the true x_d)."""
        if self.reference is None or self.xd is None:
            return None
        return np.linalg.norm(self.reference - self.xd[:, None, :], axis=-1)

    @property
    def n_agents(self) -> int:
        return self.manipulability.shape[1]

    def need_trajectory(self, what: str):
        if self.x is None:
            from armsync.errors import SimulationError

            raise SimulationError(f"{what} needs the trajectory; this run saved metrics only "
                                  "(save = \"metrics\"); rerun with save = \"trajectory\"")

    def to_xarray(self):
        """The run as an ``xarray.Dataset`` (CF-1.10): every data variable and coordinate
        has ``units`` and ``long_name``; the attributes hold the status, the horizon, the
        solver/stats/timings/metadata as JSON and, when the metadata have them, the
        scenario's TOML (``scenario_toml``), x_d and the robot tables (JSON)."""
        import xarray as xr

        tna = ("time", "agent")
        coords = dict(time=self.t, agent=np.arange(1, self.n_agents + 1))
        manip_units = self.metadata.get("manipulability_units")
        data = dict(
            error=(tna, self.error, {"units": "m", "long_name": "||x_i - x_d||"}),
            effort=(tna, self.effort, {"units": "N2 m2 s",
                                       "long_name": "int |u_i|^2 dt (running integral)"}),
            manipulability=(tna, self.manipulability, {
                "units": manip_units or "1",
                "long_name": "|det J_i| (sqrt(det J_i J_i^T) for a redundant arm); J maps "
                             "joint speeds to task velocities, so the unit is the product "
                             "of the task coordinates' units over the joints' (m^p for p "
                             "position coordinates and revolute joints)"
                             + ("" if manip_units else "; here not one unit: units = 1 "
                                                       "stands for that mix")}),
            work=(("time",), self.work.astype(np.int8), {"units": "1",
                                                         "long_name": "1 in work time"}),
        )
        n_dof = (self.q.shape[-1] if self.has_trajectory
                 else np.shape(self.metadata["q0"])[-1] if "q0" in self.metadata else None)
        if n_dof is not None:
            coords["joint"] = np.arange(1, n_dof + 1)
        if self.has_trajectory:
            coords["task"] = np.arange(1, self.x.shape[-1] + 1)
            tnj = ("time", "agent", "joint")
            data.update(
                q=(tnj, self.q, {"units": "rad", "long_name": "joint angles q_i"}),
                dq=(tnj, self.dq, {"units": "rad/s", "long_name": "joint speeds dq_i"}),
                x=(("time", "agent", "task"), self.x,
                   {"units": "m", "long_name": "end-effector position x_i = h_i(q_i)"}),
                xd=(("time", "task"), self.xd, {"units": "m",
                                                "long_name": "desired position x_d"}),
                u=(tnj, self.u, {"units": "N m", "long_name": "pinning control torque u_i"}),
                coupling=(tnj, self.coupling, {"units": "N m",
                                               "long_name": "coupling torque of agent i"}),
            )
            if self.reference is not None:
                data["reference"] = (("time", "agent", "task"), self.reference, {
                    "units": "m", "long_name": "reference x_d,i that agent i tracks (its "
                                               "estimate C w_i of the leader's x_d)"})
        _add_passages(self, coords, data)
        coords["law_event"] = np.arange(1, len(self.law_events) + 1)
        data["law_event_t"] = (("law_event",), np.asarray(self.law_events, dtype=float),
                               {"units": "s", "long_name": "time of a control-law event "
                                                           "(its own trigger)"})
        _add_description(self.metadata, coords, data)
        if self.communication is not None:
            _add_communication(self.communication, coords, data)
        for name, value in coords.items():
            coords[name] = (name, value, COORDINATE_ATTRS[name])
        attrs = dict(
            Conventions="CF-1.10",
            title=f"armsync run: {self.metadata.get('label', self.metadata.get('scenario'))}",
            status=self.status.code,
            status_message=self.status.message,
            status_t=self.status.t,
            status_agent=-1 if self.status.agent is None else self.status.agent,
            t0=self.t_span[0],
            t1=self.t_span[1],
            work_fraction=self.work_fraction,
            solver=json.dumps(self.solver, default=json_default),
            stats=json.dumps(self.stats, default=json_default),
            timings=json.dumps(self.timings, default=json_default),
            metadata=json.dumps(self.metadata, default=json_default),
            joint_limits=json.dumps(self.joint_limits, default=json_default),
        )
        for key in ("scenario_toml",):
            if key in self.metadata:
                attrs[key] = self.metadata[key]
        for key in ("desired", "robot_tables"):
            if key in self.metadata:
                attrs[key] = json.dumps(self.metadata[key], default=json_default)
        if self.communication is not None:
            log = self.communication
            attrs.update(communication_rate=float(log.rate),
                         communication_t0=float(log.t0),
                         communication_duration=float(log.duration),
                         communication_complete=int(bool(log.complete)),
                         communication_guarantees=json.dumps(log.guarantees,
                                                             default=json_default))
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def save_netcdf(self, path) -> Path:
        """Write the Dataset to ``path`` atomically (temporary file, then rename)."""
        # Made in memory, then written as bytes: HDF5 writing straight to a file that meets a
        # full disk ended the process with a segmentation fault (h5py 3.16, closing the
        # file); a plain write raises OSError(ENOSPC), which the command line reports.
        ds = self.to_xarray()

        def write(tmp):
            data = ds.to_netcdf(engine="h5netcdf")  # bytes (a memoryview)
            with open(tmp, "wb") as fh:
                fh.write(data)

        return atomic_write(path, write)

    def to_dataframe(self, wide: bool = False):
        """The saved time series as a pandas DataFrame
        (:func:`armsync.result_io.result_dataframe`): long, one row per (time, agent), or
        wide, one row per saved instant."""
        from armsync.result_io import result_dataframe

        self.need_trajectory("to_dataframe")
        return result_dataframe(self, wide=wide)

    def save_csv(self, path, wide: bool = False) -> Path:
        """:meth:`to_dataframe` as CSV, written atomically. Long format: ``t, agent,
        x_1..x_m, xd_1..xd_m, error, work`` (the first columns as before ``work`` was
        added); wide: ``t, work, xd_k`` and per agent i ``x_i_k, q_i_j, dq_i_j, u_i_j,
        coupling_i_j, error_i``. A run with a per-agent reference (:attr:`reference`) adds
        ``reference_k`` after ``xd_k`` and ``estimation_error`` after ``error`` (long),
        ``reference_i_k`` after ``x_i_k`` and ``estimation_error_i`` after ``error_i``
        (wide). Floats are written in full (repr), so they read back exactly."""
        table = self.to_dataframe(wide=wide)
        return atomic_write(path, lambda tmp: table.to_csv(tmp, index=False))

    def save_mat(self, path) -> Path:
        """A MATLAB file (:func:`scipy.io.savemat`) with every array, the status fields and
        the metadata as JSON (:func:`armsync.result_io.mat_contents`), written atomically."""
        import scipy.io

        from armsync.result_io import mat_contents

        contents = mat_contents(self)
        return atomic_write(path, lambda tmp: scipy.io.savemat(tmp, contents, appendmat=False,
                                                              do_compression=True))

    def _repr_html_(self) -> str:
        """A notebook's summary: status, horizon, agents, the worst error after T0 (when the
        metadata give settle_time; the worst estimation error too for a run with a per-agent
        reference) and the traffic (when the law logs it)."""
        m = self.metadata
        rows = [("status", f"{self.status.code}: {self.status.message} "
                           f"(t = {self.status.t:.6g} s)"),
                ("horizon", f"[{self.t_span[0]:g}, {self.t_span[1]:g}] s, {self.t.size} "
                            f"saved instants"),
                ("agents", f"{self.n_agents}" + (f" ({', '.join(map(str, m['robots']))})"
                                                 if m.get("robots") else ""))]
        settle = m.get("settle_time")
        if settle is not None:
            after = self.t >= settle
            if after.any():
                worst = [("worst error after T0", self.error)]
                if self.estimation_error is not None:
                    worst.append(("worst estimation error after T0", self.estimation_error))
                for label, values in worst:
                    err = values[after]
                    agent = int(np.unravel_index(np.argmax(err), err.shape)[1]) + 1
                    rows.append((label, f"{float(np.max(err)):.4g} m (agent {agent}, "
                                        f"t >= {settle:g} s)"))
            else:
                rows.append(("worst error after T0", f"none: the run stopped before "
                                                     f"T0 = {settle:g} s"))
        if self.communication is not None:
            summary = self.communication.summary()
            parts = [f"{kind}: {100 * summary[kind]['traffic_mean']:.3g} % of the "
                     f"{summary['rate']:g} Hz stream, {summary[kind]['sent']:.0f} messages "
                     f"({summary[kind]['lost']:.0f} lost)"
                     for kind in ("leader", "neighbour") if summary[kind]["channels"]]
            rows.append(("traffic", "; ".join(parts) or "no channel"))
        title = html.escape(str(m.get("label", m.get("scenario", "armsync run"))))
        body = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th>"
                       f"<td style='text-align:left'>{html.escape(v)}</td></tr>"
                       for k, v in rows)
        return f"<div><strong>Result: {title}</strong><table>{body}</table></div>"

    def plot(self, what: str = "errors", path=None, **options):
        """The figure ``what`` of this run (:func:`armsync.plots_run.draw`): a matplotlib
        Figure, or the path written when ``path`` is given."""
        from armsync.plots_run import draw

        return draw(self, what, path, **options)


def json_default(value):
    """``default`` of ``json.dumps`` for results: NumPy scalars and arrays become Python
    numbers and lists, anything else its ``str``. NaN and inf are kept (``json`` writes
    NaN/Infinity and reads them back), unlike :func:`armsync.io.json_ready`, so a result's
    JSON attributes read back equal."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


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


def _add_passages(result: Result, coords: dict, data: dict) -> None:
    """The ``passage`` dimension (:attr:`Result.passages`) and ``passage_count``."""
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


def _add_description(metadata: dict, coords: dict, data: dict) -> None:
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
    for key, unit, what in (("q0", "rad", "initial joint angles"),
                            ("dq0", "rad/s", "initial joint speeds")):
        if key in metadata:
            data[key] = (("agent", "joint"), np.asarray(metadata[key], float),
                         {"units": unit, "long_name": what})
    if "work_intervals" in metadata:
        iv = np.asarray(metadata["work_intervals"], float).reshape(-1, 2)
        coords["work_interval"] = np.arange(1, iv.shape[0] + 1)
        data.update(
            work_start=(("work_interval",), iv[:, 0], {"units": "s", "long_name":
                                                       "start of a work interval (exact)"}),
            work_end=(("work_interval",), iv[:, 1], {"units": "s", "long_name":
                                                     "end of a work interval (exact)"}),
        )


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
