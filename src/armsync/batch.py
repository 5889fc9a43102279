"""Many variants of one network in one compiled, vmapped solve.

Every run of a batch shares the network's shape (agents, links, edges) and the number of
switching instants of its schedule; anything else may differ per run: initial conditions,
gains k_i, lambda, c, parameters of the desired trajectory, the work intervals. Each run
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
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync import _jax  # noqa: F401
from armsync.control.pinning import EdgeCoupling, PinningControl
from armsync.errors import SimulationError
from armsync.schedule import Schedule
from armsync.simulate import (
    SAVE_MODES,
    Network,
    SolverOptions,
    _Args,
    _compiled_solver,
    _jacobian_measures,
    _status,
    compile_once,
    save_times,
)

VARIABLE_FIELDS = ("q0", "dq0", "k", "lam", "c", "desired_params", "work_starts",
                   "work_ends")
MODES = ("vmap", "stack")


@dataclasses.dataclass(frozen=True)
class Variation:
    """Per-run values, each with a leading run axis of the same length B (None: shared).

    Attributes:
        q0, dq0: (B, N, n) initial joint angles and speeds.
        k: (B, N) gains (0 for unpinned agents); lam, c: (B,).
        desired_params: (B, P) values of the desired trajectory's named parameters.
        work_starts, work_ends: (B, S) work intervals (as ``Schedule.as_arrays``), the same
            S for every run; the switching instants are their finite entries.
    """

    q0: np.ndarray | None = None
    dq0: np.ndarray | None = None
    k: np.ndarray | None = None
    lam: np.ndarray | None = None
    c: np.ndarray | None = None
    desired_params: np.ndarray | None = None
    work_starts: np.ndarray | None = None
    work_ends: np.ndarray | None = None

    @property
    def n_runs(self) -> int:
        sizes = {np.shape(getattr(self, f))[0] for f in VARIABLE_FIELDS
                 if getattr(self, f) is not None}
        if len(sizes) > 1:
            raise SimulationError(f"variation fields have different run counts {sorted(sizes)}")
        if not sizes:
            raise SimulationError("variation: no field is varied")
        return sizes.pop()

    def take(self, index) -> Variation:
        """The runs at ``index`` (a slice or an index array)."""
        return Variation(**{f: None if getattr(self, f) is None else
                            np.asarray(getattr(self, f))[index] for f in VARIABLE_FIELDS})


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


def simulate_batch(
    network: Network,
    control: PinningControl,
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
    Chunk large batches (``armsync.sweep.run_sweep`` does).
    """
    if mode not in MODES:
        raise SimulationError(f"mode = {mode!r}: expected one of {', '.join(MODES)}")
    if save not in SAVE_MODES:
        raise SimulationError(f"save = {save!r}: expected one of {', '.join(SAVE_MODES)}")
    t0, t1 = (float(v) for v in t_span)
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise SimulationError(f"t_span = {t_span!r}: expected finite t0 < t1")
    b = variation.n_runs
    n_agents = network.n_agents
    n_dof = network.arms.link_lengths.shape[-1]
    q0b = _per_run(variation.q0, q0, b, (n_agents, n_dof), "q0")
    dq0b = _per_run(variation.dq0, dq0, b, (n_agents, n_dof), "dq0")
    starts, ends = schedule.as_arrays(t0, t1)
    sb = _per_run(variation.work_starts, starts, b, starts.shape, "work_starts")
    eb = _per_run(variation.work_ends, ends, b, ends.shape, "work_ends")
    jumps = _jump_times(sb, eb, t0, t1)
    kb = _per_run(variation.k, np.asarray(control.k), b, (n_agents,), "k")
    lamb = _per_run(variation.lam, float(control.lam), b, (), "lam")
    cb = _per_run(variation.c, float(control.c), b, (), "c")
    pb = _per_run(variation.desired_params, np.asarray(desired.params), b,
                  np.shape(desired.params), "desired_params")
    det0 = np.asarray(jax.vmap(lambda q: _jacobian_measures(network.arms, q))(jnp.asarray(q0b)))
    th = solver.singular_threshold
    if th and np.min(np.abs(det0)) <= th:
        r, i = np.unravel_index(int(np.argmin(np.abs(det0))), det0.shape)
        raise SimulationError(f"run {r + 1}, agent {i + 1} starts singular: |det J| = "
                              f"{abs(det0[r, i]):.3g} <= threshold {th:g}")
    det_sign = np.where(det0 < 0, -1.0, 1.0)
    ts = jnp.asarray(save_times(t0, t1, save_dt))
    y0 = (jnp.asarray(q0b), jnp.asarray(dq0b), jnp.zeros((b, n_agents)))

    if mode == "vmap":
        out, compile_s, run_s = _solve_vmap(network, control, desired, solver, ts, y0, kb,
                                            lamb, cb, pb, sb, eb, det_sign, jumps, save)
    else:
        out, compile_s, run_s = _solve_stacked(network, control, desired, solver, ts, y0, kb,
                                               lamb, cb, pb, sb, eb, det_sign, jumps, save)
    t_saved, saved, t_end, code, steps, (q_end, dq_end) = out
    manip_end = np.abs(np.asarray(jax.vmap(lambda q: _jacobian_measures(network.arms, q))(
        jnp.asarray(q_end))))
    statuses = [_status(int(code[r]), float(t_end[r]), manip_end[r], dq_end[r], solver,
                        control.inverse) for r in range(b)]
    if save == "trajectory":
        q, dq, effort = saved
        series = dict(q=q, dq=dq, effort=effort)
    else:
        err, manip, effort = saved
        series = dict(q=None, dq=None, effort=effort, error=err, manipulability=manip)
    return BatchResult(t=np.asarray(ts), t_end=t_end, status=statuses, num_steps=steps,
                       mode=mode, **series,
                       timings=dict(compile_s=compile_s, run_s=run_s, per_run_s=run_s / b))


