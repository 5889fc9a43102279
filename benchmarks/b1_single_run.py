"""B1: one run, armsync against the plain scipy baseline, at equal accuracy.

Cases: paper-fig4 with the damped inverse, and paper-continuous with all six agents pinned
(damped inverse), 10 s. Both engines are checked against the same tight reference (the
baseline's DOP853 at rtol 1e-13); a second reference at rtol 1e-12 measures how sensitive
each agent is: agents where the two references differ by more than REFERENCE_AGREEMENT are
reported as ill-conditioned and left out of the accuracy measure. For each engine the
cheapest configuration (solver x rtol) that reaches TARGET_ERROR on the well-conditioned
agents is found, and the ratio of their wall times printed (armsync: best of WARM_REPEATS
warm runs; compile apart, measured cold against an empty persistent cache of the script's
own). Finally a fresh process runs the armsync default and reports its compile time, to
show the persistent compilation cache at work.

    python benchmarks/b1_single_run.py            # both cases (~5 minutes here)
    python benchmarks/b1_single_run.py --quick    # fewer configurations
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Compile times are measured cold: a persistent cache of its own, empty at the start (a
# cache left by earlier runs would turn "compile" into a cache load). The second process
# uses the same directory, to show the cache at work. ARMSYNC_JAX_CACHE set by the caller
# wins.
os.environ.setdefault("ARMSYNC_JAX_CACHE", tempfile.mkdtemp(prefix="armsync-b1-cache-"))

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baseline as bl  # noqa: E402

from armsync.scenario import load_scenario, run_scenario  # noqa: E402
from armsync.scenario.run import replace_solver  # noqa: E402

TARGET_ERROR = 1e-6          # m, the accuracy bar
REFERENCE_AGREEMENT = 1e-7   # m: references closer than this make an agent well-conditioned
HORIZON = 10.0
WARM_REPEATS = 5


def case(name: str):
    if name == "paper-fig4-damped":
        sc = load_scenario("paper-fig4").with_inverse("damped")
    elif name == "paper-continuous-all-pinned":
        base = load_scenario("paper-continuous")
        raw = dict(base.raw)
        control = dict(raw["control"])
        control.pop("pin_count", None)
        control["pinned"] = list(range(1, base.n_agents + 1))
        raw["control"] = control
        from armsync.scenario import scenario_from_dict

        sc = scenario_from_dict(raw, source_name=base.source).with_inverse("damped")
    else:
        raise SystemExit(f"unknown case {name}")
    return sc.replace({"simulation.t0": 0.0, "simulation.t1": HORIZON})


def positions(problem, q):
    return np.stack([problem.positions(qt) for qt in q])


def err_on(agents, x, ref):
    d = np.linalg.norm(x - ref, axis=-1)  # (T, N)
    return float(np.nanmax(d[:, agents])) if len(agents) else float("nan")


def run_case(name: str, quick: bool) -> dict:
    sc = case(name)
    problem = bl.BaselineProblem.from_scenario(sc)
    t_eval = np.round(np.arange(0.0, HORIZON + 1e-9, sc.save_dt), 12)
    print(f"\n## {name}: references (baseline DOP853 at rtol 1e-13 and 1e-12)", flush=True)
    ref13 = bl.simulate_baseline(problem, t_eval, rtol=1e-13, atol=1e-15)
    ref12 = bl.simulate_baseline(problem, t_eval, rtol=1e-12, atol=1e-14)
    x13, x12 = positions(problem, ref13[1]), positions(problem, ref12[1])
    sens = np.nanmax(np.linalg.norm(x13 - x12, axis=-1), axis=0)
    good = [i for i in range(sc.n_agents) if sens[i] <= REFERENCE_AGREEMENT]
    print("reference disagreement per agent [m]: "
          + ", ".join(f"{i + 1}: {v:.1e}" for i, v in enumerate(sens)))
    print(f"well-conditioned agents: {[i + 1 for i in good]} (references within "
          f"{REFERENCE_AGREEMENT:g} m)")

    rows = []
    # The same tolerance grid for both engines (half decades where the target is crossed),
    # so that each gets its cheapest configuration at the target.
    base_cfg = [("DOP853", r) for r in ((1e-8, 1e-9, 1e-10) if quick else
                                        (1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 1e-9, 1e-10, 1e-11))]
    base_cfg += [("RK45", r) for r in ((1e-9,) if quick else (1e-7, 1e-8, 1e-9, 1e-10))]
    for method, rtol in base_cfg:
        t, q, dq, eff, st = bl.simulate_baseline(problem, t_eval, method=method, rtol=rtol,
                                                 atol=rtol * 1e-2)
        e = err_on(good, positions(problem, q), x13)
        rows.append(dict(engine="scipy baseline", config=f"{method} rtol {rtol:g}",
                         wall_s=st["wall_s"], compile_s=0.0, error=e, nfev=st["nfev"]))
        print(f"  baseline {method:6s} rtol {rtol:6.0e}: {st['wall_s']:7.3f} s, "
              f"error {e:.2e} m, {st['nfev']} RHS calls", flush=True)

    arm_cfg = [("tsit5", r) for r in ((1e-9, 1e-10) if quick else
                                      (1e-7, 1e-8, 1e-9, 1e-10, 1e-11))]
    arm_cfg += [("dopri5", r) for r in (() if quick else (1e-8, 1e-9, 1e-10))]
    arm_cfg += [("dopri8", r) for r in ((1e-9, 1e-11) if quick else
                                       (1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 1e-9, 1e-10, 1e-11))]
    for method, rtol in arm_cfg:
        s2 = replace_solver(sc, method=method, rtol=rtol, atol=rtol * 1e-2)
        first = run_scenario(s2)
        # Warm runs reuse the compiled solve; the best of WARM_REPEATS, since a run of
        # 0.1-0.3 s varies by up to 2x on a shared 2-core machine.
        second = min((run_scenario(s2) for _ in range(WARM_REPEATS)),
                     key=lambda r: r.timings["run_s"])
        e = err_on(good, second.x, x13)
        rows.append(dict(engine="armsync", config=f"{method} rtol {rtol:g}",
                         wall_s=second.timings["run_s"], compile_s=first.timings["compile_s"],
                         error=e, steps=second.stats.get("num_steps"),
                         status=second.status.code))
        print(f"  armsync  {method:6s} rtol {rtol:6.0e}: run {second.timings['run_s']:7.3f} s "
              f"(compile {first.timings['compile_s']:.2f} s), error {e:.2e} m, "
              f"{second.stats.get('num_steps')} steps, {second.status.code}", flush=True)

    def cheapest(engine):
        ok = [r for r in rows if r["engine"] == engine and r["error"] <= TARGET_ERROR]
        return min(ok, key=lambda r: r["wall_s"]) if ok else None

    b, a = cheapest("scipy baseline"), cheapest("armsync")
    ratio = b["wall_s"] / a["wall_s"] if a and b else None
    print(f"cheapest at <= {TARGET_ERROR:g} m: baseline {b and b['config']} "
          f"{b and round(b['wall_s'], 3)} s; armsync {a and a['config']} "
          f"{a and round(a['wall_s'], 4)} s (compile {a and round(a['compile_s'], 2)} s)"
          f" -> ratio {ratio and round(ratio, 1)}x (target >= 30x)")
    return dict(case=name, sensitivity=sens.tolist(), well_conditioned=[i + 1 for i in good],
                rows=rows, cheapest_baseline=b, cheapest_armsync=a, ratio=ratio)


def second_process() -> dict:
    """The default solve of paper-fig4 (damped) in two fresh processes, one after the other,
    with a persistent cache of their own, empty at the start (tolerances are values of the
    compiled program, so the runs above compiled this very program): the first compiles it
    and writes the cache, the second loads it."""
    code = ("import json; from armsync.scenario import load_scenario, run_scenario;"
            "sc = load_scenario('paper-fig4').with_inverse('damped').replace("
            "{'simulation.t0': 0.0, 'simulation.t1': 10.0}); r = run_scenario(sc);"
            "print(json.dumps(r.timings))")
    times = []
    env = dict(os.environ, ARMSYNC_JAX_CACHE=tempfile.mkdtemp(prefix="armsync-b1-fresh-"))
    for label in ("first fresh process (compiles)", "second fresh process (persistent cache)"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True, env=env)
        t = json.loads(out.stdout.strip().splitlines()[-1])
        times.append(t)
        print(f"{label}, paper-fig4 damped default solver: compile {t['compile_s']:.2f} s, "
              f"run {t['run_s']:.3f} s")
    return dict(first=times[0], second=times[1])


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", help="write the figures here")
    args = p.parse_args()
    from armsync.versions import versions

    print(f"# B1 single run ({json.dumps(versions())})")
    results = [run_case(n, args.quick) for n in ("paper-fig4-damped",
                                                 "paper-continuous-all-pinned")]
    results.append(dict(second_process=second_process()))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=float))


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"(B1 took {time.perf_counter() - start:.0f} s)")
