"""Many variants of one network in one compiled, vmapped solve.

Every run of a batch shares the network's shape (agents, links, edges) and the number of
switching instants of its schedule; anything else may differ per run: initial conditions,
the law's parameters that its ``VARIABLE`` declares (k_i, lambda, c of the pinning law),
parameters of the desired trajectory, the work intervals. Each run
keeps its own adaptive step size and its own status (diffrax's loop under ``jax.vmap``
steps every member until all are done; a member that stopped is frozen), so one singular or
diverging member does not spoil the others.

Two ways to put the runs on the CPU are offered, for comparison (benchmarks/B2):
``mode="vmap"`` (one while loop over the batch, per-member steps) and ``mode="stack"`` (the
runs as one block-diagonal network of B N agents with a max-norm error estimate so that no
run's error is averaged away; one step size for all).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync.control.base import AbstractLaw, RunRecord
from armsync.control.pinning import EdgeCoupling
from armsync.engine.closed_loop import Network, Problem
from armsync.engine.guard import refine_passages
from armsync.engine.layout import flatten, law_state_of, unflatten
from armsync.engine.options import SAVE_MODES, SolverOptions
from armsync.engine.single import (initial_law_state, passage_records, resolve_method,
                                   save_times, singular_start, solver_record)
from armsync.engine.solve import compile_once, compiled_solver, save_window
from armsync.engine.status import TIE, diagnosis_dict, measure_name, status_of
from armsync.errors import SimulationError
from armsync.result import Status
from armsync.schedules import Schedule

VARIABLE_FIELDS = ("q0", "dq0", "k", "lam", "c", "desired_params", "work_starts",
                   "work_ends")
# Fields of Variation that are aliases of the law's parameters of the same name.
LAW_ALIASES = ("k", "lam", "c")
MODES = ("vmap", "stack")


@dataclasses.dataclass(frozen=True)
class Variation:
    """Per-run values, each with a leading run axis of the same length B (None: shared).

    Attributes:
        q0, dq0: (B, N, n) initial joint angles and speeds.
        k: (B, N) gains (0 for unpinned agents); lam, c: (B,). Aliases of ``law["k"]``,
            ``law["lam"]``, ``law["c"]`` (give each once).
        desired_params: (B, P) values of the desired trajectory's named parameters.
        work_starts, work_ends: (B, S) work intervals (as ``Schedule.as_arrays``), the same
            S for every run; the switching instants are their finite entries.
        law: per-run values of the law's parameters, by the names of its ``VARIABLE``
            (dotted attribute paths, e.g. ``"leader.threshold"``): (B, N) for an ``"agent"``
            parameter, (B,) for a ``"shared"`` one. Those not given keep the law's value.
    """

    q0: np.ndarray | None = None
    dq0: np.ndarray | None = None
    k: np.ndarray | None = None
    lam: np.ndarray | None = None
    c: np.ndarray | None = None
    desired_params: np.ndarray | None = None
    work_starts: np.ndarray | None = None
    work_ends: np.ndarray | None = None
    law: Mapping[str, np.ndarray] | None = None

    @property
    def n_runs(self) -> int:
        if self.law is not None and not isinstance(self.law, Mapping):
            raise SimulationError(f"variation.law is a {type(self.law).__name__}; expected a "
                                  "mapping of parameter names to per-run values")
        given = [(f, getattr(self, f)) for f in VARIABLE_FIELDS if getattr(self, f) is not None]
        for label, value in given + [(f"law[{n!r}]", v) for n, v in (self.law or {}).items()]:
            if not np.ndim(value):
                raise SimulationError(f"variation.{label} = {value!r} has shape (); expected "
                                      "the runs first")
        sizes = {np.shape(v)[0] for v in [v for _, v in given] + list((self.law or {}).values())}
        if len(sizes) > 1:
            raise SimulationError(f"variation fields have different run counts {sorted(sizes)}")
        if not sizes:
            raise SimulationError("variation: no field is varied")
        return sizes.pop()

    def take(self, index) -> Variation:
        """The runs at ``index`` (a slice or an index array)."""
        law = None if self.law is None else {name: np.asarray(v)[index]
                                             for name, v in self.law.items()}
        return Variation(**{f: None if getattr(self, f) is None else
                            np.asarray(getattr(self, f))[index] for f in VARIABLE_FIELDS},
                         law=law)


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """Saved values (on the coarse grid ``t``) and the outcome of every run.

    Attributes:
        t: (T,) saved instants, shared by all runs.
        q, dq: (B, T, N, n) (None with ``save="metrics"``); effort: (B, T, N).
        error, manipulability: (B, T, N) ||x_i - x_d|| and |det J_i| with
            ``save="metrics"`` (None otherwise). Instants after a run stopped are NaN.
        t_end: (B,) where each run stopped; status: list of Status, one per run.
        num_steps: (B,) accepted + rejected steps of each run.
        timings: compile_s, run_s (whole batch), per_run_s.
        passages: per run, the logged passages through det J = 0 while unwatched (as
            :attr:`armsync.result.Result.passages`; in ``"stack"`` mode the runs share one
            log, so a run may list fewer than it had); passage_counts: (B, N) all of them.
        solver: the solver options run (:func:`armsync.engine.single.solver_record`: with
            ``"auto"``, the method chosen from the first run, and why).
        communication: per run, what crossed the network
            (:class:`armsync.communication.log.CommunicationLog`; ``"vmap"`` mode; None
            where the law does not say).
    """

    t: np.ndarray
    q: np.ndarray | None
    dq: np.ndarray | None
    effort: np.ndarray
    t_end: np.ndarray
    status: list
    num_steps: np.ndarray
    timings: dict
    mode: str
    error: np.ndarray | None = None
    manipulability: np.ndarray | None = None
    passages: list | None = None
    passage_counts: np.ndarray | None = None
    communication: list | None = None
    solver: dict | None = None


def simulate_batch(
    network: Network,
    control: AbstractLaw,
    schedule: Schedule,
    desired,
    t_span: tuple[float, float],
    variation: Variation,
    *,
    q0,
    dq0,
    solver: SolverOptions = SolverOptions(),
    save_dt: float = 0.01,
    mode: str = "vmap",
    save: str = "trajectory",
) -> BatchResult:
    """Simulate B variants of one scenario in one compiled solve.

    ``q0``/``dq0`` are the shared initial conditions, used where ``variation`` does not set
    them. The shared ``schedule`` gives the work intervals unless ``variation`` sets
    ``work_starts``/``work_ends``. Returns states on the ``save_dt`` grid (``save =
    "trajectory"``, B T N (2n + 1) floats) or only the per-agent error, |det J| and effort
    (``save="metrics"``, B T N 3 floats; what :func:`armsync.sweep.chunk_metrics` needs).
    Each run stops by the rule of a single run (:mod:`armsync.engine.status`). Chunk large
    batches (``armsync.sweep.run_sweep`` does).
    """
    if mode not in MODES:
        raise SimulationError(f"mode = {mode!r}: expected one of {', '.join(MODES)}")
    if save not in SAVE_MODES:
        raise SimulationError(f"save = {save!r}: expected one of {', '.join(SAVE_MODES)}")
    t0, t1 = (float(v) for v in t_span)
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise SimulationError(f"t_span = {t_span!r}: expected finite t0 < t1")
    b = variation.n_runs
    n_agents, n_dof = network.n_agents, network.n_dof
    q0b = _per_run(variation.q0, q0, b, (n_agents, n_dof), "q0")
    dq0b = _per_run(variation.dq0, dq0, b, (n_agents, n_dof), "dq0")
    starts, ends = schedule.as_arrays(t0, t1)
    sb = _per_run(variation.work_starts, starts, b, starts.shape, "work_starts")
    eb = _per_run(variation.work_ends, ends, b, ends.shape, "work_ends")
    seg_ends = _segment_ends(sb, eb, t0, t1)
    lawb = _law_per_run(variation, control, b, n_agents)
    pb = _per_run(variation.desired_params, np.asarray(desired.params), b,
                  np.shape(desired.params), "desired_params")
    for r in range(b):
        mid = 0.5 * (t0 + seg_ends[r, 0])
        work0 = float(np.any((sb[r] <= mid) & (mid <= eb[r])))
        law = _with(control, lawb, [jnp.asarray(v[r]) for v in lawb.values()])
        for i, manip in singular_start(network, law, work0, q0b[r], solver, control.jacobian_inverse):
            raise SimulationError(f"run {r + 1}, agent {i + 1} starts singular where the law "
                                  f"uses its J^-1: {measure_name(solver.singular_length)} = "
                                  f"{manip:.3g} <= threshold "
                                  f"{solver.singular_threshold or 0:g}")
    ts = save_times(t0, t1, save_dt)
    stateful = control.state_size(network) > 0
    if stateful and mode == "stack":
        raise SimulationError(f"mode 'stack' runs one law for the whole block-diagonal "
                              f"network; {type(control).__name__} keeps a state of its own "
                              "per run: use mode 'vmap'")
    law_state = None
    if stateful:
        shared = Problem(network=network, control=control, desired=desired,
                         starts=jnp.asarray(sb[0]), ends=jnp.asarray(eb[0]))
        # Each run's own law: its start may depend on a varied parameter (a period).
        law_state = jnp.stack([initial_law_state(eqx.tree_at(
            lambda p: p.control, shared, _with(control, lawb, [jnp.asarray(v[r])
                                                               for v in lawb.values()])),
            t0, q0b[r], dq0b[r]) for r in range(b)])
    v0 = np.asarray(flatten((jnp.asarray(q0b), jnp.asarray(dq0b), jnp.zeros((b, n_agents))),
                            law_state))
    laws = (lawb, pb, sb, eb)
    # One compiled program, one method: "auto" decides from the first run (for "stack",
    # with the size of the stacked state the stiff path would factor).
    first = Problem(network=network,
                    control=_with(control, lawb, [jnp.asarray(v[0]) for v in lawb.values()]),
                    desired=eqx.tree_at(lambda d: d.params, desired, jnp.asarray(pb[0])),
                    starts=jnp.asarray(sb[0]), ends=jnp.asarray(eb[0]))
    solver, choice = resolve_method(solver, first, v0[0], t0, t1, seg_ends[0],
                                    state_size=v0.shape[-1] * (b if mode == "stack" else 1))
    if mode == "vmap":
        out, compile_s, run_s = _solve_vmap(network, control, desired, solver, ts, v0, laws,
                                            seg_ends, save)
    else:
        out, compile_s, run_s = _solve_stacked(network, control, desired, solver, ts, v0, laws,
                                               seg_ends, save)
    ys, v_end, steps, log, times, diag, *events = out
    expressions = getattr(desired, "expressions", None)
    statuses = [status_of(_run_of(diag, r), solver, inverse=control.jacobian_inverse, t1=t1,
                          expressions=expressions) for r in range(b)]
    if mode == "stack":
        statuses = _stacked_statuses(statuses, diag, solver)
    t_end = np.asarray(diag["t"], dtype=float)
    if save == "trajectory":
        q, dq, effort = (np.asarray(a) for a in unflatten(jnp.asarray(ys), n_agents, n_dof))
        series = dict(q=q, dq=dq, effort=effort)
    else:
        err, manip, effort = ys
        series = dict(q=None, dq=None, effort=effort, error=err, manipulability=manip)
    records = [passage_records(log, times, t_end[r], run=r) for r in range(b)]
    communication = None
    if events:
        communication = [_communication(network, _with(control, lawb, [
            jnp.asarray(v[r]) for v in lawb.values()]), r, (t0, t1), t_end[r], sb[r], eb[r],
            v_end[r], events[0], desired) for r in range(b)]
    return BatchResult(t=np.asarray(ts), t_end=t_end, status=statuses, num_steps=steps,
                       mode=mode, passages=records, passage_counts=np.asarray(log.counts),
                       communication=communication, solver=solver_record(solver, choice),
                       timings=dict(compile_s=compile_s, run_s=run_s, per_run_s=run_s / b),
                       **series)


def _communication(network, law, r, t_span, t_end, starts, ends, v_end, events, desired):
    """Run r's :class:`armsync.communication.log.CommunicationLog` (or None)."""
    t0, t1 = t_span
    times, entries, logged = events
    count = int(logged[r])
    keep = np.isfinite(times[r]) & (times[r] <= t_end)
    lo, hi = np.maximum(starts, t0), np.minimum(ends, t_end)
    work = float(np.sum(np.where(np.isfinite(lo) & np.isfinite(hi), np.maximum(hi - lo, 0),
                                 0.0)))
    return law.communication(RunRecord(
        t0=t0, t_end=float(t_end), work_time=work, event_times=times[r][keep][:count],
        event_log=entries[r][keep][:count], events=count,
        final_state=np.asarray(law_state_of(jnp.asarray(v_end), network.n_agents,
                                            network.n_dof)),
        coupling=network.coupling, task_dim=network.arms.task_dim, n_dof=network.n_dof,
        desired=desired, t1=t1))


