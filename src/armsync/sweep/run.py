"""Run a sweep: expand ``--vary`` specs into a batch, solve it in chunks, write Parquet.

Every chunk is one vmapped solve (:func:`armsync.engine.simulate_batch`) of ``chunk_size``
runs; its rows (the varied values, the metrics, the status) are written atomically to
``OUT/chunks/chunk-NNNNN.parquet`` as soon as it is done, so an interrupted sweep resumes
where it stopped (``sweep.json`` records what the folder holds; a different sweep in the
same folder is refused). ``workers`` > 1 runs chunks in that many processes, each pinned to
one core (:func:`_pin_to_core`). At the end the chunks are joined into ``OUT/runs.parquet``:
one row per run.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import hashlib
import json
import multiprocessing
import os
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync.engine import Variation, jacobian_measures, simulate_batch
from armsync.errors import ScenarioError
from armsync.io import atomic_write, write_json
from armsync.metrics import run_summary
from armsync.scenario import build_control, build_network, scenario_from_dict
from armsync.scenario.schema import Scenario
from armsync.schedules import RandomAperiodic
from armsync.sweep.spec import (Vary, channel_field, channel_law, draw, grid_points,
                                indexed_gain, indexed_state, param_name)
from armsync.versions import versions

DEFAULT_CHUNK = 256
# Random initial conditions closer than this factor to the singular threshold are redrawn:
# a batch refuses singular starts, and a start that close stops at once.
START_MARGIN = 10.0
# Per-run columns from the communication log (batches whose law gives one): traffic_mean
# (share of the reference stream), messages sent and lost, of each kind of channel.
TRAFFIC_COLUMNS = ("leader_traffic", "neighbour_traffic", "leader_sent", "leader_lost",
                   "neighbour_sent", "neighbour_lost")


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """The expanded sweep: per-run values of every varied field and the batch Variation."""

    n_runs: int
    columns: dict            # column name -> (n_runs,) values, for the table
    variation: Variation
    redrawn_starts: int


def plan_sweep(scenario: Scenario, varies: list[Vary], *, runs: int = 1, seed: int = 0
               ) -> SweepPlan:
    """Per-run values for every ``Vary`` (grid x runs; distributions drawn with ``seed``)."""
    points = grid_points(varies, runs)
    n = len(points)
    rng = np.random.default_rng(seed)
    ctl = scenario.control
    n_agents, n_dof = scenario.q0.shape
    columns: dict[str, np.ndarray] = {}
    k = np.broadcast_to(ctl.k, (n, n_agents)).copy()
    lam = np.full(n, ctl.lam)
    c = np.full(n, ctl.c)
    params = np.broadcast_to(np.asarray(scenario.desired.params), (n, len(
        scenario.desired.param_names))).copy()
    q0 = np.broadcast_to(scenario.q0, (n, n_agents, n_dof)).copy()
    dq0 = np.broadcast_to(scenario.dq0, (n, n_agents, n_dof)).copy()
    seeds = None
    set_q = {"q0": q0, "dq0": dq0}
    channel_values = {}
    for vary in varies:
        if vary.is_grid:
            values = np.array([p[vary.field] for p in points], dtype=float)
        elif vary.field in ("agents.q0", "agents.dq0"):
            values = None
        else:
            values = draw(vary, rng, (n,))
        f = vary.field
        if f == "control.k":
            _positive(values, f)
            k = np.where(ctl.pinned, values[:, None], 0.0)
        elif (i := indexed_gain(f)) is not None:
            _agent(i, n_agents, f)
            if not ctl.pinned[i]:
                raise ScenarioError(f"--vary {f}: agent {i + 1} is not pinned (its k is unused)")
            _positive(values, f)
            k[:, i] = values
        elif f == "control.lambda":
            _positive(values, f)
            lam = values
        elif f == "control.c":
            if np.any(values < 0):
                raise ScenarioError(f"--vary {f}: c must be >= 0")
            c = values
        elif (name := param_name(f)) is not None:
            if name not in scenario.desired.param_names:
                raise ScenarioError(f"--vary {f}: desired.x has no parameter {name!r} "
                                    f"(it has {list(scenario.desired.param_names)})")
            params[:, scenario.desired.param_names.index(name)] = values
        elif (idx := indexed_state(f)) is not None:
            which, i, j = idx
            _agent(i, n_agents, f)
            if not 0 <= j < n_dof:
                raise ScenarioError(f"--vary {f}: joint {j + 1} is out of range 1..{n_dof}")
            base = set_q[which][:, i, j]
            set_q[which][:, i, j] = base + values if vary.distribution == "perturb" else values
        elif f in ("agents.q0", "agents.dq0"):
            which = f.split(".")[1]
            noise = draw(vary, rng, (n, n_agents, n_dof))
            set_q[which][...] = set_q[which] + noise if vary.distribution == "perturb" else noise
        elif f == "schedule.seed":
            if not isinstance(scenario.schedule, RandomAperiodic):
                raise ScenarioError(f"--vary {f}: the scenario's schedule is "
                                    f"{scenario.schedule.kind!r}, not random-aperiodic")
            seeds = np.round(values).astype(np.int64)
        elif channel_field(f) is not None:
            channel_values[f] = values
        if values is not None:
            columns[f] = values
    law = None
    if channel_values:  # checked against the law before anything is compiled
        law = channel_law(varies, channel_values, build_control(scenario), ctl.law,
                          scenario.t_span) or None
    redrawn = 0
    if any(_draws_q0(v) for v in varies):
        redrawn = _redraw_singular(scenario, varies, q0, rng)
    for which, arr in (("q0", q0), ("dq0", dq0)):
        if any(v.field == f"agents.{which}" for v in varies):
            for i in range(n_agents):
                for j in range(n_dof):
                    columns[f"agents[{i + 1}].{which}[{j + 1}]"] = arr[:, i, j].copy()
    starts = ends = None
    if seeds is not None:
        t0, t1 = scenario.t_span
        arrays = [dataclasses.replace(scenario.schedule, seed=int(s)).as_arrays(t0, t1)
                  for s in seeds]
        size = max(a[0].size for a in arrays)
        starts = np.stack([np.pad(a[0], (0, size - a[0].size), constant_values=np.inf)
                           for a in arrays])
        ends = np.stack([np.pad(a[1], (0, size - a[1].size), constant_values=-np.inf)
                         for a in arrays])
    variation = Variation(q0=q0, dq0=dq0, k=k, lam=lam, c=c, desired_params=params,
                          work_starts=starts, work_ends=ends, law=law)
    return SweepPlan(n_runs=n, columns=columns, variation=variation, redrawn_starts=redrawn)


def _redraw_singular(scenario, varies, q0, rng) -> int:
    """Redraw random initial angles whose |det J| is within START_MARGIN of the threshold."""
    th = (scenario.solver.singular_threshold or 1e-3) * START_MARGIN
    arms = build_network(scenario).arms
    measure = jax.jit(jax.vmap(lambda q: jnp.abs(jacobian_measures(arms, q))))
    redrawn = 0
    q_varies = [v for v in varies if _draws_q0(v)]
    for _ in range(100):
        bad = np.asarray(measure(jnp.asarray(q0))) <= th
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size == 0:
            return redrawn
        redrawn += rows.size
        for v in q_varies:
            if v.field == "agents.q0":
                fresh = draw(v, rng, (rows.size,) + q0.shape[1:])
                q0[rows] = (scenario.q0 + fresh) if v.distribution == "perturb" else fresh
            else:
                _, i, j = indexed_state(v.field)
                fresh = draw(v, rng, (rows.size,))
                q0[rows, i, j] = scenario.q0[i, j] + fresh if v.distribution == "perturb" \
                    else fresh
    raise ScenarioError("could not draw non-singular initial angles in 100 tries; widen the "
                        "distribution or lower solver.singular_threshold")


def _draws_q0(vary: Vary) -> bool:
    """A distribution over initial joint angles (whose draws may land near singular)."""
    idx = indexed_state(vary.field)
    return not vary.is_grid and (vary.field == "agents.q0" or (idx is not None
                                                               and idx[0] == "q0"))


def _positive(values, field):
    if np.any(values <= 0):
        raise ScenarioError(f"--vary {field}: values must be > 0")


def _agent(i, n, field):
    if not 0 <= i < n:
        raise ScenarioError(f"--vary {field}: agent {i + 1} is out of range 1..{n}")


# --- metrics of a chunk --------------------------------------------------------------------
def chunk_metrics(scenario: Scenario, batch, variation: Variation) -> dict[str, np.ndarray]:
    """One value per run: errors after T0, final error, effort, min |det J|, status, by the
    same computation as a single run's overall metrics (:func:`armsync.metrics.run_summary`),
    and, where the batch has communication logs, the :data:`TRAFFIC_COLUMNS`.

    From a batch saved with ``save="metrics"`` (what sweeps use) or, recomputing the errors
    from the joint angles, with ``save="trajectory"``. A run counts the saved instants up to
    where it stopped."""
    if batch.error is not None:
        err, det = np.asarray(batch.error), np.asarray(batch.manipulability)
    else:
        err, det = _errors_from_states(scenario, batch, variation)
    t = np.asarray(batch.t, dtype=float)
    reached = t[None, :] <= np.asarray(batch.t_end, dtype=float)[:, None]
    last = np.maximum(reached.sum(axis=1) - 1, 0)
    effort_end = np.asarray(batch.effort)[np.arange(err.shape[0]), last]
    summary = run_summary(t, err, det, effort_end, scenario.settle_time, reached)
    rows = dict(
        status=np.array([s.code for s in batch.status]),
        status_message=np.array([s.message for s in batch.status]),
        stop_agent=np.array([-1 if s.agent is None else s.agent for s in batch.status]),
        t_end=batch.t_end, num_steps=batch.num_steps,
        max_error_after_t0=summary["max_error_after_t0"],
        worst_agent_after_t0=summary["worst_agent_after_t0"],
        rms_error_after_t0=summary["rms_error_after_t0"],
        final_error=summary["final_error"], control_effort=summary["control_effort"],
        min_manipulability=summary["min_manipulability"],
        passages=np.asarray(batch.passage_counts).sum(axis=1),
    )
    rows.update(traffic_columns(batch.communication))
    return rows


def traffic_columns(communication) -> dict[str, np.ndarray]:
    """The :data:`TRAFFIC_COLUMNS` of a batch's per-run logs (``BatchResult.communication``);
    {} where there are none (mode "stack", a law that gives no log), so a sweep's columns
    depend on its law and mode only, never on a chunk's runs."""
    if not communication or all(c is None for c in communication):
        return {}
    runs = [None if c is None else c.summary() for c in communication]

    def column(kind, key):
        return np.array([np.nan if s is None else s[kind][key] for s in runs], dtype=float)

    return dict(leader_traffic=column("leader", "traffic_mean"),
                neighbour_traffic=column("neighbour", "traffic_mean"),
                leader_sent=column("leader", "sent"), leader_lost=column("leader", "lost"),
                neighbour_sent=column("neighbour", "sent"),
                neighbour_lost=column("neighbour", "lost"))


