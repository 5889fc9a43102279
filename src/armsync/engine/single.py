"""One run: :func:`simulate` validates, compiles (once per configuration and shape), solves
and returns a :class:`armsync.result.Result` with its status, passages and timings."""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from armsync.control.base import AbstractLaw, RunRecord
from armsync.engine.closed_loop import (Network, Problem, Segment, closed_loop,
                                        jacobian_measures, law_inputs, metric_signals)
from armsync.engine.guard import refine_passages
from armsync.engine.layout import flatten, law_state_of, unflatten
from armsync.engine.options import AUTO, SAVE_MODES, SolverOptions
from armsync.engine.progress import progress_bar
from armsync.engine.solve import compile_once, compiled_solver, save_window
from armsync.engine.status import diagnosis_dict, measure_name, status_of
from armsync.engine.stiffness import MethodChoice, choose_method
from armsync.errors import SimulationError
from armsync.result import Result
from armsync.schedules import Schedule, work_indicator


# Relative slack of the save grid: (t1 - t0) / dt within this of an integer counts as that
# integer, so that t1 - t0 computed in floating point (0.11 - 0.1 = 0.009999999999999995)
# does not drop or refuse a grid point a person wrote exactly.
SAVE_GRID_SLACK = 1e-9


def save_times(t0: float, t1: float, dt: float) -> np.ndarray:
    """t0, t0 + dt, ..., t1 (t1 always included; the grid is not shifted by round-off)."""
    n = int(np.floor((t1 - t0) / dt + SAVE_GRID_SLACK))
    ts = t0 + dt * np.arange(n + 1)
    if t1 - ts[-1] > SAVE_GRID_SLACK * max(1.0, abs(t1)):
        ts = np.append(ts, t1)
    else:
        ts[-1] = t1
    return ts


def segment_ends(schedule: Schedule, t0: float, t1: float) -> np.ndarray:
    """The switching instants inside (t0, t1), then t1: where the engine's segments end."""
    return np.append(np.asarray(schedule.switch_times(t0, t1), dtype=float), t1)


def singular_start(network: Network, control: AbstractLaw, work0: float, q0,
                   options: SolverOptions, inverse: str) -> list[tuple[int, float]]:
    """Agents (0-based, with |det J_s|) whose J^{-1} the law uses at t0 (work flag
    ``work0``) at a singular configuration: |det J_s| (the watch's measure, with L =
    ``options.singular_length``) at or below the watch's threshold, or exactly 0 for the
    exact inverse. A run from there would stop (or divide by zero) at once."""
    manip = np.abs(np.asarray(jacobian_measures(network.arms, jnp.asarray(q0),
                                                options.singular_length)))
    in_use = np.asarray(control.inverse_in_use(jnp.asarray(work0), network.coupling))
    th = options.singular_threshold or 0.0
    bad = in_use & (((th > 0) & (manip <= th)) | ((inverse == "exact") & (manip == 0.0)))
    return [(int(i), float(manip[i])) for i in np.flatnonzero(bad)]


def resolve_method(solver: SolverOptions, problem: Problem, v0, t0: float, t1: float,
                   seg_ends: np.ndarray, state_size: int | None = None
                   ) -> tuple[SolverOptions, MethodChoice | None]:
    """``solver`` with ``method = "auto"`` replaced by the method
    :func:`armsync.engine.stiffness.choose_method` picks from the first segment at t0, and
    that choice (None when a method was named). ``state_size``: the size of the state the
    solve integrates, when it is not v0's (a stacked batch)."""
    if solver.method != AUTO:
        return solver, None
    work = float(work_indicator(0.5 * (t0 + float(seg_ends[0])), problem.starts,
                                problem.ends))
    n = problem.network.n_agents
    segment = Segment(problem=problem, work=jnp.asarray(work), in_use=jnp.ones(n, bool),
                      watched=jnp.zeros(n, bool), sign=jnp.ones(n))
    choice = choose_method(t0, t1, v0, segment, rtol=solver.rtol, state_size=state_size)
    return dataclasses.replace(solver, method=choice.method), choice


