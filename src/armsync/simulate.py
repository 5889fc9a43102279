"""The closed loop of a network of arms under pinning control, integrated with diffrax.

State per agent: joint angles q_i, joint velocities dq_i and the control effort
E_i = int |u_i|^2 dt (integrated with the state so that the effort metric is exact across
switches rather than a quadrature of saved samples).

    M_i(q_i) ddq_i = coupling_i + u_i - C_i(q_i, dq_i) dq_i          eqs. (7)-(9)

Known switching instants of the schedule are the step-size controller's jump times, so no
step ever straddles a work/rest boundary. The run stops early, keeping what it computed, if
an agent's Jacobian becomes singular (``|det J_i|``, or sqrt(det J_i J_i^T) for a redundant
arm, falls to the threshold; located by root finding on the solver's interpolant), if the
state becomes non-finite or a joint speed exceeds the blow-up limit, or if the step budget
is spent.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import time
from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.api_util import shaped_abstractify

from armsync import _jax  # noqa: F401
from armsync._fastmath import (det_rows, gram_rows, materialize, matvec_rows, solve_rows,
                               unit_like)
from armsync._initial_step import initial_step
from armsync.control.pinning import EdgeCoupling, PinningControl
from armsync.errors import SimulationError
from armsync.result import Result, Status
from armsync.schedule import Schedule, work_indicator

# The explicit solvers run their stages in a plain lax.while_loop rather than diffrax's
# default checkpointed one, which exists for reverse-mode gradients through the solve: it
# traces and lowers 0.2-0.4 s faster for the paper's case and its step is no slower.
# Forward mode (jax.jvp / jacfwd in a few gains, tests/test_forward_mode.py) still works;
# reverse mode would need the checkpointed loops back.
SOLVERS: dict[str, Callable[[], diffrax.AbstractSolver]] = {
    "tsit5": functools.partial(diffrax.Tsit5, scan_kind="lax"),
    "dopri5": functools.partial(diffrax.Dopri5, scan_kind="lax"),
    "dopri8": functools.partial(diffrax.Dopri8, scan_kind="lax"),
    "kvaerno5": diffrax.Kvaerno5,
}


# "trajectory": states and signals on the save grid; "metrics": only what the metrics need
# (per-agent error, |det J|, effort on the save grid), 3 floats per agent and instant.
SAVE_MODES = ("trajectory", "metrics")

# "rms": diffrax's default RMS norm of the scaled error; "max": the largest component, for
# systems that stack independent runs (an RMS would average one run's error away).
ERROR_NORMS = ("rms", "max")


@dataclasses.dataclass(frozen=True, kw_only=True)
class SolverOptions:
    """How to integrate.

    Attributes:
        method: one of ``SOLVERS``. Dopri8 is the default: on the paper's six cases (exact
            and damped inverse) it reached 1e-6 m against a Dopri8 1e-13 reference at the
            lowest cost of the candidates measured (Tsit5 and Dopri8 at rtol 1e-9..1e-11);
            see docs/solvers.md.
        rtol, atol: local error tolerances of the adaptive controller. With the defaults the
            worst task-space error over those cases was 1.6e-7 m (the sensitive
            ``paper-fig5`` damped run); looser settings gave up to 1.4e-4 m there.
        dt0: first step [s] (None: Hairer's starting-step estimate, two evaluations of the
            field; see :mod:`armsync._initial_step`).
        max_steps: step budget; when spent the run stops with status ``max_steps``.
        singular_threshold: stop with status ``singular`` when an agent's |det J| (in m^n;
            sqrt(det J J^T) for redundant arms) falls to this. None disables the watch.
        speed_limit: stop with status ``diverged`` when a joint speed exceeds this [rad/s].
        error_norm: ``"rms"`` (default) or ``"max"`` norm of the step's scaled error.
    """

    method: str = "dopri8"
    rtol: float = 1e-11
    atol: float = 1e-13
    dt0: float | None = None
    max_steps: int = 2_000_000
    singular_threshold: float | None = 1e-3
    speed_limit: float = 1e4
    error_norm: str = "rms"

    def __post_init__(self):
        if self.error_norm not in ERROR_NORMS:
            raise SimulationError(f"solver.error_norm = {self.error_norm!r}: expected one of "
                                  f"{', '.join(ERROR_NORMS)}")
        if self.method not in SOLVERS:
            raise SimulationError(
                f"solver.method = {self.method!r}: expected one of {', '.join(SOLVERS)}"
            )
        for name in ("rtol", "atol", "speed_limit"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise SimulationError(f"solver.{name} = {v!r}: expected a number > 0")
        if self.dt0 is not None and not (np.isfinite(self.dt0) and self.dt0 > 0):
            raise SimulationError(f"solver.dt0 = {self.dt0!r}: expected a number > 0")
        if not (isinstance(self.max_steps, int) and self.max_steps > 0):
            raise SimulationError(
                f"solver.max_steps = {self.max_steps!r}: expected a positive integer"
            )
        th = self.singular_threshold
        if th is not None and not (np.isfinite(th) and th >= 0):
            raise SimulationError(
                f"solver.singular_threshold = {th!r}: expected a number >= 0 (0 or None: off)"
            )


class Network(eqx.Module):
    """N arms (one stacked pytree, leading agent axis) and the digraph that couples them."""

    arms: eqx.Module
    coupling: EdgeCoupling

    @property
    def n_agents(self) -> int:
        return self.coupling.n_agents


class _Args(eqx.Module):
    network: Network
    control: PinningControl
    desired: eqx.Module
    starts: jnp.ndarray
    ends: jnp.ndarray
    det_sign: jnp.ndarray  # (N,) sign of det J_i at t0: the watch sees a sign change too


def _jacobian_measure(jac):
    """det J (signed) for a square J; sqrt(det J J^T) for a redundant arm; J as rows."""
    m, n = len(jac), len(jac[0])
    if m == n:
        return det_rows(jac)
    return jnp.sqrt(jnp.abs(det_rows(gram_rows(jac))))


def _jacobian_measures(arms, q):
    """(N,) measure of every agent at joint angles ``q`` of shape (N, n), without the
    dynamics."""
    return _jacobian_measure(arms.kinematics_rows([q[..., a] for a in range(q.shape[-1])])[1])


def _desired_state(desired, t):
    return jax.jvp(desired.position, (t,), (jnp.ones_like(t),))


def _closed_loop_rows(t, q, dq, args: _Args, work=None, unit=None):
    """The closed loop on rows: ``q`` and ``dq`` are lists of n arrays of shape (N,), one per
    joint. Returns (ddq as a list of n arrays, the effort rate |u_i|^2, the signals)."""
    n = len(q)
    x, jac, mass, cdq = args.network.arms.dynamics_rows(q, dq, unit=unit)
    dx = matvec_rows(jac, dq)
    xd, dxd = _desired_state(args.desired, t)
    if unit is not None:
        # Else XLA recomputes x_d(t) (libm sin/cos) for every element of the kernels that
        # read it: 1 ms of the 1.2 ms right-hand side inside the solver at N = 10,000.
        xd, dxd = materialize(xd, unit), materialize(dxd, unit)
    if work is None:
        work = work_indicator(t, args.starts, args.ends)
    tau_c, u, s = args.control.torques(work, x, dx, jac, xd, dxd, args.network.coupling,
                                       unit=unit)
    ddq = solve_rows(mass, [tau_c[j] + u[j] - cdq[j] for j in range(n)])
    effort = sum(uj**2 for uj in u)
    signals = dict(x=x, dx=dx, xd=xd, u=u, coupling=tau_c, s=s,
                   manip=jnp.abs(_jacobian_measure(jac)), work=work)
    return ddq, effort, signals


def closed_loop(t, y, args: _Args, work=None):
    """Right-hand side of the closed loop, and the signals at (t, y).

    ``y`` is (q, dq, effort) with q and dq of shape (N, n). ``work`` overrides the schedule
    (used by independent reference integrations that set the mode per interval). Returns
    (dy, signals) with signals a dict of per-agent arrays.
    """
    q, dq, _ = y
    n = q.shape[-1]
    ddq, effort, sig = _closed_loop_rows(t, [q[..., a] for a in range(n)],
                                         [dq[..., a] for a in range(n)], args, work=work)
    signals = {k: jnp.stack(v, axis=-1) if isinstance(v, list) else v for k, v in sig.items()}
    return (dq, jnp.stack(ddq, axis=-1), effort), signals


def vector_field(t, y, args):
    return closed_loop(t, y, args)[0]


# The solver's state is one flat vector, joint-major: [q_1 of every agent, ..., q_n, dq_1,
# ..., dq_n, effort]. Each joint of all agents is then one contiguous slice, which the
# right-hand side reads as a row without any gather or transpose.
def _flatten(y) -> jnp.ndarray:
    """(q, dq, effort), q and dq of shape (..., N, n) -> one vector per leading index."""
    q, dq, effort = y
    lead = q.shape[:-2]
    return jnp.concatenate([jnp.swapaxes(q, -1, -2).reshape(*lead, -1),
                            jnp.swapaxes(dq, -1, -2).reshape(*lead, -1), effort], axis=-1)


def _unflatten(v: jnp.ndarray, n_agents: int, n_dof: int):
    """The inverse of :func:`_flatten`, along the last axis (leading axes kept)."""
    m = n_agents * n_dof
    lead = v.shape[:-1]
    return (jnp.swapaxes(v[..., :m].reshape(*lead, n_dof, n_agents), -1, -2),
            jnp.swapaxes(v[..., m:2 * m].reshape(*lead, n_dof, n_agents), -1, -2),
            v[..., 2 * m:])


def _state_rows(v: jnp.ndarray, n_agents: int, n_dof: int):
    """(q rows, dq rows, effort) of the flat state: slices, no copies."""
    def row(k):
        return v[..., k * n_agents:(k + 1) * n_agents]
    return ([row(a) for a in range(n_dof)], [row(n_dof + a) for a in range(n_dof)],
            row(2 * n_dof))


def _flat_field(t, v, args):
    """The vector field on the flat state: diffrax's per-step work (stage sums, error norm,
    interpolation) then runs on one array instead of three, about half the step cost.
    sin/cos and s are computed once per evaluation (:func:`armsync._fastmath.materialize`)."""
    n, d = args.network.arms.link_lengths.shape
    q, dq, _ = _state_rows(v, n, d)
    unit = unit_like(t)
    ddq, effort, _ = _closed_loop_rows(t, q, dq, args, unit=unit)
    # Written row by row into the output (in place) rather than concatenated: XLA fuses a
    # concatenation with the computation of its operands into one kernel that computes
    # element by element behind a branch on the output index, unvectorised.
    rows = (*dq, *ddq, effort)
    out = jnp.zeros(v.shape, v.dtype)
    for k, row in enumerate(rows):
        out = jax.lax.dynamic_update_slice_in_dim(out, row, k * n, axis=-1)
    return out


def metric_signals(t, y, args: _Args):
    """(||x_i - x_d||, |det J_i|, E_i) of every agent at (t, flat y): what
    :func:`armsync.metrics.compute_metrics` reads, without the torques and joint states."""
    q, _, effort = _state_rows(y, *args.network.arms.link_lengths.shape)
    x, jac = args.network.arms.kinematics_rows(q)
    xd = args.desired.position(t)
    err = jnp.sqrt(sum((x[i] - xd[i]) ** 2 for i in range(len(x))))
    return err, jnp.abs(_jacobian_measure(jac)), effort


def _nan_is_inf(norm):
    """The error norm, with NaN read as infinitely large.

    A trial step that overflows gives y_error = inf and y1 = inf, and diffrax's PID
    controller scales the error by atol + rtol |y1|: inf / inf = NaN, the next step size is
    NaN, and the solve rejects every later step without moving (diffrax 0.7.2). An infinite
    norm instead shrinks the step by the controller's factormin. This happens at t0 when
    dt0 is None: diffrax then starts with 0.01 s, because its initial-step estimate is
    skipped for the wrapped terms it integrates, and 0.01 s overflows a stiff closed loop
    (benchmarks/B2, a random start with 8e5 rad/s^2 at t0: 2,000,000 rejected steps).
    """

    def finite(x):
        n = norm(x)
        return jnp.where(jnp.isnan(n), jnp.inf, n)

    return finite


@functools.lru_cache(maxsize=32)
def _compiled_solver(options: SolverOptions, has_jumps: bool, progress: bool,
                     save: str = "trajectory"):
    """A jitted solve for one solver configuration; JAX re-traces only on new shapes.

    Returns (saved instants, saved values, t_final, (q, dq, effort) at t_final with a leading
    axis of 1, result code, stats); the saved values are the state (q, dq, effort) or, with
    ``save="metrics"``, the tuple of :func:`metric_signals`."""
    solver = SOLVERS[options.method]()
    threshold = options.singular_threshold or 0.0

    def margin(t, y, args, **kwargs):
        """> 0 while the run may go on. Both parts are continuous in t, so the crossing is
        located by bisection on the step's interpolant, whichever agent or cause it is."""
        n_agents, n_dof = args.network.arms.link_lengths.shape
        m = n_agents * n_dof
        q_rows = _state_rows(y, n_agents, n_dof)[0]
        speed = 1.0 - jnp.max(jnp.abs(y[m:2 * m])) / options.speed_limit
        speed = jnp.where(jnp.all(jnp.isfinite(y[:2 * m])), speed, -1.0)
        if threshold <= 0:
            return speed
        # Signed det J: an arm that passes straight through a singular configuration within
        # one step changes its sign, so the crossing cannot hide between two step ends.
        det = _jacobian_measure(args.network.arms.kinematics_rows(q_rows)[1]) * args.det_sign
        return jnp.minimum(speed, jnp.min(det) / threshold - 1.0)

    # Bisection, not Newton: when several agents cross at once the minimum has kinks that
    # make Newton cycle. It stops when both the bracket and |margin| are below 1e-10, so
    # the stop time is exact to far better than the 1e-3 s comparisons need.
    event = diffrax.Event(margin, root_finder=optx.Bisection(rtol=1e-10, atol=1e-10))
    meter = diffrax.TqdmProgressMeter(refresh_steps=200) if progress else diffrax.NoProgressMeter()

    def on_grid(ts):
        if save == "metrics":
            return diffrax.SubSaveAt(ts=ts, fn=metric_signals)
        return diffrax.SubSaveAt(ts=ts)

    def solve(args: _Args, y0, ts, jump_ts):
        norm = _nan_is_inf(optx.max_norm if options.error_norm == "max" else optx.rms_norm)
        controller = diffrax.PIDController(rtol=options.rtol, atol=options.atol, norm=norm)
        if has_jumps:
            controller = diffrax.ClipStepSizeController(controller, jump_ts=jump_ts)
        shape = args.network.arms.link_lengths.shape
        term = diffrax.ODETerm(_flat_field)
        v0 = _flatten(y0)
        dt0 = options.dt0
        if dt0 is None:
            dt0 = initial_step(_flat_field, ts[0], v0, args, order=solver.error_order(term),
                               rtol=options.rtol, atol=options.atol, norm=norm,
                               t_end=ts[-1])
        sol = diffrax.diffeqsolve(
            term,
            solver,
            ts[0],
            ts[-1],
            dt0,
            v0,
            args,
            saveat=diffrax.SaveAt(subs=[on_grid(ts), diffrax.SubSaveAt(t1=True)]),
            stepsize_controller=controller,
            event=event,
            max_steps=options.max_steps,
            throw=False,
            progress_meter=meter,
            # Plain while loops for the steps too (forward-mode derivatives only), for the
            # same reason as the stage loops in SOLVERS.
            adjoint=diffrax.ForwardMode(),
        )
        (ts_saved, t_final), (ys_saved, y_final) = sol.ts, sol.ys
        if save == "trajectory":
            ys_saved = _unflatten(ys_saved, *shape)
        return (ts_saved, ys_saved, t_final[0],
                _unflatten(y_final, *shape), sol.result._value, sol.stats)

    return jax.jit(solve)