def _errors_from_states(scenario: Scenario, batch, variation: Variation):
    arms = build_network(scenario).arms
    desired = scenario.desired
    t = jnp.asarray(batch.t)

    def per_run(q, params):
        x = jax.vmap(lambda qt: jax.vmap(lambda arm, qi: arm.position(qi))(arms, qt))(q)
        d = eqx.tree_at(lambda tr: tr.params, desired, params)
        xd = jax.vmap(d.position)(t)
        det = jax.vmap(lambda qt: jnp.abs(jacobian_measures(arms, qt)))(q)
        return jnp.linalg.norm(x - xd[:, None, :], axis=-1), det

    err, det = jax.jit(jax.vmap(per_run))(jnp.nan_to_num(jnp.asarray(batch.q)),
                                          jnp.asarray(variation.desired_params))
    return np.asarray(err), np.asarray(det)


# --- the sweep -------------------------------------------------------------------------------
def run_sweep(scenario: Scenario, varies: list[Vary], out_dir, *, runs: int = 1,
              seed: int = 0, chunk_size: int = DEFAULT_CHUNK, workers: int = 1,
              mode: str = "vmap", progress: bool = True, log=print) -> dict:
    """Run (or resume) a sweep into ``out_dir``; returns the summary written to sweep.json."""
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ScenarioError(f"--chunk-size {chunk_size!r}: expected an integer >= 1")
    if not (isinstance(workers, int) and workers >= 1):
        raise ScenarioError(f"--workers {workers!r}: expected an integer >= 1")
    plan = plan_sweep(scenario, varies, runs=runs, seed=seed)
    out = Path(out_dir)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    job = dict(scenario=effective_raw(scenario), source=scenario.source, varies=[v.text() for v in varies],
               runs=runs, seed=seed, chunk_size=chunk_size, mode=mode)
    key = hashlib.sha256(json.dumps(job, sort_keys=True, default=str).encode()).hexdigest()
    job["_out"] = str(out)
    manifest = out / "sweep.json"
    if manifest.exists():
        old = json.loads(manifest.read_text())
        if old.get("key") != key:
            raise ScenarioError(f"{out}: holds a different sweep ({old.get('varies')}); choose "
                                "another --out or remove it")
    n_chunks = -(-plan.n_runs // chunk_size)
    todo = [i for i in range(n_chunks) if not _chunk_path(out, i).exists()]
    summary = dict(key=key, scenario=scenario.name, source=scenario.source,
                   varies=job["varies"], runs_per_point=runs, n_runs=plan.n_runs, seed=seed,
                   chunk_size=chunk_size, n_chunks=n_chunks, mode=mode, workers=workers,
                   redrawn_starts=plan.redrawn_starts, versions=versions(),
                   solver=dataclasses.asdict(scenario.solver))
    write_json(manifest, summary)
    if len(todo) < n_chunks:
        log(f"resuming: {n_chunks - len(todo)} of {n_chunks} chunks already done")
        import pyarrow.parquet as pq

        done = next(i for i in range(n_chunks) if i not in todo)
        job["_columns"] = pq.read_schema(_chunk_path(out, done)).names
    start = time.perf_counter()
    timings = []
    bar = _bar(progress, plan.n_runs, n_chunks - len(todo), chunk_size)
    args = [(job, i) for i in todo]
    if workers == 1 or len(todo) <= 1:
        for a in args:
            timings.append(_run_chunk(*a, scenario=scenario, plan=plan))
            bar.update(timings[-1]["runs"])
    else:
        ctx = multiprocessing.get_context("spawn")
        cores = _cores()
        pin = (dict(initializer=_pin_to_core, initargs=(ctx.Value("i", 0), cores))
               if cores else {})
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, **pin) as pool:
            for done in cf.as_completed([pool.submit(_run_chunk, *a) for a in args]):
                timings.append(done.result())
                bar.update(timings[-1]["runs"])
    bar.close()
    wall = time.perf_counter() - start
    table = _join(out, n_chunks)
    summary.update(
        wall_s=wall, chunks_run=len(todo),
        compile_s=[t["compile_s"] for t in timings], run_s=[t["run_s"] for t in timings],
        worker_cores=[t["cores"] for t in timings],
        status_counts={k: int(v) for k, v in table["status"].value_counts().items()},
        files=dict(table=str(out / "runs.parquet"), manifest=str(manifest)))
    write_json(manifest, summary)
    return summary


