"""Result of one simulation: time series, status and everything that produced them.

Arrays are NumPy (off the hot path). Shapes: T saved instants, N agents, n joints, m task
coordinates. ``to_xarray`` gives a self-describing Dataset (CF-1.10 units and long names on
every variable, the scenario's TOML, the graph, gains and initial state) with dimensions
(time, agent, joint, task, ...); agents are labelled from 1 as in the paper.
:func:`armsync.result_io.load_result` reads it back into a Result.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from armsync.io import atomic_write
from armsync.result_variables import (COORDINATE_ATTRS, add_communication, add_description,
                                     add_passages, joint_attrs, task_attrs)
from armsync.units import MIXED, common_unit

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
        q, dq: (T, N, n) joint coordinates and speeds: [rad] and [rad/s] for a revolute
            joint, [m] and [m/s] for a prismatic one (:attr:`joint_units`).
        effort: (T, N) running integral of |u_i|^2 [N^2 m^2 s].
        x: (T, N, m) task coordinates of the end effectors; xd: (T, m) desired ones: [m]
            for a position coordinate, [rad] for an angle (:attr:`task_units`).
        u: (T, N, n) pinning control torques; coupling: (T, N, n) coupling torques: [N m]
            on a revolute joint, [N] (forces) on a prismatic one.
        manipulability: (T, N) the singular watch's |det J_s,i| (sqrt(det J_s J_s^T) for
            redundant arms), dimensionless: J scaled by ``solver.singular_length`` L
            (:func:`armsync.engine.closed_loop.jacobian_measure`); |det J| in SI units
            when L = 1 m.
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
        """(T, N) tracking error norms ||x_i - x_d|| over every task coordinate: [m] for a
        position task; for a pose task the norm mixes m and rad (see
        :attr:`error_position` and :attr:`error_orientation`)."""
        if self.x is None:
            return self.tracking_error
        return np.linalg.norm(self.x - self.xd[:, None, :], axis=-1)

    @property
    def joint_units(self) -> list | None:
        """(N, n) lists, "rad" (revolute) or "m" (prismatic) per agent and joint, from the
        metadata (:mod:`armsync.units`); None when the run has no joint dimension."""
        return self._units()[0]

    @property
    def task_units(self) -> list | None:
        """(m,) "m" (position) or "rad" (angle) per task coordinate; None for a
        metrics-only run."""
        return self._units()[1]

    def _units(self):
        from armsync.units import result_units

        n_dof = (self.q.shape[-1] if self.has_trajectory
                 else np.shape(self.metadata["q0"])[-1] if "q0" in self.metadata else None)
        return result_units(self.metadata, self.n_agents, n_dof,
                            self.x.shape[-1] if self.has_trajectory else None)

    @property
    def error_position(self) -> np.ndarray | None:
        """(T, N) ||x_p,i - x_d,p|| [m] over the position coordinates, for a task that also
        has angles (a pose task); None otherwise (then :attr:`error` is in m) or for a
        metrics-only run."""
        return self._split_error()[0]

    @property
    def error_orientation(self) -> np.ndarray | None:
        """(T, N) ||x_o,i - x_d,o|| [rad] over the angle coordinates of a pose task (the
        plain difference, as the law's e_i); None otherwise."""
        return self._split_error()[1]

    def _split_error(self):
        from armsync.units import split_error

        if not self.has_trajectory:
            return None, None
        return split_error(self.x, self.xd, self.task_units) or (None, None)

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
        joint_units, task_units = self._units()
        length = float(self.solver.get("singular_length", 1.0))
        manip_units = self.metadata.get("manipulability_units")
        mixed_task = task_units is not None and common_unit(task_units) == MIXED
        data = dict(
            error=(tna, self.error, {"units": MIXED if mixed_task else "m",
                                     "long_name": "||x_i - x_d|| over every task coordinate"
                                     + (" (m and rad together: see error_position and "
                                        "error_orientation)" if mixed_task else "")}),
            effort=(tna, self.effort, {"units": "N2 m2 s",
                                       "long_name": "int |u_i|^2 dt (running integral)"}),
            manipulability=(tna, self.manipulability, {
                "units": "1", "singular_length": length,
                "long_name": "|det J_s,i| (sqrt(det J_s J_s^T) for a redundant arm), J_s = "
                             "S_x^-1 J S_q dimensionless: rows of position coordinates "
                             "divided by L = singular_length [m], columns of prismatic "
                             "joints times L; with L = 1 m the value of |det J_i| in SI "
                             "units" + (f" ({manip_units})" if manip_units else "")}),
            work=(("time",), self.work.astype(np.int8), {"units": "1",
                                                         "long_name": "1 in work time"}),
        )
        if joint_units is not None:
            coords["joint"] = np.arange(1, len(joint_units[0]) + 1)
            data["joint_units"] = (("agent", "joint"), np.array(joint_units, dtype=str), {
                "units": "1", "long_name": "unit of joint coordinate j of agent i: rad "
                                           "(revolute) or m (prismatic)"})
        if self.has_trajectory:
            coords["task"] = np.arange(1, self.x.shape[-1] + 1)
            data["task_units"] = (("task",), np.array(task_units, dtype=str), {
                "units": "1", "long_name": "unit of task coordinate k: m (position) or rad "
                                           "(angle)"})
            tnj = ("time", "agent", "joint")
            data.update(
                q=(tnj, self.q, joint_attrs(joint_units, "q", "joint coordinates q_i")),
                dq=(tnj, self.dq, joint_attrs(joint_units, "dq", "joint speeds dq_i")),
                x=(("time", "agent", "task"), self.x,
                   task_attrs(task_units, "end-effector task coordinates x_i = h_i(q_i)")),
                xd=(("time", "task"), self.xd, task_attrs(task_units, "desired x_d")),
                u=(tnj, self.u, joint_attrs(joint_units, "u", "pinning control torque u_i")),
                coupling=(tnj, self.coupling, joint_attrs(joint_units, "coupling",
                                                          "coupling torque of agent i")),
            )
            if self.error_position is not None:
                data.update(
                    error_position=(tna, self.error_position, {
                        "units": "m", "long_name": "||x_p,i - x_d,p|| over the position "
                                                   "coordinates"}),
                    error_orientation=(tna, self.error_orientation, {
                        "units": "rad", "long_name": "||x_o,i - x_d,o|| over the angle "
                                                     "coordinates"}))
            if self.reference is not None:
                data["reference"] = (("time", "agent", "task"), self.reference, task_attrs(
                    task_units, "reference x_d,i that agent i tracks (its estimate C w_i of "
                                "the leader's x_d)"))
        add_passages(self, coords, data)
        coords["law_event"] = np.arange(1, len(self.law_events) + 1)
        data["law_event_t"] = (("law_event",), np.asarray(self.law_events, dtype=float),
                               {"units": "s", "long_name": "time of a control-law event "
                                                           "(its own trigger)"})
        add_description(self.metadata, coords, data, joint_units)
        if self.communication is not None:
            add_communication(self.communication, coords, data)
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
        (wide); a pose task adds ``error_position``/``error_orientation`` after ``error``
        (:func:`armsync.result_io.result_dataframe`). Every header is ``name [unit]``
        (e.g. ``q_1_2 [m]`` for a prismatic joint, ``x_4 [rad]``): strip `` [...]`` to get
        the DataFrame's column names. Floats are written in full (repr), so they read back
        exactly."""
        table = self.to_dataframe(wide=wide)
        units = table.attrs["units"]
        table = table.rename(columns={c: f"{c} [{units[c]}]" for c in table.columns})
        return atomic_write(path, lambda tmp: table.to_csv(tmp, index=False))

    def save_mat(self, path) -> Path:
        """A MATLAB file (:func:`scipy.io.savemat`) with every array, the status fields and
        the metadata as JSON (:func:`armsync.result_io.mat_contents`), written atomically."""
        import scipy.io

        from armsync.result_io import mat_contents

        contents = mat_contents(self)
        return atomic_write(path, lambda tmp: scipy.io.savemat(tmp, contents, appendmat=False,
                                                              do_compression=True))

    def summary_rows(self) -> list[tuple[str, str]]:
        """(label, text) rows of the run's summary (:func:`armsync.result_summary.rows`)."""
        from armsync.result_summary import rows

        return rows(self)

    def __repr__(self) -> str:
        """One screen: the summary rows (the notebook's table as text), not the arrays."""
        from armsync.result_summary import text

        return text(self)

    def _repr_html_(self) -> str:
        """A notebook's summary: the :meth:`summary_rows` as a table."""
        from armsync.result_summary import html_table

        return html_table(self)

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
