"""Run a sweep: expand ``--vary`` specs into a batch, solve it in chunks, write Parquet.

Every chunk is one vmapped solve (:func:`armsync.engine.simulate_batch`) of ``chunk_size``
runs, one task (:func:`armsync.sweep.tasks.run_chunk`) on Dask distributed
(:class:`armsync.sweep.dask_pool.ChunkRunner`: a LocalCluster of one single-core worker per
core, or an existing cluster's ``scheduler``), or in this process with ``workers=1``. Its
rows (the varied values, the metrics, the status) are written atomically to
``OUT/chunks/chunk-NNNNN.parquet`` as soon as it is done, and ``sweep.json`` records each
file's row count, schema and sha256, so an interrupted sweep resumes where it stopped and
trusts only what checks out. The chunk size is chosen so that every worker has work.

Stragglers: every chunk runs first with a smaller step budget (``first_pass_steps``, by
default 5x the steps of the scenario's own run: :func:`first_pass_budget`); its
members that spend it (status ``max_steps``) are re-queued, one task each, with the sweep's
full budget (``max_steps``, or what ``time_budget`` seconds buy at the chunk's measured
seconds per step), so a member that creeps along near a singular configuration holds one
worker, not its chunk's other runs. At the end the rows are joined into
``OUT/runs.parquet`` (one row per run, the re-run's row for a straggler) and the summary
(quantiles, worst runs, status counts) is written to ``sweep.json``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tempfile
import time
from pathlib import Path

from armsync.errors import ScenarioError
from armsync.io import write_json
from armsync.scenario.schema import Scenario
from armsync.sweep.chunks import (SWEEP_FILE, SWEEP_SCHEMA, check_file, chunk_name,
                                  clean_sweep_leftovers, join_rows, read_record, retry_name,
                                  sweep_differences, sweep_folder_problems, sweep_identity)
from armsync.sweep.metrics import TRAFFIC_COLUMNS, chunk_metrics, traffic_columns
from armsync.sweep.plan import START_MARGIN, SweepPlan, effective_raw, plan_sweep
from armsync.sweep.progress import SweepProgress, sweep_statistics
from armsync.sweep.spec import Vary
from armsync.sweep.tasks import keep_sweep, run_chunk
from armsync.validate import is_integral, is_real
from armsync.versions import versions

__all__ = ["DEFAULT_CHUNK", "FIRST_PASS_STEPS", "PILOT_FACTOR", "START_MARGIN", "InProcess",
           "SweepPlan", "TRAFFIC_COLUMNS", "chunk_layout", "chunk_metrics", "effective_raw",
           "first_pass_budget", "pilot_steps", "plan_sweep", "run_sweep",
           "traffic_columns"]

DEFAULT_CHUNK = 256
# The first pass's step budget per member: 5x the steps of the paper's 10-s runs at the
# default tolerances (paper-fig4 damped: 6,717; paper-continuous damped: 9,923), so a
# member that needs more is exceptional and is re-queued alone with the full budget.
FIRST_PASS_STEPS = 50_000
# sweep.json is rewritten as tasks finish, at most this often (and at the end, and on any
# exit): a kill loses at most the records of the tasks of the last second, whose files are
# then rerun ("not in the manifest").
MANIFEST_EVERY_S = 1.0
MAX_STEPS_LIMIT = 2**31 - 1


# Without --first-pass-steps, the first pass gives each member this many times the steps of
# the scenario's own run (one solve in this process, the pilot), and at least
# FIRST_PASS_STEPS: a sweep whose every run needs 54,000 steps (net-periodic) must not
# re-queue them all, and a member 5x slower than the scenario is a straggler.
PILOT_FACTOR = 5


def first_pass_budget(scenario: Scenario, final: int, chunk: int, requested: int | None,
                      log=print, *, mode: str = "vmap") -> int:
    """The first pass's step budget per member: ``requested`` (--first-pass-steps) if
    given; the full budget ``final`` for chunks of one member (nobody waits for it) and for
    ``mode="stack"`` (one block-diagonal system takes one step sequence: its members cannot
    finish apart, so none is a straggler of the others); else PILOT_FACTOR x the steps of
    the scenario's own run (:func:`pilot_steps`), at least FIRST_PASS_STEPS, at most
    ``final``."""
    if mode == "stack":
        if requested is not None:
            log("--first-pass-steps: ignored in mode stack (the members of a block-diagonal "
                "chunk share one step sequence)")
        return final
    if requested is not None:
        return min(final, int(requested))
    if chunk == 1:
        return final
    steps = pilot_steps(scenario)
    if steps is None:
        budget = min(final, FIRST_PASS_STEPS)
        log(f"stragglers: the scenario's own run did not finish; first pass of {budget:,} "
            "steps per run")
        return budget
    budget = min(final, max(FIRST_PASS_STEPS, PILOT_FACTOR * steps))
    log(f"stragglers: first pass of {budget:,} steps per run ({PILOT_FACTOR} x the "
        f"{steps:,} of the scenario's own run, at least {FIRST_PASS_STEPS:,}); members "
        "that spend it are re-queued alone")
    return budget


def pilot_steps(scenario: Scenario) -> int | None:
    """Steps of the scenario's own run (unvaried, metrics only), or None if it stopped
    early (then it says nothing about the members)."""
    from armsync.engine import simulate
    from armsync.scenario import build_control, build_network

    result = simulate(build_network(scenario), build_control(scenario), scenario.schedule,
                      scenario.desired, scenario.t_span, q0=scenario.q0, dq0=scenario.dq0,
                      solver=scenario.solver, save_dt=scenario.save_dt, save="metrics")
    return int(result.stats["num_steps"]) if result.status.ok else None


def chunk_layout(n_runs: int, chunk_size: int, n_workers: int) -> tuple[int, int]:
    """(runs per chunk, chunks) for ``n_runs`` on ``n_workers``: at most ``chunk_size`` runs
    a chunk, at least one chunk per worker (while there are runs), the count rounded up to
    a multiple of the workers where it exceeds them (every worker gets as many chunks), and
    the runs shared evenly: 200 runs on 2 workers are 2 chunks of 100, 1,000 runs are 4 of
    250, not 3 of 256 and one of 232."""
    count = max(-(-n_runs // chunk_size), min(n_runs, n_workers))
    if count > n_workers and count % n_workers:
        count += n_workers - count % n_workers
    size = -(-n_runs // min(count, n_runs))
    return size, -(-n_runs // size)


class InProcess:
    """The ChunkRunner interface for ``workers=1``: tasks run here, one after the other."""

    dashboard = None
    n_workers = 1
    running = 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def run(self, fn, tasks, *, names=None):
        for i, task in enumerate(tasks):
            yield i, fn(*task)


def run_sweep(scenario: Scenario, varies: list[Vary], out_dir, *, runs: int = 1,
              seed: int = 0, chunk_size: int = DEFAULT_CHUNK, workers: int | None = None,
              scheduler: str | None = None, mode: str = "vmap", max_steps: int | None = None,
              time_budget: float | None = None, first_pass_steps: int | None = None,
              progress: bool = True, log=print) -> dict:
    """Run (or resume) a sweep into ``out_dir``; returns the summary written to sweep.json.

    ``workers=1`` (and no ``scheduler``) runs the chunks in this process; otherwise on Dask
    (``workers=None``: one worker per core). ``max_steps`` overrides the scenario's
    ``solver.max_steps`` for every member (its status is then ``max_steps``, the others go
    on); ``time_budget`` [s] caps a re-queued straggler's budget at what that many seconds
    buy at its chunk's seconds per step; ``first_pass_steps`` is the first pass's budget
    (default :data:`FIRST_PASS_STEPS`, at most ``max_steps``). The summary holds the sweep's
    layout, this call's work (``work``: runs solved, resumed, seconds, runs per second), the
    timings of its tasks, ``status_counts``, ``quantiles``, ``worst_runs`` and ``files``."""
    if not (is_integral(chunk_size) and chunk_size >= 1):
        raise ScenarioError(f"--chunk-size {chunk_size!r}: expected an integer >= 1")
    if workers is not None and not (is_integral(workers) and workers >= 1):
        raise ScenarioError(f"--workers {workers!r}: expected an integer >= 1")
    if workers is not None and scheduler is None:
        from armsync.sweep.dask_pool import usable_cores

        cores = len(usable_cores() or range(os.cpu_count() or 1))
    if workers is not None and scheduler is None and workers > cores:
        raise ScenarioError(f"--workers {workers}: this process may use {cores} cores; "
                            f"expected 1..{cores} (the local cluster runs one single-threaded "
                            "worker process per core)")
    if not (is_integral(seed) and 0 <= seed < 2**63):
        raise ScenarioError(f"--seed {seed!r}: expected an integer in 0..2**63 - 1")
    for flag, value in (("--max-steps", max_steps), ("--first-pass-steps", first_pass_steps)):
        if value is not None and not (is_integral(value) and 1 <= value <= MAX_STEPS_LIMIT):
            raise ScenarioError(f"{flag} {value!r}: expected an integer in 1..{MAX_STEPS_LIMIT}")
    if time_budget is not None and not (is_real(time_budget) and math.isfinite(time_budget)
                                        and time_budget > 0):
        raise ScenarioError(f"--time-budget {time_budget!r}: expected a number of seconds > 0")
    if scheduler is not None:  # its form, before anything is planned or written
        from armsync.sweep.dask_pool import check_scheduler_address

        check_scheduler_address(scheduler)
    check_sweep_folder(out_dir)
    plan = plan_sweep(scenario, varies, runs=runs, seed=seed)
    out = _output_folder(out_dir)
    leftovers = clean_sweep_leftovers(out)
    if leftovers:
        log(f"removed {len(leftovers)} temporary file(s) of an interrupted write in {out}")
    final = int(max_steps or scenario.solver.max_steps)
    raw = effective_raw(scenario)
    identity = sweep_identity(scenario_raw=raw, source=scenario.source, varies=varies,
                              runs=runs, seed=seed, mode=mode, max_steps=final,
                              time_budget=time_budget)
    key = hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()
    manifest = out / SWEEP_FILE
    old = _folder_sweep(manifest, identity, out)
    in_process = workers == 1 and scheduler is None
    opened = time.perf_counter()
    with (InProcess() if in_process else
          _chunk_runner(workers=workers, scheduler=scheduler, log=log)) as runner:
        runner_start_s = time.perf_counter() - opened
        if old is not None:
            size, n_chunks = old["chunk_size"], old["n_chunks"]
            if size != chunk_layout(plan.n_runs, chunk_size, runner.n_workers)[0]:
                log(f"resuming with the folder's chunks of {size} runs")
        else:
            size, n_chunks = chunk_layout(plan.n_runs, chunk_size, runner.n_workers)
        first = (min(final, int(old["first_pass_steps"])) if old and first_pass_steps is None
                 and old.get("first_pass_steps") else
                 first_pass_budget(scenario, final, size, first_pass_steps, log, mode=mode))
        job = dict(key=key, scenario=raw, source=scenario.source,
                   varies=[v.exact() for v in varies], runs=runs, seed=seed, mode=mode,
                   chunk_size=size, n_runs=plan.n_runs, max_steps=final, out=str(out))
        if in_process:
            keep_sweep(key, scenario, plan)
        records, todo, retries = _trusted(
            out, old, n_chunks, log,
            requeue=lambda rec: _requeue(rec, final, first, time_budget, log))
        summary = dict(schema=SWEEP_SCHEMA, key=key, sweep=identity, scenario=scenario.name,
                       source=identity["source"], varies=identity["varies"],
                       runs_per_point=runs, n_runs=plan.n_runs, seed=seed, mode=mode,
                       chunk_size=size, requested_chunk_size=chunk_size, n_chunks=n_chunks,
                       workers=workers, n_workers=runner.n_workers, scheduler=scheduler,
                       dashboard=runner.dashboard, runner_start_s=runner_start_s,
                       redrawn_starts=plan.redrawn_starts,
                       versions=versions(), solver=dataclasses.asdict(scenario.solver),
                       first_pass_steps=first, max_steps=final, time_budget=time_budget,
                       chunks=records)
        write_json(manifest, summary)
        if len(todo) < n_chunks:
            log(f"resuming: {n_chunks - len(todo)} of {n_chunks} chunks already done")
        done, failed = _tally(records)
        bar = SweepProgress(plan.n_runs, resumed=done, resumed_failed=failed,
                            enabled=progress, log=log)
        timings, saved = [], [time.perf_counter()]

        def finished(result, runs_done, runs_failed, running):
            records[result["name"]] = {k: result[k] for k in RECORD_KEYS if k in result}
            timings.append(result)
            bar.finished(runs_done, runs_failed, running)
            if time.perf_counter() - saved[0] >= MANIFEST_EVERY_S:
                write_json(manifest, summary)
                saved[0] = time.perf_counter()

        try:
            tasks = [(job, i, None, first, "") for i in todo]
            for _, result in runner.run(run_chunk, tasks, names=[chunk_name(i) for i in todo]):
                result["requeue"] = _requeue(result, final, first, time_budget, log)
                requeued = len(result["requeue"])
                retries += [tuple(r) for r in result["requeue"]]
                bad = sum(v for k, v in result["status"].items() if k != "ok")
                finished(result, len(result["runs"]) - requeued, bad - requeued,
                         _running(runner, size))
            if retries:
                log(f"stragglers: {len(retries)} run(s) re-queued alone with up to "
                    f"{max(r[1] for r in retries):,} steps (the first pass had {first:,})")
            tasks = [(job, 0, [run], budget, note) for run, budget, note in retries]
            for _, result in runner.run(run_chunk, tasks,
                                        names=[retry_name(t[2][0]) for t in tasks]):
                finished(result, 1, int(result["status"].get("ok", 0) == 0),
                         _running(runner, 1))
        finally:
            work = bar.close()
            summary.update(work=work, chunks_run=sum(1 for t in timings if "requeue" in t))
            write_json(manifest, summary)
    requeued = {int(r[0]): retry_name(int(r[0])) for rec in records.values()
                for r in rec.get("requeue", [])}
    table = join_rows(out, [chunk_name(i) for i in range(n_chunks)], requeued)
    summary.update(
        wall_s=work["work_s"], compile_s=[t["compile_s"] for t in timings],
        run_s=[t["run_s"] for t in timings], worker_cores=[t["cores"] for t in timings],
        stragglers=dict(first_pass_steps=first, requeued=len(requeued),
                        runs=sorted(requeued)),
        **sweep_statistics(table, list(plan.columns)),
        files=dict(table=str(out / "runs.parquet"), manifest=str(manifest)))
    write_json(manifest, summary)
    return summary


# What sweep.json keeps of each task's result.
RECORD_KEYS = ("file", "rows", "schema", "bytes", "sha256", "runs", "requeue", "status",
               "max_steps", "seconds_per_step", "compile_s", "run_s", "cores")


def _chunk_runner(**kw):
    from armsync.sweep.dask_pool import ChunkRunner

    return ChunkRunner(**kw)


def check_sweep_folder(out_dir, *, flag: str = "--out"):
    """Refuse, before anything is computed or written, a folder that cannot hold a sweep
    (:func:`armsync.sweep.chunks.sweep_folder_problems`: a file, someone else's folder, a
    run folder, an older armsync's sweep), naming what is there."""
    problems = sweep_folder_problems(out_dir)
    if problems:
        raise ScenarioError(f"{flag} {str(out_dir)!r} is not a sweep's folder "
                            f"({'; '.join(problems)}); a sweep writes its chunks into a new or "
                            "empty folder, or resumes the sweep whose sweep.json armsync wrote "
                            "there: choose another --out")


def _output_folder(out_dir) -> Path:
    """``out_dir`` with its chunks folder made (it may hold a sweep: check_sweep_folder),
    checked before anything is solved."""
    out = Path(out_dir)
    check_sweep_folder(out)
    try:
        (out / "chunks").mkdir(parents=True, exist_ok=True)
        os.rmdir(tempfile.mkdtemp(prefix=".armsync-probe-", dir=out / "chunks"))
    except OSError as err:
        raise ScenarioError(f"--out {str(out)!r}: cannot write there ({err.strerror or err})"
                            ) from None
    return out


def _folder_sweep(manifest: Path, identity: dict, out: Path) -> dict | None:
    """The folder's sweep.json if it holds this sweep (None for a new folder); refuses a
    different sweep naming what differs, and a sweep.json it cannot read."""
    if not manifest.exists():
        return None
    try:
        old = json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ScenarioError(f"{manifest}: cannot be read ({err}); it is not a sweep's record: "
                            "choose another --out or remove it") from None
    if not isinstance(old, dict) or "sweep" not in old or "n_chunks" not in old:
        raise ScenarioError(f"{out}: holds a different sweep (its sweep.json, from an older "
                            "armsync, records no checksums to resume from); choose another "
                            "--out or remove it")
    differences = sweep_differences(old["sweep"], identity)
    if differences:
        raise ScenarioError(f"{out}: holds a different sweep ({'; '.join(differences)}); "
                            "choose another --out or remove it")
    return old


def _trusted(out: Path, old: dict | None, n_chunks: int, log, *, requeue):
    """(records of the files that check out, chunks to run, stragglers to re-run). A file
    that fails its check is named with the reason and run again; a missing one silently
    (it was never written). A file that sweep.json does not list yet (a client killed
    within a second of its task) is checked against the record its task wrote beside it
    (:func:`armsync.sweep.chunks.read_record`), its stragglers re-queued by ``requeue``."""
    records = {} if old is None else dict(old.get("chunks") or {})
    for i in range(n_chunks):
        name = chunk_name(i)
        if name not in records and (beside := read_record(out, name)) is not None:
            beside["requeue"] = requeue(beside)
            records[name] = {k: beside[k] for k in RECORD_KEYS if k in beside}
            for run, _, _ in beside["requeue"]:
                again = retry_name(run)
                if again not in records and (retry := read_record(out, again)) is not None:
                    records[again] = {k: retry[k] for k in RECORD_KEYS if k in retry}
    good, todo, retries = {}, [], []
    for i in range(n_chunks):
        name = chunk_name(i)
        reason = check_file(out, records.get(name), name)
        if reason is None:
            good[name] = records[name]
            continue
        todo.append(i)
        if reason != "missing" or name in records:
            log(f"{name}: {reason}; running it again")
    for name in list(good):
        for run, budget, note in good[name].get("requeue", []):
            again = retry_name(run)
            reason = check_file(out, records.get(again), again)
            if reason is None:
                good[again] = records[again]
                continue
            retries.append((run, budget, note))
            if reason != "missing" or again in records:
                log(f"{again}: {reason}; running it again")
    return good, todo, retries


def _tally(records: dict) -> tuple[int, int]:
    """(runs done, runs done with a status other than ok) in the trusted ``records``. A
    chunk's re-queued runs are not done in it (they ended ``max_steps`` there); a re-run
    that is there counts one run."""
    done = failed = 0
    for rec in records.values():
        moved = len(rec.get("requeue", []))
        bad = sum(v for k, v in rec.get("status", {}).items() if k != "ok")
        done += len(rec["runs"]) - moved
        failed += bad - moved
    return done, failed


def _requeue(result: dict, final: int, first: int, time_budget, log) -> list:
    """[[run, budget, note], ...] for the chunk's stragglers: the full budget, or what
    ``time_budget`` buys at the chunk's seconds per step (a pass of its vmapped loop, which
    costs at least as much as a lone member's step: the conversion errs on the short
    side). A straggler whose time budget buys no more than the first pass is not re-queued:
    its row (``max_steps``) stands."""
    out = []
    for run in result["stragglers"]:
        budget, note = final, ""
        if time_budget is not None:
            per_step = result["seconds_per_step"]
            allowed = int(time_budget / per_step) if per_step > 0 else final
            if allowed < final:
                budget = allowed
                note = (f" (solver.max_steps {final:,}; the time budget of {time_budget:g} s "
                        f"allows {allowed:,} steps at {per_step:.3g} s per step)")
        if budget <= first:
            log(f"run {run}: spent the first pass's {first:,} steps; its time budget buys no "
                "more, so it stays max_steps")
            continue
        out.append([int(run), int(budget), note])
    return out


def _running(runner, size: int) -> int:
    return runner.running * size

