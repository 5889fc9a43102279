"""B2 on Dask: the 10,000-run sweep of B2 on the Dask chunk runner against the process pool
armsync used before it, in one process, on the same tasks.

    python benchmarks/b2_dask.py --runs 10000 --workers 2
    python benchmarks/b2_dask.py --runs 100000 --engines dask     # the 100,000-run sweep

Both engines run the same `armsync.sweep.run_sweep` (same chunks, same task function,
same files); only the runner of its tasks differs:

- ``pool``: the engine armsync had before Dask (sweep/run.py up to issue 17): a
  ``concurrent.futures.ProcessPoolExecutor`` of ``--workers`` spawned processes, each
  pinned to one core by its initializer, chunks submitted at once and collected as they
  complete;
- ``dask``: :class:`armsync.sweep.dask_pool.ChunkRunner`, a LocalCluster of ``--workers``
  single-threaded, single-core worker processes.

The scenario is B2's (benchmarks/b2_monte_carlo.py): paper-continuous, all six agents
pinned, damped inverse, 10 s, save every 0.01 s, joint angles uniform in [-pi, pi), seed 0,
Dopri8 at B2's chosen rtol 1e-7 (atol 1e-9), stacked chunks of 256 (B2's faster mode).
B2's accuracy part is not repeated here. One chunk is solved in this process first, so
that the persistent compilation cache holds the program before either engine starts (the
first engine would otherwise pay the compiles the second is spared). Each engine's wall
time includes starting and stopping its workers. Memory: the peak of the summed resident
memory of this process and all its children, sampled every MEMORY_SAMPLE_S.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import multiprocessing
import os
import platform
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from b1_single_run import case  # noqa: E402

import armsync.sweep.run as sweep_run  # noqa: E402
from armsync.engine import simulate_batch  # noqa: E402
from armsync.errors import ArmsyncError  # noqa: E402
from armsync.scenario import build_control, build_network  # noqa: E402
from armsync.scenario.run import replace_solver  # noqa: E402
from armsync.sweep import parse_vary, plan_sweep, run_sweep  # noqa: E402
from armsync.sweep.dask_pool import usable_cores  # noqa: E402

VARY = "agents.q0=uniform(-3.141592653589793, 3.141592653589793)"
B2_RTOL = 1e-7          # what b2_monte_carlo.py chooses (benchmarks/README.md, B2)
MEMORY_SAMPLE_S = 0.5
ENGINES = ("pool", "dask")


def pin_to_core(counter, cores: list[int]) -> None:
    """The pool's worker initializer (as sweep/run.py had it before issue 17): pin this process to the next
    of ``cores`` before JAX makes its CPU client."""
    with counter.get_lock():
        i = counter.value
        counter.value += 1
    os.sched_setaffinity(0, {cores[i % len(cores)]})


class PoolRunner:
    """The ChunkRunner interface (sweep/dask_pool.py) on the ProcessPoolExecutor that
    armsync's sweeps used before Dask: spawned workers, each pinned to one core."""

    dashboard = None

    def __init__(self, *, workers: int | None = None, scheduler=None, retries: int = 0,
                 log=print):
        self.n_workers = workers or len(usable_cores() or [0]) or 1
        self.running = 0
        self.pool = None

    def __enter__(self):
        ctx = multiprocessing.get_context("spawn")
        cores = usable_cores()
        pin = dict(initializer=pin_to_core, initargs=(ctx.Value("i", 0), cores)) if cores \
            else {}
        self.pool = cf.ProcessPoolExecutor(max_workers=self.n_workers, mp_context=ctx, **pin)
        return self

    def __exit__(self, *exc):
        self.pool.shutdown(wait=True, cancel_futures=True)

    def run(self, fn, tasks, *, names=None):
        names = names or [f"task {i}" for i in range(len(tasks))]
        futures = {self.pool.submit(fn, *task): i for i, task in enumerate(tasks)}
        left = len(futures)
        self.running = min(left, self.n_workers)
        for future in cf.as_completed(futures):
            i = futures[future]
            err = future.exception()
            if err is not None:
                for other in futures:
                    other.cancel()
                raise ArmsyncError(f"{names[i]} failed: {type(err).__name__}: {err}") from err
            left -= 1
            self.running = min(left, self.n_workers)
            yield i, future.result()


class MemoryPeak:
    """Peak of the summed RSS [bytes] of this process and its descendants, sampled by a
    thread until :meth:`stop`."""

    def __init__(self):
        import psutil

        self.me, self.peak, self.done = psutil.Process(), 0, threading.Event()
        self.thread = threading.Thread(target=self._sample, daemon=True)
        self.thread.start()

    def _sample(self):
        import psutil

        while not self.done.is_set():
            total = 0
            for p in [self.me] + self.me.children(recursive=True):
                try:
                    total += p.memory_info().rss
                except psutil.Error:
                    pass
            self.peak = max(self.peak, total)
            self.done.wait(MEMORY_SAMPLE_S)

    def stop(self) -> int:
        self.done.set()
        self.thread.join()
        return self.peak


