"""B2: Monte Carlo, many runs of the all-pinned continuous case from random joint angles.

    python benchmarks/b2_monte_carlo.py --runs 10000 --workers 2

1. Accuracy: a sample of the runs is integrated by the scipy baseline at DOP853 rtol 1e-12
   and 1e-13; every sampled armsync run must be within TARGET_ERROR of the 1e-13 one on the
   agents where the two references agree (as in B1).
2. armsync: the runs in chunks (one vmapped solve per chunk) on ``--workers`` processes;
   wall time of the whole sweep (compile included, reported apart).
3. vmap against stacking the runs into one block-diagonal system, on one chunk.
4. The baseline loop: a sample of runs timed at the cheapest rtol that reaches the target
   on them; the total is extrapolated (and said to be).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baseline as bl  # noqa: E402
from b1_single_run import REFERENCE_AGREEMENT, TARGET_ERROR, case  # noqa: E402

from armsync.batch import Variation, simulate_batch  # noqa: E402
from armsync.scenario import build_control, build_network  # noqa: E402
from armsync.scenario.run import replace_solver  # noqa: E402
from armsync.sweep import parse_vary, plan_sweep, run_sweep  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10_000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--chunk-size", type=int, default=256)
    p.add_argument("--method", default="dopri8")
    p.add_argument("--rtol", type=float, default=1e-9)
    p.add_argument("--sample", type=int, default=6, help="runs checked against references")
    args = p.parse_args()
    sc = case("paper-continuous-all-pinned")
    sc = replace_solver(sc, method=args.method, rtol=args.rtol, atol=args.rtol * 1e-2)
    sc = dataclasses.replace(sc, save_dt=0.01)
    varies = [parse_vary("agents.q0=uniform(-3.141592653589793, 3.141592653589793)")]
    plan = plan_sweep(sc, varies, runs=args.runs, seed=0)
    print(f"# B2: {args.runs} runs of {sc.name} (all pinned, damped), 10 s, "
          f"{args.method} rtol {args.rtol:g}; {plan.redrawn_starts} near-singular starts redrawn")

    # 1. accuracy on a sample
    sample = np.arange(args.sample)
    var = plan.variation.take(sample)
    res = simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                         sc.t_span, var, q0=sc.q0, dq0=sc.dq0, solver=sc.solver,
                         save_dt=sc.save_dt)
    worst = 0.0
    base_times = {}
    for r in sample:
        s_r = dataclasses.replace(sc, q0=var.q0[r])
        prob = bl.BaselineProblem.from_scenario(s_r)
        t_eval = res.t
        ref13 = bl.simulate_baseline(prob, t_eval, rtol=1e-13, atol=1e-15)
        ref12 = bl.simulate_baseline(prob, t_eval, rtol=1e-12, atol=1e-14)
        x13 = np.stack([prob.positions(q) for q in ref13[1]])
        x12 = np.stack([prob.positions(q) for q in ref12[1]])
        sens = np.nanmax(np.linalg.norm(x13 - x12, axis=-1), axis=0)
        good = sens <= REFERENCE_AGREEMENT
        xa = np.stack([prob.positions(q) for q in res.q[r]])
        err = float(np.nanmax(np.linalg.norm(xa - x13, axis=-1)[:, good]))
        worst = max(worst, err)
        for rtol in (1e-7, 1e-8, 1e-9):
            tb = bl.simulate_baseline(prob, t_eval, rtol=rtol, atol=rtol * 1e-2)
            eb = float(np.nanmax(np.linalg.norm(
                np.stack([prob.positions(q) for q in tb[1]]) - x13, axis=-1)[:, good]))
            base_times.setdefault(rtol, []).append((tb[4]["wall_s"], eb))
        print(f"  run {r + 1}: armsync error {err:.2e} m (status {res.status[r].code}, "
              f"{res.num_steps[r]} steps); reference disagreement max {sens.max():.1e} m",
              flush=True)
    print(f"worst sampled armsync error {worst:.2e} m (target {TARGET_ERROR:g})")
    ok_rtols = [r for r, v in base_times.items() if max(e for _, e in v) <= TARGET_ERROR]
    best = max(ok_rtols) if ok_rtols else None
    if best is not None:
        per_run = float(np.mean([t for t, _ in base_times[best]]))
        print(f"baseline: cheapest rtol reaching the target on the sample: {best:g}, "
              f"{per_run:.2f} s per run -> {args.runs} runs ~ {per_run * args.runs:.0f} s on "
              f"one core, ~{per_run * args.runs / args.workers:.0f} s on {args.workers} "
              "(EXTRAPOLATED from the sample)")

    # 3. vmap vs stack on one chunk
    chunk = plan.variation.take(np.arange(min(args.chunk_size, args.runs)))
    for mode in ("vmap", "stack"):
        r = simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                           sc.t_span, chunk, q0=sc.q0, dq0=sc.dq0, solver=sc.solver,
                           save_dt=sc.save_dt, mode=mode)
        print(f"{mode:5s} chunk of {chunk.n_runs}: compile {r.timings['compile_s']:.2f} s, "
              f"run {r.timings['run_s']:.2f} s ({1e3 * r.timings['per_run_s']:.1f} ms/run, "
              f"steps max {r.num_steps.max()})", flush=True)

    # 2. the whole sweep
    out = Path(tempfile.mkdtemp(prefix="armsync-b2-"))
    start = time.perf_counter()
    summary = run_sweep(sc, varies, out, runs=args.runs, seed=0, chunk_size=args.chunk_size,
                        workers=args.workers, progress=True)
    wall = time.perf_counter() - start
    print(f"armsync sweep: {args.runs} runs in {wall:.1f} s wall on {args.workers} workers "
          f"(compile per chunk {np.mean(summary['compile_s']):.2f} s, solves "
          f"{sum(summary['run_s']):.1f} s in all); statuses {summary['status_counts']}; "
          "target <= 120 s")
    if best is not None:
        print(f"ratio vs the extrapolated baseline on {args.workers} cores: "
              f"{per_run * args.runs / args.workers / wall:.1f}x")
    shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