def effective_raw(scenario: Scenario) -> dict:
    """The scenario's TOML table with the values it holds now (after ``with_inverse``, a new
    t_span, solver options...), so worker processes rebuild exactly this scenario."""
    import copy

    raw = copy.deepcopy(scenario.raw)
    ctl = scenario.control
    control = dict(raw.get("control", {}))
    control.pop("pin_count", None)
    control.update({"law": ctl.law, "lambda": float(ctl.lam), "c": float(ctl.c),
                    "pinned": [int(i) + 1 for i in np.flatnonzero(ctl.pinned)],
                    "k": [float(v) for v in ctl.k], "inverse": ctl.inverse,
                    "damping": float(ctl.damping), "sliding": ctl.sliding})
    raw["control"] = control
    raw["simulation"] = {"t0": float(scenario.t_span[0]), "t1": float(scenario.t_span[1])}
    output = dict(raw.get("output", {}))
    output.update(save_dt=float(scenario.save_dt), settle_time=float(scenario.settle_time))
    raw["output"] = output
    solver = {k: v for k, v in dataclasses.asdict(scenario.solver).items() if v is not None}
    solver["singular_threshold"] = scenario.solver.singular_threshold or 0.0
    raw["solver"] = solver
    return raw


def _chunk_path(out: Path, i: int) -> Path:
    return out / "chunks" / f"chunk-{i:05d}.parquet"


