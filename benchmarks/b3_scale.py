"""B3: large networks. Random sparse digraphs with a spanning tree, N agents, one run each.

    python benchmarks/b3_scale.py --sizes 100 1000 10000 --horizon 10

Both engines integrate the same network (the two paper arms alternating, mean in-degree 3,
about N/6 agents pinned with the Fig. 4 gains, law (28), damped inverse; see
benchmarks/baseline.py ``random_network_arrays``). armsync saves a decimated trajectory
(every 0.1 s) so memory stays small; peak RSS of the process is printed. The baseline is
the vectorised NumPy right-hand side under solve_ivp; where it would take too long it is
timed over ``--baseline-horizon`` seconds and extrapolated linearly (said so). Accuracy:
armsync against the baseline's DOP853 rtol 1e-12 at the smallest size. The cost exponent is
the slope of log(run time) against log(N).
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baseline as bl  # noqa: E402

from armsync.control.pinning import EdgeCoupling, PinningControl  # noqa: E402
from armsync.desired import paper_trajectory  # noqa: E402
from armsync.robots.planar import PlanarArm, stack_arms  # noqa: E402
from armsync.schedule import AlwaysOn  # noqa: E402
from armsync.simulate import Network, SolverOptions, simulate  # noqa: E402


def armsync_problem(n):
    a = bl.random_network_arrays(n, seed=0)
    arms = stack_arms([PlanarArm.from_parameters(link_lengths=a["link_lengths"][i],
                                                 link_masses=a["link_masses"][i],
                                                 com_distances=a["com_distances"][i])
                       for i in range(n)])
    net = Network(arms=arms, coupling=EdgeCoupling.from_digraph(a["graph"]))
    ctl = PinningControl.build(k=a["k"], pinned=a["pinned"], lam=a["lam"], c=a["c"],
                               inverse="damped", damping=0.05)
    return a, net, ctl


def rss_gb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    p.add_argument("--horizon", type=float, default=10.0)
    p.add_argument("--method", default="dopri8")
    p.add_argument("--rtol", type=float, default=1e-9)
    p.add_argument("--baseline-rtol", type=float, default=1e-8)
    p.add_argument("--baseline-horizon", type=float, default=1.0,
                   help="horizon of the timed baseline run at the largest sizes")
    args = p.parse_args()
    opts = SolverOptions(method=args.method, rtol=args.rtol, atol=args.rtol * 1e-2,
                         singular_threshold=None)
    rows = []
    for n in args.sizes:
        a, net, ctl = armsync_problem(n)
        res = simulate(net, ctl, AlwaysOn(), paper_trajectory(), (0.0, args.horizon),
                       q0=a["q0"], dq0=a["dq0"], solver=opts, save_dt=0.1)
        row = dict(n=n, compile_s=res.timings["compile_s"], run_s=res.timings["run_s"],
                   steps=res.stats.get("num_steps"), status=res.status.code, rss_gb=rss_gb())
        print(f"N = {n:6d}: armsync {args.method} rtol {args.rtol:g}: compile "
              f"{row['compile_s']:.2f} s, run {row['run_s']:.2f} s, {row['steps']} steps, "
              f"{row['status']}, peak RSS {row['rss_gb']:.2f} GB", flush=True)
        prob = bl.random_problem(n, seed=0)
        horizon = args.horizon if n <= 1000 else min(args.horizon, args.baseline_horizon)
        t_eval = np.arange(0.0, horizon + 1e-9, 0.1)
        _, qb, _, _, st = bl.simulate_baseline(prob, t_eval, rtol=args.baseline_rtol,
                                               atol=args.baseline_rtol * 1e-2)
        scale = args.horizon / horizon
        row["baseline_s"] = st["wall_s"] * scale
        row["baseline_extrapolated"] = scale != 1.0
        diff = np.nanmax(np.abs(qb - res.q[: len(t_eval)]))
        print(f"          baseline DOP853 rtol {args.baseline_rtol:g}: {st['wall_s']:.2f} s over "
              f"{horizon:g} s{' -> EXTRAPOLATED x%g' % scale if scale != 1 else ''} = "
              f"{row['baseline_s']:.1f} s; ratio {row['baseline_s'] / row['run_s']:.1f}x; "
              f"max |q_armsync - q_baseline| {diff:.1e} rad", flush=True)
        if n == args.sizes[0]:
            _, qr, _, _, _ = bl.simulate_baseline(prob, t_eval, rtol=1e-12, atol=1e-14)
            xa = np.stack([prob.positions(q) for q in res.q[: len(t_eval)]])
            xr = np.stack([prob.positions(q) for q in qr])
            print(f"          accuracy at N = {n}: armsync {np.nanmax(np.linalg.norm(xa - xr, axis=-1)):.1e}"
                  " m against DOP853 rtol 1e-12", flush=True)
        rows.append(row)
    if len(rows) >= 2:
        ns = np.log([r["n"] for r in rows])
        ts = np.log([r["run_s"] for r in rows])
        slope = np.polyfit(ns, ts, 1)[0]
        print(f"cost exponent (armsync run time vs N, {len(rows)} sizes): {slope:.2f} "
              "(target <= 1.1)")
    big = rows[-1]
    print(f"largest N = {big['n']}: {big['run_s']:.1f} s (target <= 15 s for N = 10000), "
          f"{big['baseline_s'] / big['run_s']:.1f}x the baseline (target >= 8x), peak RSS "
          f"{big['rss_gb']:.2f} GB (target <= 4 GB)")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"(B3 took {time.perf_counter() - start:.0f} s)")