def solver_record(solver: SolverOptions, choice: MethodChoice | None) -> dict:
    """The solver options a result records: those run, and for ``"auto"`` the choice
    (``method_requested = "auto"``, ``choice``: :meth:`MethodChoice.as_dict`)."""
    record = dataclasses.asdict(solver)
    if choice is not None:
        record.update(method_requested=AUTO, choice=choice.as_dict())
    return record


def first_work_flag(schedule: Schedule, t0: float, ends: np.ndarray) -> float:
    """The work flag of the first segment (its midpoint: the open interval decides)."""
    return float(schedule.is_work(0.5 * (t0 + float(ends[0]))))


def simulate(
    network: Network,
    control: AbstractLaw,
    schedule: Schedule,
    desired,
    t_span: tuple[float, float],
    *,
    q0,
    dq0,
    solver: SolverOptions = SolverOptions(),
    save_dt: float = 0.01,
    save: str = "trajectory",
    progress: bool = False,
    metadata: dict | None = None,
) -> Result:
    """Simulate the network from (q0, dq0) over ``t_span`` and return a :class:`Result`.

    Args:
        network: arms and digraph.
        control: gains of law (9) (law (28) when ``schedule`` is always-on).
        schedule: work/rest schedule; the run is solved in segments between its switching
            instants.
        desired: a :class:`armsync.desired.Trajectory` (x_d in the task space).
        t_span: (t0, t1) [s].
        q0, dq0: (N, n) initial joint angles [rad] and speeds [rad/s].
        solver: integration options and stop limits.
        save_dt: interval of the saved time series [s]; switching instants are not added.
        save: ``"trajectory"`` (states, positions, torques) or ``"metrics"``: only the
            per-agent error, |det J| and effort on the save grid, for networks too large to
            keep their trajectory. :func:`armsync.metrics.compute_metrics` gives the same
            figures from either.
        progress: show a progress bar.
        metadata: carried into the result (scenario name, source...).

    A run that hits a singular Jacobian where the law uses its inverse, diverges, meets an
    exploding x_d, stalls or spends its step budget is not an exception: the result's
    ``status`` says when, which agent and why (:mod:`armsync.engine.status`), and its arrays
    hold everything up to then. Passages through singular configurations where nothing
    watches them are in ``Result.passages``.
    """
    t0, t1 = (float(v) for v in t_span)
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise SimulationError(f"t_span = {t_span!r}: expected finite t0 < t1")
    if not (np.isfinite(save_dt) and save_dt > 0):
        raise SimulationError(f"save_dt = {save_dt!r}: expected a number > 0")
    if save not in SAVE_MODES:
        raise SimulationError(f"save = {save!r}: expected one of {', '.join(SAVE_MODES)}")
    n_agents, n_dof = network.n_agents, network.n_dof
    q0 = np.asarray(q0, dtype=float)
    dq0 = np.asarray(dq0, dtype=float)
    for name, v in (("q0", q0), ("dq0", dq0)):
        if v.shape != (n_agents, n_dof):
            raise SimulationError(f"{name} has shape {v.shape}; expected ({n_agents}, {n_dof})")
        if not np.all(np.isfinite(v)):
            raise SimulationError(f"{name} has non-finite entries")

    starts, ends = schedule.as_arrays(t0, t1)
    seg_ends = segment_ends(schedule, t0, t1)
    for i, manip in singular_start(network, control, first_work_flag(schedule, t0, seg_ends), q0,
                                   solver, control.jacobian_inverse):
        raise SimulationError(
            f"agents[{i + 1}] starts singular where the law uses its J^-1: "
            f"{measure_name(solver.singular_length)} = {manip:.3g} <= threshold "
            f"{solver.singular_threshold or 0:g}; choose another "
            "initial configuration")
    ts = save_times(t0, t1, save_dt)
    problem = Problem(network=network, control=control, desired=desired, starts=starts,
                      ends=ends, singular_length=float(solver.singular_length))
    v0 = flatten((jnp.asarray(q0), jnp.asarray(dq0), jnp.zeros(n_agents)),
                 initial_law_state(problem, t0, q0, dq0))
    start = time.perf_counter()
    solver, choice = resolve_method(solver, problem, v0, t0, t1, seg_ends)
    choice_s = time.perf_counter() - start
    solve = compiled_solver(solver.setup(), save, save_window(ts, seg_ends), progress)
    inputs = (problem, v0, jnp.asarray(ts), jnp.asarray(seg_ends), solver.limits())
    start = time.perf_counter()
    compiled, reused = compile_once(solve, *inputs, key=("single", solve))
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    with progress_bar(progress, desc=str((metadata or {}).get("scenario", "armsync run"))):
        out = jax.block_until_ready(compiled(*inputs))
    ts_saved, ys_saved, v_end, stats, log, diag, (event_times, event_log) = out
    run_s = time.perf_counter() - start

    diag = diagnosis_dict(diag)
    status = status_of(diag, solver,
                       inverse=control.jacobian_inverse, t1=t1,
                       expressions=getattr(desired, "expressions", None))
    t_end = float(diag["t"])
    # Saved instants the solve did not reach are inf; keep the rest, plus the state where it
    # stopped when that is not a saved instant (an early stop).
    ts_saved = np.asarray(ts_saved)
    keep = np.flatnonzero(np.isfinite(ts_saved) & (ts_saved <= t_end))
    t_out = ts_saved[keep]
    y_out = jax.tree_util.tree_map(lambda a: np.asarray(a)[keep], ys_saved)
    v_end = np.asarray(v_end)
    if t_out.size == 0 or t_out[-1] < t_end:
        t_out = np.append(t_out, t_end)
        last = v_end[None] if save == "trajectory" else tuple(
            np.asarray(a)[None] for a in _metric_signals_at(problem, t_end, v_end))
        y_out = jax.tree_util.tree_map(lambda a, b: np.concatenate([a, np.asarray(b)]),
                                       y_out, last)

    start = time.perf_counter()
    if save == "trajectory":
        q, dq, effort = (np.asarray(a) for a in unflatten(jnp.asarray(y_out), n_agents, n_dof))
        states = law_state_of(jnp.asarray(y_out), n_agents, n_dof)
        sig = jax.device_get(_compiled_signals()(problem, jnp.asarray(t_out), (q, dq, effort),
                                                 states))
        manip = np.asarray(sig["manip"])
        work = np.asarray(sig["work"]).astype(bool)
        series = dict(q=q, dq=dq, x=np.asarray(sig["x"]), xd=np.asarray(sig["xd"]),
                      u=np.asarray(sig["u"]), coupling=np.asarray(sig["coupling"]))
        if "reference" in sig:
            series["reference"] = np.asarray(sig["reference"])
    else:
        err, manip, effort = y_out
        work = np.asarray(_compiled_work()(jnp.asarray(t_out), problem.starts,
                                           problem.ends)) > 0.5
        series = dict(tracking_error=err)
    signals_s = time.perf_counter() - start
    stats = {k: int(np.asarray(v)) for k, v in stats.items()}
    timings = dict(compile_s=compile_s, run_s=run_s, signals_s=signals_s,
                   compile_reused=reused, choice_s=choice_s)
    return Result(
        t=t_out,
        effort=effort,
        manipulability=manip,
        work=work,
        status=status,
        t_span=(t0, t1),
        work_fraction=float(schedule.work_fraction(t0, t1)),
        solver=solver_record(solver, choice),
        stats=stats,
        timings=timings,
        metadata=dict(metadata or {}, save=save, **units_of(network.arms)),
        passages=passage_records(log, refine_passages(log, network.arms), t_end),
        passage_counts=np.asarray(log.counts),
        law_events=law_event_times(event_times, stats["num_logged_events"], t_end),
        communication=control.communication(RunRecord(
            t0=t0, t_end=t_end, work_time=_work_time(schedule, t0, t_end),
            event_times=law_event_times(event_times, stats["num_logged_events"], t_end),
            event_log=np.asarray(event_log)[:stats["num_logged_events"]],
            events=stats["num_logged_events"],
            final_state=np.asarray(law_state_of(jnp.asarray(v_end), n_agents, n_dof)),
            coupling=network.coupling, task_dim=network.arms.task_dim, n_dof=n_dof,
            desired=desired, t1=t1)),
        **series,
    )


