"""U3: compile time of panda-fig4's solve (six 7-joint Panda arms), cold and from the
persistent cache.

    python benchmarks/u3_urdf_compile.py [--repeats 1]

Each measurement is a fresh process. The first of a pair has an empty persistent cache of its
own (ARMSYNC_JAX_CACHE, a fresh temporary folder: cold); the second uses the same folder (it
loads the XLA executable the first wrote; tracing and lowering remain). Inside, armsync's
``simulate`` runs the scenario's own configuration (10 s, the default solver: the very program
``armsync run panda-fig4`` compiles) with its ``compile_once`` replaced by a timed trace,
lowering and XLA compilation of the same function and arguments (the split of
benchmarks/compile_floor.py). The step budget is cut to STEP_BUDGET steps (a value of the
compiled program, not part of it), so the solve stops at once with status "budget", and the
run's post-processing is timed too: ``signals_s``, mostly the compile (or cache load) of the
signals program that a first run of a process pays after its solve.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

START = time.perf_counter()
SCENARIO = "panda-fig4"
STEP_BUDGET = 20
STAGES = ("trace", "lower", "compile")


def child() -> dict:
    """One measurement in this process (see the module docstring)."""
    from armsync.engine import single
    from armsync.config import ensure_configured
    from armsync.scenario import load_scenario, run_scenario
    from armsync.scenario.run import replace_solver

    imported = time.perf_counter() - START
    times = {}

    def timed_compile_once(fn, *args, key=()):
        times["before_s"] = time.perf_counter() - begin
        ensure_configured()  # the persistent cache, as the engine's compile_once does
        stage = fn
        for name, step in zip(STAGES, (lambda f: f.trace(*args), lambda f: f.lower(),
                                       lambda f: f.compile()), strict=True):
            t = time.perf_counter()
            stage = step(stage)
            times[name] = time.perf_counter() - t
        return stage, False

    single.compile_once = timed_compile_once
    t = time.perf_counter()
    sc = replace_solver(load_scenario(SCENARIO), max_steps=STEP_BUDGET)
    loaded = time.perf_counter() - t
    begin = time.perf_counter()
    result = run_scenario(sc)
    return dict(times, import_s=imported, load_s=loaded, run_s=result.timings["run_s"],
                signals_s=result.timings["signals_s"], status=result.status.code,
                steps=result.stats.get("num_steps"),
                process_s=time.perf_counter() - START)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=1, help="pairs of processes")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(child()))
        return
    import platform

    from armsync.versions import versions

    print(f"# U3 compile time of {SCENARIO} ({json.dumps(dict(versions(), machine=platform.machine(), cores=os.cpu_count(), load_average=[round(v, 2) for v in os.getloadavg()]))})")
    print("(the machine is shared: other work may run beside this script)")
    rows = []
    for r in range(args.repeats):
        cache = tempfile.mkdtemp(prefix="armsync-u3-cache-")
        for label in ("cold (empty cache)", "second process (persistent cache)"):
            env = dict(os.environ, ARMSYNC_JAX_CACHE=cache)
            start = time.perf_counter()
            out = subprocess.run([sys.executable, __file__, "--child"], env=env,
                                 capture_output=True, text=True)
            wall = time.perf_counter() - start
            if out.returncode:
                raise SystemExit(f"{label}: the child failed:\n{out.stderr[-3000:]}")
            m = json.loads(out.stdout.strip().splitlines()[-1])
            m.update(label=label, pair=r + 1, wall_s=wall)
            rows.append(m)
            print(f"  pair {r + 1}, {label}: trace {m['trace']:.1f} s, lower {m['lower']:.1f} s,"
                  f" XLA {m['compile']:.1f} s, signals {m['signals_s']:.1f} s, process "
                  f"{wall:.1f} s (status {m['status']} after {m['steps']} steps)", flush=True)
    print("\n| process | trace [s] | lower [s] | XLA compile / cache load [s] | solve total [s] | "
          "signals program [s] | import [s] | load scenario [s] | simulate before compile [s] | "
          "process wall [s] |\n|---|---|---|---|---|---|---|---|---|---|")
    for m in rows:
        total = sum(m[k] for k in STAGES)
        print(f"| {m['label']}{' #' + str(m['pair']) if args.repeats > 1 else ''} | "
              f"{m['trace']:.2f} | {m['lower']:.2f} | {m['compile']:.2f} | {total:.2f} | "
              f"{m['signals_s']:.2f} | {m['import_s']:.2f} | {m['load_s']:.2f} | "
              f"{m['before_s']:.2f} | {m['wall_s']:.1f} |")
    print(f"(solve total = trace + lower + XLA; the signals program is compiled after the solve "
          f"of a process's first run; 'simulate before compile': build the network and the law, "
          f"the start checks; status of the cut runs: "
          f"{sorted({m['status'] for m in rows})})")


if __name__ == "__main__":
    main()
