"""U2: many runs of panda-fig4 (six 7-joint Panda arms) from random joint angles near q0.

    python benchmarks/u2_urdf_batch.py --runs 1000 --workers 2   # about 1.5 h here
    python benchmarks/u2_urdf_batch.py --runs 8 --sample 1 --rtol 1e-8   # 1000 extrapolated
    python benchmarks/u2_urdf_batch.py --quick          # 4 runs of 0.3 s: checks it works

Every joint of every agent starts at its q0 + uniform(-SPREAD, SPREAD) rad (seeded: one sweep
field ``agents[I].q0[J]=uniform(q0 - SPREAD, q0 + SPREAD)`` per joint), dq0 = 0.

1. Accuracy on a sample of the runs, on ``--check-horizon`` (default one period of the
   schedule, 2.2 s: a 10 s reference takes the baseline about 6 minutes per run here): the
   Pinocchio baseline (benchmarks/urdf_baseline.py) at DOP853 rtol 1e-13 is the reference;
   armsync's vmapped batch of the sample and the baseline run at each rtol of
   CANDIDATE_RTOLS (B2's): armsync keeps, among those that put the sample SAMPLE_MARGIN
   times under TARGET_ERROR (B2's margin), the one with the fewest steps (in work time the
   closed loop is stiff: the step is set by stability, and the loosest rtols take more steps,
   rejected ones); the baseline, per method, the fastest that reaches it (DOP853, the
   explicit method of B1/B2, and BDF, the cheapest scipy method at the target in U1).
2. vmap against the block-diagonal stack on one chunk (metrics-only saving, as sweeps save).
3. armsync: the sweep in chunks on ``--workers`` processes (each pinned to a core), in the
   faster mode of 2; wall time, compile reported apart. Chunks of one run by default: pinned
   to one core, quiet machine, 2.2 s, rtol 1e-8, per run: vmap B = 1 2.7-3.0 s, vmap B = 4
   3.7-4.1 s, stack B = 4 4.3-4.5 s (8,239 shared steps against 6,829), stack B = 8 6.9-7.1 s
   (two interleaved rounds): batching costs more per run than it saves for these arms.
4. The baseline loop: its per-run time on the sample, scaled to the full horizon where the
   check horizon is shorter, times the runs, over the workers: EXTRAPOLATED, and said so.

If ``--runs`` is below TARGET_RUNS the 1,000-run figure is extrapolated linearly from the
measured sweep (labelled).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import urdf_baseline as ub  # noqa: E402
from b1_single_run import TARGET_ERROR  # noqa: E402
from b2_monte_carlo import CANDIDATE_RTOLS, SAMPLE_MARGIN  # noqa: E402
from u1_urdf_single import machine_facts, scenario_on  # noqa: E402

from armsync.engine import save_times, simulate_batch  # noqa: E402
from armsync.scenario import build_control, build_network  # noqa: E402
from armsync.scenario.run import replace_solver  # noqa: E402
from armsync.sweep import parse_vary, plan_sweep, run_sweep  # noqa: E402

TARGET_RUNS = 1000
SPREAD = 0.1                    # rad
BASELINE_METHODS = ("DOP853", "BDF")
BASELINE_RTOLS = {"DOP853": (1e-6, 1e-7, 1e-8), "BDF": (1e-6, 3e-7, 1e-7, 1e-8)}


def varies_near_q0(sc, spread: float):
    """One uniform field per joint of every agent: q0 + uniform(-spread, spread). The bounds
    are written as the sweep writes them for its workers (6 digits), so that every process
    draws the same angles."""
    return [parse_vary(f"agents[{i + 1}].q0[{j + 1}]=uniform({v - spread:.6g}, {v + spread:.6g})")
            for i, row in enumerate(sc.q0) for j, v in enumerate(row)]


def batch(sc, variation, **kw):
    return simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                          sc.t_span, variation, q0=sc.q0, dq0=sc.dq0, solver=sc.solver,
                          save_dt=sc.save_dt, **kw)


def accuracy(sc_c, var, dynamics, rtols, quick):
    """Step 1 on the check horizon: (armsync's rtol, {method: (rtol, s per run)})."""
    t_eval = save_times(*sc_c.t_span, sc_c.save_dt)
    probs, refs = [], []
    for r in range(var.n_runs):
        prob = ub.UrdfBaselineProblem.from_scenario(sc_c, q0=var.q0[r], dynamics=dynamics)
        *_, st = out = ub.simulate(prob, t_eval, rtol=1e-13, atol=1e-15)
        probs.append(prob)
        refs.append(prob.positions(out[1]))
        print(f"  sampled run {r + 1}: reference (DOP853 rtol 1e-13) {st['wall_s']:.1f} s",
              flush=True)

    def errors(q_runs):
        return [float(np.nanmax(np.linalg.norm(prob.positions(q) - x, axis=-1)))
                for q, prob, x in zip(q_runs, probs, refs, strict=True)]

    # Every candidate is run: near the stability limit a looser rtol can take more steps
    # (rejections), so armsync keeps the one with the fewest steps among those SAMPLE_MARGIN
    # times under the target, the baseline per method the fastest that reaches it.
    passing = {}
    print("| armsync rtol | armsync worst sampled error [m] | steps (max) | status |\n"
          "|---|---|---|---|")
    for rtol in rtols:
        scr = replace_solver(sc_c, method="dopri8", rtol=rtol, atol=rtol * 1e-2)
        res = batch(scr, var)
        err = errors(res.q)
        codes = sorted({s.code for s in res.status})
        print(f"| {rtol:g} | {max(err):.2e} | {res.num_steps.max()} | {codes} |", flush=True)
        if codes == ["ok"] and max(err) * SAMPLE_MARGIN <= TARGET_ERROR:
            passing[rtol] = int(res.num_steps.max())
    chosen = min(passing, key=passing.get) if passing else None
    base = {}
    print("| baseline | rtol | worst sampled error [m] | s per run |\n|---|---|---|---|")
    for method in BASELINE_METHODS:
        for rtol in BASELINE_RTOLS[method][:2] if quick else BASELINE_RTOLS[method]:
            outs = [ub.simulate(prob, t_eval, method=method, rtol=rtol, atol=rtol * 1e-2)
                    for prob in probs]
            err = errors([o[1] for o in outs])
            wall = float(np.mean([o[4]["wall_s"] for o in outs]))
            print(f"| {method} | {rtol:g} | {max(err):.2e} | {wall:.2f} |", flush=True)
            if max(err) <= TARGET_ERROR and (method not in base or wall < base[method][1]):
                base[method] = (rtol, wall)
    return chosen, base


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=TARGET_RUNS)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--chunk-size", type=int, default=1,
                   help="runs per batch (1: measured fastest per run, see the docstring)")
    p.add_argument("--mode", choices=("auto", "vmap", "stack"), default="auto")
    p.add_argument("--rtol", type=float, default=None,
                   help="armsync's rtol (default: chosen on the sample, step 1)")
    p.add_argument("--sample", type=int, default=2, help="runs checked against references")
    p.add_argument("--horizon", type=float, default=10.0)
    p.add_argument("--check-horizon", type=float, default=2.2,
                   help="horizon of the accuracy check and of the baseline's timing [s]")
    p.add_argument("--spread", type=float, default=SPREAD)
    p.add_argument("--quick", action="store_true",
                   help="4 runs of 0.3 s, chunks of 2, one sampled run, mode stack")
    args = p.parse_args()
    if args.quick:
        args.runs, args.chunk_size, args.sample = 4, 2, 1
        args.horizon = args.check_horizon = 0.3
        args.mode = "stack" if args.mode == "auto" else args.mode
    check_h = min(args.check_horizon, args.horizon)
    print(f"# U2 batch of panda-fig4 ({json.dumps(machine_facts())})")
    print("(the machine is shared: other work may run beside this script)")
    sc = scenario_on(args.horizon)
    sc_c = scenario_on(check_h)
    varies = varies_near_q0(sc, args.spread)
    plan = plan_sweep(sc, varies, runs=args.runs, seed=0)
    print(f"{args.runs} runs of {args.horizon:g} s, q0 + uniform(-{args.spread:g}, "
          f"{args.spread:g}) rad per joint (seed 0; {plan.redrawn_starts} near-singular starts "
          f"redrawn), {args.workers} workers, chunks of {args.chunk_size}")

    # 1. accuracy on the sample
    dynamics = ub.fastest_dynamics(sc)[0]
    var = plan.variation.take(np.arange(min(args.sample, args.runs)))
    print(f"\n## 1. accuracy on {var.n_runs} sampled runs over {check_h:g} s (baseline "
          f"dynamics {dynamics!r}; atol = rtol / 100)", flush=True)
    rtols = (args.rtol,) if args.rtol is not None else CANDIDATE_RTOLS
    chosen, base = accuracy(sc_c, var, dynamics, rtols, args.quick)
    if chosen is None:
        raise SystemExit(f"no armsync rtol in {rtols} brings the sample {SAMPLE_MARGIN}x under "
                         f"{TARGET_ERROR:g} m")
    sc = replace_solver(sc, method="dopri8", rtol=chosen, atol=chosen * 1e-2)
    print(f"armsync runs at rtol {chosen:g}")

    # 2. vmap vs stack on one chunk of the full horizon
    chunk = plan.variation.take(np.arange(min(args.chunk_size, args.runs)))
    # With one run per chunk the two modes are the same single-run solve.
    modes = (("vmap", "stack") if chunk.n_runs > 1 else ("vmap",)) if args.mode == "auto" \
        else (args.mode,)
    per_mode = {}
    print(f"\n## 2. one chunk of {chunk.n_runs} runs in the main process ({args.horizon:g} s, "
          "metrics saving)")
    for mode in modes:
        r = batch(sc, chunk, mode=mode, save="metrics")
        per_mode[mode] = r.timings["per_run_s"]
        print(f"{mode:5s}: compile {r.timings['compile_s']:.1f} s, run {r.timings['run_s']:.2f} s "
              f"({r.timings['per_run_s']:.3f} s per run, steps max {r.num_steps.max()}), "
              f"statuses {sorted({s.code for s in r.status})}", flush=True)
    mode = min(per_mode, key=per_mode.get)

    # 3. the sweep
    out = Path(tempfile.mkdtemp(prefix="armsync-u2-"))
    start = time.perf_counter()
    summary = run_sweep(sc, varies, out, runs=args.runs, seed=0, chunk_size=args.chunk_size,
                        workers=args.workers, mode=mode, progress=False)
    wall = time.perf_counter() - start
    shutil.rmtree(out, ignore_errors=True)
    print(f"\n## 3. armsync sweep ({mode}): {args.runs} runs in {wall:.1f} s wall on "
          f"{args.workers} workers (compile per chunk {np.mean(summary['compile_s']):.1f} s on "
          f"average, solves {sum(summary['run_s']):.1f} s in all); statuses "
          f"{summary['status_counts']}", flush=True)

    # 4. the baseline, extrapolated
    scale = args.horizon / check_h
    rows = ["| what | armsync | baseline (EXTRAPOLATED) | ratio |", "|---|---|---|---|"]
    a_label = f"{args.runs} runs measured: {wall:.1f} s wall"
    a_wall = wall
    if args.runs < TARGET_RUNS:
        # The solves scale with the runs; the rest of the wall (worker start, compile or cache
        # load, writing the chunks) is taken as a fixed cost.
        solves = sum(summary["run_s"]) / args.workers
        fixed = max(wall - solves, 0.0)
        a_wall = fixed + solves * TARGET_RUNS / args.runs
        a_label += (f"; {TARGET_RUNS} runs ~ {fixed:.1f} s fixed + {solves:.1f} s of solves per "
                    f"worker x {TARGET_RUNS / args.runs:g} = {a_wall:.0f} s EXTRAPOLATED")
    for method, (rtol, per_run) in base.items():
        total = per_run * scale * TARGET_RUNS / args.workers
        rows.append(f"| {TARGET_RUNS} runs of {args.horizon:g} s on {args.workers} cores, "
                    f"baseline {method} rtol {rtol:g} | {a_label} | {per_run:.2f} s per run on "
                    f"{check_h:g} s{f' x {scale:.3g}' if scale != 1 else ''} x {TARGET_RUNS} / "
                    f"{args.workers} = {total:.0f} s | {total / a_wall:.2f}x |")
    print("\n" + "\n".join(rows))
    if not base:
        print(f"(no baseline configuration reached {TARGET_ERROR:g} m on the sample)")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"(U2 took {time.perf_counter() - start:.0f} s)")