def _per_run(value, shared, b, shape, name, what="runs first"):
    if value is None:
        return np.broadcast_to(np.asarray(shared, dtype=float), (b, *shape)).copy()
    arr = np.asarray(value, dtype=float)
    if arr.shape != (b, *shape):
        raise SimulationError(f"variation.{name} has shape {arr.shape}; expected "
                              f"{(b, *shape)} ({what})")
    if name not in ("work_starts", "work_ends") and not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise SimulationError(f"variation.{name} has non-finite entries ({arr[bad]} at "
                              f"index {bad}); expected finite numbers")
    return arr


def _resolve(tree, name: str):
    """The attribute of ``tree`` at the dotted path ``name``."""
    return functools.reduce(getattr, name.split("."), tree)


def _with(tree, names, values, is_leaf=None):
    """``tree`` with the attributes at the dotted paths ``names`` set to ``values``."""
    names = tuple(names)
    if not names:
        return tree
    return eqx.tree_at(lambda t: tuple(_resolve(t, n) for n in names), tree, tuple(values),
                       is_leaf=is_leaf)


def _law_per_run(variation, control, b, n_agents):
    """{name: (B, N) or (B,)} for every parameter in the law's VARIABLE, in its order: the
    variation's values (checked) or the law's own, broadcast."""
    law_name, variable = type(control).__name__, dict(type(control).VARIABLE)
    given = {n: (n, getattr(variation, n)) for n in LAW_ALIASES
             if getattr(variation, n) is not None}
    for name, value in (variation.law or {}).items():
        if name in given:
            raise SimulationError(f"variation.{name} and variation.law[{name!r}] both set the "
                                  f"law's {name!r}: give it once")
        given[name] = (f"law[{name!r}]", value)
    for name, (label, _) in given.items():
        if name not in variable:
            raise SimulationError(f"variation.{label}: {law_name} has no variable parameter "
                                  f"{name!r}; its VARIABLE allows "
                                  f"{', '.join(map(repr, variable)) or 'none'}")
    out = {}
    for name, where in variable.items():
        try:
            own = _resolve(control, name)
        except AttributeError as exc:
            raise SimulationError(f"{law_name}.VARIABLE names {name!r}: {exc}") from None
        if where not in ("agent", "shared"):
            raise SimulationError(f"{law_name}.VARIABLE[{name!r}] = {where!r}: expected "
                                  "'agent' or 'shared'")
        shape, what = (((n_agents,), "an 'agent' parameter: runs first, one value per agent")
                       if where == "agent" else ((), "a 'shared' parameter: one value per run"))
        label, value = given.get(name, (name, None))
        out[name] = _per_run(value, own, b, shape, label, what)
    return out


