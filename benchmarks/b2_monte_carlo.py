"""B2: Monte Carlo, many runs of the all-pinned continuous case from random joint angles.

    python benchmarks/b2_monte_carlo.py --runs 10000 --workers 2

1. Accuracy: a sample of the runs is integrated by the scipy baseline at DOP853 rtol 1e-12
   and 1e-13; errors are measured against the 1e-13 one on the agents where the two agree
   (as in B1). armsync and the baseline are run on the sample at each rtol of
   CANDIDATE_RTOLS, loosest first: armsync keeps the loosest that puts every sampled run
   SAMPLE_MARGIN times under TARGET_ERROR, the baseline the loosest that reaches it.
2. vmap against stacking the runs into one block-diagonal system, on one chunk (metrics-only
   saving, as sweeps save).
3. armsync: the whole sweep in chunks on ``--workers`` processes, in the faster mode of 2
   (``--mode`` overrides); wall time, compile reported apart.
4. The baseline loop: the sample timed at its rtol; the total is extrapolated (and said to
   be).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baseline as bl  # noqa: E402
from b1_single_run import REFERENCE_AGREEMENT, TARGET_ERROR, case  # noqa: E402

from armsync.engine import save_times, simulate_batch  # noqa: E402
from armsync.scenario import build_control, build_network  # noqa: E402
from armsync.scenario.run import replace_solver  # noqa: E402
from armsync.sweep import parse_vary, plan_sweep, run_sweep  # noqa: E402


# armsync rtol candidates (atol = rtol / 100), loosest first. Only a sample is checked
# against references, so armsync must put the sample SAMPLE_MARGIN times under the target:
# the unsampled runs must stay under it too, and the sampled errors of one rtol already
# spread by a factor 2-4 over 4 runs (measured).
CANDIDATE_RTOLS = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
SAMPLE_MARGIN = 10


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10_000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--chunk-size", type=int, default=256)
    p.add_argument("--method", default="dopri8")
    p.add_argument("--rtol", type=float, default=None,
                   help="armsync's rtol (default: the loosest of CANDIDATE_RTOLS whose worst "
                        "sampled error is SAMPLE_MARGIN times under the target)")
    p.add_argument("--mode", choices=("auto", "vmap", "stack"), default="auto",
                   help="batch mode of the sweep (auto: the faster on the timed chunk)")
    p.add_argument("--sample", type=int, default=6, help="runs checked against references")
    args = p.parse_args()
    sc = case("paper-continuous-all-pinned")
    sc = sc.replace({"output.save_dt": 0.01})
    varies = [parse_vary("agents.q0=uniform(-3.141592653589793, 3.141592653589793)")]
    plan = plan_sweep(sc, varies, runs=args.runs, seed=0)
    print(f"# B2: {args.runs} runs of {sc.name} (all pinned, damped), 10 s, {args.method}; "
          f"{plan.redrawn_starts} near-singular starts redrawn")

    # 1. accuracy on a sample: references, then armsync and the baseline at each rtol
    sample = np.arange(args.sample)
    var = plan.variation.take(sample)
    t_eval = np.asarray(save_times(*sc.t_span, sc.save_dt))
    refs = []
    for r in sample:
        prob = bl.BaselineProblem.from_scenario(sc.replace({"agents.q0": var.q0[r]}))
        x13, x12 = (np.stack([prob.positions(q) for q in
                              bl.simulate_baseline(prob, t_eval, rtol=rt, atol=rt * 1e-2)[1]])
                    for rt in (1e-13, 1e-12))
        sens = np.nanmax(np.linalg.norm(x13 - x12, axis=-1), axis=0)
        refs.append((prob, x13, sens <= REFERENCE_AGREEMENT))
        print(f"  run {r + 1}: reference disagreement max {sens.max():.1e} m", flush=True)

    def errors(q_runs):
        return [float(np.nanmax(np.linalg.norm(
            np.stack([prob.positions(q) for q in q_r]) - x13, axis=-1)[:, good]))
            for q_r, (prob, x13, good) in zip(q_runs, refs, strict=True)]

    print("| rtol | armsync worst sampled error [m] | spread (min) | baseline worst [m] | "
          "baseline s/run |\n|---|---|---|---|---|")
    chosen, best, per_run = args.rtol, None, None
    for rtol in ((args.rtol,) if args.rtol is not None else CANDIDATE_RTOLS):
        scr = replace_solver(sc, method=args.method, rtol=rtol, atol=rtol * 1e-2)
        res = simulate_batch(build_network(scr), build_control(scr), scr.schedule,
                             scr.desired, scr.t_span, var, q0=scr.q0, dq0=scr.dq0,
                             solver=scr.solver, save_dt=scr.save_dt)
        err_a = errors(res.q)
        base = [bl.simulate_baseline(prob, t_eval, rtol=rtol, atol=rtol * 1e-2)
                for prob, _, _ in refs]
        err_b = errors([b[1] for b in base])
        wall_b = float(np.mean([b[4]["wall_s"] for b in base]))
        print(f"| {rtol:g} | {max(err_a):.2e} | {min(err_a):.1e} | {max(err_b):.2e} | "
              f"{wall_b:.2f} |", flush=True)
        if best is None and max(err_b) <= TARGET_ERROR:
            best, per_run = rtol, wall_b
        if chosen is None and max(err_a) * SAMPLE_MARGIN <= TARGET_ERROR:
            chosen = rtol
        if chosen is not None and best is not None:
            break
    if chosen is None:
        raise SystemExit(f"no rtol in {CANDIDATE_RTOLS} brings the sample {SAMPLE_MARGIN}x "
                         f"under {TARGET_ERROR} m")
    sc = replace_solver(sc, method=args.method, rtol=chosen, atol=chosen * 1e-2)
    print(f"armsync runs at rtol {chosen:g} (worst sampled error {SAMPLE_MARGIN}x or more "
          f"under the target {TARGET_ERROR:g} m)")
    if best is not None:
        print(f"baseline: cheapest rtol reaching the target on the sample: {best:g}, "
              f"{per_run:.2f} s per run -> {args.runs} runs ~ {per_run * args.runs:.0f} s on "
              f"one core, ~{per_run * args.runs / args.workers:.0f} s on {args.workers} "
              "(EXTRAPOLATED from the sample)")

    # 3. vmap vs stack on one chunk
    chunk = plan.variation.take(np.arange(min(args.chunk_size, args.runs)))
    per_mode = {}
    for mode in ("vmap", "stack"):
        r = simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                           sc.t_span, chunk, q0=sc.q0, dq0=sc.dq0, solver=sc.solver,
                           save_dt=sc.save_dt, mode=mode, save="metrics")
        per_mode[mode] = r.timings["per_run_s"]
        print(f"{mode:5s} chunk of {chunk.n_runs}: compile {r.timings['compile_s']:.2f} s, "
              f"run {r.timings['run_s']:.2f} s ({1e3 * r.timings['per_run_s']:.1f} ms/run, "
              f"steps max {r.num_steps.max()})", flush=True)

    # 2. the whole sweep
    mode = min(per_mode, key=per_mode.get) if args.mode == "auto" else args.mode
    print(f"sweep mode: {mode}")
    out = Path(tempfile.mkdtemp(prefix="armsync-b2-"))
    start = time.perf_counter()
    summary = run_sweep(sc, varies, out, runs=args.runs, seed=0, chunk_size=args.chunk_size,
                        workers=args.workers, mode=mode, progress=True)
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