def _per_run(value, shared, b, shape, name):
    if value is None:
        return np.broadcast_to(np.asarray(shared, dtype=float), (b, *shape)).copy()
    arr = np.asarray(value, dtype=float)
    if arr.shape != (b, *shape):
        raise SimulationError(f"variation.{name} has shape {arr.shape}; expected "
                              f"{(b, *shape)} (runs first)")
    if name not in ("work_starts", "work_ends") and not np.all(np.isfinite(arr)):
        raise SimulationError(f"variation.{name} has non-finite entries")
    return arr


def _jump_times(starts, ends, t0, t1):
    """(B, J) switching instants strictly inside (t0, t1); the same J for every run."""
    rows = []
    for s, e in zip(starts, ends, strict=True):
        pts = np.unique(np.concatenate([s[np.isfinite(s)], e[np.isfinite(e)]]))
        rows.append(pts[(pts > t0) & (pts < t1)])
    sizes = {r.size for r in rows}
    if len(sizes) > 1:
        raise SimulationError(
            f"the runs' schedules have different numbers of switching instants in the horizon "
            f"({sorted(sizes)}); a batch needs the same number (vary the intervals, not their "
            "count)")
    return np.stack(rows) if rows and rows[0].size else None


def _run_args(network, control, desired, kb, lamb, cb, pb, sb, eb, det_sign):
    """One _Args with a leading run axis on every per-run leaf, and its vmap axes."""
    ctl = eqx.tree_at(lambda c: (c.k, c.lam, c.c), control,
                      (jnp.asarray(kb), jnp.asarray(lamb), jnp.asarray(cb)))
    des = eqx.tree_at(lambda d: d.params, desired, jnp.asarray(pb))
    args = _Args(network=network, control=ctl, desired=des, starts=jnp.asarray(sb),
                 ends=jnp.asarray(eb), det_sign=jnp.asarray(det_sign))
    axes = jax.tree_util.tree_map(lambda _: None, args)
    axes = eqx.tree_at(lambda a: (a.control.k, a.control.lam, a.control.c, a.desired.params,
                                  a.starts, a.ends, a.det_sign), axes, (0,) * 7,
                       is_leaf=lambda x: x is None)
    return args, axes


