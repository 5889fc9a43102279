"""One task of a sweep, as a worker runs it: solve a chunk of runs (or a straggler alone)
and write its rows (:func:`run_chunk`).

A task carries the sweep's description (``job``: the scenario's table, the ``--vary``
specs in full, runs, seed, mode, the chunk size) rather than arrays: a worker rebuilds the scenario
and the plan from it (deterministic: the same seed gives the same draws) once per sweep and
keeps them, with the network and the law, in :data:`SWEEPS`; the compiled solve of each
shape stays in the engine's in-process cache (:func:`armsync.engine.compile_once`) and the
persistent JAX cache. So a worker compiles once per sweep and shape, not once per task.
"""

from __future__ import annotations

import collections
import dataclasses
import os
import time

import numpy as np

from armsync.engine import simulate_batch
from armsync.scenario import build_control, build_network, scenario_from_dict
from armsync.sweep.chunks import chunk_name, retry_name, write_record, write_rows
from armsync.sweep.metrics import chunk_metrics
from armsync.sweep.plan import SweepPlan, plan_sweep
from armsync.sweep.spec import Vary

# Sweeps kept per process (key -> (scenario, plan, network, law)); a worker serves one
# sweep at a time, a second slot spares a rebuild when two alternate.
KEPT_SWEEPS = 2
SWEEPS: collections.OrderedDict = collections.OrderedDict()


def keep_sweep(key: str, scenario, plan: SweepPlan) -> tuple:
    """Remember ``scenario`` and ``plan`` (with the network and the law built from it) as
    sweep ``key`` in this process; returns (scenario, plan, network, law)."""
    entry = (scenario, plan, build_network(scenario), build_control(scenario))
    SWEEPS[key] = entry
    SWEEPS.move_to_end(key)
    while len(SWEEPS) > KEPT_SWEEPS:
        SWEEPS.popitem(last=False)
    return entry


def sweep_of(job: dict) -> tuple:
    """(scenario, plan, network, law) of ``job``'s sweep: kept, or rebuilt from the job."""
    entry = SWEEPS.get(job["key"])
    if entry is not None:
        SWEEPS.move_to_end(job["key"])
        return entry
    scenario = scenario_from_dict(job["scenario"], source_name=job["source"])
    plan = plan_sweep(scenario, [Vary.from_exact(v) for v in job["varies"]],
                      runs=job["runs"], seed=job["seed"])
    return keep_sweep(job["key"], scenario, plan)


def chunk_runs(job: dict, index: int) -> np.ndarray:
    """The run indices of chunk ``index``: ``chunk_size`` consecutive runs."""
    lo = index * job["chunk_size"]
    return np.arange(lo, min(job["n_runs"], lo + job["chunk_size"]))


def run_chunk(job: dict, index: int, members=None, max_steps: int | None = None,
              note: str = "") -> dict:
    """Solve chunk ``index`` of ``job``'s sweep (or, with ``members``, those runs alone: a
    re-queued straggler) with a step budget of ``max_steps`` for every member, write its
    rows atomically and return the record of its file (:func:`armsync.sweep.chunks.
    write_rows`) with ``name``, ``runs`` (the run indices), ``compile_s``, ``run_s``,
    ``max_steps``, ``seconds_per_step`` (the solve's wall time over its longest member's
    steps: one pass of the vmapped loop), ``stragglers`` (runs that spent a budget smaller
    than the sweep's, ``job["max_steps"]``: they are to be re-queued), ``status`` (counts)
    and ``cores`` (this process's CPU affinity).

    A chunk shorter than the others (the last) is padded with copies of its last run, so
    every chunk of a sweep has one shape and one compiled solve; the copies' rows are
    dropped. ``note`` is appended to the message of members that end ``max_steps`` (how a
    time budget set their budget)."""
    import pandas as pd

    scenario, plan, network, law = sweep_of(job)
    budget = int(max_steps or job["max_steps"])
    runs = chunk_runs(job, index) if members is None else np.asarray(members, dtype=np.int64)
    name = chunk_name(index) if members is None else retry_name(int(runs[0]))
    width = job["chunk_size"] if members is None else runs.size
    padded = np.concatenate([runs, np.full(width - runs.size, runs[-1])])
    variation = plan.variation.take(padded)
    solver = dataclasses.replace(scenario.solver, max_steps=budget)
    start = time.perf_counter()
    batch = simulate_batch(network, law, scenario.schedule, scenario.desired,
                           scenario.t_span, variation, q0=scenario.q0, dq0=scenario.dq0,
                           solver=solver, save_dt=scenario.save_dt, mode=job["mode"],
                           save="metrics")
    wall = time.perf_counter() - start
    keep = slice(0, runs.size)
    metrics = {k: np.asarray(v)[keep] for k, v in chunk_metrics(scenario, batch,
                                                                  variation).items()}
    rows = {"run": runs}
    rows.update({col: np.asarray(v)[runs] for col, v in plan.columns.items()})
    rows.update(metrics)
    frame = pd.DataFrame(rows)
    frame["step_budget"] = budget
    frame["requeued"] = members is not None
    frame["compile_s"] = batch.timings["compile_s"]
    frame["chunk_run_s"] = batch.timings["run_s"]
    spent = frame["status"].to_numpy() == "max_steps"
    if note and spent.any():
        frame.loc[spent, "status_message"] = frame.loc[spent, "status_message"] + note
    record = write_rows(job["out"], name, frame)
    stragglers = runs[spent].tolist() if budget < job["max_steps"] else []
    steps = int(np.max(batch.num_steps)) if np.size(batch.num_steps) else 0
    result = dict(record, name=name, runs=runs.tolist(), compile_s=batch.timings["compile_s"],
                  run_s=batch.timings["run_s"], wall_s=wall, max_steps=budget,
                  seconds_per_step=batch.timings["run_s"] / max(steps, 1),
                  stragglers=stragglers,
                  status={k: int(v) for k, v in frame["status"].value_counts().items()},
                  cores=cores())
    write_record(job["out"], name, result)
    return result


def cores() -> list[int] | None:
    """The cores this process may run on (None where the platform cannot tell)."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    return sorted(os.sched_getaffinity(0))