def timed_sweep(engine: str, sc, varies, args) -> dict:
    """Run the sweep on ``engine`` into a fresh folder; returns its figures."""
    if engine == "pool":
        sweep_run._chunk_runner = PoolRunner
    else:
        sweep_run._chunk_runner = chunk_runner_of_dask
    out = Path(tempfile.mkdtemp(prefix=f"armsync-b2-{engine}-"))
    memory = MemoryPeak()
    start = time.perf_counter()
    try:
        summary = run_sweep(sc, varies, out, runs=args.runs, seed=0,
                            chunk_size=args.chunk_size, workers=args.workers, mode=args.mode,
                            progress=args.progress, log=lambda line: print(f"  {line}"))
    finally:
        wall = time.perf_counter() - start
        peak = memory.stop()
        shutil.rmtree(out, ignore_errors=True)
    return dict(engine=engine, wall_s=wall, runs_per_s=args.runs / wall, peak_rss=peak,
                compile_s=float(np.mean(summary["compile_s"])),
                solve_s=float(np.sum(summary["run_s"])), chunks=summary["n_chunks"],
                statuses=summary["status_counts"])


def chunk_runner_of_dask(**kw):
    from armsync.sweep.dask_pool import ChunkRunner

    return ChunkRunner(**kw)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10_000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--chunk-size", type=int, default=256)
    p.add_argument("--mode", choices=("vmap", "stack"), default="stack")
    p.add_argument("--rtol", type=float, default=B2_RTOL)
    p.add_argument("--engines", default=",".join(ENGINES),
                   help="comma-separated, run in this order (default: pool,dask)")
    p.add_argument("--repeat", type=int, default=1,
                   help="rounds of the engines, alternating; the table gives each engine's "
                        "fastest (other work on the machine only slows a round down)")
    p.add_argument("--progress", action="store_true", help="show the progress bars")
    args = p.parse_args()
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    if not engines or set(engines) - set(ENGINES):
        raise SystemExit(f"--engines {args.engines!r}: expected some of {', '.join(ENGINES)}")
    sc = replace_solver(case("paper-continuous-all-pinned"), method="dopri8", rtol=args.rtol,
                        atol=args.rtol * 1e-2)
    sc = sc.replace({"output.save_dt": 0.01})
    varies = [parse_vary(VARY)]
    print(f"# B2 on Dask: {args.runs} runs of {sc.name} (all pinned, damped), 10 s, dopri8 "
          f"rtol {args.rtol:g}, {args.mode} chunks of <= {args.chunk_size}, {args.workers} "
          f"workers; {platform.machine()}, {len(usable_cores() or [])} usable cores; "
          + ", ".join(f"{name} {_version(name)}" for name in ("jax", "diffrax", "dask",
                                                              "distributed")))

    # fill the persistent cache with the chunk program, so both engines start equally warm
    plan = plan_sweep(sc, varies, runs=min(args.runs, args.chunk_size), seed=0)
    warm = simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                          sc.t_span, plan.variation, q0=sc.q0, dq0=sc.dq0, solver=sc.solver,
                          save_dt=sc.save_dt, mode=args.mode, save="metrics")
    print(f"warm-up chunk of {plan.n_runs} here: compile {warm.timings['compile_s']:.2f} s, "
          f"run {warm.timings['run_s']:.2f} s", flush=True)

    rounds = []
    for round_ in range(max(1, args.repeat)):
        for engine in engines:
            print(f"{engine} (round {round_ + 1}):", flush=True)
            rounds.append(timed_sweep(engine, sc, varies, args))
            r = rounds[-1]
            print(f"  {args.runs} runs in {r['wall_s']:.1f} s wall ({r['runs_per_s']:.1f} "
                  f"runs/s), {r['chunks']} chunks, compile {r['compile_s']:.2f} s per task on "
                  f"average, solves {r['solve_s']:.1f} s in all, peak memory "
                  f"{r['peak_rss'] / 2**20:,.0f} MiB (this process and its workers); "
                  f"statuses {r['statuses']}", flush=True)
    rows = [min((r for r in rounds if r["engine"] == e), key=lambda r: r["wall_s"])
            for e in engines]
    if args.repeat > 1:
        for e in engines:
            walls = ", ".join(f"{r['wall_s']:.1f}" for r in rounds if r["engine"] == e)
            print(f"{e}: wall times of the rounds {walls} s; the table shows the fastest")
    print("| engine | wall [s] | runs/s | compile per task [s] | solves [s] | peak RSS [MiB] |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['engine']} | {r['wall_s']:.1f} | {r['runs_per_s']:.1f} | "
              f"{r['compile_s']:.2f} | {r['solve_s']:.1f} | {r['peak_rss'] / 2**20:,.0f} |")
    by = {r["engine"]: r for r in rows}
    if "pool" in by and "dask" in by:
        ratio = by["dask"]["wall_s"] / by["pool"]["wall_s"]
        print(f"dask / pool wall time: {ratio:.3f} ({100 * (ratio - 1):+.1f} % overhead of "
              "Dask)")


def _version(name):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "?"


if __name__ == "__main__":
    main()
