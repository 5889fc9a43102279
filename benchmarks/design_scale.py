"""Cost of (A1) gain synthesis and minimal pinning against network size.

For N in (10, 50, 100, 200, 500, 1000) on ``random_spanning_digraph(N, mean_degree=3,
seed=0)``, pinned = the first 10 % of the Remark 4.1 order, caps c_max = k_max = 20 and a
target half the best lambda_min reachable within the caps, it times

- the eigenvalue searches (``method="bisection"``, uniform k), the baseline of the ratios;
- the SDP (cvxpy) with uniform k and with per-agent k, CLARABEL and SCS, while a power-law
  extrapolation of the previous sizes keeps one design under SDP_BUDGET_S (else a note);
- ``minimal_pinning(method="greedy")`` (and the Remark 4.1 prefix, for its size).

Objective: "c" (least c with k <= k_max, then least sum(k)), two solver stages for the SDP.
Times are wall clock of the whole call (set-up, canonicalisation, both stages, verification).

    python benchmarks/design_scale.py [--budget SECONDS] [--sizes 10,50,...]
"""

import argparse
import math
import os
import platform
import time

from armsync.design.gains import synthesize_gains
from armsync.design.pinning import minimal_pinning, reachable_lambda_min
from armsync.graph import random_spanning_digraph
from armsync.versions import versions

SIZES = (10, 50, 100, 200, 500, 1000)
C_MAX = K_MAX = 20.0
# One SDP design (both stages) may take this long; the next size is skipped when the fit
# t ~ N^p of the previous two sizes (p >= 2; p = 3 from a single size, the cost of one
# N x N eigen- or Cholesky factorisation per iteration) predicts more.
SDP_BUDGET_S = 120.0


def _predict(history, n):
    if not history:
        return 0.0
    if len(history) == 1:
        (n1, t1), p = history[-1], 3.0
    else:
        (n0, t0), (n1, t1) = history[-2], history[-1]
        p = max(math.log(t1 / t0) / math.log(n1 / n0), 2.0)
    return t1 * (n / n1) ** p


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=SDP_BUDGET_S)
    ap.add_argument("--sizes", type=str, default=",".join(map(str, SIZES)))
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    v = versions()
    import clarabel
    import cvxpy
    import scs

    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    print(f"versions: python {v['python']}, numpy {v['numpy']}, scipy {v['scipy']}, cvxpy "
          f"{cvxpy.__version__}, clarabel {clarabel.__version__}, scs {scs.__version__}")
    print(f"problem: objective 'c', c_max = k_max = {C_MAX:g}, pinned = Remark 4.1 first 10 %,"
          f" target = half the best reachable lambda_min; SDP budget {args.budget:g} s\n")
    print("| N | method | solver | k | time [s] | x bisection | c | sum k | objective / "
          "bisection | lambda_min - target | status |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    history = {}
    notes = []
    for n in sizes:
        g = random_spanning_digraph(n, mean_degree=3, seed=0)
        P = g.pin(max(int(math.ceil(0.1 * n)), g.zero_in_degree().size))
        target = 0.5 * reachable_lambda_min(g, P, k_max=K_MAX, c_max=C_MAX)[0]
        kw = dict(objective="c", k_max=K_MAX, c_max=C_MAX)
        t0 = time.perf_counter()
        base = synthesize_gains(g, P, target, uniform_k=True, method="bisection", **kw)
        t_base = time.perf_counter() - t0

        def row(method, solver, kind, d, dt):
            if d.c is None:
                print(f"| {n} | {method} | {solver} | {kind} | {dt:.3g} | {dt / t_base:.3g} | "
                      f"- | - | - | - | {d.status} |", flush=True)
                return
            print(f"| {n} | {method} | {solver} | {kind} | {dt:.3g} | {dt / t_base:.3g} | "
                  f"{d.c:.6g} | {d.k.sum():.6g} | "
                  f"{d.objective_value / base.objective_value:.6f} | "
                  f"{d.lambda_min - target:.2e} | {d.status}"
                  f"{'' if d.solver_status in (None, 'optimal') else f' ({d.solver_status})'} |",
                  flush=True)

        row("bisection", "-", "uniform", base, t_base)
        for solver in ("CLARABEL", "SCS"):
            for uniform in (True, False):
                key = (solver, uniform)
                hist = history.setdefault(key, [])
                pred = _predict(hist, n)
                label = f"sdp {solver} {'uniform' if uniform else 'per-agent'} k"
                if pred > args.budget:
                    notes.append(f"N = {n}: {label} skipped, predicted {pred:.0f} s > budget "
                                 f"{args.budget:g} s (fit of N = "
                                 f"{', '.join(str(m) for m, _ in hist[-2:])})")
                    continue
                # A time limit per stage (half the budget: two stages) keeps a bad
                # extrapolation from running away; SCS then returns its current iterate.
                limit = {"time_limit_secs": args.budget / 2} if solver == "SCS" else {}
                t0 = time.perf_counter()
                d = synthesize_gains(g, P, target, uniform_k=uniform, method="sdp",
                                     solver=solver, solver_options=limit, **kw)
                dt = time.perf_counter() - t0
                hist.append((n, dt))
                row("sdp", solver, "uniform" if uniform else "per-agent", d, dt)
        for method in ("greedy", "remark"):
            t0 = time.perf_counter()
            p = minimal_pinning(g, target, c_max=C_MAX, k_max=K_MAX, method=method)
            dt = time.perf_counter() - t0
            print(f"| {n} | minimal_pinning {method} | - | {p.size} agents "
                  f"(lower bound {p.size_lower_bound}) | {dt:.3g} | {dt / t_base:.3g} | "
                  f"{p.c:.6g} | - | - | {p.lambda_min - target:.2e} | {p.status} |", flush=True)
    print()
    for note in notes:
        print("note:", note)


if __name__ == "__main__":
    main()