def _solve_vmap(network, control, desired, solver, ts, y0, kb, lamb, cb, pb, sb, eb,
                det_sign, jumps, save):
    args, axes = _run_args(network, control, desired, kb, lamb, cb, pb, sb, eb, det_sign)
    solve = _compiled_solver(solver, jumps is not None, False, save)
    in_axes = (axes, 0, None, None if jumps is None else 0)
    batched = jax.jit(jax.vmap(solve, in_axes=in_axes))
    jump_ts = None if jumps is None else jnp.asarray(jumps)
    start = time.perf_counter()
    axes_key = jax.tree_util.tree_flatten(in_axes, is_leaf=lambda x: x is None)
    compiled, _ = compile_once(batched, args, y0, ts, jump_ts,
                               key=("vmap", solve, tuple(axes_key[0]), axes_key[1]))
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    ts_saved, ys, t_final, y_final, code, stats = jax.block_until_ready(
        compiled(args, y0, ts, jump_ts))
    run_s = time.perf_counter() - start
    ys = tuple(np.asarray(a) for a in ys)
    ts_saved = np.asarray(ts_saved)
    ys = _mask_unreached(ts_saved, ys)
    return ((np.asarray(ts), ys, np.asarray(t_final), np.asarray(code),
             np.asarray(stats["num_steps"]),
             (np.asarray(y_final[0])[:, 0], np.asarray(y_final[1])[:, 0])),
            compile_s, run_s)


def _solve_stacked(network, control, desired, solver, ts, y0, kb, lamb, cb, pb, sb, eb,
                   det_sign, jumps, save):
    """B runs as one network of B N agents (block-diagonal edges)."""
    b = kb.shape[0]
    n = network.n_agents
    for name, arr in (("lam", lamb), ("c", cb), ("desired_params", pb), ("work_starts", sb),
                      ("work_ends", eb)):
        if not np.all(arr == arr[:1]):
            raise SimulationError(f"mode 'stack' needs the same {name} for every run (it is "
                                  "one system with one lambda, c, x_d and schedule); use 'vmap'")
    cp = network.coupling
    offs = (np.arange(b) * n)[:, None]
    coupling = EdgeCoupling.from_edges(np.asarray(cp.senders)[None] + offs,
                                       np.asarray(cp.receivers)[None] + offs,
                                       np.tile(np.asarray(cp.weights), b), b * n)
    arms = jax.tree_util.tree_map(
        lambda a: jnp.tile(a, (b,) + (1,) * (a.ndim - 1)) if a.ndim else a, network.arms)
    big = Network(arms=arms, coupling=coupling)
    ctl = eqx.tree_at(lambda c: (c.k, c.pinned, c.lam, c.c), control,
                      (jnp.asarray(kb.reshape(-1)), jnp.tile(control.pinned, b),
                       jnp.asarray(lamb[0]), jnp.asarray(cb[0])))
    des = eqx.tree_at(lambda d: d.params, desired, jnp.asarray(pb[0]))
    args = _Args(network=big, control=ctl, desired=des, starts=jnp.asarray(sb[0]),
                 ends=jnp.asarray(eb[0]), det_sign=jnp.asarray(det_sign.reshape(-1)))
    q0, dq0, e0 = (a.reshape(b * n, *a.shape[2:]) for a in y0)
    solve = _compiled_solver(dataclasses.replace(solver, error_norm="max"), jumps is not None,
                             False, save)
    jump_ts = None if jumps is None else jnp.asarray(jumps[0])
    start = time.perf_counter()
    compiled, _ = compile_once(solve, args, (q0, dq0, e0), ts, jump_ts,
                               key=("single", solve))
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    ts_saved, ys, t_final, y_final, code, stats = jax.block_until_ready(
        compiled(args, (q0, dq0, e0), ts, jump_ts))
    run_s = time.perf_counter() - start
    # (T, B N, ...) -> (B, T, N, ...)
    ys = tuple(np.moveaxis(np.asarray(a).reshape(a.shape[0], b, n, *a.shape[2:]), 1, 0)
               for a in ys)
    ts_b = np.broadcast_to(np.asarray(ts_saved), (b, ys[0].shape[1]))
    ys = _mask_unreached(ts_b, ys)
    steps = np.full(b, int(stats["num_steps"]))
    q_end = np.asarray(y_final[0]).reshape(b, n, -1)
    dq_end = np.asarray(y_final[1]).reshape(b, n, -1)
    return ((np.asarray(ts), ys, np.full(b, float(t_final)), np.full(b, int(code)), steps,
             (q_end, dq_end)), compile_s, run_s)


def _mask_unreached(ts_saved, ys):
    """diffrax fills instants after a stop with inf; make them NaN."""
    reached = np.isfinite(ts_saved)
    return tuple(np.where(reached.reshape(reached.shape + (1,) * (a.ndim - 2)), a, np.nan)
                 for a in ys)
