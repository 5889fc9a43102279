"""The compiled solve: a run as a sequence of segments between the schedule's switching
instants, each one ``diffeqsolve`` inside one ``lax.while_loop``.

At the start of each segment the engine fixes what is constant on it (the work flag, which
agents' J^{-1} the law uses, the sign of det J_i) and checks every stop margin and the field
as levels. The segment's solve then stops early at the first downward crossing of a margin
(an event, located by bisection), when the step budget is spent or when the step size
collapses (:class:`armsync.engine.guard.StepGuard`). After a stop one more pass of the loop
evaluates the field at the final state, for the diagnosis. Saved instants are written from
each segment's window of the save grid; no step straddles a switching instant, because no
segment does.
"""

from __future__ import annotations

import collections
import dataclasses
import functools

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.api_util import shaped_abstractify

from armsync._initial_step import initial_step
from armsync.config import ensure_configured
from armsync.engine.closed_loop import (Problem, Segment, desired_derivatives, flat_field,
                                        flat_measures, law_inputs, metric_signals)
from armsync.engine.guard import PassageLog, StepGuard
from armsync.engine.layout import law_state_of
from armsync.engine.options import SOLVERS, Limits, Setup
from armsync.engine.jacobian import closed_loop_linearisation
from armsync.engine.rosenbrock import AbstractRosenbrock, AbstractRosenbrockW
from armsync.engine.progress import meter
from armsync.engine.watch import Margins, margins, stop_value
from armsync.schedules import work_indicator

# Outcomes of the solve loop (``Outcome.code``).
RUNNING, COMPLETED, STOPPED, BAD_FIELD, STALLED, BUDGET, FAILED = range(7)


class Diagnosis(eqx.Module):
    """The state of a run where it ended, per agent, for the status
    (:func:`armsync.engine.status.status_of`)."""

    t: jnp.ndarray
    outcome: jnp.ndarray
    speed: jnp.ndarray        # (N,) max_j |dq_ij|, inf if not finite
    accel: jnp.ndarray        # (N,) max_j |ddq_ij|, inf if not finite
    det: jnp.ndarray          # (N,) signed Jacobian measure
    sign: jnp.ndarray         # (N,) the watch's reference sign
    watched: jnp.ndarray      # (N,) bool
    in_use: jnp.ndarray       # (N,) bool
    margins: Margins
    desired: jnp.ndarray      # (3, m): x_d, x_d', x_d''
    dt: jnp.ndarray           # the step size last asked for
    work: jnp.ndarray


class _Carry(eqx.Module):
    k: jnp.ndarray
    t: jnp.ndarray
    v: jnp.ndarray
    dt: jnp.ndarray
    steps: jnp.ndarray
    accepted: jnp.ndarray
    rejected: jnp.ndarray
    segments: jnp.ndarray
    outcome: jnp.ndarray
    pending: jnp.ndarray
    ts: jnp.ndarray
    ys: object
    log: PassageLog
    diagnosis: Diagnosis
    events: jnp.ndarray          # the law's events so far
    logged: jnp.ndarray          # those kept: all, or those with a non-zero log entry
    event_times: jnp.ndarray     # (setup.event_log,) the first kept ones, inf beyond
    event_log: jnp.ndarray       # (setup.event_log, law.log_size(N)) their entries
    fresh: jnp.ndarray           # True on entering segment k (the law's at_switch is due)


def _nan_is_inf(norm):
    """The error norm, with NaN read as infinitely large.

    A trial step that overflows gives y_error = inf and y1 = inf, and diffrax's PID
    controller scales the error by atol + rtol |y1|: inf / inf = NaN, the next step size is
    NaN, and the solve rejects every later step without moving (diffrax 0.7.2). An infinite
    norm instead shrinks the step by the controller's factormin.
    """

    def finite(x):
        n = norm(x)
        return jnp.where(jnp.isnan(n), jnp.inf, n)

    return finite


def error_norm(name: str):
    """diffrax's norm of the scaled error (``"rms"`` or ``"max"``), NaN read as inf."""
    return _nan_is_inf(optx.max_norm if name == "max" else optx.rms_norm)


def scaled_error(y0, y1, y_error, segment, *, norm):
    """The step's error as the step-size controller scales it (diffrax's PIDController):
    norm(y_error / (atol + rtol max(|y0|, |y1|))); <= 1 passes."""
    limits = segment.limits
    scale = limits.atol + limits.rtol * jnp.maximum(jnp.abs(y0), jnp.abs(y1))
    return norm(y_error / scale)


def _code(value):
    return jnp.asarray(value, jnp.int32)


