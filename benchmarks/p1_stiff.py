"""P1: the stiff path on six Pandas under law (28), against scipy's stiff methods.

panda-fig4 with the schedule always on (law (28), k = 50 on the Panda's light wrist: the
closed loop's spectral radius is 2.4e4 1/s), 10 s. Side by side in one process:

- the Pinocchio + solve_ivp baseline (benchmarks/urdf_baseline.py, checked against armsync's
  right-hand side first) with BDF, Radau and LSODA over an rtol grid;
- two references, Radau at rtol 1e-10 and 1e-11 (atol = rtol / 100 throughout): the error
  is the largest flange-position distance [m] to the 1e-11 one over the save grid and the
  agents where the two references agree to REFERENCE_AGREEMENT;
- armsync with ``solver.method = "auto"`` (what it chose is printed), ROS34PW2 and Rodas5P
  over an rtol grid, and Dopri8 at the scenario's rtol 1e-9 (once: about a minute).

Each armsync configuration compiles once, then its warm run is timed (best of REPEATS).
The ratio is the cheapest baseline over the cheapest armsync run at <= TARGET_ERROR.

    python benchmarks/p1_stiff.py            # 10 s (about 10 minutes on 2 cores)
    python benchmarks/p1_stiff.py --quick    # 1 s, no Dopri8 row
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import urdf_baseline as ub  # noqa: E402
from b1_single_run import REFERENCE_AGREEMENT, TARGET_ERROR, err_on  # noqa: E402
from u1_urdf_single import baseline_checks  # noqa: E402

from armsync.engine import save_times  # noqa: E402
from armsync.scenario import load_scenario, run_scenario  # noqa: E402
from armsync.scenario.run import replace_solver  # noqa: E402

REPEATS = 3
BASELINE_GRID = {"BDF": (1e-5, 1e-6, 1e-7), "Radau": (1e-5, 1e-6, 1e-7),
                 "LSODA": (1e-5, 1e-6, 1e-7)}
ARMSYNC_GRID = {"auto": (1e-5,), "ros34pw2": (1e-4, 1e-5, 1e-6), "rodas5p": (1e-5, 1e-6)}


def scenario(horizon: float):
    sc = load_scenario("panda-fig4")
    return sc.replace({"schedule": {"kind": "always"},
                       "simulation.t1": sc.t_span[0] + horizon,
                       "output.settle_time": min(sc.settle_time, 0.5 * horizon)})


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    sc = scenario(1.0 if args.quick else 10.0)
    dynamics = baseline_checks(sc)
    prob = ub.UrdfBaselineProblem.from_scenario(sc, dynamics=dynamics)
    t_eval = save_times(*sc.t_span, sc.save_dt)
    refs = {}
    for rtol in (1e-10, 1e-11):
        *_, st = out = ub.simulate(prob, t_eval, method="Radau", rtol=rtol, atol=rtol * 1e-2)
        refs[rtol] = prob.positions(out[1])
        print(f"reference Radau rtol {rtol:g}: {st['wall_s']:.1f} s, {st['nfev']} RHS calls",
              flush=True)
    sens = np.nanmax(np.linalg.norm(refs[1e-10] - refs[1e-11], axis=-1), axis=0)
    good = [i for i in range(sc.n_agents) if sens[i] <= REFERENCE_AGREEMENT]
    print(f"references agree to {sens.max():.1e} m; agents used: {[i + 1 for i in good]}")
    ref = refs[1e-11]
    rows = []
    print("\n| engine | method | rtol | steps or RHS calls | wall [s] | error [m] |\n|---|---|---|---|---|---|")
    for method, rtols in BASELINE_GRID.items():
        for rtol in rtols:
            *_, st = out = ub.simulate(prob, t_eval, method=method, rtol=rtol, atol=rtol * 1e-2)
            e = err_on(good, prob.positions(out[1]), ref)
            rows.append(dict(engine="scipy", method=method, rtol=rtol, wall=st["wall_s"], error=e))
            print(f"| scipy+Pinocchio | {method} | {rtol:g} | {st['nfev']} RHS calls |"
                  f" {st['wall_s']:.2f} | {e:.2e} |", flush=True)
    grid = dict(ARMSYNC_GRID) if args.quick else dict(ARMSYNC_GRID, dopri8=(1e-9,))
    for method, rtols in grid.items():
        for rtol in rtols:
            run = replace_solver(sc, method=method, rtol=rtol, atol=rtol * 1e-2)
            r = run_scenario(run)
            walls = [r.timings["run_s"]]
            for _ in range(REPEATS - 1 if method != "dopri8" else 0):
                walls.append(run_scenario(run).timings["run_s"])
            e = err_on(good, r.x, ref) if r.status.code == "ok" else np.inf
            chosen = r.solver["method"] + (f" ({r.solver['choice']['reason']})"
                                           if "choice" in r.solver else "")
            rows.append(dict(engine="armsync", method=method, rtol=rtol, wall=min(walls),
                             error=e))
            print(f"| armsync | {chosen} | {rtol:g} | {r.stats['num_steps']} "
                  f"({r.stats['num_rejected_steps']} rejected) | {min(walls):.2f} (compile "
                  f"{r.timings['compile_s']:.1f}) | {e:.2e} |", flush=True)

    def cheapest(engine):
        ok = [r for r in rows if r["engine"] == engine and r["error"] <= TARGET_ERROR]
        return min(ok, key=lambda r: r["wall"]) if ok else None

    base, ours = cheapest("scipy"), cheapest("armsync")
    if base and ours:
        print(f"\nP1 ({sc.t_span[1]:g} s, <= {TARGET_ERROR:g} m): cheapest scipy "
              f"{base['method']} rtol {base['rtol']:g} {base['wall']:.2f} s; cheapest armsync "
              f"{ours['method']} rtol {ours['rtol']:g} {ours['wall']:.2f} s; ratio "
              f"{base['wall'] / ours['wall']:.2f}x (target >= 5x)")
    else:
        print("\nP1: no configuration of", "scipy" if not base else "armsync",
              f"reached {TARGET_ERROR:g} m")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"total {time.perf_counter() - start:.0f} s")
