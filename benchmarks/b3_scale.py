"""B3: large networks. Random sparse digraphs with a spanning tree, N agents, one run each.

    python benchmarks/b3_scale.py --sizes 100 1000 10000 --horizon 10 --baseline-horizon 1

Both engines integrate the same network (the two paper arms alternating, mean in-degree 3,
about N/6 agents pinned with the Fig. 4 k = 335 and lambda = 37, law (28), damped inverse;
see benchmarks/baseline.py ``random_network_arrays``). The coupling c is designed for each
network (armsync.design, bisection with k held): the least c with lambda_min(c L^S + K) >=
A1_TARGET. With Fig. 4's c = 8 these networks do not synchronise (lambda_min 2.7 at
N = 100): most agents, pinned ones too, stay 0.1-4 m off x_d, some spin at hundreds of
rad/s, and the run is chaotic, so no two integrators agree after a few seconds (measured:
armsync and the baseline 5.3 m apart at 10 s, N = 100).

Equal accuracy, as in B1: at the smallest size both engines are run at each rtol of
CANDIDATE_RTOLS (atol = rtol / 100), loosest first, against the two tight references, and
each keeps the loosest rtol within TARGET_ERROR on the well-conditioned agents; the larger
sizes run at those tolerances (``--rtol`` / ``--baseline-rtol`` override).

armsync saves a decimated trajectory (every 0.1 s) so memory stays small; peak RSS of the
process is printed. The baseline is the vectorised NumPy right-hand side under solve_ivp;
where it would take too long it is timed over ``--baseline-horizon`` seconds and
extrapolated linearly (said so). Accuracy at the smallest size: the baseline's DOP853 at
rtol 1e-12 and 1e-13 are the references; agents where the two disagree by more than
REFERENCE_AGREEMENT are reported as sensitive and left out of armsync's error. The cost
exponent is the slope of log(run time) against log(N).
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
from armsync.robots import PlanarArm, stack_arms  # noqa: E402
from armsync.schedules import AlwaysOn  # noqa: E402
from armsync.engine import Network, SolverOptions, simulate  # noqa: E402


# lambda_min(c L^S + K) of the paper's Fig. 4 network and gains (the left side of (A1),
# recomputed by armsync design): the benchmark networks get at least the paper's margin.
A1_TARGET = 10.9
REFERENCE_AGREEMENT = 1e-7  # m, as in B1
TARGET_ERROR = 1e-6  # m


def designed_c(n):
    from armsync.design.gains import synthesize_gains

    a = bl.random_network_arrays(n, seed=0)
    d = synthesize_gains(a["graph"], a["pinned"], A1_TARGET, objective="c", k_fixed=a["k"],
                         method="bisection")
    if not d.ok:
        raise SystemExit(f"N = {n}: no c reaches lambda_min {A1_TARGET}: {d.reason}")
    return d.c


def armsync_problem(n, c=8.0):
    a = bl.random_network_arrays(n, seed=0, c=c)
    arms = stack_arms([PlanarArm.from_parameters(link_lengths=a["link_lengths"][i],
                                                 link_masses=a["link_masses"][i],
                                                 com_distances=a["com_distances"][i])
                       for i in range(n)])
    net = Network(arms=arms, coupling=EdgeCoupling.from_digraph(a["graph"]))
    ctl = PinningControl.build(k=a["k"], pinned=a["pinned"], lam=a["lam"], c=a["c"],
                               inverse="damped", damping=0.05)
    return a, net, ctl


# rtol candidates of the equal-accuracy calibration (atol = rtol / 100), loosest first.
CANDIDATE_RTOLS = (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)


def options(rtol, args):
    return SolverOptions(method=args.method, rtol=rtol, atol=rtol * 1e-2,
                         singular_threshold=None, error_norm=args.error_norm)


def references(prob, t_eval):
    """Positions of the two tight references and the mask of agents where they agree."""
    refs = [bl.simulate_baseline(prob, t_eval, rtol=r, atol=r * 1e-2) for r in (1e-12, 1e-13)]
    x12, x13 = (prob.positions(r[1]) for r in refs)
    sens = np.nanmax(np.linalg.norm(x12 - x13, axis=-1), axis=0)
    return x13, sens, sens <= REFERENCE_AGREEMENT


def calibrate(n, horizon, args):
    """The loosest rtol of each engine whose run is within TARGET_ERROR of the reference on
    the well-conditioned agents, at size n (as B1 does): the two engines then run the large
    sizes at equal accuracy."""
    c = designed_c(n)
    a, net, ctl = armsync_problem(n, c)
    prob = bl.random_problem(n, seed=0, c=c)
    t_eval = np.round(np.arange(0.0, horizon + 1e-9, 0.1), 12)
    x_ref, sens, good = references(prob, t_eval)
    print(f"calibration at N = {n}: the references (DOP853 1e-12, 1e-13) agree to "
          f"{np.nanmax(sens):.1e} m; {int((~good).sum())} of {n} agents disagree by > "
          f"{REFERENCE_AGREEMENT:g} m and are left out", flush=True)
    print("| rtol | armsync error [m] | armsync run [s] | steps | baseline error [m] | "
          "baseline [s] |\n|---|---|---|---|---|---|", flush=True)
    chosen = {}
    for rtol in CANDIDATE_RTOLS:
        res = simulate(net, ctl, AlwaysOn(), paper_trajectory(), (0.0, horizon), q0=a["q0"],
                       dq0=a["dq0"], solver=options(rtol, args), save_dt=0.1)
        err_a = np.nanmax(np.linalg.norm(prob.positions(res.q[: len(t_eval)]) - x_ref,
                                         axis=-1)[:, good])
        _, qb, _, _, st = bl.simulate_baseline(prob, t_eval, rtol=rtol, atol=rtol * 1e-2)
        err_b = np.nanmax(np.linalg.norm(prob.positions(qb) - x_ref, axis=-1)[:, good])
        print(f"| {rtol:g} | {err_a:.2e} | {res.timings['run_s']:.2f} | "
              f"{res.stats.get('num_steps')} | {err_b:.2e} | {st['wall_s']:.2f} |", flush=True)
        for engine, err in (("armsync", err_a), ("baseline", err_b)):
            if engine not in chosen and err <= TARGET_ERROR:
                chosen[engine] = rtol
        if len(chosen) == 2:
            break
    if len(chosen) < 2:
        raise SystemExit(f"calibration: no rtol in {CANDIDATE_RTOLS} reaches {TARGET_ERROR} m "
                         f"for {sorted({'armsync', 'baseline'} - set(chosen))}")
    print(f"equal accuracy (<= {TARGET_ERROR:g} m at N = {n}): armsync rtol "
          f"{chosen['armsync']:g}, baseline DOP853 rtol {chosen['baseline']:g}", flush=True)
    return chosen["armsync"], chosen["baseline"]


def rss_gb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    p.add_argument("--horizon", type=float, default=10.0)
    p.add_argument("--method", default="dopri8")
    p.add_argument("--rtol", type=float, default=None,
                   help="armsync's rtol at every size (default: the loosest of CANDIDATE_RTOLS "
                        "that reaches TARGET_ERROR at the smallest size)")
    p.add_argument("--error-norm", default="max", choices=["max", "rms"],
                   help="armsync's step error norm; an RMS over 5N components lets one "
                        "agent's error grow as N grows")
    p.add_argument("--baseline-rtol", type=float, default=None,
                   help="the baseline's rtol (default: calibrated like --rtol)")
    p.add_argument("--baseline-horizon", type=float, default=1.0,
                   help="horizon of the timed baseline run at the largest sizes")
    args = p.parse_args()
    if args.rtol is None or args.baseline_rtol is None:
        rtol, baseline_rtol = calibrate(args.sizes[0], args.horizon, args)
        args.rtol = args.rtol if args.rtol is not None else rtol
        args.baseline_rtol = args.baseline_rtol if args.baseline_rtol is not None else baseline_rtol
    opts = options(args.rtol, args)
    rows = []
    for n in args.sizes:
        t = time.perf_counter()
        c = designed_c(n)
        print(f"N = {n:6d}: designed c = {c:.4g} (lambda_min(c L^S + K) >= {A1_TARGET}) in "
              f"{time.perf_counter() - t:.1f} s", flush=True)
        a, net, ctl = armsync_problem(n, c)
        res = simulate(net, ctl, AlwaysOn(), paper_trajectory(), (0.0, args.horizon),
                       q0=a["q0"], dq0=a["dq0"], solver=opts, save_dt=0.1)
        row = dict(n=n, compile_s=res.timings["compile_s"], run_s=res.timings["run_s"],
                   steps=res.stats.get("num_steps"), status=res.status.code, rss_gb=rss_gb())
        print(f"N = {n:6d}: armsync {args.method} rtol {args.rtol:g} ({args.error_norm} norm): "
              "compile "
              f"{row['compile_s']:.2f} s, run {row['run_s']:.2f} s, {row['steps']} steps, "
              f"{row['status']}, peak RSS {row['rss_gb']:.2f} GB", flush=True)
        prob = bl.random_problem(n, seed=0, c=c)
        horizon = args.horizon if n <= 1000 else min(args.horizon, args.baseline_horizon)
        t_eval = np.round(np.arange(0.0, horizon + 1e-9, 0.1), 12)
        _, qb, _, _, st = bl.simulate_baseline(prob, t_eval, rtol=args.baseline_rtol,
                                               atol=args.baseline_rtol * 1e-2)
        scale = args.horizon / horizon
        row["baseline_s"] = st["wall_s"] * scale
        row["baseline_extrapolated"] = scale != 1.0
        xa = prob.positions(res.q[: len(t_eval)])
        diff = np.nanmax(np.linalg.norm(prob.positions(qb) - xa, axis=-1))
        print(f"          baseline DOP853 rtol {args.baseline_rtol:g}: {st['wall_s']:.2f} s over "
              f"{horizon:g} s{' -> EXTRAPOLATED x%g' % scale if scale != 1 else ''} = "
              f"{row['baseline_s']:.1f} s; ratio {row['baseline_s'] / row['run_s']:.1f}x; "
              f"max ||x_armsync - x_baseline|| {diff:.1e} m", flush=True)
        err_after = np.nanmax(res.error[res.t >= 0.5 * args.horizon])
        print(f"          tracking: max ||x_i - x_d|| after {0.5 * args.horizon:g} s = "
              f"{err_after:.3g} m", flush=True)
        if n == args.sizes[0]:
            x13, sens, good = references(prob, t_eval)
            err = np.nanmax(np.linalg.norm(xa - x13, axis=-1)[:, good]) if good.any() else np.nan
            row["accuracy_m"] = float(err)
            print(f"          accuracy at N = {n}: the references (DOP853 1e-12, 1e-13) agree "
                  f"to {np.nanmax(sens):.1e} m; {int((~good).sum())} of {n} agents disagree by "
                  f"> {REFERENCE_AGREEMENT:g} m; on the others armsync is within {err:.1e} m "
                  f"(target <= {TARGET_ERROR:g} m)", flush=True)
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