def _count(value):
    return jnp.asarray(value).astype(jnp.int32)


def _max_abs_rows(rows):
    """(N,) max_j |rows[j]|, inf where any entry is not finite."""
    stacked = jnp.stack(rows)
    return jnp.where(jnp.all(jnp.isfinite(stacked), axis=0), jnp.max(jnp.abs(stacked), axis=0),
                     jnp.inf)


def apply_event(law, inputs, state, renewed, v, network):
    """v after a law's event: its state ``renewed`` and, for a law with jumps
    (:meth:`AbstractLaw.jump`), the joint speeds it sets (an impulse)."""
    v = jax.lax.dynamic_update_slice_in_dim(v, renewed.astype(v.dtype),
                                            v.shape[-1] - state.shape[-1], axis=-1)
    if type(law).JUMPS:
        n, d = network.n_agents, network.n_dof
        for a, row in enumerate(law.jump(inputs, state)):
            v = jax.lax.dynamic_update_slice_in_dim(v, row.astype(v.dtype), (d + a) * n,
                                                    axis=-1)
    return v


@functools.lru_cache(maxsize=32)
def compiled_solver(setup: Setup, save: str = "trajectory", window: int = 1,
                    progress: bool = False):
    """A jitted solve for one configuration (:meth:`SolverOptions.setup`); JAX re-traces
    only on new shapes.

    ``solve(problem, v0, ts, segment_ends, limits)`` integrates from the flat state v0 at
    ts[0] through the segments ending at ``segment_ends`` (the switching instants and t1,
    sorted), with the tolerances and stop limits ``limits`` (:meth:`SolverOptions.limits`);
    ``window`` is the largest number of saved instants one segment holds; ``progress``
    feeds :func:`armsync.engine.progress.progress_bar`. Returns (saved
    instants (T,) with inf where not reached, saved values, v at the end, stats, the
    passage log (:class:`armsync.engine.guard.PassageLog`), diagnosis, (the law's event
    times, their log entries)).
    """
    solver = SOLVERS[setup.method]()
    if isinstance(solver, AbstractRosenbrock):
        solver = dataclasses.replace(solver, linearisation=closed_loop_linearisation)
    if isinstance(solver, AbstractRosenbrockW):
        solver = dataclasses.replace(solver, error_ratio=functools.partial(scaled_error,
                                                            norm=error_norm(setup.error_norm)))
    watch = setup.watch

    def event_value(t, y, args, **kwargs):
        return stop_value(margins(t, y, args, watch=watch))

    # Bisection, not Newton: when several agents cross at once the minimum has kinks that
    # make Newton cycle. It stops when both the bracket and |margin| are below 1e-10, so
    # the stop time is exact to far better than the 1e-3 s comparisons need.
    root_finder = optx.Bisection(rtol=1e-10, atol=1e-10)
    stop_event = diffrax.Event(event_value, root_finder=root_finder, direction=False)

    def law_trigger(t, y, args, **kwargs):
        problem = args.problem
        network = problem.network
        return problem.control.trigger(law_inputs(t, y, problem, args.work),
                                       law_state_of(y, network.n_agents, network.n_dof))

    # A law with a trigger joins the stops as one more margin, -trigger (its up-crossing is
    # a down-crossing here): the solve ends at whichever crosses first, and the loop tells
    # them apart at the end point. One scalar condition, because optimistix's bisection
    # locates one root; diffrax would hand it a tuple for a tuple of conditions.
    def stop_or_trigger(t, y, args, **kwargs):
        return jnp.minimum(event_value(t, y, args), -law_trigger(t, y, args))

    triggered_event = diffrax.Event(stop_or_trigger, root_finder=root_finder,
                                    direction=False)
    term = diffrax.ODETerm(flat_field)
    order = solver.error_order(term)

    def save_fn(t, y, args):
        return metric_signals(t, y, args.problem) if save == "metrics" else y

    def segment_at(problem: Problem, k, t, v, segment_ends, limits: Limits):
        t_next = segment_ends[k]
        work = work_indicator(0.5 * (t + t_next), problem.starts, problem.ends)
        work = jnp.asarray(work, v.dtype)
        state = law_state_of(v, problem.network.n_agents, problem.network.n_dof)
        in_use = problem.control.inverse_in_use(work, problem.network.coupling, state)
        det = flat_measures(problem, v)
        segment = Segment(problem=problem, work=work, in_use=in_use,
                          watched=in_use & watch, sign=jnp.where(det < 0, -1.0, 1.0),
                          limits=limits)
        return segment, det

    def diagnose(segment, t, v, f0, det, desired, margin, dt, outcome):
        network = segment.problem.network
        n, d = network.n_agents, network.n_dof
        rows = [v[(d + a) * n:(d + a + 1) * n] for a in range(d)]
        ddq = [f0[(d + a) * n:(d + a + 1) * n] for a in range(d)]
        speed = _max_abs_rows(rows)
        q_finite = jnp.all(jnp.isfinite(v[:d * n].reshape(d, n)), axis=0)
        return Diagnosis(
            t=t, outcome=outcome, speed=jnp.where(q_finite, speed, jnp.inf),
            accel=_max_abs_rows(ddq), det=det, sign=segment.sign, watched=segment.watched,
            in_use=segment.in_use, margins=margin,
            desired=desired, dt=dt,
            work=segment.work)

    def enter(problem: Problem, k, t, v, segment_ends, log_width):
        """On entering segment k at t: the law's state as :meth:`AbstractLaw.at_switch`
        leaves it and then, for a law with a trigger, any event due at t (a trigger that
        reached 0 exactly where the last segment ended is not a crossing the next solve
        could see). Returns (v, whether an event happened, its log entry)."""
        network = problem.network
        work = jnp.asarray(work_indicator(0.5 * (t + segment_ends[k]), problem.starts,
                                          problem.ends), v.dtype)
        state = law_state_of(v, network.n_agents, network.n_dof)
        none = jnp.zeros((), bool), jnp.zeros((log_width,), v.dtype)
        if not state.shape[-1]:
            return (v, *none)
        law = problem.control
        offset = v.shape[-1] - state.shape[-1]
        state = law.at_switch(law_inputs(t, v, problem, work), state).astype(v.dtype)
        v = jax.lax.dynamic_update_slice_in_dim(v, state, offset, axis=-1)
        if not type(law).TRIGGERED:
            return (v, *none)
        inputs = law_inputs(t, v, problem, work)
        due = law.trigger(inputs, state) >= 0
        renewed = law.on_trigger(inputs, state).astype(v.dtype)
        row = law.log_entry(inputs, state, renewed).astype(v.dtype)
        v = jnp.where(due, apply_event(law, inputs, state, renewed, v, network), v)
        return v, due, row

    def record(c: _Carry, happened, t, row) -> _Carry:
        """Count an event at t; keep its time and log entry when the law has no entries or
        this one says something (an event that sent no message, e.g. a control sample,
        leaves the log to the messages)."""
        keep = happened & ((row.shape[-1] == 0) | jnp.any(row != 0))
        return eqx.tree_at(
            lambda cc: (cc.events, cc.logged, cc.event_times, cc.event_log), c,
            (c.events + happened.astype(jnp.int32), c.logged + keep.astype(jnp.int32),
             jnp.where(keep, c.event_times.at[c.logged].set(t, mode="drop"), c.event_times),
             jnp.where(keep, c.event_log.at[c.logged].set(row, mode="drop"), c.event_log)))

    def solve(problem: Problem, v0, ts, segment_ends, limits: Limits):
        triggered = type(problem.control).TRIGGERED
        # Only a law with a trigger has events to keep.
        log_rows = setup.event_log if triggered else 1
        log_width = problem.control.log_size(problem.network) if triggered else 0
        event = triggered_event if triggered else stop_event
        n_segments = segment_ends.shape[0]
        n_saved = ts.shape[0]
        network = problem.network
        ts_pad = jnp.concatenate([ts, jnp.full((window,), ts[-1])])
        # Shapes only (nothing here is traced into the program): the saved values and the
        # diagnosis.
        def first_values():
            segment, det = segment_at(problem, 0, ts[0], v0, segment_ends, limits)
            desired = jnp.stack(desired_derivatives(problem.desired, ts[0]))
            margin = margins(ts[0], v0, segment, watch=watch, det=det, desired=desired)
            return (save_fn(ts[0], v0, segment),
                    diagnose(segment, ts[0], v0, v0, det, desired, margin,
                             jnp.zeros((), v0.dtype), _code(RUNNING)))

        template, diag_shape = jax.eval_shape(first_values)
        ys0 = jax.tree_util.tree_map(
            lambda s: jnp.full((n_saved + window,) + s.shape, jnp.nan, s.dtype), template)
        diag0 = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), diag_shape)
        norm = error_norm(setup.error_norm)
        int0 = jnp.zeros((), jnp.int32)
        carry0 = _Carry(k=int0, t=ts[0], v=v0, dt=jnp.zeros((), v0.dtype), steps=int0,
                        accepted=int0, rejected=int0, segments=int0, outcome=_code(RUNNING),
                        pending=_code(RUNNING),
                        ts=jnp.full((n_saved + window,), jnp.inf, ts.dtype), ys=ys0,
                        log=PassageLog.empty(network.n_agents, network.n_dof),
                        diagnosis=diag0, events=int0, logged=int0,
                        event_times=jnp.full((log_rows,), jnp.inf, ts.dtype),
                        event_log=jnp.zeros((log_rows, log_width), v0.dtype),
                        fresh=jnp.ones((), bool))

        def body(c: _Carry) -> _Carry:
            t_next = segment_ends[c.k]
            entering = c.fresh & (c.pending == RUNNING) & (c.outcome == RUNNING)
            v_in, due, due_row = enter(problem, c.k, c.t, c.v, segment_ends, log_width)
            due = entering & due
            c = eqx.tree_at(
                lambda cc: cc.v, c, jnp.where(entering, v_in, c.v))
            c = record(c, due, c.t, due_row)
            segment, det = segment_at(problem, c.k, c.t, c.v, segment_ends, limits)
            h0, f0 = initial_step(flat_field, c.t, c.v, segment, order=order, rtol=limits.rtol,
                                  atol=limits.atol, norm=norm, t_end=t_next)
            desired = jnp.stack(desired_derivatives(problem.desired, c.t))
            margin = margins(c.t, c.v, segment, watch=watch, det=det, desired=desired)
            finite = jnp.all(jnp.isfinite(f0))
            level = (stop_value(margin) > 0) & finite
            budget = limits.max_steps - c.steps
            finishing = c.pending != RUNNING
            now = _code(jnp.where(finishing, c.pending,
                                  jnp.where(~finite & (stop_value(margin) > 0), BAD_FIELD,
                                            jnp.where(~level, STOPPED,
                                                      jnp.where(budget <= 0, BUDGET,
                                                                RUNNING)))))
            # A member of a vmapped batch that has ended still passes through here (its
            # carry is not updated): it must not solve anything meanwhile.
            alive = c.outcome == RUNNING
            t_end = jnp.where((now == RUNNING) & alive, t_next, c.t)
            dt0 = jnp.where(c.dt > 0, jnp.minimum(c.dt, t_next - c.t), h0)
            dt0 = jnp.where((c.k == 0) & (limits.dt0 > 0), jnp.minimum(limits.dt0, t_next - c.t),
                            dt0)
            dt0 = jnp.where(dt0 > 0, dt0, 1e-6)

            i0 = jnp.searchsorted(ts, c.t, side="left")
            orig = jax.lax.dynamic_slice(ts_pad, (i0,), (window,))
            win = jnp.clip(orig, c.t, t_end)
            controller = StepGuard(
                controller=diffrax.PIDController(rtol=limits.rtol, atol=limits.atol, norm=norm),
                steps_left=jnp.maximum(budget, 1), dt_min=limits.dt_min,
                log=c.log)
            sol = diffrax.diffeqsolve(
                term, solver, c.t, t_end, dt0, c.v, segment,
                saveat=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=win, fn=save_fn),
                                            diffrax.SubSaveAt(t1=True)],
                                      controller_state=True),
                # The budget is the guard's (a value); diffrax's own loop is unbounded.
                stepsize_controller=controller, event=event, max_steps=None,
                throw=False, progress_meter=meter(progress, c.t, t_end, ts[0], ts[-1]),
                # Plain while loops for the steps too (forward-mode derivatives only), for
                # the same reason as the stage loops in SOLVERS.
                adjoint=diffrax.ForwardMode())
            (ts_win, t_fin), (ys_win, v_fin) = sol.ts, sol.ys
            t_fin, v_fin = t_fin[0], v_fin[0]
            guard = sol.controller_state

            index = i0 + jnp.arange(window)
            valid = (orig >= c.t) & (orig <= t_fin) & (index < n_saved) & jnp.isfinite(ts_win)

            def merge(buffer, new):
                old = jax.lax.dynamic_slice_in_dim(buffer, i0, window)
                mask = valid.reshape((window,) + (1,) * (new.ndim - 1))
                return jax.lax.dynamic_update_slice_in_dim(buffer, jnp.where(mask, new, old),
                                                           i0, 0)

            ts_buf = merge(c.ts, orig)
            ys_buf = jax.tree_util.tree_map(merge, c.ys, ys_win)

            result = sol.result
            last = c.k == n_segments - 1
            event_row = jnp.zeros((log_width,), v0.dtype)
            if triggered:
                law_fired = -law_trigger(t_fin, v_fin, segment) <= event_value(t_fin, v_fin,
                                                                               segment)
                # An event at the end of the horizon (within 1e-9) changes nothing that is
                # integrated: it is not processed (a message due at t1 is not sent), and
                # the solve goes on to t1 itself, so that the last saved instant is there.
                at_end = t_fin >= segment_ends[-1] - 1e-9 * jnp.maximum(1.0, jnp.abs(segment_ends[-1]))
                law_done = (result == diffrax.RESULTS.event_occurred) & law_fired & at_end
                restart = (result == diffrax.RESULTS.event_occurred) & law_fired & ~at_end
                state = law_state_of(v_fin, network.n_agents, network.n_dof)
                inputs = law_inputs(t_fin, v_fin, problem, segment.work)
                renewed = problem.control.on_trigger(inputs, state).astype(v_fin.dtype)
                event_row = problem.control.log_entry(inputs, state, renewed).astype(v0.dtype)
                v_fin = jnp.where(restart, apply_event(problem.control, inputs, state, renewed,
                                                       v_fin, network), v_fin)
            else:
                restart = law_done = jnp.zeros((), bool)
            solved = _code(jnp.where(
                restart | law_done, RUNNING, jnp.where(
                result == diffrax.RESULTS.event_occurred, STOPPED,
                jnp.where(result == diffrax.RESULTS.successful,
                          jnp.where(last, COMPLETED, RUNNING),
                          jnp.where(result == diffrax.RESULTS.max_steps_reached,
                                    jnp.where(t_fin >= t_next,
                                              jnp.where(last, COMPLETED, RUNNING), BUDGET),
                                    jnp.where(result == diffrax.RESULTS.dt_min_reached,
                                              STALLED, FAILED))))))
            # A stop found at this segment's start is final now (its state was evaluated
            # here); one found by the solve is final after the next pass evaluates it.
            decided_here = now != RUNNING
            outcome = _code(jnp.where(decided_here, now, RUNNING))
            pending = _code(jnp.where(decided_here | (solved == RUNNING), RUNNING, solved))
            diag = jax.tree_util.tree_map(
                lambda a, b: jnp.where(decided_here, a, b),
                diagnose(segment, c.t, c.v, f0, det, desired, margin, c.dt, now), c.diagnosis)
            advance = (~decided_here) & (solved == RUNNING) & ~restart & ~law_done
            restarted = (~decided_here) & restart
            kept = record(c, restarted, t_fin, event_row)
            return _Carry(
                k=jnp.where(advance, c.k + 1, c.k), t=jnp.where(decided_here, c.t, t_fin),
                v=jnp.where(decided_here, c.v, v_fin),
                dt=jnp.where(decided_here, c.dt, guard.next_dt),
                steps=c.steps + _count(sol.stats["num_steps"]),
                accepted=c.accepted + _count(sol.stats["num_accepted_steps"]),
                rejected=c.rejected + _count(sol.stats["num_rejected_steps"]),
                segments=c.segments + jnp.where(decided_here, 0, 1), outcome=outcome,
                pending=pending, ts=ts_buf, ys=ys_buf, log=guard.log, diagnosis=diag,
                events=kept.events, logged=kept.logged, event_times=kept.event_times,
                event_log=kept.event_log, fresh=advance)

        final = jax.lax.while_loop(lambda c: c.outcome == RUNNING, body, carry0)
        stats = dict(num_steps=final.steps, num_accepted_steps=final.accepted,
                     num_rejected_steps=final.rejected, num_segments=final.segments,
                     num_law_events=final.events, num_logged_events=final.logged)
        return (final.ts[:n_saved], jax.tree_util.tree_map(lambda a: a[:n_saved], final.ys),
                final.v, stats, final.log, final.diagnosis, (final.event_times, final.event_log))

    return jax.jit(solve)


def save_window(ts: np.ndarray, segment_ends: np.ndarray) -> int:
    """The most saved instants one segment holds (segment_ends: (S,) or (B, S))."""
    ends = np.atleast_2d(segment_ends)
    most = 1
    for row in ends:
        starts = np.concatenate([[ts[0]], row[:-1]])
        lo = np.searchsorted(ts, starts, side="left")
        hi = np.searchsorted(ts, row, side="right")
        most = max(most, int(np.max(hi - lo)))
    return most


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
    ensure_configured()  # the persistent compilation cache, unless configured otherwise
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


def clear_compiled() -> None:
    """Forget the compiled solves kept in this process."""
    _EXECUTABLES.clear()