def _segment_ends(starts, ends, t0, t1):
    """(B, J + 1): each run's switching instants strictly inside (t0, t1), then t1; the same
    J for every run."""
    rows = []
    for s, e in zip(starts, ends, strict=True):
        pts = np.unique(np.concatenate([s[np.isfinite(s)], e[np.isfinite(e)]]))
        rows.append(np.append(pts[(pts > t0) & (pts < t1)], t1))
    sizes = {r.size for r in rows}
    if len(sizes) > 1:
        raise SimulationError(
            f"the runs' schedules have different numbers of switching instants in the horizon "
            f"({sorted(s - 1 for s in sizes)}); a batch needs the same number (vary the "
            "intervals, not their count)")
    return np.stack(rows)


def _problems(network, control, desired, laws, singular_length=1.0):
    """One Problem with a leading run axis on every per-run leaf, and its vmap axes."""
    lawb, pb, sb, eb = laws
    # Every VARIABLE parameter is on the run axis, varied or not: one structure (and one
    # compiled program) per law type.
    ctl = _with(control, lawb, [jnp.asarray(v) for v in lawb.values()])
    des = eqx.tree_at(lambda d: d.params, desired, jnp.asarray(pb))
    problem = Problem(network=network, control=ctl, desired=des, starts=jnp.asarray(sb),
                      ends=jnp.asarray(eb), singular_length=float(singular_length))
    axes = jax.tree_util.tree_map(lambda _: None, problem)
    batched = [f"control.{n}" for n in lawb] + ["desired.params", "starts", "ends"]
    axes = _with(axes, batched, (0,) * len(batched), is_leaf=lambda x: x is None)
    return problem, axes