def _run_chunk(job: dict, index: int, *, scenario: Scenario | None = None,
               plan: SweepPlan | None = None) -> dict:
    """Solve chunk ``index`` and write its rows. In a worker process the scenario and the
    plan are rebuilt from ``job`` (deterministic: same seed, same draws)."""
    from armsync.sweep.spec import parse_vary

    if scenario is None:
        scenario = scenario_from_dict(job["scenario"], source_name=job["source"])
        plan = plan_sweep(scenario, [parse_vary(v) for v in job["varies"]], runs=job["runs"],
                          seed=job["seed"])
    lo = index * job["chunk_size"]
    hi = min(plan.n_runs, lo + job["chunk_size"])
    sel = slice(lo, hi)
    variation = plan.variation.take(sel)
    batch = simulate_batch(build_network(scenario), build_control(scenario),
                           scenario.schedule, scenario.desired, scenario.t_span, variation,
                           q0=scenario.q0, dq0=scenario.dq0, solver=scenario.solver,
                           save_dt=scenario.save_dt, mode=job["mode"], save="metrics")
    metrics = chunk_metrics(scenario, batch, variation)
    import pandas as pd

    rows = {"run": np.arange(lo, hi)}
    rows.update({name: np.asarray(v)[sel] for name, v in plan.columns.items()})
    rows.update(metrics)
    frame = pd.DataFrame(rows)
    frame["compile_s"] = batch.timings["compile_s"]
    frame["chunk_run_s"] = batch.timings["run_s"]
    out = Path(_out_of(job))
    frame = _conform(frame, job.get("_columns"), out)
    atomic_write(_chunk_path(out, index), lambda tmp: frame.to_parquet(tmp, index=False))
    return dict(runs=hi - lo, compile_s=batch.timings["compile_s"],
                run_s=batch.timings["run_s"], cores=_cores())


