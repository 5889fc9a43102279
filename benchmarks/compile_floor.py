"""Compile time of armsync's solve against bare diffeqsolve programs of the same field.

    python benchmarks/compile_floor.py [--repeats 3]

Each measurement runs in a fresh process with an empty persistent cache, on paper-fig4 with
the damped inverse (6 agents). Variants, each adding one part of armsync's solve:

- ``bare``: diffeqsolve(ODETerm(armsync's field), Dopri8 with lax loops), a fixed first
  step, saving on the 0.01 s grid, no event, no jump times;
- ``event``: plus a terminating event located by bisection (armsync's is the singularity
  and speed watch);
- ``event+jumps``: plus the switching instants as jump times of the step-size controller;
- ``armsync``: ``simulate`` itself: the run in segments between the switching instants
  (one ``diffeqsolve`` inside a while loop), Hairer's starting step and the level checks at
  each segment's start, the step guard (budget, collapse, passages through det J = 0) and
  the singularity and trajectory margins in the event.

Prints trace, lower and XLA compile seconds of each, the median over the repeats; the issue's
target for the whole is 2 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

VARIANTS = ("bare", "event", "event+jumps", "armsync")


class _Captured(BaseException):
    """Stops run_scenario once its solve's arguments are captured (only compiles count)."""


def timed_compile(fn, *args) -> dict:
    """Seconds of tracing, lowering and XLA compilation of the jitted ``fn`` at ``args``."""
    times = {}
    t = time.perf_counter()
    traced = fn.trace(*args)
    times["trace"] = time.perf_counter() - t
    t = time.perf_counter()
    lowered = traced.lower()
    times["lower"] = time.perf_counter() - t
    t = time.perf_counter()
    lowered.compile()
    times["compile"] = time.perf_counter() - t
    return times


def measure(variant: str) -> dict:
    import diffrax
    import jax
    import jax.numpy as jnp
    import optimistix as optx

    import armsync.engine.single as sim
    from armsync.engine.closed_loop import Segment, flat_field
    from armsync.engine.options import SOLVERS
    from armsync.scenario import load_scenario, run_scenario

    captured = {}
    original = sim.compile_once

    def capture(fn, *args, key=()):
        captured["args"] = args
        if variant == "armsync":
            captured["times"] = timed_compile(fn, *args)
        raise _Captured

    sim.compile_once = capture
    try:
        run_scenario(load_scenario("paper-fig4").with_inverse("damped"))
    except _Captured:
        pass
    finally:
        sim.compile_once = original
    if variant == "armsync":
        return captured["times"]
    problem, v0, ts, segment_ends, _ = captured["args"]
    n = problem.network.n_agents
    # One segment of work time over the whole horizon (the bare programs' field).
    args = Segment(problem=problem, work=jnp.ones(()), in_use=jnp.ones(n, bool),
                   watched=jnp.zeros(n, bool), sign=jnp.ones(n))
    jump_ts = segment_ends[:-1]

    def solve(args, v0, ts, jump_ts):
        kwargs = {}
        if variant != "bare":
            kwargs["event"] = diffrax.Event(
                lambda t, y, args, **kw: 1.0 - jnp.max(jnp.abs(y)) / 1e4,
                root_finder=optx.Bisection(rtol=1e-10, atol=1e-10))
        controller = diffrax.PIDController(rtol=1e-8, atol=1e-10)
        if variant == "event+jumps":
            controller = diffrax.ClipStepSizeController(controller, jump_ts=jump_ts)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(flat_field), SOLVERS["dopri8"](), ts[0], ts[-1], 1e-4,
            v0, args, saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=controller, max_steps=100_000, throw=False,
            adjoint=diffrax.ForwardMode(), **kwargs)
        return sol.ys, sol.stats

    return timed_compile(jax.jit(solve), args, v0, ts, jump_ts)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--variant", choices=VARIANTS, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.variant:
        print(json.dumps(measure(args.variant)))
        return
    from armsync.versions import versions

    print(f"# compile floor ({json.dumps(versions())})")
    print("| variant | trace [s] | lower [s] | XLA [s] | total [s] (median of "
          f"{args.repeats}) | totals |\n|---|---|---|---|---|---|")
    for variant in VARIANTS:
        rows = []
        for _ in range(args.repeats):
            env = dict(os.environ, ARMSYNC_JAX_CACHE=tempfile.mkdtemp(prefix="armsync-floor-"))
            out = subprocess.run([sys.executable, __file__, "--variant", variant], env=env,
                                 capture_output=True, text=True, check=True).stdout
            rows.append(json.loads(out.strip().splitlines()[-1]))
        med = {k: sorted(r[k] for r in rows)[len(rows) // 2] for k in rows[0]}
        totals = sorted(sum(r.values()) for r in rows)
        print(f"| {variant} | {med['trace']:.2f} | {med['lower']:.2f} | {med['compile']:.2f} | "
              f"{totals[len(totals) // 2]:.2f} | {', '.join(f'{t:.2f}' for t in totals)} |",
              flush=True)


if __name__ == "__main__":
    main()
