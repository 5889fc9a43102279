"""Where a vmapped batch's step goes: the same B2 solve with and without the event and the
SaveAt grid (an ad-hoc copy of armsync's solve, for profiling only).

    python benchmarks/b2_vmap_overhead.py --runs 64

Prints run time per member-step for: the singular/speed event located by bisection (what
armsync uses), the event stopping at the step end (no root finding), no event; each with
the saved grid (1001 instants) or only the final state.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import armsync  # noqa: F401,E402  (sets EQX_ON_ERROR before equinox is imported)
import diffrax  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402
from b1_single_run import case  # noqa: E402

import equinox as eqx  # noqa: E402

from armsync.engine import Problem, jacobian_measures  # noqa: E402
from armsync.engine.closed_loop import Segment, flat_field  # noqa: E402
from armsync.engine.layout import flatten, unflatten  # noqa: E402
from armsync.engine.solve import error_norm  # noqa: E402
from armsync.scenario import build_control, build_network  # noqa: E402
from armsync.sweep import parse_vary, plan_sweep  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=64)
    p.add_argument("--rtol", type=float, default=1e-9)
    opts = p.parse_args()
    b = opts.runs
    sc = case("paper-continuous-all-pinned")
    plan = plan_sweep(sc, [parse_vary("agents.q0=uniform(-3.141592653589793, "
                                      "3.141592653589793)")], runs=b, seed=0)
    q0 = jnp.asarray(plan.variation.q0)
    net, ctl = build_network(sc), build_control(sc)
    n, d = q0.shape[1:]
    st, en = sc.schedule.as_arrays(*sc.t_span)
    det0 = np.asarray(jax.vmap(lambda q: jacobian_measures(net.arms, q))(q0))
    # One always-on segment per member (law (28)); only its reference signs differ.
    segment = Segment(problem=Problem(network=net, control=ctl, desired=sc.desired, starts=st,
                                      ends=en),
                      work=jnp.ones(()), in_use=jnp.ones(n, bool),
                      watched=jnp.full(n, bool(sc.solver.singular_threshold)),
                      sign=jnp.asarray(np.where(det0 < 0, -1.0, 1.0)))
    run_args = segment
    axes = eqx.tree_at(lambda s: s.sign, jax.tree_util.tree_map(lambda _: None, segment), 0,
                       is_leaf=lambda x: x is None)
    y0 = jax.vmap(flatten)((q0, jnp.zeros_like(q0), jnp.zeros((b, n))))
    ts = jnp.linspace(*sc.t_span, 1001)

    threshold = sc.solver.singular_threshold  # None for the damped inverse: speed watch only

    def margin(t, y, args, **kw):  # the speed and singular parts of armsync's (watch.py)
        q, dq, _ = unflatten(y, n, d)
        speed = 1.0 - jnp.max(jnp.abs(dq)) / sc.solver.speed_limit
        if not threshold:
            return speed
        det = jacobian_measures(args.problem.network.arms, q) * args.sign
        return jnp.minimum(speed, jnp.min(det) / threshold - 1.0)

    events = dict(bisect=diffrax.Event(margin, root_finder=optx.Bisection(rtol=1e-10,
                                                                          atol=1e-10)),
                  step_end=diffrax.Event(margin), none=None)
    saves = dict(grid=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts),
                                           diffrax.SubSaveAt(t1=True)]),
                 final=diffrax.SaveAt(t1=True))
    print(f"# {b} runs of {sc.name} (all pinned, damped), Dopri8 rtol {opts.rtol:g}")
    for ev_name, event in events.items():
        for save_name, saveat in saves.items():
            def solve(a, y, event=event, saveat=saveat):
                ctrl = diffrax.PIDController(rtol=opts.rtol, atol=opts.rtol * 1e-2,
                                             norm=error_norm("rms"))
                sol = diffrax.diffeqsolve(diffrax.ODETerm(flat_field), diffrax.Dopri8(),
                                          *sc.t_span, None, y, a, saveat=saveat,
                                          stepsize_controller=ctrl, event=event,
                                          max_steps=100_000, throw=False)
                return sol.stats["num_steps"]

            f = jax.jit(jax.vmap(solve, in_axes=(axes, 0)))
            t = time.perf_counter()
            compiled = f.lower(run_args, y0).compile()
            tc = time.perf_counter() - t
            t = time.perf_counter()
            steps = np.asarray(jax.block_until_ready(compiled(run_args, y0)))
            tr = time.perf_counter() - t
            print(f"event {ev_name:8s} save {save_name:5s}: compile {tc:.1f} s, run {tr:.2f} s "
                  f"= {1e3 * tr / b:.1f} ms/run; steps max {steps.max()} mean "
                  f"{steps.mean():.0f}; {1e6 * tr / b / steps.max():.2f} us per member-step",
                  flush=True)


if __name__ == "__main__":
    main()