# Compiled solves kept in this process, most recently used last. A second simulate() of the
# same configuration and shapes (a gain loop, a sweep worker's next chunk) then skips tracing
# and lowering (1.2-1.5 s for the paper's case), which the persistent cache cannot skip.
_EXECUTABLES: collections.OrderedDict = collections.OrderedDict()
_MAX_EXECUTABLES = 16


def compile_once(fn, *args, key=()):
    """``fn.lower(*args).compile()``, reused for later calls with the same ``key`` and the
    same argument structure (pytree, static fields), shapes, dtypes and weak types.

    Returns (compiled, reused). A structure with unhashable static data is compiled anew
    each time."""
    leaves, treedef = jax.tree_util.tree_flatten(args)
    signature = (key, treedef, tuple(shaped_abstractify(x) for x in leaves))
    try:
        compiled = _EXECUTABLES.get(signature)
    except TypeError:
        return fn.lower(*args).compile(), False
    if compiled is not None:
        _EXECUTABLES.move_to_end(signature)
        return compiled, True
    compiled = fn.lower(*args).compile()
    _EXECUTABLES[signature] = compiled
    while len(_EXECUTABLES) > _MAX_EXECUTABLES:
        _EXECUTABLES.popitem(last=False)
    return compiled, False


@functools.lru_cache(maxsize=8)
def _compiled_signals():
    def signals(args: _Args, ts, ys):
        return jax.vmap(lambda t, y: closed_loop(t, y, args)[1])(ts, ys)

    return jax.jit(signals)