def _run_of(diag: dict, r: int) -> dict:
    return {k: tuple(x[r] for x in v) if isinstance(v, tuple) else v[r]
            for k, v in diag.items()}


def _own_margins(diag: dict, r: int, solver: SolverOptions) -> tuple[float, float]:
    """(speed, singular) margins of run ``r`` of a stacked batch, from its own agents."""
    speed = np.asarray(diag["speed"][r])
    own_speed = -1.0 if not np.all(np.isfinite(speed)) else 1.0 - speed.max() / solver.speed_limit
    th = solver.singular_threshold or 0.0
    if th <= 0:
        return own_speed, 1.0
    watched = np.asarray(diag["watched"][r], dtype=bool)
    margin = np.where(watched, diag["sign"][r] * diag["det"][r] / th - 1.0, 1.0)
    return own_speed, float(np.min(margin))


def _stacked_statuses(statuses, diag, solver):
    """In "stack" mode a stop ends every run of the stacked system: a run whose own margins
    did not reach 0 is ``interrupted``, naming the run that stopped it."""
    causes = [r for r, st in enumerate(statuses)
              if st.code != "ok" and min(_own_margins(diag, r, solver)) <= TIE]
    if statuses[0].code in ("ok", "desired", "stalled", "max_steps", "failed") or not causes:
        return statuses
    first = causes[0]
    out = []
    for r, st in enumerate(statuses):
        if r in causes:
            out.append(st)
        else:
            out.append(Status("interrupted", f"stopped at t = {st.t:.6g} s with its stacked "
                                             f"batch: run {first + 1} {statuses[first].code} "
                                             f"({statuses[first].message}); use mode 'vmap' "
                                             "for runs that go on alone", t=st.t))
    return out