def units_of(arms) -> dict:
    """``joint_units`` ("rad"/"m" per agent and joint) and ``task_units`` ("m"/"rad" per
    task coordinate) of the network's arms, for the result's metadata (:mod:`armsync.units`)."""
    return dict(joint_units=arms.joint_units(), task_units=list(arms.task_units()))


def initial_law_state(problem: Problem, t0: float, q0, dq0) -> jnp.ndarray | None:
    """The law's state at t0 (:meth:`armsync.control.base.AbstractLaw.initial_state`) from
    the state at t0, or None for a law without one. ``q0``, ``dq0``: (N, n). Message 0 of a
    neighbour channel is s_j(t0) of this state, with the joint speeds dq0."""
    network = problem.network
    if not problem.control.state_size(network):
        return None
    t = jnp.asarray(float(t0))
    v = flatten((jnp.asarray(q0, dtype=float), jnp.asarray(dq0, dtype=float),
                 jnp.zeros(network.n_agents)))
    work = jnp.asarray(work_indicator(t, problem.starts, problem.ends), float)
    return jnp.asarray(problem.control.initial_state(law_inputs(t, v, problem, work)),
                       dtype=float)


def _work_time(schedule: Schedule, t0: float, t_end: float) -> float:
    """Seconds of work time in [t0, t_end]."""
    return float(schedule.work_fraction(t0, t_end)) * (t_end - t0) if t_end > t0 else 0.0