def save_times(t0: float, t1: float, dt: float) -> np.ndarray:
    """t0, t0 + dt, ..., t1 (t1 always included; the grid is not shifted by round-off)."""
    n = int(np.floor((t1 - t0) / dt + 1e-9))
    ts = t0 + dt * np.arange(n + 1)
    if t1 - ts[-1] > 1e-9 * max(1.0, abs(t1)):
        ts = np.append(ts, t1)
    else:
        ts[-1] = t1
    return ts


def simulate(
    network: Network,
    control: PinningControl,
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
        schedule: work/rest schedule; its switching instants are jump times.
        desired: a :class:`armsync.desired.Trajectory` (x_d in the task space).
        t_span: (t0, t1) [s].
        q0, dq0: (N, n) initial joint angles [rad] and speeds [rad/s].
        solver: integration options.
        save_dt: interval of the saved time series [s]; switching instants are not added.
        save: ``"trajectory"`` (states, positions, torques) or ``"metrics"``: only the
            per-agent error, |det J| and effort on the save grid, 3 floats per agent and
            instant instead of about 15, for networks too large to keep their trajectory.
            :func:`armsync.metrics.compute_metrics` gives the same figures from either.
        progress: show a progress bar.
        metadata: carried into the result (scenario name, source...).

    A run that hits a singular Jacobian, diverges or spends its step budget is not an
    exception: the result's ``status`` says when, which agent and why, and its arrays hold
    everything up to then.
    """
    t0, t1 = (float(v) for v in t_span)
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise SimulationError(f"t_span = {t_span!r}: expected finite t0 < t1")
    if not (np.isfinite(save_dt) and save_dt > 0):
        raise SimulationError(f"save_dt = {save_dt!r}: expected a number > 0")
    if save not in SAVE_MODES:
        raise SimulationError(f"save = {save!r}: expected one of {', '.join(SAVE_MODES)}")
    n_agents = network.n_agents
    n_dof = network.arms.link_lengths.shape[-1]
    q0 = np.asarray(q0, dtype=float)
    dq0 = np.asarray(dq0, dtype=float)
    for name, v in (("q0", q0), ("dq0", dq0)):
        if v.shape != (n_agents, n_dof):
            raise SimulationError(f"{name} has shape {v.shape}; expected ({n_agents}, {n_dof})")
        if not np.all(np.isfinite(v)):
            raise SimulationError(f"{name} has non-finite entries")

    starts, ends = schedule.as_arrays(t0, t1)
    jumps = np.asarray(schedule.switch_times(t0, t1), dtype=float)
    y0 = (jnp.asarray(q0), jnp.asarray(dq0), jnp.zeros(n_agents))
    ts = jnp.asarray(save_times(t0, t1, save_dt))
    det0 = np.asarray(_jacobian_measures(network.arms, y0[0]))
    args = _Args(network=network, control=control, desired=desired, starts=starts, ends=ends,
                 det_sign=jnp.asarray(np.where(det0 < 0, -1.0, 1.0)))
    manip0 = np.abs(det0)
    th = solver.singular_threshold
    if th and np.min(manip0) <= th:
        i = int(np.argmin(manip0))
        raise SimulationError(
            f"agents[{i + 1}] starts singular: |det J| = {manip0[i]:.3g} <= threshold {th:g}; "
            "choose another initial configuration"
        )

    solve = _compiled_solver(solver, jumps.size > 0, progress, save)
    jump_ts = jnp.asarray(jumps) if jumps.size else None
    start = time.perf_counter()
    compiled, reused = compile_once(solve, args, y0, ts, jump_ts, key=("single", solve))
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    out = compiled(args, y0, ts, jump_ts)
    ts_saved, ys_saved, t_final, y_final, code, stats = jax.block_until_ready(out)
    run_s = time.perf_counter() - start

    # Saved instants the solve did not reach are filled with inf by diffrax; keep the rest,
    # plus the state where it stopped when that is not a saved instant (an early stop).
    t_end = float(t_final)
    ts_saved = np.asarray(ts_saved)
    keep = np.flatnonzero(np.isfinite(ts_saved) & (ts_saved <= t_end))
    t_out = ts_saved[keep]
    y_out = jax.tree_util.tree_map(lambda a: np.asarray(a)[keep], ys_saved)
    if t_out.size == 0 or t_out[-1] < t_end:
        t_out = np.append(t_out, t_end)
        last = y_final  # leading axis of 1
        if save == "metrics":
            last = tuple(np.asarray(v)[None] for v in _compiled_metric_signals()(
                args, t_final, _flatten([a[0] for a in y_final])))
        y_out = jax.tree_util.tree_map(lambda a, b: np.concatenate([a, np.asarray(b)]),
                                       y_out, last)

    start = time.perf_counter()
    if save == "trajectory":
        sig = jax.device_get(_compiled_signals()(args, jnp.asarray(t_out), y_out))
        manip, effort = np.asarray(sig["manip"]), y_out[2]
        work = np.asarray(sig["work"]).astype(bool)
        series = dict(q=y_out[0], dq=y_out[1], x=np.asarray(sig["x"]),
                      xd=np.asarray(sig["xd"]), u=np.asarray(sig["u"]),
                      coupling=np.asarray(sig["coupling"]))
        dq_end = np.asarray(y_out[1])[-1]
    else:
        err, manip, effort = y_out
        work = np.asarray(_compiled_work()(jnp.asarray(t_out), args.starts, args.ends)) > 0.5
        series = dict(tracking_error=err)
        dq_end = np.asarray(y_final[1])[0]
    signals_s = time.perf_counter() - start
    status = _status(int(code), t_end, manip[-1], dq_end, solver, control.inverse)
    stats = {k: int(np.asarray(v)) for k, v in stats.items() if np.asarray(v).ndim == 0}
    timings = dict(compile_s=compile_s, run_s=run_s, signals_s=signals_s,
                   compile_reused=reused)
    return Result(
        t=t_out,
        effort=effort,
        manipulability=manip,
        work=work,
        status=status,
        t_span=(t0, t1),
        work_fraction=float(schedule.work_fraction(t0, t1)),
        solver=dataclasses.asdict(solver),
        stats=stats,
        timings=timings,
        metadata=dict(metadata or {}, save=save),
        **series,
    )


@functools.lru_cache(maxsize=8)
def _compiled_metric_signals():
    return jax.jit(lambda args, t, y: metric_signals(t, y, args))


@functools.lru_cache(maxsize=8)
def _compiled_work():
    return jax.jit(jax.vmap(work_indicator, in_axes=(0, None, None)))


def status_from_code(code: int, t_end: float, q_end, dq_end, arms,
                     options: SolverOptions, inverse: str) -> Status:
    """How a run ended, from diffrax's result code and the state where it stopped."""
    manip = np.abs(np.asarray(_jacobian_measures(arms, jnp.asarray(q_end))))
    return _status(code, t_end, manip, np.asarray(dq_end), options, inverse)


def _status(code, t_end, manip, dq, options: SolverOptions, inverse: str) -> Status:
    """``manip`` (N,) |det J| and ``dq`` (N, n) at the stop."""
    speed = np.where(np.isfinite(dq).all(axis=-1), np.abs(dq).max(axis=-1), np.inf)

    def diverged() -> Status:
        agent = int(np.argmax(speed))
        return Status(
            "diverged",
            f"agent {agent + 1}: joint speed left the finite range or reached "
            f"{options.speed_limit:g} rad/s at t = {t_end:.6g} s",
            t=t_end,
            agent=agent + 1,
        )

    if code == diffrax.RESULTS.successful._value:
        return Status("ok", "completed", t=t_end)
    th = options.singular_threshold
    if code == diffrax.RESULTS.event_occurred._value:
        manip_margin = manip / th - 1.0 if th else np.full_like(manip, np.inf)
        if np.min(1.0 - speed / options.speed_limit) <= np.min(manip_margin):
            return diverged()
        agent = int(np.argmin(manip))
        hint = ("(exact inverse); try the damped inverse" if inverse == "exact"
                else f"({inverse} inverse)")
        return Status(
            "singular",
            f"agent {agent + 1}: |det J| fell to the threshold {th:g} at t = {t_end:.6g} s "
            + hint,
            t=t_end,
            agent=agent + 1,
        )
    agent = int(np.argmin(manip))
    if code == diffrax.RESULTS.max_steps_reached._value:
        return Status(
            "max_steps",
            f"step budget of {options.max_steps} steps spent at t = {t_end:.6g} s "
            f"(agent {agent + 1} has the smallest |det J| = {manip[agent]:.3g})",
            t=t_end,
            agent=agent + 1,
        )
    if np.max(speed) >= options.speed_limit:
        # e.g. the state became non-finite inside a step and the event's bisection could
        # not converge on the jump: still a divergence, not a solver fault.
        return diverged()
    messages = diffrax.RESULTS._index_to_message
    message = messages[code].split("\n")[0] if 0 <= code < len(messages) else f"code {code}"
    return Status(
        "failed",
        f"solver stopped at t = {t_end:.6g} s: {message} (agent {agent + 1} has the smallest "
        f"|det J| = {manip[agent]:.3g})",
        t=t_end,
        agent=agent + 1,
    )