def _solve_vmap(network, control, desired, solver, ts, v0, laws, seg_ends, save):
    problem, axes = _problems(network, control, desired, laws, solver.singular_length)
    solve = compiled_solver(solver.setup(), save, save_window(ts, seg_ends))
    in_axes = (axes, 0, None, 0, None)
    batched = jax.jit(jax.vmap(solve, in_axes=in_axes))
    inputs = (problem, jnp.asarray(v0), jnp.asarray(ts), jnp.asarray(seg_ends), solver.limits())
    start = time.perf_counter()
    axes_key = jax.tree_util.tree_flatten(in_axes, is_leaf=lambda x: x is None)
    compiled, _ = compile_once(batched, *inputs,
                               key=("vmap", solve, tuple(axes_key[0]), axes_key[1]))
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    ts_saved, ys, v_end, stats, log, diag, events = jax.block_until_ready(compiled(*inputs))
    run_s = time.perf_counter() - start
    ys = _mask_unreached(np.asarray(ts_saved), jax.tree_util.tree_map(np.asarray, ys))
    log = jax.tree_util.tree_map(np.asarray, log)
    events = (*(np.asarray(a) for a in events), np.asarray(stats["num_logged_events"]))
    return ((ys, np.asarray(v_end), np.asarray(stats["num_steps"]), log,
             refine_passages(log, network.arms), diagnosis_dict(diag), events), compile_s,
            run_s)