def _cores() -> list[int] | None:
    """The cores this process may run on (None where the platform cannot tell or pin)."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    return sorted(os.sched_getaffinity(0))


def _pin_to_core(counter, cores: list[int]) -> None:
    """Worker initializer: pin this process to the next of ``cores``, before JAX creates its
    CPU client (it does so at the first computation, not at import).

    XLA:CPU splits kernels of a few thousand elements over every core it may use, and the
    hand-offs between threads cost more than they save: one B2 chunk (256 stacked runs,
    1,536 agents) took 34.7 ms per run on 2 cores and 17.7 ms pinned to one
    (benchmarks/README.md). One worker per core then runs side by side without contention.
    """
    with counter.get_lock():
        i = counter.value
        counter.value += 1
    os.sched_setaffinity(0, {cores[i % len(cores)]})


def _out_of(job):
    return job["_out"]


def _conform(frame, columns, out: Path):
    """A resumed sweep's new chunk with the columns of the chunks already there: one
    schema for the whole table. A sweep begun before traffic was recorded keeps its columns
    (the new chunks leave the TRAFFIC_COLUMNS out); any other difference is refused."""
    if columns is None or list(frame.columns) == list(columns):
        return frame
    extra, missing = set(frame.columns) - set(columns), set(columns) - set(frame.columns)
    if not missing and extra <= set(TRAFFIC_COLUMNS):
        return frame[list(columns)]
    raise ScenarioError(f"{out}: the chunks already there have other columns (this chunk "
                        f"adds {sorted(extra)}, lacks {sorted(missing)}); choose another --out "
                        "or remove it")


def _join(out: Path, n_chunks: int):
    import pandas as pd

    frames = [pd.read_parquet(_chunk_path(out, i)) for i in range(n_chunks)]
    table = pd.concat(frames, ignore_index=True).sort_values("run", ignore_index=True)
    atomic_write(out / "runs.parquet", lambda tmp: table.to_parquet(tmp, index=False))
    return table


def _bar(progress, total, done_chunks, chunk_size):
    from tqdm import tqdm

    bar = tqdm(total=total, unit="run", disable=not progress, desc="armsync batch")
    bar.update(min(total, done_chunks * chunk_size))
    return bar