def law_event_times(event_times, count: int, t_end: float) -> np.ndarray:
    """The logged times of the law's events up to ``t_end`` (the first
    ``solver.event_log``; ``count`` says how many there were)."""
    times = np.asarray(event_times, dtype=float)
    return times[np.isfinite(times) & (times <= t_end)][:count]


def passage_records(log, times, t_end: float, run: int | None = None) -> list[dict]:
    """The logged passages (a :class:`armsync.engine.guard.PassageLog`, their ``times``
    from :func:`armsync.engine.guard.refine_passages`) up to ``t_end`` as dicts (agent
    1-based, branch +1/-1), in time order. ``run`` selects one run of a batched log."""
    def pick(a):
        a = np.asarray(a)
        return a if run is None else a[run]

    t, agent = pick(times), pick(log.agent)
    before, work, in_use = pick(log.before), pick(log.work), pick(log.in_use)
    rows = []
    for p in np.flatnonzero((agent >= 0) & np.isfinite(t) & (t <= t_end)):
        rows.append(dict(t=float(t[p]), agent=int(agent[p]) + 1,
                         branch_before=int(before[p]), branch_after=-int(before[p]),
                         work=bool(work[p] > 0), inverse_in_use=bool(in_use[p])))
    return sorted(rows, key=lambda r: r["t"])


@functools.lru_cache(maxsize=8)
def _compiled_signals():
    def signals(problem: Problem, ts, ys, states):
        return jax.vmap(lambda t, y, w: closed_loop(t, y, problem, law_state=w)[1])(
            ts, ys, states)

    return jax.jit(signals)


@functools.lru_cache(maxsize=8)
def _compiled_metric_signals():
    return jax.jit(lambda problem, t, v: metric_signals(t, v, problem))


def _metric_signals_at(problem, t, v):
    return _compiled_metric_signals()(problem, jnp.asarray(t), jnp.asarray(v))


@functools.lru_cache(maxsize=8)
def _compiled_work():
    return jax.jit(jax.vmap(work_indicator, in_axes=(0, None, None)))