def _solve_stacked(network, control, desired, solver, ts, v0, laws, seg_ends, save):
    """B runs as one network of B N agents (block-diagonal edges)."""
    lawb, pb, sb, eb = laws
    b = pb.shape[0]
    n, d = network.n_agents, network.n_dof
    agent = {name: type(control).VARIABLE[name] == "agent" for name in lawb}
    shared = [(name, v) for name, v in lawb.items() if not agent[name]]
    for name, arr in (*shared, ("desired_params", pb), ("work_starts", sb), ("work_ends", eb)):
        if not np.all(arr == arr[:1]):
            raise SimulationError(f"mode 'stack' needs the same {name} for every run (it is "
                                  "one system with one value of each shared law parameter, "
                                  "one x_d and one schedule); use mode 'vmap'")
    edges = network.coupling
    offsets = (np.arange(b) * n)[:, None]
    coupling = EdgeCoupling.from_edges(np.asarray(edges.senders)[None] + offsets,
                                       np.asarray(edges.receivers)[None] + offsets,
                                       np.tile(np.asarray(edges.weights), b), b * n)
    arms = jax.tree_util.tree_map(
        lambda a: jnp.tile(a, (b,) + (1,) * (a.ndim - 1)) if a.ndim else a, network.arms)
    # The law's per-agent arrays (leading dimension N: gains, the pinned set, ...) for B N
    # agents; scalars stay; then the varied parameters, agents' run after run.
    ctl = jax.tree_util.tree_map(
        lambda a: jnp.tile(a, (b,) + (1,) * (a.ndim - 1))
        if isinstance(a, (jax.Array, np.ndarray)) and a.ndim and a.shape[0] == n else a,
        control)
    ctl = _with(ctl, lawb, [jnp.asarray(v.reshape(-1) if agent[name] else v[0])
                            for name, v in lawb.items()])
    des = eqx.tree_at(lambda dd: dd.params, desired, jnp.asarray(pb[0]))
    problem = Problem(network=Network(arms=arms, coupling=coupling), control=ctl, desired=des,
                      starts=jnp.asarray(sb[0]), ends=jnp.asarray(eb[0]),
                      singular_length=float(solver.singular_length))
    q, dq, effort = unflatten(jnp.asarray(v0), n, d)
    big = flatten((q.reshape(b * n, d), dq.reshape(b * n, d), effort.reshape(b * n)))
    stacked = dataclasses.replace(solver, error_norm="max")
    solve = compiled_solver(stacked.setup(), save, save_window(ts, seg_ends[:1]))
    inputs = (problem, big, jnp.asarray(ts), jnp.asarray(seg_ends[0]), stacked.limits())
    start = time.perf_counter()
    compiled, _ = compile_once(solve, *inputs, key=("single", solve))
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    ts_saved, ys, v_end, stats, log, diag, _ = jax.block_until_ready(compiled(*inputs))
    run_s = time.perf_counter() - start
    ts_b = np.broadcast_to(np.asarray(ts_saved), (b, np.asarray(ts_saved).shape[0]))
    if save == "trajectory":
        qs, dqs, es = unflatten(jnp.asarray(ys), b * n, d)     # (T, B N, d)
        ys = np.asarray(flatten(tuple(jnp.moveaxis(a.reshape(a.shape[0], b, n, *a.shape[2:]),
                                                   1, 0) for a in (qs, dqs, es))))
    else:
        ys = tuple(np.moveaxis(np.asarray(a).reshape(a.shape[0], b, n), 1, 0) for a in ys)
    ys = _mask_unreached(ts_b, ys)
    diag = diagnosis_dict(diag)
    per_run = {}
    for key, value in diag.items():
        if isinstance(value, tuple):    # the margins: one system, shared by its runs
            per_run[key] = tuple(np.full(b, v) for v in value)
        elif value.ndim and value.shape[0] == b * n:
            per_run[key] = value.reshape(b, n, *value.shape[1:])
        else:
            per_run[key] = np.broadcast_to(value, (b, *value.shape))
    # One log for the stacked system: split it by run (agent a of the big system is agent
    # a % N of run a // N).
    log = jax.tree_util.tree_map(np.asarray, log)
    times = refine_passages(log, arms)
    agent, run = log.agent % n, log.agent // n
    split = [eqx.tree_at(lambda p: p.agent, log,
                         np.where((run == r) & (log.agent >= 0), agent, -1)) for r in range(b)]
    by_run = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *split)
    by_run = eqx.tree_at(lambda p: (p.counts, p.seen), by_run,
                         (log.counts.reshape(b, n), log.counts.reshape(b, n).sum(axis=1)))
    times_by_run = np.stack([np.where(run == r, times, np.nan) for r in range(b)])
    steps = np.full(b, int(stats["num_steps"]))
    return (ys, np.asarray(v_end), steps, by_run, times_by_run, per_run), compile_s, run_s


def _mask_unreached(ts_saved, ys):
    """Instants a run did not reach are inf in ``ts_saved``; make their values NaN."""
    reached = np.isfinite(ts_saved)

    def mask(a):
        return np.where(reached.reshape(reached.shape + (1,) * (a.ndim - 2)), a, np.nan)

    return jax.tree_util.tree_map(mask, ys)
