"""U1: one run of panda-fig4 (six 7-joint Panda arms), armsync against the Pinocchio baseline
at equal accuracy.

The baseline (benchmarks/urdf_baseline.py) is a plain loop over the agents calling Pinocchio
from a NumPy right-hand side, integrated by ``solve_ivp`` piecewise between the schedule's
switching instants. First its right-hand side is checked against armsync's ``closed_loop``
(random states, work and rest time) and its kinematics against armsync's arms at q0. Then,
as in B1 (benchmarks/b1_single_run.py):

- two baseline references, DOP853 at rtol 1e-13 and 1e-12; agents where they differ by more
  than REFERENCE_AGREEMENT are left out of the accuracy measure;
- the baseline over its rtol grid: DOP853 and RK45 (the explicit methods the issue names) and
  LSODA, Radau and BDF (scipy's stiff-capable methods: with k = 50 on the Panda's light wrist
  the closed loop is stiff in work time, so an explicit method's step is set by stability);
- armsync's Dopri8 over its rtol grid (tolerances are values of the compiled program: only
  the first run compiles), each run once; the cheapest reaching TARGET_ERROR is rerun while
  the repeats fit in REPEAT_BUDGET seconds, and its best warm run is the figure;
- armsync's tight run (Dopri8, rtol 1e-11, the default) against the baseline reference.

The ratio is the cheapest baseline over the cheapest armsync at <= TARGET_ERROR, once with
the explicit methods only (the issue's baseline) and once with every scipy method.

If the baseline's grid is too slow for the full horizon, ``--baseline-horizon`` measures the
baseline (and armsync, for the ratio) on a shorter one with the same switching instants; the
10 s ratio is then given against the baseline extrapolated linearly in simulated time, and
labelled so.

    python benchmarks/u1_urdf_single.py                          # the full run
    python benchmarks/u1_urdf_single.py --quick                  # 0.5 s, a few configurations
    python benchmarks/u1_urdf_single.py --baseline-horizon 2.2   # the baseline on one period
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

# Compile times cold: a persistent cache of the script's own, empty at the start (as B1).
os.environ.setdefault("ARMSYNC_JAX_CACHE", tempfile.mkdtemp(prefix="armsync-u1-cache-"))

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import urdf_baseline as ub  # noqa: E402
from b1_single_run import REFERENCE_AGREEMENT, TARGET_ERROR, err_on  # noqa: E402

from armsync.engine import save_times  # noqa: E402
from armsync.scenario import load_scenario, run_scenario  # noqa: E402
from armsync.scenario.run import replace_solver  # noqa: E402

SCENARIO = "panda-fig4"
TARGET_RATIO = 20.0
REPEAT_BUDGET = 60.0   # s of warm reruns of armsync's cheapest configuration
MAX_REPEATS = 5
TIGHT_RTOL = 1e-11     # armsync's default: its tight run
# The baseline's default horizon: one period of the schedule (work, rest, work, rest). On the
# full 10 s its references and grid were estimated at about 17 minutes here, over the issue's
# 15-minute bound (measured on 10 s, with other work on the machine: the DOP853 rtol 1e-13
# reference 389 s, 1.67 million RHS calls; rtol 1e-12 198 s; DOP853 rtol 1e-8 62.5 s; BDF
# rtol 1e-8 4.0 s, Radau 1e-8 12.3 s, LSODA 1e-9 14.8 s).
BASELINE_HORIZON = 2.2

# Explicit methods: in work time their step is set by stability (k = 50 on the Panda's light
# wrist), so they cost about the same at every rtol here; the stiff ones do not.
BASELINE_GRID = {
    "DOP853": (1e-6, 1e-7, 1e-8),
    "RK45": (1e-6, 1e-7),
    "LSODA": (1e-6, 1e-7, 1e-8),
    "Radau": (1e-6, 1e-7, 1e-8),
    "BDF": (1e-6, 3e-7, 1e-7, 1e-8),
}
QUICK_BASELINE_GRID = {"DOP853": (1e-7, 1e-9), "RK45": (1e-8,), "Radau": (1e-7,),
                       "LSODA": (1e-8,)}
ARMSYNC_GRID = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, TIGHT_RTOL)
QUICK_ARMSYNC_GRID = (1e-7, 1e-9, TIGHT_RTOL)
EXPLICIT = ("DOP853", "RK45")


def machine_facts() -> dict:
    """Machine and library versions (as B1 prints them, plus Pinocchio and the load)."""
    from armsync.versions import versions

    return dict(versions(), pinocchio=ub.pin.__version__, machine=platform.machine(),
                cores=os.cpu_count(), load_average=[round(v, 2) for v in os.getloadavg()])


def scenario_on(horizon: float):
    """panda-fig4 on [t0, t0 + horizon] (the settling time, a metric's, kept inside it)."""
    sc = load_scenario(SCENARIO)
    return sc.replace({"simulation.t1": sc.t_span[0] + horizon,
                       "output.settle_time": min(sc.settle_time, 0.5 * horizon)})


def cheapest(rows, engine, methods=None):
    ok = [r for r in rows if r["engine"] == engine and r["error"] <= TARGET_ERROR
          and (methods is None or r["method"] in methods)]
    return min(ok, key=lambda r: r["wall_s"]) if ok else None


def baseline_checks(sc) -> str:
    """Kinematics and RHS of the baseline against armsync; the faster dynamics variant."""
    prob = ub.UrdfBaselineProblem.from_scenario(sc)
    kin = ub.check_kinematics(prob, sc)
    rhs = ub.check_rhs(prob, sc)
    dynamics, cost = ub.fastest_dynamics(sc)
    print(f"baseline vs armsync: x and J at q0 differ by {kin:.1e} (max abs); right-hand side "
          f"at 3 random states (q0 +- 0.3 rad, dq in +-1 rad/s), relative to its largest "
          f"entry: work {rhs['work']:.1e}, rest {rhs['rest']:.1e}")
    print("baseline RHS cost per call (6 agents, best of 5): " + "; ".join(
        f"{k}: work {w:.0f} us, rest {r:.0f} us" for k, (w, r) in cost.items())
        + f" -> the baseline uses {dynamics!r}")
    if max(rhs.values()) > 1e-10 or kin > 1e-12:
        raise SystemExit("the baseline does not compute armsync's closed loop")
    return dynamics


def baseline_rows(sc, dynamics, grid):
    """References and the baseline grid on ``sc``'s horizon."""
    prob = ub.UrdfBaselineProblem.from_scenario(sc, dynamics=dynamics)
    t_eval = save_times(*sc.t_span, sc.save_dt)
    print(f"\n## baseline on {sc.t_span[1] - sc.t_span[0]:g} s: references (DOP853 at rtol "
          "1e-13 and 1e-12; atol = rtol / 100 throughout)", flush=True)
    refs = {}
    for rtol in (1e-13, 1e-12):
        *_, st = out = ub.simulate(prob, t_eval, rtol=rtol, atol=rtol * 1e-2)
        refs[rtol] = prob.positions(out[1])
        print(f"  reference rtol {rtol:g}: {st['wall_s']:.1f} s, {st['nfev']} RHS calls, "
              f"{st['message']}", flush=True)
    sens = np.nanmax(np.linalg.norm(refs[1e-13] - refs[1e-12], axis=-1), axis=0)
    good = [i for i in range(sc.n_agents) if sens[i] <= REFERENCE_AGREEMENT]
    print("reference disagreement per agent [m]: "
          + ", ".join(f"{i + 1}: {v:.1e}" for i, v in enumerate(sens))
          + f"; well-conditioned: {[i + 1 for i in good]}")
    rows = []
    for method, rtols in grid.items():
        for rtol in rtols:
            *_, st = out = ub.simulate(prob, t_eval, method=method, rtol=rtol, atol=rtol * 1e-2)
            e = err_on(good, prob.positions(out[1]), refs[1e-13])
            rows.append(dict(engine="baseline", method=method, rtol=rtol, wall_s=st["wall_s"],
                             error=e, nfev=st["nfev"], message=st["message"],
                             horizon=sc.t_span[1] - sc.t_span[0]))
            print(f"  baseline {method:6s} rtol {rtol:6.0e}: {st['wall_s']:7.2f} s, error "
                  f"{e:.2e} m, {st['nfev']} RHS calls{'' if st['success'] else ', ' + st['message']}",
                  flush=True)
    return rows, refs[1e-13], good, sens


def armsync_run(sc, rtol):
    return run_scenario(replace_solver(sc, method="dopri8", rtol=rtol, atol=rtol * 1e-2))


def armsync_rows(sc, grid, ref, good, repeat=None):
    """armsync's Dopri8 over ``grid`` on ``sc``'s horizon, errors against ``ref`` (positions on
    the save grid, None: not measured) on the agents ``good``. The cheapest at the target (or
    the rtol ``repeat``) is rerun within REPEAT_BUDGET."""
    rows = []
    print(f"\n## armsync on {sc.t_span[1] - sc.t_span[0]:g} s (Dopri8, atol = rtol / 100)",
          flush=True)
    for rtol in grid:
        r = armsync_run(sc, rtol)
        rows_reached = min(len(r.t), 0 if ref is None else len(ref))
        e = err_on(good, r.x[:rows_reached], ref[:rows_reached]) if ref is not None else np.nan
        if r.status.code != "ok":
            e = np.inf
        rows.append(dict(engine="armsync", method="dopri8", rtol=rtol,
                         wall_s=r.timings["run_s"], compile_s=r.timings["compile_s"],
                         signals_s=r.timings["signals_s"], error=e,
                         steps=r.stats.get("num_steps"),
                         rejected=r.stats.get("num_rejected_steps"), status=r.status.code,
                         horizon=sc.t_span[1] - sc.t_span[0], runs=1, x=r.x))
        print(f"  armsync dopri8 rtol {rtol:6.0e}: run {r.timings['run_s']:8.2f} s (compile "
              f"{r.timings['compile_s']:.1f} s, signals {r.timings['signals_s']:.1f} s), "
              f"error {'n/a (no reference)' if ref is None else f'{e:.2e} m'}, "
              f"{r.stats.get('num_steps')} steps "
              f"({r.stats.get('num_rejected_steps')} rejected), {r.status.code}", flush=True)
    best = (cheapest(rows, "armsync") if repeat is None else
            next(r for r in rows if r["rtol"] == repeat))
    if best is not None:
        times = [best["wall_s"]]
        while len(times) < MAX_REPEATS and sum(times) + best["wall_s"] <= REPEAT_BUDGET:
            times.append(armsync_run(sc, best["rtol"]).timings["run_s"])
        best.update(wall_s=min(times), runs=len(times), all_s=times)
        print(f"  {'cheapest at <= %g m' % TARGET_ERROR if repeat is None else 'chosen'}: "
              f"rtol {best['rtol']:g}, best of "
              f"{len(times)} warm runs {min(times):.3f} s ({', '.join(f'{t:.3f}' for t in times)})")
    return rows


def fmt(r, extra=""):
    if r is None:
        return "none reaches the target"
    if r["engine"] == "baseline":
        return f"{r['method']} rtol {r['rtol']:g}: {r['wall_s']:.2f} s{extra}"
    return (f"Dopri8 rtol {r['rtol']:g}: {r['wall_s']:.3f} s warm (best of {r['runs']}), "
            f"{r['steps']:,} steps{extra}")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="0.5 s and a few configurations")
    p.add_argument("--horizon", type=float, default=None, help="armsync's horizon [s] (10)")
    p.add_argument("--baseline-horizon", type=float, default=None,
                   help="the baseline's horizon [s] (default: armsync's)")
    p.add_argument("--json", help="write the figures here")
    args = p.parse_args()
    horizon = args.horizon or (0.5 if args.quick else 10.0)
    b_horizon = args.baseline_horizon or min(horizon, BASELINE_HORIZON)
    if b_horizon > horizon:
        raise SystemExit("--baseline-horizon must not exceed --horizon")
    print(f"# U1 single run of {SCENARIO} ({json.dumps(machine_facts())})")
    print("(the machine is shared: other work may run beside this script)")
    if b_horizon < horizon:
        why = ("as asked (--baseline-horizon)" if args.baseline_horizon else
               f"by default: on {horizon:g} s its references and grid would take over 15 minutes "
               "here (BASELINE_HORIZON)")
        print(f"The baseline is measured on {b_horizon:g} s (the same switching instants), not "
              f"{horizon:g} s, {why}. armsync runs on both; the {horizon:g} s ratio is against "
              f"the baseline "
              f"scaled by {horizon / b_horizon:.3g} (EXTRAPOLATED, linear in simulated time).")
    sc = scenario_on(horizon)
    sc_b = scenario_on(b_horizon)
    print(f"{sc.n_agents} agents x {sc.q0.shape[1]} joints, task {sc.arms[0].task!r}, law "
          f"{sc.control.law!r}, {sc.control.inverse} inverse, sliding {sc.control.sliding!r}; "
          f"switches {sc.schedule.switch_times(*sc.t_span).tolist()}")
    dynamics = baseline_checks(sc)
    grid = QUICK_BASELINE_GRID if args.quick else BASELINE_GRID
    a_grid = QUICK_ARMSYNC_GRID if args.quick else ARMSYNC_GRID
    b_rows, ref, good, sens = baseline_rows(sc_b, dynamics, grid)
    rows = list(b_rows)
    if b_horizon == horizon:
        rows += armsync_rows(sc, a_grid, ref, good)
        on_short = None
    else:
        # armsync on the baseline's horizon for the accuracy and a measured ratio; on the full
        # horizon only the cheapest configuration there and the tight run, whose agreement is
        # printed (no reference on the full horizon).
        on_short = armsync_rows(sc_b, a_grid, ref, good)
        rows += on_short
        a_short = cheapest(on_short, "armsync")
        pick = a_short["rtol"] if a_short else TIGHT_RTOL
        full = armsync_rows(sc, sorted({TIGHT_RTOL, pick}, reverse=True), None, good,
                            repeat=pick)
        tight_full = next(r for r in full if r["rtol"] == TIGHT_RTOL)
        for r in full:
            r["error_vs_tight"] = err_on(good, r["x"], tight_full["x"][:len(r["x"])])
            print(f"  {horizon:g} s: armsync rtol {r['rtol']:g} vs its tight run: "
                  f"{r['error_vs_tight']:.2e} m")
        rows += [dict(r, engine="armsync-full") for r in full]

    tight = next(r for r in rows if r["engine"] == "armsync" and r["rtol"] == TIGHT_RTOL)
    print(f"\narmsync's tight run (Dopri8 rtol {TIGHT_RTOL:g}) against the baseline reference "
          f"(DOP853 rtol 1e-13), {b_horizon:g} s: {tight['error']:.2e} m (status "
          f"{tight['status']})")
    a = cheapest(rows, "armsync")
    table = ["| case | cheapest baseline at <= 1e-6 m | cheapest armsync at <= 1e-6 m | "
             "ratio | target |", "|---|---|---|---|---|"]
    for label, methods in (("explicit scipy (DOP853, RK45)", EXPLICIT),
                           ("any scipy method (incl. LSODA, Radau, BDF)", None)):
        b = cheapest(rows, "baseline", methods)
        if b_horizon == horizon:
            ratio = b["wall_s"] / a["wall_s"] if a and b else None
            case = f"{SCENARIO}, {horizon:g} s, baseline {label}"
            arm = fmt(a, f" (compile {tight_compile(rows):.1f} s)")
        else:
            a_full = next((r for r in rows if r["engine"] == "armsync-full"
                           and a and r["rtol"] == a["rtol"]), None)
            ratio_short = b["wall_s"] / a["wall_s"] if a and b else None
            ratio = (b["wall_s"] * horizon / b_horizon / a_full["wall_s"]
                     if a_full and b else None)
            case = (f"{SCENARIO}, baseline {label}: measured on {b_horizon:g} s "
                    f"(ratio there {ratio_short and round(ratio_short, 2)}x); {horizon:g} s "
                    f"against the baseline x {horizon / b_horizon:g} EXTRAPOLATED")
            arm = fmt(a_full, f" on {horizon:g} s")
        met = ratio is not None and ratio >= TARGET_RATIO
        table.append(f"| {case} | {fmt(b)} | {arm} | {ratio and round(ratio, 2)}x | "
                     f">= {TARGET_RATIO:g}x: **{'met' if met else 'missed'}** |")
    print("\n" + "\n".join(table))
    if args.json:
        for r in rows:
            r.pop("x", None)
        Path(args.json).write_text(json.dumps(dict(rows=rows, sensitivity=sens.tolist()),
                                              indent=2, default=float))


def tight_compile(rows) -> float:
    """The compile of armsync's first run (the later rtols reuse it)."""
    return max(r.get("compile_s", 0.0) for r in rows if r["engine"] == "armsync")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"(U1 took {time.perf_counter() - start:.0f} s)")
